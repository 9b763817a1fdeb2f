//! Winograd F(4x4, 3x3) and F(6x6, 3x3) for the wide layers (kernels/winograd.comp,
//! kernels/winograd6.comp) and their reference twin. A layer's output is cut into 4 x 4 (6 x 6)
//! tiles; per tile and input channel the 6 x 6 (8 x 8) input window d becomes V = B^T d B, per
//! output channel the weights g become U = G g G^T (once, on the host, shared by both paths),
//! M = sum over input channels of U * V elementwise, and the tile is y = A^T M A + bias: 36
//! multiplies per 16 outputs (64 per 36) and input channel instead of 144 (324).
//!
//! The reference below computes every value in the kernels' order (each product and sum
//! rounded, the 1-D transforms as written in `bt6` and `at4` (`bt8`, `at6`), first down the columns and then
//! along the rows, M summed over input channels upwards from 0), so the Vulkan path matches it
//! bit for bit. The result is not the direct convolution's bit for bit (other arithmetic):
//! `tests/suite/net_winograd.rs` bounds the difference.

use serde::Serialize;

use super::graph::Conv;
use super::precision::Precision;

/// The two Winograd variants: F(4x4, 3x3) and F(6x6, 3x3). F(6x6) takes 64 multiplies per 36
/// outputs and input channel where F(4x4) takes 36 per 16 (21% fewer), but 6 divides none of
/// the layers' widths: its edge tiles are partial (the outputs past the image are computed and
/// dropped), and its transforms multiply by up to 32, so it rounds more (tests/suite/net_winograd.rs
/// bounds both).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Tile {
    F4,
    F6,
}

impl Tile {
    /// Both variants, F(4x4) first (`choose` prefers it on ties).
    pub const ALL: [Tile; 2] = [Tile::F4, Tile::F6];

    /// Output tile side.
    pub const fn side(self) -> usize {
        match self {
            Tile::F4 => 4,
            Tile::F6 => 6,
        }
    }

    /// Side of the transformed tile (the input window).
    pub const fn window(self) -> usize {
        self.side() + 2
    }

    /// Positions of the transformed tile: the GEMMs per layer.
    pub const fn positions(self) -> usize {
        self.window() * self.window()
    }
}

/// Columns (tiles) one GEMM invocation covers (kernels/winograd.comp gemm_t4c16k).
pub const GEMM_COLUMNS: usize = 4;
/// The GEMM's workgroup widths (invocations), widest first.
pub const GEMM_LANE_WIDTHS: [usize; 4] = [64, 32, 16, 8];
/// Input channels whose weights the GEMM's subgroup shares by shuffles: one per lane, so the
/// GEMM needs subgroups of at least this many lanes.
pub const GEMM_SHARED_CHANNELS: usize = 8;
/// Invocations per GEMM workgroup: of the widths that pad the layer's tiles to the fewest
/// columns, the widest (so that a 32 x 32 layer's 64 tiles are not padded to a 64-lane
/// workgroup's 256 columns, nor F(6x6)'s 1892 tiles at 256 x 256 to 2048; 8 lanes at the least:
/// one lavapipe subgroup).
pub fn gemm_lanes(tile_count: usize) -> usize {
    GEMM_LANE_WIDTHS
        .into_iter()
        .min_by_key(|&lanes| tile_count.next_multiple_of(GEMM_COLUMNS * lanes))
        .unwrap_or(GEMM_LANE_WIDTHS[GEMM_LANE_WIDTHS.len() - 1])
}
/// Tiles of a layer the transforms take per invocation: 4 adjacent ones of a row (F(4x4)), or
/// 2 pairs of adjacent ones (F(6x6): its rows of tiles are padded to an even count, not to 4).
pub const TRANSFORM_TILES: usize = 4;
/// Output channels per GEMM invocation (gemm_t4c16k).
pub const GEMM_OUT_CHANNELS: usize = 16;
/// Input channels the GEMM steps through at a time.
pub const CHANNEL_BLOCK: usize = 8;

/// How a convolution is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// kernels/conv3x3.comp: 9 multiplies per output and input channel.
    Direct,
    /// kernels/winograd.comp, F(4x4, 3x3).
    Winograd,
    /// kernels/winograd6.comp's transforms with winograd.comp's GEMM, F(6x6, 3x3).
    Winograd6,
}

