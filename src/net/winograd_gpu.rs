//! Winograd F(4x4, 3x3) and F(6x6, 3x3) on Vulkan: the three dispatches (input transform,
//! batched GEMM, output transform with the fused epilogue) for one convolution, the transforms
//! from kernels/winograd.comp or kernels/winograd6.comp and the GEMM from winograd.comp for
//! both, and the weights' layout they read. The arithmetic is src/net/winograd.rs's.

use std::collections::HashMap;
use std::sync::Arc;

use super::conv_gpu::{conv_push, Variant};
use super::graph::{Conv, TensorDesc};
use super::precision::Precision;
use super::winograd::{self, Tile, GEMM_COLUMNS, GEMM_OUT_CHANNELS, TRANSFORM_TILES};
use super::NetError;
use crate::gpu::{Buffer, Commands, ComputePipeline, Device, PipelineDesc, SpecValue, TexelFormat};
use crate::kernels::{spec_id, Kernel};

/// Invocations per workgroup of the transform stages (kernels/winograd.comp, winograd6.comp).
const TRANSFORM_GROUP: u32 = 64;
/// The GEMM's blocking: GEMM_COLUMNS x GEMM_OUT_CHANNELS per invocation (benches/gemm.rs
/// compares the blockings).
const GEMM_KERNEL: Kernel = Kernel::WinogradGemmT4c16k;

/// U [positions][cout][cin] as the GEMM stage reads it: 4-vectors of output channels,
/// [positions][cout / 4][cin][4].
pub fn gemm_weights(u: &[f32], cout: usize, cin: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; u.len()];
    for xi in 0..u.len() / (cout * cin) {
        for co in 0..cout {
            for ci in 0..cin {
                out[((xi * (cout / 4) + co / 4) * cin + ci) * 4 + co % 4] =
                    u[(xi * cout + co) * cin + ci];
            }
        }
    }
    out
}

/// The pipelines of the three stages at one precision: the input transform per variant and
/// upsampling, the GEMM per workgroup width, the output stage per variant and epilogue.
pub(crate) struct WinogradPipelines {
    device: Arc<Device>,
    precision: Precision,
    /// Input-transform lanes take channel pairs (`Tuning::winograd_channel_pairs`).
    channel_pairs: bool,
    input: HashMap<(Tile, bool), ComputePipeline>,
    /// The GEMM per workgroup width (`winograd::gemm_lanes`).
    gemm: HashMap<usize, ComputePipeline>,
    output: HashMap<(Tile, bool, bool, bool), ComputePipeline>,
}

/// The buffers one Winograd convolution reads and writes.
pub(crate) struct WinogradBindings<'a> {
    pub input: &'a Buffer,
    pub weights: &'a Buffer,
    pub bias: &'a Buffer,
    pub output: &'a Buffer,
    pub pooled: &'a Buffer,
    pub residual: &'a Buffer,
    /// Scratch for V and M (`winograd::scratch_bytes`).
    pub v: &'a Buffer,
    pub m: &'a Buffer,
}

/// The 4-vector view the transforms read a tensor of `precision` through.
fn tensor_format(precision: Precision) -> TexelFormat {
    if precision == Precision::F32 {
        TexelFormat::Rgba32F
    } else {
        TexelFormat::Rgba16F
    }
}

impl WinogradPipelines {
    pub(crate) fn new(device: &Arc<Device>, precision: Precision, channel_pairs: bool) -> Self {
        WinogradPipelines {
            device: device.clone(),
            precision,
            channel_pairs,
            input: HashMap::new(),
            gemm: HashMap::new(),
            output: HashMap::new(),
        }
    }

