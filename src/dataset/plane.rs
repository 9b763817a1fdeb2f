//! Inspection clipping planes (the paper's plausible inspection planes, several light fields to a
//! plane) and the check that a plane leaves something to inspect.

use crate::render::TransferFunction;
use crate::rng::SplitMix64;
use crate::volume::Volume;

/// The least share of the volume's visible voxels a plane must keep. Offsets within the inner
/// 60% of the bounding box along an oblique normal can leave only a corner of air: 3 of the
/// 250 planes of the MNI data sets kept nothing, 12 all-black light fields.
pub const MIN_KEPT: f64 = 0.05;
/// Draws of a plane group before it falls back to the whole volume.
const MAX_DRAWS: usize = 16;

/// What the transfer function shows of a volume: the voxels it gives non-zero opacity, every
/// second one along each axis, in mm from the volume's centre (the clipping planes' frame).
pub struct Content {
    extent: [f32; 3],
    points: Vec<[f32; 3]>,
}

impl Content {
    pub fn of(volume: &Volume, tf: &TransferFunction) -> Self {
        let [nx, ny, nz] = volume.dims;
        let c = volume.dims.map(|d| (d as f32 - 1.0) * 0.5);
        let mut points = Vec::new();
        for z in (0..nz).step_by(2) {
            for y in (0..ny).step_by(2) {
                for x in (0..nx).step_by(2) {
                    let v = f32::from(volume.at(x, y, z)) / 65535.0;
                    if tf.eval(v)[3] > 0.0 {
                        let p = [x, y, z].map(|i| i as f32);
                        points.push([0, 1, 2].map(|a| (p[a] - c[a]) * volume.spacing[a]));
                    }
                }
            }
        }
        Content {
            extent: volume.extent_mm(),
            points,
        }
    }

    /// The share of visible voxels with normal . p <= offset (1 for a volume showing nothing:
    /// no plane makes it emptier).
    pub fn kept_fraction(&self, normal: [f32; 3], offset: f32) -> f64 {
        if self.points.is_empty() {
            return 1.0;
        }
        let kept = self
            .points
            .iter()
            .filter(|p| normal[0] * p[0] + normal[1] * p[1] + normal[2] * p[2] <= offset)
            .count();
        kept as f64 / self.points.len() as f64
    }
}

/// One draw of a plane: along a main axis (either side) or an oblique direction, at an offset
/// within the inner 60% of the volume's extent along the normal.
fn draw(d: &mut SplitMix64, extent: [f32; 3]) -> ([f32; 3], f32) {
    let normal = match d.next_u64() % 4 {
        3 => {
            let v = [
                d.uniform(-1.0, 1.0),
                d.uniform(-1.0, 1.0),
                d.uniform(-1.0, 1.0),
            ];
            let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-3);
            v.map(|c| c / len)
        }
        axis => {
            let mut n = [0.0; 3];
            n[axis as usize] = if d.next_u64() % 2 == 0 { 1.0 } else { -1.0 };
            n
        }
    };
    let half: f32 = (0..3).map(|a| (normal[a] * extent[a] * 0.5).abs()).sum();
    (normal, d.uniform(-0.6, 0.6) * half)
}

/// The inspection plane of plane group `g`: one in five groups sees the whole volume; the
/// others take the first draw that keeps at least MIN_KEPT of what the volume shows (a group
/// whose first draw does keeps the plane it had before this check existed).
pub fn inspection_plane(seed: u64, g: usize, content: &Content) -> Option<([f32; 3], f32)> {
    let mut d = SplitMix64::stream(seed, 1_000_000 + g as u64);
    if d.next_u64() % 5 == 0 {
        return None;
    }
    (0..MAX_DRAWS)
        .map(|_| draw(&mut d, content.extent))
        .find(|&(n, offset)| content.kept_fraction(n, offset) >= MIN_KEPT)
}
