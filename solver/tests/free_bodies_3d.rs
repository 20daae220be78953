//! Free rigid bodies in 3D without fluid (issue 13, 6 degrees of freedom):
//! mass properties against closed forms, a body under a constant force and
//! a torque about a principal axis with an offset centre of gravity
//! following x = x0 + ½at², θ = θ0 + ½αt² to 1e-9, and torque-free
//! precession of a symmetric top (Euler's equations in the body frame).

use glam::{DMat3, DQuat, DVec3};
use sph_scene::Shape;
use sph_solver::free3::{FreeBody3, MassProps3, MassPropsError};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn cuboid(lo: [f64; 3], hi: [f64; 3]) -> Shape {
    Shape::Rectangle {
        min: lo.to_vec(),
        max: hi.to_vec(),
    }
}

/// A box's and a sphere's mass and inertia tensor equal the textbook values
/// (closed forms evaluated in a different order: 1e-12 relative), and a CoG
/// offset d adds m(|d|²E − d dᵀ): with d off the axes the tensor gains the
/// products of inertia −m d_i d_j.
#[test]
fn mass_and_inertia_tensor_from_shape_and_cog_offset() {
    let rho = 500.0;
    let (a, b, c) = (0.4, 0.3, 0.2);
    let bx = cuboid([1.0, 1.0, 1.0], [1.0 + a, 1.0 + b, 1.0 + c]);
    let d = [0.05, -0.02, 0.0];
    let p = MassProps3::of(&bx, rho, d).expect("box");
    let m = rho * a * b * c;
    assert!(rel(p.mass, m) < 1e-12, "{p:?}");
    let i = p.inertia;
    let d2 = d[0] * d[0] + d[1] * d[1];
    assert!(
        rel(
            i.x_axis.x,
            m * (b * b + c * c) / 12.0 + m * (d2 - d[0] * d[0])
        ) < 1e-12
    );
    assert!(
        rel(
            i.y_axis.y,
            m * (a * a + c * c) / 12.0 + m * (d2 - d[1] * d[1])
        ) < 1e-12
    );
    assert!(rel(i.z_axis.z, m * (a * a + b * b) / 12.0 + m * d2) < 1e-12);
    assert!(rel(i.y_axis.x, -m * d[0] * d[1]) < 1e-12 && i.y_axis.x == i.x_axis.y);
    assert!((i * p.inv_inertia - DMat3::IDENTITY).abs_diff_eq(DMat3::ZERO, 1e-12));
    let g = [1.0 + 0.5 * a + d[0], 1.0 + 0.5 * b + d[1], 1.0 + 0.5 * c];
    assert!((0..3).all(|k| (p.cog[k] - g[k]).abs() < 1e-15), "{p:?}");

    let ball = Shape::Circle {
        center: vec![0.0, 0.0, 2.0],
        radius: 0.25,
    };
    let p = MassProps3::of(&ball, rho, [0.0; 3]).expect("sphere");
    let m = rho * 4.0 / 3.0 * std::f64::consts::PI * 0.25f64.powi(3);
    assert!(rel(p.mass, m) < 1e-12 && rel(p.inertia.z_axis.z, 0.4 * m * 0.0625) < 1e-12);
    assert_eq!(p.cog, [0.0, 0.0, 2.0]);
    let wall = Shape::Container {
        min: vec![0.0; 3],
        max: vec![1.0; 3],
    };
    assert_eq!(
        MassProps3::of(&wall, rho, [0.0; 3]),
        Err(MassPropsError::NotABody("container"))
    );
}

