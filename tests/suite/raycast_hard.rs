//! Hard rays: the Vulkan ray caster against the reference where ray casters usually break.

use crate::common;

use std::sync::Arc;

use common::{assert_close, both, diff, gpu, mean_alpha, tf_points};
use lfsn::render::{
    GpuRaycaster, MarchSettings, RaycastParams, Raycaster, Rig, TransferFunction, VolumeShape,
    CORNERS, VIEWS,
};
use lfsn::volume::{ChunkLayout, Volume, Window};

fn head(n: usize) -> Arc<Volume> {
    Arc::new(Volume::open(&format!("phantom:head:{n}"), Window::Range).unwrap())
}

fn all_views() -> Vec<usize> {
    (0..VIEWS).collect()
}

/// Rays exactly parallel to each axis (zero direction components), including rays that run
/// along macro-cell planes (camera offsets of whole cells) and rays that miss the box.
#[test]
fn axis_parallel_rays() {
    let gpu = gpu();
    let volume = head(65);
    let phantom = TransferFunction::preset("phantom").unwrap();
    for (azimuth, elevation) in [
        (0.0, 0.0),
        (90.0, 0.0),
        (180.0, 0.0),
        (0.0, 90.0),
        (0.0, -90.0),
    ] {
        for size in [1, 3] {
            let rig = Rig {
                width: size,
                height: size,
                spacing: 16.0,
                azimuth_deg: azimuth,
                elevation_deg: elevation,
                ..Rig::framing(volume.extent_mm(), size)
            };
            let b = rig.basis();
            let zeros = b.forward.to_array().iter().filter(|c| **c == 0.0).count();
            assert_eq!(
                zeros, 2,
                "view ({azimuth}, {elevation}) is not along an axis: {:?}",
                b.forward
            );
            let (a, r) = both(
                &gpu,
                &volume,
                &rig,
                &all_views(),
                &MarchSettings::default(),
                &phantom,
            );
            let d = diff(&a, &r);
            assert_close(&format!("axis ({azimuth}, {elevation}) size {size}"), d);
            assert!(
                a.iter().any(|p| p[3] > 0.1),
                "axis ({azimuth}, {elevation}): no ray hit"
            );
            assert!(
                a.iter().any(|p| p[3] == 0.0),
                "axis ({azimuth}, {elevation}): the outer rays should miss"
            );
        }
    }
    gpu.finish();
}

/// Rays that run exactly along a face of the volume's box.
#[test]
fn rays_grazing_the_box() {
    let gpu = gpu();
    let volume = head(32);
    // Faces at voxel -0.5 and 31.5 are world x = -16 and +16; columns 0 and 5 sit 2.5 spacings out.
    let rig = Rig {
        width: 1,
        height: 1,
        spacing: 6.4,
        ..Rig::framing(volume.extent_mm(), 1)
    };
    for c in [0, 5] {
        assert_eq!(rig.camera(c).origin.x.abs(), 16.0);
    }
    let dense = tf_points(&[(0.0, [1.0, 1.0, 1.0, 0.2]), (1.0, [1.0, 0.5, 0.2, 0.9])]);
    let (a, r) = both(
        &gpu,
        &volume,
        &rig,
        &all_views(),
        &MarchSettings::default(),
        &dense,
    );
    assert_close("grazing", diff(&a, &r));
    // The grazing rays see the clamped edge voxels (alpha > 0 everywhere inside the box).
    assert!(
        a[0][3] > 0.0 && a[5][3] > 0.0,
        "grazing rays saw nothing: {:?} {:?}",
        a[0],
        a[5]
    );
    // And silhouettes of an oblique view.
    let oblique = Rig {
        azimuth_deg: 45.0,
        elevation_deg: 35.264,
        ..Rig::framing(volume.extent_mm(), 40)
    };
    let (a, r) = both(
        &gpu,
        &volume,
        &oblique,
        &CORNERS,
        &MarchSettings::default(),
        &dense,
    );
    assert_close("oblique silhouettes", diff(&a, &r));
    gpu.finish();
}

