//! `lfsn eval`: SSIM, PSNR and MSE of the synthesised views on a data set's test split, per
//! view and averaged over the 32, next to the baseline of blending the 4 corners bilinearly;
//! writes a per-view table and a mosaic of mean absolute errors.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;

use super::profile::parse_precision;
use super::{open_device, print_json, CliError};
use std::sync::Arc;

use crate::bound::{bound_views, BoundReport, BoundSettings, ErrorBound, ProbePattern};
use crate::dataset::{light_fields, Manifest, Placement};
use crate::eval::{
    bilinear_view, calibrate, map_mean, max_error, psnr, CalibrationPoint, GpuSsim, MetricSums,
    ViewMetrics,
};
use crate::fsio::atomic_write;
use crate::gpu::Device;
use crate::layered::{LayeredSettings, LayeredSynth};
use crate::net::{
    fastest_precision, finish_views, prepare_corners, reference_forward, GpuNet, Graph,
    OutputActivity, Precision, Storage, Weights,
};
use crate::plot::{Mark, Panel, Series};
use crate::render::{inner_views, CORNERS, GRID, VIEWS};
use crate::render::{ClipPlane, MarchSettings, Raycaster, Rig, MAX_CLIP_PLANES, MAX_LAYERS};
use crate::scene::Scene;

/// Test light fields over which the last convolutions' dead output channels are counted (on
/// the reference path: a second forward pass each).
const ACTIVITY_FIELDS: usize = 8;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Network weights (safetensors).
    #[arg(long)]
    weights: PathBuf,
    /// A data set directory (from `lfsn dataset`).
    #[arg(long)]
    data: PathBuf,
    #[arg(long, value_parser = parse_precision)]
    precision: Option<Precision>,
    /// Run the network on the reference backend.
    #[arg(long)]
    reference: bool,
    /// Also score layered synthesis in these numbers of layers (comma-separated) from the
    /// corners (its defaults otherwise), ray cast from the data set's scene at each test light
    /// field's placement. The first count is the one probed and bounded.
    #[arg(long, value_delimiter = ',')]
    layers: Vec<u32>,
    /// Also score layered synthesis refined at these alphas (see `synth --refine`;
    /// comma-separated), in the first number of layers: each is one more method, probed and
    /// bounded like the others.
    #[arg(long = "layer-refine", value_delimiter = ',')]
    layer_refine: Vec<f32>,
    /// The refined layers' floor (see `synth --refine-floor`): an alpha, or `off`.
    #[arg(long = "layer-refine-floor", value_name = "ALPHA|off", value_parser = super::synth::parse_refine_floor,
        requires = "layer_refine",
        default_value_t = super::synth::RefineFloor(Some(crate::layered::DEFAULT_REFINE_FLOOR)))]
    layer_refine_floor: super::synth::RefineFloor,
    /// Calibrate probe rays: for each method, each synthesised view's probe estimate at these
    /// probe blocks (one probe per N x N pixels, comma-separated) beside its true error;
    /// writes calibration.csv and calibration.png.
    #[arg(long, value_delimiter = ',')]
    probe_blocks: Vec<u32>,
    /// Bound every method's views (see `synth --max-error`) with the first probe block (8
    /// without --probe-blocks) and score what is returned; the calibration's miss rates are
    /// counted at its PSNR floor (40 dB without one).
    #[arg(long, value_parser = ErrorBound::parse)]
    max_error: Option<ErrorBound>,
    /// Side of the tiles the bound ray casts, pixels.
    #[arg(long, default_value_t = 16)]
    bound_tile: u32,
    /// Where the per-view table and the error mosaic go.
    #[arg(long, default_value = "eval-out")]
    out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// Synthesised views, premultiplied RGBA each.
type Views = Vec<Vec<[f32; 4]>>;

/// The data set's scene ray cast at each test light field's placement (camera and inspection
/// plane), as the data set was rendered: for layered synthesis and for probe rays.
struct PlacedScene {
    scene: Scene,
    raycaster: Raycaster,
    rig: Rig,
    /// Layered synthesis, when asked for, with one setting per layer count and then one per
    /// refinement alpha.
    layered: Option<LayeredSynth>,
    layer_settings: Vec<LayeredSettings>,
    /// ms over all light fields: ray casting the 4 corners as plain views (what the networks
    /// and bilinear blending start from), and layered synthesis per setting.
    corners_ms: f64,
    layered_ms: Vec<f64>,
    /// ms over all light fields of computing the illumination volume of global illumination:
    /// once per placement, before any method is timed, and charged to none of them.
    illumination_ms: f64,
}

