//! LCS ridges as curves (`ftle::ridges`) against fields whose ridges are
//! known exactly.
//!
//! Tolerances: a ridge point is the maximum of the particle's quadratic model
//! of the field across the ridge, |s| ≤ Δx/2 from the particle. On a ±20%
//! jittered lattice (Δx = 0.01, Gaussian ridge of width 0.05) the measured
//! distance to the true crest is at most 1.6e-3 (0.16 Δx) more than 2h from
//! the domain's edges and 5.7e-3 at an edge, where the kernel support is one
//! sided. Bounds: Δx/4 inside, Δx at the edges: finer than picking particles
//! above a threshold (Δx/2 and more), which is what a ridge curve replaces.

mod common;

use common::lattice2;
use ftle::ridges::{extract, Polyline, RidgeParams};
use glam::DVec2;

const DX: f64 = 0.01;

fn crest(x: f64) -> f64 {
    0.5 + 0.1 * (2.0 * std::f64::consts::PI * x).sin()
}

/// Distance from `p` to the curve y = crest(x), by a fine search.
fn distance_to_crest(p: DVec2) -> f64 {
    (0..=2000)
        .map(|k| {
            let x = p.x - 0.05 + k as f64 * 0.1 / 2000.0;
            (DVec2::new(x, crest(x)) - p).length()
        })
        .fold(f64::INFINITY, f64::min)
}

fn field(pos: &[DVec2], w: f64) -> Vec<f64> {
    pos.iter()
        .map(|p| (-((p.y - crest(p.x)) / w).powi(2)).exp())
        .collect()
}

#[test]
fn a_curved_gaussian_ridge_comes_out_as_one_curve_on_the_crest() {
    let pos = lattice2(101, 101, DX, DVec2::ZERO, 0.2, 3);
    let value = field(&pos, 0.05);
    let vol = vec![DX * DX; pos.len()];
    let ridges = extract(&pos, &value, &vol, &RidgeParams::new(2.0 * DX)).expect("ridges");
    let total: usize = ridges.iter().map(|r| r.points.len()).sum();
    let longest: &Polyline = ridges
        .iter()
        .max_by_key(|r| r.points.len())
        .expect("a ridge");
    let all: Vec<(f64, f64)> = ridges
        .iter()
        .flat_map(|r| r.points.iter())
        .map(|&p| (p.x, distance_to_crest(p)))
        .collect();
    let worst = all.iter().map(|a| a.1).fold(0.0f64, f64::max);
    let inner = all
        .iter()
        .filter(|(x, _)| *x > 4.0 * DX && *x < 1.0 - 4.0 * DX)
        .map(|a| a.1)
        .fold(0.0f64, f64::max);
    let (x0, x1) = longest
        .points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.x), b.max(p.x))
        });
    println!(
        "{} polylines, {total} points, longest {} points over x = {x0:.3}..{x1:.3}, worst distance {worst:.2e}, away from the edges {inner:.2e}",
        ridges.len(),
        longest.points.len()
    );
    assert!(inner < 0.25 * DX, "a ridge point {inner} off the crest");
    assert!(worst < DX, "a ridge point {worst} off the crest at an edge");
    // One curve spans the domain (the two ends lose their support).
    assert!(x0 < 0.06 && x1 > 0.94, "longest spans {x0}..{x1}");
    // Consecutive points are neighbours along the curve, never a jump.
    for w in longest.points.windows(2) {
        assert!((w[1] - w[0]).length() <= 4.0 * DX, "{:?}", w);
    }
    assert!(longest.points.len() as f64 >= 0.8 * total as f64);
}

/// A linear field and a bowl have no ridge: nothing comes out.
#[test]
fn fields_without_a_ridge_give_no_curve() {
    let pos = lattice2(61, 61, DX, DVec2::ZERO, 0.2, 5);
    let vol = vec![DX * DX; pos.len()];
    let p = RidgeParams::new(2.0 * DX);
    let linear: Vec<f64> = pos.iter().map(|q| 2.0 * q.x + q.y).collect();
    assert!(extract(&pos, &linear, &vol, &p).unwrap().is_empty());
    let bowl: Vec<f64> = pos
        .iter()
        .map(|q| (*q - DVec2::splat(0.3)).length_squared())
        .collect();
    assert!(extract(&pos, &bowl, &vol, &p).unwrap().is_empty());
    let e = extract(&pos, &linear, &vol[..3], &p).unwrap_err();
    assert!(e.to_string().contains("volumes"), "{e}");
}

/// A valley is no ridge: with every particle a candidate (quantile 0), no
/// ridge point lies near the valley's floor, where σ is a minimum across it
/// (μ > 0). Without the sign test the floor comes out (checked: 41 points
/// within 0.02 of it).
#[test]
fn a_valley_is_not_a_ridge() {
    let pos = lattice2(101, 101, DX, DVec2::ZERO, 0.2, 9);
    let value: Vec<f64> = field(&pos, 0.05).iter().map(|v| -v).collect();
    let vol = vec![DX * DX; pos.len()];
    let p = RidgeParams {
        quantile: 0.0,
        ..RidgeParams::new(2.0 * DX)
    };
    let ridges = extract(&pos, &value, &vol, &p).expect("ridges");
    let near = ridges
        .iter()
        .flat_map(|r| r.points.iter())
        .filter(|&&q| distance_to_crest(q) < 0.02)
        .count();
    assert_eq!(near, 0, "{near} ridge points on the valley floor");
}
