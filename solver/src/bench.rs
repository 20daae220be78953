//! `solver bench`: particle-steps per second and per-stage shares on the 2D dam
//! break at three sizes and the 3D dam break at one, with h/Δx = 2 and 1.3,
//! for both integrators. Prints a Markdown table.

use crate::scene::{Integrator, Scene};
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
    /// Δx = 0.025 (both integrators, default and doubled CFL) and 0.0125
    /// (symplectic; skipped with --quick), with its front positions.
    #[arg(long)]
    pub sphinxsys: bool,
    /// Instead: how cost and memory grow with the particle count (2D dam
    /// break at ≈20k–1.3M, 3D at ≈30k–1M fluid particles, each case in its
    /// own process for a clean peak RSS), the log-log slope, and 1 → 2
    /// threads at 2D ≈320k. With --quick the largest sizes are skipped.
    #[arg(long)]
    pub scaling: bool,
    /// One scaling case (`2d:DX` or `3d:DX`), run by `--scaling` in a child
    /// process; prints one `scaling-case` line.
    #[arg(long, hide = true)]
    pub scaling_case: Option<String>,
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

fn sphinxsys(quick: bool) -> anyhow::Result<()> {
    let base = Scene::parse(SPHINXSYS, Path::new("sphinxsys_dam_break_2d.toml"))?;
    println!("| Δx | integrator | CFL | fluid particles | steps | wall s (ours) | wall s (SPHinXsys) | front x at t = 0.51, 1.02, 1.53, 2.05 (SPHinXsys Δx=0.025: 2.29, 2.94, 3.76, 4.66) |");
    println!("|---|---|---|---|---|---|---|---|");
    // The default step (CFL 1.0 RK4, 0.5 symplectic) and a doubled one: how
    // much of the gap a larger stable step closes.
    for (dx, integ, cfl) in [
        (0.025, Integrator::Rk4, None),
        (0.025, Integrator::Rk4, Some(1.5)),
        (0.025, Integrator::Symplectic, None),
        (0.025, Integrator::Symplectic, Some(1.0)),
        (0.0125, Integrator::Symplectic, None),
    ] {
        if quick && dx < 0.02 {
            continue;
        }
        let mut s = base.clone();
        s.resolution.dx = dx;
        s.time.integrator = integ;
        s.time.cfl = cfl;
        let cfl_shown = cfl.unwrap_or(match integ {
            Integrator::Rk4 => 1.0,
            Integrator::Symplectic => 0.5,
        });
        let mut sim = Simulation::<DVec2>::new(s);
        let mut sink = FrontSink(Vec::new());
        let t0 = std::time::Instant::now();
        let summary = {
            let mut sinks: Vec<&mut dyn sph_core::FrameSink<DVec2>> = vec![&mut sink];
            sim.run(&mut sinks, &mut |_| {})
        };
        let summary = match summary {
            Ok(s) => s,
            Err(e) => {
                println!(
                    "| {dx} | {integ:?} | {cfl_shown} | {} | {} | diverged after {:.1} s wall: {e} | | |",
                    sim.fields.n_fluid,
                    sim.step,
                    t0.elapsed().as_secs_f64()
                );
                continue;
            }
        };
        let fronts: Vec<String> = SPHINXSYS_FRONT
            .iter()
            .map(|&(t, _)| {
                let k = sink
                    .0
                    .partition_point(|p| p.0 < t)
                    .clamp(1, sink.0.len() - 1);
                let (a, b) = (sink.0[k - 1], sink.0[k]);
                format!("{:.2}", a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0))
            })
            .collect();
        let theirs = SPHINXSYS_WALL
            .iter()
            .find(|w| w.0 == dx)
            .map(|w| w.1)
            .unwrap_or(f64::NAN);
        println!(
            "| {dx} | {integ:?} | {cfl_shown} | {} | {} | {:.1} | {theirs} | {} |",
            summary.fluid_particles,
            summary.steps,
            summary.wall,
            fronts.join(", ")
        );
    }
    Ok(())
}

pub(crate) const DAM_2D: &str = sph_scene::shipped::DAM_BREAK_2D;
pub(crate) const DAM_3D: &str = sph_scene::shipped::DAM_BREAK_3D;

fn case<V: Vector>(scene: Scene, steps: u64) -> (usize, f64, String) {
    let (n, rate, top, _) = case_timed::<V>(scene, steps);
    (n, rate, top)
}

/// [`case`], also returning the build time (s).
pub(crate) fn case_timed<V: Vector>(scene: Scene, steps: u64) -> (usize, f64, String, f64) {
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
    (n, n as f64 * steps as f64 / wall, top.join(", "), build)
}

/// Run the benchmark table.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    if args.sphinxsys {
        return sphinxsys(args.quick);
    }
    if let Some(spec) = &args.scaling_case {
        return crate::scaling::run_case(spec, args.steps);
    }
    if args.scaling {
        return crate::scaling::run(args.quick, args.steps);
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
