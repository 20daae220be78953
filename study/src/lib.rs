//! `study`: what accuracy costs in time. Sweeps the knobs a user turns
//! and measures, per setting, the error against an exact, published or
//! self-convergence reference and the wall time on this machine:
//!
//! - SPH resolution × integrator × h/Δx on Taylor–Green decay (`tgv`) and the
//!   dam-break front (`dam-break` against Koshizuka & Oka, `dam-break-self`
//!   against the finest run of the same setting);
//! - FTLE particle resolution × kernel radius, FTLE⁽⁻⁾ alone vs both
//!   directions, on exact oracles ([`ftle`] submodule);
//! - output interval: the double gyre's FTLE ridge in time, and the solver's
//!   steps/s under the real `launch` pipeline ([`interval`]);
//! - f32 against f64 positions for the FTLE operator ([`precision`]).
//!
//! It writes `study.md`, `study.csv` and `study.png` (log–log error against
//! wall time, Pareto front marked) and ends with the recommended defaults,
//! chosen by the rule of [`knee`].
//!
//! It drives the solver library ([`sph_solver::Simulation`]), the FTLE
//! operator ([`ftle::FtleEvaluator`]) and, for the throughput rows, the
//! `launch` binary; the reference data it shares with the solver's tests are
//! in [`sph_solver::validation`].
#![warn(missing_docs)]

mod ftle_sweep;
mod interval;
mod precision;
mod window;

use anyhow::Context;
use clap::Args;
use glam::DVec2;
use sph_core::{FrameSink, FrameView, SinkWriteError};
use sph_render::plot::{Marker, Panel, Series, PALETTE};
use sph_solver::scene::{Integrator, PairGeometry, Scene};
use sph_solver::validation::{interp, KOSHIZUKA_OKA};
use sph_solver::Simulation;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The `study` command line.
#[derive(Debug, clap::Parser)]
#[command(
    name = "study",
    version,
    about = "Accuracy against wall time: error vs reference for each knob setting"
)]
pub struct Cli {
    /// What to run.
    #[command(flatten)]
    pub study: StudyArgs,
    /// Rayon worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Entry point of the `study` binary.
pub fn main_with(cli: Cli) -> anyhow::Result<()> {
    if let Some(t) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()?;
    }
    run(&cli.study)
}

/// Options of `study`.
#[derive(Debug, Args, Clone)]
pub struct StudyArgs {
    /// Coarse grids and short end times (about a minute on 2 cores) instead
    /// of the full sweep (about 12 CPU-minutes: 20 min wall on a shared
    /// 2-core machine).
    #[arg(long)]
    pub quick: bool,
    /// Output folder for study.md, study.csv and study.png.
    #[arg(short = 'o', long = "out", default_value = "study")]
    pub out: PathBuf,
    /// Run only these sweeps (comma-separated): tgv, dam-break, ftle,
    /// ftle-window, ftle-interval, launch, f32. Default: all.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
}

/// One measured setting.
#[derive(Clone, Debug)]
pub struct StudyPoint {
    /// Benchmark (one plot panel), one of [`BENCHES`].
    pub bench: &'static str,
    /// Knob family (one curve): e.g. `rk4 h/dx=2`.
    pub family: String,
    /// The swept value ([`Bench::knob`]): Δx for resolution sweeps, the output
    /// interval (s) for `ftle-interval`, λT or the window T for `f32-*`.
    pub setting: f64,
    /// Particles (fluid particles for SPH).
    pub particles: usize,
    /// |error| against the reference (relative for TGV and the dam break,
    /// absolute max |λ − λ_exact| for the FTLE oracles; see the notes).
    pub error: f64,
    /// The signed error where it has a sign (TGV, dam break), used to tell a
    /// converging family from one whose error crosses zero.
    pub signed: Option<f64>,
    /// Wall time of the run (SPH), of one frame's evaluation (FTLE oracles,
    /// `f32-*`) or FTLE wall time per simulated second (`ftle-interval`), s.
    pub wall: f64,
}

impl StudyPoint {
    /// A point without a signed error.
    pub fn new(
        bench: &'static str,
        family: String,
        setting: f64,
        particles: usize,
        error: f64,
        wall: f64,
    ) -> Self {
        StudyPoint {
            bench,
            family,
            setting,
            particles,
            error,
            signed: None,
            wall,
        }
    }
}

