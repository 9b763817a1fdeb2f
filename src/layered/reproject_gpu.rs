//! The reprojection kernel (`kernels/reproject.comp`) on Vulkan: the sources' layers, read as
//! texels, into every target view, after `kernels/layer_tiles.comp` has flagged the layers'
//! tiles that hold anything (and, for the blend by visibility, composited the alpha in front of
//! every layer).

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use super::synthesis::Refinement;
use super::taps::{catmull_rom, Blend, Interpolation, Reprojection};
use super::tiles::{layer_ranges_len, tile_counts, tile_margins, BLOCK, BLOCK_ROWS, TILE};
use crate::gpu::{
    grown, read_buffer, stage, Bound, Buffer, BufferUsage, Commands, ComputePipeline, Device,
    GpuError, PipelineDesc, SpecValue, TexelFormat, Timeline, TimestampPool,
};
use crate::kernels::{spec_id, Kernel};

/// Workgroup: 8 invocations of 4 pixels across (a subgroup of lavapipe's takes a row of 32
/// pixels) by 8 invocations of `BLOCK_ROWS` rows.
const LOCAL: [u32; 2] = [8, 8];

/// The push constants of kernels/reproject.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct ReprojectPush {
    width: u32,
    height: u32,
    src_width: u32,
    src_height: u32,
    layer_count: u32,
    sources: u32,
    targets: u32,
    early_termination: f32,
    tiles_x: u32,
    tiles_y: u32,
    target_tiles_x: u32,
    target_tiles_y: u32,
    first_target: u32,
    refine_alpha: f32,
    floor_alpha: f32,
}

/// The push constants of kernels/layer_tiles.comp's layer ranges.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct RangesPush {
    src_width: u32,
    src_height: u32,
    tiles_x: u32,
    tiles_y: u32,
    target_tiles_x: u32,
    target_tiles_y: u32,
    targets: u32,
    sources: u32,
    layer_count: u32,
    tap_stride: u32,
}

/// The push constants of kernels/layer_tiles.comp's flags.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct TilePush {
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
    images: u32,
    before: u32,
    after: u32,
}

/// The tile kernel's push constants and workgroups for `images` layer images of
/// `width` x `height`, and the bytes of flags it writes.
fn tile_job(
    [width, height]: [u32; 2],
    images: u32,
    interpolation: Interpolation,
) -> (TilePush, [u32; 3], u64) {
    let [before, after] = tile_margins(interpolation);
    let [tiles_x, tiles_y] = tile_counts(width as usize, height as usize);
    let push = TilePush {
        width,
        height,
        tiles_x: tiles_x as u32,
        tiles_y: tiles_y as u32,
        images,
        before: before as u32,
        after: after as u32,
    };
    let groups = [
        (tiles_x as u32).div_ceil(TILE as u32),
        (tiles_y as u32).div_ceil(TILE as u32),
        images,
    ];
    (
        push,
        groups,
        u64::from(images) * (tiles_x * tiles_y * 4) as u64,
    )
}

/// The push constants of kernels/layer_tiles.comp's front pass.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct FrontPush {
    width: u32,
    height: u32,
    sources: u32,
    layer_count: u32,
}

/// The front pass's push constants and workgroups for `sources` x `layer_count` layer images
/// of `width` x `height`.
fn front_job([width, height]: [u32; 2], sources: u32, layer_count: u32) -> (FrontPush, [u32; 3]) {
    let push = FrontPush {
        width,
        height,
        sources,
        layer_count,
    };
    (push, [width.div_ceil(8), height.div_ceil(8), sources])
}

/// Device times of one reprojection, ms.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct ReprojectTimings {
    /// The tile flags and the target tiles' layer ranges (and the front alpha for the blend by
    /// visibility).
    pub tiles_ms: f64,
    pub reproject_ms: f64,
}

