//! The engine for hosts that embed lfsn (light-field display firmware): one object that owns a
//! device, a scene, its volume and optionally network weights, and per frame renders the 4
//! corners and synthesises the other 32 views (or ray casts all 36 without weights) into a
//! buffer the caller provides. Errors are values; the memory a configuration needs is known
//! before anything is allocated, and a configured limit is honoured.

mod memory;

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Instant;

pub use memory::MemoryEstimate;

use crate::bound::{bound_views, BoundReport, BoundSettings};
use crate::gpu::{Buffer, Device, ExportInfo, ExportedMemory, ExportedSemaphore, Instance};
use crate::layered::{LayeredSettings, LayeredSynth, SourceSet};
use crate::lightfield::{Quilt, QuiltCompositor};
use crate::net::{
    finish_views, prepare_corners, reference_forward, GpuNet, Graph, Precision, Storage, Weights,
};
use crate::rank::ranked_images;
use crate::render::{inner_views, LayerTermination, Raycaster, Rig, RigSpec, CORNERS};
use crate::scene::Scene;
use crate::settings::Settings;
use crate::volume::Volume;

/// Errors of the engine, each with a message naming the problem.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("{0}")]
    InvalidArgument(String),
    #[error("{0}")]
    Input(String),
    #[error("{0}")]
    Device(String),
    #[error("{0}")]
    Limit(String),
    /// `verify` found the device computing something other than the reference.
    #[error("{0}")]
    Mismatch(String),
    /// The device lacks a feature the call needs; another path does the job (named in the
    /// message).
    #[error("{0}")]
    Unsupported(String),
}

impl From<crate::gpu::GpuError> for EngineError {
    fn from(e: crate::gpu::GpuError) -> Self {
        match e {
            crate::gpu::GpuError::Unsupported(m) => EngineError::Unsupported(m),
            other => EngineError::Device(other.to_string()),
        }
    }
}

impl From<crate::render::RenderError> for EngineError {
    fn from(e: crate::render::RenderError) -> Self {
        match e {
            crate::render::RenderError::Invalid(m) => EngineError::InvalidArgument(m),
            other => EngineError::Device(other.to_string()),
        }
    }
}

impl From<crate::layered::LayeredError> for EngineError {
    fn from(e: crate::layered::LayeredError) -> Self {
        match e {
            crate::layered::LayeredError::Invalid(m) => EngineError::InvalidArgument(m),
            crate::layered::LayeredError::Render(r) => r.into(),
            crate::layered::LayeredError::Gpu(g) => g.into(),
        }
    }
}

impl From<crate::bound::BoundError> for EngineError {
    fn from(e: crate::bound::BoundError) -> Self {
        match e {
            crate::bound::BoundError::Invalid(m) => EngineError::InvalidArgument(m),
            crate::bound::BoundError::Render(r) => r.into(),
        }
    }
}

impl From<crate::net::NetError> for EngineError {
    fn from(e: crate::net::NetError) -> Self {
        match e {
            crate::net::NetError::Gpu(g) => EngineError::Device(g.to_string()),
            other => EngineError::Input(other.to_string()),
        }
    }
}

/// Where the engine computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineBackend {
    /// Vulkan when a device opens, else the reference.
    Auto,
    Vulkan,
    Reference,
}

/// How an engine is created.
#[derive(Debug, Clone)]
pub struct EngineConfig {
    pub backend: EngineBackend,
    /// The most device memory (bytes) the engine may use; None: no limit.
    pub memory_limit: Option<u64>,
    pub precision: Option<Precision>,
    /// The device, validation, pipeline cache, data directory and tuning: the host's to give
    /// (the engine never reads the environment).
    pub settings: Settings,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            backend: EngineBackend::Auto,
            memory_limit: None,
            precision: None,
            settings: Settings::default(),
        }
    }
}

/// Timings of one frame, ms.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameTimings {
    pub render_ms: f64,
    pub rank_ms: f64,
    pub synth_ms: f64,
    /// Probes and the ray casting of what broke the bound (0 without a bound).
    pub bound_ms: f64,
    pub total_ms: f64,
}

