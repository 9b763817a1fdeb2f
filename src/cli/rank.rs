use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, ValueEnum};

use super::{open_device, print_json, CliError};
use crate::fsio::atomic_write;
use crate::rank::{ranked_images, Axis, GpuRanker, Order, RviSettings, SolverSettings};
use crate::scene::Scene;
use crate::volume::{DeviceVolume, Volume, Window};

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum AxisArg {
    X,
    Y,
    Z,
}

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum OrderArg {
    /// Slices in axis order (ORVI).
    Axis,
    /// Slices by ascending histogram entropy (ERVI).
    Entropy,
}

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum RankBackend {
    /// Vulkan for approximate pooling (else the reference path, with a note); the exact RankSVM
    /// always runs on the CPU.
    Auto,
    Vulkan,
    Reference,
}

#[derive(Args, Debug)]
pub struct RankArgs {
    /// A scene (TOML file or built-in name): its volume, window and [rank] settings. Flags given
    /// with it override it.
    #[arg(long, conflicts_with_all = ["volume", "window"])]
    scene: Option<String>,
    /// Volume: a .nii, .nii.gz or .dat file, or phantom:head / phantom:torso[:SIZE].
    #[arg(long, required_unless_present = "scene")]
    volume: Option<String>,
    /// Raw value window LOW,HIGH mapped to [0, 1] (default: the volume's range).
    #[arg(long)]
    window: Option<String>,
    /// Axis the slices are taken along [default: z].
    #[arg(long, value_enum)]
    axis: Option<AxisArg>,
    /// Slice order within each sub-volume [default: axis].
    #[arg(long, value_enum)]
    order: Option<OrderArg>,
    /// Exact rank pooling (RankSVM) instead of approximate rank pooling.
    #[arg(long)]
    exact: bool,
    /// Regularisation of the exact RankSVM.
    #[arg(long, default_value_t = 1e-3)]
    lambda: f64,
    /// Relative duality-gap tolerance of the exact solver.
    #[arg(long, default_value_t = 1e-10)]
    tolerance: f64,
    /// Number of sub-volumes (images) [default: 16].
    #[arg(long)]
    count: Option<usize>,
    /// Output width and height [default: 256].
    #[arg(long)]
    size: Option<usize>,
    /// Output safetensors file (tensor `rvi` [K, N, N], f32).
    #[arg(long)]
    out: PathBuf,
    /// Also write colour-mapped PNG previews into this directory.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Where approximate pooling runs.
    #[arg(long, value_enum, default_value_t = RankBackend::Auto)]
    backend: RankBackend,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// Diverging blue - white - red map of [-1, 1].
fn colour(v: f32) -> [u8; 3] {
    let t = v.clamp(-1.0, 1.0);
    let ch = |x: f32| (x.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    if t < 0.0 {
        [ch(1.0 + t), ch(1.0 + t * 0.7), 255]
    } else {
        [255, ch(1.0 - t * 0.7), ch(1.0 - t)]
    }
}

pub fn run(a: RankArgs) -> Result<(), CliError> {
    let t0 = Instant::now();
    let (volume, base) = match &a.scene {
        Some(spec) => {
            let scene = Scene::open(spec, &super::settings().data_dir)?;
            (scene.load_volume()?, scene.rank)
        }
        None => {
            let window = match &a.window {
                Some(w) => Window::parse(w).map_err(CliError::Usage)?,
                None => Window::Range,
            };
            (
                Volume::open(a.volume.as_deref().unwrap_or_default(), window)?,
                RviSettings::default(),
            )
        }
    };
    let load_ms = t0.elapsed().as_secs_f64() * 1e3;
    let settings = RviSettings {
        axis: match a.axis {
            Some(AxisArg::X) => Axis::X,
            Some(AxisArg::Y) => Axis::Y,
            Some(AxisArg::Z) => Axis::Z,
            None => base.axis,
        },
        order: match a.order {
            Some(OrderArg::Axis) => Order::Axis,
            Some(OrderArg::Entropy) => Order::Entropy,
            None => base.order,
        },
        count: a.count.unwrap_or(base.count),
        size: a.size.unwrap_or(base.size),
        exact: a.exact.then_some(SolverSettings {
            lambda: a.lambda,
            tolerance: a.tolerance,
            ..Default::default()
        }),
    };
    let t1 = Instant::now();
    let usage = |e: crate::rank::RankError| CliError::Usage(e.to_string());
    let mut note = None;
    let device = match (a.backend, a.exact) {
        (RankBackend::Reference, _) | (_, true) => None,
        (RankBackend::Vulkan, false) => Some(open_device()?),
        (RankBackend::Auto, false) => match open_device() {
            Ok(d) => Some(d),
            Err(e) => {
                note = Some(format!(
                    "no Vulkan device ({e}); computing on the reference backend"
                ));
                None
            }
        },
    };
    if let Some(n) = &note {
        eprintln!("lfsn: note: {n}");
    }
    let (rvi, backend, device_ms) = match &device {
        Some(device) => {
            let dv = DeviceVolume::upload(device, &volume, None)?;
            let ranker = GpuRanker::new(device, &dv).map_err(usage)?;
            let (rvi, t) = ranker.ranked_images(&dv, &settings).map_err(usage)?;
            (rvi, "vulkan", Some(t))
        }
        None => (
            ranked_images(&volume, &settings).map_err(usage)?,
            "reference",
            None,
        ),
    };
    let compute_ms = t1.elapsed().as_secs_f64() * 1e3;
    for (k, r) in rvi.solver.iter().enumerate().filter(|(_, r)| !r.converged) {
        eprintln!(
            "lfsn: warning: the exact solver stopped after {} sweeps on sub-volume {k} at relative duality gap {:.2e} (tolerance {:.0e})",
            r.sweeps, r.relative_gap, a.tolerance
        );
    }

    let data: Vec<f32> = rvi.images.iter().flatten().copied().collect();
    let shape = vec![rvi.images.len(), settings.size, settings.size];
    let write_err = |e: String| CliError::Usage(format!("{}: {e}", a.out.display()));
    let view = safetensors::tensor::TensorView::new(
        safetensors::Dtype::F32,
        shape,
        bytemuck::cast_slice(&data),
    )
    .map_err(|e| write_err(e.to_string()))?;
    let meta = HashMap::from([
        (
            "lfsn.rvi_settings".to_string(),
            serde_json::to_string(&settings).unwrap_or_default(),
        ),
        (
            "lfsn.rvi_orders".to_string(),
            serde_json::to_string(&rvi.orders).unwrap_or_default(),
        ),
        ("lfsn.volume".to_string(), volume.source.clone()),
    ]);
    let bytes = safetensors::tensor::serialize([("rvi", view)], &Some(meta))
        .map_err(|e| write_err(e.to_string()))?;
    atomic_write(&a.out, &bytes).map_err(|e| write_err(e.to_string()))?;
    if let Some(dir) = &a.png {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::Usage(format!("{}: {e}", dir.display())))?;
        for (k, img) in rvi.images.iter().enumerate() {
            let rgb: Vec<u8> = img.iter().flat_map(|&v| colour(v)).collect();
            let path = dir.join(format!("rvi_{k:02}.png"));
            let png = image::RgbImage::from_raw(settings.size as u32, settings.size as u32, rgb)
                .ok_or_else(|| CliError::Usage("image size".into()))?;
            let mut buf = Vec::new();
            png.write_to(&mut std::io::Cursor::new(&mut buf), image::ImageFormat::Png)
                .map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?;
            atomic_write(&path, &buf)
                .map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?;
        }
    }
    let summary = serde_json::json!({
        "backend": backend,
        "note": note,
        "volume": { "source": volume.source, "dims": volume.dims },
        "settings": settings,
        "images": rvi.images.len(),
        "orders": rvi.orders,
        "solver": rvi.solver,
        "timings": { "load_ms": load_ms, "compute_ms": compute_ms, "device": device_ms },
        "out": a.out,
    });
    if a.json {
        print_json(&summary);
    } else {
        eprintln!(
            "{} ranked volume images of {} in {:.1} ms -> {}",
            rvi.images.len(),
            volume.source,
            compute_ms,
            a.out.display()
        );
    }
    Ok(())
}
