//! The reprojection of `kernels/reproject.comp` in Rust, operation for operation and in the same
//! order (f32, no fused multiply-add), so its views match the kernel's bit for bit wherever the
//! arithmetic is ours to fix (all of it but one division per layer).

use super::synthesis::Refinement;
use super::taps::{catmull_rom, Blend, Interpolation, Reprojection};
use super::tiles::{block_reads_nothing, layer_front_alpha, layer_tile_flags, tile_margins};
use crate::render::SEED_NONE;

/// What the blend by visibility reads besides the layers: their front alpha
/// (`layer_front_alpha`) and tile flags (`layer_tile_flags`), which tell the blocks the kernel
/// skips.
#[derive(Clone, Copy)]
pub struct Visibility<'a> {
    pub front: &'a [f32],
    pub flags: &'a [f32],
}

/// The least share of the sources' weight that has to see a layer for it to count, under the
/// blend by visibility (the kernel's MIN_SEEN).
pub const MIN_SEEN: f32 = 1.0 / 1024.0;

/// Whether a sample at (sx, sy) lies on the source's frame: within half a pixel of its pixel
/// centres, as the kernel's test.
fn on_frame(sx: f32, sy: f32, w: u32, h: u32) -> bool {
    !(sx < -0.5 || sx > w as f32 - 0.5 || sy < -0.5 || sy > h as f32 - 0.5)
}

/// A resampled value clamped to [0, 1] and to premultiplied colour.
fn clamp_premultiplied(v: [f32; 4]) -> [f32; 4] {
    let v = v.map(|c| c.clamp(0.0, 1.0));
    [v[0].min(v[3]), v[1].min(v[3]), v[2].min(v[3]), v[3]]
}

/// One target pixel: the sources' layers, shifted, blended by weight (and `visibility`),
/// composited front to back until the alpha reaches `early_termination`. With `refine`, where
/// layer k would take the alpha to its alpha (at most `early_termination`), the composite of the
/// layers in front of k - 1 is returned with k - 1 as the pixel's seed, for the ray caster to
/// march from (the kernel's REFINE); where the composite ends at or above its floor without
/// that, nothing is returned with slab 0 as the seed: the plain ray (`SEED_NONE` elsewhere).
#[allow(clippy::too_many_arguments)]
pub fn reproject_pixel(
    r: &Reprojection,
    layers: &[[f32; 4]],
    visibility: Option<Visibility>,
    target: usize,
    x: u32,
    y: u32,
    early_termination: f32,
    refine: Option<Refinement>,
) -> ([f32; 4], u32) {
    // Source frames: the layers' size, and the range of the clamps and the frame test.
    let (w, h, n) = (r.source_width, r.source_height, r.layers as usize);
    let px = (w * h) as usize;
    let sources = r.source_count;
    let mut acc = [0.0f32; 4];
    // The accumulation in front of layer k, and in front of layer k - 1.
    let mut front1 = [0.0f32; 4];
    for k in 0..n {
        let front2 = front1;
        front1 = acc;
        let mut sum = [0.0f32; 4];
        let mut wsum = 0.0f32;
        // The sources' weighted front alpha (blend by visibility).
        let mut hidden = 0.0f32;
        for s in 0..sources {
            let tap = r.tap(target, s, k);
            let x0 = x as i32 + tap.offset[0];
            let y0 = y as i32 + tap.offset[1];
            let [fx, fy] = tap.frac;
            let sx = x0 as f32 + fx;
            let sy = y0 as f32 + fy;
            if !on_frame(sx, sy, w, h) {
                continue;
            }
            let cx = |v: i32| v.clamp(0, w as i32 - 1) as usize;
            let cy = |v: i32| v.clamp(0, h as i32 - 1) as usize;
            let base = (s * n + k) * px;
            // Under the blend by visibility, a block the kernel skips (it reads only zeros)
            // counts as seen whole.
            let front = visibility
                .filter(|v| !block_reads_nothing(r, v.flags, target, s, k, x, y))
                .map(|v| v.front);
            // A texel, times the transmittance in front of it under the blend by visibility,
            // and its front alpha.
            let at = |xx: usize, yy: usize| {
                let i = base + yy * w as usize + xx;
                match front {
                    Some(f) => {
                        let t = 1.0 - f[i];
                        (layers[i].map(|c| c * t), f[i])
                    }
                    None => (layers[i], 0.0),
                }
            };
            let wt = r.weights[target * sources + s];
            let (v, u) = match r.interpolation {
                Interpolation::Bilinear => {
                    let (xa, xb, ya, yb) = (cx(x0), cx(x0 + 1), cy(y0), cy(y0 + 1));
                    let (t00, t10, t01, t11) = (at(xa, ya), at(xb, ya), at(xa, yb), at(xb, yb));
                    let lerp = |a: f32, b: f32, c: f32, d: f32| {
                        let top = a + fx * (b - a);
                        let bot = c + fx * (d - c);
                        top + fy * (bot - top)
                    };
                    let v = [0, 1, 2, 3].map(|c| lerp(t00.0[c], t10.0[c], t01.0[c], t11.0[c]));
                    (v, lerp(t00.1, t10.1, t01.1, t11.1))
                }
                Interpolation::CatmullRom => {
                    let (wx, wy) = (catmull_rom(fx), catmull_rom(fy));
                    let dot = |a: [f32; 4], t: [f32; 4]| {
                        a[0] * t[0] + a[1] * t[1] + a[2] * t[2] + a[3] * t[3]
                    };
                    let row = |yy: i32| {
                        let t = [-1, 0, 1, 2].map(|d| at(cx(x0 + d), cy(yy)));
                        let v = [0, 1, 2, 3].map(|c| dot(wx, t.map(|p| p.0[c])));
                        (v, dot(wx, t.map(|p| p.1)))
                    };
                    let rows = [-1, 0, 1, 2].map(|d| row(y0 + d));
                    let v = [0, 1, 2, 3].map(|c| dot(wy, rows.map(|r| r.0[c])));
                    let u = dot(wy, rows.map(|r| r.1));
                    match r.blend {
                        // Clamped after the sources' blend instead.
                        Blend::Visibility => (v, u),
                        Blend::Weights => (clamp_premultiplied(v), u),
                    }
                }
            };
            for c in 0..4 {
                sum[c] += wt * v[c];
            }
            if visibility.is_some() {
                hidden += wt * u;
            }
            wsum += wt;
        }
        if wsum > 0.0 {
            let keep = 1.0 - acc[3];
            let layer = if visibility.is_some() {
                let seen = wsum - hidden;
                // As the kernel's `!(seen > least)`: a NaN would not count either.
                if seen.partial_cmp(&(wsum * MIN_SEEN)) != Some(std::cmp::Ordering::Greater) {
                    continue;
                }
                clamp_premultiplied(sum.map(|c| c / seen))
            } else {
                sum.map(|c| c / wsum)
            };
            let mut next = acc;
            for c in 0..4 {
                next[c] += keep * layer[c];
            }
            if refine.is_some_and(|f| next[3] >= f.alpha.min(early_termination)) {
                return (front2, k.saturating_sub(1) as u32);
            }
            acc = next;
            if acc[3] >= early_termination {
                break;
            }
        }
    }
    match refine.and_then(|f| f.floor) {
        Some(floor) if acc[3] >= floor => ([0.0; 4], 0),
        _ => (acc, SEED_NONE),
    }
}