impl Algo {
    /// The Winograd variant, None for the direct convolution.
    pub fn tile(self) -> Option<Tile> {
        match self {
            Algo::Direct => None,
            Algo::Winograd => Some(Tile::F4),
            Algo::Winograd6 => Some(Tile::F6),
        }
    }

    fn of(tile: Tile) -> Self {
        match tile {
            Tile::F4 => Algo::Winograd,
            Tile::F6 => Algo::Winograd6,
        }
    }
}

/// Columns of V's blocks (kernels/winograd.comp v_index): the GEMM's padded columns come in
/// whole blocks (`tiles`: at least 8 lanes of 4 columns).
pub const V_BLOCK: usize = 32;
const _: () = assert!(GEMM_COLUMNS * GEMM_LANE_WIDTHS[GEMM_LANE_WIDTHS.len() - 1] % V_BLOCK == 0);

/// The layer's tiles as (rows, columns): F(4x4) in whole tiles; F(6x6) enough to cover the
/// image, the columns rounded up to an even count (the transforms' pairs).
pub fn grid(c: &Conv, tile: Tile) -> (usize, usize) {
    match tile {
        Tile::F4 => (c.height / 4, c.width / 4),
        Tile::F6 => (
            c.height.div_ceil(6),
            c.width.div_ceil(6).next_multiple_of(2),
        ),
    }
}

/// Tiles of a layer (numbered row by row) and the GEMM columns, padded to whole workgroups of
/// the GEMM.
pub fn tiles(c: &Conv, tile: Tile) -> (usize, usize) {
    let (rows, cols) = grid(c, tile);
    let t = rows * cols;
    (t, t.next_multiple_of(GEMM_COLUMNS * gemm_lanes(t)))
}

/// Bytes of V (`cin` rows) or M (`cout` rows) of a layer: positions x rows x padded tiles, f32.
pub fn scratch_bytes(c: &Conv, tile: Tile, rows: usize) -> u64 {
    (tile.positions() * rows * tiles(c, tile).1 * 4) as u64
}

/// The GEMM's multiply-adds per input and output channel pair: what decides between the two
/// variants.
fn gemm_work(c: &Conv, tile: Tile) -> usize {
    tile.positions() * tiles(c, tile).1
}

/// Whether Winograd `tile` can run layer `c` at `precision`: f32 arithmetic (f16 arithmetic
/// keeps the direct kernel: the transforms lose too much in f16), input channels in blocks of
/// 8 and output channels in blocks of 16 (the GEMM's), at least `min_tiles` 4 x 4 tiles' worth
/// of pixels (below, the padded GEMM columns waste more than Winograd saves), V and M within
/// one storage binding (`max_binding`) and one texel view (`max_texels`), and the tile's
/// geometry: F(4x4) a width in whole groups of 4 tiles and a height in whole tiles (both
/// transforms take 4 adjacent tiles of a row at a time; a layer deep in a network whose width
/// is a multiple of 16 need not be one: 272 gives 34 at the fourth level); F(6x6) a width in
/// whole 8-pixel groups (its stores are 4-vectors of pixels, its pooled ones pairs, its
/// upsampled source 4-vectors too) and an even height.
pub fn suits(
    c: &Conv,
    precision: Precision,
    tile: Tile,
    min_tiles: usize,
    max_binding: u64,
    max_texels: u64,
) -> bool {
    let rows = c.cin.max(c.cout);
    let geometry = match tile {
        Tile::F4 => c.width % (TRANSFORM_TILES * 4) == 0 && c.height % 4 == 0,
        Tile::F6 => c.width % 8 == 0 && c.height % 2 == 0,
    };
    precision != Precision::F16Arith
        && geometry
        && c.cin % CHANNEL_BLOCK == 0
        && c.cout % GEMM_OUT_CHANNELS == 0
        && c.height * c.width / 16 >= min_tiles
        && scratch_bytes(c, tile, rows) <= max_binding
        && scratch_bytes(c, tile, rows) / 4 <= max_texels
}

/// How layer `c` is computed: of the Winograd variants in `tiles` that suit it (`suits`), the
/// one with the least GEMM work (padding included; F(4x4) on a tie), else direct. F(6x6) wins
/// at 128 x 128 and up (at 256 x 256 122,880 against 147,456 multiply-adds per channel pair),
/// F(4x4) below (at 64 x 64 F(6x6)'s partial and padding tiles cost more than it saves).
pub fn choose(
    c: &Conv,
    precision: Precision,
    tiles: &[Tile],
    min_tiles: usize,
    max_binding: u64,
    max_texels: u64,
) -> Algo {
    tiles
        .iter()
        .filter(|&&t| suits(c, precision, t, min_tiles, max_binding, max_texels))
        .min_by_key(|&&t| gemm_work(c, t))
        .map_or(Algo::Direct, |&t| Algo::of(t))
}

