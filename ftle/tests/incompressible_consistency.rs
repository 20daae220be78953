//! Incompressible consistency in 2D (validation.md): with λ_min λ_max = 1, the
//! forward FTLE of a particle over [t0, t0+T] equals the backward FTLE of the same
//! particle, at its position at t0+T, over the same window.
//!
//! The two SPH estimates use different kernel configurations (the lattice at t0
//! for FTLE⁽⁺⁾, the advected particles at t0+T for FTLE⁽⁻⁾), so they agree to the
//! discretisation error, not to round-off: for an area-preserving *linear* map the
//! agreement is to round-off (tolerance 1e-10), for the unsteady double gyre it
//! is bounded as stated at the assertions.

mod common;

use common::*;
use ftle::{FtleParams, Validity};
use glam::DVec2;
use sph_core::flows::AnalyticFlow;

#[test]
fn forward_equals_backward_at_the_advected_position_for_area_preserving_linear_map() {
    let dx = 0.05;
    let x = lattice2(30, 30, dx, DVec2::ZERO, 0.2, 9);
    let vol = vec![dx * dx; x.len()];
    let a = [[0.4, 1.1, 0.0], [-0.3, -0.4, 0.0], [0.0, 0.0, 0.0]];
    let t = 3.0;
    let xt = apply2(&flow_map(a, t), &x);
    let p = FtleParams::new(2.0 * dx);
    let fwd = evaluate(p, &vol, &x, 0.0, None, Some((&xt, t))).forward;
    let back = evaluate(p, &vol, &xt, t, Some((&x, 0.0)), None).backward;
    for i in 0..x.len() {
        assert!(
            (fwd.lambda[i] - back.lambda[i]).abs() < 1e-10,
            "particle {i}"
        );
    }
}

/// Percentiles of |λ⁺T − λ⁻T| over the valid particles of the unsteady double
/// gyre (A = 0.1, ε = 0.25, ω = 2π/10) on a 201×101 lattice (Δx = 0.01, h = 2Δx)
/// over [0, t]; also the number of ill-conditioned particles at t and the largest
/// relative gap of their fallback estimate.
struct Gaps {
    median: f64,
    p90: f64,
    max: f64,
    ill: usize,
    fallback_max: f64,
    n: usize,
}

fn double_gyre_gaps(t: f64) -> Gaps {
    let flow = AnalyticFlow::DoubleGyre {
        a: 0.1,
        epsilon: 0.25,
        omega: 2.0 * std::f64::consts::PI / 10.0,
    };
    let dx = 0.01;
    let x = lattice2(201, 101, dx, DVec2::ZERO, 0.0, 0);
    let vol = vec![dx * dx; x.len()];
    let mut xt = x.clone();
    let steps = (t / 0.01).round() as usize;
    for s in 0..steps {
        flow.advect_all(&mut xt, s as f64 * (t / steps as f64), t / steps as f64);
    }
    let p = FtleParams::new(2.0 * dx);
    let fwd = evaluate(p, &vol, &x, 0.0, None, Some((&xt, t))).forward;
    let back = evaluate(p, &vol, &xt, t, Some((&x, 0.0)), None).backward;
    let mut diffs: Vec<f64> = Vec::new();
    let mut fallback_max = 0.0f64;
    for i in 0..x.len() {
        assert_eq!(fwd.validity[i], Validity::Valid);
        let d = (fwd.lambda_t[i] - back.lambda_t[i]).abs();
        match back.validity[i] {
            Validity::Valid => diffs.push(d),
            Validity::IllConditioned => {
                fallback_max = fallback_max.max(d / fwd.lambda_t[i].max(1.0))
            }
            v => panic!("particle {i}: {v:?}"),
        }
    }
    diffs.sort_by(|a, b| a.total_cmp(b));
    let g = Gaps {
        median: diffs[diffs.len() / 2],
        p90: diffs[diffs.len() * 9 / 10],
        max: diffs[diffs.len() - 1],
        ill: back.count(Validity::IllConditioned),
        fallback_max,
        n: x.len(),
    };
    println!(
        "double gyre ε=0.25, T={t}, Δx={dx}: |λ⁺T − λ⁻T| median {:.2e}, 90% {:.2e}, max {:.2e}; \
         ill-conditioned at t {} of {}, fallback gap ≤ {:.1}%",
        g.median,
        g.p90,
        g.max,
        g.ill,
        g.n,
        100.0 * g.fallback_max
    );
    g
}

/// T = 1 (max λT ≈ 1.13): every particle valid in both directions, and
/// |λ⁺T − λ⁻T| < 1e-2 everywhere, median < 1e-3 (measured: max 6.5e-3, median
/// 6.0e-4) — the SPH discretisation error of two different kernel configurations.
#[test]
fn forward_equals_backward_at_the_advected_position_in_unsteady_double_gyre() {
    let g = double_gyre_gaps(1.0);
    assert_eq!(g.ill, 0);
    assert!(g.max < 1e-2, "max {}", g.max);
    assert!(g.median < 1e-3, "median {}", g.median);
}

/// T = 2 (max λT ≈ 2.5): the agreement degrades where the kernel neighbours at t
/// came from across a backward-FTLE ridge (the backward estimate then averages a
/// strongly nonlinear inverse map; max gap 0.84 one row under the top wall), and
/// wall particles near the corners, squeezed to Δx/4 along the wall with the next
/// row outside the support, are ill-conditioned (fallback used). Bounds: median
/// < 5e-3, 90% < 3e-2, ill-conditioned < 3%, fallback within 10% (measured 2.2e-3,
/// 1.7e-2, 361 of 20301, 7.1%).
#[test]
fn forward_backward_agreement_degrades_gracefully_at_longer_window() {
    let g = double_gyre_gaps(2.0);
    assert!(
        g.median < 5e-3 && g.p90 < 3e-2,
        "median {} p90 {}",
        g.median,
        g.p90
    );
    assert!(g.ill < g.n * 3 / 100);
    assert!(g.fallback_max < 0.1);
}
