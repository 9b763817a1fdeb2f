//! NRRD (`.nrrd` with the data attached, `.nhdr` with a detached data file): raw, gzip and ascii
//! encodings, the integer and float types, `space` with `space directions` and `space origin`
//! (else `spacings`). Hand-written: the format is a short text header, and no maintained Rust
//! crate reads it.

use std::path::Path;

use super::frame::Placement;
use super::normalise::Window;
use super::samples::{inflate, normalise_bytes, read_exact_at, SampleType};
use super::{Volume, VolumeError};

/// Header bytes read at most before the blank line that ends it.
const MAX_HEADER: usize = 1 << 20;

fn sample_type(t: &str) -> Option<SampleType> {
    Some(match t {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => SampleType::U8,
        "signed char" | "int8" | "int8_t" => SampleType::I8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            SampleType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            SampleType::U16
        }
        "int" | "signed int" | "int32" | "int32_t" => SampleType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => SampleType::U32,
        "float" => SampleType::F32,
        "double" => SampleType::F64,
        _ => return None,
    })
}

/// A vector `(x,y,z)`; `none` gives None.
fn vector(s: &str) -> Result<Option<[f64; 3]>, String> {
    let s = s.trim();
    if s == "none" {
        return Ok(None);
    }
    let inner = s
        .strip_prefix('(')
        .and_then(|r| r.strip_suffix(')'))
        .ok_or_else(|| format!("{s:?} is not a vector (x,y,z)"))?;
    let v: Vec<f64> = inner
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{s:?} is not a vector of numbers"))?;
    let v: [f64; 3] = v
        .try_into()
        .map_err(|_| format!("{s:?}: a 3-D space needs 3 components"))?;
    if v.iter().any(|c| !c.is_finite()) {
        return Err(format!("{s:?} is not finite"));
    }
    Ok(Some(v))
}

/// The space's axes relative to RAS: +1 or -1 per axis; None for a non-anatomical space.
fn space_signs(space: &str) -> Result<Option<[f64; 3]>, String> {
    Ok(Some(match space {
        "right-anterior-superior" | "RAS" => [1.0, 1.0, 1.0],
        "left-anterior-superior" | "LAS" => [-1.0, 1.0, 1.0],
        "left-posterior-superior" | "LPS" => [-1.0, -1.0, 1.0],
        "scanner-xyz" | "3D-right-handed" | "3D-left-handed" => return Ok(None),
        other => {
            return Err(format!(
                "space {other:?} is not supported (RAS, LAS, LPS, scanner-xyz, 3D-right-handed)"
            ))
        }
    }))
}

pub(super) fn load(path: &Path, window: Window) -> Result<Volume, VolumeError> {
    super::samples::named_by_header(path, load_from(path, window))
}

