//! Voxel sample types as the file formats name them, their decoding from bytes, and the bounded
//! reads every reader shares: nothing is allocated for more bytes than the file really holds.

use std::io::Read;
use std::path::Path;

use super::normalise::{normalise, Window};
use super::VolumeError;

/// A scalar sample type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl SampleType {
    pub fn bytes(self) -> usize {
        match self {
            SampleType::U8 | SampleType::I8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::U32 | SampleType::I32 | SampleType::F32 => 4,
            SampleType::F64 => 8,
        }
    }
}

/// Decodes `bytes` (at least `count` samples) and normalises them with `slope * v + inter`.
pub fn normalise_bytes(
    bytes: &[u8],
    count: usize,
    ty: SampleType,
    big_endian: bool,
    window: Window,
    source: &str,
) -> Result<(Vec<u16>, (f64, f64)), VolumeError> {
    let need = count
        .checked_mul(ty.bytes())
        .filter(|&n| n <= bytes.len())
        .ok_or_else(|| {
            VolumeError::Invalid(format!(
                "{source}: {} bytes of voxel data, {count} samples of {} bytes needed",
                bytes.len(),
                ty.bytes()
            ))
        })?;
    let bytes = &bytes[..need];
    macro_rules! decode {
        ($t:ty, $n:expr) => {{
            let v: Vec<$t> = bytes
                .chunks_exact($n)
                .map(|c| {
                    let a: [u8; $n] = c.try_into().expect("chunks_exact gives whole samples");
                    if big_endian {
                        <$t>::from_be_bytes(a)
                    } else {
                        <$t>::from_le_bytes(a)
                    }
                })
                .collect();
            normalise(&v, 1.0, 0.0, window, source)
        }};
    }
    match ty {
        SampleType::U8 => normalise(bytes, 1.0, 0.0, window, source),
        SampleType::I8 => decode!(i8, 1),
        SampleType::U16 => decode!(u16, 2),
        SampleType::I16 => decode!(i16, 2),
        SampleType::U32 => decode!(u32, 4),
        SampleType::I32 => decode!(i32, 4),
        SampleType::F32 => decode!(f32, 4),
        SampleType::F64 => decode!(f64, 8),
    }
}

/// Reads `need` bytes of `path` from `offset` (or the last `need` bytes when `offset` is None),
/// after checking that the file holds them.
pub fn read_exact_at(
    path: &Path,
    offset: Option<u64>,
    need: u64,
    what: &str,
) -> Result<Vec<u8>, VolumeError> {
    let err = |m: String| VolumeError::file(path, m);
    let len = std::fs::metadata(path)
        .map_err(|e| err(format!("cannot read {what}: {e}")))?
        .len();
    let start = match offset {
        Some(o) => o,
        None => len
            .checked_sub(need)
            .ok_or_else(|| err(format!("{what}: {need} bytes needed, the file holds {len}")))?,
    };
    if start.checked_add(need).is_none_or(|end| end > len) {
        return Err(err(format!(
            "{what}: {need} bytes needed from byte {start}, the file holds {len}"
        )));
    }
    let mut f = std::fs::File::open(path).map_err(|e| err(format!("cannot open: {e}")))?;
    std::io::Seek::seek(&mut f, std::io::SeekFrom::Start(start))
        .map_err(|e| err(format!("cannot seek: {e}")))?;
    let mut buf = vec![0u8; need as usize];
    f.read_exact(&mut buf)
        .map_err(|e| err(format!("cannot read {what}: {e}")))?;
    Ok(buf)
}

/// Inflates a gzip (`gzip = true`) or zlib stream to exactly `need` bytes; the output grows
/// only as the stream really yields bytes, so a lying size cannot reserve memory.
pub fn inflate(
    compressed: &[u8],
    gzip: bool,
    need: u64,
    path: &Path,
    what: &str,
) -> Result<Vec<u8>, VolumeError> {
    let err = |m: String| VolumeError::file(path, m);
    let mut out = Vec::new();
    let limit = need.saturating_add(1);
    let got = if gzip {
        flate2::read::MultiGzDecoder::new(compressed)
            .take(limit)
            .read_to_end(&mut out)
    } else {
        flate2::read::ZlibDecoder::new(compressed)
            .take(limit)
            .read_to_end(&mut out)
    };
    got.map_err(|e| err(format!("{what}: corrupt compressed data: {e}")))?;
    if (out.len() as u64) < need {
        return Err(err(format!(
            "{what}: the compressed data holds {} bytes, the header promises {need}",
            out.len()
        )));
    }
    out.truncate(need as usize);
    Ok(out)
}

/// Parses exactly `n` whitespace-separated numbers.
pub fn numbers<T: std::str::FromStr, const N: usize>(s: &str) -> Option<[T; N]> {
    let v: Vec<T> = s
        .split_whitespace()
        .map(|p| p.parse().ok())
        .collect::<Option<_>>()?;
    v.try_into().ok()
}

/// A detached data file's error, named by the header the user gave (with the data file).
pub fn named_by_header<T>(header: &Path, r: Result<T, VolumeError>) -> Result<T, VolumeError> {
    r.map_err(|e| match e {
        VolumeError::File { path, message } if path != header => {
            VolumeError::file(header, format!("data file {}: {message}", path.display()))
        }
        other => other,
    })
}

/// The data file a header names, beside the header; it must be a plain file name or relative
/// path to a file.
pub fn data_file(header: &Path, name: &str) -> Result<std::path::PathBuf, VolumeError> {
    if name.is_empty() {
        return Err(VolumeError::file(header, "the data file name is empty"));
    }
    let p = header.parent().unwrap_or(Path::new(".")).join(name);
    if !p.is_file() {
        return Err(VolumeError::file(
            header,
            format!("data file {} does not exist or is not a file", p.display()),
        ));
    }
    Ok(p)
}
