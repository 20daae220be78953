//! A small log–log scatter/line plotter that writes RGB PNGs, for
//! `solver study`, and the raster [`Image`] (8×8 bitmap font, discs,
//! rectangles, lines) that replay's renderer draws with too.

use std::path::{Path, PathBuf};

/// Writing a plot failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotWriteError {
    /// The file could not be created or encoded.
    #[error("{path}: cannot write PNG: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// An RGB image, white background.
#[derive(Debug, Clone)]
pub struct Image {
    /// Width (px).
    pub w: u32,
    /// Height (px).
    pub h: u32,
    /// RGB bytes, row-major.
    pub px: Vec<u8>,
}

impl Image {
    /// A white image.
    pub fn new(w: u32, h: u32) -> Self {
        Self {
            w,
            h,
            px: vec![255; (w * h * 3) as usize],
        }
    }
    /// Set one pixel (ignored outside the image).
    pub fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h {
            let i = ((y as u32 * self.w + x as u32) * 3) as usize;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    /// A filled disc of radius `r` px.
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, c: [u8; 3]) {
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.set(x, y, c);
                }
            }
        }
    }
    fn ring(&mut self, cx: f64, cy: f64, r: f64, width: f64, c: [u8; 3]) {
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                let d = (dx * dx + dy * dy).sqrt();
                if d <= r && d >= r - width {
                    self.set(x, y, c);
                }
            }
        }
    }
    fn square(&mut self, cx: f64, cy: f64, r: f64, c: [u8; 3]) {
        let (x0, y0) = ((cx - r).round() as i64, (cy - r).round() as i64);
        let (x1, y1) = ((cx + r).round() as i64, (cy + r).round() as i64);
        self.rect(x0, y0, x1, y1, c);
    }
    /// A filled diamond of half-diagonal `r` px.
    fn diamond(&mut self, cx: f64, cy: f64, r: f64, c: [u8; 3]) {
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx.abs() + dy.abs() <= r {
                    self.set(x, y, c);
                }
            }
        }
    }
    /// A filled rectangle [x0, x1) × [y0, y1).
    pub fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]) {
        for y in y0..y1 {
            for x in x0..x1 {
                self.set(x, y, c);
            }
        }
    }
    /// A line of width `w` px (discs along the segment).
    fn line(&mut self, a: (f64, f64), b: (f64, f64), w: f64, c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if w <= 1.0 {
                self.set(x as i64, y as i64, c);
            } else {
                self.disc(x, y, 0.5 * w, c);
            }
        }
    }
    /// A dashed line (dash and gap `d` px).
    fn dashed(&mut self, a: (f64, f64), b: (f64, f64), d: f64, w: f64, c: [u8; 3]) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let n = (len / d).ceil() as usize;
        for k in (0..n).step_by(2) {
            let (t0, t1) = (k as f64 / n as f64, ((k + 1) as f64 / n as f64).min(1.0));
            let p = |t: f64| (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            self.line(p(t0), p(t1), w, c);
        }
    }
    /// Text in the 8×8 font, scaled by `s`; non-ASCII characters are skipped.
    pub fn text(&mut self, x: i64, y: i64, s: i64, t: &str, c: [u8; 3]) {
        for (k, ch) in t.chars().enumerate() {
            let Some(g) = font8x8::legacy::BASIC_LEGACY.get(ch as usize) else {
                continue;
            };
            for (row, bits) in g.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        let px = x + (k as i64 * 8 + col) * s;
                        let py = y + row as i64 * s;
                        self.rect(px, py, px + s, py + s, c);
                    }
                }
            }
        }
    }
    /// Text rotated by 90° counter-clockwise (reads bottom to top), from (x, y)
    /// at its bottom-left.
    fn text_up(&mut self, x: i64, y: i64, s: i64, t: &str, c: [u8; 3]) {
        for (k, ch) in t.chars().enumerate() {
            let Some(g) = font8x8::legacy::BASIC_LEGACY.get(ch as usize) else {
                continue;
            };
            for (row, bits) in g.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        let px = x + row as i64 * s;
                        let py = y - (k as i64 * 8 + col) * s;
                        self.rect(px, py - s, px + s, py, c);
                    }
                }
            }
        }
    }

    /// Encode as PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), PlotWriteError> {
        let io = |source: std::io::Error| PlotWriteError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.w, self.h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let enc_err = |e: png::EncodingError| io(std::io::Error::other(e.to_string()));
        let mut w = enc.write_header().map_err(enc_err)?;
        w.write_image_data(&self.px).map_err(enc_err)?;
        w.finish().map_err(enc_err)
    }
}

/// Marker shape of a series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    /// Filled disc.
    Disc,
    /// Filled square.
    Square,
}

/// One curve: points joined in the given order, with markers.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text (ASCII).
    pub label: String,
    /// RGB colour.
    pub color: [u8; 3],
    /// Marker shape.
    pub marker: Marker,
    /// (x, y) points; non-positive or non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
}

/// One log–log panel.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    /// Title (ASCII).
    pub title: String,
    /// x-axis label.
    pub xlabel: String,
    /// y-axis label.
    pub ylabel: String,
    /// The curves.
    pub series: Vec<Series>,
    /// Pareto-front points, drawn as a dashed black staircase with rings.
    pub front: Vec<(f64, f64)>,
    /// The recommended setting, drawn as a black diamond.
    pub knee: Option<(f64, f64)>,
}

/// A palette of distinguishable colours.
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
];

const PW: u32 = 640;
const PH: u32 = 520;

fn ok(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite() && p.0 > 0.0 && p.1 > 0.0
}

