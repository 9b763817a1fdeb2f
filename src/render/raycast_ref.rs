//! The reference ray caster: the algorithm of `kernels/raycast.comp` in Rust, operation for
//! operation and in the same order (f32, no fused multiply-add), so its images match the kernel's
//! bit for bit wherever the arithmetic is ours to fix. It is also the CPU backend.

use super::march::{RaycastParams, ISO_BISECTIONS};
use super::raycast_gpu::RayPixel;
use super::sampling::{clipped, lookup, trilinear, V3};
use crate::rank::INV_U16_MAX;
use crate::volume::{Volume, CELL_SIZE};

const BIG: f32 = 3.0e38;
const CELL: f32 = CELL_SIZE as f32;

fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// A ray's depth layers (one without layered rendering): the slab being composited and the
/// alpha of those in front, as the kernel's `cur_k` and `a_front`.
struct Layers<'o> {
    out: &'o mut [[f32; 4]],
    cur_k: u32,
    a_front: f32,
    ray_termination: bool,
}

/// What a ray does after a composite.
enum Next {
    March,
    Stop,
    /// Go on at the front face of this slab (per-layer termination).
    Jump(u32),
}

impl Layers<'_> {
    fn layered(&self) -> bool {
        self.out.len() > 1
    }

    /// Stores the slab being composited and starts slab k, when the sample lies beyond it.
    fn enter(&mut self, k: u32, acc: &mut [f32; 4]) {
        if k > self.cur_k {
            self.out[self.cur_k as usize] = *acc;
            self.a_front += (1.0 - self.a_front) * acc[3];
            *acc = [0.0; 4];
            self.cur_k = k;
        }
    }

    /// Early termination after a composite: the ray's (ray termination, or no layers) or the
    /// slab's, which then moves on to the next slab.
    fn after_composite(&mut self, acc: &mut [f32; 4], ert: f32) -> Next {
        if self.ray_termination {
            if self.a_front + (1.0 - self.a_front) * acc[3] >= ert {
                return Next::Stop;
            }
        } else if acc[3] >= ert {
            if !self.layered() || self.cur_k as usize + 1 >= self.out.len() {
                return Next::Stop;
            }
            self.out[self.cur_k as usize] = *acc;
            *acc = [0.0; 4];
            self.cur_k += 1;
            return Next::Jump(self.cur_k);
        }
        Next::March
    }

    /// Stores the last slab.
    fn finish(self, acc: [f32; 4]) {
        self.out[self.cur_k as usize] = acc;
    }
}

/// What a reference render reads besides its parameter block.
#[derive(Clone, Copy)]
pub struct RefFrame<'a> {
    pub volume: &'a Volume,
    /// The opacity-corrected transfer-function table.
    pub table: &'a [[f32; 4]],
    /// Per-cell empty flags (used when `skip`).
    pub empty: &'a [u32],
    /// The illumination volume, when global illumination is on.
    pub illum: Option<&'a [u32]>,
    pub skip: bool,
}

struct Ray<'a> {
    p: &'a RaycastParams,
    vol: &'a Volume,
    table: &'a [[f32; 4]],
    empty: &'a [u32],
    illum: Option<&'a [u32]>,
    o: V3,
    d: V3,
    inv_d: V3,
    moving: [bool; 3],
    stp: [i32; 3],
    jitter: f32,
    to_eye: V3,
    half_vec: V3,
}

