//! The Vulkan driver of ranked volume images: slice histograms and entropies, and approximate
//! rank pooling, from the volume already on the device (see kernels/rankpool.comp).

use std::sync::Arc;

use super::pooling::{approximate_weights, resample_bilinear, scale_to_unit_range};
use super::slices::{histogram_entropy, subvolume_ranges, Axis};
use super::{Order, RankError, RankedImages, RviSettings};
use crate::gpu::{
    read_buffer, upload_buffer, Buffer, BufferUsage, Commands, ComputePipeline, Device,
    PipelineDesc, Timeline, TimestampPool,
};
use crate::kernels::Kernel;
use crate::volume::{DeviceVolume, MAX_CHUNKS};

/// Most slices one sub-volume may pool on the device (lavapipe's per-invocation loop limit).
const MAX_POOLED_SLICES: usize = 65_534;

/// Device timings, ms.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct RankTimings {
    pub histogram_ms: f64,
    pub pool_ms: f64,
}

/// Per slice: the exact 256-bin histogram and the f32 entropy the kernel computed; kernel ms.
#[derive(Debug, Clone)]
pub struct SliceHistograms {
    pub hists: Vec<[u32; 256]>,
    pub entropies: Vec<f32>,
    pub ms: f64,
}

/// Pipelines for one device volume.
pub struct GpuRanker {
    device: Arc<Device>,
    histogram: ComputePipeline,
    pool: ComputePipeline,
}

fn slice_shape(dims: [usize; 3], axis: Axis) -> (usize, usize, usize, u32) {
    let [nx, ny, nz] = dims;
    match axis {
        Axis::Z => (nx, ny, nz, 2),
        Axis::Y => (nx, nz, ny, 1),
        Axis::X => (ny, nz, nx, 0),
    }
}

/// The push constants of kernels/rankpool.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct RankPush {
    /// Voxels along x, y, z; slices per chunk.
    pub dims: [u32; 4],
    /// The axis (0 = x, 1 = y, 2 = z), a slice's width and height, the first slice.
    pub slice: [u32; 4],
}

fn push(dv: &DeviceVolume, axis: Axis, first: usize) -> RankPush {
    let (w, h, _, a) = slice_shape(dv.dims, axis);
    let u = |x: usize| x as u32;
    RankPush {
        dims: [
            u(dv.dims[0]),
            u(dv.dims[1]),
            u(dv.dims[2]),
            u(dv.layout.chunk_slices),
        ],
        slice: [a, u(w), u(h), u(first)],
    }
}

impl GpuRanker {
    pub fn new(device: &Arc<Device>, dv: &DeviceVolume) -> Result<Self, RankError> {
        let spec = crate::volume::volume_spec(dv.layout.chunks, dv.quads);
        let make = |kernel, bindings| {
            ComputePipeline::new(
                device,
                &PipelineDesc {
                    kernel,
                    bindings,
                    texels: crate::volume::volume_texels(),
                    spec: spec.clone(),
                },
            )
            .map_err(|e| RankError::Invalid(e.to_string()))
        };
        Ok(GpuRanker {
            device: device.clone(),
            histogram: make(Kernel::RankpoolHistogram, MAX_CHUNKS as u32 + 2)?,
            pool: make(Kernel::RankpoolPool, MAX_CHUNKS as u32 + 3)?,
        })
    }

    fn volume_bindings(dv: &DeviceVolume) -> Vec<&Buffer> {
        crate::volume::volume_bindings(&dv.chunks)
    }

    fn run(
        &self,
        record: impl FnOnce(&mut Commands, &TimestampPool) -> Result<(), crate::gpu::GpuError>,
    ) -> Result<f64, RankError> {
        let gpu = |e: crate::gpu::GpuError| RankError::Invalid(e.to_string());
        let stamps = TimestampPool::new(&self.device, 2).map_err(gpu)?;
        let mut timeline = Timeline::new(&self.device).map_err(gpu)?;
        let mut cmds = Commands::new(&self.device).map_err(gpu)?;
        cmds.begin()
            .map_err(gpu)?
            .reset_timestamps(&stamps)
            .timestamp(&stamps, 0);
        record(&mut cmds, &stamps).map_err(gpu)?;
        cmds.timestamp(&stamps, 1);
        cmds.submit_and_wait(&mut timeline).map_err(gpu)?;
        let t = stamps.read_ns(2).map_err(gpu)?;
        Ok((t[1] - t[0]) / 1e6)
    }

