//! Transfer functions as other tools keep them, and in the volume's own units.
//!
//! - ParaView colour-map JSON: `RGBPoints` (x r g b) and, when present, `Points` (x opacity
//!   midpoint sharpness); without `Points` the opacity ramps from 0 to 1 over the colours' span,
//!   as ParaView's default. Values are in data units.
//! - 3D Slicer volume property `.vp`: nine lines (interpolation, shade, diffuse, ambient,
//!   specular, specular power, scalar opacity, gradient opacity, colour), each function as a
//!   count of numbers then the numbers. Values are in data units (HU for CT).
//! - Inviwo `.itf`: XML `Point`s of `pos` (normalised) and `rgba`.
//! - Our text format, lines `VALUE R G B A`.
//!
//! Colour and opacity are separate functions in those tools; they are merged at the union of
//! their control points, which keeps both piecewise-linear functions exact.

use std::path::Path;

use super::tf::{ControlPoint, TransferFunction, PRESETS};
use crate::volume::Window;

/// The units of transfer-function values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TfUnits {
    /// [0, 1] over the window.
    Normalised,
    /// The volume's own values after the file's scaling (HU for CT).
    Volume,
}

impl TfUnits {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "normalised" | "normalized" => Some(TfUnits::Normalised),
            "volume" | "hu" | "HU" => Some(TfUnits::Volume),
            _ => None,
        }
    }
}

/// A transfer function before its values are mapped onto a window.
#[derive(Debug, Clone, PartialEq)]
pub struct TfPoints {
    pub name: String,
    pub units: TfUnits,
    /// Values in `units`, not decreasing; straight RGBA in [0, 1].
    pub points: Vec<(f64, [f32; 4])>,
}

/// Slicer's CT and MR presets (3D Slicer's `presets.xml`, BSD-style licence), in HU for CT and
/// raw MR units. Gradient opacity is constant in these four and is left out.
const SLICER_PRESETS: &[(&str, &str, &str)] = &[
    (
        "slicer-ct-bone",
        "8 -3024 0 -16.4458 0 641.385 0.715686 3071 0.705882",
        "16 -3024 0 0 0 -16.4458 0.729412 0.254902 0.301961 641.385 0.905882 0.815686 0.552941 3071 1 1 1",
    ),
    (
        "slicer-ct-soft-tissue",
        "10 -2048 0 -167.01 0 -160 1 240 1 3661 1",
        "20 -2048 0 0 0 -167.01 0 0 0 -160 0.0556356 0.0556356 0.0556356 240 1 1 1 3661 1 1 1",
    ),
    (
        "slicer-ct-lung",
        "12 -1000 0 -600 0 -599 0.15 -400 0.15 -399 0 2952 0",
        "24 -1000 0.3 0.3 1 -600 0 0 1 -530 0.134704 0.781726 0.0724558 -460 0.929244 1 0.109473 -400 0.888889 0.254949 0.0240258 2952 1 0.3 0.3",
    ),
    (
        "slicer-mr-default",
        "12 0 0 20 0 40 0.15 120 0.3 220 0.375 1024 0.5",
        "24 0 0 0 0 20 0.168627 0 0 40 0.403922 0.145098 0.0784314 120 0.780392 0.607843 0.380392 220 0.847059 0.835294 0.788235 1024 1 1 1",
    ),
];

/// Names of the presets in volume units.
pub fn volume_presets() -> Vec<&'static str> {
    SLICER_PRESETS.iter().map(|p| p.0).collect()
}

/// A piecewise-linear function of control points (x, values), x not decreasing.
struct Piecewise<const N: usize>(Vec<(f64, [f64; N])>);

impl<const N: usize> Piecewise<N> {
    /// The value just below (`right = false`) or just above x.
    fn at(&self, x: f64, right: bool) -> [f64; N] {
        let p = &self.0;
        if x < p[0].0 || (x == p[0].0 && !right) {
            return p[0].1;
        }
        if right {
            if let Some(last_at) = p.iter().rposition(|q| q.0 == x) {
                return p[last_at].1;
            }
        } else if let Some(first_at) = p.iter().position(|q| q.0 == x) {
            return p[first_at].1;
        }
        for w in p.windows(2) {
            if x > w[0].0 && x < w[1].0 {
                let f = (x - w[0].0) / (w[1].0 - w[0].0);
                return std::array::from_fn(|c| w[0].1[c] + f * (w[1].1[c] - w[0].1[c]));
            }
        }
        p[p.len() - 1].1
    }
}

