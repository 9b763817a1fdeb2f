//! Tile flags of the source layers (`kernels/layer_tiles.comp` and its twin): which 8 x 8 tiles
//! of each layer image hold anything, so that the reprojection skips the texel fetches of
//! footprints that read only zeros. Skipping changes no result: a footprint of zeros adds exactly
//! zero to the blend (its weight still counts). From the flags, per target tile, the range of
//! layers in which any of its blocks may read anything: the reprojection's layer loop runs over
//! that range alone, since every other layer adds exactly zero.

use super::taps::{Interpolation, Reprojection};

/// Tile side, pixels.
pub const TILE: usize = 8;

/// Tiles across and down an image of `w` x `h`.
pub fn tile_counts(w: usize, h: usize) -> [usize; 2] {
    [w.div_ceil(TILE), h.div_ceil(TILE)]
}

/// The texels a tile's flag covers before its corner and after its end: bilinear footprints
/// reach 1 texel right and down of their top-left texel, Catmull-Rom ones 1 before and 2 after.
pub fn tile_margins(interpolation: Interpolation) -> [usize; 2] {
    match interpolation {
        Interpolation::Bilinear => [0, 1],
        Interpolation::CatmullRom => [1, 2],
    }
}

/// Per layer image ([source][layer] of `px` pixels, `layer_count` a source) and pixel: the alpha
/// of the source's layers in front of it, composited in order (0 for the first layer). The twin
/// of `kernels/layer_tiles.comp`'s front pass.
pub fn layer_front_alpha(layers: &[[f32; 4]], px: usize, layer_count: usize) -> Vec<f32> {
    let mut front = vec![0.0f32; layers.len()];
    for s in 0..layers.len() / (px * layer_count) {
        for p in 0..px {
            let mut u = 0.0f32;
            for k in 0..layer_count {
                let i = (s * layer_count + k) * px + p;
                front[i] = u;
                u += (1.0 - u) * layers[i][3];
            }
        }
    }
    front
}

/// Per layer image (`images` of `w` x `h`, back to back) and tile: 1.0 when any pixel of the
/// block from `margins[0]` before the tile's corner to `margins[1]` after its end, clamped to the
/// image, is non-zero; else 0.0.
pub fn layer_tile_flags(
    layers: &[[f32; 4]],
    w: usize,
    h: usize,
    images: usize,
    margins: [usize; 2],
) -> Vec<f32> {
    let [tx, ty] = tile_counts(w, h);
    let mut flags = vec![0.0f32; images * tx * ty];
    for (i, f) in flags.iter_mut().enumerate() {
        let (img, t) = (i / (tx * ty), i % (tx * ty));
        let (x0, y0) = ((t % tx) * TILE, (t / tx) * TILE);
        let base = img * w * h;
        let [before, after] = margins;
        let xs = x0.saturating_sub(before)..=(x0 + TILE - 1 + after).min(w - 1);
        let set = (y0.saturating_sub(before)..=(y0 + TILE - 1 + after).min(h - 1))
            .any(|y| xs.clone().any(|x| layers[base + y * w + x] != [0.0; 4]));
        *f = f32::from(u8::from(set));
    }
    flags
}

/// Pixels of a row that one invocation of the reprojection takes: a block.
pub const BLOCK: usize = 4;
/// Rows of blocks that one invocation takes, sharing the texel rows their footprints have in
/// common; each row's block is tested and skipped on its own, so the views do not depend on it.
/// It divides `TILE`: an invocation's pixels lie in one target tile.
pub const BLOCK_ROWS: usize = 4;
const _: () = assert!(TILE % BLOCK_ROWS == 0);

/// Whether the reprojection skips source `s`'s layer `k` for the block of target pixel (x, y)
/// of target slot `target`: the tiles (`flags`, `layer_tile_flags`) of the clamped, shifted
/// top-left texels of the block's first and fifth pixel are both empty, so its footprints read
/// only zeros.
pub fn block_reads_nothing(
    r: &Reprojection,
    flags: &[f32],
    target: usize,
    s: usize,
    k: usize,
    x: u32,
    y: u32,
) -> bool {
    let (w, h) = (r.source_width as i32, r.source_height as i32);
    let [stx, sty] = tile_counts(w as usize, h as usize);
    let tap = r.tap(target, s, k);
    let x0 = (x as usize / BLOCK * BLOCK) as i32 + tap.offset[0];
    let ya = (y as i32 + tap.offset[1]).clamp(0, h - 1) as usize;
    let row = ((s * r.layers as usize + k) * sty + ya / TILE) * stx;
    let c0 = x0.clamp(0, w - 1) as usize;
    let c4 = (x0 + BLOCK as i32).clamp(0, w - 1) as usize;
    flags[row + c0 / TILE] == 0.0 && flags[row + c4 / TILE] == 0.0
}

/// Entries of `layer_ranges` for `r`: one per target and tile of a target view.
pub fn layer_ranges_len(r: &Reprojection) -> usize {
    let [tx, ty] = tile_counts(r.width as usize, r.height as usize);
    r.targets.len() * tx * ty
}

/// Per target slot of `r` and `TILE` x `TILE` tile of a target view ([target][tile y][tile x]):
/// the first layer and one past the last in which, for some source, `flags` (the sources' tile
/// flags, `layer_tile_flags`) are set at a tile that one of the tile's 4-pixel blocks tests (the
/// tiles of the clamped, shifted top-left texels of a block's first and fifth pixel, on each of
/// its rows); [0, 0] where there is none. The span of those texels is bounded by its corners,
/// since clamping is monotone: at most 2 x 2 source tiles a source and layer.
pub fn layer_ranges(r: &Reprojection, flags: &[f32]) -> Vec<[f32; 2]> {
    let (w, h) = (r.source_width as i32, r.source_height as i32);
    let [stx, sty] = tile_counts(w as usize, h as usize);
    let [ttx, tty] = tile_counts(r.width as usize, r.height as usize);
    let n = r.layers as usize;
    let t = TILE as i32;
    let flag = |image: usize, x: i32, y: i32| {
        flags[(image * sty + (y / t) as usize) * stx + (x / t) as usize] != 0.0
    };
    (0..layer_ranges_len(r))
        .map(|i| {
            let (target, tile) = (i / (ttx * tty), i % (ttx * tty));
            let (x0, y0) = ((tile % ttx) as i32 * t, (tile / ttx) as i32 * t);
            let set = |k: usize| {
                (0..r.source_count).any(|s| {
                    let tap = r.tap(target, s, k);
                    let xa = (x0 + tap.offset[0]).clamp(0, w - 1);
                    let xb = (x0 + t + tap.offset[0]).clamp(0, w - 1);
                    let ya = (y0 + tap.offset[1]).clamp(0, h - 1);
                    let yb = (y0 + t - 1 + tap.offset[1]).clamp(0, h - 1);
                    let image = s * n + k;
                    flag(image, xa, ya)
                        || flag(image, xb, ya)
                        || flag(image, xa, yb)
                        || flag(image, xb, yb)
                })
            };
            match ((0..n).find(|&k| set(k)), (0..n).rev().find(|&k| set(k))) {
                (Some(first), Some(last)) => [first as f32, (last + 1) as f32],
                _ => [0.0, 0.0],
            }
        })
        .collect()
}
