//! The log-law wall function (`[effects.wall-friction]`): the friction
//! velocity satisfies the law of the wall it is defined by, and in a channel
//! the first particle layer decelerates exactly as the wall-stress ODE says
//! while the layers above it keep their velocity.
mod common;
use glam::DVec2;
use sph_solver::stages::WallLaw;
use sph_solver::Scene;
use std::path::Path;

const WATER: WallLaw = WallLaw {
    nu: 1.0e-6,
    kappa: 0.41,
    b: 5.2,
};

/// In the log region u_t/u* = ln(y u*/ν)/κ + B holds to round-off; in the
/// viscous sublayer u_t/u* = y⁺; the two branches meet at y⁺ ≈ 11.06 (within
/// 0.1%: the switch is the fixed point of the same law); u_t = 0 gives u* = 0.
#[test]
fn friction_velocity_satisfies_the_law_of_the_wall() {
    for &(ut, y) in &[(3.0, 1.8e-3), (0.5, 1.0e-2), (10.0, 1.0e-4)] {
        let us = WATER.friction_velocity(ut, y);
        let yp = y * us / WATER.nu;
        assert!(yp > 11.06, "log region expected, y+ = {yp}");
        let law = (yp.ln() / WATER.kappa + WATER.b) * us;
        assert!((law - ut).abs() < 1e-10 * ut, "u_t {ut}: law gives {law}");
    }
    let (ut, y) = (1.0e-3, 1.0e-3);
    let us = WATER.friction_velocity(ut, y);
    assert!(
        (us * us * y / WATER.nu - ut).abs() < 1e-12,
        "sublayer: u* = {us}"
    );
    // Continuity at the switch: just below and above y+ = 11.06.
    let y = 1.0e-3;
    let ut_switch = 11.06f64.powi(2) * WATER.nu / y;
    let lo = WATER.friction_velocity(ut_switch * 0.999, y);
    let hi = WATER.friction_velocity(ut_switch * 1.001, y);
    assert!(
        (hi - lo).abs() < 2e-3 * lo,
        "jump at the switch: {lo} → {hi}"
    );
    assert_eq!(WATER.friction_velocity(0.0, y), 0.0);
}

/// A uniform stream U = 1 m/s of water between two free-slip plates
/// (periodic in x, no gravity, no viscosity): the wall function is the only
/// force on the first layers, so their speed follows
/// du/dt = −u*(u, Δx/2)²/Δx, integrated here with RK4 at a fine step (to
/// 1e-6), and the interior keeps U. Tolerances: the first layer within 1% of
/// the ODE (the lattice sliding over itself adds pressure noise of order
/// Ma² = 1%), the middle layers within 1% of U.
#[test]
fn first_layer_decelerates_by_the_wall_stress_and_the_interior_does_not() {
    let dx = 0.01;
    let text = format!(
        r#"
name = "friction-channel"
dim = 2
[domain]
min = [0.0, 0.0]
max = [0.2, 0.1]
periodic = [true, false]
[resolution]
dx = {dx}
h_over_dx = 2.0
[time]
end = 0.5
output_interval = 0.1
integrator = "rk4"
[fluid]
rho0 = 1000.0
reference_velocity = 1.0
[[fluid-block]]
min = [0.0, 0.0]
max = [0.2, 0.1]
velocity = {{ type = "uniform", value = [1.0, 0.0] }}
[[solid]]
shape = {{ type = "plane", point = [0.0, 0.0], normal = [0.0, 1.0] }}
[[solid]]
shape = {{ type = "plane", point = [0.0, 0.1], normal = [0.0, -1.0] }}
[effects.density-diffusion]
delta = 0.1
[effects.wall-friction]
nu = 1.0e-6
"#
    );
    let scene = Scene::parse(&text, Path::new("friction-channel.toml")).expect("scene");
    let mut last = (0.0, 0.0, 0.0);
    let sim = common::run_with::<DVec2, _>(scene, |f| {
        let (mut wall, mut nw, mut mid, mut nm) = (0.0, 0, 0.0, 0);
        for (p, u) in f.pos.iter().zip(f.vel) {
            if p.y < dx || p.y > 0.1 - dx {
                wall += u.x;
                nw += 1;
            } else if (p.y - 0.05).abs() < 2.0 * dx {
                mid += u.x;
                nm += 1;
            }
        }
        last = (f.time, wall / nw as f64, mid / nm as f64);
    });
    assert!(sim.stage_names().contains(&"wall friction (log law)"));
    // The ODE of the first layer.
    let rhs = |u: f64| -WATER.friction_velocity(u, 0.5 * dx).powi(2) / dx;
    let (mut u, steps) = (1.0f64, 50_000);
    let h = last.0 / steps as f64;
    for _ in 0..steps {
        let k1 = rhs(u);
        let k2 = rhs(u + 0.5 * h * k1);
        let k3 = rhs(u + 0.5 * h * k2);
        let k4 = rhs(u + h * k3);
        u += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    println!(
        "t = {:.3}: first layer {:.4} (ODE {u:.4}), middle {:.4}",
        last.0, last.1, last.2
    );
    assert!(
        u < 0.9,
        "the test must see a real deceleration: ODE gives {u}"
    );
    assert!(
        (last.1 - u).abs() < 0.01 * u,
        "first layer {} vs ODE {u}",
        last.1
    );
    assert!((last.2 - 1.0).abs() < 0.01, "middle layers {}", last.2);
}
