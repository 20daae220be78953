//! Recording only the particles above a λT threshold (the paper's §V.D:
//! "through the FTLE⁽⁻⁾ it is possible to reduce the amount of data for
//! representing the LCSs, which is a remarkable advantage … for the storing
//! of 3D data").
//!
//! With a threshold θ, a particle frame is held until the FTLE⁽⁻⁾ of the
//! same frame arrives (the daemon sends it live, right after the frame), and
//! only its particles with λT⁽⁻⁾ = FTLE⁽⁻⁾·|T| > θ or on the free surface
//! are written; the FTLE⁽⁻⁾ frame keeps the same λT > θ particles. The
//! FTLE⁽⁺⁾ of a frame arrives T later, when the frame is long written: it
//! keeps its own particles with λT⁽⁺⁾ > θ. Unmatched (NaN) values never pass.
//!
//! Nothing is dropped silently: a particle frame whose FTLE⁽⁻⁾ never came
//! (the daemon died, or the run ended first) is written whole at the end and
//! counted; the counts of what was kept go into the summary, the `run_end`
//! metadata and the closing line. The `run` metadata states the selection
//! ([`SELECTION_KEY`]), so a reader can tell a thresholded recording from a
//! complete one: `replay` refuses to re-evaluate FTLE, probes or ridges from
//! one, as they need every neighbour.

use crate::{McapSink, RecorderError};
use sph_wire::{ftle_flags, FrameHeader, FtleRecord, ParticleRecord, WireRecord};
use std::collections::{BTreeMap, HashSet};

/// Key of metadata `run` that a thresholded recording sets to its selection
/// (for example `lambda_T_backward > 2 or free surface`).
pub const SELECTION_KEY: &str = "particle_selection";
/// Key of metadata `run`: the threshold θ on λT.
pub const THRESHOLD_KEY: &str = "ftle_threshold";

/// The selection text of threshold θ, as [`SELECTION_KEY`] states it.
pub fn selection_text(theta: f64) -> String {
    format!("lambda_T_backward > {theta} or free surface; FTLE+ frames: lambda_T_forward > {theta}")
}

/// What the selection kept (records, not bytes: every particle record is
/// 112 B and every FTLE record 48 B).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SelectionStats {
    /// Particle records received.
    pub particles_in: u64,
    /// Particle records written.
    pub particles_kept: u64,
    /// Of those, on the free surface with λT⁽⁻⁾ ≤ θ (kept for the surface).
    pub surface_only: u64,
    /// FTLE⁽⁻⁾ records received and written.
    pub backward_in: u64,
    /// FTLE⁽⁻⁾ records written.
    pub backward_kept: u64,
    /// FTLE⁽⁺⁾ records received.
    pub forward_in: u64,
    /// FTLE⁽⁺⁾ records written.
    pub forward_kept: u64,
    /// Particle frames written whole because their FTLE⁽⁻⁾ never arrived.
    pub frames_whole: u64,
}

impl SelectionStats {
    /// Bytes the records received would have taken, and the bytes written.
    pub fn bytes(&self) -> (u64, u64) {
        let p = std::mem::size_of::<ParticleRecord>() as u64;
        let f = std::mem::size_of::<FtleRecord>() as u64;
        (
            self.particles_in * p + (self.backward_in + self.forward_in) * f,
            self.particles_kept * p + (self.backward_kept + self.forward_kept) * f,
        )
    }

    /// One line for the closing report.
    pub fn line(&self, theta: f64) -> String {
        let pct = |a: u64, b: u64| {
            if b == 0 {
                0.0
            } else {
                100.0 * a as f64 / b as f64
            }
        };
        let (bin, bout) = self.bytes();
        let mut s = format!(
            "lambda*T > {theta}: kept {} of {} particle records ({:.2}%; {} of them only for the free surface), FTLE- {} of {}, FTLE+ {} of {}; record payload {:.1} of {:.1} MB ({:.2}%)",
            self.particles_kept,
            self.particles_in,
            pct(self.particles_kept, self.particles_in),
            self.surface_only,
            self.backward_kept,
            self.backward_in,
            self.forward_kept,
            self.forward_in,
            bout as f64 / 1e6,
            bin as f64 / 1e6,
            pct(bout, bin),
        );
        if self.frames_whole > 0 {
            s += &format!(
                "; {} particle frames written whole (their FTLE- never arrived)",
                self.frames_whole
            );
        }
        s
    }
}

