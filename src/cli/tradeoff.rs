//! `lfsn tradeoff`: what accuracy costs in time on a scene: the sweep of src/tradeoff written
//! as a CSV and a Markdown table and a PNG plot of PSNR and SSIM against ms per light field
//! with the Pareto front.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::Args;

use super::profile::parse_precision;
use super::{open_device, print_json, CliError};
use crate::bound::{BoundSettings, ErrorBound, ProbePattern};
use crate::fsio::atomic_write;
use crate::gpu::Device;
use crate::layered::SourceSet;
use crate::net::{fastest_precision, Precision, Weights};
use crate::scene::Scene;
use crate::tradeoff::{plot, run as sweep_run, tables, Point, Sweep};

fn list<T: std::str::FromStr>(s: &str) -> Result<Vec<T>, String> {
    s.split(',')
        .map(|t| {
            t.trim()
                .parse::<T>()
                .map_err(|_| format!("{t:?} in {s:?} is not a number"))
        })
        .collect()
}

/// As `list`, where "" is no values.
fn optional_list<T: std::str::FromStr>(s: &str) -> Result<Vec<T>, String> {
    if s.trim().is_empty() {
        Ok(Vec::new())
    } else {
        list(s)
    }
}

fn precisions(s: &str) -> Result<Vec<Precision>, String> {
    s.split(',').map(|t| parse_precision(t.trim())).collect()
}

#[derive(Args, Debug)]
pub struct TradeoffArgs {
    /// A scene (TOML file or built-in name).
    #[arg(long)]
    scene: String,
    /// Network weights to include (repeatable); the name shown is the file's stem.
    #[arg(long)]
    weights: Vec<PathBuf>,
    /// Output directory: tradeoff.csv, tradeoff.md, tradeoff.png, tradeoff.json.
    #[arg(long)]
    out: PathBuf,
    /// Image sizes, largest first (the ground truth is rendered at the first).
    #[arg(long, value_parser = list::<u32>, default_value = "128,64")]
    sizes: std::vec::Vec<u32>,
    /// Ray-caster steps in voxels, the default first.
    #[arg(long, value_parser = list::<f32>, default_value = "0.5,1,2,0.25")]
    steps: std::vec::Vec<f32>,
    /// Early-termination thresholds, the default first.
    #[arg(long, value_parser = list::<f32>, default_value = "0.99,0.9,0.95,1")]
    terminations: std::vec::Vec<f32>,
    /// Network precisions [default: f32 and the device's fastest].
    #[arg(long, value_parser = precisions)]
    precisions: Option<std::vec::Vec<Precision>>,
    /// Depth layers of layered synthesis, one point each ("" for none).
    #[arg(long, value_parser = optional_list::<u32>, default_value = "4,8")]
    layers: std::vec::Vec<u32>,
    /// Source sets of layered synthesis (as `synth --sources` takes them; repeatable), one point
    /// each per layer count.
    #[arg(long = "layer-sources", default_values_t = [SourceSet::default(), SourceSet::Centre])]
    layer_sources: Vec<SourceSet>,
    /// Refinement alphas of layered synthesis (see `synth --refine`), one point each per size
    /// with the first layer count and source set ("" for none).
    #[arg(long = "layer-refine", value_parser = optional_list::<f32>, default_value = "0.5")]
    layer_refinements: std::vec::Vec<f32>,
    /// The refinement's floors (see `synth --refine-floor`: alphas or `off`, comma-separated),
    /// one point each per refinement alpha; the first is also held to each bound.
    #[arg(long = "layer-refine-floor", value_name = "ALPHA|off", value_delimiter = ',',
        value_parser = super::synth::parse_refine_floor,
        default_values_t = [super::synth::RefineFloor(Some(crate::layered::DEFAULT_REFINE_FLOOR))])]
    layer_refine_floors: Vec<super::synth::RefineFloor>,
    /// Error bounds (see `synth --max-error`; repeatable) held by bilinear blending, each
    /// network and layered synthesis at the first size, one point per bound and probe block.
    #[arg(long = "bound", value_parser = ErrorBound::parse, default_value = "40dB")]
    bounds: Vec<ErrorBound>,
    /// Probe blocks of the bound points (one probe per N x N pixels; "" for no bound points).
    #[arg(long, value_parser = optional_list::<u32>, default_value = "4,8")]
    bound_probe_blocks: std::vec::Vec<u32>,
    /// Camera placements averaged over.
    #[arg(long, default_value_t = 3)]
    placements: usize,
    /// Run on the reference backends instead of Vulkan.
    #[arg(long)]
    reference: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// Every bound with every probe block.