/// Draw panels in a grid of `cols` columns and write the PNG.
pub fn write_panels(panels: &[Panel], cols: usize, path: &Path) -> Result<(), PlotWriteError> {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let mut img = Image::new(PW * cols as u32, PH * rows as u32);
    for (k, p) in panels.iter().enumerate() {
        let (ox, oy) = ((k % cols) as i64 * PW as i64, (k / cols) as i64 * PH as i64);
        draw_panel(&mut img, p, ox, oy);
    }
    img.write_png(path)
}

fn decade_range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals {
        lo = lo.min(v.log10());
        hi = hi.max(v.log10());
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let (lo, hi) = (lo.floor(), hi.ceil());
    (lo, hi.max(lo + 1.0))
}

fn draw_panel(img: &mut Image, p: &Panel, ox: i64, oy: i64) {
    let black = [0, 0, 0];
    let grey = [215, 215, 215];
    let (l, r, t, b) = (ox + 90, ox + PW as i64 - 20, oy + 40, oy + PH as i64 - 60);
    let pts = || {
        p.series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|q| ok(q))
    };
    let (x0, x1) = decade_range(pts().map(|q| q.0));
    let (y0, y1) = decade_range(pts().map(|q| q.1));
    let sx = |x: f64| l as f64 + (x.log10() - x0) / (x1 - x0) * (r - l) as f64;
    let sy = |y: f64| b as f64 - (y.log10() - y0) / (y1 - y0) * (b - t) as f64;
    // Grid and tick labels at every decade (every other one when crowded).
    let xstep = if x1 - x0 > 8.0 { 2 } else { 1 };
    let ystep = if y1 - y0 > 10.0 { 2 } else { 1 };
    for d in (x0 as i64..=x1 as i64).step_by(xstep) {
        let x = sx(10f64.powi(d as i32));
        img.line((x, t as f64), (x, b as f64), 1.0, grey);
        let s = format!("1e{d}");
        img.text(x as i64 - 4 * s.len() as i64, b + 8, 1, &s, black);
    }
    for d in (y0 as i64..=y1 as i64).step_by(ystep) {
        let y = sy(10f64.powi(d as i32));
        img.line((l as f64, y), (r as f64, y), 1.0, grey);
        let s = format!("1e{d}");
        img.text(l - 8 - 8 * s.len() as i64, y as i64 - 4, 1, &s, black);
    }
    // Frame.
    img.rect(l, t, r + 1, t + 1, black);
    img.rect(l, b, r + 1, b + 1, black);
    img.rect(l, t, l + 1, b + 1, black);
    img.rect(r, t, r + 1, b + 1, black);
    // Title and axis labels.
    img.text(l, oy + 12, 2, &p.title, black);
    let xl = &p.xlabel;
    img.text(
        (l + r) / 2 - 4 * xl.chars().count() as i64,
        b + 28,
        1,
        xl,
        black,
    );
    let yl = &p.ylabel;
    img.text_up(
        ox + 12,
        (t + b) / 2 + 4 * yl.chars().count() as i64,
        1,
        yl,
        black,
    );
    // Pareto front: dashed staircase, then rings.
    let mut front: Vec<(f64, f64)> = p.front.iter().copied().filter(ok).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    for w in front.windows(2) {
        let (a, c) = ((sx(w[0].0), sy(w[0].1)), (sx(w[1].0), sy(w[1].1)));
        img.dashed(a, (c.0, a.1), 5.0, 1.0, black);
        img.dashed((c.0, a.1), c, 5.0, 1.0, black);
    }
    // Curves.
    for s in &p.series {
        let q: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|q| ok(q))
            .map(|q| (sx(q.0), sy(q.1)))
            .collect();
        for w in q.windows(2) {
            img.line(w[0], w[1], 2.0, s.color);
        }
        for &(x, y) in &q {
            match s.marker {
                Marker::Disc => img.disc(x, y, 4.5, s.color),
                Marker::Square => img.square(x, y, 4.0, s.color),
            }
        }
    }
    for &(x, y) in &front {
        img.ring(sx(x), sy(y), 9.0, 2.0, black);
    }
    if let Some((x, y)) = p.knee.filter(ok) {
        img.diamond(sx(x), sy(y) - 16.0, 6.0, black);
    }
    // Legend (top right inside the frame).
    let extra = [!front.is_empty(), p.knee.filter(ok).is_some()];
    let n = p.series.len() as i64 + extra.iter().filter(|&&e| e).count() as i64;
    let wmax = p
        .series
        .iter()
        .map(|s| s.label.chars().count())
        .max()
        .unwrap_or(0)
        .max(if extra[1] { 15 } else { 12 }) as i64;
    let (lx, ly) = (r - 30 - 8 * wmax, t + 8);
    img.rect(lx - 6, ly - 4, r - 4, ly + 14 * n + 2, [250, 250, 250]);
    for (k, s) in p.series.iter().enumerate() {
        let y = ly + 14 * k as i64 + 4;
        img.line(
            (lx as f64, y as f64),
            (lx as f64 + 16.0, y as f64),
            2.0,
            s.color,
        );
        match s.marker {
            Marker::Disc => img.disc(lx as f64 + 8.0, y as f64, 3.5, s.color),
            Marker::Square => img.square(lx as f64 + 8.0, y as f64, 3.0, s.color),
        }
        img.text(lx + 22, y - 4, 1, &s.label, black);
    }
    let mut y = ly + 14 * p.series.len() as i64 + 4;
    if extra[0] {
        img.ring(lx as f64 + 8.0, y as f64, 6.0, 1.5, black);
        img.text(lx + 22, y - 4, 1, "Pareto front", black);
        y += 14;
    }
    if extra[1] {
        img.diamond(lx as f64 + 8.0, y as f64, 5.0, black);
        img.text(lx + 22, y - 4, 1, "knee (above it)", black);
    }
}
