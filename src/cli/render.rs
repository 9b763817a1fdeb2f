use std::path::PathBuf;
use std::sync::Arc;

use clap::{Args, ValueEnum};

use super::rig_args::RigArgs;
use super::{open_device, print_json, CliError};
use crate::lightfield::LightField;
use crate::render::{MarchSettings, Raycaster, Rig, TfPoints, TfUnits};
use crate::scene::Scene;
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
    /// A scene: a TOML file or a built-in name (phantom-head). Flags given with it override it.
    #[arg(long, conflicts_with_all = ["volume", "window", "tf"])]
    scene: Option<String>,
    /// Volume: a .nii, .nii.gz, .nrrd, .nhdr, .mhd, .mha or .dat file, a DICOM series (its
    /// directory, or one of its .dcm files), or phantom:head / phantom:torso[:SIZE].
    #[arg(long, required_unless_present = "scene")]
    volume: Option<String>,
    /// Value window LOW,HIGH in the volume's units (HU for CT) mapped to [0, 1] (default: the
    /// volume's range, or the span of a transfer function in volume units).
    #[arg(long)]
    window: Option<String>,
    /// Transfer function: a preset (mri-sparse, mri-brain, mri-skin, ct-bone, phantom; in HU or
    /// MR units: slicer-ct-bone, slicer-ct-soft-tissue, slicer-ct-lung, slicer-mr-default), a
    /// ParaView colour map (.json), a Slicer volume property (.vp), an Inviwo function (.itf),
    /// or a file of lines "VALUE R G B A". Default: phantom for phantoms, mri-brain otherwise.
    #[arg(long)]
    tf: Option<String>,
    /// Units of the transfer function's values, where the file does not fix them: normalised
    /// (over the window) or volume (the volume's own values).
    #[arg(long, value_parser = parse_units, conflicts_with = "scene")]
    tf_units: Option<TfUnits>,
    /// Which views to render.
    #[arg(long, value_enum, default_value_t = ViewSet::All)]
    views: ViewSet,
    /// Sample distance in voxels (of the smallest spacing) [default: 0.5].
    #[arg(long)]
    step: Option<f32>,
    /// Turn empty-space skipping off.
    #[arg(long)]
    no_skip: bool,
    /// Early ray termination at this accumulated alpha (1 turns it off) [default: 0.99].
    #[arg(long)]
    ert: Option<f32>,
    /// Seed of the per-pixel jitter of ray start positions (off when absent).
    #[arg(long)]
    jitter: Option<u32>,
    #[command(flatten)]
    rig: RigArgs,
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

/// Obliquity (degrees) above which `render` says the volume was snapped to the RAS axes.
const OBLIQUE_NOTE_DEG: f64 = 0.5;

fn parse_units(s: &str) -> Result<TfUnits, String> {
    TfUnits::parse(s).ok_or_else(|| format!("{s:?}: normalised or volume"))
}

