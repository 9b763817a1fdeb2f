//! Light-field data sets following the paper's protocol (docs/paper.md): per light field an
//! inspection clipping plane (several light fields share one), a random placement of the rig
//! around the volume, all 36 views ray cast, and the ranked volume images of the clipped
//! volume. The first 80% of light fields train, the last 20% test.
//!
//! Format: `DIR/dataset.json` (the manifest) and shards `DIR/shard_NNNNN.safetensors` of up to
//! `SHARD_LIGHT_FIELDS` light fields, each with tensors `views` [n, 36, H, W, 4] (f16,
//! premultiplied RGBA), `rvi_axis` and `rvi_entropy` [n, K, H, W] (f16, in [-1, 1]: the ranked
//! volume images in axis order for LFSN-ORVI and in entropy order for LFSN-ERVI; the scene's
//! `[rank]` gives the axis and K), and metadata `lfsn.light_fields` (JSON: per light field its
//! index, split, camera and clipping plane). Every file is written atomically; a rerun skips the
//! shards already complete, so an interrupted run resumes (a shard of the older one-order format
//! keeps its views and gets both orders' images); the parameters of light field i depend only
//! on (seed, i), so the same seed gives the same data.

mod plane;
mod shard;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

pub use plane::{inspection_plane, Content, MIN_KEPT};
pub use shard::{read_shard, Shard};

use crate::rank::{Order, RviSettings};
use crate::render::{ClipPlane, Raycaster, VIEWS};
use crate::rng::SplitMix64;
use crate::scene::Scene;
use crate::volume::Volume;

/// The orders of the ranked volume images a shard holds, in its tensors' order.
const RVI_ORDERS: [Order; 2] = [Order::Axis, Order::Entropy];

/// Light fields per shard.
pub const SHARD_LIGHT_FIELDS: usize = 8;
/// Light fields that share one clipping plane.
pub const LIGHT_FIELDS_PER_PLANE: usize = 4;
/// The share of light fields that train (the rest test).
pub const TRAIN_FRACTION: f64 = 0.8;

/// Errors of data-set generation and reading.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{0}")]
    Invalid(String),
    #[error("data set {path}: {message}")]
    File { path: String, message: String },
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
}

/// Where one light field was taken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    pub index: usize,
    pub train: bool,
    pub azimuth_deg: f32,
    pub elevation_deg: f32,
    pub distance_mm: f32,
    /// The inspection plane (world mm, keeps normal . p <= offset); None: the whole volume.
    pub clip: Option<([f32; 3], f32)>,
}

/// The manifest, `dataset.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub scene: String,
    pub count: usize,
    pub size: u32,
    pub rvi_count: usize,
    pub seed: u64,
    /// Light fields 0..train are the training split, the rest the test split.
    pub train: usize,
    pub shards: Vec<String>,
}

/// Where the rig of light field `i` stands around the volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPlacement {
    pub azimuth_deg: f32,
    pub elevation_deg: f32,
    pub distance_mm: f32,
}

/// The camera of light field `i`, for `framing` the scene's framing distance (what needs only
/// cameras, not the clipping planes, calls this instead of `placement`).
pub fn camera_placement(seed: u64, i: usize, framing: f32) -> CameraPlacement {
    let mut d = SplitMix64::stream(seed, i as u64);
    CameraPlacement {
        azimuth_deg: d.uniform(0.0, 360.0),
        elevation_deg: d.uniform(-30.0, 30.0),
        distance_mm: framing * d.uniform(0.9, 1.2),
    }
}

/// The placement of light field `i` of `count`.
pub fn placement(seed: u64, i: usize, count: usize, content: &Content, framing: f32) -> Placement {
    let camera = camera_placement(seed, i, framing);
    Placement {
        index: i,
        train: (i as f64) < (count as f64 * TRAIN_FRACTION).round(),
        azimuth_deg: camera.azimuth_deg,
        elevation_deg: camera.elevation_deg,
        distance_mm: camera.distance_mm,
        clip: inspection_plane(seed, i / LIGHT_FIELDS_PER_PLANE, content),
    }
}