fn check_order<const N: usize>(
    name: &str,
    what: &str,
    p: &[(f64, [f64; N])],
) -> Result<(), String> {
    if p.is_empty() {
        return Err(format!("{name}: no control points ({what})"));
    }
    for (i, q) in p.iter().enumerate() {
        if !q.0.is_finite()
            || q.1
                .iter()
                .any(|v| !v.is_finite() || !(0.0..=1.0).contains(v))
        {
            return Err(format!(
                "{name}: {what} point {} ({}, {:?}) is not finite or has a value outside [0, 1]",
                i + 1,
                q.0,
                q.1
            ));
        }
        if i > 0 && q.0 < p[i - 1].0 {
            return Err(format!(
                "{name}: {what} point {} is below the one before (values must not decrease)",
                i + 1
            ));
        }
    }
    Ok(())
}

/// Merges colour and opacity at the union of their points (both sides of a step kept).
fn merge(
    name: &str,
    units: TfUnits,
    colour: Vec<(f64, [f64; 3])>,
    opacity: Vec<(f64, [f64; 1])>,
) -> Result<TfPoints, String> {
    check_order(name, "colour", &colour)?;
    check_order(name, "opacity", &opacity)?;
    let (colour, opacity) = (Piecewise(colour), Piecewise(opacity));
    let mut xs: Vec<f64> = colour
        .0
        .iter()
        .map(|p| p.0)
        .chain(opacity.0.iter().map(|p| p.0))
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let mut points = Vec::with_capacity(xs.len() * 2);
    let rgba = |x: f64, right: bool| {
        let c = colour.at(x, right);
        let a = opacity.at(x, right);
        [c[0] as f32, c[1] as f32, c[2] as f32, a[0] as f32]
    };
    for x in xs {
        let (l, r) = (rgba(x, false), rgba(x, true));
        points.push((x, l));
        if r != l {
            points.push((x, r));
        }
    }
    Ok(TfPoints {
        name: name.to_string(),
        units,
        points,
    })
}

/// A Slicer function string: a count, then that many numbers in groups of `group`.
fn slicer_function(name: &str, what: &str, s: &str, group: usize) -> Result<Vec<Vec<f64>>, String> {
    let nums: Vec<f64> = s
        .split_whitespace()
        .map(str::parse::<f64>)
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{name}: the {what} line holds something that is not a number"))?;
    let Some((&count, rest)) = nums.split_first() else {
        return Err(format!("{name}: the {what} line is empty"));
    };
    if count < 0.0
        || count.fract() != 0.0
        || count as usize != rest.len()
        || rest.len() % group != 0
        || rest.is_empty()
    {
        return Err(format!(
            "{name}: the {what} line announces {count} numbers and holds {} (groups of {group} expected)",
            rest.len()
        ));
    }
    Ok(rest.chunks(group).map(<[f64]>::to_vec).collect())
}

fn from_slicer(name: &str, opacity: &str, colour: &str) -> Result<TfPoints, String> {
    let o = slicer_function(name, "scalar opacity", opacity, 2)?;
    let c = slicer_function(name, "colour", colour, 4)?;
    merge(
        name,
        TfUnits::Volume,
        c.iter().map(|g| (g[0], [g[1], g[2], g[3]])).collect(),
        o.iter().map(|g| (g[0], [g[1]])).collect(),
    )
}

fn slicer_vp(name: &str, text: &str) -> Result<TfPoints, String> {
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    if lines.len() < 9 {
        return Err(format!(
            "{name}: a Slicer volume property has 9 lines, this one {}",
            lines.len()
        ));
    }
    from_slicer(name, lines[6], lines[8])
}

