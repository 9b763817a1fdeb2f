//! The `lfsn` command's contracts: `info --json`, `render` writing a light field as the README says,
//! `--json` printing exactly one object, and clear errors with a non-zero exit for bad input.

use std::path::PathBuf;
use std::process::{Command, Output};

fn lfsn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfsn"))
        .args(args)
        .env("LFSN_VALIDATION", "1")
        .output()
        .expect("run lfsn")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn json(out: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(&text).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON object ({e}):\n{text}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

#[test]
fn info_json_reports_the_device() {
    let out = lfsn(&["info", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&out);
    for key in [
        "device",
        "driver",
        "api_version",
        "subgroup_size",
        "subgroup_operations",
        "shader_float16",
        "storage_buffer_16bit",
        "heaps",
        "max_storage_buffer_range",
        "max_compute_work_group_size",
        "max_compute_work_group_invocations",
        "timeline_semaphores",
        "kernels",
    ] {
        assert!(v.get(key).is_some(), "info --json lacks {key}: {v}");
    }
    assert!(v["subgroup_size"].as_u64().unwrap() >= 1);
    assert!(v["validation"].as_bool().unwrap());
    let plain = lfsn(&["info"]);
    assert!(plain.status.success());
    assert!(String::from_utf8_lossy(&plain.stdout).contains("subgroup"));
}

#[test]
fn render_writes_a_light_field() {
    let dir = tmp("render");
    let dump = dir.with_extension("safetensors");
    let out = lfsn(&[
        "render",
        "--volume",
        "phantom:head:32",
        "--size",
        "32",
        "--out",
        dir.to_str().unwrap(),
        "--dump",
        dump.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&out);
    assert_eq!(v["backend"], "vulkan");
    let t = &v["timings"];
    for key in [
        "macrocell_build_ms",
        "classify_ms",
        "raycast_ms",
        "ms_per_view",
        "ms_per_lightfield",
    ] {
        assert!(
            t[key].as_f64().is_some_and(|x| x >= 0.0),
            "timings lack {key}: {t}"
        );
    }
    // One chunk: 4 bytes per voxel (the voxel and its +x neighbour), no padding; per macro cell
    // of 8^3 voxels its range (8 bytes) and empty flag (4), and the occupied box (24).
    let m = &v["device_memory"];
    let voxels = 32u64 * 32 * 32;
    assert_eq!(m["voxels"], voxels);
    assert_eq!(m["volume_bytes"], 4 * voxels, "{m}");
    let cell_bytes = 4u64 * 4 * 4 * 12 + 24;
    assert_eq!(m["macro_cell_bytes"], cell_bytes, "{m}");
    let per_voxel = m["bytes_per_voxel"].as_f64().unwrap();
    assert!((per_voxel - (4 * voxels + cell_bytes) as f64 / voxels as f64).abs() < 1e-12);
    for r in 0..6 {
        for c in 0..6 {
            let p = dir.join(format!("view_{r:02}_{c:02}.png"));
            let img = image::open(&p)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
                .to_rgba8();
            assert_eq!(img.dimensions(), (32, 32));
        }
    }
    let mosaic = image::open(dir.join("mosaic.png")).unwrap().to_rgba8();
    assert_eq!(mosaic.dimensions(), (192, 192));
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("lightfield.json")).unwrap()).unwrap();
    assert_eq!(meta["rig"]["width"], 32);
    let bytes = std::fs::read(&dump).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let views = st.tensor("views").unwrap();
    assert_eq!(views.shape(), &[36, 32, 32, 4]);
    assert_eq!(views.dtype(), safetensors::Dtype::F32);
}

#[test]
fn corners_on_the_reference_backend() {
    let dir = tmp("corners");
    let out = lfsn(&[
        "render",
        "--volume",
        "phantom:torso:32",
        "--size",
        "16",
        "--views",
        "corners",
        "--backend",
        "reference",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(json(&out)["backend"], "reference");
    let pngs: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("view_"))
        .collect();
    assert_eq!(pngs.len(), 4);
    for name in [
        "view_00_00.png",
        "view_00_05.png",
        "view_05_00.png",
        "view_05_05.png",
    ] {
        assert!(dir.join(name).exists(), "{name} missing");
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["render", "--volume", "/nonexistent/brain.nii.gz"],
            "no such file",
        ),
        (&["render", "--volume", "phantom:elbow"], "unknown phantom"),
        (
            &["render", "--volume", "phantom:head:16", "--step", "0"],
            "step",
        ),
        (
            &["render", "--volume", "phantom:head:16", "--ert", "1.5"],
            "early-termination",
        ),
        (
            &["render", "--volume", "phantom:head:16", "--tf", "rainbow"],
            "rainbow",
        ),
        (
            &["render", "--volume", "phantom:head:16", "--window", "5,1"],
            "window",
        ),
        (
            &["render", "--volume", "phantom:head:16", "--size", "0"],
            "size",
        ),
        (
            &["render", "--volume", "phantom:head:16", "--fov", "200"],
            "field of view",
        ),
        (
            &["render", "--volume", "phantom:head:16", "--views", "some"],
            "some",
        ),
    ];
    for (args, needle) in cases {
        let out = lfsn(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            err.contains(needle),
            "{args:?}: stderr lacks {needle:?}:\n{err}"
        );
        assert!(!err.contains("panicked"), "{args:?} panicked:\n{err}");
    }
}

#[test]
fn a_bad_run_leaves_a_good_light_field_in_place() {
    let dir = tmp("keep");
    let ok = lfsn(&[
        "render",
        "--volume",
        "phantom:head:16",
        "--size",
        "16",
        "--views",
        "corners",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(ok.status.success());
    let before = std::fs::read(dir.join("view_00_00.png")).unwrap();
    let bad = lfsn(&[
        "render",
        "--volume",
        "phantom:head:16",
        "--size",
        "16",
        "--step",
        "-1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert_eq!(std::fs::read(dir.join("view_00_00.png")).unwrap(), before);
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".tmp")));
}

#[test]
fn rank_writes_ranked_volume_images() {
    let dir = tmp("rank");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("rvi.safetensors");
    let png = dir.join("png");
    let run = lfsn(&[
        "rank",
        "--volume",
        "phantom:head:32",
        "--order",
        "entropy",
        "--count",
        "8",
        "--size",
        "24",
        "--out",
        out.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let v = json(&run);
    assert!(v["timings"]["compute_ms"].as_f64().is_some());
    let bytes = std::fs::read(&out).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    assert_eq!(st.tensor("rvi").unwrap().shape(), &[8, 24, 24]);
    assert_eq!(std::fs::read_dir(&png).unwrap().count(), 8);
    let exact = lfsn(&[
        "rank",
        "--volume",
        "phantom:head:32",
        "--exact",
        "--lambda",
        "0.01",
        "--count",
        "4",
        "--size",
        "8",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(exact.status.success());
    let v = json(&exact);
    assert!(v["solver"]
        .as_array()
        .unwrap()
        .iter()
        .all(|s| s["converged"] == true && s["duality_gap"].as_f64().unwrap() >= 0.0));
    let bad = lfsn(&[
        "rank",
        "--volume",
        "phantom:head:32",
        "--count",
        "33",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("33 sub-volumes"));
}

/// The README's settings table lists every setting the one parser knows, and `lfsn info --json`
/// prints the settings in force.
#[test]
fn every_setting_is_documented_and_reported() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    for s in lfsn::settings::SETTINGS {
        assert!(
            readme.contains(&format!("| `{}` |", s.name)),
            "README.md's settings table lacks {}",
            s.name
        );
    }
    let out = Command::new(env!("CARGO_BIN_EXE_lfsn"))
        .args(["info", "--json", "--model", "direct", "--size", "64"])
        .env("LFSN_VALIDATION", "1")
        .env("LFSN_WINOGRAD", "off")
        .env("LFSN_CONV_LOCAL", "99,1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["settings"]["validation"], "required");
    assert_eq!(v["tuning"]["winograd_min_tiles"], serde_json::Value::Null);
    // The plan of a network: with Winograd off, its 20 convolutions all direct.
    let convs = v["plan"]["convolutions"].as_array().unwrap();
    assert_eq!(convs.len(), 20);
    assert!(convs.iter().all(|c| c["algo"] == "direct"), "{convs:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("LFSN_CONV_LOCAL=\"99,1\" is not"),
        "a bad value is said: {stderr}"
    );
}
