//! The reference backward against finite differences: each op's gradient on small shapes (a
//! linear probe loss sum(r * op(x)), so the directional difference is exact up to rounding) and
//! the whole network's L1-loss gradient along random directions.

use crate::common;

use common::pseudo_random;
use lfsn::net::{reference_conv, upsample, Conv, Graph, Input, Model, Weights};
use lfsn::train::{plan, reference, wgrad_tiling, ParamLayout, WgradTiling};

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(*x) * f64::from(*y))
        .sum()
}

/// (f(x + eps d) - f(x - eps d)) / 2 eps in f64 sums of f32 evaluations.
fn directional(f: impl Fn(&[f32]) -> f64, x: &[f32], d: &[f32], eps: f32) -> f64 {
    let shifted = |s: f32| -> Vec<f32> { x.iter().zip(d).map(|(a, b)| a + s * b).collect() };
    (f(&shifted(eps)) - f(&shifted(-eps))) / (2.0 * f64::from(eps))
}

fn close(fd: f64, analytic: f64, rel: f64, what: &str) {
    let scale = fd.abs().max(analytic.abs()).max(1e-6);
    assert!(
        (fd - analytic).abs() <= rel * scale,
        "{what}: finite difference {fd} vs gradient {analytic}"
    );
}

fn conv_desc(cin: usize, cout: usize, h: usize, w: usize, pool: bool) -> Conv {
    Conv {
        name: "probe".into(),
        cin,
        cout,
        height: h,
        width: w,
        input: Input::Plain(0),
        output: Some(0),
        pool: pool.then_some(1),
        residual: None,
    }
}

#[test]
fn convolution_gradients_match_finite_differences() {
    // The weight-gradient kernel's three ways: by channel (8 x 8), tiles of 64 columns x 32
    // rows (80 x 72: 2 x 3 tiles), narrow rows sharing the lanes (100 x 20: 3 rows a pass).
    for (cin, cout, h, w) in [(4, 8, 8, 8), (8, 4, 80, 72), (4, 4, 100, 20)] {
        let c = conv_desc(cin, cout, h, w, false);
        let x = pseudo_random(cin * h * w, 1, -1.0, 1.0);
        let wt = pseudo_random(cout * cin * 9, 2, -0.5, 0.5);
        let b = pseudo_random(cout, 3, -0.5, 0.5);
        let r = pseudo_random(cout * h * w, 4, -1.0, 1.0);
        let loss = |x: &[f32], wt: &[f32], b: &[f32]| {
            dot(&reference_conv(&c, x, wt, b, None, false).0, &r)
        };
        let dx = reference::input_grad(&c, &wt, &r);
        let mut dw = vec![0.0f32; wt.len()];
        reference::weight_grad(&r, &x, cin, cout, h, w, &mut dw);
        let mut db = vec![0.0f32; cout];
        reference::bias_grad(&r, cout, h * w, &mut db);
        for seed in 0..3 {
            let d = pseudo_random(x.len(), 10 + seed, -1.0, 1.0);
            let fd = directional(|v| loss(v, &wt, &b), &x, &d, 1e-2);
            close(fd, dot(&dx, &d), 1e-3, "input gradient");
            let d = pseudo_random(wt.len(), 20 + seed, -1.0, 1.0);
            let fd = directional(|v| loss(&x, v, &b), &wt, &d, 1e-2);
            close(fd, dot(&dw, &d), 1e-3, "weight gradient");
            let d = pseudo_random(b.len(), 30 + seed, -1.0, 1.0);
            let fd = directional(|v| loss(&x, &wt, v), &b, &d, 1e-2);
            close(fd, dot(&db, &d), 1e-3, "bias gradient");
        }
    }
}

#[test]
fn upsampling_pooling_and_tiling_gradients_match_finite_differences() {
    for (c, h, w) in [(3, 4, 4), (2, 8, 16), (1, 1, 2)] {
        let x = pseudo_random(c * h * w, 5, -1.0, 1.0);
        let r = pseudo_random(c * 4 * h * w, 6, -1.0, 1.0);
        let mut g = vec![0.0f32; x.len()];
        reference::upsample_back(&r, c, h, w, &mut g);
        let d = pseudo_random(x.len(), 7, -1.0, 1.0);
        let fd = directional(|v| dot(&upsample(v, c, h, w), &r), &x, &d, 1e-2);
        close(fd, dot(&g, &d), 1e-4, "upsampling");
    }
    // Pooling: an identity conv (centre tap 1) on positive inputs pools the input itself.
    let (c, h, w) = (3, 8, 12);
    let probe = conv_desc(c, c, h, w, true);
    let mut ident = vec![0.0f32; c * c * 9];
    for ch in 0..c {
        ident[(ch * c + ch) * 9 + 4] = 1.0;
    }
    let x = pseudo_random(c * h * w, 8, 0.5, 1.5);
    let r = pseudo_random(c * h * w / 4, 9, -1.0, 1.0);
    let pooled = |v: &[f32]| {
        let (_, p) = reference_conv(&probe, v, &ident, &[0.0; 3], None, true);
        dot(&p.unwrap(), &r)
    };
    let (_, da) = reference::relu_back(None, Some(&r), &x, c, h, w);
    let d = pseudo_random(x.len(), 11, -0.2, 0.2);
    close(
        directional(pooled, &x, &d, 1e-2),
        dot(&da, &d),
        1e-4,
        "pooling",
    );
    // Tiled residual: out = r + res tiled x4.
    let (rc, px) = (2, 20);
    let res = pseudo_random(rc * px, 12, -1.0, 1.0);
    let probe_r = pseudo_random(4 * rc * px, 13, -1.0, 1.0);
    let zero = vec![0.0f32; 4 * rc * px];
    let mut g = vec![0.0f32; res.len()];
    reference::tile_sum(&probe_r, rc, px, 4, &mut g);
    let f = |v: &[f32]| dot(&reference::residual_add(&zero, v, rc, px), &probe_r);
    let d = pseudo_random(res.len(), 14, -1.0, 1.0);
    close(
        directional(f, &res, &d, 1e-2),
        dot(&g, &d),
        1e-4,
        "tiled residual",
    );
}