struct Loaded {
    scene: Scene,
    volume: Arc<Volume>,
    raycaster: Raycaster,
    rig: Rig,
    /// The rig keys the host set over the scene's (`set_rig`).
    rig_spec: RigSpec,
    /// Ranked volume images of the scene (they do not depend on the camera).
    rvi: Option<(usize, Vec<f32>)>,
}

/// One embedded engine.
pub struct Engine {
    config: EngineConfig,
    device: Option<Arc<Device>>,
    /// Messages of the validation layer (when the settings loaded it).
    validation: Option<Arc<Mutex<Vec<String>>>>,
    loaded: Option<Loaded>,
    weights: Option<Weights>,
    net: Option<GpuNet>,
    /// Layered synthesis, when the host chose it: it takes precedence over the network.
    layered: Option<(LayeredSynth, LayeredSettings)>,
    /// The source views layered synthesis uses (kept while layered synthesis is off).
    layer_sources: SourceSet,
    /// Early termination in the sources' layers (kept while layered synthesis is off).
    layer_termination: LayerTermination,
    /// The refinement alpha of layered synthesis (`LayeredSettings::refine`).
    layer_refinement: Option<f32>,
    /// The refinement's floor (`LayeredSettings::refine_floor`).
    layer_refinement_floor: Option<f32>,
    /// Probes and the error bound of synthesised views, when the host set them.
    bound: Option<BoundSettings>,
    /// What the bound did in the last frame.
    bound_report: Option<BoundReport>,
    /// The quilt's exported memory, once a host asked for it (`export_quilt`).
    exported: Option<ExportedMemory>,
    /// The semaphore each exported frame signals, once a host asked for it.
    frame_semaphore: Option<ExportedSemaphore>,
    /// Composes layered frames' quilts on the device, made on the first such frame.
    quilt_compositor: Option<QuiltCompositor>,
}

/// A frame's quilt in memory a host can import: a new file descriptor of it (the host owns
/// it), what the import needs, and the quilt's layout (RGBA8, top image row first).
#[derive(Debug, Clone)]
pub struct QuiltExport {
    pub fd: i32,
    pub info: ExportInfo,
    pub quilt: Quilt,
}

impl Engine {
    pub fn new(config: EngineConfig) -> Result<Self, EngineError> {
        if config.memory_limit == Some(0) {
            return Err(EngineError::InvalidArgument(
                "memory limit 0: give None for no limit".into(),
            ));
        }
        type Opened = (Arc<Device>, Arc<Mutex<Vec<String>>>);
        let open = || -> Result<Opened, EngineError> {
            let instance = Instance::new(config.settings.validation)?;
            let messages = instance.validation_messages();
            Ok((Device::new(instance, &config.settings)?, messages))
        };
        let opened = match config.backend {
            EngineBackend::Reference => None,
            EngineBackend::Vulkan => Some(open()?),
            EngineBackend::Auto => open().ok(),
        };
        let (device, validation) = match opened {
            Some((d, m)) => (Some(d), Some(m)),
            None => (None, None),
        };
        Ok(Engine {
            config,
            device,
            validation,
            loaded: None,
            weights: None,
            net: None,
            layered: None,
            layer_sources: SourceSet::default(),
            layer_termination: LayerTermination::default(),
            layer_refinement: None,
            layer_refinement_floor: Some(crate::layered::DEFAULT_REFINE_FLOOR),
            bound: None,
            bound_report: None,
            exported: None,
            frame_semaphore: None,
            quilt_compositor: None,
        })
    }

    /// Validation-layer messages so far (empty without the layer).
    pub fn validation_messages(&self) -> Vec<String> {
        self.validation
            .as_ref()
            .and_then(|m| m.lock().ok().map(|v| v.clone()))
            .unwrap_or_default()
    }

    /// Device memory the engine holds now (None on the reference backend).
    pub fn device_bytes_in_use(&self) -> Option<u64> {
        self.device.as_ref().map(|d| d.allocated_bytes())
    }

