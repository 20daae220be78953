//! FTLE⁽⁻⁾ from composed interval gradients (`ftle::compose`) against the
//! direct evaluation (eq. 18) and an exact per-particle reference, on the
//! unsteady double gyre of `double_gyre_2d.toml` (A = 0.1, ε = 0.25,
//! ω = π/5, Δx = 0.01, h = 2Δx, frames every 0.5 s) at T = 10 and 15 s.
//!
//! Reference: each particle's own flow-map gradient `F = ∂x(T)/∂X` by central
//! differences of the same RK4 flow map (offsets ±1e-7 about X, dt = 0.01),
//! `λ⁻T = ln σ_max(F⁻¹)`. This is the fine-grid reference the issue asks for,
//! at every particle rather than on a grid.
//!
//! Metrics (the issue's): ridge height ratio = mean of the top 1% of a field
//! over the mean of the top 1% of the reference; ridge overlap = share of
//! the reference's top-10% particles that are in the field's top 10%.
//! Bounds: composed ≥ 0.95 and ≥ 0.85 (the issue's); the direct evaluation
//! must fall short (it saturates: measured in the issue as 19–25% low and
//! overlap 0.48–0.51 at T = 15), which shows the test can fail.

mod common;

use common::*;
use ftle::{ComposedGradients, FtleParams, IntervalFit, IntervalGradients, Origin};
use glam::{DMat2, DVec2};
use sph_core::flows::AnalyticFlow;

const FRAME: f64 = 0.5;

fn top_share(v: &[f64], share: f64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[b].total_cmp(&v[a]));
    idx.truncate(((v.len() as f64 * share).ceil() as usize).max(1));
    idx
}

/// (ridge height ratio, top-10% overlap) of `field` against `exact`.
fn ridge_metrics(field: &[f64], exact: &[f64]) -> (f64, f64) {
    let mean = |v: &[f64], idx: &[usize]| idx.iter().map(|&i| v[i]).sum::<f64>() / idx.len() as f64;
    let ratio = mean(field, &top_share(field, 0.01)) / mean(exact, &top_share(exact, 0.01));
    let a: std::collections::HashSet<usize> = top_share(field, 0.10).into_iter().collect();
    let b = top_share(exact, 0.10);
    let overlap = b.iter().filter(|i| a.contains(i)).count() as f64 / b.len() as f64;
    (ratio, overlap)
}

