//! The training loop over a data set: minibatches in a shuffled order per epoch, an Adamax
//! step each, a checkpoint every few minibatches and after each epoch, then the test split
//! evaluated (PSNR, SSIM next to bilinear blending), the weights written as f16 and the curve
//! as CSV and PNG.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::checkpoint::{self, CheckpointMeta};
use super::curve::{write_csv, write_plot, CurveRow};
use super::data::{sample_of, TrainingData};
use super::{Adamax, GpuTrainer, ParamLayout, TrainError, TrainState};
use crate::dataset::light_fields;
use crate::eval::{bilinear_view, MetricSums, ViewMetrics};
use crate::gpu::Device;
use crate::net::{finish_views, GpuNet, Graph, Model, Precision, WeightType, Weights};
use crate::render::{inner_views, CORNERS};

/// Updates of linear learning-rate warm-up when `--warmup` is not given: one epoch of the
/// shipped models' 800 training light fields in minibatches of 4 (see Adamax::corrected_lr).
pub const DEFAULT_WARMUP: u64 = 200;

/// What `lfsn train` was asked for.
#[derive(Debug, Clone)]
pub struct TrainConfig {
    pub model: Model,
    pub epochs: usize,
    pub batch: usize,
    pub seed: u64,
    /// The f16 weights file; the checkpoint and the curve go beside it.
    pub out: PathBuf,
    pub resume: bool,
    /// Adamax's settings but the warm-up, which is `warmup`'s (its own field here is not read).
    pub adamax: Adamax,
    /// Updates of learning-rate warm-up asked for (None: DEFAULT_WARMUP for a new run, the
    /// recorded one on --resume).
    pub warmup: Option<u64>,
    /// Minibatches between checkpoints within an epoch.
    pub checkpoint_every: usize,
    /// Test light fields evaluated per epoch (None: all).
    pub eval_fields: Option<usize>,
}

/// Where a run stands, for a progress bar.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    pub epoch: usize,
    pub epochs: usize,
    pub batch: usize,
    pub batches: usize,
    pub loss: f64,
}

/// What a finished run reports.
#[derive(Debug, Clone, Serialize)]
pub struct TrainReport {
    pub model: Model,
    pub size: usize,
    pub train_light_fields: usize,
    pub epochs: usize,
    pub steps: u64,
    pub train_seconds: f64,
    pub weights: PathBuf,
    pub checkpoint: PathBuf,
    pub curve_csv: PathBuf,
    pub curve_png: PathBuf,
    pub curve: Vec<CurveRow>,
}

/// `W.safetensors` -> `W.<suffix>`.
pub fn beside(out: &Path, suffix: &str) -> PathBuf {
    let stem = out
        .file_name()
        .map(|n| {
            n.to_string_lossy()
                .trim_end_matches(".safetensors")
                .to_string()
        })
        .unwrap_or_else(|| "weights".into());
    out.with_file_name(format!("{stem}.{suffix}"))
}

/// Mean metrics over the 32 synthesised views of up to `limit` test light fields: the
/// network's, and with `baseline` also those of bilinear blending of the corners (which do not
/// change as the network trains).
pub fn evaluate(
    device: &Arc<Device>,
    data: &TrainingData,
    weights: &Weights,
    limit: Option<usize>,
    baseline: bool,
) -> Result<(ViewMetrics, Option<ViewMetrics>), TrainError> {
    let size = data.manifest.size as usize;
    let graph =
        Graph::new(weights.model, size, size, weights.rvi_count).map_err(TrainError::Invalid)?;
    let mut net = GpuNet::new(device, graph, weights, Precision::F32)?;
    let norm = (weights.norm_mean, weights.norm_std);
    let (mut network, mut bilinear) = (MetricSums::default(), MetricSums::default());
    let small = || TrainError::Invalid("views smaller than the SSIM window".into());
    let fields = light_fields(&data.dir, &data.manifest, false).take(limit.unwrap_or(usize::MAX));
    for field in fields {
        let field = field.map_err(|e| TrainError::Invalid(e.to_string()))?;
        let s = sample_of(&field, norm, weights.model.rvi_order());
        let (out, _) = net.run(&s.corners, s.rvi.as_deref())?;
        let views = finish_views(&out, weights, size * size);
        let corners: Vec<&[[f32; 4]]> = CORNERS.iter().map(|&c| field.view(c)).collect();
        for (img, v) in views.iter().zip(inner_views()) {
            let truth = field.view(v);
            network.add(ViewMetrics::of(img, truth, size, size).ok_or_else(small)?);
            if baseline {
                let blend = bilinear_view([corners[0], corners[1], corners[2], corners[3]], v);
                bilinear.add(ViewMetrics::of(&blend, truth, size, size).ok_or_else(small)?);
            }
        }
    }
    if network.n == 0 {
        return Err(TrainError::Invalid(format!(
            "{}: no test light fields",
            data.dir.display()
        )));
    }
    Ok((network.mean(), baseline.then(|| bilinear.mean())))
}

