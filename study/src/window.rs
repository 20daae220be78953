//! `ftle-window` benchmark of `study`: the paper's direct evaluation of the
//! deformation gradient (eqs. 16–18) against the composed product of
//! frame-to-frame gradients (`ftle::compose`), over the FTLE window T, on
//! the unsteady double gyre of `double_gyre_2d.toml`.
//!
//! Both methods run through [`FtleBookkeeper`], the type the live daemon and
//! `replay ftle` drive, with a sliding FTLE⁻ window and an FTLE⁺ lag of
//! W = T / (frame interval) frames: what `launch --ftle-method direct|composed`
//! computes per frame. The frames are RK4 tracers of the analytic flow (the
//! scene's Δt), on the scene's lattice.
//!
//! Reference: each tracer's own flow-map gradient F = ∂x(T)/∂X, integrated
//! with it through the same RK4 steps as the tangent system
//! ([`sph_core::flows::AnalyticFlow::tangent_rk4_step`]): λ⁻ of frame W is
//! ln σ_max(F⁻¹)/T, λ⁺ of frame 0 is ln σ_max(F)/T, at every particle (the
//! fine reference of `ftle/tests/composed.rs`).
//!
//! Error: over the reference's top 10% of the particles more than 0.05 from
//! a wall at t = 0 (the ridges), the mean |λ − λ_ref| over the mean λ_ref
//! (a value the bookkeeper does not give counts as |λ_ref|). Cost: the
//! bookkeeper's evaluation wall time per frame with the whole window held,
//! both directions, the mean of three such frames.

use super::{push, StudyPoint, StudyReport, DOUBLE_GYRE};
use anyhow::Context;
use ftle_daemon::composed::BackwardMethod;
use ftle_daemon::daemon::{BookkeepingOptions, FtleBookkeeper, FtleMessage};
use glam::{DMat2, DVec2};
use rayon::prelude::*;
use sph_solver::scene::Scene;
use sph_wire::{kind, FrameHeader, ParticleRecord};
use std::path::Path;

/// Frames in a window of `window` seconds at one frame every `interval`.
fn frames_of(window: f64, interval: f64) -> usize {
    (window / interval).round() as usize
}

/// `ln σ_max` of a 2×2 matrix.
fn ln_sigma(f: DMat2) -> f64 {
    let c = f.transpose() * f;
    let (tr, det) = (c.x_axis.x + c.y_axis.y, c.determinant());
    let lmax = 0.5 * (tr + (tr * tr - 4.0 * det).max(0.0).sqrt());
    0.5 * lmax.max(f64::MIN_POSITIVE).ln()
}

/// Indices of the largest `share` of `v` among `among`.
fn top(v: &[f64], among: &[usize], share: f64) -> Vec<usize> {
    let mut idx = among.to_vec();
    idx.sort_by(|&a, &b| v[b].total_cmp(&v[a]));
    idx.truncate(((among.len() as f64 * share).ceil() as usize).max(1));
    idx
}

/// The ridge metrics of `field` against `exact` over `among`: (relative
/// ridge error, ridge height ratio, top-10% overlap) — see the module doc.
fn ridge_error(field: &[f64], exact: &[f64], among: &[usize]) -> (f64, f64, f64) {
    let ridge = top(exact, among, 0.10);
    let mean_ref = ridge.iter().map(|&i| exact[i]).sum::<f64>() / ridge.len() as f64;
    let err = ridge
        .iter()
        .map(|&i| {
            let l = field[i];
            if l.is_finite() {
                (l - exact[i]).abs()
            } else {
                exact[i].abs()
            }
        })
        .sum::<f64>()
        / ridge.len() as f64;
    let finite: Vec<usize> = among
        .iter()
        .copied()
        .filter(|&i| field[i].is_finite())
        .collect();
    let mean = |v: &[f64], idx: &[usize]| idx.iter().map(|&i| v[i]).sum::<f64>() / idx.len() as f64;
    let ratio = mean(field, &top(field, &finite, 0.01)) / mean(exact, &top(exact, among, 0.01));
    let mine: std::collections::HashSet<usize> = top(field, &finite, 0.10).into_iter().collect();
    let overlap = ridge.iter().filter(|i| mine.contains(i)).count() as f64 / ridge.len() as f64;
    (err / mean_ref.max(f64::MIN_POSITIVE), ratio, overlap)
}

