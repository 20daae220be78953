//! `solver bench`: particle-steps per second and per-stage shares on the 2D dam
//! break at three sizes and the 3D dam break at one, with h/Δx = 2 and 1.3,
//! for both integrators. Prints a Markdown table.

use crate::scene::{Integrator, PairGeometry, Scene};
use crate::sim::Simulation;
use clap::Args;
use glam::{DVec2, DVec3};
use sph_core::Vector;
use std::path::Path;

/// Options of `solver bench`.
#[derive(Debug, Args, Clone)]
pub struct BenchArgs {
    /// Only the smallest 2D size and the 3D case (about a minute).
    #[arg(long)]
    pub quick: bool,
    /// Steps timed per case (after 3 warm-up steps).
    #[arg(long, default_value_t = 20)]
    pub steps: u64,
    /// Instead: time to solution of the SPHinXsys dam break (to t = 20) at
    /// Δx = 0.025 (RK4 and symplectic at their default and a larger CFL,
    /// dual at its default 0.5 and at SPHinXsys' acoustic 0.6) and 0.0125
    /// (dual and symplectic; skipped with --quick), with its front positions.
    #[arg(long)]
    pub sphinxsys: bool,
    /// Instead: how cost and memory grow with the particle count (2D dam
    /// break at ≈20k–1.3M, 3D at ≈30k–1M fluid particles, each case in its
    /// own process for a clean peak RSS), the log-log slope, and 1 → 2
    /// threads at 2D ≈320k, for RK4 (the shipped scenes' default) and dual
    /// time stepping (`--integrator` picks one). With --quick the largest
    /// sizes are skipped.
    #[arg(long)]
    pub scaling: bool,
    /// One scaling case (`2d:DX` or `3d:DX`, optionally `:dual` etc.), run by `--scaling` in a child
    /// process; prints one `scaling-case` line.
    #[arg(long, hide = true)]
    pub scaling_case: Option<String>,
    /// With --sphinxsys or --scaling: only the cases of this integrator
    /// (`rk4`, `symplectic` or `dual`).
    #[arg(long)]
    pub integrator: Option<String>,
    /// With --sphinxsys: the SPHinXsys peer script (`run.sh DX`, prints
    /// `wall_s=S`), run before and after each of our cases at its Δx to print
    /// our time over its time. Default: `$SPHINXSYS_PEER`, else
    /// `/work/shared/peers/sphinxsys/run.sh` when it exists; none: no ratio.
    #[arg(long)]
    pub peer: Option<std::path::PathBuf>,
    /// With --sphinxsys: end time of every case instead of the scene's t = 20
    /// (the fronts need ≥ 2.05).
    #[arg(long)]
    pub end: Option<f64>,
}

/// The peer script of `--peer`, `$SPHINXSYS_PEER` or the shared default.
fn peer_script(arg: &Option<std::path::PathBuf>) -> Option<std::path::PathBuf> {
    if let Some(p) = arg {
        return Some(p.clone());
    }
    if let Some(p) = std::env::var_os("SPHINXSYS_PEER") {
        return Some(p.into());
    }
    let p = std::path::PathBuf::from("/work/shared/peers/sphinxsys/run.sh");
    p.exists().then_some(p)
}

/// The wall time SPHinXsys itself prints ("Total wall time for computation:
/// S seconds") in its log, if any.
fn peer_log_wall(log: &str) -> Option<f64> {
    let rest = log.split("Total wall time for computation:").nth(1)?;
    rest.split_whitespace().next()?.parse().ok()
}

