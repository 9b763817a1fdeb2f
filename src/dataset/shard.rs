//! One shard of a data set: views and ranked volume images (in both orders) of up to 8 light
//! fields, f16.

use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensors};

use super::{DatasetError, Placement};
use crate::render::VIEWS;

/// A shard read back.
#[derive(Debug, Clone)]
pub struct Shard {
    pub placements: Vec<Placement>,
    pub size: u32,
    pub rvi_count: usize,
    /// [n, 36, H, W, 4] premultiplied RGBA.
    pub views: Vec<f32>,
    /// [n, K, H, W] in axis order (LFSN-ORVI's input).
    pub rvi_axis: Vec<f32>,
    /// [n, K, H, W] in entropy order (LFSN-ERVI's).
    pub rvi_entropy: Vec<f32>,
}

/// The tensor of each order's ranked volume images.
pub const RVI_TENSORS: [&str; 2] = ["rvi_axis", "rvi_entropy"];

fn err(path: &Path, m: impl Into<String>) -> DatasetError {
    DatasetError::File {
        path: path.display().to_string(),
        message: m.into(),
    }
}

fn f16_bytes(v: &[f32]) -> Vec<u8> {
    v.iter()
        .flat_map(|x| half::f16::from_f32(*x).to_le_bytes())
        .collect()
}

/// Writes a shard: `views` [n * 36 * H * W] and per order (axis, entropy) the images [n * K *
/// H * W], all f16.
pub(super) fn write_shard(
    path: &Path,
    placements: &[Placement],
    size: u32,
    k: usize,
    views: &[f32],
    rvi: [&[f32]; 2],
) -> Result<(), DatasetError> {
    let n = placements.len();
    let s = size as usize;
    let view_data = f16_bytes(views);
    let rvi_data = rvi.map(f16_bytes);
    let views_t =
        safetensors::tensor::TensorView::new(Dtype::F16, vec![n, VIEWS, s, s, 4], &view_data)
            .map_err(|e| err(path, e.to_string()))?;
    let mut tensors = vec![("views", views_t)];
    for (name, data) in RVI_TENSORS.into_iter().zip(&rvi_data) {
        let t = safetensors::tensor::TensorView::new(Dtype::F16, vec![n, k, s, s], data)
            .map_err(|e| err(path, e.to_string()))?;
        tensors.push((name, t));
    }
    let meta = HashMap::from([(
        "lfsn.light_fields".to_string(),
        serde_json::to_string(placements).unwrap_or_default(),
    )]);
    let bytes = safetensors::tensor::serialize(tensors, &Some(meta))
        .map_err(|e| err(path, e.to_string()))?;
    crate::fsio::atomic_write(path, &bytes).map_err(|e| err(path, e.to_string()))
}

/// A shard's light fields and views only (what `lfsn dataset` keeps of a shard whose ranked
/// volume images are missing: an older format stored one order only).
pub(super) struct ShardViews {
    pub placements: Vec<Placement>,
    pub size: u32,
    pub views: Vec<f32>,
}

/// Reads and checks a shard.
pub fn read_shard(path: &Path) -> Result<Shard, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let file =
        SafeTensors::deserialize(&bytes).map_err(|e| err(path, format!("not a shard: {e}")))?;
    let base = views_of(path, &bytes, &file)?;
    let n = base.placements.len();
    let s = base.size as usize;
    // Each order's images [n, K, H, W], with K the same for both.
    let images = |name: &str| {
        if file.tensor(name).is_err() {
            return Err(err(
                path,
                format!(
                    "tensor {name} is missing (a shard of an older format: run `lfsn dataset` again with the same arguments to add the ranked volume images of both orders; the views are kept)"
                ),
            ));
        }
        let (rs, v) = f16_tensor(path, &file, name)?;
        if rs.len() != 4 || rs[0] != n || rs[2] != s || rs[3] != s {
            return Err(err(
                path,
                format!("tensor {name} has shape {rs:?}, expected [{n}, K, {s}, {s}]"),
            ));
        }
        Ok((rs[1], v))
    };
    let (k, rvi_axis) = images(RVI_TENSORS[0])?;
    let (k_entropy, rvi_entropy) = images(RVI_TENSORS[1])?;
    if k_entropy != k {
        return Err(err(
            path,
            format!(
                "{} holds {k} images a light field, {} {k_entropy}",
                RVI_TENSORS[0], RVI_TENSORS[1]
            ),
        ));
    }
    Ok(Shard {
        placements: base.placements,
        size: base.size,
        rvi_count: k,
        views: base.views,
        rvi_axis,
        rvi_entropy,
    })
}

/// Reads a shard's light fields and views, checked, whatever its ranked volume images.
pub(super) fn read_shard_views(path: &Path) -> Result<ShardViews, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let file =
        SafeTensors::deserialize(&bytes).map_err(|e| err(path, format!("not a shard: {e}")))?;
    views_of(path, &bytes, &file)
}

fn views_of(path: &Path, bytes: &[u8], file: &SafeTensors) -> Result<ShardViews, DatasetError> {
    let (_, header) =
        SafeTensors::read_metadata(bytes).map_err(|e| err(path, format!("not a shard: {e}")))?;
    let placements: Vec<Placement> = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("lfsn.light_fields"))
        .ok_or_else(|| err(path, "metadata lfsn.light_fields is missing"))
        .and_then(|t| {
            serde_json::from_str(t).map_err(|e| err(path, format!("lfsn.light_fields: {e}")))
        })?;
    let (vs, views) = f16_tensor(path, file, "views")?;
    let n = placements.len();
    if !(vs.len() == 5 && vs[0] == n && vs[1] == VIEWS && vs[2] == vs[3] && vs[4] == 4) {
        return Err(err(
            path,
            format!("tensor views has shape {vs:?}, expected [{n}, {VIEWS}, H, H, 4]"),
        ));
    }
    Ok(ShardViews {
        placements,
        size: vs[2] as u32,
        views,
    })
}

fn f16_tensor(
    path: &Path,
    file: &SafeTensors,
    name: &str,
) -> Result<(Vec<usize>, Vec<f32>), DatasetError> {
    let t = file
        .tensor(name)
        .map_err(|_| err(path, format!("tensor {name} is missing")))?;
    if t.dtype() != Dtype::F16 {
        return Err(err(
            path,
            format!("tensor {name} is {:?}, expected F16", t.dtype()),
        ));
    }
    let v: Vec<f32> = t
        .data()
        .chunks_exact(2)
        .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
        .collect();
    Ok((t.shape().to_vec(), v))
}