#[test]
fn camera_inside_the_volume() {
    let gpu = gpu();
    let volume = head(64);
    let rig = Rig {
        distance: 6.0,
        fov_y_deg: 70.0,
        spacing: 2.0,
        ..Rig::framing(volume.extent_mm(), 32)
    };
    let phantom = TransferFunction::preset("phantom").unwrap();
    let (a, r) = both(
        &gpu,
        &volume,
        &rig,
        &CORNERS,
        &MarchSettings::default(),
        &phantom,
    );
    assert_close("inside", diff(&a, &r));
    assert!(
        a.iter().all(|p| p[3] > 0.0),
        "every ray starts inside the head and must see tissue"
    );
    gpu.finish();
}

#[test]
fn one_voxel_thick_volumes() {
    let gpu = gpu();
    let slab = |dims: [usize; 3]| {
        Arc::new(
            Volume::from_fn(dims, [1.0, 1.0, 1.0], "slab", |x, y, z| {
                let (u, v) = if dims[0] == 1 { (y, z) } else { (x, y) };
                ((u * 7 + v * 3 + z) % 17) as f32 / 16.0
            })
            .unwrap(),
        )
    };
    let dense = tf_points(&[
        (0.0, [0.2, 0.4, 1.0, 0.0]),
        (0.2, [0.2, 0.4, 1.0, 0.5]),
        (1.0, [1.0, 0.8, 0.2, 0.9]),
    ]);
    for dims in [[48, 48, 1], [1, 48, 48], [48, 1, 48]] {
        let volume = slab(dims);
        let rig = Rig {
            azimuth_deg: 20.0,
            elevation_deg: 30.0,
            ..Rig::framing([48.0, 48.0, 48.0], 32)
        };
        let (a, r) = both(
            &gpu,
            &volume,
            &rig,
            &CORNERS,
            &MarchSettings::default(),
            &dense,
        );
        assert_close(&format!("slab {dims:?}"), diff(&a, &r));
        assert!(mean_alpha(&a) > 0.01, "slab {dims:?} invisible");
    }
    gpu.finish();
}

#[test]
fn all_zero_volume_renders_nothing() {
    let gpu = gpu();
    let volume = Arc::new(
        Volume::from_u16(
            [40, 30, 20],
            [1.0, 1.2, 2.0],
            vec![0; 40 * 30 * 20],
            "zeros",
        )
        .unwrap(),
    );
    let rig = Rig::framing(volume.extent_mm(), 24);
    let brain = TransferFunction::preset("mri-brain").unwrap();
    for skip in [true, false] {
        let march = MarchSettings {
            skip,
            ..Default::default()
        };
        let (a, r) = both(&gpu, &volume, &rig, &all_views(), &march, &brain);
        assert!(
            a.iter().chain(&r).all(|p| *p == [0.0; 4]),
            "an all-zero volume must give an all-zero image"
        );
    }
    // A transfer function that is opaque at 0 sees the box.
    let at_zero = tf_points(&[(0.0, [1.0, 1.0, 1.0, 0.3]), (1.0, [1.0, 1.0, 1.0, 0.3])]);
    let (a, r) = both(
        &gpu,
        &volume,
        &rig,
        &CORNERS,
        &MarchSettings::default(),
        &at_zero,
    );
    assert_close("opaque zero", diff(&a, &r));
    assert!(mean_alpha(&a) > 0.05);
    gpu.finish();
}

