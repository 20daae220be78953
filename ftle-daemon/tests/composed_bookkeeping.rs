//! The daemon's bookkeeping through a changing particle set, on a linear flow
//! where every FTLE is exact: hyperbolic strain at rate s = 0.5 1/s,
//! x(t) = (ξ_x e^{st}, ξ_y e^{−st}), so λ⁻ = λ⁺ = s for every particle and
//! window. Frames every 0.1 s to t = 1; at t = 0.5 a block of particles
//! splits into four daughters each (at ±Δx/4, ids from
//! `lineage::daughter_id`, the mother's reference position extended to
//! first order, a quarter of her volume) and the particle order reverses.
//!
//! The composed FTLE⁺ is also checked against the library's forward product
//! on a nonlinear flow, and through a reset of a stripe (eq. 19 recycling).
//!
//! Tolerance 1e-9 1/s: positions are exact to round-off (~1e-16 m over
//! offsets of Δx = 0.02 m, products of ten factors), so errors are ~1e-13.

use ftle_daemon::composed::BackwardMethod;
use ftle_daemon::daemon::{BookkeepingOptions, DaemonError, FtleBookkeeper};
use glam::DVec2;
use sph_core::frame::lineage;
use sph_wire::{ftle_flags, kind, FrameHeader, ParticleRecord};

const S: f64 = 0.5;
const DX: f64 = 0.02;
const FRAME: f64 = 0.1;
const SPLIT_AT: u64 = 5;

fn map(xi: DVec2, t: f64) -> DVec2 {
    DVec2::new(xi.x * (S * t).exp(), xi.y * (-S * t).exp())
}

fn unmap(x: DVec2, t: f64) -> DVec2 {
    DVec2::new(x.x * (-S * t).exp(), x.y * (S * t).exp())
}

/// (id, ξ, volume) of every particle, before and after the split.
fn particles() -> (Vec<(u64, DVec2, f64)>, Vec<(u64, DVec2, f64)>, usize) {
    let mut before = Vec::new();
    let n = 61;
    for j in 0..n {
        for i in 0..n {
            // A ±20% deterministic jitter, so no neighbourhood is a lattice.
            let h = ((i * 7919 + j * 104_729) % 1000) as f64 / 1000.0;
            let g = ((i * 15_485_863 + j * 32_452_843) % 1000) as f64 / 1000.0;
            let xi = DVec2::new(-0.6 + i as f64 * DX, -0.6 + j as f64 * DX)
                + DVec2::new(h - 0.5, g - 0.5) * (0.4 * DX);
            before.push(((j * n + i) as u64, xi, DX * DX));
        }
    }
    let ts = SPLIT_AT as f64 * FRAME;
    let mut after = Vec::new();
    let mut mothers = 0;
    for &(id, xi, v) in before.iter().rev() {
        let x = map(xi, ts);
        if x.x.abs() < 0.12 && x.y.abs() < 0.12 {
            mothers += 1;
            for (k, s) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]
                .into_iter()
                .enumerate()
            {
                let xd = x + DVec2::new(s.0, s.1) * (0.25 * DX);
                let did = lineage::daughter_id(id, k as u64).expect("id");
                after.push((did, unmap(xd, ts), v / 4.0));
            }
        } else {
            after.push((id, xi, v));
        }
    }
    (before, after, mothers)
}

fn frames() -> (Vec<(FrameHeader, Vec<ParticleRecord>)>, usize) {
    frames_with_reset(None)
}

/// Particles in the stripe of the reset (mapped x > 0.4 at the reset frame).
fn in_reset_stripe(xi: DVec2, t: f64) -> bool {
    map(xi, t).x > 0.4
}

