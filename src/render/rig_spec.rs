//! What a scene file, the command line or a host says of the rig, every key optional, and how
//! it becomes a `Rig` for a volume: the framing rig, then a display preset, then the keys.

use serde::{Deserialize, Serialize};

use super::displays::display;
use super::rig::{ParallaxLimits, Rig};

/// An image size: `256` (square) or `[width, height]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum Size {
    Square(u32),
    Sized([u32; 2]),
}

impl Size {
    pub fn pixels(self) -> [u32; 2] {
        match self {
            Size::Square(s) => [s, s],
            Size::Sized(s) => s,
        }
    }
}

/// The rig keys (scene file `[rig]`, command line, `lfsn_engine_set_rig`).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RigSpec {
    /// A display preset (`displays::DISPLAYS`): its row of views, view cone, tile size, aspect
    /// and quilt layout, each overridden by the keys below.
    pub display: Option<String>,
    /// View size in pixels.
    pub size: Option<Size>,
    /// Camera rows and columns: `[6, 6]` (the default), `[1, 48]` for a row.
    pub views: Option<[u32; 2]>,
    pub fov_deg: Option<f32>,
    pub distance: Option<f32>,
    pub camera_spacing: Option<f32>,
    pub azimuth_deg: Option<f32>,
    pub elevation_deg: Option<f32>,
    /// The focal plane's distance from the rig (the frusta converge there).
    #[serde(alias = "focal_distance")]
    pub convergence: Option<f32>,
    /// Degrees the views spread over, as seen from the focal plane's centre.
    pub view_cone_deg: Option<f32>,
    /// Width / height of a view's field (default: of its pixels).
    pub aspect: Option<f32>,
    /// mm kept in front of and behind the focal plane.
    pub parallax_limits: Option<[f32; 2]>,
    /// Quilt columns and rows (default: the display's, or the rig's own layout).
    pub quilt: Option<[u32; 2]>,
}

