//! The patient frame: every reader hands its voxels over with the direction of each index axis
//! in RAS millimetres (x towards the patient's right, y anterior, z superior), and the volume is
//! re-indexed so that its x, y and z run along R, A and S. The renderer's world frame is then the
//! same for a NIfTI, NRRD, MetaImage or DICOM copy of one scan.

use super::VolumeError;

/// Where a volume's voxel grid lies, as a reader found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Column j: the RAS unit direction of index axis j.
    pub directions: [[f64; 3]; 3],
    /// RAS position (mm) of the centre of voxel (0, 0, 0).
    pub origin: [f64; 3],
    /// Whether the file named an anatomical frame at all (a bare raw grid does not).
    pub anatomical: bool,
}

impl Placement {
    /// Index axes along R, A, S, voxel 0 at the origin: what a file without orientation means.
    pub fn identity() -> Self {
        Placement {
            directions: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            origin: [0.0; 3],
            anatomical: false,
        }
    }

    /// From directions and origin given in LPS (DICOM's and ITK's patient frame).
    pub fn from_lps(directions: [[f64; 3]; 3], origin: [f64; 3]) -> Self {
        let ras = |v: [f64; 3]| [-v[0], -v[1], v[2]];
        Placement {
            directions: directions.map(ras),
            origin: ras(origin),
            anatomical: true,
        }
    }

    /// Normalises each direction; a zero, non-finite or degenerate set is an error.
    pub fn checked(mut self) -> Result<Self, String> {
        for (j, d) in self.directions.iter_mut().enumerate() {
            let n = d.iter().map(|c| c * c).sum::<f64>().sqrt();
            if !n.is_finite() || n < 1e-9 {
                return Err(format!(
                    "the direction of axis {j} {d:?} is not a usable vector"
                ));
            }
            d.iter_mut().for_each(|c| *c /= n);
        }
        if self.origin.iter().any(|c| !c.is_finite()) {
            return Err(format!("origin {:?} is not finite", self.origin));
        }
        let [a, b, c] = self.directions;
        let det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0]);
        if det.abs() < 1e-3 {
            return Err(format!(
                "the axis directions {:?} are (nearly) coplanar",
                self.directions
            ));
        }
        Ok(self)
    }
}

/// How a loaded volume sits in the patient frame after re-indexing to RAS.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Frame {
    /// What the file's index axes pointed to, as three letters (`LPS`: x to the left, y
    /// posterior, z superior), or `none` for a file without an anatomical frame.
    pub file_axes: String,
    /// RAS position (mm) of the centre of voxel (0, 0, 0) of the re-indexed volume.
    pub origin_ras_mm: [f64; 3],
    /// The largest angle (degrees) between a file axis and the RAS axis it was put on: an
    /// oblique scan is shown along its nearest RAS axes, not resampled.
    pub oblique_deg: f64,
}

impl Frame {
    /// The frame of a volume that was made in RAS (phantoms, functions).
    pub fn native() -> Self {
        Frame {
            file_axes: "RAS".into(),
            origin_ras_mm: [0.0; 3],
            oblique_deg: 0.0,
        }
    }
}

/// The re-indexing from file axes to RAS axes: RAS axis a takes file axis `axis[a]`, reversed
/// where `flip[a]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reindex {
    pub axis: [usize; 3],
    pub flip: [bool; 3],
}

impl Reindex {
    /// Each file axis goes to the RAS axis it points along most (largest |cosine|, taken
    /// greedily so that the three stay a permutation).
    pub fn of(p: &Placement) -> Self {
        let mut axis = [usize::MAX; 3];
        let mut used = [false; 3];
        for _ in 0..3 {
            let mut best = (0.0f64, 0, 0);
            for (j, d) in p.directions.iter().enumerate() {
                if used[j] {
                    continue;
                }
                for a in 0..3 {
                    if axis[a] == usize::MAX && d[a].abs() >= best.0 {
                        best = (d[a].abs(), a, j);
                    }
                }
            }
            axis[best.1] = best.2;
            used[best.2] = true;
        }
        let flip = [0, 1, 2].map(|a| p.directions[axis[a]][a] < 0.0);
        Reindex { axis, flip }
    }

    /// The file's axes as letters (R/L, A/P, S/I per file axis).
    pub fn file_axes(&self) -> String {
        let mut letters = ['?'; 3];
        for a in 0..3 {
            let pos = ['R', 'A', 'S'][a];
            let neg = ['L', 'P', 'I'][a];
            letters[self.axis[a]] = if self.flip[a] { neg } else { pos };
        }
        letters.iter().collect()
    }

    /// The largest angle between a file axis and its RAS axis, in degrees.
    pub fn oblique_deg(&self, p: &Placement) -> f64 {
        (0..3)
            .map(|a| {
                p.directions[self.axis[a]][a]
                    .abs()
                    .min(1.0)
                    .acos()
                    .to_degrees()
            })
            .fold(0.0, f64::max)
    }
}

/// A voxel grid re-indexed into RAS.
pub struct Reindexed<T> {
    pub dims: [usize; 3],
    pub spacing: [f32; 3],
    pub data: Vec<T>,
    pub frame: Frame,
}