/// The sequence of [`frames`]; with `Some(k)` the particles of the stripe
/// [`in_reset_stripe`] are recycled at frame k (`flags::REF_RESET`, their
/// reference reset to where they are): new material points from there on.
fn frames_with_reset(reset_at: Option<u64>) -> (Vec<(FrameHeader, Vec<ParticleRecord>)>, usize) {
    let (before, after, mothers) = particles();
    let frames = (0..=10u64)
        .map(|k| {
            let t = k as f64 * FRAME;
            let set = if k < SPLIT_AT { &before } else { &after };
            let recs: Vec<ParticleRecord> = set
                .iter()
                .map(|&(id, xi, volume)| {
                    let x = map(xi, t);
                    let (mut flags, mut r) = (0, xi);
                    if let Some(kr) = reset_at.filter(|&kr| k >= kr) {
                        let tr = kr as f64 * FRAME;
                        if in_reset_stripe(xi, tr) {
                            r = map(xi, tr);
                            if k == kr {
                                flags = sph_core::frame::flags::REF_RESET;
                            }
                        }
                    }
                    ParticleRecord {
                        pos: [x.x, x.y, 0.0],
                        ref_pos: [r.x, r.y, 0.0],
                        volume,
                        rho: 1.0,
                        id,
                        flags,
                        ..ParticleRecord::default()
                    }
                })
                .collect();
            let header = FrameHeader {
                index: k,
                time: t,
                h: 2.0 * DX,
                count: recs.len() as u64,
                dim: 2,
                kind: kind::PARTICLES,
                ..FrameHeader::default()
            };
            (header, recs)
        })
        .collect();
    (frames, mothers)
}

/// Per emitted message: (kind, frame index, ids, λ, flags).
type Emitted = Vec<(u32, u64, Vec<u64>, Vec<f64>, Vec<u32>)>;

fn run(opts: BookkeepingOptions) -> Emitted {
    run_frames(opts, &frames().0)
}

fn run_frames(opts: BookkeepingOptions, frames: &[(FrameHeader, Vec<ParticleRecord>)]) -> Emitted {
    let mut book = FtleBookkeeper::<DVec2>::new(&opts, frames[0].0.h).expect("book");
    let mut out = Vec::new();
    for (h, recs) in frames {
        book.on_frame(*h, recs, |m| -> Result<(), DaemonError> {
            out.push((
                m.kind,
                m.frame.header.index,
                m.frame.id.clone(),
                m.result.lambda.clone(),
                m.result.flags.clone(),
            ));
            Ok(())
        })
        .expect("evaluate");
    }
    out
}

/// (worst |λ − s| over valid values, valid values, of them daughters', unmatched).
fn check(out: &Emitted, want_kind: u32, from_frame: u64) -> (f64, usize, usize, usize) {
    let (mut worst, mut valid, mut daughters, mut unmatched) = (0.0f64, 0, 0, 0);
    for (k, idx, ids, l, fl) in out {
        if *k != want_kind || *idx < from_frame {
            continue;
        }
        for i in 0..l.len() {
            if fl[i] & ftle_flags::UNMATCHED != 0 {
                unmatched += 1;
            } else if fl[i] == 0 {
                worst = worst.max((l[i] - S).abs());
                valid += 1;
                daughters += usize::from(lineage::mother_of(ids[i]).is_some());
            }
        }
    }
    (worst, valid, daughters, unmatched)
}

#[test]
fn composed_ftle_minus_is_exact_through_a_split_cumulative_and_sliding() {
    let (_, mothers) = frames();
    assert!(mothers >= 20, "{mothers} mothers");
    for window in [None, Some(3)] {
        let opts = BookkeepingOptions {
            backward_method: BackwardMethod::Composed,
            backward_window: window,
            ..BookkeepingOptions::new(4)
        };
        let (worst, valid, daughters, unmatched) = check(&run(opts), kind::FTLE_BACKWARD, 1);
        println!("mothers {mothers}; window {window:?}: worst {worst:e}, {valid} valid ({daughters} daughters'), {unmatched} unmatched");
        assert!(worst < 1e-9, "window {window:?}: λ⁻ off by {worst}");
        // Every daughter value after the split is valid: 4 per mother, 6 frames.
        assert_eq!(daughters, 4 * mothers * 6, "daughter values");
        assert_eq!(unmatched, 0, "window {window:?}");
    }
}

/// FTLE⁺ of the frames before the split, whose partner frame is after it:
/// each mother's later position is her daughters' centre. Without it every
/// mother's λ⁺ would be unmatched (NaN) for frames 1–4.
#[test]
fn ftle_plus_of_a_mother_uses_her_daughters_centre() {
    let (_, mothers) = frames();
    let out = run(BookkeepingOptions::new(4));
    let (worst, valid, _, unmatched) = check(&out, kind::FTLE_FORWARD, 0);
    println!("FTLE+: worst {worst:e}, {valid} valid, {unmatched} unmatched");
    assert_eq!(unmatched, 0);
    assert!(worst < 1e-9, "λ⁺ off by {worst}");
    let across: usize = out
        .iter()
        .filter(|(k, idx, ..)| *k == kind::FTLE_FORWARD && *idx < SPLIT_AT)
        .count();
    assert_eq!(
        across, SPLIT_AT as usize,
        "frames 0–4 pair with frames after the split"
    );
    assert!(valid > mothers);
}

