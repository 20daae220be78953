//! LCS ridges (`ftle::ridges`) of double-gyre FTLE fields (issue 17).

mod common;

use common::*;
use ftle::ridges::{extract, RidgeParams};
use ftle::FtleParams;
use glam::DVec2;
use sph_core::flows::AnalyticFlow;

fn gyre(epsilon: f64) -> AnalyticFlow {
    AnalyticFlow::DoubleGyre {
        a: 0.1,
        epsilon,
        omega: std::f64::consts::PI / 5.0,
    }
}

/// The repelling LCS of the steady double gyre (ε = 0, A = 0.1) is the
/// separatrix x = 1 between the gyres. FTLE⁺ of frame 0 over T = 10 s
/// (direct evaluation, Δx = 0.01, h = 2Δx; tracers advected by RK4 at
/// dt = 0.01): every ridge point within 0.1 of x = 1 with y in [0.1, 0.9]
/// lies within Δx of it (the bound), and they cover that span (a
/// point in each of its 16 bins of 0.05). Both with the separatrix on a
/// particle column and halfway between two columns; measured worst
/// distances 4e-16 and 0.31 Δx. Before the crest allowance was one spacing
/// (with one point per crossing), the between-columns case gave no ridge
/// point near x = 1 at all: the crest, sharper than the spacing, is seen
/// 0.7–0.8 Δx from each of the two particles beside it.
#[test]
fn steady_double_gyre_repelling_ridge_is_the_separatrix() {
    let dx = 0.01;
    let t = 10.0;
    for (offset, nx, ny) in [(0.0, 201, 101), (0.5, 200, 100)] {
        let x0 = lattice2(nx, ny, dx, DVec2::splat(offset * dx), 0.0, 0);
        let vol = vec![dx * dx; x0.len()];
        let mut x = x0.clone();
        advect(&gyre(0.0), &mut x, 0.0, t);
        let out = evaluate::<DVec2>(
            FtleParams::new(2.0 * dx),
            &vol,
            &x0,
            0.0,
            None,
            Some((&x, t)),
        );
        let ridges = extract(
            &x0,
            &out.forward.lambda_t,
            &vol,
            &RidgeParams::new(2.0 * dx),
        )
        .expect("ridges");
        let near: Vec<DVec2> = ridges
            .iter()
            .flat_map(|r| r.points.iter().copied())
            .filter(|p| (0.1..=0.9).contains(&p.y) && (p.x - 1.0).abs() < 0.1)
            .collect();
        let worst = near
            .iter()
            .map(|p| (p.x - 1.0).abs())
            .fold(0.0f64, f64::max);
        let mut bins = [false; 16];
        for p in &near {
            bins[(((p.y - 0.1) / 0.05) as usize).min(15)] = true;
        }
        let covered = bins.iter().filter(|b| **b).count();
        println!(
            "separatrix {offset} Δx off a column: {} ridge points near x = 1, worst |x − 1| = {:.2} Δx, {covered} of 16 bins",
            near.len(),
            worst / dx
        );
        assert!(worst <= dx, "a ridge point {worst} from x = 1");
        assert_eq!(covered, 16, "the ridge does not span y in [0.1, 0.9]");
    }
}