/// The buffers of one reprojection, kept for the next one and grown when it needs more:
/// allocating tens of MB of views and read-back memory per light field cost more host time
/// than copying them.
#[derive(Default)]
struct Scratch {
    /// Host-visible: the taps and the weights, copied to the device at the start of a job.
    staging: Option<Buffer>,
    taps: Option<Buffer>,
    weights: Option<Buffer>,
    flags: Option<Buffer>,
    /// The alpha in front of every layer texel (blend by visibility).
    front: Option<Buffer>,
    ranges: Option<Buffer>,
    out: Option<Buffer>,
    /// The refinement's seeds ([target][y][x], two words each).
    seeds: Option<Buffer>,
    readback: Option<Buffer>,
}

/// One height x width RGBA image per target view.
pub type TargetViews = Vec<Vec<[f32; 4]>>;

/// The reprojection kernel's variants for one blend.
struct Resamplers {
    bilinear: ComputePipeline,
    cubic: ComputePipeline,
    /// Catmull-Rom where every vertical fraction is 0: one row of texels a footprint.
    cubic_row: ComputePipeline,
}

impl Resamplers {
    /// With `refine`, the variants that leave opaque pixels' last layer to the ray caster.
    fn new(device: &Arc<Device>, blend: Blend, refine: bool) -> Result<Self, GpuError> {
        // Binding 6 (the front alpha) only the blend by visibility reads; 7 holds the seeds.
        let (kernel, front) = match blend {
            Blend::Weights => (Kernel::ReprojectWeights, None),
            Blend::Visibility => (Kernel::ReprojectVisibility, Some((6, TexelFormat::R32F))),
        };
        let bindings = 8;
        let reproject = |cubic: bool, row: bool| {
            let mut texels = vec![
                (0, TexelFormat::Rgba32F),
                (1, TexelFormat::Rgba32F),
                (2, TexelFormat::R32F),
                (3, TexelFormat::R32F),
                (5, TexelFormat::R32F),
            ];
            texels.extend(front);
            ComputePipeline::new(
                device,
                &PipelineDesc {
                    kernel,
                    bindings,
                    texels,
                    spec: vec![
                        (spec_id::LOCAL_X, SpecValue::U32(LOCAL[0])),
                        (spec_id::LOCAL_Y, SpecValue::U32(LOCAL[1])),
                        (spec_id::REPROJECT_CUBIC, SpecValue::Bool(cubic)),
                        (spec_id::REPROJECT_ROW, SpecValue::Bool(row)),
                        (
                            spec_id::REPROJECT_BLOCK_ROWS,
                            SpecValue::U32(BLOCK_ROWS as u32),
                        ),
                        (spec_id::REPROJECT_REFINE, SpecValue::Bool(refine)),
                    ],
                },
            )
        };
        Ok(Resamplers {
            bilinear: reproject(false, false)?,
            cubic: reproject(true, false)?,
            cubic_row: reproject(true, true)?,
        })
    }
}

/// What the blend by visibility adds: its resamplers and the front pass. Made on first use.
struct VisibilityKernels {
    resamplers: Resamplers,
    front: ComputePipeline,
}

impl VisibilityKernels {
    fn new(device: &Arc<Device>) -> Result<Self, GpuError> {
        Ok(VisibilityKernels {
            resamplers: Resamplers::new(device, Blend::Visibility, false)?,
            front: ComputePipeline::new(
                device,
                &PipelineDesc {
                    kernel: Kernel::LayerTilesFront,
                    bindings: 2,
                    texels: vec![(0, TexelFormat::Rgba32F)],
                    spec: vec![],
                },
            )?,
        })
    }
}

/// The reprojection pipelines bound to a device.
pub struct GpuReprojector {
    /// First, so it is dropped first: its Drop waits for the queue before the buffers go.
    commands: Commands,
    device: Arc<Device>,
    weights: Resamplers,
    visibility: Option<VisibilityKernels>,
    /// The refining resamplers of each blend, made on first use.
    refining: Vec<(Blend, Resamplers)>,
    tiles: ComputePipeline,
    ranges: ComputePipeline,
    timeline: Timeline,
    stamps: TimestampPool,
    scratch: Scratch,
}