    /// Checks the engine's device against the reference, kernel by kernel (`lfsn verify`).
    pub fn verify(
        &self,
        opts: &crate::verify::VerifyOptions,
    ) -> Result<crate::verify::VerifyReport, EngineError> {
        let device = self.device.as_ref().ok_or_else(|| {
            EngineError::InvalidArgument(
                "the engine runs on the reference: no device to verify".into(),
            )
        })?;
        Ok(crate::verify::verify(device, opts))
    }

    /// Whether frames run on Vulkan.
    pub fn uses_vulkan(&self) -> bool {
        self.device.is_some()
    }

    /// Loads a scene (file or built-in name) and its volume; the camera starts at the scene's.
    pub fn load_scene(&mut self, spec: &str) -> Result<(), EngineError> {
        let scene = Scene::open(spec, &self.config.settings.data_dir)
            .map_err(|e| EngineError::Input(e.to_string()))?;
        let volume = Arc::new(
            scene
                .load_volume()
                .map_err(|e| EngineError::Input(e.to_string()))?,
        );
        let rig = scene.rig_for(volume.extent_mm());
        self.check_memory(MemoryEstimate::new(&volume, &rig, self.weights.as_ref()))?;
        let raycaster = match &self.device {
            Some(d) => Raycaster::vulkan(d, &volume)?,
            None => Raycaster::reference(volume.clone()),
        };
        self.net = None;
        self.loaded = Some(Loaded {
            rig_spec: scene.rig.clone(),
            scene,
            volume,
            raycaster,
            rig,
            rvi: None,
        });
        Ok(())
    }

    /// Sets rig keys (a scene file's `[rig]` keys: a display preset, views, size, view cone,
    /// focal distance, parallax limits, quilt layout) over the loaded scene's; the camera is
    /// framed anew. Frames then hold every view of that rig.
    pub fn set_rig(&mut self, keys: &RigSpec) -> Result<(), EngineError> {
        let l = self.loaded()?;
        let spec = l.scene.rig.overlaid(keys);
        let rig = spec
            .rig_for(l.volume.extent_mm())
            .map_err(|e| EngineError::InvalidArgument(format!("rig: {e}")))?;
        spec.quilt(&rig).map_err(EngineError::InvalidArgument)?;
        self.check_memory(MemoryEstimate::new(&l.volume, &rig, self.weights.as_ref()))?;
        let l = self.loaded.as_mut().unwrap();
        l.rig = rig;
        l.rig_spec = spec;
        l.rvi = None;
        self.net = None;
        Ok(())
    }

    /// The rig frames are rendered for.
    pub fn rig(&self) -> Result<&Rig, EngineError> {
        Ok(&self.loaded()?.rig)
    }

    /// The quilt of a frame: the rig keys' layout, else the display's, else the rig's own.
    pub fn quilt(&self) -> Result<Quilt, EngineError> {
        let l = self.loaded()?;
        l.rig_spec
            .quilt(&l.rig)
            .map_err(EngineError::InvalidArgument)
    }

    /// Exports the quilt's memory: frames rendered with `render_quilt_exported` land there, for
    /// a host that imported the descriptor to read in place. `Unsupported` on a device without
    /// VK_KHR_external_memory_fd or on the reference backend: `render_quilt` copies the frame
    /// into the host's buffer instead.
    pub fn export_quilt(&mut self) -> Result<QuiltExport, EngineError> {
        let quilt = self.quilt()?;
        let device = self.device.as_ref().ok_or_else(|| {
            EngineError::Unsupported(
                "the engine runs on the reference backend: no device memory to export; use the copy path (render_quilt)".into(),
            )
        })?;
        if self
            .exported
            .as_ref()
            .is_none_or(|m| m.frame_bytes() != quilt.bytes())
        {
            self.exported = None;
            self.exported =
                Some(ExportedMemory::new(device, quilt.bytes()).map_err(
                    |e| match EngineError::from(e) {
                        EngineError::Unsupported(m) => EngineError::Unsupported(format!(
                            "{m}: use the copy path (render_quilt)"
                        )),
                        other => other,
                    },
                )?);
        }
        let memory = self.exported.as_ref().unwrap();
        Ok(QuiltExport {
            fd: memory.export_fd()?,
            info: memory.info(),
            quilt,
        })
    }

