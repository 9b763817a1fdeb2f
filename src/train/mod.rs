//! Training the LFSN networks on the engine's kernels: the step as a plan of ops
//! (forward with the ReLU outputs kept, L1 loss on the 32 synthesised views, backward of every
//! op), run on Vulkan (`GpuTrainer`) with a bit-exact Rust twin (`reference`), Adamax on f32
//! master weights, and the loop over a data set with checkpoints, evaluation and a curve.

pub mod checkpoint;
mod curve;
mod data;
mod gpu;
mod plan;
pub mod reference;
mod run;

pub use curve::CurveRow;
pub use data::{sample_of, TrainingData};
pub use gpu::{GpuTrainer, Sample, StepTimes, TrainState};
#[cfg(test)]
pub(crate) use gpu::{OpsPush, OptimPush, WgradPush};
pub use plan::{
    plan, relu_slot, wgrad_tiling, Op, ParamLayout, Slot, WgradTiling, WGRAD_BY_CHANNEL_PIXELS,
    WGRAD_GROUP_LANES,
};
pub use run::{beside, evaluate, train, Progress, TrainConfig, TrainReport};

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Net(#[from] crate::net::NetError),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}

/// Adamax's settings (the paper's: lr 0.002, betas 0.9 and 0.999), with an optional linear
/// warm-up of the learning rate over the first `warmup` updates (0: none, the paper's).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Adamax {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub warmup: u64,
}

impl Default for Adamax {
    fn default() -> Self {
        Adamax {
            lr: 0.002,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            warmup: 0,
        }
    }
}

impl Adamax {
    /// lr * min(1, t / warmup) / (1 - beta1^t), the bias-corrected step of update t (from 1),
    /// computed in f64.
    ///
    /// Why the warm-up: Adamax moves every weight by about lr per update whatever its gradient,
    /// so a 3x3 convolution over 1152 inputs shifts each pre-activation by ~2 per update. While
    /// the first updates' gradients all point one way, that drives output channels of the last
    /// convolution below zero at every pixel, where their ReLU passes no gradient again. On 51
    /// mni-head light fields at 64 x 64 (LFSN-Direct, seed 1), 38 of the 128 output channels were
    /// dead after 26 updates; after 130, 19 without warm-up and 12 with 100 updates of it.
    pub fn corrected_lr(&self, t: u64) -> f32 {
        let b1 = f64::from(self.beta1);
        let ramp = if self.warmup == 0 {
            1.0
        } else {
            (t as f64 / self.warmup as f64).min(1.0)
        };
        (f64::from(self.lr) * ramp / (1.0 - b1.powi(t.min(i32::MAX as u64) as i32))) as f32
    }
}
