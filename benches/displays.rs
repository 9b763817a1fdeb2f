//! Light fields for displays: a scene on a display's rig, synthesised by layers against ray
//! casting every view (what VTK's Looking Glass support does: one render per tile), in one run
//! on one device. For each rig, the wall time of ray casting all views and of each layered
//! setting (sources ray cast in layers, reprojection, read-back into a buffer kept between
//! runs, as a host's frame loop keeps it; the first two also apart, and the device time of
//! the layered ray casting, the tile passes and the reprojection), the speed-up, and the mean
//! and worst PSNR of the synthesised views against their ray-cast truth.
//! `cargo bench --bench displays` (LFSN_BENCH_SCENE, default mni-head; LFSN_BENCH_RIGS, rig
//! keys separated by ';', default the Looking Glass Portrait's 1 x 48 row and an 8 x 6 grid at
//! its tile size; LFSN_BENCH_SOURCES, source sets as `synth --sources` takes them separated by
//! ';', default "corners;corners-and-middle;0,8,16,24,32,40,47;centre"; LFSN_BENCH_LAYERS,
//! default "8"; LFSN_BENCH_TERMINATIONS, default "ray,per-layer"; LFSN_BENCH_BLENDS, "auto",
//! "weights" or "visibility" separated by commas, default "auto"; LFSN_BENCH_RUNS timed runs
//! per row after a warm-up, default 1, the median reported). Then, as a host sees it, an engine's
//! frame on the first rig from the centre camera in LFSN_BENCH_ENGINE_LAYERS layers (default 64)
//! with per-layer termination: the quilt into the host's buffer (read back and composed on the
//! host) against the quilt into exported memory (composed on the device), where the device
//! exports memory; 0 layers skips it.

use std::sync::Arc;
use std::time::Instant;

use lfsn::eval::psnr;
use lfsn::layered::{Interpolation, LayeredSettings, LayeredSynth, SourceSet};
use lfsn::render::{LayerTermination, Raycaster, RigSpec};
use lfsn::scene::Scene;

#[path = "common.rs"]
#[allow(dead_code)]
mod common;

use common::env_list as list;

const DEFAULT_RIGS: &str = "display = \"looking-glass-portrait\";\
    display = \"looking-glass-portrait\"\nviews = [6, 8]\nquilt = [8, 6]";