impl RigSpec {
    /// Parses the keys of a scene's `[rig]` section given as TOML text.
    pub fn parse(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.message().to_string())
    }

    /// `self` with every key `over` gives replaced by it. A display named in `over` replaces
    /// what `self` says of the keys a preset sets (size, views, cone, spacing, aspect, quilt):
    /// only keys given beside the display override it.
    pub fn overlaid(&self, over: &RigSpec) -> RigSpec {
        let base = match over.display {
            Some(_) => RigSpec {
                size: None,
                views: None,
                view_cone_deg: None,
                camera_spacing: None,
                aspect: None,
                quilt: None,
                ..self.clone()
            },
            None => self.clone(),
        };
        let this = &base;
        macro_rules! pick {
            ($($f:ident),*) => { RigSpec { $($f: over.$f.clone().or_else(|| this.$f.clone()),)* } };
        }
        pick!(
            display,
            size,
            views,
            fov_deg,
            distance,
            camera_spacing,
            azimuth_deg,
            elevation_deg,
            convergence,
            view_cone_deg,
            aspect,
            parallax_limits,
            quilt
        )
    }

    /// The image size the rig will have (before a volume is known).
    pub fn pixels(&self) -> Result<[u32; 2], String> {
        if let Some(s) = self.size {
            return Ok(s.pixels());
        }
        match &self.display {
            Some(name) => Ok(display(name)?.tile()),
            None => Ok([256, 256]),
        }
    }

    /// The rig for a volume of physical `extent` (mm), checked. Without a focal distance, a
    /// view cone or parallax limits put the focal plane through the volume's centre.
    pub fn rig_for(&self, extent: [f32; 3]) -> Result<Rig, String> {
        let [w, h] = self.pixels()?;
        let mut rig = Rig::framing(extent, 256);
        (rig.width, rig.height) = (w, h);
        if let Some(name) = &self.display {
            let d = display(name)?;
            (rig.rows, rig.cols) = (1, d.views());
            rig.view_cone_deg = Some(d.view_cone_deg);
            rig.aspect = Some(d.aspect);
        }
        if let Some(f) = self.fov_deg {
            rig.set_fov_keeping_framing(f);
        }
        rig.distance = self.distance.unwrap_or(rig.distance);
        rig.spacing = self.camera_spacing.unwrap_or(rig.spacing);
        rig.azimuth_deg = self.azimuth_deg.unwrap_or(0.0);
        rig.elevation_deg = self.elevation_deg.unwrap_or(0.0);
        if let Some([r, c]) = self.views {
            (rig.rows, rig.cols) = (r, c);
        }
        rig.view_cone_deg = self.view_cone_deg.or(rig.view_cone_deg);
        rig.aspect = self.aspect.or(rig.aspect);
        rig.parallax = self
            .parallax_limits
            .map(|[near, far]| ParallaxLimits { near, far });
        rig.convergence = self.convergence.or_else(|| {
            (rig.view_cone_deg.is_some() || rig.parallax.is_some()).then_some(rig.distance)
        });
        if let Some(c) = self.view_cone_deg {
            if self.camera_spacing.is_some() {
                return Err(format!(
                    "give a view cone ({c} degrees) or a camera spacing, not both"
                ));
            }
        }
        if self.camera_spacing.is_some() {
            rig.view_cone_deg = None;
        }
        rig.validate()?;
        Ok(rig)
    }

    /// The quilt of `rig` (this spec's rig) in the layout asked for.
    pub fn quilt(&self, rig: &Rig) -> Result<crate::lightfield::Quilt, String> {
        crate::lightfield::Quilt::for_rig(rig, self.quilt_layout()?)
    }

    /// The quilt layout (columns, rows) asked for: the key, else the display's; None: the
    /// rig's own.
    pub fn quilt_layout(&self) -> Result<Option<[u32; 2]>, String> {
        if let Some(q) = self.quilt {
            return Ok(Some(q));
        }
        match &self.display {
            Some(name) => Ok(Some(display(name)?.quilt)),
            None => Ok(None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXTENT: [f32; 3] = [180.0, 216.0, 180.0];

    #[test]
    fn a_display_preset_gives_its_row_and_keys_override_it() {
        let spec = RigSpec::parse("display = \"looking-glass-portrait\"").unwrap();
        let rig = spec.rig_for(EXTENT).unwrap();
        assert_eq!(
            (rig.rows, rig.cols, rig.width, rig.height),
            (1, 48, 420, 560)
        );
        assert_eq!(rig.view_cone_deg, Some(40.0));
        assert_eq!(rig.convergence, Some(rig.distance));
        assert_eq!(spec.quilt_layout().unwrap(), Some([8, 6]));
        let over = RigSpec::parse("views = [1, 12]\nsize = 64\nview_cone_deg = 20.0").unwrap();
        let rig = spec.overlaid(&over).rig_for(EXTENT).unwrap();
        assert_eq!((rig.rows, rig.cols, rig.width, rig.height), (1, 12, 64, 64));
        assert_eq!(rig.view_cone_deg, Some(20.0));
        // A display given over a scene's size and spacing replaces them.
        let scene = RigSpec::parse("size = 256\ncamera_spacing = 4.0\nazimuth_deg = 30.0").unwrap();
        let rig = scene.overlaid(&spec).rig_for(EXTENT).unwrap();
        assert_eq!((rig.width, rig.height, rig.azimuth_deg), (420, 560, 30.0));
        assert_eq!(rig.view_cone_deg, Some(40.0));
        // A spacing replaces the cone; both at once is an error.
        let spaced = spec
            .overlaid(&RigSpec::parse("camera_spacing = 3.0").unwrap())
            .rig_for(EXTENT)
            .unwrap();
        assert_eq!((spaced.view_cone_deg, spaced.spacing), (None, 3.0));
        let both = RigSpec::parse("view_cone_deg = 30.0\ncamera_spacing = 3.0").unwrap();
        assert!(both.rig_for(EXTENT).unwrap_err().contains("not both"));
    }

    #[test]
    fn bad_rig_keys_are_named() {
        for (text, needle) in [
            ("views = [0, 4]", "1..128"),
            ("views = [12, 12]", "144 views"),
            ("views = [70000, 70000]", "4900000000 views"),
            ("display = \"nope\"", "unknown display"),
            ("parallax_limits = [10.0, -1.0]", "parallax limits"),
            ("view_cone_deg = 400.0", "view cone"),
            ("aspect = 0.0", "aspect"),
            ("focal_distance = -3.0", "convergence"),
        ] {
            let e = RigSpec::parse(text)
                .and_then(|s| s.rig_for(EXTENT))
                .unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
        assert!(RigSpec::parse("colour = 3").unwrap_err().contains("colour"));
    }
}
