//! The daemon's memory: received frames in a bounded ring, matched by particle id.

use sph_core::frame::flags;
use sph_core::Vector;
use sph_wire::{FrameHeader, ParticleRecord};
use std::collections::{HashMap, VecDeque};

/// One received particle frame, as the FTLE operator needs it.
#[derive(Debug, Clone)]
pub struct StoredFrame<V> {
    /// The frame's header.
    pub header: FrameHeader,
    /// Particle ids.
    pub id: Vec<u64>,
    /// Positions x (m).
    pub pos: Vec<V>,
    /// Solver reference positions X (m).
    pub ref_pos: Vec<V>,
    /// Volumes ΔV.
    pub volume: Vec<f64>,
    /// Solver flags.
    pub flags: Vec<u32>,
    /// Per particle: [`StoredFrame::seq`] of the latest frame up to this one
    /// in which its reference position was reset (`flags::REF_RESET`), 0 if
    /// never. Frames from [`StoredFrame::from_records`] know only their own
    /// flags; [`StoredFrame::note_resets`] carries the history of a stream.
    pub reset_seq: Vec<u64>,
    /// id → index.
    index: HashMap<u64, u32>,
}

impl<V: Vector> StoredFrame<V> {
    /// Copy a received slice.
    pub fn from_records(header: FrameHeader, records: &[ParticleRecord]) -> Self {
        let n = records.len();
        let mut f = StoredFrame {
            header,
            id: Vec::with_capacity(n),
            pos: Vec::with_capacity(n),
            ref_pos: Vec::with_capacity(n),
            volume: Vec::with_capacity(n),
            flags: Vec::with_capacity(n),
            reset_seq: Vec::with_capacity(n),
            index: HashMap::with_capacity(n),
        };
        let seq = header.index + 1;
        for r in records {
            f.id.push(r.id);
            f.pos.push(V::from_xyz(r.pos));
            f.ref_pos.push(V::from_xyz(r.ref_pos));
            f.volume.push(r.volume);
            f.flags.push(r.flags);
            f.reset_seq.push(if r.flags & flags::REF_RESET != 0 {
                seq
            } else {
                0
            });
        }
        f.index =
            f.id.iter()
                .enumerate()
                .map(|(i, &k)| (k, i as u32))
                .collect();
        f
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.id.len()
    }

    /// True when the frame has no particle.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Simulation time (s).
    pub fn time(&self) -> f64 {
        self.header.time
    }

    /// Index of particle `id` in this frame.
    pub fn find(&self, id: u64) -> Option<usize> {
        self.index.get(&id).map(|&i| i as usize)
    }

    /// True when the solver reset this particle's reference position since
    /// its previous frame.
    pub fn ref_reset(&self, i: usize) -> bool {
        self.flags[i] & flags::REF_RESET != 0
    }

    /// Sequence number of this frame in its stream: the frame index + 1 (0
    /// stands for "never" in [`StoredFrame::reset_seq`]).
    pub fn seq(&self) -> u64 {
        self.header.index + 1
    }

    /// Record this frame's resets in `last` (id → seq of its latest reset)
    /// and take each particle's latest reset from it.
    pub fn note_resets(&mut self, last: &mut HashMap<u64, u64>) {
        let seq = self.seq();
        for i in 0..self.len() {
            if self.ref_reset(i) {
                last.insert(self.id[i], seq);
            }
            self.reset_seq[i] = last.get(&self.id[i]).copied().unwrap_or(0);
        }
    }

    /// True when particle `i` of this frame and its namesake in `other` are
    /// the same material point: its reference was not reset after the older
    /// of the two frames, up to the newer (a reset in the older frame itself
    /// happened before it).
    pub fn same_material_point(&self, i: usize, other: &StoredFrame<V>, j: usize) -> bool {
        let (older, newer_reset) = if other.seq() <= self.seq() {
            (other.seq(), self.reset_seq[i])
        } else {
            (self.seq(), other.reset_seq[j])
        };
        newer_reset <= older
    }

    /// Bytes held by this frame (vectors and the id index).
    pub fn bytes(&self) -> usize {
        let n = self.len();
        let per = 8 + 2 * std::mem::size_of::<V>() + 8 + 4 + 8;
        n * per + self.index.capacity() * 16
    }
}

/// The last `capacity` frames, oldest first.
#[derive(Debug)]
pub struct FrameRing<V> {
    frames: VecDeque<StoredFrame<V>>,
    capacity: usize,
    peak_bytes: usize,
}

impl<V: Vector> FrameRing<V> {
    /// A ring holding at most `capacity` (≥ 1) frames.
    pub fn new(capacity: usize) -> Self {
        Self {
            frames: VecDeque::with_capacity(capacity.max(1)),
            capacity: capacity.max(1),
            peak_bytes: 0,
        }
    }

    /// Append the newest frame, dropping the oldest beyond capacity.
    pub fn push(&mut self, f: StoredFrame<V>) {
        if self.frames.len() == self.capacity {
            self.frames.pop_front();
        }
        self.frames.push_back(f);
        self.peak_bytes = self.peak_bytes.max(self.bytes());
    }

    /// Frames held.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The frame `back` positions before the newest (0 = newest).
    pub fn back(&self, back: usize) -> Option<&StoredFrame<V>> {
        self.frames
            .len()
            .checked_sub(back + 1)
            .and_then(|i| self.frames.get(i))
    }

    /// The oldest frame held.
    pub fn front(&self) -> Option<&StoredFrame<V>> {
        self.frames.front()
    }

    /// Bytes held now.
    pub fn bytes(&self) -> usize {
        self.frames.iter().map(StoredFrame::bytes).sum()
    }

    /// Most bytes ever held.
    pub fn peak_bytes(&self) -> usize {
        self.peak_bytes
    }
}
