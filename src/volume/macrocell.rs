//! The macro-cell grid (after Open VKL): the value range of each 16^3 cell, with a one-voxel
//! border on every side so every trilinear sample taken inside the cell is covered. This is the
//! reference twin of `kernels/macrocell.comp`.

use super::Volume;

/// Voxels per cell edge.
pub const CELL_SIZE: usize = 8;

/// Per-cell (min, max) of the normalised voxels, x fastest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CellGrid {
    pub cells: [usize; 3],
    pub ranges: Vec<[u32; 2]>,
}

/// Cells along each axis for a volume of `dims`.
pub fn cell_counts(dims: [usize; 3]) -> [usize; 3] {
    dims.map(|d| d.div_ceil(CELL_SIZE))
}

impl CellGrid {
    /// Builds the grid on the CPU.
    pub fn build(volume: &Volume) -> Self {
        let cells = cell_counts(volume.dims);
        let [nx, ny, nz] = volume.dims;
        let mut ranges = vec![[0u32; 2]; cells[0] * cells[1] * cells[2]];
        crate::parallel::for_each_chunk(&mut ranges, cells[0] * cells[1], |cz, layer| {
            for cy in 0..cells[1] {
                for cx in 0..cells[0] {
                    let lo = |c: usize| (c * CELL_SIZE).saturating_sub(1);
                    let hi = |c: usize, n: usize| (c * CELL_SIZE + CELL_SIZE + 1).min(n - 1);
                    let (mut vmin, mut vmax) = (u32::from(u16::MAX), 0u32);
                    for z in lo(cz)..=hi(cz, nz) {
                        for y in lo(cy)..=hi(cy, ny) {
                            for x in lo(cx)..=hi(cx, nx) {
                                let v = u32::from(volume.at(x, y, z));
                                vmin = vmin.min(v);
                                vmax = vmax.max(v);
                            }
                        }
                    }
                    layer[cy * cells[0] + cx] = [vmin, vmax];
                }
            }
        });
        CellGrid { cells, ranges }
    }

    /// Per cell, 1 where the opacity-corrected table is zero over every entry a sample in the
    /// cell's range can touch (one entry of margin below, two above), else 0. With an isovalue
    /// (u16 units), a cell is also kept when a cell of its 3x3x3 neighbourhood straddles it
    /// (min < iso <= max): two consecutive samples that bracket a crossing then both lie in
    /// kept cells.
    pub fn classify(&self, table: &[[f32; 4]], table_scale: f32, iso: Option<f32>) -> Vec<u32> {
        let last = table.len() as i64 - 1;
        let [cx, cy, cz] = self.cells;
        let straddles = |x: usize, y: usize, z: usize, iso: f32| {
            let [lo, hi] = self.ranges[(z * cy + y) * cx + x];
            (lo as f32) < iso && iso <= hi as f32
        };
        let near_iso = |c: usize, iso: f32| {
            let (x, y, z) = (c % cx, (c / cx) % cy, c / (cx * cy));
            let span = |v: usize, n: usize| v.saturating_sub(1)..=(v + 1).min(n - 1);
            span(z, cz)
                .any(|nz| span(y, cy).any(|ny| span(x, cx).any(|nx| straddles(nx, ny, nz, iso))))
        };
        self.ranges
            .iter()
            .enumerate()
            .map(|(c, &[lo, hi])| {
                let a = ((lo as f32 * table_scale).floor() as i64 - 1).clamp(0, last);
                let b = ((hi as f32 * table_scale).floor() as i64 + 2).clamp(0, last);
                let clear = table[a as usize..=b as usize].iter().all(|e| e[3] <= 0.0);
                u32::from(clear && !iso.is_some_and(|v| near_iso(c, v)))
            })
            .collect()
    }
}
