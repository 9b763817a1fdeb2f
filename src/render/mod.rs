//! Rendering: the camera rig, transfer functions, and the empty-space-skipping ray caster with
//! its Vulkan driver and its Rust reference twin.

mod illumination;
mod illumination_gpu;
mod march;
mod raycast_gpu;
mod raycast_ref;
mod raycaster;
mod rig;
mod sampling;
mod staging;
mod tf;

pub use illumination::{IllumGrid, IllumParams};
pub use march::{
    ClipPlane, GlobalIllumination, Isosurface, MarchSettings, RaycastParams, Shading, ViewParams,
    VolumeShape, ISO_BISECTIONS, ITERATION_BUDGET, MAX_CLIP_PLANES,
};
pub use raycast_gpu::{GpuRaycaster, GpuTimings};
pub use raycast_ref::{render_view, RefFrame};
pub use raycaster::{Backend, Raycaster, RenderTimings};
pub use rig::{Basis, Camera, Rig, CORNERS, GRID, VIEWS};
pub use tf::{table_scale, ControlPoint, TransferFunction, PRESETS, TABLE_LEN};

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
