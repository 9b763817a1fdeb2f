//! The network subcommands end to end: init-weights, synth (from input tensors and from a
//! scene), profile (per-kernel JSON and a trace), and their errors.

use crate::common;

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Output;

use lfsn::net::{winograd_choose, Graph, Model, Precision, WINOGRAD_MIN_TILES, WINOGRAD_TILES};

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-net-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    common::lfsn_output(args)
}

fn json(o: &Output) -> serde_json::Value {
    common::json_of(o)
}

fn p(path: &std::path::Path) -> &str {
    path.to_str().unwrap()
}

/// Dispatches of one synthesis at `size`: one per direct conv, three per Winograd conv (the
/// engine's threshold; these layers are far inside any binding limit).
fn dispatches(model: Model, size: usize, rvi: usize, precision: Precision) -> usize {
    let g = Graph::new(model, size, size, rvi).unwrap();
    g.convs
        .iter()
        .map(|c| {
            let plan = winograd_choose(
                c,
                precision,
                WINOGRAD_TILES,
                WINOGRAD_MIN_TILES,
                u64::MAX,
                u64::MAX,
            );
            if plan.tile().is_some() {
                3
            } else {
                1
            }
        })
        .sum()
}

#[test]
fn init_weights_synth_from_inputs_and_profile() {
    let w = dir().join("direct.safetensors");
    let v = json(&run(&[
        "init-weights",
        "--model",
        "direct",
        "--seed",
        "3",
        "--dtype",
        "f16",
        "--out",
        p(&w),
        "--json",
    ]));
    assert_eq!(v["tensors"], 40);
    // Inputs: 4 corners of 32 x 32.
    let corners: Vec<f32> = (0..4 * 32 * 32 * 4)
        .map(|i| (i % 97) as f32 / 97.0)
        .collect();
    let view = safetensors::tensor::TensorView::new(
        safetensors::Dtype::F32,
        vec![4, 32, 32, 4],
        bytemuck::cast_slice(&corners),
    )
    .unwrap();
    let inputs = dir().join("inputs.safetensors");
    std::fs::write(
        &inputs,
        safetensors::tensor::serialize([("corners", view)], &None::<HashMap<String, String>>)
            .unwrap(),
    )
    .unwrap();
    let out = dir().join("lf");
    let dump = dir().join("lf.safetensors");
    // `lfsn synth` from the inputs at `precision`, `extra` arguments (a backend) and environment.
    let synth = |precision: &str, extra: &[&str], dump: &std::path::Path, env: &[(&str, &str)]| {
        let mut args = vec![
            "synth",
            "--weights",
            p(&w),
            "--inputs",
            p(&inputs),
            "--precision",
            precision,
            "--out",
            p(&out),
            "--dump",
            p(dump),
            "--json",
        ];
        args.extend_from_slice(extra);
        json(&common::lfsn_output_with(&args, env))
    };
    for precision in ["f32", "f16"] {
        let v = synth(precision, &[], &dump, &[]);
        assert_eq!(v["precision"], precision);
        let prec = if precision == "f32" {
            Precision::F32
        } else {
            Precision::F16
        };
        // 20 convolutions, the eight at 32 x 32 and 16 x 16 Winograd.
        assert_eq!(dispatches(Model::Direct, 32, 0, prec), 36);
        assert_eq!(v["kernels"], dispatches(Model::Direct, 32, 0, prec));
        assert!(v["timings"]["synth_gpu_ms"].as_f64().unwrap() > 0.0);
        for name in [
            "view_00_00.png",
            "view_02_03.png",
            "view_05_05.png",
            "mosaic.png",
            "lightfield.json",
        ] {
            assert!(out.join(name).exists(), "{name}");
        }
    }
    // The reference backend follows the device's plan (its Winograd layers, its f16
    // conversions): the same light field as Vulkan, bit for bit, in f32 and f16 storage; with
    // `--plan direct` it is Vulkan's with every convolution direct.
    let dump_ref = dir().join("lf-ref.safetensors");
    for precision in ["f32", "f16"] {
        synth(precision, &["--backend", "vulkan"], &dump, &[]);
        synth(precision, &["--backend", "reference"], &dump_ref, &[]);
        assert_eq!(
            std::fs::read(&dump).unwrap(),
            std::fs::read(&dump_ref).unwrap(),
            "{precision}: the reference on the device's plan"
        );
    }
    synth(
        "f32",
        &["--backend", "vulkan"],
        &dump,
        &[("LFSN_WINOGRAD", "off")],
    );
    synth(
        "f32",
        &["--backend", "reference", "--plan", "direct"],
        &dump_ref,
        &[],
    );
    assert_eq!(
        std::fs::read(&dump).unwrap(),
        std::fs::read(&dump_ref).unwrap()
    );

    let trace = dir().join("trace.json");
    let v = json(&run(&[
        "profile",
        "--model",
        "direct",
        "--size",
        "32",
        "--precision",
        "f32",
        "--runs",
        "2",
        "--trace",
        p(&trace),
        "--json",
    ]));
    let kernels = v["kernels"].as_array().unwrap();
    let n = dispatches(Model::Direct, 32, 0, Precision::F32);
    assert_eq!(kernels.len(), n);
    assert!(kernels
        .iter()
        .all(|k| k["ms"].as_f64().unwrap() > 0.0 && k["gflops"].as_f64().unwrap() > 0.0));
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).unwrap()).unwrap();
    assert_eq!(t["traceEvents"].as_array().unwrap().len(), n);
    assert_eq!(t["traceEvents"][0]["ph"], "X");
    // At 64 x 64 the layers of 32 x 32 and more run Winograd: three dispatches each, all listed.
    let v = json(&run(&[
        "profile",
        "--model",
        "direct",
        "--size",
        "64",
        "--precision",
        "f32",
        "--runs",
        "1",
        "--json",
    ]));
    let algos = v["algos"].as_array().unwrap();
    let winograd = algos.iter().filter(|a| *a == "winograd").count();
    assert!(winograd > 0 && algos.len() == 20, "{algos:?}");
    let kernels = v["kernels"].as_array().unwrap();
    assert_eq!(kernels.len(), 20 + 2 * winograd);
    assert_eq!(
        kernels
            .iter()
            .filter(|k| k["kernel"] == "winograd_gemm_t4c16k")
            .count(),
        winograd
    );
}

