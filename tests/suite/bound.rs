//! Error-bounded light fields: pixel-list rays against whole views (bit-exact, on both backends),
//! the probe pattern, the choice of tiles, and the bound end to end on synthesised views,
//! including a small bright structure that bilinear blending misplaces.

use crate::common;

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
    out.extend_from_within(..n / 10);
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

/// `select_tiles` with probe blocks of 8 and the given rules.
fn sel(
    grid: &TileGrid,
    samples: &[([u32; 2], ProbeSample)],
    edges: &[([u32; 2], ProbeSample)],
    bound: &ErrorBound,
    confidence_z: f64,
    defect_multiple: f64,
    whole_view_share: f64,
) -> Selection {
    let rules = lfsn::bound::SelectionRules {
        block: 8,
        confidence_z,
        defect_multiple,
        whole_view_share,
    };
    // Each probe stands for its block of 8 x 8 pixels.
    let weighted: Vec<([u32; 2], f64, ProbeSample)> =
        samples.iter().map(|&(at, s)| (at, 64.0, s)).collect();
    select_tiles(grid, &rules, &weighted, edges, bound)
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
    // One probe a tile, 4 pixels into it, of a pattern of 8 x 8 blocks.
    let at = |t: u32| [t % 4 * 16 + 4, t / 4 * 16 + 4];
    let mut samples: Vec<([u32; 2], ProbeSample)> =
        (0..12).map(|t| (at(t), sample(3.0, 1.0))).collect();
    samples[5].1 = sample(300.0, 12.0);
    samples[7].1 = sample(150.0, 9.0);
    let floor = |p: f64| ErrorBound {
        min_psnr_db: Some(p),
        max_error: None,
    };
    // A floor the probes meet: nothing.
    assert_eq!(
        sel(&grid, &samples, &[], &floor(10.0), 0.0, 0.0, 0.5),
        Selection::Nothing
    );
    // Once 5 and 7 are exact the rest has mse 3 * 10 / 36: a floor just under it picks them,
    // largest first, and stops.
    let rest = 3.0 * 10.0 / 36.0;
    let just = 10.0 * (255.0f64 * 255.0 / (rest * 1.01)).log10();
    assert_eq!(
        sel(&grid, &samples, &[], &floor(just), 0.0, 0.0, 0.5),
        Selection::Tiles(vec![5, 7])
    );
    // Only 5 fails a floor that 7's error fits in.
    let with7 = (3.0 * 10.0 + 150.0) / 36.0;
    let f = 10.0 * (255.0f64 * 255.0 / (with7 * 1.01)).log10();
    assert_eq!(
        sel(&grid, &samples, &[], &floor(f), 0.0, 0.0, 0.5),
        Selection::Tiles(vec![5])
    );
    // A probe above the largest error condemns the tiles its block and their neighbours meet:
    // the probe of tile 5 lies in block (2, 2), whose neighbours reach into tiles 0, 1, 4, 5.
    let max8 = ErrorBound {
        min_psnr_db: None,
        max_error: Some(8.0),
    };
    let max10 = ErrorBound {
        max_error: Some(10.0),
        ..max8
    };
    assert_eq!(
        sel(&grid, &samples, &[], &max10, 0.0, 0.0, 0.5),
        Selection::Tiles(vec![0, 1, 4, 5])
    );
    assert_eq!(
        sel(&grid, &samples, &[], &max8, 0.0, 0.0, 1.0),
        Selection::Tiles(vec![0, 1, 2, 3, 4, 5, 6, 7])
    );
    // More than the whole-view share: the whole view; a floor only the whole view meets too.
    assert_eq!(
        sel(&grid, &samples, &[], &max8, 0.0, 0.0, 0.5),
        Selection::View
    );
    assert_eq!(
        sel(&grid, &samples, &[], &floor(99.0), 0.0, 0.0, 0.5),
        Selection::View
    );
    assert_eq!(
        sel(&grid, &[], &[], &floor(99.0), 0.0, 0.0, 0.5),
        Selection::Nothing
    );
    // The confidence bound asks for more than the estimate: two standard errors of the ten
    // remaining probes (all equal, so none) change nothing; uneven ones do.
    assert_eq!(
        sel(&grid, &samples, &[], &floor(just), 2.0, 0.0, 0.5),
        Selection::Tiles(vec![5, 7])
    );
    let mut uneven = samples.clone();
    uneven[0].1 = sample(0.0, 0.0);
    uneven[1].1 = sample(6.0, 1.5);
    assert_eq!(
        sel(&grid, &uneven, &[], &floor(just), 0.0, 0.0, 0.5),
        Selection::Tiles(vec![5, 7])
    );
    assert_eq!(
        sel(&grid, &uneven, &[], &floor(just), 2.0, 0.0, 1.0),
        Selection::Tiles(vec![1, 5, 7])
    );
    // A defect: under a floor whose root mean square error is 255 / 10^(60/20) = 0.255, a probe
    // 4 times above it condemns its neighbourhood as a largest error would.
    let mut defect = samples.clone();
    for s in defect.iter_mut() {
        s.1 = sample(0.0, 0.0);
    }
    defect[5].1 = sample(12.0, 2.0);
    assert_eq!(
        sel(&grid, &defect, &[], &floor(60.0), 0.0, 4.0, 1.0),
        Selection::Tiles(vec![0, 1, 4, 5])
    );
    assert_eq!(
        sel(&grid, &defect, &[], &floor(20.0), 0.0, 4.0, 1.0),
        Selection::Nothing
    );
}

