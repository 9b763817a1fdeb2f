//! A light field by layered synthesis: the sources ray cast in layers, the targets reprojected.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::reproject_gpu::{GpuReprojector, TargetViews};
use super::reproject_ref::{reproject, reproject_seeded};
use super::sources::SourceSet;
use super::taps::{Blend, Interpolation, Reprojection};
use super::LayeredError;
use crate::gpu::{Buffer, Device};
use crate::render::{
    LayerPlanes, LayerTermination, MarchSettings, Raycaster, Rig, Seeds, TransferFunction,
};

/// Which blend of the sources' layers a light field uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BlendChoice {
    /// By visibility where the march has an isosurface, by weight elsewhere: the blend by
    /// visibility mends the cracks where slab boundaries cut an opaque surface and costs
    /// reprojection time that translucent scenes do not win back (docs/layered.md).
    #[default]
    Auto,
    Weights,
    Visibility,
}

impl BlendChoice {
    /// The blend for a march.
    pub fn resolve(self, march: &MarchSettings) -> Blend {
        match self {
            BlendChoice::Auto if march.iso.is_some() => Blend::Visibility,
            BlendChoice::Auto | BlendChoice::Weights => Blend::Weights,
            BlendChoice::Visibility => Blend::Visibility,
        }
    }
}

/// How a light field is synthesised from layers. The defaults (8 layers from the 4 corners, ray
/// termination, Catmull-Rom, the blend for the scene) are the cheapest settings within 0.5 dB of
/// the best measured on the 6 x 6 rig (docs/layered.md).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LayeredSettings {
    /// Depth layers per source view.
    pub layers: u32,
    /// The source views that are ray cast in layers.
    pub sources: SourceSet,
    /// Early termination in the sources' layers.
    pub termination: LayerTermination,
    /// How the shifted layers are resampled.
    pub interpolation: Interpolation,
    /// How the sources' resampled layers are blended.
    pub blend: BlendChoice,
    /// Refinement: where a target pixel's reprojected composite reaches this alpha (at most the
    /// early-termination threshold; in (0, 1]), the rest of its ray is ray cast from the slab in
    /// front of the one where it does: exact where the layers in front are, at the cost of that
    /// march. Lower alphas refine more pixels (translucent edges too). None: no refinement.
    pub refine: Option<f32>,
    /// With `refine`: a pixel whose composite ends at or above this alpha without reaching the
    /// refinement's is ray cast whole, its plain ray (in (0, 1]). The
    /// layers leave most of the refined views' error there: the resampled fringe of a
    /// silhouette, where the truth is empty, and faint structures. None: those keep their layers.
    pub refine_floor: Option<f32>,
}

/// Which target pixels the reprojection leaves to the ray caster, and from which layer
/// (`kernels/reproject.comp`'s REFINE).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    /// Where layer k would take a pixel's composite to this alpha (at most the early-termination
    /// threshold), the composite in front of k - 1 is kept and the ray cast from slab k - 1 on.
    pub alpha: f32,
    /// A pixel whose composite ends at or above this alpha without reaching `alpha` is seeded
    /// at slab 0 from nothing, its plain ray: the translucent remainder (a surface's resampled
    /// fringe, a faint structure). None: it keeps its layers.
    pub floor: Option<f32>,
}

/// The default floor of the refinement (`LayeredSettings::refine_floor`): the least alpha that
/// shows in an 8-bit view.
pub const DEFAULT_REFINE_FLOOR: f32 = 1.0 / 255.0;

/// Checks a refinement alpha (`LayeredSettings::refine`): None, or in (0, 1].
pub fn check_refinement(alpha: Option<f32>) -> Result<(), String> {
    check_unit_alpha("alpha", alpha)
}

/// Checks a refinement floor (`LayeredSettings::refine_floor`): None, or in (0, 1].
pub fn check_refinement_floor(floor: Option<f32>) -> Result<(), String> {
    check_unit_alpha("floor", floor)
}

