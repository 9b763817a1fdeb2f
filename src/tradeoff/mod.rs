//! What accuracy costs in time: a sweep of the knobs that trade one for the other (ray-caster
//! step and early termination, empty-space skipping, image size; synthesis by each network and
//! precision against full ray casting and bilinear blending of the corners). Every point is a
//! whole light field, timed in ms and scored by PSNR and SSIM over the 32 inner views against
//! a ground truth ray cast at the largest size with half the finest step and no early
//! termination. The Pareto front (fastest for its accuracy) is marked.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::bound::{bound_views, BoundSettings};
use crate::dataset::camera_placement;
use crate::eval::{bilinear_view, MetricSums, ViewMetrics};
use crate::gpu::Device;
use crate::layered::{LayeredSettings, LayeredSynth, Refinement, SourceSet, DEFAULT_REFINE_FLOOR};
use crate::net::{
    finish_views, prepare_corners, reference_forward, upsample_scale, upsample_source, GpuNet,
    Graph, Precision, Storage, Weights,
};
use crate::plot::{write_png, Mark, Panel, Series};
use crate::rank::ranked_images;
use crate::render::{inner_views, MarchSettings, Raycaster, Rig, CORNERS, VIEWS};
use crate::scene::Scene;
use crate::volume::Volume;

/// Errors of a sweep.
#[derive(Debug, thiserror::Error)]
pub enum TradeoffError {
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error(transparent)]
    Net(#[from] crate::net::NetError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error(transparent)]
    Layered(#[from] crate::layered::LayeredError),
    #[error(transparent)]
    Bound(#[from] crate::bound::BoundError),
}

/// The knob values a sweep visits; each is varied on its own around the first value of the
/// others (the scene's defaults first).
#[derive(Debug, Clone)]
pub struct Sweep {
    /// Image sizes, largest first (the ground truth is at the first).
    pub sizes: Vec<u32>,
    pub steps_voxels: Vec<f32>,
    pub early_terminations: Vec<f32>,
    pub precisions: Vec<Precision>,
    /// Depth layers of layered synthesis (the default termination); empty: no layered points.
    pub layers: Vec<u32>,
    /// Source sets of layered synthesis, one point each with every layer count.
    pub layer_sources: Vec<SourceSet>,
    /// Refinement alphas of layered synthesis (`LayeredSettings::refine`), one point each at
    /// every size and refinement floor, with the first layer count and source set.
    pub layer_refinements: Vec<f32>,
    /// The refinement's floors (`LayeredSettings::refine_floor`; None: without one).
    pub layer_refine_floors: Vec<Option<f32>>,
    /// Error bounds (each with its probes) applied to bilinear blending, each network at the
    /// first precision, layered synthesis at the first layer count, and refined at the first
    /// alpha and floor, at the first size.
    pub bounds: Vec<BoundSettings>,
    /// Camera placements averaged over.
    pub placements: usize,
}

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    /// `ray cast 36`, `bilinear`, `LFSN-<model>` or `layers <S>`.
    pub method: String,
    pub size: u32,
    pub step_voxels: f32,
    pub early_termination: f32,
    pub skip: bool,
    pub precision: Option<Precision>,
    /// Mean over the placements.
    pub ms_per_light_field: f64,
    pub psnr_db: f64,
    pub ssim: f64,
    /// The error bound the views were held to, if any.
    pub bound: Option<BoundSettings>,
    /// Views ray cast whole and tiles ray cast by the bound, per light field.
    pub rerendered_views: f64,
    pub rerendered_tiles: f64,
    /// On the PSNR-against-time Pareto front.
    pub pareto: bool,
}

impl Point {
    pub fn label(&self) -> String {
        let mut s = format!("{} {}px", self.method, self.size);
        if let Some(p) = self.precision {
            s.push_str(&format!(" {}", p.name()));
        }
        s
    }
}

/// What a configuration renders and how it fills in the other views.
#[derive(Debug, Clone, Copy)]
enum Method<'a> {
    Full,
    Bilinear,
    Network(&'a str, &'a Weights, Precision),
    /// Layers, sources and the refinement.
    Layers(u32, &'a SourceSet, Option<Refinement>),
}

/// The layered synthesis of `Method::Layers`: the defaults but for its layers, sources and
/// refinement.
fn layered_settings(
    layers: u32,
    sources: &SourceSet,
    refine: Option<Refinement>,
) -> LayeredSettings {
    LayeredSettings {
        layers,
        sources: sources.clone(),
        refine: refine.map(|r| r.alpha),
        refine_floor: refine.and_then(|r| r.floor),
        ..Default::default()
    }
}

/// Bilinear resampling of an RGBA image to `to` x `to` (align_corners), to score a smaller
/// image against the ground truth.
pub fn resample(view: &[[f32; 4]], from: usize, to: usize) -> Vec<[f32; 4]> {
    if from == to {
        return view.to_vec();
    }
    let step = upsample_scale(from, to);
    let mut out = Vec::with_capacity(to * to);
    for y in 0..to {
        let (y0, y1, fy) = upsample_source(y, from, step);
        for x in 0..to {
            let (x0, x1, fx) = upsample_source(x, from, step);
            let at = |yy: usize, xx: usize| view[yy * from + xx];
            out.push(std::array::from_fn(|c| {
                let top = at(y0, x0)[c] + fx * (at(y0, x1)[c] - at(y0, x0)[c]);
                let bottom = at(y1, x0)[c] + fx * (at(y1, x1)[c] - at(y1, x0)[c]);
                top + fy * (bottom - top)
            }));
        }
    }
    out
}

/// Marks the points no other point beats on both time and PSNR.
pub fn mark_pareto(points: &mut [Point]) {
    let snapshot: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.ms_per_light_field, p.psnr_db))
        .collect();
    for (i, p) in points.iter_mut().enumerate() {
        let (ms, q) = snapshot[i];
        p.pareto = !snapshot
            .iter()
            .enumerate()
            .any(|(j, &(m2, q2))| j != i && m2 <= ms && q2 >= q && (m2 < ms || q2 > q));
    }
}