/// A faint head-sized ellipsoid of soft tissue with a bright tumour (radius 2.5 voxels) off its
/// centre, or without the tumour.
fn tumour_volume(with_tumour: bool) -> Arc<Volume> {
    let t = [33.0f32, 17.0, 30.0];
    Arc::new(
        Volume::from_fn([48, 48, 48], [1.0; 3], "tumour", |x, y, z| {
            let p = [x as f32, y as f32, z as f32];
            let d2 = |c: [f32; 3], r: [f32; 3]| {
                (0..3).map(|a| ((p[a] - c[a]) / r[a]).powi(2)).sum::<f32>()
            };
            if with_tumour && d2(t, [2.5; 3]) <= 1.0 {
                1.0
            } else if d2([23.5; 3], [20.0, 22.0, 18.0]) <= 1.0 {
                0.3
            } else {
                0.0
            }
        })
        .unwrap(),
    )
}

fn tumour_tf() -> TransferFunction {
    common::tf_points(&[
        (0.0, [0.0, 0.0, 0.0, 0.0]),
        (0.2, [0.0, 0.0, 0.0, 0.0]),
        (0.3, [0.5, 0.5, 0.6, 0.03]),
        (0.4, [0.0, 0.0, 0.0, 0.0]),
        (0.8, [0.0, 0.0, 0.0, 0.0]),
        (0.9, [1.0, 0.95, 0.3, 0.95]),
        (1.0, [1.0, 0.95, 0.3, 0.95]),
    ])
}

/// The largest per-channel error (8-bit units) of `img` over the tumour's footprint: the pixels
/// where the ray-cast view with the tumour differs from the one without by more than 32.
fn footprint_error(img: &[[f32; 4]], truth: &[[f32; 4]], clean: &[[f32; 4]]) -> (f64, usize) {
    let e = |a: &[f32; 4], b: &[f32; 4]| {
        (0..3)
            .map(|c| (f64::from(a[c]) - f64::from(b[c])).abs() * 255.0)
            .fold(0.0, f64::max)
    };
    let mut worst = 0.0f64;
    let mut n = 0;
    for ((s, t), c) in img.iter().zip(truth).zip(clean) {
        if e(t, c) > 32.0 {
            n += 1;
            worst = worst.max(e(s, t));
        }
    }
    (worst, n)
}

