//! What each effect costs: the MNI volume at 256 x 256, the 4 corner views, ms per view
//! (GPU timestamps, median of LFSN_BENCH_RUNS runs, default 5) for plain DVR from a scene file,
//! the bare ray caster with the same settings, and DVR with each effect alone and all together.
//! Effects a scene leaves off are not compiled into the kernel it runs (specialization
//! constants), so plain DVR from a scene must cost what the bare kernel costs. Global
//! illumination's illumination volume is computed once per light / transfer function / clipping
//! change; its cost is reported apart (`illumination_ms`), the per-view figures exclude it.
//! `cargo bench --bench effects`.

use std::sync::Arc;

use lfsn::render::{
    ClipPlane, GlobalIllumination, Isosurface, MarchSettings, Raycaster, Rig, Shading,
    TransferFunction, CORNERS,
};
use lfsn::scene::Scene;

#[path = "common.rs"]
mod common;
use common::median;

fn main() {
    let runs = common::runs(5);
    let path = "../shared/data/mni152_t1_1mm.nii.gz";
    let dir = std::env::temp_dir().join(format!("lfsn-effects-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene_path = dir.join("plain.toml");
    let abs = std::fs::canonicalize(path).expect("the MNI volume");
    std::fs::write(&scene_path, format!("[volume]\nsource = {:?}\n[transfer_function]\npreset = \"mri-brain\"\n[rig]\nsize = 256\n", abs.display().to_string())).unwrap();
    let scene = Scene::open(scene_path.to_str().unwrap(), &common::data_dir()).expect("scene");
    let volume = Arc::new(scene.load_volume().expect("volume"));
    let bare_volume = Arc::new(common::volume());
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let mut from_scene = Raycaster::vulkan(&device, &volume).unwrap();
    let mut bare = Raycaster::vulkan(&device, &bare_volume).unwrap();
    let tf = TransferFunction::preset("mri-brain").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 256);
    let clip = [
        Some(ClipPlane {
            normal: [1.0, 0.0, 0.0],
            offset: 0.0,
        }),
        None,
        None,
        None,
    ];
    let shading = Some(Shading::default());
    let iso = Some(Isosurface {
        value: 0.62,
        color: [0.95, 0.85, 0.75],
        opacity: 1.0,
    });
    let gi = Some(GlobalIllumination::default());
    let plain = MarchSettings::default();
    let cases: Vec<(&str, MarchSettings, bool)> = vec![
        ("bare kernel", plain, false),
        ("plain DVR from a scene file", scene.march, true),
        ("+ clipping plane", MarchSettings { clip, ..plain }, true),
        ("+ shading", MarchSettings { shading, ..plain }, true),
        ("+ isosurface", MarchSettings { iso, ..plain }, true),
        ("+ global illumination", MarchSettings { gi, ..plain }, true),
        (
            "all effects",
            MarchSettings {
                clip,
                shading,
                iso,
                gi,
                ..plain
            },
            true,
        ),
    ];
    let mut rows = Vec::new();
    for (name, march, use_scene) in cases {
        let rc = if use_scene {
            &mut from_scene
        } else {
            &mut bare
        };
        let scene_tf = if use_scene { &scene.tf } else { &tf };
        let (_, warm) = rc
            .render(&rig, &CORNERS, &march, scene_tf)
            .expect("warm-up");
        let t: Vec<f64> = (0..runs)
            .map(|_| {
                rc.render(&rig, &CORNERS, &march, scene_tf)
                    .expect("render")
                    .1
                    .ms_per_view
            })
            .collect();
        rows.push(serde_json::json!({
            "case": name,
            "ms_per_view": median(t),
            "illumination_ms": warm.illumination_ms,
        }));
    }
    let report = serde_json::json!({ "bench": "effects", "device": device.caps().name, "volume": path, "size": 256, "views": 4, "runs": runs, "results": rows });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
