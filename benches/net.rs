//! The networks on this device: LFSN-Direct and LFSN-ORVI at 256 x 256 and
//! 128 x 128, ms per synthesis (sum of the kernels' GPU timestamps, median and best of
//! LFSN_BENCH_RUNS runs, default 3) for each precision, with the device's plan (Winograd on the
//! wide layers), with both Winograd variants by work where the device's plan keeps to one
//! (`both`), and with every conv direct (bit-exact to the direct reference), the effective
//! GFLOP/s (the direct convolutions' flops over the median time), and the device's f32
//! multiply-add ceiling from our microbenchmark kernel, to state efficiency, measured before and
//! after the networks: on a host shared with other machines a drop between the two says the
//! run was slowed down.
//! `cargo bench --bench net` (`LFSN_BENCH_ONLY=fma` runs only the ceiling, any other value only
//! the rows whose label, e.g. `Direct 256 f32 device`, contains it).

use lfsn::net::{
    fma_ceiling_gflops, GpuNet, Graph, Model, Precision, Tuning, Weights, WINOGRAD_TILES,
};

// Shared with the other benchmarks; this one needs no volume.
#[allow(dead_code)]
#[path = "common.rs"]
mod common;
use common::median;

fn main() {
    let runs = common::runs(3);
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let ceiling = fma_ceiling_gflops(&device, 5).expect("fma microbenchmark");
    eprintln!("f32 multiply-add ceiling: {ceiling:.1} GFLOP/s");
    let mut rows = Vec::new();
    let only = std::env::var("LFSN_BENCH_ONLY").unwrap_or_default();
    if only != "fma" {
        for model in [Model::Direct, Model::Orvi] {
            for size in [256, 128] {
                let k = if model == Model::Direct { 0 } else { 16 };
                let graph = Graph::new(model, size, size, k).unwrap();
                let weights = Weights::he_init(model, k, 0);
                let corners = vec![0.5f32; 16 * size * size];
                let rvi = (k > 0).then(|| vec![0.25f32; k * size * size]);
                for precision in Precision::ALL {
                    let tuning = Tuning::for_device(&device);
                    // Winograd layers of the device's plan (none: its direct plan is the same).
                    let mut device_winograd = None;
                    let label_of =
                        |plan: &str| format!("{model:?} {size} {} {plan}", precision.name());
                    // `both`: the two Winograd variants by work (F(6x6) where it has less),
                    // where the device's plan keeps to one.
                    let device_tiles = tuning.winograd_tiles;
                    let both = Tuning {
                        winograd_tiles: WINOGRAD_TILES,
                        ..tuning
                    };
                    for (plan, tuning) in [
                        ("device", tuning),
                        ("both", both),
                        ("direct", tuning.direct_only()),
                    ] {
                        if plan == "both" && device_tiles == WINOGRAD_TILES {
                            continue;
                        }
                        // The device's plan is built for its own row and to tell whether the
                        // direct row differs from it.
                        let needed = label_of(plan).contains(&only)
                            || (plan == "device" && label_of("direct").contains(&only));
                        if !needed {
                            continue;
                        }
                        if plan == "direct" && device_winograd == Some(0) {
                            continue;
                        }
                        let Ok(mut net) = GpuNet::with_tuning(
                            &device,
                            graph.clone(),
                            &weights,
                            precision,
                            tuning,
                        ) else {
                            eprintln!("{model:?} {precision:?}: not supported here");
                            continue;
                        };
                        let winograd = net.algos().iter().filter(|a| a.tile().is_some()).count();
                        device_winograd.get_or_insert(winograd);
                        let label = label_of(plan);
                        if !label.contains(&only) {
                            continue;
                        }
                        net.run(&corners, rvi.as_deref()).expect("warm-up");
                        let t: Vec<f64> = (0..runs)
                            .map(|_| {
                                let (_, k) = net.run(&corners, rvi.as_deref()).expect("run");
                                k.iter().map(|t| t.ms).sum()
                            })
                            .collect();
                        let best = t.iter().copied().fold(f64::INFINITY, f64::min);
                        let ms = median(t);
                        let gflops = graph.flops() as f64 / ms / 1e6;
                        eprintln!(
                            "{label} ({winograd} Winograd layers): {ms:.1} ms (best {best:.1}), {gflops:.1} effective GFLOP/s"
                        );
                        rows.push(serde_json::json!({
                            "model": model, "size": size, "precision": precision, "plan": plan,
                            "winograd_layers": winograd, "ms": ms, "best_ms": best,
                            "gflops": gflops, "efficiency": gflops / ceiling,
                        }));
                    }
                }
            }
        }
    }
    let ceiling_after = fma_ceiling_gflops(&device, 5).expect("fma microbenchmark");
    eprintln!("f32 multiply-add ceiling after: {ceiling_after:.1} GFLOP/s");
    let report = serde_json::json!({
        "bench": "net", "device": device.caps().name, "runs": runs,
        "fma_ceiling_gflops": ceiling, "fma_ceiling_after_gflops": ceiling_after,
        "results": rows,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
