//! A lossy fan-out for viewers on the attaching side (issue 19).
//!
//! On the attaching host the solver's streams are published by the link's
//! publisher, which waits for every subscriber until it has taken a sample:
//! it has no per-subscriber discard like the run's own publishers
//! ([`sph_wire::StreamPublisher`] drops a full live view's copy). A live view
//! that is stopped (SIGSTOP), not just slow, would then hold the whole run
//! back across the hosts.
//!
//! The relay runs in the attaching tunnel's process, so it is stopped only
//! when the tunnel is. It subscribes to the run's streams in the run's
//! prefix as a live view ([`SubscriberRole::LiveView`]: never waited for in
//! the handshake, never counted as a required subscriber), takes every
//! sample as soon as it arrives, and republishes it with the run's own
//! publisher in a second prefix, where the live view and the Foxglove bridge
//! subscribe. There a full viewer's copy is discarded, as on one host, and
//! the link's publisher only ever waits for the relay's copy.

use sph_wire::{
    BodyRecord, CountsRecord, FtleRecord, ParticleRecord, ProbeRecord, Received, Stream,
    StreamPublisher, StreamSubscriber, SubscriberRole, WireError, WireNode, WireRecord,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The relay's node name in both prefixes.
pub const RELAY_NODE: &str = "live-relay";
/// The relay's subscriber role in the run's prefix (the last live-view
/// number, so that a viewer's own numbers stay free).
pub const RELAY_ROLE: SubscriberRole = SubscriberRole::LiveView(20);
/// Longest sleep between two looks when nothing arrived.
const WAIT: Duration = Duration::from_millis(5);

/// What the relay passed on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RelaySummary {
    /// Frames republished, over all streams.
    pub frames: u64,
    /// Streams whose end marker was passed on.
    pub ended: u64,
}

/// One stream: its subscriber in the run's prefix, its publisher in the
/// viewers' (made at the first frame, sized for it).
struct Pipe<R: WireRecord> {
    sub: StreamSubscriber<R>,
    out: Option<StreamPublisher<R>>,
    ended: bool,
}

trait Pump {
    /// Pass on everything waiting; true when something moved.
    fn pump(&mut self, to: &WireNode, s: &mut RelaySummary) -> Result<bool, WireError>;
}

impl<R: WireRecord> Pump for Pipe<R> {
    fn pump(&mut self, to: &WireNode, s: &mut RelaySummary) -> Result<bool, WireError> {
        let mut moved = false;
        while !self.ended {
            match self.sub.poll()? {
                Received::Frame(sample) => {
                    let h = *sample.user_header();
                    let p = sample.payload();
                    if self.out.is_none() {
                        // No subscriber is required: this never waits.
                        let stream = self.sub.stream();
                        self.out = Some(StreamPublisher::create(
                            to,
                            stream,
                            0,
                            p.len(),
                            Duration::ZERO,
                        )?);
                    }
                    if let Some(out) = self.out.as_mut() {
                        out.send_with(h, p.len(), |i| p[i])?;
                    }
                    s.frames += 1;
                    moved = true;
                }
                Received::End { header, .. } => {
                    if let Some(out) = self.out.as_mut() {
                        out.send_end(header)?;
                    }
                    self.ended = true;
                    s.ended += 1;
                    moved = true;
                }
                Received::PublisherLost => self.ended = true,
                Received::Idle => break,
            }
        }
        Ok(moved)
    }
}

fn pipe<R: WireRecord>(from: &WireNode, stream: Stream) -> Result<Box<dyn Pump>, WireError> {
    Ok(Box::new(Pipe::<R> {
        sub: StreamSubscriber::create(from, stream, RELAY_ROLE)?,
        out: None,
        ended: false,
    }))
}

/// Relay the run's streams from prefix `from` to prefix `to` until `stop`
/// is set or a stop signal arrives. Runs on its own thread (iceoryx2 nodes
/// stay on the thread that made them).
pub fn run(from: &str, to: &str, stop: &AtomicBool) -> Result<RelaySummary, WireError> {
    let src = WireNode::create(from, RELAY_NODE)?;
    let dst = WireNode::create(to, RELAY_NODE)?;
    let mut pipes = Vec::new();
    // The solver's streams, and the FTLE daemon's of this side.
    for stream in crate::ALL_STREAMS {
        pipes.push(match stream {
            Stream::Frames => pipe::<ParticleRecord>(&src, stream)?,
            Stream::Bodies => pipe::<BodyRecord>(&src, stream)?,
            Stream::Probes => pipe::<ProbeRecord>(&src, stream)?,
            Stream::Counts => pipe::<CountsRecord>(&src, stream)?,
            _ => pipe::<FtleRecord>(&src, stream)?,
        });
    }
    let mut summary = RelaySummary::default();
    while !stop.load(Ordering::Relaxed) {
        let mut moved = false;
        for p in &mut pipes {
            match p.pump(&dst, &mut summary) {
                Ok(m) => moved |= m,
                Err(WireError::Interrupted) => return Ok(summary),
                Err(e) => return Err(e),
            }
        }
        if !moved {
            src.wait_for_data(WAIT);
        }
    }
    Ok(summary)
}

/// Start [`run`] on a thread; set the returned flag to end it.
pub fn spawn(
    from: String,
    to: String,
) -> (
    Arc<AtomicBool>,
    std::thread::JoinHandle<Result<RelaySummary, WireError>>,
) {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let h = std::thread::spawn(move || run(&from, &to, &flag));
    (stop, h)
}