pub fn run(a: RenderArgs) -> Result<(), CliError> {
    let (volume, tf, rig_spec, mut march, scene) = match &a.scene {
        Some(spec) => {
            let scene = Scene::open(spec, &super::settings().data_dir)?;
            let volume = scene.load_volume()?;
            let rig_spec = scene.rig.overlaid(&a.rig.spec());
            (
                volume,
                scene.tf.clone(),
                rig_spec,
                scene.march,
                Some(scene.name),
            )
        }
        None => {
            let spec = a.volume.clone().unwrap_or_default();
            let window = match &a.window {
                Some(w) => Window::parse(w).map_err(CliError::Usage)?,
                None => Window::Range,
            };
            let tf_name = a.tf.clone().unwrap_or_else(|| {
                if spec.starts_with("phantom:") {
                    "phantom".into()
                } else {
                    "mri-brain".into()
                }
            });
            let mut points = TfPoints::open(&tf_name, a.tf_units.unwrap_or(TfUnits::Normalised))
                .map_err(CliError::Usage)?;
            if let Some(u) = a.tf_units {
                points = points.with_units(u);
            }
            let (tf, window) = points.resolve(window).map_err(CliError::Usage)?;
            let volume = Volume::open(&spec, window)?;
            (volume, tf, a.rig.spec(), MarchSettings::default(), None)
        }
    };
    let volume = Arc::new(volume);
    let rig = rig_spec
        .rig_for(volume.extent_mm())
        .map_err(|e| CliError::Usage(format!("rig: {e}")))?;
    let quilt = a.rig.quilt(&rig_spec, &rig).map_err(CliError::Usage)?;
    march.step_voxels = a.step.unwrap_or(march.step_voxels);
    march.early_termination = a.ert.unwrap_or(march.early_termination);
    march.jitter_seed = a.jitter.or(march.jitter_seed);
    march.skip &= !a.no_skip;
    march.validate().map_err(CliError::Usage)?;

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
    if volume.frame.oblique_deg > OBLIQUE_NOTE_DEG {
        eprintln!(
            "lfsn: note: {} is oblique by {:.1} degrees; it is shown along its nearest RAS axes, not resampled",
            volume.source, volume.frame.oblique_deg
        );
    }
    let views: Vec<usize> = match a.views {
        ViewSet::All => (0..rig.view_count()).collect(),
        ViewSet::Corners => rig.corners(),
    };
    let (pixels, timings) = raycaster.render(&rig, &views, &march, &tf)?;
    let lf = LightField::for_rig(&rig, &views, &pixels);
    // Reference backend: the volume stays in host memory, shared with the caller.
    let device_memory = raycaster.gpu().map(|g| g.volume_memory());
    let summary = serde_json::json!({
        "backend": raycaster.backend(),
        "scene": scene,
        "note": note,
        "volume": { "source": volume.source, "dims": volume.dims, "spacing_mm": volume.spacing, "window": [volume.window.0, volume.window.1], "units": volume.units, "frame": volume.frame },
        "transfer_function": tf,
        "rig": rig,
        "parallax_px_per_view": parallax_px(&rig),
        "march": march,
        "views": views,
        "device_memory": device_memory,
        "timings": {
            "macrocell_build_ms": timings.macrocell_build_ms,
            "classify_ms": timings.classify_ms,
            "illumination_ms": timings.illumination_ms,
            "raycast_ms": timings.raycast_ms,
            "ms_per_view": timings.ms_per_view,
            "ms_per_lightfield": timings.ms_per_view * rig.view_count() as f64,
            "wall_ms": timings.wall_ms,
            "dispatches": timings.dispatches,
        },
        "out": a.out,
    });
    let stem = scene.as_deref().unwrap_or("lightfield");
    lf.write_dir(&a.out, &summary, quilt.as_ref().map(|q| (q, stem)))?;
    if let Some(d) = &a.dump {
        lf.dump(d)?;
    }
    if a.json {
        print_json(&summary);
    } else {
        eprintln!(
            "{} views of {} at {}x{} on {:?}: {:.2} ms per view (macro cells {:.2} ms, classify {:.3} ms, illumination {:.2} ms) -> {}",
            views.len(),
            volume.source,
            rig.width,
            rig.height,
            raycaster.backend(),
            timings.ms_per_view,
            timings.macrocell_build_ms,
            timings.classify_ms,
            timings.illumination_ms,
            a.out.display()
        );
    }
    Ok(())
}

/// Pixels a point at the parallax limits moves between neighbouring views (the displays'
/// depth budget), when the rig has limits.
pub(crate) fn parallax_px(rig: &Rig) -> Option<serde_json::Value> {
    let (p, f) = (rig.parallax?, rig.convergence?);
    Some(serde_json::json!({
        "near": rig.disparity_px(f - p.near),
        "far": rig.disparity_px(f + p.far),
    }))
}
