//! A small deterministic rasteriser for analysis figures: one or more panels with axes, ticks,
//! numeric tick labels and titles in an embedded 5x7 bitmap font, scatter points and
//! poly-lines, written as 8-bit RGB PNG with the `png` crate. No system fonts are used, so the
//! same data always gives the same bytes.

use crate::error::{Result, SimError};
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
const WHITE: Rgb = [255, 255, 255];

/// Glyphs of the embedded font: 7 rows of 5 bits, the highest bit leftmost. Lower-case letters
/// are drawn with the upper-case glyphs; unknown characters as '?'.
const FONT: &[(char, [u8; 7])] = &[
    ('0', [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E]),
    ('1', [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E]),
    ('2', [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F]),
    ('3', [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E]),
    ('4', [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02]),
    ('5', [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E]),
    ('6', [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E]),
    ('7', [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08]),
    ('8', [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E]),
    ('9', [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C]),
    ('A', [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11]),
    ('B', [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E]),
    ('C', [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E]),
    ('D', [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C]),
    ('E', [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F]),
    ('F', [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10]),
    ('G', [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F]),
    ('H', [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11]),
    ('I', [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E]),
    ('J', [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C]),
    ('K', [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11]),
    ('L', [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F]),
    ('M', [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11]),
    ('N', [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11]),
    ('O', [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E]),
    ('P', [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10]),
    ('Q', [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D]),
    ('R', [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11]),
    ('S', [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E]),
    ('T', [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04]),
    ('U', [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E]),
    ('V', [0x11, 0x11, 0x11, 0x11, 0x0A, 0x0A, 0x04]),
    ('W', [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A]),
    ('X', [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11]),
    ('Y', [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04]),
    ('Z', [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F]),
    ('.', [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C]),
    ('-', [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00]),
    ('+', [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00]),
    ('(', [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02]),
    (')', [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08]),
    ('/', [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00]),
    ('^', [0x04, 0x0A, 0x11, 0x00, 0x00, 0x00, 0x00]),
    ('=', [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00]),
    (',', [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08]),
    (':', [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00]),
    ('_', [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F]),
    ('*', [0x00, 0x04, 0x15, 0x0E, 0x15, 0x04, 0x00]),
    ('|', [0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04]),
    ('<', [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02]),
    ('>', [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08]),
    ('?', [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04]),
    (' ', [0; 7]),
];

/// Pixels per font dot.
const SCALE: i64 = 2;
/// Horizontal advance of one character [pixels].
const ADVANCE: i64 = 6 * SCALE;

fn glyph(c: char) -> [u8; 7] {
    let c = c.to_ascii_uppercase();
    FONT.iter().find(|(g, _)| *g == c).or_else(|| FONT.iter().find(|(g, _)| *g == '?')).map_or([0; 7], |(_, b)| *b)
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

/// One set of axes.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Fixed axis ranges; automatic (data range plus 5 %) when `None`.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    pub series: Vec<Series>,
}

impl Panel {
    /// An empty panel with titles.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self { title: title.into(), x_label: x_label.into(), y_label: y_label.into(), ..Default::default() }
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

/// Plot area of a panel in pixels and its data ranges.
#[derive(Debug, Clone, Copy)]
struct Frame {
    left: i64,
    top: i64,
    width: i64,
    height: i64,
    x: (f64, f64),
    y: (f64, f64),
}

impl Frame {
    fn pixel(&self, x: f64, y: f64) -> (f64, f64) {
        let px = self.left as f64 + (x - self.x.0) / (self.x.1 - self.x.0) * (self.width - 1) as f64;
        let py =
            (self.top + self.height - 1) as f64 - (y - self.y.0) / (self.y.1 - self.y.0) * (self.height - 1) as f64;
        (px, py)
    }

