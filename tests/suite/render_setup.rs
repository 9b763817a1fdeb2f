//! The rig and the transfer functions: geometry, presets, files, opacity correction.

use lfsn::render::{Rig, TransferFunction, CORNERS, GRID, PRESETS, TABLE_LEN};

#[test]
fn rig_geometry() {
    let rig = Rig::framing([197.0, 233.0, 189.0], 256);
    // The bounding sphere fits the vertical field of view.
    let r = (197.0f32 * 197.0 + 233.0 * 233.0 + 189.0 * 189.0).sqrt() / 2.0;
    assert!((rig.distance * (15.0f32).to_radians().sin() - r).abs() < 1e-2);
    assert_eq!(CORNERS, [0, 5, 30, 35]);
    let b = rig.basis();
    assert!((b.forward.dot(b.right)).abs() < 1e-6 && (b.forward.dot(b.up)).abs() < 1e-6);
    // Row 0 is at the top, column 0 at the left; neighbours are `spacing` apart; axes parallel.
    let c = |i: usize| rig.camera(i).origin;
    assert!((c(1) - c(0)).dot(b.right) > 0.0 && (c(0) - c(GRID)).dot(b.up) > 0.0);
    assert!(((c(1) - c(0)).length() - rig.spacing).abs() < 1e-3);
    assert!(
        ((c(0) + c(35)) * 0.5 + b.forward * rig.distance).length() < 1e-3,
        "rig centred on the axis"
    );
    assert_eq!(rig.camera(7).shift, [0.0, 0.0], "parallel rig has no shear");
    // A convergence plane shears each frustum towards the rig's centre line.
    let conv = Rig {
        convergence: Some(rig.distance),
        ..rig.clone()
    };
    let cam = conv.camera(0);
    let dx = (cam.origin - c(0)).length();
    assert!(dx < 1e-6);
    assert!(
        cam.shift[0] > 0.0 && cam.shift[1] < 0.0,
        "top-left camera looks right and down: {:?}",
        cam.shift
    );
    for bad in [
        Rig {
            width: 0,
            ..rig.clone()
        },
        Rig {
            fov_y_deg: 0.0,
            ..rig.clone()
        },
        Rig {
            distance: f32::INFINITY,
            ..rig.clone()
        },
        Rig {
            spacing: -1.0,
            ..rig.clone()
        },
        Rig {
            convergence: Some(0.0),
            ..rig.clone()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?} accepted");
    }
}

#[test]
fn transfer_functions() {
    for name in PRESETS {
        let tf = TransferFunction::preset(name).unwrap();
        let table = tf.table(1.0);
        assert_eq!(table.len(), TABLE_LEN);
        assert!(
            table.iter().any(|e| e[3] > 0.0),
            "{name} is fully transparent"
        );
    }
    let sparse = TransferFunction::preset("mri-sparse").unwrap();
    assert_eq!(sparse.eval(40.0 / 255.0)[3], 0.0);
    assert!((sparse.eval(1.0)[3] - 0.05).abs() < 1e-7);
    // Opacity correction: alpha at step s is 1 - (1 - a)^s, held in f16 (relative error 2^-11).
    let a = 0.05f32;
    for s in [0.05f32, 0.5, 1.0, 2.0, 4.0] {
        let got = sparse.table(s)[TABLE_LEN - 1][3];
        let want = 1.0 - (1.0 - a).powf(s);
        assert!(
            ((got - want) / want).abs() < 5e-4,
            "step {s}: {got} vs {want}"
        );
    }
}

#[test]
fn transfer_function_files() {
    let dir = std::env::temp_dir().join(format!("lfsn-tf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let good = write(
        "good.tf",
        "# value r g b a\n0 0 0 0 0\n0.5 1 0 0 0.2  # red\n1 1 1 1 0.6\n",
    );
    let tf = open_tf(&good).unwrap();
    assert_eq!(tf.points.len(), 3);
    let e = tf.eval(0.75);
    for (got, want) in e.iter().zip([1.0, 0.5, 0.5, 0.4]) {
        assert!((got - want).abs() < 1e-6, "{e:?}");
    }
    for (name, text, word) in [
        ("short.tf", "0 0 0 0\n", "five numbers"),
        ("text.tf", "0 a 0 0 0\n", "line 1"),
        ("range.tf", "0 0 0 0 0\n1 2 0 0 0\n", "outside"),
        ("order.tf", "0.5 0 0 0 0\n0.2 0 0 0 0\n", "below"),
        ("empty.tf", "# nothing\n", "no control points"),
    ] {
        let p = write(name, text);
        let e = open_tf(&p).unwrap_err();
        assert!(e.contains(name) && e.contains(word), "{name}: {e}");
    }
    let e = open_tf("no-such-preset").unwrap_err();
    assert!(e.contains("neither a preset"), "{e}");
}

/// A preset or a text file in normalised units, as `--tf` reads it.
fn open_tf(spec: &str) -> Result<TransferFunction, String> {
    lfsn::render::TfPoints::open(spec, lfsn::render::TfUnits::Normalised)?
        .resolve(lfsn::volume::Window::Range)
        .map(|(tf, _)| tf)
}
