//! Analysis figures drawn with the `plotters` crate (bitmap backend) and written as 8-bit RGB
//! PNG with the `png` crate: panels of scatter points and poly-lines with axes, tick labels,
//! titles and legends, and image maps of scalar grids (linear or log colour scale, colour bar
//! with a label, axes in physical units), several per figure on a grid.
//!
//! Text uses DejaVu Sans, embedded in the binary (`fonts/DejaVuSans.ttf`, licence beside it in
//! `fonts/DejaVuSans-LICENSE.txt`) and rasterised by `ab_glyph`, so no system font or fontconfig
//! is needed and the same data always gives the same bytes.

use crate::error::{Result, SimError};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::{Copper, ViridisRGB};
use std::path::Path;

/// An RGB colour.
pub type Rgb = [u8; 3];
/// Colour of particles.
pub const GREY: Rgb = [150, 150, 150];
/// Axes and text.
pub const BLACK: Rgb = [0, 0, 0];
/// First analytic curve.
pub const RED: Rgb = [215, 25, 28];
/// Second curve.
pub const BLUE: Rgb = [30, 90, 200];
/// Third curve.
pub const GREEN: Rgb = [20, 150, 60];
/// Fourth curve.
pub const ORANGE: Rgb = [240, 140, 0];
/// Background.
pub const WHITE_RGB: Rgb = [255, 255, 255];
/// Map pixels without a value (empty, or not positive on a log scale).
pub const NO_DATA: Rgb = [235, 235, 235];

/// DejaVu Sans 2.37 (Bitstream Vera licence, see fonts/DejaVuSans-LICENSE.txt).
static FONT_TTF: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");
/// The family name text is drawn in (plotters' default family, so every default style finds it).
const FAMILY: &str = "sans-serif";

/// Register the embedded font with plotters once per process.
fn ensure_font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT_TTF).is_ok());
    if ok {
        Ok(())
    } else {
        Err(SimError::output("fonts/DejaVuSans.ttf", "embedded font cannot be parsed"))
    }
}

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// What a series draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    /// Filled squares of this side [pixels].
    Points(i64),
    /// A poly-line of this width [pixels].
    Line(i64),
}

/// One data series of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub color: Rgb,
    pub style: Style,
    /// Legend entry (none when empty).
    pub label: String,
}

impl Series {
    /// Scatter points (particles: small grey squares).
    pub fn points(x: Vec<f64>, y: Vec<f64>, color: Rgb, size: i64, label: &str) -> Self {
        Self { x, y, color, style: Style::Points(size), label: label.into() }
    }

    /// A poly-line through the points in order; non-finite points break the line.
    pub fn line(x: Vec<f64>, y: Vec<f64>, color: Rgb, width: i64, label: &str) -> Self {
        Self { x, y, color, style: Style::Line(width), label: label.into() }
    }
}

/// How map values become colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColorScale {
    /// Colour linear in the value.
    #[default]
    Linear,
    /// Colour linear in log10 of the value; values <= 0 are drawn as [`NO_DATA`].
    Log,
}

/// Colour maps for [`Map`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Colormap {
    /// Perceptually uniform dark blue to yellow (matplotlib's default).
    #[default]
    Viridis,
    /// Black through copper to pale orange (temperatures).
    Copper,
}

impl Colormap {
    /// Colour of `t` in [0, 1] (clamped).
    pub fn color(self, t: f64) -> Rgb {
        let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } as f32;
        let c = match self {
            Colormap::Viridis => ViridisRGB.get_color(t),
            Colormap::Copper => Copper.get_color(t),
        };
        [c.0, c.1, c.2]
    }
}

/// An image of a scalar field on a regular grid of `nx` x `ny` cells covering `extent`
/// = [x_min, x_max, y_min, y_max] (physical units of the axes). `values[j * nx + i]` is the
/// cell at column i (x increasing) and row j (y increasing, row 0 at the bottom).
#[derive(Debug, Clone)]
pub struct Map {
    pub nx: usize,
    pub ny: usize,
    pub values: Vec<f64>,
    pub extent: [f64; 4],
    pub scale: ColorScale,
    /// Value range of the colour bar (in the values' units, not their log); from the finite
    /// (and, on a log scale, positive) values when `None`.
    pub range: Option<(f64, f64)>,
    pub colormap: Colormap,
    /// Label of the colour bar, e.g. "log10 Sigma [Msun/pc^2]".
    pub colorbar_label: String,
}