/// The tumour case: bilinear blending and the network misplace or blur a small bright
/// structure; with a largest-error bound every returned view shows it within the bound.
#[test]
fn bound_restores_a_small_bright_tumour() {
    let gpu = gpu();
    let (volume, clean_volume) = (tumour_volume(true), tumour_volume(false));
    let tf = tumour_tf();
    let base = Rig::framing(volume.extent_mm(), 64);
    let rig = Rig {
        spacing: base.spacing * 3.0,
        azimuth_deg: 20.0,
        elevation_deg: 10.0,
        ..base
    };
    let march = MarchSettings::default();
    let all: Vec<usize> = (0..VIEWS).collect();
    let mut rc = Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let (truth, _) = rc.render(&rig, &all, &march, &tf).unwrap();
    let (clean, _) = Raycaster::vulkan(&gpu.device, &clean_volume)
        .unwrap()
        .render(&rig, &all, &march, &tf)
        .unwrap();
    let px = (rig.width * rig.height) as usize;
    let view = |img: &[[f32; 4]], v: usize| img[v * px..(v + 1) * px].to_vec();
    let corners: Vec<Vec<[f32; 4]>> = CORNERS.iter().map(|&c| view(&truth, c)).collect();
    let c: Vec<&[[f32; 4]]> = corners.iter().map(Vec::as_slice).collect();
    let bilinear: Vec<Vec<[f32; 4]>> = inner_views()
        .map(|v| bilinear_view([c[0], c[1], c[2], c[3]], v))
        .collect();
    let weights = lfsn::net::Weights::open(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/phantom-head-direct.safetensors"
    )))
    .unwrap();
    let graph = lfsn::net::Graph::new(weights.model, 64, 64, weights.rvi_count).unwrap();
    let input = lfsn::net::prepare_corners(&c, &weights, px);
    let precision = lfsn::net::fastest_precision(&gpu.device).unwrap();
    let mut net = lfsn::net::GpuNet::new(&gpu.device, graph, &weights, precision).unwrap();
    let network = lfsn::net::finish_views(&net.run(&input, None).unwrap().0, &weights, px);
    let bound = ErrorBound {
        min_psnr_db: None,
        max_error: Some(16.0),
    };
    let settings = lfsn::bound::BoundSettings {
        bound: Some(bound),
        probes: ProbePattern { block: 2, seed: 1 },
        tile: 8,
        ..Default::default()
    };
    for (name, synthesised) in [("bilinear", bilinear), ("network", network)] {
        let targets: Vec<usize> = inner_views().collect();
        let before: Vec<(f64, usize)> = synthesised
            .iter()
            .zip(&targets)
            .map(|(img, &v)| footprint_error(img, &view(&truth, v), &view(&clean, v)))
            .collect();
        let mut views = synthesised.clone();
        let mut list: Vec<(usize, &mut [[f32; 4]])> = targets
            .iter()
            .copied()
            .zip(views.iter_mut().map(Vec::as_mut_slice))
            .collect();
        let report = bound_views(&mut rc, &rig, &march, &tf, &mut list, &settings).unwrap();
        let after: Vec<(f64, usize)> = views
            .iter()
            .zip(&targets)
            .map(|(img, &v)| footprint_error(img, &view(&truth, v), &view(&clean, v)))
            .collect();
        let worst_before = before.iter().map(|b| b.0).fold(0.0, f64::max);
        let worst_after = after.iter().map(|b| b.0).fold(0.0, f64::max);
        let worst_psnr = views
            .iter()
            .zip(&targets)
            .map(|(img, &v)| psnr(img, &view(&truth, v)))
            .fold(f64::INFINITY, f64::min);
        eprintln!(
            "{name}: tumour error up to {worst_before:.1} -> {worst_after:.1}; worst view {worst_psnr:.1} dB; {} views and {} tiles ray cast",
            report.rerendered_views, report.rerendered_tiles
        );
        assert!(
            before.iter().all(|b| b.1 >= 4),
            "{name}: the tumour is not visible in every ray-cast view: {before:?}"
        );
        assert!(
            worst_before > 100.0,
            "{name}: without the bound the tumour is not missed ({worst_before:.1}): the case tests nothing"
        );
        for (v, a) in targets.iter().zip(&after) {
            assert!(
                a.0 <= 16.0,
                "{name}: view {v} shows the tumour {:.1} off with the bound",
                a.0
            );
        }
        assert!(report
            .views
            .iter()
            .all(|r| r.meets_bound && r.after.max <= 16.0));
    }
    gpu.finish();
}

