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
    blocks(width, height, pattern.block)
        .map(|b| {
            let r = b.rng(view, pattern.seed).next_u64();
            b.uniform(view, r)
        })
        .collect()
}

/// One probe block: its index in row order and its pixels.
#[derive(Clone, Copy)]
struct Block {
    index: u64,
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
}

impl Block {
    fn rng(&self, view: usize, seed: u64) -> SplitMix64 {
        SplitMix64::stream(seed, (view as u64) << 40 | self.index)
    }

    /// The block's pixel that the random word `r` picks, uniformly.
    fn uniform(&self, view: usize, r: u64) -> RayPixel {
        RayPixel {
            view,
            x: self.x0 + (r % u64::from(self.w)) as u32,
            y: self.y0 + ((r >> 32) % u64::from(self.h)) as u32,
        }
    }

    fn area(&self) -> u32 {
        self.w * self.h
    }
}

/// The probe blocks of a `width` x `height` view, in row order (cut by the frame edge).
fn blocks(width: u32, height: u32, block: u32) -> impl Iterator<Item = Block> {
    let s = block.max(1);
    let (bx, by) = (width.div_ceil(s), height.div_ceil(s));
    (0..by).flat_map(move |j| {
        (0..bx).map(move |i| Block {
            index: u64::from(j * bx + i),
            x0: i * s,
            y0: j * s,
            w: s.min(width - i * s),
            h: s.min(height - j * s),
        })
    })
}

/// The smallest gradient (8-bit units between a pixel's two neighbours, in any of R, G, B) that
/// makes a pixel an edge for `edge_probes`.
pub const EDGE_GRADIENT: f32 = 16.0;

/// Each pixel's gradient in the synthesised view `img`: the largest difference between its two
/// neighbours across x or y in any of R, G, B, in 8-bit units (clamped at the frame).
fn gradients(img: &[[f32; 4]], width: u32, height: u32) -> Vec<f32> {
    let (w, h) = (width as usize, height as usize);
    let at = |x: usize, y: usize| img[y * w + x];
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let (l, r) = (at(x.saturating_sub(1), y), at((x + 1).min(w - 1), y));
            let (u, d) = (at(x, y.saturating_sub(1)), at(x, (y + 1).min(h - 1)));
            (0..3)
                .map(|c| (r[c] - l[c]).abs().max((d[c] - u[c]).abs()))
                .fold(0.0f32, f32::max)
                * 255.0
        })
        .collect()
}

/// A pixel's (x, y).
type Pixel = (u32, u32);

/// A block's pixels split by gradient, each part in row order.
struct BlockEdges {
    /// Gradient at least `EDGE_GRADIENT`.
    edges: Vec<Pixel>,
    others: Vec<Pixel>,
    /// The edge pixel of largest gradient (the last of equals).
    strongest: Option<Pixel>,
}

/// Block `b`'s pixels split by the gradients `g` of a view `width` pixels wide.
fn block_edges(g: &[f32], width: u32, b: &Block) -> BlockEdges {
    let mut split = BlockEdges {
        edges: Vec::new(),
        others: Vec::new(),
        strongest: None,
    };
    let mut best = EDGE_GRADIENT;
    for y in b.y0..b.y0 + b.h {
        for x in b.x0..b.x0 + b.w {
            let v = g[(y * width + x) as usize];
            if v >= EDGE_GRADIENT {
                split.edges.push((x, y));
            } else {
                split.others.push((x, y));
            }
            if v >= best {
                (best, split.strongest) = (v, Some((x, y)));
            }
        }
    }
    split
}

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
    let g = gradients(img, width, height);
    blocks(width, height, block)
        .filter_map(|b| block_edges(&g, width, &b).strongest)
        .map(|(x, y)| RayPixel { view, x, y })
        .collect()
}

/// A view's probes: those whose errors estimate its mean squared error, each with the number
/// of pixels it stands for, and those on each block's strongest edge, which judge only the
/// largest error and defects.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewProbes {
    pub strata: Vec<(RayPixel, f64)>,
    pub edges: Vec<RayPixel>,
}

/// The probes of the synthesised view `img` (grid view `view`, `width` x `height`). Without
/// `edge_strata`: `probe_pixels`, each standing for its block. With it, a block that holds
/// both edge pixels (see `EDGE_GRADIENT`) and others is sampled in two strata, a probe at a
/// seeded place among its other pixels and one among its edge pixels, each standing for its
/// stratum's pixels; a block of one kind keeps its one probe. The estimate stays unbiased and
/// its spread falls where the errors gather on edges, as they do for every synthesis method
/// (layered synthesis's refined views hold nearly all their squared error on the 13% of
/// pixels that are edges). Then the strongest edge's probe of each block, as `edge_probes`,
/// where it is not already a probe.
pub fn view_probes(
    img: &[[f32; 4]],
    width: u32,
    height: u32,
    view: usize,
    pattern: ProbePattern,
    edge_strata: bool,
) -> ViewProbes {
    let mut out = ViewProbes {
        strata: Vec::new(),
        edges: Vec::new(),
    };
    if !edge_strata {
        out.strata = probe_pixels(width, height, view, pattern)
            .into_iter()
            .zip(blocks(width, height, pattern.block))
            .map(|(p, b)| (p, f64::from(b.area())))
            .collect();
        return out;
    }
    let g = gradients(img, width, height);
    for b in blocks(width, height, pattern.block) {
        let mut rng = b.rng(view, pattern.seed);
        let r = rng.next_u64();
        let BlockEdges {
            edges,
            others,
            strongest,
        } = block_edges(&g, width, &b);
        let first = out.strata.len();
        if edges.is_empty() || others.is_empty() {
            out.strata.push((b.uniform(view, r), f64::from(b.area())));
        } else {
            // One probe in each stratum, standing for its pixels.
            let r2 = rng.next_u64();
            for (stratum, r) in [(&others, r), (&edges, r2)] {
                let (x, y) = stratum[(r % stratum.len() as u64) as usize];
                out.strata
                    .push((RayPixel { view, x, y }, stratum.len() as f64));
            }
        }
        if let Some((x, y)) = strongest {
            let p = RayPixel { view, x, y };
            if !out.strata[first..].iter().any(|(q, _)| *q == p) {
                out.edges.push(p);
            }
        }
    }
    out
}
