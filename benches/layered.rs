//! Layered synthesis against ray casting, in one run on one device: for each scene and size, the
//! whole light field (sources ray cast in layers, reprojection, read-back into a buffer kept
//! between light fields, as a frame loop keeps it) against ray casting
//! all 36 views (again after each timed light field, so that a row's speed-up compares runs of
//! the same minutes), with the accuracy of the 32 inner views (mean and worst PSNR, mean SSIM)
//! over layer counts and source sets, and the Pareto front of time against mean PSNR.
//! `cargo bench --bench layered` (LFSN_BENCH_RUNS timed runs per row, default 3, the median
//! reported; LFSN_BENCH_SIZES, default "128,256"; LFSN_BENCH_LAYERS, default "4,8,16,32";
//! LFSN_BENCH_SCENES, default "mni-head,mni-gi"; LFSN_BENCH_EFFECTS=1 adds each effect alone;
//! LFSN_BENCH_SOURCES, source sets as `synth --sources` takes them separated by ';', default
//! "corners;centre;0,5,30,35,14,15,20,21"; LFSN_BENCH_TERMINATIONS, default "per-layer,ray";
//! LFSN_BENCH_INTERPOLATIONS, default "bilinear,cubic"; LFSN_BENCH_BLENDS, "auto", "weights" or
//! "visibility" separated by commas, default "auto"; LFSN_BENCH_REFINE, "off" or refinement
//! alphas, default "off"; LFSN_BENCH_REFINE_FLOOR, the refinement's floor, "off" or an alpha,
//! default 1/255).

use std::sync::Arc;
use std::time::Instant;

use lfsn::eval::{psnr, ssim};
use lfsn::layered::{Interpolation, LayeredSettings, LayeredSynth, SourceSet};
use lfsn::render::{
    inner_views, LayerTermination, MarchSettings, Raycaster, CORNERS, MAX_CLIP_PLANES, VIEWS,
};
use lfsn::scene::Scene;

#[path = "common.rs"]
#[allow(dead_code)]
mod common;

use common::env_list as list;

/// The scene's own settings; with LFSN_BENCH_EFFECTS=1, also none of its effects and each
/// effect alone, to tell what each one costs in accuracy.
fn effect_variants(full: &MarchSettings) -> Vec<(String, MarchSettings)> {
    let mut out = vec![("all of the scene's".to_string(), *full)];
    if std::env::var("LFSN_BENCH_EFFECTS").is_err() {
        return out;
    }
    let none = MarchSettings {
        clip: [None; MAX_CLIP_PLANES],
        shading: None,
        iso: None,
        gi: None,
        ..*full
    };
    out.push(("none".into(), none));
    if full.clip.iter().any(Option::is_some) {
        out.push((
            "clipping".into(),
            MarchSettings {
                clip: full.clip,
                ..none
            },
        ));
    }
    if full.shading.is_some() {
        out.push((
            "shading".into(),
            MarchSettings {
                shading: full.shading,
                ..none
            },
        ));
    }
    if full.iso.is_some() {
        out.push((
            "isosurface".into(),
            MarchSettings {
                iso: full.iso,
                ..none
            },
        ));
    }
    if full.gi.is_some() {
        out.push((
            "global illumination".into(),
            MarchSettings {
                gi: full.gi,
                ..none
            },
        ));
    }
    out
}