impl PlacedScene {
    fn new(
        manifest: &Manifest,
        device: Option<&Arc<Device>>,
        layers: &[u32],
        refinements: &[f32],
        refine_floor: Option<f32>,
    ) -> Result<Self, CliError> {
        let scene = Scene::open(&manifest.scene, &super::settings().data_dir)?;
        let volume = Arc::new(scene.load_volume()?);
        let raycaster = match device {
            Some(d) => Raycaster::vulkan(d, &volume)?,
            None => Raycaster::reference(volume.clone()),
        };
        let mut rig = scene.rig_for(volume.extent_mm());
        (rig.width, rig.height) = (manifest.size, manifest.size);
        if layers.is_empty() && !refinements.is_empty() {
            return Err(CliError::Usage(
                "--layer-refine refines layered synthesis: it needs --layers".into(),
            ));
        }
        for &alpha in refinements {
            crate::layered::check_refinement(Some(alpha))
                .map_err(|e| CliError::Usage(format!("--layer-refine {alpha}: {e}")))?;
        }
        let layered = match layers {
            [] => None,
            _ => Some(LayeredSynth::new(device)?),
        };
        let counts = layers.iter().map(|&n| LayeredSettings {
            layers: n,
            ..Default::default()
        });
        let refined = refinements.iter().map(|&alpha| LayeredSettings {
            layers: layers[0],
            refine: Some(alpha),
            refine_floor,
            ..Default::default()
        });
        let layer_settings: Vec<LayeredSettings> = counts.chain(refined).collect();
        if let Some(n) = layers.iter().find(|n| !(1..=MAX_LAYERS).contains(*n)) {
            return Err(CliError::Usage(format!(
                "--layers {n}: a layer count is 1..={MAX_LAYERS}"
            )));
        }
        Ok(PlacedScene {
            scene,
            raycaster,
            rig,
            layered,
            layered_ms: vec![0.0; layer_settings.len()],
            layer_settings,
            corners_ms: 0.0,
            illumination_ms: 0.0,
        })
    }

    /// The rig and march of the light field at `p`.
    fn at(&self, p: &Placement) -> (Rig, MarchSettings) {
        let rig = Rig {
            azimuth_deg: p.azimuth_deg,
            elevation_deg: p.elevation_deg,
            distance: p.distance_mm,
            ..self.rig.clone()
        };
        let mut march = self.scene.march;
        march.clip = [None; MAX_CLIP_PLANES];
        march.clip[0] = p.clip.map(|(normal, offset)| ClipPlane { normal, offset });
        (rig, march)
    }

    /// The 32 inner views of the light field at `p`, by layered synthesis with setting number
    /// `k`, and their ms (ray casting the sources included).
    fn layered_inner(&mut self, p: &Placement, k: usize) -> Result<(Views, f64), CliError> {
        let (rig, march) = self.at(p);
        let synth = self
            .layered
            .as_mut()
            .expect("layered synthesis was asked for");
        let inner: Vec<usize> = inner_views().collect();
        let out = synth.synthesise(
            &mut self.raycaster,
            &rig,
            &march,
            &self.scene.tf,
            &self.layer_settings[k],
            &inner,
        )?;
        self.layered_ms[k] += out.info.timings.total_ms;
        Ok((out.views, out.info.timings.total_ms))
    }

    /// Ray casts the 4 corners of the light field at `p` as plain views, for their time (the
    /// data set already holds the images).
    fn time_corners(&mut self, p: &Placement) -> Result<(), CliError> {
        let (rig, march) = self.at(p);
        let t = Instant::now();
        let (_, timings) = self
            .raycaster
            .render(&rig, &CORNERS, &march, &self.scene.tf)?;
        // The first render at a placement recomputes the illumination volume, which every
        // method's sources need alike; the layered runs after it find it ready.
        self.corners_ms += t.elapsed().as_secs_f64() * 1e3 - timings.illumination_ms;
        self.illumination_ms += timings.illumination_ms;
        Ok(())
    }

