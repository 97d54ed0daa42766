//! Charts as PNG pictures, with a title, axis labels, tick labels and a legend: one module for
//! every chart the project writes (loss curves, energy per iteration, benchmark errors).
//!
//! Drawn by `plotters` with DejaVu Sans compiled into the binary (the `dejavu` crate) and
//! rasterised by `ab_glyph`, so no system font or fontconfig is needed: CI machines have none.
//! Bad values never fail a chart: NaN/infinite points (and non-positive ones on a log axis)
//! are left out and the line is broken there; the legend says how many were left out.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::register_font;

use crate::error::{Error, Result};
use crate::io::export::Rgb;
use crate::render::{save_png, RgbImage};

// Okabe–Ito colours: distinguishable with the common colour-vision deficiencies.
/// Okabe–Ito black.
pub const BLACK: Rgb = [0, 0, 0];
/// Okabe–Ito orange.
pub const ORANGE: Rgb = [230, 159, 0];
/// Okabe–Ito sky blue.
pub const SKY_BLUE: Rgb = [86, 180, 233];
/// Okabe–Ito bluish green.
pub const GREEN: Rgb = [0, 158, 115];
/// Okabe–Ito yellow: pale on white, so the last of [`SERIES_COLORS`].
pub const YELLOW: Rgb = [240, 228, 66];
/// Okabe–Ito blue: the first of [`SERIES_COLORS`].
pub const BLUE: Rgb = [0, 114, 178];
/// Okabe–Ito vermillion.
pub const VERMILLION: Rgb = [213, 94, 0];
/// Okabe–Ito reddish purple.
pub const PURPLE: Rgb = [204, 121, 167];

/// Colours given in turn to series without their own (Okabe–Ito; pale yellow last, as it is
/// the hardest to see on white).
pub const SERIES_COLORS: [Rgb; 8] = [BLUE, VERMILLION, GREEN, PURPLE, ORANGE, SKY_BLUE, BLACK, YELLOW];

/// Default picture size in pixels.
pub const DEFAULT_SIZE: (u32, u32) = (800, 500);

const FONT: &str = "sans-serif";
const GRID: RGBColor = RGBColor(225, 225, 225);
const LIGHT_GRID: RGBColor = RGBColor(242, 242, 242);

/// Where the legend goes inside the plot area. `Auto` takes the corner that covers the fewest
/// data points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendPos {
    /// The corner whose legend box covers the fewest points and line samples.
    #[default]
    Auto,
    /// Top right corner of the plot area.
    UpperRight,
    /// Top left corner of the plot area.
    UpperLeft,
    /// Bottom right corner of the plot area.
    LowerRight,
    /// Bottom left corner of the plot area.
    LowerLeft,
    /// No legend.
    Hidden,
}

/// One line of a [`LineChart`]. An empty name keeps it out of the legend.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Legend text (with a note of any points left out); empty: not in the legend.
    pub name: String,
    /// `(x, y)` points, joined in the given order. NaN/infinite ones (and y ≤ 0 on a log axis)
    /// are left out and break the line; a point left alone is drawn as a dot.
    pub points: Vec<(f64, f64)>,
    /// `None`: the next unused colour of [`SERIES_COLORS`].
    pub color: Option<Rgb>,
    /// Dashed instead of solid line (lone points are dots either way).
    pub dashed: bool,
}

impl Series {
    /// A solid line in the next unused palette colour.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            points,
            ..Default::default()
        }
    }

    /// Sets the colour instead of taking the next one of the palette.
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }

    /// Draws the line dashed.
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// Lines over a shared x axis, linear or log10 y.
#[derive(Debug, Clone, PartialEq)]
pub struct LineChart {
    /// Bold text above the plot; empty: none.
    pub title: String,
    /// Text under the x axis; empty: none.
    pub x_label: String,
    /// Text beside the y axis; empty: none.
    pub y_label: String,
    /// Log10 y axis with ticks at decades (labelled with the values); y ≤ 0 is left out.
    pub log_y: bool,
    /// The lines, drawn in order (later ones on top).
    pub series: Vec<Series>,
    /// Where the legend goes; there is none when no series has a name.
    pub legend: LegendPos,
    /// Width and height in pixels.
    pub size: (u32, u32),
}

impl Default for LineChart {
    fn default() -> Self {
        LineChart {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            log_y: false,
            series: Vec::new(),
            legend: LegendPos::Auto,
            size: DEFAULT_SIZE,
        }
    }
}

/// One set of bars of a [`BarChart`]: `values[i]` (and `errors[i]`, a ± half-length such as a
/// standard deviation) belong to category `i`. Empty `errors`: no error bars.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BarSeries {
    /// Legend text; empty: not in the legend.
    pub name: String,
    /// Bar height per category (bars grow from 0); NaN/infinite values are not drawn.
    pub values: Vec<f64>,
    /// ± half-length per category, not negative; a NaN/infinite one draws no error bar.
    pub errors: Vec<f64>,
    /// `None`: the next unused colour of [`SERIES_COLORS`].
    pub color: Option<Rgb>,
}

