//! `lfsn synth`: the whole light field. `--method lfsn` (the network): with `--scene`, the 4
//! corners are ray cast and the ranked volume images computed when the model needs them; with
//! `--inputs`, tensors `corners` [4, H, W, 4] and `rvi` [K, H, W] come from a file.
//! `--method bilinear` blends the 4 corners by grid position. `--method layers` ray casts the
//! sources in depth layers and reprojects them into every other view. The 36-view light field is
//! written.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use clap::{Args, ValueEnum};

use super::profile::parse_precision;
use super::rig_args::RigArgs;
use super::{open_device, print_json, CliError};
use crate::bound::{bound_views, BoundReport, BoundSettings, ErrorBound, ProbePattern, ViewReport};
use crate::eval::bilinear_view;
use crate::gpu::Device;
use crate::layered::{BlendChoice, Interpolation, LayeredSettings, LayeredSynth, SourceSet};
use crate::lightfield::LightField;
use crate::net::{
    fastest_precision, finish_views, plan as net_plan, prepare_corners, probe_f16,
    reference_forward_planned, Algo, GpuNet, Graph, Precision, Storage, Tuning, Weights,
};
use crate::rank::{ranked_images, GpuRanker};
use crate::render::{inner_views, LayerTermination, Raycaster, Rig, RigSpec, CORNERS};
use crate::scene::Scene;
use crate::volume::DeviceVolume;

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum SynthBackend {
    /// Vulkan when a device opens, else the reference (with a note).
    Auto,
    Vulkan,
    Reference,
}

/// How the views between the sources are made.
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum Method {
    /// The LFSN network (needs --weights).
    Lfsn,
    /// The 4 corners blended bilinearly by grid position.
    Bilinear,
    /// The sources ray cast in depth layers, reprojected into every view (needs --scene).
    Layers,
}

/// Early termination in layered sources (see `LayerTermination`).
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum TerminationArg {
    /// A slab stops at the threshold; the ray goes on into the next slab.
    PerLayer,
    /// The ray stops at the threshold, as a plain one; the slabs behind stay empty.
    Ray,
}

impl From<TerminationArg> for LayerTermination {
    fn from(t: TerminationArg) -> Self {
        match t {
            TerminationArg::PerLayer => LayerTermination::PerLayer,
            TerminationArg::Ray => LayerTermination::Ray,
        }
    }
}

/// How the sources' layers are blended (see `BlendChoice`).
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum BlendArg {
    /// By visibility where the scene has an isosurface, by weight elsewhere.
    Auto,
    /// By the sources' weights alone.
    Weights,
    /// By the weights times what each source sees of the layer: no cracks where slab
    /// boundaries cut an opaque surface.
    Visibility,
}

impl From<BlendArg> for BlendChoice {
    fn from(b: BlendArg) -> Self {
        match b {
            BlendArg::Auto => BlendChoice::Auto,
            BlendArg::Weights => BlendChoice::Weights,
            BlendArg::Visibility => BlendChoice::Visibility,
        }
    }
}

