//! SSIM after Wang et al. 2004 (Gaussian window 11, sigma 1.5, K1 0.01, K2 0.03, L 255; the
//! map over the positions where the window fits, averaged, then over the R, G and B channels),
//! PSNR and MSE, all on the 0–255 scale of the RGB channels (premultiplied colour, i.e. over
//! black). f64 throughout.

use serde::Serialize;

use crate::render::GRID;

/// Side of the SSIM window.
pub const SSIM_WINDOW: usize = 11;
const SIGMA: f64 = 1.5;

/// The metrics of one view against its ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ViewMetrics {
    pub ssim: f64,
    pub psnr_db: f64,
    pub mse: f64,
}

impl ViewMetrics {
    pub fn of(a: &[[f32; 4]], b: &[[f32; 4]], width: usize, height: usize) -> Option<Self> {
        Some(ViewMetrics {
            ssim: ssim(a, b, width, height)?,
            psnr_db: psnr(a, b),
            mse: mse(a, b),
        })
    }
}

/// Running sums of view metrics, for means over views and light fields. Identical views
/// (infinite PSNR) count at 100 dB.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct MetricSums {
    pub ssim: f64,
    pub psnr_db: f64,
    pub mse: f64,
    pub n: usize,
}

impl MetricSums {
    pub fn add(&mut self, m: ViewMetrics) {
        self.ssim += m.ssim;
        self.psnr_db += m.psnr_db.min(100.0);
        self.mse += m.mse;
        self.n += 1;
    }

    /// The means (zeros when nothing was added).
    pub fn mean(&self) -> ViewMetrics {
        let n = self.n.max(1) as f64;
        ViewMetrics {
            ssim: self.ssim / n,
            psnr_db: self.psnr_db / n,
            mse: self.mse / n,
        }
    }
}

fn channel(img: &[[f32; 4]], c: usize) -> Vec<f64> {
    img.iter().map(|p| f64::from(p[c]) * 255.0).collect()
}

/// Mean squared error of R, G and B on the 0–255 scale.
pub fn mse(a: &[[f32; 4]], b: &[[f32; 4]]) -> f64 {
    let n = (a.len() * 3) as f64;
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            (0..3)
                .map(|c| (f64::from(p[c] - q[c]) * 255.0).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        / n
}

/// PSNR in dB (infinite for identical images).
pub fn psnr(a: &[[f32; 4]], b: &[[f32; 4]]) -> f64 {
    let m = mse(a, b);
    if m == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / m).log10()
    }
}

pub(crate) fn gaussian() -> [f64; SSIM_WINDOW] {
    let r = (SSIM_WINDOW / 2) as f64;
    let mut g = [0.0; SSIM_WINDOW];
    for (i, v) in g.iter_mut().enumerate() {
        let d = i as f64 - r;
        *v = (-d * d / (2.0 * SIGMA * SIGMA)).exp();
    }
    let s: f64 = g.iter().sum();
    g.map(|v| v / s)
}

/// Separable Gaussian filter over the valid region: (w - 10) x (h - 10).
fn filter(x: &[f64], w: usize, h: usize, g: &[f64; SSIM_WINDOW]) -> Vec<f64> {
    let (ow, oh) = (w - SSIM_WINDOW + 1, h - SSIM_WINDOW + 1);
    let mut rows = vec![0.0; ow * h];
    for y in 0..h {
        for x0 in 0..ow {
            rows[y * ow + x0] = (0..SSIM_WINDOW).map(|k| g[k] * x[y * w + x0 + k]).sum();
        }
    }
    let mut out = vec![0.0; ow * oh];
    for y0 in 0..oh {
        for x0 in 0..ow {
            out[y0 * ow + x0] = (0..SSIM_WINDOW)
                .map(|k| g[k] * rows[(y0 + k) * ow + x0])
                .sum();
        }
    }
    out
}

/// Mean SSIM over R, G and B; None for images smaller than the window.
pub fn ssim(a: &[[f32; 4]], b: &[[f32; 4]], w: usize, h: usize) -> Option<f64> {
    if w < SSIM_WINDOW || h < SSIM_WINDOW || a.len() != w * h || b.len() != w * h {
        return None;
    }
    let g = gaussian();
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let mut total = 0.0;
    for c in 0..3 {
        let (x, y) = (channel(a, c), channel(b, c));
        let xx: Vec<f64> = x.iter().map(|v| v * v).collect();
        let yy: Vec<f64> = y.iter().map(|v| v * v).collect();
        let xy: Vec<f64> = x.iter().zip(&y).map(|(p, q)| p * q).collect();
        let (mx, my) = (filter(&x, w, h, &g), filter(&y, w, h, &g));
        let (sxx, syy, sxy) = (
            filter(&xx, w, h, &g),
            filter(&yy, w, h, &g),
            filter(&xy, w, h, &g),
        );
        let map: f64 = (0..mx.len())
            .map(|i| {
                let (ux, uy) = (mx[i], my[i]);
                let vx = sxx[i] - ux * ux;
                let vy = syy[i] - uy * uy;
                let cov = sxy[i] - ux * uy;
                ((2.0 * ux * uy + c1) * (2.0 * cov + c2))
                    / ((ux * ux + uy * uy + c1) * (vx + vy + c2))
            })
            .sum();
        total += map / mx.len() as f64;
    }
    Some(total / 3.0)
}

/// View `index` (row-major in the 6 x 6 grid) blended bilinearly from the 4 corners
/// (views 0, 5, 30, 35) by its grid position.
pub fn bilinear_view(corners: [&[[f32; 4]]; 4], index: usize) -> Vec<[f32; 4]> {
    let (r, c) = (index / GRID, index % GRID);
    let u = c as f32 / (GRID - 1) as f32;
    let v = r as f32 / (GRID - 1) as f32;
    let w = [(1.0 - u) * (1.0 - v), u * (1.0 - v), (1.0 - u) * v, u * v];
    (0..corners[0].len())
        .map(|i| {
            [0, 1, 2, 3].map(|ch| {
                w[0] * corners[0][i][ch]
                    + w[1] * corners[1][i][ch]
                    + w[2] * corners[2][i][ch]
                    + w[3] * corners[3][i][ch]
            })
        })
        .collect()
}