/// The records of an FTLE frame whose λT exceeds θ (finite, matched values
/// only), in the frame's order.
pub fn above(h: &FrameHeader, records: &[FtleRecord], theta: f64) -> Vec<FtleRecord> {
    records
        .iter()
        .filter(|r| passes(h, r, theta))
        .copied()
        .collect()
}

fn passes(h: &FrameHeader, r: &FtleRecord, theta: f64) -> bool {
    let lt = r.ftle * h.horizon.abs();
    r.flags & ftle_flags::UNMATCHED == 0 && lt.is_finite() && lt > theta
}

/// The recorder's side of the selection: frames waiting for their FTLE⁽⁻⁾,
/// selections waiting for their frame, and the counts.
#[derive(Debug)]
pub struct Selector {
    theta: f64,
    frames: BTreeMap<u64, (FrameHeader, Vec<ParticleRecord>)>,
    chosen: BTreeMap<u64, HashSet<u64>>,
    /// What was kept so far.
    pub stats: SelectionStats,
}

impl Selector {
    /// A selector for λT > `theta`.
    pub fn new(theta: f64) -> Self {
        Self {
            theta,
            frames: BTreeMap::new(),
            chosen: BTreeMap::new(),
            stats: SelectionStats::default(),
        }
    }

    /// The threshold.
    pub fn theta(&self) -> f64 {
        self.theta
    }

    /// A particle frame arrived: written now if its FTLE⁽⁻⁾ came first, else held.
    pub fn particles(
        &mut self,
        sink: &mut McapSink,
        topic: &str,
        h: &FrameHeader,
        records: &[ParticleRecord],
    ) -> Result<(), RecorderError> {
        self.stats.particles_in += records.len() as u64;
        match self.chosen.remove(&h.index) {
            Some(ids) => self.write_particles(sink, topic, h, records, &ids),
            None => {
                self.frames.insert(h.index, (*h, records.to_vec()));
                Ok(())
            }
        }
    }

    /// An FTLE⁽⁻⁾ frame arrived: written with its λT > θ records, and the
    /// held particle frame of the same index (if any) with them.
    pub fn backward(
        &mut self,
        sink: &mut McapSink,
        topic: &str,
        h: &FrameHeader,
        records: &[FtleRecord],
    ) -> Result<(), RecorderError> {
        let kept = above(h, records, self.theta);
        let ids: HashSet<u64> = kept.iter().map(|r| r.id).collect();
        self.stats.backward_in += records.len() as u64;
        self.stats.backward_kept += kept.len() as u64;
        write(sink, topic, h, &kept)?;
        match self.frames.remove(&h.index) {
            Some((ph, p)) => self.write_particles(sink, crate::TOPIC_PARTICLES, &ph, &p, &ids),
            None => {
                self.chosen.insert(h.index, ids);
                Ok(())
            }
        }
    }

    /// An FTLE⁽⁺⁾ frame arrived: written with its own λT⁽⁺⁾ > θ records.
    pub fn forward(
        &mut self,
        sink: &mut McapSink,
        topic: &str,
        h: &FrameHeader,
        records: &[FtleRecord],
    ) -> Result<(), RecorderError> {
        let kept = above(h, records, self.theta);
        self.stats.forward_in += records.len() as u64;
        self.stats.forward_kept += kept.len() as u64;
        write(sink, topic, h, &kept)
    }

    /// The end of the run: every particle frame still waiting is written
    /// whole (never dropped) and counted.
    pub fn finish(&mut self, sink: &mut McapSink) -> Result<(), RecorderError> {
        for (_, (h, p)) in std::mem::take(&mut self.frames) {
            self.stats.frames_whole += 1;
            self.stats.particles_kept += p.len() as u64;
            write(sink, crate::TOPIC_PARTICLES, &h, &p)?;
        }
        self.chosen.clear();
        Ok(())
    }