/// Alpha exactly 1: the first such sample makes the ray opaque (alpha exactly 1, never above),
/// with early termination at 0.99 and with it turned off.
#[test]
fn transfer_function_with_alpha_one() {
    let gpu = gpu();
    let volume = head(48);
    let opaque = tf_points(&[
        (0.0, [0.0, 0.0, 0.0, 0.0]),
        (0.1, [0.0, 0.0, 0.0, 0.0]),
        (0.15, [1.0, 0.6, 0.3, 1.0]),
        (1.0, [1.0, 1.0, 1.0, 1.0]),
    ]);
    assert_eq!(opaque.table(0.5)[1023][3], 1.0);
    for ert in [0.99, 1.0] {
        let march = MarchSettings {
            early_termination: ert,
            ..Default::default()
        };
        let (a, r) = both(
            &gpu,
            &volume,
            &Rig::framing(volume.extent_mm(), 32),
            &CORNERS,
            &march,
            &opaque,
        );
        assert_close(&format!("alpha 1, ert {ert}"), diff(&a, &r));
        assert!(a.iter().all(|p| p[3] <= 1.0), "alpha above 1");
        assert!(
            a.iter().any(|p| p[3] == 1.0),
            "no ray became exactly opaque"
        );
    }
    gpu.finish();
}

/// Step sizes from 0.05 to 4 voxels agree with the reference, and opacity correction keeps the
/// image's coverage about the same across them.
#[test]
fn step_sizes_from_005_to_4_voxels() {
    let gpu = gpu();
    let volume = head(48);
    let phantom = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 24);
    let mut coverage = Vec::new();
    for step in [0.05f32, 0.1, 0.3, 1.0, 2.5, 4.0] {
        let march = MarchSettings {
            step_voxels: step,
            ..Default::default()
        };
        let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &march, &phantom);
        assert_close(&format!("step {step}"), diff(&a, &r));
        coverage.push((step, mean_alpha(&a)));
    }
    let fine = coverage[0].1;
    for (step, c) in &coverage {
        assert!(
            (c - fine).abs() / fine < 0.15,
            "step {step}: mean alpha {c:.4} far from {fine:.4} at step 0.05 (opacity correction)"
        );
    }
    gpu.finish();
}

/// A ray of 82,000 samples (a 4 x 4 x 4096 column seen end on at step 0.05): more loop
/// iterations than lavapipe runs in one invocation. The far end of the column is red; a ray cut
/// short would not see it.
#[test]
fn rays_longer_than_the_driver_loop_limit() {
    let gpu = gpu();
    let n = 4096;
    let volume = Arc::new(
        Volume::from_fn([4, 4, n], [1.0; 3], "column", |_, _, z| {
            if z < 64 {
                1.0
            } else {
                0.5
            }
        })
        .unwrap(),
    );
    let faint_then_red = tf_points(&[
        (0.0, [0.5, 0.5, 0.5, 0.0002]),
        (0.6, [0.5, 0.5, 0.5, 0.0002]),
        (1.0, [1.0, 0.0, 0.0, 0.3]),
    ]);
    let rig = Rig {
        width: 2,
        height: 2,
        fov_y_deg: 0.05,
        spacing: 0.1,
        distance: 2100.0,
        elevation_deg: 90.0,
        ..Rig::framing(volume.extent_mm(), 2)
    };
    let march = MarchSettings {
        step_voxels: 0.05,
        early_termination: 1.0,
        ..Default::default()
    };
    let params = RaycastParams::new(
        VolumeShape {
            dims: volume.dims,
            spacing: volume.spacing,
            chunk_slices: n,
        },
        &rig,
        &CORNERS,
        &march,
    );
    assert!(
        params.max_iterations() > 65_534 && params.passes() >= 5,
        "the test must exceed the driver's loop limit"
    );
    for skip in [true, false] {
        let march = MarchSettings { skip, ..march };
        let mut vk = Raycaster::vulkan(&gpu.device, &volume).unwrap();
        let (a, t) = vk.render(&rig, &CORNERS, &march, &faint_then_red).unwrap();
        assert!(
            t.dispatches >= 5,
            "expected several dispatches, got {}",
            t.dispatches
        );
        let (r, _) = Raycaster::reference(volume.clone())
            .render(&rig, &CORNERS, &march, &faint_then_red)
            .unwrap();
        assert_close(&format!("long ray, skip {skip}"), diff(&a, &r));
        for p in &a {
            assert!(
                p[0] > p[1] + 0.05,
                "the far (red) end of the column was not reached: {p:?}"
            );
        }
    }
    gpu.finish();
}

