//! Winograd F(4x4, 3x3) for the wide layers (kernels/winograd.comp) and its reference twin.
//! A layer's output is cut into 4 x 4 tiles; per tile and input channel the 6 x 6 input window
//! d becomes V = B^T d B, per output channel the weights g become U = G g G^T (once, on the host,
//! shared by both paths), M = sum over input channels of U * V elementwise, and the tile is
//! y = A^T M A + bias: 36 multiplies per 16 outputs and input channel instead of 144.
//!
//! The reference below computes every value in the kernel's order (each product and sum
//! rounded, the 1-D transforms as written in `bt6` and `at4`, first down the columns and then
//! along the rows, M summed over input channels upwards from 0), so the Vulkan path matches it
//! bit for bit. The result is not the direct convolution's bit for bit (other arithmetic):
//! `tests/net_winograd.rs` bounds the difference.

use serde::Serialize;

use super::graph::Conv;
use super::precision::Precision;

/// Output tile side.
pub const TILE: usize = 4;
/// Positions of the transformed 6 x 6 tile.
pub const POSITIONS: usize = 36;
/// Columns (tiles) one GEMM invocation covers (kernels/winograd.comp gemm_t4c16k).
pub const GEMM_COLUMNS: usize = 4;
/// The GEMM's workgroup widths (invocations), widest first.
pub const GEMM_LANE_WIDTHS: [usize; 4] = [64, 32, 16, 8];
/// Input channels whose weights the GEMM's subgroup shares by shuffles: one per lane, so the
/// GEMM needs subgroups of at least this many lanes.
pub const GEMM_SHARED_CHANNELS: usize = 8;
/// Invocations per GEMM workgroup: the widest whose columns the layer's tiles fill, so that a
/// 32 x 32 layer's 64 tiles are not padded to a 64-lane workgroup's 256 columns (8 lanes at the
/// least: one lavapipe subgroup).
pub fn gemm_lanes(tile_count: usize) -> usize {
    GEMM_LANE_WIDTHS
        .into_iter()
        .find(|&lanes| lanes * GEMM_COLUMNS <= tile_count)
        .unwrap_or(GEMM_LANE_WIDTHS[GEMM_LANE_WIDTHS.len() - 1])
}
/// Adjacent tiles of a row the output transform takes per invocation.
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
}

/// Columns of V's blocks (kernels/winograd.comp v_index): the GEMM's padded columns come in
/// whole blocks (`tiles`: at least 8 lanes of 4 columns).
pub const V_BLOCK: usize = 32;
const _: () = assert!(GEMM_COLUMNS * GEMM_LANE_WIDTHS[GEMM_LANE_WIDTHS.len() - 1] % V_BLOCK == 0);

/// Tiles of a layer and the GEMM columns, padded to whole workgroups of the GEMM.
pub fn tiles(c: &Conv) -> (usize, usize) {
    let t = (c.height / TILE) * (c.width / TILE);
    (t, t.next_multiple_of(GEMM_COLUMNS * gemm_lanes(t)))
}

/// Bytes of V (`cin` rows) or M (`cout` rows) of a layer: 36 x rows x padded tiles, f32.
pub fn scratch_bytes(c: &Conv, rows: usize) -> u64 {
    (POSITIONS * rows * tiles(c).1 * 4) as u64
}

/// Whether Winograd can run layer `c` at `precision`: f32 arithmetic (f16 arithmetic keeps the
/// direct kernel: F(4x4)'s transforms lose too much in f16), input channels in blocks of 8 and
/// output channels in blocks of 16 (the GEMM's), a width in whole groups of 4 tiles and a height
/// in whole tiles (both transforms take 4 adjacent tiles of a row at a time; a layer deep in a
/// network whose width is a multiple of 16 need not be one: 272 gives 34 at the fourth level), at
/// least `min_tiles` tiles (below, the padded GEMM columns waste more than Winograd saves), and
/// V and M within one storage binding (`max_binding`) and one texel view (`max_texels`).
pub fn suits(
    c: &Conv,
    precision: Precision,
    min_tiles: usize,
    max_binding: u64,
    max_texels: u64,
) -> bool {
    let rows = c.cin.max(c.cout);
    precision != Precision::F16Arith
        && c.cin % CHANNEL_BLOCK == 0
        && c.cout % GEMM_OUT_CHANNELS == 0
        && c.width % (TRANSFORM_TILES * TILE) == 0
        && c.height % TILE == 0
        && tiles(c).0 >= min_tiles
        && scratch_bytes(c, rows) <= max_binding
        && scratch_bytes(c, rows) / 4 <= max_texels
}

/// The bytes of V and M that the layers `convs` need: each the largest layer's (None without
/// layers).
pub fn scratch_sizes<'a>(convs: impl Iterator<Item = &'a Conv>) -> Option<(u64, u64)> {
    convs
        .map(|c| (scratch_bytes(c, c.cin), scratch_bytes(c, c.cout)))
        .reduce(|a, b| (a.0.max(b.0), a.1.max(b.1)))
}

