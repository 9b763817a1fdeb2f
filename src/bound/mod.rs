//! Error-bounded light fields: probe rays ray cast a stratified sample of every synthesised
//! view's pixels exactly, estimate the view's error from them, and where the estimate breaks the
//! user's bound the tiles (or the whole view) are ray cast and replace the synthesised pixels.
//! It works for any synthesis method; what it guarantees and what not is in `docs/bound.md`.

mod apply;
mod estimate;
mod probes;
mod select;

pub use apply::{bound_views, BoundReport, BoundSettings, BoundTimings, Rerendered, ViewReport};
pub use estimate::{psnr_of_mse, ProbeError, ProbeSample, SampleSums};
pub use probes::{
    edge_probes, probe_pixels, view_probes, ProbePattern, ViewProbes, EDGE_GRADIENT,
    MAX_PROBE_BLOCK,
};
pub use select::{select_tiles, tile_of, ErrorBound, Selection, SelectionRules, TileGrid};

/// Errors of bounding a light field.
#[derive(Debug, thiserror::Error)]
pub enum BoundError {
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
}
