use clap::Args;

use super::{open_device, print_json, settings, CliError};
use crate::gpu::Device;
use crate::gpu::DeviceReport;
use crate::kernels::Kernel;
use crate::net::{plan, Graph, Model, Precision, Tuning};
use crate::volume::{Summary, Volume, Window};

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Also print the plan of this network on the device: how each convolution runs
    /// (direct, winograd, winograd6).
    #[arg(long, value_parser = parse_model)]
    model: Option<Model>,
    /// The plan's image size (a multiple of 16).
    #[arg(long, default_value_t = 256, requires = "model")]
    size: usize,
    /// The plan's precision: f32, f16 or f16-arith.
    #[arg(long, default_value = "f32", value_parser = parse_precision, requires = "model")]
    precision: Precision,
    /// The plan's ranked volume images (ORVI and ERVI).
    #[arg(long, default_value_t = 16, requires = "model")]
    rvi_count: usize,
    /// Describe this volume instead of the device: dims, spacing, orientation, value range and
    /// histogram (a file, a DICOM directory or phantom:NAME).
    #[arg(long, conflicts_with = "model")]
    volume: Option<String>,
    /// With --volume: the window LOW,HIGH (volume units) the histogram spans.
    #[arg(long, requires = "volume")]
    window: Option<String>,
}

fn parse_model(s: &str) -> Result<Model, String> {
    Model::parse(s).ok_or_else(|| format!("{s:?} is not a model: direct, orvi or ervi"))
}

fn parse_precision(s: &str) -> Result<Precision, String> {
    Precision::parse(s).ok_or_else(|| format!("{s:?} is not a precision: f32, f16 or f16-arith"))
}

pub fn run(args: InfoArgs) -> Result<(), CliError> {
    if let Some(spec) = &args.volume {
        let window = match &args.window {
            Some(w) => Window::parse(w).map_err(CliError::Usage)?,
            None => Window::Range,
        };
        let summary = Summary::of(&Volume::open(spec, window)?);
        if args.json {
            print_json(
                &serde_json::to_value(&summary).map_err(|e| CliError::Usage(e.to_string()))?,
            );
        } else {
            summary.lines().iter().for_each(|l| println!("{l}"));
        }
        return Ok(());
    }
    let device = open_device()?;
    let report = DeviceReport::of(&device);
    let kernels: Vec<&str> = Kernel::ALL.iter().map(|k| k.name()).collect();
    if args.json {
        let mut v = serde_json::to_value(&report).map_err(|e| CliError::Usage(e.to_string()))?;
        v["kernels"] = serde_json::json!(kernels);
        // The settings in force, the device's quirks and the networks' tuning they give.
        v["settings"] = serde_json::json!(settings());
        v["quirks"] = serde_json::json!(device.caps().quirks);
        v["tuning"] = serde_json::json!(Tuning::for_device(&device));
        if let Some(model) = args.model {
            v["plan"] = plan_json(&device, model, args.size, args.precision, args.rvi_count)?;
        }
        print_json(&v);
        return Ok(());
    }
    let r = &report;
    println!("device            {} ({})", r.device, r.device_type);
    println!("driver            {} — {}", r.driver, r.driver_info);
    println!("api               Vulkan {}", r.api_version);
    println!(
        "subgroup          size {} (min {}, max {}), size control {}",
        r.subgroup_size, r.min_subgroup_size, r.max_subgroup_size, r.subgroup_size_control
    );
    println!("subgroup ops      {}", r.subgroup_operations.join(", "));
    println!(
        "f16               arithmetic {}, 16-bit storage {}{}",
        r.shader_float16,
        r.storage_buffer_16bit,
        r.f16_fallback
            .map(|f| format!(" (networks fall back to {f})"))
            .unwrap_or_default()
    );
    println!(
        "int64             {}{}",
        r.shader_int64,
        if r.shader_int64 {
            ""
        } else {
            " (networks run no Winograd layer)"
        }
    );
    println!("timeline sem.     {}", r.timeline_semaphores);
    println!(
        "frame export      {}",
        match (r.external_memory_fd, r.external_semaphore_fd) {
            (true, true) => "memory and semaphores (VK_KHR_external_memory_fd, _semaphore_fd)",
            (true, false) => "memory (VK_KHR_external_memory_fd); no semaphore export",
            (false, _) => "none: frames are copied into the host's buffer",
        }
    );
    for (i, h) in r.heaps.iter().enumerate() {
        println!(
            "heap {i}            {:.1} GiB{}",
            h.size_bytes as f64 / (1u64 << 30) as f64,
            if h.device_local { " device-local" } else { "" }
        );
    }
    println!("storage binding   {} bytes max", r.max_storage_buffer_range);
    println!(
        "workgroup         {} invocations, size {:?}, count {:?}, {} bytes shared",
        r.max_compute_work_group_invocations,
        r.max_compute_work_group_size,
        r.max_compute_work_group_count,
        r.max_compute_shared_memory_size
    );
    println!("timestamps        {} ns per tick", r.timestamp_period_ns);
    println!(
        "pipeline cache    {}",
        if r.pipeline_cache_from_disk {
            "loaded from disk"
        } else {
            "cold"
        }
    );
    println!("kernels           {}", kernels.join(", "));
    println!("quirks            {:?}", device.caps().quirks);
    println!("tuning            {:?}", Tuning::for_device(&device));
    println!("settings          {:?}", settings());
    if let Some(model) = args.model {
        println!(
            "plan              {}",
            plan_json(&device, model, args.size, args.precision, args.rvi_count)?
        );
    }
    Ok(())
}

/// Each convolution of `model` at `size` and how the device runs it.
fn plan_json(
    device: &Device,
    model: Model,
    size: usize,
    precision: Precision,
    rvi_count: usize,
) -> Result<serde_json::Value, CliError> {
    let k = if model == Model::Direct { 0 } else { rvi_count };
    let graph = Graph::new(model, size, size, k).map_err(CliError::Usage)?;
    let algos = plan(device, &graph, precision, &Tuning::for_device(device));
    Ok(serde_json::json!({
        "model": model,
        "size": size,
        "precision": precision,
        "convolutions": graph
            .convs
            .iter()
            .zip(&algos)
            .map(|(c, a)| serde_json::json!({ "name": c.name, "algo": a }))
            .collect::<Vec<_>>(),
    }))
}