#[test]
fn network_gradients_match_finite_differences() {
    for (model, k) in [(Model::Direct, 0), (Model::Orvi, 2)] {
        let g = Graph::new(model, 16, 16, k).unwrap();
        let layout = ParamLayout::of(&g);
        let ops = plan(&g);
        let p = layout.flatten(&g, &Weights::he_init(model, k, 21)).unwrap();
        let px = 256;
        let corners = pseudo_random(16 * px, 22, -1.0, 1.0);
        let rvi = (k > 0).then(|| pseudo_random(k * px, 23, -1.0, 1.0));
        let target = pseudo_random(128 * px, 24, 0.0, 1.0);
        let norm = ([0.2; 4], [0.5; 4]);
        let scale = 1.0 / (128 * px) as f32;
        let loss = |params: &[f32]| {
            let mut sink = vec![0.0f32; layout.len];
            let (sum, _) = reference::step(
                &g,
                &ops,
                &layout,
                params,
                &corners,
                rvi.as_deref(),
                &target,
                norm,
                scale,
                &mut sink,
            )
            .unwrap();
            sum / (128 * px) as f64
        };
        let mut grads = vec![0.0f32; layout.len];
        reference::step(
            &g,
            &ops,
            &layout,
            &p,
            &corners,
            rvi.as_deref(),
            &target,
            norm,
            scale,
            &mut grads,
        )
        .unwrap();
        // Directions over all parameters, and over the first and the last convolution alone.
        let first = layout.offsets[0];
        let last = *layout.offsets.last().unwrap();
        for (seed, range) in [
            (31, 0..layout.len),
            (32, first.0..first.1),
            (33, last.0..layout.len),
        ] {
            let mut d = vec![0.0f32; layout.len];
            let noise = pseudo_random(range.len(), seed, -1.0, 1.0);
            d[range.clone()].copy_from_slice(&noise);
            // Small enough that few ReLU and L1 kinks fall inside, large enough for f32 sums.
            let fd = directional(loss, &p, &d, 1e-4);
            close(
                fd,
                dot(&grads, &d),
                0.03,
                &format!("{model:?} network, range {range:?}"),
            );
        }
    }
}

#[test]
fn weight_gradient_parts_fit_one_storage_binding() {
    // The largest weight-gradient partial sums LFSN trains with: 128 x 128 channels at
    // 256 x 256 (the decoders' last layers) must fit lavapipe's 128 MiB binding, and narrow
    // layers must still cover every row.
    for (h, w, channels) in [
        (256, 256, 128 * 128),
        (128, 128, 128 * 128),
        (32, 32, 256 * 256),
    ] {
        let parts = wgrad_tiling(h, w).parts();
        assert!(parts > 0, "{h}x{w} is tiled");
        let bytes = parts * channels * 9 * 4;
        assert!(bytes <= 128 << 20, "{h}x{w}: {bytes} bytes of parts");
    }
    match wgrad_tiling(144, 64) {
        WgradTiling::Tiles { band, ytiles, .. } => assert_eq!((band, ytiles), (128, 2)),
        other => panic!("144x64 is tiled, got {other:?}"),
    }
    match wgrad_tiling(32, 16) {
        WgradTiling::Tiles {
            band,
            rows_per_pass,
            ytiles,
            ..
        } => {
            assert_eq!((rows_per_pass, ytiles), (4, 1));
            assert!(band >= 32);
        }
        other => panic!("32x16 is tiled, got {other:?}"),
    }
    assert_eq!(wgrad_tiling(16, 16).parts(), 0, "256 pixels go by channel");
}

/// The learning-rate warm-up ramps the bias-corrected step linearly over `warmup` updates and
/// leaves it alone after them and with no warm-up (the paper's schedule).
#[test]
fn warm_up_ramps_the_learning_rate_linearly() {
    let paper = lfsn::train::Adamax::default();
    assert_eq!(paper.warmup, 0);
    let warm = lfsn::train::Adamax {
        warmup: 200,
        ..paper
    };
    let b1 = f64::from(paper.beta1);
    for t in [1u64, 2, 50, 199, 200, 201, 5000] {
        let full = f64::from(paper.lr) / (1.0 - b1.powi(t as i32));
        assert_eq!(paper.corrected_lr(t), full as f32, "update {t}");
        let ramp = (t as f64 / 200.0).min(1.0);
        assert_eq!(warm.corrected_lr(t), (full * ramp) as f32, "update {t}");
    }
    assert!(warm.corrected_lr(1) < paper.corrected_lr(1) / 100.0);
    assert_eq!(warm.corrected_lr(200), paper.corrected_lr(200));
}