impl Ray<'_> {
    fn sample_t(&self, i: u32) -> f32 {
        (i as f32 + self.jitter) * self.p.march[0]
    }

    fn pos(&self, t: f32) -> V3 {
        [0, 1, 2].map(|a| self.o[a] + t * self.d[a])
    }

    fn first_sample_at(&self, t_min: f32) -> u32 {
        let g = t_min * self.p.march[1] - self.jitter;
        let mut i = g.ceil().max(0.0) as u32;
        if i > 0 && self.sample_t(i - 1) >= t_min {
            i -= 1;
        }
        if self.sample_t(i) < t_min {
            i += 1;
        }
        i
    }

    fn sample_volume(&self, p: V3) -> f32 {
        trilinear(self.vol, p)
    }

    fn classify(&self, s: f32) -> [f32; 4] {
        lookup(self.table, self.p.march[3], s)
    }

    /// (transmittance, ambient occlusion) at p, as kernels/raycast.comp's `sample_illum`.
    fn sample_illum(&self, p: V3) -> [f32; 2] {
        let Some(illum) = self.illum else {
            return [1.0, 1.0];
        };
        let n = [0, 1, 2].map(|a| self.p.illum[a] as usize);
        let q = [0, 1, 2].map(|a| {
            (p[a] * self.p.illum_scale[0])
                .max(0.0)
                .min((n[a] - 1) as f32)
        });
        let q0 = q.map(f32::floor);
        let f = [0, 1, 2].map(|a| q[a] - q0[a]);
        let i0 = q0.map(|v| v as usize);
        let i1 = [0, 1, 2].map(|a| (i0[a] + 1).min(n[a] - 1));
        let w = |x: usize, y: usize, z: usize| {
            let w = illum[(z * n[1] + y) * n[0] + x];
            [(w & 0xffff) as f32, (w >> 16) as f32]
        };
        let lerp = |a: [f32; 2], b: [f32; 2], t: f32| [0, 1].map(|c| a[c] + t * (b[c] - a[c]));
        let c00 = lerp(w(i0[0], i0[1], i0[2]), w(i1[0], i0[1], i0[2]), f[0]);
        let c10 = lerp(w(i0[0], i1[1], i0[2]), w(i1[0], i1[1], i0[2]), f[0]);
        let c01 = lerp(w(i0[0], i0[1], i1[2]), w(i1[0], i0[1], i1[2]), f[0]);
        let c11 = lerp(w(i0[0], i1[1], i1[2]), w(i1[0], i1[1], i1[2]), f[0]);
        let c0 = lerp(c00, c10, f[1]);
        let c1 = lerp(c01, c11, f[1]);
        lerp(c0, c1, f[2]).map(|c| c * INV_U16_MAX)
    }

    /// Lighting as kernels/raycast.comp's `light_sample`.
    fn light_sample(&self, rgb: V3, pos: V3, use_normal: bool) -> V3 {
        let [shadow, ao] = self.sample_illum(pos);
        let k = self.p.phong;
        let (mut g, mut g2) = ([0.0f32; 3], 0.0f32);
        if use_normal {
            let at = |a: usize, off: f32| {
                let mut q = pos;
                q[a] += off;
                self.sample_volume(q)
            };
            let g0 = [0, 1, 2].map(|a| at(a, 1.0) - at(a, -1.0));
            g = [0, 1, 2].map(|a| g0[a] * self.p.inv_spacing[a]);
            g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
        }
        if g2 == 0.0 {
            if self.illum.is_none() {
                return rgb;
            }
            return rgb.map(|c| (c * (k[0] * ao + k[1] * shadow)).min(1.0));
        }
        let glen = g2.sqrt();
        let mut n: V3 = g.map(|c| c / glen);
        let facing = n[0] * self.to_eye[0] + n[1] * self.to_eye[1] + n[2] * self.to_eye[2];
        if facing < 0.0 {
            n = n.map(|c| -c);
        }
        let (l, h) = (self.p.light, self.half_vec);
        let nl = (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]).max(0.0);
        let nh = (n[0] * h[0] + n[1] * h[1] + n[2] * h[2]).max(0.0);
        let spec = if nh > 0.0 { nh.powf(k[3]) } else { 0.0 };
        rgb.map(|c| (c * (k[0] * ao + k[1] * nl * shadow) + k[2] * spec * shadow).min(1.0))
    }

    /// The isosurface crossing between the samples at `lo` and `hi`, bisected as the kernel.
    fn bisect_crossing(&self, mut lo: f32, mut hi: f32, prev_above: bool, iso: f32) -> f32 {
        for _ in 0..ISO_BISECTIONS {
            let tm = (lo + hi) * 0.5;
            let above = self.sample_volume(self.pos(tm)) >= iso;
            if above == prev_above {
                lo = tm;
            } else {
                hi = tm;
            }
        }
        (lo + hi) * 0.5
    }

    /// The depth slab of the sample at `t`, as the kernel's `layer_of`.
    fn layer_of(&self, t: f32, len: f32) -> u32 {
        let l = self.p.layers;
        let x = (l[0] - len / t) * l[1];
        let last = l[2] - 1.0;
        if x < 1.0 {
            0
        } else if x >= last {
            last as u32
        } else {
            x as u32
        }
    }

    /// The ray parameter of slab k's front face, as the kernel's `layer_start`.
    fn layer_start(&self, k: u32, len: f32) -> f32 {
        let l = self.p.layers;
        let wk = l[0] - k as f32 * l[3];
        len / wk
    }

    fn cell_of(&self, p: V3) -> [i32; 3] {
        [0, 1, 2].map(|a| ((p[a] / CELL).floor() as i32).clamp(0, self.p.cells[a] as i32 - 1))
    }

    fn cell_exits(&self, c: [i32; 3]) -> V3 {
        [0, 1, 2].map(|a| {
            let (plane, inside) = if self.stp[a] > 0 {
                (c[a] + 1, c[a] + 1 < self.p.cells[a] as i32)
            } else {
                (c[a], c[a] > 0)
            };
            let t = ((plane * CELL_SIZE as i32) as f32 - self.o[a]) * self.inv_d[a];
            if self.moving[a] && inside {
                t
            } else {
                BIG
            }
        })
    }
}

