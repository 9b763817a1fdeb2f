//! The Vulkan ray caster: per frame, the transfer-function table and parameters are copied in,
//! the macro cells are classified against the table, and the ray caster runs in as many
//! dispatches as the longest ray needs (see `ITERATION_BUDGET`).

use std::collections::HashMap;
use std::sync::Arc;

use serde::Serialize;

use super::illumination::{illum_table, IllumKey, IllumParams};
use super::illumination_gpu::IlluminationPass;
use super::layers::{occupied_voxel_box, LayerPlanes, LayerTermination, OccupiedBox};
use super::march::{MarchSettings, RaycastParams, VolumeShape};
use super::raycast_ref::SEED_NONE;
use super::raycaster::Seeds;
use super::rig::Rig;
use super::screen_rect::{rays_meeting, PixelRect};
use super::tf::{pack_table, table_scale, TransferFunction, TABLE_LEN};
use super::RenderError;
use crate::gpu::{
    grown, read_buffer, stage, upload_buffer, Bound, Buffer, BufferUsage, Commands,
    ComputePipeline, Device, PipelineDesc, SpecValue, TexelFormat, Timeline, TimestampPool,
};
use crate::kernels::{spec_id, Kernel};
use crate::volume::{DeviceVolume, Volume, MAX_CHUNKS};

/// The push constants of kernels/raycast.comp: `first_pass` 1 on a ray's first dispatch (its
/// state starts there), 0 when it continues; `first_slot`, the first view slot of the dispatch,
/// whose output binding holds those views' pixels alone; layered, the layers
/// `first_layer..layer_end` the binding holds (one view's, where its layers take more than one
/// binding; else 0 and the layer count); `origin`, for whole views, the first pixel (x | y << 16)
/// of the rectangle the dispatch covers; `slot_end`, the slot past the dispatch's views;
/// `view_group`, for whole views, how many views cast a tile before the next tile is cast.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct RaycastPush {
    pub first_pass: u32,
    pub first_slot: u32,
    pub first_layer: u32,
    pub layer_end: u32,
    pub origin: u32,
    pub slot_end: u32,
    pub view_group: u32,
}

/// Workgroup of the ray caster: 16 x 4 pixels (x fastest, so a subgroup is a row of pixels).
const LOCAL: [u32; 2] = [16, 4];

/// Views whose tile is cast in turn before the next tile: neighbouring views march through
/// nearly the same voxels, which a CPU driver (running workgroups in order) then finds in its
/// caches. Measured on lavapipe with 36 views, 2 threads: 1 (a view at a time) and 36 (all
/// views of a tile) were the slowest of 1-36, 6 among the fastest.
const VIEW_GROUP: u32 = 6;

/// Device timings of one render, ms.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct GpuTimings {
    pub classify_ms: f64,
    pub raycast_ms: f64,
    pub readback_ms: f64,
    /// Computing the illumination volume (0 when the last one still holds).
    pub illumination_ms: f64,
    /// Dispatches of the ray caster (more than one per batch when rays need more iterations
    /// than one dispatch allows).
    pub dispatches: u32,
}

/// The ray caster's device state for one volume.
pub struct GpuRaycaster {
    /// First, so it is dropped first: its Drop waits for the queue, and only then are the
    /// buffers below freed (a submission may still use them).
    commands: Commands,
    device: Arc<Device>,
    volume: DeviceVolume,
    classify: ComputePipeline,
    /// Ray-caster pipelines by variant, made on first use: effects a frame does not use are not
    /// compiled into the kernel it runs.
    raycast: HashMap<Variant, ComputePipeline>,
    /// The illumination pass, made on the first frame with global illumination.
    illumination: Option<IlluminationPass>,
    /// Bound in place of the illumination volume when global illumination is off.
    no_illumination: Buffer,
    /// Loop iterations per dispatch (tests lower it to exercise the state rays carry between
    /// dispatches).
    iteration_budget: u32,
    /// The most bytes a storage binding takes (the device's limit, or a lower one that tests
    /// set to exercise the splits).
    max_binding: u64,
    tf: Buffer,
    empty: Buffer,
    occupied: Buffer,
    params: Buffer,
    staging: Buffer,
    /// The rays' output, per ray its state, and the output's read-back copy (made on the first
    /// render read back to the host).
    out: Option<Buffer>,
    state: Option<Buffer>,
    readback: Option<Buffer>,
    /// Per ray, the slab a layered render is compositing (bound, unused, otherwise too).
    layer_state: Option<Buffer>,
    /// The last occupied box a layered render read back, with the table and isovalue it was
    /// classified under: the next one under the same skips that submission.
    occupied_cache: Option<(Vec<[u32; 4]>, Option<u32>, OccupiedBox)>,
    /// The pixels of a pixel-list render, (view, y << 16 | x) per ray, host-visible and bound
    /// as it is (bound, unused, for whole views too).
    pixel_list: Option<Buffer>,
    timeline: Timeline,
    stamps: TimestampPool,
}

const STAMPS: u32 = 4;

/// One binding of the ray caster's output: views `first_slot..first_slot + views`, their layers
/// `first_layer..layer_end`, at `offset` in the output, `bytes` long.
struct OutputPart {
    first_slot: u32,
    views: u32,
    offset: u64,
    bytes: u64,
    first_layer: u32,
    layer_end: u32,
}

