//! One volume written in every format lfsn reads, each with its own axis order and patient
//! frame, so the readers can be checked against each other: NIfTI (LAS by its sform), NRRD
//! (PLS file axes in LPS space), MetaImage (S, R, P file axes) and a DICOM series (axial LPS,
//! stored with a rescale intercept, files in shuffled order). Self-contained: the tests and
//! `examples/write_volumes.rs` both include it.

#![allow(dead_code)]

use std::path::Path;

/// A volume in RAS index order (x fastest): what every reader must give back.
#[derive(Clone)]
pub struct Grid {
    pub dims: [usize; 3],
    pub spacing: [f32; 3],
    /// RAS position (mm) of voxel (0, 0, 0).
    pub origin: [f64; 3],
    pub values: Vec<i16>,
}

impl Grid {
    /// A small asymmetric volume in HU-like values.
    pub fn test() -> Self {
        let dims = [7, 5, 4];
        let mut values = Vec::new();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    values.push(((i * 131 + j * 17 + k * 1009) % 3000) as i16 - 1000);
                }
            }
        }
        Grid {
            dims,
            spacing: [0.8, 1.2, 2.0],
            origin: [10.0, -20.0, 30.0],
            values,
        }
    }

    /// The u8 MNI template (its sform is RAS with 1 mm voxels), read by hand.
    pub fn mni(path: &Path) -> Self {
        let bytes = std::fs::read(path).expect("the MNI volume");
        let mut raw = Vec::new();
        std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&bytes[..]), &mut raw)
            .unwrap();
        let i16_at = |o: usize| i16::from_le_bytes([raw[o], raw[o + 1]]);
        let f32_at = |o: usize| f32::from_le_bytes(raw[o..o + 4].try_into().unwrap());
        let dims = [i16_at(42), i16_at(44), i16_at(46)].map(|d| d as usize);
        let offset = f32_at(108) as usize;
        let n = dims[0] * dims[1] * dims[2];
        Grid {
            dims,
            spacing: [1.0; 3],
            origin: [f32_at(280 + 12), f32_at(296 + 12), f32_at(312 + 12)].map(f64::from),
            values: raw[offset..offset + n]
                .iter()
                .map(|&v| i16::from(v))
                .collect(),
        }
    }

    fn at(&self, p: [usize; 3]) -> i16 {
        self.values[(p[2] * self.dims[1] + p[1]) * self.dims[0] + p[0]]
    }

    /// The values in a file's order: `to_ras` maps a file index to the RAS index.
    fn file_order(
        &self,
        file_dims: [usize; 3],
        to_ras: impl Fn([usize; 3]) -> [usize; 3],
    ) -> Vec<i16> {
        let mut out = Vec::with_capacity(self.values.len());
        for c in 0..file_dims[2] {
            for b in 0..file_dims[1] {
                for a in 0..file_dims[0] {
                    out.push(self.at(to_ras([a, b, c])));
                }
            }
        }
        out
    }

    /// RAS position of RAS voxel `p`.
    fn position(&self, p: [usize; 3]) -> [f64; 3] {
        [0, 1, 2].map(|a| self.origin[a] + f64::from(self.spacing[a]) * p[a] as f64)
    }

    fn bytes(v: &[i16]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    /// NIfTI-1, i16, file x running to the left (LAS), placed by its sform.
    pub fn write_nifti(&self, path: &Path) {
        let [nx, ny, nz] = self.dims;
        let data = self.file_order(self.dims, |[a, b, c]| [nx - 1 - a, b, c]);
        let mut h = vec![0u8; 352];
        h[0..4].copy_from_slice(&348i32.to_le_bytes());
        let dim: [i16; 8] = [3, nx as i16, ny as i16, nz as i16, 1, 1, 1, 1];
        for (i, d) in dim.iter().enumerate() {
            h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
        }
        h[70..72].copy_from_slice(&4i16.to_le_bytes()); // DT_INT16
        h[72..74].copy_from_slice(&16i16.to_le_bytes());
        let pixdim = [
            1.0f32,
            self.spacing[0],
            self.spacing[1],
            self.spacing[2],
            1.0,
            1.0,
            1.0,
            1.0,
        ];
        for (i, p) in pixdim.iter().enumerate() {
            h[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_le_bytes());
        }
        h[108..112].copy_from_slice(&352.0f32.to_le_bytes());
        h[344..348].copy_from_slice(b"n+1\0");
        h.extend_from_slice(&Self::bytes(&data));
        let first = self.position([nx - 1, 0, 0]);
        let s = self.spacing;
        let rows = [
            [-s[0], 0.0, 0.0, first[0] as f32],
            [0.0, s[1], 0.0, first[1] as f32],
            [0.0, 0.0, s[2], first[2] as f32],
        ];
        h[254..256].copy_from_slice(&1i16.to_le_bytes());
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let o = 280 + 16 * r + 4 * c;
                h[o..o + 4].copy_from_slice(&v.to_le_bytes());
            }
        }
        std::fs::write(path, h).unwrap();
    }

    /// NRRD in LPS space; file axes P (RAS y reversed), L (RAS x reversed), S. `encoding` is
    /// raw, gzip or ascii; `detached` writes a .nhdr beside a data file.
    pub fn write_nrrd(&self, path: &Path, encoding: &str, detached: bool) {
        let [nx, ny, nz] = self.dims;
        let file_dims = [ny, nx, nz];
        let data = self.file_order(file_dims, |[a, b, c]| [nx - 1 - b, ny - 1 - a, c]);
        let o = self.position([nx - 1, ny - 1, 0]);
        let s = self.spacing;
        let payload = match encoding {
            "raw" => Self::bytes(&data),
            "gzip" => {
                let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
                std::io::Write::write_all(&mut e, &Self::bytes(&data)).unwrap();
                e.finish().unwrap()
            }
            "ascii" => data
                .iter()
                .map(|v| format!("{v}\n"))
                .collect::<String>()
                .into_bytes(),
            e => panic!("encoding {e}"),
        };
        let mut header = format!(
            "NRRD0004\n# written by a test\ntype: short\ndimension: 3\nspace: left-posterior-superior\nsizes: {} {} {}\nspace directions: (0,{},0) ({},0,0) (0,0,{})\nspace origin: ({},{},{})\nkinds: domain domain domain\nendian: little\nencoding: {encoding}\nSomething:=kept out\n",
            file_dims[0], file_dims[1], file_dims[2], s[1], s[0], s[2], -o[0], -o[1], o[2]
        );
        if detached {
            let name = format!("{}.data", path.file_stem().unwrap().to_str().unwrap());
            header.push_str(&format!("data file: {name}\n"));
            std::fs::write(path.with_file_name(&name), payload).unwrap();
            std::fs::write(path, header).unwrap();
        } else {
            header.push('\n');
            let mut bytes = header.into_bytes();
            bytes.extend_from_slice(&payload);
            std::fs::write(path, bytes).unwrap();
        }
    }

    /// MetaImage; file axes S, R, P (in ITK's LPS frame). `.mha` paths get the data inline,
    /// `.mhd` ones a `.raw` beside; `compressed` deflates it (zlib).
    pub fn write_metaimage(&self, path: &Path, compressed: bool) {
        let [nx, ny, nz] = self.dims;
        let file_dims = [nz, nx, ny];
        let data = self.file_order(file_dims, |[a, b, c]| [b, ny - 1 - c, a]);
        let o = self.position([0, ny - 1, 0]);
        let s = self.spacing;
        let mut payload = Self::bytes(&data);
        if compressed {
            let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
            std::io::Write::write_all(&mut e, &payload).unwrap();
            payload = e.finish().unwrap();
        }
        let inline = path.extension().is_some_and(|e| e == "mha");
        let raw_name = format!("{}.raw", path.file_stem().unwrap().to_str().unwrap());
        let header = format!(
            "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\nCompressedData = {}\n{}TransformMatrix = 0 0 1 -1 0 0 0 1 0\nOffset = {} {} {}\nCenterOfRotation = 0 0 0\nAnatomicalOrientation = SLP\nElementSpacing = {} {} {}\nDimSize = {} {} {}\nElementType = MET_SHORT\nElementDataFile = {}\n",
            if compressed { "True" } else { "False" },
            if compressed { format!("CompressedDataSize = {}\n", payload.len()) } else { String::new() },
            -o[0], -o[1], o[2],
            s[2], s[0], s[1],
            file_dims[0], file_dims[1], file_dims[2],
            if inline { "LOCAL" } else { &raw_name }
        );
        if inline {
            let mut bytes = header.into_bytes();
            bytes.extend_from_slice(&payload);
            std::fs::write(path, bytes).unwrap();
        } else {
            std::fs::write(path.with_file_name(&raw_name), payload).unwrap();
            std::fs::write(path, header).unwrap();
        }
    }

    /// One DICOM file per axial slice (LPS: columns to the left, rows to the posterior),
    /// stored as u16 with a rescale intercept of -1024, in shuffled file-name order.
    pub fn write_dicom(&self, dir: &Path, series: &str) {
        self.write_dicom_as(dir, series, Encoding::Explicit);
    }

    /// `write_dicom` in another encoding.
    pub fn write_dicom_as(&self, dir: &Path, series: &str, encoding: Encoding) {
        std::fs::create_dir_all(dir).unwrap();
        let [nx, ny, nz] = self.dims;
        let offset = if encoding == Encoding::Signed {
            0
        } else {
            1024
        };
        for k in 0..nz {
            let pixels: Vec<u16> = (0..ny)
                .flat_map(|r| (0..nx).map(move |c| (r, c)))
                .map(|(r, c)| (self.at([nx - 1 - c, ny - 1 - r, k]) as i32 + offset) as u16)
                .collect();
            let p = self.position([nx - 1, ny - 1, k]);
            let name = format!("IM{:04}.dcm", (k * 7919) % 10007);
            write_dicom_slice(
                &dir.join(name),
                &DicomSlice {
                    series: series.to_string(),
                    instance: k,
                    rows: ny,
                    columns: nx,
                    pixel_spacing: [self.spacing[1] as f64, self.spacing[0] as f64],
                    orientation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                    position: [-p[0], -p[1], p[2]],
                    pixels,
                    encoding,
                },
            );
        }
    }
}

