//! How the networks run on a device: the direct convolution's workgroup, where Winograd takes
//! over and which variants it uses; the device's quirks give the defaults, the settings it was
//! opened with override them.

use serde::Serialize;

use super::winograd::Tile;
use crate::gpu::Device;
use crate::settings::{TuningOverrides, WinogradTiles};

/// The default Winograd threshold: layers of 16 x 16 pixels and more (16 tiles, half of one
/// 8-lane GEMM workgroup's columns); below, the GEMM's columns would be mostly padding.
/// Measured: docs/perf/2026-12-16-network-tuning.md.
pub const WINOGRAD_MIN_TILES: usize = 16;

/// Tile sizes of the conv kernel (specialization constants) and where Winograd takes over,
/// per device kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Tuning {
    /// Workgroup tile (x, y) in blocks of 2 x 4 pixels.
    pub local: [u32; 2],
    /// Layers of at least this many 4 x 4 tiles' worth of pixels run Winograd where it suits
    /// them (`winograd::suits`); None: every layer direct.
    pub winograd_min_tiles: Option<usize>,
    /// The Winograd variants a layer may take: of those that suit it, the one with the least
    /// GEMM work (`winograd::choose`).
    pub winograd_tiles: &'static [Tile],
    /// A lane of the Winograd input transform takes a pair of input channels (storing 8
    /// floats at once) rather than one (half the live values).
    pub winograd_channel_pairs: bool,
}

/// Both Winograd variants, F(4x4) first (it wins ties).
pub const WINOGRAD_TILES: &[Tile] = &Tile::ALL;

impl Tuning {
    /// The device's tuning: its quirks' defaults (measured on lavapipe; a real GPU gets larger
    /// workgroups and both Winograd variants, not measured there), then the overrides it was
    /// opened with (`LFSN_CONV_LOCAL`, `LFSN_WINOGRAD*`).
    pub fn for_device(device: &Device) -> Self {
        let quirks = device.caps().quirks;
        let local = if quirks.small_workgroups {
            [8, 4]
        } else {
            [16, 8]
        };
        // F(6x6)'s GEMMs are faster than F(4x4)'s, but on lavapipe its transforms are slower by
        // more (docs/perf/2026-12-16-network-tuning.md).
        let winograd_tiles: &'static [Tile] = if quirks.winograd_f4_only {
            &[Tile::F4]
        } else {
            WINOGRAD_TILES
        };
        // Two channels a lane store 8 floats at once; on a GPU the 72 (F(6x6): 128) live
        // 4-vectors of two channels would spill out of a thread's registers (not measured).
        let winograd_channel_pairs = quirks.stores_loop_over_lanes;
        let base = Tuning {
            local,
            winograd_min_tiles: Some(WINOGRAD_MIN_TILES),
            winograd_tiles,
            winograd_channel_pairs,
        };
        base.with(device.tuning_overrides())
    }

    /// This tuning with `o`'s settings in place of its own.
    pub fn with(self, o: &TuningOverrides) -> Self {
        Tuning {
            local: o.conv_local.unwrap_or(self.local),
            winograd_min_tiles: o.winograd_min_tiles.unwrap_or(self.winograd_min_tiles),
            winograd_tiles: match o.winograd_tiles {
                None => self.winograd_tiles,
                Some(WinogradTiles::F4) => &[Tile::F4],
                Some(WinogradTiles::F6) => &[Tile::F6],
                Some(WinogradTiles::Both) => WINOGRAD_TILES,
            },
            winograd_channel_pairs: o
                .winograd_channel_pairs
                .unwrap_or(self.winograd_channel_pairs),
        }
    }

    /// The same tuning with every convolution direct.
    pub fn direct_only(self) -> Self {
        Tuning {
            winograd_min_tiles: None,
            ..self
        }
    }

    /// The workgroup tile (in blocks) for a layer of `width` x `height` output pixels: the
    /// device's, narrowed to the layer's blocks where the layer is smaller (an invocation past
    /// the edge still runs the whole input-channel loop: at 8 x 8 the device's workgroup would
    /// be three quarters idle), and grown back to at least one full subgroup.
    pub fn local_for(&self, width: usize, height: usize, subgroup: u32) -> [u32; 2] {
        let x = (width as u32)
            .div_ceil(4)
            .next_power_of_two()
            .min(self.local[0]);
        let mut y = (height as u32)
            .div_ceil(2)
            .next_power_of_two()
            .min(self.local[1]);
        while x * y < subgroup {
            y *= 2;
        }
        [x, y]
    }
}
