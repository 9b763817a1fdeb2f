//! Winograd F(4x4, 3x3) against the direct convolution, both in the Rust reference: the same
//! convolution in other arithmetic, so not bit for bit but within a stated bound, on ordinary
//! and hard inputs (its Vulkan kernels match its own reference bit for bit: tests/net_vulkan.rs
//! and tests/net_hard.rs run every network with Winograd on every layer that takes it). Also
//! which layers the engine gives it.

mod common;

use common::pseudo_random;
use lfsn::net::{
    reference_conv, upsample, winograd_conv, winograd_suits, winograd_weights, Conv, Graph, Input,
    Model, Precision, WINOGRAD_MIN_TILES,
};

fn layer(cin: usize, cout: usize, size: usize, pool: bool, residual: bool) -> Conv {
    Conv {
        name: "test".into(),
        cin,
        cout,
        height: size,
        width: size,
        input: Input::Plain(0),
        output: Some(1),
        pool: pool.then_some(2),
        residual: residual.then_some(3),
    }
}

/// Largest |winograd - direct| over the largest |direct| (full-size and pooled outputs).
fn relative_error(c: &Conv, input: &[f32], w: &[f32], b: &[f32], res: Option<&[f32]>) -> f32 {
    let residual = res.map(|r| (r, c.cout));
    let (d, dp) = reference_conv(c, input, w, b, residual, true);
    let u = winograd_weights(w, c.cout, c.cin);
    let (g, gp) = winograd_conv(c, input, &u, b, residual, true);
    assert!(g.iter().all(|v| v.is_finite()));
    let scale = d
        .iter()
        .fold(0.0f32, |m, v| m.max(v.abs()))
        .max(f32::MIN_POSITIVE);
    let mut err = d
        .iter()
        .zip(&g)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    if let (Some(dp), Some(gp)) = (dp, gp) {
        err = dp
            .iter()
            .zip(&gp)
            .fold(err, |m, (x, y)| m.max((x - y).abs()));
    }
    err / scale
}

/// The stated bound: F(4x4, 3x3) in f32 stays within 2^-14 (6.1e-5) of the direct
/// convolution, relative to the output's largest magnitude (its transforms multiply by up to 8
/// and add up to 12 terms; measured 0.4e-6 to 3.8e-6 on these layers).
const BOUND: f32 = 1.0 / 16384.0;

#[test]
fn winograd_matches_the_direct_convolution_within_its_bound() {
    for (k, (cin, cout, size, pool, residual)) in [
        (16, 32, 16, false, false),
        (128, 128, 32, false, true),
        (32, 64, 64, true, false),
        (8, 8, 4, true, true),
    ]
    .into_iter()
    .enumerate()
    {
        let c = layer(cin, cout, size, pool, residual);
        let k = k as u64;
        let px = size * size;
        let scale = (2.0 / (9 * cin) as f32).sqrt();
        let w = pseudo_random(cout * cin * 9, 10 + k, -scale, scale);
        let b = pseudo_random(cout, 20 + k, -0.1, 0.1);
        let input = pseudo_random(cin * px, 30 + k, 0.0, 1.0);
        let res = residual.then(|| pseudo_random(cout * px, 40 + k, -1.0, 1.0));
        let e = relative_error(&c, &input, &w, &b, res.as_deref());
        eprintln!("{cin}->{cout} at {size}: relative error {e:e}");
        assert!(e <= BOUND, "{cin}->{cout} at {size}: {e:e}");
    }
}