/// One run of the solver under `launch` (or alone) for the throughput sweep.
#[derive(Clone, Debug)]
pub struct RateRow {
    /// Scene (`dam-break` = default.toml, `double-gyre`).
    pub scene: String,
    /// `launch` or `solver alone`.
    pub mode: String,
    /// Output interval (s); NaN for the scene's own.
    pub interval: f64,
    /// Frames the solver wrote.
    pub frames: u64,
    /// Solver steps.
    pub steps: u64,
    /// The solver's own wall time (s).
    pub solver_wall: f64,
    /// Wall time of the whole command (s), start-up included.
    pub wall: f64,
}

impl RateRow {
    /// Solver steps per second of its own wall time.
    pub fn steps_per_s(&self) -> f64 {
        self.steps as f64 / self.solver_wall.max(1e-9)
    }
}

/// The knee of one benchmark.
#[derive(Clone, Debug, PartialEq)]
pub enum Knee {
    /// Index (into the benchmark's points) of the recommended setting, and why.
    At(usize, String),
    /// No defensible setting, and why.
    NotDetermined(String),
}

/// A finished study.
#[derive(Clone, Debug, Default)]
pub struct StudyReport {
    /// Every setting that produced a finite error.
    pub points: Vec<StudyPoint>,
    /// Throughput runs under `launch` (empty when the binary is missing).
    pub rates: Vec<RateRow>,
    /// Settings that failed (diverged runs), with the reason.
    pub failures: Vec<String>,
    /// The choices made (end times, references, error measures).
    pub notes: Vec<String>,
    /// The knee of each benchmark that has one, in [`BENCHES`] order.
    pub knees: Vec<(&'static str, Knee)>,
    /// The recommended-defaults line.
    pub recommended: String,
    /// Total wall time of the study, s.
    pub total_wall: f64,
}

impl StudyReport {
    /// The points of one benchmark.
    pub fn bench(&self, bench: &str) -> Vec<&StudyPoint> {
        self.points.iter().filter(|p| p.bench == bench).collect()
    }
}

const TGV: &str = sph_scene::shipped::TAYLOR_GREEN_2D;
const DAM: &str = sph_scene::shipped::DAM_BREAK_2D;
const DOUBLE_GYRE: &str = sph_scene::shipped::DOUBLE_GYRE_2D;
const DEFAULT_SCENE: &str = sph_scene::shipped::DEFAULT;

/// The time-stepping schemes of the study: dual time stepping with frozen
/// pairs (the default) and with moving ones (`[time] pair_geometry`).
const INTEGRATORS: [(Integrator, PairGeometry, &str); 4] = [
    (Integrator::Rk4, PairGeometry::Frozen, "rk4"),
    (Integrator::Symplectic, PairGeometry::Frozen, "symplectic"),
    (Integrator::Dual, PairGeometry::Frozen, "dual"),
    (Integrator::Dual, PairGeometry::Moving, "dual-moving"),
];
const H_RATIOS: [f64; 2] = [2.0, 1.3];

struct FnSink<F>(F);

impl<F: FnMut(&FrameView<'_, DVec2>)> FrameSink<DVec2> for FnSink<F> {
    fn write(&mut self, f: &FrameView<'_, DVec2>) -> Result<(), SinkWriteError> {
        (self.0)(f);
        Ok(())
    }
}

/// Run a 2D scene, calling `f` on every frame; returns the wall time.
fn run_scene(scene: Scene, f: impl FnMut(&FrameView<'_, DVec2>)) -> anyhow::Result<(f64, usize)> {
    let mut sim = Simulation::<DVec2>::new(scene);
    let n = sim.fields.n_fluid;
    let mut sink = FnSink(f);
    let mut sinks: Vec<&mut dyn FrameSink<DVec2>> = vec![&mut sink];
    let s = sim.run(&mut sinks, &mut |_| {})?;
    Ok((s.wall, n))
}

fn tgv_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    let base = Scene::parse(TGV, Path::new("taylor_green_2d.toml"))?;
    // t = 0.1: past t ≈ 0.15 the KE error at these grids is dominated by a
    // particle-disorder transient and is not monotone in Δx (measured: at
    // t = 0.5, h/Δx = 2, 7.6%, 10.5%, 0.46% at 1/20, 1/40, 1/80).
    let end = 0.1;
    let ns: &[usize] = if quick {
        &[20, 40, 80]
    } else {
        &[20, 40, 80, 160]
    };
    let re = 100.0;
    let exact = (-16.0 * std::f64::consts::PI.powi(2) * end / re).exp();
    rep.notes.push(format!(
        "tgv: Taylor-Green, Re = 100, to t = {end}; error = |KE(t)/KE(0) - exp(-16 pi^2 t/Re)| / exact (signed error kept to detect a zero crossing); Δx = 1/{ns:?}"
    ));
    for (integ, pairs, iname) in INTEGRATORS {
        for hr in H_RATIOS {
            for &n in ns {
                let mut s = base.clone();
                s.resolution.dx = 1.0 / n as f64;
                s.resolution.h_over_dx = hr;
                s.time.integrator = integ;
                s.time.pair_geometry = pairs;
                s.time.end = end;
                s.time.output_interval = end;
                let mut ke = Vec::new();
                let family = format!("{iname} h/dx={hr}");
                let r = run_scene(s, |f| {
                    ke.push(
                        (0..f.pos.len())
                            .map(|i| 0.5 * f.rho[i] * f.volume[i] * f.vel[i].length_squared())
                            .sum::<f64>(),
                    )
                });
                match r {
                    Ok((wall, np)) if ke.len() >= 2 => {
                        let signed = (ke[ke.len() - 1] / ke[0] - exact) / exact;
                        let mut p =
                            StudyPoint::new("tgv", family, 1.0 / n as f64, np, signed.abs(), wall);
                        p.signed = Some(signed);
                        push(rep, p);
                    }
                    Ok(_) => rep
                        .failures
                        .push(format!("tgv {family} 1/{n}: no final frame")),
                    Err(e) => rep.failures.push(format!("tgv {family} 1/{n}: {e}")),
                }
            }
        }
    }
    Ok(())
}

fn push(rep: &mut StudyReport, p: StudyPoint) {
    if p.error.is_finite() {
        rep.points.push(p);
    } else {
        rep.failures.push(format!(
            "{} {} {}: non-finite error",
            p.bench,
            p.family,
            fmt_setting(p.bench, p.setting)
        ));
    }
}

fn dam_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    let base = Scene::parse(DAM, Path::new("dam_break_2d.toml"))?;
    let dxs: &[f64] = if quick {
        &[0.1, 0.05, 0.025]
    } else {
        &[0.1, 0.05, 0.025, 0.0125]
    };
    let s2g = (2.0 * 9.81f64).sqrt();
    // --quick stops at T = 1.2 (the first 3 points) to stay near a minute.
    let t_max = if quick { 1.2 } else { 2.5 };
    let data: Vec<(f64, f64)> = KOSHIZUKA_OKA
        .iter()
        .copied()
        .filter(|p| p.0 <= t_max)
        .collect();
    // Self-convergence instants: T = 0.4, 0.5, …, t_max.
    let self_t: Vec<f64> = (4..=(t_max * 10.0).round() as usize)
        .map(|k| k as f64 / 10.0)
        .collect();
    rep.notes.push(format!(
        "dam-break: 2D dam break (L = 1 m) to T = t sqrt(2g/L) = {t_max}; error = mean |Z_sph - Z_exp| / Z_exp over the {} Koshizuka & Oka (1996) points with T <= {t_max} (signed: mean of (Z_sph - Z_exp)/Z_exp); Δx = {dxs:?} m{}",
        data.len(),
        if quick { "; --quick: rk4 h/dx=2, symplectic and both duals h/dx=1.3 only" } else { "" }
    ));
    rep.notes.push(format!(
        "dam-break-self: the same runs against the finest run ({} m) of the same integrator and h/Δx: mean |Z - Z_finest| / Z_finest over T = 0.4, 0.5, ..., {t_max} (self-convergence: what the scheme converges to, which leads the experiment; see dam-break)",
        dxs[dxs.len() - 1]
    ));
    for (integ, pairs, iname) in INTEGRATORS {
        for hr in H_RATIOS {
            // --quick: rk4 h/dx=2, symplectic and both duals h/dx=1.3.
            if quick && (integ == Integrator::Rk4) != (hr == 2.0) {
                continue;
            }
            let family = format!("{iname} h/dx={hr}");
            // (Δx, particles, wall s, front history (T, Z)) per finished run.
            type Run = (f64, usize, f64, Vec<(f64, f64)>);
            let mut runs: Vec<Run> = Vec::new();
            for &dx in dxs {
                let mut s = base.clone();
                s.resolution.dx = dx;
                s.resolution.h_over_dx = hr;
                s.time.integrator = integ;
                s.time.pair_geometry = pairs;
                s.time.end = t_max / s2g + 0.01;
                s.time.output_interval = 0.005;
                let mut hist = Vec::new();
                let r = run_scene(s, |f| {
                    let x = f.pos.iter().map(|p| p.x).fold(0.0, f64::max);
                    hist.push((f.time * s2g, x));
                });
                match r {
                    Ok((wall, np)) => {
                        let rel: Vec<f64> = data
                            .iter()
                            .map(|&(t, z)| (interp(&hist, t) - z) / z)
                            .collect();
                        let signed = rel.iter().sum::<f64>() / rel.len() as f64;
                        let abs = rel.iter().map(|e| e.abs()).sum::<f64>() / rel.len() as f64;
                        let mut p = StudyPoint::new("dam-break", family.clone(), dx, np, abs, wall);
                        p.signed = Some(signed);
                        push(rep, p);
                        runs.push((dx, np, wall, hist));
                    }
                    Err(e) => rep
                        .failures
                        .push(format!("dam-break {family} dx={dx}: {e}")),
                }
            }
            // Self-convergence against the finest run of this family.
            let Some((fdx, _, _, fine)) = runs.last() else {
                continue;
            };
            if *fdx != dxs[dxs.len() - 1] {
                rep.failures.push(format!(
                    "dam-break-self {family}: finest run missing, no reference"
                ));
                continue;
            }
            for (dx, np, wall, hist) in &runs[..runs.len() - 1] {
                let rel: Vec<f64> = self_t
                    .iter()
                    .map(|&t| {
                        let z = interp(fine, t);
                        (interp(hist, t) - z) / z
                    })
                    .collect();
                let signed = rel.iter().sum::<f64>() / rel.len() as f64;
                let abs = rel.iter().map(|e| e.abs()).sum::<f64>() / rel.len() as f64;
                let mut p = StudyPoint::new("dam-break-self", family.clone(), *dx, *np, abs, *wall);
                p.signed = Some(signed);
                push(rep, p);
            }
        }
    }
    Ok(())
}

