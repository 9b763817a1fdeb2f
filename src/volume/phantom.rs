//! Procedural volumes that need no file.
//!
//! `phantom:head` is the 3D Shepp–Logan head phantom (the modified intensities of Toft, with the
//! ellipsoids of Kak & Slaney's 3D extension); `phantom:torso` is a chest built from primitives:
//! skin and fat, muscle wall, lungs, heart, liver, kidneys, a spine of vertebrae and discs, and ribs.

use super::{Volume, VolumeError};

/// Which phantom and at what size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phantom {
    /// Shepp–Logan head, `n`^3 voxels.
    Head(usize),
    /// Torso, `n` x `n*3/4` x `n*5/4` voxels.
    Torso(usize),
}

/// (intensity, semi-axes a b c, centre x y z, rotation about z in degrees)
const SHEPP_LOGAN: [(f32, [f32; 3], [f32; 3], f32); 10] = [
    (1.0, [0.69, 0.92, 0.81], [0.0, 0.0, 0.0], 0.0),
    (-0.8, [0.6624, 0.874, 0.78], [0.0, -0.0184, 0.0], 0.0),
    (-0.2, [0.11, 0.31, 0.22], [0.22, 0.0, 0.0], -18.0),
    (-0.2, [0.16, 0.41, 0.28], [-0.22, 0.0, 0.0], 18.0),
    (0.1, [0.21, 0.25, 0.41], [0.0, 0.35, -0.15], 0.0),
    (0.1, [0.046, 0.046, 0.05], [0.0, 0.1, 0.25], 0.0),
    (0.1, [0.046, 0.046, 0.05], [0.0, -0.1, 0.25], 0.0),
    (0.1, [0.046, 0.023, 0.05], [-0.08, -0.605, 0.0], 0.0),
    (0.1, [0.023, 0.023, 0.02], [0.0, -0.606, 0.0], 0.0),
    (0.1, [0.023, 0.046, 0.02], [0.06, -0.605, 0.0], 0.0),
];

fn ellipsoid(p: [f32; 3], axes: [f32; 3], centre: [f32; 3], phi_deg: f32) -> bool {
    let (s, c) = phi_deg.to_radians().sin_cos();
    let d = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
    let x = c * d[0] + s * d[1];
    let y = -s * d[0] + c * d[1];
    let z = d[2];
    (x / axes[0]).powi(2) + (y / axes[1]).powi(2) + (z / axes[2]).powi(2) <= 1.0
}

fn shepp_logan(p: [f32; 3]) -> f32 {
    SHEPP_LOGAN
        .iter()
        .filter(|(_, a, c, phi)| ellipsoid(p, *a, *c, *phi))
        .map(|(v, ..)| v)
        .sum()
}

/// Torso densities, roughly CT-like on [0, 1]: air 0, lung 0.08, fat 0.35, soft tissue 0.45-0.6,
/// bone 1. `p` in [-1, 1]^3 with x left-right, y front-back, z feet-head.
fn torso(p: [f32; 3]) -> f32 {
    let [x, y, z] = p;
    let body = (x / 0.92).powi(2) + (y / 0.66).powi(2);
    if body > 1.0 || z.abs() > 0.97 {
        return 0.0;
    }
    // Vertebrae (blocks with discs between) and the spinal canal.
    let spine_y = 0.42;
    let r_spine = ((x / 0.11).powi(2) + ((y - spine_y) / 0.1).powi(2)).sqrt();
    let level = (z + 1.0) / 0.13;
    let in_disc = level.fract() < 0.18;
    if r_spine <= 1.0 {
        let canal = (x / 0.035).powi(2) + ((y - spine_y - 0.1) / 0.035).powi(2) <= 1.0;
        return if canal {
            0.5
        } else if in_disc {
            0.62
        } else {
            1.0
        };
    }
    // Ribs: elliptical hoops at regular heights in the upper torso.
    if z > -0.2 {
        let rib_phase = ((z + 0.2) / 0.14).fract();
        let hoop = ((x / 0.8).powi(2) + (y / 0.56).powi(2)).sqrt();
        if rib_phase < 0.25 && (hoop - 1.0).abs() < 0.045 && y > -0.5 + 0.2 * (z + 0.2) {
            return 1.0;
        }
        // Lungs and heart.
        let lung = |cx: f32| {
            ((x - cx) / 0.3).powi(2) + ((y + 0.02) / 0.38).powi(2) + ((z - 0.45) / 0.5).powi(2)
                <= 1.0
        };
        let heart =
            ((x + 0.1) / 0.24).powi(2) + ((y + 0.12) / 0.22).powi(2) + ((z - 0.3) / 0.26).powi(2)
                <= 1.0;
        if heart {
            return 0.58;
        }
        if lung(0.38) || lung(-0.38) {
            return 0.08;
        }
    }
    // Liver, kidneys.
    if ((x - 0.3) / 0.42).powi(2) + ((y + 0.05) / 0.36).powi(2) + ((z + 0.38) / 0.25).powi(2) <= 1.0
    {
        return 0.55;
    }
    let kidney = |cx: f32| {
        ((x - cx) / 0.11).powi(2) + ((y - 0.28) / 0.09).powi(2) + ((z + 0.62) / 0.17).powi(2) <= 1.0
    };
    if kidney(0.28) || kidney(-0.28) {
        return 0.6;
    }
    // Skin, subcutaneous fat, muscle wall, abdominal soft tissue.
    if body > 0.93 {
        0.5
    } else if body > 0.8 {
        0.35
    } else if body > 0.68 {
        0.47
    } else {
        0.42
    }
}

impl Phantom {
    /// Parses `head`, `torso`, `head:N`, `torso:N`.
    pub fn parse(s: &str) -> Result<Self, VolumeError> {
        let (name, size) = match s.split_once(':') {
            Some((n, size)) => {
                let v: usize = size
                    .parse()
                    .map_err(|_| VolumeError::UnknownPhantom(s.to_string()))?;
                if !(4..=1024).contains(&v) {
                    return Err(VolumeError::Invalid(format!(
                        "phantom size {v} must be 4..1024"
                    )));
                }
                (n, Some(v))
            }
            None => (s, None),
        };
        match name {
            "head" => Ok(Phantom::Head(size.unwrap_or(128))),
            "torso" => Ok(Phantom::Torso(size.unwrap_or(128))),
            _ => Err(VolumeError::UnknownPhantom(s.to_string())),
        }
    }

    /// Samples the phantom at voxel centres.
    pub fn build(self) -> Result<Volume, VolumeError> {
        match self {
            Phantom::Head(n) => {
                let c = |i: usize, m: usize| (i as f32 + 0.5) / m as f32 * 2.0 - 1.0;
                Volume::from_fn(
                    [n, n, n],
                    [1.0; 3],
                    &format!("phantom:head:{n}"),
                    |x, y, z| shepp_logan([c(x, n), c(y, n), c(z, n)]),
                )
            }
            Phantom::Torso(n) => {
                let dims = [n, (n * 3 / 4).max(1), (n * 5 / 4).max(1)];
                let c = |i: usize, m: usize| (i as f32 + 0.5) / m as f32 * 2.0 - 1.0;
                Volume::from_fn(dims, [1.0; 3], &format!("phantom:torso:{n}"), |x, y, z| {
                    torso([c(x, dims[0]), c(y, dims[1]), c(z, dims[2])])
                })
            }
        }
    }
}
