//! Layered synthesis: the source views are ray cast in depth layers (slabs parallel to the image
//! plane, even in inverse depth), and every other view is composited front to back from those
//! layers, each shifted by its own parallax. Unlike one disparity per pixel, this holds for
//! translucent pixels that mix many depths: each slab moves on its own.
//!
//! `sources` says which views are ray cast (grid views or a widened centre camera), `taps` holds
//! the geometry (where a layer lands in a target, how sources are weighted),
//! `reproject_ref` the Rust twin of `kernels/reproject.comp`, `tiles` the twin of
//! `kernels/layer_tiles.comp` (which tiles hold anything), `reproject_gpu` their driver, and
//! `synthesis` the whole light field from a ray caster.

mod reproject_gpu;
mod reproject_ref;
mod sources;
mod synthesis;
mod taps;
mod tiles;

#[cfg(test)]
pub(crate) use reproject_gpu::{FrontPush, RangesPush, ReprojectPush, TilePush};
pub use reproject_gpu::{GpuReprojector, ReprojectTimings};
pub use reproject_ref::{reproject, reproject_pixel, reproject_seeded, Visibility, MIN_SEEN};
pub use sources::{rig_offset, SourceLayout, SourceSet};
pub use synthesis::{
    check_refinement, check_refinement_floor, BlendChoice, LayeredInfo, LayeredSettings,
    LayeredSynth, LayeredTimings, LayeredViews, Refinement, DEFAULT_REFINE_FLOOR,
};
pub use taps::{
    catmull_rom, source_weights, Blend, Interpolation, Reprojection, Tap, FALLBACK_WEIGHT,
};
pub use tiles::{
    block_reads_nothing, layer_front_alpha, layer_ranges, layer_ranges_len, layer_tile_flags,
    tile_counts, tile_margins, TILE,
};

/// Errors of layered synthesis.
#[derive(Debug, thiserror::Error)]
pub enum LayeredError {
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}
