//! Layered synthesis: the layered ray caster against its reference twin, the layers composited
//! back into the source view, the reprojection kernel against its twin (bit-exact), accuracy
//! floors against ray casting the inner views, and the hard cases.

use crate::common;

use std::sync::Arc;

use common::{assert_close, diff, gpu, Gpu};
use lfsn::eval::psnr;
use lfsn::layered::{
    layer_front_alpha, layer_ranges, layer_tile_flags, reproject, reproject_seeded, tile_margins,
    Blend, GpuReprojector,
    Interpolation::{self, Bilinear, CatmullRom},
    LayeredSettings, LayeredSynth, Refinement, Reprojection, SourceLayout, SourceSet,
};
use lfsn::render::{
    inner_views, ClipPlane, GpuRaycaster,
    LayerTermination::{PerLayer, Ray},
    MarchSettings, Raycaster, Rig, Seeds, TransferFunction, CORNERS, MAX_CLIP_PLANES, SEED_NONE,
};
use lfsn::scene::Scene;
use lfsn::volume::{Volume, Window};

/// Composites one view's layers (layer-major) front to back.
fn composite(layers: &[[f32; 4]], px: usize) -> Vec<[f32; 4]> {
    let n = layers.len() / px;
    (0..px)
        .map(|p| {
            let mut acc = [0.0f32; 4];
            for k in 0..n {
                let l = layers[k * px + p];
                let keep = 1.0 - acc[3];
                for c in 0..4 {
                    acc[c] += keep * l[c];
                }
            }
            acc
        })
        .collect()
}

fn head_phantom() -> Arc<Volume> {
    Arc::new(Volume::open("phantom:head:64", Window::Range).expect("head phantom"))
}

fn scene_at(name: &str, size: u32) -> (Scene, Arc<Volume>, Rig) {
    let scene = Scene::open(name, &common::data_dir()).expect("scene");
    let volume = Arc::new(scene.load_volume().expect("volume"));
    let mut rig = scene.rig_for(volume.extent_mm());
    rig.width = size;
    rig.height = size;
    (scene, volume, rig)
}

#[test]
fn layered_render_matches_reference_across_dispatches() {
    let gpu = gpu();
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let base = Rig::framing(volume.extent_mm(), 48);
    let rig = Rig {
        azimuth_deg: 30.0,
        elevation_deg: 20.0,
        convergence: Some(base.distance),
        ..base
    };
    let shaded = MarchSettings {
        shading: Some(Default::default()),
        ..Default::default()
    };
    for (what, march, layers, termination) in [
        ("unshaded, 8 layers", MarchSettings::default(), 8),
        ("shaded, 5 layers", shaded, 5),
        (
            "no skipping, 3 layers",
            MarchSettings {
                skip: false,
                ..Default::default()
            },
            3,
        ),
    ]
    .map(|(w, m, l)| (w, m, l, PerLayer))
    .into_iter()
    .chain([
        (
            "ray termination, 6 layers",
            MarchSettings::default(),
            6,
            Ray,
        ),
        ("shaded, ray termination, 4 layers", shaded, 4, Ray),
    ]) {
        let mut rf = Raycaster::reference(volume.clone());
        let (b, pb, _) = rf
            .render_layers(&rig, &CORNERS, &march, &tf, layers, termination)
            .unwrap();
        for budget in [16384, 7] {
            let mut vk = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
            vk.set_iteration_budget(budget).unwrap();
            let (a, pa, _) = vk
                .render_layers(&rig, &CORNERS, &march, &tf, layers, termination)
                .unwrap();
            assert_eq!(pa, pb, "{what}: the slabs differ");
            assert_close(&format!("{what}, budget {budget}"), diff(&a, &b));
        }
        let px = (rig.width * rig.height) as usize;
        let visible = b
            .chunks(px)
            .filter(|l| l.iter().any(|p| p[3] > 0.0))
            .count();
        assert!(
            visible >= 2 * 4,
            "{what}: only {visible} non-empty layers of {}",
            4 * layers
        );
    }
    gpu.finish();
}

/// A view whose layers take more than one storage binding is ray cast a range of layers a
/// dispatch: each ray stops at the first slab past its range and resumes in the next. The
/// layers match the twin as the unsplit ones do, with both termination policies, an isosurface,
/// and the iteration budget cutting the rays inside the ranges too.
#[test]
fn layers_of_one_view_beyond_one_binding_match_the_reference() {
    let gpu = gpu();
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig {
        azimuth_deg: 30.0,
        elevation_deg: 20.0,
        ..Rig::framing(volume.extent_mm(), 48)
    };
    let layer_bytes = u64::from(rig.width * rig.height) * 16;
    let iso = MarchSettings {
        iso: Some(lfsn::render::Isosurface {
            value: 0.45,
            color: [0.9, 0.8, 0.7],
            opacity: 0.8,
        }),
        ..Default::default()
    };
    let layers = 16;
    for (what, march, termination) in [
        ("per-layer termination", MarchSettings::default(), PerLayer),
        ("ray termination", MarchSettings::default(), Ray),
        ("isosurface, per-layer termination", iso, PerLayer),
        ("isosurface, ray termination", iso, Ray),
    ] {
        let mut rf = Raycaster::reference(volume.clone());
        let (b, pb, _) = rf
            .render_layers(&rig, &CORNERS, &march, &tf, layers, termination)
            .unwrap();
        // 5 layers a binding: ranges of 5, 5, 5 and 1 layers a view.
        for budget in [16384, 7] {
            let limit = 5 * layer_bytes;
            let mut vk = GpuRaycaster::new(&gpu.device, &volume, Some(limit)).unwrap();
            vk.set_iteration_budget(budget).unwrap();
            let (a, pa, t) = vk
                .render_layers(&rig, &CORNERS, &march, &tf, layers, termination)
                .unwrap();
            assert_eq!(pa, pb, "{what}: the slabs differ");
            assert!(
                t.dispatches > 0 && u64::from(layers) * layer_bytes > limit,
                "{what}: the layers fit one binding"
            );
            assert_close(&format!("{what}, budget {budget}, split"), diff(&a, &b));
            // On the device, the same layers.
            vk.render_layers_on_device(&rig, &CORNERS, &march, &tf, layers, termination)
                .unwrap();
            let bytes = lfsn::gpu::read_buffer(&gpu.device, vk.output().unwrap()).unwrap();
            let got: &[[f32; 4]] = bytemuck::cast_slice(&bytes[..a.len() * 16]);
            assert_eq!(diff(got, &a).identical, 1.0, "{what}: on the device");
        }
        let px = (rig.width * rig.height) as usize;
        let deep = b
            .chunks(px * layers as usize)
            .all(|v| v[5 * px..].iter().any(|p| p[3] > 0.0));
        assert!(deep, "{what}: a view holds nothing past its first range");
    }
    gpu.finish();
}

