//! Winograd F(4x4, 3x3) on Vulkan: the three dispatches of kernels/winograd.comp (input
//! transform, batched GEMM, output transform with the fused epilogue) for one convolution, and
//! the weights' layout they read. The arithmetic is src/net/winograd.rs's.

use std::collections::HashMap;
use std::sync::Arc;

use super::gpu::{conv_push, Variant};
use super::graph::{Conv, TensorDesc};
use super::precision::Precision;
use super::winograd::{self, GEMM_COLUMNS, GEMM_OUT_CHANNELS, POSITIONS, TRANSFORM_TILES};
use super::NetError;
use crate::gpu::{Buffer, Commands, ComputePipeline, Device, PipelineDesc, SpecValue, TexelFormat};
use crate::kernels::Kernel;

/// Invocations per workgroup of the transform stages (kernels/winograd.comp).
const TRANSFORM_GROUP: u32 = 64;
/// Bytes of the push constants (the struct of kernels/winograd.comp).
const PUSH_BYTES: u32 = 40;
/// The GEMM stage's specialization constant for its workgroup width (kernels/winograd.comp).
const GEMM_LANES_ID: u32 = 8;
/// The GEMM's blocking: GEMM_COLUMNS x GEMM_OUT_CHANNELS per invocation (benches/gemm.rs
/// compares the blockings).
const GEMM_KERNEL: Kernel = Kernel::WinogradGemmT4c16k;

/// U [36][cout][cin] as the GEMM stage reads it: 4-vectors of output channels,
/// [36][cout / 4][cin][4].
pub fn gemm_weights(u: &[f32], cout: usize, cin: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; u.len()];
    for xi in 0..POSITIONS {
        for co in 0..cout {
            for ci in 0..cin {
                out[((xi * (cout / 4) + co / 4) * cin + ci) * 4 + co % 4] =
                    u[(xi * cout + co) * cin + ci];
            }
        }
    }
    out
}

/// The pipelines of the three stages at one precision: the output stage per epilogue.
pub(crate) struct WinogradPipelines {
    device: Arc<Device>,
    precision: Precision,
    input: ComputePipeline,
    input_up: ComputePipeline,
    /// The GEMM per workgroup width (`winograd::gemm_lanes`).
    gemm: HashMap<usize, ComputePipeline>,
    output: HashMap<(bool, bool, bool), ComputePipeline>,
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
    pub(crate) fn new(device: &Arc<Device>, precision: Precision) -> Result<Self, NetError> {
        let build = |kernel, bindings, texels| {
            ComputePipeline::new(
                device,
                &PipelineDesc {
                    kernel,
                    bindings,
                    texels,
                    push_constant_bytes: PUSH_BYTES,
                    spec: vec![],
                },
            )
        };
        let input_format = tensor_format(precision);
        Ok(WinogradPipelines {
            device: device.clone(),
            precision,
            input: build(Kernel::WinogradIn, 2, vec![(0, input_format)])?,
            input_up: build(Kernel::WinogradInUp, 2, vec![(0, input_format)])?,
            gemm: HashMap::new(),
            output: HashMap::new(),
        })
    }

    /// Builds the GEMM for `c`'s workgroup width and the output stage for its epilogue unless
    /// they exist.
    pub(crate) fn prepare(&mut self, c: &Conv) -> Result<(), NetError> {
        let lanes = winograd::gemm_lanes(winograd::tiles(c).0);
        if let std::collections::hash_map::Entry::Vacant(e) = self.gemm.entry(lanes) {
            // V through an RGBA32F view: the GEMM fetches 4 adjacent columns at once. Its
            // workgroup width is a specialization constant.
            e.insert(ComputePipeline::new(
                &self.device,
                &PipelineDesc {
                    kernel: GEMM_KERNEL,
                    bindings: 3,
                    texels: vec![(0, TexelFormat::Rgba32F), (1, TexelFormat::Rgba32F)],
                    push_constant_bytes: PUSH_BYTES,
                    spec: vec![(GEMM_LANES_ID, SpecValue::U32(lanes as u32))],
                },
            )?);
        }
        let v = Variant::of(c);
        let key = (v.pool, v.residual, v.write_out);
        if self.output.contains_key(&key) {
            return Ok(());
        }
        let pipeline = ComputePipeline::new(
            &self.device,
            &PipelineDesc {
                kernel: self.output_kernel(),
                bindings: 5,
                texels: vec![
                    (0, TexelFormat::Rgba32F),
                    (4, tensor_format(self.precision)),
                ],
                push_constant_bytes: PUSH_BYTES,
                spec: vec![
                    (0, SpecValue::Bool(v.pool)),
                    (1, SpecValue::Bool(v.residual)),
                    (2, SpecValue::Bool(v.write_out)),
                    (3, SpecValue::Bool(true)),
                ],
            },
        )?;
        self.output.insert(key, pipeline);
        Ok(())
    }