/// No fluid: a constant force F at G and a torque τ about G along z, a
/// principal axis of the box with its CoG offset along x (the offset keeps
/// the tensor diagonal), from rest, steps of unequal length (a geometric
/// sequence). G follows x0 + ½(F/m + g)t²; the body turns about z by
/// θ = ½(τ/I_zz)t² and a corner follows G + R_z(θ)(x0 − G0). The translation
/// update is exact; the rotation's RK4 error for q(t) = exp(θ(t)/2 ẑ) is
/// O(dt⁴) globally, (αt dt)⁴ ≈ 1e-11 here, so 1e-9 holds with room. A
/// torque read in the wrong frame or an inertia without the offset's m d²
/// misses θ by O(1) and fails; so does a rotation integrated to first order
/// (the quaternion update without its stages misses by O(α t dt) ≈ 1e-3).
#[test]
fn constant_force_and_torque_from_rest_follow_half_a_t_squared() {
    let bx = cuboid([0.0, 0.0, 0.0], [0.4, 0.3, 0.2]);
    let props = MassProps3::of(&bx, 800.0, [0.1, 0.0, 0.0]).expect("box");
    let (f, tau, g) = ([3.0, -2.0, 1.0], [0.0, 0.0, 0.05], [0.0, 0.0, -9.81]);
    let mut body = FreeBody3::at_rest(props);
    let x0 = DVec3::from_array(props.cog);
    let corner = [0.4, 0.3, 0.2];
    let a = DVec3::from_array(f) / props.mass + DVec3::from_array(g);
    let alpha = tau[2] / props.inertia.z_axis.z;
    let (mut t, mut dt, mut worst) = (0.0, 2e-4, 0.0f64);
    while t < 1.0 {
        body.step(f, tau, g, dt);
        t += dt;
        dt *= 1.001;
        let theta = 0.5 * alpha * t * t;
        let x = x0 + 0.5 * a * t * t;
        let s = &body.state;
        let r = DQuat::from_rotation_z(theta);
        let p = x + r.mul_vec3(DVec3::from_array(corner) - x0);
        let angle = 2.0 * s.rotation().z.atan2(s.rotation().w);
        let err = [
            (s.cog - x).length(),
            (s.vel - a * t).length(),
            (angle - theta).abs(),
            (s.omega() - DVec3::Z * alpha * t).length(),
            (DVec3::from_array(body.place(corner)) - p).length(),
        ];
        worst = err.iter().fold(worst, |w, e| w.max(*e));
    }
    eprintln!("worst error over {t:.3} s: {worst:e}");
    assert!(worst < 1e-9, "worst error {worst:e}");
}

/// Torque-free precession of a symmetric top (box 0.2 × 0.2 × 0.6 m,
/// I1 = I2 ≠ I3): from ω_b(0) = (ω⊥, 0, ω3) Euler's equations give
/// ω_b(t) = (ω⊥ cos Ωt, ω⊥ sin Ωt, ω3) with Ω = (I3 − I1) ω3 / I1, and the
/// angular momentum in the scene frame, L = R I ω_b, stays what it was.
/// RK4 at dt = 1e-3 s over 5 s (|ω| dt ≈ 5e-3): global error ≈ (ω dt)⁴ t ω
/// ≈ 1e-8 relative; bound 1e-7 of |ω|. Without the gyroscopic term
/// ω_b × I ω_b the body-frame rate stays constant and misses by ω⊥ ≈ 1; a
/// rotation composed on the wrong side (ω in the scene frame) breaks the
/// conservation of L by O(1).
#[test]
fn torque_free_symmetric_top_precesses() {
    let bx = cuboid([0.0, 0.0, 0.0], [0.2, 0.2, 0.6]);
    let props = MassProps3::of(&bx, 1000.0, [0.0; 3]).expect("box");
    let (i1, i3) = (props.inertia.x_axis.x, props.inertia.z_axis.z);
    let (wp, w3) = (1.0, 4.0);
    let mut body = FreeBody3::at_rest(props);
    body.state.omega_b = DVec3::new(wp, 0.0, w3);
    let l0 = props.inertia * body.state.omega_b;
    let big = (i3 - i1) * w3 / i1;
    let dt = 1e-3;
    let (mut worst_w, mut worst_l) = (0.0f64, 0.0f64);
    for n in 1..=5000 {
        body.step([0.0; 3], [0.0; 3], [0.0; 3], dt);
        let t = n as f64 * dt;
        let s = &body.state;
        let exact = DVec3::new(wp * (big * t).cos(), wp * (big * t).sin(), w3);
        worst_w = worst_w.max((s.omega_b - exact).length());
        let l = s.rotation().mul_vec3(props.inertia * s.omega_b);
        worst_l = worst_l.max((l - l0).length() / l0.length());
    }
    let scale = wp.hypot(w3);
    eprintln!("Ω = {big:.4} rad/s: |ω_b − exact| ≤ {worst_w:e}, |ΔL|/|L| ≤ {worst_l:e}");
    assert!(worst_w < 1e-7 * scale, "body rate off by {worst_w:e}");
    assert!(worst_l < 1e-7, "angular momentum drifts by {worst_l:e}");
}

