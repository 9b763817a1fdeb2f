//! Winograd F(4x4, 3x3) and F(6x6, 3x3) against the direct convolution, both in the Rust
//! reference: the same convolution in other arithmetic, so not bit for bit but within a stated
//! bound per variant, on ordinary and hard inputs (their Vulkan kernels match their own
//! reference bit for bit: tests/suite/net_vulkan.rs and tests/suite/net_hard.rs run every network with each
//! variant on every layer that takes it). Also which layers the engine gives which variant.

use crate::common;

use common::pseudo_random;
use lfsn::net::{
    reference_conv, upsample, winograd_choose, winograd_conv, winograd_suits, winograd_weights,
    Algo, Conv, Graph, Input, Model, Precision, Tile, WINOGRAD_MIN_TILES, WINOGRAD_TILES,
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
fn relative_error(
    c: &Conv,
    tile: Tile,
    input: &[f32],
    w: &[f32],
    b: &[f32],
    res: Option<&[f32]>,
) -> f32 {
    let residual = res.map(|r| (r, c.cout));
    let (d, dp) = reference_conv(c, input, w, b, residual, true);
    let u = winograd_weights(tile, w, c.cout, c.cin);
    let (g, gp) = winograd_conv(c, tile, input, &u, b, residual, true);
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

/// The stated bound, relative to the output's largest magnitude: Winograd in f32 stays within
/// 2^-14 (6.1e-5) of the direct convolution. F(4x4, 3x3)'s transforms multiply by up to 8 and
/// add up to 12 terms (measured 0.4e-6 to 3.8e-6 on these layers); F(6x6, 3x3)'s by up to 32
/// and up to 16 terms, with U's entries from 1/8100 to 1 (measured 0.3e-6 to 6.0e-6).
const BOUND: f32 = 1.0 / 16384.0;

#[test]
fn winograd_matches_the_direct_convolution_within_its_bound() {
    for (k, (cin, cout, size, pool, residual)) in [
        (16, 32, 16, false, false),
        (128, 128, 32, false, true),
        (32, 64, 64, true, false),
        (8, 8, 4, true, true),
        (16, 16, 48, true, true),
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
        for &tile in WINOGRAD_TILES {
            let e = relative_error(&c, tile, &input, &w, &b, res.as_deref());
            eprintln!("{tile:?} {cin}->{cout} at {size}: relative error {e:e}");
            assert!(e <= BOUND, "{tile:?} {cin}->{cout} at {size}: {e:e}");
        }
    }
}

#[test]
fn hard_inputs_stay_within_the_bound() {
    let c = layer(16, 16, 16, true, false);
    let px = 256;
    let w = pseudo_random(16 * 16 * 9, 1, -1.0, 1.0);
    let b = pseudo_random(16, 2, -0.1, 0.1);
    // Values near the f16 maximum (the largest an f16-storage tensor holds), huge and tiny
    // weights, one non-zero pixel at each corner and border (the padding of the edge tiles, and
    // F(6x6)'s partial tiles: 16 is no multiple of 6), and an upsampled input's smooth ramps.
    let big = pseudo_random(16 * px, 3, 60000.0, 65504.0);
    let huge_w: Vec<f32> = w.iter().map(|v| v * 60000.0).collect();
    let tiny_w: Vec<f32> = w.iter().map(|v| v * 1e-30).collect();
    let tiny_b = vec![0.0f32; 16];
    let half = pseudo_random(16 * 64, 4, -1.0, 1.0);
    let up = upsample(&half, 16, 8, 8);
    for &tile in WINOGRAD_TILES {
        let within = |input: &[f32], w: &[f32], b: &[f32], what: &str| {
            let e = relative_error(&c, tile, input, w, b, None);
            eprintln!("{tile:?}, {what}: {e:e}");
            assert!(e <= BOUND, "{tile:?}, {what}: {e:e}");
        };
        within(&big, &w, &b, "near the f16 maximum");
        within(&big, &huge_w, &b, "huge weights");
        within(&big, &tiny_w, &tiny_b, "tiny weights");
        for (y, x) in [
            (0, 0),
            (0, 15),
            (15, 0),
            (15, 15),
            (0, 7),
            (15, 8),
            (7, 0),
            (8, 15),
            (5, 6),
            (12, 11),
        ] {
            let mut one = vec![0.0f32; 16 * px];
            for ch in 0..16 {
                one[ch * px + y * 16 + x] = 1.0;
            }
            within(&one, &w, &tiny_b, &format!("pixel ({y}, {x})"));
        }
        let zeros = vec![0.0f32; 16 * px];
        let (d, _) = reference_conv(&c, &zeros, &w, &b, None, true);
        let u = winograd_weights(tile, &w, 16, 16);
        let (g, _) = winograd_conv(&c, tile, &zeros, &u, &b, None, true);
        // An all-zero input gives ReLU(bias) exactly.
        assert_eq!(d, g, "{tile:?}");
        within(&up, &w, &b, "upsampled");
    }
}

#[test]
fn the_wide_layers_take_winograd_and_the_rest_stay_direct() {
    let limit = 128 << 20;
    let texels = 128 << 20;
    let plan = |g: &Graph| -> Vec<Algo> {
        g.convs
            .iter()
            .map(|c| {
                winograd_choose(
                    c,
                    Precision::F32,
                    WINOGRAD_TILES,
                    WINOGRAD_MIN_TILES,
                    limit,
                    texels,
                )
            })
            .collect()
    };
    let g = Graph::new(Model::Direct, 256, 256, 0).unwrap();
    // Every layer of 16 x 16 pixels and more, the 16-channel first conv included: all 20 here;
    // F(6x6) where it has less GEMM work (128 x 128 and up), F(4x4) below.
    for (c, a) in g.convs.iter().zip(plan(&g)) {
        let expect = if c.width >= 128 {
            Algo::Winograd6
        } else {
            Algo::Winograd
        };
        assert_eq!(a, expect, "{} at {}", c.name, c.width);
    }
    // At 128 x 128 the 8 x 8 layers (4 tiles) stay direct.
    let small = Graph::new(Model::Direct, 128, 128, 0).unwrap();
    let direct: Vec<&str> = small
        .convs
        .iter()
        .zip(plan(&small))
        .filter(|(_, a)| *a == Algo::Direct)
        .map(|(c, _)| c.name.as_str())
        .collect();
    assert_eq!(direct, ["render.dec4.conv1", "render.dec4.conv2"]);
    let suits =
        |c: &Conv, p, tile, min, limit, texels| winograd_suits(c, p, tile, min, limit, texels);
    for c in &g.convs {
        for &tile in WINOGRAD_TILES {
            assert!(!suits(c, Precision::F16Arith, tile, 1, limit, texels));
        }
    }
    // A layer whose V would exceed one binding stays direct; so does one of 12 channels.
    let wide = layer(128, 128, 512, false, false);
    for &tile in WINOGRAD_TILES {
        assert!(!suits(&wide, Precision::F32, tile, 256, limit, texels));
        assert!(suits(&wide, Precision::F32, tile, 256, 1 << 31, 1 << 31));
        let narrow = layer(12, 16, 64, false, false);
        assert!(!suits(&narrow, Precision::F32, tile, 1, limit, texels));
    }
    // A 2048 x 272 image's fourth level is 256 x 34: 512 tiles' worth, but 34 columns are not
    // whole groups of 4 tiles (nor whole tiles) for F(4x4), nor whole 8-pixel groups for
    // F(6x6), so it stays direct; its first level takes Winograd.
    let tall = Graph::new(Model::Direct, 2048, 272, 0).unwrap();
    let at = |name: &str| tall.convs.iter().find(|c| c.name == name).unwrap();
    assert_eq!(at("render.enc4.conv1").width, 34);
    for &tile in WINOGRAD_TILES {
        assert!(!suits(
            at("render.enc4.conv1"),
            Precision::F32,
            tile,
            256,
            1 << 31,
            1 << 31
        ));
        assert!(suits(
            at("render.enc1.conv2"),
            Precision::F32,
            tile,
            256,
            1 << 31,
            1 << 31
        ));
    }
}