/// A clinical-CT-sized volume, 512 x 512 x 600 at 16 bits: more than one storage binding holds.
#[test]
fn volume_larger_than_one_storage_binding() {
    let gpu = gpu();
    let dims = [512, 512, 600];
    let volume = Arc::new(
        Volume::from_fn(dims, [0.7, 0.7, 0.5], "ct-sized", |x, y, z| {
            let (dx, dy) = (x as f32 - 256.0, y as f32 - 256.0);
            let r = (dx * dx + dy * dy).sqrt();
            let shell = if (r - 200.0).abs() < 6.0 {
                0.9
            } else if r < 200.0 {
                0.35
            } else {
                0.0
            };
            shell
                + if (z / 50) % 2 == 0 && r < 60.0 {
                    0.5
                } else {
                    0.0
                }
        })
        .unwrap(),
    );
    let limit = gpu.device.caps().max_binding_bytes();
    let rc = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
    let layout = rc.volume().layout;
    assert!(
        layout.chunks > 1,
        "expected several bindings, got {layout:?}"
    );
    assert!(
        rc.volume().chunks.iter().all(|b| b.size() <= limit),
        "a chunk exceeds maxStorageBufferRange"
    );
    drop(rc);
    let ct = TransferFunction::preset("ct-bone").unwrap();
    // Oblique views so rays cross the chunk seams along z.
    let rig = Rig {
        elevation_deg: 50.0,
        azimuth_deg: 30.0,
        ..Rig::framing(volume.extent_mm(), 24)
    };
    let march = MarchSettings {
        step_voxels: 1.0,
        ..Default::default()
    };
    let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &march, &ct);
    assert_close("512x512x600", diff(&a, &r));
    assert!(mean_alpha(&a) > 0.05);
    gpu.finish();
}

/// Views split over output bindings that hold 8 views each (36 views: 8, 8, 8, 8 and 4), so a
/// dispatch's last group of views, cast tile by tile in turn, is cut short by its last slot: the
/// same images as one binding for all, with and without skipping.
#[test]
fn views_split_over_bindings() {
    let gpu = gpu();
    let volume = head(24);
    let phantom = TransferFunction::preset("phantom").unwrap();
    let rig = Rig {
        azimuth_deg: 20.0,
        elevation_deg: 10.0,
        ..Rig::framing(volume.extent_mm(), 24)
    };
    let view_bytes = u64::from(rig.width * rig.height) * 16;
    let views = all_views();
    for skip in [true, false] {
        let march = MarchSettings {
            skip,
            ..Default::default()
        };
        let (whole, reference) = both(&gpu, &volume, &rig, &views, &march, &phantom);
        assert_close(&format!("skip {skip}"), diff(&whole, &reference));
        let mut split = GpuRaycaster::new(&gpu.device, &volume, Some(8 * view_bytes)).unwrap();
        let (a, t) = split.render(&rig, &views, &march, &phantom).unwrap();
        assert!(
            t.dispatches >= 5,
            "skip {skip}: {} dispatches",
            t.dispatches
        );
        assert_eq!(
            diff(&a, &whole).identical,
            1.0,
            "skip {skip}: views split over bindings differ from one binding"
        );
        assert!(mean_alpha(&a) > 0.05, "skip {skip}: nothing rendered");
    }
    gpu.finish();
}

/// The volume rounded to 8-bit levels (each value a multiple of 257), as an 8-bit file loads.
fn eight_bit(v: &Volume) -> Arc<Volume> {
    let data = v.data.iter().map(|&q| (q / 257) * 257).collect();
    Arc::new(Volume::from_u16(v.dims, v.spacing, data, "8-bit").unwrap())
}