/// The bound end to end on bilinear blending of the head phantom, on both backends: estimates
/// at the probes as measured directly; ray-cast tiles bit-identical to ray casting; every other
/// pixel untouched; every view meets the bound at its probes; without a bound nothing changes.
#[test]
fn bound_replaces_failing_tiles_with_ray_cast_pixels() {
    let gpu = gpu();
    let volume = head(64);
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 48);
    let march = MarchSettings::default();
    let all: Vec<usize> = (0..VIEWS).collect();
    let targets: Vec<usize> = inner_views().collect();
    let px = (rig.width * rig.height) as usize;
    for backend in ["vulkan", "reference"] {
        let mut rc = match backend {
            "vulkan" => Raycaster::vulkan(&gpu.device, &volume).unwrap(),
            _ => Raycaster::reference(volume.clone()),
        };
        let (truth, _) = rc.render(&rig, &all, &march, &tf).unwrap();
        let c: Vec<&[[f32; 4]]> = CORNERS
            .iter()
            .map(|&v| &truth[v * px..(v + 1) * px])
            .collect();
        let blended: Vec<Vec<[f32; 4]>> = targets
            .iter()
            .map(|&v| bilinear_view([c[0], c[1], c[2], c[3]], v))
            .collect();
        let run = |rc: &mut Raycaster, bound: Option<ErrorBound>, plain: bool| {
            let mut views = blended.clone();
            let mut list: Vec<(usize, &mut [[f32; 4]])> = targets
                .iter()
                .copied()
                .zip(views.iter_mut().map(Vec::as_mut_slice))
                .collect();
            // `plain`: the probes' estimate alone, no edge probes, no defect rule.
            let defaults = lfsn::bound::BoundSettings::default();
            let settings = lfsn::bound::BoundSettings {
                bound,
                tile: 12,
                confidence_z: if plain { 0.0 } else { defaults.confidence_z },
                defect_multiple: if plain { 0.0 } else { defaults.defect_multiple },
                edge_probes: !plain,
                ..defaults
            };
            let report = bound_views(rc, &rig, &march, &tf, &mut list, &settings).unwrap();
            (views, report)
        };
        // Probes alone: nothing changes; the estimate is the probes' error.
        let (same, report) = run(&mut rc, None, true);
        assert_eq!(same, blended);
        assert_eq!(report.rerendered_views + report.rerendered_tiles, 0);
        for (r, img) in report.views.iter().zip(&blended) {
            let probes = probe_pixels(rig.width, rig.height, r.view, ProbePattern::default());
            assert_eq!(r.probe_error.probes, probes.len());
            let sq: f64 = probes
                .iter()
                .map(|p| {
                    let i = (p.y * rig.width + p.x) as usize;
                    ProbeSample::of(img[i], truth[r.view * px + i]).squared
                })
                .sum();
            let mse = sq / (3 * probes.len()) as f64;
            assert!(
                (r.probe_error.mse - mse).abs() <= 1e-9 * mse.max(1.0),
                "view {}",
                r.view
            );
            assert_eq!(r.after, r.probe_error);
        }
        let worst_estimate = report
            .views
            .iter()
            .map(|r| r.probe_error.psnr_db)
            .fold(f64::INFINITY, f64::min);
        assert!(
            worst_estimate < 30.0,
            "bilinear blending looks too good: {worst_estimate}"
        );
        // A floor of 35 dB: tiles and whole views are ray cast.
        let bound = ErrorBound {
            min_psnr_db: Some(35.0),
            max_error: None,
        };
        for plain in [true, false] {
            let (bounded, report) = run(&mut rc, Some(bound), plain);
            if plain {
                assert!(report.rerendered_tiles > 0, "{backend}: no tile ray cast");
            }
            assert!(report.rerendered_tiles + report.rerendered_views > 0);
            assert_eq!(report.failing_views, 0);
            for ((r, img), old) in report.views.iter().zip(&bounded).zip(&blended) {
                let t = &truth[r.view * px..(r.view + 1) * px];
                assert!(r.meets_bound && r.after.psnr_db >= 35.0, "{backend}: {r:?}");
                let grid = TileGrid {
                    tile: 12,
                    width: rig.width,
                    height: rig.height,
                };
                let mut redone = vec![r.rerendered == Rerendered::View; px];
                for &tile in &r.tiles {
                    let ([x0, x1], [y0, y1]) = grid.rect(tile);
                    for y in y0..y1 {
                        for x in x0..x1 {
                            redone[(y * rig.width + x) as usize] = true;
                        }
                    }
                }
                let n = redone.iter().filter(|&&d| d).count() as u64;
                assert_eq!(n, r.rerendered_pixels);
                for i in 0..px {
                    let want = if redone[i] { t[i] } else { old[i] };
                    assert_eq!(img[i], want, "{backend}: view {} pixel {i}", r.view);
                }
            }
        }
    }
    gpu.finish();
}

