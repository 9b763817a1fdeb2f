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

/// A view's error at its probes. The view's pixels fall in two parts: those ray cast by the
/// bound (known exactly) and the rest, of which the probes there are a sample. The mean squared
/// error is estimated from that sample, scaled by the share of the view it stands for; its upper
/// confidence bound adds `z` standard errors of the sample mean.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ProbeError {
    pub probes: usize,
    /// Estimated mean of the per-channel squared errors over the view.
    pub mse: f64,
    /// Root of `mse`.
    pub rms: f64,
    /// The largest per-channel error at a probe.
    pub max: f64,
    /// PSNR from `mse` (100 dB when every probe is exact, as `eval` counts identical views).
    pub psnr_db: f64,
    /// The upper confidence bound of the mean squared error, and the PSNR from it.
    pub mse_high: f64,
    pub psnr_low_db: f64,
}

/// Running sums of the probes that sample a view's pixels not ray cast, each weighted by the
/// pixels it stands for: `weight` sums the weights, `sum` the weighted squared errors (the
/// estimated sum over those pixels), `sum_sq` their squares.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SampleSums {
    pub n: usize,
    pub weight: f64,
    pub sum: f64,
    pub sum_sq: f64,
}

impl SampleSums {
    /// A probe of `squared` error standing for `weight` pixels.
    pub fn add(&mut self, weight: f64, squared: f64) {
        self.n += 1;
        self.weight += weight;
        self.sum += weight * squared;
        self.sum_sq += (weight * squared) * (weight * squared);
    }

    pub fn add_all(&mut self, other: &SampleSums) {
        self.n += other.n;
        self.weight += other.weight;
        self.sum += other.sum;
        self.sum_sq += other.sum_sq;
    }

    pub fn remove(&mut self, other: &SampleSums) {
        self.n -= other.n;
        self.weight -= other.weight;
        self.sum -= other.sum;
        self.sum_sq -= other.sum_sq;
    }

    /// (estimate, upper confidence bound) of the view's mean squared error, when these probes
    /// sample `share` of its pixels and the rest are exact. The estimate is the weighted mean;
    /// its standard error treats the n terms `n * weight * squared / total weight` (whose mean
    /// it is) as independent, which with equal weights is the plain sample's.
    pub fn mse(&self, share: f64, z: f64) -> (f64, f64) {
        if self.n == 0 || self.weight <= 0.0 {
            return (0.0, 0.0);
        }
        let n = self.n as f64;
        let mean = self.sum / self.weight;
        let scale = n / self.weight;
        let var = if self.n > 1 {
            ((self.sum_sq * scale * scale - n * mean * mean) / (n - 1.0)).max(0.0)
        } else {
            0.0
        };
        let high = mean + z * (var / n).sqrt();
        (share * mean / 3.0, share * high / 3.0)
    }
}

impl ProbeError {
    /// The error of a view whose probes not in ray-cast pixels have errors `samples`, those
    /// probes sampling `share` of its pixels; `all_probes` counts every probe, `max` is the
    /// largest error at any.
    pub fn of(samples: &SampleSums, share: f64, z: f64, all_probes: usize, max: f64) -> Self {
        let (mse, mse_high) = samples.mse(share, z);
        ProbeError {
            probes: all_probes,
            mse,
            rms: mse.sqrt(),
            max,
            psnr_db: psnr_of_mse(mse),
            mse_high,
            psnr_low_db: psnr_of_mse(mse_high),
        }
    }

    /// A view's error from all its probes (each with the pixels it stands for), nothing ray
    /// cast.
    pub fn of_samples(samples: impl IntoIterator<Item = (f64, ProbeSample)>, z: f64) -> Self {
        let mut sums = SampleSums::default();
        let mut max = 0.0f64;
        for (weight, s) in samples {
            sums.add(weight, s.squared);
            max = max.max(s.max);
        }
        Self::of(&sums, 1.0, z, sums.n, max)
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
