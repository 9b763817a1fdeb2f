//! Rigs beyond the 6 x 6 grid: R x C grids and horizontal-parallax rows set by a view cone and a
//! focal plane, parallax limits, the ray caster and its twin on them, layered synthesis on a
//! row, and the networks' refusal of rigs they were not trained for.

use crate::common;

use std::sync::Arc;

use common::{assert_close, both, diff, gpu};
use lfsn::eval::psnr;
use lfsn::layered::{
    reproject, Blend, GpuReprojector, Interpolation, LayeredSettings, LayeredSynth, Reprojection,
    SourceSet,
};
use lfsn::render::{
    ClipPlane, LayerTermination, MarchSettings, ParallaxLimits, Raycaster, Rig, RigSpec,
    TransferFunction,
};
use lfsn::volume::{Volume, Window};

fn head() -> Arc<Volume> {
    Arc::new(Volume::open("phantom:head:64", Window::Range).expect("head phantom"))
}

/// A row of `n` views over a `cone` degree view cone, focused on the volume's centre.
fn row(volume: &Volume, n: u32, cone: f32, [w, h]: [u32; 2]) -> Rig {
    let spec = RigSpec {
        views: Some([1, n]),
        size: Some(lfsn::render::Size::Sized([w, h])),
        view_cone_deg: Some(cone),
        ..Default::default()
    };
    spec.rig_for(volume.extent_mm()).expect("row rig")
}

/// Where camera `v` of `rig` sees world point `p`, in pixels (x right, y down).
fn project(rig: &Rig, v: usize, p: glam::Vec3) -> [f32; 2] {
    let b = rig.basis();
    let cam = rig.camera(v);
    let d = p - cam.origin;
    let z = d.dot(b.forward);
    let [tx, ty] = rig.tan_half();
    let u = d.dot(b.right) / z - cam.shift[0];
    let w = d.dot(b.up) / z - cam.shift[1];
    [
        (u / tx + 1.0) * 0.5 * rig.width as f32,
        (1.0 - w / ty) * 0.5 * rig.height as f32,
    ]
}

#[test]
fn the_focal_plane_stays_put_and_a_cone_spaces_cameras_at_equal_angles() {
    let volume = head();
    let rigs = [
        row(&volume, 48, 40.0, [42, 56]),
        Rig {
            rows: 3,
            cols: 4,
            spacing: Rig::framing(volume.extent_mm(), 32).spacing * 5.0,
            convergence: Some(Rig::framing(volume.extent_mm(), 32).distance * 0.9),
            azimuth_deg: 30.0,
            elevation_deg: -20.0,
            ..Rig::framing(volume.extent_mm(), 32)
        },
    ];
    for rig in &rigs {
        rig.validate().unwrap();
        let f = rig.convergence.unwrap();
        let b = rig.basis();
        let centre = -b.forward * rig.distance;
        // A point on the focal plane, off the axis: every view sees it at the same pixel.
        let p = centre + b.forward * f + b.right * 9.0 - b.up * 5.0;
        let first = project(rig, 0, p);
        for v in 1..rig.view_count() {
            let q = project(rig, v, p);
            assert!(
                (q[0] - first[0]).abs() < 2e-3 && (q[1] - first[1]).abs() < 2e-3,
                "{}: view {v} sees the focal point at {q:?}, view 0 at {first:?}",
                rig.layout_name()
            );
        }
        // A point off the plane moves between views: parallax is there.
        let near = centre + b.forward * (f * 0.8);
        let moved = project(rig, rig.view_count() - 1, near)[0] - project(rig, 0, near)[0];
        assert!(
            moved.abs() > 1.0,
            "{}: no parallax ({moved})",
            rig.layout_name()
        );
    }
    // The row's cameras, seen from the focal plane's centre, span the cone in equal steps.
    let r = &rigs[0];
    let (f, b) = (r.convergence.unwrap(), r.basis());
    let centre = -b.forward * r.distance;
    for v in 0..48 {
        let dx = (r.camera(v).origin - centre).dot(b.right);
        let angle = (dx / f).atan().to_degrees();
        let want = (v as f32 / 47.0 - 0.5) * 40.0;
        assert!(
            (angle - want).abs() < 1e-3,
            "view {v}: {angle} degrees, want {want}"
        );
    }
    // View 0 is the leftmost camera.
    assert!((r.camera(0).origin - centre).dot(b.right) < 0.0);
}