impl GpuReprojector {
    pub fn new(device: &Arc<Device>) -> Result<Self, GpuError> {
        let tiles = ComputePipeline::new(
            device,
            &PipelineDesc {
                kernel: Kernel::LayerTilesFlags,
                bindings: 2,
                texels: vec![(0, TexelFormat::Rgba32F)],
                spec: vec![],
            },
        )?;
        let ranges = ComputePipeline::new(
            device,
            &PipelineDesc {
                kernel: Kernel::LayerTilesRanges,
                bindings: 3,
                texels: vec![(0, TexelFormat::R32F), (1, TexelFormat::Rgba32F)],
                spec: vec![],
            },
        )?;
        Ok(GpuReprojector {
            commands: Commands::new(device)?,
            timeline: Timeline::new(device)?,
            stamps: TimestampPool::new(device, 3)?,
            device: device.clone(),
            weights: Resamplers::new(device, Blend::Weights, false)?,
            visibility: None,
            refining: Vec::new(),
            tiles,
            ranges,
            scratch: Scratch::default(),
        })
    }

    /// The target views of `r` from `layers` ([source][layer][y][x] RGBA f32, on the device):
    /// one height x width image per target, and the kernels' device times.
    pub fn run(
        &mut self,
        r: &Reprojection,
        layers: &Buffer,
        early_termination: f32,
    ) -> Result<(TargetViews, ReprojectTimings), GpuError> {
        let timings = self.dispatch(r, layers, early_termination, true, None)?;
        let px = (r.width * r.height) as usize;
        let views = self.read_back(r)?;
        Ok((
            views.chunks_exact(px).map(<[[f32; 4]]>::to_vec).collect(),
            timings,
        ))
    }

    /// `run`'s views left on the device, in `views_on_device()`, for a kernel to read (a quilt).
    pub fn run_on_device(
        &mut self,
        r: &Reprojection,
        layers: &Buffer,
        early_termination: f32,
    ) -> Result<ReprojectTimings, GpuError> {
        self.dispatch(r, layers, early_termination, false, None)
    }

    /// As `run_on_device`, but a pixel whose composite would reach the refinement's alpha (at
    /// most `early_termination`) at layer k keeps the composite in front of k - 1, and its seed
    /// in `seeds_on_device()` names k - 1; one whose composite ends between the floor and that
    /// alpha is seeded at slab 0, from nothing (`SEED_NONE`
    /// elsewhere): `GpuRaycaster::refine_on_device` then ray casts the rest of its ray.
    pub fn run_seeded_on_device(
        &mut self,
        r: &Reprojection,
        layers: &Buffer,
        early_termination: f32,
        refinement: Refinement,
    ) -> Result<ReprojectTimings, GpuError> {
        self.dispatch(r, layers, early_termination, false, Some(refinement))
    }

    /// The last seeded reprojection's seeds ([target][y][x], the slab and a second word each).
    pub fn seeds_on_device(&self) -> Option<&Buffer> {
        self.scratch.seeds.as_ref()
    }

    /// The views left on the device by the last `run_on_device` or `run_seeded_on_device` (and
    /// whatever refined them since), read back.
    pub fn read_back_views(&mut self, r: &Reprojection) -> Result<&[[f32; 4]], GpuError> {
        let bytes = u64::from(r.width) * u64::from(r.height) * r.targets.len() as u64 * 16;
        let (dev, sc) = (&self.device, &mut self.scratch);
        grown(
            &mut sc.readback,
            dev,
            "reprojection read-back",
            bytes,
            BufferUsage::Readback,
        )?;
        let (out, readback) = match (&sc.out, &sc.readback) {
            (Some(o), Some(b)) if o.size() >= bytes => (o, b),
            _ => {
                return Err(GpuError::Limit(
                    "no reprojected views on the device to read back".into(),
                ))
            }
        };
        self.commands.begin()?.copy(out, 0, readback, 0, bytes);
        self.commands.submit_and_wait(&mut self.timeline)?;
        self.read_back(r)
    }