/// One window's outcome for one method.
struct Outcome {
    /// λ⁻ of frame W, λ⁺ of frame 0, per particle (id order).
    minus: Vec<f64>,
    plus: Vec<f64>,
    /// Mean evaluation wall time per full-window frame (s).
    per_frame: f64,
}

/// Feed `frames` (frame k at time k·interval) to a bookkeeper with window
/// and lag `w` frames; keep FTLE⁻ of frame `w` and FTLE⁺ of frame 0.
fn run_method(
    method: BackwardMethod,
    frames: &[Vec<DVec2>],
    w: usize,
    interval: f64,
    (h, dx, vol): (f64, f64, f64),
) -> anyhow::Result<Outcome> {
    let opts = BookkeepingOptions {
        backward_window: Some(w),
        backward_method: method,
        ..BookkeepingOptions::new(w)
    };
    let mut book = FtleBookkeeper::<DVec2>::new(&opts, h)?;
    let n = frames[0].len();
    let (mut minus, mut plus) = (vec![f64::NAN; n], vec![f64::NAN; n]);
    let mut costs = Vec::new();
    for (k, x) in frames.iter().enumerate() {
        let records: Vec<ParticleRecord> = x
            .iter()
            .enumerate()
            .map(|(i, p)| ParticleRecord {
                pos: p.extend(0.0).to_array(),
                ref_pos: frames[0][i].extend(0.0).to_array(),
                volume: vol,
                rho: 1.0,
                id: i as u64,
                ..ParticleRecord::default()
            })
            .collect();
        let header = FrameHeader {
            index: k as u64,
            time: k as f64 * interval,
            h,
            dx,
            count: n as u64,
            dim: 2,
            kind: kind::PARTICLES,
            ..FrameHeader::default()
        };
        let before = book.counts().eval_s;
        book.on_frame::<anyhow::Error>(header, &records, |m: FtleMessage<'_, DVec2>| {
            let keep = match (m.kind, m.frame.header.index) {
                (kind::FTLE_BACKWARD, i) if i as usize == w => Some(&mut minus),
                (kind::FTLE_FORWARD, 0) => Some(&mut plus),
                _ => None,
            };
            if let Some(out) = keep {
                for (j, &l) in m.result.lambda.iter().enumerate() {
                    out[m.frame.id[j] as usize] = l;
                }
            }
            Ok(())
        })?;
        if k >= w {
            costs.push(book.counts().eval_s - before);
        }
    }
    let per_frame = costs.iter().sum::<f64>() / costs.len().max(1) as f64;
    Ok(Outcome {
        minus,
        plus,
        per_frame,
    })
}

