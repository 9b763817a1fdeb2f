//! Scenes: a TOML file (or a built-in name) that fixes the volume and window, the transfer
//! function, the rig, the march settings, clipping planes and the ranked-volume-image settings.
//!
//! ```toml
//! [volume]
//! source = "head.nii.gz"        # .nii(.gz), .nrrd, .nhdr, .mhd, .mha, .dat, a DICOM
//!                                # directory or .dcm file; relative to the scene file; or
//!                                # phantom:NAME
//! window = [0.0, 255.0]          # optional
//! units = "volume"               # the window's: "volume" (file values, HU for CT; default)
//!                                # or "normalised" (fractions of the volume's range)
//!
//! [transfer_function]            # one of preset, file, points
//! preset = "mri-brain"           # or slicer-ct-bone, slicer-ct-soft-tissue, slicer-ct-lung,
//!                                # slicer-mr-default (in volume units)
//! # file = "bone.vp"             # ParaView .json, Slicer .vp, Inviwo .itf, or VALUE R G B A
//! # units = "volume"             # the points' units: "normalised" (default for points and
//!                                # text files) or "volume"; a transfer function in volume
//!                                # units without a window makes its span the window
//!
//! [rig]                          # all optional
//! display = "looking-glass-portrait"  # a preset: row of views, cone, tile size, quilt
//! views = [6, 6]                 # camera rows, columns; [1, 48] for a row
//! size = 256                     # or [width, height]
//! fov_deg = 30.0
//! distance = 600.0               # mm; default frames the bounding sphere
//! camera_spacing = 7.0           # mm; default 2% of the diagonal
//! view_cone_deg = 40.0           # instead of a spacing: cameras at equal angles
//! focal_distance = 600.0         # mm (alias convergence); default the volume centre's
//! parallax_limits = [30.0, 30.0] # mm kept in front of / behind the focal plane
//! aspect = 0.75                  # a view's field, width / height; default its pixels'
//! quilt = [8, 6]                 # quilt columns, rows
//! azimuth_deg = 0.0
//! elevation_deg = 0.0
//!
//! [march]                        # all optional
//! step = 0.5
//! early_termination = 0.99
//! skip = true
//! jitter_seed = 7
//!
//! [[clip]]                       # up to 4; keeps points with normal . p <= offset (mm)
//! normal = [1.0, 0.0, 0.0]
//! offset = 0.0
//!
//! [rank]                         # all optional
//! axis = "z"
//! order = "entropy"
//! count = 16
//! ```
//!
//! A `[shading]` section (all keys optional) turns on Blinn-Phong shading from central
//! differences: `light = [x, y, z]` (towards the light, world; default a headlight), `ambient`,
//! `diffuse`, `specular`, `shininess`. The light also lights the isosurface and casts the shadows
//! of global illumination.
//!
//! ```toml
//! [isosurface]                   # an isosurface, bisected between samples and shaded
//! value = 0.4                    # normalised window units, like transfer-function points
//! units = "normalised"           # or "volume" (the file's values; needs a volume window)
//! color = [0.9, 0.8, 0.7]        # optional
//! opacity = 1.0                  # optional
//!
//! [global_illumination]          # volumetric shadows from the light, ambient occlusion
//! ambient_occlusion_radius = 6.0 # voxels, optional; 0 turns ambient occlusion off
//! ```
//!
//! Only what a scene names is simulated: an effect left out is not compiled into the ray
//! caster's kernel, and the illumination volume is not computed without `[global_illumination]`.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::rank::{Axis, Order, RviSettings};
use crate::render::{
    volume_presets, ClipPlane, GlobalIllumination, Isosurface, MarchSettings, Rig, RigSpec,
    Shading, TfPoints, TfUnits, TransferFunction, MAX_CLIP_PLANES,
};
use crate::volume::{Volume, VolumeError, Window};