/// Contact in 3D, no fluid (rapier3d-f64 on each step's displacement, the
/// coupled path of `coupled3.rs` driven by RK4 stages as the stepper does):
/// a heavy box thrown down at 1 m/s while tumbling (ω = (3, 2, 0) rad/s)
/// hits the floor of its tank at ≈ 1.7 m/s. rapier's contact is soft: a
/// resting body sags into the floor by its allowed penetration (1e-3 of its
/// length unit, the box's diagonal: 0.3 mm) plus the static deflection of
/// its contact spring, g/(2π · 30 Hz)² = 0.28 mm, 0.58 mm in all (measured
/// 0.68 mm, at rest and at the impact alike; 2D's sinking boxes: 1.3 mm).
/// Asserted: no corner ever goes deeper than one step's travel at the impact
/// speed (|v| Δt = 1.7 mm), and the box ends at rest (|v| < 0.05 m/s after
/// 1.5 s). Without the contact pass the box falls through the floor (metres
/// below it by the end) and the test fails.
#[test]
fn contact_keeps_a_tumbling_box_out_of_the_floor() {
    let text = r#"name = "box-drop-3d"
dim = 3
[domain]
min = [0.0, 0.0, 0.0]
max = [1.0, 1.0, 1.0]
[resolution]
dx = 0.05
[time]
end = 1.0
output_interval = 0.1
[fluid]
rho0 = 1000.0
reference_velocity = 1.0
[[fluid-block]]
min = [0.0, 0.0, 0.0]
max = [1.0, 1.0, 0.1]
[[solid]]
shape = { type = "container", min = [0.0, 0.0, 0.0], max = [1.0, 1.0, 1.0] }
[[solid]]
shape = { type = "rectangle", min = [0.4, 0.4, 0.2], max = [0.6, 0.6, 0.3] }
[solid.motion]
type = "free"
density = 3000.0
velocity = [0.0, 0.0, -1.0]
[effects.gravity]
g = [0.0, 0.0, -9.81]
"#;
    let sc = sph_solver::Scene::parse(text, std::path::Path::new("drop.toml")).expect("scene");
    let mut c = sph_solver::coupled3::Coupled3::from_scene(&sc).expect("a free body");
    c.slots[0].body.state.omega_b = DVec3::new(3.0, 2.0, 0.0);
    let corners: Vec<[f64; 3]> = (0..8)
        .map(|k| {
            [
                if k & 1 == 0 { 0.4 } else { 0.6 },
                if k & 2 == 0 { 0.4 } else { 0.6 },
                if k & 4 == 0 { 0.2 } else { 0.3 },
            ]
        })
        .collect();
    let diag = (0.2f64 * 0.2 + 0.2 * 0.2 + 0.1 * 0.1).sqrt();
    let dt = 1e-3;
    let (mut lowest, mut late, mut touched) = (f64::INFINITY, f64::INFINITY, 0usize);
    for n in 0..1500 {
        c.begin_step();
        for (w, cf, last) in [
            (1.0, 0.5, false),
            (2.0, 0.5, false),
            (2.0, 1.0, false),
            (1.0, 0.0, true),
        ] {
            c.set_load(1, DVec3::ZERO, DVec3::ZERO);
            c.rk4_stage(w, cf * dt, last, dt / 6.0);
        }
        touched += c.resolve_contacts(dt);
        let b = &c.slots[0].body;
        let z = corners
            .iter()
            .map(|p| b.place(*p)[2])
            .fold(f64::INFINITY, f64::min);
        lowest = lowest.min(z);
        if n >= 1000 {
            late = late.min(z);
        }
    }
    let s = &c.slots[0].body.state;
    eprintln!(
        "lowest corner {lowest:e} m ({:.2e} of the diagonal), over the last 0.5 s {late:e} m, contact on {touched} steps, |v| {:.2e}, |ω| {:.2e}",
        lowest / diag,
        s.vel.length(),
        s.omega().length()
    );
    assert!(touched > 0, "the box never touched the floor");
    let travel = 1.7 * dt;
    assert!(
        lowest > -travel,
        "a corner went {lowest:e} m into the floor"
    );
    assert!(
        s.vel.length() < 0.05,
        "not at rest: |v| = {}",
        s.vel.length()
    );
}
