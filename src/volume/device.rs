//! The volume and its macro-cell grid on the device.

use std::sync::Arc;

use super::macrocell::cell_counts;
use super::{Volume, VolumeError};
use crate::gpu::{
    Buffer, BufferUsage, Commands, ComputePipeline, Device, PipelineDesc, SpecValue, TexelFormat,
    Timeline, TimestampPool,
};
use crate::kernels::{spec_id, Kernel};

/// Storage bindings the kernels accept for one volume (see kernels/include/volume.glsl).
pub const MAX_CHUNKS: usize = 8;

/// Bytes per voxel on the device: each word holds the voxel and its +x neighbour (u16 pairs),
/// or its 2 x 2 footprint in x and y (8-bit quads).
const VOXEL_BYTES: usize = 4;

/// Whether every voxel comes from an 8-bit value (u8 v normalises to 257 v), so the device can
/// hold quads (kernels/include/volume.glsl) and a trilinear sample reads 2 words, not 4.
pub fn is_eight_bit(data: &[u16]) -> bool {
    data.iter().all(|v| v % 257 == 0)
}

/// How a volume is split into storage bindings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkLayout {
    /// First-slice stride between chunks; chunk k holds slices k*s ..= k*s + s (clamped).
    pub chunk_slices: usize,
    pub chunks: usize,
}

impl ChunkLayout {
    /// Splits `dims` so no chunk exceeds `max_binding` bytes.
    pub fn new(dims: [usize; 3], max_binding: u64) -> Result<Self, VolumeError> {
        let slice_bytes = (dims[0] * dims[1] * VOXEL_BYTES) as u64;
        let chunk_bytes = |slices: usize| slices as u64 * slice_bytes;
        if chunk_bytes(dims[2]) <= max_binding {
            return Ok(ChunkLayout {
                chunk_slices: dims[2],
                chunks: 1,
            });
        }
        let max_slices = (max_binding / slice_bytes) as usize;
        if max_slices < 2 {
            return Err(VolumeError::Invalid(format!(
                "one slice of {}x{} voxels ({slice_bytes} bytes) does not fit twice in a storage binding of {max_binding} bytes",
                dims[0], dims[1]
            )));
        }
        let chunk_slices = max_slices - 1;
        let chunks = dims[2].div_ceil(chunk_slices);
        if chunks > MAX_CHUNKS {
            return Err(VolumeError::Invalid(format!(
                "volume {dims:?} needs {chunks} storage bindings of at most {max_binding} bytes; the kernels take {MAX_CHUNKS}"
            )));
        }
        Ok(ChunkLayout {
            chunk_slices,
            chunks,
        })
    }

    /// Slices [first, end) held by chunk `k`.
    pub fn slices(&self, k: usize, nz: usize) -> (usize, usize) {
        let first = k * self.chunk_slices;
        (first, (first + self.chunk_slices + 1).min(nz))
    }
}

/// A volume uploaded to the device, split into storage bindings, with its macro-cell ranges.
pub struct DeviceVolume {
    pub dims: [usize; 3],
    pub spacing: [f32; 3],
    pub layout: ChunkLayout,
    pub chunks: Vec<Buffer>,
    /// The words are 8-bit quads, not u16 pairs (`is_eight_bit`).
    pub quads: bool,
    pub cells: [usize; 3],
    /// Per cell (min, max) as two u32.
    pub ranges: Buffer,
    /// GPU time of the macro-cell build, ms.
    pub build_ms: f64,
}

impl DeviceVolume {
    /// Uploads `volume` and builds its macro-cell grid on the device. `max_binding` overrides
    /// the device's maxStorageBufferRange (tests use it to force chunking on small volumes).
    pub fn upload(
        device: &Arc<Device>,
        volume: &Volume,
        max_binding: Option<u64>,
    ) -> Result<Self, VolumeError> {
        let limit = max_binding
            .unwrap_or(device.caps().max_binding_bytes())
            .min(device.caps().max_binding_bytes());
        let layout = ChunkLayout::new(volume.dims, limit)?;
        let quads = is_eight_bit(&volume.data);
        let [nx, ny, nz] = volume.dims;
        let slice = nx * ny;
        let mut timeline = Timeline::new(device)?;
        let mut cmds = Commands::new(device)?;
        let mut chunks = Vec::with_capacity(layout.chunks);
        for k in 0..layout.chunks {
            let (first, end) = layout.slices(k, nz);
            let voxels = &volume.data[first * slice..end * slice];
            let bytes = (voxels.len() * VOXEL_BYTES) as u64;
            let buffer = Buffer::new(device, "volume chunk", bytes, BufferUsage::Storage)?;
            let mut staging = Buffer::new(device, "volume staging", bytes, BufferUsage::Upload)?;
            let map = staging
                .mapped_mut()
                .ok_or_else(|| VolumeError::Invalid("staging memory is not host-visible".into()))?;
            let words: &mut [u32] =
                bytemuck::cast_slice_mut(&mut map[..voxels.len() * VOXEL_BYTES]);
            if quads {
                pack_quads(words, voxels, nx, ny);
            } else {
                for (row_out, row) in words.chunks_exact_mut(nx).zip(voxels.chunks_exact(nx)) {
                    for x in 0..nx {
                        row_out[x] =
                            u32::from(row[x]) | (u32::from(row[(x + 1).min(nx - 1)]) << 16);
                    }
                }
            }
            cmds.begin()?.copy(&staging, 0, &buffer, 0, bytes);
            cmds.submit_and_wait(&mut timeline)?;
            chunks.push(buffer);
        }

        let cells = cell_counts(volume.dims);
        let ncell = cells[0] * cells[1] * cells[2];
        let ranges = Buffer::new(
            device,
            "macro-cell ranges",
            (ncell * 8) as u64,
            BufferUsage::Storage,
        )?;
        let pipeline = ComputePipeline::new(
            device,
            &PipelineDesc {
                kernel: Kernel::MacrocellBuild,
                bindings: MAX_CHUNKS as u32 + 1,
                texels: volume_texels(),
                spec: volume_spec(layout.chunks, quads),
            },
        )?;
        let push = MacrocellPush::new(volume.dims, layout.chunk_slices, cells, 0, 0.0, None);
        let stamps = TimestampPool::new(device, 2)?;
        let mut bind = volume_bindings(&chunks);
        bind.push(&ranges);
        cmds.begin()?
            .reset_timestamps(&stamps)
            .timestamp(&stamps, 0)
            .dispatch(
                &pipeline,
                &bind,
                bytemuck::bytes_of(&push),
                [(ncell as u32).div_ceil(64), 1, 1],
            )?
            .timestamp(&stamps, 1);
        cmds.submit_and_wait(&mut timeline)?;
        let t = stamps.read_ns(2)?;
        Ok(DeviceVolume {
            dims: volume.dims,
            spacing: volume.spacing,
            layout,
            chunks,
            quads,
            cells,
            ranges,
            build_ms: (t[1] - t[0]) / 1e6,
        })
    }