/// None, or an alpha in (0, 1] (NaN is not), named `what` in the error.
fn check_unit_alpha(what: &str, alpha: Option<f32>) -> Result<(), String> {
    match alpha.filter(|a| !(*a > 0.0 && *a <= 1.0)) {
        Some(a) => Err(format!("the refinement's {what} {a} must lie in (0, 1]")),
        None => Ok(()),
    }
}

impl LayeredSettings {
    /// What the reprojection leaves to the ray caster, with `refine`.
    pub fn refinement(&self) -> Option<Refinement> {
        self.refine.map(|alpha| Refinement {
            alpha,
            floor: self.refine_floor,
        })
    }
}

impl Default for LayeredSettings {
    fn default() -> Self {
        LayeredSettings {
            layers: 8,
            sources: SourceSet::default(),
            termination: LayerTermination::Ray,
            interpolation: Interpolation::CatmullRom,
            blend: BlendChoice::Auto,
            refine: None,
            refine_floor: Some(DEFAULT_REFINE_FLOOR),
        }
    }
}

/// Where the time of one layered light field went, ms.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct LayeredTimings {
    /// Ray casting the sources' layers (wall time; on Vulkan the layers stay on the device).
    pub render_ms: f64,
    /// The layered ray caster's device time (0 on the reference backend).
    pub raycast_gpu_ms: f64,
    /// Reprojecting the targets (wall time, read-back of the views included).
    pub reproject_ms: f64,
    /// The tile flags' and the reprojection kernel's device time (0 on the reference backend).
    pub tiles_gpu_ms: f64,
    pub reproject_gpu_ms: f64,
    /// Ray casting the opaque pixels' last slabs (`refine`; wall time, and the device's).
    pub refine_ms: f64,
    pub refine_gpu_ms: f64,
    /// The whole light field, wall time.
    pub total_ms: f64,
}

/// The synthesised views.
#[derive(Debug, Clone)]
pub struct LayeredViews {
    /// [target][pixel], in the order of the targets asked for.
    pub views: Vec<Vec<[f32; 4]>>,
    pub info: LayeredInfo,
}

/// What a layered light field was made with, and its timings.
#[derive(Debug, Clone)]
pub struct LayeredInfo {
    pub planes: LayerPlanes,
    /// The source frames' size (wider than the views' for the centre camera).
    pub source_size: [u32; 2],
    /// The blend the views were made with.
    pub blend: Blend,
    pub timings: LayeredTimings,
}

/// Where a light field's views go.
enum Dest<'a> {
    /// New views, returned.
    New,
    /// The caller's buffer.
    Into(&'a mut [[f32; 4]]),
    /// Left on the device, in the reprojector's output.
    Device,
}

/// The reprojector of layered synthesis; the ray caster is the caller's.
pub struct LayeredSynth {
    reprojector: Option<GpuReprojector>,
}

impl LayeredSynth {
    /// Layered synthesis reprojecting on `device` when given (with a Vulkan ray caster the
    /// layers then stay on the device), else on the reference.
    pub fn new(device: Option<&Arc<Device>>) -> Result<Self, LayeredError> {
        Ok(LayeredSynth {
            reprojector: device.map(GpuReprojector::new).transpose()?,
        })
    }

    /// The views `targets` of `rig`, from `settings.sources` ray cast in `settings.layers`
    /// layers. A target that is a grid source is its own layers composited.
    pub fn synthesise(
        &mut self,
        raycaster: &mut Raycaster,
        rig: &Rig,
        march: &MarchSettings,
        tf: &TransferFunction,
        settings: &LayeredSettings,
        targets: &[usize],
    ) -> Result<LayeredViews, LayeredError> {
        let (views, info) = self.run(raycaster, rig, march, tf, settings, targets, Dest::New)?;
        Ok(LayeredViews {
            views: views.expect("owned views were asked for"),
            info,
        })
    }

