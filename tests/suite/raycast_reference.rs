//! The Vulkan ray caster against its Rust reference on the phantoms and the MNI volume, for
//! several rigs and transfer functions; skipping against no skipping; the macro-cell grid and its
//! classification against the CPU.

use crate::common;

use std::sync::Arc;

use common::{assert_close, both, diff, gpu, mean_alpha};
use lfsn::render::{
    table_scale, GpuRaycaster, MarchSettings, Raycaster, Rig, TransferFunction, CORNERS,
};
use lfsn::volume::{CellGrid, Volume, Window};

fn rigs(volume: &Volume, size: u32) -> Vec<(&'static str, Rig)> {
    let base = Rig::framing(volume.extent_mm(), size);
    vec![
        ("framed", base.clone()),
        (
            "close, oblique",
            Rig {
                distance: base.distance * 0.5,
                azimuth_deg: 35.0,
                elevation_deg: 20.0,
                ..base.clone()
            },
        ),
        (
            "convergence plane, wide spacing",
            Rig {
                spacing: base.spacing * 4.0,
                convergence: Some(base.distance),
                azimuth_deg: -120.0,
                ..base.clone()
            },
        ),
        (
            "non-square, narrow",
            Rig {
                width: size + 16,
                height: size - 8,
                fov_y_deg: 18.0,
                elevation_deg: -60.0,
                ..base
            },
        ),
    ]
}

fn check_volume(volume: Volume, tfs: &[&str], size: u32) {
    let gpu = gpu();
    let volume = Arc::new(volume);
    let march = MarchSettings::default();
    for tf_name in tfs {
        let tf = TransferFunction::preset(tf_name).unwrap();
        for (rig_name, rig) in rigs(&volume, size) {
            let (a, b) = both(&gpu, &volume, &rig, &CORNERS, &march, &tf);
            let d = diff(&a, &b);
            let what = format!("{} / {tf_name} / {rig_name}", volume.source);
            assert_close(&what, d);
            assert!(mean_alpha(&a) > 0.002, "{what}: nothing visible");
            eprintln!("{what}: {d:?}");
        }
    }
    gpu.finish();
}

#[test]
fn head_phantom_matches_reference() {
    check_volume(
        Volume::open("phantom:head:96", Window::Range).unwrap(),
        &["phantom", "mri-skin"],
        48,
    );
}

#[test]
fn torso_phantom_matches_reference() {
    check_volume(
        Volume::open("phantom:torso:96", Window::Range).unwrap(),
        &["ct-bone", "phantom"],
        48,
    );
}

#[test]
fn mni_volume_matches_reference() {
    let v = Volume::open(common::mni_path().to_str().unwrap(), Window::Range).unwrap();
    check_volume(v, &["mri-sparse", "mri-brain"], 48);
}

/// Skipping is lossless by construction (a skipped sample has alpha exactly 0 and the visited
/// samples are the same), so the images must be bit-identical, which is stronger than the
/// issue's "at most 1/255".
#[test]
fn skipping_is_lossless() {
    let gpu = gpu();
    let mni = Volume::open(common::mni_path().to_str().unwrap(), Window::Range).unwrap();
    let head = Volume::open("phantom:head:80", Window::Range).unwrap();
    for (volume, tf) in [(mni, "mri-sparse"), (head, "phantom")] {
        let tf = TransferFunction::preset(tf).unwrap();
        let mut vk = Raycaster::vulkan(&gpu.device, &volume).unwrap();
        for (name, rig) in rigs(&volume, 40) {
            for step in [0.5, 1.7] {
                let on = MarchSettings {
                    step_voxels: step,
                    ..Default::default()
                };
                let off = MarchSettings { skip: false, ..on };
                let (a, _) = vk.render(&rig, &CORNERS, &on, &tf).unwrap();
                let (b, _) = vk.render(&rig, &CORNERS, &off, &tf).unwrap();
                let d = diff(&a, &b);
                assert_eq!(
                    d.identical, 1.0,
                    "{} {name} step {step}: skipping changed the image: {d:?}",
                    volume.source
                );
            }
        }
        // The reference's skipping path is lossless too.
        let mut rf = Raycaster::reference(Arc::new(volume.clone()));
        let rig = Rig::framing(volume.extent_mm(), 32);
        let (a, _) = rf
            .render(&rig, &[0], &MarchSettings::default(), &tf)
            .unwrap();
        let (b, _) = rf
            .render(
                &rig,
                &[0],
                &MarchSettings {
                    skip: false,
                    ..Default::default()
                },
                &tf,
            )
            .unwrap();
        assert_eq!(diff(&a, &b).identical, 1.0);
    }
    gpu.finish();
}

#[test]
fn macro_cells_and_classification_match_cpu() {
    let gpu = gpu();
    for spec in ["phantom:torso:72", "phantom:head:50"] {
        let volume = Volume::open(spec, Window::Range).unwrap();
        let cpu = CellGrid::build(&volume);
        let mut rc = GpuRaycaster::new(&gpu.device, &volume, None).unwrap();
        assert_eq!(
            rc.volume().read_ranges(&gpu.device).unwrap(),
            cpu.ranges,
            "{spec}: macro-cell ranges"
        );
        for tf_name in ["phantom", "ct-bone", "mri-sparse"] {
            let tf = TransferFunction::preset(tf_name).unwrap();
            let rig = Rig::framing(volume.extent_mm(), 16);
            let march = MarchSettings::default();
            rc.render(&rig, &[0], &march, &tf).unwrap();
            let expect = cpu.classify(&tf.table(march.step_voxels), table_scale(), None);
            assert_eq!(
                rc.read_empty_flags().unwrap(),
                expect,
                "{spec} / {tf_name}: classification"
            );
            assert!(
                expect.contains(&1) && expect.contains(&0),
                "{spec} / {tf_name}: expected both empty and full cells"
            );
        }
    }
    gpu.finish();
}

/// Every trilinear sample in a cell lies within the cell's range: check it on random positions.
#[test]
fn cell_ranges_cover_trilinear_samples() {
    let volume = Volume::open("phantom:torso:40", Window::Range).unwrap();
    let grid = CellGrid::build(&volume);
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    for _ in 0..20000 {
        let p = [0, 1, 2].map(|a| rnd() * volume.dims[a] as f32 - 0.5);
        let pc = [0, 1, 2].map(|a| p[a].clamp(0.0, (volume.dims[a] - 1) as f32));
        let i0 = pc.map(|v| v.floor() as usize);
        let cell =
            [0, 1, 2].map(|a| ((p[a] / 8.0).floor().max(0.0) as usize).min(grid.cells[a] - 1));
        let [lo, hi] = grid.ranges[(cell[2] * grid.cells[1] + cell[1]) * grid.cells[0] + cell[0]];
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let q = [i0[0] + dx, i0[1] + dy, i0[2] + dz];
                    let q = [0, 1, 2].map(|a| q[a].min(volume.dims[a] - 1));
                    let v = u32::from(volume.at(q[0], q[1], q[2]));
                    assert!(
                        lo <= v && v <= hi,
                        "voxel {q:?} of a sample at {p:?} outside cell {cell:?} range {lo}..{hi}"
                    );
                }
            }
        }
    }
}
