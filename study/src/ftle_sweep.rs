//! FTLE operator sweeps of `study`: particle resolution × kernel radius
//! on the exact shear oracle and the nonlinear map, FTLE⁽⁻⁾ alone vs both
//! directions; and the helpers (lattices, timed evaluation) the interval and
//! precision sweeps share.

use super::{push, StudyPoint, StudyReport, H_RATIOS};
use ftle::{Configuration, FtleEvaluator, FtleInput, FtleOutput, FtleParams};
use glam::DVec2;
use std::time::Instant;

/// splitmix64, for a deterministic jitter without `rand`.
struct Rng(u64);

impl Rng {
    fn sym(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Lattice on [−1, 1]² of spacing `dx`, jittered by `jitter·dx` and smoothly
/// distorted by `smooth` (as in ftle/tests/nonlinear_convergence.rs).
pub(super) fn lattice(dx: f64, jitter: f64, smooth: f64) -> Vec<DVec2> {
    let n = (2.0 / dx).round() as usize + 1;
    let mut rng = Rng(5);
    let pi = std::f64::consts::PI;
    let mut v = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let p = DVec2::new(-1.0 + i as f64 * dx, -1.0 + j as f64 * dx)
                + DVec2::new(rng.sym(), rng.sym()) * (jitter * dx);
            v.push(
                p + DVec2::new(
                    (pi * p.x).sin() * (2.0 * p.y).cos(),
                    (1.3 * p.x).cos() * (pi * p.y).sin(),
                ) * smooth,
            );
        }
    }
    v
}

/// Evaluate once to warm the evaluator up, then time the best of `reps` calls.
pub(super) fn timed_eval(
    ev: &mut FtleEvaluator<DVec2>,
    input: &FtleInput<'_, DVec2>,
    reps: usize,
) -> anyhow::Result<(FtleOutput, f64)> {
    let mut out = FtleOutput::default();
    ev.evaluate(input, &mut out)?;
    let mut best = f64::INFINITY;
    for _ in 0..reps.max(1) {
        let t0 = Instant::now();
        ev.evaluate(input, &mut out)?;
        best = best.min(t0.elapsed().as_secs_f64());
    }
    Ok((out, best.max(1e-9)))
}

fn interior(p: DVec2) -> bool {
    p.x.abs() <= 0.6 && p.y.abs() <= 0.6
}

