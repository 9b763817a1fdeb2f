//! Image metrics (SSIM, PSNR, MSE on the 0–255 scale), the trivial baseline of blending the
//! 4 corners bilinearly by grid position, and the calibration of probe-ray error estimates.

mod calibration;
mod metrics;
mod ssim_gpu;

pub use calibration::{calibrate, max_error, pearson, CalibrationPoint, CalibrationStats};
pub use metrics::{bilinear_view, mse, psnr, ssim, MetricSums, ViewMetrics, SSIM_WINDOW};
#[cfg(test)]
pub(crate) use ssim_gpu::SsimPush;
pub use ssim_gpu::{map_mean, ssim_map_f32, GpuSsim};