    /// Probes (and with `settings.bound`, bounds) the 32 inner `views` of the light field at `p`.
    fn bound(
        &mut self,
        p: &Placement,
        views: &mut [Vec<[f32; 4]>],
        settings: &BoundSettings,
    ) -> Result<BoundReport, CliError> {
        let (rig, march) = self.at(p);
        let mut list: Vec<(usize, &mut [[f32; 4]])> = inner_views()
            .zip(views.iter_mut().map(Vec::as_mut_slice))
            .collect();
        Ok(bound_views(
            &mut self.raycaster,
            &rig,
            &march,
            &self.scene.tf,
            &mut list,
            settings,
        )?)
    }
}

/// One method's views under the bound, over the test light fields.
#[derive(Default, serde::Serialize)]
struct Bounded {
    views: usize,
    /// True PSNR (all pixels) of the returned views.
    mean_psnr_db: f64,
    worst_psnr_db: f64,
    /// Views below the floor in truth after the bound (misses), and 2 dB or more below it.
    below_floor: usize,
    below_floor_by_2db: usize,
    rerendered_views: usize,
    rerendered_tiles: usize,
    /// Mean ms per light field: the unbounded synthesis, the probes, the choice of tiles and
    /// the ray casting of what broke the bound.
    synth_ms: f64,
    probes_ms: f64,
    select_ms: f64,
    rerender_ms: f64,
}

/// The means of `s` as JSON: ssim, psnr_db, mse.
fn json_of(s: &MetricSums) -> serde_json::Value {
    serde_json::to_value(s.mean()).unwrap_or_default()
}

