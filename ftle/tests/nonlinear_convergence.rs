//! Convergence on the nonlinear map `x = 1.5 X, y = X² + Y` over T = 1
//! (validation.md): `τ = 3.25 + 4X²`, `Λ_max = (τ + √(τ² − 9))/2`,
//! FTLE⁽⁺⁾ = ln √Λ_max at X, and (det F = 1.5) FTLE⁽⁻⁾ = ln √Λ_max − ln 1.5 at x.
//!
//! The renormalised gradient is exact for linear maps, so its error for this
//! quadratic map is the second-order Taylor remainder weighted by the third
//! moment of the neighbourhood. On a *smoothly* distorted lattice (what a real
//! flow produces) that moment is O(h), so the error is O(h²) with h/Δx fixed:
//! expected order 2. (On a randomly jittered lattice the moment is O(1) and the
//! order drops to 1 — printed for information, asserted only as > 0.7.)

mod common;

use common::*;
use ftle::{FtleParams, Validity};
use glam::DVec2;

fn exact_forward(xx: f64) -> f64 {
    let tau = 3.25 + 4.0 * xx * xx;
    (0.5 * (tau + (tau * tau - 9.0).sqrt())).sqrt().ln()
}

fn map(p: DVec2) -> DVec2 {
    DVec2::new(1.5 * p.x, p.x * p.x + p.y)
}

/// Largest interior error (|X|, |Y| ≤ 0.6 on [−1, 1]²) of (forward, backward) at
/// spacing `dx`, with a smooth distortion of amplitude `smooth` or a random
/// jitter of `jitter·dx`.
fn errors(dx: f64, smooth: f64, jitter: f64) -> (f64, f64) {
    let n = (2.0 / dx).round() as usize + 1;
    let pos: Vec<DVec2> = lattice2(n, n, dx, DVec2::new(-1.0, -1.0), jitter, 5)
        .into_iter()
        .map(|p| {
            p + DVec2::new(
                (std::f64::consts::PI * p.x).sin() * (2.0 * p.y).cos(),
                (1.3 * p.x).cos() * (std::f64::consts::PI * p.y).sin(),
            ) * smooth
        })
        .collect();
    let vol = vec![dx * dx; pos.len()];
    let mapped: Vec<DVec2> = pos.iter().map(|&p| map(p)).collect();
    let p = FtleParams::new(2.0 * dx);
    // Forward: present = X, future = φ(X).
    let fwd = evaluate(p, &vol, &pos, 0.0, None, Some((&mapped, 1.0))).forward;
    // Backward: present = φ(X), reference = X (volumes scale by det F = 1.5).
    let vol1: Vec<f64> = vol.iter().map(|v| 1.5 * v).collect();
    let back = evaluate(p, &vol1, &mapped, 1.0, Some((&pos, 0.0)), None).backward;
    let (mut ef, mut eb) = (0.0f64, 0.0f64);
    for (i, q) in pos.iter().enumerate() {
        if q.x.abs() > 0.6 || q.y.abs() > 0.6 {
            continue;
        }
        assert_eq!(fwd.validity[i], Validity::Valid);
        assert_eq!(back.validity[i], Validity::Valid);
        let ex = exact_forward(q.x);
        ef = ef.max((fwd.lambda[i] - ex).abs());
        eb = eb.max((back.lambda[i] - (ex - 1.5f64.ln()).max(0.0)).abs());
    }
    (ef, eb)
}

#[test]
fn nonlinear_map_oracle_values_match_validation_md() {
    assert!((exact_forward(0.0) - 0.405465).abs() < 1e-6);
    assert!((exact_forward(0.5) - 0.644644).abs() < 1e-6);
}

/// Observed order > 1.5 for both halvings (expected 2) on a smoothly distorted
/// lattice, interior particles, both directions.
#[test]
fn nonlinear_map_converges_at_second_order_in_the_interior() {
    let dxs = [0.04, 0.02, 0.01];
    let e: Vec<(f64, f64)> = dxs.iter().map(|&dx| errors(dx, 0.03, 0.0)).collect();
    println!("smooth lattice, h = 2Δx: Δx, max|err| forward, backward");
    for (dx, (f, b)) in dxs.iter().zip(&e) {
        println!("  {dx:6.3}  {f:.3e}  {b:.3e}");
    }
    for k in 0..2 {
        let of = (e[k].0 / e[k + 1].0).log2();
        let ob = (e[k].1 / e[k + 1].1).log2();
        println!(
            "  order {}→{}: forward {of:.2}, backward {ob:.2}",
            dxs[k],
            dxs[k + 1]
        );
        assert!(of > 1.5 && ob > 1.5, "observed orders {of:.2}, {ob:.2}");
    }
    assert!(e[2].0 < 1e-3 && e[2].1 < 1e-3);

    let j: Vec<(f64, f64)> = dxs.iter().map(|&dx| errors(dx, 0.0, 0.2)).collect();
    println!("random ±20% jitter: Δx, max|err| forward, backward");
    for (dx, (f, b)) in dxs.iter().zip(&j) {
        println!("  {dx:6.3}  {f:.3e}  {b:.3e}");
    }
    let oj = (j[0].0 / j[2].0).log2() / 2.0;
    println!("  mean order with random jitter: {oj:.2}");
    assert!(oj > 0.7);
}