    /// `synthesise`, the views written into `out` ([target][y][x], exactly their size): a
    /// caller that keeps its buffer between light fields (a frame loop) spares allocating
    /// them.
    #[allow(clippy::too_many_arguments)]
    pub fn synthesise_into(
        &mut self,
        raycaster: &mut Raycaster,
        rig: &Rig,
        march: &MarchSettings,
        tf: &TransferFunction,
        settings: &LayeredSettings,
        targets: &[usize],
        out: &mut [[f32; 4]],
    ) -> Result<LayeredInfo, LayeredError> {
        let want = (rig.width * rig.height) as usize * targets.len();
        if out.len() != want {
            return Err(LayeredError::Invalid(format!(
                "a buffer of {} pixels for {} views of {}x{} ({want} pixels)",
                out.len(),
                targets.len(),
                rig.width,
                rig.height
            )));
        }
        let (_, info) = self.run(
            raycaster,
            rig,
            march,
            tf,
            settings,
            targets,
            Dest::Into(out),
        )?;
        Ok(info)
    }

    /// `synthesise`, the views left on the device in `views_on_device()` (a kernel reads them
    /// there: a quilt); needs a Vulkan ray caster and a device reprojector.
    #[allow(clippy::too_many_arguments)]
    pub fn synthesise_on_device(
        &mut self,
        raycaster: &mut Raycaster,
        rig: &Rig,
        march: &MarchSettings,
        tf: &TransferFunction,
        settings: &LayeredSettings,
        targets: &[usize],
    ) -> Result<LayeredInfo, LayeredError> {
        let (_, info) = self.run(raycaster, rig, march, tf, settings, targets, Dest::Device)?;
        Ok(info)
    }

    /// The last light field's views of `synthesise_on_device` ([target][y][x] RGBA f32), until
    /// the next light field.
    pub fn views_on_device(&self) -> Option<&Buffer> {
        self.reprojector.as_ref().and_then(|r| r.views_on_device())
    }

