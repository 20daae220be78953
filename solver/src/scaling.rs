//! `solver bench --scaling`: how the cost of a step and the memory grow with
//! the particle count, on the shipped 2D and 3D dam breaks (issue 15's
//! "scaling" table).
//!
//! Each case runs in a child process (`solver bench --scaling-case SPEC`) so
//! that its peak resident set size (VmHWM from /proc) is its own. The parent
//! prints a Markdown table, the log-log slope of seconds per step against the
//! fluid particle count (1 = linear), and the speed-up from 1 to 2 rayon
//! threads at one size, measured as interleaved runs (1, 2, 1, 2) because the
//! machine is shared.

use crate::bench::{case_timed, DAM_2D, DAM_3D};
use crate::scene::{Integrator, Scene};
use anyhow::Context;
use glam::{DVec2, DVec3};
use std::path::Path;
use std::process::Command;

/// One case's result, as the child reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CaseResult {
    fluid: usize,
    rate: f64,
    build_s: f64,
    peak_rss: u64,
    /// Fluid particles × simulated seconds per wall second.
    sim_rate: f64,
}

/// The 2D column is 1 × 2 m (N = 2/Δx²), the 3D block 1 × 2 × 1 m (N = 2/Δx³).
const SIZES_2D: [f64; 4] = [0.01, 0.005, 0.0025, 0.00125];
const SIZES_3D: [f64; 3] = [0.0405, 0.02, 0.0126];

/// The schemes compared: the shipped scenes' default and dual time stepping.
const SCHEMES: [Integrator; 2] = [Integrator::Rk4, Integrator::Dual];

fn peak_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The integrator a case spec or `--integrator` names.
fn integrator(name: &str) -> Option<Integrator> {
    [Integrator::Rk4, Integrator::Symplectic, Integrator::Dual]
        .into_iter()
        .find(|i| format!("{i:?}").eq_ignore_ascii_case(name))
}

/// Run one case in this process: `2d:DX`, `3d:DX`, optionally `:rk4`,
/// `:symplectic` or `:dual` (default: the scene's RK4); prints its line.
pub fn run_case(spec: &str, steps: u64) -> anyhow::Result<()> {
    let mut parts = spec.split(':');
    let parsed = (|| {
        let dim = parts.next().filter(|d| *d == "2d" || *d == "3d")?;
        let dx = parts
            .next()?
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x > 0.0)?;
        let integ = match parts.next() {
            Some(name) => Some(integrator(name)?),
            None => None,
        };
        parts.next().is_none().then_some((dim, dx, integ))
    })();
    let (dim, dx, integ) = parsed.with_context(|| {
        format!("--scaling-case {spec:?}: expected 2d:DX or 3d:DX, optionally :rk4, :symplectic or :dual")
    })?;
    let (text, name) = if dim == "2d" {
        (DAM_2D, "dam_break_2d.toml")
    } else {
        (DAM_3D, "dam_break_3d.toml")
    };
    let mut scene = Scene::parse(text, Path::new(name))?;
    scene.resolution.dx = dx;
    scene.time.cfl = None;
    if let Some(i) = integ {
        scene.time.integrator = i;
    }
    let t = if dim == "2d" {
        case_timed::<DVec2>(scene, steps)
    } else {
        case_timed::<DVec3>(scene, steps)
    };
    println!(
        "scaling-case fluid={} rate={:e} build={:e} peak_rss={} sim_rate={:e}",
        t.fluid,
        t.rate,
        t.build,
        peak_rss().unwrap_or(0),
        t.sim_rate
    );
    Ok(())
}

fn parse_line(out: &str) -> Option<CaseResult> {
    let line = out.lines().find(|l| l.starts_with("scaling-case "))?;
    let get = |k: &str| {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(k)?.strip_prefix('='))
    };
    Some(CaseResult {
        fluid: get("fluid")?.parse().ok()?,
        rate: get("rate")?.parse().ok()?,
        build_s: get("build")?.parse().ok()?,
        peak_rss: get("peak_rss")?.parse().ok()?,
        sim_rate: get("sim_rate")?.parse().ok()?,
    })
}