impl Map {
    /// A map with the default (viridis) colours and automatic range.
    pub fn new(nx: usize, ny: usize, values: Vec<f64>, extent: [f64; 4], scale: ColorScale, label: &str) -> Self {
        Self { nx, ny, values, extent, scale, range: None, colormap: Colormap::Viridis, colorbar_label: label.into() }
    }

    /// The value transformed to the colour-bar axis (log10 on a log scale); None if not drawable.
    fn axis_value(&self, v: f64) -> Option<f64> {
        match self.scale {
            ColorScale::Linear => v.is_finite().then_some(v),
            ColorScale::Log => (v > 0.0 && v.is_finite()).then(|| v.log10()),
        }
    }

    /// The colour-bar range on the colour axis (log10 for a log scale).
    pub fn axis_range(&self) -> (f64, f64) {
        let (lo, hi) = match self.range {
            Some((a, b)) => (self.axis_value(a).unwrap_or(0.0), self.axis_value(b).unwrap_or(1.0)),
            None => {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for t in self.values.iter().filter_map(|v| self.axis_value(*v)) {
                    lo = lo.min(t);
                    hi = hi.max(t);
                }
                if lo.is_finite() {
                    (lo, hi)
                } else {
                    (0.0, 1.0)
                }
            }
        };
        // a (nearly) constant map gets a unit-wide range about its value
        if hi - lo > 1e-9 * lo.abs().max(hi.abs()).max(1.0) {
            (lo, hi)
        } else {
            (lo - 0.5, lo + 0.5)
        }
    }

    /// Colour of one value (scans the map for its range when `range` is None: for many values
    /// use [`Map::color_in`] with [`Map::axis_range`]).
    pub fn color_of(&self, v: f64) -> Rgb {
        self.color_in(v, self.axis_range())
    }

    /// Colour of one value for the colour-axis range `(lo, hi)` from [`Map::axis_range`].
    pub fn color_in(&self, v: f64, (lo, hi): (f64, f64)) -> Rgb {
        self.axis_value(v).map_or(NO_DATA, |t| self.colormap.color((t - lo) / (hi - lo)))
    }
}

/// One set of axes: series over an optional map.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Fixed axis ranges; automatic (data range plus 5 %, or the map's extent) when `None`.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    pub series: Vec<Series>,
    /// An image drawn under the series, with a colour bar right of the axes.
    pub map: Option<Map>,
}