    /// The last reprojection's views ([target][y][x] RGBA f32 at the buffer's start), until the
    /// next one.
    pub fn views_on_device(&self) -> Option<&Buffer> {
        self.scratch.out.as_ref()
    }

    /// `run`'s views written into `out` ([target][y][x], exactly their size) instead of new
    /// memory: a caller that keeps its buffer between light fields spares the allocation and
    /// its page faults (tens of ms at 256 x 256 on lavapipe's host).
    pub fn run_into(
        &mut self,
        r: &Reprojection,
        layers: &Buffer,
        early_termination: f32,
        out: &mut [[f32; 4]],
    ) -> Result<ReprojectTimings, GpuError> {
        let want = (r.width * r.height) as usize * r.targets.len();
        if out.len() != want {
            return Err(GpuError::Limit(format!(
                "the reprojection writes {want} pixels into a buffer of {}",
                out.len()
            )));
        }
        let timings = self.dispatch(r, layers, early_termination, true, None)?;
        out.copy_from_slice(self.read_back(r)?);
        Ok(timings)
    }

    /// The views of the last dispatch, in the read-back buffer.
    fn read_back(&self, r: &Reprojection) -> Result<&[[f32; 4]], GpuError> {
        let n = (r.width * r.height) as usize * r.targets.len();
        let bytes = self
            .scratch
            .readback
            .as_ref()
            .and_then(Buffer::mapped)
            .ok_or_else(|| GpuError::Memory("readback memory is not host-visible".into()))?;
        bytemuck::try_cast_slice(&bytes[..n * 16])
            .map_err(|e| GpuError::Memory(format!("mapped read-back memory: {e}")))
    }

    /// The target tiles' layer ranges that `run` computes for `r` from `layers` (for tests
    /// against `layer_ranges`).
    pub fn layer_ranges(
        &mut self,
        r: &Reprojection,
        layers: &Buffer,
    ) -> Result<Vec<[f32; 2]>, GpuError> {
        self.dispatch(r, layers, 1.0, false, None)?;
        let ranges = self.scratch.ranges.as_ref().expect("dispatch made it");
        let bytes = read_buffer(&self.device, ranges)?;
        Ok(bytemuck::cast_slice::<u8, [f32; 2]>(&bytes)[..layer_ranges_len(r)].to_vec())
    }

