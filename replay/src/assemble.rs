//! Pair each particle frame with its FTLE⁽⁻⁾ and FTLE⁽⁺⁾ messages (which the
//! recorder interleaves, FTLE⁽⁺⁾ of frame k arriving `L` frames later), holding
//! the frames between the FTLE streams' position and the particles' (about
//! `L` plus the daemon's latency in frames).

use crate::read::{Event, Frame, RecordingReader};
use crate::run_meta::RunMeta;
use crate::ReplayError;
pub use sph_wire::frame::{particles_from_ftle, FullFrame};
use sph_wire::{FtleRecord, ParticleRecord};
use std::collections::BTreeMap;

/// λ per particle of `frame`, matched by id when the order differs.
fn align(frame: &Frame<ParticleRecord>, ftle: &Frame<FtleRecord>) -> Vec<f64> {
    let p = &frame.records;
    let f = &ftle.records;
    if p.len() == f.len() && p.iter().zip(f).all(|(a, b)| a.id == b.id) {
        return f.iter().map(|r| r.ftle).collect();
    }
    let by_id: std::collections::HashMap<u64, f64> = f.iter().map(|r| (r.id, r.ftle)).collect();
    p.iter()
        .map(|r| by_id.get(&r.id).copied().unwrap_or(f64::NAN))
        .collect()
}

/// Streams [`FullFrame`]s in index order.
#[derive(Debug)]
pub struct Assembler {
    reader: RecordingReader,
    /// What the file said before its first message.
    pub meta: RunMeta,
    last_b: Option<u64>,
    last_f: Option<u64>,
    held: BTreeMap<u64, FullFrame>,
    early_b: BTreeMap<u64, Frame<FtleRecord>>,
    early_f: BTreeMap<u64, Frame<FtleRecord>>,
    newest: Option<u64>,
    done: bool,
}

impl Assembler {
    /// Open a recording.
    pub fn open(path: &std::path::Path) -> Result<Self, ReplayError> {
        let reader = RecordingReader::open(path)?;
        Ok(Self {
            reader,
            meta: RunMeta::default(),
            last_b: None,
            last_f: None,
            held: BTreeMap::new(),
            early_b: BTreeMap::new(),
            early_f: BTreeMap::new(),
            newest: None,
            done: false,
        })
    }

    /// The underlying reader (truncation and indexing state).
    pub fn reader(&self) -> &RecordingReader {
        &self.reader
    }

    /// A frame is complete when each FTLE stream the file has either
    /// delivered its message or moved past its index (each stream is in
    /// index order), or when the file ended.
    fn ready(&self, f: &FullFrame) -> bool {
        let k = f.index();
        let age = self.newest.map_or(0, |n| n.saturating_sub(k));
        // Metadata `run` says whether the run had FTLE; a stream not seen yet
        // is waited for until the frame is older than the lag plus a margin.
        let expected = self.meta.run("ftle") == Some("true");
        let grace = self.meta.forward_lag() as u64 + 4;
        let ok = |have: bool, last: Option<u64>| match last {
            _ if have => true,
            Some(l) => l > k,
            None => !expected || age > grace,
        };
        ok(f.backward.is_some(), self.last_b) && ok(f.forward.is_some(), self.last_f)
    }

    /// True for a `replay ftle --ftle-only` output (no `/particles`).
    fn ftle_only(&self) -> bool {
        self.meta
            .metadata
            .get("replay")
            .and_then(|m| m.get("particles"))
            .is_some_and(|v| v == "omitted")
    }

    /// The next frame, `None` at the end.
    pub fn next_frame(&mut self) -> Result<Option<FullFrame>, ReplayError> {
        loop {
            if let Some((&k, f)) = self.held.iter().next() {
                if self.done || self.ready(f) {
                    return Ok(self.held.remove(&k));
                }
            } else if self.done {
                return Ok(None);
            }
            match self.reader.next_event()? {
                None => self.done = true,
                Some(ev) => self.on_event(ev),
            }
        }
    }

    fn on_event(&mut self, ev: Event) {
        match ev {
            Event::Metadata { .. } | Event::Attachment { .. } => {
                self.meta.absorb(&ev);
            }
            Event::Particles(p) => {
                let k = p.header.index;
                self.newest = Some(self.newest.map_or(k, |n| n.max(k)));
                let mut f = FullFrame {
                    particles: p,
                    backward: None,
                    forward: None,
                };
                if let Some(b) = self.early_b.remove(&k) {
                    f.backward = Some((align(&f.particles, &b), b.header.horizon));
                }
                if let Some(b) = self.early_f.remove(&k) {
                    f.forward = Some((align(&f.particles, &b), b.header.horizon));
                }
                self.held.insert(k, f);
            }
            Event::Ftle { topic, frame } => {
                let backward = frame.header.kind == sph_wire::kind::FTLE_BACKWARD
                    || (frame.header.kind != sph_wire::kind::FTLE_FORWARD
                        && topic == recorder::TOPIC_FTLE_BACKWARD);
                let k = frame.header.index;
                let last = if backward {
                    &mut self.last_b
                } else {
                    &mut self.last_f
                };
                *last = Some(last.map_or(k, |l| l.max(k)));
                if backward && !self.held.contains_key(&k) && self.ftle_only() {
                    // `replay ftle --ftle-only` output: the FTLE⁻ records carry
                    // positions and ids, enough for pictures and VTK.
                    self.on_event(Event::Particles(particles_from_ftle(
                        &frame,
                        f64::NAN,
                        |_| 0,
                    )));
                }
                match self.held.get_mut(&k) {
                    Some(f) => {
                        let v = Some((align(&f.particles, &frame), frame.header.horizon));
                        if backward {
                            f.backward = v;
                        } else {
                            f.forward = v;
                        }
                    }
                    None => {
                        // FTLE of a frame not seen yet (or one already passed on).
                        let newest = self.newest.unwrap_or(0);
                        if k > newest || self.newest.is_none() {
                            let m = if backward {
                                &mut self.early_b
                            } else {
                                &mut self.early_f
                            };
                            m.insert(k, frame);
                            while m.len() > 4 {
                                m.pop_first();
                            }
                        }
                    }
                }
            }
            Event::Other { .. } => {}
        }
    }
}
