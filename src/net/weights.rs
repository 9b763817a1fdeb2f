//! Network weights in safetensors: tensor names `{render|volume}.enc{1..4}.conv{1,2}.{weight,bias}`
//! and `{render|volume}.dec{1..4}.conv{1,2,3}.{weight,bias}` (weight [out, in, 3, 3], bias
//! [out]), f16 or f32, with metadata `lfsn.model`, `lfsn.rvi_count`, `lfsn.norm_mean` and
//! `lfsn.norm_std` (JSON arrays of 4, RGBA). Loading checks every name, shape and value.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::{Dtype, SafeTensors};

use super::graph::{Graph, Model};
use super::NetError;
use crate::fsio::atomic_write;

/// The storage type of a weights file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WeightType {
    F16,
    F32,
}

/// A model's weights (held as f32) and its normalisation.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    pub model: Model,
    /// Ranked volume images the volume branch takes (0 for LFSN-Direct).
    pub rvi_count: usize,
    /// Per RGBA channel: the network sees (x - mean) / std and its output is y * std + mean.
    pub norm_mean: [f32; 4],
    pub norm_std: [f32; 4],
    /// By tensor name: (shape, values).
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    /// How the file stored them.
    pub stored_as: WeightType,
}

/// The tensor names and shapes of `model` (they do not depend on the image size).
pub fn expected_shapes(model: Model, rvi_count: usize) -> Vec<(String, Vec<usize>)> {
    Graph::new(model, 16, 16, rvi_count.max(1))
        .map(|g| g.weight_shapes())
        .unwrap_or_default()
}

fn bad(path: &Path, message: impl Into<String>) -> NetError {
    NetError::Weights {
        path: path.display().to_string(),
        message: message.into(),
    }
}

fn norm_array(
    path: &Path,
    meta: &HashMap<String, String>,
    key: &str,
) -> Result<[f32; 4], NetError> {
    let text = meta
        .get(key)
        .ok_or_else(|| bad(path, format!("metadata {key} is missing")))?;
    let v: Vec<f32> = serde_json::from_str(text).map_err(|e| {
        bad(
            path,
            format!("metadata {key}: {e} (expected a JSON array of 4 numbers)"),
        )
    })?;
    let arr: [f32; 4] = v.try_into().map_err(|v: Vec<f32>| {
        bad(
            path,
            format!("metadata {key} has {} values, expected 4", v.len()),
        )
    })?;
    if arr.iter().any(|x| !x.is_finite()) {
        return Err(bad(path, format!("metadata {key}: {arr:?} is not finite")));
    }
    Ok(arr)
}

impl Weights {
    /// Loads and checks a weights file.
    pub fn open(path: &Path) -> Result<Self, NetError> {
        let bytes = std::fs::read(path).map_err(|e| bad(path, format!("cannot read: {e}")))?;
        Self::parse(path, &bytes)
    }