impl OutputPart {
    /// Views `first..first + views` with all `layers` of each, `view_bytes` a view.
    fn whole(first: u64, views: u64, view_bytes: u64, layers: u32) -> Self {
        OutputPart {
            first_slot: first as u32,
            views: views as u32,
            offset: first * view_bytes,
            bytes: views * view_bytes,
            first_layer: 0,
            layer_end: layers,
        }
    }
}

/// Most workgroups one pixel-list dispatch may have along x (the guaranteed minimum of
/// maxComputeWorkGroupCount).
const MAX_LIST_GROUPS: usize = 65_535;

/// Device memory held for a volume and its macro cells (the per-cell value ranges, empty flags
/// and the occupied box), bytes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VolumeMemory {
    pub voxels: u64,
    /// The voxel pairs, chunk overlaps included.
    pub volume_bytes: u64,
    pub macro_cell_bytes: u64,
    pub bytes_per_voxel: f64,
}

/// One pixel of a pixel-list render: grid view (0..36) and position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RayPixel {
    pub view: usize,
    pub x: u32,
    pub y: u32,
}

/// Checks that every listed pixel lies in a view of `rig`.
pub(crate) fn check_pixels(rig: &Rig, pixels: &[RayPixel]) -> Result<(), RenderError> {
    match pixels
        .iter()
        .find(|p| p.view >= rig.view_count() || p.x >= rig.width || p.y >= rig.height)
    {
        Some(p) => Err(RenderError::Invalid(format!(
            "pixel ({}, {}) of view {} lies outside the {} views of {}x{}",
            p.x,
            p.y,
            p.view,
            rig.view_count(),
            rig.width,
            rig.height
        ))),
        None => Ok(()),
    }
}

/// What one batch casts: whole views (in depth layers when given), or the rays of the first
/// `count` entries of the pixel-list buffer.
#[derive(Clone, Copy)]
enum Rays<'a> {
    Views(&'a [usize], Option<LayerPlanes>),
    /// Plain views whose rays resume a front composite at a slab of these planes (`refine_on_device`).
    Seeded(&'a [usize], LayerPlanes),
    List(u32),
}

impl Rays<'_> {
    fn rays(&self, rig: &Rig) -> u64 {
        match self {
            Rays::Views(v, _) | Rays::Seeded(v, _) => {
                v.len() as u64 * u64::from(rig.width) * u64::from(rig.height)
            }
            Rays::List(count) => u64::from(*count),
        }
    }

    /// Output pixels: a ray's layers each, one per ray otherwise.
    fn outputs(&self, rig: &Rig) -> u64 {
        match self {
            Rays::Views(_, Some(l)) => self.rays(rig) * u64::from(l.count),
            _ => self.rays(rig),
        }
    }
}

/// The effects compiled into a ray-caster pipeline (its specialization constants).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Variant {
    skip: bool,
    clips: u32,
    shading: bool,
    iso: bool,
    gi: bool,
    layered: bool,
    /// Layered with the ray's termination rather than each slab's.
    layer_ray_termination: bool,
    /// Layered, one view's layers a range at a time (they take more than one binding).
    layer_ranges: bool,
    pixel_list: bool,
    seeded: bool,
}

impl Variant {
    fn of(march: &MarchSettings, rays: &Rays, parts: &[OutputPart]) -> Self {
        Variant {
            layer_ranges: parts.iter().any(|p| p.first_layer > 0),
            layered: matches!(rays, Rays::Views(_, Some(_))),
            layer_ray_termination: matches!(
                rays,
                Rays::Views(_, Some(p)) if p.termination == LayerTermination::Ray
            ),
            pixel_list: matches!(rays, Rays::List(_)),
            seeded: matches!(rays, Rays::Seeded(..)),
            skip: march.skip,
            clips: RaycastParams::clip_count(march),
            shading: march.shading.is_some(),
            iso: march.iso.is_some(),
            gi: march.gi.is_some(),
        }
    }
}

impl GpuRaycaster {
    /// Uploads the volume and builds its macro-cell grid; `max_binding` lowers the storage
    /// binding limit (tests use it to exercise volume chunking on small volumes).
    pub fn new(
        device: &Arc<Device>,
        volume: &Volume,
        max_binding: Option<u64>,
    ) -> Result<Self, RenderError> {
        let dv = DeviceVolume::upload(device, volume, max_binding)?;
        let classify = ComputePipeline::new(
            device,
            &PipelineDesc {
                kernel: Kernel::MacrocellClassify,
                bindings: 4,
                texels: vec![],
                spec: vec![],
            },
        )?;
        let ncell = (dv.cells[0] * dv.cells[1] * dv.cells[2]) as u64;
        let table_bytes = (TABLE_LEN * 16) as u64;
        let params_bytes = std::mem::size_of::<RaycastParams>() as u64;
        Ok(GpuRaycaster {
            device: device.clone(),
            raycast: HashMap::new(),
            illumination: None,
            iteration_budget: super::march::ITERATION_BUDGET,
            max_binding: max_binding
                .unwrap_or(device.caps().max_binding_bytes())
                .min(device.caps().max_binding_bytes()),
            no_illumination: Buffer::new(device, "no illumination", 16, BufferUsage::Storage)?,
            classify,
            tf: Buffer::new(device, "tf table", table_bytes, BufferUsage::Storage)?,
            empty: Buffer::new(device, "cell empty flags", ncell * 4, BufferUsage::Storage)?,
            occupied: Buffer::new(device, "occupied cell box", 24, BufferUsage::Storage)?,
            params: Buffer::new(device, "raycast params", params_bytes, BufferUsage::Storage)?,
            staging: Buffer::new(
                device,
                "raycast staging",
                table_bytes + params_bytes,
                BufferUsage::Upload,
            )?,
            out: None,
            state: None,
            readback: None,
            layer_state: None,
            occupied_cache: None,
            pixel_list: None,
            commands: Commands::new(device)?,
            timeline: Timeline::new(device)?,
            stamps: TimestampPool::new(device, STAMPS)?,
            volume: dv,
        })
    }

