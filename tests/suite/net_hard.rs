//! Hard cases of the networks: values near the f16 maximum, f16 denormals, all-zero input, one
//! non-zero pixel at each border and corner, the smallest size (16 x 16), non-square images,
//! the stated bound of f16 arithmetic, and the workgroup tiles of small layers.

use crate::common;

use common::{gpu, pseudo_random};
use lfsn::net::{
    reference_forward_planned, F16Model, GpuNet, Graph, Model, Precision, Rounding, Storage, Tile,
    Tuning, Weights, F16_MAX, WINOGRAD_TILES,
};

/// He weights with small random biases (so an all-zero input still gives a non-trivial output).
fn weights(model: Model, k: usize, seed: u64) -> Weights {
    let mut w = Weights::he_init(model, k, seed);
    for (i, (name, (_, v))) in w.tensors.iter_mut().enumerate() {
        if name.ends_with(".bias") {
            *v = pseudo_random(v.len(), seed + i as u64, -0.05, 0.1);
        }
    }
    w
}

/// Runs `precision` on Vulkan with `tuning` and the reference the device's conversions and
/// the net's plan call for; returns (vulkan, reference).
fn run_with(
    gpu: &common::Gpu,
    graph: &Graph,
    w: &Weights,
    corners: &[f32],
    rvi: Option<&[f32]>,
    precision: Precision,
    tuning: Tuning,
) -> (Vec<f32>, Vec<f32>) {
    let mut net = GpuNet::with_tuning(&gpu.device, graph.clone(), w, precision, tuning).unwrap();
    let (out, _) = net.run(corners, rvi).unwrap();
    let storage = match (precision, net.f16_model()) {
        (Precision::F16, Some(m)) => Storage::F16(m),
        _ => Storage::F32,
    };
    let expect = reference_forward_planned(graph, w, corners, rvi, storage, net.algos()).unwrap();
    if tuning.winograd_min_tiles.is_some() && precision != Precision::F16Arith {
        assert!(
            net.algos().iter().any(|a| a.tile().is_some()),
            "no layer of {}x{} runs Winograd",
            graph.width,
            graph.height
        );
    }
    (out, expect)
}

/// Runs `precision` with every conv direct, and with every conv that can Winograd (in each
/// variant; `winograd_min_tiles` 1, so even 16 x 16 layers do); the Winograd runs must match their
/// reference bit for bit wherever the precision is bit-exact. Returns the direct run's
/// (vulkan, reference).
fn both(
    gpu: &common::Gpu,
    graph: &Graph,
    w: &Weights,
    corners: &[f32],
    rvi: Option<&[f32]>,
    precision: Precision,
) -> (Vec<f32>, Vec<f32>) {
    let tuning = Tuning::for_device(&gpu.device);
    if precision != Precision::F16Arith {
        for tiles in [&[Tile::F4], &[Tile::F6]] {
            let everywhere = Tuning {
                winograd_min_tiles: Some(1),
                winograd_tiles: tiles,
                ..tuning
            };
            let (a, r) = run_with(gpu, graph, w, corners, rvi, precision, everywhere);
            assert_identical(&format!("Winograd {tiles:?} plan, {precision:?}"), &a, &r);
        }
    }
    run_with(gpu, graph, w, corners, rvi, precision, tuning.direct_only())
}

fn assert_identical(what: &str, a: &[f32], b: &[f32]) {
    assert!(a.iter().all(|v| v.is_finite()), "{what}: non-finite output");
    let differ = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(differ, 0, "{what}: {differ} of {} values differ", a.len());
}