/// An 8-bit volume is held as quads (2 words per trilinear sample, not 4), a 16-bit one as
/// pairs. Quads give bit for bit what pairs give: against the same volume one unit off in a
/// transparent corner voxel (which keeps it in pairs), with every effect that samples the volume
/// (shading's gradients, the isosurface, global illumination), skipping on and off; and the
/// reference within the lit effects' bound.
#[test]
fn eight_bit_volumes_are_held_as_quads() {
    use lfsn::render::{GlobalIllumination, Isosurface, Shading};
    let gpu = gpu();
    let torso = Volume::open("phantom:torso:40", Window::Range).unwrap();
    let narrow = eight_bit(&torso);
    let mut near = (*narrow).clone();
    assert_eq!(near.data[0], 0, "the corner voxel is air");
    near.data[0] = 1;
    let near = Arc::new(near);
    assert!(
        GpuRaycaster::new(&gpu.device, &narrow, None)
            .unwrap()
            .volume()
            .quads
    );
    assert!(
        !GpuRaycaster::new(&gpu.device, &near, None)
            .unwrap()
            .volume()
            .quads
    );
    assert!(
        !GpuRaycaster::new(&gpu.device, &Arc::new(torso), None)
            .unwrap()
            .volume()
            .quads
    );
    let ct = TransferFunction::preset("phantom").unwrap();
    let rig = Rig {
        elevation_deg: 35.0,
        ..Rig::framing(narrow.extent_mm(), 24)
    };
    for skip in [true, false] {
        let plain = MarchSettings {
            skip,
            ..MarchSettings::default()
        };
        let effects = MarchSettings {
            shading: Some(Shading::default()),
            iso: Some(Isosurface {
                value: 0.5,
                color: [0.9, 0.8, 0.7],
                opacity: 1.0,
            }),
            gi: Some(GlobalIllumination::default()),
            ..plain
        };
        for (what, march) in [("plain", plain), ("every effect", effects)] {
            let (quads, reference) = both(&gpu, &narrow, &rig, &CORNERS, &march, &ct);
            let (pairs, _) = both(&gpu, &near, &rig, &CORNERS, &march, &ct);
            assert_eq!(diff(&quads, &pairs).identical, 1.0, "{what}, skip {skip}");
            let d = diff(&quads, &reference);
            assert!(
                d.max_abs <= 1e-5 && d.identical >= 0.98,
                "{what}, skip {skip}: {d:?}"
            );
            assert!(mean_alpha(&quads) > 0.05);
        }
    }
    gpu.finish();
}

/// Chunk seams on a small volume, with the binding limit lowered to force 2..8 chunks, in both
/// layouts (u16 pairs, 8-bit quads).
#[test]
fn chunked_volumes_match_reference() {
    let gpu = gpu();
    let torso = Volume::open("phantom:torso:40", Window::Range).unwrap();
    for volume in [Arc::new(torso.clone()), eight_bit(&torso)] {
        chunked_matches_reference(&gpu, &volume);
    }
    assert!(
        ChunkLayout::new([512, 512, 2000], 128 << 20).is_err(),
        "more than 8 bindings must be refused"
    );
    gpu.finish();
}

fn chunked_matches_reference(gpu: &common::Gpu, volume: &Arc<Volume>) {
    let [nx, ny, nz] = volume.dims;
    let slice = (nx * ny * 4) as u64;
    let ct = TransferFunction::preset("phantom").unwrap();
    let rig = Rig {
        elevation_deg: 60.0,
        ..Rig::framing(volume.extent_mm(), 24)
    };
    let march = MarchSettings::default();
    let (reference, _) = Raycaster::reference(volume.clone())
        .render(&rig, &CORNERS, &march, &ct)
        .unwrap();
    for slices in [nz / 2 + 2, nz / 4 + 1, nz / 7 + 1] {
        let limit = slice * slices as u64;
        let mut rc = GpuRaycaster::new(&gpu.device, volume, Some(limit)).unwrap();
        let chunks = rc.volume().layout.chunks;
        assert!(
            (2..=8).contains(&chunks),
            "{slices} slices per binding gave {chunks} chunks"
        );
        let (a, _) = rc.render(&rig, &CORNERS, &march, &ct).unwrap();
        assert_eq!(
            diff(&a, &reference).identical,
            1.0,
            "{chunks} chunks differ from the reference"
        );
    }
}