/// Renders slot `slot` of `params` into `out` (width * height RGBA, premultiplied).
pub fn render_view(params: &RaycastParams, frame: RefFrame, slot: usize, out: &mut [[f32; 4]]) {
    let (w, h) = (params.image[0] as usize, params.image[1] as usize);
    let occupied = frame.skip.then(|| occupied_cells(params, frame.empty));
    crate::parallel::for_each_chunk(out, w, |y, row| {
        for (x, px) in row.iter_mut().enumerate() {
            render_pixel(
                params,
                frame,
                occupied,
                slot,
                [x as u32, y as u32],
                std::slice::from_mut(px),
            );
        }
    });
    debug_assert_eq!(out.len(), w * h);
}

/// Casts the rays of `pixels` into `out` (one premultiplied RGBA each), as the kernel's pixel
/// lists do: `params` holds the views in grid order, so a pixel's view is its slot.
pub fn render_pixels(
    params: &RaycastParams,
    frame: RefFrame,
    pixels: &[RayPixel],
    out: &mut [[f32; 4]],
) {
    debug_assert_eq!(out.len(), pixels.len());
    let occupied = frame.skip.then(|| occupied_cells(params, frame.empty));
    crate::parallel::for_each_chunk(out, PIXEL_CHUNK, |c, chunk| {
        for (px, p) in chunk.iter_mut().zip(&pixels[c * PIXEL_CHUNK..]) {
            render_pixel(
                params,
                frame,
                occupied,
                p.view,
                [p.x, p.y],
                std::slice::from_mut(px),
            );
        }
    });
}

/// Listed pixels per parallel work item.
const PIXEL_CHUNK: usize = 64;

/// Renders slot `slot` of `params` in `params.layers[2]` depth layers into `out`: layer k of the
/// view at `out[k * width * height..]`, each premultiplied RGBA composited from its slab's front.
pub fn render_view_layers(
    params: &RaycastParams,
    frame: RefFrame,
    slot: usize,
    out: &mut [[f32; 4]],
) {
    let (w, h) = (params.image[0] as usize, params.image[1] as usize);
    let n = params.layers[2] as usize;
    debug_assert_eq!(out.len(), w * h * n);
    let occupied = frame.skip.then(|| occupied_cells(params, frame.empty));
    // Rows of pixels, each pixel's layers side by side; then scattered to layer-major order.
    let mut rows = vec![[0.0f32; 4]; w * h * n];
    crate::parallel::for_each_chunk(&mut rows, w * n, |y, row| {
        for (x, px) in row.chunks_mut(n).enumerate() {
            render_pixel(params, frame, occupied, slot, [x as u32, y as u32], px);
        }
    });
    for (pix, layers) in rows.chunks(n).enumerate() {
        for (k, v) in layers.iter().enumerate() {
            out[k * w * h + pix] = *v;
        }
    }
}

/// Finishes the rays of slot `slot` of `params` that `seeds` names, as the kernel's seeded
/// render: `out` (width * height RGBA) holds each pixel's front composite, and a ray whose seed
/// is slab k (`params.layers`' slabs; `SEED_NONE`: none) resumes it at the first sample of slab k,
/// with no previous sample to bracket an isosurface crossing.
pub fn refine_view(
    params: &RaycastParams,
    frame: RefFrame,
    slot: usize,
    seeds: &[u32],
    out: &mut [[f32; 4]],
) {
    let (w, h) = (params.image[0] as usize, params.image[1] as usize);
    debug_assert_eq!((out.len(), seeds.len()), (w * h, w * h));
    let occupied = frame.skip.then(|| occupied_cells(params, frame.empty));
    crate::parallel::for_each_chunk(out, w, |y, row| {
        for (x, px) in row.iter_mut().enumerate() {
            let seed = seeds[y * w + x];
            if seed != SEED_NONE {
                render_ray(
                    params,
                    frame,
                    occupied,
                    slot,
                    [x as u32, y as u32],
                    Some(seed),
                    std::slice::from_mut(px),
                );
            }
        }
    });
}

/// A seed that casts no ray (the kernel's DONE).
pub const SEED_NONE: u32 = u32::MAX;