/// Device bytes Winograd adds to a network at most (every layer of `min_tiles` tiles or more
/// taking it): V and M for the largest layer, and U's 36 values per weight where there were 9.
pub fn extra_bytes(graph: &super::graph::Graph, min_tiles: usize) -> u64 {
    let chosen = || {
        graph
            .convs
            .iter()
            .filter(move |c| suits(c, Precision::F32, min_tiles, u64::MAX, u64::MAX))
    };
    let (v, m) = scratch_sizes(chosen()).unwrap_or((0, 0));
    let u: u64 = chosen().map(|c| (27 * c.cin * c.cout * 4) as u64).sum();
    v + m + u
}

/// U = G g G^T of weights [cout, cin, 3, 3], as [36][cout][cin] (computed in f64, rounded
/// once to f32: both paths use these values).
pub fn transform_weights(w: &[f32], cout: usize, cin: usize) -> Vec<f32> {
    const G: [[f64; 3]; 6] = [
        [0.25, 0.0, 0.0],
        [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
        [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
        [1.0 / 24.0, 1.0 / 12.0, 1.0 / 6.0],
        [1.0 / 24.0, -1.0 / 12.0, 1.0 / 6.0],
        [0.0, 0.0, 1.0],
    ];
    let mut u = vec![0.0f32; POSITIONS * cout * cin];
    for co in 0..cout {
        for ci in 0..cin {
            let g = &w[(co * cin + ci) * 9..][..9];
            for i in 0..6 {
                for j in 0..6 {
                    let mut s = 0.0f64;
                    for ky in 0..3 {
                        for kx in 0..3 {
                            s += G[i][ky] * f64::from(g[ky * 3 + kx]) * G[j][kx];
                        }
                    }
                    u[((i * 6 + j) * cout + co) * cin + ci] = s as f32;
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

/// V [36][cin][Tp] of an input [cin, H, W] already at the layer's size (upsampled where the
/// layer upsamples): padding columns are 0.
pub fn input_transform(c: &Conv, input: &[f32]) -> Vec<f32> {
    let (h, w) = (c.height, c.width);
    let tw = w / TILE;
    let (t_count, tp) = tiles(c);
    let mut v = vec![0.0f32; POSITIONS * c.cin * tp];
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
                (TILE * (t / tw)) as isize - 1,
                (TILE * (t % tw)) as isize - 1,
            );
            let mut d = [[0.0f32; 6]; 6];
            for (i, row) in d.iter_mut().enumerate() {
                for (j, e) in row.iter_mut().enumerate() {
                    *e = at(ci, y0 + i as isize, x0 + j as isize);
                }
            }
            for j in 0..6 {
                let col = bt6(std::array::from_fn(|i| d[i][j]));
                for (row, e) in d.iter_mut().zip(col) {
                    row[j] = e;
                }
            }
            for (i, row) in d.iter().enumerate() {
                for (j, e) in bt6(*row).into_iter().enumerate() {
                    v[((i * 6 + j) * c.cin + ci) * tp + t] = e;
                }
            }
        }
    }
    v
}

/// M [36][cout][Tp] = U [36][cout][cin] times V [36][cin][Tp], summed over ci upwards.
fn gemm(c: &Conv, u: &[f32], v: &[f32]) -> Vec<f32> {
    let tp = tiles(c).1;
    let mut m = vec![0.0f32; POSITIONS * c.cout * tp];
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
/// `transform_weights`.
pub fn conv(
    c: &Conv,
    input: &[f32],
    u: &[f32],
    bias: &[f32],
    residual: Option<(&[f32], usize)>,
    relu: bool,
) -> (Vec<f32>, Option<Vec<f32>>) {
    let (h, w) = (c.height, c.width);
    let tw = w / TILE;
    let (t_count, tp) = tiles(c);
    let m = gemm(c, u, &input_transform(c, input));
    let mut out = vec![0.0f32; c.cout * h * w];
    let pool = c.pool.is_some();
    let mut pooled = vec![0.0f32; if pool { c.cout * h * w / 4 } else { 0 }];
    for co in 0..c.cout {
        for t in 0..t_count {
            let (y0, x0) = (TILE * (t / tw), TILE * (t % tw));
            let mut mid = [[0.0f32; 6]; 4];
            for j in 0..6 {
                let col = at4(std::array::from_fn(|i| {
                    m[((i * 6 + j) * c.cout + co) * tp + t]
                }));
                for (row, e) in mid.iter_mut().zip(col) {
                    row[j] = e;
                }
            }
            let mut v = [[0.0f32; 4]; 4];
            for (i, row) in mid.iter().enumerate() {
                for (j, r) in at4(*row).into_iter().enumerate() {
                    let a = r + bias[co];
                    let mut e = if !relu || a > 0.0 { a } else { 0.0 };
                    let at = (co * h + y0 + i) * w + x0 + j;
                    if let Some((res, rc)) = residual {
                        e += res[(co % rc) * h * w + (y0 + i) * w + x0 + j];
                    }
                    v[i][j] = e;
                    out[at] = e;
                }
            }
            if pool {
                for (pi, pj) in [(0, 0), (0, 2), (2, 0), (2, 2)] {
                    let p =
                        ((v[pi][pj] + v[pi][pj + 1]) + (v[pi + 1][pj] + v[pi + 1][pj + 1])) * 0.25;
                    pooled[(co * (h / 2) + (y0 + pi) / 2) * (w / 2) + (x0 + pj) / 2] = p;
                }
            }
        }
    }
    (out, pool.then_some(pooled))
}