/// How a DICOM slice is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// Explicit VR little endian, unsigned, rescale intercept -1024.
    Explicit,
    /// Implicit VR little endian (older scanners), otherwise as `Explicit`.
    Implicit,
    /// RLE Lossless (encapsulated pixel data), otherwise as `Explicit`.
    Rle,
    /// Signed pixels (PixelRepresentation 1) holding the values themselves, no intercept.
    Signed,
}

/// What one DICOM slice file holds.
pub struct DicomSlice {
    pub series: String,
    pub instance: usize,
    pub rows: usize,
    pub columns: usize,
    pub pixel_spacing: [f64; 2],
    pub orientation: [f64; 6],
    pub position: [f64; 3],
    pub pixels: Vec<u16>,
    pub encoding: Encoding,
}

/// RLE Lossless of 16-bit pixels: a 64-byte header, then the high bytes and the low bytes as
/// PackBits segments of literal runs (each padded to an even length).
fn rle(pixels: &[u16]) -> Vec<u8> {
    let segment = |bytes: Vec<u8>| {
        let mut out = Vec::new();
        for run in bytes.chunks(128) {
            out.push((run.len() - 1) as u8);
            out.extend_from_slice(run);
        }
        if out.len() % 2 == 1 {
            out.push(0x80); // a no-op control byte
        }
        out
    };
    let high = segment(pixels.iter().map(|p| (p >> 8) as u8).collect());
    let low = segment(pixels.iter().map(|p| *p as u8).collect());
    let mut header = vec![0u8; 64];
    header[0..4].copy_from_slice(&2u32.to_le_bytes());
    header[4..8].copy_from_slice(&64u32.to_le_bytes());
    header[8..12].copy_from_slice(&(64 + high.len() as u32).to_le_bytes());
    header.extend(high);
    header.extend(low);
    header
}

