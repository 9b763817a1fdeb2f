//! A DICOM series from a directory, through the dicom-rs crates: `dicom-object` parses each
//! file, `dicom-pixeldata` decodes its pixels (native, RLE, JPEG), and each slice's rescale
//! slope and intercept are applied, so CT values arrive in Hounsfield units. A file is one
//! slice, or an enhanced multi-frame image whose frames are slices placed by their functional
//! groups (per frame, then shared). The slices are sorted along the normal of
//! ImageOrientationPatient by ImagePositionPatient; several series (listed), other image
//! geometries, repeated positions, uneven spacing or a tilted stack are errors naming the file.

use std::path::{Path, PathBuf};

use dicom_dictionary_std::tags;
use dicom_object::file::ReadPreamble;
use dicom_object::mem::InMemElement;
use dicom_object::{InMemDicomObject, OpenFileOptions, Tag};
use dicom_pixeldata::{ConvertOptions, ModalityLutOption, PixelDecoder};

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
    /// The frame of a multi-frame file.
    frame: Option<usize>,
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

/// An error about one slice: its file, and its frame in a multi-frame file.
fn slice_err(s: &Slice, m: impl Into<String>) -> VolumeError {
    match s.frame {
        Some(f) => err(&s.path, format!("frame {}: {}", f + 1, m.into())),
        None => err(&s.path, m),
    }
}

/// Whether a file carries the DICOM preamble and magic (`DICM` at byte 128).
fn is_dicom(path: &Path) -> bool {
    let mut magic = [0u8; 132];
    std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut magic))
        .is_ok()
        && &magic[128..] == b"DICM"
}

/// Where one frame's attributes are looked up: in an enhanced multi-frame file its per-frame
/// functional groups, then the shared ones; always, last, the data set itself (single-frame
/// files keep everything there).
struct Attributes<'a> {
    path: &'a Path,
    /// The frame, in a multi-frame file (for messages).
    frame: Option<usize>,
    groups: Vec<&'a InMemDicomObject>,
    top: &'a InMemDicomObject,
}

impl Attributes<'_> {
    fn err(&self, m: impl Into<String>) -> VolumeError {
        match self.frame {
            Some(f) => err(self.path, format!("frame {}: {}", f + 1, m.into())),
            None => err(self.path, m),
        }
    }

    /// `tag` from the first item of functional group `seq` (per frame, then shared), else
    /// from the data set.
    fn element(&self, seq: Option<Tag>, tag: Tag) -> Option<&InMemElement> {
        if let Some(seq) = seq {
            for g in &self.groups {
                let item = g
                    .element_opt(seq)
                    .ok()
                    .flatten()
                    .and_then(|e| e.items())
                    .and_then(|items| items.first());
                if let Some(e) = item.and_then(|i| i.element_opt(tag).ok().flatten()) {
                    return Some(e);
                }
            }
        }
        self.top.element_opt(tag).ok().flatten()
    }

    fn floats(
        &self,
        seq: Option<Tag>,
        tag: Tag,
        name: &str,
    ) -> Result<Option<Vec<f64>>, VolumeError> {
        match self.element(seq, tag) {
            None => Ok(None),
            Some(e) => {
                let v = e
                    .to_multi_float64()
                    .map_err(|e| self.err(format!("{name} is not a list of numbers: {e}")))?;
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(self.err(format!("{name} {v:?} is not finite")));
                }
                Ok(Some(v))
            }
        }
    }

    fn need(
        &self,
        seq: Option<Tag>,
        tag: Tag,
        name: &str,
        n: usize,
    ) -> Result<Vec<f64>, VolumeError> {
        let v = self
            .floats(seq, tag, name)?
            .ok_or_else(|| self.err(format!("missing {name}: not a slice of a volume")))?;
        if v.len() != n {
            return Err(self.err(format!("{name} has {} values, {n} expected", v.len())));
        }
        Ok(v)
    }
}

fn int(
    obj: &InMemDicomObject,
    tag: Tag,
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

fn text(obj: &InMemDicomObject, tag: Tag) -> Option<String> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_str().ok())
        .map(|s| s.trim().trim_end_matches('\0').to_string())
}