/// Bad calls name the problem; an empty volume's exact synthesis needs nothing ray cast.
#[test]
fn bound_rejects_bad_calls_and_passes_exact_views() {
    let volume = Arc::new(Volume::from_fn([16, 16, 16], [1.0; 3], "empty", |_, _, _| 0.0).unwrap());
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 16);
    let march = MarchSettings::default();
    let mut rc = Raycaster::reference(volume);
    let strict = lfsn::bound::BoundSettings {
        bound: Some(ErrorBound {
            min_psnr_db: Some(99.0),
            max_error: Some(0.0),
        }),
        probes: ProbePattern { block: 1, seed: 0 },
        ..Default::default()
    };
    let mut a = vec![[0.0f32; 4]; 256];
    let mut b = vec![[0.0f32; 4]; 256];
    let r = bound_views(
        &mut rc,
        &rig,
        &march,
        &tf,
        &mut [(7, &mut a), (8, &mut b)],
        &strict,
    )
    .unwrap();
    assert_eq!(r.rerendered_views + r.rerendered_tiles, 0);
    assert!(r
        .views
        .iter()
        .all(|v| v.probe_error.probes == 256 && v.probe_error.psnr_db == 100.0));
    let ok = [(7, 256)];
    for (what, shape, settings) in [
        ("pixels", &[(7, 255)][..], strict),
        ("given once", &[(7, 256), (7, 256)][..], strict),
        ("view index", &[(36, 256)][..], strict),
        (
            "tile",
            &ok[..],
            lfsn::bound::BoundSettings { tile: 0, ..strict },
        ),
        (
            "probe block",
            &ok[..],
            lfsn::bound::BoundSettings {
                probes: ProbePattern { block: 0, seed: 0 },
                ..strict
            },
        ),
        (
            "share",
            &ok[..],
            lfsn::bound::BoundSettings {
                whole_view_share: 0.0,
                ..strict
            },
        ),
    ] {
        let mut images: Vec<Vec<[f32; 4]>> =
            shape.iter().map(|&(_, n)| vec![[0.0; 4]; n]).collect();
        let mut views: Vec<(usize, &mut [[f32; 4]])> = shape
            .iter()
            .zip(images.iter_mut())
            .map(|(&(v, _), img)| (v, img.as_mut_slice()))
            .collect();
        let e = bound_views(&mut rc, &rig, &march, &tf, &mut views, &settings).unwrap_err();
        assert!(e.to_string().contains(what), "{what}: {e}");
    }
}

