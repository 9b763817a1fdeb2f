//! `lfsn train` end to end on a tiny data set: outputs (f16 weights with the normalisation, a
//! checkpoint, the curve as CSV and PNG), resuming after a SIGKILL mid-epoch gives the same
//! weights as an uninterrupted run, and bad settings are refused with a clear message.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-train-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn lfsn(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lfsn"));
    c.args(args).env("LFSN_VALIDATION", "1");
    c
}

fn run(args: &[&str]) -> Output {
    lfsn(args).output().unwrap()
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// 10 light fields of 16 x 16 (8 train, 2 test).
fn dataset(d: &Path) -> PathBuf {
    phantom_light_fields(d, "10", "0")
}

/// `count` phantom light fields of 16 x 16 from `seed`, in d/data.
fn phantom_light_fields(d: &Path, count: &str, seed: &str) -> PathBuf {
    let data = d.join("data");
    ok(&run(&[
        "dataset",
        "--scene",
        "phantom-head",
        "--count",
        count,
        "--size",
        "16",
        "--seed",
        seed,
        "--out",
        p(&data),
    ]));
    data
}

fn train_args<'a>(data: &'a Path, out: &'a Path, epochs: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--data",
        p(data),
        "--model",
        "direct",
        "--epochs",
        epochs,
        "--checkpoint-every",
        "1",
        "--out",
        p(out),
        "--batch",
        "2",
    ]
}

#[test]
fn trains_writes_its_outputs_and_resumes_after_a_kill() {
    let d = dir("resume");
    let data = dataset(&d);
    // Uninterrupted: 2 epochs.
    let straight = d.join("straight.safetensors");
    let mut args = train_args(&data, &straight, "2");
    args.push("--json");
    let o = run(&args);
    ok(&o);
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["steps"], 8);
    assert_eq!(report["curve"].as_array().unwrap().len(), 2);
    let csv = std::fs::read_to_string(d.join("straight.curve.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.starts_with("epoch,steps,train_l1,test_psnr_db"));
    let png = std::fs::read(d.join("straight.curve.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let w = lfsn::net::Weights::open(&straight).unwrap();
    assert_eq!(w.stored_as, lfsn::net::WeightType::F16);
    assert!(
        w.norm_std.iter().all(|s| *s > 0.0 && *s < 1.0),
        "{:?}",
        w.norm_std
    );
    // The shift is one deviation below the smallest value, and premultiplied views have a
    // black background (smallest value 0).
    for c in 0..4 {
        assert!(
            (w.norm_mean[c] + w.norm_std[c]).abs() < 1e-6,
            "shift {:?}, scale {:?}",
            w.norm_mean,
            w.norm_std
        );
    }

    // Interrupted: killed once a mid-epoch checkpoint exists, then resumed to 2 epochs.
    let resumed = d.join("resumed.safetensors");
    let ckpt = d.join("resumed.ckpt.safetensors");
    let mut child = lfsn(&train_args(&data, &resumed, "2"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !ckpt.exists() && start.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(ckpt.exists(), "no checkpoint written within 120 s");
    // Without --resume the old checkpoint is not overwritten.
    let o = run(&train_args(&data, &resumed, "2"));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));
    // The run keeps the warm-up it started with (the default); another one is refused.
    let mut args = train_args(&data, &resumed, "2");
    args.extend(["--resume", "--warmup", "7"]);
    let o = run(&args);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("warm-up 200"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut args = train_args(&data, &resumed, "2");
    args.push("--resume");
    ok(&run(&args));
    // (The files' headers order their metadata as they like: compare what they hold.)
    let (a, b) = (
        lfsn::net::Weights::open(&straight).unwrap(),
        lfsn::net::Weights::open(&resumed).unwrap(),
    );
    assert!(
        a == b,
        "the resumed run's weights differ from the uninterrupted run's"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_settings_are_refused_with_a_message() {
    let d = dir("errors");
    let data = dataset(&d);
    let out = d.join("w.safetensors");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--size", "32"], "holds 16x16"),
        (vec!["--batch", "0"], "at least 1"),
        (vec!["--lr=-1"], "--lr"),
        (vec!["--resume"], "no checkpoint"),
    ];
    for (extra, message) in cases {
        let mut args = train_args(&data, &out, "1");
        if extra[0] == "--batch" {
            args.truncate(args.len() - 2);
        }
        args.extend(extra.iter().copied());
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?} succeeded");
        assert!(err.contains(message), "{extra:?}: {err}");
    }
    let missing = d.join("nothing");
    let o = run(&train_args(&missing, &out, "1"));
    assert!(String::from_utf8_lossy(&o.stderr).contains("dataset.json"));
    let o = run(&[
        "train",
        "--data",
        p(&data),
        "--model",
        "big",
        "--out",
        p(&out),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("big"));
    assert!(!out.exists(), "a refused run wrote weights");
    let _ = std::fs::remove_dir_all(&d);
}

/// The learning-rate warm-up keeps the last convolution's output channels alive: on 32 phantom
/// light fields at 16 x 16, 64 updates leave fewer of them dead (never active over the test
/// split, `lfsn eval`) with 30 updates of warm-up than without (9 against 18 here).
#[test]
fn warm_up_leaves_fewer_dead_output_channels() {
    let d = dir("warmup");
    let data = phantom_light_fields(&d, "40", "3");
    let mut dead = Vec::new();
    for warmup in ["0", "30"] {
        let out = d.join(format!("w{warmup}.safetensors"));
        ok(&run(&[
            "train",
            "--data",
            p(&data),
            "--model",
            "direct",
            "--epochs",
            "8",
            "--batch",
            "4",
            "--seed",
            "1",
            "--warmup",
            warmup,
            "--eval-fields",
            "1",
            "--out",
            p(&out),
        ]));
        let o = run(&[
            "eval",
            "--weights",
            p(&out),
            "--data",
            p(&data),
            "--out",
            p(&d.join("eval")),
            "--json",
        ]);
        ok(&o);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["activity_light_fields"], 8);
        dead.push(v["dead_output_channels"][0]["count"].as_u64().unwrap());
    }
    assert!(
        dead[1] < dead[0],
        "dead output channels without / with warm-up: {dead:?}"
    );
    let _ = std::fs::remove_dir_all(&d);
}
