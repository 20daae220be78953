//! FTLE⁽⁻⁾ and FTLE⁽⁺⁾ from composed interval gradients (`ftle::compose`)
//! against the direct evaluation (eqs. 17–18) and an exact per-particle
//! reference, on the unsteady double gyre of `double_gyre_2d.toml` (A = 0.1,
//! ε = 0.25, ω = π/5, Δx = 0.01, h = 2Δx, frames every 0.5 s) at T = 10 and
//! 15 s: the FTLE⁻ of frame T and the FTLE⁺ of frame 0.
//!
//! Reference: each particle's own flow-map gradient `F = ∂x(T)/∂X`,
//! integrated along with the tracer by the same RK4 steps (dt = 0.01) as the
//! tangent system `dF/dt = ∇u F` with the closed-form ∇u: the exact
//! derivative of the discrete flow map the tracers follow. `λ⁺T = ln σ_max(F)`,
//! `λ⁻T = ln σ_max(F⁻¹)`. This is the fine-grid reference the issue asks
//! for, at every particle rather than on a grid. (Central differences with
//! offsets ±1e-7 gave the same FTLE⁻, but at T = 15 an offset grows to
//! ~0.5 along the ridge and bends: their FTLE⁺ came out 1.9% low there.)
//!
//! Metrics (the issue's): ridge height ratio = mean of the top 1% of a field
//! over the mean of the top 1% of the reference; ridge overlap = share of
//! the reference's top-10% particles that are in the field's top 10%.
//! Bounds: composed ≥ 0.95 and ≥ 0.85 (the issue's); the direct evaluation
//! must fall short (it saturates: measured in the issue as 19–25% low and
//! overlap 0.48–0.51 at T = 15), which shows the test can fail.

mod common;

use common::*;
use ftle::{
    forward_factors, ComposedGradients, FtleParams, IntervalFit, IntervalGradients, Origin,
};
use glam::{DMat2, DVec2};
use rayon::prelude::*;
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

/// One check of the double-gyre run: every field at window T, per particle
/// in the order of frame 0 (the FTLE⁻ fields belong to the particles' frame
/// at T, the FTLE⁺ fields to frame 0).
struct Check {
    t: f64,
    /// Particles more than 0.05 from a wall at t = 0.
    inner: Vec<usize>,
    /// λ⁻T: exact, composed (quadratic fit), composed (linear fit), direct.
    minus: [Vec<f64>; 4],
    /// λ⁺T of frame 0: exact, composed (inverse of the backward interval
    /// gradients, the shipped choice), composed (forward fits with the two
    /// frames swapped), direct.
    plus: [Vec<f64>; 4],
    /// Particles with a non-valid interval: FTLE⁻ (quadratic), FTLE⁺ (inverse).
    degraded: [usize; 2],
    /// Fallbacks to the linear fit so far.
    fallbacks: u64,
}

/// The double gyre of `double_gyre_2d.toml`.
const GYRE_A: f64 = 0.1;
const GYRE_EPSILON: f64 = 0.25;
const GYRE_OMEGA: f64 = std::f64::consts::PI / 5.0;

/// One RK4 step of the tracer and of its flow-map gradient,
/// `dx/dt = u`, `dF/dt = ∇u F`: the tangent of the RK4 map (the derivative
/// of the discrete map the tracers follow, with no finite-difference step;
/// [`AnalyticFlow::tangent_rk4_step`]).
fn tangent_step(flow: &AnalyticFlow, x: DVec2, f: DMat2, t: f64, dt: f64) -> (DVec2, DMat2) {
    let m = [
        [f.x_axis.x, f.y_axis.x, 0.0],
        [f.x_axis.y, f.y_axis.y, 0.0],
        [0.0; 3],
    ];
    let (y, g) = flow.tangent_rk4_step([x.x, x.y, 0.0], m, t, dt, 2);
    (
        DVec2::new(y[0], y[1]),
        DMat2::from_cols(DVec2::new(g[0][0], g[1][0]), DVec2::new(g[0][1], g[1][1])),
    )
}

