//! Raw volumes described by an Inviwo-style `.dat` file:
//!
//! ```text
//! RawFile: head.raw          (or ObjectFileName; relative to the .dat file)
//! Resolution: 256 256 128
//! Format: UINT8              (UCHAR, UINT8, INT16, SHORT, UINT16, USHORT, FLOAT, FLOAT32)
//! Spacing: 0.9 0.9 1.5       (or SliceThickness; optional, default 1 1 1)
//! ByteOrder: LittleEndian    (or BigEndian; optional)
//! ```

use std::path::Path;

use super::normalise::{normalise, Window};
use super::{check_shape, Volume, VolumeError};

#[derive(Clone, Copy)]
enum Format {
    U8,
    I16,
    U16,
    F32,
}

impl Format {
    fn bytes(self) -> usize {
        match self {
            Format::U8 => 1,
            Format::I16 | Format::U16 => 2,
            Format::F32 => 4,
        }
    }
}

fn three<T: std::str::FromStr>(v: &str) -> Option<[T; 3]> {
    let parts: Vec<T> = v
        .split_whitespace()
        .map(|p| p.parse().ok())
        .collect::<Option<_>>()?;
    parts.try_into().ok()
}

pub(super) fn load(path: &Path, window: Window) -> Result<Volume, VolumeError> {
    let err = |m: String| VolumeError::file(path, m);
    let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
    let (mut raw, mut dims, mut format, mut spacing, mut big) =
        (None, None, None, [1.0f32; 3], false);
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((key, value)) = line.split_once(':') else {
            return Err(err(format!("line {}: expected KEY: VALUE", n + 1)));
        };
        let value = value.trim();
        match key.trim().to_ascii_lowercase().as_str() {
            "rawfile" | "objectfilename" => raw = Some(value.to_string()),
            "resolution" => {
                dims = Some(three::<usize>(value).ok_or_else(|| {
                    err(format!(
                        "line {}: Resolution needs 3 positive integers",
                        n + 1
                    ))
                })?)
            }
            "spacing" | "slicethickness" => {
                spacing = three::<f32>(value)
                    .ok_or_else(|| err(format!("line {}: Spacing needs 3 numbers", n + 1)))?
            }
            "format" => {
                format = Some(match value.to_ascii_uppercase().as_str() {
                    "UCHAR" | "UINT8" => Format::U8,
                    "SHORT" | "INT16" => Format::I16,
                    "USHORT" | "UINT16" => Format::U16,
                    "FLOAT" | "FLOAT32" => Format::F32,
                    other => {
                        return Err(err(format!(
                    "line {}: Format {other} is not supported (UINT8, INT16, UINT16, FLOAT32 are)",
                    n + 1
                )))
                    }
                })
            }
            "byteorder" | "endianness" => big = value.to_ascii_lowercase().starts_with("big"),
            _ => {} // Inviwo writes more keys (DataRange, ValueRange, Modality...) that we do not need.
        }
    }
    let raw = raw.ok_or_else(|| err("missing RawFile".into()))?;
    let dims = dims.ok_or_else(|| err("missing Resolution".into()))?;
    let format = format.ok_or_else(|| err("missing Format".into()))?;
    check_shape(dims, spacing).map_err(|e| err(e.to_string()))?;
    let raw_path = path.parent().unwrap_or(Path::new(".")).join(&raw);
    let expected = dims[0] * dims[1] * dims[2] * format.bytes();
    let meta = std::fs::metadata(&raw_path)
        .map_err(|e| err(format!("raw file {}: {e}", raw_path.display())))?;
    if meta.len() < expected as u64 {
        return Err(err(format!(
            "raw file {} has {} bytes, {expected} needed for {dims:?}",
            raw_path.display(),
            meta.len()
        )));
    }
    let mut bytes = std::fs::read(&raw_path)
        .map_err(|e| err(format!("raw file {}: {e}", raw_path.display())))?;
    bytes.truncate(expected);
    let source = path.display().to_string();
    let w2 = |c: &[u8]| -> [u8; 2] {
        if big {
            [c[1], c[0]]
        } else {
            [c[0], c[1]]
        }
    };
    let (data, range) = match format {
        Format::U8 => normalise(&bytes, 1.0, 0.0, window, &source)?,
        Format::I16 => {
            let v: Vec<i16> = bytes
                .chunks_exact(2)
                .map(|c| i16::from_le_bytes(w2(c)))
                .collect();
            normalise(&v, 1.0, 0.0, window, &source)?
        }
        Format::U16 => {
            let v: Vec<u16> = bytes
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes(w2(c)))
                .collect();
            normalise(&v, 1.0, 0.0, window, &source)?
        }
        Format::F32 => {
            let v: Vec<f32> = bytes
                .chunks_exact(4)
                .map(|c| {
                    let a: [u8; 4] = c.try_into().unwrap();
                    if big {
                        f32::from_be_bytes(a)
                    } else {
                        f32::from_le_bytes(a)
                    }
                })
                .collect();
            normalise(&v, 1.0, 0.0, window, &source)?
        }
    };
    // A .dat names no orientation: the index axes are taken as R, A, S.
    Volume::placed(
        dims,
        spacing,
        data,
        range,
        source,
        &super::Placement::identity(),
        None,
    )
}
