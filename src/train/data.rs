//! A data set as training sees it: the normalisation statistics of its training split, the
//! order light fields are visited in each epoch, and light fields turned into samples.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{Sample, TrainError};
use crate::dataset::{light_fields, read_shard, LightField, Manifest, Shard};
use crate::net::normalise_corners;
use crate::rank::Order;
use crate::render::{inner_views, CORNERS, VIEWS};
use crate::rng::SplitMix64;

/// A data set opened for training.
pub struct TrainingData {
    pub dir: PathBuf,
    pub manifest: Manifest,
    /// (shard, index in shard) of every training light field.
    train: Vec<(usize, usize)>,
    cached: Option<(usize, Arc<Shard>)>,
}

impl TrainingData {
    pub fn open(dir: &Path) -> Result<Self, TrainError> {
        let manifest = Manifest::open(dir).map_err(|e| TrainError::Invalid(e.to_string()))?;
        let mut train = Vec::new();
        for (s, name) in manifest.shards.iter().enumerate() {
            let shard =
                read_shard(&dir.join(name)).map_err(|e| TrainError::Invalid(e.to_string()))?;
            if shard.size != manifest.size || shard.rvi_count != manifest.rvi_count {
                return Err(TrainError::Invalid(format!(
                    "{}: {name} holds {}x{} views with {} ranked volume images, the manifest says {}x{} with {}",
                    dir.display(),
                    shard.size,
                    shard.size,
                    shard.rvi_count,
                    manifest.size,
                    manifest.size,
                    manifest.rvi_count
                )));
            }
            train.extend(
                (0..shard.placements.len())
                    .filter(|&j| shard.placements[j].train)
                    .map(|j| (s, j)),
            );
        }
        if train.is_empty() {
            return Err(TrainError::Invalid(format!(
                "{}: no training light fields",
                dir.display()
            )));
        }
        Ok(TrainingData {
            dir: dir.to_path_buf(),
            manifest,
            train,
            cached: None,
        })
    }

    pub fn train_count(&self) -> usize {
        self.train.len()
    }

    /// The normalisation (shift, scale) per RGBA channel from every view of the training
    /// split: the scale is the standard deviation; the shift is one standard deviation below
    /// the smallest value, not the mean. The network's output is never negative (the network ends
    /// on a ReLU plus ReLU'd skips): with the mean as shift nothing darker than the mean could
    /// come out, and with the minimum the background's exact zeros sit on the ReLUs' edge,
    /// where the loss pushed output channels into staying 0 (31 of 128 over the demo's light
    /// field after 4 epochs: views missing a colour channel). One deviation lower, every target needs an output of at
    /// least 1, inside the ReLUs' active range.
    pub fn norm_stats(&self) -> Result<([f32; 4], [f32; 4]), TrainError> {
        let mut sum = [0.0f64; 4];
        let mut sq = [0.0f64; 4];
        let mut min = [f64::INFINITY; 4];
        let mut n = 0u64;
        for field in light_fields(&self.dir, &self.manifest, true) {
            let field = field.map_err(|e| TrainError::Invalid(e.to_string()))?;
            for v in 0..VIEWS {
                for px in field.view(v) {
                    for c in 0..4 {
                        let x = f64::from(px[c]);
                        sum[c] += x;
                        sq[c] += x * x;
                        min[c] = min[c].min(x);
                    }
                }
                n += field.view(v).len() as u64;
            }
        }
        let n = n.max(1) as f64;
        let mut std = [0.0f32; 4];
        for c in 0..4 {
            let mean = sum[c] / n;
            // A channel that never varies is scaled as if it did a little (no division by 0).
            std[c] = (sq[c] / n - mean * mean).max(0.0).sqrt().max(1e-3) as f32;
        }
        let mut shift = [0.0f32; 4];
        for c in 0..4 {
            let m = if min[c].is_finite() {
                min[c] as f32
            } else {
                0.0
            };
            shift[c] = m - std[c];
        }
        Ok((shift, std))
    }

    /// The training light fields of `epoch` in visiting order: the shards shuffled, and the
    /// light fields within each shard (a shard is read once per epoch).
    pub fn epoch_order(&self, seed: u64, epoch: usize) -> Vec<(usize, usize)> {
        let mut rng = SplitMix64::stream(seed, 2_000_000 + epoch as u64);
        let mut shards: Vec<usize> = self.train.iter().map(|t| t.0).collect();
        shards.dedup();
        shuffle(&mut shards, &mut rng);
        let mut order = Vec::with_capacity(self.train.len());
        for s in shards {
            let mut within: Vec<(usize, usize)> =
                self.train.iter().copied().filter(|t| t.0 == s).collect();
            shuffle(&mut within, &mut rng);
            order.extend(within);
        }
        order
    }

    /// The training sample of light field `index` of shard `shard`.
    pub fn sample(
        &mut self,
        shard: usize,
        index: usize,
        norm: ([f32; 4], [f32; 4]),
        rvi_order: Option<Order>,
    ) -> Result<Sample, TrainError> {
        let loaded = match &self.cached {
            Some((s, sh)) if *s == shard => sh.clone(),
            _ => {
                let name = self.manifest.shards.get(shard).ok_or_else(|| {
                    TrainError::Invalid(format!("no shard {shard} in {}", self.dir.display()))
                })?;
                let sh = Arc::new(
                    read_shard(&self.dir.join(name))
                        .map_err(|e| TrainError::Invalid(e.to_string()))?,
                );
                self.cached = Some((shard, sh.clone()));
                sh
            }
        };
        Ok(sample_of(
            &LightField {
                shard: loaded,
                index,
            },
            norm,
            rvi_order,
        ))
    }
}

/// A light field as a sample: normalised corners, the ranked volume images in `rvi_order` (the
/// model's, `Model::rvi_order`; None: none), the 32 inner views as the [128, H, W] target in
/// output order.
pub fn sample_of(
    field: &LightField,
    norm: ([f32; 4], [f32; 4]),
    rvi_order: Option<Order>,
) -> Sample {
    let corners: Vec<&[[f32; 4]]> = CORNERS.iter().map(|&c| field.view(c)).collect();
    let px = field.view(0).len();
    let mut target = vec![0.0f32; 128 * px];
    for (v, view) in inner_views().enumerate() {
        for (i, p) in field.view(view).iter().enumerate() {
            for c in 0..4 {
                target[(4 * v + c) * px + i] = p[c];
            }
        }
    }
    Sample {
        corners: normalise_corners(&corners, norm, px),
        rvi: rvi_order.map(|o| field.rvi(o).to_vec()),
        target,
    }
}

/// Fisher-Yates.
fn shuffle<T>(v: &mut [T], rng: &mut SplitMix64) {
    for i in (1..v.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
}
