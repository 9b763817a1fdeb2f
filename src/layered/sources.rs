//! Which views are ray cast in layers for the others to be composited from: views of the rig
//! (its corners by default: a row's two ends), or one camera at the rig's centre whose frustum
//! is widened to hold every view's.
//!
//! The centre camera keeps the rig's pixel pitch (same focal length in pixels), so a layer still
//! moves into a target by a pure translation; it is wider by a margin of whole pixels on each
//! side, so its pixel grid lines up with every target's. The margin holds the largest shift of
//! any layer of the volume (its nearest and farthest depths, not only the occupied part's) into
//! any view of the grid, plus the resampling footprint.

use serde::{Serialize, Serializer};

use super::taps::source_weights;
use crate::render::{LayerPlanes, LayerTermination, Rig, VolumeShape};

/// Texels a resampling footprint reaches past its sample (Catmull-Rom: 2).
const FOOTPRINT: f64 = 2.0;

/// The source views of layered synthesis.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum SourceSet {
    /// The rig's corner views (a row's two ends).
    #[default]
    Corners,
    /// The corners and the rig's middle view (a row's two ends and its middle).
    CornersAndMiddle,
    /// Views of the rig, row-major indices.
    Grid(Vec<usize>),
    /// One camera at the rig's centre with a frustum that holds every view's.
    Centre,
}

impl Serialize for SourceSet {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            SourceSet::Grid(v) => v.serialize(s),
            SourceSet::Corners => s.serialize_str("corners"),
            SourceSet::CornersAndMiddle => s.serialize_str("corners-and-middle"),
            SourceSet::Centre => s.serialize_str("centre"),
        }
    }
}

impl std::fmt::Display for SourceSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceSet::Corners => write!(f, "corners"),
            SourceSet::CornersAndMiddle => write!(f, "corners-and-middle"),
            SourceSet::Grid(v) => {
                let s: Vec<String> = v.iter().map(usize::to_string).collect();
                write!(f, "views {}", s.join(","))
            }
            SourceSet::Centre => write!(f, "centre"),
        }
    }
}

impl std::str::FromStr for SourceSet {
    type Err = String;

