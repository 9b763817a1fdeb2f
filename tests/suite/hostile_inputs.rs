//! Inputs that must not break the engine: lying headers, and a deterministic mutation fuzzer
//! over the volume (NIfTI, .dat/.raw, NRRD, MetaImage, DICOM), transfer-function (ParaView,
//! Slicer, Inviwo), scene and weights loaders. Every input gets Ok or an
//! error, never a panic, and a header cannot make the loader allocate beyond what the file
//! holds. Inputs that once broke a loader stay in tests/corpus/ as regression cases.

use crate::common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use lfsn::net::{Model, WeightType, Weights};
use lfsn::scene::Scene;
use lfsn::volume::{Volume, Window};

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// xorshift64*: the fuzzer's deterministic generator.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One random mutation: flip bits, overwrite with extreme values, truncate, insert or cut a
/// range, or duplicate a range.
fn mutate(input: &[u8], rng: &mut Rng, header: usize) -> Vec<u8> {
    let mut v = input.to_vec();
    let n = v.len().max(1);
    // Mutations favour the header, where the lies that matter live.
    let at = |rng: &mut Rng| {
        if rng.below(3) > 0 {
            rng.below(header.min(n))
        } else {
            rng.below(n)
        }
    };
    match rng.below(6) {
        0 => {
            for _ in 0..1 + rng.below(8) {
                let i = at(rng);
                if i < v.len() {
                    v[i] ^= 1 << rng.below(8);
                }
            }
        }
        1 => {
            let extremes: [&[u8]; 6] = [
                &[0xff, 0x7f],
                &[0x00, 0x80],
                &[0xff, 0xff, 0xff, 0x7f],
                &[0x00, 0x00, 0xc0, 0x7f],
                &[0x00, 0x00, 0x80, 0xff],
                &[0, 0, 0, 0],
            ];
            let e = extremes[rng.below(extremes.len())];
            let i = at(rng);
            for (k, b) in e.iter().enumerate() {
                if i + k < v.len() {
                    v[i + k] = *b;
                }
            }
        }
        2 => v.truncate(rng.below(n)),
        3 => {
            let i = rng.below(n);
            let bytes: Vec<u8> = (0..rng.below(64)).map(|_| rng.next() as u8).collect();
            v.splice(i.min(v.len())..i.min(v.len()), bytes);
        }
        4 => {
            let i = rng.below(n);
            let j = (i + rng.below(64)).min(v.len());
            v.drain(i.min(j)..j);
        }
        _ => {
            let i = rng.below(n);
            let j = (i + rng.below(256)).min(v.len());
            let dup = v[i.min(j)..j].to_vec();
            v.extend_from_slice(&dup);
        }
    }
    v
}

/// Runs `load` on the bytes written to `path`; a panic fails with the input kept for the
/// corpus.
fn survives(what: &str, path: &Path, bytes: &[u8], load: &dyn Fn(&Path) -> Result<(), String>) {
    std::fs::write(path, bytes).unwrap();
    let r = catch_unwind(AssertUnwindSafe(|| load(path)));
    if r.is_err() {
        let keep = dir().join(format!("crash-{what}"));
        std::fs::write(&keep, bytes).unwrap();
        panic!(
            "{what}: the loader panicked; input kept at {}",
            keep.display()
        );
    }
    if let Ok(Err(e)) = r {
        assert!(
            e.contains(path.to_str().unwrap()),
            "{what}: the error does not name the file: {e}"
        );
    }
}

/// A u8 NIfTI-1 file of `dims` (spacing 1, 1.5, 2).
fn nifti(dims: [i16; 3], data: &[u8]) -> Vec<u8> {
    common::nifti_bytes(dims, [1.0, 1.5, 2.0], 2, 8, 0.0, 0.0, data)
}