    /// Reads the macro-cell ranges back (for tests against the CPU grid).
    pub fn read_ranges(&self, device: &Arc<Device>) -> Result<Vec<[u32; 2]>, VolumeError> {
        let bytes = crate::gpu::read_buffer(device, &self.ranges)?;
        let n = self.cells[0] * self.cells[1] * self.cells[2];
        Ok(bytemuck::cast_slice::<u8, [u32; 2]>(&bytes[..n * 8]).to_vec())
    }
}

/// The 8-bit quads of `voxels` (whole slices of `nx` x `ny`): byte 0 the voxel, 1 its +x, 2 its
/// +y, 3 its +x+y neighbour, clamped to the slice's edges.
fn pack_quads(words: &mut [u32], voxels: &[u16], nx: usize, ny: usize) {
    let b = |v: u16| u32::from(v / 257);
    for (slice_out, slice) in words
        .chunks_exact_mut(nx * ny)
        .zip(voxels.chunks_exact(nx * ny))
    {
        for y in 0..ny {
            let (r0, r1) = (&slice[y * nx..], &slice[(y + 1).min(ny - 1) * nx..]);
            for x in 0..nx {
                let x1 = (x + 1).min(nx - 1);
                slice_out[y * nx + x] =
                    b(r0[x]) | b(r0[x1]) << 8 | b(r1[x]) << 16 | b(r1[x1]) << 24;
            }
        }
    }
}

/// The specialization constants of include/volume.glsl for a volume's layout.
pub fn volume_spec(chunks: usize, quads: bool) -> Vec<(u32, SpecValue)> {
    vec![
        (spec_id::VOLUME_CHUNKS, SpecValue::U32(chunks as u32)),
        (spec_id::VOLUME_QUADS, SpecValue::Bool(quads)),
    ]
}

/// The 8 volume bindings of a kernel (include/volume.glsl): the chunks, the last repeated in
/// the bindings a smaller volume leaves unused.
pub fn volume_bindings(chunks: &[Buffer]) -> Vec<&Buffer> {
    (0..MAX_CHUNKS)
        .map(|k| &chunks[k.min(chunks.len() - 1)])
        .collect()
}

/// The volume bindings' texel format (include/volume.glsl reads the voxel pairs as texels).
pub fn volume_texels() -> Vec<(u32, TexelFormat)> {
    (0..MAX_CHUNKS as u32)
        .map(|b| (b, TexelFormat::R32Ui))
        .collect()
}

/// The push constants of kernels/macrocell.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MacrocellPush {
    /// Voxels along x, y, z; slices per chunk.
    pub dims: [u32; 4],
    /// Cells along x, y, z; the transfer-function table's length.
    pub cells: [u32; 4],
    /// Table position per u16 value, (len - 1) / 65535.
    pub tf_scale: f32,
    /// The isovalue in u16 units, when `iso_on` is 1.
    pub iso: f32,
    pub iso_on: u32,
}

impl MacrocellPush {
    pub fn new(
        dims: [usize; 3],
        chunk_slices: usize,
        cells: [usize; 3],
        tf_len: usize,
        tf_scale: f32,
        iso: Option<f32>,
    ) -> Self {
        let u = |x: usize| x as u32;
        MacrocellPush {
            dims: [u(dims[0]), u(dims[1]), u(dims[2]), u(chunk_slices)],
            cells: [u(cells[0]), u(cells[1]), u(cells[2]), u(tf_len)],
            tf_scale,
            iso: iso.unwrap_or(0.0),
            iso_on: u32::from(iso.is_some()),
        }
    }
}