/// The slabs follow the occupied cells of each frame's transfer function and isovalue: a ray
/// caster that keeps the last occupied box gives, frame after frame, the slabs and layers a
/// fresh one gives.
#[test]
fn slabs_follow_each_frames_transfer_function() {
    let gpu = gpu();
    // A bright ball and, across the volume, a dim one: a transfer function or isovalue that
    // keeps the dim one occupies a larger box of cells.
    let ball = |p: [f32; 3], c: [f32; 3]| (0..3).map(|a| (p[a] - c[a]).powi(2)).sum::<f32>() <= 9.0;
    let volume = Arc::new(
        Volume::from_fn([40, 40, 40], [1.0; 3], "two balls", |x, y, z| {
            let p = [x as f32, y as f32, z as f32];
            if ball(p, [8.0, 8.0, 8.0]) {
                1.0
            } else if ball(p, [32.0, 32.0, 32.0]) {
                0.5
            } else {
                0.0
            }
        })
        .unwrap(),
    );
    let rig = Rig::framing(volume.extent_mm(), 24);
    let bright = common::tf_points(&[
        (0.0, [0.0; 4]),
        (0.6, [0.0; 4]),
        (0.65, [1.0, 0.9, 0.6, 0.9]),
        (1.0, [1.0, 0.9, 0.6, 0.9]),
    ]);
    let both = common::tf_points(&[
        (0.0, [0.0; 4]),
        (0.3, [0.0; 4]),
        (0.35, [0.8, 0.8, 1.0, 0.7]),
        (1.0, [0.8, 0.8, 1.0, 0.7]),
    ]);
    let iso = |value| MarchSettings {
        iso: Some(lfsn::render::Isosurface {
            value,
            color: [0.9, 0.8, 0.7],
            opacity: 1.0,
        }),
        ..Default::default()
    };
    let plain = MarchSettings::default();
    let (iso_bright, iso_both) = (iso(0.75), iso(0.4));
    let empty = common::tf_points(&[(0.0, [0.0; 4]), (1.0, [0.0; 4])]);
    let mut kept = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
    let mut seen = Vec::new();
    for (what, tf, march) in [
        ("bright", &bright, &plain),
        ("both", &both, &plain),
        ("bright again", &bright, &plain),
        ("isosurface of the bright ball", &empty, &iso_bright),
        ("isosurface of both", &empty, &iso_both),
    ] {
        let (a, pa, _) = kept
            .render_layers(&rig, &CORNERS, march, tf, 6, Ray)
            .unwrap();
        let mut fresh = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
        let (b, pb, _) = fresh
            .render_layers(&rig, &CORNERS, march, tf, 6, Ray)
            .unwrap();
        assert_eq!(pa, pb, "{what}: the slabs differ");
        assert_eq!(diff(&a, &b).identical, 1.0, "{what}: the layers differ");
        seen.push(pa);
    }
    assert_ne!(
        seen[0], seen[1],
        "both transfer functions occupy the same cells"
    );
    assert_ne!(seen[3], seen[4], "both isovalues occupy the same cells");
    drop(kept);
    gpu.finish();
}

/// Compositing a view's layers gives the view back: within float rounding without early
/// termination or with ray termination, and within 1 - threshold (what the plain ray leaves
/// unmarched) with per-layer termination.
#[test]
fn recomposited_layers_give_back_the_view() {
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 40);
    let px = (rig.width * rig.height) as usize;
    let mut rf = Raycaster::reference(volume.clone());
    for (ert, bound) in [(1.0f32, 2e-6f32), (0.99, 0.01 + 2e-6), (0.9, 0.1 + 2e-6)] {
        let march = MarchSettings {
            early_termination: ert,
            ..Default::default()
        };
        let (plain, _) = rf.render(&rig, &[0, 14], &march, &tf).unwrap();
        for (layers, termination) in [(1, PerLayer), (4, PerLayer), (16, PerLayer), (16, Ray)] {
            let (l, _, _) = rf
                .render_layers(&rig, &[0, 14], &march, &tf, layers, termination)
                .unwrap();
            // Ray termination stops where the plain ray stops, up to the rounding of the
            // composited alpha at the threshold.
            let bound = if termination == Ray { 2e-6 } else { bound };
            for v in 0..2 {
                let back = composite(
                    &l[v * layers as usize * px..(v + 1) * layers as usize * px],
                    px,
                );
                let d = diff(&back, &plain[v * px..(v + 1) * px]);
                assert!(
                    d.max_abs <= bound,
                    "threshold {ert}, {layers} layers, {termination:?}, view {v}: {d:?}"
                );
                if layers == 1 && ert == 1.0 {
                    assert_eq!(d.identical, 1.0, "one layer is the plain ray: {d:?}");
                }
            }
        }
    }
}

