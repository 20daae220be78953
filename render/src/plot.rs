//! A small scatter/line plotter: [`Panel`]s of [`Series`] on log–log axes
//! with an optional Pareto front and knee (the accuracy study's
//! `study.png`), or on linear axes (time series: `replay probes --png`),
//! drawn in a grid and written as one PNG.

use crate::image::{Image, PngWriteError};
use std::path::Path;

/// Marker shape of a series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    /// Filled disc.
    Disc,
    /// Filled square.
    Square,
    /// No marker: the line alone (dense time series).
    None,
}

/// Axis scaling of a panel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Scale {
    /// Both axes logarithmic, ticks at decades; non-positive points skipped.
    #[default]
    LogLog,
    /// Both axes linear, ticks at round numbers; non-finite points skipped.
    Linear,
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
    /// (x, y) points; non-finite ones (and non-positive ones on log axes)
    /// are skipped.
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
    /// Axis scaling.
    pub scale: Scale,
    /// Linear axes: the y range to show instead of the data's (points
    /// outside are clipped to the frame).
    pub y_range: Option<(f64, f64)>,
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

fn finite(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

/// A linear axis over `vals`: (lo, hi, tick step) with round ticks.
fn linear_range(vals: impl Iterator<Item = f64>) -> (f64, f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0, 0.2);
    }
    if hi - lo <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        lo -= d;
        hi += d;
    }
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    ((lo / step).floor() * step, (hi / step).ceil() * step, step)
}

fn tick_label(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.2e}");
    }
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{v:.decimals$}")
}

/// Draw panels in a grid of `cols` columns and write the PNG.
pub fn write_panels(panels: &[Panel], cols: usize, path: &Path) -> Result<(), PngWriteError> {
    draw_panels(panels, cols).write_png(path)
}

/// Draw panels in a grid of `cols` columns.
pub fn draw_panels(panels: &[Panel], cols: usize) -> Image {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let mut img = Image::new(PW * cols as u32, PH * rows as u32);
    for (k, p) in panels.iter().enumerate() {
        let (ox, oy) = ((k % cols) as i64 * PW as i64, (k / cols) as i64 * PH as i64);
        draw_panel(&mut img, p, ox, oy);
    }
    img
}

