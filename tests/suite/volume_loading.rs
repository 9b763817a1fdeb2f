//! Volume loading: NIfTI-1 (u8, i16, u16, f32; .nii and .nii.gz; spacing and scaling), Inviwo
//! .dat + raw, phantoms, and clear errors for bad files.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use lfsn::render::{MarchSettings, Raycaster, Rig, TransferFunction};
use lfsn::volume::{Volume, Window};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p.display().to_string()
}

fn ramp(n: usize) -> Vec<f64> {
    (0..n).map(|i| (i % 97) as f64 * 3.0 - 40.0).collect()
}

#[test]
fn nifti_all_types_and_spacing() {
    let dir = tmpdir("nifti");
    let dims = [6i16, 5, 4];
    let n = 120;
    let values = ramp(n);
    let cases: Vec<(&str, i16, i16, Vec<u8>)> = vec![
        (
            "u8",
            2,
            8,
            values.iter().map(|v| (v + 40.0) as u8).collect(),
        ),
        (
            "i16",
            4,
            16,
            values
                .iter()
                .flat_map(|v| (*v as i16).to_le_bytes())
                .collect(),
        ),
        (
            "u16",
            512,
            16,
            values
                .iter()
                .flat_map(|v| ((v + 40.0) as u16 * 100).to_le_bytes())
                .collect(),
        ),
        (
            "f32",
            16,
            32,
            values
                .iter()
                .flat_map(|v| (*v as f32 * 0.25).to_le_bytes())
                .collect(),
        ),
    ];
    for (name, dt, bits, data) in cases {
        let raw = common::nifti_bytes(dims, [0.5, 1.0, 2.5], dt, bits, 0.0, 0.0, &data);
        for (file, bytes) in [
            (format!("{name}.nii"), raw.clone()),
            (format!("{name}.nii.gz"), common::gz(&raw)),
        ] {
            let path = write(&dir, &file, &bytes);
            let v = Volume::open(&path, Window::Range).unwrap_or_else(|e| panic!("{file}: {e}"));
            assert_eq!(v.dims, [6, 5, 4], "{file}");
            assert_eq!(v.spacing, [0.5, 1.0, 2.5], "{file}");
            assert_eq!(v.extent_mm(), [3.0, 5.0, 10.0]);
            // The ramp's minimum is voxel 0 and its maximum voxel 96.
            assert_eq!(v.data[0], 0, "{file}");
            assert_eq!(v.data[96], 65535, "{file}");
            assert!(v.data[50] > 0 && v.data[50] < 65535);
        }
    }
}

#[test]
fn nifti_scaling_and_window() {
    let dir = tmpdir("scl");
    let data: Vec<u8> = (0..64u8).collect();
    let path = write(
        &dir,
        "s.nii",
        &common::nifti_bytes([4, 4, 4], [1.0; 3], 2, 8, 2.0, -10.0, &data),
    );
    let v = Volume::open(&path, Window::Range).unwrap();
    assert_eq!(
        v.window,
        (-10.0, 116.0),
        "scl_slope/scl_inter give the physical range"
    );
    let w = Volume::open(&path, Window::Explicit(0.0, 20.0)).unwrap();
    // Physical value 2*v - 10: v = 5 -> 0 (window low), v = 15 -> 20 (high), v = 10 -> 10 (middle).
    assert_eq!(w.data[5], 0);
    assert_eq!(w.data[15], 65535);
    assert_eq!(w.data[10], 32768);
    assert_eq!(w.data[40], 65535, "values above the window clamp");
}

#[test]
fn mni_volume_loads() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/mni152_t1_1mm.nii.gz");
    let v = Volume::open(path.to_str().unwrap(), Window::Range).unwrap();
    assert_eq!(v.dims, [197, 233, 189]);
    assert_eq!(v.spacing, [1.0, 1.0, 1.0]);
    assert!(v.data.contains(&65535) && v.data.contains(&0));
}