impl BarSeries {
    /// Bars without error bars in the next unused palette colour.
    pub fn new(name: impl Into<String>, values: Vec<f64>) -> Self {
        BarSeries {
            name: name.into(),
            values,
            ..Default::default()
        }
    }

    /// Sets the error bars: one non-negative ± half-length per category.
    pub fn errors(mut self, errors: Vec<f64>) -> Self {
        self.errors = errors;
        self
    }

    /// Sets the colour instead of taking the next one of the palette.
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }
}

/// Grouped bars with optional error bars: one group per category, one bar per series
/// (e.g. mean error ± std per method and data set).
#[derive(Debug, Clone, PartialEq)]
pub struct BarChart {
    /// Bold text above the plot; empty: none.
    pub title: String,
    /// Text under the category names; empty: none.
    pub x_label: String,
    /// Text beside the y axis; empty: none.
    pub y_label: String,
    /// Group names along the x axis, in order; every series has one value per category.
    pub categories: Vec<String>,
    /// One bar per series in each group, left to right in this order.
    pub series: Vec<BarSeries>,
    /// Where the legend goes; there is none when no series has a name.
    pub legend: LegendPos,
    /// Width and height in pixels (200x150 ..= 16384x16384).
    pub size: (u32, u32),
}

impl Default for BarChart {
    fn default() -> Self {
        BarChart {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            categories: Vec::new(),
            series: Vec::new(),
            legend: LegendPos::Auto,
            size: DEFAULT_SIZE,
        }
    }
}

impl LineChart {
    /// An empty chart with this title: linear y, legend placed automatically, [`DEFAULT_SIZE`].
    pub fn new(title: impl Into<String>) -> Self {
        LineChart {
            title: title.into(),
            ..Default::default()
        }
    }

    /// Draws the chart and writes it as PNG; errors name the file.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let image = self.render().map_err(|e| e.in_file(path))?;
        save_png(&image, path)
    }

    /// Draws the chart into a picture.
    pub fn render(&self) -> Result<RgbImage> {
        let colors = assign_colors(self.series.iter().map(|s| s.color));
        let drawn: Vec<Drawn> = self.series.iter().map(|s| self.prepare(s)).collect();
        let all = || drawn.iter().flat_map(|d| d.runs.iter().flatten());
        let (x0, x1) = padded_range(all().map(|p| p.0), 0.02, (0.0, 1.0));
        check_span(x0, x1, "x")?;
        let (y0, y1, y_ticks, y_light) = if self.log_y {
            log_axis(all().map(|p| p.1))
        } else {
            let (y0, y1) = padded_range(all().map(|p| p.1), 0.05, (0.0, 1.0));
            check_span(y0, y1, "y")?;
            (y0, y1, linear_ticks(y0, y1, 8), Vec::new())
        };
        let x_axis = Axis::new(x0, x1, linear_ticks(x0, x1, 10), Vec::new());
        let y_axis = Axis::new(y0, y1, y_ticks, y_light);
        let log_y = self.log_y;
        let y_fmt = move |v: &f64| {
            if log_y {
                number(10f64.powf(*v))
            } else {
                number(*v)
            }
        };
        let x_fmt = |v: &f64| number(*v);
        let legend = resolve_legend(
            self.legend,
            drawn.iter().filter(|d| !d.name.is_empty()).count(),
            drawn.iter().flat_map(|d| d.runs.iter()),
            (x0, x1, y0, y1),
        );
        let nothing = all().next().is_none();

        draw(self.size, |root| {
            let mut chart = frame(root, &self.title)?.build_cartesian_2d(x_axis, y_axis)?;
            chart
                .configure_mesh()
                .x_desc(self.x_label.as_str())
                .y_desc(self.y_label.as_str())
                .axis_desc_style((FONT, 16))
                .label_style((FONT, 13))
                .bold_line_style(GRID)
                .light_line_style(LIGHT_GRID)
                .x_label_formatter(&x_fmt)
                .y_label_formatter(&y_fmt)
                .draw()?;
            for (d, &c) in drawn.iter().zip(&colors) {
                let style = rgb(c).stroke_width(2);
                for run in &d.runs {
                    if run.len() == 1 {
                        chart.draw_series(std::iter::once(Circle::new(run[0], 3, style.filled())))?;
                    } else if d.dashed {
                        chart.draw_series(DashedLineSeries::new(run.iter().copied(), 8, 5, style))?;
                    } else {
                        chart.draw_series(LineSeries::new(run.iter().copied(), style))?;
                    }
                }
                if !d.name.is_empty() {
                    let dashed = d.dashed;
                    chart
                        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                        .label(d.name.as_str())
                        .legend(move |(x, y)| {
                            let seg = |a: i32, b: i32| PathElement::new(vec![(a, 0), (b, 0)], style);
                            let e = EmptyElement::at((x, y));
                            if dashed {
                                e + seg(0, 8) + seg(12, 20)
                            } else {
                                e + seg(0, 8) + seg(8, 20)
                            }
                        });
                }
            }
            if nothing {
                note_no_data(&chart, (x0 + x1) / 2.0, (y0 + y1) / 2.0)?;
            }
            if let Some(pos) = legend {
                legend_box(&mut chart, pos)?;
            }
            Ok(())
        })
    }

    /// Finite (and on a log axis, positive) points split into runs at the left-out ones,
    /// y mapped to log10 on a log axis.
    fn prepare(&self, s: &Series) -> Drawn {
        let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        let (mut bad, mut nonpositive, mut zero) = (0, 0, 0);
        for &(x, y) in &s.points {
            let ok = x.is_finite() && y.is_finite();
            if ok && (!self.log_y || y > 0.0) {
                let y = if self.log_y { y.log10() } else { y };
                runs.last_mut().expect("never empty").push((x, y));
                continue;
            }
            if ok {
                nonpositive += 1;
                zero += usize::from(y == 0.0);
            } else {
                bad += 1;
            }
            if !runs.last().expect("never empty").is_empty() {
                runs.push(Vec::new());
            }
        }
        runs.retain(|r| !r.is_empty());
        let mut notes = Vec::new();
        if s.points.is_empty() {
            notes.push("no data".to_string());
        } else if runs.is_empty() && bad == 0 {
            notes.push(if zero == nonpositive { "all 0" } else { "all ≤ 0" }.to_string());
        } else {
            if nonpositive > 0 {
                notes.push(format!("{nonpositive} ≤ 0 left out"));
            }
            if bad > 0 {
                notes.push(format!("{bad} NaN/inf left out"));
            }
        }
        let name = if s.name.is_empty() || notes.is_empty() {
            s.name.clone()
        } else {
            format!("{} ({})", s.name, notes.join(", "))
        };
        Drawn {
            name,
            runs,
            dashed: s.dashed,
        }
    }
}