    /// Renders one frame into the exported quilt memory (`export_quilt` first; the rig must not
    /// have changed the quilt's size since). The frame is complete when this returns. Layered
    /// frames without the bound are composed on the device, with no read-back; others are
    /// composed on the host as `render_quilt` does, with the same bytes.
    pub fn render_quilt_exported(&mut self) -> Result<FrameTimings, EngineError> {
        let quilt = self.quilt()?;
        let bytes = quilt.bytes();
        let mut memory = self.exported.take().ok_or_else(|| {
            EngineError::InvalidArgument(
                "no quilt memory is exported: call export_quilt first".into(),
            )
        })?;
        if memory.frame_bytes() != bytes {
            self.exported = Some(memory);
            return Err(EngineError::InvalidArgument(
                "the rig changed the quilt's size since it was exported: export it again".into(),
            ));
        }
        // Layered frames without the bound are composed where the reprojection left them (a
        // quilt whose width is a multiple of 4, as displays' are); every other frame is read
        // back and composed on the host.
        let on_device = self.layered.is_some()
            && self.bound.is_none()
            && matches!(self.loaded()?.raycaster, Raycaster::Vulkan(_))
            && QuiltCompositor::takes(&quilt);
        let t = if on_device {
            self.render_quilt_on_device(&quilt, memory.buffer())
        } else {
            self.render_quilt(memory.bytes_mut())
        };
        self.exported = Some(memory);
        let t = t?;
        if let Some(sem) = &self.frame_semaphore {
            sem.signal()?;
        }
        Ok(t)
    }

    /// A layered frame's `quilt` composed on the device into `out` (the exported memory), as
    /// `render_quilt` composes it on the host.
    fn render_quilt_on_device(
        &mut self,
        quilt: &Quilt,
        out: &Buffer,
    ) -> Result<FrameTimings, EngineError> {
        self.bound_report = None;
        let start = Instant::now();
        let device = self
            .device
            .clone()
            .expect("a Vulkan ray caster has a device");
        if self.quilt_compositor.is_none() {
            self.quilt_compositor = Some(QuiltCompositor::new(&device)?);
        }
        let (synth, settings) = self.layered.as_mut().expect("checked by the caller");
        let l = self.loaded.as_mut().expect("checked by the caller");
        let all: Vec<usize> = (0..l.rig.view_count()).collect();
        let info = synth.synthesise_on_device(
            &mut l.raycaster,
            &l.rig,
            &l.scene.march,
            &l.scene.tf,
            settings,
            &all,
        )?;
        let views = synth
            .views_on_device()
            .expect("a light field on the device left its views there");
        let t0 = Instant::now();
        self.quilt_compositor
            .as_mut()
            .expect("made above")
            .compose(quilt, views, out)?;
        Ok(FrameTimings {
            render_ms: info.timings.render_ms,
            synth_ms: info.timings.reproject_ms + t0.elapsed().as_secs_f64() * 1e3,
            total_ms: start.elapsed().as_secs_f64() * 1e3,
            ..Default::default()
        })
    }

    /// Exports a binary semaphore that every frame of `render_quilt_exported` signals once,
    /// after the frame is written: an importer (a GL host through EXT_semaphore_fd, or another
    /// Vulkan device) waits on it once per frame before it reads. The caller owns the returned
    /// descriptor. `Unsupported` where the device cannot export semaphores (or on the reference
    /// backend): `render_quilt_exported` returns when the frame is written, so read it then.
    pub fn export_frame_semaphore(&mut self) -> Result<i32, EngineError> {
        let device = self.device.as_ref().ok_or_else(|| {
            EngineError::Unsupported(
                "the engine runs on the reference backend: no semaphore to export; render_quilt_exported and render_quilt return when the frame is written".into(),
            )
        })?;
        if self.frame_semaphore.is_none() {
            self.frame_semaphore =
                Some(
                    ExportedSemaphore::new(device).map_err(|e| match EngineError::from(e) {
                        EngineError::Unsupported(m) => EngineError::Unsupported(format!(
                        "{m}: render_quilt_exported returns when the frame is written; read it then"
                    )),
                        other => other,
                    })?,
                );
        }
        Ok(self
            .frame_semaphore
            .as_ref()
            .expect("set above")
            .export_fd()?)
    }