#[test]
fn hard_inputs_stay_within_the_bound() {
    let c = layer(16, 16, 16, true, false);
    let px = 256;
    let w = pseudo_random(16 * 16 * 9, 1, -1.0, 1.0);
    let b = pseudo_random(16, 2, -0.1, 0.1);
    // Values near the f16 maximum (the largest an f16-storage tensor holds), huge and tiny
    // weights, one non-zero pixel at each corner and border (the padding of the edge tiles),
    // and an upsampled input's smooth ramps.
    let big = pseudo_random(16 * px, 3, 60000.0, 65504.0);
    assert!(relative_error(&c, &big, &w, &b, None) <= BOUND);
    let huge_w: Vec<f32> = w.iter().map(|v| v * 60000.0).collect();
    assert!(relative_error(&c, &big, &huge_w, &b, None) <= BOUND);
    let tiny_w: Vec<f32> = w.iter().map(|v| v * 1e-30).collect();
    let tiny_b = vec![0.0f32; 16];
    assert!(relative_error(&c, &big, &tiny_w, &tiny_b, None) <= BOUND);
    for (y, x) in [
        (0, 0),
        (0, 15),
        (15, 0),
        (15, 15),
        (0, 7),
        (15, 8),
        (7, 0),
        (8, 15),
    ] {
        let mut one = vec![0.0f32; 16 * px];
        for ch in 0..16 {
            one[ch * px + y * 16 + x] = 1.0;
        }
        let e = relative_error(&c, &one, &w, &tiny_b, None);
        assert!(e <= BOUND, "pixel ({y}, {x}): {e:e}");
    }
    let zeros = vec![0.0f32; 16 * px];
    let (d, _) = reference_conv(&c, &zeros, &w, &b, None, true);
    let (g, _) = winograd_conv(&c, &zeros, &winograd_weights(&w, 16, 16), &b, None, true);
    // An all-zero input gives ReLU(bias) exactly.
    assert_eq!(d, g);
    let half = pseudo_random(16 * 64, 4, -1.0, 1.0);
    let up = upsample(&half, 16, 8, 8);
    assert!(relative_error(&c, &up, &w, &b, None) <= BOUND);
}

#[test]
fn the_wide_layers_take_winograd_and_the_rest_stay_direct() {
    let limit = 128 << 20;
    let texels = 128 << 20;
    let g = Graph::new(Model::Direct, 256, 256, 0).unwrap();
    let chosen: Vec<&str> = g
        .convs
        .iter()
        .filter(|c| winograd_suits(c, Precision::F32, WINOGRAD_MIN_TILES, limit, texels))
        .map(|c| c.name.as_str())
        .collect();
    // Every layer of 16 x 16 pixels and more, the 16-channel first conv included: all 20 here.
    assert_eq!(chosen.len(), 20, "{chosen:?}");
    assert!(chosen.contains(&"render.dec1.conv3"));
    assert!(chosen.contains(&"render.dec4.conv1"));
    // At 128 x 128 the 8 x 8 layers (4 tiles) stay direct.
    let small = Graph::new(Model::Direct, 128, 128, 0).unwrap();
    let direct: Vec<&str> = small
        .convs
        .iter()
        .filter(|c| !winograd_suits(c, Precision::F32, WINOGRAD_MIN_TILES, limit, texels))
        .map(|c| c.name.as_str())
        .collect();
    assert_eq!(direct, ["render.dec4.conv1", "render.dec4.conv2"]);
    for c in &g.convs {
        assert!(!winograd_suits(c, Precision::F16Arith, 1, limit, texels));
    }
    // A layer whose V would exceed one binding stays direct; so does one of 12 channels.
    let wide = layer(128, 128, 512, false, false);
    assert!(!winograd_suits(&wide, Precision::F32, 256, limit, texels));
    assert!(winograd_suits(&wide, Precision::F32, 256, 1 << 31, 1 << 31));
    assert!(!winograd_suits(
        &layer(12, 16, 64, false, false),
        Precision::F32,
        1,
        limit,
        texels
    ));
    // A 2048 x 272 image's fourth level is 256 x 34: 512 tiles, but 34 columns are not whole
    // groups of 4 tiles (nor whole tiles), so it stays direct; its first level takes Winograd.
    let tall = Graph::new(Model::Direct, 2048, 272, 0).unwrap();
    let at = |name: &str| tall.convs.iter().find(|c| c.name == name).unwrap();
    assert_eq!(at("render.enc4.conv1").width, 34);
    assert!(!winograd_suits(
        at("render.enc4.conv1"),
        Precision::F32,
        256,
        1 << 31,
        1 << 31
    ));
    assert!(winograd_suits(
        at("render.enc1.conv2"),
        Precision::F32,
        256,
        1 << 31,
        1 << 31
    ));
}