/// Below this error all settings are equal (round-off of the exact oracles).
const ERROR_FLOOR: f64 = 1e-12;

/// How a benchmark's knee is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KneeRule {
    /// Among the settings of *converging* families (|error| falls at every
    /// refinement of the knob and the signed error keeps its sign), the
    /// cheapest within 2× of the best error. Families whose name starts with
    /// `exclude` take no part (they answer another question).
    Resolution {
        /// Family-name prefix left out of the choice.
        exclude: Option<&'static str>,
    },
    /// Among converging families, the largest setting (the coarsest, i.e.
    /// cheapest) whose error is at most `tol`. Families starting with
    /// `exclude` take no part.
    Tolerance {
        /// Largest acceptable error.
        tol: f64,
        /// Family-name prefix left out of the choice.
        exclude: Option<&'static str>,
    },
    /// No knee (the sweep is not a cost–accuracy trade-off).
    None,
}

/// One benchmark: a panel of the plot and a group of rows.
#[derive(Clone, Copy, Debug)]
pub struct Bench {
    /// Name, as in [`StudyPoint::bench`].
    pub name: &'static str,
    /// The swept knob, as printed.
    pub knob: &'static str,
    /// x-axis of the plot: `wall` or the knob.
    pub x_is_knob: bool,
    /// Axis labels.
    pub xlabel: &'static str,
    /// y-axis label.
    pub ylabel: &'static str,
    /// How the knee is chosen.
    pub rule: KneeRule,
}