    /// Renders one frame into `out`, the quilt as RGBA8 (`quilt().bytes()` bytes, top image
    /// row first, views composited over black, view 0 in the bottom-left tile).
    pub fn render_quilt(&mut self, out: &mut [u8]) -> Result<FrameTimings, EngineError> {
        let quilt = self.quilt()?;
        if out.len() != quilt.bytes() {
            return Err(EngineError::InvalidArgument(format!(
                "the quilt buffer holds {} bytes; this quilt needs {}",
                out.len(),
                quilt.bytes()
            )));
        }
        let mut frame = vec![0.0f32; self.frame_len()?];
        let t = self.render_frame(&mut frame)?;
        let px = quilt.tile_width as usize * quilt.tile_height as usize;
        let pixels: &[[f32; 4]] = bytemuck::cast_slice(&frame);
        let views: Vec<Option<&[[f32; 4]]>> = pixels.chunks(px).map(Some).collect();
        quilt
            .fill(&views, out)
            .map_err(EngineError::InvalidArgument)?;
        Ok(t)
    }

    /// Replaces the loaded scene's volume (any format `Volume::open` reads, or phantom:NAME),
    /// keeping its transfer function, effects and rig; the camera is framed for the new volume.
    pub fn load_volume(&mut self, spec: &str) -> Result<(), EngineError> {
        let l = self.loaded()?;
        let volume = Arc::new(
            Volume::open(spec, l.scene.window).map_err(|e| EngineError::Input(e.to_string()))?,
        );
        let rig = l
            .rig_spec
            .rig_for(volume.extent_mm())
            .map_err(|e| EngineError::InvalidArgument(format!("rig: {e}")))?;
        self.check_memory(MemoryEstimate::new(&volume, &rig, self.weights.as_ref()))?;
        let raycaster = match &self.device {
            Some(d) => Raycaster::vulkan(d, &volume)?,
            None => Raycaster::reference(volume.clone()),
        };
        let l = self.loaded.as_mut().unwrap();
        l.volume = volume;
        l.raycaster = raycaster;
        l.rig = rig;
        l.rvi = None;
        Ok(())
    }

    /// The device memory a scene (and weights) would need, without creating an engine or
    /// allocating anything on a device: the volume is read on the host to learn its size.
    pub fn estimate(
        scene: &str,
        data_dir: &Path,
        weights: Option<&Path>,
    ) -> Result<MemoryEstimate, EngineError> {
        let scene = Scene::open(scene, data_dir).map_err(|e| EngineError::Input(e.to_string()))?;
        let volume = scene
            .load_volume()
            .map_err(|e| EngineError::Input(e.to_string()))?;
        let weights = weights.map(Weights::open).transpose()?;
        let rig = scene.rig_for(volume.extent_mm());
        Ok(MemoryEstimate::new(&volume, &rig, weights.as_ref()))
    }

    /// Loads network weights; frames then synthesise the 32 inner views.
    pub fn load_weights(&mut self, path: &Path) -> Result<(), EngineError> {
        let weights = Weights::open(path)?;
        if let Some(l) = &self.loaded {
            self.check_memory(MemoryEstimate::new(&l.volume, &l.rig, Some(&weights)))?;
        }
        self.weights = Some(weights);
        self.net = None;
        if let Some(l) = &mut self.loaded {
            l.rvi = None;
        }
        Ok(())
    }

