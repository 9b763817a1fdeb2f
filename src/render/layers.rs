//! Depth layers of layered rendering: slabs bounded by planes parallel to the rig's image plane,
//! from the nearest to the farthest corner of the box of non-empty macro cells, spaced evenly in
//! inverse depth so that every slab has the same parallax between two views.
//!
//! Depth is measured along the rig's forward axis from the plane the cameras lie on, so it is the
//! same for every camera of the rig.

use serde::Serialize;

use super::march::VolumeShape;
use super::rig::Rig;
use super::RenderError;
use crate::volume::CELL_SIZE;

/// Most layers one render may ask for.
pub const MAX_LAYERS: u32 = 128;

/// How early termination works in a layered render.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LayerTermination {
    /// A slab stops when its own alpha reaches the threshold; the march goes on in the next slab,
    /// so every slab is complete whatever lies in front of it (what other views may see).
    PerLayer,
    /// The ray stops, as a plain one does, when the slabs so far reach the threshold; the slabs
    /// behind stay empty.
    #[default]
    Ray,
}

/// The slabs of one layered render.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LayerPlanes {
    pub count: u32,
    pub termination: LayerTermination,
    /// 1 / depth (1/mm) of the near plane (the front face of slab 0).
    pub inv_near: f32,
    /// 1 / depth of the far plane (the back face of the last slab).
    pub inv_far: f32,
}

/// The box (lo, hi) of cells that are not empty; lo > hi on an axis when every cell is empty.
pub type OccupiedBox = ([u32; 3], [u32; 3]);

/// The box of cells that are not empty, in voxel coordinates, as the ray caster's slab test
/// takes it (the volume's edge half a voxel out where the box reaches it); None when no cell is
/// occupied.
pub fn occupied_voxel_box(
    occupied: &OccupiedBox,
    dims: [usize; 3],
) -> Option<([f64; 3], [f64; 3])> {
    let (occ_lo, occ_hi) = occupied;
    if (0..3).any(|a| occ_lo[a] > occ_hi[a]) {
        return None;
    }
    let cells = dims.map(|d| d.div_ceil(CELL_SIZE) as u32);
    let (mut lo, mut hi) = ([0f64; 3], [0f64; 3]);
    for a in 0..3 {
        lo[a] = -0.5;
        hi[a] = dims[a] as f64 - 0.5;
        if occ_lo[a] > 0 {
            lo[a] = f64::from(occ_lo[a]) * CELL_SIZE as f64;
        }
        if occ_hi[a] + 1 < cells[a] {
            hi[a] = f64::from(occ_hi[a] + 1) * CELL_SIZE as f64;
        }
    }
    Some((lo, hi))
}

impl LayerPlanes {
    /// The slabs for `count` layers over `occupied` (the whole volume when nothing is occupied).
    /// A camera plane that cuts the box is an error: slabs need every sample in front of it.
    pub fn new(
        shape: VolumeShape,
        rig: &Rig,
        occupied: OccupiedBox,
        count: u32,
        termination: LayerTermination,
    ) -> Result<Self, RenderError> {
        if !(1..=MAX_LAYERS).contains(&count) {
            return Err(RenderError::Invalid(format!(
                "layer count {count} must be 1..={MAX_LAYERS}"
            )));
        }
        // The box the kernel clips rays to, in voxel coordinates.
        let (lo, hi) = occupied_voxel_box(&occupied, shape.dims)
            .unwrap_or(([-0.5; 3], shape.dims.map(|d| d as f64 - 0.5)));
        let f = rig.basis().forward;
        let forward = [f64::from(f.x), f64::from(f.y), f64::from(f.z)];
        let (mut near, mut far) = (f64::INFINITY, f64::NEG_INFINITY);
        for corner in 0..8 {
            let depth: f64 = (0..3)
                .map(|a| {
                    let v = if corner >> a & 1 == 0 { lo[a] } else { hi[a] };
                    let centre = (shape.dims[a] as f64 - 1.0) * 0.5;
                    (v - centre) * f64::from(shape.spacing[a]) * forward[a]
                })
                .sum::<f64>()
                + f64::from(rig.distance);
            near = near.min(depth);
            far = far.max(depth);
        }
        if near <= 1e-3 * far.abs().max(1.0) {
            return Err(RenderError::Invalid(format!(
                "the cameras' plane cuts the volume (nearest occupied depth {near:.2} mm, farthest {far:.2} mm): layered rendering needs the whole volume in front of the cameras; move the rig back"
            )));
        }
        Ok(LayerPlanes {
            count,
            termination,
            inv_near: (1.0 / near) as f32,
            inv_far: (1.0 / far) as f32,
        })
    }

