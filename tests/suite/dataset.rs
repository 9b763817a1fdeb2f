//! `lfsn dataset`: the paper's protocol (inspection planes shared by several light fields,
//! random rig placements, 36 views, ranked volume images of the clipped volume, 80/20 split),
//! determinism by seed, and resumption after an interruption without rewriting finished
//! shards.

use crate::common;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use lfsn::dataset::{read_shard, Manifest, LIGHT_FIELDS_PER_PLANE};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-dataset-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn dataset(out: &Path, count: usize, seed: u64) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lfsn"));
    c.args([
        "dataset",
        "--scene",
        "phantom-head",
        "--size",
        "16",
        "--json",
    ])
    .args([
        "--count",
        &count.to_string(),
        "--seed",
        &seed.to_string(),
        "--out",
    ])
    .arg(out)
    .env("LFSN_VALIDATION", "1");
    c
}

fn ok(o: Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn manifest(out: &Path) -> Manifest {
    serde_json::from_str(&std::fs::read_to_string(out.join("dataset.json")).unwrap()).unwrap()
}

fn shards(out: &Path) -> Vec<lfsn::dataset::Shard> {
    manifest(out)
        .shards
        .iter()
        .map(|s| read_shard(&out.join(s)).unwrap())
        .collect()
}

#[test]
fn protocol_split_and_determinism() {
    let a = dir("a");
    ok(dataset(&a, 10, 5).output().unwrap());
    let m = manifest(&a);
    assert_eq!(
        (m.count, m.train, m.shards.len(), m.rvi_count),
        (10, 8, 2, 16)
    );
    let sh = shards(&a);
    let placements: Vec<_> = sh.iter().flat_map(|s| s.placements.clone()).collect();
    assert_eq!(placements.len(), 10);
    for (i, p) in placements.iter().enumerate() {
        assert_eq!(p.index, i);
        assert_eq!(p.train, i < 8, "light field {i}");
        // Light fields share their plane in groups.
        let first = &placements[i / LIGHT_FIELDS_PER_PLANE * LIGHT_FIELDS_PER_PLANE];
        assert_eq!(p.clip, first.clip);
    }
    assert!(placements
        .windows(2)
        .all(|w| w[0].azimuth_deg != w[1].azimuth_deg));
    assert!(sh[0].views.iter().any(|v| *v > 0.0), "nothing rendered");
    for rvi in [&sh[0].rvi_axis, &sh[0].rvi_entropy] {
        assert_eq!(rvi.len(), 8 * 16 * 16 * 16);
        assert!(rvi.iter().all(|v| (-1.0..=1.0).contains(v)));
    }
    // Both orders are stored, and they are other images (LFSN-ORVI and LFSN-ERVI train on
    // their own).
    assert_ne!(sh[0].rvi_axis, sh[0].rvi_entropy);
    // The same seed gives the same data; another seed other data.
    let b = dir("b");
    ok(dataset(&b, 10, 5).output().unwrap());
    for (x, y) in shards(&a).iter().zip(shards(&b).iter()) {
        assert_eq!(x.placements, y.placements);
        assert!(x.views == y.views && x.rvi_axis == y.rvi_axis && x.rvi_entropy == y.rvi_entropy);
    }
    let c = dir("c");
    ok(dataset(&c, 10, 6).output().unwrap());
    assert_ne!(shards(&a)[0].placements, shards(&c)[0].placements);
}

#[test]
fn an_interrupted_run_resumes_without_rewriting_finished_shards() {
    let full = dir("full");
    let t = std::time::Instant::now();
    ok(dataset(&full, 40, 9).output().unwrap());
    let took = t.elapsed();
    let part = dir("part");
    let mut child = dataset(&part, 40, 9)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(took.mul_f64(0.6).max(Duration::from_millis(200)));
    let _ = child.kill();
    let _ = child.wait();
    let finished: Vec<(PathBuf, std::time::SystemTime)> = std::fs::read_dir(&part)
        .map(|r| {
            r.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
                .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
                .map(|p| {
                    let m = std::fs::metadata(&p).unwrap().modified().unwrap();
                    (p, m)
                })
                .collect()
        })
        .unwrap_or_default();
    // A damaged shard is regenerated, not trusted.
    std::fs::create_dir_all(&part).unwrap();
    let damaged = part.join("shard_00004.safetensors");
    std::fs::write(&damaged, b"half a shard").unwrap();
    std::thread::sleep(Duration::from_millis(20));
    ok(dataset(&part, 40, 9).output().unwrap());
    for (p, m) in &finished {
        if *p != damaged {
            assert_eq!(
                std::fs::metadata(p).unwrap().modified().unwrap(),
                *m,
                "{} was rewritten",
                p.display()
            );
        }
    }
    for (x, y) in shards(&full).iter().zip(shards(&part).iter()) {
        assert_eq!(x.placements, y.placements);
        assert!(
            x.views == y.views && x.rvi_axis == y.rvi_axis && x.rvi_entropy == y.rvi_entropy,
            "resumed data differ"
        );
    }
}

/// A shard of the older format (one tensor `rvi`, in the scene's order) is refused by name, and
/// a rerun keeps its views (zeroed here, so re-rendered ones would show) and adds both orders'
/// images.
#[test]
fn an_older_shard_keeps_its_views_and_gains_both_orders() {
    let d = dir("old");
    ok(dataset(&d, 8, 3).output().unwrap());
    let path = d.join("shard_00000.safetensors");
    let new = read_shard(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let keep = |name: &str| {
        let t = file.tensor(name).unwrap();
        (t.dtype(), t.shape().to_vec(), t.data().to_vec())
    };
    let (mut views, rvi) = (keep("views"), keep("rvi_axis"));
    views.2.fill(0);
    let old = safetensors::tensor::serialize(
        [
            (
                "views",
                safetensors::tensor::TensorView::new(views.0, views.1, &views.2).unwrap(),
            ),
            (
                "rvi",
                safetensors::tensor::TensorView::new(rvi.0, rvi.1, &rvi.2).unwrap(),
            ),
        ],
        header.metadata(),
    )
    .unwrap();
    std::fs::write(&path, old).unwrap();
    let e = read_shard(&path).unwrap_err().to_string();
    assert!(e.contains("rvi_axis") && e.contains("older format"), "{e}");
    ok(dataset(&d, 8, 3).output().unwrap());
    let upgraded = read_shard(&path).unwrap();
    assert_eq!(upgraded.placements, new.placements);
    assert!(
        upgraded.views.iter().all(|v| *v == 0.0),
        "the views were not kept"
    );
    assert!(new.views.iter().any(|v| *v != 0.0));
    assert!(upgraded.rvi_axis == new.rvi_axis && upgraded.rvi_entropy == new.rvi_entropy);
}

#[test]
fn bad_dataset_arguments_are_errors() {
    let d = dir("bad");
    for (args, needle) in [
        (vec!["--size", "24", "--count", "2"], "multiple of 16"),
        (vec!["--size", "16", "--count", "0"], "at least 1"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_lfsn"))
            .args(["dataset", "--scene", "phantom-head", "--out"])
            .arg(&d)
            .args(&args)
            .output()
            .unwrap();
        assert!(!o.status.success());
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(needle),
            "{args:?}"
        );
    }
    let o = Command::new(env!("CARGO_BIN_EXE_lfsn"))
        .args([
            "dataset",
            "--scene",
            "/no/scene.toml",
            "--count",
            "1",
            "--out",
        ])
        .arg(&d)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("/no/scene.toml"));
}

/// Every inspection plane keeps at least MIN_KEPT of what the transfer function shows (the MNI
/// data sets' planes 62, 218 and 248 once clipped away the whole head: all-black light fields,
/// which bilinear blending reproduces exactly); a plane whose first draw kept enough is the one
/// it was before the check.
#[test]
fn every_inspection_plane_leaves_something_to_inspect() {
    for name in ["mni-head", "phantom-head"] {
        let scene = lfsn::scene::Scene::open(name, &common::data_dir()).unwrap();
        let volume = scene.load_volume().unwrap();
        let content = lfsn::dataset::Content::of(&volume, &scene.tf);
        let mut whole = 0;
        for g in 0..250 {
            let Some((n, offset)) = lfsn::dataset::inspection_plane(0, g, &content) else {
                whole += 1;
                continue;
            };
            let kept = content.kept_fraction(n, offset);
            assert!(
                kept >= lfsn::dataset::MIN_KEPT,
                "{name}: plane {g} keeps {kept}"
            );
            let p = lfsn::dataset::placement(0, g * LIGHT_FIELDS_PER_PLANE, 1000, &content, 1.0);
            assert_eq!(p.clip, Some((n, offset)));
        }
        assert!(
            (30..=70).contains(&whole),
            "{name}: {whole} of 250 see the whole volume"
        );
    }
    // Light fields 992-999 of the MNI data sets (seed 0) before the check: plane 248 kept
    // nothing and is drawn again, plane 249 kept part of the head and stays.
    let scene = lfsn::scene::Scene::open("mni-head", &common::data_dir()).unwrap();
    let content = lfsn::dataset::Content::of(&scene.load_volume().unwrap(), &scene.tf);
    let empty = ([0.736_697_7, -0.475_323_17, -0.480_982_54], -78.718_704);
    assert_eq!(content.kept_fraction(empty.0, empty.1), 0.0);
    assert_ne!(
        lfsn::dataset::inspection_plane(0, 248, &content),
        Some(empty)
    );
    assert_eq!(
        lfsn::dataset::inspection_plane(0, 249, &content),
        Some(([1.0, 0.0, 0.0], 31.970_655))
    );
}
