//! The daemon's bookkeeping through a changing particle set, on a linear flow
//! where every FTLE is exact: hyperbolic strain at rate s = 0.5 1/s,
//! x(t) = (ξ_x e^{st}, ξ_y e^{−st}), so λ⁻ = λ⁺ = s for every particle and
//! window. Frames every 0.1 s to t = 1; at t = 0.5 a block of particles
//! splits into four daughters each (at ±Δx/4, ids from
//! `lineage::daughter_id`, the mother's reference position extended to
//! first order, a quarter of her volume) and the particle order reverses.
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
    let (before, after, mothers) = particles();
    let frames = (0..=10u64)
        .map(|k| {
            let t = k as f64 * FRAME;
            let set = if k < SPLIT_AT { &before } else { &after };
            let recs: Vec<ParticleRecord> = set
                .iter()
                .map(|&(id, xi, volume)| {
                    let x = map(xi, t);
                    ParticleRecord {
                        pos: [x.x, x.y, 0.0],
                        ref_pos: [xi.x, xi.y, 0.0],
                        volume,
                        rho: 1.0,
                        id,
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
    let (frames, _) = frames();
    let mut book = FtleBookkeeper::<DVec2>::new(&opts, frames[0].0.h).expect("book");
    let mut out = Vec::new();
    for (h, recs) in &frames {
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