/// The box (lo, hi) of cells that are not empty; lo > hi on an axis when every cell is empty.
pub(crate) fn occupied_cells(p: &RaycastParams, empty: &[u32]) -> ([u32; 3], [u32; 3]) {
    let (mut lo, mut hi) = ([u32::MAX; 3], [0u32; 3]);
    let [cx, cy, _] = [p.cells[0], p.cells[1], p.cells[2]];
    for (c, _) in empty.iter().enumerate().filter(|(_, e)| **e == 0) {
        let c = c as u32;
        let cell = [c % cx, (c / cx) % cy, c / (cx * cy)];
        for a in 0..3 {
            lo[a] = lo[a].min(cell[a]);
            hi[a] = hi[a].max(cell[a]);
        }
    }
    (lo, hi)
}

/// With `occupied` (skipping on), rays are clipped to the box of cells that are not empty.
/// `out` holds the pixel's layers (one without layered rendering), zero on entry.
fn render_pixel(
    p: &RaycastParams,
    frame: RefFrame,
    occupied: Option<([u32; 3], [u32; 3])>,
    slot: usize,
    xy: [u32; 2],
    out: &mut [[f32; 4]],
) {
    render_ray(p, frame, occupied, slot, xy, None, out);
}

/// `render_pixel`, or with `seed` (plain views) resumed from the front composite in `out[0]` at
/// the first sample of slab `seed`.
fn render_ray(
    p: &RaycastParams,
    frame: RefFrame,
    occupied: Option<([u32; 3], [u32; 3])>,
    slot: usize,
    [x, y]: [u32; 2],
    seed: Option<u32>,
    out: &mut [[f32; 4]],
) {
    let view = &p.views[slot];
    let u = ((x as f32 + 0.5) * p.lens[2] - 1.0) * p.lens[0] + view.shift[0];
    let v = (1.0 - (y as f32 + 0.5) * p.lens[3]) * p.lens[1] + view.shift[1];
    let dw: V3 = [0, 1, 2].map(|a| p.forward[a] + u * p.right[a] + v * p.up[a]);
    let len2 = dw[0] * dw[0] + dw[1] * dw[1] + dw[2] * dw[2];
    let len = len2.sqrt();
    let dn: V3 = [0, 1, 2].map(|a| dw[a] / len);
    let d: V3 = [0, 1, 2].map(|a| dn[a] * p.inv_spacing[a]);
    let shading = p.control[3] != 0;
    let iso = (p.iso[2] != 0.0).then_some(p.iso[0]);
    let lit = shading || frame.illum.is_some();
    let to_eye: V3 = dn.map(|c| -c);
    let half_vec: V3 = {
        let hs: V3 = [0, 1, 2].map(|a| p.light[a] + to_eye[a]);
        let hl = (hs[0] * hs[0] + hs[1] * hs[1] + hs[2] * hs[2]).sqrt();
        if hl > 0.0 {
            hs.map(|c| c / hl)
        } else {
            [0.0; 3]
        }
    };
    let o: V3 = [0, 1, 2].map(|a| view.origin[a] * p.inv_spacing[a] + p.center[a]);

    let mut t_enter = 0.0f32;
    let mut t_exit = BIG;
    let moving = d.map(|c| c != 0.0);
    let mut inv_d = [0.0f32; 3];
    for a in 0..3 {
        let mut lo = -0.5f32;
        let mut hi = p.dims[a] as f32 - 0.5;
        if let Some((occ_lo, occ_hi)) = occupied {
            if occ_lo[a] > occ_hi[a] {
                t_exit = -1.0;
            }
            if occ_lo[a] > 0 && occ_lo[a] <= occ_hi[a] {
                lo = (occ_lo[a] * CELL_SIZE as u32) as f32;
            }
            if occ_hi[a] + 1 < p.cells[a] {
                hi = ((occ_hi[a] + 1) * CELL_SIZE as u32) as f32;
            }
        }
        if moving[a] {
            inv_d[a] = 1.0 / d[a];
            let t0 = (lo - o[a]) * inv_d[a];
            let t1 = (hi - o[a]) * inv_d[a];
            t_enter = t_enter.max(t0.min(t1));
            t_exit = t_exit.min(t0.max(t1));
        } else if o[a] < lo || o[a] > hi {
            t_exit = -1.0;
        }
    }
    let jitter = if p.control[1] != 0 {
        let h = hash(hash(hash(p.image[3]) ^ view.shift[2].to_bits()) ^ (y * p.image[0] + x));
        (h >> 8) as f32 * (1.0 / 16_777_216.0)
    } else {
        0.0
    };
    let stp = d.map(|c| {
        if c > 0.0 {
            1
        } else if c < 0.0 {
            -1
        } else {
            0
        }
    });
    let ray = Ray {
        p,
        vol: frame.volume,
        table: frame.table,
        empty: frame.empty,
        illum: frame.illum,
        o,
        d,
        inv_d,
        moving,
        stp,
        jitter,
        to_eye,
        half_vec,
    };
    let mut acc = match seed {
        Some(_) => out[0],
        None => [0.0f32; 4],
    };
    if t_exit <= t_enter {
        return;
    }
    let layered = out.len() > 1;
    let mut layers = Layers {
        ray_termination: layered && p.layers_control[0] != 0,
        out,
        cur_k: 0,
        a_front: 0.0,
    };
    if seed.is_some() && acc[3] >= p.march[2] {
        return;
    }
    let mut i = ray.first_sample_at(t_enter);
    if let Some(k) = seed {
        i = i.max(ray.first_sample_at(ray.layer_start(k, len)));
    }
    // The value of the previous sample, while it can bracket an isosurface crossing.
    let mut prev: Option<f32> = None;
    let ert = p.march[2];
    let mut cell = [0i32; 3];
    let mut exits = [BIG; 3];
    if occupied.is_some() {
        cell = ray.cell_of(ray.pos(ray.sample_t(i)));
        exits = ray.cell_exits(cell);
    }
    loop {
        let t = ray.sample_t(i);
        if t >= t_exit {
            break;
        }
        if occupied.is_some() {
            let t_cell = exits[0].min(exits[1]).min(exits[2]);
            let cidx = (cell[2] as usize * p.cells[1] as usize + cell[1] as usize)
                * p.cells[0] as usize
                + cell[0] as usize;
            let is_empty = ray.empty[cidx] != 0;
            if is_empty || t >= t_cell {
                if is_empty {
                    if t_cell >= t_exit {
                        break;
                    }
                    i = i.max(ray.first_sample_at(t_cell));
                    prev = None;
                }
                let axis = if exits[0] <= exits[1] {
                    if exits[0] <= exits[2] {
                        0
                    } else {
                        2
                    }
                } else if exits[1] <= exits[2] {
                    1
                } else {
                    2
                };
                cell[axis] += stp[axis];
                if cell[axis] < 0 || cell[axis] >= p.cells[axis] as i32 {
                    break;
                }
                exits = ray.cell_exits(cell);
                continue;
            }
        }
        let pos = ray.pos(t);
        if p.clip[..p.control[2] as usize]
            .iter()
            .any(|c| clipped(c, pos))
        {
            i += 1;
            prev = None;
            continue;
        }
        if layered {
            layers.enter(ray.layer_of(t, len), &mut acc);
        }
        let value = ray.sample_volume(pos);
        if let Some(iso) = iso {
            let above = value >= iso;
            if prev.is_some_and(|pv| (pv >= iso) != above) {
                let t_hit = ray.bisect_crossing(ray.sample_t(i - 1), t, !above, iso);
                let c = [p.iso_color[0], p.iso_color[1], p.iso_color[2]];
                let rgb = ray.light_sample(c, ray.pos(t_hit), true);
                let w = (1.0 - acc[3]) * p.iso[1];
                acc = [
                    acc[0] + w * rgb[0],
                    acc[1] + w * rgb[1],
                    acc[2] + w * rgb[2],
                    acc[3] + w,
                ];
                match layers.after_composite(&mut acc, ert) {
                    Next::Stop => break,
                    Next::Jump(k) => {
                        i = i.max(ray.first_sample_at(ray.layer_start(k, len)));
                        prev = None;
                        continue;
                    }
                    Next::March => {}
                }
            }
            prev = Some(value);
        }
        let mut s = ray.classify(value);
        if lit && s[3] > 0.0 {
            let rgb = ray.light_sample([s[0], s[1], s[2]], pos, shading);
            s = [rgb[0], rgb[1], rgb[2], s[3]];
        }
        let w = (1.0 - acc[3]) * s[3];
        acc = [
            acc[0] + w * s[0],
            acc[1] + w * s[1],
            acc[2] + w * s[2],
            acc[3] + w,
        ];
        i += 1;
        match layers.after_composite(&mut acc, ert) {
            Next::Stop => break,
            Next::Jump(k) => {
                i = i.max(ray.first_sample_at(ray.layer_start(k, len)));
                prev = None;
            }
            Next::March => {}
        }
    }
    layers.finish(acc);
}
