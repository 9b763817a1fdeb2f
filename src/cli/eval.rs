//! `lfsn eval`: SSIM, PSNR and MSE of the synthesised views on a data set's test split, per
//! view and averaged over the 32, next to the baseline of blending the 4 corners bilinearly;
//! writes a per-view table and a mosaic of mean absolute errors.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use super::profile::parse_precision;
use super::{open_device, print_json, CliError};
use std::sync::Arc;

use crate::dataset::{light_fields, Manifest, Placement};
use crate::eval::{bilinear_view, map_mean, GpuSsim, MetricSums, ViewMetrics};
use crate::fsio::atomic_write;
use crate::gpu::Device;
use crate::layered::{LayeredSettings, LayeredSynth};
use crate::net::{
    fastest_precision, finish_views, prepare_corners, reference_forward, GpuNet, Graph,
    OutputActivity, Precision, Storage, Weights,
};
use crate::render::{inner_views, CORNERS, GRID, VIEWS};
use crate::render::{ClipPlane, Raycaster, Rig, MAX_CLIP_PLANES};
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
    /// Also score layered synthesis in this many layers from the corners (its defaults otherwise),
    /// ray cast from the data set's scene at each test light field's placement.
    #[arg(long)]
    layers: Option<u32>,
    /// Where the per-view table and the error mosaic go.
    #[arg(long, default_value = "eval-out")]
    out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// Layered synthesis of a data set's test light fields: the corners ray cast in layers from the
/// data set's scene at each light field's placement (camera and inspection plane), as the data
/// set was rendered.
struct LayeredEval {
    scene: Scene,
    raycaster: Raycaster,
    synth: LayeredSynth,
    rig: Rig,
    settings: LayeredSettings,
    ms: f64,
}

impl LayeredEval {
    fn new(
        manifest: &Manifest,
        device: Option<&Arc<Device>>,
        layers: u32,
    ) -> Result<Self, CliError> {
        let scene = Scene::open(&manifest.scene)?;
        let volume = Arc::new(scene.load_volume()?);
        let raycaster = match device {
            Some(d) => Raycaster::vulkan(d, &volume)?,
            None => Raycaster::reference(volume.clone()),
        };
        let mut rig = scene.rig_for(volume.extent_mm());
        (rig.width, rig.height) = (manifest.size, manifest.size);
        Ok(LayeredEval {
            scene,
            raycaster,
            synth: LayeredSynth::new(device)?,
            rig,
            settings: LayeredSettings {
                layers,
                ..Default::default()
            },
            ms: 0.0,
        })
    }

    /// The 32 inner views of the light field at `p`.
    fn inner(&mut self, p: &Placement) -> Result<Vec<Vec<[f32; 4]>>, CliError> {
        let rig = Rig {
            azimuth_deg: p.azimuth_deg,
            elevation_deg: p.elevation_deg,
            distance: p.distance_mm,
            ..self.rig.clone()
        };
        let mut march = self.scene.march;
        march.clip = [None; MAX_CLIP_PLANES];
        march.clip[0] = p.clip.map(|(normal, offset)| ClipPlane { normal, offset });
        let inner: Vec<usize> = inner_views().collect();
        let out = self.synth.synthesise(
            &mut self.raycaster,
            &rig,
            &march,
            &self.scene.tf,
            &self.settings,
            &inner,
        )?;
        self.ms += out.timings.total_ms;
        Ok(out.views)
    }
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
    let mut layered = match a.layers {
        Some(n) => Some(LayeredEval::new(&manifest, device.as_ref(), n)?),
        None => None,
    };
    let mut per_view_lay = vec![MetricSums::default(); VIEWS];
    let mut all_lay = MetricSums::default();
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
        if let Some(l) = layered.as_mut() {
            let views = l.inner(&field.shard.placements[field.index])?;
            for (img, v) in views.iter().zip(inner_views()) {
                if let Some(m) = metrics(img, view(v))? {
                    per_view_lay[v].add(m);
                    all_lay.add(m);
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
        if layered.is_some() {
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
    if let Some(l) = &layered {
        summary["layers"] = json_of(&all_lay);
        summary["layers"]["settings"] = serde_json::to_value(&l.settings).unwrap_or_default();
        summary["layers"]["ms_per_light_field"] = serde_json::json!(l.ms / test_fields as f64);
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
        if layered.is_some() {
            eprintln!(
                "layered synthesis ({} layers): SSIM {:.4} PSNR {:.2} dB",
                a.layers.unwrap_or(0),
                summary["layers"]["ssim"].as_f64().unwrap_or(0.0),
                summary["layers"]["psnr_db"].as_f64().unwrap_or(0.0),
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