    /// `run`'s kernels, leaving the views and the layer ranges in the scratch buffers, and the
    /// views copied into its read-back buffer when `readback`; with `refinement`, the seeds
    /// too.
    fn dispatch(
        &mut self,
        r: &Reprojection,
        layers: &Buffer,
        early_termination: f32,
        readback: bool,
        refinement: Option<Refinement>,
    ) -> Result<ReprojectTimings, GpuError> {
        let refine = refinement.is_some();
        let px = u64::from(r.width) * u64::from(r.height);
        let src_px = u64::from(r.source_width) * u64::from(r.source_height);
        let images = r.source_count * r.layers as usize;
        let layer_bytes = src_px * images as u64 * 16;
        let visibility = r.blend == Blend::Visibility;
        // The front pass writes every layer texel's front alpha through one storage binding.
        let front_bytes = layer_bytes / 4;
        let max_binding = self.device.caps().max_binding_bytes();
        if visibility && front_bytes > max_binding {
            return Err(GpuError::Limit(format!(
                "the blend by visibility: the front alpha of {} sources x {} layers of {}x{} takes {front_bytes} bytes, more than one storage binding holds ({max_binding}): use fewer layers or sources, or the blend by weight",
                r.source_count, r.layers, r.source_width, r.source_height
            )));
        }
        if layers.size() < layer_bytes {
            return Err(GpuError::Limit(format!(
                "reprojection reads {layer_bytes} bytes of layers from a buffer of {}",
                layers.size()
            )));
        }
        let max_texels = u64::from(self.device.caps().limits.max_texel_buffer_elements);
        if layers.size() / 16 > max_texels {
            return Err(GpuError::Limit(format!(
                "{} sources x {} layers of {}x{} are more texels than the device reads in one texel buffer ({max_texels}): use fewer layers or a smaller size",
                r.source_count, r.layers, r.source_width, r.source_height
            )));
        }
        // The views are bound as many targets at a time as one storage binding holds.
        let view_bytes = px * 16;
        let parts = self
            .device
            .caps()
            .binding_parts(view_bytes, r.targets.len() as u64)
            .ok_or_else(|| {
                GpuError::Limit(format!(
                    "a view of {}x{} takes {view_bytes} bytes: no storage binding of this device holds it at an offset the device accepts ({max_binding} bytes at most)",
                    r.width, r.height
                ))
            })?;
        let align = self
            .device
            .caps()
            .limits
            .min_storage_buffer_offset_alignment
            .max(1);
        if refine && parts.len() > 1 && (px * 8) % align != 0 {
            return Err(GpuError::Limit(format!(
                "the refinement's seeds of {}x{} views do not start a binding at an offset the device accepts (a multiple of {align} bytes): use a view of a multiple of {} pixels",
                r.width,
                r.height,
                align / 8
            )));
        }
        let cubic = r.interpolation == Interpolation::CatmullRom;
        if visibility {
            self.make_visibility_kernels()?;
        }
        if refine && !self.refining.iter().any(|(b, _)| *b == r.blend) {
            let resamplers = Resamplers::new(&self.device, r.blend, true)?;
            self.refining.push((r.blend, resamplers));
        }
        let mut tap_texels: Vec<[f32; 4]> = Vec::with_capacity(r.taps.len() * 3);
        for t in &r.taps {
            tap_texels.push([t.offset[0] as f32, t.offset[1] as f32, t.frac[0], t.frac[1]]);
            if cubic {
                tap_texels.push(catmull_rom(t.frac[0]));
                tap_texels.push(catmull_rom(t.frac[1]));
            }
        }
        let tap_bytes: &[u8] = bytemuck::cast_slice(&tap_texels);
        let weight_bytes: &[u8] = bytemuck::cast_slice(&r.weights);
        let (tile_push, tile_groups, flag_bytes) = tile_job(
            [r.source_width, r.source_height],
            images as u32,
            r.interpolation,
        );
        let [target_tiles_x, target_tiles_y] = tile_counts(r.width as usize, r.height as usize);
        let ranges_push = RangesPush {
            src_width: r.source_width,
            src_height: r.source_height,
            tiles_x: tile_push.tiles_x,
            tiles_y: tile_push.tiles_y,
            target_tiles_x: target_tiles_x as u32,
            target_tiles_y: target_tiles_y as u32,
            targets: r.targets.len() as u32,
            sources: r.source_count as u32,
            layer_count: r.layers,
            tap_stride: if cubic { 3 } else { 1 },
        };
        let out_bytes = px * r.targets.len() as u64 * 16;
        let (dev, sc) = (&self.device, &mut self.scratch);
        let staging = grown(
            &mut sc.staging,
            dev,
            "reproject staging",
            (tap_bytes.len() + weight_bytes.len()) as u64,
            BufferUsage::Upload,
        )?;
        let staged = stage(staging, tap_bytes, weight_bytes)?;
        let storage = BufferUsage::Storage;
        grown(
            &mut sc.taps,
            dev,
            "reproject taps",
            tap_bytes.len() as u64,
            storage,
        )?;
        grown(
            &mut sc.weights,
            dev,
            "reproject weights",
            weight_bytes.len() as u64,
            storage,
        )?;
        grown(&mut sc.flags, dev, "layer tile flags", flag_bytes, storage)?;
        if visibility {
            grown(
                &mut sc.front,
                dev,
                "layer front alpha",
                layer_bytes / 4,
                storage,
            )?;
        }
        let range_bytes = layer_ranges_len(r) as u64 * 8;
        grown(
            &mut sc.ranges,
            dev,
            "target tile layer ranges",
            range_bytes,
            storage,
        )?;
        grown(&mut sc.out, dev, "reprojected views", out_bytes, storage)?;
        if refine {
            grown(
                &mut sc.seeds,
                dev,
                "refinement seeds",
                out_bytes / 2,
                storage,
            )?;
        }
        if readback {
            grown(
                &mut sc.readback,
                dev,
                "reprojection read-back",
                out_bytes,
                BufferUsage::Readback,
            )?;
        }
        let [staging, taps, weights, flags, ranges, out] = [
            &sc.staging,
            &sc.taps,
            &sc.weights,
            &sc.flags,
            &sc.ranges,
            &sc.out,
        ]
        .map(|b| b.as_ref().expect("grown above"));
        let push = ReprojectPush {
            width: r.width,
            height: r.height,
            src_width: r.source_width,
            src_height: r.source_height,
            layer_count: r.layers,
            sources: r.source_count as u32,
            targets: r.targets.len() as u32,
            early_termination,
            tiles_x: tile_push.tiles_x,
            tiles_y: tile_push.tiles_y,
            target_tiles_x: target_tiles_x as u32,
            target_tiles_y: target_tiles_y as u32,
            first_target: 0,
            refine_alpha: refinement.map_or(early_termination, |f| f.alpha.min(early_termination)),
            // Above any alpha: no floor.
            floor_alpha: refinement.and_then(|f| f.floor).unwrap_or(2.0),
        };
        let vis = self.visibility.as_ref().filter(|_| visibility);
        let resamplers = match self.refining.iter().find(|(b, _)| refine && *b == r.blend) {
            Some((_, refining)) => refining,
            None => vis.map_or(&self.weights, |v| &v.resamplers),
        };
        let pipeline = match (cubic, r.is_row()) {
            (false, _) => &resamplers.bilinear,
            (true, false) => &resamplers.cubic,
            (true, true) => &resamplers.cubic_row,
        };
        let cmds = self.commands.begin()?;
        cmds.reset_timestamps(&self.stamps);
        staged
            .copy_into(cmds, staging, taps, weights)
            .barrier()
            .timestamp(&self.stamps, 0);
        let front = sc.front.as_ref().filter(|_| visibility);
        if let (Some(v), Some(front)) = (vis, front) {
            let (push, groups) = front_job(
                [r.source_width, r.source_height],
                r.source_count as u32,
                r.layers,
            );
            cmds.dispatch(
                &v.front,
                &[layers, front],
                bytemuck::bytes_of(&push),
                groups,
            )?;
        }
        cmds.dispatch(
            &self.tiles,
            &[layers, flags],
            bytemuck::bytes_of(&tile_push),
            tile_groups,
        )?;
        // Bindings the variant does not read hold the flags (any storage buffer will do).
        let seeds = sc.seeds.as_ref().filter(|_| refine);
        let bindings = [
            layers,
            taps,
            weights,
            flags,
            out,
            ranges,
            front.unwrap_or(flags),
            seeds.unwrap_or(flags),
        ];
        cmds.barrier()
            .dispatch(
                &self.ranges,
                &[flags, taps, ranges],
                bytemuck::bytes_of(&ranges_push),
                [
                    (target_tiles_x as u32).div_ceil(8),
                    (target_tiles_y as u32).div_ceil(8),
                    r.targets.len() as u32,
                ],
            )?
            .barrier()
            .timestamp(&self.stamps, 1);
        let mut bound: Vec<Bound> = bindings.iter().map(|&b| Bound::from(b)).collect();
        for (first, count) in parts {
            let push = ReprojectPush {
                targets: count as u32,
                first_target: first as u32,
                ..push
            };
            // Binding 4: the views; 7: their seeds.
            bound[4] = Bound::range(out, first * view_bytes, count * view_bytes);
            if let Some(seeds) = seeds {
                bound[7] = Bound::range(seeds, first * view_bytes / 2, count * view_bytes / 2);
            }
            let groups = [
                r.width.div_ceil(LOCAL[0] * BLOCK as u32),
                r.height.div_ceil(LOCAL[1] * BLOCK_ROWS as u32),
                count as u32,
            ];
            cmds.dispatch_bound(pipeline, &bound, bytemuck::bytes_of(&push), groups)?;
        }
        cmds.timestamp(&self.stamps, 2);
        if let Some(readback) = sc.readback.as_ref().filter(|_| readback) {
            cmds.barrier().copy(out, 0, readback, 0, out_bytes);
        }
        self.commands.submit_and_wait(&mut self.timeline)?;
        let t = self.stamps.read_ns(3)?;
        Ok(ReprojectTimings {
            tiles_ms: (t[1] - t[0]) / 1e6,
            reproject_ms: (t[2] - t[1]) / 1e6,
        })
    }