#[test]
fn synth_from_a_scene_with_a_volume_branch() {
    let w = dir().join("orvi.safetensors");
    json(&run(&[
        "init-weights",
        "--model",
        "orvi",
        "--rvi-count",
        "4",
        "--out",
        p(&w),
        "--json",
    ]));
    let scene = dir().join("small.toml");
    std::fs::write(
        &scene,
        "[volume]\nsource = \"phantom:head:32\"\n[rig]\nsize = 32\n[rank]\ncount = 4\n",
    )
    .unwrap();
    let out = dir().join("scene-lf");
    let v = json(&run(&[
        "synth",
        "--weights",
        p(&w),
        "--scene",
        p(&scene),
        "--precision",
        "f16",
        "--out",
        p(&out),
        "--json",
    ]));
    assert_eq!(v["model"], "orvi");
    assert_eq!(v["kernels"], dispatches(Model::Orvi, 32, 4, Precision::F16));
    assert!(v["timings"]["render_ms"].as_f64().unwrap() > 0.0);
    assert!(v["timings"]["rank_ms"].as_f64().unwrap() > 0.0);
    assert!(out.join("view_03_02.png").exists());
}

#[test]
fn bad_network_arguments_are_errors() {
    let w = dir().join("bad-args.safetensors");
    json(&run(&[
        "init-weights",
        "--model",
        "orvi",
        "--rvi-count",
        "4",
        "--out",
        p(&w),
        "--json",
    ]));
    let corners: Vec<f32> = vec![0.5; 4 * 16 * 16 * 4];
    let view = safetensors::tensor::TensorView::new(
        safetensors::Dtype::F32,
        vec![4, 16, 16, 4],
        bytemuck::cast_slice(&corners),
    )
    .unwrap();
    let inputs = dir().join("no-rvi.safetensors");
    std::fs::write(
        &inputs,
        safetensors::tensor::serialize([("corners", view)], &None::<HashMap<String, String>>)
            .unwrap(),
    )
    .unwrap();
    let direct = dir().join("bad-args-direct.safetensors");
    json(&run(&[
        "init-weights",
        "--model",
        "direct",
        "--out",
        p(&direct),
        "--json",
    ]));
    let scene = dir().join("odd.toml");
    std::fs::write(
        &scene,
        "[volume]\nsource = \"phantom:head:16\"\n[rig]\nsize = 24\n",
    )
    .unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["profile", "--model", "unet"], "unet"),
        (
            vec!["profile", "--model", "direct", "--size", "100"],
            "multiples of 16",
        ),
        (
            vec!["profile", "--model", "direct", "--precision", "f8"],
            "f8",
        ),
        (
            vec![
                "init-weights",
                "--model",
                "orvi",
                "--rvi-count",
                "0",
                "--out",
                "x.safetensors",
            ],
            "--rvi-count",
        ),
        (
            vec!["synth", "--weights", p(&w), "--inputs", p(&inputs)],
            "tensor rvi is missing",
        ),
        (
            vec!["synth", "--weights", p(&w), "--scene", p(&scene)],
            "multiples of 16",
        ),
        (
            vec![
                "synth",
                "--weights",
                "/nonexistent.safetensors",
                "--inputs",
                p(&inputs),
            ],
            "/nonexistent.safetensors",
        ),
        (
            vec![
                "synth",
                "--weights",
                p(&direct),
                "--inputs",
                p(&inputs),
                "--backend",
                "reference",
                "--precision",
                "f16-arith",
            ],
            "only on Vulkan",
        ),
    ];
    for (args, needle) in cases {
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(needle), "{args:?}: {needle:?} not in {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
