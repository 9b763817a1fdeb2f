//! Where each source's layers land in each target view: per (target, source, layer) a constant
//! 2-D shift, and per (target, source) a blending weight.
//!
//! The rig's cameras share one image plane and one orientation, so a plane parallel to it moves
//! between two views by a pure translation: a point at inverse depth w seen by a camera at
//! (dx, dy) on the rig (mm along right and up) moves by (dx_t - dx_s) (c - w) width / (2 tan_x)
//! pixels to the right and (dy_t - dy_s) (c - w) height / (2 tan_y) pixels up, where c is the
//! inverse convergence distance (0 for parallel frusta). A layer is taken to lie at its slab's
//! middle in inverse depth.

use bytemuck::{Pod, Zeroable};

use super::sources::{rig_offset, SourceLayout};
use crate::render::{LayerPlanes, Rig};

/// Weight every source keeps besides its own, so that a target pixel that the main sources do
/// not cover at the frame edge still takes what another source sees there.
pub const FALLBACK_WEIGHT: f32 = 1.0 / 1_048_576.0;

/// One layer of one source in one target: target pixel (x, y) reads the source's layer at
/// (x + offset.x + frac.x, y + offset.y + frac.y), bilinearly; frac in [0, 1).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Tap {
    pub offset: [i32; 2],
    pub frac: [f32; 2],
}

/// How a shifted layer is resampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// 2 x 2 texels.
    Bilinear,
    /// Catmull-Rom, 4 x 4 texels: sharper, at about 3x the reprojection's texel reads.
    #[default]
    CatmullRom,
}

/// How the sources' resampled layers are blended into a target's layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Blend {
    /// By the sources' weights alone.
    #[default]
    Weights,
    /// By the sources' weights times what each source sees of the layer (the transmittance in
    /// front of it), so that a surface split between two slabs does not crack where the
    /// resampling blurs the cut, and a source that does not see a layer does not dilute it.
    Visibility,
}

/// The Catmull-Rom weights of the texels at -1, 0, 1, 2 for a sample at fraction `t`, rounded
/// once to f32 (the kernel and its twin use these values).
pub fn catmull_rom(t: f32) -> [f32; 4] {
    let t = f64::from(t);
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
    .map(|w| w as f32)
}

/// The taps and weights of reprojecting the sources' layers into `targets`.
#[derive(Debug, Clone)]
pub struct Reprojection {
    /// The target views' size.
    pub width: u32,
    pub height: u32,
    /// The source views' size (wider than the targets' for the centre camera).
    pub source_width: u32,
    pub source_height: u32,
    pub interpolation: Interpolation,
    pub layers: u32,
    pub source_count: usize,
    pub targets: Vec<usize>,
    /// [target][source][layer]
    pub taps: Vec<Tap>,
    /// [target][source]
    pub weights: Vec<f32>,
    /// How the sources are blended (by weight alone unless set).
    pub blend: Blend,
}

/// Splits a shift into an integer part and a fraction in [0, 1) as f32.
fn split(shift: f64) -> (i32, f32) {
    let whole = shift.floor();
    let frac = (shift - whole) as f32;
    if frac >= 1.0 {
        (whole as i32 + 1, 0.0)
    } else {
        (whole as i32, frac)
    }
}

/// The blending weights of `sources` for `target`, views of `rig`: only the source itself when
/// the target is a source; along a line of the grid that holds every source and the target,
/// linear between the nearest source on each side (or the nearest alone); bilinear in grid
/// position when the sources are the four corners of a rectangle of the grid that holds the
/// target; otherwise inverse squared grid distance. Every source but an exact match also keeps
/// `FALLBACK_WEIGHT`.
pub fn source_weights(rig: &Rig, sources: &[usize], target: usize) -> Vec<f32> {
    if let Some(i) = sources.iter().position(|&s| s == target) {
        return (0..sources.len()).map(|j| f32::from(j == i)).collect();
    }
    let pos = |v: usize| {
        let (r, c) = rig.position(v);
        [r as f64, c as f64]
    };
    let [r, c] = pos(target);
    let rows: Vec<f64> = sources.iter().map(|&s| pos(s)[0]).collect();
    let cols: Vec<f64> = sources.iter().map(|&s| pos(s)[1]).collect();
    let raw = match line_weights(&rows, &cols, [r, c]) {
        Some(w) => w,
        None => grid_weights(sources, &rows, &cols, [r, c]),
    };
    let total: f64 = raw.iter().sum();
    raw.iter()
        .map(|w| (w / total) as f32 + FALLBACK_WEIGHT)
        .collect()
}