    /// Builds the stages of `c` in variant `tile` (its input transform, the GEMM for its
    /// workgroup width, the output stage for its epilogue) unless they exist.
    pub(crate) fn prepare(&mut self, c: &Conv, tile: Tile) -> Result<(), NetError> {
        let v = Variant::of(c);
        let input_key = (tile, v.upsample);
        if !self.input.contains_key(&input_key) {
            let pipeline = ComputePipeline::new(
                &self.device,
                &PipelineDesc {
                    kernel: input_kernel(tile, v.upsample, self.channel_pairs),
                    bindings: 2,
                    texels: vec![(0, tensor_format(self.precision))],
                    spec: vec![],
                },
            )?;
            self.input.insert(input_key, pipeline);
        }
        let lanes = winograd::gemm_lanes(winograd::tiles(c, tile).0);
        if let std::collections::hash_map::Entry::Vacant(e) = self.gemm.entry(lanes) {
            // V through an RGBA32F view: the GEMM fetches 4 adjacent columns at once. Its
            // workgroup width is a specialization constant.
            e.insert(ComputePipeline::new(
                &self.device,
                &PipelineDesc {
                    kernel: GEMM_KERNEL,
                    bindings: 3,
                    texels: vec![(0, TexelFormat::Rgba32F), (1, TexelFormat::Rgba32F)],
                    spec: vec![(spec_id::WINOGRAD_GEMM_LANES, SpecValue::U32(lanes as u32))],
                },
            )?);
        }
        let key = (tile, v.pool, v.residual, v.write_out);
        if self.output.contains_key(&key) {
            return Ok(());
        }
        let pipeline = ComputePipeline::new(
            &self.device,
            &PipelineDesc {
                kernel: self.output_kernel(tile),
                bindings: 5,
                texels: vec![
                    (0, TexelFormat::Rgba32F),
                    (4, tensor_format(self.precision)),
                ],
                spec: vec![
                    (spec_id::WINOGRAD_POOL, SpecValue::Bool(v.pool)),
                    (spec_id::WINOGRAD_RESIDUAL, SpecValue::Bool(v.residual)),
                    (spec_id::WINOGRAD_WRITE_OUT, SpecValue::Bool(v.write_out)),
                    (spec_id::WINOGRAD_RELU, SpecValue::Bool(true)),
                ],
            },
        )?;
        self.output.insert(key, pipeline);
        Ok(())
    }

    fn output_kernel(&self, tile: Tile) -> Kernel {
        match (tile, self.precision == Precision::F32) {
            (Tile::F4, true) => Kernel::WinogradOutF32,
            (Tile::F4, false) => Kernel::WinogradOutF16,
            (Tile::F6, true) => Kernel::Winograd6OutF32,
            (Tile::F6, false) => Kernel::Winograd6OutF16,
        }
    }

    /// The kernels of the three stages for `v` in variant `tile`, in recording order.
    pub(crate) fn kernels(&self, v: Variant, tile: Tile) -> [Kernel; 3] {
        [
            input_kernel(tile, v.upsample, self.channel_pairs),
            GEMM_KERNEL,
            self.output_kernel(tile),
        ]
    }