    fn write_particles(
        &mut self,
        sink: &mut McapSink,
        topic: &str,
        h: &FrameHeader,
        records: &[ParticleRecord],
        ids: &HashSet<u64>,
    ) -> Result<(), RecorderError> {
        let surface = sph_core::frame::flags::FREE_SURFACE;
        let mut kept = Vec::with_capacity(ids.len());
        for r in records {
            if ids.contains(&r.id) {
                kept.push(*r);
            } else if r.flags & surface != 0 {
                kept.push(*r);
                self.stats.surface_only += 1;
            }
        }
        self.stats.particles_kept += kept.len() as u64;
        write(sink, topic, h, &kept)
    }
}

fn write<R: WireRecord>(
    sink: &mut McapSink,
    topic: &str,
    h: &FrameHeader,
    records: &[R],
) -> Result<(), RecorderError> {
    let mut h = *h;
    h.count = records.len() as u64;
    sink.write_frame::<R>(topic, &h, R::as_bytes(records))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WriterOptions;

    fn header(index: u64, horizon: f64) -> FrameHeader {
        FrameHeader {
            index,
            time: index as f64,
            horizon,
            h: 0.1,
            dim: 2,
            ..FrameHeader::default()
        }
    }

    fn particle(id: u64, flags: u32) -> ParticleRecord {
        ParticleRecord {
            id,
            flags,
            ..ParticleRecord::default()
        }
    }

    /// Frame 0 gets its FTLE⁻ and is selected; frame 1's never comes and is
    /// written whole at the end, counted, not dropped.
    #[test]
    fn a_frame_without_its_ftle_is_written_whole_and_counted() {
        let dir = std::env::temp_dir().join(format!("sphlcs-select-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.mcap");
        let mut sink = McapSink::create(&path, &WriterOptions::default()).unwrap();
        let mut s = Selector::new(2.0);
        let surface = sph_core::frame::flags::FREE_SURFACE;
        let p = [particle(1, 0), particle(2, surface), particle(3, 0)];
        s.particles(&mut sink, crate::TOPIC_PARTICLES, &header(0, 0.0), &p)
            .unwrap();
        // λT = ftle · |T| with T = 0.5: 3.0·0.5 = 1.5 fails, 5.0·0.5 passes,
        // NaN (unmatched) never does.
        let f = |id, ftle, flags| FtleRecord {
            id,
            ftle,
            flags,
            ..FtleRecord::default()
        };
        let b = [
            f(1, 3.0, 0),
            f(2, 1.0, 0),
            f(3, 5.0, 0),
            f(4, f64::NAN, ftle_flags::UNMATCHED),
        ];
        s.backward(&mut sink, crate::TOPIC_FTLE_BACKWARD, &header(0, 0.5), &b)
            .unwrap();
        s.particles(&mut sink, crate::TOPIC_PARTICLES, &header(1, 0.0), &p)
            .unwrap();
        s.finish(&mut sink).unwrap();
        sink.finish().unwrap();
        assert_eq!(
            s.stats,
            SelectionStats {
                particles_in: 6,
                particles_kept: 2 + 3,
                surface_only: 1,
                backward_in: 4,
                backward_kept: 1,
                frames_whole: 1,
                ..SelectionStats::default()
            }
        );
        let buf = std::fs::read(&path).unwrap();
        let mut ids: Vec<(u64, Vec<u64>)> = Vec::new();
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == crate::TOPIC_PARTICLES {
                let (_, data) = crate::foxglove::parse_point_cloud(&m.data).unwrap();
                let recs = ParticleRecord::from_bytes(data).unwrap();
                ids.push((m.log_time, recs.iter().map(|r| r.id).collect()));
            }
        }
        ids.sort();
        assert_eq!(ids, vec![(0, vec![2, 3]), (1_000_000_000, vec![1, 2, 3])]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
