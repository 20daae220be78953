//! Decoded frames as the tools hold them: a [`Frame`] of records with its
//! header, and a [`FullFrame`] (a particle frame with whatever FTLE⁽⁻⁾ and
//! FTLE⁽⁺⁾ there is for it), which both `replay` (from a recording) and the
//! live view (from shared memory) assemble and `sph-render` draws.

use crate::{kind, FrameHeader, FtleRecord, ParticleRecord};

/// One decoded frame of records.
#[derive(Debug, Clone)]
pub struct Frame<R> {
    /// The wire header (in a recording: from `/frame_headers`, or
    /// approximated, see `exact_header`).
    pub header: FrameHeader,
    /// MCAP log time (ns) = simulation time.
    pub log_time: u64,
    /// The records.
    pub records: Vec<R>,
    /// False when no `/frame_headers` line followed the cloud (a torn file):
    /// `time` then comes from the log time and `h` from the previous header.
    pub exact_header: bool,
}

/// One particle frame with whatever FTLE is known for it.
#[derive(Debug, Clone)]
pub struct FullFrame {
    /// The particles.
    pub particles: Frame<ParticleRecord>,
    /// FTLE⁽⁻⁾ λ per particle (same order), and the window |T| (s).
    pub backward: Option<(Vec<f64>, f64)>,
    /// FTLE⁽⁺⁾ λ per particle and its window.
    pub forward: Option<(Vec<f64>, f64)>,
}

impl FullFrame {
    /// A frame with no FTLE yet.
    pub fn new(particles: Frame<ParticleRecord>) -> Self {
        Self {
            particles,
            backward: None,
            forward: None,
        }
    }

    /// The frame's index.
    pub fn index(&self) -> u64 {
        self.particles.header.index
    }
}

/// A particle frame standing in for a missing one: positions and ids of the
/// FTLE records, the given particle volume and per-id flags; no velocity or
/// pressure (NaN). Replay passes NaN and no flags; the live view passes what
/// it still holds of the particle frame the FTLE was evaluated at.
pub fn particles_from_ftle(
    f: &Frame<FtleRecord>,
    volume: f64,
    flags: impl Fn(u64) -> u32,
) -> Frame<ParticleRecord> {
    Frame {
        header: FrameHeader {
            kind: kind::PARTICLES,
            horizon: 0.0,
            ..f.header
        },
        log_time: f.log_time,
        records: f
            .records
            .iter()
            .map(|r| ParticleRecord {
                pos: r.pos,
                vel: [f64::NAN; 3],
                ref_pos: [f64::NAN; 3],
                rho: f64::NAN,
                pressure: f64::NAN,
                volume,
                id: r.id,
                flags: flags(r.id),
                reserved: 0,
            })
            .collect(),
        exact_header: f.exact_header,
    }
}