#[test]
fn reprojection_kernel_is_bit_exact_against_its_twin() {
    let gpu = gpu();
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let base = Rig::framing(volume.extent_mm(), 37);
    let rigs = [
        base.clone(),
        Rig {
            width: 45,
            height: 29,
            spacing: base.spacing * 6.0,
            convergence: Some(base.distance * 0.8),
            azimuth_deg: 100.0,
            ..base
        },
    ];
    let mut rf = Raycaster::reference(volume.clone());
    let mut gr = GpuReprojector::new(&gpu.device).unwrap();
    let all: Vec<usize> = (0..36).collect();
    for rig in &rigs {
        let layouts = [
            (SourceLayout::grid(rig, &CORNERS).unwrap(), 6u32),
            (SourceLayout::grid(rig, &[7, 10, 25, 28, 14]).unwrap(), 3),
            (SourceSet::Centre.layout(rig, rf.volume_shape()).unwrap(), 4),
        ];
        for (layout, layers) in layouts {
            let sources = &layout.set;
            let src = &layout.rig;
            let march = MarchSettings::default();
            let (l, planes, _) = rf
                .render_layers(src, &layout.views, &march, &tf, layers, PerLayer)
                .unwrap();
            let buf =
                lfsn::gpu::upload_buffer(&gpu.device, "layers", bytemuck::cast_slice(&l)).unwrap();
            let images = (layout.views.len() as u32) * layers;
            let src_px = (src.width * src.height) as usize;
            let front = layer_front_alpha(&l, src_px, layers as usize);
            let got_front = gr
                .front_alpha(
                    &buf,
                    [src.width, src.height],
                    layout.views.len() as u32,
                    layers,
                )
                .unwrap();
            assert_eq!(
                got_front, front,
                "front alpha, {sources:?}, {layers} layers"
            );
            assert!(front.iter().any(|&u| u > 0.0), "no layer behind another");
            for interpolation in [Bilinear, CatmullRom] {
                let r =
                    Reprojection::from_layout(rig, &planes, &layout, &all, interpolation).unwrap();
                assert!(!r.is_row(), "a 6 x 6 grid has vertical parallax");
                let case = format!("{sources:?}, {layers} layers, {interpolation:?}");
                let flags = gr
                    .tile_flags(&buf, [src.width, src.height], images, interpolation)
                    .unwrap();
                let want_flags = layer_tile_flags(
                    &l,
                    src.width as usize,
                    src.height as usize,
                    images as usize,
                    tile_margins(interpolation),
                );
                assert_eq!(flags, want_flags, "tile flags, {case}");
                assert!(
                    want_flags.contains(&0.0) && want_flags.contains(&1.0),
                    "tile flags all alike"
                );
                // The target tiles' layer ranges: some tiles see nothing, some not every layer.
                let ranges = gr.layer_ranges(&r, &buf).unwrap();
                assert_eq!(
                    ranges,
                    layer_ranges(&r, &want_flags),
                    "layer ranges, {case}"
                );
                assert!(ranges.contains(&[0.0, 0.0]), "no empty target tile");
                assert!(
                    ranges.iter().any(|&[a, b]| b > a && b - a < layers as f32),
                    "no target tile with part of the layers"
                );
                for blend in [Blend::Weights, Blend::Visibility] {
                    let r = Reprojection { blend, ..r.clone() };
                    for ert in [0.99f32, 1.0] {
                        let want = reproject(&r, &l, ert);
                        let got = gr.run(&r, &buf, ert).unwrap().0.concat();
                        let d = diff(&got, &want);
                        assert_eq!(
                            d.identical, 1.0,
                            "{case}, {blend:?}, {}x{}: {d:?}",
                            rig.width, rig.height
                        );
                    }
                    // Refining: the layer that would make a pixel opaque is left out and
                    // becomes its seed, alike in the kernel and its twin; with a floor, a pixel
                    // that ends translucent above it is seeded at slab 0 from nothing.
                    let cases = [
                        (0.99f32, 0.99f32, None),
                        (0.5, 0.5, None),
                        (0.99, 0.3, None),
                        (0.99, 0.5, Some(1.0 / 255.0)),
                        (0.99, 0.99, Some(0.05f32)),
                    ];
                    for (ert, alpha, floor) in cases {
                        let refinement = Refinement { alpha, floor };
                        let (want, want_seeds) = reproject_seeded(&r, &l, ert, refinement);
                        gr.run_seeded_on_device(&r, &buf, ert, refinement).unwrap();
                        let got = gr.read_back_views(&r).unwrap().to_vec();
                        let bytes =
                            lfsn::gpu::read_buffer(&gpu.device, gr.seeds_on_device().unwrap())
                                .unwrap();
                        let seeds: Vec<u32> = bytemuck::cast_slice::<u8, [u32; 2]>(&bytes)
                            [..want_seeds.len()]
                            .iter()
                            .map(|s| s[0])
                            .collect();
                        let what = format!("{case}, {blend:?}, ert {ert}, floor {floor:?}");
                        assert!(seeds == want_seeds, "seeds, {what}");
                        let d = diff(&got, &want);
                        assert_eq!(d.identical, 1.0, "seeded, {what}: {d:?}");
                        let seeded = want_seeds.iter().filter(|&&k| k != SEED_NONE).count();
                        if alpha < 0.99 || floor.is_some() {
                            assert!(seeded > 0, "no pixel seeded, {what}");
                        }
                        for (p, &k) in want.iter().zip(&want_seeds) {
                            assert!(k == SEED_NONE || p[3] < alpha, "a seeded front is opaque");
                            if let Some(f) = floor {
                                assert!(k != SEED_NONE || p[3] < f, "{what}: {p:?} left unseeded");
                            }
                        }
                        if let Some(f) = floor {
                            // Seeded by the floor at slab 0 with nothing in front (its plain
                            // ray), where the plain rule would have left the pixel its
                            // translucent composite.
                            let (plain, plain_seeds) =
                                reproject_seeded(&r, &l, ert, Refinement { alpha, floor: None });
                            let by_floor = (0..want.len())
                                .filter(|&i| {
                                    plain_seeds[i] == SEED_NONE && want_seeds[i] != SEED_NONE
                                })
                                .inspect(|&i| {
                                    assert!(
                                        plain[i][3] >= f
                                            && want[i] == [0.0; 4]
                                            && want_seeds[i] == 0,
                                        "{what}"
                                    );
                                })
                                .count();
                            assert!(by_floor > 0, "the floor seeded nothing, {what}");
                        }
                    }
                }
            }
        }
    }
    drop(gr);
    gpu.finish();
}

/// Mean and worst PSNR of the 32 inner views synthesised from the corners, against ray casting
/// them with the same settings.
fn inner_psnr(
    gpu: &Gpu,
    volume: &Arc<Volume>,
    rig: &Rig,
    march: &MarchSettings,
    tf: &TransferFunction,
    layers: u32,
    interpolation: Interpolation,
) -> (f64, f64) {
    let targets: Vec<usize> = inner_views().collect();
    let mut truth = Raycaster::vulkan(&gpu.device, volume).unwrap();
    let (want, _) = truth.render(rig, &targets, march, tf).unwrap();
    let mut rc = Raycaster::vulkan(&gpu.device, volume).unwrap();
    let mut synth = LayeredSynth::new(Some(&gpu.device)).unwrap();
    let settings = LayeredSettings {
        layers,
        termination: PerLayer,
        interpolation,
        ..Default::default()
    };
    let got = synth
        .synthesise(&mut rc, rig, march, tf, &settings, &targets)
        .unwrap();
    let px = (rig.width * rig.height) as usize;
    let scores: Vec<f64> = got
        .views
        .iter()
        .zip(want.chunks(px))
        .map(|(a, b)| psnr(a, b).min(100.0))
        .collect();
    let mean = scores.iter().sum::<f64>() / scores.len() as f64;
    (mean, scores.iter().cloned().fold(f64::INFINITY, f64::min))
}