    /// Synthesise frames by layered reprojection from the sources (`set_layer_sources`, the 4
    /// corners by default) in `layers` depth layers (1..=128; grid sources' own views are their
    /// layers composited), or with None go back to the network (or ray casting every view when
    /// no weights are loaded).
    pub fn set_layered(&mut self, layers: Option<u32>) -> Result<(), EngineError> {
        self.layered = match layers {
            None => None,
            Some(n) if !(1..=crate::render::MAX_LAYERS).contains(&n) => {
                return Err(EngineError::InvalidArgument(format!(
                    "layer count {n} must be 1..={}",
                    crate::render::MAX_LAYERS
                )))
            }
            Some(n) => Some((
                LayeredSynth::new(self.device.as_ref())?,
                LayeredSettings {
                    layers: n,
                    sources: self.layer_sources.clone(),
                    termination: self.layer_termination,
                    refine: self.layer_refinement,
                    refine_floor: self.layer_refinement_floor,
                    ..Default::default()
                },
            )),
        };
        Ok(())
    }

    /// The source views of layered synthesis: grid views or the centre camera. Checked here
    /// (indices, repeats); the centre camera's frame is checked against the scene at the frame.
    pub fn set_layer_sources(&mut self, sources: SourceSet) -> Result<(), EngineError> {
        sources.validate().map_err(EngineError::InvalidArgument)?;
        if let Some((_, settings)) = &mut self.layered {
            settings.sources = sources.clone();
        }
        self.layer_sources = sources;
        Ok(())
    }

    /// Early termination in the sources' layers: the ray's (the default), or each slab's, which
    /// keeps what a front hides from the sources for the views that see past it (the centre
    /// camera on a display's wide view cone).
    pub fn set_layer_termination(&mut self, termination: LayerTermination) {
        if let Some((_, settings)) = &mut self.layered {
            settings.termination = termination;
        }
        self.layer_termination = termination;
    }

    /// Refinement of layered frames: where a pixel's reprojected composite reaches `alpha` (in
    /// (0, 1]; at most the early-termination threshold), the rest of its ray is ray cast from the
    /// slab in front of the one where it does; None turns it off (the default). Kept while
    /// layered synthesis is off.
    pub fn set_layer_refinement(&mut self, alpha: Option<f32>) -> Result<(), EngineError> {
        crate::layered::check_refinement(alpha).map_err(EngineError::InvalidArgument)?;
        if let Some((_, settings)) = &mut self.layered {
            settings.refine = alpha;
        }
        self.layer_refinement = alpha;
        Ok(())
    }

    /// The refinement's floor: a pixel whose reprojected composite ends at or above `floor` (in
    /// (0, 1]) without reaching the refinement's alpha is ray cast whole (its plain ray); None
    /// leaves those pixels to the layers. Default 1/255 (the least alpha an 8-bit
    /// view shows). Kept while refinement is off.
    pub fn set_layer_refinement_floor(&mut self, floor: Option<f32>) -> Result<(), EngineError> {
        crate::layered::check_refinement_floor(floor).map_err(EngineError::InvalidArgument)?;
        if let Some((_, settings)) = &mut self.layered {
            settings.refine_floor = floor;
        }
        self.layer_refinement_floor = floor;
        Ok(())
    }

    /// Probes every synthesised view of each frame (`settings.bound` None: estimates only) and
    /// ray casts the tiles or views that break the bound; None turns probing off.
    pub fn set_bound(&mut self, settings: Option<BoundSettings>) -> Result<(), EngineError> {
        if let Some(s) = &settings {
            s.validate().map_err(EngineError::InvalidArgument)?;
        }
        self.bound = settings;
        self.bound_report = None;
        Ok(())
    }

    /// What the bound did in the last frame: per synthesised view its probe error and what was
    /// ray cast (None without probes, or before the first frame with them).
    pub fn last_bound_report(&self) -> Option<&BoundReport> {
        self.bound_report.as_ref()
    }

    /// The device memory the loaded scene and weights need (None before a scene is loaded).
    pub fn memory_estimate(&self) -> Option<MemoryEstimate> {
        self.loaded
            .as_ref()
            .map(|l| MemoryEstimate::new(&l.volume, &l.rig, self.weights.as_ref()))
    }

    fn check_memory(&self, need: MemoryEstimate) -> Result<(), EngineError> {
        match self.config.memory_limit {
            Some(limit) if need.total() > limit => Err(EngineError::Limit(format!(
                "this scene needs about {} bytes of device memory ({need:?}), above the configured limit of {limit}",
                need.total()
            ))),
            _ => Ok(()),
        }
    }

