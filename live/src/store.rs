//! The latest frame of each stream, shared between the subscriber thread and
//! the HTTP threads. Only the newest frame is kept (older queued samples are
//! released unread), and frames are copied out of shared memory only while a
//! browser has asked for a picture recently.

use sph_core::frame::flags::FREE_SURFACE;
use sph_wire::frame::Frame;
use sph_wire::{FrameHeader, FtleRecord, ParticleRecord};
use std::collections::{HashSet, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

/// How many recent particle frames keep their free-surface ids, so an FTLE
/// frame that arrives later (FTLE⁽⁺⁾ lags by L frames) still shows its free surface.
pub const SURFACE_RING: usize = 64;

/// Per-stream counters.
#[derive(Debug, Clone, Copy, Default)]
pub struct StreamCounts {
    /// Frames received (the newest of a burst; released ones included).
    pub received: u64,
    /// Frames the view never saw (gaps in the frame index: dropped by the
    /// publisher because the view's queue was full, or released unread).
    pub skipped: u64,
    /// The header of the newest frame.
    pub last: Option<FrameHeader>,
    /// The publisher ended the stream.
    pub ended: bool,
    /// The publisher vanished without ending it.
    pub lost: bool,
}

impl StreamCounts {
    /// Count the newest received header; index gaps count as skipped.
    pub fn count(&mut self, h: &FrameHeader) {
        if let Some(l) = &self.last {
            self.skipped += h.index.saturating_sub(l.index + 1);
        }
        self.received += 1;
        self.last = Some(*h);
    }
}

/// What a particle frame leaves behind for FTLE frames of the same index.
#[derive(Debug, Clone)]
pub struct SurfaceInfo {
    /// Frame index.
    pub index: u64,
    /// Median particle volume (m^D), for the splat size.
    pub volume: f64,
    /// Ids of the free-surface particles.
    pub free_surface: HashSet<u64>,
}

impl SurfaceInfo {
    /// From a particle frame.
    pub fn of(index: u64, p: &[ParticleRecord]) -> Self {
        let mut v: Vec<f64> = p.iter().map(|r| r.volume).filter(|v| *v > 0.0).collect();
        let volume = if v.is_empty() {
            f64::NAN
        } else {
            let k = v.len() / 2;
            *v.select_nth_unstable_by(k, f64::total_cmp).1
        };
        let free_surface = p
            .iter()
            .filter(|r| r.flags & FREE_SURFACE != 0)
            .map(|r| r.id)
            .collect();
        Self {
            index,
            volume,
            free_surface,
        }
    }
}

/// Samples kept per probe for the live plot (the newest; older ones are
/// dropped half at a time, so a probe sampled every step over a long run
/// costs at most this many samples).
pub const PROBE_HISTORY: usize = 20_000;

/// The probe series of the run so far (the newest [`PROBE_HISTORY`] samples
/// of each probe), in the scene's `[[probe]]` order.
#[derive(Debug, Clone, Default)]
pub struct ProbeHistory {
    /// One series per probe of the scene.
    pub series: Vec<sph_wire::probes::ProbeSeries>,
    /// Instants received.
    pub received: u64,
    /// Samples dropped to keep [`PROBE_HISTORY`].
    pub dropped: u64,
}

impl ProbeHistory {
    /// Empty series for the scene's probe layouts.
    pub fn new(layouts: Vec<(String, Vec<(String, usize)>)>) -> Self {
        Self {
            series: layouts
                .into_iter()
                .map(|(n, c)| sph_wire::probes::ProbeSeries::new(&n, c))
                .collect(),
            received: 0,
            dropped: 0,
        }
    }

    /// The history for scene `text` (read from `path`), `None` when it has
    /// no probes or does not parse (the walls and bodies are drawn anyway).
    pub fn of_scene(text: &str, path: &std::path::Path) -> Option<Self> {
        let layouts = sph_scene::Scene::parse(text, path).ok()?.probe_layouts();
        (!layouts.is_empty()).then(|| Self::new(layouts))
    }

    /// The value count of each probe.
    pub fn widths(&self) -> Vec<usize> {
        self.series.iter().map(|s| s.width()).collect()
    }

    /// Append one instant's grouped rows ([`sph_wire::probes::group`]).
    pub fn push(&mut self, time: f64, step: u64, rows: Vec<Option<Vec<f64>>>) {
        self.received += 1;
        for (s, row) in self.series.iter_mut().zip(rows) {
            let Some(row) = row else { continue };
            if s.samples.len() >= PROBE_HISTORY {
                let n = PROBE_HISTORY / 2;
                s.samples.drain(..n);
                self.dropped += n as u64;
            }
            s.samples.push((time, step, row));
        }
    }
}

/// The shared state.
#[derive(Debug, Default)]
pub struct Latest {
    /// Newest particle frame copied out (when a client was active).
    pub particles: Option<Arc<Frame<ParticleRecord>>>,
    /// Newest FTLE⁽⁻⁾ frame.
    pub backward: Option<Arc<Frame<FtleRecord>>>,
    /// Newest FTLE⁽⁺⁾ frame.
    pub forward: Option<Arc<Frame<FtleRecord>>>,
    /// Newest rigid-body states (one record per body), so pictures draw
    /// each body where it is.
    pub bodies: Option<Arc<Frame<sph_wire::BodyRecord>>>,
    /// The probe series (a scene with `[[probe]]`s).
    pub probes: Option<ProbeHistory>,
    /// Free-surface ids of recent particle frames, newest last.
    pub surfaces: VecDeque<Arc<SurfaceInfo>>,
    /// Counters of the particle stream.
    pub particles_count: StreamCounts,
    /// Counters of the FTLE⁽⁻⁾ stream.
    pub backward_count: StreamCounts,
    /// Counters of the FTLE⁽⁺⁾ stream.
    pub forward_count: StreamCounts,
    /// An error of the subscriber thread (it stopped).
    pub error: Option<String>,
}

impl Latest {
    /// The surface info of frame `index`, if still held.
    pub fn surface(&self, index: u64) -> Option<Arc<SurfaceInfo>> {
        self.surfaces
            .iter()
            .rev()
            .find(|s| s.index == index)
            .cloned()
    }

    /// Remember a particle frame's surface.
    pub fn push_surface(&mut self, s: SurfaceInfo) {
        if self.surfaces.len() == SURFACE_RING {
            self.surfaces.pop_front();
        }
        self.surfaces.push_back(Arc::new(s));
    }
}

/// The store: the state plus the time of the last picture request.
#[derive(Debug)]
pub struct Store {
    latest: Mutex<Latest>,
    started: Instant,
    last_request_ms: AtomicU64,
}

/// A client counts as active this long after its last picture request (ms).
pub const ACTIVE_MS: u64 = 30_000;

impl Default for Store {
    fn default() -> Self {
        Self::new()
    }
}

impl Store {
    /// An empty store, no client active.
    pub fn new() -> Self {
        Self {
            latest: Mutex::new(Latest::default()),
            started: Instant::now(),
            last_request_ms: AtomicU64::new(u64::MAX),
        }
    }

    /// Lock the state (a poisoned lock still yields the data: it is only
    /// ever replaced whole).
    pub fn lock(&self) -> MutexGuard<'_, Latest> {
        self.latest.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn now_ms(&self) -> u64 {
        self.started.elapsed().as_millis() as u64
    }

    /// A client asked for a picture: start copying frames.
    pub fn touch(&self) {
        self.last_request_ms.store(self.now_ms(), Ordering::Relaxed);
    }

    /// True while a client asked for a picture within [`ACTIVE_MS`].
    pub fn client_active(&self) -> bool {
        let t = self.last_request_ms.load(Ordering::Relaxed);
        t != u64::MAX && self.now_ms().saturating_sub(t) < ACTIVE_MS
    }

    /// Seconds since the store was created.
    pub fn uptime(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}
