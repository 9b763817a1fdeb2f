//! SSIM on Vulkan (kernels/ssim.comp) and its f32 twin, which follows the kernel's order; the
//! map values differ only by the division Vulkan does not fix exactly. The f64 `ssim` of
//! metrics.rs is the reference both are held to.

use std::sync::Arc;

use super::metrics::{gaussian, SSIM_WINDOW};
use crate::gpu::{
    read_buffer, upload_buffer, Buffer, BufferUsage, Commands, ComputePipeline, Device, GpuError,
    PipelineDesc, Timeline,
};
use crate::kernels::Kernel;

/// The push constants of kernels/ssim.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct SsimPush {
    pub width: u32,
    pub height: u32,
    pub c1: f32,
    pub c2: f32,
    /// The normalised Gaussian window.
    pub g: [f32; SSIM_WINDOW],
}

fn constants() -> (f32, f32, [f32; SSIM_WINDOW]) {
    (
        (0.01f64 * 255.0).powi(2) as f32,
        (0.03f64 * 255.0).powi(2) as f32,
        gaussian().map(|v| v as f32),
    )
}

/// The SSIM map [3][h - 10][w - 10] in the kernel's order, on the CPU.
pub fn ssim_map_f32(a: &[[f32; 4]], b: &[[f32; 4]], w: usize, h: usize) -> Vec<f32> {
    let (c1, c2, g) = constants();
    let (ow, oh) = (w + 1 - SSIM_WINDOW, h + 1 - SSIM_WINDOW);
    let mut out = vec![0.0f32; 3 * ow * oh];
    for c in 0..3 {
        for y0 in 0..oh {
            for x0 in 0..ow {
                let (mut mx, mut my, mut mxx, mut myy, mut mxy) = (0.0f32, 0.0, 0.0, 0.0, 0.0);
                for (j, wj) in g.iter().enumerate() {
                    let (mut rx, mut ry, mut rxx, mut ryy, mut rxy) = (0.0f32, 0.0, 0.0, 0.0, 0.0);
                    for (i, wi) in g.iter().enumerate() {
                        let p = (y0 + j) * w + x0 + i;
                        let (x, y) = (a[p][c] * 255.0, b[p][c] * 255.0);
                        rx += wi * x;
                        ry += wi * y;
                        rxx += wi * (x * x);
                        ryy += wi * (y * y);
                        rxy += wi * (x * y);
                    }
                    mx += wj * rx;
                    my += wj * ry;
                    mxx += wj * rxx;
                    myy += wj * ryy;
                    mxy += wj * rxy;
                }
                let vx = mxx - mx * mx;
                let vy = myy - my * my;
                let cov = mxy - mx * my;
                let num = (2.0 * mx * my + c1) * (2.0 * cov + c2);
                let den = (mx * mx + my * my + c1) * (vx + vy + c2);
                out[(c * oh + y0) * ow + x0] = num / den;
            }
        }
    }
    out
}

/// The mean of a map, per channel then over the three (f64).
pub fn map_mean(map: &[f32]) -> f64 {
    let per = map.len() / 3;
    (0..3)
        .map(|c| {
            map[c * per..(c + 1) * per]
                .iter()
                .map(|&v| f64::from(v))
                .sum::<f64>()
                / per as f64
        })
        .sum::<f64>()
        / 3.0
}

/// The SSIM kernel bound to a device (one command buffer, reused for every map).
pub struct GpuSsim {
    commands: Commands,
    timeline: Timeline,
    device: Arc<Device>,
    pipeline: ComputePipeline,
}

impl GpuSsim {
    pub fn new(device: &Arc<Device>) -> Result<Self, GpuError> {
        let pipeline = ComputePipeline::new(
            device,
            &PipelineDesc {
                kernel: Kernel::Ssim,
                bindings: 3,
                texels: vec![],
                spec: vec![],
            },
        )?;
        Ok(GpuSsim {
            commands: Commands::new(device)?,
            timeline: Timeline::new(device)?,
            device: device.clone(),
            pipeline,
        })
    }

    /// The SSIM map of two w x h images (None below the window size).
    pub fn map(
        &mut self,
        a: &[[f32; 4]],
        b: &[[f32; 4]],
        w: usize,
        h: usize,
    ) -> Result<Option<Vec<f32>>, GpuError> {
        if w < SSIM_WINDOW || h < SSIM_WINDOW || a.len() != w * h || b.len() != w * h {
            return Ok(None);
        }
        let (ow, oh) = (w + 1 - SSIM_WINDOW, h + 1 - SSIM_WINDOW);
        let ba = upload_buffer(&self.device, "ssim a", bytemuck::cast_slice(a))?;
        let bb = upload_buffer(&self.device, "ssim b", bytemuck::cast_slice(b))?;
        let out = Buffer::new(
            &self.device,
            "ssim map",
            (3 * ow * oh * 4) as u64,
            BufferUsage::Storage,
        )?;
        let (c1, c2, g) = constants();
        let push = SsimPush {
            width: w as u32,
            height: h as u32,
            c1,
            c2,
            g,
        };
        self.commands.begin()?.dispatch(
            &self.pipeline,
            &[&ba, &bb, &out],
            bytemuck::bytes_of(&push),
            [(ow as u32).div_ceil(8), (oh as u32).div_ceil(8), 3],
        )?;
        self.commands.submit_and_wait(&mut self.timeline)?;
        let bytes = read_buffer(&self.device, &out)?;
        Ok(Some(
            bytemuck::cast_slice::<u8, f32>(&bytes)[..3 * ow * oh].to_vec(),
        ))
    }
}
