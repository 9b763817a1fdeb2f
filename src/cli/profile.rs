//! `lfsn profile`: per kernel invocation of a network, the GPU time (median of R runs), GFLOP/s
//! and GB/s, and a Chrome/Perfetto trace of one run.

use std::path::PathBuf;

use clap::Args;

use super::{open_device, print_json, CliError};
use crate::fsio::atomic_write;
use crate::net::{GpuNet, Graph, KernelTiming, Model, Precision, Weights};

#[derive(Args, Debug)]
pub struct ProfileArgs {
    /// direct, orvi or ervi.
    #[arg(long, value_parser = parse_model)]
    model: Model,
    /// Image width and height (a multiple of 16).
    #[arg(long, default_value_t = 256)]
    size: usize,
    /// f32, f16 (f16 storage, f32 arithmetic) or f16-arith [default: the device's fastest].
    #[arg(long, value_parser = parse_precision)]
    precision: Option<Precision>,
    /// Timed runs after one warm-up run.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Weights file [default: He-initialised weights, seed 0].
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Ranked volume images for the volume branch of He-initialised weights.
    #[arg(long, default_value_t = 16)]
    rvi_count: usize,
    /// Write a Chrome/Perfetto trace (JSON) of the last run here.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn parse_model(s: &str) -> Result<Model, String> {
    Model::parse(s).ok_or_else(|| format!("unknown model {s:?} (direct, orvi, ervi)"))
}

pub fn parse_precision(s: &str) -> Result<Precision, String> {
    Precision::parse(s).ok_or_else(|| format!("unknown precision {s:?} (f32, f16, f16-arith)"))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A Chrome trace-event file of one run: one complete event per kernel invocation.
fn trace_json(timings: &[KernelTiming], device: &str) -> serde_json::Value {
    let events: Vec<serde_json::Value> = timings
        .iter()
        .map(|t| {
            serde_json::json!({
                "name": t.name, "cat": t.kernel, "ph": "X", "pid": 0, "tid": 0,
                "ts": t.start_ms * 1e3, "dur": t.ms * 1e3,
                "args": { "gflops": t.flops as f64 / t.ms / 1e6, "bytes": t.bytes },
            })
        })
        .collect();
    serde_json::json!({ "traceEvents": events, "displayTimeUnit": "ms", "otherData": { "device": device } })
}

pub fn run(a: ProfileArgs) -> Result<(), CliError> {
    if a.runs == 0 {
        return Err(CliError::Usage("--runs must be at least 1".into()));
    }
    let device = open_device()?;
    let weights = match &a.weights {
        Some(p) => Weights::open(p)?,
        None => Weights::he_init(a.model, a.rvi_count, 0),
    };
    if weights.model != a.model {
        return Err(CliError::Usage(format!(
            "--model {} but the weights are {}",
            a.model.name(),
            weights.model.name()
        )));
    }
    let graph = Graph::new(a.model, a.size, a.size, weights.rvi_count).map_err(CliError::Usage)?;
    let precision = match a.precision {
        Some(p) => p,
        None => crate::net::fastest_precision(&device)?,
    };
    let px = a.size * a.size;
    let corners: Vec<f32> = (0..16 * px)
        .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
        .collect();
    let rvi: Option<Vec<f32>> = graph.rvi.map(|_| {
        (0..weights.rvi_count * px)
            .map(|i| ((i * 104_729) % 2000) as f32 / 1000.0 - 1.0)
            .collect()
    });
    let mut net = GpuNet::new(&device, graph.clone(), &weights, precision)?;
    net.run(&corners, rvi.as_deref())?;
    let mut runs = Vec::with_capacity(a.runs);
    for _ in 0..a.runs {
        runs.push(net.run(&corners, rvi.as_deref())?.1);
    }
    let last = runs.last().cloned().unwrap_or_default();
    let kernels: Vec<serde_json::Value> = (0..last.len())
        .map(|k| {
            let ms = median(runs.iter().map(|r| r[k].ms).collect());
            let t = &last[k];
            serde_json::json!({
                "name": t.name, "kernel": t.kernel, "ms": ms,
                "gflops": t.flops as f64 / ms / 1e6, "gbs": t.bytes as f64 / ms / 1e6,
                "flops": t.flops, "bytes": t.bytes,
            })
        })
        .collect();
    let total = median(runs.iter().map(|r| r.iter().map(|t| t.ms).sum()).collect());
    if let Some(path) = &a.trace {
        let text = serde_json::to_string_pretty(&trace_json(&last, &device.caps().name))
            .unwrap_or_default();
        atomic_write(path, text.as_bytes())
            .map_err(|e| CliError::Usage(format!("cannot write trace {}: {e}", path.display())))?;
    }
    let summary = serde_json::json!({
        "device": device.caps().name,
        "model": a.model,
        "size": a.size,
        "precision": precision,
        "tuning": net.tuning(),
        "algos": net.algos(),
        "runs": a.runs,
        "total_ms": total,
        // The direct convolutions' flops (Winograd layers do fewer: theirs are per kernel).
        "gflop": graph.flops() as f64 / 1e9,
        "gflops": graph.flops() as f64 / total / 1e6,
        "kernels": kernels,
    });
    if a.json {
        print_json(&summary);
    } else {
        for k in &kernels {
            eprintln!(
                "{:<24} {:<18} {:>9.3} ms {:>8.1} GFLOP/s {:>7.2} GB/s",
                k["name"].as_str().unwrap_or(""),
                k["kernel"].as_str().unwrap_or(""),
                k["ms"].as_f64().unwrap_or(0.0),
                k["gflops"].as_f64().unwrap_or(0.0),
                k["gbs"].as_f64().unwrap_or(0.0)
            );
        }
        eprintln!(
            "{} {}x{} {}: {:.1} ms ({:.1} GFLOP/s of direct convolutions) on {}",
            a.model.name(),
            a.size,
            a.size,
            precision.name(),
            total,
            graph.flops() as f64 / total / 1e6,
            device.caps().name
        );
    }
    Ok(())
}