    fn loaded(&self) -> Result<&Loaded, EngineError> {
        self.loaded
            .as_ref()
            .ok_or_else(|| EngineError::InvalidArgument("no scene is loaded".into()))
    }

    /// Width and height of every view.
    pub fn frame_size(&self) -> Result<(u32, u32), EngineError> {
        let l = self.loaded()?;
        Ok((l.rig.width, l.rig.height))
    }

    /// Floats one frame needs: the rig's views x height x width x RGBA.
    pub fn frame_len(&self) -> Result<usize, EngineError> {
        let l = self.loaded()?;
        let (w, h) = (l.rig.width as usize, l.rig.height as usize);
        Ok(l.rig.view_count() * w * h * 4)
    }

    /// Moves the rig: azimuth and elevation (degrees) and distance (mm) around the volume.
    pub fn set_camera(
        &mut self,
        azimuth_deg: f32,
        elevation_deg: f32,
        distance_mm: f32,
    ) -> Result<(), EngineError> {
        let l = self
            .loaded
            .as_mut()
            .ok_or_else(|| EngineError::InvalidArgument("no scene is loaded".into()))?;
        if !(distance_mm.is_finite() && distance_mm > 0.0) {
            return Err(EngineError::InvalidArgument(format!(
                "camera distance {distance_mm} mm must be finite and positive"
            )));
        }
        let mut rig = l.rig.clone();
        rig.azimuth_deg = azimuth_deg;
        rig.elevation_deg = elevation_deg;
        rig.distance = distance_mm;
        rig.validate().map_err(|e| {
            EngineError::InvalidArgument(format!(
                "camera ({azimuth_deg}, {elevation_deg}, {distance_mm}): {e}"
            ))
        })?;
        l.rig = rig;
        Ok(())
    }

    /// Renders one frame into `out` (every view of the rig, row-major, each height x width
    /// premultiplied RGBA f32): with layered synthesis the sources ray cast and the rest
    /// reprojected; else on the 6 x 6 grid with weights the 4 corners ray cast and the other 32
    /// synthesised by the network; else every view ray cast.
    pub fn render_frame(&mut self, out: &mut [f32]) -> Result<FrameTimings, EngineError> {
        self.bound_report = None;
        let start = Instant::now();
        let (mut t, synthesised) = self.synthesise_frame(out)?;
        if let Some(settings) = self.bound {
            let t0 = Instant::now();
            let l = self.loaded.as_mut().unwrap();
            let px = (l.rig.width * l.rig.height) as usize;
            let pixels: &mut [[f32; 4]] = bytemuck::cast_slice_mut(out);
            let mut views: Vec<(usize, &mut [[f32; 4]])> = pixels
                .chunks_mut(px)
                .enumerate()
                .filter(|(v, _)| synthesised.contains(v))
                .collect();
            let report = bound_views(
                &mut l.raycaster,
                &l.rig,
                &l.scene.march,
                &l.scene.tf,
                &mut views,
                &settings,
            )?;
            self.bound_report = Some(report);
            t.bound_ms = t0.elapsed().as_secs_f64() * 1e3;
        }
        t.total_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(t)
    }