/// Re-indexes voxels (x fastest) of `dims` so that x, y, z run along R, A, S.
pub fn to_ras<T: Copy + Default + Send + Sync>(
    dims: [usize; 3],
    spacing: [f32; 3],
    data: Vec<T>,
    placement: &Placement,
) -> Result<Reindexed<T>, VolumeError> {
    let p = placement.checked().map_err(VolumeError::Invalid)?;
    let r = Reindex::of(&p);
    let new_dims = [0, 1, 2].map(|a| dims[r.axis[a]]);
    let new_spacing = [0, 1, 2].map(|a| spacing[r.axis[a]]);
    // The new voxel 0 is the old voxel at the far end of every flipped axis.
    let mut first = [0usize; 3];
    for a in 0..3 {
        if r.flip[a] {
            first[r.axis[a]] = dims[r.axis[a]] - 1;
        }
    }
    let origin = [0, 1, 2].map(|c| {
        p.origin[c]
            + (0..3)
                .map(|j| p.directions[j][c] * f64::from(spacing[j]) * first[j] as f64)
                .sum::<f64>()
    });
    let frame = Frame {
        file_axes: if p.anatomical {
            r.file_axes()
        } else {
            "none".into()
        },
        origin_ras_mm: origin,
        oblique_deg: r.oblique_deg(&p),
    };
    let done = |data| Reindexed {
        dims: new_dims,
        spacing: new_spacing,
        data,
        frame,
    };
    if r.axis == [0, 1, 2] && r.flip == [false; 3] {
        return Ok(done(data));
    }
    let old_stride = [1, dims[0], dims[0] * dims[1]];
    // Per RAS axis: where new index 0 starts in the old array and the (signed) step.
    let (mut base, mut step) = (0isize, [0isize; 3]);
    for (a, st) in step.iter_mut().enumerate() {
        let j = r.axis[a];
        let s = old_stride[j] as isize;
        if r.flip[a] {
            base += (dims[j] as isize - 1) * s;
            *st = -s;
        } else {
            *st = s;
        }
    }
    let mut out = vec![T::default(); data.len()];
    let [nx, ny, _] = new_dims;
    crate::parallel::for_each_chunk(&mut out, nx * ny, |z, slab| {
        let zb = base + z as isize * step[2];
        for y in 0..ny {
            let yb = zb + y as isize * step[1];
            for (x, o) in slab[y * nx..(y + 1) * nx].iter_mut().enumerate() {
                *o = data[(yb + x as isize * step[0]) as usize];
            }
        }
    });
    Ok(done(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(dims: [usize; 3]) -> Vec<u32> {
        (0..(dims[0] * dims[1] * dims[2]) as u32).collect()
    }

    #[test]
    fn lps_becomes_ras_by_reversing_x_and_y() {
        let dims = [3, 4, 2];
        let p = Placement::from_lps(
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [10.0, 20.0, 30.0],
        );
        let Reindexed {
            dims: d,
            spacing: s,
            data: v,
            frame: f,
        } = to_ras(dims, [1.0, 2.0, 3.0], grid(dims), &p).unwrap();
        assert_eq!(d, dims);
        assert_eq!(s, [1.0, 2.0, 3.0]);
        assert_eq!(f.file_axes, "LPS");
        // New (0,0,0) is old (2,3,0); its RAS position is (-10 - 2, -20 - 6, 30).
        assert_eq!(v[0], 2 + 3 * 3);
        assert_eq!(f.origin_ras_mm, [-12.0, -26.0, 30.0]);
        assert_eq!(f.oblique_deg, 0.0);
    }

    #[test]
    fn permuted_axes_are_put_back_with_their_spacing() {
        // A coronal stack: file x = R, file y = S, file z = P.
        let dims = [2, 3, 4];
        let p = Placement {
            directions: [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
            origin: [0.0; 3],
            anatomical: true,
        };
        let data = grid(dims);
        let Reindexed {
            dims: d,
            spacing: s,
            data: v,
            frame: f,
        } = to_ras(dims, [1.0, 2.0, 3.0], data.clone(), &p).unwrap();
        assert_eq!(f.file_axes, "RSP");
        assert_eq!(d, [2, 4, 3]);
        assert_eq!(s, [1.0, 3.0, 2.0]);
        // New (x, y, z) = old (x, z_old = 3 - y, y_old = z).
        for z in 0..3 {
            for y in 0..4 {
                for x in 0..2 {
                    let old = data[((3 - y) * 3 + z) * 2 + x];
                    assert_eq!(v[(z * 4 + y) * 2 + x], old);
                }
            }
        }
    }

    #[test]
    fn oblique_axes_snap_and_report_the_angle() {
        let (s, c) = 10f64.to_radians().sin_cos();
        let p = Placement {
            directions: [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]],
            origin: [0.0; 3],
            anatomical: true,
        };
        let f = to_ras([2, 2, 2], [1.0; 3], grid([2, 2, 2]), &p)
            .unwrap()
            .frame;
        assert_eq!(f.file_axes, "RAS");
        assert!((f.oblique_deg - 10.0).abs() < 1e-9, "{}", f.oblique_deg);
    }

    #[test]
    fn degenerate_directions_are_refused() {
        let p = Placement {
            directions: [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            origin: [0.0; 3],
            anatomical: true,
        };
        assert!(to_ras([2, 2, 2], [1.0; 3], grid([2, 2, 2]), &p).is_err());
        let p = Placement {
            directions: [[0.0; 3], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            ..p
        };
        assert!(to_ras([2, 2, 2], [1.0; 3], grid([2, 2, 2]), &p).is_err());
    }
}
