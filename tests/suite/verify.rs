//! `lfsn verify`: the checks pass on this device, a perturbed kernel is caught and named, and
//! the command reports the same in JSON with its exit status.

use crate::common;

use std::process::Command;

use lfsn::verify::{verify, VerifyOptions};

#[test]
fn the_quick_checks_pass_on_this_device() {
    let gpu = common::gpu();
    let report = verify(
        &gpu.device,
        &VerifyOptions {
            quick: true,
            fault: None,
        },
    );
    assert!(report.passed, "{:#?}", report.failed);
    for family in [
        "raycast",
        "macrocells",
        "illumination",
        "layered",
        "rank",
        "network",
        "normalise",
        "training",
        "ssim",
    ] {
        assert!(
            report.checks.iter().any(|c| c.family == family),
            "no {family} check"
        );
    }
    assert!(report.checks.iter().all(|c| c.values > 0));
    gpu.finish();
}

#[test]
fn a_perturbed_kernel_is_caught_and_named() {
    let gpu = common::gpu();
    let report = verify(
        &gpu.device,
        &VerifyOptions {
            quick: true,
            fault: Some("rank".into()),
        },
    );
    assert!(!report.passed);
    assert!(!report.failed.is_empty());
    assert!(
        report.failed.iter().all(|f| f.starts_with("rank: ")),
        "only the perturbed family fails: {:?}",
        report.failed
    );
    gpu.finish();
}

#[test]
fn the_command_reports_and_fails_on_a_mismatch() {
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_lfsn"))
            .args(["verify", "--quick", "--json"])
            .args(extra)
            .env("LFSN_VALIDATION", "1")
            .output()
            .unwrap()
    };
    let ok = run(&[]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&ok.stdout).unwrap();
    assert_eq!(v["passed"], true);
    assert!(v["checks"].as_array().unwrap().len() >= 10);
    let bad = run(&["--inject-fault", "network"]);
    assert_eq!(bad.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(stderr.contains("network: "), "{stderr}");
}