impl BarChart {
    /// An empty chart with this title: legend placed automatically, [`DEFAULT_SIZE`].
    pub fn new(title: impl Into<String>) -> Self {
        BarChart {
            title: title.into(),
            ..Default::default()
        }
    }

    /// Draws the chart and writes it as PNG; errors name the file.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let image = self.render().map_err(|e| e.in_file(path))?;
        save_png(&image, path)
    }

    /// Draws the chart into a picture. Bars with a NaN/infinite value are left out, as are
    /// NaN/infinite errors; a series whose lengths disagree with the categories, or a
    /// negative error, is an error.
    pub fn render(&self) -> Result<RgbImage> {
        let n = self.categories.len();
        for s in &self.series {
            let bad = |what: &str, len: usize| {
                Error::invalid(
                    format!("bar series '{}'", s.name),
                    format!("{len} {what} for {n} categories"),
                )
            };
            if s.values.len() != n {
                return Err(bad("values", s.values.len()));
            }
            if !s.errors.is_empty() && s.errors.len() != n {
                return Err(bad("errors", s.errors.len()));
            }
            if let Some(i) = s.errors.iter().position(|e| *e < 0.0) {
                return Err(Error::invalid(
                    format!("bar series '{}', category '{}'", s.name, self.categories[i]),
                    format!("negative error {}", s.errors[i]),
                ));
            }
        }
        let colors = assign_colors(self.series.iter().map(|s| s.color));
        // (category, series, value, error)
        let bars: Vec<(usize, usize, f64, f64)> = self
            .series
            .iter()
            .enumerate()
            .flat_map(|(j, s)| {
                s.values.iter().enumerate().filter_map(move |(i, &v)| {
                    let e = s.errors.get(i).copied().filter(|e| e.is_finite()).unwrap_or(0.0);
                    v.is_finite().then_some((i, j, v, e))
                })
            })
            .collect();
        let ends = bars.iter().flat_map(|&(_, _, v, e)| [v - e, v + e]);
        let (lo, hi) = ends.fold((0.0f64, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
        let (y0, y1) = if hi - lo > 0.0 {
            let pad = 0.05 * (hi - lo);
            (
                if lo < 0.0 { lo - pad } else { 0.0 },
                if hi > 0.0 { hi + pad } else { 0.0 },
            )
        } else {
            (0.0, 1.0)
        };
        check_span(y0, y1, "y")?;
        let x1 = n.max(1) as f64 - 0.5;
        let x_axis = Axis::new(-0.5, x1, (0..n).map(|i| i as f64).collect(), Vec::new());
        let y_axis = Axis::new(y0, y1, linear_ticks(y0, y1, 8), Vec::new());
        let x_fmt = |v: &f64| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n {
                self.categories[i as usize].clone()
            } else {
                String::new()
            }
        };
        let y_fmt = |v: &f64| number(*v);
        let k = self.series.len().max(1) as f64;
        let width = 0.8 / k;
        let left = |i: usize, j: usize| i as f64 - 0.4 + j as f64 * width;
        let named = self.series.iter().filter(|s| !s.name.is_empty()).count();
        let boxes: Vec<Vec<(f64, f64)>> = bars
            .iter()
            .map(|&(i, j, v, e)| {
                let x = left(i, j) + width / 2.0;
                vec![(x, 0.0), (x, v + e)]
            })
            .collect();
        let legend = resolve_legend(self.legend, named, boxes.iter(), (-0.5, x1, y0, y1));

        draw(self.size, |root| {
            let mut chart = frame(root, &self.title)?.build_cartesian_2d(x_axis, y_axis)?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_desc(self.x_label.as_str())
                .y_desc(self.y_label.as_str())
                .axis_desc_style((FONT, 16))
                .label_style((FONT, 13))
                .bold_line_style(GRID)
                .x_label_formatter(&x_fmt)
                .y_label_formatter(&y_fmt)
                .draw()?;
            for &(i, j, v, e) in &bars {
                let c = rgb(colors[j]);
                let (a, b) = (left(i, j) + 0.05 * width, left(i, j) + 0.95 * width);
                chart.draw_series(std::iter::once(Rectangle::new([(a, 0.0), (b, v)], c.filled())))?;
                if e > 0.0 {
                    let x = (a + b) / 2.0;
                    let cap = 0.2 * (b - a);
                    let ink = plotters::style::BLACK.stroke_width(2);
                    chart.draw_series([
                        PathElement::new(vec![(x, v - e), (x, v + e)], ink),
                        PathElement::new(vec![(x - cap, v - e), (x + cap, v - e)], ink),
                        PathElement::new(vec![(x - cap, v + e), (x + cap, v + e)], ink),
                    ])?;
                }
            }
            for (s, &c) in self.series.iter().zip(&colors) {
                if !s.name.is_empty() {
                    chart
                        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                        .label(s.name.as_str())
                        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], rgb(c).filled()));
                }
            }
            if bars.is_empty() {
                note_no_data(&chart, (x1 - 0.5) / 2.0, (y0 + y1) / 2.0)?;
            }
            if let Some(pos) = legend {
                legend_box(&mut chart, pos)?;
            }
            Ok(())
        })
    }
}

