//! Exact oracles: for a linear velocity field `u = A x` the flow map is
//! `expm(A T)` and the renormalised SPH gradient (eqs. 17–18 with `L = M⁻ᵀ`)
//! reproduces it to round-off, for every particle — including the edge particles
//! whose kernel support is truncated — on a lattice jittered by ±20% of Δx.
//! Oracle values from `shared/reference/validation.md` ("FTLE exact oracles").
//!
//! Tolerance 1e-9 absolute on λ: the only error is round-off in `B M⁻¹`
//! (≈ 1e-15 · cond(M), cond(M) < 10 here) and in the position differences, far
//! below 1e-9; a formula error (wrong transpose of L, wrong window) is O(1).

mod common;

use common::*;
use ftle::{FtleParams, KernelConfiguration, Validity};
use glam::{DVec2, DVec3};

const DX: f64 = 0.05;

fn jittered_2d() -> Vec<DVec2> {
    lattice2(30, 30, DX, DVec2::new(-0.75, -0.75), 0.2, 7)
}

/// Backward and forward λ for the linear field `a` over windows `t` on both sides.
fn both_2d(a: [[f64; 3]; 3], t: f64, kc: KernelConfiguration) -> (Vec<f64>, Vec<f64>) {
    let x = jittered_2d();
    let vol = vec![DX * DX; x.len()];
    let x0 = apply2(&flow_map(a, -t), &x);
    let xf = apply2(&flow_map(a, t), &x);
    let params = FtleParams::new(2.0 * DX).with_kernel_configuration(kc);
    let out = evaluate(
        params,
        &vol,
        &x,
        1.0,
        Some((&x0, 1.0 - t)),
        Some((&xf, 1.0 + t)),
    );
    for f in [&out.backward, &out.forward] {
        assert_eq!(f.count(Validity::Valid), x.len(), "every particle valid");
        assert!((f.window - t).abs() < 1e-12);
        for (l, lt) in f.lambda.iter().zip(&f.lambda_t) {
            assert!((l * t - lt).abs() <= 1e-12 * lt.abs().max(1.0), "λT = λ|T|");
        }
    }
    (out.backward.lambda, out.forward.lambda)
}

/// validation.md: pure strain `u = (a x, −a y)` has FTLE = |a| for any T, both
/// directions.
#[test]
fn pure_strain_gives_abs_a_for_any_window_forward_and_backward() {
    for &a in &[0.7, -1.3] {
        for &t in &[0.5, 2.0, 10.0] {
            let m = [[a, 0.0, 0.0], [0.0, -a, 0.0], [0.0, 0.0, 0.0]];
            let (b, f) = both_2d(m, t, KernelConfiguration::Present);
            let (eb, ef) = (max_err(&b, a.abs()), max_err(&f, a.abs()));
            assert!(eb < 1e-9 && ef < 1e-9, "a={a} T={t}: errors {eb:e} {ef:e}");
        }
    }
}

