//! Taylor–Green vortex at Re = 100 (validation.md): kinetic energy decays as
//! KE(t) = KE(0) exp(−16π² t / Re).
mod common;
use glam::DVec2;
use sph_solver::scene::{Integrator, PairGeometry};

fn ke_ratio_at_1(dx: f64, integrator: Option<Integrator>, pairs: PairGeometry) -> f64 {
    let mut scene = common::load("taylor_green_2d.toml");
    scene.resolution.dx = dx;
    scene.time.pair_geometry = pairs;
    if let Some(i) = integrator {
        scene.time.integrator = i;
    }
    let mut ke0 = None;
    let mut ke1 = 0.0;
    common::run_with::<DVec2, _>(scene, |f| {
        let ke: f64 = (0..f.pos.len())
            .map(|i| 0.5 * f.rho[i] * f.volume[i] * f.vel[i].length_squared())
            .sum();
        ke0.get_or_insert(ke);
        ke1 = ke;
    });
    ke1 / ke0.expect("initial frame")
}

/// Error at t = 1 within 2% at the finest resolution (the bound),
/// within 5% at 50², and lower at 100² than at 50². (At 25², h = 0.08 spans a sixth of the box and
/// the error is not in the asymptotic range; it is not asserted.)
#[test]
fn taylor_green_energy_decay_matches_exact_law() {
    check(None, PairGeometry::Frozen);
}

/// The same bounds with dual time stepping, and 1% at 50² (measured 0.62%
/// at 50², 0.37% at 100²; 0.42% and 0.40% before dual took the ambient
/// pressure over the sub-steps' pairs, which it does here from t ≈ 0.3 on,
/// when the box's lowest pressure has drifted above zero). Until dual took its free-surface detection from
/// the pipeline's rule (none where the fluid fills its domain) it detected a
/// surface in this periodic box, kept the shift tangential at the voids and
/// measured 3.8% at 50².
#[test]
fn taylor_green_energy_decay_matches_exact_law_dual() {
    let errs = check(Some(Integrator::Dual), PairGeometry::Frozen);
    assert!(errs[0] < 0.01, "dual 50² error {errs:?}");
}

/// Dual time stepping with moving pairs (`[time] pair_geometry = "moving"`:
/// kernel gradients at the sub-steps' positions) integrates the same
/// semi-discrete system as RK4: at 100² its KE(1) is within 0.1% of RK4's
/// (measured +0.02%; the symplectic scheme +0.01%), and both are +1.2% from
/// the exact law there, the spatial error. Frozen pairs are 0.9% below RK4
/// (their density drift), which looks closer to the exact law (0.32%) only
/// by cancellation; this test fails for them. The bounds of `check` hold
/// except the fall with resolution: the error is +1.00% at 50² and +1.25% at
/// 100² (RK4 −3.0% and +1.23%: the spatial error changes sign there).
#[test]
fn taylor_green_with_moving_pairs_matches_rk4() {
    let rk4 = ke_ratio_at_1(1.0 / 100.0, Some(Integrator::Rk4), PairGeometry::Frozen);
    let exact = (-16.0 * std::f64::consts::PI.powi(2) / 100.0).exp();
    let mut errs = Vec::new();
    for &dx in &[1.0 / 50.0, 1.0 / 100.0] {
        let r = ke_ratio_at_1(dx, Some(Integrator::Dual), PairGeometry::Moving);
        let e = (r - exact).abs() / exact;
        println!(
            "dual, moving pairs, dx = 1/{:.0}: KE(1)/KE(0) = {r:.5} (exact {exact:.5}, RK4 at 1/100 {rk4:.5}), error {:.2}%",
            1.0 / dx,
            100.0 * e
        );
        errs.push((r, e));
    }
    let (r100, e100) = errs[1];
    assert!(errs[0].1 < 0.05, "50² error {errs:?}");
    assert!(e100 < 0.02, "100² error {errs:?}");
    let d = (r100 - rk4).abs() / rk4;
    assert!(
        d < 1e-3,
        "moving pairs {r100} against RK4 {rk4}: {:.3}%",
        100.0 * d
    );
}

fn check(integrator: Option<Integrator>, pairs: PairGeometry) -> Vec<f64> {
    let exact = (-16.0 * std::f64::consts::PI.powi(2) / 100.0).exp();
    let mut errs = Vec::new();
    for &dx in &[1.0 / 50.0, 1.0 / 100.0] {
        let r = ke_ratio_at_1(dx, integrator, pairs);
        let e = (r - exact).abs() / exact;
        println!(
            "{integrator:?} {pairs:?} dx = 1/{:.0}: KE(1)/KE(0) = {r:.5} (exact {exact:.5}), error {:.2}%",
            1.0 / dx,
            100.0 * e
        );
        errs.push(e);
    }
    assert!(
        errs.windows(2).all(|w| w[1] < w[0]),
        "error must fall with resolution: {errs:?}"
    );
    assert!(*errs.last().unwrap() < 0.02, "finest error {errs:?}");
    // 50²: within 5% (measured 3.0% RK4, 0.62% dual). This guards the free-
    // surface restriction of shifting: applied in this periodic box (no free
    // surface), it left the voids that open at the saddle points unfilled and
    // RK4 lost 23% of KE(1).
    assert!(errs[0] < 0.05, "50² error {errs:?}");
    errs
}