    fn output_kernel(&self) -> Kernel {
        if self.precision == Precision::F32 {
            Kernel::WinogradOutF32
        } else {
            Kernel::WinogradOutF16
        }
    }

    /// The kernels of the three stages for `v`, in recording order.
    pub(crate) fn kernels(&self, v: Variant) -> [Kernel; 3] {
        let input = if v.upsample {
            Kernel::WinogradInUp
        } else {
            Kernel::WinogradIn
        };
        [input, GEMM_KERNEL, self.output_kernel()]
    }

    /// Records the three dispatches of `c` (input `src`, `res_c` residual channels), with a
    /// barrier after each and timestamps `first`..`first + 6` of `stamps` around them.
    pub(crate) fn record(
        &self,
        cmds: &mut Commands,
        (stamps, first): (&crate::gpu::TimestampPool, u32),
        c: &Conv,
        src: &TensorDesc,
        res_c: usize,
        b: &WinogradBindings,
    ) -> Result<(), NetError> {
        let v = Variant::of(c);
        let (t, tp) = winograd::tiles(c);
        let lanes = winograd::gemm_lanes(t);
        let unprepared =
            || NetError::Invalid(format!("{}: no Winograd pipeline was prepared", c.name));
        let output = self
            .output
            .get(&(v.pool, v.residual, v.write_out))
            .ok_or_else(unprepared)?;
        let gemm = self.gemm.get(&lanes).ok_or_else(unprepared)?;
        let push = conv_push(c, src, res_c, tp);
        // An invocation of the output transform takes TRANSFORM_TILES adjacent tiles.
        let columns = ((tp / TRANSFORM_TILES) as u32).div_ceil(TRANSFORM_GROUP);
        let input = if v.upsample {
            &self.input_up
        } else {
            &self.input
        };
        cmds.timestamp(stamps, first);
        // The input transform's workgroups: a block of V_BLOCK columns (x) x 8 input channels.
        cmds.dispatch(
            input,
            &[b.input, b.v],
            &push,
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
            &push,
            [
                (c.cout / GEMM_OUT_CHANNELS) as u32,
                (tp / (GEMM_COLUMNS * lanes)) as u32,
                POSITIONS as u32,
            ],
        )?;
        cmds.barrier().timestamp(stamps, first + 3);
        cmds.timestamp(stamps, first + 4);
        cmds.dispatch(
            output,
            &[b.m, b.bias, b.output, b.pooled, b.residual],
            &push,
            [columns, c.cout as u32, 1],
        )?;
        cmds.barrier().timestamp(stamps, first + 5);
        Ok(())
    }
}

/// Per stage of a Winograd convolution: (flops, bytes read and written), for the profile. The
/// transforms' flops are their additions and multiplies as kernels/winograd.comp does them (24
/// per 1-D input transform, 12 times per tile and input channel; 13 per 1-D output transform,
/// 10 times per tile and output channel, plus bias and ReLU per output), storage of `e` bytes.
pub fn stage_costs(c: &Conv, input_len: usize, e: u64) -> [(u64, u64); 3] {
    let (t, tp) = winograd::tiles(c);
    let (t, tp) = (t as u64, tp as u64);
    let (cin, cout) = (c.cin as u64, c.cout as u64);
    let v_bytes = POSITIONS as u64 * cin * tp * 4;
    let m_bytes = POSITIONS as u64 * cout * tp * 4;
    let out = cout * (c.height * c.width) as u64;
    let mut out_bytes = m_bytes + cout * 4;
    out_bytes += if c.output.is_some() { out * e } else { 0 };
    out_bytes += if c.pool.is_some() { out / 4 * e } else { 0 };
    out_bytes += if c.residual.is_some() { out * e } else { 0 };
    [
        (12 * 24 * t * cin, input_len as u64 * e + v_bytes),
        (
            2 * POSITIONS as u64 * cin * cout * tp,
            v_bytes + POSITIONS as u64 * cin * cout * 4 + m_bytes,
        ),
        (10 * 13 * t * cout + 2 * out, out_bytes),
    ]
}
