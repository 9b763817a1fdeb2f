//! The accuracy/time trade-off: the Pareto front, resampling, and `lfsn tradeoff` / `lfsn demo`
//! end to end.

use crate::common;

use std::path::PathBuf;
use std::process::{Command, Output};

use lfsn::tradeoff::{mark_pareto, resample, Point};

fn point(ms: f64, psnr: f64) -> Point {
    Point {
        method: "m".into(),
        size: 16,
        step_voxels: 0.5,
        early_termination: 0.99,
        skip: true,
        precision: None,
        ms_per_light_field: ms,
        psnr_db: psnr,
        ssim: 0.5,
        bound: None,
        rerendered_views: 0.0,
        rerendered_tiles: 0.0,
        pareto: false,
    }
}

#[test]
fn the_front_holds_exactly_the_points_nothing_beats() {
    let mut pts = vec![
        point(10.0, 20.0),
        point(20.0, 30.0),
        point(15.0, 19.0),
        point(20.0, 25.0),
        point(5.0, 20.0),
    ];
    mark_pareto(&mut pts);
    let front: Vec<bool> = pts.iter().map(|p| p.pareto).collect();
    // (10, 20) loses to (5, 20); (15, 19) to both; (20, 25) to (20, 30).
    assert_eq!(front, [false, true, false, false, true]);
}

#[test]
fn resampling_keeps_corners_and_interpolates_between() {
    let img: Vec<[f32; 4]> = (0..4).map(|i| [i as f32; 4]).collect(); // 2 x 2: 0 1 / 2 3
    let up = resample(&img, 2, 3);
    assert_eq!(up[0], [0.0; 4]);
    assert_eq!(up[2], [1.0; 4]);
    assert_eq!(up[8], [3.0; 4]);
    assert_eq!(up[4], [1.5; 4]);
    assert_eq!(resample(&img, 2, 2), img);
}

fn dir(name: &str) -> PathBuf {
    common::scratch_dir("tradeoff", name)
}

fn lfsn(args: &[&str]) -> Output {
    common::lfsn_output(args)
}

fn json(o: &Output) -> serde_json::Value {
    common::json_of(o)
}

