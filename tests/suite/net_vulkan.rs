//! The LFSN networks on Vulkan against the Rust reference: bit-identical for f32 and for f16
//! storage with f32 accumulation, within a stated bound for f16 arithmetic.

use crate::common;

use common::{gpu, pseudo_random};
use lfsn::net::{
    reference_forward_planned, GpuNet, Graph, Model, Precision, Storage, Tile, Tuning, Weights,
};

fn bits_equal(a: &[f32], b: &[f32]) -> usize {
    a.iter()
        .zip(b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count()
}

#[test]
fn graph_flops_match_the_architecture_notes() {
    let direct = Graph::new(Model::Direct, 256, 256, 0).unwrap();
    let orvi = Graph::new(Model::Orvi, 256, 256, 16).unwrap();
    assert_eq!(direct.convs.len(), 20);
    assert!(
        (direct.flops() as f64 / 1e9 - 47.4).abs() < 0.1,
        "{}",
        direct.flops()
    );
    // The volume branch's first conv takes 16 RVI channels like the render branch's 16 corners.
    assert_eq!(orvi.flops(), 2 * direct.flops());
    assert!(Graph::new(Model::Direct, 100, 256, 0).is_err());
    assert!(Graph::new(Model::Orvi, 64, 64, 0).is_err());
}

#[test]
fn networks_match_the_reference() {
    let gpu = gpu();
    for (model, size, k) in [
        (Model::Direct, 32, 0),
        (Model::Orvi, 32, 4),
        (Model::Ervi, 64, 16),
        (Model::Direct, 64, 0),
    ] {
        let graph = Graph::new(model, size, size, k).unwrap();
        let weights = Weights::he_init(model, k, 7);
        let px = size * size;
        let corners = pseudo_random(16 * px, 1, 0.0, 1.0);
        let rvi = (k > 0).then(|| pseudo_random(k * px, 2, -1.0, 1.0));
        let tuning = Tuning::for_device(&gpu.device);
        // Every conv direct, and every conv that can (even 16 x 16 layers) Winograd, in the
        // variant with less work (F(4x4) at these sizes) and in F(6x6) (partial tiles at every
        // size here), both with the input transform's other lane width (the device's own runs
        // in net_hard and direct_256_matches_the_reference).
        let plans = [
            tuning.direct_only(),
            Tuning {
                winograd_min_tiles: Some(1),
                winograd_channel_pairs: !tuning.winograd_channel_pairs,
                ..tuning
            },
            Tuning {
                winograd_min_tiles: Some(1),
                winograd_tiles: &[Tile::F6],
                winograd_channel_pairs: !tuning.winograd_channel_pairs,
                ..tuning
            },
        ];
        for (precision, tuning) in [Precision::F32, Precision::F16]
            .into_iter()
            .flat_map(|p| plans.map(|t| (p, t)))
        {
            let mut net =
                GpuNet::with_tuning(&gpu.device, graph.clone(), &weights, precision, tuning)
                    .unwrap();
            let (out, timings) = net.run(&corners, rvi.as_deref()).unwrap();
            let winograd = net.algos().iter().filter(|a| a.tile().is_some()).count();
            assert_eq!(timings.len(), graph.convs.len() + 2 * winograd);
            assert_eq!(winograd > 0, tuning.winograd_min_tiles.is_some());
            let storage = match net.f16_model() {
                None => Storage::F32,
                Some(m) => Storage::F16(m),
            };
            let expect = reference_forward_planned(
                &graph,
                &weights,
                &corners,
                rvi.as_deref(),
                storage,
                net.algos(),
            )
            .unwrap();
            assert!(out.iter().any(|v| *v != 0.0));
            assert_eq!(
                bits_equal(&out, &expect),
                0,
                "{model:?} {size} {precision:?} {winograd} Winograd convs"
            );
        }
    }
    gpu.finish();
}

/// One full-size case: LFSN-Direct at 256 x 256 (47 GFLOP on each side, less where Winograd).
#[test]
fn direct_256_matches_the_reference() {
    let gpu = gpu();
    let graph = Graph::new(Model::Direct, 256, 256, 0).unwrap();
    let weights = Weights::he_init(Model::Direct, 0, 21);
    let corners = pseudo_random(16 * 256 * 256, 22, 0.0, 1.0);
    // The device's own plan: on lavapipe the 64 x 64 and larger layers run Winograd.
    let mut net = GpuNet::new(&gpu.device, graph.clone(), &weights, Precision::F16).unwrap();
    let (out, _) = net.run(&corners, None).unwrap();
    let storage = Storage::F16(net.f16_model().unwrap());
    let expect =
        reference_forward_planned(&graph, &weights, &corners, None, storage, net.algos()).unwrap();
    assert_eq!(bits_equal(&out, &expect), 0);
    gpu.finish();
}
