//! One interface over the two ray-caster backends.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::illumination::{illum_table, illumination_volume, IllumKey, IllumParams};
use super::layers::{LayerPlanes, LayerTermination};
use super::march::{MarchSettings, RaycastParams, VolumeShape};
use super::raycast_gpu::GpuRaycaster;
use super::raycast_gpu::{check_pixels, RayPixel};
use super::raycast_ref::{
    occupied_cells, refine_view, render_pixels, render_view, render_view_layers, RefFrame,
};
use super::rig::Rig;
use super::tf::{pack_table, table_scale, TransferFunction};
use super::RenderError;
use crate::gpu::Device;
use crate::volume::{CellGrid, Volume};

/// Pixels, the slabs of a layered render, and the timings.
type AnyRender = (Vec<[f32; 4]>, Option<LayerPlanes>, RenderTimings);

/// What one render casts.
#[derive(Clone, Copy)]
enum Job<'a> {
    /// Whole views (grid indices), in (layers, termination) when given.
    Views(&'a [usize], Option<(u32, LayerTermination)>),
    /// The rays of single pixels.
    Pixels(&'a [RayPixel]),
    /// Whole views resumed from front composites at slabs of the planes (`Raycaster::refine`).
    Refine(&'a [usize], Seeds<'a>),
}

/// What a refinement resumes: per pixel of the views ([view][y][x]) a front composite and the
/// slab of `planes` its ray resumes at (`SEED_NONE`: the pixel stays as it is).
#[derive(Clone, Copy)]
pub struct Seeds<'a> {
    pub planes: LayerPlanes,
    pub slabs: &'a [u32],
    pub front: &'a [[f32; 4]],
}

/// Where rendering runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    Vulkan,
    Reference,
}

/// Timings of one render, ms.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct RenderTimings {
    /// Building the macro-cell grid (once per volume).
    pub macrocell_build_ms: f64,
    /// Classifying the cells against the transfer function (per frame).
    pub classify_ms: f64,
    /// Computing the illumination volume of global illumination (0 when it is off or the last
    /// one still holds).
    pub illumination_ms: f64,
    /// Ray casting all requested views.
    pub raycast_ms: f64,
    /// raycast_ms divided by the view count.
    pub ms_per_view: f64,
    /// Wall time of the whole render call on the host.
    pub wall_ms: f64,
    pub dispatches: u32,
}

/// A ray caster bound to one volume.
pub enum Raycaster {
    Vulkan(Box<GpuRaycaster>),
    Reference {
        volume: Arc<Volume>,
        grid: CellGrid,
        build_ms: f64,
        illumination: Box<ReferenceIllumination>,
    },
}

/// The reference backend's illumination volume and what it was computed for.
#[derive(Default)]
pub struct ReferenceIllumination {
    current: Option<(IllumKey, Vec<u32>)>,
    runs: u32,
}

impl ReferenceIllumination {
    /// The illumination volume for `params` and `tf`, recomputed only when they changed; and
    /// the ms it took.
    fn update(&mut self, params: IllumParams, tf: &TransferFunction, vol: &Volume) -> f64 {
        let table = illum_table(tf, &params);
        let key = IllumKey {
            params,
            table: pack_table(&table),
        };
        if self.current.as_ref().is_some_and(|(k, _)| *k == key) {
            return 0.0;
        }
        let start = Instant::now();
        let illum = illumination_volume(&params, vol, &table);
        self.current = Some((key, illum));
        self.runs += 1;
        start.elapsed().as_secs_f64() * 1e3
    }
}

impl Raycaster {
    /// A Vulkan ray caster on `device`.
    pub fn vulkan(device: &Arc<Device>, volume: &Volume) -> Result<Self, RenderError> {
        Ok(Raycaster::Vulkan(Box::new(GpuRaycaster::new(
            device, volume, None,
        )?)))
    }

    /// The CPU reference ray caster.
    pub fn reference(volume: Arc<Volume>) -> Self {
        let start = Instant::now();
        let grid = CellGrid::build(&volume);
        Raycaster::Reference {
            volume,
            grid,
            build_ms: start.elapsed().as_secs_f64() * 1e3,
            illumination: Box::default(),
        }
    }

    /// Times the illumination volume has been computed: it runs only for frames with global
    /// illumination, and again only when the light, transfer function or clipping change.
    pub fn illumination_runs(&self) -> u32 {
        match self {
            Raycaster::Vulkan(gpu) => gpu.illumination_runs(),
            Raycaster::Reference { illumination, .. } => illumination.runs,
        }
    }