#[test]
fn tradeoff_sweeps_scores_and_plots() {
    let d = dir("sweep");
    let w = d.join("he.safetensors");
    json(&lfsn(&[
        "init-weights",
        "--model",
        "direct",
        "--seed",
        "2",
        "--out",
        w.to_str().unwrap(),
        "--json",
    ]));
    let out = d.join("out");
    let v = json(&lfsn(&[
        "tradeoff",
        "--scene",
        "phantom-head",
        "--weights",
        w.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--sizes",
        "32,16",
        "--steps",
        "0.5,2",
        "--terminations",
        "0.99",
        "--precisions",
        "f32",
        "--placements",
        "1",
        "--layer-refine-floor",
        "0.003921569,off",
        "--json",
    ]));
    let pts = v["points"].as_array().unwrap();
    // Per size: ray cast, bilinear, the network, layers 4 and 8 (the default) from the corners
    // and from the centre camera, layers 4 refined at 0.5 with the floor and without; at 32 the
    // bound (40 dB, the default) at probe blocks 4 and 8 for bilinear, the network, layers 4
    // and layers 4 refined at 0.5 with the floor; then step 2 and skipping off at 32.
    assert_eq!(pts.len(), 28, "{pts:?}");
    let find = |method: &str, size: u64, step: f64, skip: bool| {
        pts.iter()
            .find(|p| {
                p["method"] == method
                    && p["size"] == size
                    && p["step_voxels"] == step
                    && p["skip"] == skip
            })
            .unwrap_or_else(|| panic!("no {method} {size} {step} {skip}"))
    };
    let psnr = |p: &serde_json::Value| p["psnr_db"].as_f64().unwrap();
    let fine = find("ray cast 36", 32, 0.5, true);
    assert!(
        psnr(fine) > psnr(find("ray cast 36", 32, 2.0, true)),
        "a finer step is closer to the truth"
    );
    assert!(psnr(fine) > psnr(find("bilinear", 32, 0.5, true)));
    let layers = find("layers 8", 32, 0.5, true);
    assert!(
        psnr(layers) > psnr(find("bilinear", 32, 0.5, true)) + 3.0,
        "layered synthesis ({} dB) should beat bilinear blending",
        psnr(layers)
    );
    let centre = find("layers 8 centre", 32, 0.5, true);
    assert!(
        psnr(centre) > psnr(find("bilinear", 32, 0.5, true)) + 3.0,
        "layered synthesis from the centre camera ({} dB) should beat bilinear blending",
        psnr(centre)
    );
    let refined = find("layers 4 refined 0.5", 32, 0.5, true);
    let no_floor = find("layers 4 refined 0.5, no floor", 32, 0.5, true);
    assert!(
        psnr(no_floor) > psnr(find("layers 4", 32, 0.5, true)),
        "refined layers ({} dB) should beat the layers alone",
        psnr(no_floor)
    );
    assert!(
        psnr(refined) > psnr(no_floor),
        "the refinement's floor ({} dB) should beat the refinement without it ({} dB)",
        psnr(refined),
        psnr(no_floor)
    );
    let bounded = pts
        .iter()
        .find(|p| {
            p["method"]
                .as_str()
                .unwrap_or("")
                .starts_with("layers 4 refined 0.5 + ")
        })
        .unwrap_or_else(|| panic!("no bounded refined point: {pts:?}"));
    // The truth is ray cast at a finer step than the points: held to 40 dB against the ray
    // caster at its own step, the refined views score as ray casting them does (measured:
    // 36.85 against 36.86 dB).
    assert!(
        psnr(bounded) >= psnr(fine) - 0.1,
        "{bounded} against ray casting's {} dB",
        psnr(fine)
    );
    assert!(
        psnr(fine) > psnr(find("ray cast 36", 16, 0.5, true)),
        "a smaller image loses detail"
    );
    // A bound lifts every method to its floor's neighbourhood, and costs time.
    for (method, bounded) in [
        ("bilinear", "bilinear + bound 40dB 1/16"),
        ("layers 4", "layers 4 + bound 40dB 1/64"),
        ("he", "he + bound 40dB 1/16"),
    ] {
        let (plain, b) = (find(method, 32, 0.5, true), find(bounded, 32, 0.5, true));
        assert!(psnr(b) > psnr(plain), "{bounded}: {b}");
        assert!(
            b["rerendered_views"].as_f64().unwrap() + b["rerendered_tiles"].as_f64().unwrap() > 0.0,
            "{bounded}: nothing ray cast"
        );
        assert_eq!(b["bound"]["bound"]["min_psnr_db"], 40.0);
    }
    // Skipping is exact: the same image.
    assert_eq!(psnr(fine), psnr(find("ray cast 36", 32, 0.5, false)));
    assert!(pts.iter().any(|p| p["pareto"] == true));
    for f in ["tradeoff.csv", "tradeoff.md", "tradeoff.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert_eq!(
        &std::fs::read(out.join("tradeoff.png")).unwrap()[1..4],
        b"PNG"
    );
    let o = lfsn(&[
        "tradeoff",
        "--scene",
        "phantom-head",
        "--out",
        out.to_str().unwrap(),
        "--sizes",
        "24",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("multiples of 16"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn demo_writes_its_pictures_and_summary() {
    let d = dir("demo");
    let out = d.join("demo-out");
    let v = json(&lfsn(&["demo", "--out", out.to_str().unwrap(), "--json"]));
    assert_eq!(v["backend"], "vulkan");
    for key in ["ray_cast_36", "ray_cast_4_corners", "synthesis"] {
        assert!(v["ms"][key].as_f64().unwrap() > 0.0, "{key}");
    }
    // The shipped model is trained: He-initialised weights score under 2 dB here.
    assert!(v["synthesis"]["psnr_db"].as_f64().unwrap() > 8.0, "{v}");
    assert!(
        v["bilinear_blending"]["psnr_db"].as_f64().unwrap() > 8.0,
        "{v}"
    );
    assert!(v["speedup_over_ray_casting"].as_f64().unwrap() > 0.0);
    // Layered synthesis beats the network and bilinear blending on the demo's scene.
    let layers = v["layers"]["psnr_db"].as_f64().unwrap();
    assert!(
        layers > v["synthesis"]["psnr_db"].as_f64().unwrap()
            && layers > v["bilinear_blending"]["psnr_db"].as_f64().unwrap(),
        "{v}"
    );
    assert!(v["layers"]["ms"].as_f64().unwrap() > 0.0, "{v}");
    // Refined, the layers come closer to ray casting, and the summary says at what cost.
    let refined = &v["layers_refined"];
    assert!(refined["psnr_db"].as_f64().unwrap() > layers, "{v}");
    assert!(refined["ms"].as_f64().unwrap() > 0.0, "{v}");
    // Held to 40 dB at their probes, both come closer to ray casting, and say what it cost.
    for m in ["network", "layers"] {
        let b = &v["bound"][m];
        let before = if m == "layers" {
            layers
        } else {
            v["synthesis"]["psnr_db"].as_f64().unwrap()
        };
        assert!(b["psnr_db"].as_f64().unwrap() > before, "{m}: {b}");
        assert!(b["ms"]["total_ms"].as_f64().unwrap() > 0.0, "{m}: {b}");
        assert!(
            b["rerendered_views"].as_u64().unwrap() + b["rerendered_tiles"].as_u64().unwrap() > 0
        );
    }
    for f in [
        "mosaic.png",
        "raycast_mosaic.png",
        "layers_mosaic.png",
        "layers/view_02_03.png",
        "layers-bounded/view_02_03.png",
        "error.png",
        "tradeoff.png",
        "summary.json",
        "lightfield/view_02_03.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn demo_falls_back_to_the_reference_backends_without_a_driver() {
    let d = dir("demo-fallback");
    let out = d.join("demo-out");
    let o = Command::new(env!("CARGO_BIN_EXE_lfsn"))
        .args(["demo", "--out", out.to_str().unwrap(), "--json"])
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .output()
        .unwrap();
    let v = json(&o);
    assert_eq!(v["backend"], "reference");
    assert!(String::from_utf8_lossy(&o.stderr).contains("no Vulkan device"));
    assert!(v["synthesis"]["psnr_db"].as_f64().unwrap() > 8.0, "{v}");
    assert!(out.join("error.png").is_file());
    let _ = std::fs::remove_dir_all(&d);
}