/// One configuration: method, size, march settings and the bound, if any.
type Configuration<'a> = (Method<'a>, u32, MarchSettings, Option<BoundSettings>);

/// The sweep's configurations.
fn configurations<'a>(
    base: &MarchSettings,
    sweep: &'a Sweep,
    networks: &'a [(String, Weights)],
) -> Vec<Configuration<'a>> {
    let size0 = sweep.sizes[0];
    let mut base = *base;
    base.step_voxels = sweep.steps_voxels[0];
    base.early_termination = sweep.early_terminations[0];
    let mut out = Vec::new();
    for &size in &sweep.sizes {
        out.push((Method::Full, size, base, None));
        out.push((Method::Bilinear, size, base, None));
        for (name, w) in networks {
            for &p in &sweep.precisions {
                out.push((Method::Network(name, w, p), size, base, None));
            }
        }
        for sources in &sweep.layer_sources {
            for &l in &sweep.layers {
                out.push((Method::Layers(l, sources, None), size, base, None));
            }
        }
        if let (Some(&l), Some(sources)) = (sweep.layers.first(), sweep.layer_sources.first()) {
            for &alpha in &sweep.layer_refinements {
                for &floor in &sweep.layer_refine_floors {
                    let refine = Some(Refinement { alpha, floor });
                    out.push((Method::Layers(l, sources, refine), size, base, None));
                }
            }
        }
    }
    let mut synthesis = vec![Method::Bilinear];
    if let Some(&p) = sweep.precisions.first() {
        synthesis.extend(networks.iter().map(|(name, w)| Method::Network(name, w, p)));
    }
    if let (Some(&l), Some(sources)) = (sweep.layers.first(), sweep.layer_sources.first()) {
        synthesis.push(Method::Layers(l, sources, None));
        if let (Some(&alpha), Some(&floor)) = (
            sweep.layer_refinements.first(),
            sweep.layer_refine_floors.first(),
        ) {
            let refine = Some(Refinement { alpha, floor });
            synthesis.push(Method::Layers(l, sources, refine));
        }
    }
    for b in &sweep.bounds {
        for m in &synthesis {
            out.push((*m, size0, base, Some(*b)));
        }
    }
    for &s in &sweep.steps_voxels[1..] {
        out.push((
            Method::Full,
            size0,
            MarchSettings {
                step_voxels: s,
                ..base
            },
            None,
        ));
    }
    for &t in &sweep.early_terminations[1..] {
        out.push((
            Method::Full,
            size0,
            MarchSettings {
                early_termination: t,
                ..base
            },
            None,
        ));
    }
    out.push((
        Method::Full,
        size0,
        MarchSettings {
            skip: !base.skip,
            ..base
        },
        None,
    ));
    out
}

/// Renders `views` of `rig` with the scene's transfer function.
fn render(
    raycaster: &mut Raycaster,
    rig: &Rig,
    views: &[usize],
    march: &MarchSettings,
    scene: &Scene,
) -> Result<Vec<[f32; 4]>, TradeoffError> {
    Ok(raycaster.render(rig, views, march, &scene.tf)?.0)
}

