//! SPHinXsys' own 2D dam break (`sphinxsys_dam_break_2d.toml`, the case of
//! `solver bench --sphinxsys`) at its Δx = 0.025 to t = 2.1: the surge front
//! of the symplectic and the dual time-stepping scheme against SPHinXsys'
//! fronts x = 2.29, 2.94, 3.76, 4.66 at t = 0.51, 1.02, 1.53, 2.05
//! (its run at the same Δx, recorded in the scene's comments).
mod common;
use glam::DVec2;
use sph_solver::scene::{Integrator, PairGeometry};

const SPHINXSYS_FRONT: [(f64, f64); 4] = [(0.51, 2.29), (1.02, 2.94), (1.53, 3.76), (2.05, 4.66)];

fn fronts(integrator: Integrator, pairs: PairGeometry) -> Vec<f64> {
    let mut scene = common::load("sphinxsys_dam_break_2d.toml");
    scene.time.integrator = integrator;
    scene.time.pair_geometry = pairs;
    scene.time.end = 2.1;
    let mut frames = Vec::new();
    common::run_with::<DVec2, _>(scene, |f| {
        frames.push((f.time, f.pos.iter().map(|p| p.x).fold(0.0, f64::max)));
    });
    SPHINXSYS_FRONT
        .iter()
        .map(|&(t, _)| sph_solver::bench::front_at(&frames, t))
        .collect()
}

/// Every front within 0.03 (1.2 Δx; the bound) of SPHinXsys', for the
/// symplectic scheme and dual time stepping with frozen and moving pairs. The
/// dual scheme shifts in every acoustic sub-step with its δt; shifting once
/// per advection step with the advection Δt put the front at 4.55 at
/// t = 2.05 (0.11 behind), which this test catches.
#[test]
fn dam_break_fronts_match_sphinxsys_symplectic_and_dual() {
    let mut bad = Vec::new();
    for (integrator, pairs) in [
        (Integrator::Symplectic, PairGeometry::Frozen),
        (Integrator::Dual, PairGeometry::Frozen),
        (Integrator::Dual, PairGeometry::Moving),
    ] {
        let got = fronts(integrator, pairs);
        for (&(t, x_ref), &x) in SPHINXSYS_FRONT.iter().zip(&got) {
            println!(
                "{integrator:?} {pairs:?}: t = {t}: front {x:.3} (SPHinXsys {x_ref}), {:+.3}",
                x - x_ref
            );
            if (x - x_ref).abs() >= 0.03 {
                bad.push((integrator, pairs, t, x, x_ref));
            }
        }
    }
    assert!(bad.is_empty(), "fronts off by ≥ 0.03: {bad:?}");
}