/// Benchmarks in table/plot order.
pub const BENCHES: [Bench; 10] = [
    Bench {
        name: "tgv",
        knob: "dx",
        x_is_knob: false,
        xlabel: "wall time (s)",
        ylabel: "|KE error| (relative)",
        rule: KneeRule::Resolution { exclude: None },
    },
    Bench {
        name: "dam-break",
        knob: "dx",
        x_is_knob: false,
        xlabel: "wall time (s)",
        ylabel: "front error vs experiment",
        rule: KneeRule::Resolution { exclude: None },
    },
    Bench {
        name: "dam-break-self",
        knob: "dx",
        x_is_knob: false,
        xlabel: "wall time (s)",
        ylabel: "front error vs finest run",
        rule: KneeRule::Resolution { exclude: None },
    },
    Bench {
        name: "ftle-shear",
        knob: "dx",
        x_is_knob: false,
        xlabel: "wall time per frame (s)",
        ylabel: "max |lambda - exact|",
        rule: KneeRule::Resolution { exclude: None },
    },
    Bench {
        name: "ftle-nonlinear",
        knob: "dx",
        x_is_knob: false,
        xlabel: "wall time per frame (s)",
        ylabel: "max |lambda - exact|",
        rule: KneeRule::Resolution {
            exclude: Some("back"),
        },
    },
    Bench {
        name: "ftle-window",
        knob: "T",
        x_is_knob: true,
        xlabel: "FTLE window T (s)",
        ylabel: "ridge lambda error (rel.)",
        rule: KneeRule::None,
    },
    Bench {
        name: "ftle-interval",
        knob: "interval",
        x_is_knob: false,
        xlabel: "FTLE wall per simulated s",
        ylabel: "ridge lambdaT error (rel.)",
        rule: KneeRule::Tolerance {
            tol: INTERVAL_TOL,
            exclude: Some("held"),
        },
    },
    Bench {
        name: "launch",
        knob: "interval",
        x_is_knob: true,
        xlabel: "output interval (s)",
        ylabel: "solver steps/s",
        rule: KneeRule::None,
    },
    Bench {
        name: "f32-linear",
        knob: "lambdaT",
        x_is_knob: true,
        xlabel: "lambda T",
        ylabel: "max |lambda/exact - 1|",
        rule: KneeRule::None,
    },
    Bench {
        name: "f32-double-gyre",
        knob: "T",
        x_is_knob: true,
        xlabel: "window T",
        ylabel: "max |lambdaT f32 - f64|",
        rule: KneeRule::None,
    },
];