/// The direct evaluation with a sliding window cannot place a daughter in
/// the earlier frame: its values are unmatched, never wrong. (The composed
/// method above gives them.)
#[test]
fn direct_sliding_window_leaves_daughters_unmatched() {
    let (_, mothers) = frames();
    let opts = BookkeepingOptions {
        backward_window: Some(3),
        ..BookkeepingOptions::new(4)
    };
    let (worst, _, daughters, unmatched) = check(&run(opts), kind::FTLE_BACKWARD, 1);
    assert!(worst < 1e-9, "{worst}");
    assert_eq!(
        daughters,
        4 * mothers * 3,
        "daughters valid once the window is past the split"
    );
    assert_eq!(
        unmatched,
        4 * mothers * 3,
        "frames 5–7 reach back across the split"
    );
}

/// Composed FTLE⁺ through a split (frame 5) and a reset of a stripe
/// (frame 7), lag 4, against the exact λ⁺ = s and against the direct
/// evaluation's matching: the same values are unmatched (a stripe particle
/// of frames 3–6, whose partner four frames on lies after its reset),
/// every other value is exact, a mother's included (the mean of her
/// daughters' products across the split). Without the daughters' mean every
/// mother of frames 1–4 would be unmatched; without the reset rule the
/// stripe of frames 3–6 would be matched.
#[test]
fn composed_ftle_plus_is_exact_through_a_split_and_a_reset() {
    let (frames, mothers) = frames_with_reset(Some(7));
    let composed = run_frames(
        BookkeepingOptions {
            backward_method: BackwardMethod::Composed,
            ..BookkeepingOptions::new(4)
        },
        &frames,
    );
    let direct = run_frames(BookkeepingOptions::new(4), &frames);
    let (worst, valid, _, unmatched) = check(&composed, kind::FTLE_FORWARD, 0);
    let (dworst, dvalid, _, dunmatched) = check(&direct, kind::FTLE_FORWARD, 0);
    println!(
        "composed FTLE+: worst {worst:e}, {valid} valid, {unmatched} unmatched; direct: worst {dworst:e}, {dvalid} valid, {dunmatched} unmatched"
    );
    assert!(worst < 1e-9, "λ⁺ off by {worst}");
    let stripe = |k: u64| {
        frames[k as usize]
            .1
            .iter()
            .filter(|r| in_reset_stripe(DVec2::new(r.ref_pos[0], r.ref_pos[1]), 7.0 * FRAME))
            .count()
    };
    // The stripe is in frames 3–6 as the same particles (ids) each frame.
    let want: usize = (3..=6).map(stripe).sum();
    assert!(want >= 4 * 100, "{want} stripe values");
    assert_eq!(unmatched, want, "exactly the stripe of frames 3–6");
    // Same matching as the direct evaluation, value by value.
    let key = |out: &Emitted| {
        let mut v: Vec<(u64, u64, bool)> = out
            .iter()
            .filter(|m| m.0 == kind::FTLE_FORWARD)
            .flat_map(|(_, idx, ids, _, fl)| {
                ids.iter()
                    .zip(fl)
                    .map(move |(id, f)| (*idx, *id, f & ftle_flags::UNMATCHED != 0))
            })
            .collect();
        v.sort_unstable();
        v
    };
    assert_eq!(key(&composed), key(&direct));
    // Mothers of frames 1–4 are matched (frame 0's lag-4 partner is frame 4,
    // before the split).
    let mother_values: usize = composed
        .iter()
        .filter(|m| m.0 == kind::FTLE_FORWARD && (1..5).contains(&m.1))
        .map(|(_, _, ids, _, fl)| {
            ids.iter()
                .zip(fl)
                .filter(|(id, f)| {
                    **f == 0
                        && frames[5]
                            .1
                            .iter()
                            .any(|r| lineage::mother_of(r.id) == Some(**id))
                })
                .count()
        })
        .sum();
    assert_eq!(mother_values, 4 * mothers, "every mother of frames 1–4");
}