/// The unsteady double gyre run of this file, once for all tests of it
/// (the advection of 100k tracers is most of the time).
fn gyre_run() -> &'static [Check] {
    static RUN: std::sync::OnceLock<Vec<Check>> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        let flow = AnalyticFlow::DoubleGyre {
            a: GYRE_A,
            epsilon: GYRE_EPSILON,
            omega: GYRE_OMEGA,
        };
        let dx = 0.01;
        let x0 = lattice2(201, 101, dx, DVec2::ZERO, 0.0, 0);
        let n = x0.len();
        let vol = vec![dx * dx; n];
        let params = FtleParams::new(2.0 * dx);
        let inner: Vec<usize> = (0..n)
            .filter(|&i| x0[i].x > 0.05 && x0[i].x < 1.95 && x0[i].y > 0.05 && x0[i].y < 0.95)
            .collect();
        let mut x = x0.clone();
        let mut tan: Vec<(DVec2, DMat2)> = x0.iter().map(|&p| (p, DMat2::IDENTITY)).collect();
        let mut comp = ComposedGradients::<DVec2>::new(n);
        let mut comp_lin = ComposedGradients::<DVec2>::new(n);
        let mut fwd = ComposedGradients::<DVec2>::new(n);
        let mut fwd_swapped = ComposedGradients::<DVec2>::new(n);
        let mut ig = IntervalGradients::<DVec2>::new(params).expect("params");
        let mut ig_lin =
            IntervalGradients::<DVec2>::with_fit(params, IntervalFit::Linear).expect("params");
        let mut d = Vec::new();
        let mut t = 0.0;
        let mut checks = Vec::new();
        for t_check in [10.0, 15.0] {
            while t < t_check - 1e-9 {
                let earlier = x.clone();
                advect(&flow, &mut x, t, t + FRAME);
                let steps = (FRAME / ADVECT_DT).round() as usize;
                tan.par_iter_mut().for_each(|(p, f)| {
                    for k in 0..steps {
                        (*p, *f) = tangent_step(&flow, *p, *f, t + k as f64 * ADVECT_DT, ADVECT_DT);
                    }
                });
                ig.evaluate(&vol, &earlier, &x, &mut d).expect("interval");
                comp.push(&d);
                fwd.push_left(&forward_factors::<DVec2>(&d, params.max_condition));
                ig_lin
                    .evaluate(&vol, &earlier, &x, &mut d)
                    .expect("interval");
                comp_lin.push(&d);
                // The two frames' roles swapped: D = ∂x_later/∂x_earlier,
                // kernel at the earlier frame.
                ig.evaluate(&vol, &x, &earlier, &mut d).expect("interval");
                fwd_swapped.push_left(&d);
                t += FRAME;
            }
            // The tracers and the tangent follow the same RK4 steps.
            let dev = (0..n)
                .map(|i| (tan[i].0 - x[i]).length())
                .fold(0.0, f64::max);
            assert!(dev < 1e-12, "tangent run off the tracers by {dev}");
            let field = |c: &ComposedGradients<DVec2>| (0..n).map(|i| c.lambda_t(i)).collect();
            let out = evaluate::<DVec2>(params, &vol, &x, t, Some((&x0, 0.0)), None);
            let out_plus = evaluate::<DVec2>(params, &vol, &x0, 0.0, None, Some((&x, t)));
            checks.push(Check {
                t: t_check,
                inner: inner.clone(),
                minus: [
                    tan.iter().map(|(_, f)| ln_sigma(f.inverse())).collect(),
                    field(&comp),
                    field(&comp_lin),
                    out.backward.lambda_t,
                ],
                plus: [
                    tan.iter().map(|(_, f)| ln_sigma(*f)).collect(),
                    field(&fwd),
                    field(&fwd_swapped),
                    out_plus.forward.lambda_t,
                ],
                degraded: [
                    (0..n).filter(|&i| comp.degraded(i) > 0).count(),
                    (0..n).filter(|&i| fwd.degraded(i) > 0).count(),
                ],
                fallbacks: ig.fallbacks(),
            });
        }
        checks
    })
}