/// How a configuration's network runs: on the device, or on the reference backend.
enum Runner {
    Vulkan(Box<GpuNet>),
    Reference(Graph, Storage),
}

/// Runs the sweep on `scene` (Vulkan on `device`, else the reference backends) with the given
/// networks; `progress(done, total)` after each configuration.
pub fn run(
    scene: &Scene,
    volume: Arc<Volume>,
    device: Option<&Arc<Device>>,
    networks: &[(String, Weights)],
    sweep: &Sweep,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<Point>, TradeoffError> {
    if sweep.sizes.is_empty()
        || sweep.steps_voxels.is_empty()
        || sweep.early_terminations.is_empty()
        || sweep.placements == 0
    {
        return Err(TradeoffError::Invalid(
            "a sweep needs at least one size, step, early termination and placement".into(),
        ));
    }
    if let Some(s) = sweep.sizes.iter().find(|s| **s == 0 || **s % 16 != 0) {
        return Err(TradeoffError::Invalid(format!(
            "size {s}: sizes must be positive multiples of 16"
        )));
    }
    let mut raycaster = match device {
        Some(d) => Raycaster::vulkan(d, &volume)?,
        None => Raycaster::reference(volume.clone()),
    };
    let mut layered = LayeredSynth::new(device)?;
    let size0 = sweep.sizes[0];
    let base_rig = {
        let mut r = scene.rig_for(volume.extent_mm());
        (r.width, r.height) = (size0, size0);
        r
    };
    // Cameras only: the sweep renders unclipped.
    let rigs: Vec<Rig> = (0..sweep.placements)
        .map(|i| {
            let p = camera_placement(11, i, base_rig.distance);
            Rig {
                azimuth_deg: p.azimuth_deg,
                elevation_deg: p.elevation_deg,
                distance: p.distance_mm,
                ..base_rig.clone()
            }
        })
        .collect();
    // Ground truth: the largest size, half the finest step, no early termination.
    let finest = sweep
        .steps_voxels
        .iter()
        .copied()
        .fold(f32::INFINITY, f32::min);
    let truth_march = MarchSettings {
        step_voxels: finest / 2.0,
        early_termination: 1.0,
        ..scene.march
    };
    let all: Vec<usize> = (0..VIEWS).collect();
    let truths = rigs
        .iter()
        .map(|r| render(&mut raycaster, r, &all, &truth_march, scene))
        .collect::<Result<Vec<_>, _>>()?;
    let configs = configurations(&scene.march, sweep, networks);
    let mut points = Vec::with_capacity(configs.len());
    let mut rvi_cache: std::collections::HashMap<(String, u32), Vec<f32>> = Default::default();
    for b in &sweep.bounds {
        b.validate().map_err(TradeoffError::Invalid)?;
    }
    for (n, (method, size, march, bound)) in configs.iter().enumerate() {
        let s = *size as usize;
        let px = s * s;
        let mut runner = match method {
            Method::Network(_, w, p) => {
                let g = Graph::new(w.model, s, s, w.rvi_count).map_err(TradeoffError::Invalid)?;
                Some(match device {
                    Some(d) => Runner::Vulkan(Box::new(GpuNet::new(d, g, w, *p)?)),
                    None => Runner::Reference(g, Storage::for_reference(*p)?),
                })
            }
            _ => None,
        };
        // The ranked volume images follow the volume and its clipping, not the camera: computed
        // once per network and size, outside the timing, as in a frame loop.
        if let Method::Network(name, w, _) = method {
            let key = (name.to_string(), *size);
            if w.model.has_volume_branch() && !rvi_cache.contains_key(&key) {
                let settings = w.model.rvi_settings(scene.rank, w.rvi_count, s);
                let images = ranked_images(&volume, &settings)
                    .map_err(|e| TradeoffError::Invalid(e.to_string()))?;
                rvi_cache.insert(key, images.images.concat());
            }
        }
        let (mut ms, mut quality) = (0.0, MetricSums::default());
        let (mut rerendered_views, mut rerendered_tiles) = (0usize, 0usize);
        for (pi, (rig, truth)) in rigs.iter().zip(&truths).enumerate() {
            let rig = Rig {
                width: *size,
                height: *size,
                ..rig.clone()
            };
            // A warm-up first, so pipeline compiles do not count.
            if pi == 0 {
                render(&mut raycaster, &rig, &CORNERS, march, scene)?;
            }
            // The pixel-list pipeline the bound uses, compiled before the timing.
            if let (Some(_), 0) = (bound, pi) {
                let one = [crate::render::RayPixel {
                    view: 0,
                    x: 0,
                    y: 0,
                }];
                raycaster.render_pixels(&rig, &one, march, &scene.tf)?;
            }
            if let (Method::Layers(l, sources, refine), 0) = (method, pi) {
                let settings = layered_settings(*l, sources, *refine);
                let inner: Vec<usize> = inner_views().collect();
                layered.synthesise(&mut raycaster, &rig, march, &scene.tf, &settings, &inner)?;
            }
            let t = Instant::now();
            let views: Vec<Vec<[f32; 4]>> = match method {
                Method::Layers(l, sources, refine) => {
                    let settings = layered_settings(*l, sources, *refine);
                    let inner: Vec<usize> = inner_views().collect();
                    let out = layered.synthesise(
                        &mut raycaster,
                        &rig,
                        march,
                        &scene.tf,
                        &settings,
                        &inner,
                    )?;
                    let mut full = vec![Vec::new(); VIEWS];
                    for (img, v) in out.views.into_iter().zip(inner_views()) {
                        full[v] = img;
                    }
                    full
                }
                Method::Full => render(&mut raycaster, &rig, &all, march, scene)?
                    .chunks(px)
                    .map(<[_]>::to_vec)
                    .collect(),
                Method::Bilinear | Method::Network(..) => {
                    let c = render(&mut raycaster, &rig, &CORNERS, march, scene)?;
                    let corners: Vec<&[[f32; 4]]> = c.chunks(px).collect();
                    let inner: Vec<Vec<[f32; 4]>> = match method {
                        Method::Network(name, w, _) => {
                            let rvi = rvi_cache.get(&(name.to_string(), *size)).map(Vec::as_slice);
                            let input = prepare_corners(&corners, w, px);
                            let out = match runner.as_mut() {
                                Some(Runner::Vulkan(nn)) => {
                                    if pi == 0 {
                                        nn.run(&input, rvi)?;
                                    }
                                    nn.run(&input, rvi)?.0
                                }
                                Some(Runner::Reference(g, storage)) => {
                                    reference_forward(g, w, &input, rvi, *storage)?
                                }
                                None => {
                                    return Err(TradeoffError::Invalid(format!(
                                        "{name}: no network set up"
                                    )))
                                }
                            };
                            finish_views(&out, w, px)
                        }
                        _ => inner_views()
                            .map(|v| {
                                bilinear_view([corners[0], corners[1], corners[2], corners[3]], v)
                            })
                            .collect(),
                    };
                    let mut full = vec![Vec::new(); VIEWS];
                    for (img, v) in inner.into_iter().zip(inner_views()) {
                        full[v] = img;
                    }
                    full
                }
            };
            let mut views = views;
            if let Some(b) = bound {
                let mut list: Vec<(usize, &mut [[f32; 4]])> = views
                    .iter_mut()
                    .enumerate()
                    .filter(|(v, img)| !img.is_empty() && !CORNERS.contains(v))
                    .map(|(v, img)| (v, img.as_mut_slice()))
                    .collect();
                let r = bound_views(&mut raycaster, &rig, march, &scene.tf, &mut list, b)?;
                rerendered_views += r.rerendered_views;
                rerendered_tiles += r.rerendered_tiles;
            }
            ms += t.elapsed().as_secs_f64() * 1e3;
            let t_px = (size0 * size0) as usize;
            for v in inner_views() {
                let img = resample(&views[v], s, size0 as usize);
                quality.add(
                    ViewMetrics::of(
                        &img,
                        &truth[v * t_px..(v + 1) * t_px],
                        size0 as usize,
                        size0 as usize,
                    )
                    .ok_or_else(|| {
                        TradeoffError::Invalid("views smaller than the SSIM window".into())
                    })?,
                );
            }
        }
        let runs = rigs.len() as f64;
        let quality = quality.mean();
        let (name, precision) = match method {
            Method::Full => ("ray cast 36".to_string(), None),
            Method::Bilinear => ("bilinear".to_string(), None),
            Method::Network(name, _, p) => (name.to_string(), Some(*p)),
            Method::Layers(l, sources, refine) => {
                let from = match sources {
                    SourceSet::Corners => String::new(),
                    SourceSet::Grid(v) if v.as_slice() == CORNERS => String::new(),
                    other => format!(" {other}"),
                };
                let refined = match refine {
                    None => String::new(),
                    Some(Refinement { alpha, floor: None }) => {
                        format!(" refined {alpha}, no floor")
                    }
                    Some(Refinement {
                        alpha,
                        floor: Some(f),
                    }) if *f == DEFAULT_REFINE_FLOOR => {
                        format!(" refined {alpha}")
                    }
                    Some(Refinement {
                        alpha,
                        floor: Some(f),
                    }) => {
                        format!(" refined {alpha}, floor {f}")
                    }
                };
                (format!("layers {l}{from}{refined}"), None)
            }
        };
        let name = match bound {
            Some(b) => format!("{name} + {}", bound_label(b)),
            None => name,
        };
        points.push(Point {
            method: name,
            size: *size,
            step_voxels: march.step_voxels,
            early_termination: march.early_termination,
            skip: march.skip,
            precision,
            ms_per_light_field: ms / runs,
            psnr_db: quality.psnr_db,
            ssim: quality.ssim,
            bound: *bound,
            rerendered_views: rerendered_views as f64 / runs,
            rerendered_tiles: rerendered_tiles as f64 / runs,
            pareto: false,
        });
        progress(n + 1, configs.len());
    }
    mark_pareto(&mut points);
    Ok(points)
}

/// A bound as a method suffix: `bound 40dB 1/64`.
pub fn bound_label(b: &BoundSettings) -> String {
    let mut parts = vec!["bound".to_string()];
    if let Some(e) = &b.bound {
        parts.extend(e.min_psnr_db.map(|p| format!("{p}dB")));
        parts.extend(e.max_error.map(|m| format!("max {m}")));
    }
    parts.push(format!("1/{}", b.probes.block * b.probes.block));
    parts.join(" ")
}

/// The points as CSV and as a Markdown table.
pub fn tables(points: &[Point]) -> (String, String) {
    let mut csv = String::from("method,size,step_voxels,early_termination,skip,precision,ms_per_light_field,psnr_db,ssim,pareto\n");
    let mut md = String::from("| method | size | step | early term. | skip | precision | ms / light field | PSNR dB | SSIM | Pareto |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for p in points {
        let prec = p.precision.map_or("", |q| q.name());
        csv.push_str(&format!(
            "{},{},{},{},{},{},{:.2},{:.3},{:.5},{}\n",
            p.method,
            p.size,
            p.step_voxels,
            p.early_termination,
            p.skip,
            prec,
            p.ms_per_light_field,
            p.psnr_db,
            p.ssim,
            p.pareto
        ));
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {:.1} | {:.2} | {:.4} | {} |\n",
            p.method,
            p.size,
            p.step_voxels,
            p.early_termination,
            if p.skip { "on" } else { "off" },
            prec,
            p.ms_per_light_field,
            p.psnr_db,
            p.ssim,
            if p.pareto { "yes" } else { "" }
        ));
    }
    (csv, md)
}