/// One linear panel per probe: one curve per scalar column against time (a
/// line probe's points as separate curves, up to 8 of them evenly chosen),
/// clipped to `y_range` when given. `replay probes --png` and the live view
/// draw these.
pub fn probe_panels(
    probes: &[sph_wire::probes::ProbeSeries],
    y_range: Option<(f64, f64)>,
) -> Vec<Panel> {
    probes
        .iter()
        .map(|p| {
            let mut series = Vec::new();
            let mut slot = 0;
            for (c, len) in &p.columns {
                let picks: Vec<usize> = if *len <= 8 {
                    (0..*len).collect()
                } else {
                    (0..8).map(|i| i * (len - 1) / 7).collect()
                };
                for i in picks {
                    let label = if *len == 1 {
                        c.clone()
                    } else {
                        format!("{c}[{i}]")
                    };
                    series.push(Series {
                        label,
                        color: PALETTE[series.len() % PALETTE.len()],
                        marker: Marker::None,
                        points: p
                            .samples
                            .iter()
                            .map(|(t, _, v)| (*t, v.get(slot + i).copied().unwrap_or(f64::NAN)))
                            .collect(),
                    });
                }
                slot += len;
            }
            Panel {
                title: format!("probe {}", p.name),
                xlabel: "t (s)".into(),
                ylabel: p
                    .columns
                    .iter()
                    .map(|c| c.0.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                series,
                scale: Scale::Linear,
                y_range,
                ..Panel::default()
            }
        })
        .collect()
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
    if p.scale == Scale::Linear {
        return draw_linear_panel(img, p, ox, oy);
    }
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
    frame_and_labels(img, p, (l, r, t, b), (ox, oy));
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
                Marker::None => {}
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
            Marker::None => {}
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

/// The frame of the plot box `(l, r, t, b)`, the title and the axis labels
/// of a panel at `(ox, oy)`.
fn frame_and_labels(
    img: &mut Image,
    p: &Panel,
    (l, r, t, b): (i64, i64, i64, i64),
    (ox, oy): (i64, i64),
) {
    let black = [0, 0, 0];
    img.rect(l, t, r + 1, t + 1, black);
    img.rect(l, b, r + 1, b + 1, black);
    img.rect(l, t, l + 1, b + 1, black);
    img.rect(r, t, r + 1, b + 1, black);
    img.text(l, oy + 12, 2, &p.title, black);
    let xl = &p.xlabel;
    let xw = 4 * xl.chars().count() as i64;
    img.text((l + r) / 2 - xw, b + 28, 1, xl, black);
    let yl = &p.ylabel;
    let yw = 4 * yl.chars().count() as i64;
    img.text_up(ox + 12, (t + b) / 2 + yw, 1, yl, black);
}

/// A legend of a linear panel's series (lines only), top right in the box
/// whose right and top edges are `(r, t)`.
fn line_legend(img: &mut Image, p: &Panel, (r, t): (i64, i64)) {
    let black = [0, 0, 0];
    let n = p.series.len() as i64;
    let wmax = p
        .series
        .iter()
        .map(|s| s.label.chars().count())
        .max()
        .unwrap_or(0) as i64;
    let (lx, ly) = (r - 30 - 8 * wmax, t + 8);
    img.rect(lx - 6, ly - 4, r - 4, ly + 14 * n + 2, [250, 250, 250]);
    for (k, s) in p.series.iter().enumerate() {
        let y = ly + 14 * k as i64 + 4;
        let (x0, yf) = (lx as f64, y as f64);
        img.line((x0, yf), (x0 + 16.0, yf), 2.0, s.color);
        img.text(lx + 22, y - 4, 1, &s.label, black);
    }
}

fn draw_linear_panel(img: &mut Image, p: &Panel, ox: i64, oy: i64) {
    let black = [0, 0, 0];
    let grey = [215, 215, 215];
    let (l, r, t, b) = (ox + 100, ox + PW as i64 - 20, oy + 40, oy + PH as i64 - 60);
    let pts = || {
        p.series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|q| finite(q))
    };
    let (x0, x1, xs) = linear_range(pts().map(|q| q.0));
    let (y0, y1, ys) = match p.y_range {
        Some((a, b)) if a < b => linear_range([a, b].into_iter()),
        _ => linear_range(pts().map(|q| q.1)),
    };
    let clip = |y: f64| y.clamp(t as f64, b as f64);
    let sx = |x: f64| l as f64 + (x - x0) / (x1 - x0) * (r - l) as f64;
    let sy = |y: f64| b as f64 - (y - y0) / (y1 - y0) * (b - t) as f64;
    let ticks = |lo: f64, hi: f64, st: f64| {
        let n = ((hi - lo) / st).round() as i64;
        (0..=n).map(move |i| lo + i as f64 * st)
    };
    for v in ticks(x0, x1, xs) {
        let x = sx(v);
        img.line((x, t as f64), (x, b as f64), 1.0, grey);
        let s = tick_label(v, xs);
        img.text(x as i64 - 4 * s.len() as i64, b + 8, 1, &s, black);
    }
    for v in ticks(y0, y1, ys) {
        let y = sy(v);
        img.line((l as f64, y), (r as f64, y), 1.0, grey);
        let s = tick_label(v, ys);
        img.text(l - 8 - 8 * s.len() as i64, y as i64 - 4, 1, &s, black);
    }
    for s in &p.series {
        // A gap (non-finite value) breaks the line.
        let mut last: Option<(f64, f64)> = None;
        for q in &s.points {
            if !finite(q) {
                last = None;
                continue;
            }
            let c = (sx(q.0), clip(sy(q.1)));
            if let Some(a) = last {
                img.line(a, c, 1.5, s.color);
            }
            match s.marker {
                Marker::Disc => img.disc(c.0, c.1, 3.5, s.color),
                Marker::Square => img.square(c.0, c.1, 3.0, s.color),
                Marker::None => {}
            }
            last = Some(c);
        }
    }
    frame_and_labels(img, p, (l, r, t, b), (ox, oy));
    line_legend(img, p, (r, t));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_ticks_are_round_and_cover_the_data() {
        let (lo, hi, st) = linear_range([0.13, 9.7].into_iter());
        assert_eq!(st, 2.0);
        assert!(lo <= 0.13 && hi >= 9.7 && lo == 0.0 && hi == 10.0);
        let (lo, hi, st) = linear_range([5.0, 5.0].into_iter());
        assert!(lo < 5.0 && hi > 5.0 && st > 0.0);
        assert_eq!(tick_label(2.5, 0.5), "2.5");
        assert_eq!(tick_label(0.0, 0.5), "0");
    }
}
