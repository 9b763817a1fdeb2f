//! Tile flags of the source layers (`kernels/layer_tiles.comp` and its twin): which 8 x 8 tiles
//! of each layer image hold anything, so that the reprojection skips the texel fetches of
//! footprints that read only zeros. Skipping changes no result: a footprint of zeros adds exactly
//! zero to the blend (its weight still counts).

use super::taps::Interpolation;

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