/// Every target view of `r` from `layers` ([source][layer][y][x], each source_width x
/// source_height): targets x height x width.
pub fn reproject(r: &Reprojection, layers: &[[f32; 4]], early_termination: f32) -> Vec<[f32; 4]> {
    reproject_any(r, layers, early_termination, None).0
}

/// `reproject` leaving the rest of each ray that `refinement` names to the ray caster: the views
/// (each pixel's composite in front of its seed) and the seeds (`reproject_pixel` with
/// `refine`), target by target.
pub fn reproject_seeded(
    r: &Reprojection,
    layers: &[[f32; 4]],
    early_termination: f32,
    refinement: Refinement,
) -> (Vec<[f32; 4]>, Vec<u32>) {
    reproject_any(r, layers, early_termination, Some(refinement))
}

fn reproject_any(
    r: &Reprojection,
    layers: &[[f32; 4]],
    early_termination: f32,
    refine: Option<Refinement>,
) -> (Vec<[f32; 4]>, Vec<u32>) {
    let (w, h) = (r.width as usize, r.height as usize);
    let (sw, sh) = (r.source_width as usize, r.source_height as usize);
    let read = (r.blend == Blend::Visibility).then(|| {
        let front = layer_front_alpha(layers, sw * sh, r.layers as usize);
        let images = layers.len() / (sw * sh);
        let flags = layer_tile_flags(layers, sw, sh, images, tile_margins(r.interpolation));
        (front, flags)
    });
    let visibility = read
        .as_ref()
        .map(|(front, flags)| Visibility { front, flags });
    let mut out = vec![([0.0f32; 4], SEED_NONE); r.targets.len() * w * h];
    crate::parallel::for_each_chunk(&mut out, w, |row, px| {
        let (target, y) = (row / h, (row % h) as u32);
        for (x, p) in px.iter_mut().enumerate() {
            *p = reproject_pixel(
                r,
                layers,
                visibility,
                target,
                x as u32,
                y,
                early_termination,
                refine,
            );
        }
    });
    out.into_iter().unzip()
}