#[derive(Args, Debug)]
pub struct SynthArgs {
    #[arg(long, value_enum, default_value_t = Method::Lfsn)]
    method: Method,
    /// Network weights (safetensors), for --method lfsn.
    #[arg(long, required_if_eq("method", "lfsn"))]
    weights: Option<PathBuf>,
    /// Depth layers per source view, for --method layers (1..=128).
    #[arg(long, default_value_t = 8)]
    layers: u32,
    /// Source views for --method layers: `corners` (a row's two ends), `corners-and-middle`,
    /// view indices (row-major) comma-separated, or `centre` (one camera at the rig's centre,
    /// its frustum widened to hold every view's).
    #[arg(long, default_value = "corners")]
    sources: SourceSet,
    /// Resample the shifted layers bilinearly (2 x 2 texels) instead of with Catmull-Rom (4 x 4),
    /// for --method layers: faster, less sharp.
    #[arg(long)]
    bilinear_layers: bool,
    /// Early termination in the layered sources, for --method layers.
    #[arg(long, value_enum, default_value_t = TerminationArg::Ray)]
    termination: TerminationArg,
    /// How the sources' layers are blended, for --method layers.
    #[arg(long, value_enum, default_value_t = BlendArg::Auto)]
    blend: BlendArg,
    /// For --method layers: where a pixel's reprojected composite reaches this alpha (0..1],
    /// ray cast the rest of its ray from the slab in front of the one where it does (surfaces
    /// from the target's own rays, at the cost of that march; lower alphas refine more pixels).
    #[arg(long, value_name = "ALPHA")]
    refine: Option<f32>,
    /// With --refine: a pixel whose composite ends at or above this alpha without reaching the
    /// refinement's is ray cast whole (the translucent remainder: silhouette fringes, faint
    /// structures); `off` leaves it to the layers.
    #[arg(long, value_name = "ALPHA|off", value_parser = parse_refine_floor, requires = "refine",
        default_value_t = RefineFloor(Some(crate::layered::DEFAULT_REFINE_FLOOR)))]
    refine_floor: RefineFloor,
    /// A scene (TOML file or built-in name) whose 4 corners are rendered.
    #[arg(long, conflicts_with = "inputs", required_unless_present = "inputs")]
    scene: Option<String>,
    /// Input tensors instead of rendering: `corners` [4, H, W, 4] and, for orvi/ervi, `rvi`
    /// [K, H, W] (values as the network sees them before normalisation).
    #[arg(long)]
    inputs: Option<PathBuf>,
    /// f32, f16 (f16 storage, f32 arithmetic) or f16-arith [default: the device's fastest].
    #[arg(long, value_parser = parse_precision)]
    precision: Option<Precision>,
    #[arg(long, value_enum, default_value_t = SynthBackend::Auto)]
    backend: SynthBackend,
    /// The reference backend's plan: the device's (its Winograd layers and f16 conversions, so
    /// that the two backends agree bit for bit; direct where no device is found) or every
    /// convolution direct.
    #[arg(long, value_enum, default_value_t = ReferencePlan::Device)]
    plan: ReferencePlan,
    /// Output directory for the light field.
    #[arg(long, default_value = "synth-out")]
    out: PathBuf,
    /// Also write the raw views as a safetensors tensor `views` [36, H, W, 4].
    #[arg(long)]
    dump: Option<PathBuf>,
    /// Ray cast what breaks this bound: a PSNR floor (`40dB`), a largest per-channel error in
    /// 8-bit units (`8`), or both (`40dB,8`), judged at each synthesised view's probe rays.
    #[arg(long, value_parser = ErrorBound::parse)]
    max_error: Option<ErrorBound>,
    /// One probe ray per N x N pixels of every synthesised view [default: 8 with --max-error;
    /// given alone, the probes only estimate each view's error].
    #[arg(long)]
    probe_block: Option<u32>,
    /// Seed of the probes' places within their blocks.
    #[arg(long, default_value_t = 0)]
    probe_seed: u64,
    /// Side of the square tiles ray cast where the probes break the bound, pixels.
    #[arg(long, default_value_t = 16)]
    bound_tile: u32,
    /// Standard errors of the probes' mean added before it is held to a PSNR floor (0: the
    /// estimate itself).
    #[arg(long, default_value_t = 2.0)]
    bound_confidence: f64,
    /// Under a PSNR floor, a probe this many times the floor's RMS error off has its
    /// neighbourhood ray cast (0: off).
    #[arg(long, default_value_t = 4.0)]
    bound_defect: f64,
    #[command(flatten)]
    rig: RigArgs,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// The error of asking the networks for a rig they were not trained for.
fn network_rig_error(rig: &Rig, spec: &RigSpec) -> CliError {
    let display = spec
        .display
        .as_ref()
        .map_or(String::new(), |d| format!(" (display {d})"));
    CliError::Usage(format!(
        "the LFSN networks synthesise the 6 x 6 grid they were trained for; this rig is {}{display}: use --method layers",
        rig.layout_name()
    ))
}

