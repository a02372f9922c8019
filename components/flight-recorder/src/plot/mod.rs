//! Figures as PNG and SVG, drawn with plotters and the embedded DejaVu Sans font (no
//! system font or library is looked up).
//!
//! Generic building blocks, reused by `updraft campaign` for its tables:
//! - [`line_plot`]: series of `(x, y)` points, optional ±error bars (mean ± std of a
//!   campaign cell), one chart;
//! - [`stacked_plot`]: several panels sharing the x axis (time series);
//! - [`map_plot`]: a north-up, equal-aspect map in metres.
//!
//! [`flight`] builds the flight log's own figures (the paper's Fig. 6 and Fig. 7) from a
//! [`crate::FlightLog`]. Every function writes `<stem>.png` and `<stem>.svg` and returns
//! both paths. Non-finite points are skipped (a line is broken there), never drawn.

pub mod flight;

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

/// The embedded font (DejaVu Sans, Bitstream Vera license: `assets/DejaVuSans-LICENSE.txt`).
static FONT_TTF: &[u8] = include_bytes!("../../../../assets/DejaVuSans.ttf");
/// The family name every figure uses.
pub const FONT: &str = "sans-serif";

/// Registers the embedded font under [`FONT`] (once per process).
pub fn init_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The bytes are a valid TTF (checked by a test), so this cannot fail.
            if plotters::style::register_font(FONT, style, FONT_TTF).is_err() {
                eprintln!("warning: the embedded plot font could not be loaded");
            }
        }
    });
}

/// Why a figure could not be written.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotError(pub String);

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot draw the figure: {}", self.0)
    }
}

impl std::error::Error for PlotError {}

fn err<E: fmt::Display>(e: E) -> PlotError {
    PlotError(e.to_string())
}

/// A colour-blind-friendly palette (Okabe–Ito, then greys).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermilion
    RGBColor(0, 158, 115),   // green
    RGBColor(204, 121, 167), // purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(0, 0, 0),       // black
    RGBColor(128, 128, 128), // grey
];
/// Colour of the truth in every figure.
pub const TRUTH: RGBColor = RGBColor(200, 30, 30);
/// Colour of the estimate in every figure.
pub const ESTIMATE: RGBColor = RGBColor(0, 114, 178);
/// Colour of raw measurements.
pub const MEASURED: RGBColor = RGBColor(150, 150, 150);

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    Line,
    Dashed,
    Dots,
    LineAndDots,
}

/// One labelled series.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// Half-height of an error bar per point (same length as `points`), if any.
    pub y_err: Option<Vec<f64>>,
    pub color: RGBColor,
    pub mark: Mark,
    /// Stroke width (lines) or radius (dots), px.
    pub width: u32,
}

impl Series {
    /// A solid line.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            name: name.into(),
            points,
            y_err: None,
            color,
            mark: Mark::Line,
            width: 2,
        }
    }

    pub fn with_mark(mut self, mark: Mark) -> Self {
        self.mark = mark;
        self
    }

    pub fn with_width(mut self, width: u32) -> Self {
        self.width = width;
        self
    }

    pub fn with_errors(mut self, y_err: Vec<f64>) -> Self {
        self.y_err = Some(y_err);
        self
    }
}

/// A single chart.
#[derive(Debug, Clone)]
pub struct LinePlot {
    pub title: String,
    /// Axis labels, with units: "particles", "localization error (m)".
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Fixed y range; computed from the data (and error bars) when `None`.
    pub y_range: Option<(f64, f64)>,
    /// Pixel size of the PNG (the SVG has the same size).
    pub size_px: (u32, u32),
}

impl LinePlot {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            y_range: None,
            size_px: (1200, 800),
        }
    }
}

/// One panel of a [`stacked_plot`].
#[derive(Debug, Clone)]
pub struct Panel {
    pub y_label: String,
    pub series: Vec<Series>,
    pub y_range: Option<(f64, f64)>,
    /// A note drawn in the panel's top-left corner (e.g. a statistic or "no truth").
    pub note: Option<String>,
}

impl Panel {
    pub fn new(y_label: impl Into<String>, series: Vec<Series>) -> Self {
        Self {
            y_label: y_label.into(),
            series,
            y_range: None,
            note: None,
        }
    }
}

/// A vertical marker line across every panel (e.g. the steady-state window start).
#[derive(Debug, Clone)]
pub struct VMarker {
    pub x: f64,
    pub label: String,
}

