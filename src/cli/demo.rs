//! `lfsn demo`: the whole system on the built-in phantom with the shipped model: the 4 corners
//! ray cast, the 32 other views synthesised, compared with ray casting all 36; writes the light
//! field, its mosaic, an error image and a small trade-off plot into `--out`, and prints what
//! each stage cost and how close the synthesis came. Falls back to the reference backends, with
//! a note, when no Vulkan device opens.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use clap::Args;

use super::tradeoff::{named_weights, sweep_and_write};
use super::{open_device, print_json, CliError};
use crate::bound::{bound_views, BoundReport, BoundSettings, ErrorBound, ProbePattern};
use crate::eval::{bilinear_view, MetricSums, ViewMetrics};
use crate::fsio::atomic_write;
use crate::layered::{LayeredSettings, LayeredSynth, SourceSet};
use crate::lightfield::{LightField, Quilt};
use crate::net::{
    fastest_precision, finish_views, prepare_corners, reference_forward, GpuNet, Graph, Precision,
    Storage,
};
use crate::render::{inner_views, Raycaster, CORNERS, GRID, VIEWS};
use crate::scene::Scene;
use crate::tradeoff::Sweep;

/// The size the shipped phantom model was trained at.
pub const DEMO_SIZE: u32 = 64;
/// Depth layers of the demo's layered synthesis.
const DEMO_LAYERS: u32 = 8;
/// The alpha from which the demo's refined layered synthesis ray casts a pixel's ray (with the
/// default floor): the README's recommendation under a bound.
const DEMO_REFINE_ALPHA: f32 = 0.2;
/// The error bound the demo holds the network's, the layers' and the refined layers' views to
/// (40 dB at their probes, one probe per 8 x 8 pixels).
const DEMO_BOUND_DB: f64 = 40.0;
const DEMO_PROBE_BLOCK: u32 = 8;
/// The shipped model, relative to the repository.
pub const DEMO_MODEL: &str = "models/phantom-head-direct.safetensors";

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Weights [default: the shipped phantom-head model].
    #[arg(long)]
    weights: Option<PathBuf>,
    #[arg(long, default_value = "demo-out")]
    out: PathBuf,
    /// Use the reference backends even where Vulkan works.
    #[arg(long)]
    reference: bool,
    /// Also write each light field as a quilt (NAME_qs6x6a1.png, view 0 bottom-left).
    #[arg(long)]
    quilt: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

fn shipped_model() -> PathBuf {
    let here = PathBuf::from(DEMO_MODEL);
    if here.is_file() {
        here
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(DEMO_MODEL)
    }
}

/// Mean PSNR and SSIM of the 32 inner views of `views` against `truth` (36 views each).
/// What the bound did to one method's views, for summary.json.
fn bound_json(
    r: &BoundReport,
    base_ms: f64,
    psnr: f64,
    ssim: f64,
    full_ms: f64,
) -> serde_json::Value {
    serde_json::json!({
        "rerendered_views": r.rerendered_views, "rerendered_tiles": r.rerendered_tiles,
        "ms": r.timings, "psnr_db": psnr, "ssim": ssim,
        "speedup_over_ray_casting": full_ms / (base_ms + r.timings.total_ms),
    })
}

fn score(
    views: &[Vec<[f32; 4]>],
    truth: &[Vec<[f32; 4]>],
    size: usize,
) -> Result<(f64, f64), CliError> {
    let mut sums = MetricSums::default();
    for v in inner_views() {
        sums.add(
            ViewMetrics::of(&views[v], &truth[v], size, size)
                .ok_or_else(|| CliError::Usage("views smaller than the SSIM window".into()))?,
        );
    }
    let m = sums.mean();
    Ok((m.psnr_db, m.ssim))
}

