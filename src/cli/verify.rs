//! `lfsn verify`: the device against the reference, kernel by kernel (src/verify).

use clap::Args;

use super::{open_device, print_json, CliError};
use crate::verify::{verify, VerifyOptions};

#[derive(Args, Debug)]
pub struct VerifyArgs {
    /// Print one JSON object on stdout (the report).
    #[arg(long)]
    json: bool,
    /// The subset that fits in about 30 s on a 2-core CPU driver.
    #[arg(long)]
    quick: bool,
    /// Perturb the named family's device output before it is compared (to see a failure
    /// reported): raycast, macrocells, illumination, layered, rank, network,
    /// normalise, training or ssim.
    #[arg(long, hide = true)]
    inject_fault: Option<String>,
}

pub fn run(a: VerifyArgs) -> Result<(), CliError> {
    let device = open_device()?;
    let report = verify(
        &device,
        &VerifyOptions {
            quick: a.quick,
            fault: a.inject_fault,
        },
    );
    if a.json {
        print_json(&serde_json::to_value(&report).map_err(|e| CliError::Usage(e.to_string()))?);
    } else {
        eprintln!("lfsn verify: {} ({})", report.device, report.driver);
        for c in &report.checks {
            eprintln!(
                "  {:4} {:8} {:36} {:>8} values, {:.4} identical, largest difference {:.3e}{}",
                if c.passed { "ok" } else { "FAIL" },
                c.family,
                c.case,
                c.values,
                c.identical,
                c.max_abs_diff,
                c.error
                    .as_ref()
                    .map(|e| format!(" ({e})"))
                    .unwrap_or_default()
            );
        }
        if let Some(f16) = &report.f16 {
            eprintln!("  f16 conversions: {f16}");
        }
        eprintln!(
            "  {} checks in {:.1} s",
            report.checks.len(),
            report.ms / 1e3
        );
    }
    if report.passed {
        Ok(())
    } else {
        Err(CliError::Mismatch(report.mismatch()))
    }
}
