//! One shard of a data set: views and ranked volume images of up to 8 light fields, f16.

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
    /// [n, K, H, W].
    pub rvi: Vec<f32>,
}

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

pub(super) fn write_shard(
    path: &Path,
    placements: &[Placement],
    size: u32,
    k: usize,
    views: &[[f32; 4]],
    rvi: &[Vec<f32>],
) -> Result<(), DatasetError> {
    let n = placements.len();
    let s = size as usize;
    let view_data = f16_bytes(bytemuck::cast_slice(views));
    let rvi_flat: Vec<f32> = rvi.iter().flatten().copied().collect();
    let rvi_data = f16_bytes(&rvi_flat);
    let views_t =
        safetensors::tensor::TensorView::new(Dtype::F16, vec![n, VIEWS, s, s, 4], &view_data)
            .map_err(|e| err(path, e.to_string()))?;
    let rvi_t = safetensors::tensor::TensorView::new(Dtype::F16, vec![n, k, s, s], &rvi_data)
        .map_err(|e| err(path, e.to_string()))?;
    let meta = HashMap::from([(
        "lfsn.light_fields".to_string(),
        serde_json::to_string(placements).unwrap_or_default(),
    )]);
    let bytes = safetensors::tensor::serialize([("views", views_t), ("rvi", rvi_t)], &Some(meta))
        .map_err(|e| err(path, e.to_string()))?;
    crate::fsio::atomic_write(path, &bytes).map_err(|e| err(path, e.to_string()))
}

/// Reads and checks a shard.
pub fn read_shard(path: &Path) -> Result<Shard, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let (_, header) =
        SafeTensors::read_metadata(&bytes).map_err(|e| err(path, format!("not a shard: {e}")))?;
    let file =
        SafeTensors::deserialize(&bytes).map_err(|e| err(path, format!("not a shard: {e}")))?;
    let placements: Vec<Placement> = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("lfsn.light_fields"))
        .ok_or_else(|| err(path, "metadata lfsn.light_fields is missing"))
        .and_then(|t| {
            serde_json::from_str(t).map_err(|e| err(path, format!("lfsn.light_fields: {e}")))
        })?;
    let get = |name: &str| {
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
    };
    let (vs, views) = get("views")?;
    let (rs, rvi) = get("rvi")?;
    let n = placements.len();
    let shape_ok = vs.len() == 5
        && vs[0] == n
        && vs[1] == VIEWS
        && vs[2] == vs[3]
        && vs[4] == 4
        && rs.len() == 4
        && rs[0] == n
        && rs[2] == vs[2]
        && rs[3] == vs[3];
    if !shape_ok {
        return Err(err(
            path,
            format!("tensor shapes {vs:?} and {rs:?} do not match {n} light fields"),
        ));
    }
    Ok(Shard {
        placements,
        size: vs[2] as u32,
        rvi_count: rs[1],
        views,
        rvi,
    })
}
