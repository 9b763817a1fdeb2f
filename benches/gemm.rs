//! The batched GEMM of Winograd F(4x4, 3x3) (the middle stage of kernels/winograd.comp) at the
//! shape of LFSN's widest layer (decoder 1's third conv at 256 x 256: 36 positions, 128 x 128
//! channels, 4096 tiles), GFLOP/s for each per-lane blocking (columns x output channels; `f`/`v`
//! U fetched by every lane, `s` shared by subgroup shuffles), best of LFSN_BENCH_REPEATS
//! rounds over all blockings (default 4), next to the f32 multiply-add ceiling: which blocking
//! the engine uses (`src/net/winograd_gpu.rs`). `cargo bench --features bench-kernels --bench gemm` (LFSN_BENCH_ONLY=NAME: only the
//! blockings whose kernel name contains NAME).

use lfsn::gpu::{
    Buffer, BufferUsage, Commands, ComputePipeline, PipelineDesc, SpecValue, TexelFormat, Timeline,
    TimestampPool,
};
use lfsn::kernels::Kernel;
use lfsn::net::fma_ceiling_gflops;

fn main() {
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let (positions, cin, cout, columns) = (36u32, 128u32, 128u32, 4096u32);
    let floats = |n: u32| u64::from(n) * 4;
    let v = Buffer::new(
        &device,
        "V",
        floats(positions * cin * columns),
        BufferUsage::Storage,
    )
    .unwrap();
    // U with the 64 vectors of padding the kernel's lanes may fetch past the end.
    let u = Buffer::new(
        &device,
        "U",
        floats(positions * cin * cout + 256),
        BufferUsage::Storage,
    )
    .unwrap();
    let m = Buffer::new(
        &device,
        "M",
        floats(positions * cout * columns),
        BufferUsage::Storage,
    )
    .unwrap();
    let stamps = TimestampPool::new(&device, 2).unwrap();
    let mut commands = Commands::new(&device).unwrap();
    let mut timeline = Timeline::new(&device).unwrap();
    // The Winograd kernels' push constants (sizes and upsampling unused by the GEMM).
    let push = lfsn::net::ConvPush {
        cin,
        cout,
        height: 256,
        width: 256,
        in_h: 256,
        in_w: 256,
        res_c: 1,
        tiles_p: columns,
        up_sy: 0.0,
        up_sx: 0.0,
    };
    let push = bytemuck::bytes_of(&push);
    let mut rows = Vec::new();
    let mut blockings = Vec::new();
    // LFSN_BENCH_ONLY=NAME: only the blockings whose kernel name contains NAME.
    let only = std::env::var("LFSN_BENCH_ONLY").unwrap_or_default();
    // LFSN_BENCH_REPEATS: dispatches per blocking, the best counts (default 4).
    let repeats: usize = std::env::var("LFSN_BENCH_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4);
    for (kernel, cols, co, v_format) in [
        (Kernel::WinogradGemmT4c8, 4, 8, TexelFormat::R32F),
        (Kernel::WinogradGemmT4c8f, 4, 8, TexelFormat::R32F),
        (Kernel::WinogradGemmT2c16f, 2, 16, TexelFormat::R32F),
        (Kernel::WinogradGemmT4c4f, 4, 4, TexelFormat::R32F),
        (Kernel::WinogradGemmT4c8v, 4, 8, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT4c16v, 4, 16, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT8c8v, 8, 8, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT8c8s, 8, 8, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT4c16s, 4, 16, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT4c32s, 4, 32, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT8c16s, 8, 16, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT4c8s, 4, 8, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT8c4v, 8, 4, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT16c4v, 16, 4, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT16c8v, 16, 8, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT4c16k, 4, 16, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT4c32k, 4, 32, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT8c16k, 8, 16, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT8c8k, 8, 8, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT4c8k, 4, 8, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT8c4k, 8, 4, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT16c4k, 16, 4, TexelFormat::Rgba32F),
        (Kernel::WinogradGemmT16c8k, 16, 8, TexelFormat::Rgba32F),
    ] {
        if !kernel.name().contains(&only) {
            continue;
        }
        let pipeline = ComputePipeline::new(
            &device,
            &PipelineDesc {
                kernel,
                bindings: 3,
                texels: vec![(0, v_format), (1, TexelFormat::Rgba32F)],
                // The workgroup width (kernels/winograd.comp GEMM stage): 64 lanes.
                spec: vec![(
                    lfsn::kernels::spec_id::WINOGRAD_GEMM_LANES,
                    SpecValue::U32(64),
                )],
            },
        )
        .unwrap();
        let groups = [cout / co, columns / (64 * cols), positions];
        blockings.push((kernel, cols, co, pipeline, groups));
    }
    // Round by round over all blockings, so that a spell of load on this shared host slows
    // every blocking alike rather than a few: the best of the rounds counts.
    let mut best = vec![f64::INFINITY; blockings.len()];
    for _ in 0..repeats {
        for ((_, _, _, pipeline, groups), best) in blockings.iter().zip(&mut best) {
            commands
                .begin()
                .unwrap()
                .reset_timestamps(&stamps)
                .timestamp(&stamps, 0)
                .dispatch(pipeline, &[&v, &u, &m], push, *groups)
                .unwrap()
                .timestamp(&stamps, 1);
            commands.submit_and_wait(&mut timeline).unwrap();
            let t = stamps.read_ns(2).unwrap();
            *best = best.min(t[1] - t[0]);
        }
    }
    let flops = 2.0 * f64::from(positions * cin * cout) * f64::from(columns);
    for ((kernel, cols, co, _, _), best) in blockings.iter().zip(best) {
        let gflops = flops / best;
        eprintln!(
            "{}: {:.2} ms, {gflops:.1} GFLOP/s",
            kernel.name(),
            best / 1e6
        );
        rows.push(serde_json::json!({
            "kernel": kernel.name(), "columns": cols, "channels": co, "ms": best / 1e6,
            "gflops": gflops,
        }));
    }
    let ceiling = fma_ceiling_gflops(&device, 5).expect("fma microbenchmark");
    let report = serde_json::json!({
        "bench": "gemm", "device": device.caps().name, "fma_ceiling_gflops": ceiling,
        "results": rows,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