    fn ensure_pipeline(&mut self, v: Variant) -> Result<(), RenderError> {
        if !self.raycast.contains_key(&v) {
            let kernel = if v.skip {
                Kernel::RaycastSkip
            } else {
                Kernel::RaycastNoskip
            };
            let spec = vec![
                (spec_id::LOCAL_X, SpecValue::U32(LOCAL[0])),
                (spec_id::LOCAL_Y, SpecValue::U32(LOCAL[1])),
                (
                    spec_id::VOLUME_CHUNKS,
                    SpecValue::U32(self.volume.layout.chunks as u32),
                ),
                (spec_id::VOLUME_QUADS, SpecValue::Bool(self.volume.quads)),
                (spec_id::RAYCAST_CLIP_PLANES, SpecValue::U32(v.clips)),
                (spec_id::RAYCAST_SHADING, SpecValue::Bool(v.shading)),
                (spec_id::RAYCAST_ISO, SpecValue::Bool(v.iso)),
                (spec_id::RAYCAST_GI, SpecValue::Bool(v.gi)),
                (spec_id::RAYCAST_LAYERED, SpecValue::Bool(v.layered)),
                (spec_id::RAYCAST_PIXEL_LIST, SpecValue::Bool(v.pixel_list)),
                (
                    spec_id::RAYCAST_LAYER_RAY_TERMINATION,
                    SpecValue::Bool(v.layer_ray_termination),
                ),
                (
                    spec_id::RAYCAST_LAYER_RANGES,
                    SpecValue::Bool(v.layer_ranges),
                ),
                (spec_id::RAYCAST_SEEDED, SpecValue::Bool(v.seeded)),
            ];
            let desc = PipelineDesc {
                kernel,
                bindings: MAX_CHUNKS as u32 + 9,
                texels: {
                    let mut t = crate::volume::volume_texels();
                    t.push((MAX_CHUNKS as u32 + 1, TexelFormat::Rgba32Ui));
                    t
                },
                spec,
            };
            self.raycast
                .insert(v, ComputePipeline::new(&self.device, &desc)?);
        }
        Ok(())
    }

    /// Sets the loop iterations a ray runs per dispatch (1..=ITERATION_BUDGET); rays continue
    /// over further dispatches. Lower budgets only cost time; tests use them to make every ray
    /// cross many dispatch boundaries.
    pub fn set_iteration_budget(&mut self, budget: u32) -> Result<(), RenderError> {
        if !(1..=super::march::ITERATION_BUDGET).contains(&budget) {
            return Err(RenderError::Invalid(format!(
                "iteration budget {budget} must be 1..={}",
                super::march::ITERATION_BUDGET
            )));
        }
        self.iteration_budget = budget;
        Ok(())
    }

    /// Times the illumination volume has been computed (0 until a frame asks for global
    /// illumination).
    pub fn illumination_runs(&self) -> u32 {
        self.illumination.as_ref().map_or(0, |p| p.runs())
    }

    /// The current illumination volume (empty before any frame with global illumination).
    pub fn read_illumination(&self) -> Result<Vec<u32>, RenderError> {
        self.illumination
            .as_ref()
            .map_or(Ok(Vec::new()), |p| p.read())
    }

    /// The device volume (dims, chunking, macro-cell build time).
    pub fn volume(&self) -> &DeviceVolume {
        &self.volume
    }

    /// What the device holds for the volume and its macro cells.
    pub fn volume_memory(&self) -> VolumeMemory {
        let v = &self.volume;
        let voxels = (v.dims[0] * v.dims[1] * v.dims[2]) as u64;
        let volume_bytes = v.chunks.iter().map(Buffer::size).sum();
        let macro_cell_bytes = v.ranges.size() + self.empty.size() + self.occupied.size();
        VolumeMemory {
            voxels,
            volume_bytes,
            macro_cell_bytes,
            bytes_per_voxel: (volume_bytes + macro_cell_bytes) as f64 / voxels as f64,
        }
    }

    /// Most views one dispatch may render at this size without an output binding above the
    /// device's storage-binding limit.
    fn batch_views(&self, rig: &Rig, layers: u32) -> usize {
        let per_view = u64::from(rig.width) * u64::from(rig.height) * 16 * u64::from(layers);
        ((self.max_binding / per_view) as usize).clamp(1, super::rig::MAX_RIG_VIEWS)
    }

