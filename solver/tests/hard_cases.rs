//! Hard cases that break SPH codes (issue 7's suite, solver part): each asserts
//! the invariant that must survive, with the tolerance justified.
mod common;
use glam::DVec2;
use sph_core::FrameView;

/// Total energy of the fluid: kinetic + gravitational (−g·x) + the internal
/// energy of the linear equation of state, e(ρ) = c0² [ln(ρ/ρ0) + ρ0/ρ − 1]
/// per unit mass (de/dρ = p/ρ²).
fn energy(f: &FrameView<'_, DVec2>, g: DVec2, rho0: f64, c0: f64) -> f64 {
    (0..f.pos.len())
        .map(|i| {
            let m = f.rho[i] * f.volume[i];
            let r = f.rho[i] / rho0;
            m * (0.5 * f.vel[i].length_squared() - g.dot(f.pos[i])
                + c0 * c0 * (r.ln() + 1.0 / r - 1.0))
        })
        .sum()
}

/// Violent impact: the 2D dam break (L/20) run to t = 2 s, far past the impact
/// on the far wall (t ≈ 0.7 s) and the plunging back-flow. The state stays finite
/// (the run loop stops with an error otherwise), no particle ends up inside a
/// wall, and the total energy never exceeds its initial value by more than
/// 0.5% of the initial potential energy above the floor: the scheme only
/// dissipates (δ-term, α viscosity, ghost walls do no work), so growth beyond
/// time-integration round-off would be an instability.
#[test]
fn violent_impact_stays_finite_inside_the_tank_and_does_not_gain_energy() {
    let mut scene = common::load("default.toml");
    scene.resolution.dx = 0.05;
    scene.time.end = 2.0;
    scene.time.output_interval = 0.02;
    let (g, rho0, c0) = (DVec2::new(0.0, -9.81), 1000.0, scene.c0());
    let mut e0 = None;
    let mut pe0 = 0.0;
    let mut worst_gain = f64::NEG_INFINITY;
    let mut outside_max = 0;
    common::run_with::<DVec2, _>(scene, |f| {
        let e = energy(f, g, rho0, c0);
        if e0.is_none() {
            pe0 = (0..f.pos.len())
                .map(|i| f.rho[i] * f.volume[i] * 9.81 * f.pos[i].y)
                .sum();
        }
        let e0 = *e0.get_or_insert(e);
        worst_gain = worst_gain.max((e - e0) / pe0);
        let outside = f
            .pos
            .iter()
            .filter(|p| p.x < 0.0 || p.x > 4.0 || p.y < 0.0 || p.y > 3.0)
            .count();
        outside_max = outside_max.max(outside);
    });
    println!(
        "largest energy gain over E(0): {:.3e} of the initial potential energy",
        worst_gain
    );
    assert!(worst_gain < 5e-3, "energy grew by {worst_gain} of PE0");
    assert_eq!(outside_max, 0);
}
