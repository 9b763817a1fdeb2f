//! Ranked volume images on Vulkan against the reference: exact histograms, entropies within the
//! bound of log2, and approximate rank pooling bit-identical (the summation order is fixed).

use crate::common;

use lfsn::rank::{
    histogram_entropy, ranked_images, slice_histogram, Axis, GpuRanker, Order, RviSettings,
    SliceStack,
};
use lfsn::volume::{DeviceVolume, Volume, Window};

fn check(gpu: &common::Gpu, volume: &Volume, max_binding: Option<u64>) {
    let dv = DeviceVolume::upload(&gpu.device, volume, max_binding).unwrap();
    let ranker = GpuRanker::new(&gpu.device, &dv).unwrap();
    for axis in [Axis::X, Axis::Y, Axis::Z] {
        let stack = SliceStack::new(volume, axis);
        let h = ranker.histograms(&dv, axis).unwrap();
        let (hists, entropies) = (h.hists, h.entropies);
        assert_eq!(hists.len(), stack.len());
        for t in 0..stack.len() {
            assert_eq!(
                hists[t],
                slice_histogram(stack.slice(t)),
                "{} {axis:?} slice {t}: histogram",
                volume.source
            );
            // f32 log2 (Vulkan: 3 ULP, or 2^-21 absolute near 1) over 256 terms.
            let h = histogram_entropy(&hists[t]);
            assert!(
                (f64::from(entropies[t]) - h).abs() <= 1e-4,
                "{} {axis:?} slice {t}: entropy {} vs {h}",
                volume.source,
                entropies[t]
            );
        }
        for order in [Order::Axis, Order::Entropy] {
            let s = RviSettings {
                axis,
                order,
                count: 8.min(stack.len()),
                size: 40,
                exact: None,
            };
            let (g, _) = ranker.ranked_images(&dv, &s).unwrap();
            let r = ranked_images(volume, &s).unwrap();
            assert_eq!(
                g.orders, r.orders,
                "{} {axis:?} {order:?}: slice orders",
                volume.source
            );
            for (k, (a, b)) in g.images.iter().zip(&r.images).enumerate() {
                let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(
                    same,
                    "{} {axis:?} {order:?}: image {k} differs from the reference",
                    volume.source
                );
            }
        }
    }
}

#[test]
fn phantoms_match_reference_bit_for_bit() {
    let gpu = common::gpu();
    for spec in ["phantom:head:40", "phantom:torso:36"] {
        check(&gpu, &Volume::open(spec, Window::Range).unwrap(), None);
    }
    gpu.finish();
}

#[test]
fn mni_matches_reference_bit_for_bit() {
    let gpu = common::gpu();
    check(
        &gpu,
        &Volume::open(common::mni_path().to_str().unwrap(), Window::Range).unwrap(),
        None,
    );
    gpu.finish();
}

#[test]
fn chunked_volume_matches_reference() {
    let gpu = common::gpu();
    let v = Volume::open("phantom:torso:32", Window::Range).unwrap();
    let slice = (v.dims[0] * v.dims[1] * 4) as u64;
    check(&gpu, &v, Some(slice * 9));
    // The same in 8-bit quads.
    let data = v.data.iter().map(|&q| (q / 257) * 257).collect();
    let quads = Volume::from_u16(v.dims, v.spacing, data, "8-bit").unwrap();
    assert!(
        DeviceVolume::upload(&gpu.device, &quads, None)
            .unwrap()
            .quads
    );
    check(&gpu, &quads, Some(slice * 9));
    gpu.finish();
}

#[test]
fn constant_volume_and_exact_on_device_are_handled() {
    let gpu = common::gpu();
    let c = Volume::from_u16([8, 8, 8], [1.0; 3], vec![700; 512], "constant").unwrap();
    let dv = DeviceVolume::upload(&gpu.device, &c, None).unwrap();
    let ranker = GpuRanker::new(&gpu.device, &dv).unwrap();
    let (g, _) = ranker
        .ranked_images(
            &dv,
            &RviSettings {
                order: Order::Entropy,
                count: 8,
                size: 4,
                ..Default::default()
            },
        )
        .unwrap();
    assert!(g.images.iter().flatten().all(|&x| x == 0.0));
    let e = ranker.histograms(&dv, Axis::Z).unwrap().entropies;
    assert!(e.iter().all(|&x| x == 0.0));
    assert!(ranker
        .ranked_images(
            &dv,
            &RviSettings {
                count: 9,
                ..Default::default()
            }
        )
        .is_err());
    assert!(ranker
        .ranked_images(
            &dv,
            &RviSettings {
                exact: Some(Default::default()),
                ..Default::default()
            }
        )
        .is_err());
    drop((ranker, dv));
    gpu.finish();
}
