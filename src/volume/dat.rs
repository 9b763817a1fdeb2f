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

use super::normalise::Window;
use super::samples::{
    data_file, named_by_header, normalise_bytes, numbers, read_exact_at, SampleType,
};
use super::{check_shape, Volume, VolumeError};

pub(super) fn load(path: &Path, window: Window) -> Result<Volume, VolumeError> {
    named_by_header(path, load_from(path, window))
}

fn load_from(path: &Path, window: Window) -> Result<Volume, VolumeError> {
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
                dims = Some(numbers::<usize, 3>(value).ok_or_else(|| {
                    err(format!(
                        "line {}: Resolution needs 3 positive integers",
                        n + 1
                    ))
                })?)
            }
            "spacing" | "slicethickness" => {
                spacing = numbers::<f32, 3>(value)
                    .ok_or_else(|| err(format!("line {}: Spacing needs 3 numbers", n + 1)))?
            }
            "format" => {
                format = Some(match value.to_ascii_uppercase().as_str() {
                    "UCHAR" | "UINT8" => SampleType::U8,
                    "SHORT" | "INT16" => SampleType::I16,
                    "USHORT" | "UINT16" => SampleType::U16,
                    "FLOAT" | "FLOAT32" => SampleType::F32,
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
    let count = dims[0] * dims[1] * dims[2];
    let raw_path = data_file(path, &raw)?;
    let bytes = read_exact_at(
        &raw_path,
        Some(0),
        (count * format.bytes()) as u64,
        "voxel data",
    )?;
    let source = path.display().to_string();
    let (data, range) = normalise_bytes(&bytes, count, format, big, window, &source)?;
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
