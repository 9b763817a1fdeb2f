//! A DICOM series from a directory, through the dicom-rs crates: `dicom-object` parses each
//! file, `dicom-pixeldata` decodes its pixels (native, RLE, JPEG) and applies the rescale slope
//! and intercept, so CT values arrive in Hounsfield units. The slices are sorted along the
//! normal of ImageOrientationPatient by ImagePositionPatient; several series, other image
//! geometries, repeated positions, uneven spacing or a tilted stack are errors naming the file.

use std::path::{Path, PathBuf};

use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, OpenFileOptions};
use dicom_pixeldata::PixelDecoder;

use super::frame::Placement;
use super::normalise::{normalise, Window};
use super::{Volume, VolumeError};

/// A decoded image may be at most this many times its file's size (the best lossless codecs
/// reach a few times; this only stops a lying header from reserving gigabytes).
const MAX_EXPANSION: u64 = 256;

/// Slice spacing may differ by this fraction (and 0.01 mm) before the series is uneven.
const SPACING_TOLERANCE: f64 = 0.01;

struct Slice {
    path: PathBuf,
    series: Option<String>,
    rows: usize,
    columns: usize,
    pixel_spacing: [f64; 2],
    orientation: [f64; 6],
    position: [f64; 3],
    thickness: Option<f64>,
    ct: bool,
    values: Vec<f32>,
}

fn err(path: &Path, m: impl Into<String>) -> VolumeError {
    VolumeError::file(path, m)
}

/// Whether a file carries the DICOM preamble and magic (`DICM` at byte 128).
fn is_dicom(path: &Path) -> bool {
    let mut magic = [0u8; 132];
    std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut magic))
        .is_ok()
        && &magic[128..] == b"DICM"
}

fn floats(
    obj: &DefaultDicomObject,
    tag: dicom_core::Tag,
    name: &str,
    path: &Path,
) -> Result<Option<Vec<f64>>, VolumeError> {
    match obj
        .element_opt(tag)
        .map_err(|e| err(path, format!("{name}: {e}")))?
    {
        None => Ok(None),
        Some(e) => {
            let v = e
                .to_multi_float64()
                .map_err(|e| err(path, format!("{name} is not a list of numbers: {e}")))?;
            if v.iter().any(|x| !x.is_finite()) {
                return Err(err(path, format!("{name} {v:?} is not finite")));
            }
            Ok(Some(v))
        }
    }
}

fn int(
    obj: &DefaultDicomObject,
    tag: dicom_core::Tag,
    name: &str,
    path: &Path,
) -> Result<Option<i64>, VolumeError> {
    match obj
        .element_opt(tag)
        .map_err(|e| err(path, format!("{name}: {e}")))?
    {
        None => Ok(None),
        Some(e) => e
            .to_int::<i64>()
            .map(Some)
            .map_err(|e| err(path, format!("{name} is not an integer: {e}"))),
    }
}

fn text(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<String> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_str().ok())
        .map(|s| s.trim().trim_end_matches('\0').to_string())
}

