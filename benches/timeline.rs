//! The frame loop: 100 camera poses around the phantom head, LFSN-Direct, frames per
//! second pipelined (frame N+1's render submitted while frame N synthesises, ordered by
//! timeline semaphores) and serial, in one run, and a Chrome/Perfetto trace of the pipelined
//! run in target/timeline-trace.json. `cargo bench --bench timeline` (LFSN_BENCH_SIZE, default
//! 64; LFSN_BENCH_RUNS poses, default 100).

use lfsn::net::{Model, Precision, Weights};
use lfsn::render::{MarchSettings, Rig, TransferFunction};
use lfsn::timeline::{trace_json, FrameLoop, Pose};
use lfsn::volume::{Volume, Window};

#[allow(dead_code)]
#[path = "common.rs"]
mod common;

fn main() {
    let n = common::runs(100);
    let size: u32 = std::env::var("LFSN_BENCH_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64);
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let volume = Volume::open("phantom:head", Window::Range).unwrap();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), size);
    let weights = Weights::he_init(Model::Direct, 0, 0);
    let precision = lfsn::net::fastest_precision(&device).unwrap_or(Precision::F32);
    let mut frame_loop = FrameLoop::new(&device, &volume, &weights, &rig, precision, None).unwrap();
    let poses: Vec<Pose> = (0..n)
        .map(|i| Pose {
            azimuth_deg: 360.0 * i as f32 / n as f32,
            elevation_deg: 15.0 * (i as f32 * 0.1).sin(),
            distance_mm: rig.distance,
        })
        .collect();
    let march = MarchSettings::default();
    frame_loop
        .run(&rig, &march, &tf, &poses[..2], true, false)
        .unwrap();
    let (pipelined, _) = frame_loop
        .run(&rig, &march, &tf, &poses, true, false)
        .unwrap();
    let (serial, _) = frame_loop
        .run(&rig, &march, &tf, &poses, false, false)
        .unwrap();
    let trace = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/timeline-trace.json");
    std::fs::write(
        &trace,
        serde_json::to_string(&trace_json(&pipelined)).unwrap(),
    )
    .unwrap();
    let busy =
        |r: &lfsn::timeline::LoopReport| r.spans.iter().map(|s| s.end_ms - s.start_ms).sum::<f64>();
    let report = serde_json::json!({
        "bench": "timeline", "device": device.caps().name, "size": size, "poses": n,
        "precision": precision,
        "pipelined": { "fps": pipelined.frames_per_second, "wall_ms": pipelined.wall_ms, "device_busy_ms": busy(&pipelined) },
        "serial": { "fps": serial.frames_per_second, "wall_ms": serial.wall_ms, "device_busy_ms": busy(&serial) },
        "speedup": pipelined.frames_per_second / serial.frames_per_second,
        "trace": trace,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