fn ds(v: &[f64]) -> dicom_core::PrimitiveValue {
    dicom_core::PrimitiveValue::Strs(v.iter().map(|x| format!("{x}")).collect())
}

/// A CT slice in explicit VR little endian, through dicom-object.
pub fn write_dicom_slice(path: &Path, s: &DicomSlice) {
    use dicom_core::{DataElement, PrimitiveValue, VR};
    use dicom_dictionary_std::{tags, uids};
    let uid = format!("{}.{}", s.series, s.instance + 1);
    let e = |tag, vr, v: PrimitiveValue| DataElement::new(tag, vr, v);
    let signed = s.encoding == Encoding::Signed;
    let pixel_data = match s.encoding {
        Encoding::Rle => DataElement::new(
            tags::PIXEL_DATA,
            VR::OB,
            dicom_core::value::PixelFragmentSequence::new_fragments(vec![rle(&s.pixels)]),
        ),
        _ => e(
            tags::PIXEL_DATA,
            VR::OW,
            PrimitiveValue::U16(s.pixels.iter().copied().collect()),
        ),
    };
    let syntax = match s.encoding {
        Encoding::Implicit => uids::IMPLICIT_VR_LITTLE_ENDIAN,
        Encoding::Rle => uids::RLE_LOSSLESS,
        _ => uids::EXPLICIT_VR_LITTLE_ENDIAN,
    };
    let obj = dicom_object::InMemDicomObject::from_element_iter(
        [
            e(tags::SOP_CLASS_UID, VR::UI, uids::CT_IMAGE_STORAGE.into()),
            e(tags::SOP_INSTANCE_UID, VR::UI, uid.as_str().into()),
            e(tags::MODALITY, VR::CS, "CT".into()),
            e(tags::SERIES_INSTANCE_UID, VR::UI, s.series.as_str().into()),
            e(
                tags::INSTANCE_NUMBER,
                VR::IS,
                format!("{}", s.instance + 1).as_str().into(),
            ),
            e(tags::IMAGE_POSITION_PATIENT, VR::DS, ds(&s.position)),
            e(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, ds(&s.orientation)),
            e(tags::PIXEL_SPACING, VR::DS, ds(&s.pixel_spacing)),
            e(
                tags::RESCALE_INTERCEPT,
                VR::DS,
                ds(&[if signed { 0.0 } else { -1024.0 }]),
            ),
            e(tags::RESCALE_SLOPE, VR::DS, ds(&[1.0])),
            pixel_data,
        ]
        .into_iter()
        .chain(pixel_module(s.rows, s.columns, 16, signed)),
    );
    obj.with_meta(dicom_object::FileMetaTableBuilder::new().transfer_syntax(syntax))
        .unwrap()
        .write_to_file(path)
        .unwrap();
}