    fn ensure_layer_state(&mut self, rays: u64) -> Result<(), RenderError> {
        grown(
            &mut self.layer_state,
            &self.device,
            "raycast layer state",
            rays * 8,
            BufferUsage::Storage,
        )?;
        Ok(())
    }

    /// The output of `bytes`, the state of `rays` and, with `readback`, the output's read-back
    /// copy.
    fn ensure_out(&mut self, bytes: u64, rays: u64, readback: bool) -> Result<(), RenderError> {
        let device = &self.device;
        grown(
            &mut self.out,
            device,
            "raycast out",
            bytes,
            BufferUsage::Storage,
        )?;
        let state_bytes = (rays * 8).max(8);
        grown(
            &mut self.state,
            device,
            "raycast state",
            state_bytes,
            BufferUsage::Storage,
        )?;
        if readback {
            grown(
                &mut self.readback,
                device,
                "raycast readback",
                bytes,
                BufferUsage::Readback,
            )?;
        }
        Ok(())
    }

    /// Renders `views` (grid indices) of `rig`: premultiplied RGBA, views * height * width.
    pub fn render(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
    ) -> Result<(Vec<[f32; 4]>, GpuTimings), RenderError> {
        let march = &super::march::limited(rig, march)?;
        let (packed, timings) = self.prepare(rig, march, tf)?;
        self.render_batches(rig, views, march, &packed, None, timings)
    }

    /// Checks the settings, packs the device table (once for every batch) and computes the
    /// illumination volume when the frame needs it.
    fn prepare(
        &mut self,
        rig: &Rig,
        march: &MarchSettings,
        tf: &TransferFunction,
    ) -> Result<(Vec<[u32; 4]>, GpuTimings), RenderError> {
        rig.validate().map_err(RenderError::Invalid)?;
        march.validate().map_err(RenderError::Invalid)?;
        let packed = pack_table(&tf.table(march.step_voxels));
        let mut timings = GpuTimings::default();
        if march.gi.is_some() {
            timings.illumination_ms = self.update_illumination(rig, march, tf)?;
        }
        Ok((packed, timings))
    }

    /// Renders `views` in as many batches as the storage binding needs, `layers` of them each
    /// when given, and reads them back; adds the batches' times to `timings`.
    fn render_batches(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        packed: &[[u32; 4]],
        layers: Option<LayerPlanes>,
        mut timings: GpuTimings,
    ) -> Result<(Vec<[f32; 4]>, GpuTimings), RenderError> {
        let count = layers.map_or(1, |l| l.count);
        let per_view = u64::from(rig.width) * u64::from(rig.height) * u64::from(count);
        let total = usize::try_from(per_view * views.len() as u64).unwrap_or(usize::MAX);
        let mut pixels = super::pixel_buffer(total)?;
        for batch in views.chunks(self.batch_views(rig, count)) {
            let t =
                self.render_batch(rig, Rays::Views(batch, layers), march, packed, &mut pixels)?;
            timings.classify_ms += t.classify_ms;
            timings.raycast_ms += t.raycast_ms;
            timings.readback_ms += t.readback_ms;
            timings.dispatches += t.dispatches;
        }
        Ok((pixels, timings))
    }

    /// Renders `views` of `rig` in `count` depth layers (see `LayerPlanes`): premultiplied RGBA,
    /// views x count x height x width, and the slabs used.
    pub fn render_layers(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
        count: u32,
        termination: LayerTermination,
    ) -> Result<(Vec<[f32; 4]>, LayerPlanes, GpuTimings), RenderError> {
        let march = &super::march::limited(rig, march)?;
        let (packed, planes, timings) = self.prepare_layers(rig, march, tf, count, termination)?;
        let (pixels, timings) =
            self.render_batches(rig, views, march, &packed, Some(planes), timings)?;
        Ok((pixels, planes, timings))
    }

    /// As `render_layers`, leaving the layers in `output()` ([view][layer][y][x]) for a kernel
    /// that reads them there as one texel buffer; each view's layers must fit one storage
    /// binding.
    pub fn render_layers_on_device(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
        count: u32,
        termination: LayerTermination,
    ) -> Result<(LayerPlanes, GpuTimings), RenderError> {
        let march = &super::march::limited(rig, march)?;
        let (packed, planes, mut timings) =
            self.prepare_layers(rig, march, tf, count, termination)?;
        // The layers' reader takes them as one texel buffer.
        let texels = u64::from(rig.width) * u64::from(rig.height) * u64::from(count);
        let max_texels = u64::from(self.device.caps().limits.max_texel_buffer_elements);
        if texels * views.len() as u64 > max_texels {
            return Err(RenderError::Invalid(format!(
                "{} views of {count} layers of {}x{} are more texels than the device reads in one texel buffer ({max_texels}): use fewer layers or sources",
                views.len(),
                rig.width,
                rig.height,
            )));
        }
        timings.dispatches = self.record_batch(
            rig,
            Rays::Views(views, Some(planes)),
            march,
            &packed,
            false,
            None,
        )?;
        self.commands.submit_and_wait(&mut self.timeline)?;
        let t = self.stamps.read_ns(STAMPS)?;
        timings.classify_ms = (t[1] - t[0]) / 1e6;
        timings.raycast_ms = (t[2] - t[1]) / 1e6;
        Ok((planes, timings))
    }