pub fn bound_points(bounds: &[ErrorBound], blocks: &[u32]) -> Vec<BoundSettings> {
    bounds
        .iter()
        .flat_map(|b| {
            blocks.iter().map(move |&block| BoundSettings {
                bound: Some(*b),
                probes: ProbePattern { block, seed: 0 },
                ..BoundSettings::default()
            })
        })
        .collect()
}

/// Loads each weights file under its stem's name.
pub fn named_weights(paths: &[PathBuf]) -> Result<Vec<(String, Weights)>, CliError> {
    paths
        .iter()
        .map(|p| {
            let name = p
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| p.display().to_string());
            Ok((name, Weights::open(p)?))
        })
        .collect()
}

/// Runs a sweep and writes its tables and plot into `out`.
pub fn sweep_and_write(
    scene: &Scene,
    device: Option<&Arc<Device>>,
    networks: &[(String, Weights)],
    sweep: &Sweep,
    out: &Path,
) -> Result<Vec<Point>, CliError> {
    let volume = Arc::new(scene.load_volume()?);
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} configurations, ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let points = sweep_run(scene, volume, device, networks, sweep, &mut progress)
        .map_err(|e| CliError::Usage(e.to_string()))?;
    bar.finish_and_clear();
    std::fs::create_dir_all(out).map_err(|e| CliError::Usage(format!("{}: {e}", out.display())))?;
    let (csv, md) = tables(&points);
    for (name, text) in [("tradeoff.csv", csv), ("tradeoff.md", md)] {
        let path = out.join(name);
        atomic_write(&path, text.as_bytes())
            .map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?;
    }
    plot(&out.join("tradeoff.png"), &points, &scene.name)
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let json = serde_json::to_string_pretty(&points).unwrap_or_default();
    let path = out.join("tradeoff.json");
    atomic_write(&path, json.as_bytes())
        .map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?;
    Ok(points)
}

pub fn run(a: TradeoffArgs) -> Result<(), CliError> {
    let scene = Scene::open(&a.scene, &super::settings().data_dir)?;
    let networks = named_weights(&a.weights)?;
    let device = if a.reference {
        None
    } else {
        Some(open_device()?)
    };
    let precisions = match (&a.precisions, &device) {
        (Some(p), _) => p.clone(),
        (None, Some(d)) => {
            let fast = fastest_precision(d)?;
            if fast == Precision::F32 {
                vec![Precision::F32]
            } else {
                vec![Precision::F32, fast]
            }
        }
        (None, None) => vec![Precision::F32],
    };
    let sweep = Sweep {
        sizes: a.sizes.clone(),
        steps_voxels: a.steps.clone(),
        early_terminations: a.terminations.clone(),
        precisions,
        layers: a.layers.clone(),
        layer_sources: a.layer_sources.clone(),
        layer_refinements: a.layer_refinements.clone(),
        layer_refine_floors: a.layer_refine_floors.iter().map(|f| f.0).collect(),
        bounds: bound_points(&a.bounds, &a.bound_probe_blocks),
        placements: a.placements,
    };
    let points = sweep_and_write(&scene, device.as_ref(), &networks, &sweep, &a.out)?;
    if a.json {
        print_json(&serde_json::json!({ "scene": scene.name, "points": points, "out": a.out }));
    } else {
        let front: Vec<String> = points
            .iter()
            .filter(|p| p.pareto)
            .map(|p| {
                format!(
                    "{} ({:.0} ms, {:.1} dB)",
                    p.label(),
                    p.ms_per_light_field,
                    p.psnr_db
                )
            })
            .collect();
        eprintln!(
            "{} configurations on {} -> {}; Pareto front: {}",
            points.len(),
            scene.name,
            a.out.display(),
            front.join(", ")
        );
    }
    Ok(())
}
