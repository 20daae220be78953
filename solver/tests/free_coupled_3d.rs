//! Free bodies two-way coupled with the fluid in 3D (issue 13, 6 degrees of
//! freedom): Archimedes on the shipped `floating_box_3d.toml`, action equals
//! reaction at every output, the recorded orientation of a spinning box, and
//! a neutrally buoyant cube that stays put.

mod common;

use glam::DVec3;
use sph_solver::bodies::{force_state, viscous_coefficient};
use sph_solver::{Scene, Simulation};
use sph_wire::BodyState;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// The shipped scene, run to `end`.
fn floating_box(end: f64) -> Scene {
    let mut sc = Scene::parse(
        sph_scene::shipped::FLOATING_BOX_3D,
        Path::new("floating_box_3d.toml"),
    )
    .expect("the shipped scene parses");
    sc.time.end = end;
    sc
}

/// The water level around the box from the fluid's volume (the 2D test's
/// reading, `free_coupled.rs`): V = W² L − A_b (L − z_bottom), with the
/// tank's W² = 1.44 m² and the box's A_b = 0.16 m² (the box stays level).
fn level(volume: f64, bottom: f64) -> f64 {
    (volume - 0.16 * bottom) / (0.64 - 0.16)
}

/// Archimedes in 3D: the box of half the water's density (H = 0.2 m),
/// released at rest with a draught of 0.6 H, heaves and settles at 0.5 H.
/// Asserted over the last 0.5 s of the scene's 1.5 s: draught within 2 % of
/// H of 0.5 H and |v| < 1 % √(gH) (the issue's bounds). The resolution is
/// coarse (H/Δx = 5, h/Δx = 1.3, 2,900 fluid particles, to stay well under a
/// minute) and the viscosity high (ν = 0.03 m²/s, Re = √(gH) H/ν = 9) so that
/// the heave is damped within the run; the equilibrium does not depend on ν.
/// Measured (2-core machine, shared): |draught/H − 0.5| ≤ 0.0093 over
/// t ∈ [1.0, 1.5] (0.0019 at 1.5 s), |v| ≤ 0.0042 m/s (bound 0.014), tilt
/// 6.7e-3 rad at the end. Without the coupling the box stays at 0.6 H
/// (error 10 % H) and the test fails; the roll and pitch must stay small
/// (|tilt| < 0.05 rad: the flat box is stable, GM = 5H/12).
#[test]
fn archimedes_box_of_half_density_floats_at_half_draught_in_3d() {
    let end = 1.5;
    let sc = floating_box(end);
    let vols: Arc<Mutex<Vec<f64>>> = Arc::default();
    let states: Arc<Mutex<Vec<BodyState>>> = Arc::default();
    let mut sim = Simulation::<DVec3>::new(sc);
    let s2 = states.clone();
    sim.body_sink = Some(Box::new(move |_step, s: &[BodyState]| {
        s2.lock().unwrap().extend_from_slice(s);
        Ok(())
    }));
    let v2 = vols.clone();
    let mut sink = common::FnSink(|f: &sph_core::FrameView<'_, DVec3>| {
        v2.lock().unwrap().push(f.volume.iter().sum());
    });
    let mut sinks: Vec<&mut dyn sph_core::FrameSink<DVec3>> = vec![&mut sink];
    sim.run(&mut sinks, &mut |_| {}).expect("run finishes");
    let (states, vols) = (states.lock().unwrap(), vols.lock().unwrap());
    assert_eq!(states.len(), vols.len());
    let (h, vmax) = (0.2, 0.01 * (9.81f64 * 0.2).sqrt());
    let mut worst = (0.0f64, 0.0f64);
    for (s, v) in states.iter().zip(vols.iter()) {
        let p = s.pose.position;
        let bottom = p[2] - 0.5 * h;
        let d = (level(*v, bottom) - bottom) / h;
        let u = DVec3::from_array(s.velocity.linear).length();
        eprintln!(
            "t {:.2} draught/H {d:.4} |v| {u:.4} x {:+.4} y {:+.4}",
            s.time,
            p[0] - 0.6,
            p[1] - 0.6
        );
        assert!(p.iter().all(|x| x.is_finite()));
        if s.time >= end - 0.5 {
            worst = (worst.0.max((d - 0.5).abs()), worst.1.max(u));
        }
    }
    eprintln!(
        "last second: |draught/H − 0.5| ≤ {:.4}, |v| ≤ {:.4} m/s",
        worst.0, worst.1
    );
    assert!(worst.0 < 0.02, "draught off by {} H", worst.0);
    assert!(worst.1 < vmax, "residual velocity {} m/s", worst.1);
    let table = sim.bodies().expect("a free body").clone();
    let k = table.kinematics(1, sim.time).expect("free body kinematics");
    let spin = k.spin.expect("a 3D rotation");
    let tilt = spin.rotation.mul_vec3(DVec3::Z).angle_between(DVec3::Z);
    eprintln!("tilt at the end {tilt:e} rad");
    assert!(tilt < 0.05, "the box tipped by {tilt} rad");
}

