//! `[[probe]]`: time series sampled during a run, each at its own interval
//! (down to every step), independent of the frame output (issue 16).
//!
//! ```toml
//! [[probe]]
//! name = "sensor"          # letters, digits, `_` and `-`: the MCAP topic is /probes/<name>
//! kind = "point"           # point | line | gauge | global
//! at = [3.22, 0.12]        # point: where
//! fields = ["pressure"]    # point and line: pressure | density | velocity (default pressure)
//! interpolation = "mls"    # point and line: mls (first order, default) | shepard
//! interval = 1e-3          # seconds between samples, or `every_step = true`
//!
//! [[probe]]
//! name = "profile"
//! kind = "line"
//! from = [0.5, 0.0]
//! to = [0.5, 1.0]
//! points = 21              # ends included
//! fields = ["velocity"]
//! every_step = true
//!
//! [[probe]]
//! name = "gauge"
//! kind = "gauge"           # free-surface elevation along a vertical segment
//! from = [2.0, 0.0]        # bottom end
//! to = [2.0, 1.0]          # top end (same coordinates but the last, vertical one)
//! interval = 0.01
//!
//! [[probe]]
//! name = "energy"
//! kind = "global"          # kinetic and potential energy, mass, count, body forces
//! interval = 0.01
//! ```
//!
//! What each kind reports ([`Probe::columns`]) is defined here once, for the
//! solver that samples, the recorder that writes the topics and replay that
//! exports them.

use serde::Deserialize;

/// What a probe measures.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ProbeKind {
    /// Fields at one point.
    Point,
    /// Fields at `points` points evenly spaced from `from` to `to`.
    Line,
    /// The free-surface elevation along a vertical segment (wave gauge).
    Gauge,
    /// Whole-domain series: kinetic and potential energy, fluid mass, particle
    /// count, and the fluid force and torque on each body.
    Global,
}

/// A field a point or line probe interpolates.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ProbeField {
    /// Pressure p (Pa).
    Pressure,
    /// Density ρ (kg/m^D).
    Density,
    /// Velocity, one column per component (m/s).
    Velocity,
}

/// How a point or line probe interpolates (`interpolation = …`).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ProbeInterpolation {
    /// First-order moving least squares, Shepard where ill-conditioned (the default).
    #[default]
    Mls,
    /// The Shepard (zeroth-order) average Σ W ΔV f / Σ W ΔV: biased by
    /// about h·|∇f| where the support is one-sided, but a convex average of
    /// the particle values, so it never amplifies them.
    Shepard,
}

/// One `[[probe]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Probe {
    /// Unique name; the MCAP topic is `/probes/<name>`.
    pub name: String,
    /// What it measures.
    pub kind: ProbeKind,
    /// Point probe: where (m), `dim` numbers.
    #[serde(default)]
    pub at: Option<Vec<f64>>,
    /// Line and gauge probes: first end (the gauge's bottom).
    #[serde(default)]
    pub from: Option<Vec<f64>>,
    /// Line and gauge probes: second end (the gauge's top).
    #[serde(default)]
    pub to: Option<Vec<f64>>,
    /// Line probe: number of points, ends included (2 to 10 000).
    #[serde(default)]
    pub points: Option<usize>,
    /// Point and line probes: the fields (default `["pressure"]`).
    #[serde(default)]
    pub fields: Option<Vec<ProbeField>>,
    /// Seconds between samples: a sample is taken at t = 0 and at the end of
    /// the first step that reaches each multiple (the sample carries its own
    /// time; the step is not shortened to land on it).
    #[serde(default)]
    pub interval: Option<f64>,
    /// Sample at the end of every step (instead of `interval`).
    #[serde(default)]
    pub every_step: bool,
    /// Point and line probes: `"mls"` (default) or `"shepard"`.
    #[serde(default)]
    pub interpolation: ProbeInterpolation,
}

/// Most points of a line probe.
pub const MAX_LINE_POINTS: usize = 10_000;

/// Most probes in one scene.
pub const MAX_PROBES: usize = 256;