#[test]
fn f16_conversions_are_probed_and_reproduced() {
    let gpu = gpu();
    let m = lfsn::net::probe_f16(&gpu.device).unwrap();
    eprintln!("device f16 conversions: {m:?}");
    // Saturation is ours: beyond the range stores the largest finite f16, on every model.
    for model in [
        m,
        F16Model::IEEE,
        F16Model {
            rounding: Rounding::TowardZero,
            store_denormals: false,
            load_denormals: false,
        },
    ] {
        assert_eq!(model.store(1e6), 0x7bff);
        assert_eq!(model.store(-1e30), 0xfbff);
        assert_eq!(model.round_trip(65519.0), F16_MAX);
    }
    let rtz = F16Model {
        rounding: Rounding::TowardZero,
        ..F16Model::IEEE
    };
    // 1 + 3 * 2^-11 lies halfway: even rounding goes up, truncation down.
    assert_eq!(F16Model::IEEE.store(1.0 + 3.0 * 2f32.powi(-11)), 0x3c02);
    assert_eq!(rtz.store(1.0 + 3.0 * 2f32.powi(-11)), 0x3c01);
    // The smallest f16 denormal, kept or flushed.
    assert_eq!(F16Model::IEEE.store(2f32.powi(-24)), 1);
    let flush = F16Model {
        store_denormals: false,
        load_denormals: false,
        ..F16Model::IEEE
    };
    assert_eq!(flush.store(2f32.powi(-24)), 0);
    assert_eq!(flush.load(1), 0.0);
    gpu.finish();
}

#[test]
fn values_near_the_f16_maximum_saturate_instead_of_overflowing() {
    let gpu = gpu();
    let graph = Graph::new(Model::Direct, 16, 16, 0).unwrap();
    let mut w = weights(Model::Direct, 0, 3);
    for (_, v) in w.tensors.values_mut() {
        for x in v.iter_mut() {
            *x = if *x >= 0.0 { 60000.0 } else { -50000.0 };
        }
    }
    let corners = pseudo_random(16 * 256, 5, 60000.0, 65504.0);
    let (a, r) = both(&gpu, &graph, &w, &corners, None, Precision::F16);
    assert_identical("near the f16 maximum", &a, &r);
    assert!(a.contains(&F16_MAX), "nothing saturated");
    gpu.finish();
}

#[test]
fn f16_denormal_inputs_follow_the_device() {
    let gpu = gpu();
    let graph = Graph::new(Model::Direct, 32, 32, 0).unwrap();
    let w = weights(Model::Direct, 0, 4);
    // Below 2^-14: f16 denormals, or zero where the device flushes them.
    let corners = pseudo_random(16 * 1024, 6, -6e-5, 6e-5);
    for precision in [Precision::F32, Precision::F16] {
        let (a, r) = both(&gpu, &graph, &w, &corners, None, precision);
        assert_identical(&format!("denormal inputs, {precision:?}"), &a, &r);
    }
    gpu.finish();
}

#[test]
fn zero_input_single_pixels_and_small_sizes() {
    let gpu = gpu();
    // All-zero input: only the biases drive the output.
    let graph = Graph::new(Model::Orvi, 32, 32, 3).unwrap();
    let w = weights(Model::Orvi, 3, 8);
    let zeros = vec![0.0f32; 16 * 1024];
    let zero_rvi = vec![0.0f32; 3 * 1024];
    for precision in [Precision::F32, Precision::F16] {
        let (a, r) = both(&gpu, &graph, &w, &zeros, Some(&zero_rvi), precision);
        assert_identical(&format!("all-zero input, {precision:?}"), &a, &r);
        assert!(a.iter().any(|v| *v != 0.0));
    }
    // One non-zero pixel at each corner and border midpoint, in every input channel: the
    // padding and the align_corners edges of every level.
    let graph = Graph::new(Model::Direct, 32, 32, 0).unwrap();
    let w = weights(Model::Direct, 0, 9);
    let (plain, _) = both(&gpu, &graph, &w, &zeros, None, Precision::F32);
    for (y, x) in [
        (0, 0),
        (0, 31),
        (31, 0),
        (31, 31),
        (0, 16),
        (31, 15),
        (16, 0),
        (15, 31),
    ] {
        let mut input = zeros.clone();
        for c in 0..16 {
            input[c * 1024 + y * 32 + x] = 1.0;
        }
        for precision in [Precision::F32, Precision::F16] {
            let (a, r) = both(&gpu, &graph, &w, &input, None, precision);
            assert_identical(&format!("pixel ({y}, {x}), {precision:?}"), &a, &r);
            if precision == Precision::F32 {
                assert!(a != plain, "pixel ({y}, {x}) changed nothing");
            }
        }
    }
    // The smallest size (the deepest level is 1 x 1) and a non-square image.
    for (model, h, wd, k) in [
        (Model::Direct, 16, 16, 0),
        (Model::Ervi, 16, 16, 2),
        (Model::Direct, 32, 64, 0),
    ] {
        let graph = Graph::new(model, h, wd, k).unwrap();
        let w = weights(model, k, 10);
        let corners = pseudo_random(16 * h * wd, 11, 0.0, 1.0);
        let rvi = (k > 0).then(|| pseudo_random(k * h * wd, 12, -1.0, 1.0));
        for precision in [Precision::F32, Precision::F16] {
            let (a, r) = both(&gpu, &graph, &w, &corners, rvi.as_deref(), precision);
            assert_identical(&format!("{model:?} {h}x{wd} {precision:?}"), &a, &r);
        }
    }
    gpu.finish();
}

