//! The light-field camera rig of the paper (docs/paper.md): a planar 6 x 6 grid of pinhole cameras with parallel
//! optical axes, a fixed spacing, one up vector and field of view, and an optional convergence
//! plane that shears each frustum towards a common point.

use glam::Vec3;
use serde::Serialize;

/// Cameras per side.
pub const GRID: usize = 6;
/// Views in a light field.
pub const VIEWS: usize = GRID * GRID;
/// The corner views the network takes: (0,0), (0,5), (5,0), (5,5).
pub const CORNERS: [usize; 4] = [0, 5, 30, 35];

/// The 32 views the network synthesises, in increasing index order (its output order).
pub fn inner_views() -> impl Iterator<Item = usize> {
    (0..VIEWS).filter(|v| !CORNERS.contains(v))
}

/// Rig geometry. Distances in mm of the volume's physical space (centre at the origin).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Rig {
    pub width: u32,
    pub height: u32,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f32,
    /// Distance between neighbouring cameras.
    pub spacing: f32,
    /// Distance from the rig's centre to the volume's centre.
    pub distance: f32,
    /// Rotation of the viewing direction about the volume's z axis, degrees (0: camera on +y).
    pub azimuth_deg: f32,
    /// Elevation of the viewing direction above the x-y plane, degrees.
    pub elevation_deg: f32,
    /// Distance of the convergence plane from the rig; None: parallel frustums.
    pub convergence: Option<f32>,
}

/// One camera of the rig.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub origin: Vec3,
    /// Image-plane shift (in tan units) that points the frustum at the convergence plane.
    pub shift: [f32; 2],
}

/// The basis every camera of the rig shares.
#[derive(Debug, Clone, Copy)]
pub struct Basis {
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
}

/// Rounds components within 1e-6 of zero to zero, so views along an axis (azimuth 90, elevation
/// 90, ...) have rays exactly parallel to it rather than off by sin/cos rounding.
fn snap(v: Vec3) -> Vec3 {
    let s = |c: f32| if c.abs() < 1e-6 { 0.0 } else { c };
    Vec3::new(s(v.x), s(v.y), s(v.z))
}

impl Rig {
    /// The rig that frames a volume of physical `extent` (mm): the distance puts the bounding
    /// sphere just inside the vertical field of view, and cameras are 2% of the diagonal apart.
    pub fn framing(extent: [f32; 3], size: u32) -> Self {
        let diag = Vec3::from(extent).length();
        let fov_y_deg: f32 = 30.0;
        let distance = 0.5 * diag / (0.5 * fov_y_deg.to_radians()).sin();
        Rig {
            width: size,
            height: size,
            fov_y_deg,
            spacing: 0.02 * diag,
            distance,
            azimuth_deg: 0.0,
            elevation_deg: 0.0,
            convergence: None,
        }
    }

    /// Sets the vertical field of view and moves the rig so what was framed stays framed (an
    /// out-of-range angle is stored as given, for `validate` to report).
    pub fn set_fov_keeping_framing(&mut self, fov_y_deg: f32) {
        if fov_y_deg.is_finite() && fov_y_deg > 0.0 && fov_y_deg < 170.0 {
            self.distance *=
                (0.5 * self.fov_y_deg.to_radians()).sin() / (0.5 * fov_y_deg.to_radians()).sin();
        }
        self.fov_y_deg = fov_y_deg;
    }

    /// Checks the geometry.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 8192 || self.height > 8192 {
            return Err(format!(
                "image size {}x{} must be 1..8192",
                self.width, self.height
            ));
        }
        if !(self.fov_y_deg.is_finite() && self.fov_y_deg > 0.0 && self.fov_y_deg < 170.0) {
            return Err(format!(
                "field of view {} must be in (0, 170) degrees",
                self.fov_y_deg
            ));
        }
        for (name, v) in [
            ("spacing", self.spacing),
            ("distance", self.distance),
            ("azimuth", self.azimuth_deg),
            ("elevation", self.elevation_deg),
        ] {
            if !v.is_finite() {
                return Err(format!("rig {name} must be finite, got {v}"));
            }
        }
        if self.spacing < 0.0 {
            return Err(format!(
                "camera spacing {} must not be negative",
                self.spacing
            ));
        }
        if let Some(c) = self.convergence {
            if !(c.is_finite() && c > 0.0) {
                return Err(format!("convergence distance {c} must be positive"));
            }
        }
        Ok(())
    }

    /// The shared camera basis.
    pub fn basis(&self) -> Basis {
        let (sa, ca) = self.azimuth_deg.to_radians().sin_cos();
        let (se, ce) = self.elevation_deg.to_radians().sin_cos();
        let back = Vec3::new(sa * ce, ca * ce, se);
        let forward = snap(-back);
        let world_up = if forward.z.abs() > 0.999 {
            Vec3::Y
        } else {
            Vec3::Z
        };
        let right = snap(forward.cross(world_up).normalize());
        let up = snap(right.cross(forward));
        Basis { forward, right, up }
    }

    /// Camera of view `index` (row-major, row 0 at the top).
    pub fn camera(&self, index: usize) -> Camera {
        let b = self.basis();
        let (row, col) = ((index / GRID) as f32, (index % GRID) as f32);
        let half = (GRID - 1) as f32 / 2.0;
        let dx = (col - half) * self.spacing;
        let dy = (half - row) * self.spacing;
        let centre = -b.forward * self.distance;
        let origin = centre + b.right * dx + b.up * dy;
        let shift = match self.convergence {
            Some(f) => [-dx / f, -dy / f],
            None => [0.0, 0.0],
        };
        Camera { origin, shift }
    }

    /// tan of half the horizontal and vertical fields of view.
    pub fn tan_half(&self) -> [f32; 2] {
        let ty = (0.5 * self.fov_y_deg.to_radians()).tan();
        [ty * self.width as f32 / self.height as f32, ty]
    }
}