/// Accuracy floors at 64 x 64, 16 layers with per-layer termination, set from measurement with a
/// margin of 1.5 dB (measured, mean / worst: bilinear phantom-head 28.31 / 27.02 dB, mni-head
/// 31.76 / 29.97, mni-gi 26.88 / 25.36; Catmull-Rom 28.58 / 27.62, 32.19 / 30.66, 27.15 /
/// 25.67). At this size the views alias the volume and resampling dominates the error.
#[test]
fn layered_synthesis_meets_psnr_floors() {
    let gpu = gpu();
    // (scene, bilinear mean and worst floor, Catmull-Rom mean and worst floor)
    for (scene, bilinear, cubic) in [
        ("phantom-head", [26.8, 25.5], [27.0, 26.1]),
        ("mni-head", [30.2, 28.4], [30.6, 29.1]),
        ("mni-gi", [25.3, 23.8], [25.6, 24.1]),
    ] {
        let (s, volume, rig) = scene_at(scene, 64);
        let (mean, worst) = inner_psnr(&gpu, &volume, &rig, &s.march, &s.tf, 16, Bilinear);
        eprintln!("{scene}: mean {mean:.2} dB, worst {worst:.2} dB");
        let (c_mean, c_worst) = inner_psnr(&gpu, &volume, &rig, &s.march, &s.tf, 16, CatmullRom);
        eprintln!("{scene}, Catmull-Rom: mean {c_mean:.2} dB, worst {c_worst:.2} dB");
        assert!(
            mean >= bilinear[0] && worst >= bilinear[1],
            "{scene}: mean {mean:.2} dB, worst {worst:.2} dB"
        );
        assert!(
            c_mean >= cubic[0] && c_worst >= cubic[1],
            "{scene}, Catmull-Rom: mean {c_mean:.2} dB, worst {c_worst:.2} dB"
        );
        assert!(
            c_mean > mean,
            "{scene}: Catmull-Rom {c_mean:.2} dB, bilinear {mean:.2} dB"
        );
    }
    gpu.finish();
}

/// A transfer function that shows only values above 0.5, bright and nearly opaque.
fn bright_tf() -> TransferFunction {
    common::tf_points(&[
        (0.0, [0.0, 0.0, 0.0, 0.0]),
        (0.45, [0.0, 0.0, 0.0, 0.0]),
        (0.55, [1.0, 0.9, 0.6, 0.9]),
        (1.0, [1.0, 0.9, 0.6, 0.9]),
    ])
}

/// A small bright sphere (radius 1.2 voxels) in an empty 40^3 volume: every synthesised view
/// shows it where ray casting does, and refined with the floor as ray casting does.
#[test]
fn one_voxel_sphere_lands_at_its_ray_cast_place() {
    let gpu = gpu();
    let c = [27.0f32, 13.0, 21.0];
    let volume = Arc::new(
        Volume::from_fn([40, 40, 40], [1.0; 3], "sphere", |x, y, z| {
            let d2 =
                (x as f32 - c[0]).powi(2) + (y as f32 - c[1]).powi(2) + (z as f32 - c[2]).powi(2);
            if d2 <= 1.44 {
                1.0
            } else {
                0.0
            }
        })
        .unwrap(),
    );
    let tf = bright_tf();
    let base = Rig::framing(volume.extent_mm(), 64);
    let rig = Rig {
        spacing: base.spacing * 3.0,
        azimuth_deg: 25.0,
        elevation_deg: 10.0,
        ..base
    };
    let march = MarchSettings::default();
    let targets: Vec<usize> = inner_views().collect();
    let (want, _) = Raycaster::vulkan(&gpu.device, &volume)
        .unwrap()
        .render(&rig, &targets, &march, &tf)
        .unwrap();
    let mut rc = Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let mut synth = LayeredSynth::new(Some(&gpu.device)).unwrap();
    let got = synth
        .synthesise(
            &mut rc,
            &rig,
            &march,
            &tf,
            &LayeredSettings::default(),
            &targets,
        )
        .unwrap();
    let px = (rig.width * rig.height) as usize;
    let centroid = |img: &[[f32; 4]]| {
        let (mut sx, mut sy, mut sw) = (0.0f64, 0.0f64, 0.0f64);
        for (i, p) in img.iter().enumerate() {
            let a = f64::from(p[3]);
            sx += a * (i % rig.width as usize) as f64;
            sy += a * (i / rig.width as usize) as f64;
            sw += a;
        }
        (sx / sw, sy / sw, sw)
    };
    for (v, (a, b)) in got.views.iter().zip(want.chunks(px)).enumerate() {
        let (ax, ay, aw) = centroid(a);
        let (bx, by, bw) = centroid(b);
        assert!(
            bw > 1.0,
            "view {v}: the sphere is not visible in the ray-cast view"
        );
        let off = ((ax - bx).powi(2) + (ay - by).powi(2)).sqrt();
        // The ray caster aliases a sphere this small (its coverage in the ray-cast views varies
        // 2x from view to view) and bilinear resampling spreads it; its place must hold.
        assert!(
            off <= 0.4,
            "view {}: the sphere moved {off:.3} px",
            targets[v]
        );
        let ratio = aw / bw;
        assert!(
            (0.5..=2.5).contains(&ratio),
            "view {}: coverage {aw:.2} against {bw:.2}",
            targets[v]
        );
        let worst = a
            .iter()
            .zip(b)
            .flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs()))
            .fold(0.0f32, f32::max);
        assert!(
            worst <= 0.7,
            "view {}: a sphere pixel is off by {worst:.3}",
            targets[v]
        );
    }
    // Refined with the floor, every pixel the sphere's layers light above 1/255 is ray cast
    // from in front of it: the sphere is the ray caster's own in every view but for the faint
    // rim below the floor (measured: at most 0.0039, one 8-bit step, on 0.4% of the channels).
    let settings = LayeredSettings {
        refine: Some(0.99),
        ..Default::default()
    };
    let refined = synth
        .synthesise(&mut rc, &rig, &march, &tf, &settings, &targets)
        .unwrap();
    let d = diff(&refined.views.concat(), &want);
    assert!(
        d.max_u8 <= 1 && d.identical >= 0.99,
        "refined with the floor: {d:?}"
    );
    gpu.finish();
}

