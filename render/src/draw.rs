//! A frame's λT (FTLE⁽⁻⁾ / FTLE⁽⁺⁾), speed, pressure, vorticity or Q as splats coloured
//! with viridis, a colour bar with range labels, the free-surface particles
//! dotted and the scene's solids drawn. 3D frames: a slice `|z − z0| < Δx`, or
//! with a threshold the particles with λT above it projected (the paper's
//! Fig. 12).

use crate::colormap::viridis;
use crate::image::Image;
use sph_core::frame::flags::FREE_SURFACE;
use sph_scene::{Body, Cut};
use sph_wire::frame::FullFrame;

/// Which scalar to colour by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// λ⁻|T| from `/ftle/backward`.
    FtleBackward,
    /// λ⁺|T| from `/ftle/forward`.
    FtleForward,
    /// |u| (m/s).
    Speed,
    /// p (Pa).
    Pressure,
    /// Vorticity (1/s): ω_z in 2D (signed), |ω| in 3D, from the corrected SPH
    /// velocity gradient ([`crate::kinematics`]).
    Vorticity,
    /// The Q-criterion ½(‖Ω‖² − ‖S‖²) (1/s²): positive in vortex cores.
    Q,
}

impl std::str::FromStr for Field {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ftle-backward" => Ok(Field::FtleBackward),
            "ftle-forward" => Ok(Field::FtleForward),
            "speed" => Ok(Field::Speed),
            "pressure" => Ok(Field::Pressure),
            "vorticity" => Ok(Field::Vorticity),
            "q" | "Q" | "q-criterion" => Ok(Field::Q),
            _ => Err(format!(
                "expected ftle-backward, ftle-forward, speed, pressure, vorticity or q, got {s:?}"
            )),
        }
    }
}

impl Field {
    /// The label drawn in titles and error messages.
    pub fn label(self) -> &'static str {
        match self {
            Field::FtleBackward => "FTLE- lambda*T",
            Field::FtleForward => "FTLE+ lambda*T",
            Field::Speed => "speed m/s",
            Field::Pressure => "pressure Pa",
            Field::Vorticity => "vorticity 1/s",
            Field::Q => "Q-criterion 1/s^2",
        }
    }

    /// A signed field whose default colour range is symmetric about 0: 2D
    /// vorticity and Q.
    fn signed(self, dim: u32) -> bool {
        match self {
            Field::Vorticity => dim != 3,
            Field::Q => true,
            _ => false,
        }
    }

    /// Whether the field comes from the particle frame alone (every frame
    /// has it), not from an FTLE message.
    pub fn from_particles(self) -> bool {
        !matches!(self, Field::FtleBackward | Field::FtleForward)
    }
}

/// How to draw.
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// Field.
    pub field: Field,
    /// Image width in pixels (the height follows the aspect ratio).
    pub width: u32,
    /// 3D: draw only particles with value > threshold, projected (Fig. 12).
    /// 2D: particles at or below it are drawn grey.
    pub threshold: Option<f64>,
    /// 3D slice centre z0 (m); default the middle of the z range.
    pub slice_z: Option<f64>,
    /// Colour range; default [min, max] of the drawn values (λT from 0).
    pub range: Option<(f64, f64)>,
    /// Title drawn in the top left.
    pub title: Option<String>,
    /// Solids to draw (from the attached scene): bodies filled grey, walls
    /// as dark lines.
    pub bodies: Vec<Body>,
    /// Polylines drawn over the particles in red (LCS ridges, 2D: x, y).
    pub ridges: Vec<Vec<[f64; 2]>>,
    /// The x–y window drawn, `[x0, y0, x1, y1]` (e.g. the scene's domain);
    /// default (or an empty window) every particle and body, one spacing
    /// around. Particles outside it are clipped. With a `camera`, the window
    /// is in the picture's own axes (right, up; metres).
    pub view: Option<[f64; 4]>,
    /// 3D with a threshold: look from `[azimuth, elevation]` (degrees), in
    /// parallel projection, nearer particles over farther ones. Azimuth 0 is
    /// the +x side (looking towards −x), 90 the +y side, 180 the −x side;
    /// elevation 90 looks straight down. `None`: the x–y projection (from
    /// above, particles ordered by value). Bodies are not drawn in a camera
    /// view.
    pub camera: Option<[f64; 2]>,
    /// 3D with a threshold: also draw the free-surface particles, in blue
    /// (the paper's Fig. 12).
    pub surface: bool,
}

