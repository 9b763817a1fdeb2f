//! Ray-marching settings and the parameter block shared, byte for byte, by the Vulkan ray caster
//! (`kernels/raycast.comp`, binding 6) and its Rust reference twin.

use bytemuck::{Pod, Zeroable};
use serde::Serialize;

use super::rig::{Rig, MAX_RIG_VIEWS};
use super::tf::{table_scale, TABLE_LEN};
use crate::volume::CELL_SIZE;

/// Iterations one kernel invocation runs before it saves its state and the host dispatches again.
/// Samples and walk steps into a run count against it; the other walk steps are at most the
/// cells a ray crosses and the rounds at most its cells and samples, so all its loops together
/// stay below lavapipe's 65,534 iterations (one limit that nested loops share).
pub const ITERATION_BUDGET: u32 = 16384;

/// Clipping planes a scene may use.
pub const MAX_CLIP_PLANES: usize = 4;

/// Blinn-Phong shading from central-difference gradients.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Shading {
    /// Direction towards the light (world); None: a headlight along the rig's view direction.
    pub light: Option<[f32; 3]>,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
}

impl Default for Shading {
    fn default() -> Self {
        Shading {
            light: None,
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.25,
            shininess: 24.0,
        }
    }
}

/// An isosurface at `value` (normalised window units, like transfer-function points), found by
/// bisection between samples, shaded, and composited with the direct volume rendering.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Isosurface {
    pub value: f32,
    /// Straight RGB of the surface.
    pub color: [f32; 3],
    /// Opacity of one crossing of the surface (1: opaque, later samples are hidden).
    pub opacity: f32,
}

/// Global illumination: volumetric shadows from the directional light plus ambient occlusion,
/// read from an illumination volume that a compute pass precomputes (see `illumination`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GlobalIllumination {
    /// Radius of the ambient-occlusion neighbourhood, voxels (0: no ambient occlusion).
    pub ao_radius: f32,
}

impl Default for GlobalIllumination {
    fn default() -> Self {
        GlobalIllumination { ao_radius: 6.0 }
    }
}

/// Bisection steps between the two samples that bracket an isosurface crossing: the hit lies
/// within 2^-10 of a step of the true crossing of the trilinear field.
pub const ISO_BISECTIONS: u32 = 10;

/// A clipping plane in world coordinates (mm, volume centre at the origin): points p with
/// normal . p <= offset are kept.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClipPlane {
    pub normal: [f32; 3],
    pub offset: f32,
}

/// How rays are marched.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarchSettings {
    /// Distance between samples, in units of the smallest voxel spacing.
    pub step_voxels: f32,
    /// A ray stops once its accumulated alpha reaches this (1 disables early termination, except
    /// for rays that become exactly opaque).
    pub early_termination: f32,
    /// Seed of the per-pixel start offset along the ray; None: no jitter.
    pub jitter_seed: Option<u32>,
    /// Empty-space skipping over the macro-cell grid.
    pub skip: bool,
    /// Clipping planes (at most MAX_CLIP_PLANES).
    pub clip: [Option<ClipPlane>; MAX_CLIP_PLANES],
    /// Shading; None: unshaded.
    pub shading: Option<Shading>,
    /// An isosurface; None: none.
    pub iso: Option<Isosurface>,
    /// Global illumination; None: none (its precomputation does not run).
    pub gi: Option<GlobalIllumination>,
}

impl Default for MarchSettings {
    fn default() -> Self {
        MarchSettings {
            step_voxels: 0.5,
            early_termination: 0.99,
            jitter_seed: None,
            skip: true,
            clip: [None; MAX_CLIP_PLANES],
            shading: None,
            iso: None,
            gi: None,
        }
    }
}

impl MarchSettings {
    /// The light and Phong terms: the shading's, or the defaults where only an isosurface or
    /// global illumination needs them.
    pub fn lighting(&self) -> Option<Shading> {
        self.shading
            .or((self.iso.is_some() || self.gi.is_some()).then(Shading::default))
    }

