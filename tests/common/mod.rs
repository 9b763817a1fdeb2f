//! Shared test helpers: a device with the Khronos validation layer (a test fails on any
//! validation message, including those reported while the device is destroyed), image metrics,
//! and the volumes and rigs the tests share.
#![allow(dead_code)]

pub mod formats;

use std::sync::{Arc, Mutex};

use lfsn::gpu::{Device, Instance, Validation};
use lfsn::render::{MarchSettings, Raycaster, Rig, TransferFunction};
use lfsn::volume::Volume;

/// A validated device and the store its messages go to.
pub struct Gpu {
    pub device: Arc<Device>,
    messages: Arc<Mutex<Vec<String>>>,
}

/// Opens the device with validation required (the Quick start installs the layer).
pub fn gpu() -> Gpu {
    let instance = Instance::new(Validation::Required)
        .expect("Vulkan instance with VK_LAYER_KHRONOS_validation");
    let messages = instance.validation_messages();
    let device = Device::new(instance, &settings()).expect("a Vulkan device");
    Gpu { device, messages }
}

/// The settings of the test run: the environment's (LFSN_DEVICE picks the device), with the
/// validation layer on.
pub fn settings() -> lfsn::settings::Settings {
    let (mut s, warnings) = lfsn::settings::Settings::from_env();
    assert!(warnings.is_empty(), "{warnings:?}");
    s.validation = Validation::Required;
    s
}

/// The repository's data directory (the MNI volume), whatever LFSN_DATA_DIR says.
pub fn data_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
}

impl Gpu {
    /// The messages recorded so far.
    pub fn messages(&self) -> Vec<String> {
        self.messages.lock().unwrap().clone()
    }

    /// Drops the device (and with it the instance) and fails on any validation message.
    pub fn finish(self) {
        let Gpu { device, messages } = self;
        drop(device);
        let msgs = messages.lock().unwrap();
        assert!(msgs.is_empty(), "validation messages:\n{}", msgs.join("\n"));
    }
}

/// Per-channel comparison of two RGBA float images.
#[derive(Debug, Clone, Copy)]
pub struct Diff {
    /// Largest absolute difference of the float values.
    pub max_abs: f32,
    /// Largest difference of the RGBA8 quantisation, in 1/255 steps.
    pub max_u8: u8,
    /// PSNR of the RGBA8 images, dB (infinite when identical).
    pub psnr_db: f64,
    /// Fraction of channels that are bit-identical.
    pub identical: f64,
}

pub fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

pub fn diff(a: &[[f32; 4]], b: &[[f32; 4]]) -> Diff {
    assert_eq!(a.len(), b.len());
    let (mut max_abs, mut max_u8, mut se, mut same) = (0.0f32, 0u8, 0.0f64, 0usize);
    for (p, q) in a.iter().zip(b) {
        for c in 0..4 {
            assert!(p[c].is_finite() && q[c].is_finite(), "non-finite output");
            max_abs = max_abs.max((p[c] - q[c]).abs());
            let d = to_u8(p[c]).abs_diff(to_u8(q[c]));
            max_u8 = max_u8.max(d);
            se += f64::from(d) * f64::from(d);
            same += usize::from(p[c].to_bits() == q[c].to_bits());
        }
    }
    let n = (a.len() * 4) as f64;
    let mse = se / n;
    let psnr_db = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    Diff {
        max_abs,
        max_u8,
        psnr_db,
        identical: same as f64 / n,
    }
}

/// Renders on the device and on the reference and returns both.
pub fn both(
    gpu: &Gpu,
    volume: &Arc<Volume>,
    rig: &Rig,
    views: &[usize],
    march: &MarchSettings,
    tf: &TransferFunction,
) -> (Vec<[f32; 4]>, Vec<[f32; 4]>) {
    let mut vk = Raycaster::vulkan(&gpu.device, volume).expect("vulkan ray caster");
    let mut rf = Raycaster::reference(volume.clone());
    let (a, _) = vk.render(rig, views, march, tf).expect("vulkan render");
    let (b, _) = rf.render(rig, views, march, tf).expect("reference render");
    (a, b)
}

