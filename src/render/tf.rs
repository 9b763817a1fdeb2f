//! 1D RGBA transfer functions: piecewise-linear control points over the normalised value range,
//! presets for MRI and CT, and the opacity-corrected lookup table the ray casters use.

/// Entries of the lookup table the kernels read.
pub const TABLE_LEN: usize = 1024;

/// One control point: value in [0, 1] and straight (not premultiplied) RGBA in [0, 1]. Alpha is
/// the opacity of one sample per voxel (the smallest voxel spacing).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ControlPoint {
    pub value: f32,
    pub rgba: [f32; 4],
}

/// A piecewise-linear transfer function; values outside the first and last points take their
/// colour.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TransferFunction {
    pub name: String,
    pub points: Vec<ControlPoint>,
}

fn cp(value: f32, r: f32, g: f32, b: f32, a: f32) -> ControlPoint {
    ControlPoint {
        value,
        rgba: [r, g, b, a],
    }
}

/// Names of the built-in presets.
pub const PRESETS: &[&str] = &["mri-sparse", "mri-brain", "mri-skin", "ct-bone", "phantom"];

impl TransferFunction {
    /// Checks order and ranges.
    pub fn new(name: &str, points: Vec<ControlPoint>) -> Result<Self, String> {
        if points.is_empty() {
            return Err(format!("transfer function {name}: no control points"));
        }
        for (i, p) in points.iter().enumerate() {
            let ok =
                (0.0..=1.0).contains(&p.value) && p.rgba.iter().all(|c| (0.0..=1.0).contains(c));
            if !ok {
                return Err(format!(
                    "transfer function {name}: point {} has a value or colour outside [0, 1]",
                    i + 1
                ));
            }
            if i > 0 && p.value < points[i - 1].value {
                return Err(format!("transfer function {name}: point {} is below the one before (values must not decrease)", i + 1));
            }
        }
        Ok(TransferFunction {
            name: name.to_string(),
            points,
        })
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        let points = match name {
            // The sparse MRI function of the peer benchmark (docs/paper.md): opacity 0 at 40/255 rising to
            // 0.05 at 255, grey 0.3 to white.
            "mri-sparse" => vec![
                cp(0.0, 0.3, 0.3, 0.3, 0.0),
                cp(40.0 / 255.0, 0.3, 0.3, 0.3, 0.0),
                cp(1.0, 1.0, 1.0, 1.0, 0.05),
            ],
            // Brain tissue of a T1 template: grey matter dim and warm, white matter bright.
            "mri-brain" => vec![
                cp(0.0, 0.0, 0.0, 0.0, 0.0),
                cp(0.25, 0.5, 0.25, 0.2, 0.0),
                cp(0.4, 0.8, 0.45, 0.35, 0.03),
                cp(0.6, 0.95, 0.8, 0.7, 0.12),
                cp(1.0, 1.0, 1.0, 0.95, 0.4),
            ],
            // A near-opaque surface at the first tissue boundary.
            "mri-skin" => vec![
                cp(0.0, 0.0, 0.0, 0.0, 0.0),
                cp(0.12, 0.9, 0.7, 0.6, 0.0),
                cp(0.2, 0.95, 0.75, 0.65, 0.8),
                cp(1.0, 1.0, 0.9, 0.85, 0.9),
            ],
            // Bone in a CT-like range, soft tissue faint.
            "ct-bone" => vec![
                cp(0.0, 0.0, 0.0, 0.0, 0.0),
                cp(0.4, 0.7, 0.3, 0.25, 0.0),
                cp(0.5, 0.8, 0.4, 0.3, 0.02),
                cp(0.8, 0.95, 0.9, 0.8, 0.2),
                cp(1.0, 1.0, 1.0, 1.0, 0.8),
            ],
            // Shows the compartments of the Shepp-Logan head: faint brain, bright lesions, thin skull.
            "phantom" => vec![
                cp(0.0, 0.0, 0.0, 0.0, 0.0),
                cp(0.12, 0.8, 0.5, 0.5, 0.0),
                cp(0.2, 0.9, 0.6, 0.55, 0.012),
                cp(0.26, 0.9, 0.6, 0.55, 0.012),
                cp(0.3, 1.0, 0.55, 0.1, 0.3),
                cp(0.5, 1.0, 0.85, 0.2, 0.3),
                cp(0.6, 0.6, 0.7, 1.0, 0.02),
                cp(1.0, 1.0, 1.0, 1.0, 0.08),
            ],
            _ => return None,
        };
        Some(TransferFunction {
            name: name.to_string(),
            points,
        })
    }

    /// Straight RGBA at normalised value `v`.
    pub fn eval(&self, v: f32) -> [f32; 4] {
        let p = &self.points;
        if v <= p[0].value {
            return p[0].rgba;
        }
        for w in p.windows(2) {
            if v <= w[1].value {
                let span = w[1].value - w[0].value;
                let f = if span > 0.0 {
                    (v - w[0].value) / span
                } else {
                    1.0
                };
                return [0, 1, 2, 3].map(|c| w[0].rgba[c] + f * (w[1].rgba[c] - w[0].rgba[c]));
            }
        }
        p[p.len() - 1].rgba
    }

    /// The lookup table for a step of `step_voxels`: entry i is the function at i/(LEN-1), with
    /// alpha corrected for the step, 1 - (1 - a)^step (computed here, in f64, so the kernels do
    /// no transcendental), each value rounded to f16 (the precision the device table holds;
    /// relative error 2^-11, subnormal below 6.1e-5).
    pub fn table(&self, step_voxels: f32) -> Vec<[f32; 4]> {
        (0..TABLE_LEN)
            .map(|i| {
                let [r, g, b, a] = self.eval(i as f32 / (TABLE_LEN - 1) as f32);
                let corrected = if a >= 1.0 {
                    1.0
                } else {
                    1.0 - (1.0 - f64::from(a)).powf(f64::from(step_voxels))
                };
                [r, g, b, corrected as f32].map(|c| half::f16::from_f32(c).to_f32())
            })
            .collect()
    }
}

/// The device form of a table: per entry the f16 RGBA of the entry and of the next (the last
/// entry repeats itself), so a lookup is one 16-byte load.
pub fn pack_table(table: &[[f32; 4]]) -> Vec<[u32; 4]> {
    let pack = |lo: f32, hi: f32| {
        u32::from(half::f16::from_f32(lo).to_bits())
            | u32::from(half::f16::from_f32(hi).to_bits()) << 16
    };
    (0..table.len())
        .map(|i| {
            let (a, b) = (table[i], table[(i + 1).min(table.len() - 1)]);
            [
                pack(a[0], a[1]),
                pack(a[2], a[3]),
                pack(b[0], b[1]),
                pack(b[2], b[3]),
            ]
        })
        .collect()
}

/// Table position per u16 voxel unit.
pub fn table_scale() -> f32 {
    (TABLE_LEN - 1) as f32 / 65535.0
}