#[test]
fn composed_gradients_remove_the_long_window_saturation_on_the_double_gyre() {
    let flow = AnalyticFlow::DoubleGyre {
        a: 0.1,
        epsilon: 0.25,
        omega: std::f64::consts::PI / 5.0,
    };
    let dx = 0.01;
    let x0 = lattice2(201, 101, dx, DVec2::ZERO, 0.0, 0);
    let n = x0.len();
    let vol = vec![dx * dx; n];
    let params = FtleParams::new(2.0 * dx);
    let eps = 1e-7;
    let mut stencil: Vec<DVec2> = x0
        .iter()
        .flat_map(|&x| {
            [
                x + DVec2::X * eps,
                x - DVec2::X * eps,
                x + DVec2::Y * eps,
                x - DVec2::Y * eps,
            ]
        })
        .collect();
    let mut x = x0.clone();
    let mut comp = ComposedGradients::<DVec2>::new(n);
    let mut comp_lin = ComposedGradients::<DVec2>::new(n);
    let mut ig = IntervalGradients::<DVec2>::new(params).expect("params");
    let mut ig_lin =
        IntervalGradients::<DVec2>::with_fit(params, IntervalFit::Linear).expect("params");
    let mut d = Vec::new();
    let mut t = 0.0;
    for t_check in [10.0, 15.0] {
        while t < t_check - 1e-9 {
            let earlier = x.clone();
            advect(&flow, &mut x, t, t + FRAME);
            advect(&flow, &mut stencil, t, t + FRAME);
            ig.evaluate(&vol, &earlier, &x, &mut d).expect("interval");
            comp.push(&d);
            ig_lin
                .evaluate(&vol, &earlier, &x, &mut d)
                .expect("interval");
            comp_lin.push(&d);
            t += FRAME;
        }
        let exact: Vec<f64> = (0..n)
            .map(|i| {
                let s = &stencil[4 * i..4 * i + 4];
                let f = DMat2::from_cols((s[0] - s[1]) / (2.0 * eps), (s[2] - s[3]) / (2.0 * eps));
                let g = f.inverse();
                let c = g.transpose() * g;
                let (tr, det) = (c.x_axis.x + c.y_axis.y, c.determinant());
                let lmax = 0.5 * (tr + (tr * tr - 4.0 * det).max(0.0).sqrt());
                0.5 * lmax.ln()
            })
            .collect();
        let composed: Vec<f64> = (0..n).map(|i| comp.lambda_t(i)).collect();
        let linear: Vec<f64> = (0..n).map(|i| comp_lin.lambda_t(i)).collect();
        let direct = evaluate::<DVec2>(params, &vol, &x, t, Some((&x0, 0.0)), None)
            .backward
            .lambda_t;
        let inner: Vec<usize> = (0..n)
            .filter(|&i| x0[i].x > 0.05 && x0[i].x < 1.95 && x0[i].y > 0.05 && x0[i].y < 0.95)
            .collect();
        let sel = |v: &[f64]| inner.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        let (rc, oc) = ridge_metrics(&composed, &exact);
        let (ri, oi) = ridge_metrics(&sel(&composed), &sel(&exact));
        let (rl, ol) = ridge_metrics(&sel(&linear), &sel(&exact));
        let (rd, od) = ridge_metrics(&direct, &exact);
        let degraded = (0..n).filter(|&i| comp.degraded(i) > 0).count();
        println!(
            "T = {t_check}: composed (quadratic fit) ratio {rc:.3} overlap {oc:.3}, interior {ri:.3} {oi:.3} ({degraded} particles with a non-valid interval, {} fallbacks to the linear fit); linear fit interior {rl:.3} {ol:.3}; direct {rd:.3} {od:.3}",
            ig.fallbacks()
        );
        // The bounds: height ratio ≥ 0.95, top-10% overlap ≥ 0.85,
        // over all particles. Measured: ratio 1.000 and 1.000, overlap 0.970
        // and 0.964 at T = 10 and 15.
        assert!(
            rc >= 0.95 && oc >= 0.85,
            "composed at T = {t_check}: {rc} {oc}"
        );
        // Away from the walls (more than 0.05 from one at t = 0; the overall
        // top 1% sits on the walls, where the stretching is largest) the
        // height must not overshoot either: within 5% of the exact (measured
        // 0.999 and 1.006, overlap 0.992). With the linear interval estimate
        // it came out 1.060 and 1.187 (overlap 0.944, 0.898): each interval's
        // first-order error where the tracers are drawn into filaments
        // biases σ_max of the product upwards; that run must show it.
        assert!(
            (ri - 1.0).abs() <= 0.05 && oi >= 0.85,
            "composed, interior, at T = {t_check}: {ri} {oi}"
        );
        if t_check > 12.0 {
            assert!(
                rl > 1.05,
                "the linear fit should overshoot at T = {t_check}: {rl}"
            );
        }
        assert!(
            rd < 0.9 || od < 0.8,
            "direct at T = {t_check} should saturate: {rd} {od}"
        );
    }
}

/// Worst entry error of the interval gradients of the quadratic map
/// `earlier = Φ(now)` against its exact Jacobian ∇Φ, over the particles whose
/// full kernel support (2h) lies inside the lattice, for each fit.
fn quadratic_map_errors<V: ftle::FtleVector>(
    now: &[V],
    dx: f64,
    inside: impl Fn(V) -> bool,
    phi: impl Fn(V) -> V,
    jacobian: impl Fn(V) -> V::Matrix,
) -> [f64; 2] {
    use sph_core::Matrix;
    let vol = vec![dx.powi(V::DIM as i32); now.len()];
    let earlier: Vec<V> = now.iter().map(|&x| phi(x)).collect();
    [IntervalFit::Quadratic, IntervalFit::Linear].map(|fit| {
        let mut ig =
            IntervalGradients::<V>::with_fit(FtleParams::new(2.0 * dx), fit).expect("params");
        let mut d = Vec::new();
        ig.evaluate(&vol, &earlier, now, &mut d).expect("interval");
        let mut worst = 0.0f64;
        let mut counted = 0;
        for (i, g) in d.iter().enumerate() {
            if !inside(now[i]) {
                continue;
            }
            assert_eq!(g.validity, ftle::Validity::Valid, "particle {i}");
            let j = jacobian(now[i]);
            for r in 0..V::DIM {
                for c in 0..V::DIM {
                    worst = worst.max((g.d.entry(r, c) - j.entry(r, c)).abs());
                }
            }
            counted += 1;
        }
        assert!(counted > 100, "{counted} interior particles");
        worst
    })
}

