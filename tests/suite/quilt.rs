//! Quilts: tile order and naming against a hand-made 2 x 3 example, the layouts of grids and
//! rows, their errors, and the quilts `render`, `synth` and the engine write.

use crate::common;

use common::{json_of, lfsn_output, scratch_dir};
use lfsn::lightfield::{LightField, Quilt};
use lfsn::render::Rig;

/// Six views of 2 x 1 pixels: view v has red 10 + 40 v, and green 0 at x = 0 and 200 at x = 1.
fn six_views() -> (Rig, Vec<[f32; 4]>) {
    let rig = Rig {
        width: 2,
        height: 1,
        rows: 1,
        cols: 6,
        ..Rig::framing([100.0; 3], 2)
    };
    let pixels = (0..6)
        .flat_map(|v| [0.0, 200.0].map(|g| [(10.0 + 40.0 * v as f32) / 255.0, g / 255.0, 0.0, 1.0]))
        .collect();
    (rig, pixels)
}

/// The 2 x 3 quilt of `six_views`, written out by hand: view 0 bottom left, left to right,
/// then upwards; the image's top row first.
const HAND_MADE: [u8; 48] = [
    170, 0, 0, 255, 170, 200, 0, 255, 210, 0, 0, 255, 210, 200, 0, 255, // views 4, 5
    90, 0, 0, 255, 90, 200, 0, 255, 130, 0, 0, 255, 130, 200, 0, 255, // views 2, 3
    10, 0, 0, 255, 10, 200, 0, 255, 50, 0, 0, 255, 50, 200, 0, 255, // views 0, 1
];

#[test]
fn a_quilt_matches_the_hand_made_two_by_three() {
    let (rig, pixels) = six_views();
    let q = Quilt::for_rig(&rig, Some([2, 3])).unwrap();
    assert_eq!(q.file_name("head"), "head_qs2x3a2.png");
    assert_eq!(q.size(), [4, 3]);
    assert_eq!(q.view_order, vec![0, 1, 2, 3, 4, 5]);
    let views: Vec<Option<&[[f32; 4]]>> = pixels.chunks(2).map(Some).collect();
    let mut out = vec![0u8; q.bytes()];
    q.fill(&views, &mut out).unwrap();
    assert_eq!(out, HAND_MADE);

    // Written with the light field: the PNG holds the same bytes, lightfield.json the layout.
    let dir = scratch_dir("quilt", "hand-made");
    let all: Vec<usize> = (0..6).collect();
    let lf = LightField::for_rig(&rig, &all, &pixels);
    lf.write_dir(&dir, &serde_json::json!({}), Some((&q, "head")))
        .unwrap();
    let png = image::open(dir.join("head_qs2x3a2.png"))
        .unwrap()
        .to_rgba8();
    assert_eq!(png.as_raw().as_slice(), HAND_MADE);
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("lightfield.json")).unwrap()).unwrap();
    assert_eq!(meta["quilt"]["file"], "head_qs2x3a2.png");
    assert_eq!(meta["quilt"]["columns"], 2);
    assert_eq!(meta["quilt"]["rows"], 3);
    assert_eq!(
        meta["quilt"]["view_order"],
        serde_json::json!([0, 1, 2, 3, 4, 5])
    );
    assert_eq!(meta["layout"]["columns"], 6);
    assert_eq!(meta["layout"]["views"][5]["file"], "view_00_05.png");
}

#[test]
fn quilt_layouts_of_grids_and_rows_and_their_errors() {
    let base = Rig::framing([100.0; 3], 8);
    // A grid keeps its cameras' layout: the bottom camera row is the bottom row of tiles.
    let grid = Rig {
        rows: 2,
        cols: 3,
        ..base.clone()
    };
    let q = Quilt::for_rig(&grid, None).unwrap();
    assert_eq!((q.columns, q.rows), (3, 2));
    assert_eq!(q.view_order, vec![3, 4, 5, 0, 1, 2]);
    // A row of 48 portrait tiles: the Looking Glass Portrait's 8 x 6.
    let row = Rig {
        rows: 1,
        cols: 48,
        width: 420,
        height: 560,
        ..base.clone()
    };
    let q = Quilt::for_rig(&row, None).unwrap();
    assert_eq!(
        (q.columns, q.rows, q.file_name("x")),
        (8, 6, "x_qs8x6a0.75.png".into())
    );
    let e = Quilt::for_rig(&grid, Some([4, 2])).unwrap_err();
    assert!(
        e.contains("4 x 2") && e.contains("6 views") && e.contains("2 x 3"),
        "{e}"
    );
    let mut out = vec![0u8; 10];
    let e = Quilt::for_rig(&grid, None)
        .unwrap()
        .fill(&[], &mut out)
        .unwrap_err();
    assert!(e.contains("10 bytes"), "{e}");
}