/// A north-up map in metres (x axis east, y axis north, equal scale).
#[derive(Debug, Clone, Default)]
pub struct MapPlot {
    pub title: String,
    /// Lines and dots; points are `(east_m, north_m)`.
    pub series: Vec<Series>,
    /// Circles `(east_m, north_m, radius_m, label, colour)`, drawn dashed.
    pub circles: Vec<(f64, f64, f64, String, RGBColor)>,
    /// The region to show `(east0, east1, north0, north1)`, m; everything when `None`.
    /// Points outside it are clipped.
    pub focus: Option<(f64, f64, f64, f64)>,
    pub size_px: (u32, u32),
}

/// Writes `plot` as `<stem>.png` and `<stem>.svg`.
pub fn line_plot(stem: &Path, plot: &LinePlot) -> Result<Vec<PathBuf>, PlotError> {
    save(stem, plot.size_px, |area| draw_line_plot(area, plot))
}

/// Writes panels stacked over one shared x axis as `<stem>.png` and `<stem>.svg`.
pub fn stacked_plot(
    stem: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    markers: &[VMarker],
    width_px: u32,
) -> Result<Vec<PathBuf>, PlotError> {
    let height = 120 + 300 * panels.len().max(1) as u32;
    let fig = Stacked {
        title,
        x_label,
        panels,
        markers,
    };
    save(stem, (width_px, height), |area| fig.draw(area))
}

/// Writes `map` as `<stem>.png` and `<stem>.svg`.
pub fn map_plot(stem: &Path, map: &MapPlot) -> Result<Vec<PathBuf>, PlotError> {
    let size = if map.size_px.0 == 0 {
        (1300, 1200)
    } else {
        map.size_px
    };
    save(stem, size, |area| draw_map(area, map))
}

/// Draws one figure into both backends. `draw` is called twice, once per backend; a
/// closure cannot be generic, so the backend is erased behind [`AnyArea`].
fn save(
    stem: &Path,
    size: (u32, u32),
    draw: impl Fn(AnyArea<'_, '_>) -> Result<(), PlotError>,
) -> Result<Vec<PathBuf>, PlotError> {
    init_fonts();
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| PlotError(format!("{}: {e}", dir.display())))?;
    }
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(AnyArea::Bitmap(&root))?;
        root.present()
            .map_err(|e| PlotError(format!("{}: {e}", png.display())))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(AnyArea::Svg(&root))?;
        root.present()
            .map_err(|e| PlotError(format!("{}: {e}", svg.display())))?;
    }
    Ok(vec![png, svg])
}

/// A drawing area of either backend.
pub enum AnyArea<'r, 'b> {
    Bitmap(&'r DrawingArea<BitMapBackend<'b>, Shift>),
    Svg(&'r DrawingArea<SVGBackend<'b>, Shift>),
}

/// Calls `$body` with the concrete area bound to `$a`, and `$split` telling whether
/// thick lines must be drawn as separate segments: plotters' bitmap backend joins thick
/// polyline segments with unbounded miters, which draws long spikes at the sharp turns
/// of a noisy track; SVG viewers join lines properly.
macro_rules! on_any {
    ($area:expr, $a:ident, $split:ident => $body:expr) => {
        match $area {
            AnyArea::Bitmap($a) => {
                let $split = true;
                $body
            }
            AnyArea::Svg($a) => {
                let $split = false;
                $body
            }
        }
    };
}

fn draw_line_plot(area: AnyArea<'_, '_>, plot: &LinePlot) -> Result<(), PlotError> {
    on_any!(area, a, split => line_chart(a, plot, split))
}

fn draw_map(area: AnyArea<'_, '_>, map: &MapPlot) -> Result<(), PlotError> {
    on_any!(area, a, split => map_chart(a, map, split))
}

struct Stacked<'a> {
    title: &'a str,
    x_label: &'a str,
    panels: &'a [Panel],
    markers: &'a [VMarker],
}

impl Stacked<'_> {
    fn draw(&self, area: AnyArea<'_, '_>) -> Result<(), PlotError> {
        on_any!(area, a, split => stacked_chart(a, self, split))
    }
}

fn title_style(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().style(FontStyle::Bold).into()
}

fn text_style(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().into()
}