    /// A frame without the bound, and the views that were synthesised rather than ray cast.
    fn synthesise_frame(
        &mut self,
        out: &mut [f32],
    ) -> Result<(FrameTimings, Vec<usize>), EngineError> {
        let need = self.frame_len()?;
        if out.len() != need {
            return Err(EngineError::InvalidArgument(format!(
                "the frame buffer holds {} floats; this frame needs {need} (views x height x width x 4)",
                out.len()
            )));
        }
        let start = Instant::now();
        let mut t = FrameTimings::default();
        let px = {
            let (w, h) = self.frame_size()?;
            (w * h) as usize
        };
        if let Some((synth, settings)) = &mut self.layered {
            let l = self.loaded.as_mut().unwrap();
            let all: Vec<usize> = (0..l.rig.view_count()).collect();
            // The views go straight into the caller's frame: no allocation a frame.
            let lv = synth.synthesise_into(
                &mut l.raycaster,
                &l.rig,
                &l.scene.march,
                &l.scene.tf,
                settings,
                &all,
                bytemuck::cast_slice_mut(&mut out[..all.len() * px * 4]),
            )?;
            t.render_ms = lv.timings.render_ms;
            t.synth_ms = lv.timings.reproject_ms;
            let sources = settings.sources.views(&l.rig);
            return Ok((
                t,
                all.into_iter().filter(|v| !sources.contains(v)).collect(),
            ));
        }
        if self.weights.is_none() {
            let l = self.loaded.as_mut().unwrap();
            let all: Vec<usize> = (0..l.rig.view_count()).collect();
            let (pixels, _) = l
                .raycaster
                .render(&l.rig, &all, &l.scene.march, &l.scene.tf)?;
            out.copy_from_slice(bytemuck::cast_slice(&pixels));
            t.render_ms = start.elapsed().as_secs_f64() * 1e3;
            return Ok((t, Vec::new()));
        }
        let l = self.loaded.as_mut().unwrap();
        if !l.rig.is_network_grid() {
            return Err(EngineError::InvalidArgument(format!(
                "the LFSN networks synthesise the 6 x 6 grid they were trained for; the rig is {}: use layered synthesis (or unload the weights)",
                l.rig.layout_name()
            )));
        }
        let (corners, _) = l
            .raycaster
            .render(&l.rig, &CORNERS, &l.scene.march, &l.scene.tf)?;
        t.render_ms = start.elapsed().as_secs_f64() * 1e3;
        let weights = self.weights.as_ref().unwrap();
        let t1 = Instant::now();
        if weights.model.has_volume_branch()
            && l.rvi.as_ref().is_none_or(|(k, _)| *k != weights.rvi_count)
        {
            if l.rig.width != l.rig.height {
                return Err(EngineError::InvalidArgument(
                    "ranked volume images are square: the views must be too".into(),
                ));
            }
            let s =
                weights
                    .model
                    .rvi_settings(l.scene.rank, weights.rvi_count, l.rig.width as usize);
            let images =
                ranked_images(&l.volume, &s).map_err(|e| EngineError::Input(e.to_string()))?;
            l.rvi = Some((weights.rvi_count, images.images.concat()));
        }
        t.rank_ms = t1.elapsed().as_secs_f64() * 1e3;
        let t2 = Instant::now();
        let views: Vec<&[[f32; 4]]> = corners.chunks(px).collect();
        let input = prepare_corners(&views, weights, px);
        let rvi = l.rvi.as_ref().map(|(_, r)| r.as_slice());
        let graph = Graph::new(
            weights.model,
            l.rig.height as usize,
            l.rig.width as usize,
            weights.rvi_count,
        )
        .map_err(EngineError::InvalidArgument)?;
        let output = match &self.device {
            Some(d) => {
                if self.net.as_ref().is_none_or(|n| {
                    n.graph().height != graph.height || n.graph().width != graph.width
                }) {
                    let precision = match self.config.precision {
                        Some(p) => p,
                        None => crate::net::fastest_precision(d)?,
                    };
                    self.net = Some(GpuNet::new(d, graph, weights, precision)?);
                }
                self.net.as_mut().unwrap().run(&input, rvi)?.0
            }
            None => {
                let storage =
                    Storage::for_reference(self.config.precision.unwrap_or(Precision::F32))?;
                reference_forward(&graph, weights, &input, rvi, storage)?
            }
        };
        t.synth_ms = t2.elapsed().as_secs_f64() * 1e3;
        let synthesised = finish_views(&output, weights, px);
        let mut place = |v: usize, view: &[[f32; 4]]| {
            out[v * px * 4..(v + 1) * px * 4].copy_from_slice(bytemuck::cast_slice(view));
        };
        for (k, &v) in CORNERS.iter().enumerate() {
            place(v, &corners[k * px..(k + 1) * px]);
        }
        for (view, v) in synthesised.iter().zip(inner_views()) {
            place(v, view);
        }
        Ok((t, inner_views().collect()))
    }
}