impl Panel {
    /// An empty panel with titles.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self { title: title.into(), x_label: x_label.into(), y_label: y_label.into(), ..Default::default() }
    }

    /// A panel showing `map` over its extent.
    pub fn map(title: &str, x_label: &str, y_label: &str, map: Map) -> Self {
        let e = map.extent;
        Self {
            x_range: Some((e[0], e[1])),
            y_range: Some((e[2], e[3])),
            map: Some(map),
            ..Self::new(title, x_label, y_label)
        }
    }

    /// Add a series (builder style).
    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    fn range(&self, fixed: Option<(f64, f64)>, pick: impl Fn(&Series) -> &Vec<f64>) -> (f64, f64) {
        if let Some(r) = fixed {
            return r;
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in self.series.iter().flat_map(|s| pick(s).iter()).filter(|v| v.is_finite()) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        if !lo.is_finite() {
            return (0.0, 1.0);
        }
        if hi - lo <= 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
            let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
            return (lo - d, hi + d);
        }
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

/// A figure: panels on a grid of `cols` columns, filled row by row.
#[derive(Debug, Clone)]
pub struct Figure {
    pub width: u32,
    pub height: u32,
    pub cols: usize,
    pub panels: Vec<Panel>,
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Width of the colour-bar strip right of a map's axes [pixels].
const COLORBAR_STRIP: u32 = 100;

fn draw_err(e: impl std::fmt::Display) -> SimError {
    SimError::output("figure", format!("drawing failed: {e}"))
}

/// Lay out a panel's axes (label areas, ranges) on `area` (below its title); draws nothing.
fn build_chart<'a, 'b>(area: &'a Area<'b>, p: &Panel) -> Result<Chart<'a, 'b>> {
    let (x, y) = (p.range(p.x_range, |s| &s.x), p.range(p.y_range, |s| &s.y));
    ChartBuilder::on(area)
        .margin(8)
        .margin_right(16)
        .x_label_area_size(46)
        .y_label_area_size(66)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(draw_err)
}

/// The axes area of a panel and, for a map, its colour-bar strip; a map's axes are shrunk so
/// that one unit is as long on both axes (square pixels of a square map stay square).
fn split_panel<'b>(area: &Area<'b>, p: &Panel) -> Result<(Area<'b>, Option<Area<'b>>)> {
    let Some(m) = &p.map else { return Ok((area.clone(), None)) };
    let w = area.dim_in_pixel().0;
    let (axes, strip) = area.split_horizontally(w.saturating_sub(COLORBAR_STRIP).max(10));
    let (pw, ph) = {
        let chart = build_chart(&axes, p)?;
        let (px, py) = chart.plotting_area().get_pixel_range();
        ((px.end - px.start) as f64, (py.end - py.start) as f64)
    };
    let [x0, x1, y0, y1] = m.extent;
    let aspect = ((x1 - x0) / (y1 - y0)).abs();
    if !(aspect.is_finite() && aspect > 0.0 && pw > 0.0 && ph > 0.0) {
        return Ok((axes, Some(strip)));
    }
    let axes = if pw > aspect * ph {
        let extra = ((pw - aspect * ph) / 2.0).floor() as i32;
        axes.margin(0, 0, extra, extra)
    } else {
        let extra = ((ph - pw / aspect) / 2.0).floor() as i32;
        axes.margin(extra, extra, 0, 0)
    };
    Ok((axes, Some(strip)))
}

/// Tick label: up to four decimals without trailing zeros, scientific outside [1e-3, 1e5).
pub fn tick_label(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".into() } else { format!("{v}") };
    }
    if (1e-3..1e5).contains(&v.abs()) {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    } else {
        format!("{v:.1e}")
    }
}

fn draw_map(chart: &mut Chart<'_, '_>, m: &Map) -> Result<()> {
    if m.values.len() != m.nx * m.ny || m.nx == 0 || m.ny == 0 {
        return Err(SimError::output(
            "figure",
            format!("map of {} x {} cells has {} values", m.nx, m.ny, m.values.len()),
        ));
    }
    let [x0, x1, y0, y1] = m.extent;
    let (dx, dy) = ((x1 - x0) / m.nx as f64, (y1 - y0) / m.ny as f64);
    let range = m.axis_range();
    let rects = (0..m.ny).flat_map(|j| (0..m.nx).map(move |i| (i, j))).map(|(i, j)| {
        let c = m.color_in(m.values[j * m.nx + i], range);
        let a = (x0 + i as f64 * dx, y0 + j as f64 * dy);
        Rectangle::new([a, (a.0 + dx, a.1 + dy)], rgb(c).filled())
    });
    chart.draw_series(rects).map_err(draw_err)?;
    Ok(())
}

/// The colour bar of `m` in `strip`, spanning the rows `rows` (absolute pixels) of the map.
fn draw_colorbar(strip: &Area<'_>, m: &Map, rows: std::ops::Range<i32>) -> Result<()> {
    let (lo, hi) = m.axis_range();
    let top = strip.get_base_pixel().1;
    let bottom = top + strip.dim_in_pixel().1 as i32;
    let mut bar = ChartBuilder::on(strip)
        .margin_top((rows.start - top).max(0))
        .margin_bottom((bottom - rows.end).max(0))
        .margin_left(10)
        .margin_right(4)
        .set_label_area_size(LabelAreaPosition::Right, 64)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(draw_err)?;
    let n = 256;
    let cells = (0..n).map(|k| {
        let (a, b) = (lo + (hi - lo) * k as f64 / n as f64, lo + (hi - lo) * (k + 1) as f64 / n as f64);
        Rectangle::new([(0.0, a), (1.0, b)], rgb(m.colormap.color((k as f64 + 0.5) / n as f64)).filled())
    });
    bar.draw_series(cells).map_err(draw_err)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_label_formatter(&|v| tick_label(*v))
        .y_desc(&m.colorbar_label)
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 14))
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

