//! PNG charts with plotters: training curves and the accuracy/time trade-off. Panels are
//! stacked vertically; each holds line or point series, each series in a colour and point
//! shape of its own, with the legend beside the chart. Text needs a TrueType font: the
//! system's DejaVu Sans (the Quick start installs fonts-dejavu-core) or `LFSN_FONT`.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;

/// Errors of chart drawing.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plot {path}: {message}")]
    Draw { path: String, message: String },
    #[error(
        "no font for chart text: install fonts-dejavu-core or set LFSN_FONT to a .ttf file ({0})"
    )]
    Font(String),
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    Line,
    Points,
    /// Points joined by a line (a front).
    LinePoints,
}

#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub mark: Mark,
    /// Drawn in black over the coloured series (a front, a baseline).
    pub emphasis: bool,
}

/// One panel.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Logarithmic x axis (times spanning decades).
    pub log_x: bool,
    pub series: Vec<Series>,
}

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// The font file the process's settings name (`LFSN_FONT`), tried before the system's.
static FONT_FILE: OnceLock<Option<std::path::PathBuf>> = OnceLock::new();

/// Names the font file the plots use (the edge that reads the settings calls it once, before
/// any plot; later calls change nothing).
pub fn use_font(file: Option<std::path::PathBuf>) {
    let _ = FONT_FILE.set(file);
}

/// Registers the font once per process.
fn font() -> Result<(), PlotError> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let candidates: Vec<String> = FONT_FILE
            .get()
            .cloned()
            .flatten()
            .map(|p| p.display().to_string())
            .into_iter()
            .chain(FONT_PATHS.iter().map(|s| s.to_string()))
            .collect();
        let path = candidates
            .iter()
            .find(|p| Path::new(p).is_file())
            .ok_or_else(|| format!("looked in {}", candidates.join(", ")))?;
        let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
        // plotters keeps fonts for the process's lifetime.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{path} is not a TrueType font"))
    })
    .clone()
    .map_err(PlotError::Font)
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Point shapes: with the colours, 32 series each keep a style of their own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Shape {
    Circle,
    Triangle,
    Square,
    Cross,
}

const SHAPES: [Shape; 4] = [Shape::Circle, Shape::Triangle, Shape::Square, Shape::Cross];