fn main() {
    let runs = common::runs(3);
    let sizes: Vec<u32> = list("LFSN_BENCH_SIZES", "128,256");
    let layer_counts: Vec<u32> = list("LFSN_BENCH_LAYERS", "4,8,16,32");
    let scene_names: Vec<String> = list("LFSN_BENCH_SCENES", "mni-head,mni-gi");
    let terminations: Vec<LayerTermination> =
        list::<String>("LFSN_BENCH_TERMINATIONS", "per-layer,ray")
            .iter()
            .map(|t| {
                if t == "ray" {
                    LayerTermination::Ray
                } else {
                    LayerTermination::PerLayer
                }
            })
            .collect();
    let interpolations: Vec<Interpolation> =
        list::<String>("LFSN_BENCH_INTERPOLATIONS", "bilinear,cubic")
            .iter()
            .map(|t| {
                if t == "cubic" {
                    Interpolation::CatmullRom
                } else {
                    Interpolation::Bilinear
                }
            })
            .collect();
    let blends = common::blends();
    let refines = common::refines();
    let refine_floor = common::refine_floor();
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let source_sets: Vec<SourceSet> = std::env::var("LFSN_BENCH_SOURCES")
        .unwrap_or_else(|_| "corners;centre;0,5,30,35,14,15,20,21".into())
        .split(';')
        .map(|s| s.parse().expect("LFSN_BENCH_SOURCES"))
        .collect();
    let mut scenes = Vec::new();
    for name in &scene_names {
        let scene = Scene::open(name, &common::data_dir()).expect("scene");
        let volume = Arc::new(scene.load_volume().expect("volume"));
        let mut rc = Raycaster::vulkan(&device, &volume).unwrap();
        let mut synth = LayeredSynth::new(Some(&device)).unwrap();
        for (effects, march) in effect_variants(&scene.march) {
            for &size in &sizes {
                let mut rig = scene.rig_for(volume.extent_mm());
                (rig.width, rig.height) = (size, size);
                let px = (size * size) as usize;
                let all: Vec<usize> = (0..VIEWS).collect();
                let inner: Vec<usize> = inner_views().collect();
                rc.render(&rig, &CORNERS, &march, &scene.tf)
                    .expect("warm-up");
                let mut full = Vec::new();
                let mut truth = Vec::new();
                for _ in 0..runs {
                    let t = Instant::now();
                    truth = rc.render(&rig, &all, &march, &scene.tf).unwrap().0;
                    full.push(t.elapsed().as_secs_f64() * 1e3);
                }
                let full_ms = common::median(full);
                let mut rows = vec![serde_json::json!({
                    "method": "ray cast all 36 views", "ms": full_ms, "speedup": 1.0,
                })];
                let mut configs = Vec::new();
                for sources in &source_sets {
                    for &layers in &layer_counts {
                        for &termination in &terminations {
                            for &interpolation in &interpolations {
                                for &blend in &blends {
                                    for &refine in &refines {
                                        configs.push((
                                            sources.to_string(),
                                            sources.clone(),
                                            layers,
                                            termination,
                                            interpolation,
                                            blend,
                                            refine,
                                        ));
                                    }
                                }
                            }
                        }
                    }
                }
                {
                    for (set_name, sources, layers, termination, interpolation, blend, refine) in
                        configs
                    {
                        let settings = LayeredSettings {
                            layers,
                            sources: sources.clone(),
                            termination,
                            interpolation,
                            blend,
                            refine,
                            refine_floor,
                        };
                        let mut times = Vec::new();
                        // Ray casting all 36 views again between the light fields, so that each
                        // row's speed-up compares runs of the same minutes (the machine's speed
                        // drifts over a run of the bench).
                        let mut beside = Vec::new();
                        let mut render = Vec::new();
                        let mut reproject = Vec::new();
                        let mut kernels = Vec::new();
                        let mut out = None;
                        // One buffer for every run, as a frame loop keeps it.
                        let mut views = vec![[0.0f32; 4]; inner.len() * px];
                        for run in 0..=runs {
                            let t = Instant::now();
                            let o = match synth.synthesise_into(
                                &mut rc, &rig, &march, &scene.tf, &settings, &inner, &mut views,
                            ) {
                                Ok(o) => o,
                                Err(e) => {
                                    eprintln!("{name} {size} {set_name} {layers}: {e}");
                                    break;
                                }
                            };
                            // The first run is a warm-up: it builds the layered pipelines.
                            if run > 0 {
                                times.push(t.elapsed().as_secs_f64() * 1e3);
                                let t = Instant::now();
                                rc.render(&rig, &all, &march, &scene.tf).unwrap();
                                beside.push(t.elapsed().as_secs_f64() * 1e3);
                                render.push(o.timings.render_ms);
                                reproject.push(o.timings.reproject_ms);
                                kernels.push(o.timings);
                            }
                            out = Some(o);
                        }
                        let Some(out) = out.filter(|_| !times.is_empty()) else {
                            continue;
                        };
                        let (mut sum_p, mut worst, mut sum_s) = (0.0, f64::INFINITY, 0.0);
                        // Views that are sources are not synthesised: only the others are scored.
                        let scored: Vec<(&usize, &[[f32; 4]])> = inner
                            .iter()
                            .zip(views.chunks(px))
                            .filter(|(v, _)| !sources.views(&rig).contains(v))
                            .collect();
                        for &(v, img) in &scored {
                            let want = &truth[v * px..(v + 1) * px];
                            let p = psnr(img, want).min(100.0);
                            sum_p += p;
                            worst = f64::min(worst, p);
                            sum_s += ssim(img, want, size as usize, size as usize).unwrap_or(0.0);
                        }
                        let ms = common::median(times);
                        let row = serde_json::json!({
                            "method": format!("layers, {set_name}"), "layers": layers, "sources": sources,
                            "source_size": out.source_size, "ms": ms, "render_ms": common::median(render), "reproject_ms": common::median(reproject),
                            "device_ms": kernels.last().map(|k| serde_json::json!({
                                "layered_raycast": k.raycast_gpu_ms, "tiles": k.tiles_gpu_ms, "reproject": k.reproject_gpu_ms, "refine": k.refine_gpu_ms,
                            })),
                            "speedup": common::median(beside.clone()) / ms,
                            "ray_cast_36_ms": common::median(beside),
                            "psnr_db_mean": sum_p / scored.len() as f64, "psnr_db_worst": worst,
                            "ssim_mean": sum_s / scored.len() as f64, "views_scored": scored.len(),
                            "termination": termination, "interpolation": interpolation, "blend": out.blend, "refine": refine, "refine_floor": refine.and(refine_floor),
                        });
                        eprintln!("{name} {size} ({effects}): {row}");
                        rows.push(row);
                    }
                }
                // Pareto front: no other row is both faster and more accurate.
                let front: Vec<usize> = (1..rows.len())
                    .filter(|&i| {
                        let (t, q) = (
                            rows[i]["ms"].as_f64().unwrap(),
                            rows[i]["psnr_db_mean"].as_f64().unwrap(),
                        );
                        !(1..rows.len()).any(|j| {
                            let (tj, qj) = (
                                rows[j]["ms"].as_f64().unwrap(),
                                rows[j]["psnr_db_mean"].as_f64().unwrap(),
                            );
                            j != i && tj <= t && qj >= q && (tj < t || qj > q)
                        })
                    })
                    .collect();
                for i in front {
                    rows[i]["pareto"] = serde_json::json!(true);
                }
                scenes.push(serde_json::json!({ "scene": name, "effects": effects, "size": size, "runs": runs, "results": rows }));
            }
        }
    }
    let report =
        serde_json::json!({ "bench": "layered", "device": device.caps().name, "scenes": scenes });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