/// validation.md: simple shear `u = (γ y, 0)`, `F = [[1, γT], [0, 1]]`,
/// FTLE = asinh(γ|T|/2)/|T|; γ = 1: T = 2 → 0.4406867935, T = 15 → 0.1808310203.
#[test]
fn simple_shear_matches_asinh_over_t() {
    for &(t, table) in &[(2.0, 0.4406867935), (15.0, 0.1808310203)] {
        let exact = (0.5f64 * t).asinh() / t;
        assert!(
            (exact - table).abs() < 1e-10,
            "closed form vs validation.md"
        );
        let m = [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
        let (b, f) = both_2d(m, t, KernelConfiguration::Present);
        let (eb, ef) = (max_err(&b, exact), max_err(&f, exact));
        assert!(eb < 1e-9 && ef < 1e-9, "T={t}: errors {eb:e} {ef:e}");
    }
}

/// validation.md: a rigid rotation stretches nothing: FTLE = 0 (2D and 3D).
/// Tolerance 1e-12: λ = ln σ / T with σ = 1 to round-off.
#[test]
fn rigid_rotation_gives_zero_in_2d_and_3d() {
    let w = 0.8;
    let m = [[0.0, -w, 0.0], [w, 0.0, 0.0], [0.0, 0.0, 0.0]];
    let (b, f) = both_2d(m, 3.0, KernelConfiguration::Present);
    assert!(max_err(&b, 0.0) < 1e-12 && max_err(&f, 0.0) < 1e-12);

    let dx = 0.1;
    let x = lattice3(9, dx, 0.2, 3);
    let vol = vec![dx * dx * dx; x.len()];
    // Rotation about the axis (1, 2, 3)/√14 at rate 0.8.
    let n = DVec3::new(1.0, 2.0, 3.0).normalize() * w;
    let g = [[0.0, -n.z, n.y], [n.z, 0.0, -n.x], [-n.y, n.x, 0.0]];
    let x0 = apply3(&flow_map(g, -2.0), &x);
    let xf = apply3(&flow_map(g, 2.0), &x);
    let out = evaluate(
        FtleParams::new(2.0 * dx),
        &vol,
        &x,
        0.0,
        Some((&x0, -2.0)),
        Some((&xf, 2.0)),
    );
    assert_eq!(out.backward.count(Validity::Valid), x.len());
    assert!(max_err(&out.backward.lambda, 0.0) < 1e-12);
    assert!(max_err(&out.forward.lambda, 0.0) < 1e-12);
}

/// validation.md: 3D diagonal strain diag(a, b, c), a + b + c = 0:
/// FTLE⁽⁺⁾ = max(a, b, c), FTLE⁽⁻⁾ = −min(a, b, c).
#[test]
fn diagonal_strain_3d_gives_max_forward_and_minus_min_backward() {
    let dx = 0.1;
    let x = lattice3(12, dx, 0.2, 11);
    let vol = vec![dx * dx * dx; x.len()];
    let (a, b, c) = (0.5, 0.3, -0.8);
    let m = [[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]];
    for &t in &[1.0, 4.0] {
        let x0 = apply3(&flow_map(m, -t), &x);
        let xf = apply3(&flow_map(m, t), &x);
        let out = evaluate(
            FtleParams::new(2.0 * dx),
            &vol,
            &x,
            t,
            Some((&x0, 0.0)),
            Some((&xf, 2.0 * t)),
        );
        assert_eq!(out.forward.count(Validity::Valid), x.len());
        let ef = max_err(&out.forward.lambda, 0.5);
        let eb = max_err(&out.backward.lambda, 0.8);
        assert!(
            ef < 1e-9 && eb < 1e-9,
            "T={t}: forward {ef:e}, backward {eb:e}"
        );
    }
}

/// Eq. (16) option (kernel and L at the reference configuration): also exact for
/// linear maps (it is the same F inverted), tolerance 1e-9 as above.
#[test]
fn reference_kernel_option_reproduces_linear_maps() {
    let strain = [[0.9, 0.0, 0.0], [0.0, -0.9, 0.0], [0.0, 0.0, 0.0]];
    let (b, f) = both_2d(strain, 2.0, KernelConfiguration::Reference);
    assert!(max_err(&b, 0.9) < 1e-9 && max_err(&f, 0.9) < 1e-9);
    let shear = [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
    let (b, f) = both_2d(shear, 2.0, KernelConfiguration::Reference);
    assert!(max_err(&b, 0.4406867935) < 1e-9 && max_err(&f, 0.4406867935) < 1e-9);
}

/// Both directions in one pass give bitwise the same fields as two single passes.
#[test]
fn one_pass_for_both_directions_equals_separate_passes() {
    let x = jittered_2d();
    let vol = vec![DX * DX; x.len()];
    let m = [[0.3, 0.8, 0.0], [-0.2, -0.3, 0.0], [0.0, 0.0, 0.0]];
    // A nonlinear twist on top, so the fields are not constant.
    let x0: Vec<DVec2> = apply2(&flow_map(m, -1.5), &x)
        .iter()
        .map(|p| *p + DVec2::new(0.1 * (3.0 * p.y).sin(), 0.0))
        .collect();
    let xf: Vec<DVec2> = apply2(&flow_map(m, 1.5), &x)
        .iter()
        .map(|p| *p + DVec2::new(0.0, 0.1 * (2.0 * p.x).cos()))
        .collect();
    let p = FtleParams::new(2.0 * DX);
    let both = evaluate(p, &vol, &x, 0.0, Some((&x0, -1.5)), Some((&xf, 1.5)));
    let back = evaluate(p, &vol, &x, 0.0, Some((&x0, -1.5)), None);
    let fwd = evaluate(p, &vol, &x, 0.0, None, Some((&xf, 1.5)));
    assert_eq!(both.backward, back.backward);
    assert_eq!(both.forward, fwd.forward);
    assert!(back.forward.is_empty() && fwd.backward.is_empty());
}
