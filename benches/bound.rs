//! Error-bounded light fields in one run on one device: for each scene, size and camera, each
//! synthesis method's light field with and without the bound, against ray casting all 36 views
//! (the ground truth, same march settings): the time split (synthesis, probes, ray casting what
//! broke the bound), what was ray cast, and the true PSNR of the returned views over all pixels
//! (worst view, views below the floor and 2 dB below it).
//! `cargo bench --bench bound` (LFSN_BENCH_SCENES, default "mni-head,mni-gi";
//! LFSN_BENCH_SIZES, default "128,256"; LFSN_BENCH_BLOCKS, probe blocks, default "8,4";
//! LFSN_BENCH_FLOOR, dB, default 40; LFSN_BENCH_PLACEMENTS, cameras, default 3;
//! LFSN_BENCH_METHODS, "bilinear", "layers S" or "layers S refined A", default
//! "layers 8,bilinear"; LFSN_BENCH_DEFECTS, the defect rule's
//! multiples, default "4"; LFSN_BENCH_REFINE_FLOOR, the refined layers' floor, "off" or an
//! alpha, default 1/255; LFSN_BENCH_RUNS, timed runs of the unbounded synthesis, default 3,
//! the median reported).

use std::sync::Arc;
use std::time::Instant;

use lfsn::bound::{bound_views, BoundSettings, ErrorBound, ProbePattern};
use lfsn::dataset::camera_placement;
use lfsn::eval::{bilinear_view, psnr};
use lfsn::layered::{LayeredSettings, LayeredSynth};
use lfsn::render::{inner_views, Raycaster, Rig, CORNERS, VIEWS};
use lfsn::scene::Scene;

#[path = "common.rs"]
#[allow(dead_code)]
mod common;

use common::env_list as list;

type Views = Vec<Vec<[f32; 4]>>;

/// The 32 inner views by `method`, and the ms it took.
fn synthesise(
    method: &str,
    rc: &mut Raycaster,
    layered: &mut LayeredSynth,
    rig: &Rig,
    scene: &Scene,
) -> (Views, f64) {
    let inner: Vec<usize> = inner_views().collect();
    let t = Instant::now();
    let views = if method == "bilinear" {
        let (c, _) = rc.render(rig, &CORNERS, &scene.march, &scene.tf).unwrap();
        let px = (rig.width * rig.height) as usize;
        let c: Vec<&[[f32; 4]]> = c.chunks(px).collect();
        inner
            .iter()
            .map(|&v| bilinear_view([c[0], c[1], c[2], c[3]], v))
            .collect()
    } else {
        // "layers S", or "layers S refined A".
        let words: Vec<&str> = method.split_whitespace().collect();
        let settings = match words.as_slice() {
            ["layers", s] | ["layers", s, "refined", _] => LayeredSettings {
                layers: s.parse().expect("LFSN_BENCH_METHODS: a layer count"),
                refine: words.get(3).map(|a| a.parse().expect("a refinement alpha")),
                refine_floor: common::refine_floor(),
                ..Default::default()
            },
            _ => panic!(
                "LFSN_BENCH_METHODS: {method} is not bilinear, layers S or layers S refined A"
            ),
        };
        layered
            .synthesise(rc, rig, &scene.march, &scene.tf, &settings, &inner)
            .unwrap()
            .views
    };
    (views, t.elapsed().as_secs_f64() * 1e3)
}