    /// Records the three dispatches of `c` in variant `tile` (input `src`, `res_c` residual
    /// channels), with a barrier after each and timestamps `first`..`first + 6` of `stamps`
    /// around them.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn record(
        &self,
        cmds: &mut Commands,
        (stamps, first): (&crate::gpu::TimestampPool, u32),
        c: &Conv,
        tile: Tile,
        src: &TensorDesc,
        res_c: usize,
        b: &WinogradBindings,
    ) -> Result<(), NetError> {
        let v = Variant::of(c);
        let (t, tp) = winograd::tiles(c, tile);
        let lanes = winograd::gemm_lanes(t);
        let unprepared =
            || NetError::Invalid(format!("{}: no Winograd pipeline was prepared", c.name));
        let input = self.input.get(&(tile, v.upsample)).ok_or_else(unprepared)?;
        let output = self
            .output
            .get(&(tile, v.pool, v.residual, v.write_out))
            .ok_or_else(unprepared)?;
        let gemm = self.gemm.get(&lanes).ok_or_else(unprepared)?;
        let push_constants = conv_push(c, src, res_c, tp);
        let push = bytemuck::bytes_of(&push_constants);
        // An invocation of the output transform takes TRANSFORM_TILES tiles.
        let columns = ((tp / TRANSFORM_TILES) as u32).div_ceil(TRANSFORM_GROUP);
        cmds.timestamp(stamps, first);
        // The input transform's workgroups: a block of V_BLOCK columns (x) x 8 input channels.
        cmds.dispatch(
            input,
            &[b.input, b.v],
            push,
            [
                (tp / winograd::V_BLOCK) as u32,
                (c.cin / winograd::CHANNEL_BLOCK) as u32,
                1,
            ],
        )?;
        cmds.barrier().timestamp(stamps, first + 1);
        cmds.timestamp(stamps, first + 2);
        cmds.dispatch(
            gemm,
            &[b.v, b.weights, b.m],
            push,
            [
                (c.cout / GEMM_OUT_CHANNELS) as u32,
                (tp / (GEMM_COLUMNS * lanes)) as u32,
                tile.positions() as u32,
            ],
        )?;
        cmds.barrier().timestamp(stamps, first + 3);
        cmds.timestamp(stamps, first + 4);
        cmds.dispatch(
            output,
            &[b.m, b.bias, b.output, b.pooled, b.residual],
            push,
            // x: the column groups x the 2 channels of a pair of M, y: the pairs.
            [2 * columns, c.cout as u32 / 2, 1],
        )?;
        cmds.barrier().timestamp(stamps, first + 5);
        Ok(())
    }
}

/// The input transform of variant `tile`, reading the layer's input or (`upsample`) its
/// half-size source, a pair of input channels a lane (`channel_pairs`) or one.
fn input_kernel(tile: Tile, upsample: bool, channel_pairs: bool) -> Kernel {
    match (tile, upsample, channel_pairs) {
        (Tile::F4, false, true) => Kernel::WinogradIn,
        (Tile::F4, true, true) => Kernel::WinogradInUp,
        (Tile::F4, false, false) => Kernel::WinogradInC1,
        (Tile::F4, true, false) => Kernel::WinogradInUpC1,
        (Tile::F6, false, true) => Kernel::Winograd6In,
        (Tile::F6, true, true) => Kernel::Winograd6InUp,
        (Tile::F6, false, false) => Kernel::Winograd6InC1,
        (Tile::F6, true, false) => Kernel::Winograd6InUpC1,
    }
}

/// Per stage of a Winograd convolution in variant `tile`: (flops, bytes read and written), for
/// the profile. The transforms' flops are their additions and multiplies as the kernels do them
/// (F(4x4): 24 per 1-D input transform, 12 times per tile and input channel, 13 per 1-D output
/// transform, 10 times per tile and output channel; F(6x6): 38, 16 times, and 30, 14 times;
/// plus bias and ReLU per output), storage of `e` bytes.
pub fn stage_costs(c: &Conv, tile: Tile, input_len: usize, e: u64) -> [(u64, u64); 3] {
    let (t, tp) = winograd::tiles(c, tile);
    let (t, tp) = (t as u64, tp as u64);
    let (cin, cout) = (c.cin as u64, c.cout as u64);
    let positions = tile.positions() as u64;
    let (bt_flops, at_flops) = match tile {
        Tile::F4 => (12 * 24, 10 * 13),
        Tile::F6 => (16 * 38, 14 * 30),
    };
    let v_bytes = positions * cin * tp * 4;
    let m_bytes = positions * cout * tp * 4;
    let out = cout * (c.height * c.width) as u64;
    let mut out_bytes = m_bytes + cout * 4;
    out_bytes += if c.output.is_some() { out * e } else { 0 };
    out_bytes += if c.pool.is_some() { out / 4 * e } else { 0 };
    out_bytes += if c.residual.is_some() { out * e } else { 0 };
    [
        (bt_flops * t * cin, input_len as u64 * e + v_bytes),
        (
            2 * positions * cin * cout * tp,
            v_bytes + positions * cin * cout * 4 + m_bytes,
        ),
        (at_flops * t * cout + 2 * out, out_bytes),
    ]
}