/// Nothing to show (an empty volume, or a clipping plane that removes everything): every view is
/// transparent, on both backends, refined or not.
#[test]
fn empty_scenes_synthesise_transparent_views() {
    let gpu = gpu();
    let empty =
        Arc::new(Volume::from_fn([24, 20, 16], [1.0, 1.2, 2.0], "empty", |_, _, _| 0.0).unwrap());
    let head = head_phantom();
    let mut clip = [None; MAX_CLIP_PLANES];
    clip[0] = Some(ClipPlane {
        normal: [1.0, 0.0, 0.0],
        offset: -1.0e4,
    });
    let clipped = MarchSettings {
        clip,
        ..Default::default()
    };
    let cases = [
        ("empty volume", empty, MarchSettings::default(), bright_tf()),
        (
            "clipped away",
            head,
            clipped,
            TransferFunction::preset("phantom").unwrap(),
        ),
    ];
    let all: Vec<usize> = (0..36).collect();
    for (what, volume, march, tf) in cases {
        let rig = Rig::framing(volume.extent_mm(), 24);
        for device in [Some(&gpu.device), None] {
            let mut rc = match device {
                Some(d) => Raycaster::vulkan(d, &volume).unwrap(),
                None => Raycaster::reference(volume.clone()),
            };
            let mut synth = LayeredSynth::new(device).unwrap();
            // The layers alone, and refined with the floor (which finds nothing to seed).
            for refine in [None, Some(0.5)] {
                let settings = LayeredSettings {
                    refine,
                    ..Default::default()
                };
                let out = synth
                    .synthesise(&mut rc, &rig, &march, &tf, &settings, &all)
                    .unwrap_or_else(|e| panic!("{what}: {e}"));
                assert!(
                    out.views.iter().flatten().all(|p| *p == [0.0; 4]),
                    "{what}, refined {refine:?}: a view is not transparent"
                );
            }
        }
    }
    gpu.finish();
}

/// One layer, more layers than the volume has voxels in depth, and a convergence plane all
/// synthesise finite views close to ray casting; a camera inside the volume is a clear error.
#[test]
fn layer_counts_convergence_and_cameras_inside() {
    let gpu = gpu();
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let march = MarchSettings::default();
    let base = Rig::framing(volume.extent_mm(), 48);
    let converged = Rig {
        convergence: Some(base.distance),
        spacing: base.spacing * 2.0,
        ..base.clone()
    };
    // Ten times the spacing: parallax, not resampling, dominates the error (measured: 1 layer
    // 23.4 dB, 16 layers 28.5 dB; at the framing's spacing both ~33 dB, bilinear resampling's).
    let wide = Rig {
        spacing: base.spacing * 10.0,
        ..base.clone()
    };
    let depth_voxels = *volume.dims.iter().max().unwrap() as u32;
    let mut results = Vec::new();
    for (what, rig, layers) in [
        ("1 layer, wide rig", &wide, 1),
        ("16 layers, wide rig", &wide, 16),
        (
            "more layers than voxels in depth",
            &base,
            depth_voxels.min(128),
        ),
        ("convergence plane", &converged, 16),
    ] {
        let (mean, worst) = inner_psnr(&gpu, &volume, rig, &march, &tf, layers, Bilinear);
        eprintln!("{what}: mean {mean:.2} dB, worst {worst:.2} dB");
        assert!(mean.is_finite() && worst.is_finite(), "{what}");
        results.push((what, mean, worst));
    }
    let (_, one, _) = results[0];
    let (_, sixteen, _) = results[1];
    assert!(
        sixteen > one + 3.0,
        "16 layers ({sixteen:.2} dB) should beat 1 ({one:.2} dB)"
    );
    let inside = Rig {
        distance: 1.0,
        ..base
    };
    let mut rc = Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let mut synth = LayeredSynth::new(Some(&gpu.device)).unwrap();
    let err = synth
        .synthesise(
            &mut rc,
            &inside,
            &march,
            &tf,
            &LayeredSettings::default(),
            &[14],
        )
        .expect_err("a camera inside the volume is an error");
    assert!(err.to_string().contains("cuts the volume"), "{err}");
    let err = synth
        .synthesise(
            &mut rc,
            &base,
            &march,
            &tf,
            &LayeredSettings {
                layers: 0,
                ..Default::default()
            },
            &[14],
        )
        .expect_err("0 layers is an error");
    assert!(err.to_string().contains("layer count"), "{err}");
    drop(synth);
    gpu.finish();
}

/// Where no source sees a target pixel at any layer (a very wide rig), the pixel stays
/// transparent, and the rest stays finite.
#[test]
fn pixels_no_source_covers_are_transparent() {
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let base = Rig::framing(volume.extent_mm(), 32);
    let rig = Rig {
        spacing: base.distance * 0.3,
        ..base
    };
    let march = MarchSettings::default();
    let mut rf = Raycaster::reference(volume.clone());
    let (l, planes, _) = rf
        .render_layers(&rig, &CORNERS, &march, &tf, 8, PerLayer)
        .unwrap();
    let targets = [2usize, 12, 17, 33];
    let r = Reprojection::new(&rig, &planes, &CORNERS, &targets, Bilinear).unwrap();
    let out = reproject(&r, &l, 1.0);
    let (w, h) = (rig.width as i32, rig.height as i32);
    let mut uncovered = 0;
    for (t, view) in out.chunks((w * h) as usize).enumerate() {
        for (i, p) in view.iter().enumerate() {
            assert!(p.iter().all(|c| c.is_finite()), "non-finite pixel");
            let (x, y) = (i as i32 % w, i as i32 / w);
            let covered = (0..4).any(|s| {
                (0..8).any(|k| {
                    let tap = r.tap(t, s, k);
                    let sx = (x + tap.offset[0]) as f32 + tap.frac[0];
                    let sy = (y + tap.offset[1]) as f32 + tap.frac[1];
                    sx >= -0.5 && sx <= w as f32 - 0.5 && sy >= -0.5 && sy <= h as f32 - 0.5
                })
            });
            if !covered {
                uncovered += 1;
                assert_eq!(
                    *p, [0.0; 4],
                    "target {}: uncovered pixel ({x}, {y}) is not transparent",
                    targets[t]
                );
            }
        }
    }
    assert!(
        uncovered > 0,
        "the rig is not wide enough to leave pixels uncovered"
    );
}

