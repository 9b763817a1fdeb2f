//! The reprojection of `kernels/reproject.comp` in Rust, operation for operation and in the same
//! order (f32, no fused multiply-add), so its views match the kernel's bit for bit wherever the
//! arithmetic is ours to fix (all of it but one division per layer).

use super::taps::{catmull_rom, Interpolation, Reprojection};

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
    // Source frames: the layers' size, and the range of the clamps and the frame test.
    let (w, h, n) = (r.source_width, r.source_height, r.layers as usize);
    let px = (w * h) as usize;
    let sources = r.source_count;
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
            let base = (s * n + k) * px;
            let at = |xx: usize, yy: usize| layers[base + yy * w as usize + xx];
            let wt = r.weights[target * sources + s];
            let v = match r.interpolation {
                Interpolation::Bilinear => {
                    let (xa, xb, ya, yb) = (cx(x0), cx(x0 + 1), cy(y0), cy(y0 + 1));
                    let (t00, t10, t01, t11) = (at(xa, ya), at(xb, ya), at(xa, yb), at(xb, yb));
                    [0, 1, 2, 3].map(|c| {
                        let top = t00[c] + fx * (t10[c] - t00[c]);
                        let bot = t01[c] + fx * (t11[c] - t01[c]);
                        top + fy * (bot - top)
                    })
                }
                Interpolation::CatmullRom => {
                    let (wx, wy) = (catmull_rom(fx), catmull_rom(fy));
                    let row = |yy: i32| {
                        let t = [-1, 0, 1, 2].map(|d| at(cx(x0 + d), cy(yy)));
                        [0, 1, 2, 3].map(|c| {
                            wx[0] * t[0][c] + wx[1] * t[1][c] + wx[2] * t[2][c] + wx[3] * t[3][c]
                        })
                    };
                    let rows = [-1, 0, 1, 2].map(|d| row(y0 + d));
                    let v = [0, 1, 2, 3].map(|c| {
                        let v = wy[0] * rows[0][c]
                            + wy[1] * rows[1][c]
                            + wy[2] * rows[2][c]
                            + wy[3] * rows[3][c];
                        v.clamp(0.0, 1.0)
                    });
                    // Premultiplied: no channel above the alpha.
                    [v[0].min(v[3]), v[1].min(v[3]), v[2].min(v[3]), v[3]]
                }
            };
            for c in 0..4 {
                sum[c] += wt * v[c];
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

/// Every target view of `r` from `layers` ([source][layer][y][x], each source_width x
/// source_height): targets x height x width.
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
