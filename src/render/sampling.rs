//! Trilinear volume samples and transfer-function lookups: the twins of
//! `kernels/include/sampling.glsl`, shared by the reference ray caster and the reference
//! illumination pass. f32, no fused multiply-add, the kernel's order.

use crate::volume::Volume;

pub type V3 = [f32; 3];

/// Trilinear sample (u16 units) at voxel position p, clamped to the edge voxels.
pub fn trilinear(vol: &Volume, p: V3) -> f32 {
    let n = vol.dims;
    let pc = [0, 1, 2].map(|a| p[a].max(0.0).min((n[a] - 1) as f32));
    let p0 = pc.map(f32::floor);
    let f = [0, 1, 2].map(|a| pc[a] - p0[a]);
    let i0 = p0.map(|v| v as usize);
    let i1 = [0, 1, 2].map(|a| (i0[a] + 1).min(n[a] - 1));
    let v = |x: usize, y: usize, z: usize| f32::from(vol.at(x, y, z));
    let (v000, v100, v010, v110) = (
        v(i0[0], i0[1], i0[2]),
        v(i1[0], i0[1], i0[2]),
        v(i0[0], i1[1], i0[2]),
        v(i1[0], i1[1], i0[2]),
    );
    let (v001, v101, v011, v111) = (
        v(i0[0], i0[1], i1[2]),
        v(i1[0], i0[1], i1[2]),
        v(i0[0], i1[1], i1[2]),
        v(i1[0], i1[1], i1[2]),
    );
    let c00 = v000 + f[0] * (v100 - v000);
    let c10 = v010 + f[0] * (v110 - v010);
    let c01 = v001 + f[0] * (v101 - v001);
    let c11 = v011 + f[0] * (v111 - v011);
    let c0 = c00 + f[1] * (c10 - c00);
    let c1 = c01 + f[1] * (c11 - c01);
    c0 + f[2] * (c1 - c0)
}

/// Opacity-corrected RGBA of sample value `s`, linear between entries of `table`.
pub fn lookup(table: &[[f32; 4]], scale: f32, s: f32) -> [f32; 4] {
    let x = s * scale;
    let i = (x as u32).min(table.len() as u32 - 2) as usize;
    let f = x - i as f32;
    let (a, b) = (table[i], table[i + 1]);
    [0, 1, 2, 3].map(|c| a[c] + f * (b[c] - a[c]))
}

/// Whether voxel-space point p lies on the far side of `plane` (kept where xyz . p <= w).
pub fn clipped(plane: &[f32; 4], p: V3) -> bool {
    plane[0] * p[0] + plane[1] * p[1] + plane[2] * p[2] > plane[3]
}
