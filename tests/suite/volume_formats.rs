//! One volume in every format: NIfTI, NRRD (attached, detached, gzip, ascii), MetaImage
//! (inline, detached, compressed) and a DICOM series all load to the same voxels in the same
//! RAS frame, render the same image, and the MNI volume converted to NRRD and MetaImage renders
//! like the NIfTI through the command line. Errors name the file.

use std::path::{Path, PathBuf};

use crate::common::formats::{pixel_module, write_dicom_slice, DicomSlice, Encoding, Grid};
use crate::common::{json_of, lfsn_output, scratch_dir};
use lfsn::render::{MarchSettings, Raycaster, RigSpec, TfPoints, TfUnits};
use lfsn::volume::{Volume, Window};

fn open(p: &Path) -> Volume {
    Volume::open(p.to_str().unwrap(), Window::Range)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn open_err(p: &Path) -> String {
    Volume::open(p.to_str().unwrap(), Window::Range)
        .err()
        .unwrap_or_else(|| panic!("{} loaded", p.display()))
        .to_string()
}

/// Every copy of `g` that the readers take, by path.
fn every_copy(g: &Grid, d: &Path) -> Vec<PathBuf> {
    let mut paths = vec![
        d.join("v.nii"),
        d.join("v.nrrd"),
        d.join("v-gz.nhdr"),
        d.join("v-ascii.nrrd"),
    ];
    g.write_nifti(&paths[0]);
    g.write_nrrd(&paths[1], "raw", false);
    g.write_nrrd(&paths[2], "gzip", true);
    g.write_nrrd(&paths[3], "ascii", false);
    for (name, compressed) in [
        ("v.mha", false),
        ("v.mhd", false),
        ("v-z.mha", true),
        ("v-z.mhd", true),
    ] {
        let p = d.join(name);
        g.write_metaimage(&p, compressed);
        paths.push(p);
    }
    let dicom = d.join("series");
    g.write_dicom(&dicom, "1.2.826.0.1.3680043.2.1125.7");
    paths.push(dicom.clone());
    paths.push(
        dicom.join(
            std::fs::read_dir(&dicom)
                .unwrap()
                .next()
                .unwrap()
                .unwrap()
                .file_name(),
        ),
    );
    // Older scanners' implicit VR, RLE Lossless (encapsulated pixels), signed pixels.
    for (name, encoding) in [
        ("implicit", Encoding::Implicit),
        ("rle", Encoding::Rle),
        ("signed", Encoding::Signed),
    ] {
        let dir = d.join(format!("series-{name}"));
        g.write_dicom_as(
            &dir,
            &format!("1.2.826.0.1.3680043.2.1125.8.{}", encoding as u8),
            encoding,
        );
        paths.push(dir);
    }
    // An enhanced multi-frame image: one file, a frame per slice.
    let multi_dir = d.join("multiframe");
    std::fs::create_dir_all(&multi_dir).unwrap();
    g.write_dicom_multiframe(&multi_dir.join("enhanced.dcm"));
    paths.push(multi_dir);
    paths
}

#[test]
fn every_format_gives_the_same_voxels_in_ras() {
    let g = Grid::test();
    let d = scratch_dir("formats", "same");
    // The reference: the grid itself, already in RAS order.
    let raw: Vec<u8> = g.values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(d.join("ref.raw"), &raw).unwrap();
    std::fs::write(
        d.join("ref.dat"),
        format!(
            "RawFile: ref.raw\nResolution: {} {} {}\nFormat: INT16\nSpacing: {} {} {}\n",
            g.dims[0], g.dims[1], g.dims[2], g.spacing[0], g.spacing[1], g.spacing[2]
        ),
    )
    .unwrap();
    let reference = open(&d.join("ref.dat"));
    assert_eq!(reference.frame.file_axes, "none");
    for p in every_copy(&g, &d) {
        let v = open(&p);
        let name = p.display();
        assert_eq!(v.dims, g.dims, "{name}");
        assert_eq!(v.spacing, g.spacing, "{name}");
        assert_eq!(v.window, (-1000.0, reference.window.1), "{name}");
        assert!(
            v.data == reference.data,
            "{name}: the voxels differ from the RAS reference"
        );
        for a in 0..3 {
            assert!(
                (v.frame.origin_ras_mm[a] - g.origin[a]).abs() < 1e-4,
                "{name}: origin {:?}, {:?} expected",
                v.frame.origin_ras_mm,
                g.origin
            );
        }
        assert_eq!(v.frame.oblique_deg, 0.0, "{name}");
        let axes = match p.extension().and_then(|e| e.to_str()) {
            Some("nii") => "LAS",
            Some("nrrd" | "nhdr") => "PLS",
            Some("mha" | "mhd") => "SRP",
            _ => "LPS",
        };
        assert_eq!(v.frame.file_axes, axes, "{name}");
        let dicom = p.is_dir() || p.extension().is_some_and(|e| e == "dcm");
        assert_eq!(v.units.as_deref(), dicom.then_some("HU"), "{name}");
    }
}

#[test]
fn the_same_scene_renders_the_same_image_from_every_format() {
    let g = Grid::test();
    let d = scratch_dir("formats", "render");
    let (tf, window) = TfPoints::open("slicer-ct-bone", TfUnits::Normalised)
        .unwrap()
        .resolve(Window::Range)
        .unwrap();
    let spec = RigSpec::parse("size = 24\nviews = [2, 2]").unwrap();
    let mut first: Option<Vec<[f32; 4]>> = None;
    for p in every_copy(&g, &d) {
        let v = std::sync::Arc::new(Volume::open(p.to_str().unwrap(), window).unwrap());
        let rig = spec.rig_for(v.extent_mm()).unwrap();
        let (pixels, _) = Raycaster::reference(v)
            .render(&rig, &[0, 1, 2, 3], &MarchSettings::default(), &tf)
            .unwrap();
        assert!(
            pixels.iter().any(|px| px[3] > 0.0),
            "{}: an empty image",
            p.display()
        );
        match &first {
            None => first = Some(pixels),
            Some(f) => assert!(*f == pixels, "{}: another image", p.display()),
        }
    }
}

/// The MNI template as NRRD (gzip, other axis order) and MetaImage renders, through the whole
/// command line, exactly the image of the NIfTI file.
#[test]
fn the_mni_volume_renders_alike_from_nifti_nrrd_and_metaimage() {
    let g = Grid::mni(&crate::common::mni_path());
    let d = scratch_dir("formats", "mni");
    let nrrd = d.join("mni.nhdr");
    let mha = d.join("mni.mha");
    g.write_nrrd(&nrrd, "gzip", true);
    g.write_metaimage(&mha, true);
    let nifti = crate::common::mni_path();
    let mut images = Vec::new();
    for (i, v) in [nifti.as_path(), &nrrd, &mha].iter().enumerate() {
        let out = d.join(format!("out{i}"));
        let o = lfsn_output(&[
            "render",
            "--volume",
            v.to_str().unwrap(),
            "--size",
            "48",
            "--views",
            "corners",
            "--window",
            "0,255",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        let j = json_of(&o);
        assert_eq!(
            j["volume"]["dims"],
            serde_json::json!([197, 233, 189]),
            "{}",
            v.display()
        );
        let mut files: Vec<PathBuf> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                p.file_name()
                    .unwrap()
                    .to_str()
                    .unwrap()
                    .starts_with("view_")
            })
            .collect();
        files.sort();
        assert_eq!(files.len(), 4);
        images.push(
            files
                .iter()
                .map(|f| std::fs::read(f).unwrap())
                .collect::<Vec<_>>(),
        );
    }
    assert!(
        images[1] == images[0],
        "NRRD renders another image than NIfTI"
    );
    assert!(
        images[2] == images[0],
        "MetaImage renders another image than NIfTI"
    );
    // `info --volume` reads the same grid and frame from the NRRD copy.
    let o = lfsn_output(&["info", "--volume", nrrd.to_str().unwrap(), "--json"]);
    let j = json_of(&o);
    assert_eq!(j["dims"], serde_json::json!([197, 233, 189]));
    assert_eq!(j["frame"]["file_axes"], "PLS");
    assert_eq!(
        j["frame"]["origin_ras_mm"],
        serde_json::json!([-98.0, -134.0, -72.0])
    );
}

/// A CT series written by this test, rendered with a Slicer preset in HU from the command line;
/// `info --volume` reports HU, the range and the histogram.
#[test]
fn a_dicom_ct_series_renders_in_hounsfield_units() {
    let g = Grid::test();
    let dir = scratch_dir("formats", "ct").join("series");
    g.write_dicom(&dir, "1.2.3.4");
    // The engine (as a C host drives it) loads the series from a scene, in HU.
    let scene = dir.parent().unwrap().join("ct.toml");
    std::fs::write(
        &scene,
        "[volume]\nsource = \"series\"\n[transfer_function]\npreset = \"slicer-ct-bone\"\n[rig]\nsize = 8\n",
    )
    .unwrap();
    let mut engine = lfsn::engine::Engine::new(lfsn::engine::EngineConfig {
        backend: lfsn::engine::EngineBackend::Reference,
        settings: crate::common::settings(),
        ..Default::default()
    })
    .unwrap();
    engine.load_scene(scene.to_str().unwrap()).unwrap();
    let mut frame = vec![0.0f32; engine.frame_len().unwrap()];
    engine.render_frame(&mut frame).unwrap();
    assert!(
        frame.iter().any(|v| *v > 0.0),
        "the engine's frame is empty"
    );
    let out = dir.parent().unwrap().join("lf");
    let o = lfsn_output(&[
        "render",
        "--volume",
        dir.to_str().unwrap(),
        "--tf",
        "slicer-ct-bone",
        "--size",
        "16",
        "--views",
        "corners",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let j = json_of(&o);
    assert_eq!(j["volume"]["units"], "HU");
    assert_eq!(j["volume"]["window"], serde_json::json!([-3024.0, 3071.0]));
    let o = lfsn_output(&[
        "info",
        "--volume",
        dir.to_str().unwrap(),
        "--window",
        "-1024,3071",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for want in ["7 x 5 x 4 voxels", "file axes LPS", "HU", "histogram 15"] {
        assert!(text.contains(want), "info lacks {want:?}:\n{text}");
    }
    let j = json_of(&lfsn_output(&[
        "info",
        "--volume",
        dir.to_str().unwrap(),
        "--json",
    ]));
    let lo = g.values.iter().min().copied().unwrap() as f64;
    let hi = g.values.iter().max().copied().unwrap() as f64;
    assert_eq!(j["range"], serde_json::json!([lo, hi]));
    assert_eq!(
        j["histogram"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_u64().unwrap())
            .sum::<u64>(),
        140
    );
}

fn slice(series: &str, k: usize, z: f64, rows: usize) -> (String, DicomSlice) {
    (
        format!("s{k}.dcm"),
        DicomSlice {
            series: series.to_string(),
            instance: k,
            rows,
            columns: 3,
            pixel_spacing: [1.0, 1.0],
            orientation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            position: [0.0, 0.0, z],
            pixels: vec![1000u16 + k as u16; rows * 3],
            encoding: Encoding::Explicit,
        },
    )
}

fn series(dir: &Path, slices: &[(String, DicomSlice)]) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    for (name, s) in slices {
        write_dicom_slice(&dir.join(name), s);
    }
}

#[test]
fn bad_dicom_series_are_refused_naming_the_file() {
    let d = scratch_dir("formats", "bad-dicom");
    let dir = d.join("s");
    // Even slices load, and a README or other non-DICOM file beside them is skipped.
    series(
        &dir,
        &(0..4)
            .map(|k| slice("1.9", k, 2.0 * k as f64, 2))
            .collect::<Vec<_>>(),
    );
    std::fs::write(dir.join("README.txt"), "not an image").unwrap();
    let v = open(&dir);
    assert_eq!((v.dims, v.spacing), ([3, 2, 4], [1.0, 1.0, 2.0]));
    // A missing slice: uneven spacing, naming the slice after the gap.
    series(
        &dir,
        &[0, 1, 3, 4].map(|k| slice("1.9", k, 2.0 * k as f64, 2)),
    );
    let e = open_err(&dir);
    assert!(
        e.contains("uneven slice spacing") && e.contains("s3.dcm"),
        "{e}"
    );
    // Two series in one directory; naming one file picks its series.
    let mut mixed: Vec<_> = (0..3).map(|k| slice("1.9", k, 2.0 * k as f64, 2)).collect();
    mixed.extend((3..6).map(|k| slice("1.8", k, 2.0 * (k - 3) as f64, 2)));
    series(&dir, &mixed);
    let e = open_err(&dir);
    assert!(
        e.contains("holds 2 series: 1.9 (3 slices, e.g. s0.dcm), 1.8 (3 slices, e.g. s3.dcm)"),
        "{e}"
    );
    let picked = open(&dir.join("s4.dcm"));
    assert_eq!(picked.dims, [3, 2, 3]);
    // Another image size.
    let mut sizes: Vec<_> = (0..3).map(|k| slice("1.9", k, 2.0 * k as f64, 2)).collect();
    sizes.push(slice("1.9", 3, 6.0, 3));
    series(&dir, &sizes);
    let e = open_err(&dir);
    assert!(e.contains("s3.dcm") && e.contains("geometry"), "{e}");
    // The same position twice.
    series(
        &dir,
        &[0, 1, 2].map(|k| slice("1.9", k, if k == 2 { 2.0 } else { 2.0 * k as f64 }, 2)),
    );
    let e = open_err(&dir);
    assert!(e.contains("same position"), "{e}");
    // A tilted stack: positions shifted sideways.
    let mut tilted: Vec<_> = (0..3).map(|k| slice("1.9", k, 2.0 * k as f64, 2)).collect();
    for (k, s) in tilted.iter_mut().enumerate() {
        s.1.position[1] = 0.5 * k as f64;
    }
    series(&dir, &tilted);
    let e = open_err(&dir);
    assert!(e.contains("gantry tilt"), "{e}");
    // A multi-frame image that promises a frame more than its pixels hold.
    let multi = d.join("multi");
    std::fs::create_dir_all(&multi).unwrap();
    Grid::test().write_dicom_multiframe(&multi.join("m.dcm"));
    let mut bytes = std::fs::read(multi.join("m.dcm")).unwrap();
    let at = bytes
        .windows(8)
        .position(|w| w == [0x28, 0x00, 0x08, 0x00, b'I', b'S', 2, 0])
        .expect("NumberOfFrames");
    bytes[at + 8] = b'5';
    std::fs::write(multi.join("m.dcm"), &bytes).unwrap();
    let e = open_err(&multi);
    assert!(e.contains("m.dcm") && e.contains("5 frame(s)"), "{e}");
    // An empty directory, and a file that claims DICOM but is cut short.
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert!(open_err(&empty).contains("no DICOM files"));
    series(
        &dir,
        &(0..2)
            .map(|k| slice("1.9", k, 2.0 * k as f64, 2))
            .collect::<Vec<_>>(),
    );
    let bytes = std::fs::read(dir.join("s1.dcm")).unwrap();
    std::fs::write(dir.join("s1.dcm"), &bytes[..bytes.len() - 4]).unwrap();
    let e = open_err(&dir);
    assert!(e.contains("s1.dcm"), "{e}");
    // PixelData claiming 2 GB in a small file: refused before dicom-rs reserves it.
    let at = bytes
        .windows(6)
        .position(|w| w == [0xE0, 0x7F, 0x10, 0x00, b'O', b'W'])
        .expect("the PixelData header");
    let mut lying = bytes.clone();
    lying[at + 8..at + 12].copy_from_slice(&0x7FFF_FFF0u32.to_le_bytes());
    std::fs::write(dir.join("s1.dcm"), &lying).unwrap();
    let e = open_err(&dir);
    assert!(e.contains("s1.dcm") && e.contains("declares"), "{e}");
}

#[test]
fn lying_nrrd_and_metaimage_headers_are_refused_before_allocating() {
    let d = scratch_dir("formats", "lies");
    let cases: [(&str, &str); 9] = [
        ("huge.nrrd", "NRRD0004\ntype: short\ndimension: 3\nsizes: 60000 60000 60000\nencoding: raw\n\n\x01\x02"),
        ("short.nrrd", "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4 4\nencoding: raw\n\n\x01\x02\x03\x04"),
        ("gz.nrrd", "NRRD0004\ntype: short\ndimension: 3\nsizes: 1000 1000 1000\nencoding: gzip\n\n\x1f\x7f\x08\x00"),
        ("dims.nrrd", "NRRD0004\ntype: short\ndimension: 4\nsizes: 2 2 2 2\nencoding: raw\n\n"),
        ("list.nhdr", "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: LIST\n"),
        ("huge.mha", "NDims = 3\nDimSize = 60000 60000 60000\nElementType = MET_SHORT\nElementDataFile = LOCAL\n\x01\x02"),
        ("z.mha", "NDims = 3\nDimSize = 100 100 100\nElementType = MET_SHORT\nCompressedData = True\nElementDataFile = LOCAL\nxx"),
        ("missing.mhd", "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = nothing-here.raw\n"),
        ("text.mha", "NDims = 3\nBinaryData = False\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n1 2 3 4 5 6 7 8"),
    ];
    for (name, text) in cases {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        let e = open_err(&p);
        assert!(
            e.contains(name) || e.contains("nothing-here.raw"),
            "{name}: {e}"
        );
    }
}

/// Writes the test grid as a DICOM series under `d` and returns its directory.
fn ct_series(d: &Path) -> PathBuf {
    let dir = d.join("series");
    Grid::test().write_dicom(&dir, "1.2.3.5");
    dir
}

fn scene(d: &Path, name: &str, text: &str) -> lfsn::scene::Scene {
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    lfsn::scene::Scene::open(p.to_str().unwrap(), Path::new("."))
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn scene_err(d: &Path, name: &str, text: &str) -> String {
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    lfsn::scene::Scene::open(p.to_str().unwrap(), Path::new("."))
        .err()
        .unwrap_or_else(|| panic!("{name} opened"))
        .to_string()
}

/// Points in HU through a window in HU give the transfer function normalised by hand, and the
/// same image through the command line; a normalised window is a share of the volume's range.
#[test]
fn transfer_functions_and_windows_in_volume_units() {
    let d = scratch_dir("formats", "units");
    ct_series(&d);
    let hu = scene(
        &d,
        "hu.toml",
        "[volume]\nsource = \"series\"\nwindow = [-1000.0, 2000.0]\n[transfer_function]\nunits = \"volume\"\npoints = [[-1000.0, 0.0, 0.0, 0.0, 0.0], [500.0, 1.0, 0.5, 0.25, 0.3], [3000.0, 1.0, 1.0, 1.0, 0.9]]\n[isosurface]\nvalue = 800.0\nunits = \"volume\"\n[rig]\nsize = 16\n",
    );
    assert_eq!(hu.window, Window::Explicit(-1000.0, 2000.0));
    let v: Vec<(f32, [f32; 4])> = hu.tf.points.iter().map(|p| (p.value, p.rgba)).collect();
    // 3000 HU lies beyond the window: the function is cut at 2000 HU (5/6 of the way).
    let cut = [
        1.0,
        0.5 + 0.5 * (1500.0 / 2500.0),
        0.25 + 0.75 * (1500.0 / 2500.0),
        0.3 + 0.6 * (1500.0 / 2500.0),
    ];
    assert_eq!(v.len(), 3);
    assert_eq!(v[0], (0.0, [0.0; 4]));
    assert_eq!(v[1], (0.5, [1.0, 0.5, 0.25, 0.3]));
    assert_eq!(v[2].0, 1.0);
    for c in 0..4 {
        assert!((v[2].1[c] - cut[c]).abs() < 1e-6, "{:?} {cut:?}", v[2]);
    }
    assert!((hu.march.iso.unwrap().value - 0.6).abs() < 1e-6);
    // The same function normalised by hand, through the command line.
    std::fs::write(
        d.join("by-hand.txt"),
        format!(
            "0 0 0 0 0\n0.5 1 0.5 0.25 0.3\n1 {} {} {} {}\n",
            cut[0], cut[1], cut[2], cut[3]
        ),
    )
    .unwrap();
    std::fs::write(d.join("hu-plain.toml"), "[volume]\nsource = \"series\"\nwindow = [-1000.0, 2000.0]\n[transfer_function]\nunits = \"volume\"\npoints = [[-1000.0, 0.0, 0.0, 0.0, 0.0], [500.0, 1.0, 0.5, 0.25, 0.3], [3000.0, 1.0, 1.0, 1.0, 0.9]]\n[rig]\nsize = 16\n").unwrap();
    let render = |args: &[&str], out: &str| {
        let out = d.join(out);
        let mut a = args.to_vec();
        a.extend([
            "--views",
            "corners",
            "--size",
            "16",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        json_of(&lfsn_output(&a));
        std::fs::read(out.join("view_00_00.png")).unwrap()
    };
    let scene_path = d.join("hu-plain.toml");
    let series = d.join("series");
    let by_hand = d.join("by-hand.txt");
    let a = render(&["render", "--scene", scene_path.to_str().unwrap()], "a");
    let render_series = |tf: &Path, extra: &[&str], out: &str| {
        let mut args = vec![
            "render",
            "--volume",
            series.to_str().unwrap(),
            "--window",
            "-1000,2000",
            "--tf",
            tf.to_str().unwrap(),
        ];
        args.extend(extra);
        render(&args, out)
    };
    let b = render_series(&by_hand, &[], "b");
    assert!(
        a == b,
        "HU points and the hand-normalised function render differently"
    );
    // --tf-units volume on the command line reads the same HU points.
    let hu_txt = d.join("hu.txt");
    std::fs::write(
        &hu_txt,
        "-1000 0 0 0 0\n500 1 0.5 0.25 0.3\n3000 1 1 1 0.9\n",
    )
    .unwrap();
    let c = render_series(&hu_txt, &["--tf-units", "volume"], "c");
    assert!(c == a);

    // A normalised window: a share of the volume's range.
    let share = scene(
        &d,
        "share.toml",
        "[volume]\nsource = \"series\"\nwindow = [0.25, 0.75]\nunits = \"normalised\"\n",
    );
    let v = share.load_volume().unwrap();
    let (lo, hi) = (
        -1000.0f64,
        Grid::test().values.iter().copied().max().unwrap() as f64,
    );
    assert_eq!(v.window, (lo + 0.25 * (hi - lo), lo + 0.75 * (hi - lo)));
    // Volume units need a volume window; normalised windows lie in [0, 1].
    let e = scene_err(&d, "e1.toml", "[volume]\nsource = \"series\"\nwindow = [0.1, 0.9]\nunits = \"normalised\"\n[transfer_function]\npreset = \"slicer-ct-bone\"\n");
    assert!(e.contains("volume units"), "{e}");
    let e = scene_err(
        &d,
        "e2.toml",
        "[volume]\nsource = \"series\"\nwindow = [-5.0, 0.9]\nunits = \"normalised\"\n",
    );
    assert!(e.contains("volume.window"), "{e}");
    let e = scene_err(
        &d,
        "e3.toml",
        "[volume]\nsource = \"series\"\n[isosurface]\nvalue = 300.0\nunits = \"volume\"\n",
    );
    assert!(e.contains("isosurface"), "{e}");
    let e = scene_err(&d, "e4.toml", "[volume]\nsource = \"series\"\n[transfer_function]\npreset = \"slicer-ct-bone\"\nunits = \"kelvin\"\n");
    assert!(e.contains("transfer_function.units"), "{e}");
}

/// ParaView, Slicer and Inviwo files give the functions they describe; a Slicer preset equals
/// the same functions read from a .vp file.
#[test]
fn transfer_functions_from_paraview_slicer_and_inviwo() {
    let d = scratch_dir("formats", "tf-files");
    ct_series(&d);
    std::fs::write(
        d.join("bone.vp"),
        "1\n1\n0.9\n0.1\n0.2\n10\n8 -3024 0 -16.4458 0 641.385 0.715686 3071 0.705882\n4 0 1 255 1\n16 -3024 0 0 0 -16.4458 0.729412 0.254902 0.301961 641.385 0.905882 0.815686 0.552941 3071 1 1 1\n",
    )
    .unwrap();
    let preset = scene(
        &d,
        "preset.toml",
        "[volume]\nsource = \"series\"\n[transfer_function]\npreset = \"slicer-ct-bone\"\n",
    );
    let file = scene(
        &d,
        "vp.toml",
        "[volume]\nsource = \"series\"\n[transfer_function]\nfile = \"bone.vp\"\n",
    );
    assert_eq!(preset.window, Window::Explicit(-3024.0, 3071.0));
    assert_eq!(file.window, preset.window);
    assert_eq!(file.tf.points, preset.tf.points);
    // ParaView: colours at -1000, 0, 1000 HU, opacity Points with a midpoint.
    std::fs::write(
        d.join("pv.json"),
        r#"[{"ColorSpace": "RGB", "Name": "test", "RGBPoints": [-1000, 0, 0, 1, 0, 0, 1, 0, 1000, 1, 0, 0], "Points": [-1000, 0, 0.5, 0, 1000, 0.8, 0.5, 0]}]"#,
    )
    .unwrap();
    let pv = scene(&d, "pv.toml", "[volume]\nsource = \"series\"\nwindow = [-1000.0, 1000.0]\n[transfer_function]\nfile = \"pv.json\"\n");
    assert_eq!(pv.tf.eval(0.5), [0.0, 1.0, 0.0, 0.4]);
    assert_eq!(pv.tf.eval(1.0), [1.0, 0.0, 0.0, 0.8]);
    // Inviwo: normalised positions.
    std::fs::write(
        d.join("a.itf"),
        "<?xml version=\"1.0\" ?>\n<InviwoWorkspace version=\"2\">\n<maskMin content=\"0\" />\n<maskMax content=\"1\" />\n<Points>\n<Point><pos content=\"0.2\" /><rgba x=\"0\" y=\"0\" z=\"0\" w=\"0\" /></Point>\n<Point><pos content=\"0.6\" /><rgba x=\"1\" y=\"0.8\" z=\"0.6\" w=\"0.5\" /></Point>\n</Points>\n</InviwoWorkspace>\n",
    )
    .unwrap();
    let inv = scene(
        &d,
        "itf.toml",
        "[volume]\nsource = \"series\"\n[transfer_function]\nfile = \"a.itf\"\n",
    );
    assert_eq!(inv.window, Window::Range);
    let got = inv.tf.eval(0.4);
    for (g, w) in got.iter().zip([0.5, 0.4, 0.3, 0.25]) {
        assert!((g - w).abs() < 1e-6, "{got:?}");
    }
    // Broken files are refused naming the file.
    std::fs::write(
        d.join("bad.vp"),
        "1\n1\n0.9\n0.1\n0.2\n10\n9 -3024 0\n4 0 1 255 1\n4 0 0 0 0\n",
    )
    .unwrap();
    let e = scene_err(
        &d,
        "bad-vp.toml",
        "[volume]\nsource = \"series\"\n[transfer_function]\nfile = \"bad.vp\"\n",
    );
    assert!(e.contains("bad.vp") && e.contains("announces"), "{e}");
}

/// JPEG Baseline (lossy, 8-bit) slices, encoded by dicom-rs's transcoder, load through the
/// JPEG decoder close to the values they were made from.
#[test]
fn jpeg_compressed_slices_load() {
    use dicom_core::{DataElement, PrimitiveValue, VR};
    use dicom_dictionary_std::{tags, uids};
    use dicom_pixeldata::Transcode;
    let d = scratch_dir("formats", "jpeg");
    let dir = d.join("series");
    std::fs::create_dir_all(&dir).unwrap();
    let (nx, ny, nz) = (32usize, 24usize, 3usize);
    // Smooth values (lossy JPEG keeps them well): a ramp with a bump.
    let value = |x: usize, y: usize, z: usize| {
        let (fx, fy) = (x as f64 / nx as f64, y as f64 / ny as f64);
        (40.0 + 150.0 * fx + 40.0 * fy + 10.0 * z as f64) as u8
    };
    let ds = |v: &[f64]| PrimitiveValue::Strs(v.iter().map(|x| format!("{x}")).collect());
    for z in 0..nz {
        let pixels: Vec<u8> = (0..ny)
            .flat_map(|y| (0..nx).map(move |x| (x, y)))
            .map(|(x, y)| value(x, y, z))
            .collect();
        let e = |tag, vr, v: PrimitiveValue| DataElement::new(tag, vr, v);
        let obj = dicom_object::InMemDicomObject::from_element_iter(
            [
                e(tags::SOP_CLASS_UID, VR::UI, uids::CT_IMAGE_STORAGE.into()),
                e(
                    tags::SOP_INSTANCE_UID,
                    VR::UI,
                    format!("1.2.3.7.{z}").as_str().into(),
                ),
                e(tags::SERIES_INSTANCE_UID, VR::UI, "1.2.3.7".into()),
                e(tags::MODALITY, VR::CS, "OT".into()),
                e(
                    tags::IMAGE_POSITION_PATIENT,
                    VR::DS,
                    ds(&[0.0, 0.0, 2.0 * z as f64]),
                ),
                e(
                    tags::IMAGE_ORIENTATION_PATIENT,
                    VR::DS,
                    ds(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
                ),
                e(tags::PIXEL_SPACING, VR::DS, ds(&[1.0, 1.0])),
                e(tags::PIXEL_DATA, VR::OB, PrimitiveValue::from(pixels)),
            ]
            .into_iter()
            .chain(pixel_module(ny, nx, 8, false)),
        );
        let mut file = obj
            .with_meta(
                dicom_object::FileMetaTableBuilder::new()
                    .transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN),
            )
            .unwrap();
        file.transcode(&dicom_transfer_syntax_registry::entries::JPEG_BASELINE.erased())
            .unwrap();
        file.write_to_file(dir.join(format!("j{z}.dcm"))).unwrap();
    }
    let bytes = std::fs::read(dir.join("j0.dcm")).unwrap();
    assert!(
        bytes.windows(22).any(|w| w == b"1.2.840.10008.1.2.4.50"),
        "not written as JPEG Baseline"
    );
    // A window of 0..255 puts the values on the u16 scale the test can compare.
    let v = Volume::open(dir.to_str().unwrap(), Window::Explicit(0.0, 255.0)).unwrap();
    assert_eq!(v.dims, [nx, ny, nz]);
    let mut worst = 0.0f64;
    let mut total = 0.0f64;
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                // RAS: the file's columns run to the left and its rows to the posterior.
                let got = f64::from(v.at(nx - 1 - x, ny - 1 - y, z)) / 257.0;
                let err = (got - f64::from(value(x, y, z))).abs();
                worst = worst.max(err);
                total += err;
            }
        }
    }
    let mean = total / (nx * ny * nz) as f64;
    eprintln!("JPEG Baseline: mean error {mean:.3}, largest {worst:.3} (8-bit levels)");
    // Measured: mean 0.42, largest 1.0 level.
    assert!(mean < 1.0 && worst <= 3.0, "mean {mean}, largest {worst}");
}