    /// `centre` (or `center`), `corners` (or `ends`), `corners-and-middle` (or
    /// `ends-and-middle`), or view indices separated by commas (after an optional `views `, as
    /// `Display` writes them).
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        let s = s.strip_prefix("views ").unwrap_or(s);
        match s {
            "centre" | "center" => return Ok(SourceSet::Centre),
            "corners" | "ends" => return Ok(SourceSet::Corners),
            "corners-and-middle" | "ends-and-middle" => return Ok(SourceSet::CornersAndMiddle),
            _ => {}
        }
        let views = s
            .split(',')
            .map(|v| {
                let v = v.trim();
                v.parse::<usize>().map_err(|_| {
                    format!(
                        "source view '{v}' is not a view index (or use centre, corners or corners-and-middle)"
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let set = SourceSet::Grid(views);
        set.validate()?;
        Ok(set)
    }
}

/// Most source views: the reprojection keeps one bit per source for the blocks that read
/// anything.
pub const MAX_SOURCES: usize = 32;

impl SourceSet {
    /// Listed sources are at least one and at most `MAX_SOURCES`, none twice (their range is
    /// checked against a rig).
    pub fn validate(&self) -> Result<(), String> {
        let SourceSet::Grid(views) = self else {
            return Ok(());
        };
        if views.is_empty() {
            return Err("layered synthesis needs at least one source view".into());
        }
        if views.len() > MAX_SOURCES {
            return Err(format!(
                "{} source views: layered synthesis takes at most {MAX_SOURCES}",
                views.len()
            ));
        }
        if let Some((i, v)) = views
            .iter()
            .enumerate()
            .find(|(i, v)| views[..*i].contains(v))
        {
            return Err(format!("source view {v} is named twice (position {i})"));
        }
        Ok(())
    }

    /// The views of `rig` that are sources (none for the centre camera): they are not
    /// synthesised.
    pub fn views(&self, rig: &Rig) -> Vec<usize> {
        match self {
            SourceSet::Grid(v) => v.clone(),
            SourceSet::Corners => rig.corners(),
            SourceSet::CornersAndMiddle => {
                let (r, c) = (rig.rows as usize, rig.cols as usize);
                let mut v = rig.corners();
                let middle = (r - 1) / 2 * c + (c - 1) / 2;
                if !v.contains(&middle) {
                    v.push(middle);
                    v.sort_unstable();
                }
                v
            }
            SourceSet::Centre => Vec::new(),
        }
    }

    /// How these sources are ray cast for `rig` and a volume of `shape`.
    pub fn layout(&self, rig: &Rig, shape: VolumeShape) -> Result<SourceLayout, String> {
        match self {
            SourceSet::Centre => centre_layout(rig, shape),
            _ => SourceLayout::grid(rig, &self.views(rig)),
        }
    }
}

/// The sources as they are ray cast: with which rig, which of its views, where each camera sits
/// on the target rig, and where a target's pixel (0, 0) lies in a source when a layer does not
/// move.
#[derive(Debug, Clone)]
pub struct SourceLayout {
    pub set: SourceSet,
    /// The rig the sources are ray cast with: the target rig for grid views, a widened one with
    /// every camera at the centre for the centre camera.
    pub rig: Rig,
    /// The views of `rig` that are ray cast, in the order of their layers.
    pub views: Vec<usize>,
    /// Each source camera's offset from the target rig's centre, mm along (right, up).
    pub offsets_mm: Vec<[f64; 2]>,
    /// Pixels the source frame extends past a target's on the left and at the top.
    pub margin: [i32; 2],
}

impl SourceLayout {
    /// Views `views` of `rig` as the sources.
    pub fn grid(rig: &Rig, views: &[usize]) -> Result<Self, String> {
        let set = SourceSet::Grid(views.to_vec());
        set.validate()?;
        if let Some(v) = views.iter().find(|&&v| v >= rig.view_count()) {
            return Err(format!(
                "source view {v} is not a view index 0..{} of the {} rig",
                rig.view_count(),
                rig.layout_name()
            ));
        }
        Ok(SourceLayout {
            set,
            rig: rig.clone(),
            views: views.to_vec(),
            offsets_mm: views.iter().map(|&v| rig_offset(rig, v)).collect(),
            margin: [0, 0],
        })
    }

    /// The blending weights of the sources for view `target` of the target rig `rig`.
    pub fn weights(&self, rig: &Rig, target: usize) -> Vec<f32> {
        match &self.set {
            SourceSet::Centre => vec![1.0],
            _ => source_weights(rig, &self.views, target),
        }
    }
}

/// Camera `index`'s offset on the rig from its centre, mm along (right, up).
pub fn rig_offset(rig: &Rig, index: usize) -> [f64; 2] {
    let b = rig.basis();
    let centre = -b.forward * rig.distance;
    let d = rig.camera(index).origin - centre;
    [f64::from(d.dot(b.right)), f64::from(d.dot(b.up))]
}

/// The centre camera: the rig's cameras all at its centre (spacing 0), the frame widened by the
/// margin on each side at the same pixel pitch.
fn centre_layout(rig: &Rig, shape: VolumeShape) -> Result<SourceLayout, String> {
    // Nothing occupied: the whole volume's depth range, whatever the transfer function keeps.
    let whole = LayerPlanes::new(shape, rig, ([1; 3], [0; 3]), 1, LayerTermination::Ray)
        .map_err(|e| e.to_string())?;
    let conv = rig.convergence.map_or(0.0, |f| 1.0 / f64::from(f));
    let parallax = (conv - f64::from(whole.inv_near))
        .abs()
        .max((conv - f64::from(whole.inv_far)).abs());
    let reach = (0..rig.view_count()).fold([0.0f64; 2], |r, v| {
        let o = rig_offset(rig, v);
        [r[0].max(o[0].abs()), r[1].max(o[1].abs())]
    });
    let [tx, ty] = rig.tan_half();
    let (w, h) = (f64::from(rig.width), f64::from(rig.height));
    let mx = (reach[0] * parallax * w / (2.0 * f64::from(tx)) + FOOTPRINT).ceil();
    let my = (reach[1] * parallax * h / (2.0 * f64::from(ty)) + FOOTPRINT).ceil();
    let (cw, ch) = (w + 2.0 * mx, h + 2.0 * my);
    if cw > 8192.0 || ch > 8192.0 {
        return Err(format!(
            "the centre camera would need {cw}x{ch} pixels to hold every view (at most 8192): use grid sources"
        ));
    }
    let tan_y = f64::from(ty) * ch / h;
    // One camera: the pixel pitch is kept on both axes, whatever the targets' aspect.
    let wide = Rig {
        width: cw as u32,
        height: ch as u32,
        fov_y_deg: (2.0 * tan_y.atan()).to_degrees() as f32,
        spacing: 0.0,
        rows: 1,
        cols: 1,
        view_cone_deg: None,
        aspect: rig
            .aspect
            .map(|a| (f64::from(a) * (cw / w) / (ch / h)) as f32),
        ..rig.clone()
    };
    wide.validate()?;
    Ok(SourceLayout {
        set: SourceSet::Centre,
        rig: wide,
        views: vec![0],
        offsets_mm: vec![[0.0, 0.0]],
        margin: [mx as i32, my as i32],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_lists_out_of_bounds_are_clear_errors() {
        let err = |views: Vec<usize>| SourceSet::Grid(views).validate().unwrap_err();
        assert!(err(vec![]).contains("at least one"));
        assert!(err(vec![0, 5, 0]).contains("named twice"));
        let many: Vec<usize> = (0..=MAX_SOURCES).collect();
        assert!(err(many).contains("at most 32"), "33 sources");
        assert!(SourceSet::Grid((0..MAX_SOURCES).collect())
            .validate()
            .is_ok());
        let listed: Result<SourceSet, _> = (0..=MAX_SOURCES)
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(",")
            .parse();
        assert!(listed.is_err(), "a list of 33 views parses");
    }
}
