//! Free bodies two-way coupled with the fluid (issue 13): Archimedes, a
//! neutrally buoyant body that stays put, action equals reaction at every
//! output, and contact that keeps a body out of the walls and out of another
//! body. `BODIES_LONG=1 cargo test --release -p sph-solver --test
//! free_coupled` runs the long versions (finer Δx, 10 s).

mod common;

use glam::DVec2;
use sph_solver::bodies::{force_state, viscous_coefficient};
use sph_solver::scene::Integrator;
use sph_solver::{Scene, Simulation};
use sph_wire::BodyState;
use std::path::Path;
use std::sync::{Arc, Mutex};

fn long() -> bool {
    std::env::var_os("BODIES_LONG").is_some()
}

/// A 1.6 m wide tank of still water 0.4 m deep with a free 0.4 × 0.2 m box
/// of `ratio` ρ0 whose bottom starts at `bottom` (wider than high: a square
/// of half the water's density is unstable upright, metacentric height
/// B²/(12d) − (H − d)/2 < 0, and would tip over).
fn floating_box(dx: f64, ratio: f64, bottom: f64, end: f64, nu: f64) -> Scene {
    let (w, top, depth, hb, wb) = (1.6, 0.7, 0.4, 0.2, 0.4);
    let text = format!(
        r#"name = "floating-box"
dim = 2
[domain]
min = [0.0, 0.0]
max = [{w}, {top}]
[resolution]
dx = {dx}
h_over_dx = 2.0
[time]
end = {end}
output_interval = 0.05
[fluid]
rho0 = 1000.0
reference_velocity = 2.0
[[fluid-block]]
min = [0.0, 0.0]
max = [{w}, {depth}]
pressure = "hydrostatic"
[[solid]]
shape = {{ type = "container", min = [0.0, 0.0], max = [{w}, {top}] }}
wall = "free-slip"
[[solid]]
shape = {{ type = "rectangle", min = [{x0}, {bottom}], max = [{x1}, {y1}] }}
wall = "no-slip"
[solid.motion]
type = "free"
density_ratio = {ratio}
[effects.gravity]
g = [0.0, -9.81]
[effects.density-diffusion]
delta = 0.1
[effects.viscosity]
nu = {nu}
"#,
        x0 = 0.5 * (w - wb),
        x1 = 0.5 * (w + wb),
        y1 = bottom + hb,
    );
    Scene::parse(&text, Path::new("floating-box.toml")).expect("test scene parses")
}

fn run_logged(sc: Scene) -> (Simulation<DVec2>, Vec<BodyState>) {
    common::bodies::run_logged(sc)
}

/// The level of the water around a floating box from the fluid's volume:
/// V = W L − w_b (L − y_bottom), so L = (V − w_b y_bottom)/(W − w_b). The
/// water is weakly compressible (the column shortens by about g d/(2c0²) of
/// its depth, 0.5 % here), so the draught is measured from the level the
/// water has, not from the 0.4 m it was filled to.
fn level(volume: f64, bottom: f64) -> f64 {
    (volume - 0.4 * bottom) / (1.6 - 0.4)
}