/// |synthesised - ray cast| per view as a grey 6 x 6 mosaic, x4 so small errors show.
fn error_png(
    views: &[Vec<[f32; 4]>],
    truth: &[Vec<[f32; 4]>],
    size: usize,
) -> Result<Vec<u8>, CliError> {
    let m = GRID * size;
    let mut grey = vec![0u8; m * m];
    for v in 0..VIEWS {
        let (r, c) = (v / GRID, v % GRID);
        for (i, (a, b)) in views[v].iter().zip(&truth[v]).enumerate() {
            let e = (0..3).map(|k| (a[k] - b[k]).abs()).sum::<f32>() / 3.0;
            grey[(r * size + i / size) * m + c * size + i % size] =
                ((e * 4.0).min(1.0) * 255.0) as u8;
        }
    }
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        &grey,
        m as u32,
        m as u32,
        image::ExtendedColorType::L8,
    )
    .map_err(|e| CliError::Usage(e.to_string()))?;
    Ok(png)
}

pub fn run(a: DemoArgs) -> Result<(), CliError> {
    let started = Instant::now();
    let weights_path = a.weights.clone().unwrap_or_else(shipped_model);
    let networks = named_weights(std::slice::from_ref(&weights_path))?;
    let weights = &networks[0].1;
    let (device, note) = if a.reference {
        (
            None,
            Some("the reference backends were asked for".to_string()),
        )
    } else {
        match open_device() {
            Ok(d) => (Some(d), None),
            Err(e) => (
                None,
                Some(format!(
                    "no Vulkan device ({e}): running on the reference backends"
                )),
            ),
        }
    };
    if let Some(n) = &note {
        eprintln!("note: {n}");
    }
    let scene = Scene::open("phantom-head", &super::settings().data_dir)?;
    let volume = Arc::new(scene.load_volume()?);
    let mut rc = match &device {
        Some(d) => Raycaster::vulkan(d, &volume)?,
        None => Raycaster::reference(volume.clone()),
    };
    let size = DEMO_SIZE as usize;
    let px = size * size;
    let mut rig = scene.rig_for(volume.extent_mm());
    (rig.width, rig.height) = (DEMO_SIZE, DEMO_SIZE);
    let all: Vec<usize> = (0..VIEWS).collect();
    // Warm-ups: pipeline compiles are not a stage's cost.
    rc.render(&rig, &CORNERS, &scene.march, &scene.tf)?;
    let t = Instant::now();
    let (full, _) = rc.render(&rig, &all, &scene.march, &scene.tf)?;
    let full_ms = t.elapsed().as_secs_f64() * 1e3;
    let truth: Vec<Vec<[f32; 4]>> = full.chunks(px).map(<[_]>::to_vec).collect();
    let t = Instant::now();
    let (corner_px, _) = rc.render(&rig, &CORNERS, &scene.march, &scene.tf)?;
    let corners_ms = t.elapsed().as_secs_f64() * 1e3;
    let corners: Vec<&[[f32; 4]]> = corner_px.chunks(px).collect();
    let graph =
        Graph::new(weights.model, size, size, weights.rvi_count).map_err(CliError::Usage)?;
    if weights.model.has_volume_branch() {
        return Err(CliError::Usage(format!(
            "the demo runs LFSN-Direct; {} is LFSN-{}",
            weights_path.display(),
            weights.model.name()
        )));
    }
    let precision = match &device {
        Some(d) => fastest_precision(d)?,
        None => Precision::F32,
    };
    let mut net = match &device {
        Some(d) => Some(GpuNet::new(d, graph.clone(), weights, precision)?),
        None => None,
    };
    let input = prepare_corners(&corners, weights, px);
    if let Some(n) = net.as_mut() {
        n.run(&input, None)?;
    }
    let t = Instant::now();
    let output = match net.as_mut() {
        Some(n) => n.run(&input, None)?.0,
        None => reference_forward(
            &graph,
            weights,
            &input,
            None,
            Storage::for_reference(precision)?,
        )?,
    };
    let synth_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut views: Vec<Vec<[f32; 4]>> = vec![Vec::new(); VIEWS];
    let mut blended = views.clone();
    for (k, &c) in CORNERS.iter().enumerate() {
        views[c] = corners[k].to_vec();
        blended[c] = corners[k].to_vec();
    }
    for (img, v) in finish_views(&output, weights, px)
        .into_iter()
        .zip(inner_views())
    {
        views[v] = img;
        blended[v] = bilinear_view([corners[0], corners[1], corners[2], corners[3]], v);
    }
    let (psnr, ssim) = score(&views, &truth, size)?;
    let (bil_psnr, bil_ssim) = score(&blended, &truth, size)?;
    // Layered synthesis from the same corners' layers, after a warm-up run.
    let settings = LayeredSettings {
        layers: DEMO_LAYERS,
        ..Default::default()
    };
    let inner: Vec<usize> = inner_views().collect();
    let mut layered = LayeredSynth::new(device.as_ref())?;
    layered.synthesise(&mut rc, &rig, &scene.march, &scene.tf, &settings, &inner)?;
    let out = layered.synthesise(&mut rc, &rig, &scene.march, &scene.tf, &settings, &inner)?;
    let layers_ms = out.info.timings.total_ms;
    let mut layer_views = views.clone();
    for (img, &v) in out.views.into_iter().zip(&inner) {
        layer_views[v] = img;
    }
    let (lay_psnr, lay_ssim) = score(&layer_views, &truth, size)?;
    // The same layers with their surfaces' rays refined (after a warm-up run of its kernels).
    let refined_settings = LayeredSettings {
        refine: Some(DEMO_REFINE_ALPHA),
        ..settings.clone()
    };
    let run_refined = |layered: &mut LayeredSynth, rc: &mut Raycaster| {
        layered.synthesise(rc, &rig, &scene.march, &scene.tf, &refined_settings, &inner)
    };
    run_refined(&mut layered, &mut rc)?;
    let refined = run_refined(&mut layered, &mut rc)?;
    let refined_ms = refined.info.timings.total_ms;
    let mut refined_views = views.clone();
    for (img, &v) in refined.views.into_iter().zip(&inner) {
        refined_views[v] = img;
    }
    let (ref_psnr, ref_ssim) = score(&refined_views, &truth, size)?;
    // All held to the demo's bound: probes, and ray casting what breaks it (the pixel-list
    // pipeline compiled before anything is timed).
    let one = [crate::render::RayPixel {
        view: 0,
        x: 0,
        y: 0,
    }];
    rc.render_pixels(&rig, &one, &scene.march, &scene.tf)?;
    let bound = BoundSettings {
        bound: Some(ErrorBound {
            min_psnr_db: Some(DEMO_BOUND_DB),
            max_error: None,
        }),
        probes: ProbePattern {
            block: DEMO_PROBE_BLOCK,
            seed: 0,
        },
        ..Default::default()
    };
    let mut bounded = |views: &[Vec<[f32; 4]>]| -> Result<_, CliError> {
        let mut out = views.to_vec();
        let mut list: Vec<(usize, &mut [[f32; 4]])> = out
            .iter_mut()
            .enumerate()
            .filter(|(v, _)| !CORNERS.contains(v))
            .map(|(v, img)| (v, img.as_mut_slice()))
            .collect();
        let report = bound_views(&mut rc, &rig, &scene.march, &scene.tf, &mut list, &bound)?;
        let (p, s) = score(&out, &truth, size)?;
        Ok((out, report, p, s))
    };
    let (_, net_bound, net_b_psnr, net_b_ssim) = bounded(&views)?;
    let (bounded_layers, lay_bound, lay_b_psnr, lay_b_ssim) = bounded(&layer_views)?;
    let (_, ref_bound, ref_b_psnr, ref_b_ssim) = bounded(&refined_views)?;

    std::fs::create_dir_all(&a.out)
        .map_err(|e| CliError::Usage(format!("{}: {e}", a.out.display())))?;
    let flat: Vec<[f32; 4]> = views.concat();
    let quilt = match a.quilt {
        true => Some(Quilt::for_rig(&rig, None).map_err(CliError::Usage)?),
        false => None,
    };
    let quilt_named = |stem| quilt.as_ref().map(|q| (q, stem));
    let lf = LightField::from_views(DEMO_SIZE, DEMO_SIZE, &all, &flat);
    let meta = serde_json::json!({ "scene": scene.name, "weights": weights_path, "corners": CORNERS, "synthesised": inner_views().collect::<Vec<_>>() });
    lf.write_dir(&a.out.join("lightfield"), &meta, quilt_named("lfsn"))?;
    let layers_lf = LightField::from_views(DEMO_SIZE, DEMO_SIZE, &all, &layer_views.concat());
    layers_lf.write_dir(
        &a.out.join("layers"),
        &serde_json::json!({ "scene": scene.name, "method": "layers", "settings": settings }),
        quilt_named("layers"),
    )?;
    let bounded_lf = LightField::from_views(DEMO_SIZE, DEMO_SIZE, &all, &bounded_layers.concat());
    bounded_lf.write_dir(
        &a.out.join("layers-bounded"),
        &serde_json::json!({ "scene": scene.name, "method": "layers", "settings": settings, "bound": lay_bound }),
        quilt_named("layers-bounded"),
    )?;
    let truth_lf = LightField::from_views(DEMO_SIZE, DEMO_SIZE, &all, &full);
    truth_lf.write_dir(
        &a.out.join("raycast"),
        &serde_json::json!({ "scene": scene.name, "ray_cast": "all 36 views" }),
        quilt_named("raycast"),
    )?;
    for (name, src) in [
        ("mosaic.png", a.out.join("lightfield/mosaic.png")),
        ("raycast_mosaic.png", a.out.join("raycast/mosaic.png")),
        ("layers_mosaic.png", a.out.join("layers/mosaic.png")),
    ] {
        let bytes =
            std::fs::read(&src).map_err(|e| CliError::Usage(format!("{}: {e}", src.display())))?;
        let dst = a.out.join(name);
        atomic_write(&dst, &bytes)
            .map_err(|e| CliError::Usage(format!("{}: {e}", dst.display())))?;
    }
    let err_path = a.out.join("error.png");
    atomic_write(&err_path, &error_png(&views, &truth, size)?)
        .map_err(|e| CliError::Usage(format!("{}: {e}", err_path.display())))?;
    // A small trade-off sweep at the demo's size.
    let sweep = Sweep {
        sizes: vec![DEMO_SIZE],
        steps_voxels: vec![scene.march.step_voxels, 1.0, 0.25],
        early_terminations: vec![scene.march.early_termination, 0.9],
        precisions: vec![precision],
        layers: vec![DEMO_LAYERS],
        layer_sources: vec![SourceSet::default(), SourceSet::Centre],
        layer_refinements: vec![DEMO_REFINE_ALPHA],
        layer_refine_floors: vec![Some(crate::layered::DEFAULT_REFINE_FLOOR)],
        bounds: vec![bound],
        placements: 1,
    };
    let points = sweep_and_write(&scene, device.as_ref(), &networks, &sweep, &a.out)?;
    let speedup = full_ms / (corners_ms + synth_ms);
    let summary = serde_json::json!({
        "backend": if device.is_some() { "vulkan" } else { "reference" }, "note": note,
        "device": device.as_ref().map(|d| d.caps().name.clone()),
        "scene": scene.name, "size": DEMO_SIZE, "weights": weights_path, "precision": precision,
        "ms": { "ray_cast_36": full_ms, "ray_cast_4_corners": corners_ms, "synthesis": synth_ms },
        "synthesis": { "psnr_db": psnr, "ssim": ssim },
        "bilinear_blending": { "psnr_db": bil_psnr, "ssim": bil_ssim },
        "layers": { "layers": DEMO_LAYERS, "psnr_db": lay_psnr, "ssim": lay_ssim, "ms": layers_ms,
                    "speedup_over_ray_casting": full_ms / layers_ms },
        "layers_refined": { "layers": DEMO_LAYERS, "refine": DEMO_REFINE_ALPHA, "psnr_db": ref_psnr,
                            "ssim": ref_ssim, "ms": refined_ms,
                            "speedup_over_ray_casting": full_ms / refined_ms },
        "bound": {
            "settings": bound,
            "network": bound_json(&net_bound, synth_ms + corners_ms, net_b_psnr, net_b_ssim, full_ms),
            "layers": bound_json(&lay_bound, layers_ms, lay_b_psnr, lay_b_ssim, full_ms),
            "layers_refined": bound_json(&ref_bound, refined_ms, ref_b_psnr, ref_b_ssim, full_ms),
        },
        "speedup_over_ray_casting": speedup,
        "tradeoff_points": points.len(), "out": a.out, "total_s": started.elapsed().as_secs_f64(),
    });
    let path = a.out.join("summary.json");
    atomic_write(
        &path,
        serde_json::to_string_pretty(&summary)
            .unwrap_or_default()
            .as_bytes(),
    )
    .map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?;
    if a.json {
        print_json(&summary);
    } else {
        println!(
            "lfsn demo: phantom-head, {DEMO_SIZE}x{DEMO_SIZE}, {} backend{}",
            if device.is_some() {
                "Vulkan"
            } else {
                "reference"
            },
            device
                .as_ref()
                .map_or(String::new(), |d| format!(" ({})", d.caps().name))
        );
        println!("  ray cast all 36 views      {full_ms:8.1} ms");
        println!("  ray cast the 4 corners     {corners_ms:8.1} ms");
        println!(
            "  synthesise 32 views        {synth_ms:8.1} ms  (LFSN-{}, {})",
            weights.model.name(),
            precision.name()
        );
        println!("  corners + synthesis is {speedup:.2}x the speed of ray casting all 36");
        println!("  synthesised views: PSNR {psnr:.2} dB, SSIM {ssim:.4}");
        println!("  bilinear blending: PSNR {bil_psnr:.2} dB, SSIM {bil_ssim:.4}");
        println!(
            "  layered synthesis ({DEMO_LAYERS} layers from the corners): PSNR {lay_psnr:.2} dB, SSIM {lay_ssim:.4}, {layers_ms:.1} ms ({:.2}x ray casting all 36)",
            full_ms / layers_ms
        );
        println!(
            "  layered synthesis refined from alpha {DEMO_REFINE_ALPHA}: PSNR {ref_psnr:.2} dB, SSIM {ref_ssim:.4}, {refined_ms:.1} ms ({:.2}x ray casting all 36)",
            full_ms / refined_ms
        );
        for (name, r, base_ms, p, q) in [
            (
                "network",
                &net_bound,
                synth_ms + corners_ms,
                net_b_psnr,
                net_b_ssim,
            ),
            ("layers", &lay_bound, layers_ms, lay_b_psnr, lay_b_ssim),
            (
                "refined layers",
                &ref_bound,
                refined_ms,
                ref_b_psnr,
                ref_b_ssim,
            ),
        ] {
            println!(
                "  {name} held to {DEMO_BOUND_DB} dB (1 probe per {DEMO_PROBE_BLOCK}x{DEMO_PROBE_BLOCK} px): {} views and {} tiles ray cast, +{:.1} ms (probes {:.1}, ray casting {:.1}); PSNR {p:.2} dB, SSIM {q:.4}, {:.2}x ray casting all 36",
                r.rerendered_views,
                r.rerendered_tiles,
                r.timings.total_ms,
                r.timings.probes_ms,
                r.timings.rerender_ms,
                full_ms / (base_ms + r.timings.total_ms)
            );
        }
        println!("  wrote {}/: lightfield/, layers/, layers-bounded/, mosaic.png, raycast_mosaic.png, layers_mosaic.png, error.png, tradeoff.png/.csv/.md, summary.json ({:.0} s)", a.out.display(), started.elapsed().as_secs_f64());
    }
    Ok(())
}
