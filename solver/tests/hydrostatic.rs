//! Hydrostatic column (validation.md, "Hydrostatics": p(y) = ρ0 g (H − y)).
mod common;
use glam::DVec2;
use sph_solver::scene::PairGeometry::{Frozen, Moving};

/// After settling (t = 2 s ≈ 45 acoustic crossings of the 1 m column), the mean
/// pressure of the bottom particle row matches ρ0 g (H − y) within 1% (the
/// issue's bound; the ghost-wall MLS interpolation is exact for the linear
/// hydrostatic field, so the remaining error is the weak compressibility),
/// max |u| < 1% of √(gH), and no particle leaves the tank.
#[test]
fn hydrostatic_pressure_error_below_one_percent() {
    check(sph_solver::scene::Integrator::Rk4, Frozen);
}

/// The same bounds with the 2nd-order symplectic scheme.
#[test]
fn hydrostatic_pressure_error_below_one_percent_symplectic() {
    check(sph_solver::scene::Integrator::Symplectic, Frozen);
}

/// The same bounds with dual time stepping (advection steps with acoustic
/// sub-steps over frozen pairs and cached ghost weights).
#[test]
fn hydrostatic_pressure_error_below_one_percent_dual() {
    check(sph_solver::scene::Integrator::Dual, Frozen);
}

/// The same bounds with dual time stepping's moving pairs (kernel gradients
/// at the sub-steps' positions, `[time] pair_geometry = "moving"`).
#[test]
fn hydrostatic_pressure_error_below_one_percent_dual_moving_pairs() {
    check(sph_solver::scene::Integrator::Dual, Moving);
}

fn check(integrator: sph_solver::scene::Integrator, pairs: sph_solver::scene::PairGeometry) {
    let mut scene = common::load("hydrostatic_2d.toml");
    scene.time.integrator = integrator;
    scene.time.pair_geometry = pairs;
    let (rho0, g, h_col, dx) = (1000.0, 9.81, 1.0, scene.resolution.dx);
    let mut last = None;
    common::run_with::<DVec2, _>(scene, |f| {
        if f.time < 1.999 {
            return;
        }
        let (mut sp, mut se, mut n) = (0.0, 0.0, 0);
        for i in 0..f.pos.len() {
            if f.pos[i].y < dx {
                sp += f.pressure[i];
                se += rho0 * g * (h_col - f.pos[i].y);
                n += 1;
            }
        }
        let umax = f.vel.iter().map(|u| u.length()).fold(0.0, f64::max);
        let escaped = f
            .pos
            .iter()
            .filter(|p| p.x < 0.0 || p.x > 1.0 || p.y < 0.0)
            .count();
        last = Some((sp / se, umax, escaped, n));
    });
    let (ratio, umax, escaped, n) = last.expect("final frame");
    println!("{integrator:?} {pairs:?}: bottom row ({n} particles): p/p_exact = {ratio:.5}, max|u| = {umax:.3e} m/s");
    assert!((ratio - 1.0).abs() < 0.01, "bottom pressure ratio {ratio}");
    assert!(umax < 0.01 * (g * h_col).sqrt(), "max |u| = {umax}");
    assert_eq!(escaped, 0);
}