/// Tolerance of the `ftle-interval` knee: 1% of the ridge λT, below the
/// FTLE's own spatial error at the scene's Δx = 0.01 once T ≥ 2 (0.7% at
/// T = 2, 9% at T = 4 on the double-gyre saddle; ftle/README.md).
pub const INTERVAL_TOL: f64 = 0.01;

/// Why `family` does not converge over the sweep, or `None` when it does:
/// ordered from the coarsest setting to the finest, |error| must fall at
/// every step and the signed error (where known) keep its sign; a family
/// exact to round-off everywhere converges trivially.
pub fn divergence(points: &[&StudyPoint], family: &str) -> Option<String> {
    let mut v: Vec<&StudyPoint> = points
        .iter()
        .copied()
        .filter(|p| p.family == family)
        .collect();
    v.sort_by(|a, b| b.setting.total_cmp(&a.setting));
    if v.iter().all(|p| p.error <= ERROR_FLOOR) {
        return None;
    }
    if v.len() < 2 {
        return Some(format!("{family}: a single setting"));
    }
    for w in v.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b.error >= a.error {
            return Some(format!(
                "{family}: error rises from {:.2e} to {:.2e} at {}",
                a.error,
                b.error,
                fmt_setting(b.bench, b.setting)
            ));
        }
        if let (Some(sa), Some(sb)) = (a.signed, b.signed) {
            if sa.signum() != sb.signum() && b.error > ERROR_FLOOR {
                return Some(format!(
                    "{family}: signed error crosses zero ({sa:+.2e} to {sb:+.2e}) at {}",
                    fmt_setting(b.bench, b.setting)
                ));
            }
        }
    }
    None
}