/// A series ready to draw: legend text and runs of plot-space points.
struct Drawn {
    name: String,
    runs: Vec<Vec<(f64, f64)>>,
    dashed: bool,
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<Axis, Axis>>;

/// A linear f64 axis with ticks chosen here (plotters' `WithKeyPoints` over an f64 range
/// cannot have its labels formatted, so this is the same with formatting allowed).
struct Axis {
    inner: RangedCoordf64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Axis {
    fn new(lo: f64, hi: f64, bold: Vec<f64>, light: Vec<f64>) -> Self {
        Axis {
            inner: (lo..hi).into(),
            bold,
            light,
        }
    }
}

impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}
type DrawError = Box<dyn std::error::Error>;

/// Registers the bundled font once; plotters draws all text with it.
fn ensure_font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(
            "chart",
            "the bundled DejaVu Sans font could not be read",
        ))
    }
}

/// Runs `paint` on a white picture of `size` and returns the picture.
fn draw(
    size: (u32, u32),
    paint: impl FnOnce(&Area) -> std::result::Result<(), DrawError>,
) -> Result<RgbImage> {
    ensure_font()?;
    let (w, h) = size;
    if !(200..=16384).contains(&w) || !(150..=16384).contains(&h) {
        return Err(Error::invalid(
            "chart",
            format!("size {w}x{h} is outside 200x150 ..= 16384x16384"),
        ));
    }
    let mut pixels = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        paint(&root)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| Error::invalid("chart", format!("drawing failed: {e}")))?;
    }
    Ok(RgbImage {
        width: w,
        height: h,
        pixels,
    })
}

/// Margins, title and label areas shared by all charts.
fn frame<'a, 'b>(
    root: &'a Area<'b>,
    title: &str,
) -> std::result::Result<ChartBuilder<'a, 'b, BitMapBackend<'b>>, DrawError> {
    let mut b = ChartBuilder::on(root);
    b.margin(16).x_label_area_size(48).y_label_area_size(72);
    if !title.is_empty() {
        b.caption(title, (FONT, 22).into_font().style(FontStyle::Bold));
    }
    Ok(b)
}

fn legend_box<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    pos: SeriesLabelPosition,
) -> std::result::Result<(), DrawError> {
    chart
        .configure_series_labels()
        .position(pos)
        .margin(10)
        .legend_area_size(26)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(170, 170, 170))
        .label_font((FONT, 14))
        .draw()?;
    Ok(())
}

