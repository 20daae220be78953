//! FTLE through an open boundary (paper §IV.B, eq. 19): a kinematic uniform
//! stream through a channel with inflow and outflow and no periodic axis,
//! run by the solver library, its frames fed to the daemon's bookkeeping
//! (the same code the live daemon and `replay ftle` run).

use ftle_daemon::daemon::{BookkeepingOptions, FtleBookkeeper};
use glam::DVec2;
use sph_core::frame::flags;
use sph_core::{FrameSink, FrameView, SinkWriteError};
use sph_solver::{Scene, Simulation};
use sph_wire::{ftle_flags, kind, FrameHeader, ParticleRecord};
use std::collections::{HashMap, HashSet};

/// Records every frame as it would go on the wire.
struct Collect(Vec<(FrameHeader, Vec<ParticleRecord>)>);

impl FrameSink<DVec2> for Collect {
    fn write(&mut self, f: &FrameView<'_, DVec2>) -> Result<(), SinkWriteError> {
        let n = f.id.len();
        let header = FrameHeader {
            index: f.index,
            step: f.step,
            time: f.time,
            dt: f.dt,
            h: f.h,
            count: n as u64,
            dim: 2,
            kind: kind::PARTICLES,
            ..FrameHeader::default()
        };
        let recs = (0..n).map(|i| ParticleRecord::from_view(f, i)).collect();
        self.0.push((header, recs));
        Ok(())
    }
}

/// [0, 2] × [0, 0.5] with tracers on a Δx = 0.05 lattice streaming at 1 m/s
/// for 3 s (1.5 flow-through times: every particle of the start has left
/// through the outflow), inflow buffer at x = 0, outflow end at x = 2,
/// frames every 0.1 s.
fn frames() -> Vec<(FrameHeader, Vec<ParticleRecord>)> {
    let text = r#"name = "open-kinematic"
kind = "kinematic"
dim = 2
[domain]
min = [0.0, 0.0]
max = [2.0, 0.5]
[resolution]
dx = 0.05
h_over_dx = 2.0
[time]
end = 3.0
output_interval = 0.1
dt = 0.01
[flow]
type = "uniform"
value = [1.0, 0.0, 0.0]
[[fluid-block]]
min = [0.0, 0.0]
max = [2.0, 0.5]
[open-boundary]
axis = "x"
inflow = { position = 0.0 }
outflow = { position = 2.0 }
speed = 1.0
"#;
    let scene = Scene::parse(text, std::path::Path::new("open-kinematic.toml")).expect("scene");
    let mut sim = Simulation::<DVec2>::new(scene);
    let mut sink = Collect(Vec::new());
    {
        let mut sinks: Vec<&mut dyn FrameSink<DVec2>> = vec![&mut sink];
        sim.run(&mut sinks, &mut |_| {}).expect("run");
    }
    sink.0
}

/// FTLE⁻ and FTLE⁺ of every frame: (λ⁻ per frame, (λ⁺, flags) per frame).
type Results = (Vec<Vec<f64>>, Vec<(u64, Vec<f64>, Vec<u32>)>);

fn evaluate(frames: &[(FrameHeader, Vec<ParticleRecord>)]) -> Results {
    let opts = BookkeepingOptions::new(5);
    let mut book = FtleBookkeeper::<DVec2>::new(&opts, frames[0].0.h).expect("book");
    let (mut back, mut fwd) = (Vec::new(), Vec::new());
    for (h, recs) in frames {
        book.on_frame(
            *h,
            recs,
            |m| -> Result<(), ftle_daemon::daemon::DaemonError> {
                if m.kind == kind::FTLE_BACKWARD {
                    back.push(m.result.lambda.clone());
                } else {
                    fwd.push((
                        m.frame.header.index,
                        m.result.lambda.clone(),
                        m.result.flags.clone(),
                    ));
                }
                Ok(())
            },
        )
        .expect("evaluate");
    }
    (back, fwd)
}

/// In a uniform stream the flow map is a translation: FTLE⁻ is zero (1e-9 1/s:
/// positions carry round-off of ~1e-14 m over 300 steps, differences over
/// h = 0.1 m give relative errors ~1e-13, over T ≥ 0.1 s) for every particle
/// in every frame, injected ones included, with their X set by eq. (19).
/// FTLE⁺ is zero for every particle matched across the lag and unmatched
/// (NaN, flagged) exactly for those deleted within it: no wrong number.
/// Without eq. (19) (an injected particle's X is where it entered) FTLE⁻ is
/// of order one.
#[test]
fn uniform_stream_ftle_is_zero_for_injected_particles_too() {
    let frames = frames();
    assert_eq!(frames.len(), 31);
    let start: HashSet<u64> = frames[0].1.iter().map(|p| p.id).collect();
    let injected: HashSet<u64> = frames
        .iter()
        .flat_map(|(_, r)| {
            r.iter()
                .filter(|p| p.flags & flags::REF_RESET != 0)
                .map(|p| p.id)
        })
        .collect();
    assert!(injected.is_disjoint(&start), "injected ids are new");
    let last: HashSet<u64> = frames[30].1.iter().map(|p| p.id).collect();
    assert!(
        last.is_subset(&injected),
        "after 1.5 flow-through times every particle was injected"
    );

    let (back, fwd) = evaluate(&frames);
    for (k, l) in back.iter().enumerate().skip(1) {
        for (i, v) in l.iter().enumerate() {
            assert!(v.abs() < 1e-9, "frame {k}, particle {i}: FTLE- {v}");
        }
    }
    assert_eq!(fwd.len(), frames.len() - 5);
    let mut unmatched = 0;
    for (idx, l, fl) in &fwd {
        let k = *idx as usize;
        // Ids deleted by frame k+5 have no partner.
        let later: HashSet<u64> = frames[k + 5].1.iter().map(|p| p.id).collect();
        for (i, p) in frames[k].1.iter().enumerate() {
            if !later.contains(&p.id) {
                assert!(
                    l[i].is_nan() && fl[i] & ftle_flags::UNMATCHED != 0,
                    "frame {k} id {}",
                    p.id
                );
                unmatched += 1;
            } else {
                assert!(
                    l[i].abs() < 1e-9 && fl[i] == 0,
                    "frame {k} id {}: FTLE+ {} flags {}",
                    p.id,
                    l[i],
                    fl[i]
                );
            }
        }
    }
    assert!(unmatched > 0);

    // The same stream without eq. (19): an injected particle's X is its
    // position in the first frame it appears in.
    let mut first: HashMap<u64, [f64; 3]> = HashMap::new();
    let plain: Vec<_> = frames
        .iter()
        .map(|(h, r)| {
            let r: Vec<ParticleRecord> = r
                .iter()
                .map(|p| {
                    let x0 = *first.entry(p.id).or_insert(if start.contains(&p.id) {
                        p.ref_pos
                    } else {
                        p.pos
                    });
                    ParticleRecord {
                        ref_pos: x0,
                        flags: p.flags & !flags::REF_RESET,
                        ..*p
                    }
                })
                .collect();
            (*h, r)
        })
        .collect();
    let (back, _) = evaluate(&plain);
    let worst = back
        .iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(worst > 0.5, "without eq. (19) FTLE- stays small: {worst}");
}