fn main() {
    let runs = common::runs(1);
    let scene_name = std::env::var("LFSN_BENCH_SCENE").unwrap_or_else(|_| "mni-head".into());
    let rigs: Vec<String> = std::env::var("LFSN_BENCH_RIGS")
        .unwrap_or_else(|_| DEFAULT_RIGS.into())
        .split(';')
        .map(str::to_string)
        .collect();
    let sources: Vec<String> = std::env::var("LFSN_BENCH_SOURCES")
        .unwrap_or_else(|_| "corners;corners-and-middle;0,8,16,24,32,40,47;centre".into())
        .split(';')
        .map(str::to_string)
        .collect();
    let layer_counts: Vec<u32> = list("LFSN_BENCH_LAYERS", "8");
    let terminations: Vec<LayerTermination> =
        list::<String>("LFSN_BENCH_TERMINATIONS", "ray,per-layer")
            .iter()
            .map(|t| match t.as_str() {
                "ray" => LayerTermination::Ray,
                _ => LayerTermination::PerLayer,
            })
            .collect();
    let blends = common::blends();
    let engine_layers: u32 = list("LFSN_BENCH_ENGINE_LAYERS", "64")
        .first()
        .copied()
        .unwrap_or(64);
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let scene = Scene::open(&scene_name, &common::data_dir()).expect("scene");
    let volume = Arc::new(scene.load_volume().expect("volume"));
    println!(
        "{} on {} ({}), {runs} timed run(s) a row after a warm-up",
        scene.name,
        device.caps().name,
        device.caps().driver_name
    );
    for keys in &rigs {
        let spec = scene.rig.overlaid(&RigSpec::parse(keys).expect("rig keys"));
        let rig = spec.rig_for(volume.extent_mm()).expect("rig");
        let n = rig.view_count();
        let all: Vec<usize> = (0..n).collect();
        let px = (rig.width * rig.height) as usize;
        let mut rc = Raycaster::vulkan(&device, &volume).expect("ray caster");
        // Every view ray cast: the truth and the time to beat (a warm-up first).
        rc.render(&rig, &[0], &scene.march, &scene.tf)
            .expect("warm-up");
        let (mut full_ms, mut full_device) = (Vec::new(), Vec::new());
        let mut truth = Vec::new();
        for _ in 0..runs {
            let t = Instant::now();
            let (views, timings) = rc
                .render(&rig, &all, &scene.march, &scene.tf)
                .expect("render");
            truth = views;
            full_ms.push(t.elapsed().as_secs_f64() * 1e3);
            full_device.push(timings.ms_per_view);
        }
        let full = common::median(full_ms);
        println!(
            "\nrig {} ({}), views {}x{}, view cone {:?} deg, focal distance {:?} mm: ray casting all {n} views {:.0} ms ({:.1} ms a view, {:.1} ms of device time)",
            rig.layout_name(),
            keys.replace('\n', ", "),
            rig.width,
            rig.height,
            rig.view_cone_deg,
            rig.convergence,
            full,
            full / n as f64,
            common::median(full_device)
        );
        println!(
            "| sources | layers | termination | blend | ms | sources ms | reprojection ms | device ms: ray casting / tiles / reprojection | speed-up | PSNR dB mean / worst |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|");
        let mut synth = LayeredSynth::new(Some(&device)).expect("reprojector");
        for set in &sources {
            let Ok(set) = set.parse::<SourceSet>() else {
                eprintln!("skipping source set {set:?}");
                continue;
            };
            let srcs = set.views(&rig);
            if srcs.iter().any(|&v| v >= n) {
                continue;
            }
            for &layers in &layer_counts {
                for (&termination, &blend) in terminations
                    .iter()
                    .flat_map(|t| blends.iter().map(move |b| (t, b)))
                {
                    let settings = LayeredSettings {
                        layers,
                        sources: set.clone(),
                        termination,
                        interpolation: Interpolation::CatmullRom,
                        blend,
                        ..Default::default()
                    };
                    let mut times = Vec::new();
                    let (mut render, mut reproject) = (Vec::new(), Vec::new());
                    let mut device_ms = [Vec::new(), Vec::new(), Vec::new()];
                    let mut used = None;
                    // One buffer for every run, as a host's frame loop keeps it.
                    let mut views = vec![[0.0f32; 4]; n * px];
                    for run in 0..=runs {
                        let t = Instant::now();
                        let o = synth.synthesise_into(
                            &mut rc,
                            &rig,
                            &scene.march,
                            &scene.tf,
                            &settings,
                            &all,
                            &mut views,
                        );
                        let o = match o {
                            Ok(o) => o,
                            Err(e) => {
                                eprintln!("{set}: {e}");
                                break;
                            }
                        };
                        used = Some(o.blend);
                        if run > 0 {
                            times.push(t.elapsed().as_secs_f64() * 1e3);
                            render.push(o.timings.render_ms);
                            reproject.push(o.timings.reproject_ms);
                            device_ms[0].push(o.timings.raycast_gpu_ms);
                            device_ms[1].push(o.timings.tiles_gpu_ms);
                            device_ms[2].push(o.timings.reproject_gpu_ms);
                        }
                    }
                    if times.len() < runs {
                        continue;
                    }
                    let scores: Vec<f64> = (0..n)
                        .filter(|v| !srcs.contains(v))
                        .map(|v| {
                            let view = &views[v * px..(v + 1) * px];
                            psnr(view, &truth[v * px..(v + 1) * px]).min(100.0)
                        })
                        .collect();
                    let mean = scores.iter().sum::<f64>() / scores.len() as f64;
                    let worst = scores.iter().cloned().fold(f64::INFINITY, f64::min);
                    let ms = common::median(times);
                    let [ray, tiles, repro] = device_ms.map(common::median);
                    println!(
                        "| {set} | {layers} | {termination:?} | {:?} | {ms:.0} | {:.0} | {:.0} | {ray:.0} / {tiles:.0} / {repro:.0} | {:.2}x | {mean:.2} / {worst:.2} |",
                        used.expect("a run"),
                        common::median(render),
                        common::median(reproject),
                        full / ms
                    );
                }
            }
        }
    }
    if engine_layers > 0 {
        engine_frames(&scene_name, &rigs[0], engine_layers, runs);
    }
}

/// A host's frame on `keys`' rig: the quilt into its buffer, and into exported memory.
fn engine_frames(scene: &str, keys: &str, layers: u32, runs: usize) {
    use lfsn::engine::{Engine, EngineBackend, EngineConfig, EngineError};
    let (settings, _) = lfsn::settings::Settings::from_env();
    let mut e = Engine::new(EngineConfig {
        backend: EngineBackend::Vulkan,
        settings,
        ..Default::default()
    })
    .expect("engine");
    e.load_scene(scene).expect("scene");
    e.set_rig(&RigSpec::parse(keys).expect("rig keys"))
        .expect("rig");
    e.set_layer_sources(SourceSet::Centre).expect("sources");
    e.set_layer_termination(LayerTermination::PerLayer);
    e.set_layered(Some(layers)).expect("layers");
    let mut quilt = vec![0u8; e.quilt().expect("quilt").bytes()];
    let exported = match e.export_quilt() {
        Ok(_) => true,
        Err(EngineError::Unsupported(m)) => {
            println!("\nengine frames: {m}");
            false
        }
        Err(other) => panic!("{other}"),
    };
    let mut copy = Vec::new();
    let mut device = Vec::new();
    // A warm-up of each, then the runs in turn.
    for run in 0..=runs {
        let t = Instant::now();
        e.render_quilt(&mut quilt).expect("frame");
        if run > 0 {
            copy.push(t.elapsed().as_secs_f64() * 1e3);
        }
        if exported {
            let t = Instant::now();
            e.render_quilt_exported().expect("exported frame");
            if run > 0 {
                device.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
    }
    println!(
        "\nengine frames ({keys:?}, centre camera, {layers} layers, per-layer termination), ms: quilt into the host's buffer {:.0}{}",
        common::median(copy),
        if exported {
            format!(", into exported memory (composed on the device) {:.0}", common::median(device))
        } else {
            String::new()
        }
    );
}
