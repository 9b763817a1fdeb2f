//! Isosurfaces and global illumination: the Vulkan kernels against their reference twins, the
//! hard cases, and the rule that the illumination volume is computed only when a
//! frame asks for it and its inputs changed.

use crate::common;

use std::sync::Arc;

use common::{both, diff, gpu, mean_alpha, tf_points, Diff};
use lfsn::render::{
    ClipPlane, GlobalIllumination, GpuRaycaster, Isosurface, MarchSettings, Raycaster, Rig,
    Shading, TransferFunction, CORNERS,
};
use lfsn::volume::{Volume, Window};

fn head(n: usize) -> Arc<Volume> {
    Arc::new(Volume::open(&format!("phantom:head:{n}"), Window::Range).unwrap())
}

fn phantom_tf() -> TransferFunction {
    TransferFunction::preset("phantom").unwrap()
}

fn iso(value: f32) -> Option<Isosurface> {
    Some(Isosurface {
        value,
        color: [0.9, 0.8, 0.7],
        opacity: 1.0,
    })
}

fn plane(normal: [f32; 3], offset: f32) -> Option<ClipPlane> {
    Some(ClipPlane { normal, offset })
}

/// What the lit effects demand of Vulkan against the reference. Every operation is exact and
/// ordered the same except the ray setup's sqrt and division and the specular `pow`, which
/// Vulkan leaves a few ULP of freedom: so at most 1e-5 on any float channel (about 80 ULP at
/// 1.0; lavapipe stays within 5e-7) and at least 98% of channels bit-identical.
fn assert_lit_close(what: &str, d: Diff) {
    assert!(d.max_abs <= 1e-5 && d.identical >= 0.98, "{what}: {d:?}");
}

fn luminance(img: &[[f32; 4]]) -> f64 {
    img.iter()
        .map(|p| f64::from(p[0] + p[1] + p[2]))
        .sum::<f64>()
}

/// The isosurface against the reference, with and without skipping (skipping must change
/// nothing: bit-identical on Vulkan), a light exactly along an axis, and a visible effect.
#[test]
fn isosurface_matches_reference() {
    let gpu = gpu();
    let volume = head(64);
    let tf = phantom_tf();
    let rig = Rig {
        azimuth_deg: 25.0,
        elevation_deg: 10.0,
        ..Rig::framing(volume.extent_mm(), 48)
    };
    for (value, light) in [(0.45, None), (0.27, Some([0.0, 1.0, 0.0]))] {
        let mut images = Vec::new();
        for skip in [true, false] {
            let march = MarchSettings {
                skip,
                iso: iso(value),
                shading: Some(Shading {
                    light,
                    ..Default::default()
                }),
                ..Default::default()
            };
            let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &march, &tf);
            assert_lit_close(
                &format!("iso {value} light {light:?} skip {skip}"),
                diff(&a, &r),
            );
            images.push(a);
        }
        assert_eq!(
            diff(&images[0], &images[1]).identical,
            1.0,
            "iso {value}: skipping changed the image"
        );
        let (plain, _) = both(
            &gpu,
            &volume,
            &rig,
            &CORNERS,
            &MarchSettings::default(),
            &tf,
        );
        assert!(
            diff(&images[0], &plain).max_u8 > 32,
            "iso {value}: the surface changed nothing"
        );
    }
    gpu.finish();
}

/// An isovalue at the volume's minimum has no crossing (no sample lies below it): the image is
/// exactly the plain volume rendering. At the maximum, crossings exist only where voxels reach
/// the maximum; the result stays finite and matches the reference.
#[test]
fn isovalue_at_volume_minimum_and_maximum() {
    let gpu = gpu();
    let volume = head(48);
    let tf = phantom_tf();
    let rig = Rig::framing(volume.extent_mm(), 40);
    let (plain_vk, plain_ref) = both(
        &gpu,
        &volume,
        &rig,
        &CORNERS,
        &MarchSettings::default(),
        &tf,
    );
    let at_min = MarchSettings {
        iso: iso(0.0),
        ..Default::default()
    };
    let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &at_min, &tf);
    assert_eq!(diff(&a, &plain_vk).identical, 1.0, "iso at the minimum");
    assert_eq!(diff(&r, &plain_ref).identical, 1.0, "iso at the minimum");
    let at_max = MarchSettings {
        iso: iso(1.0),
        ..Default::default()
    };
    let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &at_max, &tf);
    assert_lit_close("iso at the maximum", diff(&a, &r));
    gpu.finish();
}

