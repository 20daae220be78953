//! Issue 19's prototype of the solver over several processes
//! (`docs/scale-out.md`, "The 2-rank prototype").
//!
//! **The decomposition.** Every rank holds the whole particle store and runs
//! the same step; the solver's one parallel driver
//! ([`sph_solver::driver::par_for_each`]) gives each rank its own chunk of
//! every long per-particle loop, a chunk of the Morton order the store is
//! sorted in (the `curve` split of `solver halo`), and gathers the chunks
//! into every rank after the loop. The neighbour grids, the reductions for
//! the time step and the short loops run on every rank alike. This is the
//! simplest decomposition that runs the real solver: it splits the work, not
//! the memory, and each gather sends a rank's whole chunk, not only its
//! halo. The halo exchange it would become is the plan's.
//!
//! **Why it is bitwise the one-process run.** Every element of a loop is
//! written by one call of its kernel, which reads the state all ranks share
//! and sums over its neighbours in the grid's fixed order: the same inputs
//! in the same order on whichever rank computes it. The gathers copy bytes.
//! So the states agree bit for bit, as 1 and 2 threads do; the test
//! (`tests/two_ranks.rs`) checks every frame's every field.
//!
//! [`run`] runs a scene and writes each frame's state to a dump; [`compare`]
//! reads two dumps and names the first difference. The MPI side
//! ([`world`], feature `mpi`) is rsmpi on the installed MPI library.

use anyhow::Context as _;
use sph_core::{FrameSink, FrameView, SinkWriteError, Vector};
use sph_solver::{Scene, Simulation};
use std::io::{BufWriter, Read, Write};
use std::path::Path;

#[cfg(feature = "mpi")]
pub mod world;

/// What a run did.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Steps taken.
    pub steps: u64,
    /// Frames written.
    pub frames: u64,
    /// Fluid particles at the end.
    pub fluid: usize,
    /// Wall time of the run (s).
    pub wall: f64,
}

/// Writes every frame's state, field by field, little-endian.
struct DumpSink {
    out: Option<BufWriter<std::fs::File>>,
    path: String,
}

impl DumpSink {
    fn err(&self, e: std::io::Error) -> SinkWriteError {
        SinkWriteError {
            sink: format!("dump {}", self.path),
            message: e.to_string(),
        }
    }
}

fn put_vectors<V: Vector>(b: &mut Vec<u8>, v: &[V]) {
    for x in v {
        for a in 0..V::DIM {
            b.extend_from_slice(&x.get(a).to_le_bytes());
        }
    }
}

fn put_f64(b: &mut Vec<u8>, v: &[f64]) {
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
}

/// The fields of a frame record, in order (for [`compare`]'s messages).
pub const FIELDS: [&str; 8] = [
    "id", "pos", "vel", "rho", "pressure", "volume", "ref_pos", "flags",
];

/// One frame's record: a header (index, step, n, dim as u64; time, dt as
/// f64) then the fields of [`FIELDS`].
fn record<V: Vector>(f: &FrameView<'_, V>) -> Vec<u8> {
    let n = f.pos.len();
    let mut b = Vec::with_capacity(64 + n * (8 * (4 + 3 * V::DIM) + 12));
    for h in [f.index, f.step, n as u64, V::DIM as u64] {
        b.extend_from_slice(&h.to_le_bytes());
    }
    put_f64(&mut b, &[f.time, f.dt]);
    for id in f.id {
        b.extend_from_slice(&id.to_le_bytes());
    }
    put_vectors(&mut b, f.pos);
    put_vectors(&mut b, f.vel);
    put_f64(&mut b, f.rho);
    put_f64(&mut b, f.pressure);
    put_f64(&mut b, f.volume);
    put_vectors(&mut b, f.ref_pos);
    for fl in f.flags {
        b.extend_from_slice(&fl.to_le_bytes());
    }
    b
}