impl RenderOptions {
    /// Defaults for `field`: 1000 px wide, no threshold, automatic range.
    pub fn new(field: Field) -> Self {
        Self {
            field,
            width: 1000,
            threshold: None,
            slice_z: None,
            range: None,
            title: None,
            bodies: Vec::new(),
            ridges: Vec::new(),
            view: None,
            camera: None,
            surface: false,
        }
    }

    /// The camera of a 3D threshold view, if this draw uses one.
    fn camera_of(&self, dim: u32) -> Option<[f64; 2]> {
        self.camera.filter(|_| dim == 3 && self.threshold.is_some())
    }
}

/// The free surface's blue: in a camera view lighter with distance (the
/// third coordinate points towards the viewer), else one blue.
fn surface_blue(d: f64, (near, far): (f64, f64), camera: bool) -> [u8; 3] {
    let t = if camera && far > near {
        ((far - d) / (far - near)).clamp(0.0, 1.0)
    } else {
        0.3
    };
    let mix = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    [mix(20.0, 170.0), mix(60.0, 200.0), mix(190.0, 245.0)]
}

/// The frame as the camera sees it: each position replaced by
/// (right, up, towards the viewer) in metres.
fn seen_from(f: &FullFrame, [az, el]: [f64; 2]) -> FullFrame {
    let (sa, ca) = az.to_radians().sin_cos();
    let (se, ce) = el.to_radians().sin_cos();
    let right = [-sa, ca, 0.0];
    let up = [-se * ca, -se * sa, ce];
    let toward = [ce * ca, ce * sa, se];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let mut g = f.clone();
    for r in &mut g.particles.records {
        let p = r.pos;
        r.pos = [dot(right, p), dot(up, p), dot(toward, p)];
    }
    g
}

/// Whether frame `f` has values of `field` (cheap: [`values`] of vorticity
/// or Q is a neighbour pass).
pub fn has(f: &FullFrame, field: Field) -> bool {
    match field {
        Field::FtleBackward => f.backward.is_some(),
        Field::FtleForward => f.forward.is_some(),
        _ => true,
    }
}

/// The values of `field` on frame `f` (NaN where unavailable).
pub fn values(f: &FullFrame, field: Field) -> Option<Vec<f64>> {
    let p = &f.particles.records;
    match field {
        Field::FtleBackward | Field::FtleForward => {
            let src = if field == Field::FtleBackward {
                &f.backward
            } else {
                &f.forward
            };
            src.as_ref().map(|(l, w)| l.iter().map(|x| x * w).collect())
        }
        Field::Speed => Some(
            p.iter()
                .map(|r| (r.vel[0].powi(2) + r.vel[1].powi(2) + r.vel[2].powi(2)).sqrt())
                .collect(),
        ),
        Field::Pressure => Some(p.iter().map(|r| r.pressure).collect()),
        Field::Vorticity => Some(crate::kinematics::vorticity_where(&f.particles, |_| true)),
        Field::Q => Some(crate::kinematics::q_criterion_where(&f.particles, |_| true)),
    }
}

/// The 99th percentile of |v| over the finite values, so that a few extreme
/// particles (next to a wall, at a jet's tip) do not wash out the colour
/// scale; 1 when there is none or it is 0.
pub fn robust_abs_max(v: &[f64]) -> f64 {
    let mut a: Vec<f64> = v
        .iter()
        .filter(|x| x.is_finite())
        .map(|x| x.abs())
        .collect();
    if a.is_empty() {
        return 1.0;
    }
    let k = ((a.len() as f64 * 0.99) as usize).min(a.len() - 1);
    let m = *a.select_nth_unstable_by(k, f64::total_cmp).1;
    if m > 0.0 {
        m
    } else {
        1.0
    }
}

fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

/// The particle spacing of frame `f`, from the median volume; without volumes
/// (an FTLE-only file) h / 2 (h/Δx = 2).
fn spacing(f: &FullFrame) -> f64 {
    let p = &f.particles.records;
    let mut vol: Vec<f64> = p.iter().map(|r| r.volume).filter(|v| *v > 0.0).collect();
    vol.sort_by(f64::total_cmp);
    let h2 = f.particles.header.h * 0.5;
    let fallback = if h2.is_finite() && h2 > 0.0 { h2 } else { 0.01 };
    match vol.get(vol.len() / 2) {
        Some(&dv) if f.particles.header.dim == 3 => dv.cbrt(),
        Some(&dv) => dv.sqrt(),
        None => fallback,
    }
}

/// The particles drawn, smallest value first (larger values on top keep the
/// ridges visible in a projection), and the 3D slice centre z0.
fn selection(f: &FullFrame, vals: &[f64], o: &RenderOptions, dx: f64) -> (Vec<usize>, f64) {
    let p = &f.particles.records;
    let dim = f.particles.header.dim;
    let (zmin, zmax) = p
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.pos[2]), b.max(r.pos[2]))
        });
    let z0 = o.slice_z.unwrap_or(0.5 * (zmin + zmax));
    let mut sel: Vec<usize> = (0..p.len())
        .filter(|&i| p[i].pos[0].is_finite() && p[i].pos[1].is_finite())
        .filter(|&i| {
            if dim != 3 {
                return true;
            }
            match o.threshold {
                Some(t) => vals[i] > t || (o.surface && p[i].flags & FREE_SURFACE != 0),
                None => (p[i].pos[2] - z0).abs() < dx,
            }
        })
        .collect();
    if o.camera_of(dim).is_some() {
        // Painter's order: the farthest first (the third coordinate points
        // towards the viewer).
        sel.sort_by(|&a, &b| p[a].pos[2].total_cmp(&p[b].pos[2]));
    } else {
        // Larger values on top; free-surface particles drawn for themselves
        // (below the threshold) under all of them.
        let key = |i: usize| match o.threshold {
            Some(t) if !(vals[i] > t) => f64::NEG_INFINITY,
            _ => vals[i],
        };
        sel.sort_by(|&a, &b| key(a).total_cmp(&key(b)));
    }
    (sel, z0)
}

/// The x–y extent drawn: every particle and every body, one spacing around.
fn extent(f: &FullFrame, all: &[usize], bodies: &[Body], dx: f64) -> (f64, f64, f64, f64) {
    let p = &f.particles.records;
    let (x0, y0, x1, y1) = all.iter().fold(
        (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), &i| {
            let q = p[i].pos;
            (a.min(q[0]), b.min(q[1]), c.max(q[0]), d.max(q[1]))
        },
    );
    let (mut x0, mut y0, mut x1, mut y1) = if x0.is_finite() {
        (x0 - dx, y0 - dx, x1 + dx, y1 + dx)
    } else {
        (0.0, 0.0, 1.0, 1.0)
    };
    for (lo, hi) in bodies.iter().filter_map(Body::bbox) {
        (x0, y0) = (x0.min(lo[0] - dx), y0.min(lo[1] - dx));
        (x1, y1) = (x1.max(hi[0] + dx), y1.max(hi[1] + dx));
    }
    (x0, y0, x1, y1)
}

/// The colour range: the option's, else [min, max] of the finite drawn
/// values (λT from 0); never empty.
fn colour_range(sel: &[usize], vals: &[f64], o: &RenderOptions, dim: u32) -> (f64, f64) {
    let (mut lo, mut hi) = o.range.unwrap_or_else(|| {
        if o.field.signed(dim) {
            // Signed: symmetric about 0 (viridis midpoint = 0), robust to outliers.
            let drawn: Vec<f64> = sel.iter().map(|&i| vals[i]).collect();
            let m = robust_abs_max(&drawn);
            return (-m, m);
        }
        sel.iter()
            .map(|&i| vals[i])
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    });
    if matches!(o.field, Field::FtleBackward | Field::FtleForward) && o.range.is_none() {
        lo = 0.0; // λT ≥ 0: the colour scale starts at 0
    }
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (0.0, 1.0);
    }
    if hi <= lo {
        hi = lo + 1.0;
    }
    (lo, hi)
}

