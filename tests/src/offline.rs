//! The FTLE library's offline evaluation of recorded frames, to compare with
//! what the daemon published live.

use crate::recording::Recording;
use ftle::{Configuration, FtleEvaluator, FtleInput, FtleParams, FtleVector};
use glam::{DVec2, DVec3};
use sph_core::Vector;
use sph_wire::{FtleRecord, ParticleRecord};
use std::collections::HashMap;

fn pos<V: Vector>(r: &[ParticleRecord]) -> Vec<V> {
    r.iter().map(|p| V::from_xyz(p.pos)).collect()
}

/// [`max_difference`] for a recording of dimension `dim` (2 or 3).
pub fn max_difference_dim(
    rec: &Recording,
    dim: usize,
    h: f64,
    lag: usize,
    periodicity: sph_core::Periodicity,
) -> (f64, usize) {
    match dim {
        3 => max_difference_v::<DVec3>(rec, h, lag, periodicity),
        _ => max_difference_v::<DVec2>(rec, h, lag, periodicity),
    }
}

/// Largest |λ_daemon − λ_offline| over every particle of every FTLE frame, and
/// the number of values compared. 2D recordings, solver reference positions
/// for FTLE⁽⁻⁾ (t0 = first frame), FTLE⁽⁺⁾ of frame k against frame k + `lag`.
pub fn max_difference(
    rec: &Recording,
    h: f64,
    lag: usize,
    periodicity: sph_core::Periodicity,
) -> (f64, usize) {
    max_difference_v::<DVec2>(rec, h, lag, periodicity)
}

fn max_difference_v<V: FtleVector>(
    rec: &Recording,
    h: f64,
    lag: usize,
    periodicity: sph_core::Periodicity,
) -> (f64, usize) {
    let mut ev =
        FtleEvaluator::<V>::new(FtleParams::new(h).with_periodicity(periodicity)).expect("valid h");
    let times: Vec<f64> = rec
        .headers
        .iter()
        .filter(|j| j.contains("\"/particles\""))
        .filter_map(|j| crate::recording::json_field(j, "time"))
        .collect();
    assert_eq!(
        times.len(),
        rec.particles.len(),
        "one header per particle frame"
    );
    let t0 = times[0];
    let mut worst = 0.0f64;
    let mut n = 0usize;
    let mut cmp = |live: &[FtleRecord], offline: &[f64]| {
        assert_eq!(live.len(), offline.len());
        for (a, b) in live.iter().zip(offline) {
            assert!(
                a.ftle.is_finite(),
                "particle {} unmatched in a run without outflow",
                a.id
            );
            worst = worst.max((a.ftle - b).abs());
            n += 1;
        }
    };
    for (k, frame) in rec.particles.iter().enumerate() {
        let x: Vec<V> = pos(&frame.records);
        let x0: Vec<V> = frame
            .records
            .iter()
            .map(|p| V::from_xyz(p.ref_pos))
            .collect();
        let vol: Vec<f64> = frame.records.iter().map(|p| p.volume).collect();
        let out = ev
            .evaluate_new(&FtleInput {
                volume: &vol,
                present: Configuration::new(&x, times[k]),
                reference: Some(Configuration::new(&x0, t0)),
                future: None,
            })
            .expect("offline backward");
        cmp(&rec.backward[k].records, &out.backward.lambda);
        if let (Some(fut), Some(live)) = (rec.particles.get(k + lag), rec.forward.get(k)) {
            let by_id: HashMap<u64, usize> = fut
                .records
                .iter()
                .enumerate()
                .map(|(i, p)| (p.id, i))
                .collect();
            let xf: Vec<V> = frame
                .records
                .iter()
                .map(|p| V::from_xyz(fut.records[by_id[&p.id]].pos))
                .collect();
            let out = ev
                .evaluate_new(&FtleInput {
                    volume: &vol,
                    present: Configuration::new(&x, times[k]),
                    reference: None,
                    future: Some(Configuration::new(&xf, times[k + lag])),
                })
                .expect("offline forward");
            cmp(&live.records, &out.forward.lambda);
        }
    }
    (worst, n)
}