/// `synth --max-error` for every method: the light field's JSON reports each synthesised view's
/// probe error, what was ray cast and the time; bad bounds and --inputs are refused by name.
#[test]
fn synth_reports_and_meets_the_bound() {
    let dir = common::scratch_dir("bound", "synth");
    let scene = dir.join("small.toml");
    std::fs::write(
        &scene,
        "[volume]\nsource = \"phantom:head:48\"\n[rig]\nsize = 32\n",
    )
    .unwrap();
    let scene = scene.to_str().unwrap();
    let weights = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/phantom-head-direct.safetensors"
    );
    for (method, extra) in [
        ("bilinear", vec![]),
        ("layers", vec!["--layers", "4"]),
        ("lfsn", vec!["--weights", weights]),
    ] {
        let out = dir.join(method);
        let mut args = vec![
            "synth",
            "--method",
            method,
            "--scene",
            scene,
            "--max-error",
            "40dB,48",
            "--probe-block",
            "4",
            "--bound-tile",
            "8",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ];
        args.extend(extra);
        let o = common::lfsn_output(&args);
        assert!(
            o.status.success(),
            "{method}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v = common::json_of(&o);
        let file: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("lightfield.json")).unwrap())
                .unwrap();
        assert_eq!(
            file["bound"], v["bound"],
            "{method}: the file's report differs"
        );
        let b = &v["bound"];
        let views = b["views"].as_array().unwrap();
        // Layers synthesise every view but the 4 corner sources; the others the 32 inner views.
        assert_eq!(views.len(), 32, "{method}");
        assert_eq!(b["settings"]["bound"]["min_psnr_db"], 40.0);
        assert_eq!(b["settings"]["probes"]["block"], 4);
        for r in views {
            // One probe per block of 4 x 4, two in a block that holds an edge and other pixels.
            let strata = r["probe_error"]["probes"].as_u64().unwrap();
            assert!((64..=128).contains(&strata), "{method}: {r}");
            assert_eq!(r["meets_bound"], true, "{method}: {r}");
            assert!(
                r["after"]["psnr_db"].as_f64().unwrap() >= 40.0,
                "{method}: {r}"
            );
            assert!(r["after"]["max"].as_f64().unwrap() <= 48.0, "{method}: {r}");
            assert!(["nothing", "tiles", "view"].contains(&r["rerendered"].as_str().unwrap()));
        }
        let t = &b["timings"];
        // The stratified probes, and the strongest edges' probes on top.
        let count = |k: &str| -> u64 {
            views
                .iter()
                .map(|r| r[k].as_u64().or(r["probe_error"][k].as_u64()).unwrap())
                .sum()
        };
        let probed = count("probes") + count("edge_probes");
        assert!(t["probes_ms"].as_f64().unwrap() > 0.0 && t["probe_rays"] == probed);
        assert!(t["total_ms"].as_f64().unwrap() >= t["rerender_ms"].as_f64().unwrap());
        // The views' shares of the time add up to the probes' and the ray casting's.
        let shares: f64 = views.iter().map(|r| r["ms"].as_f64().unwrap()).sum();
        let (p_ms, r_ms) = (
            t["probes_ms"].as_f64().unwrap(),
            t["rerender_ms"].as_f64().unwrap(),
        );
        assert!(
            shares >= p_ms * 0.999 && shares <= (p_ms + r_ms) * 1.001,
            "{shares} {p_ms} {r_ms}"
        );
        if method != "layers" {
            assert!(
                b["rerendered_tiles"].as_u64().unwrap() + b["rerendered_views"].as_u64().unwrap()
                    > 0,
                "{method}: nothing ray cast"
            );
        }
    }
    // A bare number is the largest per-channel error.
    let out = dir.join("bare");
    let o = common::lfsn_output(&[
        "synth",
        "--method",
        "bilinear",
        "--scene",
        scene,
        "--max-error",
        "40",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && err.contains("bound largest error 40"),
        "{err}"
    );
    for (args, want) in [
        (vec!["--max-error", "forty"], "PSNR floor"),
        (vec!["--max-error", "300"], "0..=255"),
        (vec!["--probe-block", "0"], "probe block"),
        (vec!["--max-error", "40dB", "--bound-tile", "0"], "tile"),
    ] {
        let mut all = vec!["synth", "--method", "bilinear", "--scene", scene];
        all.extend(args.iter().copied());
        let o = common::lfsn_output(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{args:?}: {err}");
    }
    let o = common::lfsn_output(&[
        "synth",
        "--weights",
        weights,
        "--inputs",
        "/nonexistent.safetensors",
        "--max-error",
        "40dB",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("need --scene"), "{err}");
}

/// The engine: the bound is a setting; each frame reports which views and tiles were ray cast,
/// and a ray-cast frame (no weights, no layers) has nothing to probe.
#[test]
fn engine_bounds_every_frame_and_reports_it() {
    use lfsn::engine::{Engine, EngineConfig};
    let dir = common::scratch_dir("bound", "engine");
    let scene = dir.join("small.toml");
    std::fs::write(
        &scene,
        "[volume]\nsource = \"phantom:head:48\"\n[rig]\nsize = 32\n",
    )
    .unwrap();
    let mut e = Engine::new(EngineConfig {
        settings: common::settings(),
        ..Default::default()
    })
    .unwrap();
    e.load_scene(scene.to_str().unwrap()).unwrap();
    let mut truth = vec![0.0f32; e.frame_len().unwrap()];
    e.render_frame(&mut truth).unwrap();
    assert!(e.last_bound_report().is_none());
    let strict = lfsn::bound::BoundSettings {
        bound: Some(ErrorBound {
            min_psnr_db: Some(45.0),
            max_error: Some(4.0),
        }),
        probes: ProbePattern { block: 4, seed: 3 },
        tile: 8,
        ..Default::default()
    };
    e.set_bound(Some(strict)).unwrap();
    let mut frame = vec![0.0f32; truth.len()];
    let t = e.render_frame(&mut frame).unwrap();
    assert_eq!(
        e.last_bound_report().unwrap().views.len(),
        0,
        "a ray-cast frame was probed"
    );
    assert_eq!(frame, truth);
    assert!(t.bound_ms >= 0.0);
    e.load_weights(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/phantom-head-direct.safetensors"
    )))
    .unwrap();
    for layered in [None, Some(4)] {
        e.set_layered(layered).unwrap();
        let t = e.render_frame(&mut frame).unwrap();
        let r = e.last_bound_report().unwrap();
        assert_eq!(r.views.len(), 32, "{layered:?}");
        assert_eq!(r.failing_views, 0, "{layered:?}");
        assert!(t.bound_ms > 0.0 && t.total_ms >= t.bound_ms);
        let px = 32 * 32 * 4;
        for v in &r.views {
            assert!(v.meets_bound && v.after.max <= 4.0, "{layered:?}: {v:?}");
            if v.rerendered == Rerendered::View {
                assert_eq!(
                    frame[v.view * px..(v.view + 1) * px],
                    truth[v.view * px..(v.view + 1) * px]
                );
            }
        }
        if layered.is_none() {
            assert!(
                r.rerendered_tiles + r.rerendered_views > 0,
                "the network met 45 dB everywhere?"
            );
        }
    }
    let bad = lfsn::bound::BoundSettings { tile: 0, ..strict };
    assert!(e
        .set_bound(Some(bad))
        .unwrap_err()
        .to_string()
        .contains("tile"));
    e.set_bound(None).unwrap();
    e.render_frame(&mut frame).unwrap();
    assert!(e.last_bound_report().is_none());
}