/// The volume with every voxel beyond the plane set to 0, for the ranked volume images.
fn clipped_volume(volume: &Volume, plane: Option<([f32; 3], f32)>) -> Volume {
    let Some((n, offset)) = plane else {
        return volume.clone();
    };
    let [nx, ny, nz] = volume.dims;
    let c = volume.dims.map(|d| (d as f32 - 1.0) * 0.5);
    let mut out = volume.clone();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let p = [x, y, z].map(|v| v as f32);
                let w: f32 = (0..3)
                    .map(|a| n[a] * (p[a] - c[a]) * volume.spacing[a])
                    .sum();
                if w > offset {
                    out.data[(z * ny + y) * nx + x] = 0;
                }
            }
        }
    }
    out
}

/// Generates (or completes) the data set; `progress` is told each finished light field. With
/// `test_only`, only the shards holding test light fields are written (the same light fields
/// as in the whole data set: a light field depends only on the seed and its index), and the
/// manifest lists those alone.
#[allow(clippy::too_many_arguments)]
pub fn generate(
    scene_spec: &str,
    data_dir: &Path,
    count: usize,
    size: u32,
    seed: u64,
    test_only: bool,
    out: &Path,
    raycaster_for: &mut dyn FnMut(&Arc<Volume>) -> Result<Raycaster, DatasetError>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Manifest, DatasetError> {
    if count == 0 {
        return Err(DatasetError::Invalid("--count must be at least 1".into()));
    }
    if size == 0 || size % 16 != 0 {
        return Err(DatasetError::Invalid(format!(
            "--size {size} must be a positive multiple of 16 (the networks' sizes)"
        )));
    }
    let scene =
        Scene::open(scene_spec, data_dir).map_err(|e| DatasetError::Invalid(e.to_string()))?;
    let volume = Arc::new(
        scene
            .load_volume()
            .map_err(|e| DatasetError::Invalid(e.to_string()))?,
    );
    let file_err = |p: &Path, m: String| DatasetError::File {
        path: p.display().to_string(),
        message: m,
    };
    std::fs::create_dir_all(out).map_err(|e| file_err(out, e.to_string()))?;
    let mut rank = scene.rank;
    rank.size = size as usize;
    let k = rank.count;
    let mut raycaster = raycaster_for(&volume)?;
    let mut base_rig = scene.rig_for(volume.extent_mm());
    (base_rig.width, base_rig.height) = (size, size);
    let framing = base_rig.distance;
    let content = Content::of(&volume, &scene.tf);
    let shards = count.div_ceil(SHARD_LIGHT_FIELDS);
    let mut names = Vec::with_capacity(shards);
    let train = (count as f64 * TRAIN_FRACTION).round() as usize;
    let mut done = 0;
    for s in 0..shards {
        let name = format!("shard_{s:05}.safetensors");
        let path = out.join(&name);
        let range = s * SHARD_LIGHT_FIELDS..((s + 1) * SHARD_LIGHT_FIELDS).min(count);
        if test_only && range.end <= train {
            done += range.len();
            progress(done, count);
            continue;
        }
        let placements: Vec<Placement> = range
            .clone()
            .map(|i| placement(seed, i, count, &content, framing))
            .collect();
        // A complete shard of an earlier run (same placements, shapes) is kept as it is; one
        // with the same views but not both orders of ranked images (an older format) keeps its
        // views and gets its images computed.
        let complete = read_shard(&path)
            .is_ok_and(|sh| sh.placements == placements && sh.size == size && sh.rvi_count == k);
        if !complete {
            let kept = shard::read_shard_views(&path)
                .ok()
                .filter(|v| v.placements == placements && v.size == size);
            let render = kept.is_none();
            let mut views = kept.map_or_else(Vec::new, |v| v.views);
            let mut rvi = [Vec::new(), Vec::new()];
            for p in &placements {
                if render {
                    let mut rig = base_rig.clone();
                    rig.azimuth_deg = p.azimuth_deg;
                    rig.elevation_deg = p.elevation_deg;
                    rig.distance = p.distance_mm;
                    let mut march = scene.march;
                    march.clip = [None; 4];
                    march.clip[0] = p.clip.map(|(normal, offset)| ClipPlane { normal, offset });
                    let all: Vec<usize> = (0..VIEWS).collect();
                    let (pixels, _) = raycaster.render(&rig, &all, &march, &scene.tf)?;
                    views.extend_from_slice(bytemuck::cast_slice(&pixels));
                }
                let clipped = clipped_volume(&volume, p.clip);
                for (order, out) in RVI_ORDERS.into_iter().zip(rvi.iter_mut()) {
                    let images =
                        crate::rank::ranked_images(&clipped, &RviSettings { order, ..rank })
                            .map_err(|e| DatasetError::Invalid(e.to_string()))?;
                    out.extend(images.images.into_iter().flatten());
                }
                done += 1;
                progress(done, count);
            }
            shard::write_shard(&path, &placements, size, k, &views, [&rvi[0], &rvi[1]])?;
        } else {
            done += placements.len();
            progress(done, count);
        }
        names.push(name);
    }
    let manifest = Manifest {
        scene: scene.name.clone(),
        count,
        size,
        rvi_count: k,
        seed,
        train,
        shards: names,
    };
    let text = serde_json::to_string_pretty(&manifest).unwrap_or_default();
    let path: PathBuf = out.join("dataset.json");
    crate::fsio::atomic_write(&path, text.as_bytes())
        .map_err(|e| file_err(&path, e.to_string()))?;
    Ok(manifest)
}

impl Manifest {
    /// Reads `DIR/dataset.json`.
    pub fn open(dir: &Path) -> Result<Self, DatasetError> {
        let path = dir.join("dataset.json");
        std::fs::read_to_string(&path)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
            .map_err(|message| DatasetError::File {
                path: path.display().to_string(),
                message,
            })
    }
}

/// One light field of a data set: its shard (shared by the light fields in it) and its index
/// there.
#[derive(Debug, Clone)]
pub struct LightField {
    pub shard: Arc<Shard>,
    pub index: usize,
}

impl LightField {
    fn pixels(&self) -> usize {
        (self.shard.size * self.shard.size) as usize
    }

    /// View `v` (0..36), premultiplied RGBA.
    pub fn view(&self, v: usize) -> &[[f32; 4]] {
        let px = self.pixels();
        let at = (self.index * VIEWS + v) * px * 4;
        bytemuck::cast_slice(&self.shard.views[at..at + px * 4])
    }

    /// The ranked volume images [K, H, W] in `order` (axis for LFSN-ORVI, entropy for
    /// LFSN-ERVI: `Model::rvi_order`).
    pub fn rvi(&self, order: Order) -> &[f32] {
        let n = self.shard.rvi_count * self.pixels();
        let all = match order {
            Order::Axis => &self.shard.rvi_axis,
            Order::Entropy => &self.shard.rvi_entropy,
        };
        &all[self.index * n..(self.index + 1) * n]
    }

    pub fn placement(&self) -> &Placement {
        &self.shard.placements[self.index]
    }
}

/// The light fields of one split (`train` or test) in data-set order, read shard by shard.
pub fn light_fields<'a>(
    dir: &'a Path,
    manifest: &'a Manifest,
    train: bool,
) -> impl Iterator<Item = Result<LightField, DatasetError>> + 'a {
    manifest.shards.iter().flat_map(move |name| {
        let fields: Vec<Result<LightField, DatasetError>> = match read_shard(&dir.join(name)) {
            Err(e) => vec![Err(e)],
            Ok(s) => {
                let shard = Arc::new(s);
                (0..shard.placements.len())
                    .filter(|&j| shard.placements[j].train == train)
                    .map(|index| {
                        Ok(LightField {
                            shard: shard.clone(),
                            index,
                        })
                    })
                    .collect()
            }
        };
        fields
    })
}