/// One named series of a probe sample: a scalar, or one value per point of a
/// line probe (`len` > 1).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Column {
    /// Name, e.g. `p`, `u`, `elevation`, `kinetic_energy`, `body1_fx`.
    pub name: String,
    /// Values per sample (1, or the line probe's point count).
    pub len: usize,
}

impl Probe {
    /// The fields of a point or line probe (`["pressure"]` by default).
    pub fn fields(&self) -> Vec<ProbeField> {
        self.fields
            .clone()
            .unwrap_or_else(|| vec![ProbeField::Pressure])
    }

    /// The points a point or line probe samples, padded to 3 (z = 0 in 2D).
    pub fn sample_points(&self) -> Vec<[f64; 3]> {
        let pad = |v: &[f64]| [0, 1, 2].map(|k| v.get(k).copied().unwrap_or(0.0));
        match self.kind {
            ProbeKind::Point => self.at.as_deref().map(pad).into_iter().collect(),
            ProbeKind::Line => {
                let (Some(a), Some(b)) = (self.from.as_deref(), self.to.as_deref()) else {
                    return Vec::new();
                };
                let (a, b) = (pad(a), pad(b));
                let n = self.points.unwrap_or(2).max(2);
                (0..n)
                    .map(|i| {
                        let t = i as f64 / (n - 1) as f64;
                        [0, 1, 2].map(|k| a[k] + t * (b[k] - a[k]))
                    })
                    .collect()
            }
            ProbeKind::Gauge | ProbeKind::Global => Vec::new(),
        }
    }

    /// The series of each sample, in the order the values travel: for point
    /// and line probes the fields in the order given (velocity as `u`, `v`
    /// and in 3D `w`), each of the line's point count; `elevation` for a
    /// gauge; for a global probe `kinetic_energy`, `potential_energy`,
    /// `mass`, `count`, then per body (the scene's solid index `k`)
    /// `body<k>_fx`, `_fy` (`_fz` in 3D) and `_torque` (the z torque in 2D;
    /// `_tx`, `_ty`, `_tz` in 3D).
    pub fn columns(&self, dim: usize, bodies: &[usize]) -> Vec<Column> {
        let n = self.sample_points().len();
        let one = |s: &str, len: usize| Column {
            name: s.to_string(),
            len,
        };
        match self.kind {
            ProbeKind::Point | ProbeKind::Line => {
                let mut out = Vec::new();
                for f in self.fields() {
                    match f {
                        ProbeField::Pressure => out.push(one("p", n)),
                        ProbeField::Density => out.push(one("rho", n)),
                        ProbeField::Velocity => {
                            for c in ["u", "v", "w"].iter().take(dim) {
                                out.push(one(c, n));
                            }
                        }
                    }
                }
                out
            }
            ProbeKind::Gauge => vec![one("elevation", 1)],
            ProbeKind::Global => {
                let mut out: Vec<Column> = ["kinetic_energy", "potential_energy", "mass", "count"]
                    .iter()
                    .map(|s| one(s, 1))
                    .collect();
                for k in bodies {
                    let comps: &[&str] = if dim == 3 {
                        &["fx", "fy", "fz", "tx", "ty", "tz"]
                    } else {
                        &["fx", "fy", "torque"]
                    };
                    for c in comps {
                        out.push(one(&format!("body{k}_{c}"), 1));
                    }
                }
                out
            }
        }
    }

    /// Values per sample: the sum of the column lengths.
    pub fn width(&self, dim: usize, bodies: &[usize]) -> usize {
        self.columns(dim, bodies).iter().map(|c| c.len).sum()
    }

