//! Camera rigs: a planar R x C grid of pinhole cameras (the 6 x 6 grid of the paper,
//! docs/paper.md) or a horizontal-parallax row 1 x N as light-field displays use. The cameras
//! share one orientation and image plane; they are spaced evenly, or at equal angles over a view
//! cone as seen from the focal plane's centre, and an optional convergence (focal) plane shears
//! each frustum towards it. Optional parallax limits keep only what lies near the focal plane.

use glam::Vec3;
use serde::Serialize;

use super::march::ClipPlane;

/// Cameras per side of the grid the LFSN networks are trained for.
pub const GRID: usize = 6;
/// Views of the networks' grid.
pub const VIEWS: usize = GRID * GRID;
/// The corner views the networks take: (0,0), (0,5), (5,0), (5,5).
pub const CORNERS: [usize; 4] = [0, 5, 30, 35];
/// The most views a rig may have (the ray caster's parameter block holds this many cameras).
pub const MAX_RIG_VIEWS: usize = 128;

/// The 32 views the networks synthesise, in increasing index order (their output order).
pub fn inner_views() -> impl Iterator<Item = usize> {
    (0..VIEWS).filter(|v| !CORNERS.contains(v))
}

/// How far in front of and behind the focal plane content is kept, mm along the viewing
/// direction: displays blur (ghost) what lies far from their focal plane.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct ParallaxLimits {
    pub near: f32,
    pub far: f32,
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
    /// Distance of the convergence (focal) plane from the rig; None: parallel frustums.
    pub convergence: Option<f32>,
    /// Camera rows and columns; views are numbered row-major, row 0 at the top.
    pub rows: u32,
    pub cols: u32,
    /// When set, the cameras of a row sit at equal angles spanning this cone (degrees) as seen
    /// from the focal plane's centre (the placement displays assume), and `spacing` is unused;
    /// the rows of a grid take the same angular step. Needs `convergence`.
    pub view_cone_deg: Option<f32>,
    /// Width / height of a view's field; None: the pixels are square (width / height). Quilts
    /// of some displays store views in tiles of another shape than the views'.
    pub aspect: Option<f32>,
    /// Content kept around the focal plane; None: all of it. Needs `convergence`.
    pub parallax: Option<ParallaxLimits>,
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
            rows: GRID as u32,
            cols: GRID as u32,
            view_cone_deg: None,
            aspect: None,
            parallax: None,
        }
    }

    /// Views of the rig.
    pub fn view_count(&self) -> usize {
        self.rows as usize * self.cols as usize
    }

    /// Whether this is the 6 x 6 grid the LFSN networks are trained for.
    pub fn is_network_grid(&self) -> bool {
        (self.rows, self.cols) == (GRID as u32, GRID as u32)
    }

    /// The layout in words, as errors name it: "1 x 48" or "6 x 6".
    pub fn layout_name(&self) -> String {
        format!("{} x {}", self.rows, self.cols)
    }

    /// The corner views (for a row or a column, its two ends; one view: itself).
    pub fn corners(&self) -> Vec<usize> {
        let (r, c) = (self.rows as usize, self.cols as usize);
        let mut v = vec![0, c - 1, (r - 1) * c, r * c - 1];
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Grid position (row, column) of view `index`.
    pub fn position(&self, index: usize) -> (usize, usize) {
        (index / self.cols as usize, index % self.cols as usize)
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
        if self.rows == 0 || self.cols == 0 || self.view_count() > MAX_RIG_VIEWS {
            return Err(format!(
                "a rig of {} views ({} rows x {} columns) must have 1..{MAX_RIG_VIEWS} views",
                u64::from(self.rows) * u64::from(self.cols),
                self.rows,
                self.cols
            ));
        }
        if let Some(cone) = self.view_cone_deg {
            if !(cone.is_finite() && (0.0..170.0).contains(&cone)) {
                return Err(format!("view cone {cone} must be in [0, 170) degrees"));
            }
            let step = self.cone_step_rad().unwrap_or(0.0);
            let half = (self.rows.max(self.cols) - 1) as f32 / 2.0;
            if (step * half).to_degrees() >= 85.0 {
                return Err(format!(
                    "view cone {cone} degrees puts cameras at more than 85 degrees off axis"
                ));
            }
            if self.convergence.is_none() {
                return Err("a view cone needs a focal (convergence) distance".into());
            }
        }
        if let Some(a) = self.aspect {
            if !(a.is_finite() && a > 0.0 && a < 100.0) {
                return Err(format!("view aspect {a} must be in (0, 100)"));
            }
        }
        if let Some(p) = self.parallax {
            let Some(f) = self.convergence else {
                return Err("parallax limits need a focal (convergence) distance".into());
            };
            if !(p.near.is_finite() && p.far.is_finite() && p.near >= 0.0 && p.far > 0.0) {
                return Err(format!(
                    "parallax limits near {} / far {} mm must be finite, near >= 0 and far > 0",
                    p.near, p.far
                ));
            }
            if p.near >= f {
                return Err(format!(
                    "parallax limit near {} mm reaches the cameras (focal distance {f} mm)",
                    p.near
                ));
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

    /// Radians between neighbouring cameras of a view-cone rig.
    fn cone_step_rad(&self) -> Option<f32> {
        let cone = self.view_cone_deg?;
        let n = self.cols.max(self.rows);
        (n > 1).then(|| cone.to_radians() / (n - 1) as f32)
    }

    /// Offset (mm) of camera `i` of `n` along one axis from the rig's centre.
    fn axis_offset(&self, i: usize, n: u32) -> f32 {
        let centred = i as f32 - (n - 1) as f32 / 2.0;
        match (self.cone_step_rad(), self.convergence) {
            (Some(step), Some(f)) => f * (centred * step).tan(),
            _ => centred * self.spacing,
        }
    }

    /// Camera of view `index` (row-major, row 0 at the top).
    pub fn camera(&self, index: usize) -> Camera {
        let b = self.basis();
        let (row, col) = self.position(index);
        let dx = self.axis_offset(col, self.cols);
        let dy = -self.axis_offset(row, self.rows);
        let centre = -b.forward * self.distance;
        let origin = centre + b.right * dx + b.up * dy;
        let shift = match self.convergence {
            Some(f) => [-dx / f, -dy / f],
            None => [0.0, 0.0],
        };
        Camera { origin, shift }
    }

    /// The clipping planes of the parallax limits (world mm: a point p is kept where
    /// normal . p <= offset); none without limits.
    pub fn parallax_planes(&self) -> Vec<ClipPlane> {
        let (Some(p), Some(f)) = (self.parallax, self.convergence) else {
            return Vec::new();
        };
        // Depth from the camera plane is forward . p + distance.
        let fw = self.basis().forward;
        vec![
            ClipPlane {
                normal: [-fw.x, -fw.y, -fw.z],
                offset: self.distance - f + p.near,
            },
            ClipPlane {
                normal: [fw.x, fw.y, fw.z],
                offset: f + p.far - self.distance,
            },
        ]
    }

    /// Pixels a point at `depth` (mm from the camera plane) moves between neighbouring cameras
    /// of a row (mean spacing; 0 on the focal plane).
    pub fn disparity_px(&self, depth: f32) -> f32 {
        let axis = if self.cols > 1 { self.cols } else { self.rows };
        if axis < 2 {
            return 0.0;
        }
        let span = self.axis_offset(axis as usize - 1, axis) - self.axis_offset(0, axis);
        let pitch = span / (axis - 1) as f32;
        let conv = self.convergence.map_or(0.0, |f| 1.0 / f);
        let [tx, _] = self.tan_half();
        (pitch * (conv - 1.0 / depth) * self.width as f32 / (2.0 * tx)).abs()
    }

    /// tan of half the horizontal and vertical fields of view.
    pub fn tan_half(&self) -> [f32; 2] {
        let ty = (0.5 * self.fov_y_deg.to_radians()).tan();
        match self.aspect {
            Some(aspect) => [ty * aspect, ty],
            None => [ty * self.width as f32 / self.height as f32, ty],
        }
    }
}