    /// Finishes the rays of `views` of `rig` that `seeds` names, in place in `out`: `out` holds a
    /// front composite per pixel ([view][y][x] RGBA f32) and `seeds` (a `uvec2` per pixel, the
    /// ray state's layout) a slab of `planes` in x, or `SEED_NONE` for a pixel to keep as it
    /// is. A seeded ray resumes its composite at the first sample of that slab and marches
    /// on as the plain ray would (the seeds are overwritten with the rays' state). The
    /// reprojection's refinement: the rest of each ray whose composite reached the refinement's
    /// alpha is ray cast, from the slab in front of the one where it did.
    #[allow(clippy::too_many_arguments)]
    pub fn refine_on_device(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
        planes: LayerPlanes,
        out: &Buffer,
        seeds: &Buffer,
    ) -> Result<GpuTimings, RenderError> {
        let march = &super::march::limited(rig, march)?;
        let (packed, mut timings) = self.prepare(rig, march, tf)?;
        timings.dispatches = self.record_batch(
            rig,
            Rays::Seeded(views, planes),
            march,
            &packed,
            false,
            Some((out, seeds)),
        )?;
        self.commands.submit_and_wait(&mut self.timeline)?;
        let t = self.stamps.read_ns(STAMPS)?;
        timings.classify_ms = (t[1] - t[0]) / 1e6;
        timings.raycast_ms = (t[2] - t[1]) / 1e6;
        Ok(timings)
    }

    /// `refine_on_device` from and into host memory.
    pub fn refine(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
        seeds: Seeds,
    ) -> Result<(Vec<[f32; 4]>, GpuTimings), RenderError> {
        let out = upload_buffer(
            &self.device,
            "refined views",
            bytemuck::cast_slice(seeds.front),
        )?;
        let state: Vec<[u32; 2]> = seeds.slabs.iter().map(|&k| [k, SEED_NONE]).collect();
        let state = upload_buffer(
            &self.device,
            "refinement seeds",
            bytemuck::cast_slice(&state),
        )?;
        let timings = self.refine_on_device(rig, views, march, tf, seeds.planes, &out, &state)?;
        let bytes = read_buffer(&self.device, &out)?;
        let px = bytemuck::cast_slice(&bytes[..seeds.front.len() * 16]).to_vec();
        Ok((px, timings))
    }

    /// `prepare`, then the slabs of `count` layers over the occupied cells.
    fn prepare_layers(
        &mut self,
        rig: &Rig,
        march: &MarchSettings,
        tf: &TransferFunction,
        count: u32,
        termination: LayerTermination,
    ) -> Result<(Vec<[u32; 4]>, LayerPlanes, GpuTimings), RenderError> {
        let (packed, timings) = self.prepare(rig, march, tf)?;
        let occupied = self.occupied_box(rig, march, &packed)?;
        let planes = LayerPlanes::new(self.shape(), rig, occupied, count, termination)?;
        // A view's layers may take several bindings, a range of layers each; one layer has to
        // fit one.
        let layer_bytes = u64::from(rig.width) * u64::from(rig.height) * 16;
        if layer_bytes > self.max_binding {
            return Err(RenderError::Invalid(format!(
                "one layer of {}x{} takes {layer_bytes} bytes, more than one storage binding holds ({}): use a smaller frame",
                rig.width, rig.height, self.max_binding
            )));
        }
        Ok((packed, planes, timings))
    }

    /// The box of macro cells that are not empty under `march` and the table: a batch of no
    /// views runs the classification alone.
    fn occupied_box(
        &mut self,
        rig: &Rig,
        march: &MarchSettings,
        packed: &[[u32; 4]],
    ) -> Result<OccupiedBox, RenderError> {
        // The classification reads the volume (this ray caster's own), the table and the
        // isovalue alone.
        let iso = march.iso.map(|i| i.value.to_bits());
        if let Some((table, key, found)) = &self.occupied_cache {
            if table.as_slice() == packed && *key == iso {
                return Ok(*found);
            }
        }
        self.record_batch(rig, Rays::Views(&[], None), march, packed, false, None)?;
        self.commands.submit_and_wait(&mut self.timeline)?;
        let bytes = read_buffer(&self.device, &self.occupied)?;
        let w: &[u32] = bytemuck::cast_slice(&bytes[..24]);
        let found = ([w[0], w[1], w[2]], [w[3], w[4], w[5]]);
        self.occupied_cache = Some((packed.to_vec(), iso, found));
        Ok(found)
    }

    /// Recomputes the illumination volume when the light, transfer function or clipping changed.
    fn update_illumination(
        &mut self,
        rig: &Rig,
        march: &MarchSettings,
        tf: &TransferFunction,
    ) -> Result<f64, RenderError> {
        let rp = RaycastParams::new(self.shape(), rig, &[], march);
        let params = IllumParams::new(self.shape(), &rp, march);
        let key = IllumKey {
            table: pack_table(&illum_table(tf, &params)),
            params,
        };
        if self.illumination.is_none() {
            self.illumination = Some(IlluminationPass::new(&self.device, &self.volume)?);
        }
        self.illumination
            .as_mut()
            .unwrap()
            .update(&self.volume, key)
    }