#[test]
fn the_ray_caster_and_its_twin_render_any_rig() {
    let gpu = gpu();
    let volume = head();
    let tf = TransferFunction::preset("phantom").unwrap();
    let base = Rig::framing(volume.extent_mm(), 24);
    let rigs = [
        (
            "1 x 48 row, 40 degree cone",
            row(&volume, 48, 40.0, [18, 24]),
        ),
        (
            "3 x 4 grid, converged, oblique",
            Rig {
                rows: 3,
                cols: 4,
                spacing: base.spacing * 3.0,
                convergence: Some(base.distance),
                azimuth_deg: 50.0,
                ..base.clone()
            },
        ),
        (
            "8 x 9 grid, stretched pixels",
            Rig {
                rows: 8,
                cols: 9,
                aspect: Some(16.0 / 9.0),
                ..Rig::framing(volume.extent_mm(), 12)
            },
        ),
        (
            "one camera",
            Rig {
                rows: 1,
                cols: 1,
                ..base
            },
        ),
    ];
    let march = MarchSettings::default();
    for (name, rig) in &rigs {
        let all: Vec<usize> = (0..rig.view_count()).collect();
        let (a, b) = both(&gpu, &volume, rig, &all, &march, &tf);
        assert_close(name, diff(&a, &b));
        // Each view is the same whether it is rendered alone or with the others.
        let last = rig.view_count() - 1;
        let (alone, _) = both(&gpu, &volume, rig, &[last], &march, &tf);
        let px = (rig.width * rig.height) as usize;
        assert_eq!(diff(&alone, &a[last * px..]).identical, 1.0, "{name}");
        assert!(common::mean_alpha(&a) > 0.01, "{name}: nothing visible");
    }
    // A view index past the rig is an error naming the rig.
    let mut rc = Raycaster::reference(volume.clone());
    let e = rc
        .render(&rigs[1].1, &[12], &march, &tf)
        .unwrap_err()
        .to_string();
    assert!(e.contains("3 x 4"), "{e}");
    gpu.finish();
}

#[test]
fn parallax_limits_keep_a_slab_around_the_focal_plane() {
    let gpu = gpu();
    let volume = head();
    let tf = TransferFunction::preset("phantom").unwrap();
    let open = row(&volume, 6, 30.0, [32, 32]);
    let limited = Rig {
        parallax: Some(ParallaxLimits {
            near: 5.0,
            far: 12.0,
        }),
        ..open.clone()
    };
    let march = MarchSettings::default();
    let views = [0, 5];
    let (full, _) = both(&gpu, &volume, &open, &views, &march, &tf);
    let (a, b) = both(&gpu, &volume, &limited, &views, &march, &tf);
    assert_close("limited", diff(&a, &b));
    assert!(
        common::mean_alpha(&a) < 0.9 * common::mean_alpha(&full) && common::mean_alpha(&a) > 0.0,
        "limits keep {} of {} alpha",
        common::mean_alpha(&a),
        common::mean_alpha(&full)
    );
    // The limits are the two clipping planes perpendicular to the view at focal - near and
    // focal + far: the same image as those planes given by hand.
    let mut by_hand = march;
    for (slot, p) in limited.parallax_planes().into_iter().enumerate() {
        by_hand.clip[slot] = Some(p);
    }
    let (c, _) = both(&gpu, &volume, &open, &views, &by_hand, &tf);
    assert_eq!(diff(&a, &c).identical, 1.0);
    // With the scene's planes they must fit the kernel's four.
    let mut crowded = march;
    for slot in 0..3 {
        crowded.clip[slot] = Some(ClipPlane {
            normal: [1.0, 0.0, 0.0],
            offset: 100.0 + slot as f32,
        });
    }
    let e = Raycaster::reference(volume.clone())
        .render(&limited, &views, &crowded, &tf)
        .unwrap_err()
        .to_string();
    assert!(e.contains("parallax limits"), "{e}");
    // The disparity at the limits is what a display's depth budget is set in.
    let f = limited.convergence.unwrap();
    assert_eq!(limited.disparity_px(f), 0.0);
    assert!(limited.disparity_px(f - 5.0) > 0.0 && limited.disparity_px(f + 12.0) > 0.0);
    gpu.finish();
}