    /// Check the probe (`i` its index in the list) against the scene's
    /// dimension and domain: (key, message) on error.
    pub fn validate(
        &self,
        i: usize,
        dim: usize,
        domain: (&[f64], &[f64]),
    ) -> Result<(), (String, String)> {
        let key = |k: &str| format!("probe[{i}].{k}");
        let err = |k: &str, m: String| Err((key(k), m));
        if self.name.is_empty()
            || self.name.len() > 64
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return err(
                "name",
                format!(
                    "expected 1 to 64 letters, digits, `_` or `-` (it names the MCAP topic /probes/<name>), found {:?}",
                    self.name
                ),
            );
        }
        match (self.interval, self.every_step) {
            (Some(_), true) => {
                return err(
                    "interval",
                    "give `interval` or `every_step = true`, not both".into(),
                )
            }
            (None, false) => {
                return err(
                    "interval",
                    "missing: give `interval` (s) or `every_step = true`".into(),
                )
            }
            (Some(t), false) if !(t.is_finite() && t > 0.0) => {
                return err(
                    "interval",
                    format!("expected a positive time (s), found {t}"),
                )
            }
            _ => {}
        }
        let inside = |k: &str, v: &Option<Vec<f64>>| -> Result<(), (String, String)> {
            let Some(v) = v else {
                return err(k, format!("missing: a {:?} probe needs `{k}`", self.kind));
            };
            if v.len() != dim || v.iter().any(|x| !x.is_finite()) {
                return err(
                    k,
                    format!("expected {dim} finite numbers (dim = {dim}), found {v:?}"),
                );
            }
            let (lo, hi) = domain;
            if v.iter()
                .zip(lo.iter().zip(hi))
                .any(|(x, (l, h))| x < l || x > h)
            {
                return err(k, format!("{v:?} is outside the domain {lo:?} .. {hi:?}"));
            }
            Ok(())
        };
        let unused = |k: &str, present: bool| -> Result<(), (String, String)> {
            if present {
                return err(k, format!("not used by a {:?} probe", self.kind));
            }
            Ok(())
        };
        if matches!(self.kind, ProbeKind::Gauge | ProbeKind::Global) {
            unused(
                "interpolation",
                self.interpolation != ProbeInterpolation::Mls,
            )?;
        }
        match self.kind {
            ProbeKind::Point => {
                inside("at", &self.at)?;
                unused("from", self.from.is_some())?;
                unused("to", self.to.is_some())?;
                unused("points", self.points.is_some())?;
            }
            ProbeKind::Line | ProbeKind::Gauge => {
                inside("from", &self.from)?;
                inside("to", &self.to)?;
                unused("at", self.at.is_some())?;
                if self.from == self.to {
                    return err("to", "expected a segment: `to` equals `from`".into());
                }
            }
            ProbeKind::Global => {
                for (k, p) in [
                    ("at", self.at.is_some()),
                    ("from", self.from.is_some()),
                    ("to", self.to.is_some()),
                    ("points", self.points.is_some()),
                    ("fields", self.fields.is_some()),
                ] {
                    unused(k, p)?;
                }
            }
        }
        match self.kind {
            ProbeKind::Line => match self.points {
                Some(n) if (2..=MAX_LINE_POINTS).contains(&n) => {}
                Some(n) => {
                    return err(
                        "points",
                        format!("expected 2 to {MAX_LINE_POINTS}, found {n}"),
                    )
                }
                None => return err("points", "missing: a line probe needs `points`".into()),
            },
            ProbeKind::Gauge => {
                unused("points", self.points.is_some())?;
                unused("fields", self.fields.is_some())?;
                let (a, b) = (self.from.as_deref(), self.to.as_deref());
                if let (Some(a), Some(b)) = (a, b) {
                    let d = dim - 1;
                    if a[..d] != b[..d] || b[d] <= a[d] {
                        return err(
                            "to",
                            format!(
                                "a gauge is vertical: `to` must equal `from` except in the last coordinate, and lie above it (found from {a:?}, to {b:?})"
                            ),
                        );
                    }
                }
            }
            _ => {}
        }
        if let Some(f) = &self.fields {
            if f.is_empty() {
                return err("fields", "expected at least one field".into());
            }
            if (1..f.len()).any(|k| f[..k].contains(&f[k])) {
                return err("fields", format!("a field is listed twice: {f:?}"));
            }
        }
        Ok(())
    }
}

impl crate::Scene {
    /// The scene's bodies (solids other than containers and planes), as
    /// indices into `[[solid]]`.
    pub fn body_indices(&self) -> Vec<usize> {
        self.solids
            .iter()
            .enumerate()
            .filter(|(_, s)| {
                !matches!(
                    s.shape,
                    crate::Shape::Container { .. } | crate::Shape::Plane { .. }
                )
            })
            .map(|(i, _)| i)
            .collect()
    }

