//! SSIM, PSNR and MSE on known cases, the bilinear baseline, and `lfsn eval` on a small data
//! set.

use crate::common;

use std::process::Command;

use lfsn::eval::{bilinear_view, mse, psnr, ssim};

fn image(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Vec<[f32; 4]> {
    (0..w * h)
        .map(|i| {
            let v = f(i % w, i / w);
            [v, v * 0.5, 1.0 - v, 1.0]
        })
        .collect()
}

#[test]
fn metrics_on_known_cases() {
    let (w, h) = (32, 24);
    let a = image(w, h, |x, y| ((x * 7 + y * 13) % 17) as f32 / 17.0);
    assert_eq!(ssim(&a, &a, w, h), Some(1.0));
    assert_eq!(mse(&a, &a), 0.0);
    assert!(psnr(&a, &a).is_infinite());
    // An offset of 10/255 on every colour channel: MSE 100, PSNR 10 log10(255^2 / 100).
    let b: Vec<[f32; 4]> = a
        .iter()
        .map(|p| {
            [
                p[0] + 10.0 / 255.0,
                p[1] + 10.0 / 255.0,
                p[2] + 10.0 / 255.0,
                p[3],
            ]
        })
        .collect();
    assert!((mse(&a, &b) - 100.0).abs() < 1e-3, "{}", mse(&a, &b));
    assert!((psnr(&a, &b) - 28.1308).abs() < 1e-3, "{}", psnr(&a, &b));
    // Constant images: SSIM reduces to the luminance term (2 mx my + C1) / (mx^2 + my^2 + C1).
    let c = image(w, h, |_, _| 0.5);
    let d = image(w, h, |_, _| 0.25);
    let (c1, lum) = ((0.01f64 * 255.0).powi(2), |x: f64, y: f64, c1: f64| {
        (2.0 * x * y + c1) / (x * x + y * y + c1)
    });
    let channels = [(0.5, 0.25), (0.25, 0.125), (0.5, 0.75)];
    let expect = channels
        .iter()
        .map(|(x, y)| lum(x * 255.0, y * 255.0, c1))
        .sum::<f64>()
        / 3.0;
    assert!((ssim(&c, &d, w, h).unwrap() - expect).abs() < 1e-9);
    // More noise, lower SSIM; symmetric.
    let noisy = |amp: f32| -> Vec<[f32; 4]> {
        a.iter()
            .enumerate()
            .map(|(i, p)| {
                let n = (((i * 2654435761) % 1000) as f32 / 1000.0 - 0.5) * amp;
                [p[0] + n, p[1] + n, p[2] + n, p[3]]
            })
            .collect()
    };
    let (s1, s2) = (
        ssim(&a, &noisy(0.05), w, h).unwrap(),
        ssim(&a, &noisy(0.3), w, h).unwrap(),
    );
    assert!(1.0 > s1 && s1 > s2, "{s1} {s2}");
    assert!((ssim(&noisy(0.3), &a, w, h).unwrap() - s2).abs() < 1e-12);
    assert!(
        ssim(&a[..100], &a[..100], 10, 10).is_none(),
        "below the window"
    );
}

#[test]
fn bilinear_blending_by_grid_position() {
    let corners: Vec<Vec<[f32; 4]>> = (0..4)
        .map(|k| vec![[k as f32 * 0.25, 0.0, 0.0, 1.0]; 4])
        .collect();
    let c = [
        &corners[0][..],
        &corners[1][..],
        &corners[2][..],
        &corners[3][..],
    ];
    assert_eq!(bilinear_view(c, 0)[0], corners[0][0]);
    assert_eq!(bilinear_view(c, 5)[0], corners[1][0]);
    assert_eq!(bilinear_view(c, 30)[0], corners[2][0]);
    assert_eq!(bilinear_view(c, 35)[0], corners[3][0]);
    // Row 0, column 2: 3/5 of corner 0 and 2/5 of corner 1.
    assert!((bilinear_view(c, 2)[0][0] - 0.4 * 0.25).abs() < 1e-6);
}

#[test]
fn eval_reports_network_and_baseline() {
    let d = std::env::temp_dir().join(format!("lfsn-eval-{}", std::process::id()));
    let data = d.join("data");
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_lfsn"))
            .args(args)
            .env("LFSN_VALIDATION", "1")
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).to_string(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let (ok, _, err) = run(&[
        "dataset",
        "--scene",
        "phantom-head",
        "--count",
        "5",
        "--size",
        "16",
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let w = d.join("w.safetensors");
    let (ok, _, err) = run(&[
        "init-weights",
        "--model",
        "direct",
        "--out",
        w.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // `eval` of `weights` on the data set, with `extra` arguments.
    let eval = |weights: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--weights",
            weights.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    let out = d.join("eval");
    let (ok, stdout, err) = eval(
        &w,
        &[
            "--precision",
            "f32",
            "--layers",
            "4,1",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ],
    );
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["test_light_fields"], 1);
    assert_eq!(v["per_view"].as_array().unwrap().len(), 32);
    // Layered synthesis, re-rendered from the data set's scene at the light field's placement.
    let psnr = |k: &str| v[k]["psnr_db"].as_f64().unwrap();
    assert!(psnr("layers") > psnr("bilinear"), "{v}");
    assert!(v["per_view"][0]["layers"]["ssim"].as_f64().is_some(), "{v}");
    for k in ["network", "bilinear", "layers"] {
        let s = v[k]["ssim"].as_f64().unwrap();
        assert!((-1.0..=1.0).contains(&s), "{k} ssim {s}");
        assert!(v[k]["mse"].as_f64().unwrap() >= 0.0);
    }
    // Every layer count scored, the first also as "layers"; each method timed.
    let sweep = v["layers_by_count"].as_array().unwrap();
    assert_eq!(sweep.len(), 2, "{v}");
    assert_eq!(sweep[0]["settings"]["layers"], 4);
    assert_eq!(sweep[1]["settings"]["layers"], 1);
    assert_eq!(sweep[0]["psnr_db"], v["layers"]["psnr_db"]);
    assert_ne!(sweep[0]["psnr_db"], sweep[1]["psnr_db"], "{v}");
    for j in sweep.iter().chain([&v["network"], &v["bilinear"]]) {
        assert!(j["ms_per_light_field"].as_f64().unwrap() > 0.0, "{j}");
    }
    assert!(v["raycast_corners_ms_per_light_field"].as_f64().unwrap() > 0.0);
    // phantom-head has no global illumination: no illumination volume to compute.
    assert_eq!(
        v["illumination_ms_per_light_field"].as_f64(),
        Some(0.0),
        "{v}"
    );
    let (ok, _, err) = eval(&w, &["--layers", "4,0", "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("--layers 0"), "{err}");
    let (ok, _, err) = eval(
        &w,
        &["--layer-refine", "0.5", "--out", out.to_str().unwrap()],
    );
    assert!(!ok && err.contains("needs --layers"), "{err}");
    let (ok, _, err) = eval(
        &w,
        &[
            "--layers",
            "4",
            "--layer-refine",
            "0",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(!ok && err.contains("--layer-refine 0"), "{err}");
    assert!(out.join("per_view.csv").exists() && out.join("mae.png").exists());
    // The probes' calibration and the bound, per method.
    let cal = d.join("eval-cal");
    let (ok, stdout, err) = eval(
        &w,
        &[
            "--layers",
            "4",
            "--layer-refine",
            "0.5",
            "--probe-blocks",
            "4,8",
            "--max-error",
            "30dB",
            "--out",
            cal.to_str().unwrap(),
            "--json",
        ],
    );
    assert!(ok, "{err}");
    let c: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let stats = c["calibration"].as_array().unwrap();
    assert_eq!(stats.len(), 8, "4 methods x 2 probe blocks: {stats:?}");
    for st in stats {
        assert_eq!(st["views"], 32, "{st}");
        assert_eq!(st["floor_db"], 30.0);
        let r = st["psnr_correlation"].as_f64().unwrap();
        assert!((-1.0..=1.0).contains(&r), "{st}");
        assert!(st["missed"].as_u64().unwrap() <= st["failing"].as_u64().unwrap());
    }
    // The refined layers are one more method, scored, probed and bounded like the others.
    let refined = &c["layers_refined"][0];
    assert_eq!(refined["settings"]["refine"], 0.5, "{c}");
    assert_eq!(refined["settings"]["layers"], 4, "{c}");
    assert!(refined["ms_per_light_field"].as_f64().unwrap() > 0.0, "{c}");
    assert!(
        refined["psnr_db"].as_f64().unwrap() > c["layers"]["psnr_db"].as_f64().unwrap(),
        "{c}"
    );
    let unbounded_psnr = |m: &str| match m {
        "layers refined 0.5" => refined["psnr_db"].as_f64().unwrap(),
        _ => c[m]["psnr_db"].as_f64().unwrap(),
    };
    for m in ["network", "bilinear", "layers", "layers refined 0.5"] {
        let b = &c["bounded"]["methods"][m];
        assert_eq!(b["views"], 32, "{m}: {b}");
        // The bound lifts each method at least to what it was.
        assert!(
            b["mean_psnr_db"].as_f64().unwrap() >= unbounded_psnr(m) - 1e-9,
            "{m}: {b}"
        );
    }
    let csv = std::fs::read_to_string(cal.join("calibration.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4 * 2 * 32);
    assert_eq!(
        &std::fs::read(cal.join("calibration.png")).unwrap()[1..4],
        b"PNG"
    );
    // The dead output channels of the last convolution, over the one test light field.
    assert_eq!(v["activity_light_fields"], 1);
    let dead = v["dead_output_channels"].as_array().unwrap();
    assert_eq!(dead.len(), 1);
    assert_eq!(dead[0]["conv"], "render.dec1.conv3");
    assert!(dead[0]["count"].as_u64().unwrap() < 128);
    let wo = d.join("orvi.safetensors");
    let (ok, _, err) = run(&[
        "init-weights",
        "--model",
        "orvi",
        "--rvi-count",
        "4",
        "--out",
        wo.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (ok, _, err) = eval(&wo, &[]);
    assert!(!ok && err.contains("ranked volume images"), "{err}");
}

/// SSIM on Vulkan: the map matches its f32 twin within the division's freedom (relative 1e-6),
/// identical images give exactly 1, and the mean stays within 1e-4 of the f64 reference.
#[test]
fn ssim_on_vulkan_matches_its_twin_and_the_reference() {
    use lfsn::eval::{map_mean, ssim_map_f32, GpuSsim};
    let harness = common::gpu();
    let mut gpu = GpuSsim::new(&harness.device).unwrap();
    let (w, h) = (48, 40);
    let a = image(w, h, |x, y| ((x * 7 + y * 13) % 17) as f32 / 17.0);
    let b = image(w, h, |x, y| {
        ((x * 5 + y * 3) % 11) as f32 / 11.0 * 0.7 + 0.1
    });
    let flat = image(w, h, |_, _| 0.5);
    for (name, x, y) in [
        ("different", &a, &b),
        ("same", &a, &a),
        ("flat vs texture", &flat, &a),
    ] {
        let map = gpu.map(x, y, w, h).unwrap().unwrap();
        let twin = ssim_map_f32(x, y, w, h);
        let worst = map
            .iter()
            .zip(&twin)
            .map(|(p, q)| ((p - q) / q.abs().max(1e-6)).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-6, "{name}: relative difference {worst}");
        let reference = ssim(x, y, w, h).unwrap();
        assert!(
            (map_mean(&map) - reference).abs() <= 1e-4,
            "{name}: {} vs {reference}",
            map_mean(&map)
        );
        if name == "same" {
            assert!(map.iter().all(|v| *v == 1.0));
        }
    }
    assert!(gpu.map(&a[..100], &a[..100], 10, 10).unwrap().is_none());
    drop(gpu);
    harness.finish();
}