fn note_no_data(chart: &Chart, x: f64, y: f64) -> std::result::Result<(), DrawError> {
    let style = TextStyle::from((FONT, 18).into_font())
        .color(&RGBColor(120, 120, 120))
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ));
    chart.plotting_area().draw(&Text::new("no data", (x, y), style))?;
    Ok(())
}

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Given colours as they are; the others take the palette in turn, skipping given ones.
fn assign_colors(given: impl Iterator<Item = Option<Rgb>>) -> Vec<Rgb> {
    let given: Vec<Option<Rgb>> = given.collect();
    let mut free = SERIES_COLORS
        .iter()
        .filter(|c| !given.contains(&Some(**c)))
        .copied()
        .collect::<Vec<_>>();
    if free.is_empty() {
        free = SERIES_COLORS.to_vec();
    }
    let mut next = free.iter().cycle();
    given
        .into_iter()
        .map(|c| c.unwrap_or_else(|| *next.next().expect("cycle of a non-empty list")))
        .collect()
}

/// Range of finite values widened by `pad` of its span on each side; a single value gets a
/// span around it, no values give `empty`.
fn padded_range(values: impl Iterator<Item = f64>, pad: f64, empty: (f64, f64)) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if lo > hi {
        return empty;
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(hi.abs()) {
        let half = (0.05 * lo.abs()).max(0.5);
        return (lo - half, hi + half);
    }
    (lo - pad * span, hi + pad * span)
}

/// Log10-space range at whole decades, bold ticks at decades (and at 2 and 5 when there are
/// few), light lines at 2..9 times each decade.
fn log_axis(values: impl Iterator<Item = f64>) -> (f64, f64, Vec<f64>, Vec<f64>) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo > hi {
        (0.0, 1.0)
    } else {
        (lo.floor(), hi.ceil())
    };
    let hi = hi.max(lo + 1.0);
    let decades = (hi - lo) as usize;
    let step = decades.div_ceil(10).max(1);
    let mut bold = Vec::new();
    let mut light = Vec::new();
    for d in 0..=decades {
        let k = lo + d as f64;
        if d % step == 0 {
            bold.push(k);
        }
        if d == decades || decades > 8 {
            continue;
        }
        for m in 2..10 {
            let v = k + (m as f64).log10();
            if decades <= 2 && (m == 2 || m == 5) {
                bold.push(v);
            } else {
                light.push(v);
            }
        }
    }
    (lo, hi, bold, light)
}

/// Round tick values: steps of 1, 2 or 5 times a power of ten, at most `max` of them.
/// (plotters' own choice loops forever on some extreme ranges, e.g. ±1e300.)
fn linear_ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
    let raw = (hi - lo) / max.saturating_sub(1).max(1) as f64;
    let k = raw.log10().floor();
    // step = m * 10^k; dividing by 10^-k keeps ticks like 0.6 exact.
    let scale = |v: f64| {
        if k < 0.0 {
            v / 10f64.powf(-k)
        } else {
            v * 10f64.powf(k)
        }
    };
    let Some(m) = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .find(|&m| scale(m) >= raw && (hi - lo) / scale(m) < max as f64)
        .filter(|&m| scale(m).is_finite() && scale(m) > 0.0)
    else {
        return vec![lo, hi];
    };
    let step = scale(m);
    let first = (lo / step).ceil();
    let mut ticks: Vec<f64> = (0..=max)
        .map(|i| scale((first + i as f64) * m))
        .take_while(|v| *v <= hi + 1e-9 * step)
        .map(|v| if v.abs() < 1e-9 * step { 0.0 } else { v })
        .collect();
    ticks.dedup();
    ticks
}

fn check_span(lo: f64, hi: f64, axis: &str) -> Result<()> {
    if (lo..hi).is_empty() || !(hi - lo).is_finite() {
        return Err(Error::invalid(
            "chart",
            format!("{axis} values span {lo}..{hi}, too wide to draw"),
        ));
    }
    Ok(())
}

