//! Scene files: parsing, resolution of relative paths, the built-in scene, and errors that name
//! the file, the key and the problem.

use crate::common;
use std::path::PathBuf;
use std::process::Command;

use lfsn::rank::{Axis, Order};
use lfsn::scene::Scene;

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-scene-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(name: &str, text: &str) -> String {
    let p = dir().join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn a_full_scene_file() {
    let tf = write("scene.tf", "0 0 0 0 0\n1 1 1 1 0.5\n");
    let _ = tf;
    let path = write(
        "full.toml",
        r#"
[volume]
source = "phantom:torso:32"
window = [0.0, 0.8]
[transfer_function]
file = "scene.tf"
[rig]
size = 64
fov_deg = 20.0
azimuth_deg = 45.0
convergence = 300.0
[march]
step = 0.25
early_termination = 0.95
skip = false
jitter_seed = 3
[[clip]]
normal = [1.0, 0.0, 0.0]
offset = 0.0
[[clip]]
normal = [0.0, 0.0, -1.0]
offset = 5.0
[rank]
axis = "y"
order = "entropy"
count = 8
"#,
    );
    let s = Scene::open(&path, &common::data_dir()).unwrap();
    assert_eq!(
        s.tf.points.len(),
        2,
        "the TF file resolves beside the scene"
    );
    assert_eq!(s.march.step_voxels, 0.25);
    assert!(!s.march.skip && s.march.jitter_seed == Some(3));
    assert_eq!(s.march.clip.iter().flatten().count(), 2);
    assert_eq!(
        (s.rank.axis, s.rank.order, s.rank.count, s.rank.size),
        (Axis::Y, Order::Entropy, 8, 64)
    );
    let v = s.load_volume().unwrap();
    let rig = s.rig_for(v.extent_mm());
    assert_eq!(
        (rig.width, rig.fov_y_deg, rig.azimuth_deg, rig.convergence),
        (64, 20.0, 45.0, Some(300.0))
    );
    assert!(Scene::open("phantom-head", &common::data_dir()).is_ok());
}

#[test]
fn bad_scenes_name_file_key_and_problem() {
    let cases = [
        ("unknown.toml", "[volume]\nsource = \"phantom:head\"\nsorce = 1\n", "sorce"),
        ("section.toml", "[volume]\nsource = \"phantom:head\"\n[lights]\nn = 1\n", "lights"),
        ("type.toml", "[volume]\nsource = \"phantom:head\"\n[rig]\nsize = \"big\"\n", "size"),
        ("step.toml", "[volume]\nsource = \"phantom:head\"\n[march]\nstep = 0.0\n", "step"),
        ("ert.toml", "[volume]\nsource = \"phantom:head\"\n[march]\nearly_termination = 2.0\n", "early-termination"),
        ("fov.toml", "[volume]\nsource = \"phantom:head\"\n[rig]\nfov_deg = 400.0\n", "field of view"),
        ("size.toml", "[volume]\nsource = \"phantom:head\"\n[rig]\nsize = 0\n", "rig.size"),
        ("missing.toml", "[volume]\nsource = \"nowhere.nii.gz\"\n", "volume.source"),
        ("novolume.toml", "[rig]\nsize = 64\n", "volume"),
        ("window.toml", "[volume]\nsource = \"phantom:head\"\nwindow = [5.0, 1.0]\n", "volume.window"),
        ("preset.toml", "[volume]\nsource = \"phantom:head\"\n[transfer_function]\npreset = \"neon\"\n", "neon"),
        ("both.toml", "[volume]\nsource = \"phantom:head\"\n[transfer_function]\npreset = \"phantom\"\nfile = \"x.tf\"\n", "exactly one"),
        ("axis.toml", "[volume]\nsource = \"phantom:head\"\n[rank]\naxis = \"w\"\n", "rank.axis"),
        ("count.toml", "[volume]\nsource = \"phantom:head\"\n[rank]\ncount = 0\n", "rank.count"),
        ("clip.toml", "[volume]\nsource = \"phantom:head\"\n[[clip]]\nnormal = [0.0, 0.0, 0.0]\noffset = 1.0\n", "clipping plane 1"),
        ("clips.toml", "[volume]\nsource = \"phantom:head\"\n[[clip]]\nnormal=[1.0,0.0,0.0]\noffset=0.0\n[[clip]]\nnormal=[1.0,0.0,0.0]\noffset=0.0\n[[clip]]\nnormal=[1.0,0.0,0.0]\noffset=0.0\n[[clip]]\nnormal=[1.0,0.0,0.0]\noffset=0.0\n[[clip]]\nnormal=[1.0,0.0,0.0]\noffset=0.0\n", "at most 4"),
        ("syntax.toml", "[volume\nsource = 1\n", "syntax"),
        ("iso.toml", "[volume]\nsource = \"phantom:head\"\n[isosurface]\nvalue = 2.0\n", "isosurface"),
        ("isotype.toml", "[volume]\nsource = \"phantom:head\"\n[isosurface]\nvalue = \"high\"\n", "value"),
        ("isomissing.toml", "[volume]\nsource = \"phantom:head\"\n[isosurface]\ncolor = [1.0, 1.0, 1.0]\n", "value"),
        ("gikey.toml", "[volume]\nsource = \"phantom:head\"\n[global_illumination]\nradius = 3.0\n", "radius"),
        ("girange.toml", "[volume]\nsource = \"phantom:head\"\n[global_illumination]\nambient_occlusion_radius = 100.0\n", "ambient-occlusion radius"),
    ];
    for (name, text, word) in cases {
        let path = write(name, text);
        let e = Scene::open(&path, &common::data_dir())
            .expect_err(name)
            .to_string();
        assert!(
            e.contains(name),
            "{name}: error does not name the file: {e}"
        );
        assert!(
            e.to_lowercase().contains(&word.to_lowercase()),
            "{name}: error lacks {word:?}: {e}"
        );
    }
    let e = Scene::open("no-such-scene", &common::data_dir())
        .unwrap_err()
        .to_string();
    assert!(e.contains("phantom-head"), "{e}");
}

#[test]
fn render_and_rank_take_a_scene() {
    let out = dir().join("lf");
    let path = write("small.toml", "[volume]\nsource = \"phantom:head:24\"\n[rig]\nsize = 16\n[rank]\ncount = 4\n[[clip]]\nnormal = [0.0, 1.0, 0.0]\noffset = 0.0\n");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_lfsn"))
            .args(args)
            .env("LFSN_VALIDATION", "1")
            .output()
            .unwrap()
    };
    let r = run(&[
        "render",
        "--scene",
        &path,
        "--views",
        "corners",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["rig"]["width"], 16);
    assert!(v["scene"].as_str().unwrap().ends_with("small.toml"));
    let rvi = dir().join("rvi.safetensors");
    let r = run(&[
        "rank",
        "--scene",
        &path,
        "--out",
        rvi.to_str().unwrap(),
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["images"], 4);
    let r = run(&["render", "--scene", &path, "--volume", "phantom:head"]);
    assert!(!r.status.success(), "--scene with --volume must be refused");
}

#[test]
fn shading_section_and_the_mni_head() {
    let path = write("shade.toml", "[volume]\nsource = \"phantom:head:16\"\n[shading]\nlight = [0.0, 0.0, 1.0]\nshininess = 8.0\n");
    let s = Scene::open(&path, &common::data_dir()).unwrap();
    let sh = s.march.shading.expect("shading on");
    assert_eq!((sh.light, sh.shininess), (Some([0.0, 0.0, 1.0]), 8.0));
    let bad = write(
        "shade-bad.toml",
        "[volume]\nsource = \"phantom:head:16\"\n[shading]\nshininess = 0.0\n",
    );
    let e = Scene::open(&bad, &common::data_dir())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("shade-bad.toml") && e.contains("shininess"),
        "{e}"
    );
    let mni = Scene::open("mni-head", &common::data_dir()).unwrap();
    assert!(mni.march.shading.is_some() && mni.march.clip[0].is_some());
    assert_eq!(mni.load_volume().unwrap().dims, [197, 233, 189]);
}

#[test]
fn isosurface_and_global_illumination_sections_and_mni_gi() {
    let path = write("gi.toml", "[volume]\nsource = \"phantom:head:24\"\n[rig]\nsize = 16\n[isosurface]\nvalue = 0.45\nopacity = 0.5\n[global_illumination]\nambient_occlusion_radius = 4.0\n");
    let s = Scene::open(&path, &common::data_dir()).unwrap();
    let iso = s.march.iso.expect("isosurface on");
    assert_eq!((iso.value, iso.opacity), (0.45, 0.5));
    assert_eq!(s.march.gi.expect("gi on").ao_radius, 4.0);
    assert!(s.march.shading.is_none(), "no [shading]: not shaded");
    let plain = Scene::open(
        &write("plain.toml", "[volume]\nsource = \"phantom:head\"\n"),
        &common::data_dir(),
    )
    .unwrap();
    assert!(plain.march.iso.is_none() && plain.march.gi.is_none() && plain.march.shading.is_none());
    let out = dir().join("gi-lf");
    let r = Command::new(env!("CARGO_BIN_EXE_lfsn"))
        .args([
            "render", "--scene", &path, "--views", "corners", "--json", "--out",
        ])
        .arg(&out)
        .env("LFSN_VALIDATION", "1")
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert!(v["timings"]["illumination_ms"].as_f64().unwrap() > 0.0);
    let gi = Scene::open("mni-gi", &common::data_dir()).unwrap();
    assert!(gi.march.iso.is_some() && gi.march.gi.is_some() && gi.march.shading.is_some());
}

#[test]
fn the_benches_scenes_parse_and_name_the_mni_volume() {
    let scenes = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/scenes");
    let mut count = 0;
    for entry in std::fs::read_dir(&scenes).unwrap() {
        let path = entry.unwrap().path();
        let s = Scene::open(&path.display().to_string(), &common::data_dir())
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            s.volume.ends_with("shared/data/mni152_t1_1mm.nii.gz"),
            "{}: {}",
            path.display(),
            s.volume
        );
        count += 1;
    }
    assert!(count >= 2, "benches/scenes holds the benches' scenes");
    // The peer benchmark's shaded job, as its script sets it up.
    let peer = Scene::open(
        &scenes.join("anchors-shaded.toml").display().to_string(),
        &common::data_dir(),
    )
    .unwrap();
    let shading = peer.march.shading.expect("shaded");
    assert_eq!(
        (
            shading.light,
            shading.ambient,
            shading.diffuse,
            shading.specular,
            shading.shininess
        ),
        (None, 0.2, 0.7, 0.2, 10.0)
    );
    assert_eq!(
        (
            peer.rig.azimuth_deg,
            peer.rig.elevation_deg,
            peer.march.step_voxels
        ),
        (Some(31.0), Some(18.9), 0.5)
    );
    assert_eq!(peer.tf.name, "mri-sparse");
}
