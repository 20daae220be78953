//! `replay probe`: a field's time series at fixed points, interpolated from
//! the recorded particle frames after the fact.
//!
//! At a probe point x the value is [`sph_core::interp`]'s estimate, the one
//! the solver's probes use: the first-order (linear) moving-least-squares
//! fit over the fluid particles within the kernel support 2h, exact for a
//! linear field, with a Shepard fallback where the fit is ill-conditioned;
//! with no particle in the support the cell is empty. The recording has no
//! ghost particles, so a wall probe here is a one-sided linear extrapolation
//! (the solver's own probes include the ghosts).
//!
//! The kernel is the solver's Wendland C2 with the frame's recorded h.

use crate::read::{Event, RecordingReader};
use crate::ReplayError;
use glam::DVec3;
use sph_core::interp::{Fit, Interpolator};
use sph_core::kernel::WendlandC2;
use sph_core::{NeighborGrid, Periodicity};
use sph_wire::ParticleRecord;
use std::path::Path;

/// What a probe reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ProbeField {
    /// p (Pa).
    Pressure,
    /// ρ (kg/m^D).
    Density,
    /// |u| (m/s) of the interpolated velocity.
    Speed,
    /// The velocity components (m/s): D columns per point.
    Velocity,
}

impl ProbeField {
    /// Column name stems.
    fn names(self, dim: usize) -> &'static [&'static str] {
        match self {
            ProbeField::Pressure => &["p"],
            ProbeField::Density => &["rho"],
            ProbeField::Speed => &["speed"],
            ProbeField::Velocity => {
                if dim == 3 {
                    &["u", "v", "w"]
                } else {
                    &["u", "v"]
                }
            }
        }
    }
}

/// One probe series: a row per frame, a column per point and component.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeSeries {
    /// Column names, e.g. `p@(0.5,0.25)`.
    pub columns: Vec<String>,
    /// Frame times (s).
    pub times: Vec<f64>,
    /// Values per frame and column; `None` where no particle was within 2h.
    pub rows: Vec<Vec<Option<f64>>>,
    /// Values that used the Shepard fallback (ill-conditioned linear fit).
    pub shepard_fallbacks: u64,
    /// `Some(byte)` when the input was truncated.
    pub truncated_at: Option<u64>,
}

/// Parse `X,Y` or `X,Y,Z` (m).
pub fn parse_point(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{s:?}: expected X,Y or X,Y,Z in metres ({e})"))?;
    if !(2..=3).contains(&v.len()) || v.iter().any(|x| !x.is_finite()) {
        return Err(format!("{s:?}: expected X,Y or X,Y,Z as finite numbers"));
    }
    Ok([v[0], v[1], v.get(2).copied().unwrap_or(0.0)])
}

/// Parse a line probe `X0,Y0[,Z0]:X1,Y1[,Z1]:N` into its N points (ends
/// included, N ≥ 2).
pub fn parse_line(s: &str) -> Result<Vec<[f64; 3]>, String> {
    let parts: Vec<&str> = s.split(':').collect();
    let [a, b, n] = parts.as_slice() else {
        return Err(format!("{s:?}: expected A:B:N, e.g. 0.5,0:0.5,1:11"));
    };
    let (a, b) = (parse_point(a)?, parse_point(b)?);
    let n: usize = n
        .trim()
        .parse()
        .map_err(|e| format!("{s:?}: N must be a whole number ({e})"))?;
    if !(2..=10_000).contains(&n) {
        return Err(format!("{s:?}: N must be 2 to 10000, got {n}"));
    }
    Ok((0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            [0, 1, 2].map(|k| a[k] + t * (b[k] - a[k]))
        })
        .collect())
}

/// A frame's records with a cell grid over their positions (support 2h), so
/// each probe visits only the particles near it: O(N + P) per frame.
struct Indexed<'a> {
    recs: &'a [ParticleRecord],
    pos: Vec<DVec3>,
    vol: Vec<f64>,
    grid: NeighborGrid<DVec3>,
}

impl<'a> Indexed<'a> {
    fn new(recs: &'a [ParticleRecord], support: f64) -> Self {
        let pos: Vec<DVec3> = recs.iter().map(|r| DVec3::from_array(r.pos)).collect();
        let vol = recs.iter().map(|r| r.volume).collect();
        let mut grid = NeighborGrid::new(support, Periodicity::NONE);
        grid.rebuild(&pos);
        Self {
            recs,
            pos,
            vol,
            grid,
        }
    }