    pub fn validate(&self) -> Result<(), String> {
        if let Some(iso) = self.iso {
            let ok = (0.0..=1.0).contains(&iso.value)
                && iso.color.iter().all(|c| (0.0..=1.0).contains(c))
                && iso.opacity > 0.0
                && iso.opacity <= 1.0;
            if !ok {
                return Err(format!("isosurface: value and colour must be in [0, 1] and opacity in (0, 1], got {iso:?}"));
            }
        }
        if self.iso.is_some() && self.skip && self.step_voxels > CELL_SIZE as f32 {
            return Err(format!(
                "isosurface with empty-space skipping: step {} voxels must be at most the macro-cell size {CELL_SIZE}",
                self.step_voxels
            ));
        }
        if let Some(gi) = self.gi {
            if !(gi.ao_radius.is_finite() && (0.0..=32.0).contains(&gi.ao_radius)) {
                return Err(format!(
                    "global illumination: ambient-occlusion radius {} voxels must be in [0, 32]",
                    gi.ao_radius
                ));
            }
        }
        if !(self.step_voxels.is_finite() && (0.01..=16.0).contains(&self.step_voxels)) {
            return Err(format!(
                "step {} voxels must be in [0.01, 16]",
                self.step_voxels
            ));
        }
        if !(self.early_termination.is_finite()
            && self.early_termination > 0.0
            && self.early_termination <= 1.0)
        {
            return Err(format!(
                "early-termination alpha {} must be in (0, 1]",
                self.early_termination
            ));
        }
        if let Some(s) = self.shading {
            let terms = [s.ambient, s.diffuse, s.specular];
            if terms
                .iter()
                .any(|t| !(t.is_finite() && *t >= 0.0 && *t <= 4.0))
                || !(s.shininess.is_finite() && s.shininess >= 1.0 && s.shininess <= 512.0)
            {
                return Err(format!("shading: ambient, diffuse, specular must be in [0, 4] and shininess in [1, 512], got {s:?}"));
            }
            if let Some(l) = s.light {
                let len = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
                if !(len.is_finite() && len > 0.0) {
                    return Err(format!(
                        "shading: light direction {l:?} must be finite and non-zero"
                    ));
                }
            }
        }
        for (k, c) in self.clip.iter().flatten().enumerate() {
            let n = c.normal;
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if !(len.is_finite() && len > 0.0 && c.offset.is_finite()) {
                return Err(format!("clipping plane {}: normal {n:?} must be finite and non-zero and the offset finite", k + 1));
            }
        }
        Ok(())
    }
}

/// One view in a dispatch.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ViewParams {
    /// xyz: camera position (world mm), w unused.
    pub origin: [f32; 4],
    /// xy: image-plane shift, z: grid index as f32 (seeds the jitter), w unused.
    pub shift: [f32; 4],
}

/// The std430 parameter block of the ray caster.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct RaycastParams {
    pub dims: [u32; 4],
    pub cells: [u32; 4],
    pub image: [u32; 4],
    pub control: [u32; 4],
    pub inv_spacing: [f32; 4],
    pub center: [f32; 4],
    pub forward: [f32; 4],
    pub right: [f32; 4],
    pub up: [f32; 4],
    pub lens: [f32; 4],
    pub march: [f32; 4],
    pub clip: [[f32; 4]; MAX_CLIP_PLANES],
    pub light: [f32; 4],
    pub phong: [f32; 4],
    /// x: isovalue (u16 units), y: opacity, z: 1 when the isosurface is on.
    pub iso: [f32; 4],
    /// Straight RGB of the isosurface.
    pub iso_color: [f32; 4],
    /// xyz: illumination-grid dims, w: voxels per grid step along each axis.
    pub illum: [u32; 4],
    /// x: 1 / voxels per grid step.
    pub illum_scale: [f32; 4],
    /// Layered rendering (`LayerPlanes::params`); zero otherwise.
    pub layers: [f32; 4],
    /// Layered rendering: x = 1 to terminate the ray (not the slab) at the threshold.
    pub layers_control: [u32; 4],
    pub views: [ViewParams; MAX_RIG_VIEWS],
}

/// The clipping planes in voxel coordinates, compacted: world p = (v - c) * s, so
/// n . p <= d  <=>  (n * s) . v <= d + (n * s) . c.
fn voxel_planes(shape: VolumeShape, march: &MarchSettings) -> [[f32; 4]; MAX_CLIP_PLANES] {
    let mut out = [[0.0f32; 4]; MAX_CLIP_PLANES];
    for (slot, c) in march.clip.iter().flatten().enumerate() {
        let n = [0, 1, 2].map(|a| c.normal[a] * shape.spacing[a]);
        let centre = [0, 1, 2].map(|a| (shape.dims[a] as f32 - 1.0) * 0.5);
        out[slot] = [
            n[0],
            n[1],
            n[2],
            c.offset + n[0] * centre[0] + n[1] * centre[1] + n[2] * centre[2],
        ];
    }
    out
}

/// The unit direction towards the light (a headlight by default).
pub fn light_direction(march: &MarchSettings, forward: glam::Vec3) -> [f32; 4] {
    let Some(s) = march.lighting() else {
        return [0.0; 4];
    };
    let l = s.light.map_or(-forward, glam::Vec3::from).normalize();
    [l.x, l.y, l.z, 0.0]
}

/// `march` with `rig`'s parallax limits among its clipping planes: every public render entry
/// calls this once on the settings it is given.
pub fn limited(rig: &Rig, march: &MarchSettings) -> Result<MarchSettings, super::RenderError> {
    let extra = rig.parallax_planes();
    let mut out = *march;
    let used = out.clip.iter().flatten().count();
    if used + extra.len() > MAX_CLIP_PLANES {
        return Err(super::RenderError::Invalid(format!(
            "the rig's parallax limits need {} clipping planes beside the scene's {used}; at most {MAX_CLIP_PLANES} in all",
            extra.len()
        )));
    }
    let mut free = out.clip.iter_mut().filter(|c| c.is_none());
    for p in extra {
        *free.next().expect("counted above") = Some(p);
    }
    Ok(out)
}