/// The agreement the ray-caster tests demand of the Vulkan kernel and the reference.
///
/// Every operation of the march is IEEE-exact and ordered the same on both sides (`precise` in
/// GLSL, no FMA in Rust); only the ray setup uses operations whose Vulkan precision is not exact
/// (sqrt and division: 2.5 ULP allowed). A ray direction off by a few ULP moves a sample by at most
/// ~1e-4 voxel over a 1000-voxel ray, which changes a trilinear value by ~1e-4 of a voxel step and
/// an 8-bit channel almost never; where it flips an early-termination or table-entry decision
/// the pixel may differ by a little more. So: at most 2/255 per channel, PSNR of the RGBA8 images
/// at least 55 dB, and at least 99% of the float channels bit-identical.
pub fn assert_close(what: &str, d: Diff) {
    assert!(
        d.max_u8 <= 2,
        "{what}: RGBA8 differs by {}/255 ({d:?})",
        d.max_u8
    );
    assert!(
        d.psnr_db >= 55.0,
        "{what}: PSNR {:.1} dB ({d:?})",
        d.psnr_db
    );
    assert!(
        d.identical >= 0.99,
        "{what}: only {:.4} of channels identical ({d:?})",
        d.identical
    );
}

/// Mean alpha of an image (tests use it to check a render shows something).
pub fn mean_alpha(img: &[[f32; 4]]) -> f64 {
    img.iter().map(|p| f64::from(p[3])).sum::<f64>() / img.len() as f64
}

pub fn mni_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/mni152_t1_1mm.nii.gz")
}

/// Deterministic pseudo-random values in [lo, hi) (xorshift), for network inputs and weights.
pub fn pseudo_random(n: usize, seed: u64, lo: f32, hi: f32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            lo + (hi - lo) * ((s >> 40) as f32 / (1u64 << 24) as f32)
        })
        .collect()
}

/// A transfer function from (value, straight RGBA) points.
pub fn tf_points(points: &[(f32, [f32; 4])]) -> lfsn::render::TransferFunction {
    lfsn::render::TransferFunction::new(
        "test",
        points
            .iter()
            .map(|&(value, rgba)| lfsn::render::ControlPoint { value, rgba })
            .collect(),
    )
    .unwrap()
}

/// A NIfTI-1 single file: 348-byte header, 4 bytes of extension flags, then the voxels.
pub fn nifti_bytes(
    dims: [i16; 3],
    spacing: [f32; 3],
    datatype: i16,
    bitpix: i16,
    slope: f32,
    inter: f32,
    data: &[u8],
) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    let dim: [i16; 8] = [3, dims[0], dims[1], dims[2], 1, 1, 1, 1];
    for (i, d) in dim.iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&datatype.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    let pixdim = [
        1.0f32, spacing[0], spacing[1], spacing[2], 1.0, 1.0, 1.0, 1.0,
    ];
    for (i, p) in pixdim.iter().enumerate() {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352.0f32.to_le_bytes());
    h[112..116].copy_from_slice(&slope.to_le_bytes());
    h[116..120].copy_from_slice(&inter.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(data);
    h
}

pub fn gz(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut e, bytes).unwrap();
    e.finish().unwrap()
}

/// A fresh scratch directory for one test of this process.
pub fn scratch_dir(test: &str, name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("lfsn-{test}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs the `lfsn` command with the validation layer on.
pub fn lfsn_output(args: &[&str]) -> std::process::Output {
    lfsn_output_with(args, &[])
}

/// `lfsn_output` with extra environment variables.
pub fn lfsn_output_with(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_lfsn"))
        .args(args)
        .env("LFSN_VALIDATION", "1")
        .envs(env.iter().copied())
        .output()
        .unwrap()
}

/// The one JSON object a successful command printed.
pub fn json_of(o: &std::process::Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("one JSON object on stdout")
}
