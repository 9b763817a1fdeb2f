//! The bound, and which tiles of a view its probes say must be ray cast.

use serde::Serialize;

use super::estimate::{ProbeError, ProbeSample, SampleSums};

/// What a synthesised view must meet: a PSNR floor over the view and/or a largest error of any
/// R, G or B value, in 8-bit units. Both are judged on the view's probes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ErrorBound {
    pub min_psnr_db: Option<f64>,
    pub max_error: Option<f64>,
}

impl ErrorBound {
    /// Parses `40dB` (a PSNR floor), `8` (the largest per-channel error) or both, comma-separated
    /// (`40dB,8`).
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut b = ErrorBound::default();
        for part in text.split(',').map(str::trim) {
            let lower = part.to_ascii_lowercase();
            if let Some(db) = lower.strip_suffix("db") {
                let v: f64 = db.trim().parse().map_err(|_| {
                    format!("bound {part:?}: a PSNR floor is a number of dB, as in 40dB")
                })?;
                if b.min_psnr_db.replace(v).is_some() {
                    return Err(format!("bound {text:?} gives two PSNR floors"));
                }
            } else {
                let v: f64 = part.parse().map_err(|_| {
                    format!("bound {part:?}: give a PSNR floor (40dB), a largest per-channel error in 8-bit units (8), or both (40dB,8)")
                })?;
                if b.max_error.replace(v).is_some() {
                    return Err(format!("bound {text:?} gives two largest errors"));
                }
            }
        }
        b.validate()?;
        Ok(b)
    }

    pub fn validate(&self) -> Result<(), String> {
        if let Some(p) = self.min_psnr_db {
            if !(p.is_finite() && p > 0.0 && p <= 100.0) {
                return Err(format!("PSNR floor {p} dB must be in (0, 100]"));
            }
        }
        if let Some(e) = self.max_error {
            if !(e.is_finite() && (0.0..=255.0).contains(&e)) {
                return Err(format!(
                    "largest error {e} must be 0..=255 (8-bit units of R, G and B)"
                ));
            }
        }
        if self.min_psnr_db.is_none() && self.max_error.is_none() {
            return Err("a bound needs a PSNR floor, a largest error or both".into());
        }
        Ok(())
    }

    /// The largest mean squared error the PSNR floor allows.
    pub fn max_mse(&self) -> Option<f64> {
        self.min_psnr_db
            .map(|p| 255.0f64 * 255.0 / 10f64.powf(p / 10.0))
    }

    /// Whether probes with these statistics meet the bound: the upper confidence bound of the
    /// mean squared error within the floor's, and no probe above the largest error.
    pub fn holds(&self, e: &ProbeError) -> bool {
        self.max_mse().is_none_or(|m| e.mse_high <= m) && self.max_error.is_none_or(|m| e.max <= m)
    }
}

/// A view cut into square tiles of `tile` pixels (cut by the frame edge), in row order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileGrid {
    pub tile: u32,
    pub width: u32,
    pub height: u32,
}

impl TileGrid {
    pub fn cols(&self) -> u32 {
        self.width.div_ceil(self.tile)
    }

    pub fn count(&self) -> usize {
        (self.cols() * self.height.div_ceil(self.tile)) as usize
    }

    /// The pixel count of tile `t` (less than tile^2 where the frame edge cuts it).
    pub fn area(&self, t: usize) -> u64 {
        let ([x0, x1], [y0, y1]) = self.rect(t);
        u64::from((x1 - x0) * (y1 - y0))
    }

    /// The pixels of tile `t`: x0..x1, y0..y1.
    pub fn rect(&self, t: usize) -> ([u32; 2], [u32; 2]) {
        let (i, j) = (t as u32 % self.cols(), t as u32 / self.cols());
        let x = [i * self.tile, ((i + 1) * self.tile).min(self.width)];
        let y = [j * self.tile, ((j + 1) * self.tile).min(self.height)];
        (x, y)
    }
}

/// The tile that holds pixel (x, y).
pub fn tile_of(grid: &TileGrid, x: u32, y: u32) -> usize {
    ((y / grid.tile) * grid.cols() + x / grid.tile) as usize
}

