//! What `lfsn info --volume` prints: the grid, the patient frame, the value range in the file's
//! units and a histogram summary, read from the normalised voxels.

use super::{Frame, Volume};

/// Histogram bins of the summary.
pub const BINS: usize = 16;

/// A volume's description.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    pub source: String,
    pub dims: [usize; 3],
    pub spacing_mm: [f32; 3],
    pub extent_mm: [f32; 3],
    pub frame: Frame,
    /// The unit of the values (`HU` for CT), where the file names one.
    pub units: Option<String>,
    /// The values that map to the normalised 0 and 1 (the window; by default the range).
    pub window: [f64; 2],
    /// The smallest and largest value present, in the file's units (to the u16 step).
    pub range: [f64; 2],
    /// The 1st, 50th and 99th percentiles, in the file's units.
    pub percentiles: [f64; 3],
    /// Voxel counts in `BINS` equal bins over the window.
    pub histogram: Vec<u64>,
}

impl Summary {
    pub fn of(v: &Volume) -> Self {
        let mut counts = vec![0u64; 65536];
        for &x in &v.data {
            counts[x as usize] += 1;
        }
        let (lo, hi) = v.window;
        let raw = |q: usize| lo + (hi - lo) * q as f64 / 65535.0;
        let first = counts.iter().position(|&c| c > 0).unwrap_or(0);
        let last = counts.iter().rposition(|&c| c > 0).unwrap_or(0);
        let total = v.data.len() as u64;
        let percentile = |p: f64| {
            let target = ((total as f64 * p).ceil() as u64).clamp(1, total.max(1));
            let mut seen = 0u64;
            for (q, &c) in counts.iter().enumerate() {
                seen += c;
                if seen >= target {
                    return raw(q);
                }
            }
            raw(last)
        };
        let mut histogram = vec![0u64; BINS];
        for (q, &c) in counts.iter().enumerate() {
            histogram[(q * BINS / 65536).min(BINS - 1)] += c;
        }
        Summary {
            source: v.source.clone(),
            dims: v.dims,
            spacing_mm: v.spacing,
            extent_mm: v.extent_mm(),
            frame: v.frame.clone(),
            units: v.units.clone(),
            window: [lo, hi],
            range: [raw(first), raw(last)],
            percentiles: [percentile(0.01), percentile(0.5), percentile(0.99)],
            histogram,
        }
    }

    /// The summary as aligned text lines.
    pub fn lines(&self) -> Vec<String> {
        let u = self
            .units
            .as_deref()
            .map(|u| format!(" {u}"))
            .unwrap_or_default();
        let total: u64 = self.histogram.iter().sum::<u64>().max(1);
        let step = (self.window[1] - self.window[0]) / BINS as f64;
        let mut out = vec![
            format!("volume            {}", self.source),
            format!(
                "grid              {} x {} x {} voxels of {} x {} x {} mm ({:.1} x {:.1} x {:.1} mm)",
                self.dims[0], self.dims[1], self.dims[2],
                self.spacing_mm[0], self.spacing_mm[1], self.spacing_mm[2],
                self.extent_mm[0], self.extent_mm[1], self.extent_mm[2]
            ),
            format!(
                "orientation       file axes {} shown as RAS; voxel 0 at ({:.2}, {:.2}, {:.2}) mm RAS{}",
                self.frame.file_axes,
                self.frame.origin_ras_mm[0], self.frame.origin_ras_mm[1], self.frame.origin_ras_mm[2],
                if self.frame.oblique_deg > 0.01 {
                    format!("; oblique by {:.2} degrees (snapped to the nearest axes)", self.frame.oblique_deg)
                } else {
                    String::new()
                }
            ),
            format!("values            {} to {}{u}", num(self.range[0]), num(self.range[1])),
            format!(
                "window            {} to {}{u} (normalised 0 to 1)",
                num(self.window[0]),
                num(self.window[1])
            ),
            format!(
                "percentiles       1%: {}, 50%: {}, 99%: {}{u}",
                num(self.percentiles[0]),
                num(self.percentiles[1]),
                num(self.percentiles[2])
            ),
        ];
        for (i, &c) in self.histogram.iter().enumerate() {
            let from = self.window[0] + step * i as f64;
            let share = c as f64 / total as f64;
            out.push(format!(
                "histogram {:>2}      {:>10} .. {:<10} {:>6.2}% {}",
                i,
                num(from),
                num(from + step),
                100.0 * share,
                "#".repeat((share * 50.0).round() as usize)
            ));
        }
        out
    }
}

/// A value to 3 decimals at most, without trailing zeros (`-1000`, `15.938`).
fn num(v: f64) -> String {
    let t = format!("{v:.3}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" {
        "0".into()
    } else {
        t.to_string()
    }
}