fn load_from(path: &Path, window: Window) -> Result<Volume, VolumeError> {
    let err = |m: String| VolumeError::file(path, m);
    let file_len = std::fs::metadata(path)
        .map_err(|e| err(format!("cannot read: {e}")))?
        .len();
    // Only the header is read here; the voxels are read once, below, from where it says.
    let head = read_exact_at(path, Some(0), file_len.min(MAX_HEADER as u64), "the header")?;
    if !head.starts_with(b"NRRD000") {
        return Err(err("not a NRRD file (no NRRD000x magic line)".into()));
    }
    // The header ends at the first empty line (or the end of a detached header).
    let mut end = head.len();
    let mut data_start = file_len;
    for (i, w) in head.windows(2).enumerate() {
        if w == b"\n\n" {
            (end, data_start) = (i + 1, i as u64 + 2);
            break;
        }
        if head.get(i..i + 4) == Some(b"\r\n\r\n".as_slice()) {
            (end, data_start) = (i + 2, i as u64 + 4);
            break;
        }
    }
    let text = std::str::from_utf8(&head[..end])
        .map_err(|_| err("the header is not text (UTF-8)".into()))?;
    let mut fields: Vec<(String, String, usize)> = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let line = line.trim_end_matches('\r');
        if line.is_empty() {
            break;
        }
        if line.starts_with('#') || line.contains(":=") {
            continue; // comments and key/value pairs carry nothing we render
        }
        let (k, v) = line
            .split_once(": ")
            .ok_or_else(|| err(format!("line {}: expected FIELD: VALUE", n + 1)))?;
        fields.push((k.trim().to_ascii_lowercase(), v.trim().to_string(), n + 1));
    }
    let get = |names: &[&str]| {
        fields
            .iter()
            .find(|(k, ..)| names.contains(&k.as_str()))
            .map(|(_, v, n)| (v.as_str(), *n))
    };
    let need = |names: &[&str]| get(names).ok_or_else(|| err(format!("missing {:?}", names[0])));

    let (ty, n) = need(&["type"])?;
    let ty = sample_type(ty).ok_or_else(|| {
        err(format!(
            "line {n}: type {ty:?} is not supported (integers of 8 to 32 bits, float, double)"
        ))
    })?;
    let (dim, n) = need(&["dimension"])?;
    if dim.trim() != "3" {
        return Err(err(format!(
            "line {n}: dimension {dim}: a scalar 3D volume needs dimension 3"
        )));
    }
    let (sizes, n) = need(&["sizes"])?;
    let dims: [usize; 3] = super::samples::numbers(sizes)
        .ok_or_else(|| err(format!("line {n}: sizes needs 3 positive integers")))?;
    super::check_shape(dims, [1.0; 3]).map_err(|e| err(e.to_string()))?;
    let (encoding, n) = need(&["encoding"])?;
    let big = match get(&["endian"]) {
        Some(("big", _)) => true,
        Some(("little", _)) | None => false,
        Some((e, n)) => return Err(err(format!("line {n}: endian {e:?} (little or big)"))),
    };

    let mut spacing = [1.0f32; 3];
    let mut placement = Placement::identity();
    let signs = match get(&["space"]) {
        Some((s, n)) => space_signs(s).map_err(|e| err(format!("line {n}: {e}")))?,
        None => None,
    };
    if let Some((dirs, n)) = get(&["space directions"]) {
        let parts: Vec<&str> = dirs.split_whitespace().collect();
        if parts.len() != 3 {
            return Err(err(format!(
                "line {n}: space directions needs 3 vectors, one per axis"
            )));
        }
        for (j, p) in parts.iter().enumerate() {
            let v = vector(p)
                .map_err(|e| err(format!("line {n}: space directions: {e}")))?
                .ok_or_else(|| err(format!("line {n}: axis {j} has no direction")))?;
            let len = v.iter().map(|c| c * c).sum::<f64>().sqrt();
            spacing[j] = len as f32;
            let s = signs.unwrap_or([1.0; 3]);
            placement.directions[j] = [0, 1, 2].map(|c| v[c] * s[c]);
        }
        placement.anatomical = signs.is_some();
        if let Some((o, n)) = get(&["space origin"]) {
            let o = vector(o)
                .map_err(|e| err(format!("line {n}: space origin: {e}")))?
                .unwrap_or([0.0; 3]);
            let s = signs.unwrap_or([1.0; 3]);
            placement.origin = [0, 1, 2].map(|c| o[c] * s[c]);
        }
    } else if let Some((sp, n)) = get(&["spacings"]) {
        spacing = super::samples::numbers(sp)
            .ok_or_else(|| err(format!("line {n}: spacings needs 3 numbers")))?;
    }
    super::check_shape(dims, spacing).map_err(|e| err(e.to_string()))?;

    let count = dims[0] * dims[1] * dims[2];
    let bytes_needed = (count * ty.bytes()) as u64;
    let detached = get(&["data file", "datafile"]);
    let (data_path, data_offset) = match detached {
        Some((name, n)) => {
            if name.starts_with("LIST") || name.contains(' ') {
                return Err(err(format!(
                    "line {n}: data file {name:?}: lists and patterns of data files are not supported"
                )));
            }
            (super::samples::data_file(path, name)?, 0u64)
        }
        None => {
            if data_start >= file_len {
                return Err(err(
                    "no data: the header has no blank line before the data and names no data file"
                        .into(),
                ));
            }
            (path.to_path_buf(), data_start)
        }
    };
    let skip_lines = match get(&["line skip", "lineskip"]) {
        Some((v, n)) => v
            .parse::<usize>()
            .map_err(|_| err(format!("line {n}: line skip {v:?}")))?,
        None => 0,
    };
    let byte_skip = match get(&["byte skip", "byteskip"]) {
        Some((v, n)) => Some(
            v.parse::<i64>()
                .map_err(|_| err(format!("line {n}: byte skip {v:?}")))?,
        ),
        None => None,
    };
    let data_err = |m: String| VolumeError::file(&data_path, m);
    let mut start = data_offset;
    if skip_lines > 0 {
        let head = read_exact_at(
            &data_path,
            Some(start),
            std::fs::metadata(&data_path)
                .map_err(|e| data_err(format!("cannot read: {e}")))?
                .len()
                .saturating_sub(start)
                .min(MAX_HEADER as u64),
            "the lines to skip",
        )?;
        let mut seen = 0;
        let at = head.iter().position(|&b| {
            seen += usize::from(b == b'\n');
            seen == skip_lines
        });
        start += at.ok_or_else(|| data_err(format!("fewer than {skip_lines} lines to skip")))?
            as u64
            + 1;
    }
    let source = path.display().to_string();
    let (data, range) = match encoding {
        "raw" => {
            let offset = match byte_skip {
                Some(-1) => None,
                Some(b) if b >= 0 => Some(start + b as u64),
                Some(b) => return Err(err(format!("byte skip {b}: must be -1 or at least 0"))),
                None => Some(start),
            };
            let bytes = read_exact_at(&data_path, offset, bytes_needed, "voxel data")?;
            normalise_bytes(&bytes, count, ty, big, window, &source)?
        }
        "gzip" | "gz" => {
            let len = std::fs::metadata(&data_path)
                .map_err(|e| data_err(format!("cannot read: {e}")))?
                .len();
            let compressed = read_exact_at(
                &data_path,
                Some(start),
                len.saturating_sub(start),
                "voxel data",
            )?;
            let mut bytes = inflate(
                &compressed,
                true,
                bytes_needed + byte_skip.unwrap_or(0).max(0) as u64,
                &data_path,
                "voxel data",
            )?;
            bytes.drain(..byte_skip.unwrap_or(0).max(0) as usize);
            normalise_bytes(&bytes, count, ty, big, window, &source)?
        }
        "ascii" | "text" | "txt" => {
            let len = std::fs::metadata(&data_path)
                .map_err(|e| data_err(format!("cannot read: {e}")))?
                .len();
            // Every value takes at least two characters (a digit and a separator), but the last.
            if len.saturating_sub(start) + 1 < 2 * count as u64 {
                return Err(data_err(format!(
                    "{count} ascii values promised, the file holds {} bytes",
                    len.saturating_sub(start)
                )));
            }
            let text = read_exact_at(&data_path, Some(start), len - start, "voxel data")?;
            let text = String::from_utf8(text)
                .map_err(|_| data_err("ascii voxel data is not text".into()))?;
            let values: Vec<f64> = text
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|s| !s.is_empty())
                .take(count)
                .map(str::parse::<f64>)
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    data_err("ascii voxel data holds a value that is not a number".into())
                })?;
            if values.len() < count {
                return Err(data_err(format!(
                    "{} ascii values, {count} needed for {dims:?}",
                    values.len()
                )));
            }
            super::normalise::normalise(&values, 1.0, 0.0, window, &source)?
        }
        other => {
            return Err(err(format!(
                "line {n}: encoding {other:?} is not supported (raw, gzip, ascii)"
            )))
        }
    };
    Volume::placed(dims, spacing, data, range, source, &placement, None)
}
