//! Why `sph_solver::free` integrates a free body itself: rapier's step
//! (semi-implicit Euler) against the exact constant-load update, for a body
//! under a constant force and torque, no fluid, no gravity.
//!
//! `cargo run --release -p sph-solver --example free_body_integrators`

use rapier2d_f64::prelude::*;
use sph_solver::free::{FreeBody, MassProps};

fn main() {
    let (dt, n) = (1e-3, 1000usize);
    let t = dt * n as f64;
    // A unit disc of density 1: m = π, I = π/2; a = 1 m/s², α = 2 rad/s².
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    let h = bodies.insert(RigidBodyBuilder::dynamic().build());
    colliders.insert_with_parent(
        ColliderBuilder::ball(1.0).density(1.0).build(),
        h,
        &mut bodies,
    );
    let m = bodies[h].mass();
    let inertia = std::f64::consts::PI / 2.0;
    let (a, alpha) = (1.0, 2.0);
    bodies[h].add_force(vector![m * a, 0.0], true);
    bodies[h].add_torque(inertia * alpha, true);
    let params = IntegrationParameters {
        dt,
        ..IntegrationParameters::default()
    };
    let mut pipeline = PhysicsPipeline::new();
    let mut islands = IslandManager::new();
    let mut broad = DefaultBroadPhase::new();
    let mut narrow = NarrowPhase::new();
    let mut ij = ImpulseJointSet::new();
    let mut mj = MultibodyJointSet::new();
    let mut ccd = CCDSolver::new();
    for _ in 0..n {
        pipeline.step(
            &vector![0.0, 0.0],
            &params,
            &mut islands,
            &mut broad,
            &mut narrow,
            &mut bodies,
            &mut colliders,
            &mut ij,
            &mut mj,
            &mut ccd,
            None,
            &(),
            &(),
        );
    }
    let x = bodies[h].translation().x;
    let th = bodies[h].rotation().angle();
    let shape = sph_scene::Shape::Circle {
        center: vec![0.0, 0.0],
        radius: 1.0,
    };
    let mut own = FreeBody::at_rest(MassProps::of(&shape, 1.0, [0.0, 0.0]).expect("disc"));
    for _ in 0..n {
        own.step(
            [own.props.mass * a, 0.0],
            own.props.inertia * alpha,
            [0.0; 2],
            dt,
        );
    }
    let (xe, te) = (0.5 * a * t * t, 0.5 * alpha * t * t);
    println!("constant force and torque, dt = {dt:e} s, t = {t} s: exact x = {xe}, θ = {te}");
    println!(
        "rapier step     : x error {:.3e} m, θ error {:.3e} rad",
        x - xe,
        th - te
    );
    println!(
        "free::FreeBody  : x error {:.3e} m, θ error {:.3e} rad",
        own.state.cog[0] - xe,
        own.state.angle - te
    );
}
