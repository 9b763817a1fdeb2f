//! Error-bounded light fields: pixel-list rays against whole views (bit-exact, on both backends),
//! the probe pattern, the choice of tiles, and the bound end to end on synthesised views,
//! including a small bright structure that bilinear blending misplaces.

mod common;

use std::sync::Arc;

use common::{assert_close, diff, gpu};
use lfsn::bound::{
    bound_views, probe_pixels, select_tiles, ErrorBound, ProbePattern, ProbeSample, Rerendered,
    Selection, TileGrid,
};
use lfsn::eval::{bilinear_view, psnr};
use lfsn::render::{
    inner_views, ClipPlane, GlobalIllumination, Isosurface, MarchSettings, RayPixel, Raycaster,
    Rig, Shading, TransferFunction, CORNERS, MAX_CLIP_PLANES, VIEWS,
};
use lfsn::rng::SplitMix64;
use lfsn::volume::{Volume, Window};

fn head(n: usize) -> Arc<Volume> {
    Arc::new(Volume::open(&format!("phantom:head:{n}"), Window::Range).unwrap())
}

/// Marches with no effect, each effect, and all of them, with and without jitter.
fn marches() -> Vec<(&'static str, MarchSettings)> {
    let mut clip = [None; MAX_CLIP_PLANES];
    clip[0] = Some(ClipPlane {
        normal: [0.6, 0.0, 0.8],
        offset: 5.0,
    });
    let iso = Some(Isosurface {
        value: 0.45,
        color: [0.9, 0.8, 0.7],
        opacity: 1.0,
    });
    let plain = MarchSettings::default();
    vec![
        ("plain", plain),
        (
            "jitter, no skipping",
            MarchSettings {
                jitter_seed: Some(7),
                skip: false,
                ..plain
            },
        ),
        (
            "all effects",
            MarchSettings {
                clip,
                shading: Some(Shading::default()),
                iso,
                gi: Some(GlobalIllumination::default()),
                jitter_seed: Some(3),
                ..plain
            },
        ),
    ]
}

/// Random pixels of random views, some repeated, in no order.
fn random_pixels(rig: &Rig, n: usize, seed: u64) -> Vec<RayPixel> {
    let mut rng = SplitMix64::new(seed);
    let mut out: Vec<RayPixel> = (0..n)
        .map(|_| RayPixel {
            view: (rng.next_u64() % VIEWS as u64) as usize,
            x: (rng.next_u64() % u64::from(rig.width)) as u32,
            y: (rng.next_u64() % u64::from(rig.height)) as u32,
        })
        .collect();
    out.extend_from_slice(&out[..n / 10].to_vec());
    out
}

fn at(views: &[[f32; 4]], rig: &Rig, p: &RayPixel) -> [f32; 4] {
    let px = (rig.width * rig.height) as usize;
    views[p.view * px + (p.y * rig.width + p.x) as usize]
}

#[test]
fn listed_pixels_are_bit_identical_to_whole_views() {
    let gpu = gpu();
    let volume = head(64);
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig {
        width: 40,
        height: 24,
        azimuth_deg: 30.0,
        ..Rig::framing(volume.extent_mm(), 40)
    };
    let all: Vec<usize> = (0..VIEWS).collect();
    // More rays than one workgroup row, and a budget that makes rays cross dispatches.
    let pixels = random_pixels(&rig, 3000, 11);
    for (name, march) in marches() {
        let mut vk = Raycaster::vulkan(&gpu.device, &volume).unwrap();
        vk.gpu().unwrap().set_iteration_budget(7).unwrap();
        let mut rf = Raycaster::reference(volume.clone());
        let (whole_vk, _) = vk.render(&rig, &all, &march, &tf).unwrap();
        let (whole_rf, _) = rf.render(&rig, &all, &march, &tf).unwrap();
        let (list_vk, t) = vk.render_pixels(&rig, &pixels, &march, &tf).unwrap();
        let (list_rf, _) = rf.render_pixels(&rig, &pixels, &march, &tf).unwrap();
        assert!(t.dispatches > 1, "{name}: rays never crossed a dispatch");
        for (k, p) in pixels.iter().enumerate() {
            assert_eq!(list_vk[k], at(&whole_vk, &rig, p), "{name}: vulkan {p:?}");
            assert_eq!(
                list_rf[k],
                at(&whole_rf, &rig, p),
                "{name}: reference {p:?}"
            );
        }
        assert_close(name, diff(&list_vk, &list_rf));
        assert!(
            list_vk.iter().any(|c| c[3] > 0.1),
            "{name}: nothing visible"
        );
    }
    gpu.finish();
}

#[test]
fn listed_pixels_reject_bad_lists() {
    let volume = head(32);
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 16);
    let mut rf = Raycaster::reference(volume);
    let march = MarchSettings::default();
    for bad in [
        RayPixel {
            view: 36,
            x: 0,
            y: 0,
        },
        RayPixel {
            view: 0,
            x: 16,
            y: 0,
        },
        RayPixel {
            view: 0,
            x: 0,
            y: 16,
        },
    ] {
        let e = rf.render_pixels(&rig, &[bad], &march, &tf).unwrap_err();
        assert!(e.to_string().contains("outside"), "{bad:?}: {e}");
    }
    let (none, _) = rf.render_pixels(&rig, &[], &march, &tf).unwrap();
    assert!(none.is_empty());
}

