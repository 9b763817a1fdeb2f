//! A volume seen as a stack of slices along one axis.

use serde::Serialize;

use crate::volume::Volume;

/// The axis slices are taken along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "x" => Some(Axis::X),
            "y" => Some(Axis::Y),
            "z" => Some(Axis::Z),
            _ => None,
        }
    }
}

/// 1/65535 as f32: slice values are `u16 * INV_U16_MAX`, one rounded product (the kernels do
/// the same, so no division's rounding is left to the driver).
pub const INV_U16_MAX: f32 = 1.0 / 65535.0;

/// The slices of a volume along an axis, as normalised u16 images. A slice along z is (x, y),
/// along y (x, z), along x (y, z): rows are the second axis.
pub struct SliceStack {
    pub width: usize,
    pub height: usize,
    data: Vec<u16>,
    len: usize,
}

/// Voxel (x, y, z) of pixel (c, r) of slice t along `axis`.
pub fn slice_voxel(axis: Axis, t: usize, c: usize, r: usize) -> (usize, usize, usize) {
    match axis {
        Axis::Z => (c, r, t),
        Axis::Y => (c, t, r),
        Axis::X => (t, c, r),
    }
}

impl SliceStack {
    pub fn new(volume: &Volume, axis: Axis) -> Self {
        let [nx, ny, nz] = volume.dims;
        let (width, height, len) = match axis {
            Axis::Z => (nx, ny, nz),
            Axis::Y => (nx, nz, ny),
            Axis::X => (ny, nz, nx),
        };
        let mut data = vec![0u16; width * height * len];
        for (t, slice) in data.chunks_exact_mut(width * height).enumerate() {
            for r in 0..height {
                for c in 0..width {
                    let (x, y, z) = slice_voxel(axis, t, c, r);
                    slice[r * width + c] = volume.at(x, y, z);
                }
            }
        }
        SliceStack {
            width,
            height,
            data,
            len,
        }
    }

    /// Number of slices.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no slices (never, for a checked volume).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Slice `t`, row-major, normalised u16.
    pub fn slice(&self, t: usize) -> &[u16] {
        let n = self.width * self.height;
        &self.data[t * n..(t + 1) * n]
    }

    /// Slice `t` as values in [0, 1].
    pub fn slice_values(&self, t: usize) -> Vec<f32> {
        self.slice(t)
            .iter()
            .map(|&v| f32::from(v) * INV_U16_MAX)
            .collect()
    }
}

/// `count` contiguous ranges [start, end) covering 0..n, as equal as possible (the first
/// n % count ranges one slice longer).
pub fn subvolume_ranges(n: usize, count: usize) -> Vec<(usize, usize)> {
    let (base, extra) = (n / count, n % count);
    let mut start = 0;
    (0..count)
        .map(|k| {
            let len = base + usize::from(k < extra);
            let r = (start, start + len);
            start += len;
            r
        })
        .collect()
}

/// The 256-bin histogram of a slice over the volume's range: bin = value >> 8.
pub fn slice_histogram(slice: &[u16]) -> [u32; 256] {
    let mut hist = [0u32; 256];
    for &v in slice {
        hist[usize::from(v >> 8)] += 1;
    }
    hist
}

/// Shannon entropy (bits) of a histogram, in f64.
pub fn histogram_entropy(hist: &[u32; 256]) -> f64 {
    let n: f64 = hist.iter().map(|&c| f64::from(c)).sum();
    if n == 0.0 {
        return 0.0;
    }
    hist.iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = f64::from(c) / n;
            -p * p.log2()
        })
        .sum::<f64>()
        .max(0.0)
}

/// Shannon entropy (bits) of a slice's value histogram.
pub fn slice_entropy(slice: &[u16]) -> f64 {
    histogram_entropy(&slice_histogram(slice))
}
