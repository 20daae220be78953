//! Free rigid bodies without fluid (issue 13): mass properties from shape
//! and density against closed forms, and a body under a constant force and
//! torque with an offset centre of gravity following x = x0 + ½at²,
//! θ = θ0 + ½αt² to 1e-9.

use sph_scene::Shape;
use sph_solver::free::{FreeBody, MassProps, MassPropsError};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// parry's mass properties of a disc, a box and a right triangle equal the
/// textbook values (exact formulas; 1e-12 relative allows parry's own
/// round-off), and a CoG offset d adds m|d|² (parallel axis) and moves G.
#[test]
fn mass_and_inertia_from_shape_and_cog_offset() {
    let rho = 2000.0;
    let disc = Shape::Circle {
        center: vec![1.0, 2.0],
        radius: 0.3,
    };
    let p = MassProps::of(&disc, rho, [0.0, 0.0]).expect("disc");
    let m = rho * std::f64::consts::PI * 0.09;
    assert!(rel(p.mass, m) < 1e-12, "{p:?}");
    assert!(rel(p.inertia, 0.5 * m * 0.09) < 1e-12, "{p:?}");
    assert_eq!(p.cog, [1.0, 2.0]);

    // The paper's §V.B box, L × 0.5L, G 0.25L right of the centre.
    let (l, d) = (1.0, 0.25);
    let bx = Shape::Rectangle {
        min: vec![0.0, 7.25],
        max: vec![l, 7.5],
    };
    let p = MassProps::of(&bx, rho, [d, 0.0]).expect("box");
    let m = rho * l * 0.25;
    assert!(rel(p.mass, m) < 1e-12, "{p:?}");
    let ic = m * (l * l + 0.0625) / 12.0;
    assert!(rel(p.inertia, ic + m * d * d) < 1e-12, "{p:?}");
    assert!((p.cog[0] - (0.5 + d)).abs() < 1e-15 && (p.cog[1] - 7.375).abs() < 1e-15);

    let tri = Shape::Polygon {
        vertices: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
    };
    let p = MassProps::of(&tri, 1.0, [0.0, 0.0]).expect("triangle");
    assert!(rel(p.mass, 0.5) < 1e-12);
    // J about the centroid = Ix + Iy = 2 · b h³ / 36 for legs b = h = 1.
    assert!(rel(p.inertia, 1.0 / 18.0) < 1e-12, "{p:?}");
    assert!((p.cog[0] - 1.0 / 3.0).abs() < 1e-12 && (p.cog[1] - 1.0 / 3.0).abs() < 1e-12);

    let wall = Shape::Container {
        min: vec![0.0, 0.0],
        max: vec![1.0, 1.0],
    };
    assert_eq!(
        MassProps::of(&wall, rho, [0.0, 0.0]),
        Err(MassPropsError::NotABody("container"))
    );
    assert!(MassProps::of(&disc, -1.0, [0.0, 0.0]).is_err());
}

/// No fluid: constant force F at G and torque τ about G on a box with its
/// CoG offset, steps of unequal length (a geometric sequence, so the result
/// cannot depend on a fixed dt). G follows x0 + ½(F/m + g)t², θ = ½(τ/I)t²,
/// and a point of the body follows G + R(θ)(x0 − G0). The update is exact
/// for constant loads, so what is left is round-off: ~N ε |x| ≈ 1e-12 for
/// 2000 steps, 1e-9 leaves room. Semi-implicit Euler (rapier's step, see
/// `examples/free_body_integrators.rs`) misses by O(a t dt) ≈ 1e-4 here
/// and fails; so does any update that is not exact for constant loads.
#[test]
#[allow(clippy::needless_range_loop)] // k indexes four arrays at once
fn constant_force_and_torque_follow_the_parabola_with_offset_cog() {
    let bx = Shape::Rectangle {
        min: vec![0.0, 7.25],
        max: vec![1.0, 7.5],
    };
    let props = MassProps::of(&bx, 2000.0, [0.25, 0.0]).expect("box");
    let mut b = FreeBody::at_rest(props);
    let (f, tau, g) = ([30.0, -12.0], 7.5, [0.0, -9.81]);
    let a = [f[0] / props.mass + g[0], f[1] / props.mass + g[1]];
    let alpha = tau / props.inertia;
    let corner0 = [1.0, 7.5];
    let (mut t, mut dt) = (0.0, 2e-4);
    for _ in 0..2000 {
        b.step(f, tau, g, dt);
        t += dt;
        dt *= 1.0005;
    }
    assert!(t > 0.6, "t = {t}");
    for k in 0..2 {
        let want = props.cog[k] + 0.5 * a[k] * t * t;
        assert!(
            (b.state.cog[k] - want).abs() < 1e-9,
            "G[{k}] {} vs {want}",
            b.state.cog[k]
        );
        assert!((b.state.vel[k] - a[k] * t).abs() < 1e-9);
    }
    let th = 0.5 * alpha * t * t;
    assert!(
        (b.state.angle - th).abs() < 1e-9,
        "θ {} vs {th}",
        b.state.angle
    );
    assert!((b.state.omega - alpha * t).abs() < 1e-9);
    let (s, c) = th.sin_cos();
    let r = [corner0[0] - props.cog[0], corner0[1] - props.cog[1]];
    let g_now = [
        props.cog[0] + 0.5 * a[0] * t * t,
        props.cog[1] + 0.5 * a[1] * t * t,
    ];
    let want = [
        g_now[0] + c * r[0] - s * r[1],
        g_now[1] + s * r[0] + c * r[1],
    ];
    let got = b.place(corner0);
    assert!((got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9);
}

/// A force f applied at a point p has torque (p − c) × f about c; moved to
/// G it must be (p − G) × f, whatever c is.
#[test]
fn torque_moves_from_the_reference_point_to_the_cog() {
    let bx = Shape::Rectangle {
        min: vec![0.0, 0.0],
        max: vec![2.0, 1.0],
    };
    let b = FreeBody::at_rest(MassProps::of(&bx, 1.0, [0.3, -0.1]).expect("box"));
    let (p, f) = ([1.7, 0.9], [2.0, -3.0]);
    let cross = |o: [f64; 2]| (p[0] - o[0]) * f[1] - (p[1] - o[1]) * f[0];
    let c = [1.0, 0.5];
    let g = b.state.cog;
    assert!((b.torque_about_cog(c, f, cross(c)) - cross(g)).abs() < 1e-14);
}