fn identity(data: &TrainingData) -> (String, usize, u64) {
    let m = &data.manifest;
    (m.scene.clone(), m.count, m.seed)
}

/// Runs (or resumes) training on `data_dir`.
pub fn train(
    device: &Arc<Device>,
    data_dir: &Path,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(Progress),
) -> Result<TrainReport, TrainError> {
    if cfg.batch == 0 || cfg.epochs == 0 || cfg.checkpoint_every == 0 {
        return Err(TrainError::Invalid(
            "--epochs, --batch and the checkpoint interval must be at least 1".into(),
        ));
    }
    let mut data = TrainingData::open(data_dir)?;
    let size = data.manifest.size as usize;
    let rvi_count = if cfg.model.has_volume_branch() {
        data.manifest.rvi_count
    } else {
        0
    };
    let graph = Graph::new(cfg.model, size, size, rvi_count).map_err(TrainError::Invalid)?;
    let layout = ParamLayout::of(&graph);
    let ckpt = beside(&cfg.out, "ckpt.safetensors");
    let (mut meta, state) = if cfg.resume {
        if !ckpt.is_file() {
            return Err(TrainError::Invalid(format!(
                "--resume: no checkpoint at {}",
                ckpt.display()
            )));
        }
        let (meta, state) = checkpoint::load(&ckpt)?;
        let same = meta.model == cfg.model.name()
            && meta.rvi_count == rvi_count
            && meta.size == size
            && meta.batch == cfg.batch
            && meta.seed == cfg.seed
            && meta.data == identity(&data)
            && cfg.warmup.is_none_or(|w| w == meta.warmup)
            && state.params.len() == layout.len;
        if !same {
            return Err(TrainError::Invalid(format!(
                "--resume: {} is from another run ({} at {}x{}, batch {}, seed {}, warm-up {}, data {:?}); pass the same settings",
                ckpt.display(), meta.model, meta.size, meta.size, meta.batch, meta.seed, meta.warmup, meta.data
            )));
        }
        (meta, state)
    } else {
        if ckpt.exists() {
            return Err(TrainError::Invalid(format!(
                "{} holds the checkpoint of an earlier run: pass --resume to continue it, or remove it",
                ckpt.display()
            )));
        }
        let (mean, std) = data.norm_stats()?;
        let params = layout.flatten(&graph, &Weights::he_init(cfg.model, rvi_count, cfg.seed))?;
        let n = params.len();
        let meta = CheckpointMeta {
            model: cfg.model.name().into(),
            rvi_count,
            size,
            batch: cfg.batch,
            seed: cfg.seed,
            warmup: cfg.warmup.unwrap_or(DEFAULT_WARMUP),
            data: identity(&data),
            norm_mean: mean,
            norm_std: std,
            epoch: 0,
            batch_in_epoch: 0,
            loss_sum: 0.0,
            loss_count: 0,
            seconds: 0.0,
            curve: Vec::new(),
        };
        (
            meta,
            TrainState {
                params,
                m: vec![0.0; n],
                u: vec![0.0; n],
                step: 0,
            },
        )
    };
    let norm = (meta.norm_mean, meta.norm_std);
    let adamax = Adamax {
        warmup: meta.warmup,
        ..cfg.adamax
    };
    let mut trainer = GpuTrainer::new(device, graph.clone(), &state.params, norm, adamax)?;
    if cfg.resume {
        // A fresh trainer starts with zero moments at step 0; a resumed one takes its own.
        trainer.set_state(&state.params, Some((&state.m, &state.u)), state.step)?;
    }
    let rvi_order = cfg.model.rvi_order();
    let (csv, png) = (beside(&cfg.out, "curve.csv"), beside(&cfg.out, "curve.png"));
    let started = Instant::now();
    let base_seconds = meta.seconds;
    let title = format!("LFSN-{} on {}", cfg.model.name(), data.manifest.scene);
    // Bilinear blending's test metrics, computed at the first evaluation of this run.
    let mut baseline: Option<ViewMetrics> = None;
    for epoch in meta.epoch..cfg.epochs {
        let order = data.epoch_order(cfg.seed, epoch);
        let batches: Vec<&[(usize, usize)]> = order.chunks(cfg.batch).collect();
        for (b, chunk) in batches.iter().enumerate().skip(meta.batch_in_epoch) {
            let samples = chunk
                .iter()
                .map(|&(s, j)| data.sample(s, j, norm, rvi_order))
                .collect::<Result<Vec<_>, _>>()?;
            let losses = trainer.train_batch(&samples)?;
            if losses.iter().any(|l| !l.is_finite()) {
                return Err(TrainError::Invalid(format!(
                    "the loss is no longer finite at epoch {} minibatch {b}: training diverged; the last checkpoint ({}) is kept",
                    epoch + 1,
                    ckpt.display()
                )));
            }
            meta.loss_sum += losses.iter().sum::<f64>();
            meta.loss_count += losses.len();
            progress(Progress {
                epoch,
                epochs: cfg.epochs,
                batch: b + 1,
                batches: batches.len(),
                loss: meta.loss_sum / meta.loss_count as f64,
            });
            if (b + 1) % cfg.checkpoint_every == 0 && b + 1 < batches.len() {
                meta.batch_in_epoch = b + 1;
                meta.seconds = base_seconds + started.elapsed().as_secs_f64();
                checkpoint::save(&ckpt, &meta, &trainer.state()?)?;
            }
        }
        let state = trainer.state()?;
        let weights = layout.weights(&graph, &state.params, norm);
        let (tested, blended) =
            evaluate(device, &data, &weights, cfg.eval_fields, baseline.is_none())?;
        if baseline.is_none() {
            baseline = blended;
        }
        let blended = baseline
            .ok_or_else(|| TrainError::Invalid("the bilinear baseline was not evaluated".into()))?;
        meta.seconds = base_seconds + started.elapsed().as_secs_f64();
        meta.curve.push(CurveRow {
            epoch: epoch + 1,
            steps: state.step,
            train_l1: meta.loss_sum / meta.loss_count.max(1) as f64,
            test_psnr_db: tested.psnr_db,
            test_ssim: tested.ssim,
            bilinear_psnr_db: blended.psnr_db,
            bilinear_ssim: blended.ssim,
            seconds: meta.seconds,
        });
        meta.epoch = epoch + 1;
        meta.batch_in_epoch = 0;
        meta.loss_sum = 0.0;
        meta.loss_count = 0;
        weights.save(&cfg.out, WeightType::F16)?;
        checkpoint::save(&ckpt, &meta, &state)?;
        write_csv(&csv, &meta.curve)?;
        write_plot(&png, &meta.curve, &title)?;
    }
    Ok(TrainReport {
        model: cfg.model,
        size,
        train_light_fields: data.train_count(),
        epochs: meta.epoch,
        steps: trainer.steps(),
        train_seconds: meta.seconds,
        weights: cfg.out.clone(),
        checkpoint: ckpt,
        curve_csv: csv,
        curve_png: png,
        curve: meta.curve,
    })
}