impl SynthArgs {
    /// The probes and bound asked for; None when neither --max-error nor --probe-block is given.
    fn bound_settings(&self) -> Result<Option<BoundSettings>, CliError> {
        if self.max_error.is_none() && self.probe_block.is_none() {
            return Ok(None);
        }
        let defaults = BoundSettings::default();
        let s = BoundSettings {
            bound: self.max_error,
            probes: ProbePattern {
                block: self.probe_block.unwrap_or(defaults.probes.block),
                seed: self.probe_seed,
            },
            tile: self.bound_tile,
            confidence_z: self.bound_confidence,
            defect_multiple: self.bound_defect,
            ..defaults
        };
        s.validate().map_err(CliError::Usage)?;
        Ok(Some(s))
    }
}

/// Probes the `synthesised` views of `lf` and, under a bound, ray casts what breaks it.
fn bound_light_field(
    settings: &BoundSettings,
    raycaster: &mut Raycaster,
    scene: &Scene,
    rig: &Rig,
    lf: &mut LightField,
    synthesised: &[usize],
) -> Result<BoundReport, CliError> {
    let mut views: Vec<(usize, &mut [[f32; 4]])> = lf
        .views
        .iter_mut()
        .enumerate()
        .filter(|(v, _)| synthesised.contains(v))
        .filter_map(|(v, img)| img.as_mut().map(|i| (v, i.as_mut_slice())))
        .collect();
    Ok(bound_views(
        raycaster,
        rig,
        &scene.march,
        &scene.tf,
        &mut views,
        settings,
    )?)
}

/// One line on what the bound did.
fn bound_line(r: &BoundReport) -> String {
    let worst = |f: fn(&ViewReport) -> f64| r.views.iter().map(f).fold(f64::INFINITY, f64::min);
    let what = match &r.settings.bound {
        Some(b) => format!(
            "bound {}: {} views and {} tiles ray cast ({} rays, {:.1} ms); ",
            [
                b.min_psnr_db.map(|p| format!("{p} dB")),
                b.max_error.map(|e| format!("largest error {e}")),
            ]
            .into_iter()
            .flatten()
            .collect::<Vec<_>>()
            .join(", "),
            r.rerendered_views,
            r.rerendered_tiles,
            r.timings.rerendered_rays,
            r.timings.rerender_ms
        ),
        None => String::new(),
    };
    format!(
        "{what}probes 1 in {} px ({} rays, {:.1} ms): worst view {:.2} dB at its probes, {:.2} dB returned",
        r.settings.probes.block * r.settings.probes.block,
        r.timings.probe_rays,
        r.timings.probes_ms,
        worst(|v| v.probe_error.psnr_db),
        worst(|v| v.after.psnr_db)
    )
}

/// The network's inputs as images: 4 corner views and the ranked volume images.
struct Inputs {
    width: usize,
    height: usize,
    corners: Vec<Vec<[f32; 4]>>,
    rvi: Option<Vec<f32>>,
    render_ms: f64,
    rank_ms: f64,
    source: String,
    /// The scene, its rig and ray caster, when the corners were ray cast from a scene.
    scene: Option<(Scene, Rig, Raycaster)>,
}

fn tensor_f32(
    path: &Path,
    file: &safetensors::SafeTensors,
    name: &str,
) -> Result<(Vec<usize>, Vec<f32>), CliError> {
    let bad = |m: String| CliError::Usage(format!("inputs {}: {m}", path.display()));
    let t = file
        .tensor(name)
        .map_err(|_| bad(format!("tensor {name} is missing")))?;
    let values: Vec<f32> = match t.dtype() {
        safetensors::Dtype::F32 => t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        safetensors::Dtype::F16 => t
            .data()
            .chunks_exact(2)
            .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
            .collect(),
        other => {
            return Err(bad(format!(
                "tensor {name} is {other:?}, expected F32 or F16"
            )))
        }
    };
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!(
            "tensor {name} holds {} at index {i}",
            values[i]
        )));
    }
    Ok((t.shape().to_vec(), values))
}