#[test]
fn layered_synthesis_serves_a_row_from_its_ends_and_middle() {
    let gpu = gpu();
    let volume = head();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = row(&volume, 12, 12.0, [40, 40]);
    let march = MarchSettings::default();
    let all: Vec<usize> = (0..12).collect();
    let mut truth = Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let (want, _) = truth.render(&rig, &all, &march, &tf).unwrap();
    let px = 1600;
    let mut rc = Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let mut synth = LayeredSynth::new(Some(&gpu.device)).unwrap();
    let mut mean = Vec::new();
    for sources in [SourceSet::Corners, SourceSet::CornersAndMiddle] {
        assert_eq!(
            sources.views(&rig),
            match sources {
                SourceSet::Corners => vec![0, 11],
                _ => vec![0, 5, 11],
            }
        );
        let settings = LayeredSettings {
            sources: sources.clone(),
            ..Default::default()
        };
        let got = synth
            .synthesise(&mut rc, &rig, &march, &tf, &settings, &all)
            .unwrap();
        let srcs = sources.views(&rig);
        let scores: Vec<f64> = (0..12)
            .filter(|v| !srcs.contains(v))
            .map(|v| psnr(&got.views[v], &want[v * px..(v + 1) * px]).min(100.0))
            .collect();
        mean.push(scores.iter().sum::<f64>() / scores.len() as f64);
        eprintln!("{sources}: {scores:.2?}");
    }
    // A middle source halves the longest baseline a view is synthesised across.
    assert!(
        mean[1] > mean[0],
        "ends {:.2} dB, with the middle {:.2} dB",
        mean[0],
        mean[1]
    );
    // The reprojection kernel (its row variant: no vertical fractions) and its twin (the full
    // 2-D resampling) agree bit for bit on the row, from sources on it and from the widened
    // centre camera, whose margin shifts every layer by whole pixels vertically.
    let mut rf = Raycaster::reference(volume.clone());
    let mut gr = GpuReprojector::new(&gpu.device).unwrap();
    for sources in [SourceSet::CornersAndMiddle, SourceSet::Centre] {
        let layout = sources.layout(&rig, rc.volume_shape()).unwrap();
        let (l, planes, _) = rf
            .render_layers(
                &layout.rig,
                &layout.views,
                &march,
                &tf,
                6,
                LayerTermination::PerLayer,
            )
            .unwrap();
        let r = Reprojection::from_layout(&rig, &planes, &layout, &all, Interpolation::CatmullRom)
            .unwrap();
        assert!(r.is_row(), "{sources}: a vertical fraction on a row");
        let buf =
            lfsn::gpu::upload_buffer(&gpu.device, "layers", bytemuck::cast_slice(&l)).unwrap();
        for blend in [Blend::Weights, Blend::Visibility] {
            let r = Reprojection { blend, ..r.clone() };
            for ert in [0.99f32, 1.0] {
                let got = gr.run(&r, &buf, ert).unwrap().0.concat();
                let d = diff(&got, &reproject(&r, &l, ert));
                assert_eq!(
                    d.identical, 1.0,
                    "{sources}, {blend:?}, termination {ert}: {d:?}"
                );
            }
        }
    }
    // Along the row, a view between two sources takes them linearly.
    let w = SourceSet::CornersAndMiddle
        .layout(&rig, rc.volume_shape())
        .unwrap()
        .weights(&rig, 3);
    let eps = 1e-5;
    assert!(
        (w[0] - 0.4).abs() < eps && (w[1] - 0.6).abs() < eps,
        "{w:?}"
    );
    drop((gr, rc, truth, synth));
    gpu.finish();
}