/// The centre camera's frame holds every view's footprints: for every target of the grid, layer
/// and pixel, the Catmull-Rom footprint (one texel before the sample, two after) lies inside it,
/// with parallel frusta, a convergence plane and a rig three times wider than the default.
#[test]
fn centre_camera_frame_holds_every_view() {
    let volume = head_phantom();
    let rf = Raycaster::reference(volume.clone());
    let base = Rig::framing(volume.extent_mm(), 40);
    let all: Vec<usize> = (0..36).collect();
    for rig in [
        base.clone(),
        Rig {
            width: 52,
            height: 30,
            spacing: base.spacing * 3.0,
            convergence: Some(base.distance),
            ..base.clone()
        },
    ] {
        let layout = SourceSet::Centre.layout(&rig, rf.volume_shape()).unwrap();
        let (sw, sh) = (layout.rig.width as i32, layout.rig.height as i32);
        assert!(sw > rig.width as i32 && sh > rig.height as i32);
        // Pixel pitch kept: the same tan per pixel.
        let ([tx, ty], [sx, sy]) = (rig.tan_half(), layout.rig.tan_half());
        assert!((sx / sw as f32 - tx / rig.width as f32).abs() < 1e-6 * tx);
        assert!((sy / sh as f32 - ty / rig.height as f32).abs() < 1e-6 * ty);
        let planes =
            lfsn::render::LayerPlanes::new(rf.volume_shape(), &rig, ([1; 3], [0; 3]), 16, PerLayer)
                .unwrap();
        let r = Reprojection::from_layout(&rig, &planes, &layout, &all, CatmullRom).unwrap();
        let (w, h) = (rig.width as i32, rig.height as i32);
        for t in 0..all.len() {
            for k in 0..16 {
                let tap = r.tap(t, 0, k);
                let (x0, x1) = (tap.offset[0] - 1, w - 1 + tap.offset[0] + 2);
                let (y0, y1) = (tap.offset[1] - 1, h - 1 + tap.offset[1] + 2);
                assert!(
                    x0 >= 0 && y0 >= 0 && x1 < sw && y1 < sh,
                    "target {t}, layer {k}: footprints x {x0}..={x1}, y {y0}..={y1} of a {sw}x{sh} frame"
                );
            }
        }
    }
}

/// The centre camera's pixels line up with every view's: on a rig whose cameras all sit at its
/// centre (spacing 0) no layer moves, so every synthesised view is the centre camera's layers
/// composited, cropped by the margin, and gives the ray-cast view back up to the rounding of the
/// widened frustum's ray directions (measured: 9.1e-6 at most).
#[test]
fn centre_camera_lines_up_with_the_views() {
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig {
        spacing: 0.0,
        ..Rig::framing(volume.extent_mm(), 40)
    };
    let march = MarchSettings::default();
    let mut rf = Raycaster::reference(volume.clone());
    let (plain, _) = rf.render(&rig, &[14], &march, &tf).unwrap();
    let mut synth = LayeredSynth::new(None).unwrap();
    for interpolation in [Bilinear, CatmullRom] {
        let settings = LayeredSettings {
            layers: 8,
            sources: SourceSet::Centre,
            termination: Ray,
            interpolation,
            ..Default::default()
        };
        let got = synth
            .synthesise(&mut rf, &rig, &march, &tf, &settings, &[14])
            .unwrap();
        assert_eq!(
            got.info.source_size,
            [44, 44],
            "a margin of the footprint alone"
        );
        let d = diff(&got.views[0], &plain);
        eprintln!("{interpolation:?}: {d:?}");
        assert!(d.max_abs <= 1e-4, "{interpolation:?}: {d:?}");
    }
}

