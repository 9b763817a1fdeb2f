//! Volumes: loading (NIfTI-1, NRRD, MetaImage, DICOM series, Inviwo-style `.dat` + raw) into
//! the RAS patient frame, procedural phantoms, normalisation to u16, the macro-cell grid of
//! value ranges, and the device copy of both.

mod dat;
mod device;
mod dicom;
mod dicom_lengths;
mod frame;
mod macrocell;
mod metaimage;
mod nifti_file;
mod normalise;
mod nrrd;
mod phantom;
mod samples;
mod summary;

use std::path::{Path, PathBuf};

pub use device::{
    is_eight_bit, volume_bindings, volume_spec, volume_texels, ChunkLayout, DeviceVolume,
    MacrocellPush, MAX_CHUNKS,
};
pub use frame::{Frame, Placement};
pub use macrocell::{cell_counts, CellGrid, CELL_SIZE};
pub use normalise::Window;
pub use phantom::Phantom;
pub use summary::Summary;

/// Errors of volume loading and building.
#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("{0}")]
    Invalid(String),
    #[error("unknown phantom {0:?} (known: phantom:head, phantom:torso, optionally with :SIZE)")]
    UnknownPhantom(String),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}

impl VolumeError {
    pub(crate) fn file(path: &Path, message: impl Into<String>) -> Self {
        VolumeError::File {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// A scalar volume, normalised to u16 (0 = window low, 65535 = window high), x fastest.
#[derive(Debug, Clone)]
pub struct Volume {
    /// Voxels along x, y, z.
    pub dims: [usize; 3],
    /// Voxel size in mm along x, y, z.
    pub spacing: [f32; 3],
    /// Normalised voxels, `dims[0] * dims[1] * dims[2]` of them.
    pub data: Vec<u16>,
    /// The raw value range that maps to 0..65535.
    pub window: (f64, f64),
    /// Where it came from (a path or a phantom name).
    pub source: String,
    /// How the voxels sit in the patient frame: x, y, z run along R, A, S.
    pub frame: Frame,
    /// The unit of the raw values where the file names one (`HU` for CT).
    pub units: Option<String>,
}

impl Volume {
    /// A volume from normalised voxels; checks sizes.
    pub fn from_u16(
        dims: [usize; 3],
        spacing: [f32; 3],
        data: Vec<u16>,
        source: &str,
    ) -> Result<Self, VolumeError> {
        check_shape(dims, spacing)?;
        let n = dims[0] * dims[1] * dims[2];
        if data.len() != n {
            return Err(VolumeError::Invalid(format!(
                "{source}: {} voxels given for dimensions {dims:?} ({n} expected)",
                data.len()
            )));
        }
        Ok(Volume {
            dims,
            spacing,
            data,
            window: (0.0, 65535.0),
            source: source.to_string(),
            frame: Frame::native(),
            units: None,
        })
    }

    /// A volume sampled from `f(x, y, z)` (values in [0, 1], clamped).
    pub fn from_fn(
        dims: [usize; 3],
        spacing: [f32; 3],
        source: &str,
        f: impl Fn(usize, usize, usize) -> f32 + Sync,
    ) -> Result<Self, VolumeError> {
        check_shape(dims, spacing)?;
        let [nx, ny, nz] = dims;
        let mut data = vec![0u16; nx * ny * nz];
        let slice = nx * ny;
        crate::parallel::for_each_chunk(&mut data, slice, |z, out| {
            for y in 0..ny {
                for x in 0..nx {
                    out[y * nx + x] = normalise::quantise(f(x, y, z));
                }
            }
        });
        Ok(Volume {
            dims,
            spacing,
            data,
            window: (0.0, 1.0),
            source: source.to_string(),
            frame: Frame::native(),
            units: None,
        })
    }

    /// A volume from normalised voxels in the file's index order, re-indexed into RAS.
    pub(crate) fn placed(
        dims: [usize; 3],
        spacing: [f32; 3],
        data: Vec<u16>,
        window: (f64, f64),
        source: String,
        placement: &Placement,
        units: Option<String>,
    ) -> Result<Self, VolumeError> {
        check_shape(dims, spacing).map_err(|e| VolumeError::Invalid(format!("{source}: {e}")))?;
        if data.len() != dims[0] * dims[1] * dims[2] {
            return Err(VolumeError::Invalid(format!(
                "{source}: {} voxels for dimensions {dims:?}",
                data.len()
            )));
        }
        let r = frame::to_ras(dims, spacing, data, placement)
            .map_err(|e| VolumeError::Invalid(format!("{source}: {e}")))?;
        Ok(Volume {
            dims: r.dims,
            spacing: r.spacing,
            data: r.data,
            window,
            source,
            frame: r.frame,
            units,
        })
    }

    /// Opens a file (`.nii`, `.nii.gz`, `.nrrd`, `.nhdr`, `.mhd`, `.mha`, `.dat`), a DICOM
    /// series (a directory, or one `.dcm` file of it for that file's series) or a phantom
    /// (`phantom:head`, `phantom:torso[:N]`).
    pub fn open(spec: &str, window: Window) -> Result<Self, VolumeError> {
        if let Some(rest) = spec.strip_prefix("phantom:") {
            return Phantom::parse(rest)?.build();
        }
        let path = Path::new(spec);
        let lower = spec.to_ascii_lowercase();
        if path.is_dir() {
            return dicom::load(path, None, window);
        }
        let known = [
            ".nii", ".nii.gz", ".nrrd", ".nhdr", ".mhd", ".mha", ".dcm", ".dat",
        ];
        if known.iter().any(|e| lower.ends_with(e)) && !path.exists() {
            return Err(VolumeError::file(path, "no such file or directory"));
        }
        if lower.ends_with(".nii") || lower.ends_with(".nii.gz") {
            nifti_file::load(path, window)
        } else if lower.ends_with(".nrrd") || lower.ends_with(".nhdr") {
            nrrd::load(path, window)
        } else if lower.ends_with(".mhd") || lower.ends_with(".mha") {
            metaimage::load(path, window)
        } else if lower.ends_with(".dcm") {
            let dir = path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            dicom::load(dir, Some(path), window)
        } else if lower.ends_with(".dat") {
            dat::load(path, window)
        } else {
            Err(VolumeError::file(
                path,
                "unknown volume format (expected .nii, .nii.gz, .nrrd, .nhdr, .mhd, .mha, .dcm, .dat, a DICOM directory, or phantom:NAME)",
            ))
        }
    }

    /// Voxel count.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the volume has no voxels (never true for a checked volume).
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Physical extent in mm (voxel count times spacing).
    pub fn extent_mm(&self) -> [f32; 3] {
        [0, 1, 2].map(|a| self.dims[a] as f32 * self.spacing[a])
    }

    /// The smallest voxel spacing: the unit of ray-marching steps.
    pub fn min_spacing(&self) -> f32 {
        self.spacing.iter().cloned().fold(f32::INFINITY, f32::min)
    }

    /// Voxel (x, y, z), normalised.
    pub fn at(&self, x: usize, y: usize, z: usize) -> u16 {
        self.data[(z * self.dims[1] + y) * self.dims[0] + x]
    }
}

/// Largest voxel count accepted (2^32 - 1 keeps every index in a u32 on the device).
pub const MAX_VOXELS: usize = u32::MAX as usize;

pub(crate) fn check_shape(dims: [usize; 3], spacing: [f32; 3]) -> Result<(), VolumeError> {
    if dims.iter().any(|&d| d == 0 || d > 65535) {
        return Err(VolumeError::Invalid(format!(
            "dimensions {dims:?} must each be 1..65535"
        )));
    }
    if dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .is_none_or(|n| n > MAX_VOXELS)
    {
        return Err(VolumeError::Invalid(format!(
            "dimensions {dims:?} exceed {MAX_VOXELS} voxels"
        )));
    }
    if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return Err(VolumeError::Invalid(format!(
            "voxel spacing {spacing:?} must be finite and positive"
        )));
    }
    Ok(())
}