    pub fn shape(&self) -> VolumeShape {
        VolumeShape {
            dims: self.volume.dims,
            spacing: self.volume.spacing,
            chunk_slices: self.volume.layout.chunk_slices,
        }
    }

    /// Submits `views` (at most one batch) without waiting for them: they are classified and
    /// ray cast into `output()`, and `signal` is signalled when they are done. The frame loop
    /// (src/timeline) chains the synthesis of these views to that signal.
    pub fn submit_views(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
        signal: &mut Timeline,
    ) -> Result<u64, RenderError> {
        let march = &super::march::limited(rig, march)?;
        rig.validate().map_err(RenderError::Invalid)?;
        march.validate().map_err(RenderError::Invalid)?;
        if views.len() > self.batch_views(rig, 1) {
            return Err(RenderError::Invalid(format!(
                "{} views of {}x{} do not fit one storage binding",
                views.len(),
                rig.width,
                rig.height
            )));
        }
        if march.gi.is_some() {
            self.update_illumination(rig, march, tf)?;
        }
        let packed = pack_table(&tf.table(march.step_voxels));
        self.record_batch(rig, Rays::Views(views, None), march, &packed, false, None)?;
        Ok(self.commands.submit(&[], signal)?)
    }

    /// The ray-cast views of the last submission (premultiplied RGBA, views x height x width).
    pub fn output(&self) -> Option<&Buffer> {
        self.out.as_ref()
    }

    fn render_batch(
        &mut self,
        rig: &Rig,
        rays: Rays,
        march: &MarchSettings,
        packed: &[[u32; 4]],
        pixels: &mut Vec<[f32; 4]>,
    ) -> Result<GpuTimings, RenderError> {
        let n_px = rays.outputs(rig);
        let passes = self.record_batch(rig, rays, march, packed, true, None)?;
        self.commands.submit_and_wait(&mut self.timeline)?;

        let t = self.stamps.read_ns(STAMPS)?;
        let readback = self.readback.as_ref().expect("made by record_batch");
        let bytes = readback
            .mapped()
            .ok_or_else(|| RenderError::Invalid("readback memory is not host-visible".into()))?;
        pixels.extend_from_slice(bytemuck::cast_slice(&bytes[..(n_px * 16) as usize]));
        Ok(GpuTimings {
            classify_ms: (t[1] - t[0]) / 1e6,
            raycast_ms: (t[2] - t[1]) / 1e6,
            readback_ms: (t[3] - t[2]) / 1e6,
            illumination_ms: 0.0,
            dispatches: passes,
        })
    }

    /// Casts the rays of `pixels` (grid view, x, y) of `rig`: premultiplied RGBA, one per entry
    /// in its order, each bit-identical to that pixel of the whole view.
    pub fn render_pixels(
        &mut self,
        rig: &Rig,
        pixels: &[RayPixel],
        march: &MarchSettings,
        tf: &TransferFunction,
    ) -> Result<(Vec<[f32; 4]>, GpuTimings), RenderError> {
        let march = &super::march::limited(rig, march)?;
        check_pixels(rig, pixels)?;
        let (packed, mut timings) = self.prepare(rig, march, tf)?;
        let mut out = super::pixel_buffer(pixels.len())?;
        let per_batch = ((self.max_binding / 16) as usize)
            .min(MAX_LIST_GROUPS * (LOCAL[0] * LOCAL[1]) as usize);
        for batch in pixels.chunks(per_batch) {
            self.write_pixel_list(batch)?;
            let t = self.render_batch(
                rig,
                Rays::List(batch.len() as u32),
                march,
                &packed,
                &mut out,
            )?;
            timings.classify_ms += t.classify_ms;
            timings.raycast_ms += t.raycast_ms;
            timings.readback_ms += t.readback_ms;
            timings.dispatches += t.dispatches;
        }
        Ok((out, timings))
    }

    /// Writes `pixels` into the pixel-list buffer (after the last submission that read it).
    fn write_pixel_list(&mut self, pixels: &[RayPixel]) -> Result<(), RenderError> {
        self.commands.wait_pending()?;
        let bytes = (pixels.len() as u64 * 8).max(8);
        let map = grown(
            &mut self.pixel_list,
            &self.device,
            "raycast pixel list",
            bytes,
            BufferUsage::Upload,
        )?
        .mapped_mut()
        .ok_or_else(|| RenderError::Invalid("upload memory is not host-visible".into()))?;
        for (dst, p) in map.chunks_exact_mut(8).zip(pixels) {
            dst[..4].copy_from_slice(&(p.view as u32).to_le_bytes());
            dst[4..].copy_from_slice(&(p.y << 16 | p.x).to_le_bytes());
        }
        Ok(())
    }

