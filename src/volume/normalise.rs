//! Mapping raw voxel values to the normalised u16 range.

use super::VolumeError;

/// Which raw values map to 0 and 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Window {
    /// The volume's own min and max.
    Range,
    /// An explicit (low, high) in the file's units (after the file's scaling).
    Explicit(f64, f64),
    /// (low, high) as fractions of the volume's own range: (0, 1) is `Range`.
    Fraction(f64, f64),
}

impl Window {
    /// Parses `LOW,HIGH`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (a, b) = s
            .split_once(',')
            .ok_or_else(|| format!("window {s:?}: expected LOW,HIGH"))?;
        let lo: f64 = a
            .trim()
            .parse()
            .map_err(|_| format!("window {s:?}: {a:?} is not a number"))?;
        let hi: f64 = b
            .trim()
            .parse()
            .map_err(|_| format!("window {s:?}: {b:?} is not a number"))?;
        if !lo.is_finite() || !hi.is_finite() || hi <= lo {
            return Err(format!("window {s:?}: need finite LOW < HIGH"));
        }
        Ok(Window::Explicit(lo, hi))
    }
}

/// u16 of a value in [0, 1] (clamped), rounded to nearest.
pub(crate) fn quantise(v: f32) -> u16 {
    (v.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16
}

/// Normalises raw values; NaN or infinite values are an error naming `source`.
pub(crate) fn normalise<T: Copy + Into<f64> + Sync>(
    raw: &[T],
    slope: f64,
    inter: f64,
    window: Window,
    source: &str,
) -> Result<(Vec<u16>, (f64, f64)), VolumeError> {
    let value = |v: T| v.into() * slope + inter;
    let (lo, hi) = match window {
        Window::Explicit(lo, hi) => (lo, hi),
        Window::Range | Window::Fraction(..) => {
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            for (i, &v) in raw.iter().enumerate() {
                let x = value(v);
                if !x.is_finite() {
                    return Err(VolumeError::Invalid(format!(
                        "{source}: voxel {i} is {x} (NaN or infinite values are not allowed)"
                    )));
                }
                lo = lo.min(x);
                hi = hi.max(x);
            }
            match window {
                Window::Fraction(a, b) => (lo + a * (hi - lo), lo + b * (hi - lo)),
                _ => (lo, hi),
            }
        }
    };
    let span = hi - lo;
    let mut out = vec![0u16; raw.len()];
    let mut bad = None;
    for (i, (o, &v)) in out.iter_mut().zip(raw).enumerate() {
        let x = value(v);
        if !x.is_finite() {
            bad = Some((i, x));
            break;
        }
        // A constant volume (span 0) maps to 0.
        let n = if span > 0.0 { (x - lo) / span } else { 0.0 };
        *o = (n.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16;
    }
    if let Some((i, x)) = bad {
        return Err(VolumeError::Invalid(format!(
            "{source}: voxel {i} is {x} (NaN or infinite values are not allowed)"
        )));
    }
    Ok((out, (lo, hi)))
}