/// The slices of one file: one for a single-frame image, one per frame of an enhanced
/// multi-frame one (each placed by its own functional groups).
fn read_file(path: &Path) -> Result<Vec<Slice>, VolumeError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    super::dicom_lengths::check(&bytes).map_err(|e| err(path, e))?;
    // Parsed from the bytes just checked: the file is read once.
    let obj = OpenFileOptions::new()
        .read_preamble(ReadPreamble::Always)
        .from_reader(bytes.as_slice())
        .map_err(|e| err(path, format!("not a readable DICOM file: {e}")))?;
    drop(bytes);
    let rows = int(&obj, tags::ROWS, "Rows", path)?.ok_or_else(|| err(path, "missing Rows"))?;
    let columns =
        int(&obj, tags::COLUMNS, "Columns", path)?.ok_or_else(|| err(path, "missing Columns"))?;
    if !(1..=65535).contains(&rows) || !(1..=65535).contains(&columns) {
        return Err(err(
            path,
            format!("{columns} x {rows} pixels is not an image size"),
        ));
    }
    let frames = int(&obj, tags::NUMBER_OF_FRAMES, "NumberOfFrames", path)?.unwrap_or(1);
    if !(1..=65535).contains(&frames) {
        return Err(err(
            path,
            format!("NumberOfFrames {frames} must be 1..65535"),
        ));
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
    // The decoded images must be justified by the bytes really there.
    let frame_px = (rows * columns) as usize;
    let image_bytes = frames as u64 * frame_px as u64 * bits as u64 / 8;
    let pixel = obj
        .element(tags::PIXEL_DATA)
        .map_err(|_| err(path, "no PixelData"))?;
    match pixel.value().primitive() {
        Some(p) => {
            let have = p.to_bytes().len() as u64;
            if have < image_bytes {
                return Err(err(path, format!(
                    "PixelData holds {have} bytes, {frames} frame(s) of {columns} x {rows} pixels of {bits} bits need {image_bytes}"
                )));
            }
        }
        None => {
            let file_len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
            if image_bytes > file_len.saturating_mul(MAX_EXPANSION) {
                return Err(err(path, format!(
                    "compressed images of {frames} x {columns} x {rows} pixels cannot come from {file_len} bytes"
                )));
            }
        }
    }
    // The stored values; the rescale of each frame is applied below, from its own groups.
    let stored: Vec<f32> = obj
        .decode_pixel_data()
        .and_then(|d| {
            d.to_vec_with_options::<f32>(
                &ConvertOptions::new().with_modality_lut(ModalityLutOption::None),
            )
        })
        .map_err(|e| err(path, format!("cannot decode the pixels: {e}")))?;
    if stored.len() != frames as usize * frame_px {
        return Err(err(
            path,
            format!(
                "{} pixels decoded, {frames} frame(s) of {columns} x {rows} expected",
                stored.len()
            ),
        ));
    }
    let items = |tag| {
        obj.element_opt(tag)
            .ok()
            .flatten()
            .and_then(|e| e.items())
            .unwrap_or(&[])
    };
    let shared = items(tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE);
    let per_frame = items(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE);
    if frames > 1 && per_frame.len() != frames as usize {
        return Err(err(
            path,
            format!(
            "{frames} frames but {} per-frame functional groups: not an enhanced multi-frame image",
            per_frame.len()
        ),
        ));
    }
    let series = text(&obj, tags::SERIES_INSTANCE_UID);
    let ct = text(&obj, tags::MODALITY).is_some_and(|m| m == "CT");
    let mut out = Vec::with_capacity(frames as usize);
    for (f, values) in stored.chunks_exact(frame_px).enumerate() {
        let a = Attributes {
            path,
            frame: (frames > 1).then_some(f),
            groups: per_frame.get(f).into_iter().chain(shared.first()).collect(),
            top: &obj,
        };
        let orientation = a.need(
            Some(tags::PLANE_ORIENTATION_SEQUENCE),
            tags::IMAGE_ORIENTATION_PATIENT,
            "ImageOrientationPatient",
            6,
        )?;
        let position = a.need(
            Some(tags::PLANE_POSITION_SEQUENCE),
            tags::IMAGE_POSITION_PATIENT,
            "ImagePositionPatient",
            3,
        )?;
        let measures = Some(tags::PIXEL_MEASURES_SEQUENCE);
        let pixel_spacing = a.need(measures, tags::PIXEL_SPACING, "PixelSpacing", 2)?;
        if pixel_spacing.iter().any(|s| *s <= 0.0) {
            return Err(a.err(format!("PixelSpacing {pixel_spacing:?} must be positive")));
        }
        let thickness = a
            .floats(
                measures,
                tags::SPACING_BETWEEN_SLICES,
                "SpacingBetweenSlices",
            )?
            .or(a.floats(measures, tags::SLICE_THICKNESS, "SliceThickness")?)
            .and_then(|v| v.first().copied())
            .filter(|t| *t > 0.0);
        let transform = Some(tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE);
        let slope = a
            .floats(transform, tags::RESCALE_SLOPE, "RescaleSlope")?
            .and_then(|v| v.first().copied())
            .unwrap_or(1.0);
        let intercept = a
            .floats(transform, tags::RESCALE_INTERCEPT, "RescaleIntercept")?
            .and_then(|v| v.first().copied())
            .unwrap_or(0.0);
        out.push(Slice {
            path: path.to_path_buf(),
            frame: a.frame,
            series: series.clone(),
            rows: rows as usize,
            columns: columns as usize,
            pixel_spacing: [pixel_spacing[0], pixel_spacing[1]],
            orientation: orientation.try_into().expect("six values were checked"),
            position: position.try_into().expect("three values were checked"),
            thickness,
            ct,
            values: values
                .iter()
                .map(|&v| (f64::from(v) * slope + intercept) as f32)
                .collect(),
        });
    }
    Ok(out)
}

/// The error for a directory of several series: each with its slice count and a file of it.
fn several_series(slices: &[Slice]) -> String {
    let mut series: Vec<(Option<&str>, usize, &Path)> = Vec::new();
    for s in slices {
        match series.iter_mut().find(|e| e.0 == s.series.as_deref()) {
            Some(e) => e.1 += 1,
            None => series.push((s.series.as_deref(), 1, &s.path)),
        }
    }
    let list: Vec<String> = series
        .iter()
        .map(|(uid, n, path)| {
            format!(
                "{} ({n} slices, e.g. {})",
                uid.unwrap_or("(no SeriesInstanceUID)"),
                path.file_name().unwrap_or_default().to_string_lossy()
            )
        })
        .collect();
    format!(
        "the directory holds {} series: {}; name one of a series' files to load that series",
        series.len(),
        list.join(", ")
    )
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
        slices.extend(read_file(f)?);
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
    if slices.iter().any(|s| s.series != first.series) {
        return Err(err(dir, several_series(&slices)));
    }
    for s in &slices[1..] {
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
            return Err(slice_err(s, format!(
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
                return Err(slice_err(&slices[k + 1], format!(
                    "at the same position as {} ({:?}): the directory repeats a slice or mixes series",
                    slices[k].path.display(),
                    slices[k].position
                )));
            }
            if (g - median).abs() > (SPACING_TOLERANCE * median).max(0.01) {
                return Err(slice_err(&slices[k + 1], format!(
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
                return Err(slice_err(s, format!(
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
