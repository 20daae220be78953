//! The attracting LCS of the unsteady double gyre as a ridge curve that
//! converges as Δx halves (issue 17).

mod common;

use common::*;
use ftle::ridges::{extract, Polyline, RidgeParams};
use ftle::{ComposedGradients, FtleParams, IntervalGradients};
use glam::DVec2;
use sph_core::flows::AnalyticFlow;

fn length(l: &Polyline) -> f64 {
    l.points.windows(2).map(|w| (w[1] - w[0]).length()).sum()
}

/// Mean distance from the points of `a` to the nearest point of `b`.
fn mean_distance(a: &[DVec2], b: &[DVec2]) -> f64 {
    a.iter()
        .map(|p| {
            b.iter()
                .map(|q| (*p - *q).length())
                .fold(f64::INFINITY, f64::min)
        })
        .sum::<f64>()
        / a.len() as f64
}

/// Composed FTLE⁻ of frame T = 5 s of the unsteady double gyre (A = 0.1,
/// ε = 0.25, ω = π/5: `double_gyre_2d.toml`'s flow) on particles that lie
/// on a lattice at T, as a δ-SPH run with shifting keeps its particles; the
/// tracers are followed back to t = 0 by RK4 (dt = 0.01), frames every
/// 0.5 s, h = 2Δx. The longest ridge of each field at Δx = 0.02, 0.01 and
/// 0.005 is the attracting LCS, one connected polyline.
///
/// Asserted: its length changes by less than 2% from one spacing to the
/// next (measured 0.892, 0.902, 0.894: +1.1%, −0.9%), and the curves close
/// in on each other: the mean distance from the coarser curve to the finer
/// one is below the coarser spacing (the ridge criteria's Δx) and falls by
/// more than half at each halving (measured 0.0092 = 0.46 Δx, then 0.0016 =
/// 0.16 Δx). The other ridges, the LCS's folds, lengthen as Δx falls (all
/// ridges together 0.89, 1.90, 3.27): they are resolved, not converged.
///
/// On the tracers advected forward from a lattice (no shifting), the same
/// fields do not converge: by T the tracers are drawn into filaments with
/// gaps of several Δx, and the longest pieces at 0.01 and 0.005 are
/// different parts of the LCS (mean distance 1.2 at T = 10; README).
#[test]
fn double_gyre_attracting_ridge_converges_as_dx_halves() {
    let flow = AnalyticFlow::DoubleGyre {
        a: 0.1,
        epsilon: 0.25,
        omega: std::f64::consts::PI / 5.0,
    };
    let (t_end, frame) = (5.0, 0.5);
    let steps = (frame / ADVECT_DT).round() as usize;
    let mut rows: Vec<(f64, f64, Vec<DVec2>)> = Vec::new();
    for k in [1usize, 2, 4] {
        let dx = 0.02 / k as f64;
        let lattice = lattice2(100 * k + 1, 50 * k + 1, dx, DVec2::ZERO, 0.0, 0);
        let n = lattice.len();
        let vol = vec![dx * dx; n];
        let params = FtleParams::new(2.0 * dx);
        let mut ig = IntervalGradients::<DVec2>::new(params).expect("params");
        let mut comp = ComposedGradients::<DVec2>::new(n);
        let (mut x, mut d, mut t) = (lattice.clone(), Vec::new(), t_end);
        while t > 1e-9 {
            // The same particles one frame earlier; ∂x_earlier/∂x_later
            // multiplies the product from the left (∂x(0)/∂x(T) grows at its
            // far end).
            let mut earlier = x.clone();
            for s in 0..steps {
                flow.advect_all(&mut earlier, t - s as f64 * ADVECT_DT, -ADVECT_DT);
            }
            ig.evaluate(&vol, &earlier, &x, &mut d).expect("interval");
            comp.push_left(&d);
            x = earlier;
            t -= frame;
        }
        let lam: Vec<f64> = (0..n).map(|i| comp.lambda_t(i)).collect();
        let lines = extract(&lattice, &lam, &vol, &RidgeParams::new(2.0 * dx)).expect("ridges");
        let longest = lines
            .iter()
            .max_by(|a, b| length(a).total_cmp(&length(b)))
            .expect("a ridge");
        let total: f64 = lines.iter().map(length).sum();
        println!(
            "dx = {dx}: {} ridges, the longest {:.4} ({} points), all {total:.3}",
            lines.len(),
            length(longest),
            longest.points.len()
        );
        rows.push((dx, length(longest), longest.points.clone()));
    }
    let mut last_gap = f64::INFINITY;
    for w in rows.windows(2) {
        let ((dxc, lc, pc), (dxf, lf, pf)) = (&w[0], &w[1]);
        let change = (lf - lc).abs() / lf;
        let gap = mean_distance(pc, pf);
        println!(
            "{dxc} -> {dxf}: length change {:.2}%, coarse-to-fine mean distance {gap:.4} ({:.2} Δx)",
            100.0 * change,
            gap / dxc
        );
        assert!(change < 0.02, "the ridge length changes by {change}");
        assert!(gap < *dxc, "the ridges are {gap} apart");
        assert!(
            gap < 0.5 * last_gap,
            "the ridges do not close in: {last_gap} then {gap}"
        );
        last_gap = gap;
    }
}
