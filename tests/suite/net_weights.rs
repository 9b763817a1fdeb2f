//! Weights files: round trips, and every way a file can be wrong gets an error naming the file
//! and the problem.

use std::collections::HashMap;
use std::path::PathBuf;

use lfsn::net::{expected_shapes, Model, WeightType, Weights};

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-weights-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A safetensors file from (name, dtype, shape, bytes) and metadata.
fn file(
    tensors: &[(String, safetensors::Dtype, Vec<usize>, Vec<u8>)],
    meta: &[(&str, &str)],
) -> Vec<u8> {
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .map(|(n, d, s, b)| {
            (
                n.clone(),
                safetensors::tensor::TensorView::new(*d, s.clone(), b).unwrap(),
            )
        })
        .collect();
    let meta: HashMap<String, String> = meta
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    safetensors::tensor::serialize(views, &Some(meta)).unwrap()
}

fn direct_tensors() -> Vec<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)> {
    expected_shapes(Model::Direct, 0)
        .into_iter()
        .map(|(n, s)| {
            let len: usize = s.iter().product();
            (n, safetensors::Dtype::F32, s, vec![0u8; len * 4])
        })
        .collect()
}

const META: &[(&str, &str)] = &[
    ("lfsn.model", "direct"),
    ("lfsn.rvi_count", "0"),
    ("lfsn.norm_mean", "[0.1, 0.1, 0.1, 0.2]"),
    ("lfsn.norm_std", "[0.3, 0.3, 0.3, 0.4]"),
];

#[test]
fn weights_round_trip_in_f32_and_f16() {
    for (model, k) in [(Model::Direct, 0), (Model::Orvi, 16), (Model::Ervi, 3)] {
        let w = Weights::he_init(model, k, 5);
        for kind in [WeightType::F32, WeightType::F16] {
            let path = dir().join(format!("{}-{kind:?}.safetensors", model.name()));
            w.save(&path, kind).unwrap();
            let back = Weights::open(&path).unwrap();
            assert_eq!(
                (back.model, back.rvi_count, back.stored_as),
                (model, w.rvi_count, kind)
            );
            for (name, (shape, v)) in &w.tensors {
                let (s2, v2) = &back.tensors[name];
                assert_eq!(shape, s2);
                let same = v.iter().zip(v2).all(|(a, b)| match kind {
                    WeightType::F32 => a.to_bits() == b.to_bits(),
                    WeightType::F16 => half::f16::from_f32(*a).to_f32() == *b,
                });
                assert!(same, "{name} {kind:?}");
            }
        }
    }
    // He init: std sqrt(2 / fan_in), zero bias.
    let w = Weights::he_init(Model::Direct, 0, 1);
    let (_, v) = &w.tensors["render.dec1.conv3.weight"];
    let var = v.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>() / v.len() as f64;
    assert!(
        (var / (2.0 / (128.0 * 9.0)) - 1.0).abs() < 0.05,
        "variance {var}"
    );
    assert!(w.tensors["render.dec1.conv3.bias"]
        .1
        .iter()
        .all(|b| *b == 0.0));
}

