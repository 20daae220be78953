//! Steady double gyre (Shadden, Lekien & Marsden 2005; validation.md), A = 0.1,
//! ε = 0: the hyperbolic points (1, 0) and (1, 1) have FTLE = π²A = 0.98696044
//! for any T; the gyre centres (0.5, 0.5), (1.5, 0.5) have 0.
//!
//! On particles the saddle value holds only while the particle's kernel
//! neighbours stay in the saddle's near-linear region: they separate like
//! `2h·e^{π²A T}`, so the error grows with T and shrinks with Δx. The table
//! printed by `--nocapture` shows it; the assertion is the 1% bound at T = 1
//! with Δx = 0.02 and for T ≤ 2 with Δx ≤ 0.01 (h = 2Δx). Measured: 0.78% at
//! (Δx 0.02, T 1), 0.20% at (0.01, 1), 0.70% at (0.01, 2), 0.05% at (0.005, 1);
//! at T = 4 the error is 19% / 9% / 3.5% — the long-window saturation of
//! particle FTLE (README). Gyre centres: λ < 1e-5, asserted < 0.05.
//!
//! Configurations come from advecting the lattice with the RK4 of
//! `sph_core::flows` (dt = 0.01: RK4 error ~(π²A dt)⁵ per step, negligible).

mod common;

use common::*;
use ftle::{FtleParams, Validity};
use glam::DVec2;
use sph_core::flows::AnalyticFlow;

const A: f64 = 0.1;

/// The lattice on `[0, 2] × [0, 1]` (walls included), kept only within 0.12 of
/// the saddles and the centres: a particle's λ depends only on its neighbours
/// within 2h ≤ 0.08, so the patches give the same values as the whole domain at
/// a fraction of the advection cost.
fn lattice(dx: f64) -> Vec<DVec2> {
    let nx = (2.0 / dx).round() as usize + 1;
    let ny = (1.0 / dx).round() as usize + 1;
    let pts = [(1.0, 0.0), (1.0, 1.0), (0.5, 0.5), (1.5, 0.5)].map(|(x, y)| DVec2::new(x, y));
    lattice2(nx, ny, dx, DVec2::ZERO, 0.0, 0)
        .into_iter()
        .filter(|p| pts.iter().any(|c| (*p - *c).length() < 0.12))
        .collect()
}

fn index_of(pos: &[DVec2], p: DVec2) -> usize {
    let mut best = 0;
    for (i, q) in pos.iter().enumerate() {
        if (*q - p).length() < (pos[best] - p).length() {
            best = i;
        }
    }
    best
}

/// Snapshots of the lattice advected to each `t` in `ts` (sign gives direction).
fn snapshots(flow: &AnalyticFlow, x: &[DVec2], ts: &[f64], dt: f64) -> Vec<Vec<DVec2>> {
    let mut p = x.to_vec();
    let mut t = 0.0;
    let mut out = Vec::new();
    for &target in ts {
        let steps = ((target - t).abs() / dt).round() as usize;
        let h = (target - t) / steps.max(1) as f64;
        for _ in 0..steps {
            flow.advect_all(&mut p, t, h);
            t += h;
        }
        t = target;
        out.push(p.clone());
    }
    out
}

#[test]
fn steady_double_gyre_saddles_give_pi_squared_a() {
    let flow = AnalyticFlow::DoubleGyre {
        a: A,
        epsilon: 0.0,
        omega: 0.0,
    };
    let exact = std::f64::consts::PI.powi(2) * A;
    let ts = [0.5, 1.0, 2.0, 4.0];
    let dxs = [0.02, 0.01, 0.005];
    println!(
        "steady double gyre, h = 2Δx: relative error of λ at the saddles (max of (1,0), (1,1)),"
    );
    println!("backward / forward, and max λ at the gyre centres");
    println!(
        "{:>7} {:>5} {:>11} {:>11} {:>10}",
        "Δx", "T", "backward", "forward", "centres"
    );
    for &dx in &dxs {
        let x = lattice(dx);
        let vol = vec![dx * dx; x.len()];
        let fut = snapshots(&flow, &x, &ts, 0.01);
        let neg: Vec<f64> = ts.iter().map(|t| -t).collect();
        let past = snapshots(&flow, &x, &neg, 0.01);
        let saddles = [
            index_of(&x, DVec2::new(1.0, 0.0)),
            index_of(&x, DVec2::new(1.0, 1.0)),
        ];
        let centres = [
            index_of(&x, DVec2::new(0.5, 0.5)),
            index_of(&x, DVec2::new(1.5, 0.5)),
        ];
        for (k, &t) in ts.iter().enumerate() {
            let out = evaluate(
                FtleParams::new(2.0 * dx),
                &vol,
                &x,
                0.0,
                Some((&past[k], -t)),
                Some((&fut[k], t)),
            );
            let rel = |f: &ftle::FtleField| {
                saddles
                    .iter()
                    .map(|&i| {
                        assert_eq!(f.validity[i], Validity::Valid);
                        (f.lambda[i] - exact).abs() / exact
                    })
                    .fold(0.0, f64::max)
            };
            let (eb, ef) = (rel(&out.backward), rel(&out.forward));
            let centre = centres
                .iter()
                .map(|&i| out.backward.lambda[i].max(out.forward.lambda[i]))
                .fold(0.0, f64::max);
            println!(
                "{dx:7.3} {t:5.1} {:10.3}% {:10.3}% {centre:10.2e}",
                100.0 * eb,
                100.0 * ef
            );
            assert!(out.backward.lambda.iter().all(|l| l.is_finite()));
            if (t <= 1.0 && dx <= 0.02) || (t <= 2.0 && dx <= 0.01) {
                assert!(eb < 0.01 && ef < 0.01, "Δx={dx} T={t}: {eb:e} {ef:e}");
            }
            if t <= 2.0 {
                assert!(centre < 0.05, "gyre centres near 0: {centre}");
            }
        }
    }
}
