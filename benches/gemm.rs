//! Whether Winograd can win on this device (issue 5): the batched GEMM of Winograd's middle
//! stage (kernels/gemm_probe.comp) at the shape of LFSN's widest layers (128 x 128 channels,
//! 16384 tiles), GFLOP/s for two per-lane blockings, best of 4 dispatches, next to the f32
//! multiply-add ceiling. `cargo bench --bench gemm`.

use lfsn::gpu::{
    Buffer, BufferUsage, Commands, ComputePipeline, PipelineDesc, TexelFormat, Timeline,
    TimestampPool,
};
use lfsn::kernels::Kernel;
use lfsn::net::fma_ceiling_gflops;

fn main() {
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let (cin, cout, columns) = (128u32, 128u32, 16384u32);
    let floats = |n: u32| u64::from(n) * 4;
    let b = Buffer::new(&device, "B", floats(cin * columns), BufferUsage::Storage).unwrap();
    let a = Buffer::new(&device, "A", floats(cin * cout), BufferUsage::Storage).unwrap();
    let c = Buffer::new(&device, "C", floats(cout * columns), BufferUsage::Storage).unwrap();
    let stamps = TimestampPool::new(&device, 2).unwrap();
    let mut commands = Commands::new(&device).unwrap();
    let mut timeline = Timeline::new(&device).unwrap();
    let mut push = cin.to_le_bytes().to_vec();
    push.extend_from_slice(&columns.to_le_bytes());
    let mut rows = Vec::new();
    for (kernel, tiles, channels) in [(Kernel::GemmProbeT4c4, 4, 4), (Kernel::GemmProbeT4c8, 4, 8)]
    {
        let pipeline = ComputePipeline::new(
            &device,
            &PipelineDesc {
                kernel,
                bindings: 3,
                texels: vec![(0, TexelFormat::R32F), (1, TexelFormat::Rgba32F)],
                push_constant_bytes: 8,
                spec: vec![],
            },
        )
        .unwrap();
        let groups = [columns / (64 * tiles), cout / channels, 1];
        let mut best = f64::INFINITY;
        for _ in 0..4 {
            commands
                .begin()
                .unwrap()
                .reset_timestamps(&stamps)
                .timestamp(&stamps, 0)
                .dispatch(&pipeline, &[&b, &a, &c], &push, groups)
                .unwrap()
                .timestamp(&stamps, 1);
            commands.submit_and_wait(&mut timeline).unwrap();
            let t = stamps.read_ns(2).unwrap();
            best = best.min(t[1] - t[0]);
        }
        let gflops = 2.0 * f64::from(cin) * f64::from(cout) * f64::from(columns) / best;
        eprintln!(
            "{}: {:.2} ms, {gflops:.1} GFLOP/s",
            kernel.name(),
            best / 1e6
        );
        rows.push(serde_json::json!({
            "kernel": kernel.name(), "ms": best / 1e6, "gflops": gflops,
        }));
    }
    let ceiling = fma_ceiling_gflops(&device, 5).expect("fma microbenchmark");
    let report = serde_json::json!({
        "bench": "gemm", "device": device.caps().name, "fma_ceiling_gflops": ceiling,
        "results": rows,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
