//! The subscriber thread: one lossy [`SubscriberRole::LiveView`] subscriber
//! per stream, draining each queue and keeping only its newest frame.

use crate::store::{Store, StreamCounts, SurfaceInfo};
use crate::LiveError;
use sph_wire::frame::Frame;
use sph_wire::{
    BodyRecord, FrameHeader, FtleRecord, ParticleRecord, ProbeRecord, Received, Stream,
    StreamSubscriber, SubscriberRole, WireNode, WireRecord,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Longest sleep between two looks at the queues.
const WAIT: Duration = Duration::from_millis(50);
/// Frames up to this size are copied even with no client watching (so a page
/// opened late, or after the run ended, still has a picture); larger ones only
/// while a client is active.
pub const ALWAYS_COPY_BYTES: usize = 4 << 20;

/// What one drain of a queue found.
struct Drained<R: WireRecord> {
    /// The newest frame (header and, when copied, its records).
    newest: Option<(FrameHeader, Option<Vec<R>>)>,
    /// Headers of every frame received, oldest first.
    headers: Vec<FrameHeader>,
    ended: bool,
    lost: bool,
}

/// Take everything queued on `sub`, keeping the newest frame; its records are
/// copied when `copy` (a client is watching) or the frame is small.
fn drain<R: WireRecord>(
    sub: &mut StreamSubscriber<R>,
    copy: bool,
) -> Result<Drained<R>, LiveError> {
    let mut d = Drained {
        newest: None,
        headers: Vec::new(),
        ended: false,
        lost: false,
    };
    let mut newest = None;
    loop {
        match sub.poll()? {
            Received::Frame(s) => {
                d.headers.push(*s.user_header());
                // Replacing releases the older sample unread (at most two are
                // borrowed at once).
                newest = Some(s);
            }
            Received::End { .. } => d.ended = true,
            Received::PublisherLost => {
                d.lost = true;
                break;
            }
            Received::Idle => break,
        }
    }
    if let Some(s) = newest {
        let small = s.payload().len() * R::STRIDE <= ALWAYS_COPY_BYTES;
        let records = (copy || small).then(|| s.payload().to_vec());
        d.newest = Some((*s.user_header(), records));
    }
    Ok(d)
}

fn frame<R>(h: FrameHeader, records: Vec<R>) -> Frame<R> {
    Frame {
        header: h,
        log_time: (h.time.max(0.0) * 1e9) as u64,
        records,
        exact_header: true,
    }
}

fn count(c: &mut StreamCounts, headers: &[FrameHeader], ended: bool, lost: bool) {
    for h in headers {
        c.count(h);
    }
    c.ended |= ended;
    c.lost |= lost && !c.ended;
}

/// Subscribe to the run `prefix` and keep `store` up to date until `stop`
/// or SIGINT/SIGTERM. Never blocks a publisher: every subscriber is a live view.
pub fn run_subscriber(prefix: &str, store: &Store, stop: &AtomicBool) -> Result<(), LiveError> {
    let node = WireNode::create(prefix, "live-view")?;
    let role = SubscriberRole::LiveView(0);
    let mut parts = StreamSubscriber::<ParticleRecord>::create(&node, Stream::Frames, role)?;
    let mut back = StreamSubscriber::<FtleRecord>::create(&node, Stream::FtleBackward, role)?;
    let mut fwd = StreamSubscriber::<FtleRecord>::create(&node, Stream::FtleForward, role)?;
    let mut bodies = StreamSubscriber::<BodyRecord>::create(&node, Stream::Bodies, role)?;
    // The probe stream only for a scene with probes (their layouts are in the store).
    let widths = store.lock().probes.as_ref().map(|p| p.widths());
    let mut probes = match widths {
        Some(w) => Some((
            StreamSubscriber::<ProbeRecord>::create(&node, Stream::Probes, role)?,
            w,
        )),
        None => None,
    };
    loop {
        if stop.load(Ordering::Relaxed) || sph_wire::stop_requested() {
            return Ok(());
        }
        let copy = store.client_active();
        let p = drain(&mut parts, copy)?;
        let b = drain(&mut back, copy)?;
        let f = drain(&mut fwd, copy)?;
        // A few hundred bytes per output: always copied.
        let bd = drain(&mut bodies, true)?;
        // Every probe sample is kept (16 bytes a value), not only the newest.
        let mut samples = Vec::new();
        if let Some((sub, widths)) = probes.as_mut() {
            loop {
                match sub.poll()? {
                    Received::Frame(s) => {
                        let h = *s.user_header();
                        let rows = sph_wire::probes::group(s.payload(), widths).map_err(|r| {
                            LiveError::ProbeLayout {
                                probe: r.probe,
                                slot: r.slot,
                                layouts: widths.len(),
                            }
                        })?;
                        samples.push((h.time, h.step, rows));
                    }
                    Received::End { .. } => {}
                    Received::Idle | Received::PublisherLost => break,
                }
            }
        }
        let surface = match &p.newest {
            Some((h, Some(r))) => Some(SurfaceInfo::of(h.index, r)),
            _ => None,
        };
        let got = !(p.headers.is_empty()
            && b.headers.is_empty()
            && f.headers.is_empty()
            && samples.is_empty());
        {
            let mut l = store.lock();
            count(&mut l.particles_count, &p.headers, p.ended, p.lost);
            count(&mut l.backward_count, &b.headers, b.ended, b.lost);
            count(&mut l.forward_count, &f.headers, f.ended, f.lost);
            if let Some(s) = surface {
                l.push_surface(s);
            }
            if let Some((h, Some(r))) = p.newest {
                l.particles = Some(Arc::new(frame(h, r)));
            }
            if let Some((h, Some(r))) = b.newest {
                l.backward = Some(Arc::new(frame(h, r)));
            }
            if let Some((h, Some(r))) = f.newest {
                l.forward = Some(Arc::new(frame(h, r)));
            }
            if let Some((h, Some(r))) = bd.newest {
                l.bodies = Some(Arc::new(frame(h, r)));
            }
            if let Some(hist) = l.probes.as_mut() {
                for (t, step, rows) in samples {
                    hist.push(t, step, rows);
                }
            }
        }
        if !got {
            node.wait_for_data(WAIT);
        }
    }
}