    /// Each probe's name and layout (column name and length, in the order
    /// its values travel): one definition for the solver, the recorder and
    /// replay.
    pub fn probe_layouts(&self) -> Vec<(String, Vec<(String, usize)>)> {
        let bodies = self.body_indices();
        self.probes
            .iter()
            .map(|p| {
                let cols = p.columns(self.dim, &bodies);
                (
                    p.name.clone(),
                    cols.into_iter().map(|c| (c.name, c.len)).collect(),
                )
            })
            .collect()
    }
}

/// Check the list: each probe, unique names, at most [`MAX_PROBES`].
pub fn validate_all(
    probes: &[Probe],
    dim: usize,
    domain: (&[f64], &[f64]),
) -> Result<(), (String, String)> {
    if probes.len() > MAX_PROBES {
        return Err((
            "probe".into(),
            format!("at most {MAX_PROBES} probes, found {}", probes.len()),
        ));
    }
    for (i, p) in probes.iter().enumerate() {
        p.validate(i, dim, domain)?;
        if probes[..i].iter().any(|q| q.name == p.name) {
            return Err((
                format!("probe[{i}].name"),
                format!(
                    "{:?} is used by an earlier probe: names must be unique",
                    p.name
                ),
            ));
        }
    }
    Ok(())
}

/// When each probe of a run is due: at t = 0, then at the end of the first
/// step that reaches each multiple of its interval (or every step).
#[derive(Clone, Debug)]
pub struct Schedule {
    next: Vec<Option<f64>>,
    intervals: Vec<Option<f64>>,
}

impl Schedule {
    /// The schedule of `probes` from t = 0 (every probe due first at t = 0).
    pub fn new(probes: &[Probe]) -> Self {
        let intervals: Vec<Option<f64>> = probes
            .iter()
            .map(|p| if p.every_step { None } else { p.interval })
            .collect();
        Schedule {
            next: vec![Some(0.0); probes.len()],
            intervals,
        }
    }