/// What the parameter block needs to know of the volume.
#[derive(Debug, Clone, Copy)]
pub struct VolumeShape {
    pub dims: [usize; 3],
    pub spacing: [f32; 3],
    pub chunk_slices: usize,
}

impl VolumeShape {
    /// The illumination grid global illumination uses for this volume.
    pub fn illum_grid(&self) -> super::illumination::IllumGrid {
        super::illumination::IllumGrid::for_dims(self.dims)
    }
}

impl RaycastParams {
    /// The number of clipping planes in use (the kernel is specialised on it).
    pub fn clip_count(march: &MarchSettings) -> u32 {
        march.clip.iter().flatten().count() as u32
    }

    /// Parameters for rendering `views` (view indices, at most `MAX_RIG_VIEWS`) of `rig`.
    pub fn new(shape: VolumeShape, rig: &Rig, views: &[usize], march: &MarchSettings) -> Self {
        let cells = shape.dims.map(|d| d.div_ceil(CELL_SIZE));
        let min_spacing = shape.spacing.iter().cloned().fold(f32::INFINITY, f32::min);
        let dt = march.step_voxels * min_spacing;
        let basis = rig.basis();
        let illum = shape.illum_grid();
        let [tx, ty] = rig.tan_half();
        let v4 = |v: glam::Vec3| [v.x, v.y, v.z, 0.0];
        let mut view_params = [ViewParams::zeroed(); MAX_RIG_VIEWS];
        for (slot, &index) in views.iter().enumerate() {
            let cam = rig.camera(index);
            view_params[slot] = ViewParams {
                origin: v4(cam.origin),
                shift: [cam.shift[0], cam.shift[1], index as f32, 0.0],
            };
        }
        RaycastParams {
            dims: [
                shape.dims[0] as u32,
                shape.dims[1] as u32,
                shape.dims[2] as u32,
                shape.chunk_slices as u32,
            ],
            cells: [
                cells[0] as u32,
                cells[1] as u32,
                cells[2] as u32,
                TABLE_LEN as u32,
            ],
            image: [
                rig.width,
                rig.height,
                views.len() as u32,
                march.jitter_seed.unwrap_or(0),
            ],
            control: [
                ITERATION_BUDGET,
                u32::from(march.jitter_seed.is_some()),
                Self::clip_count(march),
                u32::from(march.shading.is_some()),
            ],
            inv_spacing: [
                1.0 / shape.spacing[0],
                1.0 / shape.spacing[1],
                1.0 / shape.spacing[2],
                0.0,
            ],
            center: [
                (shape.dims[0] as f32 - 1.0) * 0.5,
                (shape.dims[1] as f32 - 1.0) * 0.5,
                (shape.dims[2] as f32 - 1.0) * 0.5,
                0.0,
            ],
            forward: v4(basis.forward),
            right: v4(basis.right),
            up: v4(basis.up),
            lens: [tx, ty, 2.0 / rig.width as f32, 2.0 / rig.height as f32],
            march: [dt, 1.0 / dt, march.early_termination, table_scale()],
            clip: voxel_planes(shape, march),
            light: light_direction(march, basis.forward),
            phong: march.lighting().map_or([0.0; 4], |s| {
                [s.ambient, s.diffuse, s.specular, s.shininess]
            }),
            iso: march
                .iso
                .map_or([0.0; 4], |i| [i.value * 65535.0, i.opacity, 1.0, 0.0]),
            iso_color: march
                .iso
                .map_or([0.0; 4], |i| [i.color[0], i.color[1], i.color[2], 0.0]),
            illum: [
                illum.dims[0] as u32,
                illum.dims[1] as u32,
                illum.dims[2] as u32,
                illum.factor,
            ],
            illum_scale: [1.0 / illum.factor as f32, 0.0, 0.0, 0.0],
            layers: [0.0; 4],
            layers_control: [0; 4],
            views: view_params,
        }
    }

    /// The most loop iterations one ray can need: every sample along the box diagonal plus one
    /// step per macro cell crossed.
    pub fn max_iterations(&self) -> u64 {
        let extent: f32 = (0..3)
            .map(|a| (self.dims[a] as f32 / self.inv_spacing[a]).powi(2))
            .sum::<f32>()
            .sqrt();
        let samples = (extent / self.march[0]).ceil() as u64 + 2;
        let cells = u64::from(self.cells[0] + self.cells[1] + self.cells[2]) + 3;
        samples + cells
    }

    /// Dispatches needed so no ray runs out of iterations.
    pub fn passes(&self) -> u32 {
        self.max_iterations()
            .div_ceil(u64::from(self.control[0]))
            .max(1) as u32
    }
}
