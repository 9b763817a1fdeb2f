//! Quilts composed on the device (`kernels/quilt.comp`, whose twin is `Quilt::fill`): views a
//! kernel left on the device go into a quilt buffer (a host's exported memory) without a trip
//! through host memory.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use super::Quilt;
use crate::gpu::{
    upload_buffer, Buffer, Commands, ComputePipeline, Device, GpuError, PipelineDesc, TexelFormat,
    Timeline,
};
use crate::kernels::Kernel;

/// The push constants of kernels/quilt.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct QuiltPush {
    tile_width: u32,
    tile_height: u32,
    columns: u32,
    rows: u32,
}

/// The quilt kernel with its command buffer and the last quilt's view order on the device.
pub struct QuiltCompositor {
    /// First, so it is dropped first: its Drop waits for the queue before the buffers go.
    commands: Commands,
    device: Arc<Device>,
    pipeline: ComputePipeline,
    timeline: Timeline,
    order: Option<(Vec<usize>, Buffer)>,
}

impl QuiltCompositor {
    pub fn new(device: &Arc<Device>) -> Result<Self, GpuError> {
        let pipeline = ComputePipeline::new(
            device,
            &PipelineDesc {
                kernel: Kernel::Quilt,
                bindings: 3,
                texels: vec![(0, TexelFormat::Rgba32F), (1, TexelFormat::R32Ui)],
                spec: vec![],
            },
        )?;
        Ok(QuiltCompositor {
            commands: Commands::new(device)?,
            device: device.clone(),
            pipeline,
            timeline: Timeline::new(device)?,
            order: None,
        })
    }

    /// Whether the kernel composes `quilt`: its width must be a multiple of 4 pixels (the
    /// kernel stores 4 pixels at a time).
    pub fn takes(quilt: &Quilt) -> bool {
        quilt.size()[0] % 4 == 0
    }

    /// Writes `quilt` into `out` (RGBA8, top image row first, `quilt.bytes()` bytes at its
    /// start) from `views` ([view][y][x] premultiplied RGBA f32, every view of the quilt's
    /// rig, as `Quilt::fill` takes them), and waits for it.
    pub fn compose(&mut self, quilt: &Quilt, views: &Buffer, out: &Buffer) -> Result<(), GpuError> {
        if !Self::takes(quilt) {
            return Err(GpuError::Unsupported(format!(
                "a quilt {} pixels wide: the device composes quilts whose width is a multiple of 4",
                quilt.size()[0]
            )));
        }
        let tile = u64::from(quilt.tile_width) * u64::from(quilt.tile_height);
        let need = quilt.view_order.len() as u64 * tile * 16;
        if views.size() < need {
            return Err(GpuError::Limit(format!(
                "the views hold {} bytes; the quilt's {} views of {}x{} need {need}",
                views.size(),
                quilt.view_order.len(),
                quilt.tile_width,
                quilt.tile_height
            )));
        }
        if out.size() < quilt.bytes() as u64 {
            return Err(GpuError::Limit(format!(
                "the quilt buffer holds {} bytes; the quilt needs {}",
                out.size(),
                quilt.bytes()
            )));
        }
        if self
            .order
            .as_ref()
            .is_none_or(|(o, _)| *o != quilt.view_order)
        {
            let words: Vec<u32> = quilt.view_order.iter().map(|&v| v as u32).collect();
            let buffer = upload_buffer(
                &self.device,
                "quilt view order",
                bytemuck::cast_slice(&words),
            )?;
            self.order = Some((quilt.view_order.clone(), buffer));
        }
        let order = &self.order.as_ref().expect("set above").1;
        let push = QuiltPush {
            tile_width: quilt.tile_width,
            tile_height: quilt.tile_height,
            columns: quilt.columns,
            rows: quilt.rows,
        };
        let [w, h] = quilt.size();
        self.commands.begin()?.dispatch(
            &self.pipeline,
            &[views, order, out],
            bytemuck::bytes_of(&push),
            [(w / 4).div_ceil(8), h.div_ceil(8), 1],
        )?;
        self.commands.submit_and_wait(&mut self.timeline)
    }
}