    /// How a batch's output is bound, a dispatch at a time: views as many at a time as one
    /// storage binding holds; a view whose layers take more than one binding alone, a range of
    /// its layers at a time; a pixel list whole.
    fn output_parts(&self, rig: &Rig, rays: &Rays) -> Result<Vec<OutputPart>, RenderError> {
        let (views, layers) = match rays {
            Rays::Views(views, layers) => (views, *layers),
            Rays::Seeded(views, _) => (views, None),
            Rays::List(_) => {
                let bytes = rays.outputs(rig).max(1) * 16;
                return Ok(vec![OutputPart::whole(0, 1, bytes, 1)]);
            }
        };
        let count = layers.map_or(1, |l| l.count);
        let layer_bytes = u64::from(rig.width) * u64::from(rig.height) * 16;
        let view_bytes = layer_bytes * u64::from(count);
        let caps = self.device.caps();
        if view_bytes <= self.max_binding {
            let ranges = caps
                .binding_parts_within(self.max_binding, view_bytes, views.len() as u64)
                .ok_or_else(|| {
                    RenderError::Invalid(format!(
                        "a view of {}x{} in {count} layers takes {view_bytes} bytes: no storage binding of this device holds it at an offset the device accepts",
                        rig.width, rig.height
                    ))
                })?;
            return Ok(ranges
                .into_iter()
                .map(|(first, n)| OutputPart::whole(first, n, view_bytes, count))
                .collect());
        }
        // Every range of layers starts at a multiple of one layer's bytes.
        let ranges = caps
            .binding_parts_within(self.max_binding, layer_bytes, u64::from(count))
            .filter(|_| layer_bytes % caps.limits.min_storage_buffer_offset_alignment.max(1) == 0)
            .ok_or_else(|| {
                RenderError::Invalid(format!(
                    "the layers of a {}x{} view take {view_bytes} bytes, more than one storage binding holds, and one layer ({layer_bytes} bytes) does not start a binding at an offset the device accepts: use a frame of an even number of pixels",
                    rig.width, rig.height
                ))
            })?;
        Ok((0..views.len() as u64)
            .flat_map(|v| {
                ranges.iter().map(move |&(k0, n)| OutputPart {
                    first_slot: v as u32,
                    views: 1,
                    offset: (v * u64::from(count) + k0) * layer_bytes,
                    bytes: n * layer_bytes,
                    first_layer: k0 as u32,
                    layer_end: (k0 + n) as u32,
                })
            })
            .collect())
    }