    /// The kernel's `P.layers`: 1/z_near, slabs per unit of inverse depth, slabs, inverse depth
    /// per slab.
    pub fn params(&self) -> [f32; 4] {
        let span = self.inv_near - self.inv_far;
        let n = self.count as f32;
        [self.inv_near, n / span, n, span / n]
    }

    /// The kernel's `P.layer_control`.
    pub fn control(&self) -> [u32; 4] {
        [
            u32::from(self.termination == LayerTermination::Ray),
            0,
            0,
            0,
        ]
    }

    /// The inverse depth (1/mm) of slab k's middle, where its content is taken to lie when it is
    /// moved to another view.
    pub fn inverse_depth(&self, k: u32) -> f64 {
        let span = f64::from(self.inv_near) - f64::from(self.inv_far);
        f64::from(self.inv_near) - (f64::from(k) + 0.5) * span / f64::from(self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(n: usize) -> VolumeShape {
        VolumeShape {
            dims: [n; 3],
            spacing: [1.0; 3],
            chunk_slices: n,
        }
    }

    const NOTHING: OccupiedBox = ([1, 1, 1], [0, 0, 0]);

    #[test]
    fn slabs_are_even_in_inverse_depth_and_span_the_box() {
        let shape = cube(64);
        let rig = Rig::framing([64.0; 3], 32);
        let p = LayerPlanes::new(shape, &rig, NOTHING, 8, LayerTermination::Ray).unwrap();
        assert!(p.inv_near > p.inv_far && p.inv_far > 0.0);
        // The whole box (64 voxels of 1 mm, centred): its depths lie within the diagonal.
        let (near, far) = (1.0 / f64::from(p.inv_near), 1.0 / f64::from(p.inv_far));
        let half_diag = 0.5 * 64.0 * 3f64.sqrt();
        assert!(near >= f64::from(rig.distance) - half_diag - 1e-3, "{near}");
        assert!(far <= f64::from(rig.distance) + half_diag + 1e-3, "{far}");
        let steps: Vec<f64> = (0..8)
            .map(|k| p.inverse_depth(k) - p.inverse_depth(k + 1))
            .collect();
        for s in &steps {
            assert!((s - steps[0]).abs() < 1e-12 && *s > 0.0, "{steps:?}");
        }
        let [inv_near, per_unit, n, per_slab] = p.params();
        assert_eq!((inv_near, n), (p.inv_near, 8.0));
        assert!((per_unit * per_slab - 1.0).abs() < 1e-5);
    }

    #[test]
    fn an_occupied_box_narrows_the_slabs() {
        let shape = cube(64);
        let rig = Rig::framing([64.0; 3], 32);
        let whole = LayerPlanes::new(shape, &rig, NOTHING, 4, LayerTermination::Ray).unwrap();
        // One 8^3 cell in the middle of the 8 x 8 x 8 cells.
        let part =
            LayerPlanes::new(shape, &rig, ([3; 3], [3; 3]), 4, LayerTermination::Ray).unwrap();
        assert!(part.inv_near < whole.inv_near && part.inv_far > whole.inv_far);
    }

    #[test]
    fn bad_counts_and_cameras_inside_are_errors() {
        let shape = cube(64);
        let rig = Rig::framing([64.0; 3], 32);
        for count in [0, MAX_LAYERS + 1] {
            let e = LayerPlanes::new(shape, &rig, NOTHING, count, LayerTermination::Ray);
            assert!(e.unwrap_err().to_string().contains("layer count"));
        }
        let mut inside = rig.clone();
        inside.distance = 10.0;
        let e = LayerPlanes::new(shape, &inside, NOTHING, 4, LayerTermination::Ray);
        assert!(e.unwrap_err().to_string().contains("cuts the volume"));
        let p = LayerPlanes::new(shape, &rig, NOTHING, 4, LayerTermination::PerLayer).unwrap();
        assert_eq!(p.control()[0], 0);
    }
}
