//! Bounding the synthesised views of one light field: probes, estimates, re-rendering.

use std::time::Instant;

use serde::Serialize;

use super::estimate::{ProbeError, ProbeSample, SampleSums};
use super::probes::{view_probes, ProbePattern, ViewProbes};
use super::select::{select_tiles, tile_of, ErrorBound, Selection, SelectionRules, TileGrid};
use super::BoundError;
use crate::render::{MarchSettings, RayPixel, Raycaster, Rig, TransferFunction};

/// How synthesised views are checked, and what they must meet.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoundSettings {
    /// What every view must meet; None: the probes only estimate the error.
    pub bound: Option<ErrorBound>,
    pub probes: ProbePattern,
    /// Side of the square tiles that are ray cast where the probes break the bound, pixels.
    pub tile: u32,
    /// A view with more than this share of its tiles failing is ray cast whole (a whole view
    /// is cheaper per ray than a list of pixels).
    pub whole_view_share: f64,
    /// Standard errors added to the probes' mean squared error before it is held to the PSNR
    /// floor (0: the estimate itself).
    pub confidence_z: f64,
    /// Under a PSNR floor, a probe more than this many times the floor's root mean square error
    /// off has its neighbourhood ray cast, as a largest error would (0: off).
    pub defect_multiple: f64,
    /// Sample the edges of the synthesised view as strata of their own, and probe each block's
    /// strongest edge (see `view_probes`); the strongest edges' probes judge the largest error
    /// and defects, not the mean squared error.
    pub edge_probes: bool,
}

impl Default for BoundSettings {
    fn default() -> Self {
        BoundSettings {
            bound: None,
            probes: ProbePattern::default(),
            tile: 16,
            whole_view_share: 0.5,
            confidence_z: 2.0,
            defect_multiple: 4.0,
            edge_probes: true,
        }
    }
}

impl BoundSettings {
    pub fn validate(&self) -> Result<(), String> {
        self.probes.validate()?;
        if let Some(b) = &self.bound {
            b.validate()?;
        }
        if !(1..=4096).contains(&self.tile) {
            return Err(format!("tile {} must be 1..=4096 pixels", self.tile));
        }
        if !(self.confidence_z.is_finite() && (0.0..=10.0).contains(&self.confidence_z)) {
            return Err(format!(
                "confidence {} must be 0..=10 standard errors",
                self.confidence_z
            ));
        }
        if !(self.defect_multiple.is_finite() && self.defect_multiple >= 0.0) {
            return Err(format!(
                "defect multiple {} must be finite and not negative",
                self.defect_multiple
            ));
        }
        if !(self.whole_view_share > 0.0 && self.whole_view_share <= 1.0) {
            return Err(format!(
                "whole-view share {} must be in (0, 1]",
                self.whole_view_share
            ));
        }
        Ok(())
    }
}

/// What was ray cast of a view.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Rerendered {
    Nothing,
    Tiles,
    View,
}

/// One view's probes and what they caused.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ViewReport {
    pub view: usize,
    /// Probes at edges of the synthesised view, besides the stratified ones.
    pub edge_probes: usize,
    /// The synthesised view's error at its probes.
    pub probe_error: ProbeError,
    /// The returned view's error at the same probes.
    pub after: ProbeError,
    /// Whether the returned view meets the bound at its probes (true without a bound).
    pub meets_bound: bool,
    pub rerendered: Rerendered,
    /// The tiles ray cast (row-major indices of `tile` x `tile` tiles).
    pub tiles: Vec<usize>,
    pub rerendered_pixels: u64,
    /// This view's share of the probing and ray-casting time (they run batched over all
    /// views), by its rays.
    pub ms: f64,
}

/// Where the bound's time went, ms of host wall time.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct BoundTimings {
    pub probes_ms: f64,
    pub select_ms: f64,
    pub rerender_ms: f64,
    pub total_ms: f64,
    pub probe_rays: u64,
    pub rerendered_rays: u64,
}

/// The bound's account of one light field.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundReport {
    pub settings: BoundSettings,
    pub views: Vec<ViewReport>,
    /// Views ray cast whole, and tiles ray cast in the others.
    pub rerendered_views: usize,
    pub rerendered_tiles: usize,
    /// Views whose probes still break the bound (none when re-rendering ran).
    pub failing_views: usize,
    pub timings: BoundTimings,
}

