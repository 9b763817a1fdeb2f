//! Where the probe rays go: one pixel in every block of `block` x `block` pixels (blocks cut by
//! the frame edge too), at a seeded random place in its block. Stratification spreads the probes
//! over the whole view; the jitter keeps a regular structure from hiding between them.

use serde::Serialize;

use crate::render::RayPixel;
use crate::rng::SplitMix64;

/// The largest probe block (one probe in 4,096 pixels).
pub const MAX_PROBE_BLOCK: u32 = 64;

/// One probe per `block` x `block` pixels, placed by `seed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ProbePattern {
    pub block: u32,
    pub seed: u64,
}

impl Default for ProbePattern {
    fn default() -> Self {
        ProbePattern { block: 8, seed: 0 }
    }
}

impl ProbePattern {
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=MAX_PROBE_BLOCK).contains(&self.block) {
            return Err(format!(
                "probe block {} must be 1..={MAX_PROBE_BLOCK} pixels (one probe per block x block)",
                self.block
            ));
        }
        Ok(())
    }
}

/// The probes of grid view `view` of a `width` x `height` view, block by block in row order.
pub fn probe_pixels(width: u32, height: u32, view: usize, pattern: ProbePattern) -> Vec<RayPixel> {
    let s = pattern.block.max(1);
    let (bx, by) = (width.div_ceil(s), height.div_ceil(s));
    let mut out = Vec::with_capacity((bx * by) as usize);
    for j in 0..by {
        for i in 0..bx {
            let block = u64::from(j * bx + i);
            let stream = (view as u64) << 40 | block;
            let mut rng = SplitMix64::stream(pattern.seed, stream);
            let (w, h) = (s.min(width - i * s), s.min(height - j * s));
            let r = rng.next_u64();
            out.push(RayPixel {
                view,
                x: i * s + (r % u64::from(w)) as u32,
                y: j * s + ((r >> 32) % u64::from(h)) as u32,
            });
        }
    }
    out
}

/// The smallest gradient (8-bit units between a pixel's two neighbours, in any of R, G, B) that
/// makes a pixel an edge for `edge_probes`.
pub const EDGE_GRADIENT: f32 = 16.0;

/// One more probe per `block` x `block` pixels where the synthesised view `img` has an edge:
/// at the block's pixel of largest gradient, when it is at least `EDGE_GRADIENT`. A synthesis
/// method's errors gather at edges (an edge a little off its place is wrong over its whole
/// length and right everywhere else), which a thin edge lets slip between the stratified probes.
pub fn edge_probes(
    img: &[[f32; 4]],
    width: u32,
    height: u32,
    view: usize,
    block: u32,
) -> Vec<RayPixel> {
    let (w, h) = (width as usize, height as usize);
    let s = block.max(1) as usize;
    let at = |x: usize, y: usize| img[y * w + x];
    let gradient = |x: usize, y: usize| {
        let (l, r) = (at(x.saturating_sub(1), y), at((x + 1).min(w - 1), y));
        let (u, d) = (at(x, y.saturating_sub(1)), at(x, (y + 1).min(h - 1)));
        (0..3)
            .map(|c| (r[c] - l[c]).abs().max((d[c] - u[c]).abs()))
            .fold(0.0f32, f32::max)
            * 255.0
    };
    let mut out = Vec::new();
    for by in (0..h).step_by(s) {
        for bx in (0..w).step_by(s) {
            let mut best = (EDGE_GRADIENT, None);
            for y in by..(by + s).min(h) {
                for x in bx..(bx + s).min(w) {
                    let g = gradient(x, y);
                    if g >= best.0 {
                        best = (g, Some((x, y)));
                    }
                }
            }
            if let (_, Some((x, y))) = best {
                out.push(RayPixel {
                    view,
                    x: x as u32,
                    y: y as u32,
                });
            }
        }
    }
    out
}
