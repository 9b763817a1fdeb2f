//! The rig and quilt options `render` and `synth` share; given with a scene they override its
//! `[rig]` keys.

use clap::Args;

use crate::lightfield::Quilt;
use crate::render::{Rig, RigSpec, Size};

#[derive(Args, Debug, Clone, Default)]
pub struct RigArgs {
    /// A display preset (looking-glass-portrait, looking-glass-go, looking-glass-16,
    /// looking-glass-32, looking-glass-16-gen2, looking-glass-32-gen2, looking-glass-65): its
    /// row of views, view cone, view size and quilt layout; the options below override it.
    #[arg(long)]
    display: Option<String>,
    /// Camera rows x columns: 6x6 (the default), 1x48 for a horizontal-parallax row.
    #[arg(long, value_parser = parse_pair)]
    rig: Option<[u32; 2]>,
    /// View size in pixels: N (square) or WIDTHxHEIGHT [default: 256].
    #[arg(long, value_parser = parse_size)]
    size: Option<Size>,
    /// Vertical field of view, degrees [default: 30].
    #[arg(long, allow_negative_numbers = true)]
    fov: Option<f32>,
    /// Rig distance from the volume centre, mm (default: frames the bounding sphere).
    #[arg(long, allow_negative_numbers = true)]
    distance: Option<f32>,
    /// Distance between neighbouring cameras, mm (default: 2% of the volume diagonal).
    #[arg(long, allow_negative_numbers = true)]
    camera_spacing: Option<f32>,
    /// Degrees the views spread over, seen from the focal plane's centre (instead of a spacing).
    #[arg(long, allow_negative_numbers = true)]
    view_cone: Option<f32>,
    /// Viewing direction about the volume's z axis, degrees [default: 0].
    #[arg(long, allow_negative_numbers = true)]
    azimuth: Option<f32>,
    /// Viewing direction above the x-y plane, degrees [default: 0].
    #[arg(long, allow_negative_numbers = true)]
    elevation: Option<f32>,
    /// Distance of the focal (convergence) plane, mm: the frusta are sheared towards it
    /// (default: parallel, or the volume centre with a view cone or parallax limits).
    #[arg(long, alias = "focal-distance", allow_negative_numbers = true)]
    convergence: Option<f32>,
    /// mm kept in front of and behind the focal plane: NEAR,FAR.
    #[arg(long, value_parser = parse_limits, allow_negative_numbers = true)]
    parallax_limits: Option<[f32; 2]>,
    /// Width / height of a view's field (default: of its pixels).
    #[arg(long, allow_negative_numbers = true)]
    aspect: Option<f32>,
    /// Also write the views as a quilt, NAME_qs{C}x{R}a{ASPECT}.png.
    #[arg(long)]
    quilt: bool,
    /// The quilt's columns x rows (default: the display's, a grid's own, or a row's nearest to
    /// square).
    #[arg(long, value_parser = parse_pair)]
    quilt_layout: Option<[u32; 2]>,
}

/// Two values of `s` split at the first of `separators`; `what` names them in the error.
fn parse_two<T: std::str::FromStr>(
    s: &str,
    separators: &[char],
    what: &str,
) -> Result<[T; 2], String> {
    let bad = || format!("{s:?} is not {what}");
    let (a, b) = s.split_once(separators).ok_or_else(bad)?;
    Ok([
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ])
}

/// `AxB` as two whole numbers.
fn parse_pair(s: &str) -> Result<[u32; 2], String> {
    parse_two(s, &['x', 'X'], "two whole numbers AxB (as 1x48)")
}

fn parse_size(s: &str) -> Result<Size, String> {
    if s.contains(['x', 'X']) {
        return parse_pair(s).map(Size::Sized);
    }
    s.trim()
        .parse()
        .map(Size::Square)
        .map_err(|_| format!("{s:?} is not a size N or WIDTHxHEIGHT"))
}

fn parse_limits(s: &str) -> Result<[f32; 2], String> {
    parse_two(s, &[','], "two distances NEAR,FAR in mm")
}

impl RigArgs {
    /// The keys these options give.
    pub fn spec(&self) -> RigSpec {
        RigSpec {
            display: self.display.clone(),
            size: self.size,
            views: self.rig,
            fov_deg: self.fov,
            distance: self.distance,
            camera_spacing: self.camera_spacing,
            azimuth_deg: self.azimuth,
            elevation_deg: self.elevation,
            convergence: self.convergence,
            view_cone_deg: self.view_cone,
            aspect: self.aspect,
            parallax_limits: self.parallax_limits,
            quilt: self.quilt_layout,
        }
    }

    /// The quilt to write, when `--quilt` asks for one.
    pub fn quilt(&self, spec: &RigSpec, rig: &Rig) -> Result<Option<Quilt>, String> {
        self.quilt.then(|| spec.quilt(rig)).transpose()
    }
}