fn read_inputs(path: &Path, weights: &Weights) -> Result<Inputs, CliError> {
    let bad = |m: String| CliError::Usage(format!("inputs {}: {m}", path.display()));
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let file = safetensors::SafeTensors::deserialize(&bytes)
        .map_err(|e| bad(format!("not a safetensors file: {e}")))?;
    let (shape, corners) = tensor_f32(path, &file, "corners")?;
    let [4, h, w, 4] = shape[..] else {
        return Err(bad(format!(
            "tensor corners has shape {shape:?}, expected [4, H, W, 4]"
        )));
    };
    let px = h * w;
    let corners = (0..4)
        .map(|v| {
            bytemuck::cast_slice::<f32, [f32; 4]>(&corners[v * px * 4..(v + 1) * px * 4]).to_vec()
        })
        .collect();
    let rvi = if weights.model.has_volume_branch() {
        let (shape, rvi) = tensor_f32(path, &file, "rvi")?;
        if shape != [weights.rvi_count, h, w] {
            return Err(bad(format!(
                "tensor rvi has shape {shape:?}, expected [{}, {h}, {w}] for these weights",
                weights.rvi_count
            )));
        }
        Some(rvi)
    } else {
        None
    };
    Ok(Inputs {
        width: w,
        height: h,
        corners,
        rvi,
        render_ms: 0.0,
        rank_ms: 0.0,
        source: path.display().to_string(),
        scene: None,
    })
}

fn render_inputs(
    spec: &str,
    rig_args: &RigSpec,
    weights: &Weights,
    device: Option<&Arc<Device>>,
) -> Result<Inputs, CliError> {
    let scene = Scene::open(spec, &super::settings().data_dir)?;
    let volume = Arc::new(scene.load_volume()?);
    let rig_spec = scene.rig.overlaid(rig_args);
    let rig = rig_spec
        .rig_for(volume.extent_mm())
        .map_err(|e| CliError::Usage(format!("rig: {e}")))?;
    if !rig.is_network_grid() {
        return Err(network_rig_error(&rig, &rig_spec));
    }
    let (w, h) = (rig.width as usize, rig.height as usize);
    let t0 = Instant::now();
    let mut raycaster = match device {
        Some(d) => Raycaster::vulkan(d, &volume)?,
        None => Raycaster::reference(volume.clone()),
    };
    let (pixels, _) = raycaster.render(&rig, &CORNERS, &scene.march, &scene.tf)?;
    let render_ms = t0.elapsed().as_secs_f64() * 1e3;
    let corners = pixels.chunks(w * h).map(<[[f32; 4]]>::to_vec).collect();
    let t1 = Instant::now();
    let rvi = if weights.model.has_volume_branch() {
        if w != h {
            return Err(CliError::Usage(format!(
                "scene {spec}: ranked volume images are square; the rig is {w}x{h}"
            )));
        }
        let settings = weights.model.rvi_settings(scene.rank, weights.rvi_count, w);
        let images = match device {
            Some(d) => {
                let dv = DeviceVolume::upload(d, &volume, None)?;
                GpuRanker::new(d, &dv)?.ranked_images(&dv, &settings)?.0
            }
            None => ranked_images(&volume, &settings)?,
        };
        Some(images.images.concat())
    } else {
        None
    };
    Ok(Inputs {
        width: w,
        height: h,
        corners,
        rvi,
        render_ms,
        rank_ms: t1.elapsed().as_secs_f64() * 1e3,
        source: scene.name.clone(),
        scene: Some((scene, rig, raycaster)),
    })
}

/// Which plan the reference backend follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ReferencePlan {
    Device,
    Direct,
}

/// The reference's storage and per-convolution algorithms for `plan`: the device's when one
/// opens (its tuning's plan and probed f16 conversions), else every convolution direct with
/// IEEE f16 conversions (said on stderr when the device's plan was asked for).
fn reference_plan(
    plan: ReferencePlan,
    graph: &Graph,
    precision: Precision,
) -> Result<(Storage, Vec<Algo>), CliError> {
    let direct = || -> Result<(Storage, Vec<Algo>), CliError> {
        Ok((
            Storage::for_reference(precision)?,
            vec![Algo::Direct; graph.convs.len()],
        ))
    };
    if plan == ReferencePlan::Direct {
        return direct();
    }
    let device = match super::open_device() {
        Ok(d) => d,
        Err(e) => {
            eprintln!(
                "lfsn: no Vulkan device for the device's plan ({e}); every convolution direct"
            );
            return direct();
        }
    };
    let storage = match precision {
        Precision::F32 => Storage::F32,
        Precision::F16 => Storage::F16(probe_f16(&device)?),
        Precision::F16Arith => Storage::for_reference(precision)?,
    };
    let algos = net_plan(&device, graph, precision, &Tuning::for_device(&device));
    Ok((storage, algos))
}