#[test]
fn seeded_jitter() {
    let gpu = gpu();
    let volume = head(48);
    let phantom = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 32);
    let with = |seed| MarchSettings {
        jitter_seed: seed,
        ..Default::default()
    };
    let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &with(Some(7)), &phantom);
    assert_close("jitter", diff(&a, &r));
    let (b, _) = both(&gpu, &volume, &rig, &CORNERS, &with(Some(7)), &phantom);
    assert_eq!(diff(&a, &b).identical, 1.0, "same seed, different image");
    let (c, _) = both(&gpu, &volume, &rig, &CORNERS, &with(Some(8)), &phantom);
    let (off, _) = both(&gpu, &volume, &rig, &CORNERS, &with(None), &phantom);
    assert!(
        diff(&a, &c).identical < 0.95 && diff(&a, &off).identical < 0.95,
        "jitter had no effect"
    );
    gpu.finish();
}

#[test]
fn invalid_settings_are_errors() {
    let gpu = gpu();
    let volume = head(16);
    let mut vk = Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let phantom = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 8);
    for march in [
        MarchSettings {
            step_voxels: 0.0,
            ..Default::default()
        },
        MarchSettings {
            step_voxels: f32::NAN,
            ..Default::default()
        },
        MarchSettings {
            early_termination: 0.0,
            ..Default::default()
        },
    ] {
        assert!(vk.render(&rig, &CORNERS, &march, &phantom).is_err());
    }
    let bad_rig = Rig {
        distance: f32::NAN,
        ..rig.clone()
    };
    assert!(vk
        .render(&bad_rig, &CORNERS, &MarchSettings::default(), &phantom)
        .is_err());
    assert!(vk
        .render(&rig, &[36], &MarchSettings::default(), &phantom)
        .is_err());
    drop(vk);
    gpu.finish();
}

/// Clipping planes: matches the reference (also through voxel centres and along an axis), stays
/// lossless with skipping, removes what it should, and a plane that removes everything leaves
/// an empty image.
#[test]
fn clipping_planes() {
    use lfsn::render::ClipPlane;
    let gpu = gpu();
    let volume = head(49);
    let phantom = TransferFunction::preset("phantom").unwrap();
    let rig = Rig {
        azimuth_deg: 30.0,
        elevation_deg: 15.0,
        ..Rig::framing(volume.extent_mm(), 32)
    };
    let plane = |n: [f32; 3], d: f32| {
        Some(ClipPlane {
            normal: n,
            offset: d,
        })
    };
    let full = both(
        &gpu,
        &volume,
        &rig,
        &CORNERS,
        &MarchSettings::default(),
        &phantom,
    )
    .0;
    let cases: Vec<(&str, [Option<ClipPlane>; 4])> = vec![
        // Through voxel centres: the volume centre (voxel 24) is world 0, voxels are 1 mm.
        (
            "x <= 0 through voxel centres",
            [plane([1.0, 0.0, 0.0], 0.0), None, None, None],
        ),
        ("oblique", [plane([0.3, -0.8, 0.5], 4.5), None, None, None]),
        (
            "four planes",
            [
                plane([1.0, 0.0, 0.0], 10.0),
                plane([-1.0, 0.0, 0.0], 10.0),
                plane([0.0, 0.0, 1.0], 12.0),
                plane([0.0, 1.0, 1.0], 0.0),
            ],
        ),
    ];
    for (name, clip) in cases {
        let march = MarchSettings {
            clip,
            ..Default::default()
        };
        let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &march, &phantom);
        assert_close(name, diff(&a, &r));
        let (b, _) = both(
            &gpu,
            &volume,
            &rig,
            &CORNERS,
            &MarchSettings {
                skip: false,
                ..march
            },
            &phantom,
        );
        assert_eq!(
            diff(&a, &b).identical,
            1.0,
            "{name}: skipping changed a clipped image"
        );
        assert!(
            mean_alpha(&a) < mean_alpha(&full) && mean_alpha(&a) > 0.001,
            "{name}: clipping had no effect or removed everything"
        );
    }
    let gone = MarchSettings {
        clip: [plane([0.0, 0.0, 1.0], -100.0), None, None, None],
        ..Default::default()
    };
    let (a, r) = both(&gpu, &volume, &rig, &all_views(), &gone, &phantom);
    assert!(
        a.iter().chain(&r).all(|p| *p == [0.0; 4]),
        "a plane beyond the volume must remove everything"
    );
    let bad = MarchSettings {
        clip: [plane([0.0, 0.0, 0.0], 1.0), None, None, None],
        ..Default::default()
    };
    assert!(Raycaster::vulkan(&gpu.device, &volume)
        .unwrap()
        .render(&rig, &CORNERS, &bad, &phantom)
        .is_err());
    gpu.finish();
}

