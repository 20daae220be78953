//! Periodic axes: offsets in every configuration use the minimum image, so a
//! particle whose neighbours sit across the periodic boundary gets the same λ as
//! one in the middle of the box.
//!
//! Oracle: the periodic shear `x = X + T sin(2πY) e_x` on the unit box (periodic
//! in x and y) has `F = [[1, 2πT cos 2πY], [0, 1]]`, FTLE = asinh(πT|cos 2πY|)/T.
//! On an unjittered lattice every particle of a row has the same neighbourhood up
//! to translation: λ equal along a row to 1e-10 (round-off of the wrapped
//! positions). Against the exact value the error is the SPH error of a
//! nonlinear map (strong shear, 2πT = π): measured 2.3e-2 at Δx = 1/40 and
//! converging at second order (asserted > 1.5) as Δx halves.

mod common;

use common::*;
use ftle::{FtleParams, Validity};
use glam::DVec2;
use sph_core::Periodicity;

/// Largest |λ − exact| over both directions on an n×n lattice (row invariance
/// asserted on the way).
fn periodic_shear_error(n: usize) -> f64 {
    let dx = 1.0 / n as f64;
    let t: f64 = 0.5;
    let per = Periodicity {
        axes: [Some((0.0, 1.0)), Some((0.0, 1.0)), None],
    };
    let x0 = lattice2(n, n, dx, DVec2::splat(0.5 * dx), 0.0, 0);
    let shear = |p: &DVec2, s: f64| {
        per.wrap(DVec2::new(
            p.x + s * t * (2.0 * std::f64::consts::PI * p.y).sin(),
            p.y,
        ))
    };
    let x: Vec<DVec2> = x0.iter().map(|p| shear(p, 1.0)).collect();
    let xf: Vec<DVec2> = x.iter().map(|p| shear(p, 1.0)).collect();
    let vol = vec![dx * dx; x.len()];
    let params = FtleParams::new(2.0 * dx).with_periodicity(per);
    let out = evaluate(params, &vol, &x, t, Some((&x0, 0.0)), Some((&xf, 2.0 * t)));
    for f in [&out.backward, &out.forward] {
        assert_eq!(f.count(Validity::Valid), x.len());
        for row in 0..n {
            let r = &f.lambda[row * n..(row + 1) * n];
            let spread = r.iter().cloned().fold(f64::MIN, f64::max)
                - r.iter().cloned().fold(f64::MAX, f64::min);
            assert!(spread < 1e-10, "row {row}: spread {spread:e}");
        }
    }
    // Backward at x_i: X varies along the row as X(y); forward at x_i from the
    // shear of the present configuration. Both rows share y = Y.
    let mut worst = 0.0f64;
    for (i, p) in x0.iter().enumerate() {
        let c = (2.0 * std::f64::consts::PI * p.y).cos().abs();
        let exact = (std::f64::consts::PI * t * c).asinh() / t;
        worst = worst.max((out.backward.lambda[i] - exact).abs());
        worst = worst.max((out.forward.lambda[i] - exact).abs());
    }
    worst
}

#[test]
fn periodic_shear_is_translation_invariant_across_the_boundary() {
    let e40 = periodic_shear_error(40);
    let e80 = periodic_shear_error(80);
    let order = (e40 / e80).log2();
    println!(
        "periodic shear: max |λ − exact| {e40:.2e} (Δx 1/40), {e80:.2e} (1/80), order {order:.2}"
    );
    assert!(e40 < 3e-2 && e80 < 1e-2 && order > 1.5, "{e40} {e80}");
}
