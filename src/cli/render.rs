use std::path::PathBuf;
use std::sync::Arc;

use clap::{Args, ValueEnum};

use super::{open_device, print_json, CliError};
use crate::lightfield::LightField;
use crate::render::{MarchSettings, Raycaster, Rig, TransferFunction, CORNERS, VIEWS};
use crate::volume::{Volume, Window};

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum ViewSet {
    /// All 36 views.
    All,
    /// The 4 corner views the network takes.
    Corners,
}

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum BackendArg {
    /// Vulkan, else the reference path with a note.
    Auto,
    Vulkan,
    Reference,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Volume: a .nii, .nii.gz or .dat file, or phantom:head / phantom:torso[:SIZE].
    #[arg(long)]
    volume: String,
    /// Raw value window LOW,HIGH mapped to [0, 1] (default: the volume's range).
    #[arg(long)]
    window: Option<String>,
    /// Transfer function: a preset (mri-sparse, mri-brain, mri-skin, ct-bone, phantom) or a file
    /// of lines "VALUE R G B A". Default: phantom for phantoms, mri-brain otherwise.
    #[arg(long)]
    tf: Option<String>,
    /// Image width and height in pixels.
    #[arg(long, default_value_t = 256)]
    size: u32,
    /// Which views to render.
    #[arg(long, value_enum, default_value_t = ViewSet::All)]
    views: ViewSet,
    /// Sample distance in voxels (of the smallest spacing).
    #[arg(long, default_value_t = 0.5)]
    step: f32,
    /// Turn empty-space skipping off.
    #[arg(long)]
    no_skip: bool,
    /// Early ray termination at this accumulated alpha (1 turns it off).
    #[arg(long, default_value_t = 0.99)]
    ert: f32,
    /// Seed of the per-pixel jitter of ray start positions (off when absent).
    #[arg(long)]
    jitter: Option<u32>,
    /// Vertical field of view, degrees.
    #[arg(long)]
    fov: Option<f32>,
    /// Rig distance from the volume centre, mm (default: frames the bounding sphere).
    #[arg(long)]
    distance: Option<f32>,
    /// Distance between neighbouring cameras, mm (default: 2% of the volume diagonal).
    #[arg(long)]
    camera_spacing: Option<f32>,
    /// Viewing direction about the volume's z axis, degrees.
    #[arg(long, default_value_t = 0.0)]
    azimuth: f32,
    /// Viewing direction above the x-y plane, degrees.
    #[arg(long, default_value_t = 0.0)]
    elevation: f32,
    /// Distance of the convergence plane (sheared frustums); parallel when absent.
    #[arg(long)]
    convergence: Option<f32>,
    /// Where the ray casting runs.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    backend: BackendArg,
    /// Output directory for the light field.
    #[arg(long, default_value = "lightfield-out")]
    out: PathBuf,
    /// Also write the raw views as a safetensors tensor `views` [36, H, W, 4].
    #[arg(long)]
    dump: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: RenderArgs) -> Result<(), CliError> {
    let window = match &a.window {
        Some(w) => Window::parse(w).map_err(CliError::Usage)?,
        None => Window::Range,
    };
    let tf_name = a.tf.clone().unwrap_or_else(|| {
        if a.volume.starts_with("phantom:") {
            "phantom".into()
        } else {
            "mri-brain".into()
        }
    });
    let tf = TransferFunction::open(&tf_name).map_err(CliError::Usage)?;
    let march = MarchSettings {
        step_voxels: a.step,
        early_termination: a.ert,
        jitter_seed: a.jitter,
        skip: !a.no_skip,
        ..MarchSettings::default()
    };
    march.validate().map_err(CliError::Usage)?;

    let volume = Arc::new(Volume::open(&a.volume, window)?);
    let mut rig = Rig::framing(volume.extent_mm(), a.size);
    if let Some(f) = a.fov {
        // Keep the bounding sphere framed at the new field of view.
        rig.distance *= (0.5 * rig.fov_y_deg.to_radians()).sin() / (0.5 * f.to_radians()).sin();
        rig.fov_y_deg = f;
    }
    rig.distance = a.distance.unwrap_or(rig.distance);
    rig.spacing = a.camera_spacing.unwrap_or(rig.spacing);
    rig.azimuth_deg = a.azimuth;
    rig.elevation_deg = a.elevation;
    rig.convergence = a.convergence;
    rig.validate().map_err(CliError::Usage)?;

    let mut note = None;
    let mut raycaster = match a.backend {
        BackendArg::Reference => Raycaster::reference(volume.clone()),
        BackendArg::Vulkan => Raycaster::vulkan(&open_device()?, &volume)?,
        BackendArg::Auto => match open_device() {
            Ok(device) => Raycaster::vulkan(&device, &volume)?,
            Err(e) => {
                note = Some(format!(
                    "no Vulkan device ({e}); rendering on the reference backend"
                ));
                Raycaster::reference(volume.clone())
            }
        },
    };
    if let Some(n) = &note {
        eprintln!("lfsn: note: {n}");
    }
    let views: Vec<usize> = match a.views {
        ViewSet::All => (0..VIEWS).collect(),
        ViewSet::Corners => CORNERS.to_vec(),
    };
    let (pixels, timings) = raycaster.render(&rig, &views, &march, &tf)?;
    let lf = LightField::from_views(rig.width, rig.height, &views, &pixels);
    let summary = serde_json::json!({
        "backend": raycaster.backend(),
        "note": note,
        "volume": { "source": volume.source, "dims": volume.dims, "spacing_mm": volume.spacing, "window": [volume.window.0, volume.window.1] },
        "transfer_function": tf,
        "rig": rig,
        "march": march,
        "views": views,
        "timings": {
            "macrocell_build_ms": timings.macrocell_build_ms,
            "classify_ms": timings.classify_ms,
            "raycast_ms": timings.raycast_ms,
            "ms_per_view": timings.ms_per_view,
            "ms_per_lightfield": timings.ms_per_view * VIEWS as f64,
            "wall_ms": timings.wall_ms,
            "dispatches": timings.dispatches,
        },
        "out": a.out,
    });
    lf.write_dir(&a.out, &summary)?;
    if let Some(d) = &a.dump {
        lf.dump(d)?;
    }
    if a.json {
        print_json(&summary);
    } else {
        eprintln!(
            "{} views of {} at {}x{} on {:?}: {:.2} ms per view (macro cells {:.2} ms, classify {:.3} ms) -> {}",
            views.len(),
            volume.source,
            rig.width,
            rig.height,
            raycaster.backend(),
            timings.ms_per_view,
            timings.macrocell_build_ms,
            timings.classify_ms,
            a.out.display()
        );
    }
    Ok(())
}