/// `synth --blend`: auto blends by visibility where the scene has an isosurface and by weight
/// elsewhere, and the JSON says which blend made the views.
#[test]
fn synth_reports_the_blend_it_chose() {
    let dir = common::scratch_dir("layered", "blend");
    let plain = dir.join("plain.toml");
    let iso = dir.join("iso.toml");
    let base = "[volume]\nsource = \"phantom:head:48\"\n[rig]\nsize = 32\n";
    std::fs::write(&plain, base).unwrap();
    std::fs::write(
        &iso,
        format!("{base}[isosurface]\nvalue = 0.5\ncolor = [1.0, 0.9, 0.8]\nopacity = 1.0\n"),
    )
    .unwrap();
    for (scene, blend, want) in [
        (&plain, "auto", "weights"),
        (&iso, "auto", "visibility"),
        (&iso, "weights", "weights"),
        (&plain, "visibility", "visibility"),
    ] {
        let out = dir.join(format!("{blend}-{want}"));
        let o = common::lfsn_output(&[
            "synth",
            "--method",
            "layers",
            "--layers",
            "4",
            "--scene",
            scene.to_str().unwrap(),
            "--blend",
            blend,
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v = common::json_of(&o);
        assert_eq!(v["method"]["blend"], want, "{scene:?} --blend {blend}: {v}");
        assert_eq!(v["method"]["refine"], serde_json::Value::Null, "{v}");
    }
    // --refine: reported with its floor, with the refinement's time; refused by the other
    // methods.
    let out = dir.join("refined");
    let args = |method: &'static str| {
        vec![
            "synth".to_string(),
            "--method".into(),
            method.into(),
            "--scene".into(),
            iso.to_str().unwrap().into(),
            "--refine".into(),
            "0.5".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
            "--json".into(),
        ]
    };
    let run =
        |a: Vec<String>| common::lfsn_output(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let o = run(args("layers"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = common::json_of(&o);
    assert_eq!(v["method"]["refine"], 0.5, "{v}");
    let floor = v["method"]["refine_floor"].as_f64().unwrap_or(-1.0);
    assert!((floor - 1.0 / 255.0).abs() < 1e-9, "{v}");
    // The floor: off, or an alpha in (0, 1], and nothing else.
    let mut off = args("layers");
    off.extend(["--refine-floor".to_string(), "off".into()]);
    let o = run(off);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = common::json_of(&o);
    assert_eq!(v["method"]["refine_floor"], serde_json::Value::Null, "{v}");
    let mut bad = args("layers");
    bad.extend(["--refine-floor".to_string(), "1.5".into()]);
    let o = run(bad);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--refine-floor") && err.contains("(0, 1]"),
        "{err}"
    );
    // A floor without a refinement is a mistake worth naming.
    let o = run([
        "synth",
        "--method",
        "layers",
        "--scene",
        iso.to_str().unwrap(),
        "--refine-floor",
        "off",
    ]
    .map(String::from)
    .to_vec());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--refine <ALPHA>"),
        "{err}"
    );
    let o = run(args("bilinear"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--refine") && err.contains("--method layers"),
        "{err}"
    );
}

/// Layers and views that take more than one storage binding in all are bound a part at a time:
/// the corners' layers on the device match the same views ray cast in batches that each fit a
/// binding, and the reprojection of every view of the grid matches reprojecting its two halves
/// apart, bit for bit.
#[test]
fn layers_and_views_beyond_one_binding() {
    let gpu = gpu();
    let binding = gpu.device.caps().max_binding_bytes();
    if binding > 256 << 20 {
        eprintln!("skipped: this device binds {binding} bytes at a time, too many to exceed here");
        return;
    }
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    // 36 views of RGBA f32 just over one binding; the 4 corners' layers about 1.4 bindings.
    let side = ((binding / 16 / 36) as f64).sqrt() as u32 + 8;
    let layers = (binding * 7 / 5 / (u64::from(side) * u64::from(side) * 16 * 4)) as u32;
    let rig = Rig::framing(volume.extent_mm(), side);
    let px = (side * side) as usize;
    assert!(36 * px as u64 * 16 > binding);
    assert!(4 * u64::from(layers) * px as u64 * 16 > binding);
    let march = MarchSettings::default();
    let mut vk = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
    let (batched, planes, _) = vk
        .render_layers(&rig, &CORNERS, &march, &tf, layers, Ray)
        .unwrap();
    vk.render_layers_on_device(&rig, &CORNERS, &march, &tf, layers, Ray)
        .unwrap();
    let on_device = vk.output().expect("layers on the device");
    let bytes = lfsn::gpu::read_buffer(&gpu.device, on_device).unwrap();
    let got: &[[f32; 4]] = bytemuck::cast_slice(&bytes[..batched.len() * 16]);
    let d = diff(got, &batched);
    assert_eq!(d.identical, 1.0, "layers on the device: {d:?}");
    assert!(
        batched
            .chunks(px * layers as usize)
            .all(|v| v.iter().any(|p| p[3] > 0.0)),
        "a corner saw nothing"
    );

    let layout = SourceLayout::grid(&rig, &CORNERS).unwrap();
    let mut gr = GpuReprojector::new(&gpu.device).unwrap();
    let all: Vec<usize> = (0..36).collect();
    let r = Reprojection::from_layout(&rig, &planes, &layout, &all, Bilinear).unwrap();
    let whole = gr.run(&r, on_device, 1.0).unwrap().0;
    for half in all.chunks(18) {
        let rh = Reprojection::from_layout(&rig, &planes, &layout, half, Bilinear).unwrap();
        let part = gr.run(&rh, on_device, 1.0).unwrap().0;
        for (i, &t) in half.iter().enumerate() {
            let d = diff(&whole[t], &part[i]);
            assert_eq!(d.identical, 1.0, "target {t}: {d:?}");
        }
    }
    assert!(
        whole.iter().all(|v| v.iter().any(|p| p[3] > 0.0)),
        "an empty view"
    );
    drop(gr);
    drop(vk);
    gpu.finish();
}

/// The blend by visibility writes the front alpha of every layer texel through one storage
/// binding: where that is more than the device binds, the reprojection says so and names the
/// way out, before it reads anything.
#[test]
fn front_alpha_past_one_binding_is_a_clear_error() {
    let gpu = gpu();
    let volume = head_phantom();
    let rig = Rig::framing(volume.extent_mm(), 16);
    let mut rf = Raycaster::reference(volume.clone());
    let tf = TransferFunction::preset("phantom").unwrap();
    let (l, planes, _) = rf
        .render_layers(&rig, &CORNERS, &MarchSettings::default(), &tf, 2, Ray)
        .unwrap();
    let layout = SourceLayout::grid(&rig, &CORNERS).unwrap();
    let all: Vec<usize> = (0..36).collect();
    let r = Reprojection::from_layout(&rig, &planes, &layout, &all, CatmullRom).unwrap();
    let buf = lfsn::gpu::upload_buffer(&gpu.device, "layers", bytemuck::cast_slice(&l)).unwrap();
    let mut gr = GpuReprojector::new(&gpu.device).unwrap();
    // Layers whose front alpha (4 bytes a texel) takes twice the binding.
    let binding = gpu.device.caps().max_binding_bytes();
    let side = ((binding * 2 / 4 / (4 * 2)) as f64).sqrt() as u32 + 1;
    let huge = Reprojection {
        source_width: side,
        source_height: side,
        blend: Blend::Visibility,
        ..r.clone()
    };
    let e = gr.run(&huge, &buf, 1.0).unwrap_err().to_string();
    assert!(
        e.contains("front alpha") && e.contains("blend by weight"),
        "{e}"
    );
    // By weight the same layers stop at the buffer's size, as before.
    let by_weight = Reprojection {
        blend: Blend::Weights,
        ..huge
    };
    let e = gr.run(&by_weight, &buf, 1.0).unwrap_err().to_string();
    assert!(e.contains("bytes of layers"), "{e}");
    // And the real layers still reproject.
    assert!(gr
        .run(
            &Reprojection {
                blend: Blend::Visibility,
                ..r
            },
            &buf,
            1.0
        )
        .is_ok());
    drop(gr);
    gpu.finish();
}

/// The rig framing `volume` at `size` pixels, seen from 30 degrees azimuth, 20 elevation.
fn angled_rig(volume: &Volume, size: u32) -> Rig {
    Rig {
        azimuth_deg: 30.0,
        elevation_deg: 20.0,
        ..Rig::framing(volume.extent_mm(), size)
    }
}

/// An opaque, shaded isosurface at half the value range.
fn shaded_isosurface() -> MarchSettings {
    MarchSettings {
        shading: Some(Default::default()),
        iso: Some(lfsn::render::Isosurface {
            value: 0.5,
            color: [0.9, 0.8, 0.7],
            opacity: 1.0,
        }),
        ..Default::default()
    }
}

/// A refinement resumes each seeded ray at its slab's first sample and marches on as the plain
/// ray does: seeded at the first slab from nothing it is the plain view (bit for bit on each
/// backend); seeded at slab k from the composite of its layers in front of k it gives the plain
/// view back within the layers' rounding; unseeded pixels keep their front; the kernel and its
/// twin agree as the plain ray caster and its twin do.
#[test]
fn refinement_resumes_rays_as_the_plain_ray_would() {
    let gpu = gpu();
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = angled_rig(&volume, 40);
    let iso = shaded_isosurface();
    let no_skip = MarchSettings {
        skip: false,
        ..Default::default()
    };
    let views = [0usize, 7, 35];
    let px = (rig.width * rig.height) as usize;
    for (what, march) in [
        ("unshaded", MarchSettings::default()),
        ("isosurface, shaded", iso),
        ("no skipping", no_skip),
    ] {
        let mut rf = Raycaster::reference(volume.clone());
        let mut vk = Raycaster::vulkan(&gpu.device, &volume).unwrap();
        let (plain_ref, _) = rf.render(&rig, &views, &march, &tf).unwrap();
        let (plain_vk, _) = vk.render(&rig, &views, &march, &tf).unwrap();
        let (layers, planes, _) = rf.render_layers(&rig, &views, &march, &tf, 6, Ray).unwrap();
        let n = planes.count as usize;
        // From the first slab and nothing in front: the plain ray.
        let zero = vec![[0.0f32; 4]; views.len() * px];
        let first = vec![0u32; views.len() * px];
        let seeds = Seeds {
            planes,
            slabs: &first,
            front: &zero,
        };
        let (a, _) = rf.refine(&rig, &views, &march, &tf, seeds).unwrap();
        assert!(a == plain_ref, "{what}: reference, seeded at slab 0");
        let (b, _) = vk.refine(&rig, &views, &march, &tf, seeds).unwrap();
        assert!(b == plain_vk, "{what}: Vulkan, seeded at slab 0");
        // From slab k (varying by pixel, some unseeded) after the composite of layers 0..k.
        let slabs: Vec<u32> = (0..views.len() * px)
            .map(|i| match i % 7 {
                6 => SEED_NONE,
                r => (r as u32 * 5 + i as u32 / 97) % n as u32,
            })
            .collect();
        let front: Vec<[f32; 4]> = (0..views.len() * px)
            .map(|i| {
                let (v, p) = (i / px, i % px);
                let k = match slabs[i] {
                    SEED_NONE => n,
                    k => k as usize,
                };
                let mut acc = [0.0f32; 4];
                for l in 0..k {
                    let s = layers[(v * n + l) * px + p];
                    let keep = 1.0 - acc[3];
                    for c in 0..4 {
                        acc[c] += keep * s[c];
                    }
                }
                acc
            })
            .collect();
        let seeds = Seeds {
            planes,
            slabs: &slabs,
            front: &front,
        };
        let (a, _) = rf.refine(&rig, &views, &march, &tf, seeds).unwrap();
        let (b, _) = vk.refine(&rig, &views, &march, &tf, seeds).unwrap();
        assert_close(&format!("{what}: kernel against twin"), diff(&b, &a));
        for (i, s) in slabs.iter().enumerate() {
            if *s == SEED_NONE {
                assert_eq!(a[i], front[i], "{what}: unseeded pixel {i} changed");
                assert_eq!(
                    b[i], front[i],
                    "{what}: unseeded pixel {i} changed on Vulkan"
                );
            }
        }
        let d = diff(&a, &plain_ref);
        // An isosurface crossing right at a seeded slab's first sample has no previous sample
        // to bracket it with (measured: 0.010); without one, the layers' rounding (3.6e-7).
        let bound = if march.iso.is_some() { 0.02 } else { 1e-6 };
        assert!(
            d.max_abs <= bound,
            "{what}: layers 0..k then the march from slab k differ from the plain ray: {d:?}"
        );
        let visible = plain_ref.iter().filter(|p| p[3] > 0.5).count();
        assert!(
            visible > px / 10,
            "{what}: only {visible} pixels are covered"
        );
    }
    gpu.finish();
}

/// Refined layered synthesis: rays whose reprojected composite reaches the refinement's alpha
/// are ray cast from the slab in front of the one where it does, so an opaque isosurface comes
/// closer to ray casting than the layers alone give it, and closer still from a lower alpha
/// (its edges too); with the floor, the pixels that end translucent (the silhouette's resampled
/// fringe) are ray cast too, and the views come within rounding of ray casting; on both
/// backends alike; an alpha or floor outside (0, 1] is refused.
#[test]
fn refined_synthesis_comes_closer_to_ray_casting() {
    let gpu = gpu();
    let volume = head_phantom();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = angled_rig(&volume, 48);
    let march = shaded_isosurface();
    let targets: Vec<usize> = inner_views().collect();
    let px = (rig.width * rig.height) as usize;
    let mut truth = Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let (want, _) = truth.render(&rig, &targets, &march, &tf).unwrap();
    let mean_psnr = |views: &[Vec<[f32; 4]>]| {
        views
            .iter()
            .zip(want.chunks(px))
            .map(|(v, w)| psnr(v, w).min(100.0))
            .sum::<f64>()
            / views.len() as f64
    };
    let mut rc = Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let mut synth = LayeredSynth::new(Some(&gpu.device)).unwrap();
    let mut run = |refine: Option<f32>, refine_floor: Option<f32>| {
        let settings = LayeredSettings {
            refine,
            refine_floor,
            ..Default::default()
        };
        synth
            .synthesise(&mut rc, &rig, &march, &tf, &settings, &targets)
            .unwrap()
    };
    let plain = run(None, None);
    let (opaque, half) = (run(Some(0.99), None), run(Some(0.5), None));
    let floored = run(Some(0.99), Some(1.0 / 255.0));
    let [p0, p1, p2, p3] = [&plain, &opaque, &half, &floored].map(|o| mean_psnr(&o.views));
    // Measured: 36.64 dB from the layers alone, 40.22 dB refined at the early-termination
    // alpha, 46.81 dB refined from alpha 0.5 (the edges too), 88.11 dB at the early-termination
    // alpha with the floor at 1/255.
    assert!(
        p1 >= 39.7 && p1 >= p0 + 3.0 && p2 >= 46.3 && p2 >= p1 + 6.0 && p3 >= 80.0,
        "layers {p0:.2} dB, refined at 0.99 {p1:.2} dB, at 0.5 {p2:.2} dB, \
         at 0.99 with the floor {p3:.2} dB"
    );
    assert!(opaque.info.timings.refine_gpu_ms > 0.0, "no refinement ran");
    // The reference backend refines alike.
    let mut rf = Raycaster::reference(volume.clone());
    let mut synth_ref = LayeredSynth::new(None).unwrap();
    for (on_vk, refine, refine_floor) in [(&half, 0.5, None), (&floored, 0.99, Some(1.0 / 255.0))] {
        let settings = LayeredSettings {
            refine: Some(refine),
            refine_floor,
            ..Default::default()
        };
        let on_ref = synth_ref
            .synthesise(&mut rf, &rig, &march, &tf, &settings, &targets)
            .unwrap();
        let d = diff(&on_vk.views.concat(), &on_ref.views.concat());
        // The layered ray caster's rounding, carried through the reprojection (measured: 5.4e-7,
        // 98.5% of channels identical).
        assert!(
            d.max_abs <= 4e-6 && d.identical >= 0.95,
            "refined views (floor {refine_floor:?}), Vulkan against the reference: {d:?}"
        );
    }
    let bad = LayeredSettings {
        refine: Some(0.0),
        ..Default::default()
    };
    let err = synth_ref
        .synthesise(&mut rf, &rig, &march, &tf, &bad, &targets)
        .expect_err("a refinement alpha of 0");
    assert!(err.to_string().contains("(0, 1]"), "{err}");
    let bad = LayeredSettings {
        refine: Some(0.5),
        refine_floor: Some(f32::NAN),
        ..Default::default()
    };
    let err = synth_ref
        .synthesise(&mut rf, &rig, &march, &tf, &bad, &targets)
        .expect_err("a refinement floor of NaN");
    assert!(err.to_string().contains("floor"), "{err}");
    drop(synth);
    gpu.finish();
}
