//! `solver study`: what accuracy costs in time. Sweeps the knobs a user turns
//! (resolution, integrator, h/Δx; for the FTLE operator resolution, h/Δx and
//! one vs both directions), measures the error against an exact or published
//! reference and the wall time on this machine, and writes `study.md`,
//! `study.csv` and `study.png` (log–log error against wall time, Pareto front
//! marked). The last line printed names the knee of each benchmark: the
//! cheapest setting within 2× of its best error.

use crate::plot::{Marker, Panel, Series, PALETTE};
use crate::scene::{Integrator, Scene};
use crate::sim::Simulation;
use anyhow::Context;
use clap::Args;
use ftle::{Configuration, FtleEvaluator, FtleInput, FtleOutput, FtleParams};
use glam::DVec2;
use sph_core::{FrameSink, FrameView, SinkWriteError};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of `solver study`.
#[derive(Debug, Args, Clone)]
pub struct StudyArgs {
    /// Coarse grids and short end times (about a minute) instead of the full
    /// sweep (about a quarter of an hour on 2 cores).
    #[arg(long)]
    pub quick: bool,
    /// Output folder for study.md, study.csv and study.png.
    #[arg(short = 'o', long = "out", default_value = "study")]
    pub out: PathBuf,
}

/// One measured setting.
#[derive(Clone, Debug)]
pub struct StudyPoint {
    /// Benchmark (one plot panel): `tgv`, `dam-break`, `ftle-shear`, `ftle-nonlinear`.
    pub bench: &'static str,
    /// Knob family (one curve): e.g. `rk4 h/dx=2`.
    pub family: String,
    /// Particle spacing Δx.
    pub dx: f64,
    /// Particles (fluid particles for SPH).
    pub particles: usize,
    /// Error against the reference (relative for TGV and the dam break,
    /// absolute max |λ − λ_exact| for the FTLE).
    pub error: f64,
    /// Wall time of the run (SPH) or of one frame's evaluation (FTLE), s.
    pub wall: f64,
}

/// A finished study.
#[derive(Clone, Debug, Default)]
pub struct StudyReport {
    /// Every setting that produced a finite error.
    pub points: Vec<StudyPoint>,
    /// Settings that failed (diverged runs), with the reason.
    pub failures: Vec<String>,
    /// The choices made (end times, references, error measures).
    pub notes: Vec<String>,
    /// The recommended-defaults line.
    pub recommended: String,
    /// Total wall time of the study, s.
    pub total_wall: f64,
}

const TGV: &str = include_str!("../../launch/scenes/taylor_green_2d.toml");
const DAM: &str = include_str!("../../launch/scenes/dam_break_2d.toml");

/// Koshizuka & Oka (1996) surge-front points (T, Z) with T ≤ 2.5, as in
/// solver/tests/dam_break.rs.
const KOSHIZUKA_OKA: [(f64, f64); 6] = [
    (0.381, 1.111),
    (0.769, 1.252),
    (1.153, 1.505),
    (1.537, 1.892),
    (1.935, 2.241),
    (2.323, 2.615),
];

