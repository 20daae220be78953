//! The shipped coarse ship scene (`scene/scenes/ship_3d.toml`, issue 18):
//! the simplified hull towed from rest runs finite for a few steps and its
//! force series is recorded, starting from Archimedes' buoyancy.

use glam::DVec3;
use sph_solver::{Scene, Simulation};
use std::time::Instant;

/// Steps run: enough for the ramp to start the hull moving and every stage
/// to act on the towed body's ghosts, few enough for CI (about 10 s here).
const STEPS: usize = 12;

/// At rest in hydrostatic water the vertical pressure force on the half hull
/// is its buoyancy ρ g V, V = (plan area / 2) × D = 0.065625 × 0.05 m³,
/// 32.19 N. The ghosts take the mirror point's pressure plus the hydrostatic
/// difference, and the mirrored hydrostatic field is linear in z, which the
/// interpolation reproduces away from the free surface; the bound, 5 %,
/// leaves room for the kernel cut by the surface across the draught of only
/// 2Δx. Measured: 32.186 N (−0.01 %; shared 2-core machine, the series is
/// printed). Without the hull shape the scene does not load.
#[test]
fn the_towed_ship_runs_finite_and_records_its_force_series() {
    let path = sph_scene::shipped::path("ship_3d.toml");
    let scene = Scene::parse(sph_scene::shipped::SHIP_3D, &path).expect("the shipped scene parses");
    let mut sim = Simulation::<DVec3>::new(scene);
    let (nf, ng) = (sim.fields.n_fluid, sim.fields.ghosts.len());
    let hull_ghosts = sim.fields.ghosts.iter().filter(|g| g.solid == 0).count();
    assert!(hull_ghosts > 200, "{hull_ghosts} hull ghosts");
    let mut series = vec![sim.body_states().remove(0)];
    let t0 = Instant::now();
    for _ in 0..STEPS {
        let dt = sim.next_dt();
        sim.step_by(dt).expect("finite step");
        series.push(sim.body_states().remove(0));
    }
    let secs = t0.elapsed().as_secs_f64();
    eprintln!(
        "{nf} fluid, {ng} ghosts ({hull_ghosts} on the hull); {STEPS} steps to t = {:.2e} s in {secs:.1} s: {:.3e} particle-steps/s",
        sim.time,
        (nf * STEPS) as f64 / secs
    );
    for s in &series {
        eprintln!(
            "t {:.5} x {:.6} u {:.5} F_p {:?} F_v {:?} cd {:?}",
            s.time,
            s.pose.position[0],
            s.velocity.linear[0],
            s.force_pressure,
            s.force_viscous,
            s.cd
        );
        let all = s
            .pose
            .position
            .iter()
            .chain(&s.velocity.linear)
            .chain(&s.force_pressure)
            .chain(&s.force_viscous);
        assert!(all.into_iter().all(|x| x.is_finite()), "{s:?}");
        assert!(s.cd.is_some_and(f64::is_finite), "{s:?}");
    }
    let buoyancy = 1000.0 * 9.81 * 0.065625 * 0.05;
    let fz = series[0].force_pressure[2];
    assert!(
        (fz / buoyancy - 1.0).abs() < 0.05,
        "F_z {fz} N vs ρgV {buoyancy} N"
    );
    // The hull moves (the ramp has started) and the fluid stays finite.
    let last = series.last().expect("series");
    assert!(last.velocity.linear[0] > 0.0 && last.time > 0.0);
    let n = sim.fields.n_fluid;
    assert!(sim.fields.pos[..n]
        .iter()
        .chain(&sim.fields.vel[..n])
        .all(|p| p.is_finite()));
}
