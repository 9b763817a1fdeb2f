//! `lfsn train`: trains a network on a data set with the engine's Vulkan kernels, with a
//! progress bar (loss, rate, ETA), checkpoints and `--resume`, and a training curve.

use std::path::PathBuf;

use clap::Args;

use super::profile::parse_model;
use super::{open_device, print_json, CliError};
use crate::net::Model;
use crate::train::{train, Adamax, Progress, TrainConfig};

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// A data set directory (from `lfsn dataset`).
    #[arg(long)]
    data: PathBuf,
    #[arg(long, value_parser = parse_model)]
    model: Model,
    #[arg(long, default_value_t = 10)]
    epochs: usize,
    /// Light fields per minibatch.
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Training size; must be the data set's (views are not resampled).
    #[arg(long)]
    size: Option<u32>,
    /// The weights to write (f16 safetensors); the checkpoint (`W.ckpt.safetensors`) and the
    /// curve (`W.curve.csv`, `W.curve.png`) go beside it.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run whose checkpoint is beside `--out`.
    #[arg(long)]
    resume: bool,
    /// Seed of the initial weights and of the visiting order.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Adamax learning rate.
    #[arg(long, default_value_t = 0.002)]
    lr: f32,
    /// Updates over which the learning rate ramps linearly up to --lr (0: none, the paper's
    /// schedule) [default: 200 for a new run; on --resume, the run's own].
    #[arg(long)]
    warmup: Option<u64>,
    /// Minibatches between checkpoints within an epoch.
    #[arg(long, default_value_t = 25)]
    checkpoint_every: usize,
    /// Test light fields evaluated after each epoch (default: all).
    #[arg(long)]
    eval_fields: Option<usize>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: TrainArgs) -> Result<(), CliError> {
    let manifest = crate::dataset::Manifest::open(&a.data)?;
    if let Some(s) = a.size {
        if s != manifest.size {
            return Err(CliError::Usage(format!(
                "--size {s}: the data set {} holds {}x{} views; train at its size or generate one at {s}",
                a.data.display(),
                manifest.size,
                manifest.size
            )));
        }
    }
    if !(a.lr.is_finite() && a.lr > 0.0) {
        return Err(CliError::Usage(format!("--lr {}: must be positive", a.lr)));
    }
    let device = open_device()?;
    let cfg = TrainConfig {
        model: a.model,
        epochs: a.epochs,
        batch: a.batch,
        seed: a.seed,
        out: a.out.clone(),
        resume: a.resume,
        adamax: Adamax {
            lr: a.lr,
            ..Adamax::default()
        },
        warmup: a.warmup,
        checkpoint_every: a.checkpoint_every,
        eval_fields: a.eval_fields,
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "epoch {prefix} {bar:30} {pos}/{len} minibatches, {per_sec}, ETA {eta}, {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut progress = |p: Progress| {
        bar.set_length(p.batches as u64);
        bar.set_prefix(format!("{}/{}", p.epoch + 1, p.epochs));
        bar.set_position(p.batch as u64);
        bar.set_message(format!("L1 {:.4}", p.loss));
        if p.batch == p.batches {
            bar.reset();
        }
    };
    let report = train(&device, &a.data, &cfg, &mut progress)?;
    bar.finish_and_clear();
    if a.json {
        print_json(&serde_json::to_value(&report).unwrap_or_default());
    } else if let Some(last) = report.curve.last() {
        eprintln!(
            "LFSN-{} {} epochs, {} steps in {:.0} s: test PSNR {:.2} dB SSIM {:.4} (bilinear {:.2} dB / {:.4}) -> {}",
            report.model.name(),
            report.epochs,
            report.steps,
            report.train_seconds,
            last.test_psnr_db,
            last.test_ssim,
            last.bilinear_psnr_db,
            last.bilinear_ssim,
            report.weights.display()
        );
    }
    Ok(())
}
