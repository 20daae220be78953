//! Thread-count parity and the 3D dam break through impact.
mod common;
use glam::{DVec2, DVec3};

/// The same scene with 1 and 2 rayon threads gives bitwise-identical states:
/// every neighbour sum runs on one thread in the grid's fixed order.
#[test]
fn one_and_two_threads_give_bitwise_identical_states() {
    parity(None);
}

/// The same with dual time stepping (pair list, cached ghost weights).
#[test]
fn one_and_two_threads_give_bitwise_identical_states_dual() {
    parity(Some(sph_solver::scene::Integrator::Dual));
}

/// The same for dual time stepping with a moving body under a background
/// pressure (the towed cylinder: the ambient pressure's sums, the minimum
/// pressure that sets it).
#[test]
fn one_and_two_threads_give_bitwise_identical_states_dual_towed() {
    parity_of(|| {
        let mut scene = common::load("towed_cylinder_2d.toml");
        scene.time.integrator = sph_solver::scene::Integrator::Dual;
        scene.fluid_blocks[0].pressure = sph_solver::scene::InitialPressure::Uniform(10.0);
        scene.resolution.dx = 0.2;
        scene.time.end = 1.2;
        scene
    });
}

/// The same for dual time stepping with moving pairs (kernel gradients at
/// the sub-steps' positions), on the towed cylinder: moving ghosts too.
#[test]
fn one_and_two_threads_give_bitwise_identical_states_dual_moving_pairs() {
    parity_of(|| {
        let mut scene = common::load("towed_cylinder_2d.toml");
        scene.time.integrator = sph_solver::scene::Integrator::Dual;
        scene.time.pair_geometry = sph_solver::scene::PairGeometry::Moving;
        scene.resolution.dx = 0.2;
        scene.time.end = 1.2;
        scene
    });
}

fn parity(integrator: Option<sph_solver::scene::Integrator>) {
    parity_of(|| {
        let mut scene = common::load("dam_break_2d.toml");
        if let Some(i) = integrator {
            scene.time.integrator = i;
        }
        scene.resolution.dx = 0.05;
        scene.time.end = 0.1;
        scene
    });
}

fn parity_of(make: impl Fn() -> sph_solver::Scene + Sync) {
    let run = |threads: usize| {
        common::on_threads(threads, || {
            let sim = common::run_with::<DVec2, _>(make(), |_| {});
            let f = &sim.fields;
            (f.pos.clone(), f.vel.clone(), f.rho.clone(), f.id.clone())
        })
    };
    let (a, b) = (run(1), run(2));
    assert!(a.0.len() > 100);
    assert!(a
        .0
        .iter()
        .zip(&b.0)
        .all(|(x, y)| x.x.to_bits() == y.x.to_bits() && x.y.to_bits() == y.y.to_bits()));
    assert!(a
        .1
        .iter()
        .zip(&b.1)
        .all(|(x, y)| x.x.to_bits() == y.x.to_bits() && x.y.to_bits() == y.y.to_bits()));
    assert!(a
        .2
        .iter()
        .zip(&b.2)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_eq!(a.3, b.3);
}

/// The 3D dam break runs through the impact on the far wall (t ≈ 0.7 s) to
/// t = 1.2 s with every state finite (the run loop stops with an error
/// otherwise) and no particle through a wall by more than Δx (the wall guard
/// keeps them on the fluid side; this checks it is in the pipeline and works).
#[test]
fn dam_break_3d_runs_through_impact() {
    let scene = common::load("dam_break_3d.toml");
    let dx = scene.resolution.dx;
    let mut xmax = 0.0f64;
    let sim = common::run_with::<DVec3, _>(scene, |f| {
        xmax = xmax.max(f.pos.iter().map(|p| p.x).fold(0.0, f64::max));
    });
    assert!((sim.time - 1.2).abs() < 1e-9);
    assert!(xmax > 4.0 - 2.0 * dx, "front reached x = {xmax}, no impact");
    let f = &sim.fields;
    let outside = f.pos[..f.n_fluid]
        .iter()
        .filter(|p| p.x < -dx || p.x > 4.0 + dx || p.y < -dx || p.z < -dx || p.z > 1.0 + dx)
        .count();
    assert_eq!(outside, 0);
}