pub fn run(a: EvalArgs) -> Result<(), CliError> {
    let start = Instant::now();
    let weights = Weights::open(&a.weights)?;
    let manifest = Manifest::open(&a.data)?;
    if weights.model.has_volume_branch() && weights.rvi_count != manifest.rvi_count {
        return Err(CliError::Usage(format!(
            "the weights take {} ranked volume images, the data set has {}",
            weights.rvi_count, manifest.rvi_count
        )));
    }
    let size = manifest.size as usize;
    let px = size * size;
    if size < crate::eval::SSIM_WINDOW {
        return Err(CliError::Usage(format!(
            "views of {size}x{size} are smaller than the SSIM window"
        )));
    }
    let graph =
        Graph::new(weights.model, size, size, weights.rvi_count).map_err(CliError::Usage)?;
    let device = if a.reference {
        None
    } else {
        Some(open_device()?)
    };
    let precision = match (&device, a.precision) {
        (_, Some(p)) => p,
        (Some(d), None) => fastest_precision(d)?,
        (None, None) => Precision::F32,
    };
    // SSIM runs on the device when there is one (kernels/ssim.comp), else on the CPU.
    let mut gpu_ssim = match &device {
        Some(d) => Some(GpuSsim::new(d)?),
        None => None,
    };
    let mut metrics =
        |img: &[[f32; 4]], truth: &[[f32; 4]]| -> Result<Option<ViewMetrics>, CliError> {
            let Some(mut m) = ViewMetrics::of(img, truth, size, size) else {
                return Ok(None);
            };
            if let Some(g) = gpu_ssim.as_mut() {
                if let Some(map) = g.map(img, truth, size, size)? {
                    m.ssim = map_mean(&map);
                }
            }
            Ok(Some(m))
        };
    let mut net = match &device {
        Some(d) => Some(GpuNet::new(d, graph.clone(), &weights, precision)?),
        None => None,
    };
    let probing = !a.probe_blocks.is_empty() || a.max_error.is_some();
    let mut placed = if !a.layers.is_empty() || !a.layer_refine.is_empty() || probing {
        Some(PlacedScene::new(
            &manifest,
            device.as_ref(),
            &a.layers,
            &a.layer_refine,
            a.layer_refine_floor.0,
        )?)
    } else {
        None
    };
    let layered = !a.layers.is_empty();
    let defaults = BoundSettings::default();
    let bound_settings = a.max_error.map(|b| BoundSettings {
        bound: Some(b),
        probes: ProbePattern {
            block: a
                .probe_blocks
                .first()
                .copied()
                .unwrap_or(defaults.probes.block),
            seed: 0,
        },
        tile: a.bound_tile,
        ..defaults
    });
    for block in &a.probe_blocks {
        ProbePattern {
            block: *block,
            seed: 0,
        }
        .validate()
        .map_err(CliError::Usage)?;
    }
    if let Some(b) = &bound_settings {
        b.validate().map_err(CliError::Usage)?;
    }
    let floor_db = a.max_error.and_then(|b| b.min_psnr_db).unwrap_or(40.0);
    let mut points: Vec<CalibrationPoint> = Vec::new();
    // The methods probed and bounded: the network, bilinear blending, layered synthesis in the
    // first layer count, and that refined at each alpha.
    let refined_names: Vec<String> = a
        .layer_refine
        .iter()
        .map(|alpha| format!("layers refined {alpha}"))
        .collect();
    let mut method_names: Vec<String> = vec!["network".into(), "bilinear".into()];
    if layered {
        method_names.push("layers".into());
    }
    method_names.extend(refined_names.iter().cloned());
    let mut bounded: Vec<(String, Bounded)> = method_names
        .iter()
        .map(|m| (m.clone(), Bounded::default()))
        .collect();
    // Per layered setting (layer counts, then refinements); per view only for the first.
    let mut per_view_lay = vec![MetricSums::default(); VIEWS];
    let mut all_lay = vec![MetricSums::default(); a.layers.len() + a.layer_refine.len()];
    let (mut net_ms_sum, mut blend_ms_sum) = (0.0f64, 0.0f64);
    let mut per_view_net = vec![MetricSums::default(); VIEWS];
    let mut per_view_bil = vec![MetricSums::default(); VIEWS];
    let (mut all_net, mut all_bil) = (MetricSums::default(), MetricSums::default());
    let mut mae = vec![vec![0.0f64; px]; VIEWS];
    let mut test_fields = 0usize;
    let mut activity = OutputActivity::new(&graph);
    for field in light_fields(&a.data, &manifest, false) {
        let field = field?;
        test_fields += 1;
        let view = |v: usize| field.view(v);
        let corners: Vec<&[[f32; 4]]> = CORNERS.iter().map(|&c| view(c)).collect();
        let input = prepare_corners(&corners, &weights, px);
        let rvi = weights.model.rvi_order().map(|o| field.rvi(o));
        let t_net = Instant::now();
        let output = match net.as_mut() {
            Some(n) => n.run(&input, rvi)?.0,
            None => reference_forward(
                &graph,
                &weights,
                &input,
                rvi,
                Storage::for_reference(precision)?,
            )?,
        };
        if activity.inputs() < ACTIVITY_FIELDS {
            activity.add(&graph, &weights, &input, rvi)?;
        }
        let synthesised = finish_views(&output, &weights, px);
        let net_ms = t_net.elapsed().as_secs_f64() * 1e3;
        let placement = field.placement();
        let t_blend = Instant::now();
        let blended: Vec<Vec<[f32; 4]>> = inner_views()
            .map(|v| bilinear_view([corners[0], corners[1], corners[2], corners[3]], v))
            .collect();
        let blend_ms = t_blend.elapsed().as_secs_f64() * 1e3;
        net_ms_sum += net_ms;
        blend_ms_sum += blend_ms;
        let mut methods = vec![
            (method_names[0].as_str(), synthesised.clone(), net_ms),
            (method_names[1].as_str(), blended, blend_ms),
        ];
        if let Some(l) = placed.as_mut().filter(|_| layered) {
            l.time_corners(placement)?;
            for (k, all) in all_lay.iter_mut().enumerate() {
                let (views, ms) = l.layered_inner(placement, k)?;
                for (img, v) in views.iter().zip(inner_views()) {
                    if let Some(m) = metrics(img, view(v))? {
                        if k == 0 {
                            per_view_lay[v].add(m);
                        }
                        all.add(m);
                    }
                }
                if k == 0 {
                    methods.push((method_names[2].as_str(), views, ms));
                } else if let Some(r) = k.checked_sub(a.layers.len()) {
                    methods.push((refined_names[r].as_str(), views, ms));
                }
            }
        }
        if let Some(l) = placed.as_mut().filter(|_| probing) {
            for (name, views, synth_ms) in &mut methods {
                for &block in &a.probe_blocks {
                    let settings = BoundSettings {
                        bound: None,
                        probes: ProbePattern { block, seed: 0 },
                        ..defaults
                    };
                    let r = l.bound(placement, views, &settings)?;
                    for ((rep, img), v) in r.views.iter().zip(views.iter()).zip(inner_views()) {
                        points.push(CalibrationPoint {
                            method: name.to_string(),
                            light_field: placement.index,
                            view: v,
                            block,
                            true_psnr_db: psnr(img, view(v)),
                            true_max: max_error(img, view(v)),
                            probe_psnr_db: rep.probe_error.psnr_db,
                            probe_max: rep.probe_error.max,
                        });
                    }
                }
                if let Some(settings) = &bound_settings {
                    let r = l.bound(placement, views, settings)?;
                    let b = &mut bounded.iter_mut().find(|(m, _)| m == name).unwrap().1;
                    for (img, v) in views.iter().zip(inner_views()) {
                        let p = psnr(img, view(v)).min(100.0);
                        b.views += 1;
                        b.mean_psnr_db += p;
                        b.worst_psnr_db = if b.views == 1 {
                            p
                        } else {
                            b.worst_psnr_db.min(p)
                        };
                        b.below_floor += usize::from(p < floor_db);
                        b.below_floor_by_2db += usize::from(p < floor_db - 2.0);
                    }
                    b.rerendered_views += r.rerendered_views;
                    b.rerendered_tiles += r.rerendered_tiles;
                    b.synth_ms += *synth_ms;
                    b.probes_ms += r.timings.probes_ms;
                    b.select_ms += r.timings.select_ms;
                    b.rerender_ms += r.timings.rerender_ms;
                }
            }
        }
        for (img, v) in synthesised.iter().zip(inner_views()) {
            let truth = view(v);
            let m = metrics(img, truth)?.unwrap_or(ViewMetrics {
                ssim: 0.0,
                psnr_db: 0.0,
                mse: 0.0,
            });
            per_view_net[v].add(m);
            all_net.add(m);
            let blend = bilinear_view([corners[0], corners[1], corners[2], corners[3]], v);
            if let Some(b) = metrics(&blend, truth)? {
                per_view_bil[v].add(b);
                all_bil.add(b);
            }
            for (e, (x, t)) in mae[v].iter_mut().zip(img.iter().zip(truth)) {
                *e += (0..3).map(|c| f64::from((x[c] - t[c]).abs())).sum::<f64>() / 3.0;
            }
        }
    }
    if test_fields == 0 {
        return Err(CliError::Usage(format!(
            "{}: the data set has no test light fields",
            a.data.display()
        )));
    }
    std::fs::create_dir_all(&a.out)
        .map_err(|e| CliError::Usage(format!("{}: {e}", a.out.display())))?;
    let mut csv =
        String::from("view,row,col,ssim,psnr_db,mse,bilinear_ssim,bilinear_psnr_db,bilinear_mse\n");
    let mut rows = Vec::new();
    for v in inner_views() {
        let (n, b) = (json_of(&per_view_net[v]), json_of(&per_view_bil[v]));
        csv.push_str(&format!(
            "{v},{},{},{:.6},{:.4},{:.4},{:.6},{:.4},{:.4}\n",
            v / GRID,
            v % GRID,
            n["ssim"].as_f64().unwrap_or(0.0),
            n["psnr_db"].as_f64().unwrap_or(0.0),
            n["mse"].as_f64().unwrap_or(0.0),
            b["ssim"].as_f64().unwrap_or(0.0),
            b["psnr_db"].as_f64().unwrap_or(0.0),
            b["mse"].as_f64().unwrap_or(0.0)
        ));
        let mut row = serde_json::json!({ "view": v, "network": n, "bilinear": b });
        if layered {
            row["layers"] = json_of(&per_view_lay[v]);
        }
        rows.push(row);
    }
    let table = a.out.join("per_view.csv");
    atomic_write(&table, csv.as_bytes())
        .map_err(|e| CliError::Usage(format!("{}: {e}", table.display())))?;
    // Mean absolute error per view as a 6 x 6 grey mosaic (white = 0.25 or more).
    let mut mosaic = vec![0u8; GRID * size * GRID * size];
    for (v, m) in mae.iter().enumerate() {
        let (r, c) = (v / GRID, v % GRID);
        for (i, e) in m.iter().enumerate() {
            let g = (e / test_fields as f64 / 0.25).clamp(0.0, 1.0) * 255.0;
            mosaic[(r * size + i / size) * GRID * size + c * size + i % size] = g as u8;
        }
    }
    let png = a.out.join("mae.png");
    let mut bytes = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut bytes),
        &mosaic,
        (GRID * size) as u32,
        (GRID * size) as u32,
        image::ExtendedColorType::L8,
    )
    .map_err(|e| CliError::Usage(format!("{}: {e}", png.display())))?;
    atomic_write(&png, &bytes).map_err(|e| CliError::Usage(format!("{}: {e}", png.display())))?;
    let dead = activity.dead(&graph);
    let dead_json: Vec<serde_json::Value> = dead
        .iter()
        .map(|(conv, ch)| serde_json::json!({ "conv": conv, "count": ch.len(), "channels": ch }))
        .collect();
    let summary = serde_json::json!({
        "weights": a.weights, "model": weights.model, "data": a.data, "precision": precision,
        "backend": if device.is_some() { "vulkan" } else { "reference" },
        "ssim_on": if gpu_ssim.is_some() { "vulkan" } else { "cpu" },
        "test_light_fields": test_fields, "size": size,
        "network": json_of(&all_net), "bilinear": json_of(&all_bil), "per_view": rows,
        "dead_output_channels": dead_json, "activity_light_fields": activity.inputs(),
        "total_ms": start.elapsed().as_secs_f64() * 1e3,
    });
    let mut summary = summary;
    let n_fields = test_fields as f64;
    summary["network"]["ms_per_light_field"] = serde_json::json!(net_ms_sum / n_fields);
    summary["bilinear"]["ms_per_light_field"] = serde_json::json!(blend_ms_sum / n_fields);
    if let Some(l) = placed.as_ref().filter(|_| layered) {
        // The networks and bilinear blending start from the corners the data set holds; a
        // light field by them also costs ray casting those.
        summary["raycast_corners_ms_per_light_field"] = serde_json::json!(l.corners_ms / n_fields);
        summary["illumination_ms_per_light_field"] =
            serde_json::json!(l.illumination_ms / n_fields);
        let mut by_setting: Vec<serde_json::Value> = l
            .layer_settings
            .iter()
            .zip(&all_lay)
            .zip(&l.layered_ms)
            .map(|((settings, sums), ms)| {
                let mut j = json_of(sums);
                j["settings"] = serde_json::to_value(settings).unwrap_or_default();
                j["ms_per_light_field"] = serde_json::json!(ms / n_fields);
                j
            })
            .collect();
        let refined = by_setting.split_off(a.layers.len());
        summary["layers"] = by_setting[0].clone();
        summary["layers_by_count"] = serde_json::Value::Array(by_setting);
        summary["layers_refined"] = serde_json::Value::Array(refined);
    }
    if !points.is_empty() {
        write_calibration(&a.out, &points)?;
        summary["calibration"] =
            serde_json::to_value(calibrate(&points, floor_db)).unwrap_or_default();
    }
    if let Some(settings) = &bound_settings {
        let n = test_fields as f64;
        for (_, b) in &mut bounded {
            b.mean_psnr_db /= b.views.max(1) as f64;
            for ms in [
                &mut b.synth_ms,
                &mut b.probes_ms,
                &mut b.select_ms,
                &mut b.rerender_ms,
            ] {
                *ms /= n;
            }
        }
        let mut by_method = serde_json::Map::new();
        for (m, b) in &bounded {
            by_method.insert(m.to_string(), serde_json::to_value(b).unwrap_or_default());
        }
        summary["bounded"] = serde_json::json!({
            "settings": settings, "floor_db": floor_db, "methods": by_method,
        });
    }
    if a.json {
        print_json(&summary);
    } else {
        eprintln!(
            "{} on {test_fields} test light fields: SSIM {:.4} PSNR {:.2} dB (bilinear blending {:.4} / {:.2} dB) -> {}",
            weights.model.name(),
            summary["network"]["ssim"].as_f64().unwrap_or(0.0),
            summary["network"]["psnr_db"].as_f64().unwrap_or(0.0),
            summary["bilinear"]["ssim"].as_f64().unwrap_or(0.0),
            summary["bilinear"]["psnr_db"].as_f64().unwrap_or(0.0),
            a.out.display()
        );
        for (m, b) in bounded.iter().filter(|_| bound_settings.is_some()) {
            eprintln!(
                "{m} under the bound: worst view {:.2} dB, {} of {} views below {floor_db} dB; {} views and {} tiles ray cast; ms per light field: synthesis {:.1}, probes {:.1}, ray casting {:.1}",
                b.worst_psnr_db, b.below_floor, b.views, b.rerendered_views, b.rerendered_tiles,
                b.synth_ms, b.probes_ms, b.rerender_ms
            );
        }
        // Each layered setting: the layer counts, then the refinements in the first count.
        let labels = a
            .layers
            .iter()
            .map(|n| format!("layered synthesis ({n} layers)"))
            .chain(
                refined_names
                    .iter()
                    .map(|name| format!("{name} ({} layers)", a.layers[0])),
            );
        let scored = ["layers_by_count", "layers_refined"]
            .iter()
            .flat_map(|k| summary[*k].as_array().map(Vec::as_slice).unwrap_or(&[]));
        for (label, j) in labels.zip(scored) {
            eprintln!(
                "{label}: SSIM {:.4} PSNR {:.2} dB, {:.1} ms per light field",
                j["ssim"].as_f64().unwrap_or(0.0),
                j["psnr_db"].as_f64().unwrap_or(0.0),
                j["ms_per_light_field"].as_f64().unwrap_or(0.0),
            );
        }
        for (conv, ch) in &dead {
            eprintln!(
                "{conv}: {} of the output channels dead over the first {} test light fields {ch:?}",
                ch.len(),
                activity.inputs()
            );
        }
    }
    Ok(())
}