    /// The probes due at time `t` (in list order); advances their next due
    /// time past `t`. A probe with every-step sampling is always due.
    pub fn due(&mut self, t: f64, out: &mut Vec<usize>) {
        out.clear();
        for (k, (next, every)) in self.next.iter_mut().zip(&self.intervals).enumerate() {
            match (every, next.as_mut()) {
                (None, _) => out.push(k),
                (Some(dt), Some(n)) if t >= *n * (1.0 - 1e-12) - 1e-300 => {
                    out.push(k);
                    // The next multiple of the interval strictly after t.
                    let m = (t / dt * (1.0 + 1e-12)).floor() + 1.0;
                    *n = m * dt;
                }
                _ => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Vec<Probe> {
        #[derive(Deserialize)]
        struct W {
            probe: Vec<Probe>,
        }
        toml::from_str::<W>(text).unwrap().probe
    }

    const DOM: (&[f64], &[f64]) = (&[0.0, 0.0], &[4.0, 2.0]);

    #[test]
    fn kinds_parse_and_report_their_columns() {
        let p = parse(
            r#"
            [[probe]]
            name = "s"
            kind = "point"
            at = [1.0, 0.5]
            fields = ["pressure", "velocity"]
            interval = 0.01
            [[probe]]
            name = "l"
            kind = "line"
            from = [1.0, 0.0]
            to = [1.0, 1.0]
            points = 5
            every_step = true
            [[probe]]
            name = "g"
            kind = "gauge"
            from = [2.0, 0.0]
            to = [2.0, 1.5]
            interval = 0.1
            [[probe]]
            name = "e"
            kind = "global"
            interval = 0.1
            "#,
        );
        assert!(validate_all(&p, 2, DOM).is_ok());
        let names = |c: Vec<Column>| {
            c.iter()
                .map(|c| (c.name.clone(), c.len))
                .collect::<Vec<_>>()
        };
        assert_eq!(
            names(p[0].columns(2, &[])),
            vec![("p".into(), 1), ("u".into(), 1), ("v".into(), 1)]
        );
        assert_eq!(names(p[1].columns(2, &[])), vec![("p".into(), 5)]);
        assert_eq!(p[1].sample_points()[2], [1.0, 0.5, 0.0]);
        assert_eq!(names(p[2].columns(2, &[])), vec![("elevation".into(), 1)]);
        assert_eq!(p[3].width(2, &[1]), 4 + 3);
        assert_eq!(p[3].columns(2, &[1])[4].name, "body1_fx");
    }

    #[test]
    fn bad_probes_name_the_key() {
        let bad = |text: &str| {
            let p = parse(text);
            validate_all(&p, 2, DOM).unwrap_err().0
        };
        let base = "[[probe]]\nname = \"a\"\nkind = \"point\"\n";
        assert_eq!(
            bad(&format!("{base}at = [1.0, 0.5]\n")),
            "probe[0].interval"
        );
        // Interpolation is for point and line probes only.
        assert_eq!(
            bad("[[probe]]\nname = \"g\"\nkind = \"global\"\ninterval = 0.1\ninterpolation = \"shepard\"\n"),
            "probe[0].interpolation"
        );
        let ok = parse(&format!(
            "{base}at = [1.0, 0.5]\ninterval = 0.1\ninterpolation = \"shepard\"\n"
        ));
        assert_eq!(ok[0].interpolation, ProbeInterpolation::Shepard);
        assert!(validate_all(&ok, 2, DOM).is_ok());
        assert_eq!(
            bad(&format!(
                "{base}at = [1.0, 0.5]\ninterval = 0.1\nevery_step = true\n"
            )),
            "probe[0].interval"
        );
        assert_eq!(
            bad(&format!("{base}at = [9.0, 0.5]\ninterval = 0.1\n")),
            "probe[0].at"
        );
        assert_eq!(
            bad(&format!("{base}at = [1.0]\ninterval = 0.1\n")),
            "probe[0].at"
        );
        assert_eq!(
            bad(&format!("{base}interval = -1.0\nat = [1.0, 0.5]\n")),
            "probe[0].interval"
        );
        assert_eq!(
            bad("[[probe]]\nname = \"a b\"\nkind = \"global\"\ninterval = 1.0\n"),
            "probe[0].name"
        );
        assert_eq!(
            bad("[[probe]]\nname = \"g\"\nkind = \"gauge\"\nfrom = [1.0, 0.0]\nto = [1.5, 1.0]\ninterval = 1.0\n"),
            "probe[0].to"
        );
        assert_eq!(
            bad("[[probe]]\nname = \"l\"\nkind = \"line\"\nfrom = [1.0, 0.0]\nto = [1.5, 1.0]\ninterval = 1.0\n"),
            "probe[0].points"
        );
        assert_eq!(
            bad("[[probe]]\nname = \"a\"\nkind = \"global\"\ninterval = 1.0\n[[probe]]\nname = \"a\"\nkind = \"global\"\ninterval = 1.0\n"),
            "probe[1].name"
        );
    }

    #[test]
    fn the_schedule_samples_at_zero_and_after_each_multiple() {
        let p = parse(
            "[[probe]]\nname = \"a\"\nkind = \"global\"\ninterval = 0.1\n[[probe]]\nname = \"b\"\nkind = \"global\"\nevery_step = true\n",
        );
        let mut s = Schedule::new(&p);
        let mut due = Vec::new();
        let mut hits = Vec::new();
        // Steps of 0.03 s: the first step end at or after 0.1, 0.2, … samples.
        for i in 0..=20 {
            let t = 0.03 * i as f64;
            s.due(t, &mut due);
            assert!(due.contains(&1));
            if due.contains(&0) {
                hits.push(i);
            }
        }
        assert_eq!(hits, vec![0, 4, 7, 10, 14, 17, 20]);
        // A step longer than the interval samples once, not once per multiple.
        s.due(1.0, &mut due);
        assert_eq!(due, vec![0, 1]);
        s.due(1.05, &mut due);
        assert_eq!(due, vec![1]);
    }
}