#[test]
fn nifti_errors_name_the_file_and_problem() {
    let dir = tmpdir("nifti-bad");
    let good = common::nifti_bytes([4, 4, 4], [1.0; 3], 2, 8, 0.0, 0.0, &[7u8; 64]);
    let expect = |name: &str, bytes: &[u8], words: &[&str]| {
        let path = write(&dir, name, bytes);
        let e = Volume::open(&path, Window::Range)
            .expect_err(name)
            .to_string();
        assert!(
            e.contains(name),
            "{name}: error does not name the file: {e}"
        );
        for w in words {
            assert!(
                e.to_lowercase().contains(w),
                "{name}: error {e:?} lacks {w:?}"
            );
        }
    };
    expect("truncated.nii", &good[..good.len() - 10], &[]);
    expect("header-only.nii", &good[..200], &[]);
    let gzipped = common::gz(&good);
    let mut corrupt = gzipped.clone();
    let mid = corrupt.len() / 2;
    corrupt[mid..].iter_mut().for_each(|b| *b ^= 0x5a);
    expect("corrupt.nii.gz", &corrupt, &[]);
    expect("cut.nii.gz", &gzipped[..gzipped.len() / 2], &[]);
    let mut nan = common::nifti_bytes([2, 2, 2], [1.0; 3], 16, 32, 0.0, 0.0, &[0u8; 32]);
    nan[352 + 12..352 + 16].copy_from_slice(&f32::NAN.to_le_bytes());
    expect("nan.nii", &nan, &["nan"]);
    let mut inf = common::nifti_bytes([2, 2, 2], [1.0; 3], 16, 32, 0.0, 0.0, &[0u8; 32]);
    inf[352..356].copy_from_slice(&f32::INFINITY.to_le_bytes());
    expect("inf.nii", &inf, &["infinite"]);
    expect(
        "int32.nii",
        &common::nifti_bytes([2, 2, 2], [1.0; 3], 8, 32, 0.0, 0.0, &[0u8; 32]),
        &["not supported"],
    );
    expect(
        "nan-spacing.nii",
        &common::nifti_bytes([4, 4, 4], [f32::NAN, 1.0, 1.0], 2, 8, 0.0, 0.0, &[7u8; 64]),
        &["spacing"],
    );
    expect(
        "zero-spacing.nii",
        &common::nifti_bytes([4, 4, 4], [1.0, 0.0, 1.0], 2, 8, 0.0, 0.0, &[7u8; 64]),
        &["spacing"],
    );
    let mut two_d = good.clone();
    two_d[40..42].copy_from_slice(&2i16.to_le_bytes());
    expect("2d.nii", &two_d, &["dimension"]);
    let missing = dir.join("missing.nii");
    let e = Volume::open(missing.to_str().unwrap(), Window::Range)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("missing.nii") && e.contains("no such file"),
        "{e}"
    );
    let e = Volume::open("volume.vtk", Window::Range)
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown volume format"), "{e}");
}

#[test]
fn dat_raw_volumes() {
    let dir = tmpdir("dat");
    let n = 4 * 3 * 2;
    let vals: Vec<u16> = (0..n as u16).map(|i| i * 1000).collect();
    let cases: Vec<(&str, &str, Vec<u8>)> = vec![
        (
            "UINT8",
            "LittleEndian",
            vals.iter().map(|v| (v / 1000) as u8).collect(),
        ),
        (
            "USHORT",
            "LittleEndian",
            vals.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ),
        (
            "UINT16",
            "BigEndian",
            vals.iter().flat_map(|v| v.to_be_bytes()).collect(),
        ),
        (
            "INT16",
            "BigEndian",
            vals.iter()
                .flat_map(|v| (*v as i16 / 2).to_be_bytes())
                .collect(),
        ),
        (
            "FLOAT",
            "LittleEndian",
            vals.iter()
                .flat_map(|v| (*v as f32).to_le_bytes())
                .collect(),
        ),
    ];
    for (i, (format, order, raw)) in cases.into_iter().enumerate() {
        write(&dir, &format!("v{i}.raw"), &raw);
        let dat = format!("# test\nObjectFileName: v{i}.raw\nResolution: 4 3 2\nSliceThickness: 0.5 0.5 2\nFormat: {format}\nByteOrder: {order}\nModality: MR\n");
        let path = write(&dir, &format!("v{i}.dat"), dat.as_bytes());
        let v = Volume::open(&path, Window::Range).unwrap_or_else(|e| panic!("{format}: {e}"));
        assert_eq!(v.dims, [4, 3, 2]);
        assert_eq!(v.spacing, [0.5, 0.5, 2.0]);
        assert_eq!(v.data[0], 0, "{format}");
        assert_eq!(v.data[n - 1], 65535, "{format}");
        let mid = v.data[n / 2];
        assert!(
            (mid as f64 - 65535.0 * 12.0 / 23.0).abs() < 1500.0,
            "{format} {order}: byte order wrong? {mid}"
        );
    }
    let bad = |name: &str, dat: &str, word: &str| {
        let path = write(&dir, name, dat.as_bytes());
        let e = Volume::open(&path, Window::Range)
            .expect_err(name)
            .to_string();
        assert!(e.contains(name) && e.contains(word), "{name}: {e}");
    };
    write(&dir, "short.raw", &[0u8; 10]);
    bad(
        "short.dat",
        "RawFile: short.raw\nResolution: 4 4 4\nFormat: UINT8\n",
        "bytes",
    );
    bad(
        "gone.dat",
        "RawFile: nowhere.raw\nResolution: 4 4 4\nFormat: UINT8\n",
        "nowhere.raw",
    );
    bad(
        "nofile.dat",
        "Resolution: 4 4 4\nFormat: UINT8\n",
        "RawFile",
    );
    bad(
        "format.dat",
        "RawFile: short.raw\nResolution: 4 4 4\nFormat: COMPLEX\n",
        "COMPLEX",
    );
    bad(
        "res.dat",
        "RawFile: short.raw\nResolution: 4 4\nFormat: UINT8\n",
        "Resolution",
    );
    bad(
        "zero.dat",
        "RawFile: short.raw\nResolution: 4 0 4\nFormat: UINT8\n",
        "dimensions",
    );
    bad(
        "huge.dat",
        "RawFile: short.raw\nResolution: 65535 65535 65535\nFormat: UINT8\n",
        "exceed",
    );
}