fn read_slice(path: &Path) -> Result<Slice, VolumeError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    super::dicom_lengths::check(&bytes).map_err(|e| err(path, e))?;
    drop(bytes);
    let obj = OpenFileOptions::new()
        .open_file(path)
        .map_err(|e| err(path, format!("not a readable DICOM file: {e}")))?;
    let need = |v: Option<Vec<f64>>, name: &str, n: usize| -> Result<Vec<f64>, VolumeError> {
        let v = v.ok_or_else(|| err(path, format!("missing {name}: not a slice of a volume")))?;
        if v.len() != n {
            return Err(err(
                path,
                format!("{name} has {} values, {n} expected", v.len()),
            ));
        }
        Ok(v)
    };
    let rows = int(&obj, tags::ROWS, "Rows", path)?.ok_or_else(|| err(path, "missing Rows"))?;
    let columns =
        int(&obj, tags::COLUMNS, "Columns", path)?.ok_or_else(|| err(path, "missing Columns"))?;
    if !(1..=65535).contains(&rows) || !(1..=65535).contains(&columns) {
        return Err(err(
            path,
            format!("{columns} x {rows} pixels is not an image size"),
        ));
    }
    if let Some(f) = int(&obj, tags::NUMBER_OF_FRAMES, "NumberOfFrames", path)? {
        if f != 1 {
            return Err(err(
                path,
                format!("{f} frames: multi-frame (enhanced) DICOM is not supported; export the series as single-frame slices"),
            ));
        }
    }
    if let Some(s) = int(&obj, tags::SAMPLES_PER_PIXEL, "SamplesPerPixel", path)? {
        if s != 1 {
            return Err(err(
                path,
                format!("{s} samples per pixel: only greyscale images form a volume"),
            ));
        }
    }
    let bits = int(&obj, tags::BITS_ALLOCATED, "BitsAllocated", path)?.unwrap_or(16);
    if !matches!(bits, 8 | 16 | 32) {
        return Err(err(
            path,
            format!("BitsAllocated {bits} is not supported (8, 16, 32)"),
        ));
    }
    // The decoded image must be justified by the bytes really there.
    let image_bytes = rows as u64 * columns as u64 * bits as u64 / 8;
    let pixel = obj
        .element(tags::PIXEL_DATA)
        .map_err(|_| err(path, "no PixelData"))?;
    match pixel.value().primitive() {
        Some(p) => {
            let have = p.to_bytes().len() as u64;
            if have < image_bytes {
                return Err(err(path, format!(
                    "PixelData holds {have} bytes, {columns} x {rows} pixels of {bits} bits need {image_bytes}"
                )));
            }
        }
        None => {
            let file_len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
            if image_bytes > file_len.saturating_mul(MAX_EXPANSION) {
                return Err(err(path, format!(
                    "a compressed image of {columns} x {rows} pixels cannot come from {file_len} bytes"
                )));
            }
        }
    }
    let orientation = need(
        floats(
            &obj,
            tags::IMAGE_ORIENTATION_PATIENT,
            "ImageOrientationPatient",
            path,
        )?,
        "ImageOrientationPatient",
        6,
    )?;
    let position = need(
        floats(
            &obj,
            tags::IMAGE_POSITION_PATIENT,
            "ImagePositionPatient",
            path,
        )?,
        "ImagePositionPatient",
        3,
    )?;
    let pixel_spacing = need(
        floats(&obj, tags::PIXEL_SPACING, "PixelSpacing", path)?,
        "PixelSpacing",
        2,
    )?;
    if pixel_spacing.iter().any(|s| *s <= 0.0) {
        return Err(err(
            path,
            format!("PixelSpacing {pixel_spacing:?} must be positive"),
        ));
    }
    let thickness = floats(
        &obj,
        tags::SPACING_BETWEEN_SLICES,
        "SpacingBetweenSlices",
        path,
    )?
    .or(floats(&obj, tags::SLICE_THICKNESS, "SliceThickness", path)?)
    .and_then(|v| v.first().copied())
    .filter(|t| *t > 0.0);
    let values: Vec<f32> = obj
        .decode_pixel_data()
        .and_then(|d| d.to_vec::<f32>())
        .map_err(|e| err(path, format!("cannot decode the pixels: {e}")))?;
    if values.len() != (rows * columns) as usize {
        return Err(err(
            path,
            format!(
                "{} pixels decoded, {columns} x {rows} expected",
                values.len()
            ),
        ));
    }
    Ok(Slice {
        path: path.to_path_buf(),
        series: text(&obj, tags::SERIES_INSTANCE_UID),
        rows: rows as usize,
        columns: columns as usize,
        pixel_spacing: [pixel_spacing[0], pixel_spacing[1]],
        orientation: orientation.try_into().expect("six values were checked"),
        position: position.try_into().expect("three values were checked"),
        thickness,
        ct: text(&obj, tags::MODALITY).is_some_and(|m| m == "CT"),
        values,
    })
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Loads the series in `dir`; with `only`, just the series of that file.
pub(super) fn load(dir: &Path, only: Option<&Path>, window: Window) -> Result<Volume, VolumeError> {
    if let Some(file) = only {
        if !is_dicom(file) {
            return Err(err(file, "not a DICOM file (no DICM preamble at byte 128)"));
        }
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| err(dir, format!("cannot list the DICOM directory: {e}")))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && is_dicom(p))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(err(dir, "no DICOM files (none has the DICM preamble)"));
    }
    let mut slices = Vec::with_capacity(files.len());
    for f in &files {
        slices.push(read_slice(f)?);
    }
    if let Some(file) = only {
        let pick = slices
            .iter()
            .find(|s| s.path.file_name() == file.file_name())
            .ok_or_else(|| err(file, "not a DICOM image of its directory"))?
            .series
            .clone();
        slices.retain(|s| s.series == pick);
    }
    let first = &slices[0];
    for s in &slices[1..] {
        if s.series != first.series {
            return Err(err(&s.path, format!(
                "series {} differs from series {} of {}: the directory holds several series (name one of its files to pick that series)",
                s.series.as_deref().unwrap_or("(none)"),
                first.series.as_deref().unwrap_or("(none)"),
                first.path.display()
            )));
        }
        let same_orientation = s
            .orientation
            .iter()
            .zip(&first.orientation)
            .all(|(a, b)| (a - b).abs() < 1e-4);
        let same_spacing = s
            .pixel_spacing
            .iter()
            .zip(&first.pixel_spacing)
            .all(|(a, b)| (a - b).abs() <= 1e-4 * b.abs().max(1.0));
        if (s.rows, s.columns) != (first.rows, first.columns) || !same_orientation || !same_spacing
        {
            return Err(err(&s.path, format!(
                "{} x {} pixels of {:?} mm, orientation {:?}: not the geometry of {} ({} x {}, {:?} mm, {:?})",
                s.columns, s.rows, s.pixel_spacing, s.orientation,
                first.path.display(), first.columns, first.rows, first.pixel_spacing, first.orientation
            )));
        }
    }
    let o = first.orientation;
    let (columns, rows, pixel_spacing) = (first.columns, first.rows, first.pixel_spacing);
    let row_dir = [o[0], o[1], o[2]];
    let col_dir = [o[3], o[4], o[5]];
    let normal = cross(row_dir, col_dir);
    let n_len = dot(normal, normal).sqrt();
    if !(0.99..=1.01).contains(&n_len) {
        return Err(err(
            &first.path,
            format!("ImageOrientationPatient {o:?} is not two perpendicular unit vectors"),
        ));
    }
    let normal = normal.map(|c| c / n_len);
    slices.sort_by(|a, b| dot(a.position, normal).total_cmp(&dot(b.position, normal)));
    let slice_spacing = if slices.len() == 1 {
        slices[0].thickness.unwrap_or(1.0)
    } else {
        let at = |s: &Slice| dot(s.position, normal);
        let gaps: Vec<f64> = slices.windows(2).map(|w| at(&w[1]) - at(&w[0])).collect();
        let mean = (at(&slices[slices.len() - 1]) - at(&slices[0])) / gaps.len() as f64;
        // The series' spacing is its median gap; a missing slice stands out against it.
        let mut sorted = gaps.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        for (k, g) in gaps.iter().enumerate() {
            if *g < 1e-4 {
                return Err(err(&slices[k + 1].path, format!(
                    "at the same position as {} ({:?}): the directory repeats a slice or mixes series",
                    slices[k].path.display(),
                    slices[k].position
                )));
            }
            if (g - median).abs() > (SPACING_TOLERANCE * median).max(0.01) {
                return Err(err(&slices[k + 1].path, format!(
                    "uneven slice spacing: {g:.4} mm from {}, {median:.4} mm between the other slices (a missing slice?)",
                    slices[k].path.display()
                )));
            }
        }
        // Each slice must lie on the normal through the first (no gantry tilt).
        for s in &slices[1..] {
            let d = [0, 1, 2].map(|c| s.position[c] - slices[0].position[c]);
            let along = dot(d, normal);
            let off = (dot(d, d) - along * along).max(0.0).sqrt();
            if off > 0.01 * along.abs().max(1.0) {
                return Err(err(&s.path, format!(
                    "the slice is shifted {off:.3} mm off the stack's normal (gantry tilt): resample the series first"
                )));
            }
        }
        mean
    };
    let dims = [columns, rows, slices.len()];
    let spacing = [
        pixel_spacing[1] as f32,
        pixel_spacing[0] as f32,
        slice_spacing as f32,
    ];
    super::check_shape(dims, spacing).map_err(|e| err(dir, e.to_string()))?;
    let placement = Placement::from_lps([row_dir, col_dir, normal], slices[0].position);
    let units = slices[0].ct.then(|| "HU".to_string());
    let values: Vec<f32> = slices
        .iter()
        .flat_map(|s| s.values.iter().copied())
        .collect();
    drop(slices);
    let source = only.unwrap_or(dir).display().to_string();
    let (data, range) = normalise(&values, 1.0, 0.0, window, &source)?;
    Volume::placed(dims, spacing, data, range, source, &placement, units)
}