/// The default interval estimate (`IntervalFit::Quadratic`) is exact for a
/// quadratic map, in 2D and 3D, on a ±20% jittered lattice: every entry of D
/// within 1e-9 of the exact Jacobian (measured 1.6e-15 and 3.3e-15; the map's curvature is O(1) over
/// offsets of 4Δx = 0.08, so round-off in the 5 × 5 / 9 × 9 normal
/// equations, scaled by h, stays ~1e-12). The linear estimate is off by
/// O(h · curvature), more than 5e-4 here (measured 3.3e-3 in 2D, 1.0e-3 in 3D, where the
/// symmetric interior stencil cancels part of it): the error the quadratic fit removes
/// from each interval of a long composition.
#[test]
fn interval_gradient_is_exact_for_a_quadratic_map() {
    use glam::{DMat3, DVec3};
    let dx = 0.02;
    let x2 = lattice2(41, 41, dx, DVec2::new(-0.4, -0.4), 0.2, 3);
    let [q, l] = quadratic_map_errors(
        &x2,
        dx,
        |x: DVec2| x.x.abs() < 0.4 - 4.0 * dx && x.y.abs() < 0.4 - 4.0 * dx,
        |x| {
            DVec2::new(
                1.1 * x.x + 0.3 * x.y + 0.8 * x.x * x.x - 0.5 * x.x * x.y,
                -0.2 * x.x + 0.9 * x.y + 0.7 * x.y * x.y + 0.4 * x.x * x.x,
            )
        },
        |x| {
            DMat2::from_cols(
                DVec2::new(1.1 + 1.6 * x.x - 0.5 * x.y, -0.2 + 0.8 * x.x),
                DVec2::new(0.3 - 0.5 * x.x, 0.9 + 1.4 * x.y),
            )
        },
    );
    println!("2D quadratic map: quadratic fit {q:.2e}, linear {l:.2e}");
    assert!(q < 1e-9 && l > 5e-4, "2D: {q} {l}");
    let x3 = lattice3(21, dx, 0.2, 5);
    let e = 10.0 * dx - 4.0 * dx;
    let [q, l] = quadratic_map_errors(
        &x3,
        dx,
        |x: DVec3| x.abs().max_element() < e,
        |x| {
            DVec3::new(
                x.x + 0.2 * x.z + 0.6 * x.y * x.z,
                0.9 * x.y + 0.5 * x.x * x.x - 0.3 * x.z * x.z,
                1.2 * x.z - 0.1 * x.x + 0.4 * x.x * x.y,
            )
        },
        |x| {
            DMat3::from_cols(
                DVec3::new(1.0, x.x, -0.1 + 0.4 * x.y),
                DVec3::new(0.6 * x.z, 0.9, 0.4 * x.x),
                DVec3::new(0.2 + 0.6 * x.y, -0.6 * x.z, 1.2),
            )
        },
    );
    println!("3D quadratic map: quadratic fit {q:.2e}, linear {l:.2e}");
    assert!(q < 1e-9 && l > 5e-4, "3D: {q} {l}");
}

/// A linear flow (hyperbolic strain, rate 1) over ten intervals of 0.3 on a
/// ±20% jittered lattice: every interval gradient is exact, so the product is,
/// and λ⁻T = T to round-off (the oracles stay exact with composition on).
#[test]
fn composition_is_exact_for_a_linear_flow() {
    let dx = 0.02;
    let x0 = lattice2(101, 101, dx, DVec2::new(-1.0, -1.0), 0.2, 7);
    let n = x0.len();
    let vol = vec![dx * dx; n];
    let mut ig = IntervalGradients::<DVec2>::new(FtleParams::new(2.0 * dx)).expect("params");
    let mut comp = ComposedGradients::<DVec2>::new(n);
    let at = |t: f64| -> Vec<DVec2> {
        x0.iter()
            .map(|p| DVec2::new(p.x * t.exp(), p.y * (-t).exp()))
            .collect()
    };
    let mut d = Vec::new();
    for k in 1..=10 {
        let (a, b) = (at(0.3 * (k - 1) as f64), at(0.3 * k as f64));
        ig.evaluate(&vol, &a, &b, &mut d).expect("interval");
        comp.push(&d);
    }
    let worst = (0..n)
        .filter(|&i| comp.degraded(i) == 0)
        .map(|i| (comp.lambda_t(i) - 3.0).abs())
        .fold(0.0, f64::max);
    let valid = (0..n).filter(|&i| comp.degraded(i) == 0).count();
    assert!(valid > n / 2, "{valid} of {n} particles valid throughout");
    assert!(worst < 1e-9, "λT − T = {worst}");
    // A reset starts again from the identity; a copy carries the product.
    comp.copy_from(1, 0);
    assert_eq!(comp.lambda_t(1), comp.lambda_t(0));
    comp.reset(0);
    assert_eq!(comp.lambda_t(0), 0.0);
}

