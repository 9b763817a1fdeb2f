//! NIfTI-1 through the `nifti` crate: u8, i16, u16 and f32 voxels, scl_slope/scl_inter applied,
//! placed by the sform (else the qform, else index axes as R, A, S with pixdim spacing).

use std::path::Path;

use nifti::{NiftiObject, NiftiType, ReaderOptions};

use super::normalise::{normalise, Window};
use super::{check_shape, Placement, Volume, VolumeError};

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
    let pixdim = [
        header.pixdim[1].abs(),
        header.pixdim[2].abs(),
        header.pixdim[3].abs(),
    ];
    let (placement, spacing) = placement(&header, pixdim);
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
    Volume::placed(dims, spacing, data, range, source, &placement, None)
}

/// Where the voxel grid lies (NIfTI's world frame is RAS) and the voxel spacing it implies.
fn placement(h: &nifti::NiftiHeader, pixdim: [f32; 3]) -> (Placement, [f32; 3]) {
    let finite = |v: &[f32]| v.iter().all(|c| c.is_finite());
    let rows = [h.srow_x, h.srow_y, h.srow_z];
    if h.sform_code > 0 && rows.iter().all(|r| finite(r)) {
        let column = |j: usize| [0, 1, 2].map(|r| f64::from(rows[r][j]));
        let spacing = [0, 1, 2].map(|j| column(j).iter().map(|c| c * c).sum::<f64>().sqrt() as f32);
        if spacing.iter().all(|s| *s > 0.0) {
            return (
                Placement {
                    directions: [column(0), column(1), column(2)],
                    origin: column(3),
                    anatomical: true,
                },
                spacing,
            );
        }
    }
    let (b, c, d) = (
        f64::from(h.quatern_b),
        f64::from(h.quatern_c),
        f64::from(h.quatern_d),
    );
    let offset = [h.quatern_x, h.quatern_y, h.quatern_z].map(f64::from);
    if h.qform_code > 0 && [b, c, d].iter().chain(&offset).all(|v| v.is_finite()) {
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let directions = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c + a * d),
                2.0 * (b * d - a * c),
            ],
            [
                2.0 * (b * c - a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d + a * b),
            ],
            [
                qfac * 2.0 * (b * d + a * c),
                qfac * 2.0 * (c * d - a * b),
                qfac * (a * a + d * d - c * c - b * b),
            ],
        ];
        return (
            Placement {
                directions,
                origin: offset,
                anatomical: true,
            },
            pixdim,
        );
    }
    (Placement::identity(), pixdim)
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