/// PSNR and SSIM against ms per light field, a series per method, the front joined.
pub fn plot(path: &Path, points: &[Point], title: &str) -> Result<(), TradeoffError> {
    let panel = |metric: &str, get: fn(&Point) -> f64| {
        let mut methods: Vec<String> = points.iter().map(|p| p.method.clone()).collect();
        methods.dedup();
        methods.sort();
        methods.dedup();
        let mut series: Vec<Series> = methods
            .iter()
            .map(|m| Series {
                label: m.clone(),
                points: points
                    .iter()
                    .filter(|p| &p.method == m)
                    .map(|p| (p.ms_per_light_field, get(p)))
                    .collect(),
                mark: Mark::Points,
                emphasis: false,
            })
            .collect();
        // The front of this metric.
        let mut front: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| {
                !points.iter().any(|o| {
                    o.ms_per_light_field <= p.ms_per_light_field
                        && get(o) >= get(p)
                        && (o.ms_per_light_field < p.ms_per_light_field || get(o) > get(p))
                })
            })
            .map(|p| (p.ms_per_light_field, get(p)))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        // A line only: the points on it keep their method's colour.
        series.push(Series {
            label: "Pareto front".into(),
            points: front,
            mark: Mark::Line,
            emphasis: true,
        });
        Panel {
            title: format!("{title}: {metric} against time"),
            x_label: "ms per light field (log)".into(),
            y_label: metric.into(),
            log_x: true,
            series,
        }
    };
    let panels = [panel("PSNR (dB)", |p| p.psnr_db), panel("SSIM", |p| p.ssim)];
    Ok(write_png(path, &panels, 900, 900)?)
}