/// f16 arithmetic rounds every product and sum to 11 bits, so it cannot match the f32
/// reference bit for bit. The stated bound, against the f32 reference on He-initialised
/// networks with inputs in [0, 1]: the largest error at most 2% of the output's largest
/// magnitude, the mean error at most 0.2% of it.
#[test]
fn f16_arithmetic_stays_within_its_bound() {
    let gpu = gpu();
    for (model, size, k) in [(Model::Direct, 32, 0), (Model::Orvi, 64, 4)] {
        let graph = Graph::new(model, size, size, k).unwrap();
        let w = weights(model, k, 13);
        let corners = pseudo_random(16 * size * size, 14, 0.0, 1.0);
        let rvi = (k > 0).then(|| pseudo_random(k * size * size, 15, -1.0, 1.0));
        let (a, r) = both(
            &gpu,
            &graph,
            &w,
            &corners,
            rvi.as_deref(),
            Precision::F16Arith,
        );
        assert!(a.iter().all(|v| v.is_finite()));
        let scale = r.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let max_err = a
            .iter()
            .zip(&r)
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
        let mean_err = a
            .iter()
            .zip(&r)
            .map(|(x, y)| (x - y).abs() as f64)
            .sum::<f64>()
            / a.len() as f64;
        eprintln!(
            "{model:?} {size}: f16 arithmetic max error {max_err} mean {mean_err} of scale {scale}"
        );
        assert!(
            max_err <= 0.02 * scale,
            "{model:?}: max error {max_err} of {scale}"
        );
        assert!(
            mean_err <= 0.002 * scale as f64,
            "{model:?}: mean error {mean_err} of {scale}"
        );
    }
    gpu.finish();
}

#[test]
fn workgroup_tiles_fit_small_layers_in_whole_subgroups() {
    // lavapipe's default tile is 8 x 4 blocks of 2 x 4 pixels.
    let tuning = Tuning {
        local: [8, 4],
        winograd_min_tiles: None,
        winograd_tiles: WINOGRAD_TILES,
        winograd_channel_pairs: true,
    };
    for (w, h, sg, expect) in [
        (256, 256, 8, [8, 4]),
        (16, 16, 8, [4, 4]),
        (8, 8, 8, [2, 4]),
        // 1 x 2 blocks: grown along y to a whole subgroup.
        (4, 4, 8, [1, 8]),
        (4, 4, 16, [1, 16]),
        (1, 1, 8, [1, 8]),
        (64, 16, 8, [8, 4]),
        (16, 64, 8, [4, 4]),
    ] {
        let tile = tuning.local_for(w, h, sg);
        assert_eq!(tile, expect, "{w}x{h}, subgroup {sg}");
        assert_eq!(tile[0] * tile[1] % sg, 0, "{w}x{h}: whole subgroups");
    }
}
