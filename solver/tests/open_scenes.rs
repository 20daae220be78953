//! The shipped open-flow scenes of the paper (issue 14): the Fig. 1 cylinder
//! at Re = 100 with inflow/outflow (`open_cylinder_2d.toml`) and the §V.C
//! ellipse beneath a free surface with splitting (`ellipse_free_surface_2d.toml`).
//! CI runs each briefly (coarsened where it says so): the run stays finite and
//! the particle count changes only by what the stages report.

mod common;
use glam::DVec2;
use sph_solver::{Scene, Simulation};

/// Step `scene` to its end, checking after every step that the fluid count
/// is start + 3 · splits + injected − deleted; returns the simulation.
fn run_counting(scene: Scene) -> Simulation<DVec2> {
    let end = scene.time.end;
    let mut sim = Simulation::<DVec2>::new(scene);
    let n0 = sim.fields.n_fluid;
    while sim.time < end - 1e-12 {
        let dt = sim.next_dt().min(end - sim.time);
        common::step_counted(&mut sim, dt, n0);
    }
    let f = &sim.fields;
    let n = f.n_fluid;
    assert!(f.pos[..n].iter().all(|x| x.is_finite()));
    assert!(f.vel[..n].iter().all(|u| u.is_finite()));
    let ids: std::collections::HashSet<u64> = f.id.iter().copied().collect();
    assert_eq!(ids.len(), n, "ids stay unique");
    sim
}

/// The cylinder in a stream at its shipped resolution (D/Δx = 10) for 1 s:
/// particles are injected and deleted (the ramp has moved the stream by
/// ≈ 0.18 m, about two lattice columns), the count adds up at every step,
/// and Cd, Cl of the fixed cylinder are finite.
#[test]
fn open_cylinder_short_run_is_finite_and_its_count_adds_up() {
    let mut scene = common::load("open_cylinder_2d.toml");
    scene.time.end = 1.0;
    let sim = run_counting(scene);
    let c = sim.particle_counts();
    assert!(c.injected > 0 && c.deleted > 0 && c.splits == 0, "{c:?}");
    let states = sim.body_states();
    assert_eq!(states.len(), 1);
    let s = &states[0];
    assert!(
        s.cd.is_some_and(f64::is_finite) && s.cl.is_some_and(f64::is_finite),
        "{s:?}"
    );
}

/// The ellipse beneath a free surface, coarsened to c/Δx = 5 for CI, for
/// 0.3 s: every mother in the split region x/c > −1.5, y/c > −2 becomes four
/// daughters at once, the stream injects at x/c = −6 and deletes at x/c = 24,
/// and the count adds up at every step.
#[test]
fn ellipse_free_surface_short_run_is_finite_and_its_count_adds_up() {
    let mut scene = common::load("ellipse_free_surface_2d.toml");
    scene.resolution.dx = 0.2;
    scene.time.end = 0.3;
    let sim = run_counting(scene);
    let c = sim.particle_counts();
    assert!(c.splits > 0 && c.injected > 0 && c.deleted > 0, "{c:?}");
    let f = &sim.fields;
    // No mother is left in the split region (daughters never split again).
    let left = (0..f.n_fluid)
        .filter(|&i| {
            let x = f.pos[i];
            x.x > -1.5 + 0.2 && x.y > -2.0 + 0.2 && f.flags[i] & sph_core::frame::flags::SPLIT == 0
        })
        .count();
    assert_eq!(left, 0, "mothers left unsplit in the split region");
}