    /// Makes the blend by visibility's kernels on first use.
    fn make_visibility_kernels(&mut self) -> Result<(), GpuError> {
        if self.visibility.is_none() {
            self.visibility = Some(VisibilityKernels::new(&self.device)?);
        }
        Ok(())
    }

    /// The alpha in front of every layer texel (the front pass) of `sources` x `layer_count`
    /// layer images of `width` x `height` on the device (for tests against
    /// `layer_front_alpha`).
    pub fn front_alpha(
        &mut self,
        layers: &Buffer,
        [width, height]: [u32; 2],
        sources: u32,
        layer_count: u32,
    ) -> Result<Vec<f32>, GpuError> {
        self.make_visibility_kernels()?;
        let v = self.visibility.as_ref().expect("made above");
        let n = (width * height * sources * layer_count) as usize;
        let front = Buffer::new(
            &self.device,
            "layer front alpha",
            n as u64 * 4,
            BufferUsage::Storage,
        )?;
        let (push, groups) = front_job([width, height], sources, layer_count);
        self.commands.begin()?.dispatch(
            &v.front,
            &[layers, &front],
            bytemuck::bytes_of(&push),
            groups,
        )?;
        self.commands.submit_and_wait(&mut self.timeline)?;
        let bytes = read_buffer(&self.device, &front)?;
        Ok(bytemuck::cast_slice::<u8, f32>(&bytes)[..n].to_vec())
    }

    /// The tile flags of `images` layer images of `width` x `height` on the device, for
    /// `interpolation`'s footprints (for tests against `layer_tile_flags`).
    pub fn tile_flags(
        &mut self,
        layers: &Buffer,
        [width, height]: [u32; 2],
        images: u32,
        interpolation: Interpolation,
    ) -> Result<Vec<f32>, GpuError> {
        let (push, groups, bytes) = tile_job([width, height], images, interpolation);
        let n = (bytes / 4) as usize;
        let flags = Buffer::new(
            &self.device,
            "layer tile flags",
            bytes,
            BufferUsage::Storage,
        )?;
        self.commands.begin()?.dispatch(
            &self.tiles,
            &[layers, &flags],
            bytemuck::bytes_of(&push),
            groups,
        )?;
        self.commands.submit_and_wait(&mut self.timeline)?;
        let bytes = read_buffer(&self.device, &flags)?;
        Ok(bytemuck::cast_slice::<u8, f32>(&bytes)[..n].to_vec())
    }
}