/// calibration.csv (every point) and calibration.png (probe PSNR against true PSNR, a panel
/// per probe block, a series per method, the diagonal in black).
fn write_calibration(out: &Path, points: &[CalibrationPoint]) -> Result<(), CliError> {
    let mut csv = String::from(
        "method,light_field,view,block,true_psnr_db,probe_psnr_db,true_max,probe_max\n",
    );
    for p in points {
        csv.push_str(&format!(
            "{},{},{},{},{:.4},{:.4},{:.3},{:.3}\n",
            p.method,
            p.light_field,
            p.view,
            p.block,
            p.true_psnr_db.min(100.0),
            p.probe_psnr_db,
            p.true_max,
            p.probe_max
        ));
    }
    let path = out.join("calibration.csv");
    atomic_write(&path, csv.as_bytes())
        .map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?;
    let mut blocks: Vec<u32> = points.iter().map(|p| p.block).collect();
    blocks.dedup();
    blocks.sort_unstable();
    blocks.dedup();
    let mut methods: Vec<&str> = Vec::new();
    for p in points {
        if !methods.contains(&p.method.as_str()) {
            methods.push(&p.method);
        }
    }
    let panels: Vec<Panel> = blocks
        .iter()
        .map(|&block| {
            let mut series: Vec<Series> = methods
                .iter()
                .map(|m| Series {
                    label: m.to_string(),
                    points: points
                        .iter()
                        .filter(|p| p.block == block && p.method == *m)
                        .map(|p| (p.true_psnr_db.min(100.0), p.probe_psnr_db))
                        .collect(),
                    mark: Mark::Points,
                    emphasis: false,
                })
                .collect();
            let (lo, hi) = points
                .iter()
                .filter(|p| p.block == block)
                .map(|p| p.true_psnr_db.min(100.0))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                });
            series.push(Series {
                label: "estimate = truth".into(),
                points: vec![(lo, lo), (hi, hi)],
                mark: Mark::Line,
                emphasis: true,
            });
            Panel {
                title: format!("probe estimate against truth, 1 probe per {block}x{block} pixels"),
                x_label: "true PSNR over all pixels (dB)".into(),
                y_label: "PSNR at the probes (dB)".into(),
                log_x: false,
                series,
            }
        })
        .collect();
    let png = out.join("calibration.png");
    crate::plot::write_png(&png, &panels, 900, 420 * panels.len() as u32)
        .map_err(|e| CliError::Usage(e.to_string()))
}
