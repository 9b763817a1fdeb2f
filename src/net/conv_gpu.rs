//! The direct convolution on the device (kernels/conv3x3.comp), shared by inference and
//! training: its variants, the pipelines a network needs, its push constants and one dispatch.

use std::collections::HashMap;
use std::sync::Arc;

use super::graph::{Conv, Input};
use super::precision::Precision;
use super::reference::upsample_scale;
use super::tuning::Tuning;
use super::NetError;
use crate::gpu::{Buffer, Commands, ComputePipeline, Device, PipelineDesc, SpecValue, TexelFormat};
use crate::kernels::{spec_id, Kernel};

/// Output channels one invocation of conv3x3.comp computes (it divides every layer's).
pub const CHANNELS_PER_INVOCATION: u32 = 4;

/// The specialisation of conv3x3.comp a convolution needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct Variant {
    pub upsample: bool,
    pub pool: bool,
    pub residual: bool,
    pub write_out: bool,
}

impl Variant {
    pub fn of(c: &Conv) -> Self {
        Variant {
            upsample: matches!(c.input, Input::Upsampled(_)),
            pool: c.pool.is_some(),
            residual: c.residual.is_some(),
            write_out: c.output.is_some(),
        }
    }

    pub(crate) fn kernel(self, p: Precision) -> Kernel {
        match (p, self.upsample) {
            (Precision::F32, false) => Kernel::Conv3x3F32,
            (Precision::F32, true) => Kernel::Conv3x3F32Up,
            (Precision::F16, false) => Kernel::Conv3x3F16,
            (Precision::F16, true) => Kernel::Conv3x3F16Up,
            (Precision::F16Arith, false) => Kernel::Conv3x3F16a,
            (Precision::F16Arith, true) => Kernel::Conv3x3F16aUp,
        }
    }
}

/// A conv3x3 pipeline and the workgroup (in blocks) it was built for.
pub(crate) struct ConvPipeline {
    pipeline: ComputePipeline,
    local: [u32; 2],
}

/// The conv3x3 pipelines a network needs at one precision, one per variant, ReLU and
/// workgroup shape (`Tuning::local_for` of the layer), built up front.
pub(crate) struct ConvPipelines {
    device: Arc<Device>,
    tuning: Tuning,
    precision: Precision,
    map: HashMap<(Variant, bool, [u32; 2]), ConvPipeline>,
}

impl ConvPipelines {
    pub(crate) fn new(device: &Arc<Device>, tuning: Tuning, precision: Precision) -> Self {
        ConvPipelines {
            device: device.clone(),
            tuning,
            precision,
            map: HashMap::new(),
        }
    }

    fn key(&self, v: Variant, relu: bool, c: &Conv) -> (Variant, bool, [u32; 2]) {
        let sg = self.device.caps().subgroup_size;
        (v, relu, self.tuning.local_for(c.width, c.height, sg))
    }

    /// Builds the pipeline of `v` for layer `c` unless it exists; `relu` off gives the plain
    /// convolution.
    pub(crate) fn prepare(&mut self, v: Variant, relu: bool, c: &Conv) -> Result<(), NetError> {
        let key = self.key(v, relu, c);
        if self.map.contains_key(&key) {
            return Ok(());
        }
        let local = key.2;
        let desc = PipelineDesc {
            kernel: v.kernel(self.precision),
            bindings: 6,
            texels: if self.precision == Precision::F32 {
                vec![(0, TexelFormat::R32F), (1, TexelFormat::Rgba32F)]
            } else {
                vec![(0, TexelFormat::R16F), (1, TexelFormat::Rgba16F)]
            },
            spec: vec![
                (spec_id::LOCAL_X, SpecValue::U32(local[0] * local[1])),
                (spec_id::CONV_TILE_W, SpecValue::U32(local[0])),
                (spec_id::CONV_POOL, SpecValue::Bool(v.pool)),
                (spec_id::CONV_RESIDUAL, SpecValue::Bool(v.residual)),
                (spec_id::CONV_WRITE_OUT, SpecValue::Bool(v.write_out)),
                (spec_id::CONV_RELU, SpecValue::Bool(relu)),
            ],
        };
        let pipeline = ComputePipeline::new(&self.device, &desc)?;
        self.map.insert(key, ConvPipeline { pipeline, local });
        Ok(())
    }

    /// The pipeline `prepare` built for `v`, `relu` and layer `c`.
    pub(crate) fn get(&self, v: Variant, relu: bool, c: &Conv) -> Result<&ConvPipeline, NetError> {
        self.map
            .get(&self.key(v, relu, c))
            .ok_or_else(|| NetError::Invalid(format!("{}: no conv pipeline was prepared", c.name)))
    }
}

/// The push constants conv3x3.comp and the Winograd kernels share
/// (kernels/include/winograd_common.glsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ConvPush {
    pub cin: u32,
    pub cout: u32,
    /// The output's size.
    pub height: u32,
    pub width: u32,
    /// The input tensor's size (half the output's when upsampling).
    pub in_h: u32,
    pub in_w: u32,
    pub res_c: u32,
    /// The Winograd kernels' padded tile count (unused by conv3x3.comp).
    pub tiles_p: u32,
    /// The upsampling's align_corners source steps, (in - 1) / (out - 1).
    pub up_sy: f32,
    pub up_sx: f32,
}

/// The push constants of layer `c` reading `src` (half size when upsampling) with `res_c`
/// residual channels and `tiles_p` padded Winograd tiles.
pub(crate) fn conv_push(
    c: &Conv,
    src: &super::graph::TensorDesc,
    res_c: usize,
    tiles_p: usize,
) -> ConvPush {
    let (up_sy, up_sx) = if matches!(c.input, Input::Upsampled(_)) {
        (
            upsample_scale(src.height, c.height),
            upsample_scale(src.width, c.width),
        )
    } else {
        (0.0, 0.0)
    };
    ConvPush {
        cin: c.cin as u32,
        cout: c.cout as u32,
        height: c.height as u32,
        width: c.width as u32,
        in_h: src.height as u32,
        in_w: src.width as u32,
        res_c: res_c as u32,
        tiles_p: tiles_p as u32,
        up_sy,
        up_sx,
    }
}

/// Records one conv3x3 dispatch of `c` reading `src` (the input tensor, half size when
/// upsampling) with `res_c` residual channels; bindings: input, weights (blocked), bias,
/// output, pooled output, residual.
pub(crate) fn record_conv(
    cmds: &mut Commands,
    pipeline: &ConvPipeline,
    c: &Conv,
    src: &super::graph::TensorDesc,
    res_c: usize,
    bindings: &[&Buffer; 6],
) -> Result<(), NetError> {
    let push = conv_push(c, src, res_c, 0);
    let groups = [
        c.cout as u32 / CHANNELS_PER_INVOCATION,
        (c.width as u32).div_ceil(4).div_ceil(pipeline.local[0]),
        (c.height as u32).div_ceil(2).div_ceil(pipeline.local[1]),
    ];
    cmds.dispatch(
        &pipeline.pipeline,
        bindings,
        bytemuck::bytes_of(&push),
        groups,
    )?;
    Ok(())
}