/// Probes `views` ((grid index, premultiplied RGBA width x height) of views synthesised for
/// `rig`), and where `settings.bound` is given and broken, ray casts their tiles or the whole
/// view into them with `march` and `tf`, as the view would have been ray cast.
pub fn bound_views(
    raycaster: &mut Raycaster,
    rig: &Rig,
    march: &MarchSettings,
    tf: &TransferFunction,
    views: &mut [(usize, &mut [[f32; 4]])],
    settings: &BoundSettings,
) -> Result<BoundReport, BoundError> {
    let start = Instant::now();
    settings.validate().map_err(BoundError::Invalid)?;
    let (w, h) = (rig.width, rig.height);
    let px = (w as usize) * (h as usize);
    let count = rig.view_count();
    let mut seen = vec![false; count];
    for (v, img) in views.iter() {
        if *v >= count || std::mem::replace(&mut seen[*v], true) {
            return Err(BoundError::Invalid(format!(
                "view {v} is not a view index 0..{count} of the rig given once"
            )));
        }
        if img.len() != px {
            return Err(BoundError::Invalid(format!(
                "view {v} has {} pixels, the rig's views {w}x{h}",
                img.len()
            )));
        }
    }
    let grid = TileGrid {
        tile: settings.tile,
        width: w,
        height: h,
    };

    // Per view its stratified probes, then its strongest edges' probes.
    let probes: Vec<ViewProbes> = views
        .iter()
        .map(|(v, img)| view_probes(img, w, h, *v, settings.probes, settings.edge_probes))
        .collect();
    let all: Vec<RayPixel> = probes
        .iter()
        .flat_map(|p| p.strata.iter().map(|s| s.0).chain(p.edges.iter().copied()))
        .collect();
    let t0 = Instant::now();
    let truth = if all.is_empty() {
        Vec::new()
    } else {
        raycaster.render_pixels(rig, &all, march, tf)?.0
    };
    let probes_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t1 = Instant::now();
    let sample = |img: &[[f32; 4]], p: &RayPixel, t: [f32; 4]| {
        ProbeSample::of(img[(p.y * w + p.x) as usize], t)
    };
    let rules = SelectionRules {
        block: settings.probes.block,
        confidence_z: settings.confidence_z,
        defect_multiple: settings.defect_multiple,
        whole_view_share: settings.whole_view_share,
    };
    let mut reports = Vec::with_capacity(views.len());
    let mut selections = Vec::with_capacity(views.len());
    let mut at = 0;
    for ((v, img), ViewProbes { strata, edges }) in views.iter().zip(&probes) {
        let truth_edges = &truth[at + strata.len()..at + strata.len() + edges.len()];
        let truth = &truth[at..at + strata.len()];
        at += strata.len() + edges.len();
        let samples: Vec<([u32; 2], f64, ProbeSample)> = strata
            .iter()
            .zip(truth)
            .map(|((p, weight), &t)| ([p.x, p.y], *weight, sample(img, p, t)))
            .collect();
        let edge_samples: Vec<([u32; 2], ProbeSample)> = edges
            .iter()
            .zip(truth_edges)
            .map(|(p, &t)| ([p.x, p.y], sample(img, p, t)))
            .collect();
        let mut before =
            ProbeError::of_samples(samples.iter().map(|s| (s.1, s.2)), settings.confidence_z);
        before.max = edge_samples
            .iter()
            .map(|s| s.1.max)
            .fold(before.max, f64::max);
        let selection = match &settings.bound {
            Some(b) => select_tiles(&grid, &rules, &samples, &edge_samples, b),
            None => Selection::Nothing,
        };
        reports.push(ViewReport {
            view: *v,
            edge_probes: edges.len(),
            probe_error: before,
            after: before,
            meets_bound: settings.bound.is_none_or(|b| b.holds(&before)),
            rerendered: Rerendered::Nothing,
            tiles: Vec::new(),
            rerendered_pixels: 0,
            ms: 0.0,
        });
        selections.push(selection);
    }
    let select_ms = t1.elapsed().as_secs_f64() * 1e3;

    // Tiles as one pixel list; whole views as one render.
    let t2 = Instant::now();
    let mut tile_pixels = Vec::new();
    let mut whole = Vec::new();
    for (k, sel) in selections.iter().enumerate() {
        let v = views[k].0;
        match sel {
            Selection::Nothing => {}
            Selection::View => whole.push(k),
            Selection::Tiles(tiles) => {
                for &t in tiles {
                    let ([x0, x1], [y0, y1]) = grid.rect(t);
                    for y in y0..y1 {
                        tile_pixels.extend((x0..x1).map(|x| RayPixel { view: v, x, y }));
                    }
                }
            }
        }
    }
    if !tile_pixels.is_empty() {
        let (rays, _) = raycaster.render_pixels(rig, &tile_pixels, march, tf)?;
        let slot: Vec<Option<usize>> = {
            let mut s = vec![None; count];
            for (k, (v, _)) in views.iter().enumerate() {
                s[*v] = Some(k);
            }
            s
        };
        for (p, c) in tile_pixels.iter().zip(rays) {
            if let Some(k) = slot[p.view] {
                views[k].1[(p.y * w + p.x) as usize] = c;
            }
        }
    }
    if !whole.is_empty() {
        let grid_views: Vec<usize> = whole.iter().map(|&k| views[k].0).collect();
        let (rays, _) = raycaster.render(rig, &grid_views, march, tf)?;
        for (&k, img) in whole.iter().zip(rays.chunks(px)) {
            views[k].1.copy_from_slice(img);
        }
    }
    let rerender_ms = t2.elapsed().as_secs_f64() * 1e3;

    // The returned views at their probes, measured again.
    let mut at = 0;
    for (((_, img), ViewProbes { strata, edges }), (report, sel)) in views
        .iter()
        .zip(&probes)
        .zip(reports.iter_mut().zip(selections))
    {
        let truth_edges = &truth[at + strata.len()..at + strata.len() + edges.len()];
        let truth = &truth[at..at + strata.len()];
        at += strata.len() + edges.len();
        let redone = |p: &RayPixel| match &sel {
            Selection::Nothing => false,
            Selection::View => true,
            Selection::Tiles(t) => t.binary_search(&tile_of(&grid, p.x, p.y)).is_ok(),
        };
        let mut rest = SampleSums::default();
        let mut max = 0.0f64;
        for ((p, weight), &t) in strata.iter().zip(truth) {
            let s = sample(img, p, t);
            max = max.max(s.max);
            if !redone(p) {
                rest.add(*weight, s.squared);
            }
        }
        for (p, &t) in edges.iter().zip(truth_edges) {
            max = max.max(sample(img, p, t).max);
        }
        let share = |pixels: u64| 1.0 - pixels as f64 / px as f64;
        match sel {
            Selection::Nothing => {}
            Selection::View => {
                report.rerendered = Rerendered::View;
                report.rerendered_pixels = px as u64;
            }
            Selection::Tiles(tiles) => {
                report.rerendered = Rerendered::Tiles;
                report.rerendered_pixels = tiles.iter().map(|&t| grid.area(t)).sum();
                report.tiles = tiles;
            }
        }
        report.after = ProbeError::of(
            &rest,
            share(report.rerendered_pixels),
            settings.confidence_z,
            strata.len(),
            max,
        );
        report.meets_bound = settings.bound.is_none_or(|b| b.holds(&report.after));
    }
    let (probe_rays, redone_rays) = (
        all.len().max(1) as f64,
        tile_pixels.len() + whole.len() * px,
    );
    for (r, p) in reports.iter_mut().zip(&probes) {
        r.ms = probes_ms * (p.strata.len() + p.edges.len()) as f64 / probe_rays
            + rerender_ms * r.rerendered_pixels as f64 / redone_rays.max(1) as f64;
    }
    let count = |r: Rerendered| reports.iter().filter(|v| v.rerendered == r).count();
    Ok(BoundReport {
        settings: *settings,
        rerendered_views: count(Rerendered::View),
        rerendered_tiles: reports.iter().map(|r| r.tiles.len()).sum(),
        failing_views: reports.iter().filter(|r| !r.meets_bound).count(),
        timings: BoundTimings {
            probes_ms,
            select_ms,
            rerender_ms,
            total_ms: start.elapsed().as_secs_f64() * 1e3,
            probe_rays: all.len() as u64,
            rerendered_rays: tile_pixels.len() as u64 + (whole.len() * px) as u64,
        },
        views: reports,
    })
}