/// Action equals reaction for a 3D free body at every output: the force
/// recorded on the body is minus the force its ghosts exert on the fluid,
/// Σ_i m_i (a_i − a_i without the body's ghosts), to 1e-12 of Σ |m_i Δa_i|
/// (the same pair terms summed in two orders; as in 2D). The body moves.
#[test]
fn action_equals_reaction_on_a_free_body_in_3d() {
    let sc = floating_box(1.0);
    let mut sim = Simulation::<DVec3>::new(sc.clone());
    let visc = viscous_coefficient(&sc, &sim.ctx);
    for out in 0..3 {
        for _ in 0..10 {
            let dt = sim.next_dt();
            sim.step_by(dt).expect("step");
        }
        let recorded = sim.body_states();
        let table = sim.bodies().expect("a free body").clone();
        let mut f = force_state(&sc, &sim.ctx, &sim.fields, Some(&table), sim.time);
        f.grid.rebuild(&f.pos);
        let (on_fluid, scale) = common::bodies::ghost_force_on_fluid(&f, &sim.ctx, visc, 1);
        let b = recorded
            .iter()
            .find(|s| s.id == 1)
            .expect("body 1 recorded");
        let on_body = DVec3::from_array(b.force_pressure) + DVec3::from_array(b.force_viscous);
        let err = (on_body + on_fluid).length();
        assert!(b.velocity.linear[2].abs() > 0.0, "the body moves");
        assert!(
            err <= 1e-12 * scale,
            "output {out} t {}: on body {on_body}, on fluid {on_fluid}, |sum| {err:e}, scale {scale:e}",
            sim.time
        );
    }
}

/// The body state of free solid 1 of a 3D run, as the solver holds it.
fn state_of(table: &sph_solver::stages::BodyTable<DVec3>) -> sph_solver::free3::FreeState3 {
    table
        .with_free(|fb| match fb {
            sph_solver::coupled::FreeBodies::Space(c) => c.slot(1).map(|sl| sl.body.state),
            _ => None,
        })
        .flatten()
        .expect("solid 1 is a 3D free body")
}

/// A 3D free box given an initial spin ω0 = (3, 2, 1) rad/s (the scene's
/// vector `omega`) records its true orientation: at every output the
/// recorded quaternion, angular velocity vector and centre of gravity equal
/// the solver's body state (bitwise: the record is built from that state,
/// nothing is recomputed), and the recorded angle is the quaternion's twist
/// about z, 2·atan2(q_z, q_w). The box has turned by more than 0.1 rad
/// (measured 0.128 rad: the viscous fluid, ν = 0.03 m²/s, brakes the spin)
/// about an axis far from z, so a record of the angle about z alone (layout
/// 1, which wrote the identity for a 3D body) fails this test.
#[test]
fn a_spinning_3d_box_records_its_orientation_at_every_output() {
    let text = sph_scene::shipped::FLOATING_BOX_3D.replacen(
        "density_ratio = 0.5",
        "density_ratio = 0.5\nomega = [3.0, 2.0, 1.0]",
        1,
    );
    let mut sc = Scene::parse(&text, Path::new("spin.toml")).expect("scene parses");
    sc.time.end = 0.2;
    let mut sim = Simulation::<DVec3>::new(sc);
    let table = sim.bodies().expect("a free body").clone();
    let log: Arc<Mutex<Vec<(BodyState, sph_solver::free3::FreeState3)>>> = Arc::default();
    let l2 = log.clone();
    sim.body_sink = Some(Box::new(move |_step, s: &[BodyState]| {
        let b = s
            .iter()
            .find(|b| b.id == 1)
            .expect("body 1 recorded")
            .clone();
        l2.lock().unwrap().push((b, state_of(&table)));
        Ok(())
    }));
    let mut sinks: Vec<&mut dyn sph_core::FrameSink<DVec3>> = vec![];
    sim.run(&mut sinks, &mut |_| {}).expect("run finishes");
    let log = log.lock().unwrap();
    assert_eq!(log.len(), 5, "t = 0, 0.05, …, 0.2");
    assert_eq!(log[0].0.velocity.angular_velocity, [3.0, 2.0, 1.0]);
    for (s, st) in log.iter() {
        let q = st.rotation().to_array();
        assert_eq!(s.pose.orientation, q, "t {}", s.time);
        assert_eq!(s.velocity.angular_velocity, st.omega().to_array());
        assert_eq!(s.velocity.angular, st.omega().z);
        assert_eq!(s.pose.position, st.cog.to_array());
        assert_eq!(s.pose.angle, 2.0 * q[2].atan2(q[3]));
        let n: f64 = q.iter().map(|x| x * x).sum();
        assert!((n - 1.0).abs() < 1e-14, "unit quaternion: {n}");
    }
    let (last, _) = log.last().expect("outputs");
    let q = glam::DQuat::from_array(last.pose.orientation);
    let (axis, turned) = q.to_axis_angle();
    eprintln!("turned {turned:.4} rad about {axis:?} at t = {}", last.time);
    assert!(turned > 0.1, "turned {turned} rad");
    assert!(axis.z.abs() < 0.6, "axis {axis:?} is not about z alone");
}