const INTEGRATORS: [(Integrator, &str); 2] = [
    (Integrator::Rk4, "rk4"),
    (Integrator::Symplectic, "symplectic"),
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
        "tgv: Taylor-Green, Re = 100, to t = {end}; error = |KE(t)/KE(0) - exp(-16 pi^2 t/Re)| / exact; Δx = 1/{ns:?}"
    ));
    for (integ, iname) in INTEGRATORS {
        for hr in H_RATIOS {
            for &n in ns {
                let mut s = base.clone();
                s.resolution.dx = 1.0 / n as f64;
                s.resolution.h_over_dx = hr;
                s.time.integrator = integ;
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
                        let ratio = ke[ke.len() - 1] / ke[0];
                        push(
                            rep,
                            "tgv",
                            family,
                            1.0 / n as f64,
                            np,
                            (ratio - exact).abs() / exact,
                            wall,
                        );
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

fn push(
    rep: &mut StudyReport,
    bench: &'static str,
    family: String,
    dx: f64,
    particles: usize,
    error: f64,
    wall: f64,
) {
    if error.is_finite() {
        rep.points.push(StudyPoint {
            bench,
            family,
            dx,
            particles,
            error,
            wall,
        });
    } else {
        rep.failures
            .push(format!("{bench} {family} dx={dx}: non-finite error"));
    }
}

fn interp(hist: &[(f64, f64)], t: f64) -> f64 {
    if hist.len() < 2 {
        return f64::NAN;
    }
    let k = hist.partition_point(|p| p.0 < t).clamp(1, hist.len() - 1);
    let (a, b) = (hist[k - 1], hist[k]);
    a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
}

fn dam_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    let base = Scene::parse(DAM, Path::new("dam_break_2d.toml"))?;
    let dxs: &[f64] = if quick {
        &[0.1, 0.05, 0.025]
    } else {
        &[0.1, 0.05, 0.025, 0.0125]
    };
    let s2g = (2.0 * 9.81f64).sqrt();
    // --quick stops at T = 1.6 (the first 4 points) to stay near a minute.
    let t_max = if quick { 1.6 } else { 2.5 };
    let data: Vec<(f64, f64)> = KOSHIZUKA_OKA
        .iter()
        .copied()
        .filter(|p| p.0 <= t_max)
        .collect();
    rep.notes.push(format!(
        "dam-break: 2D dam break (L = 1 m) to T = t sqrt(2g/L) = {t_max}; error = mean |Z_sph - Z_exp| / Z_exp over the {} Koshizuka & Oka (1996) points with T <= {t_max}; Δx = {dxs:?} m",
        data.len()
    ));
    for (integ, iname) in INTEGRATORS {
        for hr in H_RATIOS {
            for &dx in dxs {
                let mut s = base.clone();
                s.resolution.dx = dx;
                s.resolution.h_over_dx = hr;
                s.time.integrator = integ;
                s.time.end = t_max / s2g + 0.01;
                s.time.output_interval = 0.005;
                let mut hist = Vec::new();
                let family = format!("{iname} h/dx={hr}");
                let r = run_scene(s, |f| {
                    let x = f.pos.iter().map(|p| p.x).fold(0.0, f64::max);
                    hist.push((f.time * s2g, x));
                });
                match r {
                    Ok((wall, np)) => {
                        let e = data
                            .iter()
                            .map(|&(t, z)| (interp(&hist, t) - z).abs() / z)
                            .sum::<f64>()
                            / data.len() as f64;
                        push(rep, "dam-break", family, dx, np, e, wall);
                    }
                    Err(e) => rep
                        .failures
                        .push(format!("dam-break {family} dx={dx}: {e}")),
                }
            }
        }
    }
    Ok(())
}

/// splitmix64, for a deterministic jitter without `rand`.
struct Rng(u64);

impl Rng {
    fn sym(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Lattice on [−1, 1]² of spacing `dx`, jittered by `jitter·dx` and smoothly
/// distorted by `smooth` (as in ftle-daemon/tests/nonlinear_convergence.rs).
fn lattice(dx: f64, jitter: f64, smooth: f64) -> Vec<DVec2> {
    let n = (2.0 / dx).round() as usize + 1;
    let mut rng = Rng(5);
    let pi = std::f64::consts::PI;
    let mut v = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let p = DVec2::new(-1.0 + i as f64 * dx, -1.0 + j as f64 * dx)
                + DVec2::new(rng.sym(), rng.sym()) * (jitter * dx);
            v.push(
                p + DVec2::new(
                    (pi * p.x).sin() * (2.0 * p.y).cos(),
                    (1.3 * p.x).cos() * (pi * p.y).sin(),
                ) * smooth,
            );
        }
    }
    v
}

/// Evaluate once to warm the evaluator up, then time the best of `reps` calls.
fn timed_eval(
    ev: &mut FtleEvaluator<DVec2>,
    input: &FtleInput<'_, DVec2>,
    reps: usize,
) -> anyhow::Result<(FtleOutput, f64)> {
    let mut out = FtleOutput::default();
    ev.evaluate(input, &mut out)?;
    let mut best = f64::INFINITY;
    for _ in 0..reps.max(1) {
        let t0 = Instant::now();
        ev.evaluate(input, &mut out)?;
        best = best.min(t0.elapsed().as_secs_f64());
    }
    Ok((out, best.max(1e-9)))
}

fn interior(p: DVec2) -> bool {
    p.x.abs() <= 0.6 && p.y.abs() <= 0.6
}

fn ftle_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    let dxs: &[f64] = if quick {
        &[0.04, 0.02, 0.01]
    } else {
        &[0.04, 0.02, 0.01, 0.005]
    };
    let reps = 5;
    rep.notes.push(format!(
        "ftle-shear: simple shear u = (y, 0), T = 2, exact lambda = asinh(T/2)/T, ±20% jittered lattice on [-1,1]^2, max |err| over all particles, FTLE- and FTLE+ in one pass; Δx = {dxs:?}"
    ));
    rep.notes.push(format!(
        "ftle-nonlinear: map x = 1.5X, y = X^2 + Y over T = 1, smoothly distorted lattice, max |err| over |X|,|Y| <= 0.6; 'both' = FTLE- and FTLE+ in one pass (error max of both), 'back' = FTLE- alone; Δx = {dxs:?}"
    ));
    rep.notes.push(format!(
        "ftle wall time: best of {reps} evaluations of one frame after a warm-up call ({} rayon threads)",
        rayon::current_num_threads()
    ));
    let shear_exact = 1.0f64.asinh() / 2.0;
    for hr in H_RATIOS {
        for &dx in dxs {
            let family = format!("both h/dx={hr}");
            // Linear shear: F = [[1, γT], [0, 1]] backward and forward.
            let x = lattice(dx, 0.2, 0.0);
            let vol = vec![dx * dx; x.len()];
            let x0: Vec<DVec2> = x.iter().map(|p| DVec2::new(p.x - 2.0 * p.y, p.y)).collect();
            let xf: Vec<DVec2> = x.iter().map(|p| DVec2::new(p.x + 2.0 * p.y, p.y)).collect();
            let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(hr * dx))?;
            let input = FtleInput {
                volume: &vol,
                present: Configuration::new(&x, 1.0),
                reference: Some(Configuration::new(&x0, -1.0)),
                future: Some(Configuration::new(&xf, 3.0)),
            };
            let (out, wall) = timed_eval(&mut ev, &input, reps)?;
            let e = out
                .backward
                .lambda
                .iter()
                .chain(&out.forward.lambda)
                .map(|l| (l - shear_exact).abs())
                .fold(0.0, f64::max);
            push(rep, "ftle-shear", family, dx, x.len(), e, wall);

            // Nonlinear map φ: present X at t = 0, future φ(X) at t = 1 (FTLE⁺ =
            // ln σ_max ∇φ(X)) and reference φ⁻¹(X) at t = −1 (FTLE⁻), one pass.
            let pos = lattice(dx, 0.0, 0.03);
            let vol = vec![dx * dx; pos.len()];
            let phi = |p: DVec2| DVec2::new(1.5 * p.x, p.x * p.x + p.y);
            let phi_inv = |p: DVec2| {
                let xx = p.x / 1.5;
                DVec2::new(xx, p.y - xx * xx)
            };
            let fut: Vec<DVec2> = pos.iter().map(|&p| phi(p)).collect();
            let past: Vec<DVec2> = pos.iter().map(|&p| phi_inv(p)).collect();
            let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(hr * dx))?;
            let both = FtleInput {
                volume: &vol,
                present: Configuration::new(&pos, 0.0),
                reference: Some(Configuration::new(&past, -1.0)),
                future: Some(Configuration::new(&fut, 1.0)),
            };
            let (out_b, wall_b) = timed_eval(&mut ev, &both, reps)?;
            let back = FtleInput {
                future: None,
                ..both
            };
            let (out_1, wall_1) = timed_eval(&mut ev, &back, reps)?;
            let (mut ef, mut eb, mut e1) = (0.0f64, 0.0f64, 0.0f64);
            for (i, q) in pos.iter().enumerate() {
                if !interior(*q) {
                    continue;
                }
                // Forward from X: exact ln √Λ_max of ∇φ at X.
                ef = ef.max((out_b.forward.lambda[i] - nonlinear_forward(q.x)).abs());
                // Backward from x = X (reference φ⁻¹(x)): ∇(φ⁻¹) at x is the
                // inverse of ∇φ at X' = x/1.5, FTLE⁻ = ln σ_max(∇φ(X')⁻¹) =
                // ln √Λ_max(X') − ln 1.5.
                let want = (nonlinear_forward(q.x / 1.5) - 1.5f64.ln()).max(0.0);
                eb = eb.max((out_b.backward.lambda[i] - want).abs());
                e1 = e1.max((out_1.backward.lambda[i] - want).abs());
            }
            push(
                rep,
                "ftle-nonlinear",
                format!("both h/dx={hr}"),
                dx,
                pos.len(),
                ef.max(eb),
                wall_b,
            );
            push(
                rep,
                "ftle-nonlinear",
                format!("back h/dx={hr}"),
                dx,
                pos.len(),
                e1,
                wall_1,
            );
        }
    }
    Ok(())
}