/// Archimedes: a box of half the water's density released with a draught of
/// 0.6 H (H = 0.2 m) heaves and settles at a draught of 0.5 H. Asserted over
/// the last second of the run: draught within 2 % of H of 0.5 H and
/// |v| < 1 % √(gH) (the issue's bounds). Resolution H/Δx = 10, ν = 0.01
/// m²/s (Re = √(gH) H/ν = 28: the viscosity damps the heave faster; the
/// equilibrium does not depend on it). Measured (2-core machine, Δx = 0.02,
/// 5 s): |draught/H − 0.5| ≤ 0.0103 over t ∈ [4, 5], |v| ≤ 0.0073 m/s (bound
/// 0.014). Without the coupling the box stays at 0.6 H and the test fails.
/// `BODIES_LONG=1`: Δx = 0.01 to t = 8 s, measured ±0.40 % H and
/// |v| ≤ 0.0018 m/s over t ∈ [7, 8] (329 s on the 2-core machine): the
/// draught error halves with Δx.
#[test]
fn archimedes_box_of_half_density_floats_at_half_draught() {
    let (dx, end) = if long() { (0.01, 8.0) } else { (0.02, 5.0) };
    let sc = floating_box(dx, 0.5, 0.28, end, 1e-2);
    let vols: Arc<Mutex<Vec<f64>>> = Arc::default();
    let states: Arc<Mutex<Vec<BodyState>>> = Arc::default();
    let mut sim = Simulation::<DVec2>::new(sc);
    let s2 = states.clone();
    sim.body_sink = Some(Box::new(move |_step, s: &[BodyState]| {
        s2.lock().unwrap().extend_from_slice(s);
        Ok(())
    }));
    let v2 = vols.clone();
    let mut sink = common::FnSink(|f: &sph_core::FrameView<'_, DVec2>| {
        v2.lock().unwrap().push(f.volume.iter().sum());
    });
    let mut sinks: Vec<&mut dyn sph_core::FrameSink<DVec2>> = vec![&mut sink];
    sim.run(&mut sinks, &mut |_| {}).expect("run finishes");
    let (states, vols) = (states.lock().unwrap(), vols.lock().unwrap());
    assert_eq!(states.len(), vols.len());
    let (h, vmax) = (0.2, 0.01 * (9.81f64 * 0.2).sqrt());
    let mut worst = (0.0f64, 0.0f64);
    for (s, v) in states.iter().zip(vols.iter()) {
        let bottom = s.pose.position[1] - 0.5 * h;
        let d = (level(*v, bottom) - bottom) / h;
        let u = s.velocity.linear[0].hypot(s.velocity.linear[1]);
        eprintln!(
            "t {:.2} draught/H {d:.4} |v| {u:.4} θ {:+.1e}",
            s.time, s.pose.angle
        );
        if s.time >= end - 1.0 {
            worst = (worst.0.max((d - 0.5).abs()), worst.1.max(u));
        }
    }
    eprintln!(
        "last second: |draught/H − 0.5| ≤ {:.4}, |v| ≤ {:.4} m/s",
        worst.0, worst.1
    );
    assert!(worst.0 < 0.02, "draught off by {} H", worst.0);
    assert!(worst.1 < vmax, "residual velocity {} m/s", worst.1);
}

/// A submerged 0.2 m box in still water 0.6 m deep (Δx = 0.02, ν = 0.01).
fn submerged_box(dx: f64, end: f64, density: f64) -> Scene {
    let text = format!(
        r#"name = "neutral-box"
dim = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 0.7]
[resolution]
dx = {dx}
[time]
end = {end}
output_interval = 0.1
[fluid]
rho0 = 1000.0
reference_velocity = 2.0
[[fluid-block]]
min = [0.0, 0.0]
max = [1.0, 0.6]
pressure = "hydrostatic"
[[solid]]
shape = {{ type = "container", min = [0.0, 0.0], max = [1.0, 0.7] }}
[[solid]]
shape = {{ type = "rectangle", min = [0.4, 0.2], max = [0.6, 0.4] }}
wall = "no-slip"
[solid.motion]
type = "free"
density = {density}
[effects.gravity]
g = [0.0, -9.81]
[effects.density-diffusion]
[effects.viscosity]
nu = 1.0e-2
"#
    );
    Scene::parse(&text, Path::new("neutral.toml")).expect("test scene parses")
}

