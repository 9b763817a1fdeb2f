//! How well probe rays estimate a synthesised view's error: per view, the probes' estimate
//! beside the true error over all pixels, and per method and probe density the correlation
//! and the miss rate (views that break a PSNR floor in truth but pass it at their probes).

use serde::Serialize;

/// One synthesised view: its true error and its probes' estimate at one probe density.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationPoint {
    pub method: String,
    pub light_field: usize,
    pub view: usize,
    /// Probe block (one probe per block x block pixels).
    pub block: u32,
    pub true_psnr_db: f64,
    /// Largest per-channel error over all pixels, 8-bit units.
    pub true_max: f64,
    pub probe_psnr_db: f64,
    pub probe_max: f64,
}

/// The agreement of estimate and truth over the views of one method at one probe density.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationStats {
    pub method: String,
    pub block: u32,
    pub views: usize,
    /// Pearson correlation of the probes' PSNR with the true PSNR (both capped at 100 dB).
    pub psnr_correlation: f64,
    /// Mean and largest of |probe PSNR - true PSNR|, dB.
    pub mean_abs_db: f64,
    pub max_abs_db: f64,
    /// Pearson correlation of the probes' largest error with the true largest error.
    pub max_error_correlation: f64,
    /// The PSNR floor the rates are counted at.
    pub floor_db: f64,
    /// Views below the floor in truth.
    pub failing: usize,
    /// Of those, views whose probes pass the floor.
    pub missed: usize,
    /// missed / failing (0 when none fails).
    pub miss_rate: f64,
    /// Views that meet the floor in truth but whose probes break it (ray cast for nothing).
    pub false_alarms: usize,
}

/// Pearson correlation (0 when either side is constant).
pub fn pearson(xs: &[f64], ys: &[f64]) -> f64 {
    let n = xs.len().min(ys.len()) as f64;
    if n < 2.0 {
        return 0.0;
    }
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in xs.iter().zip(ys) {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
    }
    if sxx == 0.0 || syy == 0.0 {
        0.0
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

/// The statistics of `points` per (method, block), in order of first appearance.
pub fn calibrate(points: &[CalibrationPoint], floor_db: f64) -> Vec<CalibrationStats> {
    let mut keys: Vec<(String, u32)> = Vec::new();
    for p in points {
        if !keys.iter().any(|(m, b)| *m == p.method && *b == p.block) {
            keys.push((p.method.clone(), p.block));
        }
    }
    keys.into_iter()
        .map(|(method, block)| {
            let set: Vec<&CalibrationPoint> = points
                .iter()
                .filter(|p| p.method == method && p.block == block)
                .collect();
            let cap = |v: f64| v.min(100.0);
            let t: Vec<f64> = set.iter().map(|p| cap(p.true_psnr_db)).collect();
            let e: Vec<f64> = set.iter().map(|p| cap(p.probe_psnr_db)).collect();
            let tm: Vec<f64> = set.iter().map(|p| p.true_max).collect();
            let em: Vec<f64> = set.iter().map(|p| p.probe_max).collect();
            let abs: Vec<f64> = t.iter().zip(&e).map(|(a, b)| (a - b).abs()).collect();
            let failing = set.iter().filter(|p| p.true_psnr_db < floor_db).count();
            let missed = set
                .iter()
                .filter(|p| p.true_psnr_db < floor_db && p.probe_psnr_db >= floor_db)
                .count();
            let false_alarms = set
                .iter()
                .filter(|p| p.true_psnr_db >= floor_db && p.probe_psnr_db < floor_db)
                .count();
            CalibrationStats {
                method,
                block,
                views: set.len(),
                psnr_correlation: pearson(&e, &t),
                mean_abs_db: abs.iter().sum::<f64>() / abs.len().max(1) as f64,
                max_abs_db: abs.iter().copied().fold(0.0, f64::max),
                max_error_correlation: pearson(&em, &tm),
                floor_db,
                failing,
                missed,
                miss_rate: if failing == 0 {
                    0.0
                } else {
                    missed as f64 / failing as f64
                },
                false_alarms,
            }
        })
        .collect()
}

/// The largest per-channel error of `a` against `b` over all pixels, 8-bit units.
pub fn max_error(a: &[[f32; 4]], b: &[[f32; 4]]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| (0..3).map(move |c| (f64::from(p[c]) - f64::from(q[c])).abs() * 255.0))
        .fold(0.0, f64::max)
}
