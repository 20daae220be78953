//! Property tests (proptest): the FTLE field is objective and label-free —
//! invariant under one rigid rotation + translation applied to all three
//! configurations, and under a relabelling (permutation) of the particles — and
//! bitwise independent of the rayon thread count.
//!
//! Tolerance for the invariances: 1e-9 · max(1, λ). A rigid motion changes the
//! rounding of every position and the order in which the grid visits neighbours
//! (cell layout), so sums differ by round-off (~1e-14 relative); a pair exactly at
//! the support radius may enter or leave, but the Wendland C2 gradient vanishes
//! there to third order. Anything above 1e-9 is a real dependence on frame or label.

mod common;

use common::*;
use ftle::{FtleOutput, FtleParams};
use glam::{DMat2, DMat3, DVec2, DVec3};
use proptest::prelude::*;

const DX: f64 = 0.05;

/// A jittered 12×12 lattice and a smooth nonlinear flow map of it forward and
/// backward (a shear-plus-twist of strength `s`).
fn scene2(seed: u64, s: f64) -> (Vec<DVec2>, Vec<DVec2>, Vec<DVec2>) {
    let x = lattice2(12, 12, DX, DVec2::new(-0.3, -0.3), 0.25, seed);
    let f = |p: DVec2, k: f64| {
        DVec2::new(
            p.x + k * s * (2.0 * p.y).sin(),
            p.y + k * 0.5 * s * (3.0 * p.x).cos() + k * s * p.x,
        )
    };
    let x0 = x.iter().map(|&p| f(p, -1.0)).collect();
    let xf = x.iter().map(|&p| f(p, 1.0)).collect();
    (x, x0, xf)
}

fn eval2(x: &[DVec2], x0: &[DVec2], xf: &[DVec2]) -> FtleOutput {
    let vol = vec![DX * DX; x.len()];
    evaluate(
        FtleParams::new(2.0 * DX),
        &vol,
        x,
        0.0,
        Some((x0, -1.5)),
        Some((xf, 2.0)),
    )
}

fn close(a: &FtleOutput, b: &FtleOutput, perm: Option<&[usize]>) -> Result<(), TestCaseError> {
    for (fa, fb) in [(&a.backward, &b.backward), (&a.forward, &b.forward)] {
        for k in 0..fb.len() {
            let i = perm.map_or(k, |p| p[k]);
            prop_assert_eq!(fa.validity[i], fb.validity[k]);
            let tol = 1e-9 * fa.lambda[i].abs().max(1.0);
            prop_assert!(
                (fa.lambda[i] - fb.lambda[k]).abs() < tol,
                "particle {}: {} vs {}",
                k,
                fa.lambda[i],
                fb.lambda[k]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn ftle_2d_is_invariant_under_rigid_motion(seed in 0u64..1000, s in 0.0f64..0.4,
                                               angle in -3.2f64..3.2, tx in -50.0f64..50.0, ty in -50.0f64..50.0) {
        let (x, x0, xf) = scene2(seed, s);
        let r = DMat2::from_angle(angle);
        let t = DVec2::new(tx, ty);
        let m = |v: &[DVec2]| v.iter().map(|p| r * *p + t).collect::<Vec<_>>();
        close(&eval2(&x, &x0, &xf), &eval2(&m(&x), &m(&x0), &m(&xf)), None)?;
    }

    #[test]
    fn ftle_3d_is_invariant_under_rigid_motion(seed in 0u64..1000, s in 0.0f64..0.4,
                                               ax in -1.0f64..1.0, ay in -1.0f64..1.0, angle in -3.2f64..3.2,
                                               tz in -20.0f64..20.0) {
        let dx = 0.1;
        let x = lattice3(7, dx, 0.25, seed);
        let f = |p: DVec3, k: f64| p + DVec3::new(k * s * (2.0 * p.y).sin(), k * s * p.z, k * s * (1.5 * p.x).cos());
        let x0: Vec<DVec3> = x.iter().map(|&p| f(p, -1.0)).collect();
        let xf: Vec<DVec3> = x.iter().map(|&p| f(p, 1.0)).collect();
        let r = DMat3::from_axis_angle(DVec3::new(ax, ay, 0.5).normalize(), angle);
        let t = DVec3::new(1.0, -2.0, tz);
        let m = |v: &[DVec3]| v.iter().map(|p| r * *p + t).collect::<Vec<_>>();
        let vol = vec![dx * dx * dx; x.len()];
        let p = FtleParams::new(2.0 * dx);
        let a = evaluate(p, &vol, &x, 0.0, Some((&x0, -1.0)), Some((&xf, 1.0)));
        let b = evaluate(p, &vol, &m(&x), 0.0, Some((&m(&x0), -1.0)), Some((&m(&xf), 1.0)));
        close(&a, &b, None)?;
    }

    #[test]
    fn ftle_is_invariant_under_relabelling(seed in 0u64..1000, s in 0.0f64..0.4,
                                           perm in Just((0..144usize).collect::<Vec<_>>()).prop_shuffle()) {
        let (x, x0, xf) = scene2(seed, s);
        let p = |v: &[DVec2]| perm.iter().map(|&i| v[i]).collect::<Vec<_>>();
        close(&eval2(&x, &x0, &xf), &eval2(&p(&x), &p(&x0), &p(&xf)), Some(&perm))?;
    }
}

/// STYLE.md: results identical for any rayon pool size (bitwise).
#[test]
fn results_are_bitwise_identical_for_any_thread_count() {
    let (x, x0, xf) = scene2(77, 0.3);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool")
            .install(|| eval2(&x, &x0, &xf))
    };
    let one = run(1);
    for n in [2, 3, 5] {
        assert_eq!(one, run(n), "{n} threads");
    }
}