/// The knee of one benchmark's points under `rule` (see [`KneeRule`]).
pub fn knee(points: &[&StudyPoint], rule: KneeRule) -> Option<Knee> {
    let exclude = match rule {
        KneeRule::None => return None,
        KneeRule::Resolution { exclude } | KneeRule::Tolerance { exclude, .. } => exclude,
    };
    let mut families: Vec<&str> = Vec::new();
    for p in points {
        let f = p.family.as_str();
        if !families.contains(&f) && !exclude.is_some_and(|x| f.starts_with(x)) {
            families.push(f);
        }
    }
    let mut why_not = Vec::new();
    let mut ok: Vec<&str> = Vec::new();
    for f in families {
        match divergence(points, f) {
            None => ok.push(f),
            Some(w) => why_not.push(w),
        }
    }
    let eligible: Vec<usize> = (0..points.len())
        .filter(|&i| ok.contains(&points[i].family.as_str()))
        .collect();
    if eligible.is_empty() {
        return Some(Knee::NotDetermined(format!(
            "no family converges ({})",
            why_not.join("; ")
        )));
    }
    let finest_of_family = |i: usize| {
        let p = points[i];
        points
            .iter()
            .filter(|q| q.family == p.family)
            .all(|q| q.setting >= p.setting)
    };
    match rule {
        KneeRule::Resolution { .. } => {
            let best = eligible
                .iter()
                .map(|&i| points[i].error)
                .fold(f64::INFINITY, f64::min);
            if best <= ERROR_FLOOR {
                let k = eligible
                    .iter()
                    .copied()
                    .filter(|&i| points[i].error <= ERROR_FLOOR)
                    .min_by(|&a, &b| points[a].wall.total_cmp(&points[b].wall))?;
                return Some(Knee::At(
                    k,
                    "exact to round-off: the cheapest such setting".into(),
                ));
            }
            let bound = 2.0 * best;
            let k = eligible
                .iter()
                .copied()
                .filter(|&i| points[i].error <= bound)
                .min_by(|&a, &b| points[a].wall.total_cmp(&points[b].wall))?;
            let why = if finest_of_family(k) {
                "cheapest within 2x of the best converging error; it is the finest swept: the error still falls >= 2x per refinement, so resolution is a budget choice".to_string()
            } else {
                "cheapest within 2x of the best converging error".to_string()
            };
            Some(Knee::At(k, why))
        }
        KneeRule::Tolerance { tol, .. } => {
            let k = eligible
                .iter()
                .copied()
                .filter(|&i| points[i].error <= tol)
                .max_by(|&a, &b| points[a].setting.total_cmp(&points[b].setting));
            Some(match k {
                Some(k) => Knee::At(k, format!("largest setting with error <= {tol}")),
                None => Knee::NotDetermined(format!("no setting with error <= {tol}")),
            })
        }
        KneeRule::None => None,
    }
}

/// Indices of the Pareto-optimal points (no other point is both faster and
/// more accurate).
pub fn pareto(points: &[&StudyPoint]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            !points.iter().enumerate().any(|(j, q)| {
                j != i
                    && q.wall <= points[i].wall
                    && q.error <= points[i].error
                    && (q.wall < points[i].wall || q.error < points[i].error)
            })
        })
        .collect()
}

/// The knob value as printed: Δx as 1/n where it is one, others as they are.
fn fmt_setting(bench: &str, v: f64) -> String {
    let n = 1.0 / v;
    let is_dx = BENCHES.iter().any(|b| b.name == bench && b.knob == "dx");
    if is_dx && (n - n.round()).abs() < 1e-9 {
        format!("1/{}", n.round())
    } else {
        format!("{v}")
    }
}

/// Run the whole study, write `study.md`, `study.csv` and `study.png` into
/// `out` and return the report.
pub fn run_study(quick: bool, out: &Path) -> anyhow::Result<StudyReport> {
    run_sweeps(quick, out, &[])
}

/// [`run_study`] with only the sweeps named in `only` (all when empty); an
/// unknown name is an error that lists the sweeps.
pub fn run_sweeps(quick: bool, out: &Path, only: &[String]) -> anyhow::Result<StudyReport> {
    let t0 = Instant::now();
    let mut rep = StudyReport::default();
    let mut stage_walls = Vec::new();
    type Sweep = fn(bool, &mut StudyReport) -> anyhow::Result<()>;
    let sweeps: [(&str, Sweep); 7] = [
        ("tgv", tgv_sweep),
        ("dam-break", dam_sweep),
        ("ftle", ftle_sweep::ftle_sweep),
        ("ftle-window", window::window_sweep),
        ("ftle-interval", interval::ridge_sweep),
        ("launch", interval::launch_sweep),
        ("f32", precision::precision_sweep),
    ];
    let names: Vec<&str> = sweeps.iter().map(|(n, _)| *n).collect();
    if let Some(bad) = only.iter().find(|o| !names.contains(&o.as_str())) {
        anyhow::bail!(
            "--only {bad}: no such sweep; the sweeps are {}",
            names.join(", ")
        );
    }
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create folder", out.display()))?;
    for (name, f) in sweeps {
        if !only.is_empty() && !only.iter().any(|o| o == name) {
            continue;
        }
        let t = Instant::now();
        eprintln!(
            "study: {name} sweep ({:.0} s so far)",
            t0.elapsed().as_secs_f64()
        );
        f(quick, &mut rep)?;
        stage_walls.push(format!("{name} {:.0} s", t.elapsed().as_secs_f64()));
    }
    rep.total_wall = t0.elapsed().as_secs_f64();
    rep.notes
        .push(format!("sweep wall times: {}", stage_walls.join(", ")));
    for b in BENCHES {
        let pts = rep.bench(b.name);
        if let Some(k) = knee(&pts, b.rule).filter(|_| !pts.is_empty()) {
            rep.knees.push((b.name, k));
        }
    }
    rep.recommended = recommended_line(&rep);
    write_outputs(&rep, quick, out)?;
    Ok(rep)
}