/// The bytes of V and M that the layers `convs` need with their variants: each the largest
/// layer's (None without layers).
pub fn scratch_sizes<'a>(convs: impl Iterator<Item = (&'a Conv, Tile)>) -> Option<(u64, u64)> {
    convs
        .map(|(c, t)| (scratch_bytes(c, t, c.cin), scratch_bytes(c, t, c.cout)))
        .reduce(|a, b| (a.0.max(b.0), a.1.max(b.1)))
}

/// Device bytes Winograd adds to a network at most, whichever variant each layer of
/// `min_tiles` tiles or more takes (the device's tuning decides): V and M for the largest
/// layer in either variant, and per layer U's positions per weight where there were 9, in the
/// larger variant that suits it.
pub fn extra_bytes(graph: &super::graph::Graph, min_tiles: usize) -> u64 {
    fn variants(c: &Conv, min_tiles: usize) -> impl Iterator<Item = Tile> + '_ {
        Tile::ALL
            .into_iter()
            .filter(move |&t| suits(c, Precision::F32, t, min_tiles, u64::MAX, u64::MAX))
    }
    let all = graph
        .convs
        .iter()
        .flat_map(|c| variants(c, min_tiles).map(move |t| (c, t)));
    let (v, m) = scratch_sizes(all).unwrap_or((0, 0));
    let u: u64 = graph
        .convs
        .iter()
        .map(|c| {
            variants(c, min_tiles)
                .map(|t| ((t.positions() - 9) * c.cin * c.cout * 4) as u64)
                .max()
                .unwrap_or(0)
        })
        .sum();
    v + m + u
}