#[test]
fn bad_weights_name_the_file_and_the_problem() {
    let good = file(&direct_tensors(), META);
    let path = dir().join("probe.safetensors");
    assert!(Weights::parse(&path, &good).is_ok());
    let mut cases: Vec<(&str, Vec<u8>, &str)> = Vec::new();
    cases.push((
        "not safetensors",
        b"hello world".to_vec(),
        "not a safetensors file",
    ));
    cases.push((
        "truncated",
        good[..good.len() / 2].to_vec(),
        "not a safetensors file",
    ));
    let mut t = direct_tensors();
    t.remove(3);
    cases.push(("missing tensor", file(&t, META), "is missing"));
    let mut t = direct_tensors();
    t[0].2 = vec![32, 16, 3, 2];
    t[0].3 = vec![0u8; 32 * 16 * 6 * 4];
    cases.push(("wrong shape", file(&t, META), "expected [32, 16, 3, 3]"));
    let mut t = direct_tensors();
    t[1].3[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
    cases.push(("nan", file(&t, META), &t[1].0.clone().leak()[..]));
    let mut t = direct_tensors();
    t[2].3[4..8].copy_from_slice(&f32::INFINITY.to_le_bytes());
    cases.push(("inf", file(&t, META), "inf"));
    let mut t = direct_tensors();
    t.push((
        "render.enc9.conv1.weight".into(),
        safetensors::Dtype::F32,
        vec![1],
        vec![0; 4],
    ));
    cases.push(("unknown tensor", file(&t, META), "render.enc9.conv1.weight"));
    let mut t = direct_tensors();
    t[0].1 = safetensors::Dtype::I32;
    cases.push(("integer tensor", file(&t, META), "must be F16 or F32"));
    let meta = |k: &str, v: Option<&'static str>| -> Vec<(&'static str, &'static str)> {
        META.iter()
            .filter(|(key, _)| *key != k)
            .copied()
            .chain(v.map(|v| (k.to_string().leak() as &str, v)))
            .collect()
    };
    cases.push((
        "no model",
        file(&direct_tensors(), &meta("lfsn.model", None)),
        "lfsn.model",
    ));
    cases.push((
        "bad model",
        file(&direct_tensors(), &meta("lfsn.model", Some("unet"))),
        "unet",
    ));
    cases.push((
        "bad count",
        file(&direct_tensors(), &meta("lfsn.rvi_count", Some("many"))),
        "lfsn.rvi_count",
    ));
    cases.push((
        "count for direct",
        file(&direct_tensors(), &meta("lfsn.rvi_count", Some("4"))),
        "must be 0",
    ));
    cases.push((
        "short mean",
        file(&direct_tensors(), &meta("lfsn.norm_mean", Some("[1, 2]"))),
        "lfsn.norm_mean",
    ));
    cases.push((
        "zero std",
        file(
            &direct_tensors(),
            &meta("lfsn.norm_std", Some("[1, 0, 1, 1]")),
        ),
        "positive",
    ));
    cases.push((
        "orvi without rvi tensors",
        file(&direct_tensors(), &meta("lfsn.model", Some("orvi"))),
        "lfsn.rvi_count",
    ));
    for (what, bytes, needle) in cases {
        let path = dir().join(format!("{}.safetensors", what.replace(' ', "-")));
        std::fs::write(&path, &bytes).unwrap();
        let e = Weights::open(&path).expect_err(what).to_string();
        assert!(
            e.contains(path.to_str().unwrap()),
            "{what}: no file name in {e}"
        );
        assert!(e.contains(needle), "{what}: {needle:?} not in {e}");
    }
    let missing = dir().join("nowhere.safetensors");
    assert!(Weights::open(&missing)
        .unwrap_err()
        .to_string()
        .contains("cannot read"));
}

#[test]
fn a_failed_save_leaves_the_old_file() {
    let path = dir().join("keep.safetensors");
    let w = Weights::he_init(Model::Direct, 0, 2);
    w.save(&path, WeightType::F16).unwrap();
    let before = std::fs::read(&path).unwrap();
    // Saving into a directory that does not exist fails without touching anything.
    let bad = dir().join("no-such-dir").join("w.safetensors");
    assert!(w.save(&bad, WeightType::F32).is_err());
    assert!(!bad.exists());
    assert_eq!(std::fs::read(&path).unwrap(), before);
}

/// The synthesised views are the output de-normalised (y * std + mean) and clamped to [0, 1]:
/// an output below the shift's black or above white does not leave the range of light.
#[test]
fn synthesised_views_are_denormalised_and_clamped() {
    let mut w = Weights::he_init(Model::Direct, 0, 0);
    w.norm_mean = [-0.2, -0.1, -0.3, -0.25];
    w.norm_std = [0.2, 0.1, 0.3, 0.25];
    let px = 3;
    // Pixel 0: y = 1 (exact black), pixel 1: y = 0 (below black), pixel 2: y = 3.5.
    let mut out = vec![0.0f32; 128 * px];
    for ch in 0..128 {
        out[ch * px] = 1.0;
        out[ch * px + 2] = 3.5;
    }
    let views = lfsn::net::finish_views(&out, &w, px);
    assert_eq!(views.len(), 32);
    for v in &views {
        assert_eq!(v[0], [0.0; 4]);
        assert_eq!(v[1], [0.0; 4], "below black clamps to 0");
        let expect = [0.5f32, 0.25, 0.75, 0.625].map(|x| x.min(1.0));
        for c in 0..4 {
            let raw = 3.5 * w.norm_std[c] + w.norm_mean[c];
            assert_eq!(v[2][c], raw.clamp(0.0, 1.0));
            assert!((v[2][c] - expect[c]).abs() < 1e-6);
        }
    }
    // Above white clamps to 1.
    let views = lfsn::net::finish_views(&vec![100.0; 128 * px], &w, px);
    assert!(views.iter().flatten().all(|p| *p == [1.0; 4]));
}