impl Check {
    fn sel(&self, v: &[f64]) -> Vec<f64> {
        self.inner.iter().map(|&i| v[i]).collect()
    }

    /// "all / interior" means of the top 1% of each field, for the README.
    fn tops(&self, fields: &[Vec<f64>]) -> String {
        let top = |v: &[f64]| {
            let idx = top_share(v, 0.01);
            idx.iter().map(|&i| v[i]).sum::<f64>() / idx.len() as f64
        };
        fields
            .iter()
            .map(|f| format!("{:.2} / {:.2}", top(f), top(&self.sel(f))))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

#[test]
fn composed_gradients_remove_the_long_window_saturation_on_the_double_gyre() {
    for c in gyre_run() {
        let t_check = c.t;
        let [exact, composed, linear, direct] = &c.minus;
        let (rc, oc) = ridge_metrics(composed, exact);
        let (ri, oi) = ridge_metrics(&c.sel(composed), &c.sel(exact));
        let (rl, ol) = ridge_metrics(&c.sel(linear), &c.sel(exact));
        let (rd, od) = ridge_metrics(direct, exact);
        println!(
            "FTLE- T = {t_check}: composed (quadratic fit) ratio {rc:.3} overlap {oc:.3}, interior {ri:.3} {oi:.3} ({} particles with a non-valid interval, {} fallbacks to the linear fit); linear fit interior {rl:.3} {ol:.3}; direct {rd:.3} {od:.3}",
            c.degraded[0], c.fallbacks
        );
        println!(
            "FTLE- T = {t_check}: top-1% λT exact, composed, linear fit, direct: {}",
            c.tops(&c.minus)
        );
        // The bounds: height ratio ≥ 0.95, top-10% overlap ≥ 0.85,
        // over all particles. Measured: ratio 1.000 and 1.000, overlap 0.970
        // and 0.964 at T = 10 and 15 (direct: 0.688/0.785, 0.292/0.634).
        assert!(
            rc >= 0.95 && oc >= 0.85,
            "composed at T = {t_check}: {rc} {oc}"
        );
        // Away from the walls (more than 0.05 from one at t = 0; the overall
        // top 1% sits on the walls, where the stretching is largest) the
        // height must not overshoot either: within 5% of the exact (measured
        // 0.999 and 0.999, overlap 0.992). With the linear interval estimate
        // it came out 1.060 and 1.179 (overlap 0.942, 0.897): each interval's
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

/// FTLE⁺ of frame 0 over T = 10 and 15 s (20 and 30 intervals), against the
/// exact `λ⁺T = ln σ_max(∂x(T)/∂X)` of each particle (the same central
/// differences of the RK4 flow map), with the metrics and bounds.
/// The composed field is `F_{L−1} ⋯ F_0` with each `F_j` the inverse of the
/// backward interval gradient (the daemon's choice: no second neighbour
/// pass); the alternative, each `F_j` fitted directly with the frames'
/// roles swapped (kernel at the earlier frame), is printed for comparison.
/// The direct evaluation (eq. 17 against frame T) must fall short: its
/// neighbours at frame 0 have separated beyond the kernel support by T.
#[test]
fn composed_ftle_plus_of_frame_0_removes_the_long_window_saturation() {
    for c in gyre_run() {
        let t_check = c.t;
        let [exact, composed, swapped, direct] = &c.plus;
        let (rc, oc) = ridge_metrics(composed, exact);
        let (ri, oi) = ridge_metrics(&c.sel(composed), &c.sel(exact));
        let (rs, os) = ridge_metrics(swapped, exact);
        let (rsi, osi) = ridge_metrics(&c.sel(swapped), &c.sel(exact));
        let (rd, od) = ridge_metrics(direct, exact);
        let (rdi, odi) = ridge_metrics(&c.sel(direct), &c.sel(exact));
        let top = |v: &[f64]| {
            let idx = top_share(v, 0.01);
            idx.iter().map(|&i| v[i]).sum::<f64>() / idx.len() as f64
        };
        println!(
            "FTLE+ T = {t_check}: exact top-1% {:.3} / interior {:.3}; composed (inverse) ratio {rc:.3} overlap {oc:.3}, interior {ri:.3} {oi:.3} ({} particles with a non-valid factor); swapped fits {rs:.3} {os:.3}, interior {rsi:.3} {osi:.3}; direct {rd:.3} {od:.3}, interior {rdi:.3} {odi:.3}",
            top(exact),
            top(&c.sel(exact)),
            c.degraded[1]
        );
        println!(
            "FTLE+ T = {t_check}: top-1% λT exact, composed, swapped fits, direct: {}",
            c.tops(&c.plus)
        );
        // The bounds over all particles. Measured: ratio 1.001 and
        // 1.000, overlap 0.946 and 0.956 at T = 10 and 15 (the swapped fits:
        // 0.994/0.942 and 0.997/0.949; no better, and a second neighbour
        // pass per frame). The top 1% are tracers on the walls, whose
        // neighbours are drawn away from them until only the wall row is
        // left: their stretching lies across the wall, which no neighbour
        // sees, and comes from the volume completion of `IntervalGradients`
        // (without it the ratio was 0.75 at T = 10).
        assert!(
            rc >= 0.95 && oc >= 0.85,
            "composed FTLE+ at T = {t_check}: {rc} {oc}"
        );
        // Away from the walls, within 5% both ways (measured 0.999 and
        // 0.999, overlap 0.992).
        assert!(
            (ri - 1.0).abs() <= 0.05 && oi >= 0.85,
            "composed FTLE+, interior, at T = {t_check}: {ri} {oi}"
        );
        // Measured: 0.450/0.741 and 0.289/0.620 (interior 0.851/0.855 and
        // 0.724/0.624).
        assert!(
            rd < 0.9 || od < 0.8,
            "direct FTLE+ at T = {t_check} should saturate: {rd} {od}"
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

/// The linear-flow oracles of `linear_oracles.rs` (validation.md) with
/// composition, both directions, 2D and 3D: frames every 0.25 s of
/// `x(t) = expm(A t) ξ` on a ±20% jittered lattice; FTLE⁻ of the last
/// frame (`push`) and FTLE⁺ of frame 0 (`push_left` of the
/// `forward_factors`) over the whole sequence. Every interval gradient of a
/// linear map is exact, so is its inverse and either product: λT within
/// 1e-9 of the closed form (round-off: ~1e-15 per factor, cond ≤ 10).
#[test]
fn composed_ftle_plus_and_minus_meet_the_linear_oracles_in_2d_and_3d() {
    fn run<V: ftle::FtleVector>(
        x_end: &[V],
        dx: f64,
        a: [[f64; 3]; 3],
        steps: usize,
        map: impl Fn(&[[f64; 3]; 3], &[V]) -> Vec<V>,
    ) -> ([f64; 2], usize, [f64; 2]) {
        let n = x_end.len();
        let vol = vec![dx.powi(V::DIM as i32); n];
        let dt = 0.25;
        let t_end = dt * steps as f64;
        // Frame k: x_k = expm(A (t_k − T)) x_end.
        let frame = |k: usize| map(&flow_map(a, dt * k as f64 - t_end), x_end);
        let params = FtleParams::new(2.0 * dx);
        let mut ig = IntervalGradients::<V>::new(params).expect("params");
        let (mut back, mut fwd) = (
            ComposedGradients::<V>::new(n),
            ComposedGradients::<V>::new(n),
        );
        let mut d = Vec::new();
        for k in 1..=steps {
            ig.evaluate(&vol, &frame(k - 1), &frame(k), &mut d)
                .expect("interval");
            back.push(&d);
            fwd.push_left(&forward_factors::<V>(&d, params.max_condition));
        }
        let valid = (0..n)
            .filter(|&i| back.degraded(i) == 0 && fwd.degraded(i) == 0)
            .count();
        let lt = |c: &ComposedGradients<V>| (0..n).map(|i| c.lambda_t(i)).collect::<Vec<_>>();
        let (eb, wb) = exact_err(&lt(&back), &back, true, a, t_end);
        let (ef, wf) = exact_err(&lt(&fwd), &fwd, false, a, t_end);
        ([eb, ef], valid, [wb, wf])
    }
    /// (worst |λT − exact| over the particles whose product is valid, exact).
    fn exact_err<V: ftle::FtleVector>(
        lt: &[f64],
        c: &ComposedGradients<V>,
        backward: bool,
        a: [[f64; 3]; 3],
        t: f64,
    ) -> (f64, f64) {
        // ln σ_max of the exact map over T (forward) or its inverse (backward).
        let m = flow_map(a, if backward { -t } else { t });
        let d = V::DIM;
        let mut g = V::Matrix::ZERO;
        for r in 0..d {
            for col in 0..d {
                let (mut u, mut v) = (V::ZERO, V::ZERO);
                u.set(r, m[r][col]);
                v.set(col, 1.0);
                g += u.outer(v);
            }
        }
        let want = V::ln_sigma_max(&g).max(0.0);
        let worst = (0..lt.len())
            .filter(|&i| c.degraded(i) == 0)
            .map(|i| (lt[i] - want).abs())
            .fold(0.0, f64::max);
        (worst, want)
    }
    use sph_core::Matrix as _;
    let x2 = lattice2(30, 30, 0.05, DVec2::new(-0.75, -0.75), 0.2, 7);
    let x3 = lattice3(12, 0.1, 0.2, 11);
    let (a, g, w) = (0.7, 1.0, 0.8);
    let cases2: [(&str, [[f64; 3]; 3], [f64; 2]); 3] = [
        // λT = |a| T both ways.
        (
            "strain",
            [[a, 0.0, 0.0], [0.0, -a, 0.0], [0.0; 3]],
            [2.0 * a; 2],
        ),
        // validation.md: asinh(γT/2) = asinh(1) at T = 2 both ways.
        (
            "shear",
            [[0.0, g, 0.0], [0.0; 3], [0.0; 3]],
            [1f64.asinh(); 2],
        ),
        (
            "rotation",
            [[0.0, -w, 0.0], [w, 0.0, 0.0], [0.0; 3]],
            [0.0; 2],
        ),
    ];
    for (name, m, want) in cases2 {
        let (err, valid, exact) = run(&x2, 0.05, m, 8, |m, p| apply2(m, p));
        println!(
            "2D {name}: λT − exact {err:?}, {valid} valid of {}",
            x2.len()
        );
        // The expm-based exact value is the closed form (1e-12: round-off).
        assert!(
            (exact[0] - want[0]).abs() < 1e-12 && (exact[1] - want[1]).abs() < 1e-12,
            "2D {name}: {exact:?} vs closed form {want:?}"
        );
        assert!(valid >= x2.len() / 2, "2D {name}: {valid} valid");
        assert!(err[0] < 1e-9 && err[1] < 1e-9, "2D {name}: {err:?}");
    }
    // validation.md: diag(a, b, c), a + b + c = 0: λ⁺ = max, λ⁻ = −min;
    // T = 1 (4 intervals): λ⁺T = 0.5, λ⁻T = 0.8.
    let m = [[0.5, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, -0.8]];
    let (err, valid, exact) = run(&x3, 0.1, m, 4, |m, p| apply3(m, p));
    println!(
        "3D diagonal strain: λT − exact {err:?}, {valid} valid of {}",
        x3.len()
    );
    assert!(
        (exact[0] - 0.8).abs() < 1e-12 && (exact[1] - 0.5).abs() < 1e-12,
        "{exact:?}"
    );
    assert!(
        valid >= x3.len() / 2 && err[0] < 1e-9 && err[1] < 1e-9,
        "3D strain: {err:?} {valid}"
    );
    // A general 3D linear flow: strain, shear and rotation mixed.
    let m = [[0.3, 0.5, -0.2], [0.1, -0.4, 0.6], [-0.3, 0.2, 0.1]];
    let (err, valid, _) = run(&x3, 0.1, m, 4, |m, p| apply3(m, p));
    println!(
        "3D general: λT − exact {err:?}, {valid} valid of {}",
        x3.len()
    );
    assert!(
        valid >= x3.len() / 2 && err[0] < 1e-9 && err[1] < 1e-9,
        "3D general: {err:?} {valid}"
    );
}

/// A neighbourhood collapsed onto a line (2D, 3D) or a plane (3D), as a
/// wall tracer's becomes once its neighbours have been drawn away: `M` is
/// singular, the map is seen only along the particles, and the interval
/// gradient completes the unseen directions by volume preservation. For an
/// incompressible map `R diag(s) Rᵀ` whose unseen directions are principal
/// (a rotated line or plane of particles) it is exact (1e-12: round-off in
/// `B M⁺`), flagged `IllConditioned`; its inverse (the FTLE⁺ factor) is too.
/// Without the completion the scalar-normalised fallback `B/‖M‖` loses the
/// unseen stretch (measured: the composed FTLE⁺ of frame 0 on the double
/// gyre came out at 0.75 of the exact ridge height at T = 10).
#[test]
fn collapsed_neighbourhoods_are_completed_by_volume_preservation() {
    use glam::{DMat3, DVec3};
    use sph_core::Matrix as _;
    fn check<V: ftle::FtleVector>(pts: Vec<V>, rot: V::Matrix, scale: [f64; 3], what: &str) {
        let n = pts.len();
        let dx: f64 = 0.01;
        let vol = vec![dx.powi(V::DIM as i32); n];
        let mut diag = V::Matrix::ZERO;
        for k in 0..V::DIM {
            let mut e = V::ZERO;
            e.set(k, 1.0);
            diag += e.outer(e) * (1.0 / scale[k]);
        }
        // D = ∂x_earlier/∂x_now = R diag(1/s) Rᵀ, det 1.
        let want = rot.mul_mat(&diag).mul_mat(&rot.transpose());
        let now: Vec<V> = pts.iter().map(|&p| rot.mul_vec(p)).collect();
        let earlier: Vec<V> = now.iter().map(|&p| want.mul_vec(p)).collect();
        let params = FtleParams::new(2.0 * dx);
        let mut ig = IntervalGradients::<V>::new(params).expect("params");
        let mut d = Vec::new();
        ig.evaluate(&vol, &earlier, &now, &mut d).expect("interval");
        let f = forward_factors::<V>(&d, params.max_condition);
        let inv = want.inverse();
        let i = n / 2;
        assert_eq!(
            d[i].validity,
            ftle::Validity::IllConditioned,
            "{what}: {:?} want {want:?}",
            d[i]
        );
        let mut worst = 0.0f64;
        for r in 0..V::DIM {
            for c in 0..V::DIM {
                worst = worst.max((d[i].d.entry(r, c) - want.entry(r, c)).abs());
                worst = worst.max((f[i].d.entry(r, c) - inv.entry(r, c)).abs());
            }
        }
        println!("{what}: worst entry error {worst:e}");
        assert!(worst < 1e-12, "{what}: {:?} {:?}", d[i], f[i]);
    }
    let line2: Vec<DVec2> = (0..21).map(|k| DVec2::new(0.01 * k as f64, 0.3)).collect();
    check(line2, DMat2::from_angle(0.7), [2.0, 0.5, 1.0], "2D line");
    let rot3 = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.9);
    let line3: Vec<DVec3> = (0..21)
        .map(|k| DVec3::new(0.01 * k as f64, 0.3, -0.1))
        .collect();
    check(line3, rot3, [4.0, 0.5, 0.5], "3D line");
    let plane: Vec<DVec3> = (0..121)
        .map(|k| DVec3::new(0.01 * (k % 11) as f64, 0.01 * (k / 11) as f64, 0.2))
        .collect();
    check(plane, rot3, [2.0, 1.25, 0.4], "3D plane");
}
