//! A light field by layered synthesis: the sources ray cast in layers, the targets reprojected.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::reproject_gpu::GpuReprojector;
use super::reproject_ref::reproject;
use super::sources::SourceSet;
use super::taps::{Interpolation, Reprojection};
use super::LayeredError;
use crate::gpu::Device;
use crate::render::{
    LayerPlanes, LayerTermination, MarchSettings, Raycaster, Rig, TransferFunction,
};

/// How a light field is synthesised from layers. The defaults (8 layers from the 4 corners, ray
/// termination, Catmull-Rom) are the cheapest settings within 0.5 dB of the best measured on the
/// 6 x 6 rig (docs/layered.md).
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
}

impl Default for LayeredSettings {
    fn default() -> Self {
        LayeredSettings {
            layers: 8,
            sources: SourceSet::default(),
            termination: LayerTermination::Ray,
            interpolation: Interpolation::CatmullRom,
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
    /// The whole light field, wall time.
    pub total_ms: f64,
}

/// The synthesised views.
#[derive(Debug, Clone)]
pub struct LayeredViews {
    /// [target][pixel], in the order of the targets asked for.
    pub views: Vec<Vec<[f32; 4]>>,
    pub planes: LayerPlanes,
    /// The source frames' size (wider than the views' for the centre camera).
    pub source_size: [u32; 2],
    pub timings: LayeredTimings,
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
        if targets.is_empty() {
            return Err(LayeredError::Invalid(
                "no target views to synthesise".into(),
            ));
        }
        let start = Instant::now();
        let mut t = LayeredTimings::default();
        let (layers, term) = (settings.layers, settings.termination);
        let layout = settings
            .sources
            .layout(rig, raycaster.volume_shape())
            .map_err(LayeredError::Invalid)?;
        let (src_rig, sources) = (&layout.rig, layout.views.as_slice());
        let taps = |planes: &LayerPlanes| {
            Reprojection::from_layout(rig, planes, &layout, targets, settings.interpolation)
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
                let (views, k) = reprojector.run(&r, input, march.early_termination)?;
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
                let flat = reproject(&r, &l, march.early_termination);
                (flat.chunks(px).map(<[[f32; 4]]>::to_vec).collect(), planes)
            }
        };
        t.total_ms = start.elapsed().as_secs_f64() * 1e3;
        t.reproject_ms = t.total_ms - t.render_ms;
        Ok(LayeredViews {
            views,
            planes,
            source_size: [src_rig.width, src_rig.height],
            timings: t,
        })
    }
}
