//! Which particles the direct FTLE⁻ flags as ill-conditioned, and whether
//! the flag is right: the unsteady double gyre of `double_gyre_2d.toml` at
//! Δx = 0.0025 (h = 2Δx, 321,201 tracers on a lattice at t = 0), FTLE⁻ of
//! frame T = 2 s with eq. 18 (kernel at the present frame), where the issue
//! found 2.8% of the particles flagged, many far from any wall.
//!
//! Why: at T = 2 the tracers along the attracting ridge have been drawn into
//! filaments a few Δx apart across and h apart along, so their present
//! moment matrix M has one direction with almost no weight
//! (`cond_F(M) > 1e3`). There the renormalised estimate inverts a nearly
//! singular M and is worse than the fallback. The test measures that
//! against each tracer's exact RK4 tangent F (λ⁻T = ln σ_max(F⁻¹),
//! [`sph_core::flows::AnalyticFlow::tangent_rk4_step`]):
//! - the flagged share is the order (1–6%; measured 9,605 of
//!   321,201, 3.0%, 1,680 of them more than 0.05 from a wall);
//! - the interior flagged particles sit on the ridge (median exact λ⁻T
//!   1.79, above the interior's 90th percentile, 1.20);
//! - on the flagged particles, the fallback's error is smaller than the
//!   forced full estimate's (max_condition 1e8) in the median and the 90th
//!   percentile, all of them (0.009 / 0.30 against 0.15 / 1.38) and the
//!   interior ones (0.14 / 0.32 against 0.23 / 1.30): the flag marks where
//!   the full estimate really fails, and loosening it would make the field
//!   worse;
//! - on the valid particles the full estimate is close (median error
//!   1e-4 in λT, asserted below 0.05).
//!
//! A default threshold loosened to 1e8 fails the fallback-beats-forced
//! checks (the two evaluations coincide) and the share.

mod common;

use common::*;
use ftle::{FtleParams, Validity};
use glam::{DMat2, DVec2};
use rayon::prelude::*;
use sph_core::flows::AnalyticFlow;

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn flagged_particles_are_those_where_the_full_estimate_fails() {
    let flow = AnalyticFlow::DoubleGyre {
        a: 0.1,
        epsilon: 0.25,
        omega: std::f64::consts::PI / 5.0,
    };
    let dx = 0.0025;
    let t = 2.0;
    let x0 = lattice2(801, 401, dx, DVec2::ZERO, 0.0, 0);
    let n = x0.len();
    let steps = (t / ADVECT_DT).round() as usize;
    let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0; 3]];
    let state: Vec<(DVec2, f64)> = x0
        .par_iter()
        .map(|p| {
            let (mut x, mut f) = ([p.x, p.y, 0.0], eye);
            for k in 0..steps {
                (x, f) = flow.tangent_rk4_step(x, f, k as f64 * ADVECT_DT, ADVECT_DT, 2);
            }
            let m = DMat2::from_cols(DVec2::new(f[0][0], f[1][0]), DVec2::new(f[0][1], f[1][1]));
            (DVec2::new(x[0], x[1]), ln_sigma(m.inverse()))
        })
        .collect();
    let x: Vec<DVec2> = state.iter().map(|s| s.0).collect();
    let exact: Vec<f64> = state.iter().map(|s| s.1).collect();
    let vol = vec![dx * dx; n];
    let params = FtleParams::new(2.0 * dx);
    let out = evaluate::<DVec2>(params, &vol, &x, t, Some((&x0, 0.0)), None).backward;
    let forced = evaluate::<DVec2>(
        FtleParams {
            max_condition: 1e8,
            ..params
        },
        &vol,
        &x,
        t,
        Some((&x0, 0.0)),
        None,
    )
    .backward;
    let wall = |p: DVec2| p.x.min(2.0 - p.x).min(p.y).min(1.0 - p.y);
    let flagged: Vec<usize> = (0..n)
        .filter(|&i| out.validity[i] == Validity::IllConditioned)
        .collect();
    let inner: Vec<usize> = (0..n).filter(|&i| wall(x[i]) > 0.05).collect();
    let inner_flagged: Vec<usize> = flagged
        .iter()
        .copied()
        .filter(|&i| wall(x[i]) > 0.05)
        .collect();
    let share = flagged.len() as f64 / n as f64;
    let err = |f: &ftle::FtleField, idx: &[usize]| -> Vec<f64> {
        idx.iter()
            .map(|&i| (f.lambda_t[i] - exact[i]).abs())
            .collect()
    };
    let (fb, fo) = (err(&out, &flagged), err(&forced, &flagged));
    let valid: Vec<usize> = (0..n)
        .filter(|&i| out.validity[i] == Validity::Valid)
        .collect();
    let ve = err(&out, &valid);
    let ridge_q90 = quantile(inner.iter().map(|&i| exact[i]).collect(), 0.9);
    let flagged_med = quantile(inner_flagged.iter().map(|&i| exact[i]).collect(), 0.5);
    eprintln!(
        "flagged {} of {n} ({:.2}%), {} interior; exact λT: interior q90 {ridge_q90:.3}, interior flagged median {flagged_med:.3}; flagged error: fallback median {:.3} q90 {:.3}, forced median {:.3} q90 {:.3}; valid error median {:.4} q90 {:.4}",
        flagged.len(),
        100.0 * share,
        inner_flagged.len(),
        quantile(fb.clone(), 0.5),
        quantile(fb.clone(), 0.9),
        quantile(fo.clone(), 0.5),
        quantile(fo.clone(), 0.9),
        quantile(ve.clone(), 0.5),
        quantile(ve.clone(), 0.9),
    );
    assert!(
        (0.01..0.06).contains(&share),
        "flagged share {share} (the issue's 2.8%)"
    );
    assert!(
        inner_flagged.len() > 100,
        "interior flagged particles: {}",
        inner_flagged.len()
    );
    assert!(
        flagged_med > ridge_q90,
        "interior flagged particles lie on the ridge: median exact λT {flagged_med} against the interior's 90th percentile {ridge_q90}"
    );
    let (ib, io) = (err(&out, &inner_flagged), err(&forced, &inner_flagged));
    eprintln!(
        "interior flagged error: fallback median {:.3} q90 {:.3}, forced median {:.3} q90 {:.3}",
        quantile(ib.clone(), 0.5),
        quantile(ib.clone(), 0.9),
        quantile(io.clone(), 0.5),
        quantile(io.clone(), 0.9)
    );
    for (what, fallback, full) in [("flagged", &fb, &fo), ("interior flagged", &ib, &io)] {
        for q in [0.5, 0.9] {
            let (a, b) = (quantile(fallback.clone(), q), quantile(full.clone(), q));
            assert!(
                a < b,
                "quantile {q} of the {what} particles' error: fallback {a} must beat the forced full estimate {b}"
            );
        }
    }
    assert!(quantile(ve, 0.5) < 0.05, "valid particles' median error");
}