    /// The light field into `dest`.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        raycaster: &mut Raycaster,
        rig: &Rig,
        march: &MarchSettings,
        tf: &TransferFunction,
        settings: &LayeredSettings,
        targets: &[usize],
        dest: Dest,
    ) -> Result<(Option<TargetViews>, LayeredInfo), LayeredError> {
        if targets.is_empty() {
            return Err(LayeredError::Invalid(
                "no target views to synthesise".into(),
            ));
        }
        check_refinement(settings.refine).map_err(LayeredError::Invalid)?;
        check_refinement_floor(settings.refine_floor).map_err(LayeredError::Invalid)?;
        let start = Instant::now();
        let mut t = LayeredTimings::default();
        let (layers, term) = (settings.layers, settings.termination);
        let layout = settings
            .sources
            .layout(rig, raycaster.volume_shape())
            .map_err(LayeredError::Invalid)?;
        let (src_rig, sources) = (&layout.rig, layout.views.as_slice());
        let blend = settings.blend.resolve(march);
        let taps = |planes: &LayerPlanes| {
            Reprojection::from_layout(rig, planes, &layout, targets, settings.interpolation)
                .map(|r| Reprojection { blend, ..r })
                .map_err(LayeredError::Invalid)
        };
        let (views, planes) = match (raycaster.gpu(), &mut self.reprojector) {
            (Some(gpu), Some(reprojector)) => {
                let (planes, g) =
                    gpu.render_layers_on_device(src_rig, sources, march, tf, layers, term)?;
                t.render_ms = start.elapsed().as_secs_f64() * 1e3;
                t.raycast_gpu_ms = g.classify_ms + g.raycast_ms;
                let r = taps(&planes)?;
                let input = gpu.output().ok_or_else(|| {
                    LayeredError::Invalid("the layered render left no output".into())
                })?;
                let ert = march.early_termination;
                let (views, k) = match (dest, settings.refinement()) {
                    (dest, Some(refinement)) => {
                        let k = reprojector.run_seeded_on_device(&r, input, ert, refinement)?;
                        let r0 = Instant::now();
                        let (out, seeds) = reprojector
                            .views_on_device()
                            .zip(reprojector.seeds_on_device())
                            .expect("a seeded reprojection left views and seeds");
                        let g =
                            gpu.refine_on_device(rig, targets, march, tf, planes, out, seeds)?;
                        t.refine_ms = r0.elapsed().as_secs_f64() * 1e3;
                        t.refine_gpu_ms = g.raycast_ms;
                        let views = match dest {
                            Dest::Device => None,
                            Dest::Into(out) => {
                                out.copy_from_slice(reprojector.read_back_views(&r)?);
                                None
                            }
                            Dest::New => {
                                let px = (rig.width * rig.height) as usize;
                                let flat = reprojector.read_back_views(&r)?;
                                Some(flat.chunks(px).map(<[[f32; 4]]>::to_vec).collect())
                            }
                        };
                        (views, k)
                    }
                    (Dest::Into(out), None) => (None, reprojector.run_into(&r, input, ert, out)?),
                    (Dest::Device, None) => (None, reprojector.run_on_device(&r, input, ert)?),
                    (Dest::New, None) => {
                        let (views, k) = reprojector.run(&r, input, ert)?;
                        (Some(views), k)
                    }
                };
                t.tiles_gpu_ms = k.tiles_ms;
                t.reproject_gpu_ms = k.reproject_ms;
                (views, planes)
            }
            _ => {
                let (l, planes, _) =
                    raycaster.render_layers(src_rig, sources, march, tf, layers, term)?;
                t.render_ms = start.elapsed().as_secs_f64() * 1e3;
                let r = taps(&planes)?;
                let px = (rig.width * rig.height) as usize;
                let ert = march.early_termination;
                let flat = if let Some(refinement) = settings.refinement() {
                    let (front, slabs) = reproject_seeded(&r, &l, ert, refinement);
                    let r0 = Instant::now();
                    let seeds = Seeds {
                        planes,
                        slabs: &slabs,
                        front: &front,
                    };
                    let (flat, _) = raycaster.refine(rig, targets, march, tf, seeds)?;
                    t.refine_ms = r0.elapsed().as_secs_f64() * 1e3;
                    flat
                } else {
                    reproject(&r, &l, ert)
                };
                let views = match dest {
                    Dest::Into(out) => {
                        out.copy_from_slice(&flat);
                        None
                    }
                    Dest::Device => {
                        return Err(LayeredError::Invalid(
                            "views on the device need a Vulkan ray caster and reprojector".into(),
                        ))
                    }
                    Dest::New => Some(flat.chunks(px).map(<[[f32; 4]]>::to_vec).collect()),
                };
                (views, planes)
            }
        };
        t.total_ms = start.elapsed().as_secs_f64() * 1e3;
        t.reproject_ms = t.total_ms - t.render_ms - t.refine_ms;
        let info = LayeredInfo {
            planes,
            source_size: [src_rig.width, src_rig.height],
            blend,
            timings: t,
        };
        Ok((views, info))
    }
}

#[cfg(test)]
mod tests {
    use super::{Blend, BlendChoice};
    use crate::render::{Isosurface, MarchSettings};

    #[test]
    fn auto_blends_by_visibility_only_where_the_scene_has_an_isosurface() {
        let plain = MarchSettings::default();
        let iso = MarchSettings {
            iso: Some(Isosurface {
                value: 0.5,
                color: [1.0; 3],
                opacity: 1.0,
            }),
            ..plain
        };
        assert_eq!(BlendChoice::Auto.resolve(&plain), Blend::Weights);
        assert_eq!(BlendChoice::Auto.resolve(&iso), Blend::Visibility);
        for march in [plain, iso] {
            assert_eq!(BlendChoice::Weights.resolve(&march), Blend::Weights);
            assert_eq!(BlendChoice::Visibility.resolve(&march), Blend::Visibility);
        }
    }
}