fn paraview_json(name: &str, text: &str) -> Result<TfPoints, String> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| format!("{name}: not JSON: {e}"))?;
    let map = match &v {
        serde_json::Value::Array(a) => a
            .first()
            .ok_or_else(|| format!("{name}: an empty list of colour maps"))?,
        other => other,
    };
    let numbers = |key: &str| -> Result<Option<Vec<f64>>, String> {
        match map.get(key) {
            None => Ok(None),
            Some(serde_json::Value::Array(a)) => a
                .iter()
                .map(|x| {
                    x.as_f64()
                        .ok_or_else(|| format!("{name}: {key} holds {x}, not a number"))
                })
                .collect::<Result<Vec<_>, _>>()
                .map(Some),
            Some(other) => Err(format!("{name}: {key} is {other}, not a list of numbers")),
        }
    };
    let rgb = numbers("RGBPoints")?
        .ok_or_else(|| format!("{name}: no RGBPoints (not a ParaView colour map)"))?;
    if rgb.is_empty() || rgb.len() % 4 != 0 {
        return Err(format!(
            "{name}: RGBPoints holds {} numbers, a multiple of 4 expected",
            rgb.len()
        ));
    }
    let colour: Vec<(f64, [f64; 3])> = rgb.chunks(4).map(|g| (g[0], [g[1], g[2], g[3]])).collect();
    let opacity = match numbers("Points")? {
        Some(p) => {
            if p.is_empty() || p.len() % 4 != 0 {
                return Err(format!("{name}: Points holds {} numbers, a multiple of 4 expected (x, opacity, midpoint, sharpness)", p.len()));
            }
            let q: Vec<&[f64]> = p.chunks(4).collect();
            let mut out = vec![(q[0][0], [q[0][1]])];
            for w in q.windows(2) {
                let (a, b) = (w[0], w[1]);
                let (mid, sharp) = (a[2], a[3]);
                if !(0.0..=1.0).contains(&mid) || !(0.0..=1.0).contains(&sharp) {
                    return Err(format!(
                        "{name}: midpoint {mid} and sharpness {sharp} must lie in [0, 1]"
                    ));
                }
                // The midpoint is where the segment reaches half way; full sharpness makes it a
                // step there. Sharpness in between is read as 0 (linear halves).
                if sharp >= 0.99 {
                    let x = a[0] + mid * (b[0] - a[0]);
                    out.push((x, [a[1]]));
                    out.push((x, [b[1]]));
                } else if (mid - 0.5).abs() > 1e-9 {
                    out.push((a[0] + mid * (b[0] - a[0]), [0.5 * (a[1] + b[1])]));
                }
                out.push((b[0], [b[1]]));
            }
            out
        }
        None => {
            let (lo, hi) = (colour[0].0, colour[colour.len() - 1].0);
            vec![(lo, [0.0]), (hi, [1.0])]
        }
    };
    let label = map
        .get("Name")
        .and_then(|n| n.as_str())
        .map_or(name.to_string(), |n| format!("{name} ({n})"));
    merge(&label, TfUnits::Volume, colour, opacity)
}

fn inviwo_itf(name: &str, text: &str) -> Result<TfPoints, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| format!("{name}: not XML: {e}"))?;
    let attr = |n: roxmltree::Node, key: &str| -> Result<f64, String> {
        n.attribute(key)
            .ok_or_else(|| format!("{name}: a {} element has no {key}", n.tag_name().name()))?
            .trim()
            .parse::<f64>()
            .map_err(|_| format!("{name}: {key} of {} is not a number", n.tag_name().name()))
    };
    let mut points = Vec::new();
    for p in doc.descendants().filter(|n| n.has_tag_name("Point")) {
        let child = |tag: &str| {
            p.children()
                .find(|c| c.has_tag_name(tag))
                .ok_or_else(|| format!("{name}: a Point has no {tag}"))
        };
        let pos = attr(child("pos")?, "content")?;
        let c = child("rgba")?;
        let rgba = [attr(c, "x")?, attr(c, "y")?, attr(c, "z")?, attr(c, "w")?];
        points.push((pos, rgba));
    }
    if points.is_empty() {
        return Err(format!(
            "{name}: no Point elements (not an Inviwo transfer function)"
        ));
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    merge(
        name,
        TfUnits::Normalised,
        points
            .iter()
            .map(|p| (p.0, [p.1[0], p.1[1], p.1[2]]))
            .collect(),
        points.iter().map(|p| (p.0, [p.1[3]])).collect(),
    )
}

fn text_points(name: &str, text: &str, units: TfUnits) -> Result<TfPoints, String> {
    let mut points = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let nums: Result<Vec<f64>, _> = line.split_whitespace().map(str::parse::<f64>).collect();
        match nums {
            Ok(v) if v.len() == 5 => points.push((v[0], [v[1], v[2], v[3], v[4]])),
            _ => {
                return Err(format!(
                    "{name}: line {}: expected VALUE R G B A (five numbers)",
                    n + 1
                ))
            }
        }
    }
    TfPoints::new(name, units, &points)
}

