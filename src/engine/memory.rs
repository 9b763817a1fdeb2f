//! The device memory a configuration needs, known before anything is allocated.

use crate::net::{winograd_extra_bytes, Graph, Weights, WINOGRAD_MIN_TILES};
use crate::render::{IllumGrid, Rig};
use crate::volume::{cell_counts, Volume};

/// Device bytes by consumer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// The volume (x-pair packed, 4 bytes a voxel, plus one overlapping slice per chunk) and its
    /// macro-cell grid.
    pub volume: u64,
    /// Ray-caster output, per-ray state and read-back for every view of the rig, and the illumination
    /// volume when the scene asks for global illumination.
    pub render: u64,
    /// Network tensors (f32, the largest precision), weights and read-back, and what Winograd
    /// adds on the layers that may take it (its scratch, its larger weights).
    pub network: u64,
}

impl MemoryEstimate {
    pub fn new(volume: &Volume, rig: &Rig, weights: Option<&Weights>) -> Self {
        let [nx, ny, nz] = volume.dims.map(|d| d as u64);
        let cells: u64 = cell_counts(volume.dims).iter().map(|&c| c as u64).product();
        let slice = nx * ny * 4;
        let chunks = (nx * ny * nz * 4).div_ceil(128 << 20).max(1);
        let vol = nx * ny * nz * 4 + chunks * slice + cells * 12;
        let px = u64::from(rig.width) * u64::from(rig.height);
        let illum = IllumGrid::for_dims(volume.dims).points() as u64 * 4;
        let render = rig.view_count() as u64 * px * (16 + 8 + 16) + illum + (1 << 16);
        let network = weights.map_or(0, |w| {
            Graph::new(
                w.model,
                rig.height as usize,
                rig.width as usize,
                w.rvi_count,
            )
            .map_or(0, |g| {
                let tensors: u64 = g.tensors.iter().map(|t| t.len() as u64 * 4).sum();
                let params: u64 = w.tensors.values().map(|(_, v)| v.len() as u64 * 4).sum();
                let out = g.tensors[g.output].len() as u64 * 4;
                let winograd = winograd_extra_bytes(&g, WINOGRAD_MIN_TILES);
                tensors + params + out + winograd + g.convs.len() as u64 * 2048
            })
        });
        MemoryEstimate {
            volume: vol,
            render,
            network,
        }
    }

    pub fn total(&self) -> u64 {
        self.volume + self.render + self.network
    }
}