/// The vertical colour bar at x = `bx` from `by0` to `by1`, with its labels.
fn draw_colour_bar(img: &mut Image, bx: i64, (by0, by1): (i64, i64), (lo, hi): (f64, f64)) {
    for y in by0..by1 {
        let t = 1.0 - (y - by0) as f64 / (by1 - by0 - 1).max(1) as f64;
        img.rect(bx, y, bx + 24, y + 1, viridis(t));
    }
    let black = [0, 0, 0];
    img.text(bx + 30, by0, 1, &fmt_num(hi), black);
    img.text(
        bx + 30,
        (by0 + by1) / 2 - 4,
        1,
        &fmt_num(0.5 * (lo + hi)),
        black,
    );
    img.text(bx + 30, by1 - 8, 1, &fmt_num(lo), black);
}

/// The title: the option's, else field, frame, time and window; 3D frames
/// say what was drawn.
fn title(f: &FullFrame, o: &RenderOptions, z0: f64, dx: f64) -> String {
    let h = &f.particles.header;
    let mut title = o.title.clone().unwrap_or_else(|| {
        format!(
            "{}  frame {}  t = {:.4} s",
            o.field.label(),
            h.index,
            h.time
        )
    });
    if o.title.is_none() && matches!(o.field, Field::FtleBackward | Field::FtleForward) {
        let w = if o.field == Field::FtleBackward {
            &f.backward
        } else {
            &f.forward
        };
        if let Some((_, w)) = w {
            title.push_str(&format!("  |T| = {w:.4} s"));
        }
    }
    if h.dim == 3 {
        title.push_str(&match (o.threshold, o.camera) {
            (Some(t), Some([az, el])) => {
                format!("  (lambda*T > {t}, seen from azimuth {az} deg, elevation {el} deg)")
            }
            (Some(t), None) => format!("  (lambda*T > {t}, projected on x-y)"),
            (None, _) => format!("  (slice |z - {z0:.3}| < {dx:.4})"),
        });
    }
    title
}

