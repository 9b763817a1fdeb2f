//! Rendering: the camera rig, transfer functions, and the empty-space-skipping ray caster with
//! its Vulkan driver and its Rust reference twin.

mod displays;
mod illumination;
mod illumination_gpu;
mod layers;
mod march;
mod raycast_gpu;
mod raycast_ref;
mod raycaster;
mod rig;
mod rig_spec;
mod sampling;
mod screen_rect;
mod tf;
mod tf_import;

pub use displays::{display, Display, DISPLAYS};
pub use illumination::{IllumGrid, IllumParams};
pub use layers::{LayerPlanes, LayerTermination, OccupiedBox, MAX_LAYERS};
pub use march::{
    ClipPlane, GlobalIllumination, Isosurface, MarchSettings, RaycastParams, Shading, ViewParams,
    VolumeShape, ISO_BISECTIONS, ITERATION_BUDGET, MAX_CLIP_PLANES,
};
#[cfg(test)]
pub(crate) use raycast_gpu::RaycastPush;
pub use raycast_gpu::{GpuRaycaster, GpuTimings, RayPixel, VolumeMemory};
pub use raycast_ref::{render_pixels, render_view, RefFrame, SEED_NONE};
pub use raycaster::{Backend, Raycaster, RenderTimings, Seeds};
pub use rig::{
    inner_views, Basis, Camera, ParallaxLimits, Rig, CORNERS, GRID, MAX_RIG_VIEWS, VIEWS,
};
pub use rig_spec::{RigSpec, Size};
pub use tf::{table_scale, ControlPoint, TransferFunction, PRESETS, TABLE_LEN};
pub use tf_import::{volume_presets, TfPoints, TfUnits};

/// Errors of rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    #[error(transparent)]
    Volume(#[from] crate::volume::VolumeError),
}

/// Room for `pixels` RGBA pixels, or an error that says how much was asked for: a huge request
/// (views x width x height from a small scene file) fails cleanly instead of aborting.
pub(crate) fn pixel_buffer(pixels: usize) -> Result<Vec<[f32; 4]>, RenderError> {
    let mut v = Vec::new();
    v.try_reserve_exact(pixels).map_err(|_| {
        RenderError::Invalid(format!(
            "cannot hold {pixels} pixels ({} bytes) of rendered views in memory: use fewer views or a smaller size",
            pixels as u128 * 16
        ))
    })?;
    Ok(v)
}