    fn inside(&self, i: i64, j: i64) -> bool {
        i >= self.left && i < self.left + self.width && j >= self.top && j < self.top + self.height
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

/// Margins of a plot area inside its grid cell [pixels]: left, right, top, bottom.
const MARGINS: (i64, i64, i64, i64) = (110, 20, 34, 56);

/// "Nice" tick positions covering [lo, hi]: steps of 1, 2 or 5 times a power of ten.
pub fn ticks(lo: f64, hi: f64) -> (Vec<f64>, f64) {
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|f| f * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let mut out = Vec::new();
    let mut k = (lo / step).ceil();
    while k * step <= hi + 1e-9 * step && out.len() < 50 {
        let v = k * step;
        out.push(if v.abs() < 1e-12 * step { 0.0 } else { v });
        k += 1.0;
    }
    (out, step)
}

/// Tick label of `v` for tick spacing `step`.
pub fn tick_label(v: f64, step: f64) -> String {
    let big = v.abs().max(step);
    if (1e-3..1e5).contains(&big) {
        let decimals = (-step.log10().floor()).max(0.0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.1e}")
    }
}

struct Canvas {
    w: i64,
    h: i64,
    data: Vec<u8>,
}

impl Canvas {
    fn set(&mut self, i: i64, j: i64, c: Rgb) {
        if i >= 0 && j >= 0 && i < self.w && j < self.h {
            let k = 3 * (j * self.w + i) as usize;
            self.data[k..k + 3].copy_from_slice(&c);
        }
    }

    fn rect(&mut self, i: i64, j: i64, w: i64, h: i64, c: Rgb, clip: Option<&Frame>) {
        for jj in j..j + h {
            for ii in i..i + w {
                if clip.is_none_or(|f| f.inside(ii, jj)) {
                    self.set(ii, jj, c);
                }
            }
        }
    }

    /// Text with its top-left corner at (i, j); `vertical` writes bottom to top.
    fn text(&mut self, s: &str, i: i64, j: i64, c: Rgb, vertical: bool) {
        for (n, ch) in s.chars().enumerate() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) == 0 {
                        continue;
                    }
                    let (dx, dy) = (col * SCALE + n as i64 * ADVANCE, row as i64 * SCALE);
                    let (x, y) = if vertical { (i + dy, j - dx - SCALE) } else { (i + dx, j + dy) };
                    self.rect(x, y, SCALE, SCALE, c, None);
                }
            }
        }
    }

    /// A line of width `w` from a to b, clipped to `f`.
    fn segment(&mut self, a: (f64, f64), b: (f64, f64), w: i64, c: Rgb, f: &Frame) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as i64).clamp(1, 100_000);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            let (i, j) = (x.round() as i64 - (w - 1) / 2, y.round() as i64 - (w - 1) / 2);
            self.rect(i, j, w, w, c, Some(f));
        }
    }
}

impl Figure {
    /// A figure of `width` x `height` pixels with `cols` panel columns.
    pub fn new(width: u32, height: u32, cols: usize, panels: Vec<Panel>) -> Self {
        Self { width, height, cols: cols.max(1), panels }
    }

    fn frame(&self, k: usize) -> Frame {
        let rows = self.panels.len().div_ceil(self.cols).max(1) as i64;
        let (cw, ch) = (self.width as i64 / self.cols as i64, self.height as i64 / rows);
        let (col, row) = ((k % self.cols) as i64, (k / self.cols) as i64);
        let (l, r, t, b) = MARGINS;
        let p = &self.panels[k];
        Frame {
            left: col * cw + l,
            top: row * ch + t,
            width: (cw - l - r).max(10),
            height: (ch - t - b).max(10),
            x: p.range(p.x_range, |s| &s.x),
            y: p.range(p.y_range, |s| &s.y),
        }
    }

    /// Pixel (column, row) where data point (x, y) of panel `k` is drawn, if inside its axes.
    pub fn pixel_of(&self, k: usize, x: f64, y: f64) -> Option<(u32, u32)> {
        let f = self.frame(k);
        let (px, py) = f.pixel(x, y);
        let (i, j) = (px.round() as i64, py.round() as i64);
        f.inside(i, j).then_some((i as u32, j as u32))
    }

