//! Checkpoints: the f32 master weights and Adamax's moments as safetensors (`params`, `m`,
//! `u`), with metadata `lfsn.checkpoint` (JSON: the run's settings, where in which epoch it
//! stands, the normalisation and the curve so far). Written atomically, so an interrupted run
//! leaves the previous checkpoint whole; `--resume` continues from it.

use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use super::curve::CurveRow;
use super::{TrainError, TrainState};

/// Where a run stands and what it was started with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub model: String,
    pub rvi_count: usize,
    pub size: usize,
    pub batch: usize,
    pub seed: u64,
    /// Updates of learning-rate warm-up (checkpoints from before it existed had none).
    #[serde(default)]
    pub warmup: u64,
    /// The data set: scene, light fields and seed.
    pub data: (String, usize, u64),
    pub norm_mean: [f32; 4],
    pub norm_std: [f32; 4],
    /// Epochs finished, and minibatches of the current epoch finished.
    pub epoch: usize,
    pub batch_in_epoch: usize,
    /// Sum and count of the per-sample losses of the current epoch so far.
    pub loss_sum: f64,
    pub loss_count: usize,
    /// Seconds of training so far.
    pub seconds: f64,
    pub curve: Vec<CurveRow>,
}

fn bad(path: &Path, m: impl Into<String>) -> TrainError {
    TrainError::Invalid(format!("checkpoint {}: {}", path.display(), m.into()))
}

pub fn save(path: &Path, meta: &CheckpointMeta, state: &TrainState) -> Result<(), TrainError> {
    let parts: [(&str, &[f32]); 3] = [("params", &state.params), ("m", &state.m), ("u", &state.u)];
    let views = parts
        .iter()
        .map(|(name, v)| {
            safetensors::tensor::TensorView::new(Dtype::F32, vec![v.len()], bytemuck::cast_slice(v))
                .map(|t| (name.to_string(), t))
                .map_err(|e| bad(path, e.to_string()))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let meta_json = serde_json::to_string(meta).map_err(|e| bad(path, e.to_string()))?;
    let metadata = HashMap::from([
        ("lfsn.checkpoint".to_string(), meta_json),
        ("lfsn.step".to_string(), state.step.to_string()),
    ]);
    let bytes = safetensors::tensor::serialize(views, &Some(metadata))
        .map_err(|e| bad(path, e.to_string()))?;
    crate::fsio::atomic_write(path, &bytes).map_err(|e| bad(path, format!("cannot write: {e}")))
}

pub fn load(path: &Path) -> Result<(CheckpointMeta, TrainState), TrainError> {
    let bytes = std::fs::read(path).map_err(|e| bad(path, format!("cannot read: {e}")))?;
    let (_, header) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| bad(path, format!("not a checkpoint: {e}")))?;
    let file = SafeTensors::deserialize(&bytes)
        .map_err(|e| bad(path, format!("not a checkpoint: {e}")))?;
    let meta_of = |key: &str| {
        header
            .metadata()
            .as_ref()
            .and_then(|m| m.get(key))
            .cloned()
            .ok_or_else(|| bad(path, format!("metadata {key} is missing")))
    };
    let meta: CheckpointMeta = serde_json::from_str(&meta_of("lfsn.checkpoint")?)
        .map_err(|e| bad(path, format!("lfsn.checkpoint: {e}")))?;
    let step: u64 = meta_of("lfsn.step")?
        .parse()
        .map_err(|e| bad(path, format!("lfsn.step: {e}")))?;
    let get = |name: &str| -> Result<Vec<f32>, TrainError> {
        let t = file
            .tensor(name)
            .map_err(|_| bad(path, format!("tensor {name} is missing")))?;
        if t.dtype() != Dtype::F32 || t.shape().len() != 1 {
            return Err(bad(path, format!("tensor {name} must be a 1-D F32 tensor")));
        }
        let v: Vec<f32> = t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(bad(
                path,
                format!("tensor {name} holds a non-finite value at {i}"),
            ));
        }
        Ok(v)
    };
    let state = TrainState {
        params: get("params")?,
        m: get("m")?,
        u: get("u")?,
        step,
    };
    if state.m.len() != state.params.len() || state.u.len() != state.params.len() {
        return Err(bad(path, "params, m and u differ in length"));
    }
    Ok((meta, state))
}
