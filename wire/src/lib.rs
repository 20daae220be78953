//! The sph-lcs wire contract over iceoryx2 0.10 shared memory.
//!
//! - [`records`]: `#[repr(C)]` [`ParticleRecord`], [`FtleRecord`] and the user
//!   header [`FrameHeader`] (run id, frame index, time, dt, h, dimension, count,
//!   scene hash), published as slices.
//! - [`transport`]: the one place where `Config` (per-run prefix), service
//!   names, QoS and the ready handshake are defined; [`StreamPublisher`] and
//!   [`StreamSubscriber`] used by every process.
//! - [`messages`]: the lines and the status file the processes exchange,
//!   as serde types (one definition for writer and reader).
//! - [`progress`]: the progress bar of `solver` and `launch`.
//! - [`frame`]: decoded [`Frame`]s and the [`FullFrame`] (particles with their
//!   FTLE) that replay and the live view assemble and `sph-render` draws.
//! - [`ShmFrameSink`]: the solver's [`sph_core::FrameSink`] that writes each
//!   frame straight into a loaned shared-memory slice.
#![warn(missing_docs)]

pub mod bodies;
pub mod config;
pub mod counts;
pub mod frame;
pub mod leftovers;
pub mod messages;
pub mod probes;
pub mod progress;
pub mod records;
pub mod series;
pub mod transport;

pub use bodies::{
    BodyPose, BodyPublisher, BodyRecord, BodyState, BodyStateReadError, BodyVelocity, BODIES_TOPIC,
    BODY_CSV_HEADER, BODY_POSES_TOPIC, BODY_SCENE_TOPIC, BODY_STATE_LAYOUT,
};
pub use counts::{CountsPublisher, CountsRecord, COUNTS_METADATA};
pub use frame::{particles_from_ftle, Frame, FullFrame};
pub use probes::{ProbePublisher, ProbeRecord, PROBES_TOPIC_PREFIX};
pub use records::{
    ftle_flags, kind, FieldType, FrameHeader, FtleRecord, PackedField, ParticleRecord,
    RidgeSurfaceRecord, WireRecord, HEADER_ABORTED, HEADER_END,
};
pub use series::SeriesPublisher;
pub use transport::{
    cleanup_dead_nodes, iceoryx_config, new_run_prefix, sleep_checked, stop_requested,
    PublisherStats, Received, Stream, StreamPublisher, StreamSubscriber, SubscriberRole, WireNode,
};

use sph_core::{FrameSink, FrameView, SinkWriteError, Vector};
use std::time::Duration;

/// Errors of the wire layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WireError {
    /// The run prefix is not a plain file-name fragment.
    #[error("invalid iceoryx2 prefix {0:?}: use 1-64 characters of [A-Za-z0-9_-]")]
    BadPrefix(String),
    /// The iceoryx2 root directory (`SPH_LCS_SHM_ROOT`) is not a usable path.
    #[error("invalid iceoryx2 root directory (SPH_LCS_SHM_ROOT) {0}")]
    BadRoot(String),
    /// An iceoryx2 call failed.
    #[error("iceoryx2 {op}: {detail}")]
    Iceoryx {
        /// What was attempted.
        op: String,
        /// The iceoryx2 error, debug-formatted.
        detail: String,
    },
    /// SIGINT or SIGTERM was received.
    #[error("interrupted by SIGINT/SIGTERM")]
    Interrupted,
    /// Not every expected subscriber announced readiness in time.
    #[error("{stream}: only {ready} of {expected} subscribers became ready before the timeout")]
    ReadyTimeout {
        /// Stream name.
        stream: &'static str,
        /// Distinct subscribers that were ready.
        ready: usize,
        /// Subscribers expected.
        expected: usize,
    },
    /// The publisher of a stream did not appear in time.
    #[error("{0}: no publisher appeared before the timeout")]
    PublisherTimeout(&'static str),
    /// A required subscriber died or left mid-run.
    #[error("{stream}: a required subscriber is gone ({connected} of {expected} connected)")]
    SubscriberLost {
        /// Stream name.
        stream: &'static str,
        /// Subscribers still connected.
        connected: usize,
        /// Subscribers required.
        expected: usize,
    },
}

impl WireError {
    pub(crate) fn iceoryx(op: &str, e: impl std::fmt::Debug) -> Self {
        WireError::Iceoryx {
            op: op.to_string(),
            detail: format!("{e:?}"),
        }
    }
}