fn recommended_line(rep: &StudyReport) -> String {
    let mut parts = Vec::new();
    for (bench, k) in &rep.knees {
        let pts = rep.bench(bench);
        parts.push(match k {
            Knee::At(i, _) => {
                let p = pts[*i];
                format!(
                    "{bench}: {} {}={} (error {:.2e}, {:.3} s)",
                    p.family,
                    BENCHES
                        .iter()
                        .find(|b| b.name == *bench)
                        .map_or("", |b| b.knob),
                    fmt_setting(bench, p.setting),
                    p.error,
                    p.wall
                )
            }
            Knee::NotDetermined(_) => format!("{bench}: not determined"),
        });
    }
    if !rep.bench("f32-linear").is_empty() {
        parts.push(
            "positions: f64 (the only choice in the code; f32 storage overflows past lambdaT = 88.7 on the hyperbolic oracle, see f32-*)".into(),
        );
    }
    format!("recommended defaults (knee): {}", parts.join("; "))
}

fn write_outputs(rep: &StudyReport, quick: bool, out: &Path) -> anyhow::Result<()> {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# study{} ({} rayon threads, total {:.1} s)\n",
        if quick { " --quick" } else { "" },
        rayon::current_num_threads(),
        rep.total_wall
    );
    for n in &rep.notes {
        let _ = writeln!(md, "- {n}");
    }
    let _ = writeln!(
        md,
        "\n## Knee rule\n\n- resolution sweeps (tgv, dam-break, dam-break-self, ftle-shear, ftle-nonlinear 'both'): a family (integrator × h/Δx, or kernel radius) is *converging* when its |error| falls at every halving of Δx and its signed error keeps its sign; the knee is the cheapest setting of a converging family within 2x of the best converging error (errors below {ERROR_FLOOR:e} count as exact). A benchmark with no converging family has no knee: 'not determined'.\n- ftle-interval: the longest output interval whose ridge error (linear in time) is at most {INTERVAL_TOL}.\n- launch, f32-*: no knee (they show a cost, not a trade-off); ftle-window: no knee (it compares two methods over the window T, with the cost per frame in the wall column).\n- '*' = on the Pareto front (no other setting both faster and more accurate).\n"
    );
    let _ = writeln!(
        md,
        "| benchmark | family | knob | particles | error | signed | wall s | |\n|---|---|---|---|---|---|---|---|"
    );
    let mut csv = String::from(
        "benchmark,family,knob,setting,particles,error,signed_error,wall_s,steps,steps_per_s,pareto,knee\n",
    );
    let mut panels = Vec::new();
    for b in BENCHES {
        if b.name == "launch" {
            if let Some(p) = rate_panel(rep, &b) {
                panels.push(p);
            }
            continue;
        }
        let pts = rep.bench(b.name);
        if pts.is_empty() {
            continue;
        }
        let front = if b.rule == KneeRule::None {
            Vec::new()
        } else {
            pareto(&pts)
        };
        let k = rep
            .knees
            .iter()
            .find(|(n, _)| *n == b.name)
            .and_then(|(_, k)| match k {
                Knee::At(i, _) => Some(*i),
                Knee::NotDetermined(_) => None,
            });
        for (i, p) in pts.iter().enumerate() {
            let on = front.contains(&i);
            let is_knee = k == Some(i);
            let signed = p.signed.map_or(String::new(), |s| format!("{s:+.3e}"));
            let _ = writeln!(
                md,
                "| {} | {} | {}={} | {} | {:.3e} | {signed} | {:.3e} | {}{} |",
                b.name,
                p.family,
                b.knob,
                fmt_setting(b.name, p.setting),
                p.particles,
                p.error,
                p.wall,
                if on { "*" } else { "" },
                if is_knee { " knee" } else { "" }
            );
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{:e},{},{:e},,,{},{}",
                b.name,
                p.family,
                b.knob,
                p.setting,
                p.particles,
                p.error,
                p.signed.map_or(String::new(), |s| format!("{s:e}")),
                p.wall,
                on,
                is_knee
            );
        }
        panels.push(panel(&b, &pts, &front, k));
    }
    if !rep.rates.is_empty() {
        let _ = writeln!(
            md,
            "\n| scene | mode | output interval s | frames | steps | solver wall s | steps/s | command wall s |\n|---|---|---|---|---|---|---|---|"
        );
        for r in &rep.rates {
            let iv = if r.interval.is_finite() {
                format!("{}", r.interval)
            } else {
                "scene's".into()
            };
            let _ = writeln!(
                md,
                "| {} | {} | {iv} | {} | {} | {:.2} | {:.0} | {:.2} |",
                r.scene,
                r.mode,
                r.frames,
                r.steps,
                r.solver_wall,
                r.steps_per_s(),
                r.wall
            );
            let _ = writeln!(
                csv,
                "launch-{},{},interval,{},,,,{:e},{},{:e},,",
                r.scene,
                r.mode,
                r.interval,
                r.solver_wall,
                r.steps,
                r.steps_per_s()
            );
        }
    }
    for f in &rep.failures {
        let _ = writeln!(md, "\nfailed: {f}");
    }
    let _ = writeln!(md, "\n## Knees\n");
    for (bench, k) in &rep.knees {
        let _ = match k {
            Knee::At(i, why) => {
                let p = rep.bench(bench)[*i];
                writeln!(
                    md,
                    "- {bench}: **{} {}** ({why})",
                    p.family,
                    fmt_setting(bench, p.setting)
                )
            }
            Knee::NotDetermined(why) => writeln!(md, "- {bench}: **not determined**: {why}"),
        };
    }
    let _ = writeln!(md, "\n{}", rep.recommended);
    let write = |name: &str, text: &str| -> anyhow::Result<()> {
        let p = out.join(name);
        std::fs::write(&p, text).with_context(|| format!("{}: cannot write", p.display()))
    };
    write("study.md", &md)?;
    write("study.csv", &csv)?;
    sph_render::plot::write_panels(&panels, 3, &out.join("study.png"))?;
    Ok(())
}