    /// Per slice along `axis`: the 256-bin histogram and the f32 entropy the kernel computed.
    pub fn histograms(&self, dv: &DeviceVolume, axis: Axis) -> Result<SliceHistograms, RankError> {
        let gpu = |e: crate::gpu::GpuError| RankError::Invalid(e.to_string());
        let (_, _, n, _) = slice_shape(dv.dims, axis);
        let hist = Buffer::new(
            &self.device,
            "slice histograms",
            (n * 256 * 4) as u64,
            BufferUsage::Storage,
        )
        .map_err(gpu)?;
        let entropy = Buffer::new(
            &self.device,
            "slice entropies",
            (n * 4) as u64,
            BufferUsage::Storage,
        )
        .map_err(gpu)?;
        let mut bind = Self::volume_bindings(dv);
        bind.extend([&hist, &entropy]);
        let max_groups = self.device.caps().limits.max_compute_work_group_count[0] as usize;
        let ms = self.run(|cmds, _| {
            for first in (0..n).step_by(max_groups) {
                let count = (n - first).min(max_groups) as u32;
                cmds.dispatch(
                    &self.histogram,
                    &bind,
                    bytemuck::bytes_of(&push(dv, axis, first)),
                    [count, 1, 1],
                )?;
            }
            Ok(())
        })?;
        let h = read_buffer(&self.device, &hist).map_err(gpu)?;
        let e = read_buffer(&self.device, &entropy).map_err(gpu)?;
        let counts: &[u32] = bytemuck::cast_slice(&h[..n * 1024]);
        let hists = counts
            .chunks_exact(256)
            .map(|c| c.try_into().unwrap())
            .collect();
        Ok(SliceHistograms {
            hists,
            entropies: bytemuck::cast_slice::<u8, f32>(&e[..n * 4]).to_vec(),
            ms,
        })
    }

    /// Pools each sub-volume: `plan[k]` lists (slice, weight) in pooling order. Returns the raw
    /// sums, one slice-sized image per sub-volume.
    pub fn pool(
        &self,
        dv: &DeviceVolume,
        axis: Axis,
        plan: &[Vec<(usize, f32)>],
    ) -> Result<(Vec<Vec<f32>>, f64), RankError> {
        let gpu = |e: crate::gpu::GpuError| RankError::Invalid(e.to_string());
        if let Some(long) = plan.iter().find(|p| p.len() > MAX_POOLED_SLICES) {
            return Err(RankError::Invalid(format!("a sub-volume of {} slices exceeds the {MAX_POOLED_SLICES} one kernel invocation can pool", long.len())));
        }
        let (w, h, _, _) = slice_shape(dv.dims, axis);
        let n = w * h;
        let mut entries = Vec::new();
        let mut ranges = Vec::new();
        for p in plan {
            ranges.push([entries.len() as u32, p.len() as u32]);
            entries.extend(p.iter().map(|&(t, wt)| [t as u32, wt.to_bits()]));
        }
        let entries_buf =
            upload_buffer(&self.device, "pool entries", bytemuck::cast_slice(&entries))
                .map_err(gpu)?;
        let ranges_buf = upload_buffer(&self.device, "pool ranges", bytemuck::cast_slice(&ranges))
            .map_err(gpu)?;
        let out = Buffer::new(
            &self.device,
            "pooled",
            (plan.len() * n * 4) as u64,
            BufferUsage::Storage,
        )
        .map_err(gpu)?;
        let mut bind = Self::volume_bindings(dv);
        bind.extend([&entries_buf, &ranges_buf, &out]);
        let ms = self.run(|cmds, _| {
            cmds.dispatch(
                &self.pool,
                &bind,
                bytemuck::bytes_of(&push(dv, axis, 0)),
                [(n as u32).div_ceil(64), plan.len() as u32, 1],
            )?;
            Ok(())
        })?;
        let bytes = read_buffer(&self.device, &out).map_err(gpu)?;
        let values: &[f32] = bytemuck::cast_slice(&bytes[..plan.len() * n * 4]);
        Ok((values.chunks_exact(n).map(|c| c.to_vec()).collect(), ms))
    }

    /// Approximate ORVI / ERVI on the device: the same images as [`super::ranked_images`].
    pub fn ranked_images(
        &self,
        dv: &DeviceVolume,
        s: &RviSettings,
    ) -> Result<(RankedImages, RankTimings), RankError> {
        if s.exact.is_some() {
            return Err(RankError::Invalid(
                "exact rank pooling runs on the CPU (use the reference backend)".into(),
            ));
        }
        let (w, h, n, _) = slice_shape(dv.dims, s.axis);
        super::check_counts(s, n)?;
        let mut timings = RankTimings::default();
        let entropy = if s.order == Order::Entropy {
            let h = self.histograms(dv, s.axis)?;
            timings.histogram_ms = h.ms;
            Some(h.hists.iter().map(histogram_entropy).collect::<Vec<f64>>())
        } else {
            None
        };
        let mut orders = Vec::new();
        let mut plan = Vec::new();
        for (start, end) in subvolume_ranges(n, s.count) {
            let order = super::order_slices(start, end, entropy.as_deref());
            let weights = approximate_weights(order.len());
            plan.push(order.iter().copied().zip(weights).collect());
            orders.push(order);
        }
        let (pooled, ms) = self.pool(dv, s.axis, &plan)?;
        timings.pool_ms = ms;
        let images = pooled
            .iter()
            .map(|u| resample_bilinear(&scale_to_unit_range(u), w, h, s.size, s.size))
            .collect();
        Ok((
            RankedImages {
                images,
                size: s.size,
                orders,
                solver: vec![],
            },
            timings,
        ))
    }
}
