//! What the device is fast at, measured: the fastest precision for the networks and the f32
//! multiply-add ceiling the benches compare kernels against.

use std::sync::Arc;

use super::gpu::GpuNet;
use super::graph::Graph;
use super::precision::Precision;
use super::weights::Weights;
use super::NetError;
use crate::gpu::{
    Buffer, BufferUsage, Commands, ComputePipeline, Device, PipelineDesc, Timeline, TimestampPool,
};
use crate::kernels::Kernel;

/// The precision whose kernels run fastest on `device`: LFSN-Direct at 64 x 64, the best of 3
/// timed runs per supported precision after a warm-up run (one run alone picks by the noise of
/// a shared machine), remembered per device for the process.
pub fn fastest_precision(device: &Arc<Device>) -> Result<Precision, NetError> {
    static CHOSEN: std::sync::Mutex<Option<(String, Precision)>> = std::sync::Mutex::new(None);
    let name = device.caps().name.clone();
    let mut chosen = CHOSEN.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((n, p)) = chosen.as_ref() {
        if *n == name {
            return Ok(*p);
        }
    }
    let graph = Graph::new(super::Model::Direct, 64, 64, 0).map_err(NetError::Invalid)?;
    let weights = Weights::he_init(super::Model::Direct, 0, 0);
    let corners = vec![0.5f32; graph.tensors[graph.corners].len()];
    let mut best = (f64::INFINITY, Precision::F32);
    for p in Precision::ALL {
        let Ok(mut net) = GpuNet::new(device, graph.clone(), &weights, p) else {
            continue;
        };
        net.run(&corners, None)?;
        let mut ms = f64::INFINITY;
        for _ in 0..3 {
            ms = ms.min(net.run(&corners, None)?.1.iter().map(|t| t.ms).sum());
        }
        if ms < best.0 {
            best = (ms, p);
        }
    }
    *chosen = Some((name, best.1));
    Ok(best.1)
}

/// The push constants of kernels/fma_peak.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct FmaPush {
    pub iterations: u32,
    pub k: f32,
}

/// The device's f32 multiply-add ceiling in GFLOP/s, from kernels/fma_peak.comp (64 multiply-
/// adds of vec4 per loop iteration, 2 flops each), best of `runs` dispatches.
pub fn fma_ceiling_gflops(device: &Arc<Device>, runs: usize) -> Result<f64, NetError> {
    const INVOCATIONS: u32 = 64 * 512;
    const ITERATIONS: u32 = 2048;
    let pipeline = ComputePipeline::new(
        device,
        &PipelineDesc {
            kernel: Kernel::FmaPeak,
            bindings: 1,
            texels: vec![],
            spec: vec![],
        },
    )?;
    let sink = Buffer::new(
        device,
        "fma sink",
        u64::from(INVOCATIONS) * 16,
        BufferUsage::Storage,
    )?;
    let stamps = TimestampPool::new(device, 2)?;
    let mut commands = Commands::new(device)?;
    let mut timeline = Timeline::new(device)?;
    let push = FmaPush {
        iterations: ITERATIONS,
        k: 0.999,
    };
    let mut best = f64::INFINITY;
    for _ in 0..runs.max(1) + 1 {
        commands
            .begin()?
            .reset_timestamps(&stamps)
            .timestamp(&stamps, 0)
            .dispatch(
                &pipeline,
                &[&sink],
                bytemuck::bytes_of(&push),
                [INVOCATIONS / 64, 1, 1],
            )?
            .timestamp(&stamps, 1);
        commands.submit_and_wait(&mut timeline)?;
        let t = stamps.read_ns(2)?;
        best = best.min(t[1] - t[0]);
    }
    let flops = f64::from(INVOCATIONS) * f64::from(ITERATIONS) * 64.0 * 4.0 * 2.0;
    Ok(flops / best)
}