/// Blinn-Phong shading: against the reference within the bound of `pow` (which Vulkan does not
/// fix exactly: at most 2/255 per channel, PSNR >= 50 dB), a light exactly along an axis, and
/// flat regions (zero gradient) left unshaded: no NaN, no black speckles.
#[test]
fn shading() {
    use lfsn::render::Shading;
    let gpu = gpu();
    let phantom = TransferFunction::preset("phantom").unwrap();
    let brain = TransferFunction::preset("mri-brain").unwrap();
    let mni = Arc::new(Volume::open(common::mni_path().to_str().unwrap(), Window::Range).unwrap());
    for (volume, tf, light) in [
        (head(64), &phantom, None),
        (head(64), &phantom, Some([1.0, 0.0, 0.0])),
        (mni, &brain, Some([0.0, 0.0, -1.0])),
    ] {
        let rig = Rig {
            azimuth_deg: 25.0,
            ..Rig::framing(volume.extent_mm(), 40)
        };
        let shaded = MarchSettings {
            shading: Some(Shading {
                light,
                ..Default::default()
            }),
            ..Default::default()
        };
        let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &shaded, tf);
        let d = diff(&a, &r);
        assert!(
            d.max_u8 <= 2 && d.psnr_db >= 50.0,
            "{} light {light:?}: {d:?}",
            volume.source
        );
        let (plain, _) = both(&gpu, &volume, &rig, &CORNERS, &MarchSettings::default(), tf);
        assert!(diff(&a, &plain).max_u8 > 8, "shading changed nothing");
    }
    let flat = Arc::new(
        Volume::from_u16([24, 24, 24], [1.0; 3], vec![30000; 24 * 24 * 24], "flat").unwrap(),
    );
    let rig = Rig::framing(flat.extent_mm(), 24);
    let shaded = MarchSettings {
        shading: Some(Shading::default()),
        ..Default::default()
    };
    let (a, _) = both(&gpu, &flat, &rig, &CORNERS, &shaded, &phantom);
    let (b, _) = both(
        &gpu,
        &flat,
        &rig,
        &CORNERS,
        &MarchSettings::default(),
        &phantom,
    );
    assert!(a.iter().flatten().all(|c| c.is_finite()));
    assert_eq!(
        diff(&a, &b).identical,
        1.0,
        "a flat volume must render unshaded"
    );
    assert!(mean_alpha(&a) > 0.01);
    let bad = MarchSettings {
        shading: Some(Shading {
            light: Some([0.0, 0.0, 0.0]),
            ..Default::default()
        }),
        ..Default::default()
    };
    assert!(Raycaster::vulkan(&gpu.device, &flat)
        .unwrap()
        .render(&rig, &CORNERS, &bad, &phantom)
        .is_err());
    gpu.finish();
}