impl Grid {
    /// One enhanced multi-frame CT file: a frame per axial slice, in reverse order, each placed
    /// by its per-frame PlanePositionSequence; orientation, pixel measures and the rescale
    /// (intercept -1024) in the shared functional groups.
    pub fn write_dicom_multiframe(&self, path: &Path) {
        use dicom_core::value::DataSetSequence;
        use dicom_core::{DataElement, PrimitiveValue, VR};
        use dicom_dictionary_std::{tags, uids};
        use dicom_object::InMemDicomObject;
        let [nx, ny, nz] = self.dims;
        let order: Vec<usize> = (0..nz).rev().collect();
        let mut pixels = Vec::with_capacity(nx * ny * nz);
        for &k in &order {
            for r in 0..ny {
                for c in 0..nx {
                    pixels.push((self.at([nx - 1 - c, ny - 1 - r, k]) as i32 + 1024) as u16);
                }
            }
        }
        let item = |elements: Vec<DataElement<InMemDicomObject>>| {
            InMemDicomObject::from_element_iter(elements)
        };
        let seq = |tag, items: Vec<InMemDicomObject>| {
            DataElement::new(tag, VR::SQ, DataSetSequence::from(items))
        };
        let e = |tag, vr, v: PrimitiveValue| DataElement::new(tag, vr, v);
        let shared = item(vec![
            seq(
                tags::PIXEL_MEASURES_SEQUENCE,
                vec![item(vec![
                    e(
                        tags::PIXEL_SPACING,
                        VR::DS,
                        ds(&[self.spacing[1] as f64, self.spacing[0] as f64]),
                    ),
                    e(tags::SLICE_THICKNESS, VR::DS, ds(&[self.spacing[2] as f64])),
                ])],
            ),
            seq(
                tags::PLANE_ORIENTATION_SEQUENCE,
                vec![item(vec![e(
                    tags::IMAGE_ORIENTATION_PATIENT,
                    VR::DS,
                    ds(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
                )])],
            ),
            seq(
                tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE,
                vec![item(vec![
                    e(tags::RESCALE_INTERCEPT, VR::DS, ds(&[-1024.0])),
                    e(tags::RESCALE_SLOPE, VR::DS, ds(&[1.0])),
                ])],
            ),
        ]);
        let per_frame: Vec<InMemDicomObject> = order
            .iter()
            .map(|&k| {
                let p = self.position([nx - 1, ny - 1, k]);
                item(vec![seq(
                    tags::PLANE_POSITION_SEQUENCE,
                    vec![item(vec![e(
                        tags::IMAGE_POSITION_PATIENT,
                        VR::DS,
                        ds(&[-p[0], -p[1], p[2]]),
                    )])],
                )])
            })
            .collect();
        let obj = InMemDicomObject::from_element_iter(
            [
                e(
                    tags::SOP_CLASS_UID,
                    VR::UI,
                    uids::ENHANCED_CT_IMAGE_STORAGE.into(),
                ),
                e(
                    tags::SOP_INSTANCE_UID,
                    VR::UI,
                    "1.2.826.0.1.3680043.2.1125.9.1".into(),
                ),
                e(tags::MODALITY, VR::CS, "CT".into()),
                e(
                    tags::SERIES_INSTANCE_UID,
                    VR::UI,
                    "1.2.826.0.1.3680043.2.1125.9".into(),
                ),
                e(
                    tags::NUMBER_OF_FRAMES,
                    VR::IS,
                    format!("{nz}").as_str().into(),
                ),
                seq(tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE, vec![shared]),
                seq(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE, per_frame),
                e(
                    tags::PIXEL_DATA,
                    VR::OW,
                    PrimitiveValue::U16(pixels.into_iter().collect()),
                ),
            ]
            .into_iter()
            .chain(pixel_module(ny, nx, 16, false)),
        );
        obj.with_meta(
            dicom_object::FileMetaTableBuilder::new()
                .transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN),
        )
        .unwrap()
        .write_to_file(path)
        .unwrap();
    }
}

/// The image pixel attributes of a greyscale image of `rows` x `columns` samples of `bits`.
pub fn pixel_module(
    rows: usize,
    columns: usize,
    bits: u16,
    signed: bool,
) -> Vec<dicom_object::mem::InMemElement> {
    use dicom_core::{DataElement, PrimitiveValue, VR};
    use dicom_dictionary_std::tags;
    let us = |tag, v: u16| DataElement::new(tag, VR::US, PrimitiveValue::from(v));
    vec![
        us(tags::SAMPLES_PER_PIXEL, 1),
        DataElement::new(
            tags::PHOTOMETRIC_INTERPRETATION,
            VR::CS,
            PrimitiveValue::from("MONOCHROME2"),
        ),
        us(tags::ROWS, rows as u16),
        us(tags::COLUMNS, columns as u16),
        us(tags::BITS_ALLOCATED, bits),
        us(tags::BITS_STORED, bits),
        us(tags::HIGH_BIT, bits - 1),
        us(tags::PIXEL_REPRESENTATION, u16::from(signed)),
    ]
}