fn main() {
    // The environment's device and tuning, never the validation layer (it would time itself).
    let settings = lfsn::cli::settings();
    let device = lfsn::gpu::Device::new(
        lfsn::gpu::Instance::new(lfsn::gpu::Validation::Off).expect("Vulkan instance"),
        settings,
    )
    .expect("a Vulkan device");
    let floor: f64 = list("LFSN_BENCH_FLOOR", "40")[0];
    let blocks: Vec<u32> = list("LFSN_BENCH_BLOCKS", "8,4");
    let placements: usize = list("LFSN_BENCH_PLACEMENTS", "3")[0];
    let runs = common::runs(3);
    let methods: Vec<String> = list("LFSN_BENCH_METHODS", "layers 8,bilinear");
    let defects: Vec<f64> = list("LFSN_BENCH_DEFECTS", "4");
    println!("# bound: {} ({floor} dB floor)\n", device.caps().name);
    println!("| scene | size | camera | method | probes | synthesis ms | probes ms | ray casting ms | bounded / unbounded | ray cast 36 / bounded | views + tiles ray cast | worst dB | views < {floor} | views < {} | worst unbounded dB |", floor - 2.0);
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for scene_name in list::<String>("LFSN_BENCH_SCENES", "mni-head,mni-gi") {
        let scene = Scene::open(&scene_name, &common::data_dir()).expect("scene");
        let volume = Arc::new(scene.load_volume().expect("volume"));
        let mut rc = Raycaster::vulkan(&device, &volume).expect("ray caster");
        let mut layered = LayeredSynth::new(Some(&device)).expect("layered synthesis");
        for size in list::<u32>("LFSN_BENCH_SIZES", "128,256") {
            let mut base = scene.rig_for(volume.extent_mm());
            (base.width, base.height) = (size, size);
            for cam in 0..placements {
                let rig = if cam == 0 {
                    base.clone()
                } else {
                    let p = camera_placement(11, cam, base.distance);
                    Rig {
                        azimuth_deg: p.azimuth_deg,
                        elevation_deg: p.elevation_deg,
                        distance: p.distance_mm,
                        ..base.clone()
                    }
                };
                let all: Vec<usize> = (0..VIEWS).collect();
                rc.render(&rig, &all, &scene.march, &scene.tf).unwrap();
                let t = Instant::now();
                let (truth, _) = rc.render(&rig, &all, &scene.march, &scene.tf).unwrap();
                let full_ms = t.elapsed().as_secs_f64() * 1e3;
                let px = (size * size) as usize;
                let truth_of = |v: usize| &truth[v * px..(v + 1) * px];
                let one = [lfsn::render::RayPixel {
                    view: 0,
                    x: 0,
                    y: 0,
                }];
                rc.render_pixels(&rig, &one, &scene.march, &scene.tf)
                    .unwrap();
                for method in &methods {
                    let method = method.as_str();
                    synthesise(method, &mut rc, &mut layered, &rig, &scene);
                    let mut times = Vec::new();
                    let mut views = Vec::new();
                    for _ in 0..runs.max(1) {
                        let (v, ms) = synthesise(method, &mut rc, &mut layered, &rig, &scene);
                        times.push(ms);
                        views = v;
                    }
                    let synth_ms = common::median(times);
                    let worst = |views: &Views| {
                        views
                            .iter()
                            .zip(inner_views())
                            .map(|(img, v)| psnr(img, truth_of(v)).min(100.0))
                            .collect::<Vec<f64>>()
                    };
                    let unbounded = worst(&views).into_iter().fold(f64::INFINITY, f64::min);
                    for (&block, &defect) in blocks
                        .iter()
                        .flat_map(|b| defects.iter().map(move |d| (b, d)))
                    {
                        let settings = BoundSettings {
                            defect_multiple: defect,
                            bound: Some(ErrorBound {
                                min_psnr_db: Some(floor),
                                max_error: None,
                            }),
                            probes: ProbePattern { block, seed: 0 },
                            ..Default::default()
                        };
                        let mut bounded = views.clone();
                        let mut list: Vec<(usize, &mut [[f32; 4]])> = inner_views()
                            .zip(bounded.iter_mut().map(Vec::as_mut_slice))
                            .collect();
                        let r = bound_views(
                            &mut rc,
                            &rig,
                            &scene.march,
                            &scene.tf,
                            &mut list,
                            &settings,
                        )
                        .unwrap();
                        let p = worst(&bounded);
                        let total = synth_ms + r.timings.total_ms;
                        println!(
                            "| {scene_name} | {size} | {cam} | {method} | 1/{}, defect {defect} | {synth_ms:.1} | {:.1} | {:.1} | {:.2} | {:.2} | {} + {} | {:.2} | {} | {} | {unbounded:.2} |",
                            block * block,
                            r.timings.probes_ms,
                            r.timings.rerender_ms,
                            total / synth_ms,
                            full_ms / total,
                            r.rerendered_views,
                            r.rerendered_tiles,
                            p.iter().copied().fold(f64::INFINITY, f64::min),
                            p.iter().filter(|&&q| q < floor).count(),
                            p.iter().filter(|&&q| q < floor - 2.0).count(),
                        );
                    }
                }
                println!(
                    "| {scene_name} | {size} | {cam} | ray cast 36 | | {full_ms:.1} | | | | | | | | | |"
                );
            }
        }
    }
}