/// The same linear flow with the particle set changing halfway: the order of
/// the particles reverses, a block of particles (wider than the kernel
/// support, so inner daughters have only daughters around them) splits into
/// four daughters each (at ±Δx/4, with no earlier position of their own:
/// `evaluate_origins` lets each family stand as one particle at its centre),
/// and a stripe is reset (a new material point). Daughters continue their mother's product
/// and stay exact, λ⁻T = T; reset particles count from their reset,
/// λ⁻T = T − t_reset (the reset frame's own interval is not counted); all others are unaffected by the changes around them.
/// Without the family stand-in (identity for daughters) their λT is off by
/// the split interval's strain, 0.3.
#[test]
fn composition_stays_exact_through_reordering_splitting_and_resets() {
    let dx = 0.02;
    let mut xi = lattice2(81, 81, dx, DVec2::new(-0.8, -0.8), 0.2, 11);
    let at = |xi: &[DVec2], t: f64| -> Vec<DVec2> {
        xi.iter()
            .map(|p| DVec2::new(p.x * t.exp(), p.y * (-t).exp()))
            .collect()
    };
    let mut ig = IntervalGradients::<DVec2>::new(FtleParams::new(2.0 * dx)).expect("params");
    let mut comp = ComposedGradients::<DVec2>::new(xi.len());
    let mut vol = vec![dx * dx; xi.len()];
    // kind per particle: 0 plain, 1 daughter, 2 reset at k = 5.
    let mut kind = vec![0u8; xi.len()];
    let mut d = Vec::new();
    let dt = 0.3;
    for k in 1..=10 {
        let t0 = dt * (k - 1) as f64;
        let t1 = dt * k as f64;
        if k == 6 {
            // Between the frames at t0 and t1 the particle set changes: the
            // new frame's particle i came from `origin[i]` of the old one.
            let old_now = at(&xi, t0);
            let (mut nxi, mut nvol, mut nkind, mut origin) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let a1 = |p: DVec2| DVec2::new(p.x * t1.exp(), p.y * (-t1).exp());
            let inv0 = |p: DVec2| DVec2::new(p.x * (-t0).exp(), p.y * t0.exp());
            for j in (0..xi.len()).rev() {
                let p = old_now[j];
                if p.x.abs() < 0.1 && p.y.abs() < 0.1 {
                    for s in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                        let q = p + DVec2::new(s.0, s.1) * (0.25 * dx);
                        nxi.push(inv0(q));
                        nvol.push(vol[j] / 4.0);
                        nkind.push(1);
                        origin.push(Origin::Daughter {
                            mother: j as u32,
                            earlier: p,
                        });
                    }
                } else if (p.x - 1.0).abs() < 0.1 {
                    nxi.push(xi[j]);
                    nvol.push(vol[j]);
                    nkind.push(2);
                    origin.push(Origin::New);
                } else {
                    nxi.push(xi[j]);
                    nvol.push(vol[j]);
                    nkind.push(kind[j]);
                    origin.push(Origin::Same {
                        index: j as u32,
                        earlier: p,
                    });
                }
            }
            let now: Vec<DVec2> = nxi.iter().map(|&p| a1(p)).collect();
            ig.evaluate_origins(&nvol, &now, &origin, &mut d)
                .expect("interval");
            comp = comp.advance(&origin, &d);
            (xi, vol, kind) = (nxi, nvol, nkind);
        } else {
            let (a, b) = (at(&xi, t0), at(&xi, t1));
            ig.evaluate(&vol, &a, &b, &mut d).expect("interval");
            comp.push(&d);
        }
    }
    let mut worst = [0.0f64; 3];
    let mut count = [0usize; 3];
    for i in 0..xi.len() {
        if comp.degraded(i) > 0 {
            continue;
        }
        // A reset at the frame t = 1.8 counts the four intervals after it.
        let want = if kind[i] == 2 { 3.0 - 1.8 } else { 3.0 };
        let k = kind[i] as usize;
        worst[k] = worst[k].max((comp.lambda_t(i) - want).abs());
        count[k] += 1;
    }
    println!("valid: {count:?}, worst |λT − exact|: {worst:?}");
    assert!(count[1] >= 16 && count[2] >= 40, "{count:?}");
    for (k, w) in worst.iter().enumerate() {
        assert!(*w < 1e-9, "kind {k}: λT off by {w}");
    }
}
