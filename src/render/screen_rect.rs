//! The pixels whose rays can meet a box of the volume: a ray-cast dispatch over whole views
//! covers only them (on lavapipe every invocation costs its setup and stores, even one whose
//! ray misses the volume).

use super::march::RaycastParams;

/// A rectangle of pixels, `x0..x1` by `y0..y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl PixelRect {
    pub fn full(width: u32, height: u32) -> Self {
        PixelRect {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// The first pixel alone: a dispatch whose rays all miss stays well formed.
    pub fn first_pixel() -> Self {
        PixelRect {
            x0: 0,
            y0: 0,
            x1: 1,
            y1: 1,
        }
    }

    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }
}

/// Pixels of margin around the projected corners: the kernel's ray directions are rounded
/// (its sqrt and division may be inexact), the host's projection too.
const MARGIN_PX: f64 = 2.0;

/// The smallest rectangle holding every pixel of the first `views` views in `params` whose ray
/// can meet the voxel box `(lo, hi)`, with a margin; the whole frame when a corner of the box
/// lies behind or beside a camera's image plane (the projection of a convex box is the hull
/// of its corners' projections only in front of the camera).
pub fn rays_meeting(params: &RaycastParams, views: usize, lo: [f64; 3], hi: [f64; 3]) -> PixelRect {
    let [width, height] = [params.image[0], params.image[1]];
    let full = PixelRect::full(width, height);
    let v3 = |v: [f32; 4]| [0, 1, 2].map(|a| f64::from(v[a]));
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (forward, right, up) = (v3(params.forward), v3(params.right), v3(params.up));
    let inv_spacing = v3(params.inv_spacing);
    let center = v3(params.center);
    let (tan_x, tan_y) = (f64::from(params.lens[0]), f64::from(params.lens[1]));
    let (w, h) = (f64::from(width), f64::from(height));
    // Pixel-centre coordinates (pixel x's centre at x + 0.5) of the projected corners.
    let (mut cx0, mut cx1, mut cy0, mut cy1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for view in &params.views[..views] {
        let origin = v3(view.origin);
        let (shift_x, shift_y) = (f64::from(view.shift[0]), f64::from(view.shift[1]));
        for corner in 0..8 {
            let voxel = [0, 1, 2].map(|a| if corner >> a & 1 == 0 { lo[a] } else { hi[a] });
            let rel = [0, 1, 2].map(|a| (voxel[a] - center[a]) / inv_spacing[a] - origin[a]);
            let z = dot(rel, forward);
            if z <= 1e-3 * dot(rel, rel).sqrt() {
                return full;
            }
            let u = dot(rel, right) / z;
            let v = dot(rel, up) / z;
            let cx = ((u - shift_x) / tan_x + 1.0) * 0.5 * w;
            let cy = (1.0 - (v - shift_y) / tan_y) * 0.5 * h;
            cx0 = cx0.min(cx);
            cx1 = cx1.max(cx);
            cy0 = cy0.min(cy);
            cy1 = cy1.max(cy);
        }
    }
    // Pixel x's ray passes through centre coordinate x + 0.5.
    let first = |c: f64, n: f64| (c - 0.5 - MARGIN_PX).floor().clamp(0.0, n) as u32;
    let end = |c: f64, n: f64| ((c - 0.5 + MARGIN_PX).ceil() + 1.0).clamp(0.0, n) as u32;
    let rect = PixelRect {
        x0: first(cx0, w),
        y0: first(cy0, h),
        x1: end(cx1, w),
        y1: end(cy1, h),
    };
    if rect.x0 >= rect.x1 || rect.y0 >= rect.y1 {
        return PixelRect::first_pixel();
    }
    rect
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::layers::{occupied_voxel_box, OccupiedBox};
    use crate::render::{MarchSettings, Rig, VolumeShape};

    /// Whether the ray of pixel (x, y) of view slot `s` meets the voxel box (slab test, f64).
    fn meets(p: &RaycastParams, s: usize, x: u32, y: u32, lo: [f64; 3], hi: [f64; 3]) -> bool {
        let f = |v: [f32; 4]| [0, 1, 2].map(|a| f64::from(v[a]));
        let view = p.views[s];
        let u = ((f64::from(x) + 0.5) * f64::from(p.lens[2]) - 1.0) * f64::from(p.lens[0])
            + f64::from(view.shift[0]);
        let v = (1.0 - (f64::from(y) + 0.5) * f64::from(p.lens[3])) * f64::from(p.lens[1])
            + f64::from(view.shift[1]);
        let (fw, r, up) = (f(p.forward), f(p.right), f(p.up));
        let d = [0, 1, 2].map(|a| (fw[a] + u * r[a] + v * up[a]) * f64::from(p.inv_spacing[a]));
        let o = [0, 1, 2].map(|a| {
            f64::from(view.origin[a]) * f64::from(p.inv_spacing[a]) + f64::from(p.center[a])
        });
        let (mut t0, mut t1) = (0.0f64, f64::MAX);
        for a in 0..3 {
            if d[a] == 0.0 {
                if o[a] < lo[a] || o[a] > hi[a] {
                    return false;
                }
                continue;
            }
            let (ta, tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        t1 > t0
    }

    #[test]
    fn the_rectangle_holds_every_ray_that_meets_the_box() {
        let dims = [40, 56, 36];
        let shape = VolumeShape {
            dims,
            spacing: [1.0, 0.8, 1.5],
            chunk_slices: dims[2],
        };
        let extent = [0, 1, 2].map(|a| dims[a] as f32 * shape.spacing[a]);
        let boxes: [OccupiedBox; 3] = [
            ([0, 0, 0], [4, 6, 4]),
            ([1, 2, 1], [2, 4, 3]),
            ([3, 0, 2], [3, 6, 2]),
        ];
        let mut partial = 0;
        for (azimuth_deg, elevation_deg, size, distance_scale) in [
            (0.0, 0.0, 48, 1.0),
            (31.0, 18.9, 40, 1.0),
            (200.0, -40.0, 33, 0.6),
            (90.0, 0.0, 24, 2.0),
        ] {
            let framed = Rig::framing(extent, size);
            let rig = Rig {
                azimuth_deg,
                elevation_deg,
                distance: framed.distance * distance_scale,
                convergence: (distance_scale > 1.5).then_some(framed.distance),
                ..framed
            };
            let views: Vec<usize> = (0..rig.view_count()).collect();
            let params = RaycastParams::new(shape, &rig, &views, &MarchSettings::default());
            for occupied in &boxes {
                let (lo, hi) = occupied_voxel_box(occupied, dims).unwrap();
                let rect = rays_meeting(&params, views.len(), lo, hi);
                partial += usize::from(rect != PixelRect::full(rig.width, rig.height));
                for s in 0..views.len() {
                    for y in 0..rig.height {
                        for x in 0..rig.width {
                            let inside = x >= rect.x0 && x < rect.x1 && y >= rect.y0 && y < rect.y1;
                            assert!(
                                inside || !meets(&params, s, x, y, lo, hi),
                                "view {s}, pixel ({x}, {y}) meets {occupied:?} outside {rect:?}"
                            );
                        }
                    }
                }
            }
        }
        assert!(
            partial >= 6,
            "only {partial} rectangles smaller than the frame"
        );
    }

    #[test]
    fn a_camera_inside_the_box_takes_the_whole_frame() {
        let dims = [32, 32, 32];
        let shape = VolumeShape {
            dims,
            spacing: [1.0; 3],
            chunk_slices: dims[2],
        };
        let rig = Rig {
            distance: 5.0,
            ..Rig::framing([32.0; 3], 20)
        };
        let params = RaycastParams::new(shape, &rig, &[0, 35], &MarchSettings::default());
        let (lo, hi) = occupied_voxel_box(&([0; 3], [3; 3]), dims).unwrap();
        assert_eq!(
            rays_meeting(&params, 2, lo, hi),
            PixelRect::full(rig.width, rig.height)
        );
        assert_eq!(occupied_voxel_box(&([1, 0, 0], [0, 3, 3]), dims), None);
    }
}