/// A body as dense as the water around it stays where it is: drift of its
/// centre below 0.5 Δx over 10 s (`BODIES_LONG=1`); the CI run covers 2 s
/// with the bound scaled to 0.1 Δx (a steady drift scales with the window;
/// a transient would make this stricter, not looser).
///
/// "As dense as the water around it": the fluid is weakly compressible,
/// ρ = ρ0 + p/c0², so at the box's centre (0.3 m deep, c0 = 20 m/s) the water
/// is ρ0 (1 + g d/c0²) = 1007.36 kg/m³, and a body of exactly ρ0 is 0.74 %
/// light: it rises (measured 0.42 Δx in 2 s, so the issue's "density ρ0"
/// body fails the bound in the model, as it would in a real, compressible
/// liquid). The test gives the body the local density. Run with both
/// integrators (the body is integrated by the fluid's scheme). Measured:
/// 0.0088 Δx in 2 s with either; `BODIES_LONG=1`, 10 s: 0.0094 Δx (RK4 and
/// symplectic, 105 s on the 2-core machine).
#[test]
fn neutrally_buoyant_box_stays_put() {
    let (dx, end, bound) = if long() {
        (0.02, 10.0, 0.5)
    } else {
        (0.02, 2.0, 0.1)
    };
    let c0: f64 = 20.0;
    let rho_local = 1000.0 * (1.0 + 9.81 * 0.3 / (c0 * c0));
    for integrator in [Integrator::Rk4, Integrator::Symplectic] {
        let mut sc = submerged_box(dx, end, rho_local);
        sc.time.integrator = integrator;
        let (_sim, log) = run_logged(sc);
        let mut drift = 0.0f64;
        for s in &log {
            let d = (s.pose.position[0] - 0.5).hypot(s.pose.position[1] - 0.3) / dx;
            drift = drift.max(d);
            assert!(s.pose.position.iter().all(|x| x.is_finite()));
        }
        eprintln!("neutral box ({integrator:?}): max drift {drift:.6} Δx over {end} s");
        assert!(
            drift < bound,
            "{integrator:?}: drift {drift} Δx over {end} s"
        );
    }
}

