//! What a light field costs (the paper's Table 4 on our scenes): per light field on this
//! device, in one run, ray casting all 36 views against the 4 corners plus synthesis (each
//! variant and precision), against the 4 corners plus bilinear blending, and against layered
//! synthesis; mean and standard
//! deviation over test placements, and the speed-up ratios. Network times do not depend on the
//! weights' values, so He-initialised weights stand in for trained ones here.
//! `cargo bench --bench realtime` (LFSN_BENCH_RUNS placements per scene, default 4;
//! LFSN_BENCH_SIZE, default 128).

use std::sync::Arc;
use std::time::Instant;

use lfsn::dataset::camera_placement;
use lfsn::eval::bilinear_view;
use lfsn::layered::{LayeredSettings, LayeredSynth};
use lfsn::net::{prepare_corners, GpuNet, Graph, Model, Precision, Weights};
use lfsn::rank::ranked_images;
use lfsn::render::{inner_views, Raycaster, Rig, CORNERS, VIEWS};
use lfsn::scene::Scene;

#[path = "common.rs"]
#[allow(dead_code)]
mod common;

/// Test placement `i` of the rig (the data sets' camera placements, seed 7).
fn placed(rig: &Rig, i: usize, framing: f32) -> Rig {
    let p = camera_placement(7, i, framing);
    Rig {
        azimuth_deg: p.azimuth_deg,
        elevation_deg: p.elevation_deg,
        distance: p.distance_mm,
        ..rig.clone()
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var =
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(2).saturating_sub(1) as f64;
    (m, var.sqrt())
}

fn main() {
    let poses = common::runs(4);
    let size: u32 = std::env::var("LFSN_BENCH_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(128);
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let mut scenes = Vec::new();
    for name in ["mni-head", "mni-gi"] {
        let scene = Scene::open(name, &common::data_dir()).expect("scene");
        let volume = Arc::new(scene.load_volume().expect("volume"));
        let mut rc = Raycaster::vulkan(&device, &volume).unwrap();
        let mut rig = scene.rig_for(volume.extent_mm());
        (rig.width, rig.height) = (size, size);
        let framing = rig.distance;
        let px = (size * size) as usize;
        let all: Vec<usize> = (0..VIEWS).collect();
        rc.render(&rig, &CORNERS, &scene.march, &scene.tf)
            .expect("warm-up");
        let mut full = Vec::new();
        let mut corners_ms = Vec::new();
        let mut blend_ms = Vec::new();
        let mut corner_sets = Vec::new();
        for i in 0..poses {
            let r = placed(&rig, i, framing);
            let t = Instant::now();
            rc.render(&r, &all, &scene.march, &scene.tf).unwrap();
            full.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let (c, _) = rc.render(&r, &CORNERS, &scene.march, &scene.tf).unwrap();
            corners_ms.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let views: Vec<&[[f32; 4]]> = c.chunks(px).collect();
            for v in inner_views() {
                std::hint::black_box(bilinear_view([views[0], views[1], views[2], views[3]], v));
            }
            blend_ms.push(t.elapsed().as_secs_f64() * 1e3);
            corner_sets.push(c);
        }
        let (full_m, full_s) = mean_std(&full);
        let (c_m, _) = mean_std(&corners_ms);
        let (b_m, b_s) = mean_std(&blend_ms);
        let mut rows = vec![
            serde_json::json!({ "method": "ray cast all 36 views", "ms_mean": full_m, "ms_std": full_s, "speedup": 1.0 }),
            serde_json::json!({ "method": "4 corners + bilinear blending", "ms_mean": c_m + b_m, "ms_std": b_s, "speedup": full_m / (c_m + b_m) }),
        ];
        // Layered synthesis (default settings) of the 32 inner views at the same placements,
        // after a warm-up that builds its pipelines.
        let mut layered = LayeredSynth::new(Some(&device)).unwrap();
        let settings = LayeredSettings::default();
        let inner: Vec<usize> = inner_views().collect();
        layered
            .synthesise(&mut rc, &rig, &scene.march, &scene.tf, &settings, &inner)
            .unwrap();
        let mut layered_ms = Vec::new();
        for i in 0..poses {
            let r = placed(&rig, i, framing);
            let t = Instant::now();
            layered
                .synthesise(&mut rc, &r, &scene.march, &scene.tf, &settings, &inner)
                .unwrap();
            layered_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let (l_m, l_s) = mean_std(&layered_ms);
        rows.push(serde_json::json!({
            "method": format!(
                "4 corners in {} layers + reprojection ({:?} termination, {:?})",
                settings.layers, settings.termination, settings.interpolation
            ),
            "ms_mean": l_m, "ms_std": l_s, "speedup": full_m / l_m,
        }));
        let mut rank = scene.rank;
        rank.size = size as usize;
        for model in [Model::Direct, Model::Orvi, Model::Ervi] {
            let k = if model == Model::Direct {
                0
            } else {
                rank.count
            };
            let weights = Weights::he_init(model, k, 0);
            let graph = Graph::new(model, size as usize, size as usize, k).unwrap();
            // The ranked volume images depend on the volume and its clipping, not on the
            // camera: computed once per scene, reported apart.
            let t = Instant::now();
            let rvi = (k > 0).then(|| {
                let settings = model.rvi_settings(rank, k, size as usize);
                ranked_images(&volume, &settings).unwrap().images.concat()
            });
            let rank_ms = t.elapsed().as_secs_f64() * 1e3;
            for precision in [Precision::F32, Precision::F16] {
                let mut net = GpuNet::new(&device, graph.clone(), &weights, precision).unwrap();
                let mut total = Vec::new();
                for (i, c) in corner_sets.iter().enumerate() {
                    let views: Vec<&[[f32; 4]]> = c.chunks(px).collect();
                    if i == 0 {
                        // Warm-up, untimed: the first dispatch of each pipeline pays the
                        // driver's compile.
                        let input = prepare_corners(&views, &weights, px);
                        net.run(&input, rvi.as_deref()).unwrap();
                    }
                    let t = Instant::now();
                    let input = prepare_corners(&views, &weights, px);
                    net.run(&input, rvi.as_deref()).unwrap();
                    total.push(corners_ms[i] + t.elapsed().as_secs_f64() * 1e3);
                }
                let (m, s) = mean_std(&total);
                rows.push(serde_json::json!({
                    "method": format!("4 corners + LFSN-{} ({})", model.name(), precision.name()),
                    "ms_mean": m, "ms_std": s, "speedup": full_m / m,
                    "rank_once_ms": if k > 0 { Some(rank_ms) } else { None },
                }));
            }
        }
        scenes.push(serde_json::json!({ "scene": name, "size": size, "placements": poses, "results": rows }));
    }
    let report =
        serde_json::json!({ "bench": "realtime", "device": device.caps().name, "scenes": scenes });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