/// U = G g G^T of weights [cout, cin, 3, 3], as [positions][cout][cin] (computed in f64,
/// rounded once to f32: both paths use these values).
pub fn transform_weights(tile: Tile, w: &[f32], cout: usize, cin: usize) -> Vec<f32> {
    const G4: [[f64; 3]; 6] = [
        [0.25, 0.0, 0.0],
        [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
        [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
        [1.0 / 24.0, 1.0 / 12.0, 1.0 / 6.0],
        [1.0 / 24.0, -1.0 / 12.0, 1.0 / 6.0],
        [0.0, 0.0, 1.0],
    ];
    // Points 0, 1, -1, 1/2, -1/2, 2, -2 and infinity, as `bt8` and `at6`.
    const G6: [[f64; 3]; 8] = [
        [1.0, 0.0, 0.0],
        [-2.0 / 9.0, -2.0 / 9.0, -2.0 / 9.0],
        [-2.0 / 9.0, 2.0 / 9.0, -2.0 / 9.0],
        [1.0 / 90.0, 1.0 / 45.0, 2.0 / 45.0],
        [1.0 / 90.0, -1.0 / 45.0, 2.0 / 45.0],
        [32.0 / 45.0, 16.0 / 45.0, 8.0 / 45.0],
        [32.0 / 45.0, -16.0 / 45.0, 8.0 / 45.0],
        [0.0, 0.0, 1.0],
    ];
    let g_rows: &[[f64; 3]] = match tile {
        Tile::F4 => &G4,
        Tile::F6 => &G6,
    };
    let n = tile.window();
    let mut u = vec![0.0f32; tile.positions() * cout * cin];
    for co in 0..cout {
        for ci in 0..cin {
            let g = &w[(co * cin + ci) * 9..][..9];
            for i in 0..n {
                for j in 0..n {
                    let mut s = 0.0f64;
                    for ky in 0..3 {
                        for kx in 0..3 {
                            s += g_rows[i][ky] * f64::from(g[ky * 3 + kx]) * g_rows[j][kx];
                        }
                    }
                    u[((i * n + j) * cout + co) * cin + ci] = s as f32;
                }
            }
        }
    }
    u
}

/// B^T applied to 6 values (kernels/winograd.comp `bt6`).
fn bt6(d: [f32; 6]) -> [f32; 6] {
    [
        (4.0 * d[0] - 5.0 * d[2]) + d[4],
        (d[3] + d[4]) - 4.0 * (d[1] + d[2]),
        (d[4] - d[3]) + 4.0 * (d[1] - d[2]),
        (d[4] - d[2]) + 2.0 * (d[3] - d[1]),
        (d[4] - d[2]) - 2.0 * (d[3] - d[1]),
        (4.0 * d[1] - 5.0 * d[3]) + d[5],
    ]
}

/// B^T of F(6x6) applied to 8 values (kernels/winograd6.comp `bt8`): the rows of the points
/// 1 and -1, 1/2 and -1/2, 2 and -2 share their even and odd parts.
fn bt8(d: [f32; 8]) -> [f32; 8] {
    let e1 = (d[2] + d[6]) - 4.25 * d[4];
    let o1 = (d[1] + d[5]) - 4.25 * d[3];
    let e2 = (d[6] + 0.25 * d[2]) - 1.25 * d[4];
    let o2 = (0.5 * d[1] - 2.5 * d[3]) + 2.0 * d[5];
    let e3 = d[6] + 4.0 * (d[2] - 1.25 * d[4]);
    let o3 = (2.0 * d[1] - 2.5 * d[3]) + 0.5 * d[5];
    [
        (d[0] - d[6]) + 5.25 * (d[4] - d[2]),
        e1 + o1,
        e1 - o1,
        e2 + o2,
        e2 - o2,
        e3 + o3,
        e3 - o3,
        (d[7] - d[1]) + 5.25 * (d[3] - d[5]),
    ]
}

/// A^T applied to 6 values (kernels/winograd.comp `at4`).
fn at4(m: [f32; 6]) -> [f32; 4] {
    let (s12, d12) = (m[1] + m[2], m[1] - m[2]);
    let (s34, d34) = (m[3] + m[4], m[3] - m[4]);
    [
        (m[0] + s12) + s34,
        d12 + 2.0 * d34,
        s12 + 4.0 * s34,
        (d12 + 8.0 * d34) + m[5],
    ]
}

/// A^T of F(6x6) applied to 8 values (kernels/winograd6.comp `at6`).
fn at6(m: [f32; 8]) -> [f32; 6] {
    let (a1, s1) = (m[1] + m[2], m[1] - m[2]);
    let (a2, s2) = (m[3] + m[4], m[3] - m[4]);
    let (a3, s3) = (m[5] + m[6], m[5] - m[6]);
    [
        ((m[0] + a1) + a2) + a3,
        (s1 + 2.0 * s2) + 0.5 * s3,
        (a1 + 4.0 * a2) + 0.25 * a3,
        (s1 + 8.0 * s2) + 0.125 * s3,
        (a1 + 16.0 * a2) + 0.0625 * a3,
        ((s1 + 32.0 * s2) + 0.03125 * s3) + m[7],
    ]
}

/// The first M values of `a`, zeros past its N.
fn resize<const N: usize, const M: usize>(a: [f32; N]) -> [f32; M] {
    std::array::from_fn(|i| if i < N { a[i] } else { 0.0 })
}

/// The input transform's 1-D step of `tile` on the first `tile.window()` values.
fn bt(tile: Tile, d: [f32; 8]) -> [f32; 8] {
    match tile {
        Tile::F4 => resize(bt6(resize(d))),
        Tile::F6 => bt8(d),
    }
}

/// The output transform's 1-D step of `tile`: `tile.window()` values to `tile.side()`.
fn at(tile: Tile, m: [f32; 8]) -> [f32; 6] {
    match tile {
        Tile::F4 => resize(at4(resize(m))),
        Tile::F6 => at6(m),
    }
}

/// V [positions][cin][Tp] of an input [cin, H, W] already at the layer's size (upsampled where
/// the layer upsamples): padding columns are 0, so are window pixels outside the image.
pub fn input_transform(c: &Conv, tile: Tile, input: &[f32]) -> Vec<f32> {
    let (h, w) = (c.height, c.width);
    let (n, side) = (tile.window(), tile.side());
    let tw = grid(c, tile).1;
    let (t_count, tp) = tiles(c, tile);
    let mut v = vec![0.0f32; tile.positions() * c.cin * tp];
    let at = |ci: usize, y: isize, x: isize| {
        if y < 0 || x < 0 || y >= h as isize || x >= w as isize {
            0.0
        } else {
            input[(ci * h + y as usize) * w + x as usize]
        }
    };
    for ci in 0..c.cin {
        for t in 0..t_count {
            let (y0, x0) = (
                (side * (t / tw)) as isize - 1,
                (side * (t % tw)) as isize - 1,
            );
            let mut d = [[0.0f32; 8]; 8];
            for (i, row) in d.iter_mut().enumerate().take(n) {
                for (j, e) in row.iter_mut().enumerate().take(n) {
                    *e = at(ci, y0 + i as isize, x0 + j as isize);
                }
            }
            for j in 0..n {
                let col = bt(tile, std::array::from_fn(|i| d[i][j]));
                for (row, e) in d.iter_mut().zip(col).take(n) {
                    row[j] = e;
                }
            }
            for (i, row) in d.iter().enumerate().take(n) {
                for (j, e) in bt(tile, *row).into_iter().enumerate().take(n) {
                    v[((i * n + j) * c.cin + ci) * tp + t] = e;
                }
            }
        }
    }
    v
}

/// M [positions][cout][Tp] = U [positions][cout][cin] times V [positions][cin][Tp], summed over
/// ci upwards.
fn gemm(c: &Conv, tile: Tile, u: &[f32], v: &[f32]) -> Vec<f32> {
    let tp = tiles(c, tile).1;
    let mut m = vec![0.0f32; tile.positions() * c.cout * tp];
    crate::parallel::for_each_chunk(&mut m, tp, |row, acc| {
        let (xi, co) = (row / c.cout, row % c.cout);
        for ci in 0..c.cin {
            let a = u[(xi * c.cout + co) * c.cin + ci];
            let b = &v[(xi * c.cin + ci) * tp..][..tp];
            for (s, x) in acc.iter_mut().zip(b) {
                *s += a * *x;
            }
        }
    });
    m
}

/// One Winograd convolution, as `reference::conv` returns it: the f32 outputs (before storage
/// rounding), full size and pooled. `input` is at the layer's size; `u` from
/// `transform_weights` of the same `tile`. Outputs of partial tiles past the image are
/// dropped.
pub fn conv(
    c: &Conv,
    tile: Tile,
    input: &[f32],
    u: &[f32],
    bias: &[f32],
    residual: Option<(&[f32], usize)>,
    relu: bool,
) -> (Vec<f32>, Option<Vec<f32>>) {
    let (h, w) = (c.height, c.width);
    let (n, side) = (tile.window(), tile.side());
    let tw = grid(c, tile).1;
    let (t_count, tp) = tiles(c, tile);
    let m = gemm(c, tile, u, &input_transform(c, tile, input));
    let mut out = vec![0.0f32; c.cout * h * w];
    let pool = c.pool.is_some();
    let mut pooled = vec![0.0f32; if pool { c.cout * h * w / 4 } else { 0 }];
    for co in 0..c.cout {
        for t in 0..t_count {
            let (y0, x0) = (side * (t / tw), side * (t % tw));
            let mut mid = [[0.0f32; 8]; 6];
            for j in 0..n {
                let col = at(
                    tile,
                    std::array::from_fn(|i| {
                        if i < n {
                            m[((i * n + j) * c.cout + co) * tp + t]
                        } else {
                            0.0
                        }
                    }),
                );
                for (row, e) in mid.iter_mut().zip(col).take(side) {
                    row[j] = e;
                }
            }
            let mut v = [[0.0f32; 6]; 6];
            for (i, row) in mid.iter().enumerate().take(side) {
                for (j, r) in at(tile, *row).into_iter().enumerate().take(side) {
                    let (y, x) = (y0 + i, x0 + j);
                    if y >= h || x >= w {
                        continue;
                    }
                    let a = r + bias[co];
                    let mut e = if !relu || a > 0.0 { a } else { 0.0 };
                    if let Some((res, rc)) = residual {
                        e += res[(co % rc) * h * w + y * w + x];
                    }
                    v[i][j] = e;
                    out[(co * h + y) * w + x] = e;
                }
            }
            if pool {
                for pi in (0..side).step_by(2) {
                    for pj in (0..side).step_by(2) {
                        let (y, x) = (y0 + pi, x0 + pj);
                        if y >= h || x >= w {
                            continue;
                        }
                        let p = ((v[pi][pj] + v[pi][pj + 1]) + (v[pi + 1][pj] + v[pi + 1][pj + 1]))
                            * 0.25;
                        pooled[(co * (h / 2) + y / 2) * (w / 2) + x / 2] = p;
                    }
                }
            }
        }
    }
    (out, pool.then_some(pooled))
}
