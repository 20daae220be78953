//! `f32-*` benchmarks of `study`: what f32 positions would cost the
//! FTLE operator.
//!
//! The code offers no f32 path: the solver state, the wire payload and the
//! FTLE operator ([`ftle::FtleVector`] is implemented for `DVec2`/`DVec3`
//! only) are f64. The place where f32 could enter without rewriting the
//! arithmetic is storage and transport of positions and reference positions
//! (half the bytes). These sweeps round both to f32 before an otherwise
//! identical f64 evaluation and compare with f64, as λT grows.

use super::ftle_sweep::{lattice, timed_eval};
use super::{push, StudyPoint, StudyReport, DOUBLE_GYRE};
use ftle::{Configuration, FtleEvaluator, FtleInput, FtleParams, Validity};
use glam::DVec2;
use sph_solver::scene::Scene;
use std::path::Path;

fn to_f32(v: &[DVec2]) -> Vec<DVec2> {
    v.iter()
        .map(|p| DVec2::new(p.x as f32 as f64, p.y as f32 as f64))
        .collect()
}

/// The `f32-linear` and `f32-double-gyre` benchmarks.
pub(super) fn precision_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    // Exact linear oracle: hyperbolic strain u = (x, -y)·s over T = 1, so the
    // reference of present x is X = (x e^{-λT}, y e^{λT}) and λ = λT exactly.
    let dx = if quick { 0.04 } else { 0.02 };
    let lts: &[f64] = if quick {
        &[1.0, 30.0, 85.0, 90.0, 200.0, 700.0]
    } else {
        &[
            1.0, 10.0, 30.0, 60.0, 85.0, 90.0, 100.0, 200.0, 400.0, 700.0,
        ]
    };
    let x = lattice(dx, 0.2, 0.0);
    let vol = vec![dx * dx; x.len()];
    rep.notes.push(format!(
        "f32-linear: hyperbolic strain, present ±20% jittered lattice on [-1,1]^2 (Δx = {dx}, h = 2Δx, {} particles), reference X = (x e^-λT, y e^λT) over T = 1; error = max over particles of |λ - λ_exact| / λ_exact; 'f32' rounds x and X to f32 before the same f64 evaluation (f32 overflows past e^88.7 = 3.4e38: those particles are flagged non-finite, λ = 0, error 1); λT = {lts:?}",
        x.len()
    ));
    let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(2.0 * dx))?;
    let x32 = to_f32(&x);
    for &lt in lts {
        let x0: Vec<DVec2> = x
            .iter()
            .map(|p| DVec2::new(p.x * (-lt).exp(), p.y * lt.exp()))
            .collect();
        let x0_32 = to_f32(&x0);
        for (fam, xp, xr) in [("f64", &x, &x0), ("f32", &x32, &x0_32)] {
            let input = FtleInput {
                volume: &vol,
                present: Configuration::new(xp, 1.0),
                reference: Some(Configuration::new(xr, 0.0)),
                future: None,
            };
            let (out, wall) = timed_eval(&mut ev, &input, 3)?;
            let e = out
                .backward
                .lambda
                .iter()
                .map(|l| (l - lt).abs() / lt)
                .fold(0.0, f64::max);
            push(
                rep,
                StudyPoint::new("f32-linear", fam.into(), lt, x.len(), e, wall),
            );
        }
    }

    // Double gyre: backward FTLE with the t0 = 0 reference at growing windows
    // T = t; f32-rounded against f64 positions of the same trajectory.
    let scene = Scene::parse(DOUBLE_GYRE, Path::new("double_gyre_2d.toml"))?;
    let flow = scene
        .flow
        .ok_or_else(|| anyhow::anyhow!("double_gyre_2d.toml: no [flow] table"))?;
    let dt = scene.time.dt.unwrap_or(0.01);
    let gdx = if quick { 0.04 } else { 0.02 };
    let h = scene.resolution.h_over_dx * gdx;
    let windows: &[f64] = if quick {
        &[1.0, 5.0, 20.0]
    } else {
        &[1.0, 2.5, 5.0, 10.0, 20.0, 40.0]
    };
    let lo = DVec2::from_array([scene.domain.min[0], scene.domain.min[1]]);
    let hi = DVec2::from_array([scene.domain.max[0], scene.domain.max[1]]);
    let x0: Vec<DVec2> = sph_solver::geometry::lattice(lo, hi, gdx);
    let x0_32 = to_f32(&x0);
    let vol = vec![gdx * gdx; x0.len()];
    rep.notes.push(format!(
        "f32-double-gyre: the double gyre of double_gyre_2d.toml, {} tracers (Δx = {gdx}, h = {h}), RK4 Δt = {dt} in f64; backward FTLE at t = T with the t0 = 0 reference; error = max over particles valid in both of |λT_f32 - λT_f64| (no exact reference: f64 is the reference); T = {windows:?}",
        x0.len()
    ));
    let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(h))?;
    let mut x = x0.clone();
    let mut step = 0usize;
    for &tw in windows {
        while (step as f64) * dt < tw - 1e-9 {
            flow.advect_all(&mut x, step as f64 * dt, dt);
            step += 1;
        }
        let t = step as f64 * dt;
        let x32 = to_f32(&x);
        let mk = |xp, xr| FtleInput {
            volume: &vol,
            present: Configuration::new(xp, t),
            reference: Some(Configuration::new(xr, 0.0)),
            future: None,
        };
        let (o64, w64) = timed_eval(&mut ev, &mk(&x, &x0), 3)?;
        let (o32, w32) = timed_eval(&mut ev, &mk(&x32, &x0_32), 3)?;
        let (b64, b32) = (&o64.backward, &o32.backward);
        let e = (0..x.len())
            .filter(|&i| b64.validity[i] == Validity::Valid && b32.validity[i] == Validity::Valid)
            .map(|i| (b64.lambda_t[i] - b32.lambda_t[i]).abs())
            .fold(0.0, f64::max);
        let max_lt = b64.lambda_t.iter().copied().fold(0.0, f64::max);
        let np = x.len();
        push(
            rep,
            StudyPoint::new("f32-double-gyre", "f32 vs f64".into(), tw, np, e, w32),
        );
        rep.notes.push(format!(
            "f32-double-gyre T = {tw}: max λT (f64) = {max_lt:.2}, f64 evaluation {w64:.2e} s, f32-rounded {w32:.2e} s"
        ));
    }
    Ok(())
}