/// Flat regions have a zero gradient: no NaN normals and no black speckles, under the
/// isosurface's and global illumination's lighting alike.
#[test]
fn flat_regions_stay_lit() {
    let gpu = gpu();
    // A flat block with a flat step: the isosurface lies on the step, the rest is flat.
    let volume = Arc::new(
        Volume::from_fn([24, 24, 24], [1.0; 3], "step", |x, _, _| {
            if x < 12 {
                0.3
            } else {
                0.7
            }
        })
        .unwrap(),
    );
    let tf = tf_points(&[(0.0, [0.8, 0.8, 0.8, 0.02]), (1.0, [0.8, 0.8, 0.8, 0.02])]);
    let rig = Rig::framing(volume.extent_mm(), 32);
    for (name, march) in [
        (
            "gi",
            MarchSettings {
                gi: Some(GlobalIllumination::default()),
                ..Default::default()
            },
        ),
        (
            "gi + shading + iso",
            MarchSettings {
                gi: Some(GlobalIllumination::default()),
                shading: Some(Shading::default()),
                iso: iso(0.5),
                ..Default::default()
            },
        ),
    ] {
        let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &march, &tf);
        assert_lit_close(name, diff(&a, &r));
        let lit: Vec<f32> = a
            .iter()
            .filter(|p| p[3] > 0.05)
            .map(|p| (p[0] + p[1] + p[2]) / p[3])
            .collect();
        assert!(lit.len() > 100, "{name}: nothing rendered");
        let mut sorted = lit.clone();
        sorted.sort_by(f32::total_cmp);
        let median = sorted[sorted.len() / 2];
        assert!(
            sorted[0] > 0.25 * median,
            "{name}: a black speckle (straight luminance {} against median {median})",
            sorted[0]
        );
    }
    gpu.finish();
}

/// The illumination volume is bit-identical to the reference (every operation is exact and
/// ordered the same); images with global illumination alone are bit-identical too, and with
/// shading and an isosurface within the lit bound. Also a light exactly along an axis.
#[test]
fn global_illumination_matches_reference() {
    let gpu = gpu();
    let volume = head(48);
    let tf = phantom_tf();
    let rig = Rig {
        azimuth_deg: 40.0,
        ..Rig::framing(volume.extent_mm(), 40)
    };
    for light in [Some([0.3, 1.0, 0.5]), Some([0.0, 0.0, 1.0]), None] {
        let gi_only = MarchSettings {
            gi: Some(GlobalIllumination::default()),
            shading: None,
            ..Default::default()
        };
        // The light of GI comes from the shading section when there is one; without one, the
        // default (a headlight) is used.
        let mut lit = gi_only;
        lit.shading = Some(Shading {
            light,
            ..Default::default()
        });
        let mut vk = Raycaster::vulkan(&gpu.device, &volume).unwrap();
        let mut rf = Raycaster::reference(volume.clone());
        let march = if light.is_some() { lit } else { gi_only };
        let (a, _) = vk.render(&rig, &CORNERS, &march, &tf).unwrap();
        let (r, _) = rf.render(&rig, &CORNERS, &march, &tf).unwrap();
        let (iv, ir) = (vk.illumination().unwrap(), rf.illumination().unwrap());
        assert!(!iv.is_empty());
        assert_eq!(iv, ir, "illumination volume, light {light:?}");
        if march.shading.is_none() {
            assert_eq!(diff(&a, &r).identical, 1.0, "gi alone");
        } else {
            assert_lit_close(&format!("gi + shading, light {light:?}"), diff(&a, &r));
        }
        let (no_gi, _) = vk
            .render(&rig, &CORNERS, &MarchSettings { gi: None, ..march }, &tf)
            .unwrap();
        assert!(
            luminance(&a) < 0.97 * luminance(&no_gi),
            "light {light:?}: shadows and occlusion darkened nothing"
        );
        let all = MarchSettings {
            iso: iso(0.45),
            clip: [plane([0.0, 0.0, 1.0], 10.0), None, None, None],
            ..lit
        };
        let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &all, &tf);
        assert_lit_close(&format!("all effects, light {light:?}"), diff(&a, &r));
    }
    gpu.finish();
}

