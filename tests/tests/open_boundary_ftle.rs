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
    let plain = without_eq_19(&frames);
    let (back, _) = evaluate(&plain);
    let worst = back
        .iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(worst > 0.5, "without eq. (19) FTLE- stays small: {worst}");
}

/// Every frame (every 0.25 s) of the shipped SPH uniform stream
/// (`open_uniform_stream_2d.toml`: δ-SPH, 4 m × 1 m between free-slip walls,
/// Δx = 0.05 m, U = 1 m/s through inflow/outflow buffers with recycling), run
/// to `end`, with particle shifting (A = 4, as
/// `open_uniform_stream_with_shifting_keeps_its_count`) or without.
fn sph_stream_frames(end: f64, shifting: bool) -> Vec<(FrameHeader, Vec<ParticleRecord>)> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scene/scenes/open_uniform_stream_2d.toml");
    let mut scene = Scene::load(&path).expect("shipped scene");
    scene.time.end = end;
    scene.time.output_interval = 0.25;
    if shifting {
        scene.effects.shifting = Some(sph_scene::Shifting {
            coefficient: 4.0,
            ..Default::default()
        });
    }
    let mut sim = Simulation::<DVec2>::new(scene);
    let mut sink = Collect(Vec::new());
    {
        let mut sinks: Vec<&mut dyn FrameSink<DVec2>> = vec![&mut sink];
        sim.run(&mut sinks, &mut |_| {}).expect("run");
    }
    sink.0
}

/// Quantile `q` of `v` (nearest rank of a sorted copy).
fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// λT (FTLE⁻ times T = t − t0) of the particles away from the buffers in the
/// frames at t ∈ [`t_lo`, `t_hi`], split into (recycled: injected at the
/// inflow during the run, never recycled: there from the start).
fn lambda_t_by_recycling(
    frames: &[(FrameHeader, Vec<ParticleRecord>)],
    back: &[Vec<f64>],
    (t_lo, t_hi): (f64, f64),
) -> (Vec<f64>, Vec<f64>) {
    let start: HashSet<u64> = frames[0].1.iter().map(|p| p.id).collect();
    let t0 = frames[0].0.time;
    let (mut rec, mut orig) = (Vec::new(), Vec::new());
    for ((h, r), l) in frames.iter().zip(back) {
        if h.time < t_lo - 1e-9 || h.time > t_hi + 1e-9 {
            continue;
        }
        for (p, v) in r.iter().zip(l) {
            // 0.5 m (≈ 4 kernel radii) from both buffers, as the stream's
            // velocity check in solver/tests/open_channels.rs.
            if !(0.7..=3.3).contains(&p.pos[0]) {
                continue;
            }
            assert!(v.is_finite(), "t = {}: id {} FTLE- {v}", h.time, p.id);
            let lt = v * (h.time - t0);
            if start.contains(&p.id) {
                orig.push(lt);
            } else {
                rec.push(lt);
            }
        }
    }
    (rec, orig)
}

/// The frames with every recycled particle's X set, instead of by eq. (19),
/// to its position in the first frame it appears in (its reference never
/// reset: a new particle, or one taken from the outflow, starting its
/// reference where it enters), the reset flag cleared.
fn without_eq_19(
    frames: &[(FrameHeader, Vec<ParticleRecord>)],
) -> Vec<(FrameHeader, Vec<ParticleRecord>)> {
    let start: HashSet<u64> = frames[0].1.iter().map(|p| p.id).collect();
    let mut first: HashMap<u64, [f64; 3]> = HashMap::new();
    frames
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
        .collect()
}

/// The SPH uniform stream (the issue's "recycled particles have FTLE⁻ no
/// larger than particles never recycled"), over the frames t = 1.5–2.5 s,
/// when both kinds share the channel (recycled upstream of x ≈ Ut, the
/// others downstream), away from the buffers:
/// - without shifting the lattice translates rigidly and λT is round-off
///   (< 1e-9) for both kinds;
/// - with shifting (A = 4) the particles rearrange and λT is small but not
///   zero. Its tail, where a wrong reference shows, is the same for both:
///   the 90th percentile and the maximum of the recycled particles' λT are at
///   most 10% above the never-recycled ones' (measured 0.0960 and 0.2118
///   against 0.0960 and 0.2120, equal to 0.1%: both tails are the layers
///   next to the walls; 10% leaves room for two samples of ~10³ different
///   particles at different places). The medians are lattice noise, below
///   0.01 (a 1% stretch) for both (measured 0.0056 recycled, 0.0051 never
///   recycled: the recycled ones also carry their release from the buffer's
///   prescribed state).
/// - Without eq. (19) (X where the particle entered), the recycled
///   particles' largest λT is of order one (> 0.75; measured 0.92) and their
///   90th percentile at least 3× the reset one's (measured 0.479, 5.0×).
#[test]
fn sph_stream_recycled_particles_have_no_larger_ftle_than_the_others() {
    let window = (1.5, 2.5);
    let frames = sph_stream_frames(window.1, false);
    let (back, _) = evaluate(&frames);
    let (rec, orig) = lambda_t_by_recycling(&frames, &back, window);
    let worst = rec.iter().chain(&orig).fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(
        worst < 1e-9,
        "rigid translation without shifting: λT {worst}"
    );

    let frames = sph_stream_frames(window.1, true);
    let (back, _) = evaluate(&frames);
    let (rec, orig) = lambda_t_by_recycling(&frames, &back, window);
    assert!(
        rec.len() > 500 && orig.len() > 500,
        "{} {}",
        rec.len(),
        orig.len()
    );
    let stats = |v: &[f64]| [0.5, 0.9, 1.0].map(|q| quantile(v, q));
    let (r, o) = (stats(&rec), stats(&orig));
    println!("λT (median, q90, max): recycled {r:?}, never recycled {o:?}");
    assert!(r[0] < 0.01 && o[0] < 0.01, "medians {} and {}", r[0], o[0]);
    for k in [1, 2] {
        assert!(
            r[k] <= 1.1 * o[k],
            "quantile {k}: recycled {} against {}",
            r[k],
            o[k]
        );
    }

    let plain = without_eq_19(&frames);
    let (back, _) = evaluate(&plain);
    let (bad, _) = lambda_t_by_recycling(&plain, &back, window);
    let p = stats(&bad);
    println!("without eq. (19): recycled {p:?}");
    assert!(
        p[2] > 0.75,
        "without eq. (19) the worst λT stays at {}",
        p[2]
    );
    assert!(
        p[1] > 3.0 * r[1],
        "without eq. (19) q90 {} against {}",
        p[1],
        r[1]
    );
}