/// Edge probes: one per block that holds an edge of the synthesised view, on it; none in flat
/// blocks. They judge the largest error (and defects), not the mean squared error.
#[test]
fn edge_probes_sit_on_edges_and_judge_the_largest_error() {
    // A 32 x 16 view, dark left of x = 13, bright from it.
    let img: Vec<[f32; 4]> = (0..32 * 16)
        .map(|i| {
            if i % 32 >= 13 {
                [0.8, 0.8, 0.8, 1.0]
            } else {
                [0.0; 4]
            }
        })
        .collect();
    let e = lfsn::bound::edge_probes(&img, 32, 16, 4, 8);
    // Blocks x 8..16 of both rows hold the edge (x 12 and 13 have a gradient); the others are flat.
    assert_eq!(e.len(), 2, "{e:?}");
    for p in &e {
        assert!(
            p.view == 4 && (12..=13).contains(&p.x) && (8..16).contains(&p.x),
            "{p:?}"
        );
    }
    assert!(lfsn::bound::edge_probes(&[[0.5; 4]; 64], 8, 8, 0, 4).is_empty());
    let grid = TileGrid {
        tile: 8,
        width: 32,
        height: 16,
    };
    let strata: Vec<([u32; 2], ProbeSample)> = (0..8)
        .map(|t| ([t % 4 * 8 + 1, t / 4 * 8 + 1], sample(0.0, 0.0)))
        .collect();
    let edge = [([13u32, 2u32], sample(3.0 * 100.0 * 100.0, 100.0))];
    let max50 = ErrorBound {
        min_psnr_db: None,
        max_error: Some(50.0),
    };
    let floor = ErrorBound {
        min_psnr_db: Some(30.0),
        max_error: None,
    };
    // Above the largest error: its block (8..16, 0..8) and the blocks around it.
    assert_eq!(
        sel(&grid, &strata, &edge, &max50, 0.0, 0.0, 1.0),
        Selection::Tiles(vec![0, 1, 2, 4, 5, 6])
    );
    // Under a floor alone, without the defect rule, the strata are exact: nothing.
    assert_eq!(
        sel(&grid, &strata, &edge, &floor, 0.0, 0.0, 1.0),
        Selection::Nothing
    );
    assert_eq!(
        sel(&grid, &strata, &edge, &floor, 0.0, 4.0, 1.0),
        Selection::Tiles(vec![0, 1, 2, 4, 5, 6])
    );
}