impl TfPoints {
    /// From (value, rgba) pairs, checked.
    pub fn new(name: &str, units: TfUnits, points: &[(f64, [f64; 4])]) -> Result<Self, String> {
        merge(
            name,
            units,
            points
                .iter()
                .map(|p| (p.0, [p.1[0], p.1[1], p.1[2]]))
                .collect(),
            points.iter().map(|p| (p.0, [p.1[3]])).collect(),
        )
    }

    /// A preset (normalised or in volume units) or a file: ParaView `.json`, Slicer `.vp`,
    /// Inviwo `.itf`, else lines `VALUE R G B A` in `text_units`.
    pub fn open(spec: &str, text_units: TfUnits) -> Result<Self, String> {
        if let Some(tf) = TransferFunction::preset(spec) {
            return Ok(TfPoints {
                name: tf.name,
                units: TfUnits::Normalised,
                points: tf
                    .points
                    .iter()
                    .map(|p| (f64::from(p.value), p.rgba))
                    .collect(),
            });
        }
        if let Some((_, o, c)) = SLICER_PRESETS.iter().find(|p| p.0 == spec) {
            return from_slicer(spec, o, c);
        }
        let path = Path::new(spec);
        if !path.is_file() {
            return Err(format!(
                "transfer function {spec:?}: neither a preset ({}, {}) nor a file",
                PRESETS.join(", "),
                volume_presets().join(", ")
            ));
        }
        let len = std::fs::metadata(path)
            .map_err(|e| format!("{spec}: {e}"))?
            .len();
        if len > 16 << 20 {
            return Err(format!(
                "{spec}: {len} bytes is too large for a transfer function"
            ));
        }
        let text = std::fs::read_to_string(path).map_err(|e| format!("{spec}: {e}"))?;
        let lower = spec.to_ascii_lowercase();
        if lower.ends_with(".json") {
            paraview_json(spec, &text)
        } else if lower.ends_with(".vp") {
            slicer_vp(spec, &text)
        } else if lower.ends_with(".itf") {
            inviwo_itf(spec, &text)
        } else {
            text_points(spec, &text, text_units)
        }
    }

    /// The same function declared in other units (the values are not changed).
    pub fn with_units(mut self, units: TfUnits) -> Self {
        self.units = units;
        self
    }

