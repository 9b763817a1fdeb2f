//! A view's error as its probes see it, on the scale of `eval`'s metrics: R, G and B of the
//! premultiplied colour (over black), in 8-bit units.

use serde::Serialize;

/// One probe's error: the squared errors of R, G and B summed, and the largest of the three.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeSample {
    pub squared: f64,
    pub max: f64,
}

impl ProbeSample {
    /// The error of the synthesised pixel `synth` against the ray-cast `truth`.
    pub fn of(synth: [f32; 4], truth: [f32; 4]) -> Self {
        let e = [0, 1, 2].map(|c| (f64::from(synth[c]) - f64::from(truth[c])).abs() * 255.0);
        ProbeSample {
            squared: e.iter().map(|v| v * v).sum(),
            max: e[0].max(e[1]).max(e[2]),
        }
    }
}

/// Statistics of a set of probes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ProbeError {
    pub probes: usize,
    /// Mean of the per-channel squared errors.
    pub mse: f64,
    /// Root of `mse`.
    pub rms: f64,
    /// The largest per-channel error.
    pub max: f64,
    /// PSNR from `mse` (100 dB when every probe is exact, as `eval` counts identical views).
    pub psnr_db: f64,
}

impl ProbeError {
    pub fn of(samples: impl IntoIterator<Item = ProbeSample>) -> Self {
        let (mut n, mut sum, mut max) = (0usize, 0.0f64, 0.0f64);
        for s in samples {
            n += 1;
            sum += s.squared;
            max = max.max(s.max);
        }
        let mse = if n == 0 { 0.0 } else { sum / (3 * n) as f64 };
        ProbeError {
            probes: n,
            mse,
            rms: mse.sqrt(),
            max,
            psnr_db: psnr_of_mse(mse),
        }
    }
}

/// PSNR of a mean squared error on the 0-255 scale, counting an exact match at 100 dB.
pub fn psnr_of_mse(mse: f64) -> f64 {
    if mse <= 0.0 {
        100.0
    } else {
        (10.0 * (255.0f64 * 255.0 / mse).log10()).min(100.0)
    }
}