/// Edge strata: a block that holds edge pixels and others gets a probe in each, standing for
/// its stratum's pixels; flat blocks keep `probe_pixels`' probe. The estimate of an error that
/// gathers on edges stays unbiased over seeds and spreads far less than the plain strata's.
#[test]
fn edge_strata_keep_the_estimate_unbiased_and_tighten_it() {
    use lfsn::bound::{view_probes, ProbeError, EDGE_GRADIENT};
    let (w, h) = (64u32, 48u32);
    // A bright disc on black: its rim is the edge.
    let img: Vec<[f32; 4]> = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f32 - 30.5, (i / w) as f32 - 22.0);
            if x * x + y * y < 17.0 * 17.0 {
                [0.7, 0.6, 0.5, 1.0]
            } else {
                [0.0; 4]
            }
        })
        .collect();
    let grad = |x: u32, y: u32| {
        let at = |x: u32, y: u32| img[(y * w + x) as usize];
        let (l, r) = (at(x.saturating_sub(1), y), at((x + 1).min(w - 1), y));
        let (u, d) = (at(x, y.saturating_sub(1)), at(x, (y + 1).min(h - 1)));
        (0..3)
            .map(|c| (r[c] - l[c]).abs().max((d[c] - u[c]).abs()))
            .fold(0.0f32, f32::max)
            * 255.0
    };
    let is_edge = |x: u32, y: u32| grad(x, y) >= EDGE_GRADIENT;
    let pattern = ProbePattern { block: 8, seed: 3 };
    let p = view_probes(&img, w, h, 7, pattern, true);
    assert_eq!(
        p,
        view_probes(&img, w, h, 7, pattern, true),
        "not reproducible"
    );
    let total: f64 = p.strata.iter().map(|s| s.1).sum();
    assert_eq!(total, f64::from(w * h), "the weights cover the view once");
    let plain = probe_pixels(w, h, 7, pattern);
    let mut split_blocks = 0;
    for (b, plain_probe) in plain.iter().enumerate() {
        let (bx, by) = (b as u32 % (w / 8) * 8, b as u32 / (w / 8) * 8);
        let inside = |q: &RayPixel| (bx..bx + 8).contains(&q.x) && (by..by + 8).contains(&q.y);
        let edges = (by..by + 8)
            .flat_map(|y| (bx..bx + 8).map(move |x| (x, y)))
            .filter(|&(x, y)| is_edge(x, y))
            .count() as f64;
        let mine: Vec<&(RayPixel, f64)> = p.strata.iter().filter(|s| inside(&s.0)).collect();
        if edges == 0.0 || edges == 64.0 {
            assert_eq!(mine, [&(*plain_probe, 64.0)], "block {b}");
        } else {
            split_blocks += 1;
            assert_eq!(mine.len(), 2, "block {b}: {mine:?}");
            assert!(!is_edge(mine[0].0.x, mine[0].0.y) && mine[0].1 == 64.0 - edges);
            assert!(is_edge(mine[1].0.x, mine[1].0.y) && mine[1].1 == edges);
        }
    }
    assert!(split_blocks >= 8, "{split_blocks} blocks hold the rim");
    for q in &p.edges {
        assert!(is_edge(q.x, q.y) && q.view == 7, "{q:?}");
        assert!(p.strata.iter().all(|s| s.0 != *q), "{q:?} probed twice");
    }
    // Without edge strata: the plain pattern, each probe standing for its block.
    let off = view_probes(&img, w, h, 7, pattern, false);
    assert!(off.edges.is_empty());
    assert_eq!(
        off.strata,
        plain.iter().map(|&q| (q, 64.0)).collect::<Vec<_>>()
    );
    // An error of 900 to 1,500 (squared, summed over R, G, B) on the rim, 0.5 elsewhere.
    let err = |x: u32, y: u32| {
        if is_edge(x, y) {
            900.0 + 600.0 * ((x * 7 + y * 13) % 11) as f64 / 10.0
        } else {
            0.5
        }
    };
    let truth = (0..w * h).map(|i| err(i % w, i / w)).sum::<f64>() / f64::from(3 * w * h);
    let estimate = |s: &[(RayPixel, f64)]| {
        let samples = s.iter().map(|(q, wt)| {
            (
                *wt,
                ProbeSample {
                    squared: err(q.x, q.y),
                    max: 0.0,
                },
            )
        });
        ProbeError::of_samples(samples, 0.0).mse
    };
    let stats = |edge_strata: bool| {
        let e: Vec<f64> = (0..400)
            .map(|seed| {
                let pattern = ProbePattern { block: 8, seed };
                estimate(&view_probes(&img, w, h, 7, pattern, edge_strata).strata)
            })
            .collect();
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        let var = e.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / e.len() as f64;
        (mean, var.sqrt())
    };
    let (mean, spread) = stats(true);
    let (plain_mean, plain_spread) = stats(false);
    assert!(
        (mean - truth).abs() < 0.01 * truth,
        "edge strata: {mean} against {truth}"
    );
    assert!(
        (plain_mean - truth).abs() < 0.2 * truth,
        "plain strata: {plain_mean} against {truth}"
    );
    assert!(
        spread < 0.25 * plain_spread,
        "spread {spread} against the plain strata's {plain_spread}"
    );
}
