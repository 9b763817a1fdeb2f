//! MetaImage (`.mhd` with a separate data file, `.mha` with the data inline after the header):
//! `ElementType`, `ElementSpacing`, `TransformMatrix`, `Offset` (ITK's LPS frame), byte order,
//! `HeaderSize`, and zlib-compressed data. Hand-written: the header is a list of `Key = Value`
//! lines, and no maintained Rust crate reads it.

use std::path::Path;

use super::frame::Placement;
use super::normalise::Window;
use super::samples::{inflate, normalise_bytes, numbers, read_exact_at, SampleType};
use super::{Volume, VolumeError};

/// Header bytes read at most.
const MAX_HEADER: usize = 1 << 20;

fn element_type(t: &str) -> Option<SampleType> {
    Some(match t {
        "MET_UCHAR" => SampleType::U8,
        "MET_CHAR" => SampleType::I8,
        "MET_USHORT" => SampleType::U16,
        "MET_SHORT" => SampleType::I16,
        "MET_UINT" => SampleType::U32,
        "MET_INT" => SampleType::I32,
        "MET_FLOAT" => SampleType::F32,
        "MET_DOUBLE" => SampleType::F64,
        _ => return None,
    })
}

fn truth(v: &str) -> bool {
    matches!(v.to_ascii_lowercase().as_str(), "true" | "1" | "yes")
}

pub(super) fn load(path: &Path, window: Window) -> Result<Volume, VolumeError> {
    super::samples::named_by_header(path, load_from(path, window))
}

fn load_from(path: &Path, window: Window) -> Result<Volume, VolumeError> {
    let err = |m: String| VolumeError::file(path, m);
    let len = std::fs::metadata(path)
        .map_err(|e| err(format!("cannot read: {e}")))?
        .len();
    let head = read_exact_at(path, Some(0), len.min(MAX_HEADER as u64), "the header")?;
    // The header is the lines up to and including ElementDataFile, which must come last.
    let mut fields: Vec<(String, String, usize)> = Vec::new();
    let mut header_end = None;
    let mut pos = 0usize;
    for (n, raw_line) in head.split(|&b| b == b'\n').enumerate() {
        let line_end = pos + raw_line.len() + 1;
        let line = std::str::from_utf8(raw_line)
            .map_err(|_| err(format!("line {}: the header is not text", n + 1)))?
            .trim();
        pos = line_end;
        if line.is_empty() {
            continue;
        }
        let (k, v) = line
            .split_once('=')
            .ok_or_else(|| err(format!("line {}: expected Key = Value", n + 1)))?;
        let key = k.trim().to_string();
        let done = key == "ElementDataFile";
        fields.push((key, v.trim().to_string(), n + 1));
        if done {
            header_end = Some(line_end.min(head.len()));
            break;
        }
    }
    let header_end = header_end.ok_or_else(|| err("missing ElementDataFile".into()))?;
    let get = |names: &[&str]| {
        fields
            .iter()
            .find(|(k, ..)| names.contains(&k.as_str()))
            .map(|(_, v, n)| (v.as_str(), *n))
    };
    let need = |name: &str| get(&[name]).ok_or_else(|| err(format!("missing {name}")));

    if let Some((t, n)) = get(&["ObjectType"]) {
        if t != "Image" {
            return Err(err(format!("line {n}: ObjectType {t}: only Image is read")));
        }
    }
    let (nd, n) = need("NDims")?;
    if nd != "3" {
        return Err(err(format!("line {n}: NDims {nd}: a 3D volume needs 3")));
    }
    if let Some((c, n)) = get(&["ElementNumberOfChannels"]) {
        if c != "1" {
            return Err(err(format!(
                "line {n}: {c} channels per voxel: only scalar volumes are read"
            )));
        }
    }
    let (ds, n) = need("DimSize")?;
    let dims: [usize; 3] =
        numbers(ds).ok_or_else(|| err(format!("line {n}: DimSize needs 3 positive integers")))?;
    let spacing: [f32; 3] = match get(&["ElementSpacing", "ElementSize"]) {
        Some((s, n)) => {
            numbers(s).ok_or_else(|| err(format!("line {n}: ElementSpacing needs 3 numbers")))?
        }
        None => [1.0; 3],
    };
    let spacing = spacing.map(f32::abs);
    super::check_shape(dims, spacing).map_err(|e| err(e.to_string()))?;
    let (et, n) = need("ElementType")?;
    let ty = element_type(et).ok_or_else(|| {
        err(format!(
            "line {n}: ElementType {et} is not supported (MET_UCHAR .. MET_DOUBLE)"
        ))
    })?;
    if let Some((b, n)) = get(&["BinaryData"]) {
        if !truth(b) {
            return Err(err(format!(
                "line {n}: BinaryData = {b}: text voxel data is not supported (write it binary)"
            )));
        }
    }
    let big =
        get(&["BinaryDataByteOrderMSB", "ElementByteOrderMSB"]).is_some_and(|(v, _)| truth(v));
    let compressed = get(&["CompressedData"]).is_some_and(|(v, _)| truth(v));

    // ITK writes directions and offset in LPS; each group of three is one index axis.
    let directions = match get(&["TransformMatrix", "Rotation", "Orientation"]) {
        Some((m, n)) => {
            let v: [f64; 9] = numbers(m)
                .ok_or_else(|| err(format!("line {n}: TransformMatrix needs 9 numbers")))?;
            [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]]
        }
        None => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };
    let origin = match get(&["Offset", "Position", "Origin"]) {
        Some((o, n)) => {
            numbers(o).ok_or_else(|| err(format!("line {n}: Offset needs 3 numbers")))?
        }
        None => [0.0; 3],
    };
    let placement = Placement::from_lps(directions, origin);

    let count = dims[0] * dims[1] * dims[2];
    let bytes_needed = (count * ty.bytes()) as u64;
    let (file, n) = need("ElementDataFile")?;
    let (data_path, offset) = if file == "LOCAL" {
        (path.to_path_buf(), header_end as u64)
    } else if file.starts_with("LIST") || file.contains('%') || file.contains(' ') {
        return Err(err(format!(
            "line {n}: ElementDataFile {file:?}: lists and patterns of slice files are not supported"
        )));
    } else {
        (super::samples::data_file(path, file)?, 0)
    };
    let header_size = match get(&["HeaderSize"]) {
        Some((h, n)) => h
            .parse::<i64>()
            .map_err(|_| err(format!("line {n}: HeaderSize {h:?} is not an integer")))?,
        None => 0,
    };
    let source = path.display().to_string();
    let bytes = if compressed {
        let data_len = std::fs::metadata(&data_path)
            .map_err(|e| VolumeError::file(&data_path, format!("cannot read: {e}")))?
            .len();
        let start = offset + header_size.max(0) as u64;
        let size = match get(&["CompressedDataSize"]) {
            Some((s, n)) => s
                .parse::<u64>()
                .map_err(|_| err(format!("line {n}: CompressedDataSize {s:?}")))?,
            None => data_len.saturating_sub(start),
        };
        let packed = read_exact_at(&data_path, Some(start), size, "compressed voxel data")?;
        inflate(&packed, false, bytes_needed, &data_path, "voxel data")?
    } else {
        let at = match header_size {
            -1 => None,
            h if h >= 0 => Some(offset + h as u64),
            h => return Err(err(format!("HeaderSize {h}: must be -1 or at least 0"))),
        };
        read_exact_at(&data_path, at, bytes_needed, "voxel data")?
    };
    let (data, range) = normalise_bytes(&bytes, count, ty, big, window, &source)?;
    Volume::placed(dims, spacing, data, range, source, &placement, None)
}
