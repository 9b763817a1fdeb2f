//! The network's input and output as images: the 4 corner views in, normalised per RGBA
//! channel; the 32 synthesised views out, de-normalised. Host code shared by both backends.

use super::graph::{CORNER_CHANNELS, OUTPUT_CHANNELS};
use super::weights::Weights;

/// 1 / std per RGBA channel: the input is normalised by multiplying with it, on the host and on
/// the device alike (kernels/normalise.comp), so both give the same bits.
pub fn inverse_std(weights: &Weights) -> [f32; 4] {
    weights.norm_std.map(|s| 1.0 / s)
}

/// The corner input [16, H, W]: channel 4v + c is (corner v's channel c - mean[c]) * (1 /
/// std[c]); `corners` holds the 4 views (H x W RGBA each, row-major).
pub fn prepare_corners(corners: &[&[[f32; 4]]], weights: &Weights, pixels: usize) -> Vec<f32> {
    normalise_corners(corners, (weights.norm_mean, weights.norm_std), pixels)
}

/// `prepare_corners` with the normalisation (mean, std) given directly (training).
pub fn normalise_corners(
    corners: &[&[[f32; 4]]],
    norm: ([f32; 4], [f32; 4]),
    pixels: usize,
) -> Vec<f32> {
    let (mean, std) = norm;
    let inv_std = std.map(|s| 1.0 / s);
    let mut out = vec![0.0f32; CORNER_CHANNELS * pixels];
    for (v, view) in corners.iter().enumerate() {
        for (i, px) in view.iter().enumerate().take(pixels) {
            for c in 0..4 {
                out[(4 * v + c) * pixels + i] = (px[c] - mean[c]) * inv_std[c];
            }
        }
    }
    out
}

/// The 32 synthesised views (H x W RGBA each) from the raw output [128, H, W]: y * std + mean,
/// clamped to [0, 1], the range of light a view holds (premultiplied RGBA): the shift sits a
/// deviation below black (src/train/data.rs), so a background output just under 1 would
/// otherwise be a slightly negative colour that no display shows and every metric counts.
pub fn finish_views(output: &[f32], weights: &Weights, pixels: usize) -> Vec<Vec<[f32; 4]>> {
    (0..OUTPUT_CHANNELS / 4)
        .map(|v| {
            (0..pixels)
                .map(|i| {
                    [0, 1, 2, 3].map(|c| {
                        (output[(4 * v + c) * pixels + i] * weights.norm_std[c]
                            + weights.norm_mean[c])
                            .clamp(0.0, 1.0)
                    })
                })
                .collect()
        })
        .collect()
}
