//! LCS ridge surfaces in 3D (`ftle::ridges::extract_surface`) against a field
//! whose ridge surface is known exactly: a Gaussian ridge on the sphere of
//! radius R = 0.3, σ = exp(−((|x| − R)/w)²) with w = 0.1, on a ±20% jittered
//! lattice of spacing Δx = 0.025 filling [−0.5, 0.5]³ (h = 2Δx).
//!
//! A ridge point is the maximum of its particle's quadratic model across
//! the ridge (tolerances at each test).

mod common;

use common::Rng;
use ftle::ridges::{extract_surface, RidgeParams};
use glam::DVec3;

const DX: f64 = 0.025;
const R: f64 = 0.3;

fn lattice() -> Vec<DVec3> {
    let mut rng = Rng(11);
    let n = 41;
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = DVec3::new(i as f64, j as f64, k as f64) * DX - DVec3::splat(0.5);
                v.push(p + DVec3::new(rng.sym(), rng.sym(), rng.sym()) * (0.2 * DX));
            }
        }
    }
    v
}

fn field(pos: &[DVec3], sign: f64) -> Vec<f64> {
    pos.iter()
        .map(|p| sign * (-((p.length() - R) / 0.1).powi(2)).exp())
        .collect()
}

/// The surface points of one extraction: worst |distance| to the sphere,
/// median signed distance, worst normal angle (degrees), worst |‖n‖ − 1|,
/// and how many of 200 directions (Fibonacci lattice) have no point within
/// 2Δx of the sphere's point.
fn measure(smoothing: usize) -> (f64, f64, f64, f64, usize) {
    let pos = lattice();
    let vol = vec![DX * DX * DX; pos.len()];
    let params = RidgeParams {
        smoothing,
        ..RidgeParams::new(2.0 * DX)
    };
    let pts = extract_surface(&pos, &field(&pos, 1.0), &vol, &params).expect("ridge surface");
    assert!(!pts.is_empty(), "no ridge surface");
    let mut ds: Vec<f64> = pts.iter().map(|q| q.p.length() - R).collect();
    ds.sort_by(f64::total_cmp);
    let worst = ds[0].abs().max(ds[ds.len() - 1].abs());
    let median = ds[ds.len() / 2];
    let angle = pts
        .iter()
        .map(|q| {
            q.normal
                .dot(q.p.normalize())
                .abs()
                .min(1.0)
                .acos()
                .to_degrees()
        })
        .fold(0.0f64, f64::max);
    let unit = pts
        .iter()
        .map(|q| (q.normal.length() - 1.0).abs())
        .fold(0.0f64, f64::max);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let missed = (0..200)
        .filter(|&k| {
            let z = 1.0 - (k as f64 + 0.5) / 100.0;
            let r = (1.0 - z * z).sqrt();
            let a = golden * k as f64;
            let d = DVec3::new(r * a.cos(), r * a.sin(), z);
            !pts.iter().any(|q| (q.p - d * R).length() < 2.0 * DX)
        })
        .count();
    println!(
        "smoothing {smoothing}: {} surface points, worst distance {:.3} Δx, median {:+.3} Δx, worst normal {angle:.2}°, {missed} of 200 directions missed",
        pts.len(),
        worst / DX,
        median / DX
    );
    (worst, median, angle, unit, missed)
}

/// Bounds: every point within Δx/2 of the sphere (closer than the particle
/// lattice resolves: picking particles above a threshold would be Δx/2 and
/// more), normals within 5° of the radius and of unit length, and the
/// points cover the sphere (one sheet, not patches).
///
/// The points lie a little inside the sphere, and that is the kernel's, not
/// the ridge test's: a pass of kernel smoothing adds (σ²/2)∇²f, whose
/// (2/r)f' term moves the crest of a spherical ridge of radius R inwards by
/// σ²/R, with σ² = (4/15)h² the per-axis second moment of the Wendland C2
/// kernel (support 2h) in 3D: −0.089 Δx here. The test measures it as the
/// shift of the median between no smoothing and one pass and asserts it
/// within 20%. Measured: medians −0.101 and −0.194 Δx (shift −0.093),
/// worst 0.36 and 0.41 Δx, normals within 0.62°.
#[test]
fn a_spherical_gaussian_ridge_comes_out_on_the_sphere_with_radial_normals() {
    let runs = [measure(0), measure(1)];
    for &(worst, _, angle, unit, missed) in &runs {
        assert!(worst <= 0.5 * DX, "a point {worst} off the sphere");
        assert!(angle <= 5.0, "a normal {angle}° off the radius");
        assert!(unit < 1e-12, "normals not unit: {unit}");
        assert_eq!(missed, 0, "the surface does not cover the sphere");
    }
    let h = 2.0 * DX;
    let predicted = -(4.0 / 15.0) * h * h / R;
    let shift = runs[1].1 - runs[0].1;
    println!(
        "median shift of one smoothing pass {:+.3} Δx, predicted −σ²/R = {:+.3} Δx",
        shift / DX,
        predicted / DX
    );
    assert!(
        (shift / predicted - 1.0).abs() < 0.2,
        "smoothing moved the crest by {shift}, predicted {predicted}"
    );
}

/// The same sphere as a valley (the field negated) is no ridge: no point
/// within 2Δx of the sphere (the ridge test needs the curvature across to
/// be negative). The threshold keeps the highest values, here those far
/// from the sphere, where the field is flat at 0 up to exp(−(0.2/0.1)²) and
/// without a crest.
#[test]
fn a_spherical_valley_is_not_a_ridge_surface() {
    let pos = lattice();
    let vol = vec![DX * DX * DX; pos.len()];
    let params = RidgeParams {
        quantile: 0.0,
        ..RidgeParams::new(2.0 * DX)
    };
    let pts = extract_surface(&pos, &field(&pos, -1.0), &vol, &params).expect("ridge surface");
    let near = pts
        .iter()
        .filter(|q| (q.p.length() - R).abs() < 2.0 * DX)
        .count();
    assert_eq!(near, 0, "{near} ridge points on the valley floor");
}
