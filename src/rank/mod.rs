//! Ranked volume images (docs/paper.md): K sub-volumes along an axis, each pooled into one image by
//! approximate rank pooling (ORVI: slices in axis order; ERVI: in ascending slice entropy) or by
//! the exact RankSVM of the paper's eq. 1-2, min-max scaled to [-1, 1] and resampled to the light
//! field's size. `ranked_images` is the Rust reference path; [`GpuRanker`] the Vulkan one.

mod exact;
mod gpu;
mod pooling;
mod slices;

pub use exact::{primal_objective, solve_gram, solve_rank_svm, SolverReport, SolverSettings};
#[cfg(test)]
pub(crate) use gpu::RankPush;
pub use gpu::{GpuRanker, RankTimings, SliceHistograms};
pub use pooling::{approximate_weights, pool, resample_bilinear, scale_to_unit_range};
pub use slices::{
    histogram_entropy, slice_entropy, slice_histogram, slice_voxel, subvolume_ranges, Axis,
    SliceStack, INV_U16_MAX,
};

use serde::Serialize;

use crate::volume::Volume;

/// Errors of ranked-volume-image computation.
#[derive(Debug, thiserror::Error)]
pub enum RankError {
    #[error("{0}")]
    Invalid(String),
}

/// The order of a sub-volume's slices before pooling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    /// Axis order (ORVI).
    Axis,
    /// Ascending Shannon entropy of the slice histogram, ties in axis order (ERVI).
    Entropy,
}

/// How the images are computed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RviSettings {
    pub axis: Axis,
    pub order: Order,
    /// Sub-volumes (images).
    pub count: usize,
    /// Output width and height.
    pub size: usize,
    /// Exact rank pooling (RankSVM) instead of the approximate weights.
    pub exact: Option<SolverSettings>,
}

impl Default for RviSettings {
    fn default() -> Self {
        RviSettings {
            axis: Axis::Z,
            order: Order::Axis,
            count: 16,
            size: 256,
            exact: None,
        }
    }
}

/// The K images and how they were made.
#[derive(Debug, Clone)]
pub struct RankedImages {
    /// K images of size x size, row-major, in [-1, 1].
    pub images: Vec<Vec<f32>>,
    pub size: usize,
    /// Slice indices (along the axis) of each sub-volume, in pooling order.
    pub orders: Vec<Vec<usize>>,
    /// Per sub-volume: the exact solver's report (exact pooling only).
    pub solver: Vec<SolverReport>,
}

/// Checks the image count against the slice count and the output size.
pub(crate) fn check_counts(s: &RviSettings, slices: usize) -> Result<(), RankError> {
    if s.count == 0 || s.count > slices {
        return Err(RankError::Invalid(format!(
            "{} sub-volumes requested but the volume has {slices} slices along {:?} (1..={slices} allowed)",
            s.count, s.axis
        )));
    }
    if s.size == 0 || s.size > 8192 {
        return Err(RankError::Invalid(format!(
            "image size {} must be 1..8192",
            s.size
        )));
    }
    Ok(())
}

/// Slices start..end in pooling order: axis order, or ascending `entropy` (indexed by slice)
/// with ties in axis order (the sort is stable).
pub(crate) fn order_slices(start: usize, end: usize, entropy: Option<&[f64]>) -> Vec<usize> {
    let mut order: Vec<usize> = (start..end).collect();
    if let Some(e) = entropy {
        order.sort_by(|&a, &b| e[a].total_cmp(&e[b]));
    }
    order
}

/// Computes the ranked volume images of `volume` on the CPU.
pub fn ranked_images(volume: &Volume, s: &RviSettings) -> Result<RankedImages, RankError> {
    let stack = SliceStack::new(volume, s.axis);
    check_counts(s, stack.len())?;
    let entropy = (s.order == Order::Entropy).then(|| {
        (0..stack.len())
            .map(|t| slice_entropy(stack.slice(t)))
            .collect::<Vec<f64>>()
    });
    let mut images = Vec::with_capacity(s.count);
    let mut orders = Vec::with_capacity(s.count);
    let mut solver = Vec::new();
    for (start, end) in subvolume_ranges(stack.len(), s.count) {
        let order = order_slices(start, end, entropy.as_deref());
        let values: Vec<Vec<f32>> = order.iter().map(|&t| stack.slice_values(t)).collect();
        let slices: Vec<&[f32]> = values.iter().map(|v| v.as_slice()).collect();
        let weights = match &s.exact {
            None => approximate_weights(slices.len()),
            Some(settings) => {
                let (w, report) = solve_rank_svm(&slices, settings)?;
                solver.push(report);
                w
            }
        };
        let pooled = pool(&slices, &weights);
        images.push(resample_bilinear(
            &scale_to_unit_range(&pooled),
            stack.width,
            stack.height,
            s.size,
            s.size,
        ));
        orders.push(order);
    }
    Ok(RankedImages {
        images,
        size: s.size,
        orders,
        solver,
    })
}