fn draw_series(chart: &mut Chart<'_, '_>, s: &Series) -> Result<()> {
    let c = rgb(s.color);
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let inside = |x: f64, y: f64| xr.contains(&x) && yr.contains(&y) || x == xr.end || y == yr.end;
    match s.style {
        Style::Points(size) => {
            let (lo, hi) = (-(size - 1) / 2, size / 2 + 1);
            let (lo, hi) = (lo as i32, hi as i32);
            let pts: Vec<(f64, f64)> =
                s.x.iter()
                    .zip(&s.y)
                    .filter(|(x, y)| x.is_finite() && y.is_finite() && inside(**x, **y))
                    .map(|(x, y)| (*x, *y))
                    .collect();
            let ann = chart
                .draw_series(
                    pts.into_iter()
                        .map(|p| EmptyElement::at(p) + Rectangle::new([(lo, lo), (hi - 1, hi - 1)], c.filled())),
                )
                .map_err(draw_err)?;
            if !s.label.is_empty() {
                ann.label(&s.label).legend(move |(x, y)| Rectangle::new([(x + 6, y - 3), (x + 12, y + 3)], c.filled()));
            }
        }
        Style::Line(width) => {
            let style = c.stroke_width(width.max(1) as u32);
            let mut pieces: Vec<Vec<(f64, f64)>> = vec![vec![]];
            for (x, y) in s.x.iter().zip(&s.y) {
                if x.is_finite() && y.is_finite() {
                    pieces.last_mut().expect("one piece").push((*x, *y));
                } else if !pieces.last().expect("one piece").is_empty() {
                    pieces.push(vec![]);
                }
            }
            let mut first = true;
            for piece in pieces.into_iter().filter(|p| !p.is_empty()) {
                let ann = chart.draw_series(LineSeries::new(piece, style)).map_err(draw_err)?;
                if first && !s.label.is_empty() {
                    ann.label(&s.label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
                }
                first = false;
            }
        }
    }
    Ok(())
}

/// The corner of the axes whose box (40% of the width, 30% of the height) holds the fewest
/// points of the panel's series, where the legend covers least of the data (upper right on a
/// tie).
fn legend_corner(p: &Panel) -> SeriesLabelPosition {
    let (x, y) = (p.range(p.x_range, |s| &s.x), p.range(p.y_range, |s| &s.y));
    let fx = |v: f64| (v - x.0) / (x.1 - x.0);
    let fy = |v: f64| (v - y.0) / (y.1 - y.0);
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let count = |right: bool, upper: bool| {
        let in_x = |u: f64| if right { u > 0.6 } else { u < 0.4 };
        let in_y = |u: f64| if upper { u > 0.7 } else { u < 0.3 };
        p.series.iter().flat_map(|s| s.x.iter().zip(&s.y)).filter(|(a, b)| in_x(fx(**a)) && in_y(fy(**b))).count()
    };
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, right, upper) in corners {
        let c = count(right, upper);
        if c < best.0 {
            best = (c, pos);
        }
    }
    best.1
}

/// Draw the title at the top of a panel's cell and return the area below it.
fn titled<'b>(area: &Area<'b>, p: &Panel) -> Result<Area<'b>> {
    area.titled(&p.title, (FAMILY, 17)).map_err(draw_err)
}

