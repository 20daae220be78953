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
}

const DAM_2D: &str = include_str!("../../launch/scenes/dam_break_2d.toml");
const DAM_3D: &str = include_str!("../../launch/scenes/dam_break_3d.toml");

fn case<V: Vector>(scene: Scene, steps: u64) -> (usize, f64, String) {
    let mut sim = Simulation::<V>::new(scene);
    for _ in 0..3 {
        let dt = sim.next_dt();
        if sim.step_by(dt).is_err() {
            break;
        }
    }
    sim.timers = crate::timers::StageTimers::default();
    let t0 = std::time::Instant::now();
    for _ in 0..steps {
        let dt = sim.next_dt();
        if let Err(e) = sim.step_by(dt) {
            eprintln!("bench case stopped: {e}");
            break;
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let total = sim.timers.total().max(1e-12);
    let mut shares: Vec<(&str, f64)> = sim.timers.seconds();
    shares.sort_by(|a, b| b.1.total_cmp(&a.1));
    let top: Vec<String> = shares
        .iter()
        .take(3)
        .map(|(n, t)| format!("{n} {:.0}%", 100.0 * t / total))
        .collect();
    let n = sim.fields.n_fluid;
    (n, n as f64 * steps as f64 / wall, top.join(", "))
}

/// Run the benchmark table.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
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
