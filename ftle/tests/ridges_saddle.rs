//! LCS ridges (`ftle::ridges`) of a saddle flow (issue 17).

mod common;

use common::*;
use ftle::ridges::{extract, RidgeParams};
use ftle::FtleParams;
use glam::DVec2;

/// The exact flow map of `ẋ = x − x³` over a time `tau` (either sign):
/// x(τ) = x0 e^τ / √(1 + x0² (e^{2τ} − 1)) (x² obeys the logistic equation),
/// valid for |x0| < 1. `ẏ = −y + y³` is the same map with −τ.
fn cubic_map(x0: f64, tau: f64) -> f64 {
    x0 * tau.exp() / (1.0 + x0 * x0 * ((2.0 * tau).exp() - 1.0)).sqrt()
}

/// A linear saddle u = (x, −y) has no FTLE ridge: its flow map expm(AT) is
/// the same at every point, so FTLE⁺ = FTLE⁻ = 1 everywhere (the linear
/// oracles, to 1e-9) and the field is flat up to round-off. Ridges of it
/// must be none, not the round-off's: before the flat-field guard,
/// `extract` placed ridge points wherever the round-off's Hessian happened
/// to curve down (checked: 370 ridge points all over the box).
///
/// The saddle's stable and unstable axes are its LCS all the same, and they
/// are ridges as soon as the stretching is not uniform: with cubic terms,
/// u = (x − x³, −y + y³) on [−½, ½]² keeps the saddle at the origin (linear
/// part (x, −y)) with the y axis as its stable manifold and the x axis as its
/// unstable one. Over T = 2 (exact maps, [`cubic_map`]) FTLE⁺ depends on x
/// alone and peaks on x = 0; FTLE⁻ on y alone, peaking on y = 0 (in the box
/// the other direction contracts, |1 − 3s²| with |s| < 1/√3). Bound, the
/// issue's: every ridge point within Δx of its axis, over the whole box, and
/// the points cover the axis for |s| ≤ 0.4 (a point in each of 16 bins).
/// Both with the axis on a particle row and halfway between two.
#[test]
fn saddle_ridges_are_its_stable_and_unstable_axes() {
    let dx = 0.01;
    let t: f64 = 2.0;
    let params = FtleParams::new(2.0 * dx);
    let ridge_params = RidgeParams::new(2.0 * dx);

    // The linear saddle: a flat field, no ridge.
    let x0 = lattice2(101, 101, dx, DVec2::splat(-0.5), 0.0, 0);
    let vol = vec![dx * dx; x0.len()];
    let xt: Vec<DVec2> = x0
        .iter()
        .map(|p| DVec2::new(p.x * t.exp(), p.y * (-t).exp()))
        .collect();
    let out = evaluate::<DVec2>(params, &vol, &x0, 0.0, None, Some((&xt, t)));
    let lam = &out.forward.lambda_t;
    let spread = lam.iter().fold(0.0f64, |m, l| m.max((l - t).abs()));
    assert!(spread < 1e-9 * t, "linear FTLE⁺ T not uniform: {spread}");
    let lines = extract(&x0, lam, &vol, &ridge_params).expect("ridges");
    let n_points: usize = lines.iter().map(|l| l.points.len()).sum();
    println!("linear saddle: λT within {spread:.1e} of T, {n_points} ridge points");
    assert!(lines.is_empty(), "{n_points} ridge points on a flat field");

    for (offset, n) in [(0.0, 101), (0.5, 100)] {
        let origin = DVec2::splat(-0.5 + offset * dx);
        let x0 = lattice2(n, n, dx, origin, 0.0, 0);
        let vol = vec![dx * dx; x0.len()];
        // FTLE⁺ of frame 0 against frame T; FTLE⁻ of frame T against frame 0,
        // the present particles on the lattice and their past positions.
        let fwd: Vec<DVec2> = x0
            .iter()
            .map(|p| DVec2::new(cubic_map(p.x, t), cubic_map(p.y, -t)))
            .collect();
        let back: Vec<DVec2> = x0
            .iter()
            .map(|p| DVec2::new(cubic_map(p.x, -t), cubic_map(p.y, t)))
            .collect();
        let out = evaluate::<DVec2>(
            params,
            &vol,
            &x0,
            t,
            Some((&back, 0.0)),
            Some((&fwd, 2.0 * t)),
        );
        for (what, field, across) in [
            ("FTLE+ (stable axis x = 0)", &out.forward.lambda_t, 0usize),
            ("FTLE- (unstable axis y = 0)", &out.backward.lambda_t, 1),
        ] {
            let lines = extract(&x0, field, &vol, &ridge_params).expect("ridges");
            let pts: Vec<DVec2> = lines.iter().flat_map(|l| l.points.clone()).collect();
            let off = |p: &DVec2| if across == 0 { p.x } else { p.y };
            let along = |p: &DVec2| if across == 0 { p.y } else { p.x };
            let worst = pts.iter().map(|p| off(p).abs()).fold(0.0f64, f64::max);
            let mut bins = [false; 16];
            for p in pts.iter().filter(|p| along(p).abs() <= 0.4) {
                bins[(((along(p) + 0.4) / 0.05) as usize).min(15)] = true;
            }
            let covered = bins.iter().filter(|b| **b).count();
            println!(
                "{what}, axis {offset} Δx off a row: {} lines, {} points, worst distance {:.3} Δx, {covered} of 16 bins",
                lines.len(),
                pts.len(),
                worst / dx
            );
            assert!(!pts.is_empty(), "{what}: no ridge");
            assert!(worst <= dx, "{what}: a ridge point {worst} off the axis");
            assert_eq!(covered, 16, "{what}: the ridge does not span [−0.4, 0.4]");
        }
    }
}
