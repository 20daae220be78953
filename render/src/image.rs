//! The raster [`Image`] everything is drawn on (discs, rings, squares,
//! diamonds, rectangles, lines, 8×8 bitmap-font text) and the one PNG encoder
//! ([`Image::encode_png`], [`Image::write_png`]).

use std::path::{Path, PathBuf};

/// Writing a PNG file failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PngWriteError {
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
    /// A ring of outer radius `r` and `width` px.
    pub fn ring(&mut self, cx: f64, cy: f64, r: f64, width: f64, c: [u8; 3]) {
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
    /// A filled square of half-side `r` px.
    pub fn square(&mut self, cx: f64, cy: f64, r: f64, c: [u8; 3]) {
        let (x0, y0) = ((cx - r).round() as i64, (cy - r).round() as i64);
        let (x1, y1) = ((cx + r).round() as i64, (cy + r).round() as i64);
        self.rect(x0, y0, x1, y1, c);
    }
    /// A filled diamond of half-diagonal `r` px.
    pub fn diamond(&mut self, cx: f64, cy: f64, r: f64, c: [u8; 3]) {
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
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), w: f64, c: [u8; 3]) {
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
    pub fn dashed(&mut self, a: (f64, f64), b: (f64, f64), d: f64, w: f64, c: [u8; 3]) {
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
    pub fn text_up(&mut self, x: i64, y: i64, s: i64, t: &str, c: [u8; 3]) {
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

    /// Encode as PNG (8-bit RGB) with the given compression.
    pub fn encode_png(&self, compression: PngCompression) -> Result<Vec<u8>, png::EncodingError> {
        let mut out = Vec::with_capacity(self.px.len() / 4);
        let mut enc = png::Encoder::new(&mut out, self.w, self.h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        if compression == PngCompression::Fast {
            enc.set_compression(png::Compression::Fast);
        }
        let mut w = enc.write_header()?;
        w.write_image_data(&self.px)?;
        w.finish()?;
        Ok(out)
    }

    /// Encode as PNG (default compression) and write it to `path`.
    pub fn write_png(&self, path: &Path) -> Result<(), PngWriteError> {
        let io = |source: std::io::Error| PngWriteError::Io {
            path: path.to_path_buf(),
            source,
        };
        let bytes = self
            .encode_png(PngCompression::Default)
            .map_err(|e| io(std::io::Error::other(e.to_string())))?;
        std::fs::write(path, bytes).map_err(io)
    }
}

/// How hard the PNG encoder compresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PngCompression {
    /// The png crate's default (files that are kept).
    #[default]
    Default,
    /// Fast (pictures that live for a second, as the live view's).
    Fast,
}