/// Draw frame `f` with `values` (one per particle).
pub fn draw(f: &FullFrame, vals: &[f64], o: &RenderOptions) -> Image {
    let dim = f.particles.header.dim;
    let camera = o.camera_of(dim);
    let seen;
    let f = match camera {
        Some(c) => {
            seen = seen_from(f, c);
            &seen
        }
        None => f,
    };
    let p = &f.particles.records;
    let dx = spacing(f);
    let (sel, z0) = selection(f, vals, o, dx);
    let bodies = match camera {
        Some(_) => Vec::new(),
        None => on_plane(&o.bodies, dim, o, z0),
    };
    let all: Vec<usize> = (0..p.len()).filter(|&i| p[i].pos[0].is_finite()).collect();
    let (x0, y0, x1, y1) = match o.view {
        Some([a, b, c, d]) if [a, b, c, d].iter().all(|v| v.is_finite()) && c > a && d > b => {
            (a, b, c, d)
        }
        _ => extent(f, &all, &bodies, dx),
    };
    // A given window clips: what lies more than a spacing outside is not drawn.
    let inside = |i: &usize| {
        let q = p[*i].pos;
        (x0 - dx..=x1 + dx).contains(&q[0]) && (y0 - dx..=y1 + dx).contains(&q[1])
    };
    let (sel, all) = if o.view.is_some() {
        (
            sel.into_iter().filter(inside).collect(),
            all.into_iter().filter(inside).collect(),
        )
    } else {
        (sel, all)
    };
    let (lo, hi) = colour_range(&sel, vals, o, dim);
    let margin = 40u32;
    let bar_w = 150u32;
    let plot_w = o.width.saturating_sub(2 * margin + bar_w).max(100);
    let scale = f64::from(plot_w) / (x1 - x0).max(1e-12);
    let plot_h = (((y1 - y0) * scale).round() as u32).clamp(60, 4000);
    let title_h = 30u32;
    let height = (plot_h + 2 * margin + title_h).max(260);
    let mut img = Image::new(o.width, height);
    let ox = f64::from(margin);
    let oy = f64::from(margin + title_h + plot_h);
    let to_px = |q: [f64; 3]| (ox + (q[0] - x0) * scale, oy - (q[1] - y0) * scale);
    let r = (0.62 * dx * scale).max(1.0);
    // Frame of the plot area.
    let gray = [200, 200, 200];
    img.rect(
        margin as i64 - 1,
        (margin + title_h) as i64 - 1,
        (margin + plot_w) as i64 + 1,
        (margin + title_h + plot_h) as i64 + 1,
        [235, 235, 235],
    );
    draw_bodies(
        &mut img,
        &bodies,
        (x0, y0),
        (ox, oy),
        scale,
        (margin, title_h, plot_w, plot_h),
    );
    if dim == 3 && o.threshold.is_some() {
        // Context: every particle's footprint, light grey.
        for &i in &all {
            let (cx, cy) = to_px(p[i].pos);
            img.disc(cx, cy, r.max(0.7), [220, 220, 220]);
        }
    }
    // The depth range of the drawn particles (a camera view shades the
    // free surface by it: farther is lighter).
    let depth = sel
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &i| {
            (a.min(p[i].pos[2]), b.max(p[i].pos[2]))
        });
    for &i in &sel {
        let (cx, cy) = to_px(p[i].pos);
        let v = vals[i];
        let surface_only = dim == 3 && o.surface && o.threshold.is_some_and(|t| !(v > t));
        let c = if surface_only {
            surface_blue(p[i].pos[2], depth, camera.is_some())
        } else if !v.is_finite() {
            [255, 0, 255] // unmatched
        } else if dim != 3 && o.threshold.is_some_and(|t| v <= t) {
            gray
        } else {
            viridis((v - lo) / (hi - lo))
        };
        img.disc(cx, cy, r.max(0.7), c);
    }
    // Free surface: a dark dot on each free-surface particle (blue discs
    // instead where they are drawn for themselves).
    for &i in sel.iter().filter(|_| !(dim == 3 && o.surface)) {
        if p[i].flags & FREE_SURFACE != 0 {
            let (cx, cy) = to_px(p[i].pos);
            img.disc(cx, cy, (r * 0.45).max(0.8), [20, 20, 20]);
        }
    }
    for line in &o.ridges {
        for w in line.windows(2) {
            let a = to_px([w[0][0], w[0][1], 0.0]);
            let b = to_px([w[1][0], w[1][1], 0.0]);
            img.line(a, b, 2.0, [220, 20, 20]);
        }
    }
    let bx = (margin + plot_w + 30) as i64;
    let by0 = (margin + title_h) as i64;
    let by1 = ((margin + title_h + plot_h.max(200)) as i64).min(height as i64 - 20);
    draw_colour_bar(&mut img, bx, (by0, by1), (lo, hi));
    let black = [0, 0, 0];
    let title = title(f, o, z0, dx);
    let ts = if (title.len() as u32) * 16 + margin < o.width {
        2
    } else {
        1
    };
    img.text(margin as i64, 12, ts, &title, black);
    let axis = match camera {
        Some(_) => format!(
            "right {:.2}..{:.2} m   up {:.2}..{:.2} m   {}",
            x0,
            x1,
            y0,
            y1,
            if o.surface {
                "blue: free surface"
            } else {
                "dark dots: free surface"
            }
        ),
        None => format!(
            "x {:.2}..{:.2} m   y {:.2}..{:.2} m   dark dots: free surface, dark lines: walls",
            x0, x1, y0, y1
        ),
    };
    img.text(
        margin as i64,
        (height - margin / 2 - 4) as i64,
        1,
        &axis,
        black,
    );
    img
}