    fn interpolator(&self, dim: usize, kernel: WendlandC2) -> Interpolator<'_, DVec3> {
        Interpolator {
            pos: &self.pos,
            vol: &self.vol,
            grid: &self.grid,
            kernel,
            dim,
        }
    }
}

/// The interpolated value of `f` at `x` ([`sph_core::interp`], the solver's
/// probes' definition): `(value, used_shepard)`, or `None` with no particle
/// within the support.
fn interpolate(
    frame: &Indexed<'_>,
    dim: usize,
    kernel: &WendlandC2,
    x: [f64; 3],
    f: impl Fn(&ParticleRecord) -> f64,
) -> Option<(f64, bool)> {
    frame
        .interpolator(dim, *kernel)
        .value(DVec3::from_array(x), |j| f(&frame.recs[j]))
        .map(|(v, fit)| (v, fit == Fit::Shepard))
}

/// Interpolate `field` at `points` on every particle frame of `file`.
pub fn probe(
    file: &Path,
    points: &[[f64; 3]],
    field: ProbeField,
) -> Result<ProbeSeries, ReplayError> {
    if points.is_empty() {
        return Err(ReplayError::Argument(
            "no probe point: give --at X,Y[,Z] or --line A:B:N".into(),
        ));
    }
    let content = |what: String| ReplayError::Content {
        path: file.to_owned(),
        what,
    };
    let mut reader = RecordingReader::open(file)?;
    let mut s = ProbeSeries {
        columns: Vec::new(),
        times: Vec::new(),
        rows: Vec::new(),
        shepard_fallbacks: 0,
        truncated_at: None,
    };
    let mut dim = 0usize;
    let mut meta = crate::run_meta::RunMeta::default();
    while let Some(ev) = reader.next_event()? {
        if matches!(ev, Event::Metadata { .. }) {
            meta.absorb(&ev);
            meta.require_complete(file, "replay probe (kernel interpolation)")?;
            continue;
        }
        let Event::Particles(fr) = ev else { continue };
        let d = fr.header.dim as usize;
        if !(2..=3).contains(&d) || !(fr.header.h.is_finite() && fr.header.h > 0.0) {
            return Err(content(format!(
                "frame {} has dim {} and h {}: cannot interpolate",
                fr.header.index, fr.header.dim, fr.header.h
            )));
        }
        if dim == 0 {
            dim = d;
            if d == 2 {
                if let Some(p) = points.iter().find(|p| p[2] != 0.0) {
                    return Err(ReplayError::Argument(format!(
                        "probe point {p:?} has z ≠ 0 but the recording is 2D"
                    )));
                }
            }
            let names = field.names(d);
            for p in points {
                let at = if d == 2 {
                    format!("({},{})", p[0], p[1])
                } else {
                    format!("({},{},{})", p[0], p[1], p[2])
                };
                s.columns.extend(names.iter().map(|n| format!("{n}@{at}")));
            }
        }
        let kernel = WendlandC2::new(d, fr.header.h);
        let recs = Indexed::new(&fr.records, kernel.support());
        let recs = &recs;
        let mut row = Vec::with_capacity(s.columns.len());
        for &x in points {
            let mut one = |f: &dyn Fn(&ParticleRecord) -> f64| {
                let v = interpolate(recs, d, &kernel, x, f);
                if let Some((_, true)) = v {
                    s.shepard_fallbacks += 1;
                }
                v.map(|(a, _)| a)
            };
            match field {
                ProbeField::Pressure => row.push(one(&|r| r.pressure)),
                ProbeField::Density => row.push(one(&|r| r.rho)),
                ProbeField::Velocity | ProbeField::Speed => {
                    let u: Vec<Option<f64>> = (0..d).map(|k| one(&move |r| r.vel[k])).collect();
                    if field == ProbeField::Velocity {
                        row.extend(u);
                    } else {
                        row.push(
                            u.iter()
                                .try_fold(0.0, |acc, c| c.map(|c| acc + c * c))
                                .map(f64::sqrt),
                        );
                    }
                }
            }
        }
        s.times.push(fr.header.time);
        s.rows.push(row);
    }
    if s.times.is_empty() {
        return Err(content("no /particles frame to probe".into()));
    }
    s.truncated_at = reader.truncated_at();
    Ok(s)
}