#[test]
fn phantoms() {
    let h = Volume::open("phantom:head", Window::Range).unwrap();
    assert_eq!(h.dims, [128, 128, 128]);
    let t = Volume::open("phantom:torso:64", Window::Range).unwrap();
    assert_eq!(t.dims, [64, 48, 80]);
    for v in [&h, &t] {
        let mut levels: Vec<u16> = v.data.clone();
        levels.sort_unstable();
        levels.dedup();
        assert!(
            levels.len() >= 5,
            "{}: only {} distinct values",
            v.source,
            levels.len()
        );
        assert_eq!(v.data[0], 0, "{}: the corner is air", v.source);
    }
    assert!(Volume::open("phantom:knee", Window::Range)
        .unwrap_err()
        .to_string()
        .contains("unknown phantom"));
    assert!(Volume::open("phantom:head:0", Window::Range).is_err());
}

/// A sphere in a volume with 2 mm slices (half as many as the 1 mm in-plane voxels) stays round
/// when seen from the side: spacing is honoured.
#[test]
fn anisotropic_spacing_keeps_shape() {
    let n = 64;
    let nz = n / 2;
    let v = Volume::from_fn([n, n, nz], [1.0, 1.0, 2.0], "sphere", |x, y, z| {
        let p = [x as f32 - 31.5, y as f32 - 31.5, (z as f32 - 15.5) * 2.0];
        if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() < 24.0 {
            1.0
        } else {
            0.0
        }
    })
    .unwrap();
    let opaque = TransferFunction::new(
        "o",
        vec![
            lfsn::render::ControlPoint {
                value: 0.0,
                rgba: [0.0; 4],
            },
            lfsn::render::ControlPoint {
                value: 0.5,
                rgba: [0.0; 4],
            },
            lfsn::render::ControlPoint {
                value: 0.6,
                rgba: [1.0, 1.0, 1.0, 1.0],
            },
            lfsn::render::ControlPoint {
                value: 1.0,
                rgba: [1.0, 1.0, 1.0, 1.0],
            },
        ],
    )
    .unwrap();
    let mut rc = Raycaster::reference(Arc::new(v));
    let rig = Rig {
        fov_y_deg: 10.0,
        distance: 600.0,
        ..Rig::framing([64.0, 64.0, 64.0], 64)
    };
    let (img, _) = rc
        .render(&rig, &[14], &MarchSettings::default(), &opaque)
        .unwrap();
    let covered = |x: usize, y: usize| img[y * 64 + x][3] > 0.5;
    let width = (0..64).filter(|&x| covered(x, 32)).count();
    let height = (0..64).filter(|&y| covered(32, y)).count();
    assert!(width > 10, "sphere not visible");
    assert!(
        width.abs_diff(height) <= 2,
        "sphere is {width} wide and {height} tall"
    );
}

/// f32 volumes with values near 1e30 normalise without overflow, and their ranked volume images
/// are finite.
#[test]
fn f32_values_near_1e30() {
    let dir = tmpdir("huge");
    let values: Vec<f32> = (0..8 * 8 * 8)
        .map(|i| 1e30 * (1.0 + (i % 13) as f32 * 0.5))
        .collect();
    let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let path = write(
        &dir,
        "huge.nii",
        &common::nifti_bytes([8, 8, 8], [1.0; 3], 16, 32, 0.0, 0.0, &data),
    );
    let v = Volume::open(&path, Window::Range).unwrap();
    assert_eq!(v.data[0], 0);
    assert_eq!(v.data[12], 65535);
    let r = lfsn::rank::ranked_images(
        &v,
        &lfsn::rank::RviSettings {
            count: 4,
            size: 8,
            order: lfsn::rank::Order::Entropy,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(r.images.iter().flatten().all(|x| x.is_finite()));
}