    /// The normalised transfer function over `window`, and the window to load the volume with.
    /// Volume units map through an explicit window; without one, the window becomes the
    /// function's own span (values beyond it take the end colours either way). Points outside
    /// the window are cut at its ends.
    pub fn resolve(&self, window: Window) -> Result<(TransferFunction, Window), String> {
        if self.units == TfUnits::Normalised {
            let points = self
                .points
                .iter()
                .map(|p| ControlPoint {
                    value: p.0 as f32,
                    rgba: p.1,
                })
                .collect();
            return Ok((TransferFunction::new(&self.name, points)?, window));
        }
        let (lo, hi) = match (self.units, window) {
            (TfUnits::Normalised, _) => unreachable!("handled above"),
            (TfUnits::Volume, Window::Explicit(lo, hi)) => (lo, hi),
            (TfUnits::Volume, Window::Range) => {
                let (lo, hi) = (self.points[0].0, self.points[self.points.len() - 1].0);
                if hi <= lo {
                    return Err(format!(
                        "{}: all points at {lo}: a function in volume units needs a span, or a window",
                        self.name
                    ));
                }
                (lo, hi)
            }
            (TfUnits::Volume, Window::Fraction(..)) => {
                return Err(format!(
                "{}: a transfer function in volume units needs a window in volume units (or none)",
                self.name
            ))
            }
        };
        let out_window = Window::Explicit(lo, hi);
        let f = Piecewise(
            self.points
                .iter()
                .map(|p| (p.0, p.1.map(f64::from)))
                .collect::<Vec<_>>(),
        );
        let span = hi - lo;
        let norm = |x: f64| (((x - lo) / span).clamp(0.0, 1.0)) as f32;
        let cp = |value: f32, rgba: [f64; 4]| ControlPoint {
            value,
            rgba: rgba.map(|c| c as f32),
        };
        let mut points = vec![cp(0.0, f.at(lo, true))];
        for p in &self.points {
            if p.0 > lo && p.0 < hi {
                points.push(ControlPoint {
                    value: norm(p.0),
                    rgba: p.1,
                });
            }
        }
        points.push(cp(1.0, f.at(hi, false)));
        let name = format!("{} over [{lo}, {hi}]", self.name);
        Ok((TransferFunction::new(&name, points)?, out_window))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_in_one_function_survive_the_merge() {
        let t = merge(
            "t",
            TfUnits::Volume,
            vec![(0.0, [0.0, 0.0, 0.0]), (10.0, [1.0, 1.0, 1.0])],
            vec![(0.0, [0.0]), (5.0, [0.0]), (5.0, [0.8]), (10.0, [0.8])],
        )
        .unwrap();
        let xs: Vec<f64> = t.points.iter().map(|p| p.0).collect();
        assert_eq!(xs, [0.0, 5.0, 5.0, 10.0]);
        assert_eq!(t.points[1].1, [0.5, 0.5, 0.5, 0.0]);
        assert_eq!(t.points[2].1, [0.5, 0.5, 0.5, 0.8]);
    }

    #[test]
    fn volume_units_map_through_the_window_and_cut_at_its_ends() {
        let t = from_slicer("bone", "4 -1000 0 1000 1", "8 -1000 0 0 0 1000 1 1 1").unwrap();
        let (tf, w) = t.resolve(Window::Explicit(0.0, 500.0)).unwrap();
        assert_eq!(w, Window::Explicit(0.0, 500.0));
        assert_eq!(tf.points.len(), 2);
        assert_eq!(tf.points[0].value, 0.0);
        assert_eq!(tf.points[0].rgba, [0.5; 4]);
        assert_eq!(tf.points[1].rgba, [0.75; 4]);
        // No window: the function's span becomes it.
        let (tf, w) = t.resolve(Window::Range).unwrap();
        assert_eq!(w, Window::Explicit(-1000.0, 1000.0));
        assert_eq!(tf.eval(0.5), [0.5; 4]);
    }

    #[test]
    fn the_slicer_presets_parse() {
        for name in volume_presets() {
            let t = TfPoints::open(name, TfUnits::Normalised).unwrap();
            assert_eq!(t.units, TfUnits::Volume);
            t.resolve(Window::Range).unwrap();
        }
        let lung = TfPoints::open("slicer-ct-lung", TfUnits::Normalised).unwrap();
        let (tf, _) = lung.resolve(Window::Explicit(-1000.0, 2952.0)).unwrap();
        // -500 HU lies on the lung plateau of opacity 0.15.
        let v = ((-500.0 + 1000.0) / 3952.0) as f32;
        assert!((tf.eval(v)[3] - 0.15).abs() < 1e-6, "{:?}", tf.eval(v));
    }

    #[test]
    fn paraview_midpoints_and_steps() {
        let j = r#"[{"Name": "m", "RGBPoints": [0, 0, 0, 0, 100, 1, 1, 1],
                    "Points": [0, 0, 0.25, 0, 100, 1, 0.5, 0]}]"#;
        let t = paraview_json("p.json", j).unwrap();
        let (tf, _) = t.resolve(Window::Explicit(0.0, 100.0)).unwrap();
        assert!((tf.eval(0.25)[3] - 0.5).abs() < 1e-6);
        let j = r#"{"RGBPoints": [0, 0, 0, 0, 100, 1, 1, 1], "Points": [0, 0, 0.5, 1, 100, 1, 0.5, 0]}"#;
        let (tf, _) = paraview_json("p.json", j)
            .unwrap()
            .resolve(Window::Range)
            .unwrap();
        assert_eq!(tf.eval(0.49)[3], 0.0);
        assert_eq!(tf.eval(0.51)[3], 1.0);
        assert!(paraview_json("p.json", r#"{"RGBPoints": [0, 1, 2]}"#).is_err());
        assert!(paraview_json("p.json", r#"{"Name": "x"}"#).is_err());
    }

    #[test]
    fn inviwo_points() {
        let x = r#"<?xml version="1.0" ?>
<InviwoWorkspace version="2">
  <maskMin content="0" /><maskMax content="1" /><type content="0" />
  <Points>
    <Point><pos content="0.5" /><rgba x="1" y="0.5" z="0" w="0.25" /></Point>
    <Point><pos content="0.1" /><rgba x="0" y="0" z="0" w="0" /></Point>
  </Points>
</InviwoWorkspace>"#;
        let t = inviwo_itf("a.itf", x).unwrap();
        assert_eq!(t.units, TfUnits::Normalised);
        assert_eq!(t.points[0].0, 0.1);
        assert_eq!(t.points[1].1, [1.0, 0.5, 0.0, 0.25]);
        assert!(inviwo_itf("a.itf", "<a><Point><pos content='x'/></Point></a>").is_err());
    }
}