/// Finite runs of points (a non-finite point breaks the line), decimated to at most
/// `max` points in total so that SVG files stay small.
fn finite_runs(points: &[(f64, f64)], max: usize) -> Vec<Vec<(f64, f64)>> {
    let stride = points.len().div_ceil(max.max(1)).max(1);
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (i, &(x, y)) in points.iter().enumerate() {
        if !(x.is_finite() && y.is_finite()) {
            if !cur.is_empty() {
                runs.push(std::mem::take(&mut cur));
            }
            continue;
        }
        // Keep the last point of the series so a decimated line ends where the data does.
        if i % stride == 0 || i + 1 == points.len() {
            cur.push((x, y));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// A padded range over the finite values; a sensible range for empty or flat data.
pub fn padded_range(values: impl Iterator<Item = f64>, pad_frac: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        return (lo - d, hi + d);
    }
    let p = (hi - lo) * pad_frac;
    (lo - p, hi + p)
}

fn x_range(series: &[Series]) -> (f64, f64) {
    padded_range(
        series.iter().flat_map(|s| s.points.iter().map(|p| p.0)),
        0.02,
    )
}

fn y_range(series: &[Series]) -> (f64, f64) {
    padded_range(
        series.iter().flat_map(|s| {
            s.points.iter().enumerate().flat_map(move |(i, p)| {
                let e = s
                    .y_err
                    .as_ref()
                    .and_then(|e| e.get(i))
                    .copied()
                    .filter(|e| e.is_finite())
                    .unwrap_or(0.0)
                    .abs();
                [p.1 - e, p.1 + e]
            })
        }),
        0.06,
    )
}

/// Formats a tick value compactly (no 17-digit floats on axes).
fn tick_label(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 || !v.is_finite() {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = if a >= 100.0 {
        0
    } else if a >= 10.0 {
        1
    } else if a >= 1.0 {
        2
    } else {
        3
    };
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws the series (and their legend entries) on a chart.
fn draw_series<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    series: &[Series],
    split: bool,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    for s in series {
        let color = s.color;
        let width = s.width.max(1);
        let runs = finite_runs(&s.points, 5000);
        let mut labelled = false;
        // One legend entry per series, attached to whichever element is drawn first.
        macro_rules! legend {
            ($anno:expr) => {
                if !labelled && !s.name.is_empty() {
                    labelled = true;
                    let anno = $anno.label(s.name.clone());
                    match s.mark {
                        Mark::Dots => {
                            anno.legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
                        }
                        Mark::Dashed => {
                            anno.legend(move |(x, y)| {
                                DashedPathElement::new(
                                    vec![(x, y), (x + 22, y)],
                                    6,
                                    4,
                                    color.stroke_width(2),
                                )
                            });
                        }
                        _ => {
                            anno.legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(3))
                            });
                        }
                    }
                }
            };
        }
        for run in &runs {
            match s.mark {
                Mark::Line | Mark::LineAndDots if split && width > 1 && run.len() > 1 => {
                    let a =
                        chart
                            .draw_series(run.windows(2).map(|w| {
                                PathElement::new(vec![w[0], w[1]], color.stroke_width(width))
                            }))
                            .map_err(err)?;
                    legend!(a);
                }
                Mark::Line | Mark::LineAndDots => {
                    let a = chart
                        .draw_series(LineSeries::new(
                            run.iter().copied(),
                            color.stroke_width(width),
                        ))
                        .map_err(err)?;
                    legend!(a);
                }
                Mark::Dashed => {
                    let a = chart
                        .draw_series(DashedLineSeries::new(
                            run.iter().copied(),
                            8,
                            6,
                            color.stroke_width(width),
                        ))
                        .map_err(err)?;
                    legend!(a);
                }
                Mark::Dots => {}
            }
            if matches!(s.mark, Mark::Dots | Mark::LineAndDots) {
                let r = if s.mark == Mark::Dots {
                    width
                } else {
                    width + 2
                };
                let a = chart
                    .draw_series(
                        run.iter()
                            .map(|&p| Circle::new(p, r, color.mix(0.8).filled())),
                    )
                    .map_err(err)?;
                legend!(a);
            }
        }
        if let Some(errs) = &s.y_err {
            // Caps 1 % of the x range wide on each side.
            let xr = chart.x_range();
            let cap = (xr.end - xr.start).abs() * 0.006;
            let caps: Vec<_> = s
                .points
                .iter()
                .zip(errs)
                .filter(|((x, y), e)| x.is_finite() && y.is_finite() && e.is_finite())
                .flat_map(|(&(x, y), &e)| {
                    [y - e.abs(), y + e.abs()].map(|yy| {
                        PathElement::new(vec![(x - cap, yy), (x + cap, yy)], color.stroke_width(2))
                    })
                })
                .collect();
            chart.draw_series(caps).map_err(err)?;
            let bars: Vec<_> = s
                .points
                .iter()
                .zip(errs)
                .filter(|((x, y), e)| x.is_finite() && y.is_finite() && e.is_finite())
                .map(|(&(x, y), &e)| {
                    PathElement::new(
                        vec![(x, y - e.abs()), (x, y + e.abs())],
                        color.stroke_width(2),
                    )
                })
                .collect();
            chart.draw_series(bars).map_err(err)?;
        }
    }
    Ok(())
}

fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    font: u32,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(text_style(font))
        .margin(8)
        .draw()
        .map_err(err)
}

fn line_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    plot: &LinePlot,
    split: bool,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let (x0, x1) = x_range(&plot.series);
    let (y0, y1) = plot.y_range.unwrap_or_else(|| y_range(&plot.series));
    let mut chart = ChartBuilder::on(root)
        .caption(&plot.title, title_style(30))
        .margin(20)
        .x_label_area_size(70)
        .y_label_area_size(100)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(&plot.x_label)
        .y_desc(&plot.y_label)
        .axis_desc_style(text_style(22))
        .label_style(text_style(18))
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .light_line_style(BLACK.mix(0.05))
        .bold_line_style(BLACK.mix(0.15))
        .draw()
        .map_err(err)?;
    draw_series(&mut chart, &plot.series, split)?;
    if plot.series.iter().any(|s| !s.name.is_empty()) {
        draw_legend(&mut chart, 18)?;
    }
    Ok(())
}

fn stacked_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Stacked<'_>,
    split: bool,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let root = root.titled(fig.title, title_style(30)).map_err(err)?;
    let n = fig.panels.len().max(1);
    let areas = root.split_evenly((n, 1));
    let all: Vec<Series> = fig
        .panels
        .iter()
        .flat_map(|p| p.series.iter().cloned())
        .collect();
    let (x0, x1) = x_range(&all);
    for (i, (panel, area)) in fig.panels.iter().zip(areas.iter()).enumerate() {
        let last = i + 1 == n;
        let (y0, y1) = panel.y_range.unwrap_or_else(|| y_range(&panel.series));
        let mut chart = ChartBuilder::on(area)
            .margin_left(20)
            .margin_right(30)
            .margin_top(12)
            .margin_bottom(4)
            .x_label_area_size(if last { 65 } else { 30 })
            .y_label_area_size(110)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(&panel.y_label)
            .axis_desc_style(text_style(20))
            .label_style(text_style(16))
            .x_label_formatter(&tick_label)
            .y_label_formatter(&tick_label)
            .y_labels(6)
            .light_line_style(BLACK.mix(0.04))
            .bold_line_style(BLACK.mix(0.15));
        if last {
            mesh.x_desc(fig.x_label);
        }
        mesh.draw().map_err(err)?;
        for m in fig.markers {
            if m.x.is_finite() && m.x > x0 && m.x < x1 {
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(m.x, y0), (m.x, y1)],
                        6,
                        6,
                        BLACK.mix(0.5).stroke_width(1),
                    ))
                    .map_err(err)?;
                if i == 0 {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!(" {}", m.label),
                            (m.x, y1),
                            text_style(15).color(&BLACK.mix(0.7)),
                        )))
                        .map_err(err)?;
                }
            }
        }
        draw_series(&mut chart, &panel.series, split)?;
        if let Some(note) = &panel.note {
            let (px, py) = chart.plotting_area().get_pixel_range();
            area.draw_text(
                note,
                &text_style(16).color(&BLACK.mix(0.75)),
                (
                    px.start - area.get_base_pixel().0 + 10,
                    py.start - area.get_base_pixel().1 + 8,
                ),
            )
            .map_err(err)?;
        }
        if panel.series.iter().any(|s| !s.name.is_empty()) {
            draw_legend(&mut chart, 16)?;
        }
    }
    Ok(())
}

