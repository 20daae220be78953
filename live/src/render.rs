//! Pictures of the latest frames, drawn on the server with
//! [`sph_render::draw`] so the page only ever loads one PNG, however
//! many particles the run has.

use crate::store::{Latest, SurfaceInfo};
use sph_core::frame::flags::FREE_SURFACE;
use sph_render::draw::{self as render, Field, RenderOptions};
use sph_render::kinematics;
use sph_render::{Image, PngCompression};
use sph_scene::Body;
use sph_wire::frame::{Frame, FullFrame};
use sph_wire::{FtleRecord, ParticleRecord};
use std::sync::Arc;
use std::time::Instant;

/// What to colour the particles by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LiveField {
    /// λ⁻|T| of the newest FTLE⁽⁻⁾ frame.
    FtleBackward,
    /// λ⁺|T| of the newest FTLE⁽⁺⁾ frame (L frames behind the solver).
    FtleForward,
    /// |u| (m/s) of the newest particle frame.
    Speed,
    /// p (Pa).
    Pressure,
    /// Vorticity (1/s): ω_z in 2D, |ω| in 3D, from the corrected SPH velocity
    /// gradient over the frame's particles ([`sph_render::kinematics`]; the
    /// boundary layer within 2h of a no-slip wall is missed: walls are not in
    /// the frame).
    Vorticity,
    /// The Q-criterion ½(‖Ω‖² − ‖S‖²) (1/s²), from the same gradient.
    Q,
}

impl LiveField {
    /// Parse the `field=` query value.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "ftle_backward" | "ftle-backward" => LiveField::FtleBackward,
            "ftle_forward" | "ftle-forward" => LiveField::FtleForward,
            "speed" => LiveField::Speed,
            "pressure" => LiveField::Pressure,
            "vorticity" => LiveField::Vorticity,
            "q" => LiveField::Q,
            _ => return None,
        })
    }

    /// The query name.
    pub fn name(self) -> &'static str {
        match self {
            LiveField::FtleBackward => "ftle_backward",
            LiveField::FtleForward => "ftle_forward",
            LiveField::Speed => "speed",
            LiveField::Pressure => "pressure",
            LiveField::Vorticity => "vorticity",
            LiveField::Q => "q",
        }
    }
}

/// A picture request (the query of `/frame.png`).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameQuery {
    /// Field.
    pub field: LiveField,
    /// Fixed colour range; `None` = automatic per frame.
    pub range: Option<(f64, f64)>,
    /// Image width (px), 200..=2400.
    pub width: u32,
    /// 3D: centre of the slice |z − z0| < Δx (default: middle of the z range).
    pub slice_z: Option<f64>,
    /// 3D: draw only λT (or the field) above this, projected (the paper's Fig. 12).
    pub threshold: Option<f64>,
    /// 3D threshold view: look from `[azimuth, elevation]` in degrees
    /// (`camera=AZ,EL`; [`RenderOptions::camera`]); `None`: the x–y projection.
    pub camera: Option<[f64; 2]>,
    /// 3D threshold view: also draw the free surface, blue (`surface=1`).
    pub surface: bool,
    /// Frame the particles (`zoom=particles`) rather than the scene's
    /// domain (`zoom=domain`, the default when the scene is known).
    pub zoom_particles: bool,
    /// 2D FTLE fields: draw the LCS ridges ([`ftle::ridges`], the same
    /// extraction as `replay png --ridges`) over the particles (`ridges=1`).
    pub ridges: bool,
}

/// A bad query.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum QueryParseError {
    /// A key with a bad value.
    #[error("query key `{key}`: {expected}, got {got:?}")]
    Value {
        /// The key.
        key: &'static str,
        /// What is accepted.
        expected: &'static str,
        /// What came.
        got: String,
    },
}

fn num(key: &'static str, v: &str, expected: &'static str) -> Result<f64, QueryParseError> {
    v.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .ok_or_else(|| QueryParseError::Value {
            key,
            expected,
            got: v.to_string(),
        })
}

/// An on/off query value: `1`, `true`, `on` or `0`, `false`, `off`, empty.
fn flag(key: &'static str, v: String) -> Result<bool, QueryParseError> {
    match v.as_str() {
        "1" | "true" | "on" => Ok(true),
        "0" | "false" | "off" | "" => Ok(false),
        _ => Err(QueryParseError::Value {
            key,
            expected: "1 or 0",
            got: v,
        }),
    }
}