#[test]
fn probes_are_one_per_block_at_seeded_places() {
    for (w, h, block) in [
        (64, 64, 8),
        (37, 21, 8),
        (5, 3, 8),
        (16, 16, 1),
        (100, 60, 64),
    ] {
        let p = ProbePattern { block, seed: 5 };
        let probes = probe_pixels(w, h, 9, p);
        let (bx, by) = (w.div_ceil(block), h.div_ceil(block));
        assert_eq!(probes.len() as u32, bx * by, "{w}x{h} / {block}");
        let mut hit = vec![0u32; (bx * by) as usize];
        for q in &probes {
            assert!(q.x < w && q.y < h && q.view == 9);
            hit[((q.y / block) * bx + q.x / block) as usize] += 1;
        }
        assert!(
            hit.iter().all(|&n| n == 1),
            "{w}x{h} / {block}: a block without its probe"
        );
        assert_eq!(probes, probe_pixels(w, h, 9, p), "not reproducible");
    }
    // Other seeds and other views place them elsewhere; block 1 probes every pixel.
    let a = probe_pixels(64, 64, 0, ProbePattern { block: 8, seed: 1 });
    let b = probe_pixels(64, 64, 0, ProbePattern { block: 8, seed: 2 });
    let c = probe_pixels(64, 64, 1, ProbePattern { block: 8, seed: 1 });
    let moved = |x: &[RayPixel], y: &[RayPixel]| {
        x.iter()
            .zip(y)
            .filter(|(p, q)| (p.x, p.y) != (q.x, q.y))
            .count()
    };
    assert!(moved(&a, &b) > 50 && moved(&a, &c) > 50);
    assert!(ProbePattern { block: 0, seed: 0 }.validate().is_err());
    assert!(ProbePattern { block: 65, seed: 0 }.validate().is_err());
}

#[test]
fn bound_parses_and_rejects() {
    let b = ErrorBound::parse("40dB").unwrap();
    assert_eq!((b.min_psnr_db, b.max_error), (Some(40.0), None));
    let b = ErrorBound::parse("8").unwrap();
    assert_eq!((b.min_psnr_db, b.max_error), (None, Some(8.0)));
    let b = ErrorBound::parse("38.5db, 12").unwrap();
    assert_eq!((b.min_psnr_db, b.max_error), (Some(38.5), Some(12.0)));
    for bad in [
        "",
        "dB",
        "40dB,41dB",
        "3,4",
        "-1",
        "256",
        "0dB",
        "nan",
        "inf dB",
        "40 decibels",
    ] {
        assert!(ErrorBound::parse(bad).is_err(), "{bad:?} accepted");
    }
}

fn sample(squared: f64, max: f64) -> ProbeSample {
    ProbeSample { squared, max }
}

#[test]
fn tiles_are_chosen_largest_error_first() {
    let grid = TileGrid {
        tile: 16,
        width: 64,
        height: 48,
    };
    assert_eq!(grid.count(), 12);
    // 12 probes, one a tile; total squared error 3 * 12 * mse.
    let mut samples: Vec<(usize, ProbeSample)> = (0..12).map(|t| (t, sample(3.0, 1.0))).collect();
    samples[5].1 = sample(300.0, 12.0);
    samples[7].1 = sample(150.0, 9.0);
    // A floor the probes meet: nothing.
    let loose = ErrorBound {
        min_psnr_db: Some(10.0),
        max_error: None,
    };
    assert_eq!(
        select_tiles(&grid, &samples, &loose, 0.5),
        Selection::Nothing
    );
    // mse budget 255^2 / 10^(p/10): pick 5, then 7, then stop where the rest fits.
    let rest = 3.0 * 10.0 / 36.0; // mse once 5 and 7 are exact
    let floor = 10.0 * (255.0f64 * 255.0 / (rest * 1.01)).log10();
    let b = ErrorBound {
        min_psnr_db: Some(floor),
        max_error: None,
    };
    assert_eq!(
        select_tiles(&grid, &samples, &b, 0.5),
        Selection::Tiles(vec![5, 7])
    );
    // The largest error picks every tile with a probe above it, whatever the floor.
    let b = ErrorBound {
        min_psnr_db: None,
        max_error: Some(8.0),
    };
    assert_eq!(
        select_tiles(&grid, &samples, &b, 0.5),
        Selection::Tiles(vec![5, 7])
    );
    // A floor no tile set but all meets: the whole view.
    let b = ErrorBound {
        min_psnr_db: Some(99.0),
        max_error: None,
    };
    assert_eq!(select_tiles(&grid, &samples, &b, 0.5), Selection::View);
    assert_eq!(select_tiles(&grid, &[], &b, 0.5), Selection::Nothing);
}