    /// Checks and decodes weights-file bytes (`path` names them in errors).
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Self, NetError> {
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| bad(path, format!("not a safetensors file: {e}")))?;
        let file = SafeTensors::deserialize(bytes)
            .map_err(|e| bad(path, format!("not a safetensors file: {e}")))?;
        let meta = header.metadata().clone().unwrap_or_default();
        let model_name = meta
            .get("lfsn.model")
            .ok_or_else(|| bad(path, "metadata lfsn.model is missing"))?;
        let model = Model::parse(model_name).ok_or_else(|| {
            bad(
                path,
                format!("metadata lfsn.model: {model_name:?} must be direct, orvi or ervi"),
            )
        })?;
        let rvi_text = meta
            .get("lfsn.rvi_count")
            .ok_or_else(|| bad(path, "metadata lfsn.rvi_count is missing"))?;
        let rvi_count: usize = rvi_text.trim().parse().map_err(|_| {
            bad(
                path,
                format!("metadata lfsn.rvi_count: {rvi_text:?} is not a count"),
            )
        })?;
        if model.has_volume_branch() && !(1..=256).contains(&rvi_count) {
            return Err(bad(
                path,
                format!("metadata lfsn.rvi_count: {rvi_count} must be 1..256 for {model_name}"),
            ));
        }
        if !model.has_volume_branch() && rvi_count != 0 {
            return Err(bad(
                path,
                format!("metadata lfsn.rvi_count: {rvi_count} must be 0 for direct"),
            ));
        }
        let norm_mean = norm_array(path, &meta, "lfsn.norm_mean")?;
        let norm_std = norm_array(path, &meta, "lfsn.norm_std")?;
        if norm_std.iter().any(|s| *s <= 0.0) {
            return Err(bad(
                path,
                format!("metadata lfsn.norm_std: {norm_std:?} must be positive"),
            ));
        }
        let expected = expected_shapes(model, rvi_count);
        let names: std::collections::BTreeSet<&str> =
            expected.iter().map(|(n, _)| n.as_str()).collect();
        if let Some(extra) = file
            .names()
            .into_iter()
            .find(|n| !names.contains(n.as_str()))
        {
            return Err(bad(
                path,
                format!("tensor {extra} is not part of the {model_name} model"),
            ));
        }
        let mut tensors = BTreeMap::new();
        let mut stored_as = None;
        for (name, shape) in expected {
            let t = file
                .tensor(&name)
                .map_err(|_| bad(path, format!("tensor {name} is missing")))?;
            if t.shape() != shape.as_slice() {
                return Err(bad(
                    path,
                    format!(
                        "tensor {name} has shape {:?}, expected {shape:?}",
                        t.shape()
                    ),
                ));
            }
            let (kind, values) = match t.dtype() {
                Dtype::F32 => (
                    WeightType::F32,
                    t.data()
                        .chunks_exact(4)
                        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                        .collect::<Vec<f32>>(),
                ),
                Dtype::F16 => (
                    WeightType::F16,
                    t.data()
                        .chunks_exact(2)
                        .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
                        .collect(),
                ),
                other => {
                    return Err(bad(
                        path,
                        format!("tensor {name} is {other:?}; weights must be F16 or F32"),
                    ))
                }
            };
            if stored_as.is_some_and(|k| k != kind) {
                return Err(bad(
                    path,
                    format!("tensor {name}: mixed F16 and F32 tensors"),
                ));
            }
            stored_as = Some(kind);
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    path,
                    format!("tensor {name} holds {} at index {i}", values[i]),
                ));
            }
            tensors.insert(name, (shape, values));
        }
        Ok(Weights {
            model,
            rvi_count,
            norm_mean,
            norm_std,
            tensors,
            stored_as: stored_as.unwrap_or(WeightType::F32),
        })
    }

    /// He-initialised weights (normal, std sqrt(2 / fan_in), zero bias) from `seed`, identity
    /// normalisation: for tests and benchmarks.
    pub fn he_init(model: Model, rvi_count: usize, seed: u64) -> Self {
        let rvi_count = if model.has_volume_branch() {
            rvi_count
        } else {
            0
        };
        let mut rng = crate::rng::SplitMix64::new(seed);
        let mut tensors = BTreeMap::new();
        for (name, shape) in expected_shapes(model, rvi_count) {
            let n: usize = shape.iter().product();
            let values = if name.ends_with(".weight") {
                let fan_in = (shape[1] * 9) as f64;
                let std = (2.0 / fan_in).sqrt();
                (0..n).map(|_| (rng.normal() * std) as f32).collect()
            } else {
                vec![0.0; n]
            };
            tensors.insert(name, (shape, values));
        }
        Weights {
            model,
            rvi_count,
            norm_mean: [0.0; 4],
            norm_std: [1.0; 4],
            tensors,
            stored_as: WeightType::F32,
        }
    }

    /// Writes the weights as `kind` tensors (atomically: a failed write leaves the old file).
    pub fn save(&self, path: &Path, kind: WeightType) -> Result<(), NetError> {
        let encoded: Vec<(String, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(name, (shape, values))| {
                let bytes = match kind {
                    WeightType::F32 => bytemuck::cast_slice(values).to_vec(),
                    WeightType::F16 => values
                        .iter()
                        .flat_map(|v| half::f16::from_f32(*v).to_le_bytes())
                        .collect(),
                };
                (name.clone(), shape.clone(), bytes)
            })
            .collect();
        let dtype = match kind {
            WeightType::F32 => Dtype::F32,
            WeightType::F16 => Dtype::F16,
        };
        let views = encoded
            .iter()
            .map(|(name, shape, bytes)| {
                safetensors::tensor::TensorView::new(dtype, shape.clone(), bytes)
                    .map(|v| (name.clone(), v))
                    .map_err(|e| bad(path, format!("tensor {name}: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let meta = HashMap::from([
            ("lfsn.model".to_string(), self.model.name().to_string()),
            ("lfsn.rvi_count".to_string(), self.rvi_count.to_string()),
            (
                "lfsn.norm_mean".to_string(),
                serde_json::to_string(&self.norm_mean).unwrap_or_default(),
            ),
            (
                "lfsn.norm_std".to_string(),
                serde_json::to_string(&self.norm_std).unwrap_or_default(),
            ),
        ]);
        let bytes = safetensors::tensor::serialize(views, &Some(meta))
            .map_err(|e| bad(path, format!("cannot encode: {e}")))?;
        atomic_write(path, &bytes).map_err(|e| bad(path, format!("cannot write: {e}")))
    }

    /// The weight [out, in, 3, 3] and bias of a convolution.
    pub fn conv(&self, name: &str) -> Result<(&[f32], &[f32]), NetError> {
        let get = |suffix: &str| {
            self.tensors
                .get(&format!("{name}.{suffix}"))
                .map(|(_, v)| v.as_slice())
                .ok_or_else(|| NetError::Invalid(format!("weights lack {name}.{suffix}")))
        };
        Ok((get("weight")?, get("bias")?))
    }
}