fn open_backend(backend: SynthBackend) -> Result<(Option<Arc<Device>>, Option<String>), CliError> {
    let mut note = None;
    let device = match backend {
        SynthBackend::Reference => None,
        SynthBackend::Vulkan => Some(open_device()?),
        SynthBackend::Auto => match open_device() {
            Ok(d) => Some(d),
            Err(e) => {
                note = Some(format!(
                    "no Vulkan device ({e}); running on the reference backend"
                ));
                None
            }
        },
    };
    if let Some(n) = &note {
        eprintln!("lfsn: note: {n}");
    }
    Ok((device, note))
}

/// A refinement floor from the command line: an alpha in (0, 1], or none (`off`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RefineFloor(pub Option<f32>);

impl std::fmt::Display for RefineFloor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(a) => write!(f, "{a}"),
            None => f.write_str("off"),
        }
    }
}

pub(super) fn parse_refine_floor(s: &str) -> Result<RefineFloor, String> {
    if s == "off" {
        return Ok(RefineFloor(None));
    }
    let a: f32 = s
        .parse()
        .map_err(|_| format!("{s:?} is neither an alpha in (0, 1] nor off"))?;
    crate::layered::check_refinement_floor(Some(a))?;
    Ok(RefineFloor(Some(a)))
}

pub fn run(a: SynthArgs) -> Result<(), CliError> {
    if a.refine.is_some() && a.method != Method::Layers {
        return Err(CliError::Usage(format!(
            "--refine refines layered synthesis: it needs --method layers, not {:?}",
            a.method
        )));
    }
    match a.method {
        Method::Lfsn => run_network(a),
        Method::Bilinear | Method::Layers => run_geometric(a),
    }
}