fn load_volume(p: &Path) -> Result<(), String> {
    Volume::open(p.to_str().unwrap(), Window::Range)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

#[test]
fn lying_nifti_headers_are_refused_before_allocating() {
    let d = dir();
    let data = vec![7u8; 64];
    for (name, dims) in [
        ("huge.nii", [32767i16, 32767, 32767]),
        ("two-to-the-31.nii", [2048, 1024, 1024]),
        ("negative.nii", [-4, 4, 4]),
        ("zero.nii", [0, 4, 4]),
    ] {
        let path = d.join(name);
        std::fs::write(&path, nifti(dims, &data)).unwrap();
        let e = load_volume(&path).unwrap_err();
        assert!(e.contains(name), "{e}");
        let gzp = d.join(format!("{name}.gz"));
        std::fs::write(&gzp, common::gz(&nifti(dims, &data))).unwrap();
        assert!(load_volume(&gzp).is_err());
    }
    let e = load_volume(&d.join("huge.nii")).unwrap_err();
    assert!(e.contains("promises") && e.contains("holds"), "{e}");
    // A datatype that disagrees with the data length.
    let mut wrong = nifti([4, 4, 4], &data);
    wrong[70..72].copy_from_slice(&16i16.to_le_bytes());
    wrong[72..74].copy_from_slice(&32i16.to_le_bytes());
    let path = d.join("f32-header-u8-data.nii");
    std::fs::write(&path, &wrong).unwrap();
    assert!(load_volume(&path).unwrap_err().contains("promises"));
    // The regression corpus: inputs that once broke a loader.
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    for entry in std::fs::read_dir(&corpus).unwrap() {
        let p = entry.unwrap().path();
        let r = catch_unwind(AssertUnwindSafe(|| {
            match p.extension().and_then(|e| e.to_str()) {
                Some("toml") => Scene::open(p.to_str().unwrap(), &common::data_dir())
                    .map(|_| ())
                    .map_err(|e| e.to_string()),
                Some("safetensors") => Weights::open(&p).map(|_| ()).map_err(|e| e.to_string()),
                _ => load_volume(&p),
            }
        }));
        assert!(
            matches!(r, Ok(Err(_))),
            "{}: expected a clean error",
            p.display()
        );
    }
}

#[test]
fn fuzzed_volumes_never_panic() {
    let d = dir();
    let voxels: Vec<u8> = (0..6 * 5 * 4).map(|i| (i * 37 % 251) as u8).collect();
    let plain = nifti([6, 5, 4], &voxels);
    let packed = common::gz(&plain);
    let raw: Vec<u8> = (0..6 * 5 * 4 * 2).map(|i| (i * 11) as u8).collect();
    std::fs::write(d.join("vol.raw"), &raw).unwrap();
    let dat = b"ObjectFileName: vol.raw\nResolution: 6 5 4\nSliceThickness: 1.0 1.0 2.0\nFormat: USHORT\n".to_vec();
    // The other readers, seeded with valid files of every kind.
    let g = common::formats::Grid::test();
    let seeds = d.join("seeds");
    std::fs::create_dir_all(&seeds).unwrap();
    g.write_nrrd(&seeds.join("a.nrrd"), "raw", false);
    g.write_nrrd(&seeds.join("b.nrrd"), "gzip", false);
    g.write_metaimage(&seeds.join("a.mha"), false);
    g.write_metaimage(&seeds.join("b.mha"), true);
    g.write_dicom(&seeds.join("dicom"), "1.2.3");
    let first_slice = std::fs::read_dir(seeds.join("dicom"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let dicom = std::fs::read(&first_slice).unwrap();
    g.write_dicom_multiframe(&seeds.join("multi.dcm"));
    let multiframe = std::fs::read(seeds.join("multi.dcm")).unwrap();
    let fuzz_dicom = d.join("fuzz-dicom");
    std::fs::create_dir_all(&fuzz_dicom).unwrap();
    std::fs::create_dir_all(d.join("fuzz-multi")).unwrap();
    let others: Vec<(&str, Vec<u8>, usize)> = vec![
        (
            "fuzz.nrrd",
            std::fs::read(seeds.join("a.nrrd")).unwrap(),
            400,
        ),
        (
            "fuzz-gz.nrrd",
            std::fs::read(seeds.join("b.nrrd")).unwrap(),
            400,
        ),
        ("fuzz.mha", std::fs::read(seeds.join("a.mha")).unwrap(), 400),
        (
            "fuzz-z.mha",
            std::fs::read(seeds.join("b.mha")).unwrap(),
            400,
        ),
        ("fuzz-dicom/slice.dcm", dicom, 900),
        ("fuzz-multi/multi.dcm", multiframe, 1200),
    ];
    let mut rng = Rng(0x1234_5678_9abc_def1);
    for i in 0..300 {
        for (name, seed, header) in &others {
            let m = mutate(seed, &mut rng, *header);
            survives(
                &format!("{i}-{}", name.replace('/', "-")),
                &d.join(name),
                &m,
                &load_volume,
            );
        }
        let m = mutate(&plain, &mut rng, 352);
        survives(
            &format!("nifti-{i}.nii"),
            &d.join("fuzz.nii"),
            &m,
            &load_volume,
        );
        let m = mutate(&packed, &mut rng, 64);
        survives(
            &format!("nifti-{i}.nii.gz"),
            &d.join("fuzz.nii.gz"),
            &m,
            &load_volume,
        );
        let m = mutate(&dat, &mut rng, dat.len());
        survives(
            &format!("dat-{i}.dat"),
            &d.join("fuzz.dat"),
            &m,
            &load_volume,
        );
    }
}

#[test]
fn fuzzed_scenes_and_weights_never_panic() {
    let d = dir();
    let scene = b"[volume]\nsource = \"phantom:head:16\"\nwindow = [0.0, 1.0]\n[transfer_function]\npoints = [[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 0.5]]\n[rig]\nsize = 32\nfov_deg = 30.0\n[march]\nstep = 0.5\n[[clip]]\nnormal = [1.0, 0.0, 0.0]\noffset = 0.0\n[shading]\nshininess = 8.0\n[isosurface]\nvalue = 0.4\n[global_illumination]\nambient_occlusion_radius = 4.0\n[rank]\ncount = 4\n".to_vec();
    let scene_load = |p: &Path| {
        Scene::open(p.to_str().unwrap(), &common::data_dir())
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let wpath = d.join("w.safetensors");
    Weights::he_init(Model::Orvi, 2, 1)
        .save(&wpath, WeightType::F16)
        .unwrap();
    let weights = std::fs::read(&wpath).unwrap();
    let header = u64::from_le_bytes(weights[..8].try_into().unwrap()) as usize + 8;
    let weights_load = |p: &Path| Weights::open(p).map(|_| ()).map_err(|e| e.to_string());
    let tf_seeds: Vec<(&str, &[u8])> = vec![
        ("fuzz.json", br#"[{"Name": "m", "RGBPoints": [-1000, 0, 0, 0, 0, 1, 0.5, 0.2, 3000, 1, 1, 1], "Points": [-1000, 0, 0.5, 0, 200, 0.4, 0.3, 1, 3000, 0.9, 0.5, 0]}]"#),
        ("fuzz.vp", b"1\n1\n0.9\n0.1\n0.2\n10\n8 -3024 0 -16.4 0 641.3 0.71 3071 0.7\n4 0 1 255 1\n16 -3024 0 0 0 -16.4 0.73 0.25 0.3 641.3 0.9 0.8 0.55 3071 1 1 1\n"),
        ("fuzz.itf", b"<?xml version=\"1.0\" ?>\n<InviwoWorkspace version=\"2\"><Points><Point><pos content=\"0.1\" /><rgba x=\"0\" y=\"0\" z=\"0\" w=\"0\" /></Point><Point><pos content=\"0.9\" /><rgba x=\"1\" y=\"0.5\" z=\"0.2\" w=\"0.4\" /></Point></Points></InviwoWorkspace>\n"),
    ];
    let tf_load = |p: &Path| {
        lfsn::render::TfPoints::open(p.to_str().unwrap(), lfsn::render::TfUnits::Normalised)
            .and_then(|t| t.resolve(Window::Range))
            .map(|_| ())
    };
    let mut rng = Rng(0x0fed_cba9_8765_4321);
    for i in 0..300 {
        for (name, seed) in &tf_seeds {
            let m = mutate(seed, &mut rng, seed.len());
            survives(&format!("tf-{i}-{name}"), &d.join(name), &m, &tf_load);
        }
        let m = mutate(&scene, &mut rng, scene.len());
        survives(
            &format!("scene-{i}.toml"),
            &d.join("fuzz.toml"),
            &m,
            &scene_load,
        );
        let m = mutate(&weights, &mut rng, header);
        survives(
            &format!("weights-{i}.safetensors"),
            &d.join("fuzz.safetensors"),
            &m,
            &weights_load,
        );
    }
}

#[test]
fn engine_refuses_bad_cameras_buffers_and_limits() {
    use lfsn::engine::{Engine, EngineBackend, EngineConfig};
    let d = dir();
    let scene = d.join("engine.toml");
    std::fs::write(
        &scene,
        "[volume]\nsource = \"phantom:head:24\"\n[rig]\nsize = 16\n",
    )
    .unwrap();
    let mut e = Engine::new(EngineConfig {
        backend: EngineBackend::Reference,
        settings: common::settings(),
        ..Default::default()
    })
    .unwrap();
    let mut frame = vec![0.0f32; 36 * 16 * 16 * 4];
    assert!(e.render_frame(&mut frame).is_err(), "no scene loaded");
    e.load_scene(scene.to_str().unwrap()).unwrap();
    for bad in [
        (f32::NAN, 0.0, 300.0),
        (0.0, f32::INFINITY, 300.0),
        (0.0, 0.0, -5.0),
        (0.0, 0.0, f32::NAN),
    ] {
        assert!(e.set_camera(bad.0, bad.1, bad.2).is_err(), "{bad:?}");
    }
    assert!(e.render_frame(&mut frame[1..]).is_err(), "short buffer");
    e.render_frame(&mut frame).unwrap();
    assert!(frame.iter().all(|v| v.is_finite()) && frame.iter().any(|v| *v != 0.0));
    // Another volume under the same scene; a bad one leaves the engine as it was.
    let bad = d.join("engine-bad.nii");
    std::fs::write(&bad, b"not a volume").unwrap();
    let err = e
        .load_volume(bad.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(err.contains("engine-bad.nii"), "{err}");
    let mut again = frame.clone();
    e.render_frame(&mut again).unwrap();
    assert!(again == frame, "a failed load changed the engine");
    e.load_volume("phantom:torso:24").unwrap();
    e.render_frame(&mut again).unwrap();
    assert!(again != frame, "the new volume changed nothing");

    // The memory estimate is known before allocation, and a limit below it is refused.
    let need = Engine::estimate(scene.to_str().unwrap(), &common::data_dir(), None)
        .unwrap()
        .total();
    let mut small = Engine::new(EngineConfig {
        backend: EngineBackend::Reference,
        memory_limit: Some(need / 2),
        settings: common::settings(),
        ..Default::default()
    })
    .unwrap();
    let err = small
        .load_scene(scene.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(err.contains("limit"), "{err}");
    assert!(small.memory_estimate().is_none(), "nothing was loaded");
    let mut enough = Engine::new(EngineConfig {
        backend: EngineBackend::Reference,
        memory_limit: Some(need),
        settings: common::settings(),
        ..Default::default()
    })
    .unwrap();
    enough.load_scene(scene.to_str().unwrap()).unwrap();
    // The estimate known before loading is the one the loaded engine reports.
    assert_eq!(enough.memory_estimate().unwrap().total(), need);
}

/// The estimate bounds what the engine really allocates on the device, for scenes with and
/// without global illumination and for each model.
#[test]
fn memory_estimate_bounds_real_device_use() {
    use lfsn::engine::{Engine, EngineBackend, EngineConfig};
    let d = dir();
    let gpu_check = Engine::new(EngineConfig {
        backend: EngineBackend::Vulkan,
        settings: common::settings(),
        ..Default::default()
    });
    let Ok(_) = gpu_check else {
        panic!("the tests need a Vulkan device (lavapipe)");
    };
    for (name, extra, model, k) in [
        ("plain", "", Model::Direct, 0),
        (
            "gi",
            "[global_illumination]\n[isosurface]\nvalue = 0.4\n",
            Model::Orvi,
            4,
        ),
    ] {
        let scene = d.join(format!("mem-{name}.toml"));
        std::fs::write(&scene, format!("[volume]\nsource = \"phantom:head:40\"\n[rig]\nsize = 32\n[rank]\ncount = 4\n{extra}")).unwrap();
        let w = d.join(format!("mem-{name}.safetensors"));
        Weights::he_init(model, k, 3)
            .save(&w, WeightType::F16)
            .unwrap();
        let mut e = Engine::new(EngineConfig {
            backend: EngineBackend::Vulkan,
            precision: Some(lfsn::net::Precision::F32),
            settings: common::settings(),
            ..Default::default()
        })
        .unwrap();
        let base = e.device_bytes_in_use().unwrap();
        e.load_scene(scene.to_str().unwrap()).unwrap();
        e.load_weights(&w).unwrap();
        let mut frame = vec![0.0f32; e.frame_len().unwrap()];
        e.render_frame(&mut frame).unwrap();
        let used = e.device_bytes_in_use().unwrap() - base;
        let estimate = e.memory_estimate().unwrap().total();
        eprintln!("{name}: device memory used {used} bytes, estimated {estimate}");
        assert!(
            used <= estimate,
            "{name}: used {used} > estimate {estimate}"
        );
    }
}
