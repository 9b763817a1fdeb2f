//! NIfTI-1 through the `nifti` crate: u8, i16, u16 and f32 voxels, scl_slope/scl_inter applied,
//! voxel spacing from pixdim.

use std::path::Path;

use nifti::{NiftiObject, NiftiType, ReaderOptions};

use super::normalise::{normalise, Window};
use super::{check_shape, Volume, VolumeError};

pub(super) fn load(path: &Path, window: Window) -> Result<Volume, VolumeError> {
    let err = |m: String| VolumeError::file(path, m);
    if !path.exists() {
        return Err(err("no such file".into()));
    }
    check_data_length(path)?;
    let obj = ReaderOptions::new()
        .read_file(path)
        .map_err(|e| err(format!("not a readable NIfTI-1 file: {e}")))?;
    let header = obj.header().clone();
    let ndim = header.dim[0] as usize;
    if !(3..=7).contains(&ndim) {
        return Err(err(format!(
            "dim[0] = {ndim}: a 3D volume needs 3 dimensions"
        )));
    }
    if header.dim[4..=ndim].iter().any(|&d| d > 1) {
        return Err(err(format!(
            "dimensions {:?}: only single 3D volumes are supported",
            &header.dim[1..=ndim]
        )));
    }
    let dims = [
        header.dim[1] as usize,
        header.dim[2] as usize,
        header.dim[3] as usize,
    ];
    let spacing = [
        header.pixdim[1].abs(),
        header.pixdim[2].abs(),
        header.pixdim[3].abs(),
    ];
    check_shape(dims, spacing).map_err(|e| err(e.to_string()))?;
    let (slope, inter) = if header.scl_slope != 0.0
        && header.scl_slope.is_finite()
        && header.scl_inter.is_finite()
    {
        (f64::from(header.scl_slope), f64::from(header.scl_inter))
    } else {
        (1.0, 0.0)
    };
    let dtype = header
        .data_type()
        .map_err(|e| err(format!("datatype {}: {e}", header.datatype)))?;
    let vol = obj.into_volume();
    let source = path.display().to_string();
    let typed = |e: nifti::NiftiError| err(format!("voxel data: {e}"));
    let (data, range) = match dtype {
        NiftiType::Uint8 => normalise(
            &vol.into_nifti_typed_data::<u8>().map_err(typed)?,
            slope,
            inter,
            window,
            &source,
        )?,
        NiftiType::Int16 => normalise(
            &vol.into_nifti_typed_data::<i16>().map_err(typed)?,
            slope,
            inter,
            window,
            &source,
        )?,
        NiftiType::Uint16 => normalise(
            &vol.into_nifti_typed_data::<u16>().map_err(typed)?,
            slope,
            inter,
            window,
            &source,
        )?,
        NiftiType::Float32 => normalise(
            &vol.into_nifti_typed_data::<f32>().map_err(typed)?,
            slope,
            inter,
            window,
            &source,
        )?,
        other => {
            return Err(err(format!(
                "datatype {other:?} is not supported (u8, i16, u16, f32 are)"
            )))
        }
    };
    if data.len() != dims[0] * dims[1] * dims[2] {
        return Err(err(format!(
            "{} voxels read for dimensions {dims:?}",
            data.len()
        )));
    }
    Ok(Volume {
        dims,
        spacing,
        data,
        window: range,
        source,
    })
}

/// Refuses a file whose header promises more voxel bytes than the file holds, before anything
/// is allocated for them: a 64-byte file must not make the loader reserve gigabytes. A
/// compressed file is decompressed once into a small buffer, counting, up to the promised size.
fn check_data_length(path: &Path) -> Result<(), VolumeError> {
    let err = |m: String| VolumeError::file(path, m);
    let header = nifti::NiftiHeader::from_file(path)
        .map_err(|e| err(format!("not a readable NIfTI-1 header: {e}")))?;
    let ndim = header.dim[0] as i16;
    if !(1..=7).contains(&ndim) {
        return Err(err(format!("dim[0] = {ndim} must be 1..7")));
    }
    let dims = &header.dim[1..=ndim as usize];
    // NIfTI-1 sizes are signed 16-bit.
    let dims: Vec<i16> = dims.iter().map(|&d| d as i16).collect();
    if let Some(d) = dims.iter().find(|&&d| d <= 0) {
        return Err(err(format!(
            "dimensions {dims:?}: {d} is not a positive size"
        )));
    }
    if header.bitpix <= 0 || header.bitpix % 8 != 0 {
        return Err(err(format!(
            "bitpix {} is not a whole number of bytes",
            header.bitpix
        )));
    }
    let voxels: u128 = dims.iter().map(|&d| d as u128).product();
    let offset = (header.vox_offset.max(352.0)) as u128;
    let needed = offset + voxels * (header.bitpix as u128 / 8);
    let available = if path.extension().is_some_and(|e| e == "gz") {
        let file = std::fs::File::open(path).map_err(|e| err(format!("cannot read: {e}")))?;
        let mut decoder = flate2::read::GzDecoder::new(std::io::BufReader::new(file));
        let mut buf = vec![0u8; 1 << 16];
        let mut total = 0u128;
        while total < needed {
            match std::io::Read::read(&mut decoder, &mut buf) {
                Ok(0) => break,
                Ok(n) => total += n as u128,
                Err(e) => return Err(err(format!("corrupt gzip data: {e}"))),
            }
        }
        total
    } else {
        std::fs::metadata(path)
            .map_err(|e| err(format!("cannot read: {e}")))?
            .len() as u128
    };
    if available < needed {
        return Err(err(format!(
            "the header promises {needed} bytes ({dims:?} voxels of {} bits from offset {offset}) but the file holds {available}",
            header.bitpix
        )));
    }
    Ok(())
}