impl ProbeSeries {
    /// CSV: a `t` column and one per point and component; an empty cell where
    /// no particle was within the support. Floats in shortest round-trip form.
    pub fn csv(&self) -> String {
        let mut out = String::from("t");
        for c in &self.columns {
            out.push(',');
            out.push_str(&c.replace(',', ";"));
        }
        out.push('\n');
        for (t, row) in self.times.iter().zip(&self.rows) {
            out.push_str(&t.to_string());
            for v in row {
                out.push(',');
                if let Some(v) = v {
                    out.push_str(&v.to_string());
                }
            }
            out.push('\n');
        }
        out
    }

    /// Cells without a value.
    pub fn empty_cells(&self) -> usize {
        self.rows.iter().flatten().filter(|v| v.is_none()).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(dx: f64, n: usize, f: impl Fn(f64, f64) -> f64) -> Vec<ParticleRecord> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                // Jittered lattice: the fit must not rely on symmetry.
                let jit = 0.2 * dx * (((i * 7 + j * 13) % 11) as f64 / 11.0 - 0.5);
                let (x, y) = ((i as f64 + 0.5) * dx + jit, (j as f64 + 0.5) * dx - jit);
                v.push(ParticleRecord {
                    pos: [x, y, 0.0],
                    pressure: f(x, y),
                    volume: dx * dx,
                    ..Default::default()
                });
            }
        }
        v
    }

    /// A linear field is reproduced to round-off inside, on the edge (a
    /// one-sided support, as at a wall) and at the corner; the Shepard average
    /// alone is off by O(h |∇f|) at the edge, which is why the fit is first
    /// order.
    #[test]
    fn linear_fields_are_exact_in_the_bulk_and_at_the_boundary() {
        let f = |x: f64, y: f64| 1000.0 - 9810.0 * y + 3.0 * x;
        let recs = lattice(0.02, 40, f);
        let k = WendlandC2::new(2, 0.04);
        let ix = Indexed::new(&recs, k.support());
        for x in [
            [0.4, 0.4, 0.0],
            [0.0, 0.3, 0.0],
            [0.3, 0.0, 0.0],
            [0.0, 0.0, 0.0],
        ] {
            let (v, shep) = interpolate(&ix, 2, &k, x, |r| r.pressure).unwrap();
            assert!(!shep);
            let e = (v - f(x[0], x[1])).abs();
            assert!(e < 1e-8 * 9810.0, "{x:?}: {v} vs {} ({e})", f(x[0], x[1]));
        }
        // Shepard at the bottom edge: biased upwards by about h·|∂f/∂y|.
        let (mut sw, mut swf) = (0.0, 0.0);
        for r in &recs {
            let d = (r.pos[0] - 0.3).hypot(r.pos[1]);
            let w = k.w(d) * r.volume;
            sw += w;
            swf += w * r.pressure;
        }
        assert!((swf / sw - f(0.3, 0.0)).abs() > 50.0, "Shepard bias");
    }

    #[test]
    fn outside_the_support_is_empty_and_a_lone_particle_falls_back() {
        let recs = lattice(0.02, 10, |_, _| 5.0);
        let k = WendlandC2::new(2, 0.04);
        let ix = Indexed::new(&recs, k.support());
        assert!(interpolate(&ix, 2, &k, [3.0, 3.0, 0.0], |r| r.pressure).is_none());
        let one = Indexed::new(&recs[..1], k.support());
        let x = [recs[0].pos[0] + 0.01, recs[0].pos[1], 0.0];
        assert_eq!(
            interpolate(&one, 2, &k, x, |r| r.pressure),
            Some((5.0, true))
        );
    }

    #[test]
    fn points_and_lines_parse_or_say_why() {
        assert_eq!(parse_point("0.5, 0.25"), Ok([0.5, 0.25, 0.0]));
        assert_eq!(parse_point("1,2,3"), Ok([1.0, 2.0, 3.0]));
        assert!(parse_point("1").is_err());
        assert!(parse_point("1,nan").is_err());
        assert!(parse_point("a,b").unwrap_err().contains("X,Y"));
        let l = parse_line("0,0:1,0.5:3").unwrap();
        assert_eq!(l, vec![[0.0, 0.0, 0.0], [0.5, 0.25, 0.0], [1.0, 0.5, 0.0]]);
        assert!(parse_line("0,0:1,1").is_err());
        assert!(parse_line("0,0:1,1:1").is_err());
    }
}