/// Action equals reaction for a free body, at every output of a run: the
/// force recorded on the body (its `BodyState`) is minus the force its
/// ghosts exert on the fluid in the interaction pass, found independently as
/// Σ_i m_i (a_i − a_i without the body's ghosts). Both add the same pair
/// terms in different orders: agreement to 1e-12 of Σ |m_i Δa_i| (as for
/// prescribed bodies in `bodies.rs`). The body moves (it starts at 0.6 H
/// draught), so its ghosts are at the free pose: the recorded state and the
/// interaction pass must use the same one.
#[test]
fn action_equals_reaction_on_a_free_body_at_every_output() {
    let sc = floating_box(0.02, 0.5, 0.28, 1.0, 1e-2);
    let mut sim = Simulation::<DVec2>::new(sc.clone());
    let visc = viscous_coefficient(&sc, &sim.ctx);
    for out in 0..6 {
        for _ in 0..15 {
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
        let on_body = DVec2::new(
            b.force_pressure[0] + b.force_viscous[0],
            b.force_pressure[1] + b.force_viscous[1],
        );
        let err = (on_body + on_fluid).length();
        assert!(b.velocity.linear[1].abs() > 0.0, "the body moves");
        assert!(
            err <= 1e-12 * scale,
            "output {out} t {}: on body {on_body}, on fluid {on_fluid}, |sum| {err:e}, scale {scale:e}",
            sim.time
        );
    }
}

/// Two heavy boxes (3 ρ0) sink onto the bottom of a tank, the upper one onto
/// the lower: rapier's contact keeps every corner of each box inside the
/// container and out of the other box at every output, to 0.1 Δx (rapier's
/// contact is soft: it allows 1e-3 of its length unit, 0.2 mm here, and
/// corrects deeper overlaps over a few steps while the fluid load keeps
/// pressing; measured: the lowest corner 0.063 Δx below y = 0). Without the
/// contact pass the fluid alone cannot stop them (checked by disabling it:
/// at t = 0.3 s a corner of the lower box is 0.12 Δx below y = 0 and
/// sinking). Both come to rest, stacked (|v| < 0.05 m/s at t = 1.2 s;
/// measured 0.005 and 0.008).
#[test]
fn contact_keeps_sinking_boxes_out_of_the_wall_and_each_other() {
    let dx = 0.02;
    let text = r#"name = "two-sinking-boxes"
dim = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 0.7]
[resolution]
dx = 0.02
[time]
end = 1.2
output_interval = 0.02
[fluid]
rho0 = 1000.0
reference_velocity = 2.5
[[fluid-block]]
min = [0.0, 0.0]
max = [1.0, 0.5]
pressure = "hydrostatic"
[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [1.0, 0.7] }
[[solid]]
shape = { type = "rectangle", min = [0.4, 0.1], max = [0.6, 0.2] }
wall = "no-slip"
[solid.motion]
type = "free"
density_ratio = 3.0
[[solid]]
shape = { type = "rectangle", min = [0.44, 0.3], max = [0.64, 0.4] }
wall = "no-slip"
[solid.motion]
type = "free"
density_ratio = 3.0
[effects.gravity]
g = [0.0, -9.81]
[effects.density-diffusion]
[effects.viscosity]
nu = 1.0e-2
"#;
    let sc = Scene::parse(text, Path::new("two-boxes.toml")).expect("parses");
    let (sim, log) = run_logged(sc.clone());
    let shapes: Vec<sph_scene::Body> = sc
        .solids
        .iter()
        .map(|s| sph_scene::Body::from_shape(&s.shape).expect("2D shape"))
        .collect();
    let corners = |b: &sph_scene::Body| -> Vec<[f64; 2]> {
        match b {
            sph_scene::Body::Polygon { vertices } => vertices.clone(),
            sph_scene::Body::Rectangle { min, max } => {
                vec![*min, [max[0], min[1]], *max, [min[0], max[1]]]
            }
            other => panic!("unexpected {other:?}"),
        }
    };
    let tol = 0.1 * dx;
    let mut lowest = f64::INFINITY;
    for pair in log.chunks(2) {
        let placed: Vec<sph_scene::Body> = pair
            .iter()
            .map(|s| {
                let id = s.id as usize;
                let r = sc.solids[id].reference_point();
                shapes[id].moved(
                    [r[0], r[1]],
                    [s.pose.position[0], s.pose.position[1]],
                    s.pose.angle,
                )
            })
            .collect();
        for (k, b) in placed.iter().enumerate() {
            for c in corners(b) {
                lowest = lowest.min(c[1]);
                assert!(
                    c[0] > -tol && c[0] < 1.0 + tol && c[1] > -tol,
                    "t {}: a corner of body {} at {c:?} is through the container",
                    pair[0].time,
                    k + 1
                );
                let other = &placed[1 - k];
                let shrunk = |x: f64, y: f64| {
                    [(-tol, 0.0), (tol, 0.0), (0.0, -tol), (0.0, tol)]
                        .iter()
                        .all(|(a, b)| other.contains(x + a, y + b))
                };
                assert!(
                    !shrunk(c[0], c[1]),
                    "t {}: a corner of body {} at {c:?} is inside the other body",
                    pair[0].time,
                    k + 1
                );
            }
        }
    }
    let last = &log[log.len() - 2..];
    for s in last {
        let u = s.velocity.linear[0].hypot(s.velocity.linear[1]);
        eprintln!(
            "body {} at {:?} θ {:.3e} |v| {u:.4}",
            s.id, s.pose.position, s.pose.angle
        );
        assert!(u < 0.05, "body {} still moving at {u} m/s", s.id);
    }
    eprintln!("lowest corner y = {lowest:.5} m ({:.3} Δx)", lowest / dx);
    assert!(
        last[1].pose.position[1] > last[0].pose.position[1] + 0.09,
        "stacked"
    );
    let _ = sim;
}