/// A submerged cube (L = 0.2 m) of `density` in still water 0.5 m deep in a
/// 0.6 m tank, Δx = `dx`, to `end`.
fn submerged_cube(dx: f64, end: f64, density: f64) -> Scene {
    let text = format!(
        r#"name = "neutral-cube-3d"
dim = 3
[domain]
min = [0.0, 0.0, 0.0]
max = [0.6, 0.6, 0.6]
[resolution]
dx = {dx}
h_over_dx = 1.3
[time]
end = {end}
output_interval = 0.05
integrator = "rk4"
[fluid]
rho0 = 1000.0
reference_velocity = 2.0
[[fluid-block]]
min = [0.0, 0.0, 0.0]
max = [0.6, 0.6, 0.5]
pressure = "hydrostatic"
[[solid]]
shape = {{ type = "container", min = [0.0, 0.0, 0.0], max = [0.6, 0.6, 0.6] }}
wall = "free-slip"
[[solid]]
shape = {{ type = "rectangle", min = [0.2, 0.2, 0.15], max = [0.4, 0.4, 0.35] }}
wall = "no-slip"
[solid.motion]
type = "free"
density = {density}
[effects.gravity]
g = [0.0, 0.0, -9.81]
[effects.viscosity]
nu = 1.0e-2
[effects.density-diffusion]
delta = 0.1
"#
    );
    Scene::parse(&text, Path::new("neutral_cube.toml")).expect("test scene parses")
}

/// The largest distance of body 1's centre from (0.3, 0.3, 0.25) over a run,
/// in units of `dx`.
fn max_drift(sc: Scene, dx: f64) -> f64 {
    let (_, log) = common::bodies::run_logged::<DVec3>(sc);
    let log: Vec<BodyState> = log.into_iter().filter(|b| b.id == 1).collect();
    let mut drift = 0.0f64;
    for s in log.iter() {
        assert!(s.pose.position.iter().all(|x| x.is_finite()));
        let d = (DVec3::from_array(s.pose.position) - DVec3::new(0.3, 0.3, 0.25)).length() / dx;
        drift = drift.max(d);
    }
    drift
}

/// Neutral buoyancy in 3D: a cube as dense as the water around it stays
/// where it is. The issue's bound is 0.5 Δx over 10 s (`BODIES_LONG=1`:
/// 10 s); the CI run covers 1 s with the bound scaled to 0.05 Δx (a steady
/// drift scales with the window). "As dense as the water around it": the
/// fluid is weakly compressible, ρ = ρ0 (1 + g d/c0²) at the cube's centre
/// (d = 0.25 m, c0 = 20 m/s: 1006.13 kg/m³), as in the 2D test
/// (`free_coupled.rs`). Resolution L/Δx = 5 (Δx = 0.04 m, ≈ 2,700 fluid
/// particles). Measured (2-core machine, shared): 0.041 Δx in 1 s (≈ 38 s
/// with the control); `BODIES_LONG=1`: 0.365 Δx in 10 s (480 s, one
/// thread). The control: the same cube of 0.9 ρ0 rises by more than
/// 0.5 Δx within 0.5 s (buoyancy excess 0.11 g), so a coupling that lost
/// or mis-scaled the fluid's force would not pass for neutral.
#[test]
fn neutrally_buoyant_cube_stays_put_in_3d() {
    let dx = 0.04;
    let long = std::env::var_os("BODIES_LONG").is_some();
    let (end, bound) = if long { (10.0, 0.5) } else { (1.0, 0.05) };
    let rho_local = 1000.0 * (1.0 + 9.81 * 0.25 / (20.0f64 * 20.0));
    let drift = max_drift(submerged_cube(dx, end, rho_local), dx);
    eprintln!("neutral cube: max drift {drift:.5} Δx over {end} s");
    assert!(drift < bound, "drift {drift} Δx over {end} s");
    let light = max_drift(submerged_cube(dx, 0.5, 900.0), dx);
    eprintln!("cube of 0.9 rho0: max drift {light:.3} Δx over 0.5 s");
    assert!(light > 0.5, "a light cube stayed within {light} Δx");
}