/// Errors of scene loading: they name the file (or built-in), the key and the problem.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("scene {scene}: {message}")]
    Invalid { scene: String, message: String },
    #[error("scene {scene}: {source}")]
    Volume { scene: String, source: VolumeError },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    volume: VolumeSection,
    transfer_function: Option<TfSection>,
    rig: Option<RigSpec>,
    march: Option<MarchSection>,
    clip: Option<Vec<ClipSection>>,
    shading: Option<ShadingSection>,
    isosurface: Option<IsoSection>,
    global_illumination: Option<GiSection>,
    rank: Option<RankSection>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IsoSection {
    value: f64,
    /// The value's units: "normalised" (the default) or "volume" (needs a window in volume
    /// units, given or set by a transfer function in volume units).
    units: Option<String>,
    color: Option<[f32; 3]>,
    opacity: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GiSection {
    ambient_occlusion_radius: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ShadingSection {
    light: Option<[f32; 3]>,
    ambient: Option<f32>,
    diffuse: Option<f32>,
    specular: Option<f32>,
    shininess: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VolumeSection {
    source: String,
    window: Option<[f64; 2]>,
    /// The window's units: "volume" (the file's values, HU for CT; the default) or
    /// "normalised" (fractions of the volume's range).
    units: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TfSection {
    preset: Option<String>,
    file: Option<String>,
    points: Option<Vec<[f64; 5]>>,
    /// The points' units: "normalised" (over the window) or "volume" (the file's values).
    /// Default: normalised for points and text files, the format's own for imported files.
    units: Option<String>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct MarchSection {
    step: Option<f32>,
    early_termination: Option<f32>,
    skip: Option<bool>,
    jitter_seed: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ClipSection {
    normal: [f32; 3],
    offset: f32,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RankSection {
    axis: Option<String>,
    order: Option<String>,
    count: Option<usize>,
}

/// A resolved scene.
#[derive(Debug, Clone)]
pub struct Scene {
    pub name: String,
    /// A path or `phantom:NAME`.
    pub volume: String,
    pub window: Window,
    pub tf: TransferFunction,
    pub rig: RigSpec,
    pub march: MarchSettings,
    pub rank: RviSettings,
}

/// Built-in scene names.
pub const BUILT_IN: &[&str] = &["phantom-head", "mni-head", "mni-gi"];

/// The MNI head of the paper's MRI-Head case: gradient shading and a sagittal clipping plane.
/// Its volume is `mni152_t1_1mm.nii.gz` in the data directory (`LFSN_DATA_DIR`, default
/// ../shared/data).
const MNI_HEAD: &str = r#"
[volume]
source = "mni152_t1_1mm.nii.gz"

[transfer_function]
preset = "mri-brain"

[rig]
size = 256
azimuth_deg = 60.0
elevation_deg = 15.0

[[clip]]
normal = [1.0, 0.0, 0.0]
offset = 0.0

[shading]
ambient = 0.3
diffuse = 0.7
specular = 0.25
shininess = 24.0

[rank]
axis = "z"
order = "axis"
count = 16
"#;

/// The harder case (the paper's MRI-Torso): global illumination and an extracted isosurface
/// under a translucent volume rendering, lit from above.
const MNI_GI: &str = r#"
[volume]
source = "mni152_t1_1mm.nii.gz"

[transfer_function]
preset = "mri-sparse"

[rig]
size = 256
azimuth_deg = 30.0
elevation_deg = 20.0

[shading]
light = [0.4, 1.0, 0.6]

[isosurface]
value = 0.62
color = [0.95, 0.85, 0.75]
opacity = 1.0

[global_illumination]
ambient_occlusion_radius = 6.0

[rank]
axis = "z"
order = "entropy"
count = 16
"#;

const PHANTOM_HEAD: &str = r#"
[volume]
source = "phantom:head"

[transfer_function]
preset = "phantom"

[rig]
size = 256
distance = 260.0
azimuth_deg = 30.0
elevation_deg = 20.0

[rank]
axis = "z"
order = "axis"
count = 16
"#;

impl Scene {
    /// A built-in scene by name, or a scene file; the MNI scenes find their volume in
    /// `data_dir`.
    pub fn open(spec: &str, data_dir: &Path) -> Result<Self, SceneError> {
        match spec {
            "phantom-head" => Self::parse(spec, PHANTOM_HEAD, Path::new(".")),
            "mni-head" | "mni-gi" => {
                let text = if spec == "mni-head" { MNI_HEAD } else { MNI_GI };
                Self::parse(spec, text, data_dir)
            }
            _ => {
                let path = Path::new(spec);
                let text = std::fs::read_to_string(path).map_err(|e| SceneError::Invalid {
                    scene: spec.to_string(),
                    message: format!(
                        "cannot read ({e}); built-in scenes: {}",
                        BUILT_IN.join(", ")
                    ),
                })?;
                Self::parse(spec, &text, path.parent().unwrap_or(Path::new(".")))
            }
        }
    }

    /// Parses scene text; relative paths resolve against `base`.
    pub fn parse(name: &str, text: &str, base: &Path) -> Result<Self, SceneError> {
        let bad = |message: String| SceneError::Invalid {
            scene: name.to_string(),
            message,
        };
        let f: SceneFile =
            toml::from_str(text).map_err(|e| bad(e.to_string().trim_end().to_string()))?;
        let volume = if f.volume.source.starts_with("phantom:") {
            f.volume.source.clone()
        } else {
            resolve(base, &f.volume.source).display().to_string()
        };
        if !volume.starts_with("phantom:") && !Path::new(&volume).exists() {
            return Err(bad(format!("volume.source: {volume} does not exist")));
        }
        let window_units = match f.volume.units.as_deref() {
            None => TfUnits::Volume,
            Some(u) => TfUnits::parse(u).ok_or_else(|| {
                bad(format!(
                    "volume.units: {u:?} must be \"volume\" or \"normalised\""
                ))
            })?,
        };
        let window = match (f.volume.window, window_units) {
            (None, _) => Window::Range,
            (Some([lo, hi]), TfUnits::Volume) if lo.is_finite() && hi.is_finite() && lo < hi => {
                Window::Explicit(lo, hi)
            }
            (Some([lo, hi]), TfUnits::Normalised) if (0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi) && lo < hi => {
                Window::Fraction(lo, hi)
            }
            (Some(w), _) => {
                return Err(bad(format!(
                    "volume.window: {w:?} must be two finite numbers, low < high (within [0, 1] in normalised units)"
                )))
            }
        };
        let default_tf = if volume.starts_with("phantom:") {
            "phantom"
        } else {
            "mri-brain"
        };
        let (points, units) = match f.transfer_function {
            None => (TfPoints::open(default_tf, TfUnits::Normalised), None),
            Some(t) => {
                let units = match t.units.as_deref() {
                    None => None,
                    Some(u) => Some(TfUnits::parse(u).ok_or_else(|| {
                        bad(format!(
                            "transfer_function.units: {u:?} must be \"normalised\" or \"volume\""
                        ))
                    })?),
                };
                let text_units = units.unwrap_or(TfUnits::Normalised);
                let points = match (t.preset, t.file, t.points) {
                    (Some(p), None, None) => {
                        if TransferFunction::preset(&p).is_none()
                            && !volume_presets().contains(&p.as_str())
                        {
                            return Err(bad(format!(
                                "transfer_function.preset: unknown preset {p:?} (known: {}, {})",
                                crate::render::PRESETS.join(", "),
                                volume_presets().join(", ")
                            )));
                        }
                        TfPoints::open(&p, text_units)
                    }
                    (None, Some(file), None) => {
                        TfPoints::open(&resolve(base, &file).display().to_string(), text_units)
                            .map_err(|e| format!("transfer_function.file: {e}"))
                    }
                    (None, None, Some(points)) => {
                        let p: Vec<(f64, [f64; 4])> = points
                            .iter()
                            .map(|p| (p[0], [p[1], p[2], p[3], p[4]]))
                            .collect();
                        TfPoints::new(name, text_units, &p)
                            .map_err(|e| format!("transfer_function.points: {e}"))
                    }
                    _ => {
                        return Err(bad(
                            "transfer_function: give exactly one of preset, file, points".into(),
                        ))
                    }
                };
                (points, units)
            }
        };
        let points = points.map_err(&bad)?;
        let points = match units {
            Some(u) => points.with_units(u),
            None => points,
        };
        let (tf, window) = points
            .resolve(window)
            .map_err(|e| bad(format!("transfer_function: {e}")))?;
        let rig = f.rig.unwrap_or_default();
        let [rank_size, _] = rig.pixels().map_err(|e| bad(format!("rig: {e}")))?;
        if let Some(size) = rig.size {
            if let Some(s) = size.pixels().into_iter().find(|s| !(1..=8192).contains(s)) {
                return Err(bad(format!("rig.size: {s} must be 1..8192")));
            }
        }
        let m = f.march.unwrap_or_default();
        let mut march = MarchSettings::default();
        march.step_voxels = m.step.unwrap_or(march.step_voxels);
        march.early_termination = m.early_termination.unwrap_or(march.early_termination);
        march.skip = m.skip.unwrap_or(true);
        march.jitter_seed = m.jitter_seed;
        let clips = f.clip.unwrap_or_default();
        if clips.len() > MAX_CLIP_PLANES {
            return Err(bad(format!(
                "clip: {} planes given, at most {MAX_CLIP_PLANES}",
                clips.len()
            )));
        }
        for (k, c) in clips.iter().enumerate() {
            march.clip[k] = Some(ClipPlane {
                normal: c.normal,
                offset: c.offset,
            });
        }
        if let Some(sh) = f.shading {
            let d = Shading::default();
            march.shading = Some(Shading {
                light: sh.light,
                ambient: sh.ambient.unwrap_or(d.ambient),
                diffuse: sh.diffuse.unwrap_or(d.diffuse),
                specular: sh.specular.unwrap_or(d.specular),
                shininess: sh.shininess.unwrap_or(d.shininess),
            });
        }
        if let Some(iso) = f.isosurface {
            let value = match iso.units.as_deref().map(TfUnits::parse) {
                None | Some(Some(TfUnits::Normalised)) => iso.value as f32,
                Some(Some(TfUnits::Volume)) => match window {
                    Window::Explicit(lo, hi) => ((iso.value - lo) / (hi - lo)) as f32,
                    _ => {
                        return Err(bad(
                            "isosurface.value: in volume units it needs volume.window (or a transfer function in volume units)".into(),
                        ))
                    }
                },
                Some(None) => {
                    return Err(bad(format!(
                        "isosurface.units: {:?} must be \"normalised\" or \"volume\"",
                        iso.units.unwrap_or_default()
                    )))
                }
            };
            march.iso = Some(Isosurface {
                value,
                color: iso.color.unwrap_or([0.9, 0.85, 0.8]),
                opacity: iso.opacity.unwrap_or(1.0),
            });
        }
        if let Some(gi) = f.global_illumination {
            march.gi = Some(GlobalIllumination {
                ao_radius: gi
                    .ambient_occlusion_radius
                    .unwrap_or(GlobalIllumination::default().ao_radius),
            });
        }
        march.validate().map_err(|e| {
            bad(format!(
                "march / clip / shading / isosurface / global_illumination: {e}"
            ))
        })?;
        let k = f.rank.unwrap_or_default();
        let mut rank = RviSettings {
            size: rank_size as usize,
            ..Default::default()
        };
        if let Some(a) = k.axis {
            rank.axis = Axis::parse(&a)
                .ok_or_else(|| bad(format!("rank.axis: {a:?} must be x, y or z")))?;
        }
        if let Some(o) = k.order {
            rank.order = match o.as_str() {
                "axis" => Order::Axis,
                "entropy" => Order::Entropy,
                _ => return Err(bad(format!("rank.order: {o:?} must be axis or entropy"))),
            };
        }
        if let Some(c) = k.count {
            if c == 0 {
                return Err(bad("rank.count: must be at least 1".into()));
            }
            rank.count = c;
        }
        let scene = Scene {
            name: name.to_string(),
            volume,
            window,
            tf,
            rig,
            march,
            rank,
        };
        // Check the rig values once against a unit volume, so bad ones are reported here.
        scene
            .rig
            .rig_for([1.0; 3])
            .map_err(|e| bad(format!("rig: {e}")))?;
        Ok(scene)
    }

    /// Loads the scene's volume.
    pub fn load_volume(&self) -> Result<Volume, SceneError> {
        Volume::open(&self.volume, self.window).map_err(|source| SceneError::Volume {
            scene: self.name.clone(),
            source,
        })
    }

    /// The rig for a volume of this physical extent: the framing rig with the scene's values
    /// (checked when the scene was opened).
    pub fn rig_for(&self, extent: [f32; 3]) -> Rig {
        self.rig
            .rig_for(extent)
            .expect("the scene's rig was checked when it was opened")
    }
}

fn resolve(base: &Path, p: &str) -> PathBuf {
    let path = Path::new(p);
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        base.join(path)
    }
}
