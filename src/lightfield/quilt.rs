//! Quilts: one image of tiled views, as light-field displays take them. View 0 (the leftmost
//! camera) is the bottom-left tile; views run left to right, then upwards. The file name
//! carries the layout: `NAME_qs{columns}x{rows}a{aspect}.png`, the aspect a view's width /
//! height. For a grid rig the tiles follow the cameras: the bottom camera row first.

use serde::Serialize;

use crate::render::Rig;

/// A quilt's layout for one rig.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Quilt {
    pub columns: u32,
    pub rows: u32,
    /// A tile's pixels: a view's.
    pub tile_width: u32,
    pub tile_height: u32,
    /// A view's width / height, as the file name gives it.
    pub aspect: f32,
    /// The rig's view in each tile, tile 0 at the bottom left, left to right, then upwards.
    pub view_order: Vec<usize>,
}

impl Quilt {
    /// The quilt of `rig`'s views in `layout` (columns, rows), which must hold every view
    /// exactly; None: a grid's own layout, or for a row the layout whose image is nearest to
    /// square.
    pub fn for_rig(rig: &Rig, layout: Option<[u32; 2]>) -> Result<Self, String> {
        let n = rig.view_count() as u32;
        let [columns, rows] = match layout {
            Some(l) => l,
            None if rig.rows > 1 && rig.cols > 1 => [rig.cols, rig.rows],
            None => nearest_square(n, rig.width, rig.height),
        };
        if u64::from(columns) * u64::from(rows) != u64::from(n) {
            return Err(format!(
                "a quilt of {columns} x {rows} tiles does not hold the {n} views of the {} rig",
                rig.layout_name()
            ));
        }
        let (qw, qh) = (
            u64::from(columns) * u64::from(rig.width),
            u64::from(rows) * u64::from(rig.height),
        );
        if qw > 16384 || qh > 16384 {
            return Err(format!(
                "a {columns} x {rows} quilt of {}x{} views is {qw}x{qh} pixels; at most 16384 a side",
                rig.width, rig.height
            ));
        }
        let [tx, ty] = rig.tan_half();
        // Cameras bottom row first, each row left to right: a row rig's views in order.
        let cols = rig.cols as usize;
        let view_order = (0..n as usize)
            .map(|q| (rig.rows as usize - 1 - q / cols) * cols + q % cols)
            .collect();
        Ok(Quilt {
            columns,
            rows,
            tile_width: rig.width,
            tile_height: rig.height,
            aspect: tx / ty,
            view_order,
        })
    }

    /// The quilt image's width and height.
    pub fn size(&self) -> [u32; 2] {
        [self.columns * self.tile_width, self.rows * self.tile_height]
    }

    /// Bytes of the RGBA8 quilt image.
    pub fn bytes(&self) -> usize {
        let [w, h] = self.size();
        w as usize * h as usize * 4
    }

    /// `STEM_qs{columns}x{rows}a{aspect}.png`, the aspect to 4 decimals without trailing zeros.
    pub fn file_name(&self, stem: &str) -> String {
        let a = format!("{:.4}", self.aspect);
        let a = a.trim_end_matches('0').trim_end_matches('.');
        format!("{stem}_qs{}x{}a{a}.png", self.columns, self.rows)
    }

    /// Fills `out` (RGBA8, `bytes()` long, top image row first) with `views` (premultiplied RGBA
    /// per rig view, each tile_height x tile_width, row 0 at the top) composited over black;
    /// a missing view's tile is black.
    pub fn fill(&self, views: &[Option<&[[f32; 4]]>], out: &mut [u8]) -> Result<(), String> {
        if out.len() != self.bytes() {
            return Err(format!(
                "the quilt buffer holds {} bytes; a {} x {} quilt of {}x{} tiles needs {}",
                out.len(),
                self.columns,
                self.rows,
                self.tile_width,
                self.tile_height,
                self.bytes()
            ));
        }
        let (tw, th) = (self.tile_width as usize, self.tile_height as usize);
        let stride = self.columns as usize * tw * 4;
        out.fill(0);
        for px in out.chunks_exact_mut(4) {
            px[3] = 255;
        }
        for (q, &v) in self.view_order.iter().enumerate() {
            let Some(Some(view)) = views.get(v) else {
                continue;
            };
            if view.len() != tw * th {
                return Err(format!(
                    "view {v} has {} pixels; a tile has {}",
                    view.len(),
                    tw * th
                ));
            }
            let col = q % self.columns as usize;
            let row_from_top = self.rows as usize - 1 - q / self.columns as usize;
            for y in 0..th {
                let o = (row_from_top * th + y) * stride + col * tw * 4;
                for (x, p) in view[y * tw..(y + 1) * tw].iter().enumerate() {
                    let d = &mut out[o + x * 4..o + x * 4 + 3];
                    for c in 0..3 {
                        d[c] = super::to_u8(p[c]);
                    }
                }
            }
        }
        Ok(())
    }
}

/// The columns x rows (their product `n`) whose quilt of `w` x `h` tiles is nearest to square;
/// of two equally near, the one with more columns.
fn nearest_square(n: u32, w: u32, h: u32) -> [u32; 2] {
    (1..=n)
        .filter(|c| n % c == 0)
        .map(|c| [c, n / c])
        .min_by(|a, b| {
            // The longer side over the shorter, compared exactly as fractions.
            let sides = |[c, r]: [u32; 2]| {
                let (x, y) = (u64::from(c * w), u64::from(r * h));
                (x.max(y), x.min(y))
            };
            let ((la, sa), (lb, sb)) = (sides(*a), sides(*b));
            (la * sb).cmp(&(lb * sa)).then(b[0].cmp(&a[0]))
        })
        .unwrap_or([n, 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_takes_the_quilt_nearest_to_square() {
        assert_eq!(nearest_square(48, 420, 560), [8, 6]);
        assert_eq!(nearest_square(45, 100, 100), [9, 5]);
        assert_eq!(nearest_square(7, 10, 10), [7, 1]);
        assert_eq!(nearest_square(1, 10, 10), [1, 1]);
    }

    #[test]
    fn the_aspect_in_the_name_has_no_trailing_zeros() {
        let q = |aspect| Quilt {
            columns: 8,
            rows: 6,
            tile_width: 1,
            tile_height: 1,
            aspect,
            view_order: Vec::new(),
        };
        assert_eq!(q(0.75).file_name("head"), "head_qs8x6a0.75.png");
        assert_eq!(q(1.0).file_name("x"), "x_qs8x6a1.png");
        assert_eq!(q(16.0 / 9.0).file_name("x"), "x_qs8x6a1.7778.png");
    }
}