    /// Records one batch into the command buffer (begun here, after its last submission has
    /// finished, so the staging memory is free); returns the ray-caster dispatches. `external`:
    /// the output and ray state to bind instead of the ray caster's own (a seeded render's).
    fn record_batch(
        &mut self,
        rig: &Rig,
        rays: Rays,
        march: &MarchSettings,
        packed: &[[u32; 4]],
        readback: bool,
        external: Option<(&Buffer, &Buffer)>,
    ) -> Result<u32, RenderError> {
        // The occupied box, for the rectangle of rays that can meet it (kept between frames of
        // one transfer function and isovalue; otherwise one classification more).
        let occupied = match rays {
            Rays::Views(views, _) if march.skip && !views.is_empty() => {
                Some(self.occupied_box(rig, march, packed)?)
            }
            _ => None,
        };
        self.commands.wait_pending()?;
        let ray_count = rays.rays(rig);
        let n_px = rays.outputs(rig);
        // The rays' state is bound whole.
        if ray_count * 8 > self.max_binding {
            return Err(RenderError::Invalid(format!(
                "{ray_count} rays at once need {} bytes of state, more than one storage binding holds ({}): render fewer views at a time",
                ray_count * 8,
                self.max_binding
            )));
        }
        match external {
            Some((out, state)) if out.size() < n_px * 16 || state.size() < ray_count * 8 => {
                return Err(RenderError::Invalid(format!(
                    "a seeded render of {ray_count} rays needs {} bytes of output and {} of state; it was given {} and {}",
                    n_px * 16,
                    ray_count * 8,
                    out.size(),
                    state.size()
                )));
            }
            Some(_) => {}
            None => self.ensure_out(n_px * 16, ray_count, readback)?,
        }
        self.ensure_layer_state(ray_count)?;
        if self.pixel_list.is_none() {
            self.write_pixel_list(&[])?;
        }
        let parts = self.output_parts(rig, &rays)?;
        let variant = Variant::of(march, &rays, &parts);
        self.ensure_pipeline(variant)?;
        let all_views: Vec<usize> = (0..rig.view_count()).collect();
        let (views, layers, seed_planes) = match rays {
            Rays::Views(views, layers) => (views, layers, None),
            Rays::Seeded(views, planes) => (views, None, Some(planes)),
            Rays::List(_) => (&all_views[..], None, None),
        };
        let mut params = RaycastParams::new(self.shape(), rig, views, march);
        params.control[0] = self.iteration_budget;
        if let Some(l) = layers.or(seed_planes) {
            params.layers = l.params();
            params.layers_control = l.control();
        }
        // With skipping, whole views cover only the pixels whose rays can meet the occupied
        // box (none where no cell is occupied); a seeded render keeps every pixel's seed, so it
        // covers the frame.
        let rect = match (rays, occupied) {
            (Rays::Views(views, _), Some(occupied)) => {
                occupied_voxel_box(&occupied, self.volume.dims)
                    .map_or(PixelRect::first_pixel(), |(lo, hi)| {
                        rays_meeting(&params, views.len(), lo, hi)
                    })
            }
            _ => PixelRect::full(rig.width, rig.height),
        };
        let tiles = [
            rect.width().div_ceil(LOCAL[0]),
            rect.height().div_ceil(LOCAL[1]),
        ];
        if let Rays::List(count) = rays {
            params.image[2] = count;
        }
        let dv = &self.volume;

        let staged = stage(
            &mut self.staging,
            bytemuck::cast_slice(packed),
            bytemuck::bytes_of(&params),
        )?;

        let ncell = (dv.cells[0] * dv.cells[1] * dv.cells[2]) as u32;
        let classify_push = crate::volume::MacrocellPush::new(
            dv.dims,
            dv.layout.chunk_slices,
            dv.cells,
            TABLE_LEN,
            table_scale(),
            march.iso.map(|_| params.iso[0]),
        );
        let (out, state) =
            external.unwrap_or_else(|| (self.out.as_ref().unwrap(), self.state.as_ref().unwrap()));
        let pipeline = &self.raycast[&variant];
        let illum = match (&self.illumination, variant.gi) {
            (Some(pass), true) => pass.buffer().unwrap_or(&self.no_illumination),
            _ => &self.no_illumination,
        };
        let layer_state = self.layer_state.as_ref().unwrap();
        let mut bindings = crate::volume::volume_bindings(&dv.chunks);
        let out_binding = bindings.len() + 3;
        bindings.extend([
            &self.empty,
            &self.tf,
            &self.params,
            out,
            state,
            &self.occupied,
            illum,
            layer_state,
            self.pixel_list.as_ref().unwrap(),
        ]);
        let passes = params.passes();

        let cmds = self.commands.begin()?;
        cmds.reset_timestamps(&self.stamps);
        staged
            .copy_into(cmds, &self.staging, &self.tf, &self.params)
            .fill(&self.occupied, 0, 12, u32::MAX)
            .fill(&self.occupied, 12, 12, 0)
            .barrier()
            .timestamp(&self.stamps, 0)
            .dispatch(
                &self.classify,
                &[&dv.ranges, &self.tf, &self.empty, &self.occupied],
                bytemuck::bytes_of(&classify_push),
                [ncell.div_ceil(64), 1, 1],
            )?
            .barrier()
            .timestamp(&self.stamps, 1);
        if layers.is_some() || rect != PixelRect::full(rig.width, rig.height) {
            // Slabs a ray never reaches, and pixels outside the rectangle, stay transparent.
            cmds.fill(out, 0, n_px * 16, 0).barrier();
        }
        let mut bound: Vec<Bound> = bindings.iter().map(|&b| Bound::from(b)).collect();
        // Buffers kept from larger renders are bound no larger than this one needs.
        bound[out_binding + 1] = Bound::range(state, 0, ray_count.max(1) * 8);
        bound[out_binding + 4] = Bound::range(layer_state, 0, ray_count.max(1) * 8);
        let mut dispatched = false;
        // A range of one view's layers needs the one before it finished: its rays resume where
        // they stopped there, so every pass of a range comes before the next range.
        for part in &parts {
            bound[out_binding] = Bound::range(out, part.offset, part.bytes);
            let view_group = VIEW_GROUP.min(part.views);
            let groups = match rays {
                Rays::Views(..) | Rays::Seeded(..) => [
                    tiles[0] * view_group,
                    tiles[1],
                    part.views.div_ceil(view_group),
                ],
                Rays::List(count) => [count.div_ceil(LOCAL[0] * LOCAL[1]), 1, 1],
            };
            for pass in 0..passes * u32::from(ray_count > 0) {
                if dispatched {
                    cmds.barrier();
                }
                let push = RaycastPush {
                    first_pass: u32::from(pass == 0 && part.first_layer == 0),
                    first_slot: part.first_slot,
                    first_layer: part.first_layer,
                    layer_end: part.layer_end,
                    origin: rect.x0 | rect.y0 << 16,
                    slot_end: part.first_slot + part.views,
                    view_group,
                };
                cmds.dispatch_bound(pipeline, &bound, bytemuck::bytes_of(&push), groups)?;
                dispatched = true;
            }
        }
        cmds.timestamp(&self.stamps, 2);
        // Without read-back the views' consumer orders itself after them (the frame loop's
        // semaphore); no barrier here, so that semaphore is the only ordering.
        if readback {
            let readback_buf = self.readback.as_ref().expect("made above");
            cmds.barrier().copy(out, 0, readback_buf, 0, n_px * 16);
        }
        cmds.timestamp(&self.stamps, 3);
        Ok(passes)
    }

    /// GPU ns of the last batch's stages: classify start, ray cast end.
    pub fn last_span_ns(&self) -> Result<(f64, f64), RenderError> {
        let t = self.stamps.read_ns(STAMPS)?;
        Ok((t[0], t[2]))
    }

    /// The per-cell empty flags of the last render (for tests against the CPU classification).
    pub fn read_empty_flags(&self) -> Result<Vec<u32>, RenderError> {
        let bytes = read_buffer(&self.device, &self.empty)?;
        let n = self.volume.cells.iter().product::<usize>();
        Ok(bytemuck::cast_slice::<u8, u32>(&bytes)[..n].to_vec())
    }
}
