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

/// The slices of a volume along an axis, as f32 images of its normalised values (v / 65535).
/// A slice along z is (x, y), along y (x, z), along x (y, z): rows are the second axis.
pub struct SliceStack {
    pub width: usize,
    pub height: usize,
    data: Vec<f32>,
    len: usize,
}

impl SliceStack {
    pub fn new(volume: &Volume, axis: Axis) -> Self {
        let [nx, ny, nz] = volume.dims;
        let (width, height, len) = match axis {
            Axis::Z => (nx, ny, nz),
            Axis::Y => (nx, nz, ny),
            Axis::X => (ny, nz, nx),
        };
        let mut data = vec![0.0f32; width * height * len];
        for (t, slice) in data.chunks_exact_mut(width * height).enumerate() {
            for r in 0..height {
                for c in 0..width {
                    let (x, y, z) = match axis {
                        Axis::Z => (c, r, t),
                        Axis::Y => (c, t, r),
                        Axis::X => (t, c, r),
                    };
                    slice[r * width + c] = f32::from(volume.at(x, y, z)) / 65535.0;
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

    /// Slice `t`, row-major.
    pub fn slice(&self, t: usize) -> &[f32] {
        let n = self.width * self.height;
        &self.data[t * n..(t + 1) * n]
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

/// Shannon entropy (bits) of a slice's value histogram: 256 bins over the volume's range [0, 1].
pub fn slice_entropy(slice: &[f32]) -> f64 {
    let mut hist = [0u64; 256];
    for &v in slice {
        hist[((v * 256.0) as usize).min(255)] += 1;
    }
    let n = slice.len() as f64;
    hist.iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = c as f64 / n;
            -p * p.log2()
        })
        .sum::<f64>()
        .max(0.0)
}
