//! What a lane's store costs by its width (kernels/store_probe.comp): 36 x 16 bytes a lane as
//! vec4 stores against the same bytes as 18 u64vec4 stores, each to its own plane as the
//! Winograd input transform stores V, with planes a power of two apart and 1 KB off it. Best of
//! LFSN_BENCH_RUNS dispatches (default 5), in one run: why the Winograd kernels store 8 floats
//! a lane as a u64vec4. `cargo bench --features bench-kernels --bench stores`.

// Only its run count is used here.
#[allow(dead_code)]
mod common;

use lfsn::gpu::TimestampPool;
use lfsn::gpu::{Buffer, BufferUsage, Commands, ComputePipeline, PipelineDesc, Timeline};
use lfsn::kernels::Kernel;

fn main() {
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    if !device.caps().shader_int64 {
        eprintln!("stores: {} lacks shaderInt64", device.caps().name);
        std::process::exit(1);
    }
    let invocations: u32 = 1 << 18;
    let bytes = u64::from(invocations) * 36 * 16;
    let padding = 1024;
    let out = Buffer::new(
        &device,
        "stores",
        bytes + 36 * padding,
        BufferUsage::Storage,
    )
    .unwrap();
    let stamps = TimestampPool::new(&device, 2).unwrap();
    let mut commands = Commands::new(&device).unwrap();
    let mut timeline = Timeline::new(&device).unwrap();
    let runs = common::runs(5);
    let mut rows = Vec::new();
    for (kernel, store_bytes) in [(Kernel::StoreProbeF32, 16u64), (Kernel::StoreProbeU64, 32)] {
        let pipeline = ComputePipeline::new(
            &device,
            &PipelineDesc {
                kernel,
                bindings: 1,
                texels: vec![],
                spec: vec![],
            },
        )
        .unwrap();
        for pad in [0, padding] {
            // A plane: one store of every invocation, `stride` stores long.
            let stride = (u64::from(invocations) * store_bytes + pad) / store_bytes;
            let push = (stride as u32).to_le_bytes();
            let mut best = f64::INFINITY;
            for _ in 0..runs {
                commands
                    .begin()
                    .unwrap()
                    .reset_timestamps(&stamps)
                    .timestamp(&stamps, 0)
                    .dispatch(&pipeline, &[&out], &push, [invocations / 64, 1, 1])
                    .unwrap()
                    .timestamp(&stamps, 1);
                commands.submit_and_wait(&mut timeline).unwrap();
                let t = stamps.read_ns(2).unwrap();
                best = best.min(t[1] - t[0]);
            }
            let gbs = bytes as f64 / best;
            eprintln!(
                "{} planes {} bytes apart: {:.2} ms, {gbs:.1} GB/s",
                kernel.name(),
                stride * store_bytes,
                best / 1e6
            );
            rows.push(serde_json::json!({
                "kernel": kernel.name(), "store_bytes": store_bytes,
                "plane_bytes": stride * store_bytes, "ms": best / 1e6, "gbs": gbs,
            }));
        }
    }
    let report = serde_json::json!({
        "bench": "stores", "device": device.caps().name, "bytes": bytes, "results": rows,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