fn families<'a>(pts: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut v: Vec<&str> = Vec::new();
    for f in pts {
        if !v.contains(&f) {
            v.push(f);
        }
    }
    v
}

fn panel(b: &Bench, pts: &[&StudyPoint], front: &[usize], knee: Option<usize>) -> Panel {
    let x = |p: &StudyPoint| if b.x_is_knob { p.setting } else { p.wall };
    let series = families(pts.iter().map(|p| p.family.as_str()))
        .iter()
        .enumerate()
        .map(|(c, f)| Series {
            label: f.to_string(),
            color: PALETTE[c % PALETTE.len()],
            marker: if f.contains("1.3") || f.starts_with("f32") || f.starts_with("held") {
                Marker::Square
            } else {
                Marker::Disc
            },
            points: pts
                .iter()
                .filter(|p| p.family == *f)
                .map(|p| (x(p), p.error))
                .collect(),
        })
        .collect();
    Panel {
        title: b.name.to_string(),
        xlabel: b.xlabel.into(),
        ylabel: b.ylabel.into(),
        series,
        front: front.iter().map(|&i| (x(pts[i]), pts[i].error)).collect(),
        knee: knee.map(|i| (x(pts[i]), pts[i].error)),
        ..Panel::default()
    }
}

fn rate_panel(rep: &StudyReport, b: &Bench) -> Option<Panel> {
    let rows: Vec<&RateRow> = rep
        .rates
        .iter()
        .filter(|r| r.interval.is_finite())
        .collect();
    if rows.is_empty() {
        return None;
    }
    let series = families(rows.iter().map(|r| r.scene.as_str()))
        .iter()
        .enumerate()
        .map(|(c, s)| Series {
            label: format!("{s} (launch)"),
            color: PALETTE[c % PALETTE.len()],
            marker: Marker::Disc,
            points: rows
                .iter()
                .filter(|r| r.scene == *s)
                .map(|r| (r.interval, r.steps_per_s()))
                .collect(),
        })
        .collect();
    Some(Panel {
        title: "launch: steps/s".into(),
        xlabel: b.xlabel.into(),
        ylabel: b.ylabel.into(),
        series,
        front: Vec::new(),
        knee: None,
        ..Panel::default()
    })
}

/// `study`: run, print the Markdown table and the recommendation.
pub fn run(args: &StudyArgs) -> anyhow::Result<()> {
    run_sweeps(args.quick, &args.out, &args.only)?;
    let md_path = args.out.join("study.md");
    let md = std::fs::read_to_string(&md_path)
        .with_context(|| format!("{}: cannot read back", md_path.display()))?;
    // study.md ends with the recommended-defaults line.
    eprintln!("wrote {}/study.{{md,csv,png}}", args.out.display());
    print!("{md}");
    Ok(())
}