/// The `ftle-window` benchmark.
pub(super) fn window_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    let scene = Scene::parse(DOUBLE_GYRE, Path::new("double_gyre_2d.toml"))?;
    let flow = scene.flow.context("double_gyre_2d.toml: no [flow] table")?;
    let dt = scene.time.dt.unwrap_or(0.01);
    let interval = scene.time.output_interval;
    let dx = if quick { 0.02 } else { scene.resolution.dx };
    let h = scene.resolution.h_over_dx * dx;
    let windows: &[f64] = if quick {
        &[2.5, 5.0, 10.0]
    } else {
        &[2.5, 5.0, 10.0, 15.0]
    };
    let lo = DVec2::from_array([scene.domain.min[0], scene.domain.min[1]]);
    let hi = DVec2::from_array([scene.domain.max[0], scene.domain.max[1]]);
    let x0: Vec<DVec2> = sph_solver::geometry::lattice(lo, hi, dx);
    let n = x0.len();
    let inner: Vec<usize> = (0..n)
        .filter(|&i| {
            let p = x0[i];
            p.x > lo.x + 0.05 && p.x < hi.x - 0.05 && p.y > lo.y + 0.05 && p.y < hi.y - 0.05
        })
        .collect();
    // Three frames past the longest window, for the per-frame cost.
    const EXTRA: usize = 2;
    let last = frames_of(windows[windows.len() - 1], interval) + EXTRA;
    let steps = (interval / dt).round() as usize;
    // Tracers with their tangents; the frames' positions and each window's
    // F(0 → T).
    let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut state: Vec<([f64; 3], [[f64; 3]; 3])> =
        x0.iter().map(|p| (p.extend(0.0).to_array(), eye)).collect();
    let mut frames = vec![x0.clone()];
    let mut tangents: Vec<Vec<DMat2>> = Vec::new();
    for k in 1..=last {
        let t = (k - 1) as f64 * interval;
        state.par_iter_mut().for_each(|(x, f)| {
            for s in 0..steps {
                (*x, *f) = flow.tangent_rk4_step(*x, *f, t + s as f64 * dt, dt, 2);
            }
        });
        frames.push(state.iter().map(|(x, _)| DVec2::new(x[0], x[1])).collect());
        if windows.iter().any(|&w| frames_of(w, interval) == k) {
            tangents.push(
                state
                    .iter()
                    .map(|(_, f)| {
                        DMat2::from_cols(DVec2::new(f[0][0], f[1][0]), DVec2::new(f[0][1], f[1][1]))
                    })
                    .collect(),
            );
        }
    }
    rep.notes.push(format!(
        "ftle-window: direct (eqs. 16-18) against composed F (products of frame-to-frame gradients), both through the daemon's FtleBookkeeper with a sliding FTLE- window and an FTLE+ lag of T/{interval} s frames; the double gyre of double_gyre_2d.toml, {n} RK4 tracers (Δx = {dx}, h = {h}, Δt = {dt}), frames every {interval} s; reference: each tracer's exact RK4 tangent F(0 -> T) (λ- of frame T = ln σmax(F^-1)/T, λ+ of frame 0 = ln σmax(F)/T); error = mean |λ - λ_ref| / mean λ_ref over the reference's top 10% of the particles > 0.05 from a wall (the ridges); wall = the bookkeeper's evaluation time per frame with the whole window held (both directions); T = {windows:?} s"
    ));
    let vol = dx * dx;
    for (&tw, exact_f) in windows.iter().zip(&tangents) {
        let w = frames_of(tw, interval);
        let exact_minus: Vec<f64> = exact_f.iter().map(|f| ln_sigma(f.inverse()) / tw).collect();
        let exact_plus: Vec<f64> = exact_f.iter().map(|f| ln_sigma(*f) / tw).collect();
        let fr = &frames[..=w + EXTRA];
        let mut line = format!("ftle-window T = {tw} s:");
        for method in [BackwardMethod::Direct, BackwardMethod::Composed] {
            let o = run_method(method, fr, w, interval, (h, dx, vol))?;
            for (dir, field, exact) in [
                ("FTLE-", &o.minus, &exact_minus),
                ("FTLE+", &o.plus, &exact_plus),
            ] {
                let (e, ratio, overlap) = ridge_error(field, exact, &inner);
                let family = format!("{} {dir}", method.name());
                push(
                    rep,
                    StudyPoint::new("ftle-window", family.clone(), tw, n, e, o.per_frame),
                );
                line.push_str(&format!(
                    " {family} ridge height ratio {ratio:.3}, top-10% overlap {overlap:.2};"
                ));
            }
            line.push_str(&format!(
                " {} {:.2e} s per frame;",
                method.name(),
                o.per_frame
            ));
        }
        rep.notes.push(line);
    }
    Ok(())
}