fn draw_panel(area: &Area<'_>, p: &Panel) -> Result<()> {
    let area = titled(area, p)?;
    let (axes, strip) = split_panel(&area, p)?;
    let mut chart = build_chart(&axes, p)?;
    if let Some(m) = &p.map {
        draw_map(&mut chart, m)?;
    }
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .x_labels(7)
        .y_labels(7)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 15))
        .draw()
        .map_err(draw_err)?;
    for s in &p.series {
        draw_series(&mut chart, s)?;
    }
    // the plotting area is clipped, so series drawn over the frame: redraw it on top
    let (px, py) = chart.plotting_area().get_pixel_range();
    let root_frame = chart.plotting_area().strip_coord_spec();
    root_frame
        .draw(&Rectangle::new([(0, 0), (px.end - px.start - 1, py.end - py.start - 1)], rgb(BLACK).stroke_width(1)))
        .map_err(draw_err)?;
    if p.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .position(legend_corner(p))
            .background_style(WHITE.mix(0.85))
            .border_style(rgb(BLACK))
            .label_font((FAMILY, 13))
            .draw()
            .map_err(draw_err)?;
    }
    if let (Some(m), Some(strip)) = (&p.map, strip) {
        draw_colorbar(&strip, m, py)?;
    }
    Ok(())
}

impl Figure {
    /// A figure of `width` x `height` pixels with `cols` panel columns.
    pub fn new(width: u32, height: u32, cols: usize, panels: Vec<Panel>) -> Self {
        Self { width, height, cols: cols.max(1), panels }
    }

    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.cols).max(1)
    }

    /// Pixel (column, row) where data point (x, y) of panel `k` is drawn, if inside its axes.
    pub fn pixel_of(&self, k: usize, x: f64, y: f64) -> Option<(u32, u32)> {
        ensure_font().ok()?;
        let p = self.panels.get(k)?;
        let mut buf = vec![255u8; 3 * self.width as usize * self.height as usize];
        let root = BitMapBackend::with_buffer(&mut buf, (self.width, self.height)).into_drawing_area();
        let areas = root.split_evenly((self.rows(), self.cols));
        let area = titled(areas.get(k)?, p).ok()?;
        let (axes, _) = split_panel(&area, p).ok()?;
        let chart = build_chart(&axes, p).ok()?;
        let (xr, yr) = (chart.x_range(), chart.y_range());
        if !(x >= xr.start && x <= xr.end && y >= yr.start && y <= yr.end) {
            return None;
        }
        let (i, j) = chart.backend_coord(&(x, y));
        let (pi, pj) = chart.plotting_area().get_pixel_range();
        (pi.contains(&i) && pj.contains(&j)).then_some((i as u32, j as u32))
    }

    /// Rasterise to 8-bit RGB rows (row 0 at the top).
    pub fn render(&self) -> Result<Vec<u8>> {
        ensure_font()?;
        let mut buf = vec![255u8; 3 * self.width as usize * self.height as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (self.width, self.height)).into_drawing_area();
            root.fill(&WHITE).map_err(draw_err)?;
            let areas = root.split_evenly((self.rows(), self.cols));
            for (p, area) in self.panels.iter().zip(&areas) {
                draw_panel(area, p)?;
            }
            root.present().map_err(draw_err)?;
        }
        Ok(buf)
    }

    /// Write the figure as PNG to `path`.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let data = self.render().map_err(|e| SimError::output(path, e))?;
        write_png(path, self.width, self.height, &data)
    }
}