fn child(spec: &str, steps: u64, threads: Option<usize>) -> anyhow::Result<CaseResult> {
    let exe = std::env::current_exe().context("locating the solver executable")?;
    let mut c = Command::new(exe);
    c.args([
        "bench",
        "--scaling-case",
        spec,
        "--steps",
        &steps.to_string(),
    ]);
    if let Some(t) = threads {
        c.env("RAYON_NUM_THREADS", t.to_string());
    }
    let out = c.output().with_context(|| format!("running case {spec}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        anyhow::bail!(
            "case {spec} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    parse_line(&text).with_context(|| format!("case {spec}: no result line in {text:?}"))
}

/// Least-squares slope of ln y against ln x (`None` for fewer than 2 points).
fn loglog_slope(pts: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = pts
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The whole scaling benchmark, for the shipped default (RK4) and dual time
/// stepping, or only the scheme `only` names.
pub fn run(quick: bool, steps: u64, only: Option<&str>) -> anyhow::Result<()> {
    let schemes: Vec<Integrator> = match only {
        Some(name) => vec![integrator(name)
            .with_context(|| format!("--integrator {name:?}: expected rk4, symplectic or dual"))?],
        None => SCHEMES.to_vec(),
    };
    let (s2, s3): (&[f64], &[f64]) = if quick {
        (&SIZES_2D[..2], &SIZES_3D[..2])
    } else {
        (&SIZES_2D, &SIZES_3D)
    };
    println!("| case | integrator | Δx | fluid particles | particle-steps/s | particle·(simulated s)/s | s per step | build s | peak RSS | bytes per fluid particle |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut slopes = Vec::new();
    for (dim, sizes, steps) in [("2d", s2, steps), ("3d", s3, steps.min(5))] {
        for &integ in &schemes {
            let mut pts = Vec::new();
            for &dx in sizes {
                let r = child(&format!("{dim}:{dx}:{integ:?}"), steps, None)?;
                let per_step = r.fluid as f64 / r.rate;
                println!(
                    "| dam break {dim} (shipped, h/Δx 1.3) | {integ:?} | {dx} | {} | {:.3e} | {:.3e} | {per_step:.3} | {:.2} | {:.0} MB | {:.0} |",
                    r.fluid,
                    r.rate,
                    r.sim_rate,
                    r.build_s,
                    r.peak_rss as f64 / 1e6,
                    r.peak_rss as f64 / r.fluid as f64
                );
                pts.push((r.fluid as f64, per_step));
            }
            slopes.push(match loglog_slope(&pts) {
                Some(k) => format!(
                    "{dim} {integ:?}: log-log slope of s per step vs fluid particles = {k:.3} (1 = linear)"
                ),
                None => format!("{dim} {integ:?}: the slope needs two sizes"),
            });
        }
    }
    println!();
    for line in &slopes {
        println!("{line}");
    }
    let dx = if quick { SIZES_2D[1] } else { SIZES_2D[2] };
    for &integ in &schemes {
        let spec = format!("2d:{dx}:{integ:?}");
        let mut rates = [Vec::new(), Vec::new()];
        for _round in 0..2 {
            for (k, t) in [1usize, 2].into_iter().enumerate() {
                rates[k].push(child(&spec, steps, Some(t))?.rate);
            }
        }
        let ratios: Vec<String> = rates[1]
            .iter()
            .zip(&rates[0])
            .map(|(two, one)| format!("{:.2}", two / one))
            .collect();
        println!(
            "threads 1 → 2, {integ:?}, 2D dam break at Δx = {dx}: particle-steps/s {:.3e}, {:.3e} (1 thread) and {:.3e}, {:.3e} (2 threads), interleaved; speed-up {}",
            rates[0][0],
            rates[0][1],
            rates[1][0],
            rates[1][1],
            ratios.join(", ")
        );
    }
    println!(
        "\n{steps} steps per 2D case ({} in 3D) after 3 warm-up steps; a dual step is one advection step with its acoustic sub-steps, so compare the schemes by particle·(simulated s)/s (fluid particles × simulated time / wall time). Peak RSS is the child process's VmHWM (ghosts and neighbour or pair lists included).",
        steps.min(5)
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_of_a_power_law_is_its_exponent() {
        let pts: Vec<(f64, f64)> = [1e3, 1e4, 1e5]
            .iter()
            .map(|&n: &f64| (n, 3e-7 * n.powf(1.02)))
            .collect();
        assert!((loglog_slope(&pts).unwrap() - 1.02).abs() < 1e-12);
        assert_eq!(loglog_slope(&pts[..1]), None);
    }

    #[test]
    fn the_child_line_round_trips() {
        let r = parse_line(
            "noise\nscaling-case fluid=20000 rate=5e5 build=1.5e-1 peak_rss=123456 sim_rate=2e3\n",
        )
        .unwrap();
        assert_eq!(
            r,
            CaseResult {
                fluid: 20000,
                rate: 5e5,
                build_s: 0.15,
                peak_rss: 123456,
                sim_rate: 2e3,
            }
        );
        assert_eq!(parse_line("scaling-case fluid=x"), None);
    }
}