fn map_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    map: &MapPlot,
    split: bool,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let (caption_px, label_x_px, label_y_px, margin_px) = (50u32, 70u32, 100u32, 20u32);
    let e_vals = map
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .chain(map.circles.iter().flat_map(|c| [c.0 - c.2, c.0 + c.2]));
    let n_vals = map
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .chain(map.circles.iter().flat_map(|c| [c.1 - c.2, c.1 + c.2]));
    let ((mut e0, mut e1), (mut n0, mut n1)) = match map.focus {
        Some((a, b, c, d)) if a < b && c < d && [a, b, c, d].iter().all(|v| v.is_finite()) => {
            ((a, b), (c, d))
        }
        _ => (padded_range(e_vals, 0.05), padded_range(n_vals, 0.05)),
    };
    // Equal scale: widen the narrower axis to the plotting area's aspect ratio.
    let (w, h) = root.dim_in_pixel();
    let pw = w.saturating_sub(label_y_px + 2 * margin_px).max(1) as f64;
    let ph = h
        .saturating_sub(label_x_px + caption_px + 2 * margin_px)
        .max(1) as f64;
    let (de, dn) = (e1 - e0, n1 - n0);
    if de / pw > dn / ph {
        let want = de / pw * ph;
        let c = (n0 + n1) / 2.0;
        (n0, n1) = (c - want / 2.0, c + want / 2.0);
    } else {
        let want = dn / ph * pw;
        let c = (e0 + e1) / 2.0;
        (e0, e1) = (c - want / 2.0, c + want / 2.0);
    }
    let mut chart = ChartBuilder::on(root)
        .caption(&map.title, title_style(30))
        .margin(margin_px)
        .x_label_area_size(label_x_px)
        .y_label_area_size(label_y_px)
        .build_cartesian_2d(e0..e1, n0..n1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .axis_desc_style(text_style(22))
        .label_style(text_style(18))
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .light_line_style(BLACK.mix(0.04))
        .bold_line_style(BLACK.mix(0.12))
        .draw()
        .map_err(err)?;
    let inside = |p: &(f64, f64)| p.0 >= e0 && p.0 <= e1 && p.1 >= n0 && p.1 <= n1;
    let clipped: Vec<Series> = map
        .series
        .iter()
        .map(|s| match s.mark {
            // Dots outside are dropped; a line leaving the frame is broken there.
            Mark::Dots => Series {
                points: s.points.iter().copied().filter(inside).collect(),
                ..s.clone()
            },
            _ => Series {
                points: s
                    .points
                    .iter()
                    .map(|p| if inside(p) { *p } else { (f64::NAN, f64::NAN) })
                    .collect(),
                ..s.clone()
            },
        })
        .collect();
    draw_series(&mut chart, &clipped, split)?;
    for (ce, cn, r, label, color) in &map.circles {
        if !(ce.is_finite() && cn.is_finite() && r.is_finite() && *r > 0.0) {
            continue;
        }
        let pts: Vec<(f64, f64)> = (0..=180)
            .map(|k| {
                let a = k as f64 / 180.0 * std::f64::consts::TAU;
                (ce + r * a.sin(), cn + r * a.cos())
            })
            .collect();
        let color = *color;
        chart
            .draw_series(DashedLineSeries::new(pts, 10, 6, color.stroke_width(2)))
            .map_err(err)?
            .label(label.clone())
            .legend(move |(x, y)| {
                DashedPathElement::new(vec![(x, y), (x + 22, y)], 6, 4, color.stroke_width(2))
            });
    }
    draw_legend(&mut chart, 18)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_font_is_a_font() {
        assert!(FONT_TTF.len() > 100_000);
        // TrueType magic 0x00010000.
        assert_eq!(&FONT_TTF[..4], &[0, 1, 0, 0]);
        init_fonts();
        init_fonts();
    }

    #[test]
    fn non_finite_points_break_lines_and_decimation_keeps_ends() {
        let pts = vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0), (3.0, 4.0)];
        let runs = finite_runs(&pts, 100);
        assert_eq!(runs, vec![vec![(0.0, 1.0)], vec![(2.0, 3.0), (3.0, 4.0)]]);
        let many: Vec<(f64, f64)> = (0..10_001).map(|i| (i as f64, 0.0)).collect();
        let runs = finite_runs(&many, 1000);
        assert!(runs[0].len() <= 1001);
        assert_eq!(runs[0].last(), Some(&(10_000.0, 0.0)));
    }

    #[test]
    fn ranges_survive_empty_flat_and_nan_data() {
        assert_eq!(padded_range(std::iter::empty(), 0.1), (0.0, 1.0));
        assert_eq!(
            padded_range([f64::NAN, f64::INFINITY].into_iter(), 0.1),
            (0.0, 1.0)
        );
        let (a, b) = padded_range([5.0, 5.0].into_iter(), 0.1);
        assert!(a < 5.0 && b > 5.0);
        let (a, b) = padded_range([0.0, 10.0].into_iter(), 0.1);
        assert_eq!((a, b), (-1.0, 11.0));
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick_label(&0.0), "0");
        assert_eq!(tick_label(&150.0), "150");
        assert_eq!(tick_label(&12.5), "12.5");
        assert_eq!(tick_label(&0.25), "0.25");
        assert_eq!(tick_label(&-3.0), "-3");
        assert_eq!(tick_label(&1.0e6), "1.0e6");
    }
}
