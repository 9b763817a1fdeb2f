//! The C ABI: the committed header matches what cbindgen generates from src/ffi in build.rs
//! (set LFSN_BLESS=1 to rewrite it), and the example host in tools/c-host builds against the
//! package tools/install.sh installs (libraries, header, pkg-config file), renders and
//! synthesises a light field and gets clean errors for bad calls. The frame it returns is the
//! one the Rust engine returns.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn header_is_current() {
    let path = root().join("include/lfsn.h");
    // build.rs generates it with cbindgen from src/ffi.
    let generated = include_str!(concat!(env!("OUT_DIR"), "/lfsn.h"));
    if std::env::var("LFSN_BLESS").as_deref() == Ok("1") {
        std::fs::write(&path, generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/lfsn.h is out of date: run LFSN_BLESS=1 cargo test --test suite c_host::header_is_current"
    );
}

/// target/<profile>, where cargo put the static library next to this test's binary.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().to_path_buf()
}

#[test]
fn c_host_renders_and_synthesises() {
    let dir = std::env::temp_dir().join(format!("lfsn-c-host-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Installed as a host installs it (tools/install.sh: the libraries, the header, a
    // pkg-config file) into a scratch prefix, from the same build as the tests' (quick), and
    // the host built with what pkg-config says.
    let prefix = dir.join("prefix");
    let mut install = Command::new("bash");
    install
        .arg(root().join("tools/install.sh"))
        .arg("--prefix")
        .arg(&prefix);
    if !profile_dir().ends_with("release") {
        install.arg("--dev");
    }
    let installed = install.output().expect("bash");
    assert!(
        installed.status.success(),
        "{}",
        String::from_utf8_lossy(&installed.stderr)
    );
    let pc_path = prefix.join("lib/pkgconfig");
    let flags = Command::new("pkg-config")
        .args(["--cflags", "--libs", "--static", "lfsn"])
        .env("PKG_CONFIG_PATH", &pc_path)
        .output()
        .expect("pkg-config (the Quick start installs it)");
    assert!(
        flags.status.success(),
        "{}",
        String::from_utf8_lossy(&flags.stderr)
    );
    let flags = String::from_utf8(flags.stdout).unwrap();
    let version = Command::new("pkg-config")
        .args(["--modversion", "lfsn"])
        .env("PKG_CONFIG_PATH", &pc_path)
        .output()
        .unwrap();
    assert_eq!(
        String::from_utf8_lossy(&version.stdout).trim(),
        env!("CARGO_PKG_VERSION")
    );
    let host = dir.join("host");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let built = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-O1"])
        .arg(root().join("tools/c-host/host.c"))
        .args(flags.split_whitespace())
        .arg("-o")
        .arg(&host)
        .output()
        .expect("a C compiler (cc)");
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );

    let weights = dir.join("w.safetensors");
    lfsn::net::Weights::he_init(lfsn::net::Model::Direct, 0, 4)
        .save(&weights, lfsn::net::WeightType::F16)
        .unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        "[volume]\nsource = \"phantom:head:32\"\n[rig]\nsize = 32\n",
    )
    .unwrap();
    let raw = dir.join("frame.rgba");
    let run = Command::new(&host)
        .env("LD_LIBRARY_PATH", prefix.join("lib"))
        .arg(&scene)
        .arg(&weights)
        .arg(&raw)
        .env("LFSN_VALIDATION", "1")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("frame 32x32, 147456 floats"), "{stdout}");
    assert!(stdout.contains("validation messages: 0"), "{stdout}");
    assert!(
        stdout.contains("quilt: 8x6 tiles, 48x48 px, 0 channels differ from the frame"),
        "{stdout}"
    );
    let exports = common::gpu().device.caps().external_memory_fd;
    let line = match exports {
        true => "export: exported memory",
        false => "export: unsupported, copy path",
    };
    assert!(stdout.contains(line), "{stdout}");
    if exports {
        let semaphores = common::gpu().device.caps().external_semaphore_fd;
        let line = match semaphores {
            true => "export: frame semaphore",
            false => "export: no semaphore export, the call's return is the signal",
        };
        assert!(stdout.contains(line), "{stdout}");
    }
    let corner_diff: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("layered: corner differs by "))
        .and_then(|l| l.split(',').next())
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no layered line: {stdout}"));
    assert!(
        corner_diff <= 1e-5,
        "layered corner differs by {corner_diff}: {stdout}"
    );
    // View 1 from the corners and from the centre camera: the same view, so nearly the same
    // coverage (measured: 0.01521 and 0.014989, 1.5% apart).
    let alpha = |prefix: &str| -> f64 {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(prefix))
            .and_then(|l| l.rsplit(' ').next())
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| panic!("no '{prefix}' line: {stdout}"))
    };
    let (from_corners, from_centre) = (alpha("layered: "), alpha("layered from the centre: "));
    assert!(
        from_centre > 0.01 && (from_centre - from_corners).abs() < 0.05 * from_corners,
        "mean alpha of view 1: {from_corners} from the corners, {from_centre} from the centre"
    );

    let bound = stdout
        .lines()
        .find(|l| l.starts_with("bound: "))
        .unwrap_or_else(|| panic!("no bound line: {stdout}"));
    assert!(
        bound.contains("32 views probed") && bound.contains("0 failing"),
        "{bound}"
    );
    assert!(
        !bound.contains("0 views and 0 tiles"),
        "a 60 dB bound ray cast nothing: {bound}"
    );

    // The same frame from the Rust API.
    let mut engine = lfsn::engine::Engine::new(lfsn::engine::EngineConfig {
        precision: Some(lfsn::net::Precision::F16),
        settings: crate::common::settings(),
        ..Default::default()
    })
    .unwrap();
    engine.load_scene(scene.to_str().unwrap()).unwrap();
    engine.load_weights(&weights).unwrap();
    engine.set_camera(20.0, 10.0, 300.0).unwrap();
    let mut frame = vec![0.0f32; engine.frame_len().unwrap()];
    engine.render_frame(&mut frame).unwrap();
    let bytes = std::fs::read(&raw).unwrap();
    let same = bytes.as_slice() == bytemuck::cast_slice::<f32, u8>(&frame);
    assert!(same, "the C host's frame differs from the Rust engine's");
    assert!(frame.iter().any(|v| *v != 0.0));
}
