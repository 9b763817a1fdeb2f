//! The reprojection of `kernels/reproject.comp` in Rust, operation for operation and in the same
//! order (f32, no fused multiply-add), so its views match the kernel's bit for bit wherever the
//! arithmetic is ours to fix (all of it but one division per layer).

use super::taps::Reprojection;

/// Whether a sample at (sx, sy) lies on the source's frame: within half a pixel of its pixel
/// centres, as the kernel's test.
fn on_frame(sx: f32, sy: f32, w: u32, h: u32) -> bool {
    !(sx < -0.5 || sx > w as f32 - 0.5 || sy < -0.5 || sy > h as f32 - 0.5)
}

/// One target pixel: the sources' layers, shifted, blended by weight, composited front to back
/// until the alpha reaches `early_termination`.
pub fn reproject_pixel(
    r: &Reprojection,
    layers: &[[f32; 4]],
    target: usize,
    x: u32,
    y: u32,
    early_termination: f32,
) -> [f32; 4] {
    let (w, h, n) = (r.width, r.height, r.layers as usize);
    let px = (w * h) as usize;
    let sources = r.sources.len();
    let mut acc = [0.0f32; 4];
    for k in 0..n {
        let mut sum = [0.0f32; 4];
        let mut wsum = 0.0f32;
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
            let (xa, xb, ya, yb) = (cx(x0), cx(x0 + 1), cy(y0), cy(y0 + 1));
            let base = (s * n + k) * px;
            let at = |xx: usize, yy: usize| layers[base + yy * w as usize + xx];
            let (t00, t10, t01, t11) = (at(xa, ya), at(xb, ya), at(xa, yb), at(xb, yb));
            let wt = r.weights[target * sources + s];
            for c in 0..4 {
                let top = t00[c] + fx * (t10[c] - t00[c]);
                let bot = t01[c] + fx * (t11[c] - t01[c]);
                let v = top + fy * (bot - top);
                sum[c] += wt * v;
            }
            wsum += wt;
        }
        if wsum > 0.0 {
            let keep = 1.0 - acc[3];
            for c in 0..4 {
                acc[c] += keep * (sum[c] / wsum);
            }
            if acc[3] >= early_termination {
                break;
            }
        }
    }
    acc
}

/// Every target view of `r` from `layers` ([source][layer][y][x]): targets x height x width.
pub fn reproject(r: &Reprojection, layers: &[[f32; 4]], early_termination: f32) -> Vec<[f32; 4]> {
    let (w, h) = (r.width as usize, r.height as usize);
    let mut out = vec![[0.0f32; 4]; r.targets.len() * w * h];
    crate::parallel::for_each_chunk(&mut out, w, |row, px| {
        let (target, y) = (row / h, (row % h) as u32);
        for (x, p) in px.iter_mut().enumerate() {
            *p = reproject_pixel(r, layers, target, x as u32, y, early_termination);
        }
    });
    out
}