/// Decode `%XX` and `+` of a query component.
pub fn url_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < b.len() => {
                let hex = |c: u8| (c as char).to_digit(16);
                match (hex(b[i + 1]), hex(b[i + 2])) {
                    (Some(h), Some(l)) => {
                        out.push((h * 16 + l) as u8);
                        i += 2;
                    }
                    _ => out.push(b'%'),
                }
            }
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

impl FrameQuery {
    /// Parse `field=…&range=auto|LO,HI&w=PX&slice_z=Z0&threshold=T&camera=AZ,EL&surface=1&zoom=domain|particles` (unknown keys
    /// such as the page's cache-busting `k=` are ignored).
    pub fn parse(query: &str) -> Result<Self, QueryParseError> {
        let mut q = FrameQuery {
            field: LiveField::FtleBackward,
            range: None,
            width: 1000,
            slice_z: None,
            threshold: None,
            camera: None,
            surface: false,
            zoom_particles: false,
            ridges: false,
        };
        for kv in query.split('&').filter(|s| !s.is_empty()) {
            let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
            let v = url_decode(v);
            match k {
                "field" => {
                    q.field = LiveField::parse(&v).ok_or(QueryParseError::Value {
                        key: "field",
                        expected: "ftle_backward, ftle_forward, speed, pressure, vorticity or q",
                        got: v.clone(),
                    })?
                }
                "range" => {
                    const E: &str = "auto or LO,HI with LO < HI";
                    if v != "auto" && !v.is_empty() {
                        let (lo, hi) = v.split_once(',').ok_or(QueryParseError::Value {
                            key: "range",
                            expected: E,
                            got: v.clone(),
                        })?;
                        let (lo, hi) = (num("range", lo, E)?, num("range", hi, E)?);
                        if hi <= lo {
                            return Err(QueryParseError::Value {
                                key: "range",
                                expected: E,
                                got: v,
                            });
                        }
                        q.range = Some((lo, hi));
                    }
                }
                "w" | "width" => {
                    const E: &str = "a width in pixels, 200 to 2400";
                    let w = num("w", &v, E)?;
                    if !(200.0..=2400.0).contains(&w) {
                        return Err(QueryParseError::Value {
                            key: "w",
                            expected: E,
                            got: v,
                        });
                    }
                    q.width = w as u32;
                }
                "slice_z" if !v.is_empty() => {
                    q.slice_z = Some(num("slice_z", &v, "a z coordinate (m)")?)
                }
                "threshold" if !v.is_empty() => {
                    q.threshold = Some(num("threshold", &v, "a number")?)
                }
                "camera" if !v.is_empty() => {
                    const E: &str = "azimuth,elevation in degrees, elevation in [-90, 90]";
                    let (az, el) = v.split_once(',').ok_or(QueryParseError::Value {
                        key: "camera",
                        expected: E,
                        got: v.clone(),
                    })?;
                    let (az, el) = (num("camera", az.trim(), E)?, num("camera", el.trim(), E)?);
                    if !(el.abs() <= 90.0) {
                        return Err(QueryParseError::Value {
                            key: "camera",
                            expected: E,
                            got: v,
                        });
                    }
                    q.camera = Some([az, el]);
                }
                "surface" => q.surface = flag("surface", v)?,
                "ridges" => q.ridges = flag("ridges", v)?,
                "zoom" => {
                    q.zoom_particles = match v.as_str() {
                        "particles" => true,
                        "domain" | "" => false,
                        _ => {
                            return Err(QueryParseError::Value {
                                key: "zoom",
                                expected: "domain or particles",
                                got: v,
                            })
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(q)
    }
}

/// Why no picture could be drawn.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameRenderError {
    /// The stream has not delivered a frame (yet), or frames are too large to
    /// be copied with no client watching and the next has not arrived.
    #[error("no {0} frame yet")]
    NoFrame(&'static str),
}

/// A drawn picture.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// PNG bytes.
    pub png: Arc<Vec<u8>>,
    /// The frame index drawn.
    pub index: u64,
    /// Simulation time of the frame (s).
    pub time: f64,
    /// Wall time of drawing and encoding (ms).
    pub ms: f64,
    /// Particles in the frame.
    pub particles: usize,
}

/// An FTLE frame with the surface of the particle frame it was evaluated at.
pub type FtleWithSurface = (Arc<Frame<FtleRecord>>, Option<Arc<SurfaceInfo>>);

/// The frames a picture needs, taken under the store's lock (cheap clones of `Arc`s).
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    /// Newest particle frame.
    pub particles: Option<Arc<Frame<ParticleRecord>>>,
    /// Newest FTLE⁽⁻⁾ frame and its particle frame's surface.
    pub backward: Option<FtleWithSurface>,
    /// Newest FTLE⁽⁺⁾ frame and its particle frame's surface.
    pub forward: Option<FtleWithSurface>,
}

impl Snapshot {
    /// Take one from the store state.
    pub fn of(l: &Latest) -> Self {
        let with_surface = |f: &Option<Arc<Frame<FtleRecord>>>| {
            f.as_ref().map(|f| (f.clone(), l.surface(f.header.index)))
        };
        Self {
            particles: l.particles.clone(),
            backward: with_surface(&l.backward),
            forward: with_surface(&l.forward),
        }
    }

    /// The frame index a picture of `field` would show.
    pub fn index(&self, field: LiveField) -> Option<u64> {
        match field {
            LiveField::FtleBackward => self.backward.as_ref().map(|f| f.0.header.index),
            LiveField::FtleForward => self.forward.as_ref().map(|f| f.0.header.index),
            _ => self.particles.as_ref().map(|f| f.header.index),
        }
    }
}

/// A particle frame made of an FTLE frame's positions and ids, with the
/// free-surface flags and particle volume of the particle frame it was
/// evaluated at (when still held); velocity and pressure are NaN.
fn particles_of_ftle(f: &Frame<FtleRecord>, s: Option<&SurfaceInfo>) -> Frame<ParticleRecord> {
    let volume = s.map(|s| s.volume).unwrap_or(f64::NAN);
    sph_wire::frame::particles_from_ftle(f, volume, |id| match s {
        Some(s) if s.free_surface.contains(&id) => FREE_SURFACE,
        _ => 0,
    })
}

/// The LCS ridges of a 2D frame's FTLE values `vals` as polylines (none in
/// 3D, where they are surfaces, or when the field has no ridge): quantile
/// 0.9, at least 5 points, the defaults of `replay ridges`.
pub fn ridges_of(f: &Frame<ParticleRecord>, vals: &[f64]) -> Vec<Vec<[f64; 2]>> {
    use ftle::ridges::{extract_xy, RidgeParams};
    if f.header.dim == 3 || !(f.header.h.is_finite() && f.header.h > 0.0) {
        return Vec::new();
    }
    let dx = if f.header.dx > 0.0 {
        f.header.dx
    } else {
        0.5 * f.header.h
    };
    let pos: Vec<[f64; 3]> = f.records.iter().map(|r| r.pos).collect();
    let vol: Vec<f64> = f.records.iter().map(|r| r.volume).collect();
    extract_xy(&pos, vals, &vol, dx, &RidgeParams::new(f.header.h))
        .map(|lines| {
            lines
                .iter()
                .map(|l| l.points.iter().map(|q| [q.x, q.y]).collect())
                .collect()
        })
        .unwrap_or_default()
}

/// Vorticity of every particle of a frame ([`sph_render::kinematics`]).
pub fn vorticity(f: &Frame<ParticleRecord>) -> Vec<f64> {
    kinematics::vorticity_where(f, |_| true)
}

/// The slab `(z0, Δx)` replay's renderer draws of a 3D frame in slice mode
/// (no threshold): z0 the query's or the middle of the z range, Δx from the
/// median particle volume; `None` in 2D or threshold mode.
fn slab(p: &Frame<ParticleRecord>, q: &FrameQuery) -> Option<(f64, f64)> {
    if p.header.dim != 3 || q.threshold.is_some() {
        return None;
    }
    let mut v: Vec<f64> = p
        .records
        .iter()
        .map(|r| r.volume)
        .filter(|v| *v > 0.0)
        .collect();
    if v.is_empty() {
        return None;
    }
    let k = v.len() / 2;
    let dx = v.select_nth_unstable_by(k, f64::total_cmp).1.cbrt();
    let z0 = q.slice_z.unwrap_or_else(|| {
        let (lo, hi) = p
            .records
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
                (a.min(r.pos[2]), b.max(r.pos[2]))
            });
        0.5 * (lo + hi)
    });
    // A particle's own gradient needs its neighbours, not their values: the
    // slab of values is exactly the drawn one (a little wider is harmless).
    Some((z0, dx * 1.001))
}

/// Encode an image as PNG (fast compression: these pictures live for a second).
pub fn encode_png(img: &Image) -> Vec<u8> {
    // Writing into a Vec cannot fail for a well-formed RGB buffer.
    img.encode_png(PngCompression::Fast).unwrap_or_default()
}

/// Draw `q` from the frames of `snap`, with `bodies` as the solids, framing
/// `domain` (`[x0, y0, x1, y1]`, the scene's) unless `q` asks for the
/// particles or there is none.
pub fn render(
    snap: &Snapshot,
    q: &FrameQuery,
    bodies: &[Body],
    domain: Option<[f64; 4]>,
    vort_cache: &mut Option<(u64, LiveField, Arc<Vec<f64>>)>,
) -> Result<Rendered, FrameRenderError> {
    let t0 = Instant::now();
    let (full, vals, title) = match q.field {
        LiveField::FtleBackward | LiveField::FtleForward => {
            let (f, s) = if q.field == LiveField::FtleBackward {
                snap.backward
                    .as_ref()
                    .ok_or(FrameRenderError::NoFrame("FTLE-"))?
            } else {
                snap.forward
                    .as_ref()
                    .ok_or(FrameRenderError::NoFrame("FTLE+"))?
            };
            let lambda: Vec<f64> = f.records.iter().map(|r| r.ftle).collect();
            let w = f.header.horizon;
            let mut full = FullFrame {
                particles: particles_of_ftle(f, s.as_deref()),
                backward: None,
                forward: None,
            };
            if q.field == LiveField::FtleBackward {
                full.backward = Some((lambda, w));
            } else {
                full.forward = Some((lambda, w));
            }
            let field = if q.field == LiveField::FtleBackward {
                Field::FtleBackward
            } else {
                Field::FtleForward
            };
            let vals = render::values(&full, field).unwrap_or_default();
            (full, vals, None)
        }
        LiveField::Speed | LiveField::Pressure | LiveField::Vorticity | LiveField::Q => {
            let p = snap
                .particles
                .as_ref()
                .ok_or(FrameRenderError::NoFrame("particle"))?;
            let full = FullFrame {
                particles: (**p).clone(),
                backward: None,
                forward: None,
            };
            let (vals, title) = match q.field {
                LiveField::Speed => (render::values(&full, Field::Speed), None),
                LiveField::Pressure => (render::values(&full, Field::Pressure), None),
                field => {
                    let k = p.header.index;
                    let v = match vort_cache {
                        Some((i, f, v)) if *i == k && *f == field => v.clone(),
                        _ => {
                            let of = |want: &dyn Fn(usize) -> bool| {
                                if field == LiveField::Q {
                                    kinematics::q_criterion_where(p, want)
                                } else {
                                    kinematics::vorticity_where(p, want)
                                }
                            };
                            let v = Arc::new(match slab(p, q) {
                                // Only the slice is drawn: only its particles' values.
                                Some((z0, dz)) => of(&|i| (p.records[i].pos[2] - z0).abs() < dz),
                                None => of(&|_| true),
                            });
                            // A slice result is only good for the same slice.
                            if slab(p, q).is_none() {
                                *vort_cache = Some((k, field, v.clone()));
                            }
                            v
                        }
                    };
                    let what = match (field, p.header.dim == 3) {
                        (LiveField::Q, _) => "Q-criterion 1/s^2",
                        (_, true) => "vorticity |w| 1/s",
                        (_, false) => "vorticity w_z 1/s",
                    };
                    let title = format!("{what}  frame {k}  t = {:.4} s", p.header.time);
                    (Some((*v).clone()), Some(title))
                }
            };
            (full, vals.unwrap_or_default(), title)
        }
    };
    let mut o = RenderOptions::new(match q.field {
        LiveField::FtleBackward => Field::FtleBackward,
        LiveField::FtleForward => Field::FtleForward,
        LiveField::Pressure => Field::Pressure,
        LiveField::Vorticity => Field::Vorticity,
        LiveField::Q => Field::Q,
        LiveField::Speed => Field::Speed,
    });
    o.width = q.width;
    o.threshold = q.threshold;
    o.camera = q.camera;
    o.surface = q.surface;
    o.slice_z = q.slice_z;
    o.bodies = bodies.to_vec();
    // The domain is an x–y window; a camera view frames what it sees.
    o.view = domain.filter(|_| !q.zoom_particles && q.camera.is_none());
    if q.ridges && matches!(q.field, LiveField::FtleBackward | LiveField::FtleForward) {
        o.ridges = ridges_of(&full.particles, &vals);
    }
    o.title = title;
    // Signed fields (2D vorticity, Q) get a range symmetric about 0 from the
    // renderer (over the drawn particles).
    o.range = q.range;
    let img = render::draw(&full, &vals, &o);
    let png = encode_png(&img);
    Ok(Rendered {
        png: Arc::new(png),
        index: full.index(),
        time: full.particles.header.time,
        ms: t0.elapsed().as_secs_f64() * 1e3,
        particles: full.particles.records.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n: usize, vel: impl Fn(f64, f64) -> [f64; 3]) -> Frame<ParticleRecord> {
        let dx = 1.0 / n as f64;
        let records = (0..n * n)
            .map(|k| {
                let (x, y) = ((k % n) as f64 * dx, (k / n) as f64 * dx);
                ParticleRecord {
                    pos: [x, y, 0.0],
                    vel: vel(x, y),
                    volume: dx * dx,
                    id: k as u64,
                    ..Default::default()
                }
            })
            .collect();
        Frame {
            header: sph_wire::FrameHeader {
                h: 2.0 * dx,
                dim: 2,
                count: (n * n) as u64,
                ..Default::default()
            },
            log_time: 0,
            records,
            exact_header: true,
        }
    }

    #[test]
    fn vorticity_of_rigid_rotation_is_twice_the_rate_up_to_the_edges() {
        // u = Ω (−y, x): ω_z = 2Ω everywhere, also at the block's edges
        // (the corrected gradient is exact for linear fields).
        let f = lattice(30, |x, y| [-0.5 * y, 0.5 * x, 0.0]);
        let w = vorticity(&f);
        for (i, v) in w.iter().enumerate() {
            assert!((v - 1.0).abs() < 1e-9, "particle {i}: {v}");
        }
    }

    #[test]
    fn q_field_is_parsed_and_named() {
        assert_eq!(LiveField::parse("q"), Some(LiveField::Q));
        assert_eq!(LiveField::Q.name(), "q");
    }

    #[test]
    fn vorticity_of_pure_strain_is_zero() {
        let f = lattice(20, |x, y| [x, -y, 0.0]);
        assert!(vorticity(&f).iter().all(|v| v.abs() < 1e-9));
    }

    #[test]
    fn query_parses_field_range_width_and_rejects_bad_values() {
        let q = FrameQuery::parse("field=speed&range=0%2C2.5&w=640&k=17").unwrap();
        assert_eq!(q.field, LiveField::Speed);
        assert_eq!(q.range, Some((0.0, 2.5)));
        assert_eq!(q.width, 640);
        let q = FrameQuery::parse("").unwrap();
        assert_eq!((q.field, q.range), (LiveField::FtleBackward, None));
        let q = FrameQuery::parse("field=ftle_forward&range=auto&threshold=2&slice_z=").unwrap();
        assert_eq!(
            (q.field, q.threshold, q.slice_z),
            (LiveField::FtleForward, Some(2.0), None)
        );
        let q = FrameQuery::parse("threshold=2&camera=60%2C%2030&surface=1").unwrap();
        assert_eq!((q.camera, q.surface), (Some([60.0, 30.0]), true));
        assert_eq!(FrameQuery::parse("camera=").unwrap().camera, None);
        for bad in [
            "field=x",
            "range=3,1",
            "range=a,b",
            "range=5",
            "w=5",
            "threshold=nan",
            "camera=60",
            "camera=60,95",
            "camera=a,b",
            "surface=maybe",
        ] {
            let e = FrameQuery::parse(bad).unwrap_err();
            assert!(e.to_string().contains("query key"), "{bad}: {e}");
        }
        assert_eq!(url_decode("a%2Cb+c%zz%e2%82%ac"), "a,b c%zz\u{20ac}");
    }
}
