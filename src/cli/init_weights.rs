//! `lfsn init-weights`: He-initialised weights for tests and benchmarks.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::profile::parse_model;
use super::{print_json, CliError};
use crate::net::{Model, WeightType, Weights};

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum DtypeArg {
    F16,
    F32,
}

#[derive(Args, Debug)]
pub struct InitWeightsArgs {
    /// direct, orvi or ervi.
    #[arg(long, value_parser = parse_model)]
    model: Model,
    /// Seed of the generator.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Ranked volume images the volume branch takes (orvi, ervi).
    #[arg(long, default_value_t = 16)]
    rvi_count: usize,
    /// Tensor type in the file.
    #[arg(long, value_enum, default_value_t = DtypeArg::F32)]
    dtype: DtypeArg,
    /// Output safetensors file.
    #[arg(long)]
    out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: InitWeightsArgs) -> Result<(), CliError> {
    if a.model.has_volume_branch() && !(1..=256).contains(&a.rvi_count) {
        return Err(CliError::Usage(format!(
            "--rvi-count {} must be 1..256",
            a.rvi_count
        )));
    }
    let w = Weights::he_init(a.model, a.rvi_count, a.seed);
    let kind = match a.dtype {
        DtypeArg::F16 => WeightType::F16,
        DtypeArg::F32 => WeightType::F32,
    };
    w.save(&a.out, kind)?;
    let params: usize = w.tensors.values().map(|(_, v)| v.len()).sum();
    if a.json {
        print_json(&serde_json::json!({
            "out": a.out, "model": a.model, "rvi_count": w.rvi_count, "seed": a.seed,
            "dtype": kind, "tensors": w.tensors.len(), "parameters": params,
        }));
    } else {
        eprintln!(
            "{} weights ({} tensors, {params} parameters, {:?}) -> {}",
            a.model.name(),
            w.tensors.len(),
            kind,
            a.out.display()
        );
    }
    Ok(())
}