/// Linear weights along one row or column that holds the sources and the target; None when
/// they do not share one.
fn line_weights(rows: &[f64], cols: &[f64], [r, c]: [f64; 2]) -> Option<Vec<f64>> {
    let (along, at) = if rows.iter().all(|&x| x == r) {
        (cols, c)
    } else if cols.iter().all(|&x| x == c) {
        (rows, r)
    } else {
        return None;
    };
    let nearest = |side: f64| {
        (0..along.len())
            .filter(|&i| (along[i] - at) * side > 0.0)
            .min_by(|&i, &j| (along[i] - at).abs().total_cmp(&(along[j] - at).abs()))
    };
    let mut w = vec![0.0; along.len()];
    match (nearest(-1.0), nearest(1.0)) {
        (Some(lo), Some(hi)) => {
            let t = (at - along[lo]) / (along[hi] - along[lo]);
            w[lo] = 1.0 - t;
            w[hi] = t;
        }
        (Some(i), None) | (None, Some(i)) => w[i] = 1.0,
        (None, None) => return None,
    }
    Some(w)
}

/// Bilinear weights when the sources are the four corners of a rectangle that holds the
/// target; otherwise inverse squared grid distance.
fn grid_weights(sources: &[usize], rows: &[f64], cols: &[f64], [r, c]: [f64; 2]) -> Vec<f64> {
    let (r0, r1) = (
        rows.iter().cloned().fold(f64::INFINITY, f64::min),
        rows.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
    );
    let (c0, c1) = (
        cols.iter().cloned().fold(f64::INFINITY, f64::min),
        cols.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
    );
    let corners = sources.len() == 4
        && r1 > r0
        && c1 > c0
        && (0..4).all(|i| (rows[i] == r0 || rows[i] == r1) && (cols[i] == c0 || cols[i] == c1))
        && (0..4).all(|i| (0..i).all(|j| sources[i] != sources[j]))
        && (r0..=r1).contains(&r)
        && (c0..=c1).contains(&c);
    (0..sources.len())
        .map(|i| {
            if corners {
                let a = (c - c0) / (c1 - c0);
                let b = (r - r0) / (r1 - r0);
                let wa = if cols[i] == c0 { 1.0 - a } else { a };
                let wb = if rows[i] == r0 { 1.0 - b } else { b };
                wa * wb
            } else {
                1.0 / ((rows[i] - r).powi(2) + (cols[i] - c).powi(2))
            }
        })
        .collect()
}

impl Reprojection {
    /// The taps of views `sources`' layers (slabs `planes`) into `targets`, all views of
    /// `rig`.
    pub fn new(
        rig: &Rig,
        planes: &LayerPlanes,
        sources: &[usize],
        targets: &[usize],
        interpolation: Interpolation,
    ) -> Result<Self, String> {
        let layout = SourceLayout::grid(rig, sources)?;
        Self::from_layout(rig, planes, &layout, targets, interpolation)
    }

    /// The taps of the sources of `layout` (slabs `planes`) into `targets`, views of `rig`.
    pub fn from_layout(
        rig: &Rig,
        planes: &LayerPlanes,
        layout: &SourceLayout,
        targets: &[usize],
        interpolation: Interpolation,
    ) -> Result<Self, String> {
        if let Some(v) = targets.iter().find(|&&v| v >= rig.view_count()) {
            return Err(format!(
                "view {v} is not a view index 0..{} of the {} rig",
                rig.view_count(),
                rig.layout_name()
            ));
        }
        let [tx, ty] = rig.tan_half();
        let (w, h) = (f64::from(rig.width), f64::from(rig.height));
        let conv = rig.convergence.map_or(0.0, |f| 1.0 / f64::from(f));
        let n = layout.offsets_mm.len();
        let mut taps = Vec::with_capacity(targets.len() * n * planes.count as usize);
        let mut weights = Vec::with_capacity(targets.len() * n);
        let [mx, my] = layout.margin;
        for &t in targets {
            let ot = rig_offset(rig, t);
            weights.extend(layout.weights(rig, t));
            for os in &layout.offsets_mm {
                for k in 0..planes.count {
                    let parallax = conv - planes.inverse_depth(k);
                    // Target pixel x shows what the source shows at x minus the shift.
                    let right = (ot[0] - os[0]) * parallax * w / (2.0 * f64::from(tx));
                    let down = -(ot[1] - os[1]) * parallax * h / (2.0 * f64::from(ty));
                    let (ox, fx) = split(-right);
                    let (oy, fy) = split(-down);
                    taps.push(Tap {
                        offset: [ox + mx, oy + my],
                        frac: [fx, fy],
                    });
                }
            }
        }
        Ok(Reprojection {
            width: rig.width,
            height: rig.height,
            source_width: layout.rig.width,
            source_height: layout.rig.height,
            interpolation,
            layers: planes.count,
            source_count: n,
            targets: targets.to_vec(),
            taps,
            weights,
            blend: Blend::Weights,
        })
    }

    /// Whether every tap's vertical fraction is 0, as on a row of views whose sources lie on
    /// it: the resampling is then along rows alone.
    pub fn is_row(&self) -> bool {
        self.taps.iter().all(|t| t.frac[1] == 0.0)
    }

    /// The tap of `source` (slot in `sources`) and `layer` in target slot `target`.
    pub fn tap(&self, target: usize, source: usize, layer: usize) -> Tap {
        self.taps[(target * self.source_count + source) * self.layers as usize + layer]
    }
}