impl<V: Vector> FrameSink<V> for DumpSink {
    fn write(&mut self, frame: &FrameView<'_, V>) -> Result<(), SinkWriteError> {
        let rec = record(frame);
        if let Some(out) = self.out.as_mut() {
            let r = out
                .write_all(&(rec.len() as u64).to_le_bytes())
                .and_then(|_| out.write_all(&rec));
            if let Err(e) = r {
                return Err(self.err(e));
            }
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), SinkWriteError> {
        match self.out.as_mut().map(|o| o.flush()) {
            Some(Err(e)) => Err(self.err(e)),
            _ => Ok(()),
        }
    }
}

/// Load `path` as the `solver` binary does (with `end` in place of the
/// scene's end time), refusing what its preflight refuses.
pub fn load(path: &Path, end: Option<f64>) -> anyhow::Result<Scene> {
    let text = sph_scene::read_scene_text(path)?;
    let mut scene = Scene::parse(&text, path)?;
    if let Some(end) = end {
        if !(end.is_finite() && end > 0.0) {
            anyhow::bail!("--end {end}: give a positive time in seconds");
        }
        scene.time.end = end;
    }
    let pre = scene.preflight(path, false)?;
    for w in &pre.warnings {
        eprintln!("solver-mpi: warning: {}: {w}", path.display());
    }
    Ok(scene)
}

/// Run `scene` to its end, writing every frame to `dump` when given (create
/// only: an existing file is refused, never overwritten).
pub fn run(scene: Scene, dump: Option<&Path>) -> anyhow::Result<Outcome> {
    let out = match dump {
        Some(p) => Some(BufWriter::new(
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(p)
                .with_context(|| {
                    format!("dump {}: cannot create it (it must not exist)", p.display())
                })?,
        )),
        None => None,
    };
    let mut sink = DumpSink {
        out,
        path: dump.map(|p| p.display().to_string()).unwrap_or_default(),
    };
    match scene.dim {
        2 => run_dim::<glam::DVec2>(scene, &mut sink),
        _ => run_dim::<glam::DVec3>(scene, &mut sink),
    }
}

fn run_dim<V: Vector>(scene: Scene, sink: &mut DumpSink) -> anyhow::Result<Outcome> {
    let mut sim = Simulation::<V>::new(scene);
    let sinks: &mut [&mut dyn FrameSink<V>] = &mut [sink];
    let s = sim.run(sinks, &mut |_| {})?;
    Ok(Outcome {
        steps: s.steps,
        frames: s.frames,
        fluid: s.fluid_particles,
        wall: s.wall,
    })
}

/// How two dumps compare.
#[derive(Debug, Clone, PartialEq)]
pub enum Agreement {
    /// Every frame's every byte is equal.
    Bitwise {
        /// Frames compared.
        frames: usize,
    },
    /// The first difference.
    Differs(String),
}

fn frames_of(path: &Path) -> anyhow::Result<Vec<Vec<u8>>> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .with_context(|| format!("dump {}: cannot read it", path.display()))?;
    let mut frames = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        let len = bytes
            .get(at..at + 8)
            .map(|h| u64::from_le_bytes(h.try_into().unwrap_or([0; 8])) as usize)
            .ok_or_else(|| anyhow::anyhow!("dump {}: truncated at byte {at}", path.display()))?;
        let rec = bytes.get(at + 8..at + 8 + len).ok_or_else(|| {
            anyhow::anyhow!("dump {}: frame {} truncated", path.display(), frames.len())
        })?;
        frames.push(rec.to_vec());
        at += 8 + len;
    }
    Ok(frames)
}

/// Compare two dumps frame by frame; a difference names the frame, the
/// field, the particle and both values.
pub fn compare(a: &Path, b: &Path) -> anyhow::Result<Agreement> {
    let (fa, fb) = (frames_of(a)?, frames_of(b)?);
    if fa.len() != fb.len() {
        return Ok(Agreement::Differs(format!(
            "{} frames against {}",
            fa.len(),
            fb.len()
        )));
    }
    for (k, (x, y)) in fa.iter().zip(&fb).enumerate() {
        if x == y {
            continue;
        }
        let word = |r: &[u8], i: usize| {
            u64::from_le_bytes(r[8 * i..8 * i + 8].try_into().unwrap_or([0; 8]))
        };
        let (n, dim) = (word(x, 2) as usize, word(x, 3) as usize);
        if x.len() != y.len() || x[..48] != y[..48] {
            return Ok(Agreement::Differs(format!(
                "frame {k}: headers differ (step {} against {}, {} against {} particles)",
                word(x, 1),
                word(y, 1),
                n,
                word(y, 2)
            )));
        }
        // Field sizes in bytes per particle, in record order.
        let per = [8, 8 * dim, 8 * dim, 8, 8, 8, 8 * dim, 4];
        let mut off = 48;
        for (name, &sz) in FIELDS.iter().zip(&per) {
            let len = n * sz;
            if let Some(j) = (0..len).find(|&j| x[off + j] != y[off + j]) {
                let p = j / sz;
                let value = |r: &[u8]| {
                    let s = off + p * sz;
                    if sz == 4 {
                        format!(
                            "{:#x}",
                            u32::from_le_bytes(r[s..s + 4].try_into().unwrap_or([0; 4]))
                        )
                    } else {
                        let v: Vec<String> = r[s..s + sz]
                            .chunks(8)
                            .map(|c| {
                                format!("{:e}", f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                            })
                            .collect();
                        v.join(", ")
                    }
                };
                return Ok(Agreement::Differs(format!(
                    "frame {k} (step {}): {name} of particle {p}: {} against {}",
                    word(x, 1),
                    value(x),
                    value(y)
                )));
            }
            off += len;
        }
        return Ok(Agreement::Differs(format!("frame {k}: bytes differ")));
    }
    Ok(Agreement::Bitwise { frames: fa.len() })
}