/// A tick label: short, plain for ordinary magnitudes, scientific otherwise.
fn number(v: f64) -> String {
    let a = v.abs();
    if a < 1e-12 {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.1e}");
        return s.replace(".0e", "e");
    }
    let digits = (4 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The legend corner: as asked, or the one whose box covers the fewest points and line
/// samples. `None` when hidden or nothing is named.
fn resolve_legend<'a>(
    pos: LegendPos,
    entries: usize,
    runs: impl Iterator<Item = &'a Vec<(f64, f64)>>,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> Option<SeriesLabelPosition> {
    use SeriesLabelPosition as P;
    let fixed = match pos {
        _ if entries == 0 => return None,
        LegendPos::Hidden => return None,
        LegendPos::UpperRight => P::UpperRight,
        LegendPos::UpperLeft => P::UpperLeft,
        LegendPos::LowerRight => P::LowerRight,
        LegendPos::LowerLeft => P::LowerLeft,
        LegendPos::Auto => {
            // Legend box in unit plot coordinates (y up): about 40% wide, 8% per entry high.
            let (w, h) = (0.4, (0.04 + 0.08 * entries as f64).min(1.0));
            let corners = [
                (P::UpperRight, 1.0 - w, 1.0 - h),
                (P::UpperLeft, 0.0, 1.0 - h),
                (P::LowerRight, 1.0 - w, 0.0),
                (P::LowerLeft, 0.0, 0.0),
            ];
            let mut counts = [0usize; 4];
            let unit = |(x, y): (f64, f64)| ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0));
            for run in runs {
                let mut samples: Vec<(f64, f64)> = run.iter().map(|&p| unit(p)).collect();
                for s in run.windows(2) {
                    let (a, b) = (unit(s[0]), unit(s[1]));
                    samples.extend((1..8).map(|t| {
                        let t = t as f64 / 8.0;
                        (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
                    }));
                }
                for (x, y) in samples {
                    for (c, &(_, cx, cy)) in counts.iter_mut().zip(&corners) {
                        if (cx..=cx + w).contains(&x) && (cy..=cy + h).contains(&y) {
                            *c += 1;
                        }
                    }
                }
            }
            let best = (0..4).min_by_key(|&i| counts[i]).expect("four corners");
            return Some(corners[best].0.clone());
        }
    };
    Some(fixed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decodes a PNG file, checking it is 8-bit RGB.
    fn load(path: &Path) -> RgbImage {
        let file = std::fs::File::open(path).unwrap();
        let mut dec = png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut pixels = vec![0; dec.output_buffer_size().unwrap()];
        let info = dec.next_frame(&mut pixels).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        pixels.truncate(info.buffer_size());
        RgbImage {
            width: info.width,
            height: info.height,
            pixels,
        }
    }

    /// Pixels darker than mid grey (text is black) in columns `xs`, rows `ys`.
    fn dark(img: &RgbImage, xs: std::ops::Range<u32>, ys: std::ops::Range<u32>) -> usize {
        ys.flat_map(|y| xs.clone().map(move |x| (x, y)))
            .filter(|&(x, y)| img.get(x, y).iter().all(|&c| c < 100))
            .count()
    }

    fn has_color(img: &RgbImage, c: Rgb) -> usize {
        img.pixels.chunks(3).filter(|p| *p == c).count()
    }

    fn curves() -> LineChart {
        let pts = |f: fn(f64) -> f64| (1..=40).map(|i| (i as f64, f(i as f64))).collect();
        LineChart {
            title: "Training losses".into(),
            x_label: "epoch".into(),
            y_label: "loss".into(),
            log_y: true,
            series: vec![
                Series::new("total", pts(|x| 10.0 / x)),
                Series::new("boxes", pts(|x| 3.0 / x.sqrt())).dashed(),
            ],
            ..Default::default()
        }
    }

    #[test]
    fn chart_is_a_png_of_the_right_size_with_text() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("sub/chart.png");
        curves().save_png(&path).unwrap();
        let img = load(&path);
        assert_eq!((img.width, img.height), DEFAULT_SIZE);
        // Title: top strip, centred. Axis descriptions: far-left column, bottom strip.
        assert!(dark(&img, 250..550, 0..40) > 100, "no title text");
        assert!(dark(&img, 0..28, 150..350) > 30, "no y label text");
        assert!(dark(&img, 300..500, 470..500) > 30, "no x label text");
        // Tick labels left of the plot area.
        assert!(dark(&img, 28..85, 60..440) > 100, "no y tick labels");
        // Series drawn in the first two palette colours.
        assert!(has_color(&img, SERIES_COLORS[0]) > 100);
        assert!(has_color(&img, SERIES_COLORS[1]) > 50);

        // Without the texts, those regions are blank: the checks above measure text.
        let bare = LineChart {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            ..curves()
        }
        .render()
        .unwrap();
        assert_eq!(dark(&bare, 250..550, 0..40), 0);
        assert_eq!(dark(&bare, 0..28, 150..350), 0);
        assert_eq!(dark(&bare, 300..500, 470..500), 0);
    }

    #[test]
    fn custom_size_is_kept_and_bad_sizes_fail() {
        let img = LineChart {
            size: (400, 300),
            ..curves()
        }
        .render()
        .unwrap();
        assert_eq!((img.width, img.height), (400, 300));
        assert_eq!(img.pixels.len(), 400 * 300 * 3);
        for size in [(0, 0), (10, 500), (800, 100_000)] {
            assert!(LineChart { size, ..curves() }.render().is_err());
        }
    }

    #[test]
    fn log_axis_leaves_out_non_positive_and_non_finite_points() {
        let chart = LineChart {
            log_y: true,
            series: vec![
                Series::new(
                    "mixed",
                    vec![
                        (1.0, 1.0),
                        (2.0, 0.0),
                        (3.0, -2.0),
                        (4.0, 0.1),
                        (5.0, f64::NAN),
                        (6.0, 0.01),
                    ],
                ),
                Series::new("zero", vec![(1.0, 0.0), (2.0, 0.0)]),
                Series::new("none", vec![]),
                Series::new("negative", vec![(1.0, 0.0), (2.0, -1.0)]),
            ],
            ..curves()
        };
        let d: Vec<Drawn> = chart.series.iter().map(|s| chart.prepare(s)).collect();
        assert_eq!(
            d[0].runs,
            vec![vec![(1.0, 0.0)], vec![(4.0, -1.0)], vec![(6.0, -2.0)]]
        );
        assert_eq!(d[0].name, "mixed (2 ≤ 0 left out, 1 NaN/inf left out)");
        assert!(d[1].runs.is_empty());
        assert_eq!(d[1].name, "zero (all 0)");
        assert_eq!(d[2].name, "none (no data)");
        assert_eq!(d[3].name, "negative (all ≤ 0)");
        let img = chart.render().unwrap();
        // The isolated points are drawn as markers in the series colour.
        assert!(has_color(&img, SERIES_COLORS[0]) > 30);

        // Nothing positive at all still gives a chart.
        let img = LineChart {
            series: vec![Series::new("zero", vec![(1.0, 0.0), (2.0, -1.0)])],
            ..chart
        }
        .render()
        .unwrap();
        assert!(dark(&img, 250..550, 0..40) > 100);
    }

    #[test]
    fn degenerate_data_is_drawn() {
        let one = |series: Vec<Series>, log_y| LineChart {
            series,
            log_y,
            ..curves()
        };
        // A single point, all-equal y, all-equal x, no series at all, huge and tiny values.
        let cases = [
            one(vec![Series::new("p", vec![(3.0, 7.0)])], false),
            one(
                vec![Series::new("flat", vec![(0.0, 5.0), (1.0, 5.0), (2.0, 5.0)])],
                false,
            ),
            one(vec![Series::new("flat", vec![(0.0, 5.0), (1.0, 5.0)])], true),
            one(vec![Series::new("zero", vec![(0.0, 0.0), (9.0, 0.0)])], false),
            one(vec![Series::new("vertical", vec![(2.0, 1.0), (2.0, 3.0)])], false),
            one(vec![], false),
            one(vec![Series::new("wide", vec![(0.0, 1e-30), (1.0, 1e30)])], true),
            one(vec![Series::new("big", vec![(0.0, -1e300), (1.0, 1e300)])], false),
        ];
        for (i, chart) in cases.iter().enumerate() {
            let img = chart.render().unwrap_or_else(|e| panic!("case {i}: {e}"));
            assert!(dark(&img, 250..550, 0..40) > 100, "case {i}: title");
            if !chart.series.is_empty() {
                assert!(
                    has_color(&img, SERIES_COLORS[0]) > 5,
                    "case {i}: series not drawn"
                );
            }
        }
        // Values whose span overflows cannot be drawn: an error, not a panic.
        let err = one(
            vec![Series::new("inf", vec![(0.0, -f64::MAX), (1.0, f64::MAX)])],
            false,
        )
        .render()
        .unwrap_err();
        assert!(err.to_string().contains("too wide"), "{err}");
    }

    #[test]
    fn errors_name_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let blocker = tmp.path().join("file");
        std::fs::write(&blocker, "x").unwrap();
        let path = blocker.join("chart.png");
        let err = curves().save_png(&path).unwrap_err().to_string();
        assert!(err.contains(&blocker.display().to_string()), "{err}");
        let bad = BarChart {
            categories: vec!["a".into()],
            series: vec![BarSeries::new("m", vec![1.0, 2.0])],
            ..Default::default()
        };
        let out = tmp.path().join("bars.png");
        let err = bad.save_png(&out).unwrap_err().to_string();
        assert!(
            err.contains("bars.png") && err.contains("2 values for 1 categories"),
            "{err}"
        );
        assert!(!out.exists());
    }

    fn bars() -> BarChart {
        BarChart {
            title: "Reconstruction error".into(),
            x_label: "data set".into(),
            y_label: "mean error".into(),
            categories: vec!["chairs".into(), "tables".into(), "planes".into()],
            series: vec![
                BarSeries::new("SCORES", vec![0.10, 0.15, 0.08]).errors(vec![0.02, 0.03, 0.01]),
                BarSeries::new("GRASS", vec![0.14, f64::NAN, 0.12]).errors(vec![0.03, 0.0, f64::NAN]),
            ],
            ..Default::default()
        }
    }

    #[test]
    fn bar_chart_draws_bars_text_and_checks_input() {
        let img = bars().render().unwrap();
        assert_eq!((img.width, img.height), DEFAULT_SIZE);
        assert!(dark(&img, 250..550, 0..40) > 100, "no title");
        assert!(dark(&img, 0..28, 150..350) > 30, "no y label");
        // Three bars of the first series, two of the second (NaN left out).
        let a = has_color(&img, SERIES_COLORS[0]);
        let b = has_color(&img, SERIES_COLORS[1]);
        assert!(a > 5000 && b > 3000, "{a} {b}");
        // Category names under the bars.
        assert!(dark(&img, 72..784, 440..465) > 100, "no category labels");

        let neg = BarChart {
            series: vec![BarSeries::new("m", vec![1.0, 1.0, 1.0]).errors(vec![0.1, -0.1, 0.1])],
            ..bars()
        };
        let err = neg.render().unwrap_err().to_string();
        assert!(
            err.contains("'m'") && err.contains("'tables'") && err.contains("negative"),
            "{err}"
        );
        let short = BarChart {
            series: vec![BarSeries::new("m", vec![1.0, 1.0, 1.0]).errors(vec![0.1])],
            ..bars()
        };
        assert!(short.render().is_err());
        // Empty and all-zero charts still draw.
        BarChart::new("empty").render().unwrap();
        BarChart {
            series: vec![BarSeries::new("m", vec![0.0, 0.0, 0.0])],
            ..bars()
        }
        .render()
        .unwrap();
    }

    #[test]
    fn given_colours_are_kept_and_not_reused() {
        let c = assign_colors([None, Some(BLUE), None, Some([1, 2, 3])].into_iter());
        assert_eq!(c, vec![VERMILLION, BLUE, GREEN, [1, 2, 3]]);
    }

    #[test]
    fn tick_labels_and_log_ticks() {
        assert_eq!(number(0.0), "0");
        assert_eq!(number(1e-13), "0");
        assert_eq!(number(100.0), "100");
        assert_eq!(number(0.25), "0.25");
        assert_eq!(number(-1.5), "-1.5");
        assert_eq!(number(0.001), "0.001");
        assert_eq!(number(1e-5), "1e-5");
        assert_eq!(number(2.5e7), "2.5e7");
        assert_eq!(number(10f64.powf(2f64.log10())), "2");
        let (lo, hi, bold, light) = log_axis([0.03, 0.7].into_iter().map(f64::log10));
        assert_eq!((lo, hi), (-2.0, 0.0));
        let labels: Vec<String> = bold.iter().map(|v| number(10f64.powf(*v))).collect();
        assert_eq!(labels, ["0.01", "0.02", "0.05", "0.1", "0.2", "0.5", "1"]);
        assert_eq!(light.len(), 12);
        assert_eq!(linear_ticks(0.0, 1.0, 6), [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        assert_eq!(
            linear_ticks(-0.95, 41.95, 10),
            [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0]
        );
        assert_eq!(linear_ticks(-3.0, 3.0, 8), [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0]);
        for (lo, hi) in [(-1e300, 1e300), (1e9, 1e9 + 1e-6), (1e-300, 2e-300)] {
            let t = linear_ticks(lo, hi, 8);
            assert!(!t.is_empty() && t.len() <= 9, "{lo}..{hi}: {t:?}");
        }
        // Many decades: at most about ten labelled, no light lines.
        let (_, _, bold, light) = log_axis([-20.0, 20.0].into_iter());
        assert!(bold.len() <= 11 && bold.len() >= 5, "{bold:?}");
        assert!(light.is_empty());
    }

    #[test]
    fn auto_legend_avoids_the_data() {
        let pos = |pts: Vec<(f64, f64)>| {
            let runs = [pts];
            resolve_legend(LegendPos::Auto, 2, runs.iter(), (0.0, 1.0, 0.0, 1.0))
        };
        // Falling curve: empty upper right.
        assert!(matches!(
            pos(vec![(0.0, 1.0), (0.3, 0.1), (1.0, 0.0)]),
            Some(SeriesLabelPosition::UpperRight)
        ));
        // Rising curve along the top-right: upper left is free.
        assert!(matches!(
            pos(vec![(0.0, 0.0), (0.5, 0.2), (0.7, 1.0), (1.0, 1.0)]),
            Some(SeriesLabelPosition::UpperLeft)
        ));
        assert!(resolve_legend(LegendPos::Hidden, 2, std::iter::empty(), (0.0, 1.0, 0.0, 1.0)).is_none());
        assert!(resolve_legend(LegendPos::UpperLeft, 0, std::iter::empty(), (0.0, 1.0, 0.0, 1.0)).is_none());
    }

    /// Writes the example pictures under docs/img (`cargo test plot -- --ignored`).
    #[test]
    #[ignore]
    fn write_examples() {
        let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/img");
        curves().save_png(&docs.join("plot_example.png")).unwrap();
        let tmp = std::env::temp_dir();
        bars().save_png(&tmp.join("plot_bars.png")).unwrap();
        LineChart {
            title: "Composition energy".into(),
            x_label: "iteration".into(),
            y_label: "energy".into(),
            series: vec![
                Series::new(
                    "energy",
                    (0..60)
                        .map(|i| {
                            (
                                i as f64,
                                5.0 * (-0.05 * i as f64).exp() + 0.3 * (i as f64).sin().abs(),
                            )
                        })
                        .collect(),
                ),
                Series::new("best", vec![(59.0, 0.4)]),
            ],
            ..Default::default()
        }
        .save_png(&tmp.join("plot_energy.png"))
        .unwrap();
    }
}