/// How the solver publishes its frames.
#[derive(Debug, Clone)]
pub struct PublishOptions {
    /// Per-run iceoryx2 prefix; two runs with different prefixes never cross-talk.
    pub prefix: String,
    /// Ready handshake: wait for this many subscribers before the first frame.
    pub expected_subscribers: usize,
    /// Run identifier, copied into every header.
    pub run_id: u64,
    /// Hash of the scene text, copied into every header.
    pub scene_hash: u64,
    /// How long [`ShmFrameSink::create`] waits for the subscribers.
    pub ready_timeout: Duration,
}

/// Publishes solver frames on [`Stream::Frames`]; lossless for every subscriber.
#[derive(Debug)]
pub struct ShmFrameSink {
    publisher: StreamPublisher<ParticleRecord>,
    run_id: u64,
    scene_hash: u64,
    last: FrameHeader,
    ended: bool,
    failed: bool,
}

impl ShmFrameSink {
    /// Create the node and publisher, then block in the ready handshake until
    /// `expected_subscribers` subscribers are connected.
    pub fn create(opts: &PublishOptions) -> Result<Self, WireError> {
        let node = WireNode::create(&opts.prefix, "solver")?;
        let publisher = StreamPublisher::create(
            &node,
            Stream::Frames,
            opts.expected_subscribers,
            1024,
            opts.ready_timeout,
        )?;
        Ok(Self {
            publisher,
            run_id: opts.run_id,
            scene_hash: opts.scene_hash,
            last: FrameHeader::default(),
            ended: false,
            failed: false,
        })
    }

    /// Frames sent so far.
    pub fn frames_sent(&self) -> u64 {
        self.publisher.sent()
    }

    /// Backpressure counts of the publisher (live-view discards, lossless waits).
    pub fn stats(&self) -> PublisherStats {
        self.publisher.stats()
    }

    /// Publish one frame view (what [`FrameSink::write`] does).
    pub fn publish<V: Vector>(&mut self, frame: &FrameView<'_, V>) -> Result<(), WireError> {
        let n = frame.id.len();
        let header = FrameHeader {
            run_id: self.run_id,
            scene_hash: self.scene_hash,
            index: frame.index,
            step: frame.step,
            time: frame.time,
            dt: frame.dt,
            h: frame.h,
            dx: frame.dx,
            horizon: 0.0,
            count: n as u64,
            dim: V::DIM as u32,
            kind: kind::PARTICLES,
            flags: 0,
            reserved: 0,
        };
        self.last = header;
        let r = self
            .publisher
            .send_with(header, n, |i| ParticleRecord::from_view(frame, i));
        self.failed |= r.is_err();
        r
    }

    /// Send the end marker (idempotent); marked [`HEADER_ABORTED`] when a
    /// publish failed or the sink is dropped without [`ShmFrameSink::end`].
    pub fn end(&mut self) -> Result<(), WireError> {
        if self.ended {
            return Ok(());
        }
        self.ended = true;
        let mut h = self.last;
        if self.failed {
            h.flags |= HEADER_ABORTED;
        }
        self.publisher.send_end(h)
    }
}

fn sink_err(e: WireError) -> SinkWriteError {
    SinkWriteError {
        sink: "shm".into(),
        message: e.to_string(),
    }
}

impl<V: Vector> FrameSink<V> for ShmFrameSink {
    fn write(&mut self, frame: &FrameView<'_, V>) -> Result<(), SinkWriteError> {
        self.publish(frame).map_err(sink_err)
    }

    fn finish(&mut self) -> Result<(), SinkWriteError> {
        self.end().map_err(sink_err)
    }
}

impl Drop for ShmFrameSink {
    fn drop(&mut self) {
        // A sink dropped without `finish()` still ends its stream cleanly, so
        // subscribers do not mistake it for a crash; it is marked aborted
        // because the run did not finish normally.
        if !self.ended {
            self.failed = true;
        }
        let _ = self.end();
    }
}

/// Resident and peak resident memory (MB) of process `pid` (`"self"` for this
/// one) from `/proc/PID/status` (`VmRSS`, `VmHWM`); `None` where unreadable.
/// Every process of a run reports its peers' and its own memory this way.
pub fn proc_memory_mb(pid: &str) -> (Option<f64>, Option<f64>) {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let kb = |key: &str| {
        s.lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .map(|kb| kb / 1e3)
    };
    (kb("VmRSS:"), kb("VmHWM:"))
}