/// Decodes a PNG as RGBA8.
fn rgba(path: &std::path::Path) -> image::RgbaImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
}

#[test]
fn render_and_synth_write_quilts_by_the_convention() {
    let dir = scratch_dir("quilt", "render");
    let out = dir.join("row");
    let o = lfsn_output(&[
        "render",
        "--volume",
        "phantom:head:48",
        "--rig",
        "1x6",
        "--size",
        "8x4",
        "--view-cone",
        "10",
        "--azimuth",
        "-30",
        "--quilt",
        "--quilt-layout",
        "2x3",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let j = json_of(&o);
    assert_eq!(j["rig"]["cols"], 6);
    assert_eq!(j["rig"]["azimuth_deg"], -30.0);
    let quilt = rgba(&out.join("lightfield_qs2x3a2.png"));
    assert_eq!(quilt.dimensions(), (16, 12));
    // Each tile is its view composited over black (the view PNGs hold straight alpha).
    for v in 0..6u32 {
        let view = rgba(&out.join(format!("view_00_{v:02}.png")));
        let (tx, ty) = ((v % 2) * 8, (2 - v / 2) * 4);
        for (x, y, p) in view.enumerate_pixels() {
            let q = quilt.get_pixel(tx + x, ty + y);
            for c in 0..3 {
                let over_black = f32::from(p[c]) * f32::from(p[3]) / 255.0;
                assert!(
                    (f32::from(q[c]) - over_black).abs() <= 1.5,
                    "view {v} pixel ({x}, {y}) channel {c}: quilt {} against {over_black}",
                    q[c]
                );
            }
            assert_eq!(q[3], 255);
        }
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("lightfield.json")).unwrap()).unwrap();
    assert_eq!(meta["quilt"]["file"], "lightfield_qs2x3a2.png");

    // A display preset names its own layout; synth's layered views fill it.
    let out = dir.join("portrait");
    let o = lfsn_output(&[
        "synth",
        "--method",
        "layers",
        "--scene",
        "phantom-head",
        "--display",
        "looking-glass-portrait",
        "--size",
        "9x12",
        "--layers",
        "4",
        "--quilt",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let j = json_of(&o);
    assert_eq!(j["rig"]["cols"], 48);
    assert_eq!(
        rgba(&out.join("phantom-head_qs8x6a0.75.png")).dimensions(),
        (72, 72)
    );
    assert!(out.join("view_00_47.png").is_file());
}

#[test]
fn networks_and_blending_refuse_other_rigs_by_name() {
    let dir = scratch_dir("quilt", "refuse");
    let weights = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/phantom-head-direct.safetensors"
    );
    for (args, needle) in [
        (
            vec!["--method", "lfsn", "--weights", weights, "--rig", "1x48"],
            "this rig is 1 x 48",
        ),
        (
            vec![
                "--method",
                "lfsn",
                "--weights",
                weights,
                "--display",
                "looking-glass-go",
            ],
            "(display looking-glass-go)",
        ),
        (
            vec!["--method", "bilinear", "--rig", "3x3"],
            "this rig is 3 x 3",
        ),
        (vec!["--method", "layers", "--rig", "0x4"], "1..128 views"),
        (
            vec!["--method", "layers", "--quilt-layout", "5x5", "--quilt"],
            "5 x 5",
        ),
    ] {
        let mut all = vec![
            "synth",
            "--scene",
            "phantom-head",
            "--out",
            dir.to_str().unwrap(),
        ];
        all.extend(args);
        let o = lfsn_output(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(needle),
            "{all:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// The exported quilt imported by a second device, as a compositor would (drop the memory
/// before the device).
fn import_on_a_second_device(
    x: lfsn::engine::QuiltExport,
) -> (common::Gpu, lfsn::gpu::ImportedMemory) {
    let reader = common::gpu();
    let imported =
        lfsn::gpu::ImportedMemory::import(&reader.device, x.fd, x.info, x.quilt.bytes()).unwrap();
    (reader, imported)
}

/// An engine on `backend` with the phantom scene on a small Portrait rig and layered frames.
fn portrait_engine(backend: lfsn::engine::EngineBackend) -> lfsn::engine::Engine {
    let mut e = lfsn::engine::Engine::new(lfsn::engine::EngineConfig {
        backend,
        settings: common::settings(),
        ..Default::default()
    })
    .unwrap();
    e.load_scene("phantom-head").unwrap();
    let keys = lfsn::render::RigSpec::parse("display = \"looking-glass-portrait\"\nsize = [6, 8]");
    e.set_rig(&keys.unwrap()).unwrap();
    e.set_layered(Some(4)).unwrap();
    e
}

/// The exported quilt of a layered frame is composed on the device (`kernels/quilt.comp`) and
/// must equal the copy path's host composition, its twin, byte for byte.
#[test]
fn an_exported_quilt_is_read_in_place_and_the_copy_path_is_the_fallback() {
    use lfsn::engine::{EngineBackend, EngineError};
    let mut e = portrait_engine(EngineBackend::Vulkan);
    let mut copied = vec![0u8; e.quilt().unwrap().bytes()];
    e.render_quilt(&mut copied).unwrap();
    let supported = common::gpu().device.caps().external_memory_fd;
    match e.export_quilt() {
        Ok(x) => {
            assert!(supported);
            assert_eq!(x.quilt.size(), [48, 48]);
            // A second device imports the descriptor, as a compositor would, and reads the
            // frame where the engine wrote it.
            let (reader, imported) = import_on_a_second_device(x);
            e.render_quilt_exported().unwrap();
            assert_eq!(imported.bytes(), copied.as_slice());
            // The next frame lands in the same memory.
            e.set_camera(40.0, 10.0, 500.0).unwrap();
            e.render_quilt_exported().unwrap();
            let mut moved = vec![0u8; copied.len()];
            e.render_quilt(&mut moved).unwrap();
            assert_ne!(moved, copied);
            assert_eq!(imported.bytes(), moved.as_slice());
            drop(imported);
            reader.finish();
        }
        Err(EngineError::Unsupported(m)) => {
            assert!(!supported && m.contains("render_quilt"), "{m}");
        }
        Err(other) => panic!("{other}"),
    }
    // The frame semaphore: where the device exports one, a second device imports it and each
    // exported frame releases one wait; elsewhere a clear status says the render call's return
    // is the signal.
    let semaphores = common::gpu().device.caps().external_semaphore_fd;
    match e.export_frame_semaphore() {
        Ok(fd) => {
            assert!(semaphores && fd >= 0);
            let reader = common::gpu();
            let sem = lfsn::gpu::ImportedSemaphore::import(&reader.device, fd).unwrap();
            for _ in 0..2 {
                e.render_quilt_exported().unwrap();
                sem.wait().unwrap();
            }
            drop(sem);
            reader.finish();
        }
        Err(EngineError::Unsupported(m)) => {
            assert!(!semaphores, "{m}");
            assert!(
                m.contains("VK_KHR_external_semaphore_fd") && m.contains("read it then"),
                "{m}"
            );
        }
        Err(other) => panic!("{other}"),
    }
    assert!(
        e.validation_messages().is_empty(),
        "{:?}",
        e.validation_messages()
    );
    // Without a device there is nothing to export: a clear status, and the copy path works.
    let mut r = portrait_engine(EngineBackend::Reference);
    match r.export_quilt() {
        Err(EngineError::Unsupported(m)) => assert!(m.contains("copy path"), "{m}"),
        other => panic!("the reference backend exported memory: {other:?}"),
    }
    assert!(matches!(
        r.render_quilt_exported(),
        Err(EngineError::InvalidArgument(_))
    ));
    match r.export_frame_semaphore() {
        Err(EngineError::Unsupported(m)) => assert!(m.contains("reference backend"), "{m}"),
        other => panic!("the reference backend exported a semaphore: {other:?}"),
    }
    let mut on_reference = vec![0u8; copied.len()];
    r.render_quilt(&mut on_reference).unwrap();
    assert!(on_reference.iter().any(|&b| b != 0 && b != 255));
}

/// The engine's layered frames take the termination policy set on it: from the centre camera
/// on a Portrait row, per-layer termination keeps the slabs a front hides from the camera, so
/// its frame differs from ray termination's, as the refinement's frame differs from both and
/// changes with its floor; each equals layered synthesis with the same settings; the policy is
/// kept while layered synthesis is off, and a refinement alpha or floor outside (0, 1] is
/// refused.
#[test]
fn layered_frames_take_the_termination_policy_and_refinement() {
    use lfsn::layered::{LayeredSettings, LayeredSynth, SourceSet};
    use lfsn::render::LayerTermination::{PerLayer, Ray};
    let gpu = common::gpu();
    let mut e = portrait_engine(lfsn::engine::EngineBackend::Vulkan);
    e.set_layer_sources(SourceSet::Centre).unwrap();
    e.set_layered(None).unwrap();
    e.set_layer_termination(PerLayer);
    e.set_layered(Some(4)).unwrap();
    assert!(e.set_layer_refinement(Some(1.5)).is_err());
    assert!(e.set_layer_refinement_floor(Some(0.0)).is_err());
    let floor = Some(lfsn::layered::DEFAULT_REFINE_FLOOR);
    let configs = [
        (PerLayer, None, floor),
        (Ray, None, floor),
        (Ray, Some(0.5), None),
        (Ray, Some(0.5), floor),
    ];
    let mut frames = Vec::new();
    for (termination, refine, refine_floor) in configs {
        e.set_layer_termination(termination);
        e.set_layer_refinement(refine).unwrap();
        e.set_layer_refinement_floor(refine_floor).unwrap();
        let mut frame = vec![0.0f32; e.frame_len().unwrap()];
        e.render_frame(&mut frame).unwrap();
        frames.push(frame);
    }
    assert_ne!(frames[0], frames[1], "the policy changed nothing");
    assert_ne!(frames[1], frames[2], "the refinement changed nothing");
    assert_ne!(
        frames[2], frames[3],
        "the refinement's floor changed nothing"
    );
    // The same frames from layered synthesis itself.
    let scene = lfsn::scene::Scene::open("phantom-head", &common::data_dir()).unwrap();
    let volume = std::sync::Arc::new(scene.load_volume().unwrap());
    let keys = lfsn::render::RigSpec::parse("display = \"looking-glass-portrait\"\nsize = [6, 8]");
    let rig = scene
        .rig
        .overlaid(&keys.unwrap())
        .rig_for(volume.extent_mm())
        .unwrap();
    let mut rc = lfsn::render::Raycaster::vulkan(&gpu.device, &volume).unwrap();
    let mut synth = LayeredSynth::new(Some(&gpu.device)).unwrap();
    let all: Vec<usize> = (0..rig.view_count()).collect();
    for ((termination, refine, refine_floor), frame) in configs.into_iter().zip(&frames) {
        let settings = LayeredSettings {
            layers: 4,
            sources: SourceSet::Centre,
            termination,
            refine,
            refine_floor,
            ..Default::default()
        };
        let views = synth
            .synthesise(&mut rc, &rig, &scene.march, &scene.tf, &settings, &all)
            .unwrap()
            .views
            .concat();
        let want: &[f32] = bytemuck::cast_slice(&views);
        assert_eq!(
            frame.as_slice(),
            want,
            "{termination:?}, refinement {refine:?}, floor {refine_floor:?}"
        );
    }
    drop((synth, rc, e));
    gpu.finish();
}

/// A quilt whose width is not a multiple of 4 pixels is composed on the host, the kernel
/// refuses it with a message, and the exported frame is the copy path's.
#[test]
fn a_quilt_of_odd_width_is_composed_on_the_host() {
    use lfsn::engine::{EngineBackend, EngineError};
    let gpu = common::gpu();
    let mut e = portrait_engine(EngineBackend::Vulkan);
    let keys = lfsn::render::RigSpec::parse(
        "display = \"looking-glass-portrait\"\nsize = [5, 8]\nquilt = [6, 8]",
    );
    e.set_rig(&keys.unwrap()).unwrap();
    let quilt = e.quilt().unwrap();
    assert_eq!(quilt.size(), [30, 64]);
    assert!(!lfsn::lightfield::QuiltCompositor::takes(&quilt));
    let mut c = lfsn::lightfield::QuiltCompositor::new(&gpu.device).unwrap();
    let buf =
        lfsn::gpu::Buffer::new(&gpu.device, "b", 1 << 20, lfsn::gpu::BufferUsage::Storage).unwrap();
    let err = c.compose(&quilt, &buf, &buf).unwrap_err().to_string();
    assert!(err.contains("multiple of 4"), "{err}");
    let mut copied = vec![0u8; quilt.bytes()];
    e.render_quilt(&mut copied).unwrap();
    match e.export_quilt() {
        Ok(x) => {
            let (reader, imported) = import_on_a_second_device(x);
            e.render_quilt_exported().unwrap();
            assert_eq!(imported.bytes(), copied.as_slice());
            drop(imported);
            reader.finish();
        }
        Err(EngineError::Unsupported(_)) => {}
        Err(other) => panic!("{other}"),
    }
    drop((c, buf, e));
    gpu.finish();
}