/// The `ftle-shear` and `ftle-nonlinear` benchmarks.
pub(super) fn ftle_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    let dxs: &[f64] = if quick {
        &[0.04, 0.02, 0.01]
    } else {
        &[0.04, 0.02, 0.01, 0.005]
    };
    let reps = 5;
    rep.notes.push(format!(
        "ftle-shear: simple shear u = (y, 0), T = 2, exact lambda = asinh(T/2)/T, ±20% jittered lattice on [-1,1]^2, max |err| over all particles, FTLE- and FTLE+ in one pass; Δx = {dxs:?}"
    ));
    rep.notes.push(format!(
        "ftle-nonlinear: map x = 1.5X, y = X^2 + Y over T = 1, smoothly distorted lattice, max |err| over |X|,|Y| <= 0.6; 'both' = FTLE- and FTLE+ in one pass (error max of both), 'back' = FTLE- alone; Δx = {dxs:?}"
    ));
    rep.notes.push(format!(
        "ftle wall time: best of {reps} evaluations of one frame after a warm-up call ({} rayon threads)",
        rayon::current_num_threads()
    ));
    let shear_exact = 1.0f64.asinh() / 2.0;
    for hr in H_RATIOS {
        for &dx in dxs {
            let family = format!("both h/dx={hr}");
            // Linear shear: F = [[1, γT], [0, 1]] backward and forward.
            let x = lattice(dx, 0.2, 0.0);
            let vol = vec![dx * dx; x.len()];
            let x0: Vec<DVec2> = x.iter().map(|p| DVec2::new(p.x - 2.0 * p.y, p.y)).collect();
            let xf: Vec<DVec2> = x.iter().map(|p| DVec2::new(p.x + 2.0 * p.y, p.y)).collect();
            let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(hr * dx))?;
            let input = FtleInput {
                volume: &vol,
                present: Configuration::new(&x, 1.0),
                reference: Some(Configuration::new(&x0, -1.0)),
                future: Some(Configuration::new(&xf, 3.0)),
            };
            let (out, wall) = timed_eval(&mut ev, &input, reps)?;
            let e = out
                .backward
                .lambda
                .iter()
                .chain(&out.forward.lambda)
                .map(|l| (l - shear_exact).abs())
                .fold(0.0, f64::max);
            push(
                rep,
                StudyPoint::new("ftle-shear", family, dx, x.len(), e, wall),
            );

            // Nonlinear map φ: present X at t = 0, future φ(X) at t = 1 (FTLE⁺ =
            // ln σ_max ∇φ(X)) and reference φ⁻¹(X) at t = −1 (FTLE⁻), one pass.
            let pos = lattice(dx, 0.0, 0.03);
            let vol = vec![dx * dx; pos.len()];
            let phi = |p: DVec2| DVec2::new(1.5 * p.x, p.x * p.x + p.y);
            let phi_inv = |p: DVec2| {
                let xx = p.x / 1.5;
                DVec2::new(xx, p.y - xx * xx)
            };
            let fut: Vec<DVec2> = pos.iter().map(|&p| phi(p)).collect();
            let past: Vec<DVec2> = pos.iter().map(|&p| phi_inv(p)).collect();
            let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(hr * dx))?;
            let both = FtleInput {
                volume: &vol,
                present: Configuration::new(&pos, 0.0),
                reference: Some(Configuration::new(&past, -1.0)),
                future: Some(Configuration::new(&fut, 1.0)),
            };
            let (out_b, wall_b) = timed_eval(&mut ev, &both, reps)?;
            let back = FtleInput {
                future: None,
                ..both
            };
            let (out_1, wall_1) = timed_eval(&mut ev, &back, reps)?;
            let (mut ef, mut eb, mut e1) = (0.0f64, 0.0f64, 0.0f64);
            for (i, q) in pos.iter().enumerate() {
                if !interior(*q) {
                    continue;
                }
                // Forward from X: exact ln √Λ_max of ∇φ at X.
                ef = ef.max((out_b.forward.lambda[i] - nonlinear_forward(q.x)).abs());
                // Backward from x = X (reference φ⁻¹(x)): ∇(φ⁻¹) at x is the
                // inverse of ∇φ at X' = x/1.5, FTLE⁻ = ln σ_max(∇φ(X')⁻¹) =
                // ln √Λ_max(X') − ln 1.5.
                let want = (nonlinear_forward(q.x / 1.5) - 1.5f64.ln()).max(0.0);
                eb = eb.max((out_b.backward.lambda[i] - want).abs());
                e1 = e1.max((out_1.backward.lambda[i] - want).abs());
            }
            let np = pos.len();
            let fam_b = format!("both h/dx={hr}");
            push(
                rep,
                StudyPoint::new("ftle-nonlinear", fam_b, dx, np, ef.max(eb), wall_b),
            );
            let fam_1 = format!("back h/dx={hr}");
            push(
                rep,
                StudyPoint::new("ftle-nonlinear", fam_1, dx, np, e1, wall_1),
            );
        }
    }
    Ok(())
}

/// FTLE⁽⁺⁾ of the map x = 1.5X, y = X² + Y over T = 1 at X:
/// τ = 3.25 + 4X², Λ_max = (τ + √(τ² − 9))/2, λ = ln √Λ_max.
fn nonlinear_forward(xx: f64) -> f64 {
    let tau = 3.25 + 4.0 * xx * xx;
    (0.5 * (tau + (tau * tau - 9.0).sqrt())).sqrt().ln()
}