    /// The current illumination volume (packed unorm16 shadow | ambient occlusion << 16).
    pub fn illumination(&self) -> Result<Vec<u32>, RenderError> {
        match self {
            Raycaster::Vulkan(gpu) => gpu.read_illumination(),
            Raycaster::Reference { illumination, .. } => Ok(illumination
                .current
                .as_ref()
                .map_or(Vec::new(), |(_, v)| v.clone())),
        }
    }

    /// The Vulkan ray caster, where this is one.
    pub fn gpu(&mut self) -> Option<&mut GpuRaycaster> {
        match self {
            Raycaster::Vulkan(gpu) => Some(gpu),
            Raycaster::Reference { .. } => None,
        }
    }

    /// The volume's dimensions and spacing.
    pub fn volume_shape(&self) -> VolumeShape {
        match self {
            Raycaster::Vulkan(gpu) => gpu.shape(),
            Raycaster::Reference { volume, .. } => VolumeShape {
                dims: volume.dims,
                spacing: volume.spacing,
                chunk_slices: volume.dims[2],
            },
        }
    }

    pub fn backend(&self) -> Backend {
        match self {
            Raycaster::Vulkan(_) => Backend::Vulkan,
            Raycaster::Reference { .. } => Backend::Reference,
        }
    }

    /// Renders `views` (grid indices, row-major) of `rig`; returns premultiplied RGBA,
    /// views * height * width, in the order of `views`.
    pub fn render(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
    ) -> Result<(Vec<[f32; 4]>, RenderTimings), RenderError> {
        let (px, _, t) = self.render_any(rig, Job::Views(views, None), march, tf)?;
        Ok((px, t))
    }

    /// Casts the rays of `pixels` alone (probes, re-rendered tiles): premultiplied RGBA, one per
    /// entry in its order, each bit-identical to that pixel of the whole view. `ms_per_view` is
    /// the time per view's worth of rays (width x height), to set against a whole view's.
    pub fn render_pixels(
        &mut self,
        rig: &Rig,
        pixels: &[RayPixel],
        march: &MarchSettings,
        tf: &TransferFunction,
    ) -> Result<(Vec<[f32; 4]>, RenderTimings), RenderError> {
        let (px, _, t) = self.render_any(rig, Job::Pixels(pixels), march, tf)?;
        Ok((px, t))
    }

    /// Renders `views` of `rig` in `count` depth layers (`LayerPlanes`): premultiplied RGBA,
    /// views x count x height x width (layer k of a view composited from its slab's front
    /// face), and the slabs.
    pub fn render_layers(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
        count: u32,
        termination: LayerTermination,
    ) -> Result<(Vec<[f32; 4]>, LayerPlanes, RenderTimings), RenderError> {
        let (px, planes, t) = self.render_any(
            rig,
            Job::Views(views, Some((count, termination))),
            march,
            tf,
        )?;
        Ok((px, planes.expect("layered render returns its planes"), t))
    }

    /// Finishes the rays that `seeds` names in `views` of `rig`: each pixel's front composite,
    /// and where its seed names a slab, the plain ray's march from that slab's first sample on,
    /// composited under it (views x height x width, premultiplied RGBA).
    pub fn refine(
        &mut self,
        rig: &Rig,
        views: &[usize],
        march: &MarchSettings,
        tf: &TransferFunction,
        seeds: Seeds,
    ) -> Result<(Vec<[f32; 4]>, RenderTimings), RenderError> {
        let want = views.len() * (rig.width * rig.height) as usize;
        if seeds.slabs.len() != want || seeds.front.len() != want {
            return Err(RenderError::Invalid(format!(
                "refining {} views of {}x{} takes {want} seeds and front pixels, not {} and {}",
                views.len(),
                rig.width,
                rig.height,
                seeds.slabs.len(),
                seeds.front.len()
            )));
        }
        let (px, _, t) = self.render_any(rig, Job::Refine(views, seeds), march, tf)?;
        Ok((px, t))
    }

