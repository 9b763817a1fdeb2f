//! The training curve: per epoch the mean training loss and the test split's PSNR and SSIM,
//! as CSV and as a PNG plot.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::TrainError;
use crate::plot::{write_png, Mark, Panel, Series};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveRow {
    pub epoch: usize,
    pub steps: u64,
    /// Mean absolute error per value of the training minibatches of the epoch (0-1 scale).
    pub train_l1: f64,
    pub test_psnr_db: f64,
    pub test_ssim: f64,
    /// Bilinear blending of the corners on the same test split.
    pub bilinear_psnr_db: f64,
    pub bilinear_ssim: f64,
    /// Training seconds at the end of the epoch.
    pub seconds: f64,
}

pub fn write_csv(path: &Path, rows: &[CurveRow]) -> Result<(), TrainError> {
    let mut csv = String::from(
        "epoch,steps,train_l1,test_psnr_db,test_ssim,bilinear_psnr_db,bilinear_ssim,seconds\n",
    );
    for r in rows {
        csv.push_str(&format!(
            "{},{},{:.6},{:.4},{:.6},{:.4},{:.6},{:.1}\n",
            r.epoch,
            r.steps,
            r.train_l1,
            r.test_psnr_db,
            r.test_ssim,
            r.bilinear_psnr_db,
            r.bilinear_ssim,
            r.seconds
        ));
    }
    crate::fsio::atomic_write(path, csv.as_bytes())
        .map_err(|e| TrainError::Invalid(format!("{}: {e}", path.display())))
}

pub fn write_plot(path: &Path, rows: &[CurveRow], title: &str) -> Result<(), TrainError> {
    let by_epoch = |f: fn(&CurveRow) -> f64| -> Vec<(f64, f64)> {
        rows.iter().map(|r| (r.epoch as f64, f(r))).collect()
    };
    let panels = [
        Panel {
            title: format!("{title}: training loss"),
            x_label: "epoch".into(),
            y_label: "L1 (0-1 scale)".into(),
            log_x: false,
            series: vec![Series {
                label: "train L1".into(),
                points: by_epoch(|r| r.train_l1),
                mark: Mark::LinePoints,
                emphasis: false,
            }],
        },
        Panel {
            title: format!("{title}: test PSNR"),
            x_label: "epoch".into(),
            y_label: "PSNR (dB)".into(),
            log_x: false,
            series: vec![
                Series {
                    label: "network".into(),
                    points: by_epoch(|r| r.test_psnr_db),
                    mark: Mark::LinePoints,
                    emphasis: false,
                },
                Series {
                    label: "bilinear blending".into(),
                    points: by_epoch(|r| r.bilinear_psnr_db),
                    mark: Mark::Line,
                    emphasis: true,
                },
            ],
        },
    ];
    write_png(path, &panels, 800, 700).map_err(|e| TrainError::Invalid(e.to_string()))
}