/// What is ray cast of one view.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Selection {
    Nothing,
    /// These tiles (ascending).
    Tiles(Vec<usize>),
    /// The whole view (more than the whole-view share of its tiles failed).
    View,
}

/// How `select_tiles` judges probes (see `BoundSettings` for each).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectionRules {
    /// The probe block, pixels.
    pub block: u32,
    pub confidence_z: f64,
    pub defect_multiple: f64,
    pub whole_view_share: f64,
}

/// The tiles to ray cast so that the view's probes meet `bound`. A probe above the largest error
/// (or, under a PSNR floor, above `defect_multiple` times the floor's root mean square error)
/// condemns every tile that meets its probe block or the 8 blocks around it: an error seen at
/// one probe may reach as far as the next probes, which did not see it. Then, while the upper
/// confidence bound (`confidence_z` standard errors) of the view's mean squared error, estimated from the
/// probes outside condemned tiles, is above the PSNR floor's, the remaining tiles go by their
/// probes' squared error, largest first. More than `whole_view_share` of the tiles: the whole
/// view. `samples` are (x, y, pixels it stands for, error) per probe of the strata of
/// `block` x `block` pixels; `edge_samples` those of the edge probes, which judge only the
/// largest error and defects.
pub fn select_tiles(
    grid: &TileGrid,
    rules: &SelectionRules,
    samples: &[([u32; 2], f64, ProbeSample)],
    edge_samples: &[([u32; 2], ProbeSample)],
    bound: &ErrorBound,
) -> Selection {
    let SelectionRules {
        block,
        confidence_z: z,
        defect_multiple,
        whole_view_share,
    } = *rules;
    if samples.is_empty() {
        return Selection::Nothing;
    }
    let tiles = grid.count();
    let mut per_tile = vec![SampleSums::default(); tiles];
    let mut chosen = vec![false; tiles];
    // Under a PSNR floor, a probe far above the floor's root mean square error marks a local
    // defect (an edge in the wrong place) whose extent the probes cannot see: it is treated as
    // breaking a largest error.
    let defect = bound
        .max_mse()
        .filter(|_| defect_multiple > 0.0)
        .map(|m| defect_multiple * m.sqrt());
    let largest = match (bound.max_error, defect) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    for &([x, y], weight, s) in samples {
        per_tile[tile_of(grid, x, y)].add(weight, s.squared);
    }
    let strata = samples.iter().map(|&(at, _, s)| (at, s));
    for ([x, y], s) in strata.chain(edge_samples.iter().copied()) {
        if largest.is_some_and(|m| s.max > m) {
            let lo = |v: u32| (v / block).saturating_sub(1) * block;
            let hi = |v: u32, n: u32| ((v / block + 2) * block).min(n) - 1;
            let (x0, x1) = (lo(x) / grid.tile, hi(x, grid.width) / grid.tile);
            let (y0, y1) = (lo(y) / grid.tile, hi(y, grid.height) / grid.tile);
            for ty in y0..=y1 {
                for tx in x0..=x1 {
                    chosen[(ty * grid.cols() + tx) as usize] = true;
                }
            }
        }
    }
    if let Some(max_mse) = bound.max_mse() {
        let area = |t: usize| grid.area(t) as f64;
        let total = f64::from(grid.width) * f64::from(grid.height);
        let mut rest = SampleSums::default();
        let mut rest_px = 0.0;
        for t in (0..tiles).filter(|&t| !chosen[t]) {
            rest.add_all(&per_tile[t]);
            rest_px += area(t);
        }
        let mut order: Vec<usize> = (0..tiles).filter(|&t| !chosen[t]).collect();
        order.sort_by(|&a, &b| per_tile[b].sum.total_cmp(&per_tile[a].sum).then(a.cmp(&b)));
        for t in order {
            if rest.mse(rest_px / total, z).1 <= max_mse {
                break;
            }
            chosen[t] = true;
            rest.remove(&per_tile[t]);
            rest_px -= area(t);
        }
    }
    let picked: Vec<usize> = (0..tiles).filter(|&t| chosen[t]).collect();
    if picked.is_empty() {
        Selection::Nothing
    } else if picked.len() as f64 > whole_view_share * tiles as f64 {
        Selection::View
    } else {
        Selection::Tiles(picked)
    }
}