/// Write 8-bit RGB rows as a PNG file.
pub fn write_png(path: &Path, width: u32, height: u32, rgb_rows: &[u8]) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| SimError::output(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| SimError::output(path, e))?;
    w.write_image_data(rgb_rows).map_err(|e| SimError::output(path, e))?;
    w.finish().map_err(|e| SimError::output(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
        let dec = png::Decoder::new(std::fs::File::open(path).unwrap());
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    fn pixel(buf: &[u8], w: u32, (i, j): (u32, u32)) -> Rgb {
        let k = 3 * (j * w + i) as usize;
        [buf[k], buf[k + 1], buf[k + 2]]
    }

    /// A two-panel figure is written, decodes to its size, and a point and a line land on the
    /// pixels `pixel_of` predicts; the same figure twice gives the same bytes.
    #[test]
    fn png_decodes_and_marks_land_on_predicted_pixels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fig.png");
        let a = Panel::new("POINTS", "x", "y")
            .with(Series::points(vec![0.25], vec![0.75], GREEN, 3, ""))
            .with(Series::points(vec![0.0, 1.0], vec![0.0, 1.0], GREY, 1, "ends"));
        let mut b = Panel::new("LINE", "t", "ln M").with(Series::line(vec![0.0, 10.0], vec![5.0, 5.0], RED, 1, "fit"));
        b.x_range = Some((0.0, 10.0));
        b.y_range = Some((0.0, 10.0));
        let fig = Figure::new(640, 300, 2, vec![a, b]);
        fig.save_png(&path).unwrap();
        let (w, h, buf) = decode(&path);
        assert_eq!((w, h), (640, 300));
        assert_eq!(buf.len(), 640 * 300 * 3);
        let p = fig.pixel_of(0, 0.25, 0.75).unwrap();
        assert_eq!(pixel(&buf, w, p), GREEN);
        // the horizontal line y = 5 crosses the whole second panel
        for x in [2.0, 5.0, 7.5] {
            let q = fig.pixel_of(1, x, 5.0).unwrap();
            assert!(q.0 >= 320, "second panel is the right column");
            assert_eq!(pixel(&buf, w, q), RED, "line at x = {x}");
            assert_eq!(pixel(&buf, w, (q.0, q.1 - 3)), WHITE_RGB);
        }
        assert!(fig.pixel_of(1, 11.0, 5.0).is_none());
        assert_eq!(fig.render().unwrap(), fig.render().unwrap());
        // text is drawn: the title row above the axes has dark pixels
        let dark = buf.chunks_exact(3).filter(|c| c.iter().all(|v| *v < 100)).count();
        assert!(dark > 500, "axes and text: {dark} dark pixels");
    }

    /// Tick labels drop trailing zeros and switch to scientific notation far from 1.
    #[test]
    fn tick_labels() {
        assert_eq!(tick_label(200.0), "200");
        assert_eq!(tick_label(0.1 + 0.2), "0.3");
        assert_eq!(tick_label(-2.5), "-2.5");
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(1e-6), "1.0e-6");
        assert_eq!(tick_label(2.5e7), "2.5e7");
    }

    /// A log map of a gradient: each cell's colour lands where `pixel_of` says; values <= 0
    /// are NO_DATA; two maps side by side each get their colour bar.
    #[test]
    fn maps_colour_cells_where_their_data_is() {
        let dir = tempfile::tempdir().unwrap();
        let (nx, ny) = (8, 4);
        let vals: Vec<f64> = (0..nx * ny).map(|k| if k == 0 { 0.0 } else { 10f64.powi((k % nx) as i32) }).collect();
        let m = Map::new(nx, ny, vals.clone(), [-4.0, 4.0, -2.0, 2.0], ColorScale::Log, "log10 v");
        assert_eq!(m.axis_range(), (0.0, 7.0));
        let mut m2 = m.clone();
        m2.colormap = Colormap::Copper;
        m2.scale = ColorScale::Linear;
        let fig = Figure::new(
            1000,
            400,
            2,
            vec![Panel::map("A", "x", "y", m.clone()), Panel::map("B", "x", "z", m2.clone())],
        );
        let path = dir.path().join("maps.png");
        fig.save_png(&path).unwrap();
        let (w, h, buf) = decode(&path);
        assert_eq!((w, h), (1000, 400));
        for (k, map) in [(0usize, &m), (1, &m2)] {
            for (i, j) in [(1usize, 0usize), (5, 2), (7, 3), (0, 0)] {
                let (x, y) = (-4.0 + i as f64 + 0.5, -2.0 + j as f64 + 0.5);
                let q = fig.pixel_of(k, x, y).unwrap();
                assert_eq!(pixel(&buf, w, q), map.color_of(vals[j * nx + i]), "panel {k} cell ({i}, {j})");
            }
        }
        assert_eq!(m.color_of(0.0), NO_DATA);
        assert_eq!(m.color_of(1e7), Colormap::Viridis.color(1.0));
    }
}