    /// Rasterise to 8-bit RGB rows.
    pub fn render(&self) -> Vec<u8> {
        let (w, h) = (self.width as i64, self.height as i64);
        let mut cv = Canvas { w, h, data: WHITE.repeat((w * h) as usize) };
        for (k, p) in self.panels.iter().enumerate() {
            let f = self.frame(k);
            for s in &p.series {
                match s.style {
                    Style::Points(size) => {
                        for (x, y) in s.x.iter().zip(&s.y).filter(|(x, y)| x.is_finite() && y.is_finite()) {
                            let (px, py) = f.pixel(*x, *y);
                            let (i, j) = (px.round() as i64 - (size - 1) / 2, py.round() as i64 - (size - 1) / 2);
                            cv.rect(i, j, size, size, s.color, Some(&f));
                        }
                    }
                    Style::Line(width) => {
                        let pts: Vec<Option<(f64, f64)>> =
                            s.x.iter()
                                .zip(&s.y)
                                .map(|(x, y)| (x.is_finite() && y.is_finite()).then(|| f.pixel(*x, *y)))
                                .collect();
                        for pair in pts.windows(2) {
                            if let [Some(a), Some(b)] = pair {
                                cv.segment(*a, *b, width, s.color, &f);
                            }
                        }
                    }
                }
            }
            // axes box
            cv.rect(f.left - 1, f.top - 1, f.width + 2, 1, BLACK, None);
            cv.rect(f.left - 1, f.top + f.height, f.width + 2, 1, BLACK, None);
            cv.rect(f.left - 1, f.top - 1, 1, f.height + 2, BLACK, None);
            cv.rect(f.left + f.width, f.top - 1, 1, f.height + 2, BLACK, None);
            let glyph_h = 7 * SCALE;
            let (xt, xstep) = ticks(f.x.0, f.x.1);
            for v in xt {
                let i = f.pixel(v, f.y.0).0.round() as i64;
                cv.rect(i, f.top + f.height - 6, 1, 6, BLACK, None);
                let s = tick_label(v, xstep);
                cv.text(&s, i - ADVANCE * s.len() as i64 / 2, f.top + f.height + 5, BLACK, false);
            }
            let (yt, ystep) = ticks(f.y.0, f.y.1);
            for v in yt {
                let j = f.pixel(f.x.0, v).1.round() as i64;
                cv.rect(f.left, j, 6, 1, BLACK, None);
                let s = tick_label(v, ystep);
                cv.text(&s, f.left - 6 - ADVANCE * s.len() as i64, j - glyph_h / 2, BLACK, false);
            }
            let xl = ADVANCE * p.x_label.len() as i64;
            cv.text(&p.x_label, f.left + (f.width - xl) / 2, f.top + f.height + 10 + glyph_h + 6, BLACK, false);
            let yl = ADVANCE * p.y_label.len() as i64;
            cv.text(&p.y_label, f.left - MARGINS.0 + 6, f.top + (f.height + yl) / 2, BLACK, true);
            cv.text(&p.title, f.left, f.top - glyph_h - 8, BLACK, false);
            for (row, s) in p.series.iter().filter(|s| !s.label.is_empty()).enumerate() {
                let tw = ADVANCE * s.label.len() as i64;
                let j = f.top + 6 + row as i64 * (glyph_h + 6);
                cv.rect(f.left + f.width - tw - 30, j + glyph_h / 2 - 1, 16, 3, s.color, None);
                cv.text(&s.label, f.left + f.width - tw - 8, j, s.color, false);
            }
        }
        cv.data
    }

    /// Write the figure as PNG to `path`.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let data = self.render();
        let file = std::fs::File::create(path).map_err(|e| SimError::output(path, e))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| SimError::output(path, e))?;
        w.write_image_data(&data).map_err(|e| SimError::output(path, e))?;
        w.finish().map_err(|e| SimError::output(path, e))
    }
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
            assert_eq!(pixel(&buf, w, (q.0, q.1 - 3)), WHITE);
        }
        assert!(fig.pixel_of(1, 11.0, 5.0).is_none());
        assert_eq!(fig.render(), fig.render());
    }

    /// Ticks are 1-2-5 multiples covering the range; labels have the decimals of the step.
    #[test]
    fn ticks_are_nice_and_labelled() {
        let (t, step) = ticks(0.0, 1.0);
        assert_eq!(step, 0.2);
        assert_eq!(t.len(), 6);
        assert_eq!(tick_label(t[1], step), "0.2");
        let (t, step) = ticks(-3.2, 17.0);
        assert_eq!(step, 5.0);
        assert_eq!(t, vec![0.0, 5.0, 10.0, 15.0]);
        assert_eq!(tick_label(1e-6, 1e-6), "1.0e-6");
        assert_eq!(glyph('e'), glyph('E'));
        assert_eq!(glyph('~'), glyph('?'));
    }
}