/// FTLE⁽⁺⁾ of the map x = 1.5X, y = X² + Y over T = 1 at X:
/// τ = 3.25 + 4X², Λ_max = (τ + √(τ² − 9))/2, λ = ln √Λ_max.
fn nonlinear_forward(xx: f64) -> f64 {
    let tau = 3.25 + 4.0 * xx * xx;
    (0.5 * (tau + (tau * tau - 9.0).sqrt())).sqrt().ln()
}

/// Below this error all settings are equal (round-off of the exact oracles).
const ERROR_FLOOR: f64 = 1e-12;

/// The knee of a set of points: the cheapest whose error is within 2× of the
/// best (errors below [`ERROR_FLOOR`] count as equal).
pub fn knee(points: &[&StudyPoint]) -> Option<usize> {
    let best = points.iter().map(|p| p.error).fold(f64::INFINITY, f64::min);
    let bound = 2.0 * best.max(ERROR_FLOOR);
    (0..points.len())
        .filter(|&i| points[i].error <= bound)
        .min_by(|&a, &b| points[a].wall.total_cmp(&points[b].wall))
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

/// Benchmarks in table/plot order.
pub const BENCHES: [&str; 4] = ["tgv", "dam-break", "ftle-shear", "ftle-nonlinear"];

fn fmt_dx(dx: f64) -> String {
    let n = 1.0 / dx;
    if (n - n.round()).abs() < 1e-9 {
        format!("1/{}", n.round())
    } else {
        format!("{dx}")
    }
}

/// Run the whole study, write `study.md`, `study.csv` and `study.png` into
/// `out` and return the report.
pub fn run_study(quick: bool, out: &Path) -> anyhow::Result<StudyReport> {
    let t0 = Instant::now();
    let mut rep = StudyReport::default();
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create folder", out.display()))?;
    tgv_sweep(quick, &mut rep)?;
    dam_sweep(quick, &mut rep)?;
    ftle_sweep(quick, &mut rep)?;
    rep.total_wall = t0.elapsed().as_secs_f64();

    let mut rec = Vec::new();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# solver study{} ({} rayon threads, total {:.1} s)\n",
        if quick { " --quick" } else { "" },
        rayon::current_num_threads(),
        rep.total_wall
    );
    for n in &rep.notes {
        let _ = writeln!(md, "- {n}");
    }
    let _ = writeln!(md, "- knee = cheapest setting within 2x of the benchmark's best error; * = on the Pareto front\n");
    let _ = writeln!(
        md,
        "| benchmark | family | Δx | particles | error | wall s | |\n|---|---|---|---|---|---|---|"
    );
    let mut csv = String::from("benchmark,family,dx,particles,error,wall_s,pareto,knee\n");
    let mut panels = Vec::new();
    for bench in BENCHES {
        let pts: Vec<&StudyPoint> = rep.points.iter().filter(|p| p.bench == bench).collect();
        if pts.is_empty() {
            continue;
        }
        let front = pareto(&pts);
        let k = knee(&pts);
        for (i, p) in pts.iter().enumerate() {
            let on = front.contains(&i);
            let is_knee = k == Some(i);
            let _ = writeln!(
                md,
                "| {bench} | {} | {} | {} | {:.3e} | {:.3} | {}{} |",
                p.family,
                fmt_dx(p.dx),
                p.particles,
                p.error,
                p.wall,
                if on { "*" } else { "" },
                if is_knee { " knee" } else { "" }
            );
            let _ = writeln!(
                csv,
                "{bench},{},{},{},{:e},{:e},{},{}",
                p.family, p.dx, p.particles, p.error, p.wall, on, is_knee
            );
        }
        if let Some(k) = k {
            let p = pts[k];
            rec.push(format!(
                "{bench}: {} dx={} (error {:.2e}, {:.2} s)",
                p.family,
                fmt_dx(p.dx),
                p.error,
                p.wall
            ));
        }
        let mut families: Vec<&str> = Vec::new();
        for p in &pts {
            if !families.contains(&p.family.as_str()) {
                families.push(&p.family);
            }
        }
        let series = families
            .iter()
            .enumerate()
            .map(|(c, f)| Series {
                label: f.to_string(),
                color: PALETTE[c % PALETTE.len()],
                marker: if f.contains("1.3") {
                    Marker::Square
                } else {
                    Marker::Disc
                },
                points: pts
                    .iter()
                    .filter(|p| p.family == *f)
                    .map(|p| (p.wall, p.error))
                    .collect(),
            })
            .collect();
        panels.push(Panel {
            title: bench.to_string(),
            xlabel: if bench.starts_with("ftle") {
                "wall time per frame (s)".into()
            } else {
                "wall time (s)".into()
            },
            ylabel: if bench.starts_with("ftle") {
                "max |lambda - exact|".into()
            } else {
                "relative error".into()
            },
            series,
            front: front.iter().map(|&i| (pts[i].wall, pts[i].error)).collect(),
        });
    }
    for f in &rep.failures {
        let _ = writeln!(md, "\nfailed: {f}");
    }
    rep.recommended = format!("recommended defaults (knee): {}", rec.join("; "));
    let _ = writeln!(md, "\n{}", rep.recommended);
    let write = |name: &str, text: &str| -> anyhow::Result<()> {
        let p = out.join(name);
        std::fs::write(&p, text).with_context(|| format!("{}: cannot write", p.display()))
    };
    write("study.md", &md)?;
    write("study.csv", &csv)?;
    crate::plot::write_panels(&panels, 2, &out.join("study.png"))?;
    Ok(rep)
}

/// `solver study`: run, print the Markdown table and the recommendation.
pub fn run(args: &StudyArgs) -> anyhow::Result<()> {
    run_study(args.quick, &args.out)?;
    let md_path = args.out.join("study.md");
    let md = std::fs::read_to_string(&md_path)
        .with_context(|| format!("{}: cannot read back", md_path.display()))?;
    // study.md ends with the recommended-defaults line.
    eprintln!("wrote {}/study.{{md,csv,png}}", args.out.display());
    print!("{md}");
    Ok(())
}