/// Bilinear blending or layered synthesis of a scene's light field.
fn run_geometric(a: SynthArgs) -> Result<(), CliError> {
    let t_start = Instant::now();
    if a.weights.is_some() || a.precision.is_some() || a.inputs.is_some() {
        return Err(CliError::Usage(format!(
            "--weights, --precision and --inputs belong to --method lfsn, not {:?}",
            a.method
        )));
    }
    let Some(spec) = &a.scene else {
        return Err(CliError::Usage("give --scene".into()));
    };
    let bound = a.bound_settings()?;
    let (device, note) = open_backend(a.backend)?;
    let scene = Scene::open(spec, &super::settings().data_dir)?;
    let volume = Arc::new(scene.load_volume()?);
    let rig_spec = scene.rig.overlaid(&a.rig.spec());
    let rig = rig_spec
        .rig_for(volume.extent_mm())
        .map_err(|e| CliError::Usage(format!("rig: {e}")))?;
    let quilt = a.rig.quilt(&rig_spec, &rig).map_err(CliError::Usage)?;
    if a.method == Method::Bilinear && !rig.is_network_grid() {
        return Err(CliError::Usage(format!(
            "bilinear blending takes the 6 x 6 grid's corners; this rig is {}: use --method layers",
            rig.layout_name()
        )));
    }
    let mut raycaster = match &device {
        Some(d) => Raycaster::vulkan(d, &volume)?,
        None => Raycaster::reference(volume.clone()),
    };
    let mut lf = LightField::for_rig(&rig, &[], &[]);
    let targets: Vec<usize> = (0..rig.view_count()).collect();
    let (timings, method) = if a.method == Method::Layers {
        let settings = LayeredSettings {
            layers: a.layers,
            sources: a.sources.clone(),
            termination: a.termination.into(),
            interpolation: if a.bilinear_layers {
                Interpolation::Bilinear
            } else {
                Interpolation::CatmullRom
            },
            blend: a.blend.into(),
            refine: a.refine,
            refine_floor: a.refine_floor.0,
        };
        let mut synth = LayeredSynth::new(device.as_ref())?;
        let out = synth.synthesise(
            &mut raycaster,
            &rig,
            &scene.march,
            &scene.tf,
            &settings,
            &targets,
        )?;
        for (i, v) in out.views.into_iter().enumerate() {
            lf.views[i] = Some(v);
        }
        (
            serde_json::to_value(out.info.timings).unwrap_or_default(),
            serde_json::json!({
                "name": "layers",
                "layers": a.layers,
                "sources": a.sources,
                "termination": LayerTermination::from(a.termination),
                "interpolation": settings.interpolation,
                "blend": out.info.blend,
                "refine": a.refine,
                "refine_floor": a.refine.and(a.refine_floor.0),
                "planes": out.info.planes,
                "source_size": out.info.source_size,
            }),
        )
    } else {
        let t0 = Instant::now();
        let (pixels, _) = raycaster.render(&rig, &CORNERS, &scene.march, &scene.tf)?;
        let render_ms = t0.elapsed().as_secs_f64() * 1e3;
        let px = (rig.width * rig.height) as usize;
        let c: Vec<&[[f32; 4]]> = pixels.chunks(px).collect();
        let t1 = Instant::now();
        for v in 0..rig.view_count() {
            lf.views[v] = Some(match CORNERS.iter().position(|&k| k == v) {
                Some(k) => c[k].to_vec(),
                None => bilinear_view([c[0], c[1], c[2], c[3]], v),
            });
        }
        (
            serde_json::json!({
                "render_ms": render_ms,
                "blend_ms": t1.elapsed().as_secs_f64() * 1e3,
            }),
            serde_json::json!({ "name": "bilinear" }),
        )
    };
    let synthesised: Vec<usize> = match a.method {
        Method::Layers => {
            let sources = a.sources.views(&rig);
            (0..rig.view_count())
                .filter(|v| !sources.contains(v))
                .collect()
        }
        _ => inner_views().collect(),
    };
    let report = match &bound {
        Some(b) => Some(bound_light_field(
            b,
            &mut raycaster,
            &scene,
            &rig,
            &mut lf,
            &synthesised,
        )?),
        None => None,
    };
    let mut summary = serde_json::json!({
        "backend": if device.is_some() { "vulkan" } else { "reference" },
        "note": note,
        "method": method,
        "inputs": scene.name,
        "width": rig.width,
        "height": rig.height,
        "rig": rig,
        "timings": timings,
        "bound": report,
    });
    lf.write_dir(
        &a.out,
        &summary,
        quilt.as_ref().map(|q| (q, scene.name.as_str())),
    )?;
    if let Some(d) = &a.dump {
        lf.dump(d)?;
    }
    summary["timings"]["wall_ms"] = serde_json::json!(t_start.elapsed().as_secs_f64() * 1e3);
    if a.json {
        print_json(&summary);
    } else {
        eprintln!(
            "{} on {}x{}: {:.1} ms -> {}",
            method["name"].as_str().unwrap_or(""),
            rig.width,
            rig.height,
            t_start.elapsed().as_secs_f64() * 1e3,
            a.out.display()
        );
        if let Some(r) = &report {
            eprintln!("{}", bound_line(r));
        }
    }
    Ok(())
}