/// The solids as the particles are drawn: a 3D frame's bodies cut by the
/// slice's plane z = z0, or projected along z with a threshold (the
/// particles' projection); 2D bodies as they are.
fn on_plane(bodies: &[Body], dim: u32, o: &RenderOptions, z0: f64) -> Vec<Body> {
    let cut = if dim == 3 && o.threshold.is_none() {
        Cut::Section(z0)
    } else {
        Cut::Projection
    };
    bodies.iter().filter_map(|b| b.on_plane(cut)).collect()
}

/// Bodies filled grey, container walls and planes as dark lines, clipped to
/// the plot area.
fn draw_bodies(
    img: &mut Image,
    bodies: &[Body],
    (x0, y0): (f64, f64),
    (ox, oy): (f64, f64),
    scale: f64,
    (margin, title_h, plot_w, plot_h): (u32, u32, u32, u32),
) {
    let (px0, py0) = (margin as i64, (margin + title_h) as i64);
    let (px1, py1) = (px0 + plot_w as i64, py0 + plot_h as i64);
    let world = |px: i64, py: i64| {
        (
            x0 + (px as f64 + 0.5 - ox) / scale,
            y0 + (oy - py as f64 - 0.5) / scale,
        )
    };
    let to_px = |x: f64, y: f64| (ox + (x - x0) * scale, oy - (y - y0) * scale);
    let wall = [60, 60, 60];
    for b in bodies {
        match b {
            Body::Container { min, max } => {
                let (a, c) = (to_px(min[0], min[1]), to_px(max[0], max[1]));
                let (l, r) = (a.0.round() as i64, c.0.round() as i64);
                let (bot, top) = (a.1.round() as i64, c.1.round() as i64);
                let clip = |v: i64, lo: i64, hi: i64| v.clamp(lo, hi);
                // Left, right, bottom and top walls, 3 px thick, outside the box.
                img.rect(
                    clip(l - 3, px0, px1),
                    clip(top, py0, py1),
                    clip(l, px0, px1),
                    clip(bot + 3, py0, py1),
                    wall,
                );
                img.rect(
                    clip(r, px0, px1),
                    clip(top, py0, py1),
                    clip(r + 3, px0, px1),
                    clip(bot + 3, py0, py1),
                    wall,
                );
                img.rect(
                    clip(l - 3, px0, px1),
                    clip(bot, py0, py1),
                    clip(r + 3, px0, px1),
                    clip(bot + 3, py0, py1),
                    wall,
                );
                img.rect(
                    clip(l - 3, px0, px1),
                    clip(top - 3, py0, py1),
                    clip(r + 3, px0, px1),
                    clip(top, py0, py1),
                    wall,
                );
            }
            Body::Plane { point, normal } => {
                // Pixels within 1.5 px of the line, on the solid side.
                for py in py0..py1 {
                    for px in px0..px1 {
                        let (x, y) = world(px, py);
                        let d = (x - point[0]) * normal[0] + (y - point[1]) * normal[1];
                        let n = (normal[0].hypot(normal[1])).max(1e-300);
                        let dpx = d / n * scale;
                        if (-3.0..=0.0).contains(&dpx) {
                            img.set(px, py, wall);
                        }
                    }
                }
            }
            _ => {
                let Some((lo, hi)) = b.bbox() else { continue };
                let (a, c) = (to_px(lo[0], lo[1]), to_px(hi[0], hi[1]));
                let (qx0, qx1) = ((a.0.floor() as i64).max(px0), (c.0.ceil() as i64).min(px1));
                let (qy0, qy1) = ((c.1.floor() as i64).max(py0), (a.1.ceil() as i64).min(py1));
                for py in qy0..qy1 {
                    for px in qx0..qx1 {
                        let (x, y) = world(px, py);
                        if b.contains(x, y) {
                            img.set(px, py, [120, 120, 120]);
                        }
                    }
                }
            }
        }
    }
}