/// The daemon's composed FTLE⁺ equals the library's forward product on a
/// nonlinear flow (the unsteady double gyre on a coarse lattice, frames
/// every 0.5 s, lag 4): for every frame k and particle,
/// `λ⁺ = ln σ_max(F_{k+3} ⋯ F_k)/T` with `F_j` the `forward_factors` of
/// `IntervalGradients` over frames j → j+1 and `push_left`. The daemon
/// multiplies the same factors from the newest frame back, so they agree to
/// round-off (1e-12 1/s on λ ~ 0.1–1 over products of four factors).
#[test]
fn composed_ftle_plus_equals_the_library_product_on_a_nonlinear_flow() {
    use ftle::{forward_factors, ComposedGradients, FtleParams, IntervalGradients};
    use sph_core::flows::AnalyticFlow;
    let flow = AnalyticFlow::DoubleGyre {
        a: 0.1,
        epsilon: 0.25,
        omega: std::f64::consts::PI / 5.0,
    };
    let dx = 0.04;
    let mut x: Vec<DVec2> = (0..26 * 51)
        .map(|k| DVec2::new((k % 51) as f64 * dx, (k / 51) as f64 * dx))
        .collect();
    let n = x.len();
    let (lag, frame_dt, count) = (4usize, 0.5, 9usize);
    let mut pos = vec![x.clone()];
    for k in 0..count - 1 {
        for s in 0..50 {
            flow.advect_all(&mut x, k as f64 * frame_dt + s as f64 * 0.01, 0.01);
        }
        pos.push(x.clone());
    }
    let h = 2.0 * dx;
    let frames: Vec<(FrameHeader, Vec<ParticleRecord>)> = pos
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let recs = p
                .iter()
                .enumerate()
                .map(|(i, x)| ParticleRecord {
                    pos: [x.x, x.y, 0.0],
                    ref_pos: [pos[0][i].x, pos[0][i].y, 0.0],
                    volume: dx * dx,
                    rho: 1.0,
                    id: i as u64,
                    ..ParticleRecord::default()
                })
                .collect::<Vec<_>>();
            let header = FrameHeader {
                index: k as u64,
                time: k as f64 * frame_dt,
                h,
                count: n as u64,
                dim: 2,
                kind: kind::PARTICLES,
                ..FrameHeader::default()
            };
            (header, recs)
        })
        .collect();
    let out = run_frames(
        BookkeepingOptions {
            backward_method: BackwardMethod::Composed,
            ..BookkeepingOptions::new(lag)
        },
        &frames,
    );
    let params = FtleParams::new(h);
    let mut ig = IntervalGradients::<DVec2>::new(params).expect("params");
    let vol = vec![dx * dx; n];
    let factors: Vec<_> = (1..count)
        .map(|j| {
            let mut d = Vec::new();
            ig.evaluate(&vol, &pos[j - 1], &pos[j], &mut d)
                .expect("interval");
            forward_factors::<DVec2>(&d, params.max_condition)
        })
        .collect();
    let (mut worst, mut checked, mut stretched) = (0.0f64, 0, 0);
    for (kd, idx, ids, l, fl) in &out {
        if *kd != kind::FTLE_FORWARD {
            continue;
        }
        let k = *idx as usize;
        let mut f = ComposedGradients::<DVec2>::new(n);
        for fj in &factors[k..k + lag] {
            f.push_left(fj);
        }
        let t = lag as f64 * frame_dt;
        for (i, id) in ids.iter().enumerate() {
            assert_eq!(*id, i as u64);
            assert_eq!(fl[i] & ftle_flags::UNMATCHED, 0, "frame {k} particle {i}");
            let want = f.lambda_t(i) / t;
            worst = worst.max((l[i] - want).abs());
            checked += 1;
            stretched += usize::from(want > 0.3);
        }
    }
    println!("{checked} values, {stretched} with λ⁺ > 0.3, worst |daemon − library| {worst:e}");
    assert_eq!(checked, (count - lag) * n);
    assert!(stretched > 100, "a nonlinear, stretching flow");
    assert!(worst < 1e-12, "daemon vs library: {worst}");
}
