//! Writes are atomic: runs killed (SIGKILL) at many points in time, from early to after the
//! writes began, never leave a half-written file in place of a good one. Every light-field file
//! and the weights file must afterwards read back whole (the old version or the new one).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-atomic-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn lfsn(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lfsn"));
    c.args(args);
    c
}

/// Runs the command to completion and returns how long it took.
fn timed(mut c: Command) -> Duration {
    let t = Instant::now();
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    t.elapsed()
}

/// Starts the command and kills it after `after`.
fn killed(mut c: Command, after: Duration) {
    let mut child = c
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    let _ = child.kill();
    let _ = child.wait();
}

fn check_light_field(dir: &Path, size: u32) {
    let mut pngs = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if name.starts_with('.') {
            continue; // a temporary of a killed run: never read as output
        }
        if name.ends_with(".png") {
            let img = image::open(&p).unwrap_or_else(|e| panic!("{name} is damaged: {e}"));
            let expect = if name == "mosaic.png" { size * 6 } else { size };
            assert_eq!(img.width(), expect, "{name}");
            pngs += 1;
        } else if name == "lightfield.json" {
            let text = std::fs::read_to_string(&p).unwrap();
            serde_json::from_str::<serde_json::Value>(&text)
                .unwrap_or_else(|e| panic!("lightfield.json is damaged: {e}"));
        }
    }
    assert_eq!(pngs, 37, "views or mosaic missing");
}

#[test]
fn killed_renders_leave_whole_files() {
    let out = dir("render");
    let o = out.to_str().unwrap();
    let args = |az: &str| {
        vec![
            "render",
            "--volume",
            "phantom:head:48",
            "--size",
            "96",
            "--views",
            "all",
            "--backend",
            "reference",
            "--azimuth",
            az,
            "--out",
            o,
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>()
    };
    let full = timed(lfsn(
        &args("0").iter().map(String::as_str).collect::<Vec<_>>(),
    ));
    check_light_field(&out, 96);
    for k in 1..=12 {
        let after = full.mul_f64(k as f64 / 10.0);
        let az = format!("{}", 10 * k);
        killed(
            lfsn(&args(&az).iter().map(String::as_str).collect::<Vec<_>>()),
            after,
        );
        check_light_field(&out, 96);
    }
}

#[test]
fn killed_weight_writes_leave_the_old_or_the_new_file() {
    let d = dir("weights");
    let w = d.join("w.safetensors");
    let ws = w.to_str().unwrap();
    let write = |seed: &str| {
        lfsn(&[
            "init-weights",
            "--model",
            "orvi",
            "--seed",
            seed,
            "--out",
            ws,
        ])
    };
    let full = timed(write("1"));
    let tensors = |seed: u64| lfsn::net::Weights::he_init(lfsn::net::Model::Orvi, 16, seed).tensors;
    for k in 1..=12u64 {
        let before = lfsn::net::Weights::open(&w).expect("whole weights").tensors;
        killed(write(&(k + 1).to_string()), full.mul_f64(k as f64 / 10.0));
        // The metadata's order may differ between writers: compare what the file holds.
        let after = lfsn::net::Weights::open(&w).expect("whole weights").tensors;
        assert!(
            after == before || after == tensors(k + 1),
            "kill {k}: the weights file is neither the old nor the new one"
        );
    }
}