/// Shadows fall behind occluders and nowhere else: an opaque slab over half of the volume
/// shades the grid points below it towards the light, and only those; ambient occlusion is
/// lower next to the slab than in open space.
#[test]
fn shadows_fall_behind_occluders() {
    let gpu = gpu();
    let volume = Arc::new(
        Volume::from_fn([32, 32, 32], [1.0; 3], "slab", |x, y, _| {
            if (24..28).contains(&y) && x < 16 {
                1.0
            } else {
                0.0
            }
        })
        .unwrap(),
    );
    let tf = tf_points(&[
        (0.0, [1.0, 1.0, 1.0, 0.0]),
        (0.5, [1.0, 1.0, 1.0, 0.0]),
        (1.0, [1.0, 1.0, 1.0, 1.0]),
    ]);
    let rig = Rig::framing(volume.extent_mm(), 16);
    let march = MarchSettings {
        gi: Some(GlobalIllumination::default()),
        shading: Some(Shading {
            light: Some([0.0, 1.0, 0.0]),
            ..Default::default()
        }),
        ..Default::default()
    };
    for mut rc in [
        Raycaster::vulkan(&gpu.device, &volume).unwrap(),
        Raycaster::reference(volume.clone()),
    ] {
        rc.render(&rig, &CORNERS, &march, &tf).unwrap();
        let illum = rc.illumination().unwrap();
        // Grid points are every second voxel: 16^3.
        let at = |x: usize, y: usize, z: usize| illum[(z / 2 * 16 + y / 2) * 16 + x / 2];
        let shadow = |w: u32| (w & 0xffff) as f32 / 65535.0;
        let ao = |w: u32| (w >> 16) as f32 / 65535.0;
        assert!(shadow(at(8, 8, 16)) < 0.01, "under the slab");
        assert_eq!(shadow(at(24, 8, 16)), 1.0, "beside the slab");
        assert!(ao(at(8, 22, 16)) < ao(at(24, 8, 16)) - 0.05, "occlusion");
        assert_eq!(ao(at(24, 8, 16)), 1.0, "open space");
    }
    gpu.finish();
}

/// The illumination volume is computed only for frames with global illumination and only when
/// the light, transfer function, clipping (or its own settings) changed: not for a new view.
#[test]
fn illumination_reruns_only_when_its_inputs_change() {
    let gpu = gpu();
    let volume = head(32);
    let tf = phantom_tf();
    let other_tf = TransferFunction::preset("mri-brain").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 16);
    let turned = Rig {
        azimuth_deg: 30.0,
        ..rig.clone()
    };
    let lit = |light: [f32; 3]| Shading {
        light: Some(light),
        ..Default::default()
    };
    let gi = MarchSettings {
        gi: Some(GlobalIllumination::default()),
        shading: Some(lit([0.0, 1.0, 0.0])),
        ..Default::default()
    };
    let steps: Vec<(&str, &Rig, MarchSettings, &TransferFunction, u32)> = vec![
        ("no gi", &rig, MarchSettings::default(), &tf, 0),
        (
            "no gi, shaded",
            &rig,
            MarchSettings { gi: None, ..gi },
            &tf,
            0,
        ),
        ("gi", &rig, gi, &tf, 1),
        ("gi again", &rig, gi, &tf, 1),
        ("another view", &turned, gi, &tf, 1),
        (
            "new light",
            &rig,
            MarchSettings {
                shading: Some(lit([1.0, 0.0, 0.0])),
                ..gi
            },
            &tf,
            2,
        ),
        ("new transfer function", &rig, gi, &other_tf, 3),
        (
            "new clipping plane",
            &rig,
            MarchSettings {
                clip: [plane([1.0, 0.0, 0.0], 0.0), None, None, None],
                ..gi
            },
            &other_tf,
            4,
        ),
        (
            "new occlusion radius",
            &rig,
            MarchSettings {
                gi: Some(GlobalIllumination { ao_radius: 2.0 }),
                ..gi
            },
            &other_tf,
            5,
        ),
    ];
    for mut rc in [
        Raycaster::vulkan(&gpu.device, &volume).unwrap(),
        Raycaster::reference(volume.clone()),
    ] {
        for (name, rig, march, tf, runs) in &steps {
            let (_, t) = rc.render(rig, &CORNERS, march, tf).unwrap();
            assert_eq!(rc.illumination_runs(), *runs, "{:?}: {name}", rc.backend());
            if march.gi.is_none() {
                assert_eq!(t.illumination_ms, 0.0);
            }
        }
    }
    gpu.finish();
}

