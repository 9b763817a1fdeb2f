//! Ranked-volume-image benchmark: the 16 images of the MNI volume (axis z, 256 x 256),
//! approximate rank pooling on Vulkan (GPU timestamps of the kernels, and wall time including
//! read-back and resampling) against the CPU reference, and exact rank pooling (RankSVM) on the
//! CPU; ORVI and ERVI; medians of LFSN_BENCH_RUNS runs (default 5). `cargo bench --bench rank`.

use std::time::Instant;

use lfsn::rank::{ranked_images, GpuRanker, Order, RviSettings, SolverSettings};
use lfsn::volume::DeviceVolume;

#[path = "common.rs"]
mod common;
use common::median;

fn main() {
    let runs = common::runs(5);
    let volume = common::volume();
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let dv = DeviceVolume::upload(&device, &volume, None).expect("upload");
    let ranker = GpuRanker::new(&device, &dv).expect("pipelines");
    let mut rows = Vec::new();
    for order in [Order::Axis, Order::Entropy] {
        let s = RviSettings {
            order,
            ..Default::default()
        };
        ranker.ranked_images(&dv, &s).expect("warm-up");
        let (mut kernel, mut wall, mut cpu, mut exact) = (vec![], vec![], vec![], vec![]);
        for _ in 0..runs {
            let t = Instant::now();
            let (_, k) = ranker.ranked_images(&dv, &s).expect("vulkan");
            wall.push(t.elapsed().as_secs_f64() * 1e3);
            kernel.push(k.histogram_ms + k.pool_ms);
            let t = Instant::now();
            ranked_images(&volume, &s).expect("reference");
            cpu.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let r = ranked_images(
                &volume,
                &RviSettings {
                    exact: Some(SolverSettings::default()),
                    ..s
                },
            )
            .expect("exact");
            exact.push(t.elapsed().as_secs_f64() * 1e3);
            assert!(r.solver.iter().all(|x| x.converged));
        }
        rows.push(serde_json::json!({
            "order": order,
            "vulkan_kernels_ms": median(kernel),
            "vulkan_wall_ms": median(wall),
            "cpu_approximate_ms": median(cpu),
            "cpu_exact_ms": median(exact),
        }));
    }
    let report = serde_json::json!({ "bench": "rank", "device": device.caps().name, "volume": volume.source, "count": 16, "size": 256, "runs": runs, "results": rows });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