/// One run of the peer at `dx`: its own wall time (s), or why not. The
/// script runs in a fresh work directory (its second argument): when it
/// fails after the computation (SPHinXsys' own regression check, whose
/// stored reference is for Δx = 0.025, rejects the 0.0125 run), the wall
/// time it printed is still read from `sphinxsys.out` there, and the failure
/// is said on stderr.
fn run_peer(script: &Path, dx: f64) -> Result<f64, String> {
    let work = std::env::temp_dir().join(format!("sph-bench-peer-{}-{dx}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    let out = std::process::Command::new(script)
        .arg(format!("{dx}"))
        .arg(&work)
        .output()
        .map_err(|e| format!("{}: {e}", script.display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let logged = std::fs::read_to_string(work.join("sphinxsys.out"))
        .ok()
        .and_then(|l| peer_log_wall(&l));
    let _ = std::fs::remove_dir_all(&work);
    if !out.status.success() {
        let why = format!(
            "{} {dx}: {} {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
        return match logged {
            Some(w) => {
                eprintln!(
                    "peer: {why} (after its computation: its logged wall time {w} s is used)"
                );
                Ok(w)
            }
            None => Err(why),
        };
    }
    text.split_whitespace()
        .find_map(|w| w.strip_prefix("wall_s="))
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| format!("{}: no wall_s= in {text:?}", script.display()))
}

const SPHINXSYS: &str = sph_scene::shipped::SPHINXSYS_DAM_BREAK_2D;

/// SPHinXsys reference: (Δx, wall s, fluid particles) and front x at the times.
const SPHINXSYS_WALL: [(f64, f64); 2] = [(0.025, 19.6), (0.0125, 175.0)];
const SPHINXSYS_FRONT: [(f64, f64); 4] = [(0.51, 2.29), (1.02, 2.94), (1.53, 3.76), (2.05, 4.66)];

struct FrontSink(Vec<(f64, f64)>);

impl sph_core::FrameSink<DVec2> for FrontSink {
    fn write(
        &mut self,
        f: &sph_core::FrameView<'_, DVec2>,
    ) -> Result<(), sph_core::SinkWriteError> {
        self.0
            .push((f.time, f.pos.iter().map(|p| p.x).fold(0.0, f64::max)));
        Ok(())
    }
}

fn sphinxsys(args: &BenchArgs) -> anyhow::Result<()> {
    let quick = args.quick;
    let base = Scene::parse(SPHINXSYS, Path::new("sphinxsys_dam_break_2d.toml"))?;
    let peer = peer_script(&args.peer);
    match &peer {
        Some(p) => println!(
            "peer: {} (run before and after each case; ratio = ours / mean of the two)",
            p.display()
        ),
        None => println!("peer: none (--peer or SPHINXSYS_PEER to time SPHinXsys side by side)"),
    }
    println!("| Δx | integrator | CFL | fluid particles | steps | wall s (ours) | wall s (SPHinXsys) | ours / SPHinXsys | front x at t = 0.51, 1.02, 1.53, 2.05 (SPHinXsys Δx=0.025: 2.29, 2.94, 3.76, 4.66) |");
    println!("|---|---|---|---|---|---|---|---|---|");
    // The default step (CFL 1.0 RK4, 0.5 symplectic) and a doubled one: how
    // much of the gap a larger stable step closes; the dual scheme.
    let mut last_peer: Option<(f64, f64)> = None;
    // Dual also with moving pairs (kernel gradients at the sub-steps'
    // positions): what removing the frozen pairs' density drift costs.
    let (frozen, moving) = (PairGeometry::Frozen, PairGeometry::Moving);
    for (dx, integ, cfl, pairs) in [
        (0.025, Integrator::Dual, None, frozen),
        (0.025, Integrator::Dual, Some(0.6), frozen),
        (0.025, Integrator::Dual, None, moving),
        (0.025, Integrator::Rk4, None, frozen),
        (0.025, Integrator::Rk4, Some(1.5), frozen),
        (0.025, Integrator::Symplectic, None, frozen),
        (0.025, Integrator::Symplectic, Some(1.0), frozen),
        (0.0125, Integrator::Dual, None, frozen),
        (0.0125, Integrator::Dual, None, moving),
        (0.0125, Integrator::Symplectic, None, frozen),
    ] {
        if quick && dx < 0.02 {
            continue;
        }
        if let Some(only) = &args.integrator {
            if !format!("{integ:?}").eq_ignore_ascii_case(only) {
                continue;
            }
        }
        let mut s = base.clone();
        s.resolution.dx = dx;
        s.time.integrator = integ;
        s.time.cfl = cfl;
        s.time.pair_geometry = pairs;
        let scheme = match pairs {
            PairGeometry::Moving => format!("{integ:?}, moving pairs"),
            PairGeometry::Frozen => format!("{integ:?}"),
        };
        if let Some(end) = args.end {
            s.time.end = end;
        }
        let cfl_shown = cfl.unwrap_or(match integ {
            Integrator::Rk4 => 1.0,
            Integrator::Symplectic | Integrator::Dual => 0.5,
        });
        // Peer before (unless the previous case's "after" run is at this Δx).
        let mut peer_times = Vec::new();
        if let Some(p) = &peer {
            match last_peer {
                Some((d, t)) if d == dx => peer_times.push(t),
                _ => match run_peer(p, dx) {
                    Ok(t) => peer_times.push(t),
                    Err(e) => eprintln!("peer: {e}"),
                },
            }
        }
        let mut sim = Simulation::<DVec2>::new(s);
        let mut sink = FrontSink(Vec::new());
        let t0 = std::time::Instant::now();
        let summary = {
            let mut sinks: Vec<&mut dyn sph_core::FrameSink<DVec2>> = vec![&mut sink];
            sim.run(&mut sinks, &mut |_| {})
        };
        if let Some(p) = &peer {
            match run_peer(p, dx) {
                Ok(t) => {
                    peer_times.push(t);
                    last_peer = Some((dx, t));
                }
                Err(e) => eprintln!("peer: {e}"),
            }
        }
        let summary = match summary {
            Ok(s) => s,
            Err(e) => {
                println!(
                    "| {dx} | {scheme} | {cfl_shown} | {} | {} | diverged after {:.1} s wall: {e} | | | |",
                    sim.fields.n_fluid,
                    sim.step,
                    t0.elapsed().as_secs_f64()
                );
                continue;
            }
        };
        let fronts: Vec<String> = SPHINXSYS_FRONT
            .iter()
            .map(|&(t, _)| format!("{:.2}", front_at(&sink.0, t)))
            .collect();
        let (theirs, ratio) = if peer_times.is_empty() {
            let w = SPHINXSYS_WALL
                .iter()
                .find(|w| w.0 == dx)
                .map(|w| w.1)
                .unwrap_or(f64::NAN);
            (format!("{w} (recorded)"), String::new())
        } else {
            let mean = peer_times.iter().sum::<f64>() / peer_times.len() as f64;
            let shown: Vec<String> = peer_times.iter().map(|t| format!("{t:.1}")).collect();
            (shown.join(", "), format!("{:.2}", summary.wall / mean))
        };
        println!(
            "| {dx} | {scheme} | {cfl_shown} | {} | {} | {:.1} | {theirs} | {ratio} | {} |",
            summary.fluid_particles,
            summary.steps,
            summary.wall,
            fronts.join(", ")
        );
    }
    Ok(())
}

/// The front (largest x) at time `t`, linear between the frames around it.
pub fn front_at(frames: &[(f64, f64)], t: f64) -> f64 {
    if frames.len() < 2 {
        return frames.first().map(|f| f.1).unwrap_or(f64::NAN);
    }
    let k = frames
        .partition_point(|p| p.0 < t)
        .clamp(1, frames.len() - 1);
    let (a, b) = (frames[k - 1], frames[k]);
    a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
}

pub(crate) const DAM_2D: &str = sph_scene::shipped::DAM_BREAK_2D;
pub(crate) const DAM_3D: &str = sph_scene::shipped::DAM_BREAK_3D;

fn case<V: Vector>(scene: Scene, steps: u64) -> (usize, f64, String) {
    let t = case_timed::<V>(scene, steps);
    (t.fluid, t.rate, t.top)
}

/// What [`case_timed`] measured.
pub(crate) struct CaseTiming {
    /// Fluid particles.
    pub fluid: usize,
    /// Fluid particle-steps per wall second.
    pub rate: f64,
    /// The three largest stage shares.
    pub top: String,
    /// Set-up time (s).
    pub build: f64,
    /// Fluid particles × simulated seconds per wall second: the time-to-
    /// solution rate, comparable between schemes whose steps differ.
    pub sim_rate: f64,
}

/// [`case`], also returning the build time and the simulated time rate.
pub(crate) fn case_timed<V: Vector>(scene: Scene, steps: u64) -> CaseTiming {
    let t_build = std::time::Instant::now();
    let mut sim = Simulation::<V>::new(scene);
    let build = t_build.elapsed().as_secs_f64();
    for _ in 0..3 {
        let dt = sim.next_dt();
        if sim.step_by(dt).is_err() {
            break;
        }
    }
    sim.timers = crate::timers::StageTimers::default();
    let t0 = std::time::Instant::now();
    let sim_t0 = sim.time;
    let mut done = 0u64;
    for _ in 0..steps {
        let dt = sim.next_dt();
        if let Err(e) = sim.step_by(dt) {
            eprintln!("bench case stopped: {e}");
            break;
        }
        done += 1;
    }
    let wall = t0.elapsed().as_secs_f64();
    let steps = done;
    let total = sim.timers.total().max(1e-12);
    let mut shares: Vec<(&str, f64)> = sim.timers.seconds();
    shares.sort_by(|a, b| b.1.total_cmp(&a.1));
    let top: Vec<String> = shares
        .iter()
        .take(3)
        .map(|(n, t)| format!("{n} {:.0}%", 100.0 * t / total))
        .collect();
    let n = sim.fields.n_fluid;
    CaseTiming {
        fluid: n,
        rate: n as f64 * steps as f64 / wall,
        top: top.join(", "),
        build,
        sim_rate: n as f64 * (sim.time - sim_t0) / wall,
    }
}

/// Run the benchmark table.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    if args.sphinxsys {
        return sphinxsys(args);
    }
    if let Some(spec) = &args.scaling_case {
        return crate::scaling::run_case(spec, args.steps);
    }
    if args.scaling {
        return crate::scaling::run(args.quick, args.steps, args.integrator.as_deref());
    }
    let p = Path::new("dam_break_2d.toml");
    let base2 = Scene::parse(DAM_2D, p)?;
    let base3 = Scene::parse(DAM_3D, Path::new("dam_break_3d.toml"))?;
    // Δx for ≈20k, 80k, 320k particles in the 1 × 2 column: N = 2/Δx².
    let sizes_2d: &[f64] = if args.quick {
        &[0.01]
    } else {
        &[0.01, 0.005, 0.0025]
    };
    println!(
        "| case | h/Δx | integrator | fluid particles | particle-steps/s | top stages |\n|---|---|---|---|---|---|"
    );
    for &dx in sizes_2d {
        for &hr in &[2.0, 1.3] {
            for integ in [Integrator::Rk4, Integrator::Symplectic] {
                let mut s = base2.clone();
                s.resolution.dx = dx;
                s.resolution.h_over_dx = hr;
                s.time.integrator = integ;
                s.time.cfl = None;
                let (n, rate, top) = case::<DVec2>(s, args.steps);
                println!("| dam break 2D | {hr} | {integ:?} | {n} | {rate:.3e} | {top} |");
            }
        }
    }
    for &hr in &[1.3, 2.0] {
        for integ in [Integrator::Rk4, Integrator::Symplectic] {
            let mut s = base3.clone();
            s.resolution.dx = 0.04;
            s.resolution.h_over_dx = hr;
            s.time.integrator = integ;
            let (n, rate, top) = case::<DVec3>(s, args.steps.min(10));
            println!("| dam break 3D | {hr} | {integ:?} | {n} | {rate:.3e} | {top} |");
        }
    }
    println!(
        "\nparticle-steps/s = fluid particles × steps / wall time over {} steps after 3 warm-up steps \
         ({} rayon threads). RK4 makes 4 evaluations per step, symplectic 2; compare time to \
         solution with `solver SCENE.toml`.",
        args.steps,
        rayon::current_num_threads()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peer_wall_time_is_read_from_its_log() {
        let log = "...\ninterval_updating_configuration = 201.5\nTotal wall time for computation: 276.89 seconds.\n Error: please check the time step change\n";
        assert_eq!(peer_log_wall(log), Some(276.89));
        assert_eq!(peer_log_wall("no time here"), None);
        assert_eq!(peer_log_wall("Total wall time for computation: x"), None);
    }
}