/// Clipping with every effect on: a plane exactly through voxel centres matches the reference;
/// a plane that removes the whole volume leaves nothing (no surface, no light, no NaN).
#[test]
fn clipping_with_every_effect() {
    let gpu = gpu();
    let volume = head(49);
    let tf = phantom_tf();
    let rig = Rig {
        azimuth_deg: 70.0,
        ..Rig::framing(volume.extent_mm(), 40)
    };
    let all = MarchSettings {
        iso: iso(0.45),
        gi: Some(GlobalIllumination::default()),
        shading: Some(Shading::default()),
        ..Default::default()
    };
    // 49 voxels: the centre voxel 24 is world 0, so x <= 0 runs through voxel centres.
    let through = MarchSettings {
        clip: [plane([1.0, 0.0, 0.0], 0.0), None, None, None],
        ..all
    };
    let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &through, &tf);
    assert_lit_close("through voxel centres", diff(&a, &r));
    assert!(mean_alpha(&a) > 0.01);
    let gone = MarchSettings {
        clip: [plane([0.0, 0.0, 1.0], -1000.0), None, None, None],
        ..all
    };
    let (a, r) = both(&gpu, &volume, &rig, &CORNERS, &gone, &tf);
    assert!(
        a.iter().chain(&r).all(|p| *p == [0.0; 4]),
        "a plane beyond the volume must remove everything"
    );
    gpu.finish();
}

/// A ray's isosurface state (the previous sample) and its accumulated colour survive dispatch
/// boundaries: with 7 iterations per dispatch every ray crosses many boundaries, and the image
/// is bit-identical to the one-dispatch render.
#[test]
fn effects_survive_dispatch_boundaries() {
    let gpu = gpu();
    let volume = head(40);
    let tf = phantom_tf();
    let rig = Rig::framing(volume.extent_mm(), 24);
    let all = MarchSettings {
        iso: iso(0.27),
        gi: Some(GlobalIllumination::default()),
        shading: Some(Shading::default()),
        clip: [plane([0.0, 1.0, 0.0], 5.0), None, None, None],
        ..Default::default()
    };
    for skip in [true, false] {
        let march = MarchSettings { skip, ..all };
        let mut one = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
        let (a, ta) = one.render(&rig, &CORNERS, &march, &tf).unwrap();
        let mut many = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
        many.set_iteration_budget(7).unwrap();
        let (b, tb) = many.render(&rig, &CORNERS, &march, &tf).unwrap();
        assert_eq!(ta.dispatches, 1);
        assert!(tb.dispatches > 20, "{} dispatches", tb.dispatches);
        assert_eq!(diff(&a, &b).identical, 1.0, "skip {skip}");
    }
    let mut rc = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
    assert!(rc.set_iteration_budget(0).is_err());
    gpu.finish();
}

/// Bad effect settings are errors, not renders.
#[test]
fn invalid_effect_settings_are_errors() {
    let gpu = gpu();
    let volume = head(16);
    let tf = phantom_tf();
    let rig = Rig::framing(volume.extent_mm(), 8);
    let bad = [
        MarchSettings {
            iso: iso(1.5),
            ..Default::default()
        },
        MarchSettings {
            iso: Some(Isosurface {
                value: 0.5,
                color: [0.5; 3],
                opacity: 0.0,
            }),
            ..Default::default()
        },
        MarchSettings {
            iso: iso(0.5),
            step_voxels: 12.0,
            ..Default::default()
        },
        MarchSettings {
            gi: Some(GlobalIllumination { ao_radius: -1.0 }),
            ..Default::default()
        },
        MarchSettings {
            gi: Some(GlobalIllumination {
                ao_radius: f32::NAN,
            }),
            ..Default::default()
        },
    ];
    for march in bad {
        for mut rc in [
            Raycaster::vulkan(&gpu.device, &volume).unwrap(),
            Raycaster::reference(volume.clone()),
        ] {
            assert!(rc.render(&rig, &CORNERS, &march, &tf).is_err(), "{march:?}");
        }
    }
    gpu.finish();
}
