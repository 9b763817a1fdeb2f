//! Global illumination's illumination volume: the grid, the parameter block shared with
//! `kernels/illumination.comp`, and the reference twin of the kernel.
//!
//! Per grid point (`factor` voxels apart) it holds the transmittance towards the directional
//! light and the ambient occlusion, as unorm16 halves of one u32. The volume depends only on the
//! volume, light, transfer function and clipping planes; the ray casters keep it until one of
//! them changes (`IllumKey`).

use bytemuck::{Pod, Zeroable};

use super::march::{MarchSettings, RaycastParams, VolumeShape, MAX_CLIP_PLANES};
use super::sampling::{clipped, lookup, trilinear, V3};
use super::tf::{table_scale, TransferFunction, TABLE_LEN};
use crate::volume::Volume;

/// The illumination grid stays within this many bytes (one storage binding on every device we
/// target, lavapipe's 128 MiB included).
pub const MAX_ILLUM_BYTES: u64 = 128 << 20;

/// A shadow ray stops once its transmittance falls below this (its light is then invisible).
pub const SHADOW_CUTOFF: f32 = 1.0 / 512.0;

/// The grid of the illumination volume.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IllumGrid {
    pub dims: [usize; 3],
    /// Voxels per grid step along each axis (a power of two, at least 2).
    pub factor: u32,
}

impl IllumGrid {
    /// Every second voxel, coarser only where the grid would exceed `MAX_ILLUM_BYTES`.
    pub fn for_dims(dims: [usize; 3]) -> Self {
        let mut factor = 2u32;
        loop {
            let g = dims.map(|d| (d - 1) / factor as usize + 1);
            if (g[0] * g[1] * g[2]) as u64 * 4 <= MAX_ILLUM_BYTES {
                return IllumGrid { dims: g, factor };
            }
            factor *= 2;
        }
    }

    pub fn points(&self) -> usize {
        self.dims.iter().product()
    }
}

/// The std430 parameter block of `kernels/illumination.comp`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct IllumParams {
    pub dims: [u32; 4],
    pub grid: [u32; 4],
    /// xyz: voxel-space step towards the light, w: table scale.
    pub light: [f32; 4],
    pub clip: [[f32; 4]; MAX_CLIP_PLANES],
    /// x: clipping planes, y: ambient-occlusion steps, z: table length, w: max shadow steps.
    pub control: [u32; 4],
    /// x: shadow cutoff.
    pub cutoff: [f32; 4],
}

impl IllumParams {
    /// Parameters for the volume of `shape`, with the light direction and the voxel-space
    /// clipping planes of the ray caster's parameter block `rp`.
    pub fn new(shape: VolumeShape, rp: &RaycastParams, march: &MarchSettings) -> Self {
        let (dims, spacing) = (shape.dims, shape.spacing);
        let grid = shape.illum_grid();
        let gi = march.gi.unwrap_or_default();
        let min_spacing = spacing.iter().cloned().fold(f32::INFINITY, f32::min);
        // One shadow step is `factor` voxels of the smallest spacing, as the table assumes.
        let step_mm = grid.factor as f32 * min_spacing;
        let l = [0, 1, 2].map(|a| rp.light[a] * step_mm / spacing[a]);
        let extent: f32 = (0..3).map(|a| (dims[a] as f32).powi(2)).sum::<f32>().sqrt();
        let max_steps = (extent / grid.factor as f32).ceil() as u32 + 2;
        let ao_steps = (gi.ao_radius / grid.factor as f32).ceil() as u32;
        IllumParams {
            dims: [
                dims[0] as u32,
                dims[1] as u32,
                dims[2] as u32,
                shape.chunk_slices as u32,
            ],
            grid: [
                grid.dims[0] as u32,
                grid.dims[1] as u32,
                grid.dims[2] as u32,
                grid.factor,
            ],
            light: [l[0], l[1], l[2], table_scale()],
            clip: rp.clip,
            control: [
                march.clip.iter().flatten().count() as u32,
                ao_steps,
                TABLE_LEN as u32,
                max_steps,
            ],
            cutoff: [SHADOW_CUTOFF, 0.0, 0.0, 0.0],
        }
    }

    pub fn grid(&self) -> IllumGrid {
        IllumGrid {
            dims: [0, 1, 2].map(|a| self.grid[a] as usize),
            factor: self.grid[3],
        }
    }
}

/// The opacity-corrected table of one illumination step.
pub fn illum_table(tf: &TransferFunction, params: &IllumParams) -> Vec<[f32; 4]> {
    tf.table(params.grid[3] as f32)
}

/// What the illumination volume depends on: a render reuses the last volume when this is equal.
#[derive(Debug, Clone, PartialEq)]
pub struct IllumKey {
    pub params: IllumParams,
    pub table: Vec<[u32; 4]>,
}

const INV_SQRT3: f32 = 0.577_350_26;
const ONE_FOURTEENTH: f32 = 1.0 / 14.0;

fn ao_direction(k: usize) -> V3 {
    if k < 6 {
        let mut d = [0.0; 3];
        d[k >> 1] = if k & 1 == 0 { 1.0 } else { -1.0 };
        return d;
    }
    let m = k - 6;
    let s = |bit: usize| {
        if m & bit == 0 {
            INV_SQRT3
        } else {
            -INV_SQRT3
        }
    };
    [s(1), s(2), s(4)]
}

/// The reference illumination volume (packed unorm16 shadow | ao << 16), as the kernel.
pub fn illumination_volume(p: &IllumParams, vol: &Volume, table: &[[f32; 4]]) -> Vec<u32> {
    let grid = p.grid();
    let n = vol.dims;
    let outside = |q: V3| (0..3).any(|a| q[a] < -0.5 || q[a] > n[a] as f32 - 0.5);
    let planes = &p.clip[..p.control[0] as usize];
    let scale = p.light[3];
    let transmit = |q: V3| {
        if outside(q) || planes.iter().any(|c| clipped(c, q)) {
            1.0
        } else {
            1.0 - lookup(table, scale, trilinear(vol, q))[3]
        }
    };
    let mut out = vec![0u32; grid.points()];
    let [gx, gy, _] = grid.dims;
    crate::parallel::for_each_chunk(&mut out, gx * gy, |z, layer| {
        for (i, word) in layer.iter_mut().enumerate() {
            let gp = [i % gx, i / gx, z];
            let pos: V3 = gp.map(|c| (c as u32 * grid.factor) as f32);
            let mut shadow = 1.0f32;
            let mut k = 1u32;
            while k <= p.control[3] && shadow >= p.cutoff[0] {
                let q: V3 = [0, 1, 2].map(|a| pos[a] + k as f32 * p.light[a]);
                if outside(q) {
                    break;
                }
                shadow *= transmit(q);
                k += 1;
            }
            let step = grid.factor as f32;
            let mut ao_sum = 0.0f32;
            for dir in (0..14).map(ao_direction) {
                let mut t = 1.0f32;
                for s in 1..=p.control[1] {
                    let q: V3 = [0, 1, 2].map(|a| pos[a] + (s as f32 * step) * dir[a]);
                    t *= transmit(q);
                }
                ao_sum += t;
            }
            let ao = ao_sum * ONE_FOURTEENTH;
            let su = ((shadow * 65535.0 + 0.5) as u32).min(0xffff);
            let au = ((ao * 65535.0 + 0.5) as u32).min(0xffff);
            *word = su | au << 16;
        }
    });
    out
}