/// The network's light field.
fn run_network(a: SynthArgs) -> Result<(), CliError> {
    let t_start = Instant::now();
    let weights_path = a
        .weights
        .clone()
        .ok_or_else(|| CliError::Usage("--method lfsn needs --weights".into()))?;
    let weights = Weights::open(&weights_path)?;
    let bound = a.bound_settings()?;
    if bound.is_some() && a.scene.is_none() {
        return Err(CliError::Usage(
            "--max-error and --probe-block ray cast probes: they need --scene, not --inputs".into(),
        ));
    }
    if a.inputs.is_some() && a.rig.spec() != RigSpec::default() {
        return Err(CliError::Usage(
            "--inputs gives the views' size in its tensors; the rig options need --scene".into(),
        ));
    }
    let (device, note) = open_backend(a.backend)?;
    let mut inputs = match (&a.scene, &a.inputs) {
        (Some(spec), _) => render_inputs(spec, &a.rig.spec(), &weights, device.as_ref())?,
        (None, Some(path)) => read_inputs(path, &weights)?,
        (None, None) => return Err(CliError::Usage("give --scene or --inputs".into())),
    };
    let graph = Graph::new(
        weights.model,
        inputs.height,
        inputs.width,
        weights.rvi_count,
    )
    .map_err(|e| CliError::Usage(format!("{}: {e}", inputs.source)))?;
    let px = inputs.width * inputs.height;
    let views: Vec<&[[f32; 4]]> = inputs.corners.iter().map(Vec::as_slice).collect();
    let net_in = prepare_corners(&views, &weights, px);
    let t_synth = Instant::now();
    let (output, precision, gpu_ms, kernels) = match &device {
        Some(d) => {
            let precision = match a.precision {
                Some(p) => p,
                None => fastest_precision(d)?,
            };
            let mut net = GpuNet::new(d, graph.clone(), &weights, precision)?;
            let (out, timings) = net.run(&net_in, inputs.rvi.as_deref())?;
            let gpu: f64 = timings.iter().map(|t| t.ms).sum();
            (out, precision, Some(gpu), timings.len())
        }
        None => {
            let precision = a.precision.unwrap_or(Precision::F32);
            let (storage, algos) = reference_plan(a.plan, &graph, precision)?;
            let out = reference_forward_planned(
                &graph,
                &weights,
                &net_in,
                inputs.rvi.as_deref(),
                storage,
                &algos,
            )?;
            (out, precision, None, graph.convs.len())
        }
    };
    let synth_ms = t_synth.elapsed().as_secs_f64() * 1e3;
    let synthesised = finish_views(&output, &weights, px);
    let mut lf = LightField::from_views(inputs.width as u32, inputs.height as u32, &[], &[]);
    let quilt = match &inputs.scene {
        Some((scene, rig, _)) => a
            .rig
            .quilt(&scene.rig.overlaid(&a.rig.spec()), rig)
            .map_err(CliError::Usage)?,
        None => None,
    };
    for (k, &i) in CORNERS.iter().enumerate() {
        lf.views[i] = Some(inputs.corners[k].clone());
    }
    for (view, i) in synthesised.into_iter().zip(inner_views()) {
        lf.views[i] = Some(view);
    }
    let report = match (&bound, inputs.scene.as_mut()) {
        (Some(b), Some((scene, rig, raycaster))) => {
            let inner: Vec<usize> = inner_views().collect();
            Some(bound_light_field(
                b, raycaster, scene, rig, &mut lf, &inner,
            )?)
        }
        _ => None,
    };
    let t_write = Instant::now();
    let mut summary = serde_json::json!({
        "backend": if device.is_some() { "vulkan" } else { "reference" },
        "note": note,
        "method": { "name": "lfsn" },
        "weights": weights_path,
        "model": weights.model,
        "inputs": inputs.source,
        "precision": precision,
        "width": inputs.width,
        "height": inputs.height,
        "kernels": kernels,
        "timings": {
            "render_ms": inputs.render_ms,
            "rank_ms": inputs.rank_ms,
            "synth_ms": synth_ms,
            "synth_gpu_ms": gpu_ms,
        },
        "bound": report,
    });
    lf.write_dir(&a.out, &summary, quilt.as_ref().map(|q| (q, "lfsn")))?;
    if let Some(d) = &a.dump {
        lf.dump(d)?;
    }
    summary["timings"]["write_ms"] = serde_json::json!(t_write.elapsed().as_secs_f64() * 1e3);
    summary["timings"]["total_ms"] = serde_json::json!(t_start.elapsed().as_secs_f64() * 1e3);
    if a.json {
        print_json(&summary);
    } else {
        eprintln!(
            "{} on {}x{} ({}): render {:.1} ms, rank {:.1} ms, synthesis {:.1} ms -> {}",
            weights.model.name(),
            inputs.width,
            inputs.height,
            precision.name(),
            inputs.render_ms,
            inputs.rank_ms,
            synth_ms,
            a.out.display()
        );
        if let Some(r) = &report {
            eprintln!("{}", bound_line(r));
        }
    }
    Ok(())
}