/// The colour and point shape of coloured series number `i` (emphasised ones are black).
fn style(i: usize, emphasis: bool) -> (RGBColor, Shape) {
    if emphasis {
        return (BLACK, Shape::Circle);
    }
    (
        COLORS[i % COLORS.len()],
        SHAPES[(i / COLORS.len()) % SHAPES.len()],
    )
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && (!log || *v > 0.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return if log { (1.0, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        (lo / 1.3, hi * 1.3)
    } else {
        let pad = ((hi - lo) * 0.08).max(1e-9 + lo.abs() * 0.01);
        (lo - pad, hi + pad)
    }
}

/// Draws `panels` stacked into a `width` x `height` PNG written atomically to `path`.
pub fn write_png(path: &Path, panels: &[Panel], width: u32, height: u32) -> Result<(), PlotError> {
    font()?;
    let fail = |m: String| PlotError::Draw {
        path: path.display().to_string(),
        message: m,
    };
    let mut rgb = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (panel, area) in panels.iter().zip(areas) {
            draw_panel(&area, panel).map_err(fail)?;
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        &rgb,
        width,
        height,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| fail(e.to_string()))?;
    crate::fsio::atomic_write(path, &png).map_err(|e| fail(e.to_string()))
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn draw_panel(area: &Area, p: &Panel) -> Result<(), String> {
    let all = || p.series.iter().flat_map(|s| s.points.iter());
    let (x0, x1) = range(all().map(|q| q.0), p.log_x);
    let (y0, y1) = range(all().map(|q| q.1), false);
    // The legend beside the chart, not over its points.
    let (w, _) = area.dim_in_pixel();
    let longest = p
        .series
        .iter()
        .map(|s| s.label.chars().count())
        .max()
        .unwrap_or(0);
    let legend_w = (longest as u32 * 7 + 44).min(w * 2 / 5);
    let (chart_area, legend_area) = area.split_horizontally(w - legend_w);
    let mut builder = ChartBuilder::on(&chart_area);
    builder
        .caption(&p.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60);
    if p.log_x {
        let mut chart = builder
            .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
            .map_err(|e| e.to_string())?;
        draw_series(&mut chart, p)?;
    } else {
        let mut chart = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        draw_series(&mut chart, p)?;
    }
    draw_legend(&legend_area, p)
}

/// One legend row per series: its line or point shape, then its label.
fn draw_legend(area: &Area, p: &Panel) -> Result<(), String> {
    let font = ("sans-serif", 13).into_font().color(&BLACK);
    // Rows close up where many series would run past the panel.
    let (_, h) = area.dim_in_pixel();
    let rows = p.series.len().max(1) as i32;
    let row = ((h as i32 - 50) / rows).clamp(12, 18);
    for (i, s) in p.series.iter().enumerate() {
        let (color, shape) = style(i, s.emphasis);
        let y = 44 + row * i as i32;
        let x = 6;
        if s.mark == Mark::Line {
            area.draw(&PathElement::new(
                vec![(x, y), (x + 16, y)],
                color.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?;
        } else {
            draw_marker(area, (x + 8, y), color, shape)?;
        }
        area.draw(&Text::new(s.label.clone(), (x + 24, y - 7), font.clone()))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// A marker of `shape` at pixel `at` of a drawing area.
fn draw_marker(area: &Area, at: (i32, i32), color: RGBColor, shape: Shape) -> Result<(), String> {
    let fill = color.filled();
    match shape {
        Shape::Circle => area.draw(&Circle::new(at, 4, fill)),
        Shape::Triangle => area.draw(&TriangleMarker::new(at, 5, fill)),
        Shape::Square => area.draw(&Rectangle::new(
            [(at.0 - 4, at.1 - 4), (at.0 + 4, at.1 + 4)],
            fill,
        )),
        Shape::Cross => area.draw(&Cross::new(at, 4, color.stroke_width(2))),
    }
    .map_err(|e| e.to_string())
}

fn draw_series<'a, X>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'a>,
        Cartesian2d<X, plotters::coord::types::RangedCoordf64>,
    >,
    p: &Panel,
) -> Result<(), String>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>
        + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    // Few x labels without decimals: a log axis otherwise labels every minor tick, and the
    // labels of 700, 800, 900, 1000 run into each other.
    chart
        .configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .x_labels(6)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in p.series.iter().enumerate() {
        let (color, shape) = style(i, s.emphasis);
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        if matches!(s.mark, Mark::Line | Mark::LinePoints) {
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|e| e.to_string())?;
        }
        if matches!(s.mark, Mark::Points | Mark::LinePoints) {
            let fill = color.filled();
            let drawn = match shape {
                Shape::Circle => chart.draw_series(pts.iter().map(|&q| Circle::new(q, 4, fill))),
                Shape::Triangle => {
                    chart.draw_series(pts.iter().map(|&q| TriangleMarker::new(q, 5, fill)))
                }
                Shape::Square => chart.draw_series(
                    pts.iter()
                        .map(|&q| EmptyElement::at(q) + Rectangle::new([(-4, -4), (4, 4)], fill)),
                ),
                Shape::Cross => {
                    chart.draw_series(pts.iter().map(|&q| Cross::new(q, 4, color.stroke_width(2))))
                }
            };
            drawn.map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The trade-off plot shows 20-30 methods: each keeps a colour and shape of its own, and
    /// emphasised series (fronts, baselines) are black.
    #[test]
    fn every_series_keeps_a_style_of_its_own() {
        let n = COLORS.len() * SHAPES.len();
        let styles: Vec<(RGBColor, Shape)> = (0..n).map(|i| style(i, false)).collect();
        for (i, a) in styles.iter().enumerate() {
            assert!(a.0 != BLACK, "series {i} is black");
            for (j, b) in styles.iter().enumerate().skip(i + 1) {
                assert!(a != b, "series {i} and {j} look alike");
            }
        }
        assert_eq!(style(3, true).0, BLACK);
    }

    /// A panel with more series than fit at full row height still draws (its legend closes
    /// up), with long labels and a log axis.
    #[test]
    fn many_series_with_long_labels_draw() {
        let series = (0..40)
            .map(|i| Series {
                label: format!("layers {i} refined 0.5 + bound 40dB 1/16, a long label"),
                points: vec![(1.0 + i as f64, i as f64), (2.0 + i as f64, 0.5 * i as f64)],
                mark: if i % 3 == 0 { Mark::Line } else { Mark::Points },
                emphasis: i == 39,
            })
            .collect();
        let panel = Panel {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            log_x: true,
            series,
        };
        let path = std::env::temp_dir().join(format!("lfsn-plot-{}.png", std::process::id()));
        write_png(&path, &[panel], 900, 450).unwrap();
        let png = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(&png[1..4], b"PNG");
    }
}