    fn render_any(
        &mut self,
        rig: &Rig,
        job: Job,
        march: &MarchSettings,
        tf: &TransferFunction,
    ) -> Result<AnyRender, RenderError> {
        rig.validate().map_err(RenderError::Invalid)?;
        let all_views: Vec<usize> = (0..rig.view_count()).collect();
        let (views, layers, listed, seeds): (&[usize], _, _, _) = match job {
            Job::Views(views, layers) => (views, layers, None, None),
            Job::Pixels(p) => (&all_views, None, Some(p), None),
            Job::Refine(views, seeds) => (views, None, None, Some(seeds)),
        };
        if views.is_empty() || views.iter().any(|&v| v >= rig.view_count()) {
            return Err(RenderError::Invalid(format!(
                "views {views:?} must be view indices 0..{} of the {} rig",
                rig.view_count(),
                rig.layout_name()
            )));
        }
        if let Some(p) = listed {
            check_pixels(rig, p)?;
        }
        let shape = self.volume_shape();
        let start = Instant::now();
        let (pixels, planes, mut t) = match self {
            Raycaster::Vulkan(gpu) => {
                let (px, planes, g) = match (layers, listed) {
                    _ if seeds.is_some() => {
                        let (px, g) = gpu.refine(rig, views, march, tf, seeds.expect("matched"))?;
                        (px, None, g)
                    }
                    (_, Some(p)) => {
                        let (px, g) = gpu.render_pixels(rig, p, march, tf)?;
                        (px, None, g)
                    }
                    (None, None) => {
                        let (px, g) = gpu.render(rig, views, march, tf)?;
                        (px, None, g)
                    }
                    (Some((count, termination)), None) => {
                        let (px, planes, g) =
                            gpu.render_layers(rig, views, march, tf, count, termination)?;
                        (px, Some(planes), g)
                    }
                };
                let t = RenderTimings {
                    macrocell_build_ms: gpu.volume().build_ms,
                    classify_ms: g.classify_ms,
                    illumination_ms: g.illumination_ms,
                    raycast_ms: g.raycast_ms,
                    dispatches: g.dispatches,
                    ..Default::default()
                };
                (px, planes, t)
            }
            Raycaster::Reference {
                volume,
                grid,
                build_ms,
                illumination,
            } => {
                let march = &super::march::limited(rig, march)?;
                march.validate().map_err(RenderError::Invalid)?;
                let table = tf.table(march.step_voxels);
                let mut params = RaycastParams::new(shape, rig, views, march);
                let c0 = Instant::now();
                let empty = grid.classify(&table, table_scale(), march.iso.map(|_| params.iso[0]));
                let classify_ms = c0.elapsed().as_secs_f64() * 1e3;
                let planes = match layers {
                    Some((count, termination)) => Some(LayerPlanes::new(
                        shape,
                        rig,
                        occupied_cells(&params, &empty),
                        count,
                        termination,
                    )?),
                    None => None,
                };
                if let Some(p) = planes.or(seeds.map(|s| s.planes)) {
                    params.layers = p.params();
                    params.layers_control = p.control();
                }
                let per_view =
                    (rig.width * rig.height) as usize * planes.map_or(1, |p| p.count as usize);
                let illumination_ms = if march.gi.is_some() {
                    illumination.update(IllumParams::new(shape, &params, march), tf, volume)
                } else {
                    0.0
                };
                let frame = RefFrame {
                    volume,
                    table: &table,
                    empty: &empty,
                    illum: march
                        .gi
                        .and(illumination.current.as_ref())
                        .map(|(_, v)| v.as_slice()),
                    skip: march.skip,
                };
                let total = listed.map_or(per_view.saturating_mul(views.len()), <[_]>::len);
                let mut px = super::pixel_buffer(total)?;
                px.resize(total, [0.0; 4]);
                let r0 = Instant::now();
                if let Some(p) = listed {
                    render_pixels(&params, frame, p, &mut px);
                } else if let Some(s) = seeds {
                    px.copy_from_slice(s.front);
                    for (slot, (out, slabs)) in px
                        .chunks_mut(per_view)
                        .zip(s.slabs.chunks(per_view))
                        .enumerate()
                    {
                        refine_view(&params, frame, slot, slabs, out);
                    }
                } else {
                    for (slot, out) in px.chunks_mut(per_view).enumerate() {
                        match planes {
                            Some(_) => render_view_layers(&params, frame, slot, out),
                            None => render_view(&params, frame, slot, out),
                        }
                    }
                }
                let t = RenderTimings {
                    macrocell_build_ms: *build_ms,
                    classify_ms,
                    illumination_ms,
                    raycast_ms: r0.elapsed().as_secs_f64() * 1e3,
                    dispatches: 0,
                    ..Default::default()
                };
                (px, planes, t)
            }
        };
        t.ms_per_view = match listed {
            Some(p) => t.raycast_ms * f64::from(rig.width * rig.height) / p.len().max(1) as f64,
            None => t.raycast_ms / views.len() as f64,
        };
        t.wall_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok((pixels, planes, t))
    }
}
