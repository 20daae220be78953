//! Plane Poiseuille flow (validation.md; Morris, Fox & Zhu 1997, J. Comput.
//! Phys. 136): u(y) = g_x/(2ν) y (d − y) between no-slip plates.
mod common;
use glam::DVec2;
use sph_solver::scene::PairGeometry::{Frozen, Moving};

/// At t = 6 s = 0.6 d²/ν the slowest transient mode has decayed to
/// e^{−π²·0.6} ≈ 0.3% of u_max; the velocity profile (mean u_x of each particle
/// layer of width Δx at the layer's mean y) must be within 1% of u_max of the
/// analytic one (the bound), which checks the viscous
/// operator and the no-slip ghost walls together.
#[test]
fn poiseuille_profile_within_one_percent() {
    check(None, Frozen);
}

/// The same bound with dual time stepping.
#[test]
fn poiseuille_profile_within_one_percent_dual() {
    check(Some(sph_solver::scene::Integrator::Dual), Frozen);
}

/// The same bound with dual time stepping's moving pairs (`[time]
/// pair_geometry = "moving"`).
#[test]
fn poiseuille_profile_within_one_percent_dual_moving_pairs() {
    check(Some(sph_solver::scene::Integrator::Dual), Moving);
}

fn check(
    integrator: Option<sph_solver::scene::Integrator>,
    pairs: sph_solver::scene::PairGeometry,
) {
    let mut scene = common::load("poiseuille_2d.toml");
    scene.time.pair_geometry = pairs;
    if let Some(i) = integrator {
        scene.time.integrator = i;
    }
    let (g, nu, d) = (0.8, 0.1, 1.0);
    let umax = g * d * d / (8.0 * nu);
    let dx = scene.resolution.dx;
    let nb = (d / dx).round() as usize;
    let mut worst = 0.0f64;
    common::run_with::<DVec2, _>(scene, |f| {
        // Profile: mean u_x and mean y of the particles in each layer of width Δx.
        let mut bins = vec![(0.0, 0.0, 0usize); nb];
        for i in 0..f.pos.len() {
            let b = ((f.pos[i].y / dx) as usize).min(nb - 1);
            bins[b].0 += f.vel[i].x;
            bins[b].1 += f.pos[i].y;
            bins[b].2 += 1;
        }
        let mut w = 0.0f64;
        for &(su, sy, n) in bins.iter().filter(|b| b.2 > 0) {
            let y = sy / n as f64;
            let exact = g / (2.0 * nu) * y * (d - y);
            w = w.max((su / n as f64 - exact).abs() / umax);
            if f.time > 5.99 {
                print!(" {:+.4}", (su / n as f64 - exact) / umax);
            }
        }
        println!(
            "{integrator:?} t = {:.1}: worst layer |u − u_exact| / u_max = {:.3}%",
            f.time,
            100.0 * w
        );
        worst = w;
    });
    assert!(worst < 0.01, "worst deviation {worst}");
}
