//! The LFSN networks: the graph, weights, the device's tuning, the direct and Winograd
//! convolutions on Vulkan, the executor, and the bit-exact Rust reference.

mod activity;
mod conv_gpu;
mod f16;
mod gpu;
mod graph;
mod io;
mod precision;
mod probe;
mod reference;
mod timing_probes;
mod tuning;
mod weights;
mod winograd;
mod winograd_gpu;

pub use activity::OutputActivity;
pub use conv_gpu::ConvPush;
pub(crate) use conv_gpu::{record_conv, ConvPipelines, Variant as ConvVariant};
pub use f16::{F16Model, Rounding, F16_MAX};
#[cfg(test)]
pub(crate) use gpu::NormalisePush;
pub use gpu::{plan, GpuNet, KernelTiming};
pub use graph::{
    Conv, Graph, Input, Model, TensorDesc, TensorId, CORNER_CHANNELS, DECODER_CHANNELS,
    ENCODER_CHANNELS, OUTPUT_CHANNELS,
};
pub use io::{finish_views, inverse_std, normalise_corners, prepare_corners};
pub use precision::Precision;
pub use probe::probe_f16;
#[cfg(test)]
pub(crate) use probe::F16ProbePush;
pub use reference::{
    conv as reference_conv, forward as reference_forward,
    forward_planned as reference_forward_planned, upsample, upsample_scale, upsample_source,
    Storage,
};
#[cfg(test)]
pub(crate) use timing_probes::FmaPush;
pub use timing_probes::{fastest_precision, fma_ceiling_gflops};
pub use tuning::{Tuning, WINOGRAD_MIN_TILES, WINOGRAD_TILES};
pub use weights::{expected_shapes, WeightType, Weights};
pub use winograd::{
    choose as winograd_choose, conv as winograd_conv, extra_bytes as winograd_extra_bytes,
    suits as winograd_suits, transform_weights as winograd_weights, Algo, Tile,
};

/// Errors of the network stage.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// A weights file that cannot be used: names the file and the problem.
    #[error("weights {path}: {message}")]
    Weights { path: String, message: String },
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}
