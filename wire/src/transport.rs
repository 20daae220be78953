//! The one place where iceoryx2 is configured: `Config` with a per-run prefix,
//! service names, QoS, the ready handshake, and the generic stream publisher
//! and subscriber every process uses.
//!
//! ## Ready handshake
//! iceoryx2 drops samples a non-overflowing publisher sends before a subscriber
//! has run its own `update_connections()`. So every stream `S` has a companion
//! event service `S/ready`: a subscriber waits until the publisher exists, runs
//! `update_connections()`, then notifies `S/ready` with its role's event id
//! ([`SubscriberRole::event_id`]); the publisher waits until it has seen
//! `expected_subscribers` distinct ids before its first send. (Event ids of one
//! listener coalesce, hence distinct ids per role.)
//!
//! Live views ([`SubscriberRole::LiveView`]) notify too but are not waited
//! for; the publisher recognises them by their port name and discards their
//! copy of a frame when their queue is full (per-subscriber backpressure),
//! while every other subscriber is lossless.
//!
//! ## End of stream
//! [`StreamPublisher::send_end`] sends an empty slice flagged [`HEADER_END`]
//! (plus [`crate::HEADER_ABORTED`] after an error) whose `count` is the number
//! of frames sent, then waits (bounded) until every lossless subscriber has
//! acknowledged it on the ready service: with growing slices, a publisher that
//! exits before a subscriber mapped its newest data segment loses that chunk.
//!
//! ## Waiting and liveness
//! Every publisher notifies the run-wide event service `sph-lcs/data` after
//! each send; subscribing processes sleep on it (at most 50 ms at a time)
//! instead of polling. Every blocking wait checks `stop_requested()`
//! (SIGINT/SIGTERM, latched) and runs dead-node cleanup about every
//! [`LIVENESS_PERIOD`], so a `kill -9` of a peer is noticed within well under
//! a second (measured 0.1–0.25 s).

use crate::records::{FrameHeader, WireRecord, HEADER_END};
use crate::WireError;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2_bb_posix::signal::SignalHandler;
use std::collections::{BTreeSet, HashSet};
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub use crate::config::{
    any_dead_node, iceoryx_config, new_run_prefix, MAX_PUBLISHERS, MAX_SUBSCRIBERS, SHM_ROOT_ENV,
    SHM_ROOT_MAX, SUBSCRIBER_BORROWED, SUBSCRIBER_BUFFER, TUNNEL_NODE,
};
/// How often a ready subscriber repeats its ready notification until its first
/// sample: a tunnel may bridge the ready service only after the subscriber
/// first notified it.
const READY_REPEAT: Duration = Duration::from_millis(100);
/// How often blocking loops check for dead peers.
pub const LIVENESS_PERIOD: Duration = Duration::from_millis(200);
/// A publisher waiting this long on a full lossless subscriber says so on
/// stderr (a [`crate::messages::Stall`] line), and again every period.
pub const STALL_REPORT_PERIOD: Duration = Duration::from_secs(1);
/// Ready event ids from here on belong to lossy live views (ignored by the handshake).
const LIVE_VIEW_EVENT_IDS: usize = 40;
/// Port name of lossy subscribers.
pub const LIVE_VIEW_PORT: &str = "live-view";
/// A subscriber acknowledges the end marker with `END_ACK_OFFSET + role id`.
const END_ACK_OFFSET: usize = 64;
/// How long a publisher waits for end acknowledgements.
pub const END_ACK_TIMEOUT: Duration = Duration::from_secs(10);
/// Event service notified after every send of any stream of the run.
const DATA_EVENT: &str = "sph-lcs/data";
/// Longest single wait for data before liveness and signals are checked again.
const DATA_WAIT: Duration = Duration::from_millis(50);
/// Poll period of a waiting subscriber without a data listener.
const POLL: Duration = Duration::from_micros(500);

static STOP: AtomicBool = AtomicBool::new(false);

/// True once SIGINT or SIGTERM has been received (latched: iceoryx2's own
/// check consumes the signal, this one remembers it). Installs iceoryx2's
/// signal handler on first use.
pub fn stop_requested() -> bool {
    if STOP.load(Ordering::Relaxed) {
        return true;
    }
    if SignalHandler::termination_requested() {
        STOP.store(true, Ordering::Relaxed);
        return true;
    }
    false
}

/// The streams of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Stream {
    /// Particle frames from the solver ([`crate::ParticleRecord`]).
    Frames,
    /// Backward FTLE⁽⁻⁾ from the daemon ([`crate::FtleRecord`]).
    FtleBackward,
    /// Forward FTLE⁽⁺⁾ from the daemon ([`crate::FtleRecord`]).
    FtleForward,
    /// Rigid-body states from the solver, one message per output
    /// ([`crate::BodyRecord`], one record per body).
    Bodies,
    /// Probe samples from the solver, one message per instant at which a
    /// probe is due ([`crate::ProbeRecord`], one record per value).
    Probes,
    /// The run's particle counts from the solver, one message at the end of a
    /// run whose particle set changes ([`crate::CountsRecord`]).
    Counts,
}

impl Stream {
    /// iceoryx2 service name (the per-run prefix isolates runs, not the name).
    pub fn service_name(self) -> &'static str {
        match self {
            Stream::Frames => "sph-lcs/frames",
            Stream::FtleBackward => "sph-lcs/ftle-backward",
            Stream::FtleForward => "sph-lcs/ftle-forward",
            Stream::Bodies => "sph-lcs/bodies",
            Stream::Probes => "sph-lcs/probes",
            Stream::Counts => "sph-lcs/counts",
        }
    }

    /// The companion event service of the ready handshake and end
    /// acknowledgements.
    pub fn ready_name(self) -> String {
        format!("{}/ready", self.service_name())
    }
}

/// Who subscribes; each role signals readiness with its own event id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SubscriberRole {
    /// The MCAP recorder (lossless).
    Recorder,
    /// The FTLE daemon (lossless).
    FtleDaemon,
    /// Any other lossless subscriber, numbered 0..=30 (tests, tools).
    Other(u8),
    /// A live view, numbered 0..=20: lossy (the publisher discards its copy of
    /// a frame instead of waiting when its queue is full), never waited for in
    /// the handshake and not counted as a required subscriber.
    LiveView(u8),
}

impl SubscriberRole {
    /// Event id announced on the ready service.
    pub fn event_id(self) -> usize {
        match self {
            SubscriberRole::Recorder => 1,
            SubscriberRole::FtleDaemon => 2,
            SubscriberRole::Other(k) => 3 + usize::from(k.min(30)),
            SubscriberRole::LiveView(k) => LIVE_VIEW_EVENT_IDS + usize::from(k.min(20)),
        }
    }

    /// True for roles that may drop frames.
    pub fn is_lossy(self) -> bool {
        matches!(self, SubscriberRole::LiveView(_))
    }

    /// Port name of the subscriber; the publisher recognises lossy
    /// subscribers by the [`LIVE_VIEW_PORT`] name, and names a lossless one
    /// that holds it back by its port name (the role's node name).
    fn port_name(self) -> String {
        if self.is_lossy() {
            LIVE_VIEW_PORT.into()
        } else {
            self.node_name()
        }
    }

    /// Conventional node name of the role.
    pub fn node_name(self) -> String {
        match self {
            SubscriberRole::Recorder => "recorder".into(),
            SubscriberRole::FtleDaemon => "ftle-daemon".into(),
            SubscriberRole::Other(k) => format!("subscriber-{k}"),
            SubscriberRole::LiveView(k) => format!("live-view-{k}"),
        }
    }
}

/// Remove the resources of dead nodes of a run (stale shared memory after a
/// `kill -9`); returns how many nodes were cleaned up.
pub fn cleanup_dead_nodes(prefix: &str) -> Result<u64, WireError> {
    let node = WireNode::create(prefix, "cleanup")?;
    Ok(node.node.try_cleanup_dead_nodes().cleanups)
}

/// A notifier on the run's "data sent" event service, for a process that
/// publishes into the run by other means than [`StreamPublisher`] (the
/// tunnel, whose link publishes what crosses it): notify it after each
/// publication so that subscribers wake at once.
pub fn data_notifier(node: &Node<ipc::Service>) -> Result<Notifier<ipc::Service>, WireError> {
    open_data_event(node)?
        .notifier_builder()
        .create()
        .map_err(|e| WireError::iceoryx("data notifier", e))
}

fn open_data_event(
    node: &Node<ipc::Service>,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, WireError> {
    let name = ServiceName::new(DATA_EVENT).map_err(|e| WireError::iceoryx("service name", e))?;
    node.service_builder(&name)
        .event()
        .max_notifiers(MAX_SUBSCRIBERS)
        .max_listeners(MAX_SUBSCRIBERS + 2)
        .max_nodes(MAX_SUBSCRIBERS + 2)
        .open_or_create()
        .map_err(|e| WireError::iceoryx("data event service", e))
}

/// One process's iceoryx2 node in a run.
#[derive(Debug, Clone)]
pub struct WireNode {
    node: Rc<Node<ipc::Service>>,
    name: String,
    config: Config,
    prefix: String,
    data_listener: Rc<std::cell::OnceCell<Listener<ipc::Service>>>,
}

impl WireNode {
    /// Create the node `name` in run `prefix`. Creating a node also removes the
    /// resources of dead nodes left by an earlier crash in the same prefix.
    pub fn create(prefix: &str, name: &str) -> Result<Self, WireError> {
        let config = iceoryx_config(prefix)?;
        let node_name = NodeName::new(name).map_err(|e| WireError::iceoryx("node name", e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .create::<ipc::Service>()
            .map_err(|e| WireError::iceoryx("node create", e))?;
        let _ = stop_requested(); // make sure the signal handler is installed
        Ok(Self {
            node: Rc::new(node),
            name: name.to_string(),
            config,
            prefix: prefix.to_string(),
            data_listener: Rc::new(std::cell::OnceCell::new()),
        })
    }

    /// The run's "data sent" event service: every publisher notifies it after
    /// each send, every subscribing process waits on it instead of polling.
    fn open_data(
        &self,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, WireError> {
        open_data_event(&self.node)
    }

    /// Create this process's data listener (once); call before the first wait
    /// so no notification is missed.
    pub fn listen_for_data(&self) -> Result<(), WireError> {
        if self.data_listener.get().is_none() {
            let l = self
                .open_data()?
                .listener_builder()
                .create()
                .map_err(|e| WireError::iceoryx("data listener", e))?;
            let _ = self.data_listener.set(l);
        }
        Ok(())
    }

    /// Sleep until some publisher of the run sent something, or `timeout`
    /// (no busy polling). Falls back to a plain sleep without a listener.
    pub fn wait_for_data(&self, timeout: Duration) {
        match self.data_listener.get() {
            Some(l) => {
                if l.timed_wait(|_| {}, timeout).is_err() {
                    std::thread::sleep(POLL);
                }
            }
            None => std::thread::sleep(POLL.min(timeout)),
        }
    }

    /// The run prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Run dead-node cleanup now; returns true when a dead node was removed.
    pub fn cleanup_dead(&self) -> bool {
        self.node.try_cleanup_dead_nodes().cleanups > 0
    }

    fn open<R: WireRecord>(
        &self,
        stream: Stream,
    ) -> Result<PubSubFactory<ipc::Service, [R], FrameHeader>, WireError> {
        let name = ServiceName::new(stream.service_name())
            .map_err(|e| WireError::iceoryx("service name", e))?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<[R]>()
            .user_header::<FrameHeader>()
            .enable_safe_overflow(false)
            .history_size(0)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .subscriber_max_borrowed_samples(SUBSCRIBER_BORROWED)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(MAX_PUBLISHERS)
            .max_nodes(MAX_SUBSCRIBERS + 2)
            .open_or_create()
            .map_err(|e| WireError::iceoryx(stream.service_name(), e))
    }

    fn open_ready(
        &self,
        stream: Stream,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, WireError> {
        let name = ServiceName::new(&stream.ready_name())
            .map_err(|e| WireError::iceoryx("service name", e))?;
        self.node
            .service_builder(&name)
            .event()
            .event_id_max_value(2 * END_ACK_OFFSET)
            .max_notifiers(MAX_SUBSCRIBERS)
            .max_listeners(2)
            .max_nodes(MAX_SUBSCRIBERS + 2)
            .open_or_create()
            .map_err(|e| WireError::iceoryx("ready service", e))
    }
}

/// What a publisher's backpressure handler saw (see [`StreamPublisher::stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PublisherStats {
    /// Deliveries to a live view dropped because its queue was full.
    pub live_view_discards: u64,
    /// Retries (the publisher waiting) on a full lossless subscriber.
    pub lossless_retries: u64,
    /// True when the publisher ever retried (waited) on a subscriber that is,
    /// as far as it knows now, a live view. Expected to stay false: live
    /// views are known before their queue can fill (the list is re-read
    /// before every send).
    pub waited_on_live_view: bool,
    /// Stall lines printed (one per [`STALL_REPORT_PERIOD`] of a wait on a
    /// lossless subscriber).
    pub stall_reports: u64,
    /// Lossless subscribers that had not acknowledged the end marker when
    /// the publisher stopped waiting for them (gone, or silent for
    /// [`END_ACK_TIMEOUT`]): what they hold may be incomplete. 0 before the
    /// end marker and when every one took everything.
    pub end_unacknowledged: usize,
}

#[derive(Debug, Default)]
struct HandlerCounts {
    live_view_discards: std::sync::atomic::AtomicU64,
    lossless_retries: std::sync::atomic::AtomicU64,
    retried_on: Mutex<HashSet<u128>>,
    /// Port name of every connected subscriber by id (for stall reports).
    names: Mutex<std::collections::HashMap<u128, String>>,
    /// Stall reports printed.
    stall_reports: std::sync::atomic::AtomicU64,
}

/// Publisher of one stream with the ready handshake, bounded backpressure and
/// peer-death detection. Lossless for every subscriber but live views.
pub struct StreamPublisher<R: WireRecord> {
    node: WireNode,
    stream: Stream,
    service: PubSubFactory<ipc::Service, [R], FrameHeader>,
    publisher: Publisher<ipc::Service, [R], FrameHeader>,
    expected: usize,
    peer_died: Arc<AtomicBool>,
    lossy: Arc<Mutex<HashSet<u128>>>,
    counts: Arc<HandlerCounts>,
    listener: Listener<ipc::Service>,
    data: Notifier<ipc::Service>,
    ready_roles: BTreeSet<usize>,
    last_liveness: Instant,
    sent: u64,
    end_unacknowledged: usize,
}

impl<R: WireRecord> std::fmt::Debug for StreamPublisher<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamPublisher")
            .field("stream", &self.stream)
            .field("expected", &self.expected)
            .field("sent", &self.sent)
            .finish()
    }
}

impl<R: WireRecord> StreamPublisher<R> {
    /// Create the publisher and block until `expected` distinct subscriber roles
    /// have announced readiness (or `timeout`, or a stop signal).
    pub fn create(
        node: &WireNode,
        stream: Stream,
        expected: usize,
        initial_len: usize,
        timeout: Duration,
    ) -> Result<Self, WireError> {
        let service = node.open::<R>(stream)?;
        let ready = node.open_ready(stream)?;
        let listener: Listener<ipc::Service> = ready
            .listener_builder()
            .create()
            .map_err(|e| WireError::iceoryx("ready listener", e))?;
        let peer_died = Arc::new(AtomicBool::new(false));
        let lossy = Arc::new(Mutex::new(HashSet::new()));
        let counts = Arc::new(HandlerCounts::default());
        let handler = backpressure_handler(
            node.config.clone(),
            peer_died.clone(),
            lossy.clone(),
            counts.clone(),
            (node.name.clone(), stream.service_name()),
        );
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(initial_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(handler)
            .create()
            .map_err(|e| WireError::iceoryx("publisher create", e))?;
        let mut seen = BTreeSet::new();
        let start = Instant::now();
        while seen.len() < expected {
            if stop_requested() {
                return Err(WireError::Interrupted);
            }
            if start.elapsed() > timeout {
                return Err(WireError::ReadyTimeout {
                    stream: stream.service_name(),
                    ready: seen.len(),
                    expected,
                });
            }
            listener
                .timed_wait(
                    |ev| {
                        let id = ev.id.as_value();
                        if id < LIVE_VIEW_EVENT_IDS {
                            seen.insert(id);
                        }
                    },
                    Duration::from_millis(20),
                )
                .map_err(|e| WireError::iceoryx("ready wait", e))?;
        }
        publisher
            .update_connections()
            .map_err(|e| WireError::iceoryx("update connections", e))?;
        let p = Self {
            node: node.clone(),
            stream,
            service,
            publisher,
            expected,
            peer_died,
            lossy,
            counts,
            listener,
            data: node
                .open_data()?
                .notifier_builder()
                .create()
                .map_err(|e| WireError::iceoryx("data notifier", e))?,
            ready_roles: seen,
            last_liveness: Instant::now(),
            sent: 0,
            end_unacknowledged: 0,
        };
        p.refresh_lossy();
        Ok(p)
    }

    /// Re-read which connected subscribers are lossy live views; returns the
    /// number of lossless subscribers.
    fn refresh_lossy(&self) -> usize {
        let mut ids = HashSet::new();
        let mut names = std::collections::HashMap::new();
        let mut lossless = 0;
        self.service.dynamic_config().list_subscribers(|d| {
            if d.subscriber_name.as_str() == LIVE_VIEW_PORT {
                ids.insert(d.subscriber_id.value());
            } else {
                lossless += 1;
            }
            names.insert(
                d.subscriber_id.value(),
                d.subscriber_name.as_str().to_string(),
            );
            CallbackProgression::Continue
        });
        if let Ok(mut l) = self.lossy.lock() {
            *l = ids;
        }
        if let Ok(mut n) = self.counts.names.lock() {
            *n = names;
        }
        lossless
    }

    /// The lossless subscribers this publisher reaches: those connected, or,
    /// when one of them is a tunnel's ([`TUNNEL_NODE`]), every subscriber that
    /// announced itself (they are on the tunnel's far side, and the tunnel
    /// stands for them: it goes when one of them goes).
    fn lossless_reach(&self) -> usize {
        let n = self.refresh_lossy();
        if n >= self.expected || !self.tunnel_connected() {
            return n;
        }
        self.expected
    }

    /// True when a lossless subscriber of this stream belongs to a live
    /// tunnel node.
    fn tunnel_connected(&self) -> bool {
        let mut nodes = HashSet::new();
        self.service.dynamic_config().list_subscribers(|d| {
            if d.subscriber_name.as_str() != LIVE_VIEW_PORT {
                nodes.insert(d.node_id);
            }
            CallbackProgression::Continue
        });
        let mut found = false;
        let _ = Node::<ipc::Service>::list(&self.node.config, |state| {
            if let NodeState::Alive(view) = state {
                let tunnel = view
                    .details()
                    .as_ref()
                    .is_some_and(|d| d.name().as_str() == TUNNEL_NODE);
                if tunnel && nodes.contains(view.id()) {
                    found = true;
                    return CallbackProgression::Stop;
                }
            }
            CallbackProgression::Continue
        });
        found
    }

    /// Frames sent so far (end marker excluded).
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Backpressure counts so far.
    pub fn stats(&self) -> PublisherStats {
        let waited_on_live_view = match (self.lossy.lock(), self.counts.retried_on.lock()) {
            (Ok(l), Ok(r)) => r.iter().any(|id| l.contains(id)),
            _ => false,
        };
        PublisherStats {
            live_view_discards: self.counts.live_view_discards.load(Ordering::Relaxed),
            lossless_retries: self.counts.lossless_retries.load(Ordering::Relaxed),
            waited_on_live_view,
            stall_reports: self.counts.stall_reports.load(Ordering::Relaxed),
            end_unacknowledged: self.end_unacknowledged,
        }
    }

    /// Fail when a required subscriber has gone (died or left) or a stop was
    /// requested. Cheap; runs the dead-node scan at most every [`LIVENESS_PERIOD`].
    pub fn check_peers(&mut self) -> Result<(), WireError> {
        if stop_requested() {
            return Err(WireError::Interrupted);
        }
        if self.peer_died.load(Ordering::Relaxed) || self.last_liveness.elapsed() >= LIVENESS_PERIOD
        {
            self.last_liveness = Instant::now();
            self.node.cleanup_dead();
            let n = self.lossless_reach();
            if n < self.expected || self.peer_died.load(Ordering::Relaxed) {
                return Err(WireError::SubscriberLost {
                    stream: self.stream.service_name(),
                    connected: n,
                    expected: self.expected,
                });
            }
        }
        Ok(())
    }

    /// Loan `len` records, fill them with `fill(i)` straight into shared memory,
    /// set the header (its `count` is set to `len`) and send.
    pub fn send_with(
        &mut self,
        mut header: FrameHeader,
        len: usize,
        fill: impl FnMut(usize) -> R,
    ) -> Result<(), WireError> {
        self.check_peers()?;
        // A live view that connected since the last look must be known as lossy
        // before its queue can fill (4 deliveries): re-read the list (a scan of
        // at most MAX_SUBSCRIBERS entries in shared memory).
        self.refresh_lossy();
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| WireError::iceoryx("loan", e))?;
        header.count = len as u64;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_fn(fill);
        if let Err(e) = sample.send() {
            self.check_peers()?;
            return Err(WireError::iceoryx("send", e));
        }
        let _ = self.data.notify();
        if self.peer_died.load(Ordering::Relaxed) {
            self.check_peers()?;
        }
        self.sent += 1;
        Ok(())
    }

    /// Send the end-of-stream marker (no records, [`HEADER_END`], `count` =
    /// frames sent). Call once after the last frame.
    pub fn send_end(&mut self, mut header: FrameHeader) -> Result<(), WireError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(0)
            .map_err(|e| WireError::iceoryx("loan", e))?;
        header.flags |= HEADER_END;
        header.count = self.sent;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_fn(|_| R::default());
        sample
            .send()
            .map_err(|e| WireError::iceoryx("send end", e))?;
        let _ = self.data.notify();
        let missing = self.wait_done(END_ACK_TIMEOUT);
        self.end_unacknowledged = missing;
        if missing > 0 && !stop_requested() {
            eprintln!(
                "{}: {missing} of {} subscribers did not acknowledge the end of the stream \
                 (gone, or silent for {} s): what they received may be incomplete",
                self.stream.service_name(),
                self.ready_roles.len(),
                END_ACK_TIMEOUT.as_secs()
            );
        }
        Ok(())
    }

    /// Wait until every lossless subscriber that was ready has acknowledged the
    /// end marker (it has received everything), a peer died, a stop signal, or
    /// `timeout`. Dropping the publisher earlier could unmap a data segment a
    /// subscriber has not yet mapped (iceoryx2 "lost chunk" with growing slices).
    /// Returns how many of them had not acknowledged it.
    fn wait_done(&mut self, timeout: Duration) -> usize {
        let start = Instant::now();
        let mut done = BTreeSet::new();
        let missing = |done: &BTreeSet<usize>, roles: &BTreeSet<usize>| {
            roles.iter().filter(|r| !done.contains(r)).count()
        };
        while !self.ready_roles.iter().all(|r| done.contains(r)) {
            if stop_requested() || start.elapsed() > timeout {
                return missing(&done, &self.ready_roles);
            }
            let _ = self.listener.timed_wait(
                |ev| {
                    let id = ev.id.as_value();
                    if id >= END_ACK_OFFSET {
                        done.insert(id - END_ACK_OFFSET);
                    }
                },
                Duration::from_millis(20),
            );
            if self.last_liveness.elapsed() >= LIVENESS_PERIOD {
                self.last_liveness = Instant::now();
                self.node.cleanup_dead();
                let waiting = self
                    .ready_roles
                    .iter()
                    .filter(|r| !done.contains(r))
                    .count();
                if self.lossless_reach() < waiting {
                    return waiting; // a subscriber we wait for is gone
                }
            }
        }
        0
    }
}

/// Say on stderr that this publisher waits on `info`'s receiver, at most once
/// per [`STALL_REPORT_PERIOD`] (the line launch turns into "held back by …").
fn report_stall(
    info: &BackpressureInfo,
    counts: &HandlerCounts,
    last: &Mutex<Option<Instant>>,
    (publisher, stream): (&str, &str),
) {
    if info.elapsed_time < STALL_REPORT_PERIOD {
        return;
    }
    let Ok(mut t) = last.lock() else { return };
    if t.is_some_and(|t| t.elapsed() < STALL_REPORT_PERIOD) {
        return;
    }
    *t = Some(Instant::now());
    let subscriber = counts
        .names
        .lock()
        .ok()
        .and_then(|n| n.get(&info.receiver_port_id).cloned())
        .unwrap_or_else(|| format!("subscriber {:x}", info.receiver_port_id));
    let m = crate::messages::Message::Stall(crate::messages::Stall {
        publisher: publisher.to_string(),
        stream: stream.to_string(),
        subscriber,
        waited_s: info.elapsed_time.as_secs_f64(),
    });
    counts.stall_reports.fetch_add(1, Ordering::Relaxed);
    eprintln!("{}", m.line());
}

/// Live views: discard. Everyone else lossless with a bound: retry while the receiver is alive; give up on this
/// delivery (and flag it) when a node of the run died or a stop was requested.
/// A wait over [`STALL_REPORT_PERIOD`] is reported ([`report_stall`]).
fn backpressure_handler(
    config: Config,
    peer_died: Arc<AtomicBool>,
    lossy: Arc<Mutex<HashSet<u128>>>,
    counts: Arc<HandlerCounts>,
    (publisher, stream): (String, &'static str),
) -> impl Fn(&BackpressureInfo) -> BackpressureAction + Send + 'static {
    let last = Mutex::new(Instant::now());
    let last_stall = Mutex::new(None);
    move |info: &BackpressureInfo| {
        if lossy
            .lock()
            .map(|l| l.contains(&info.receiver_port_id))
            .unwrap_or(false)
        {
            counts.live_view_discards.fetch_add(1, Ordering::Relaxed);
            return BackpressureAction::DiscardData;
        }
        if stop_requested() {
            return BackpressureAction::DiscardDataAndFail;
        }
        counts.lossless_retries.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut r) = counts.retried_on.lock() {
            r.insert(info.receiver_port_id);
        }
        report_stall(info, &counts, &last_stall, (&publisher, stream));
        if info.elapsed_time < LIVENESS_PERIOD {
            return BackpressureAction::Retry;
        }
        if let Ok(mut t) = last.lock() {
            if t.elapsed() < LIVENESS_PERIOD {
                return BackpressureAction::Retry;
            }
            *t = Instant::now();
        }
        if any_dead_node(&config) {
            peer_died.store(true, Ordering::Relaxed);
            return BackpressureAction::DiscardDataAndFail;
        }
        BackpressureAction::Retry
    }
}

/// What a subscriber got from [`StreamSubscriber::next`].
pub enum Received<R: WireRecord> {
    /// A frame.
    Frame(Sample<ipc::Service, [R], FrameHeader>),
    /// The publisher ended the stream cleanly after sending `frames_sent` frames.
    End {
        /// Frames the publisher says it sent.
        frames_sent: u64,
        /// The end marker's header.
        header: FrameHeader,
    },
    /// Nothing arrived within the wait.
    Idle,
    /// The publisher is gone without an end marker (killed).
    PublisherLost,
}

/// Subscriber of one stream that takes part in the ready handshake.
pub struct StreamSubscriber<R: WireRecord> {
    node: WireNode,
    stream: Stream,
    role: SubscriberRole,
    service: PubSubFactory<ipc::Service, [R], FrameHeader>,
    subscriber: Subscriber<ipc::Service, [R], FrameHeader>,
    notifier: Notifier<ipc::Service>,
    ready: bool,
    /// When the ready notification last went out, until the first sample.
    notified: Option<Instant>,
    last_liveness: Instant,
}

impl<R: WireRecord> std::fmt::Debug for StreamSubscriber<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamSubscriber")
            .field("stream", &self.stream)
            .field("role", &self.role)
            .field("ready", &self.ready)
            .finish()
    }
}

impl<R: WireRecord> StreamSubscriber<R> {
    /// Create the subscriber (does not wait; see [`StreamSubscriber::try_ready`]).
    pub fn create(
        node: &WireNode,
        stream: Stream,
        role: SubscriberRole,
    ) -> Result<Self, WireError> {
        let service = node.open::<R>(stream)?;
        node.listen_for_data()?;
        let port =
            PortName::new(&role.port_name()).map_err(|e| WireError::iceoryx("port name", e))?;
        let subscriber = service
            .subscriber_builder()
            .name(&port)
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| WireError::iceoryx("subscriber create", e))?;
        let notifier = node
            .open_ready(stream)?
            .notifier_builder()
            .default_event_id(EventId::new(role.event_id()))
            .create()
            .map_err(|e| WireError::iceoryx("ready notifier", e))?;
        Ok(Self {
            node: node.clone(),
            stream,
            role,
            service,
            subscriber,
            notifier,
            ready: false,
            notified: None,
            last_liveness: Instant::now(),
        })
    }

    /// Which stream.
    pub fn stream(&self) -> Stream {
        self.stream
    }

    /// The subscriber's role.
    pub fn role(&self) -> SubscriberRole {
        self.role
    }

    /// True once the handshake is done.
    pub fn is_ready(&self) -> bool {
        self.ready
    }

    /// Non-blocking handshake step: when the publisher exists, connect and
    /// announce readiness. Returns true once ready.
    pub fn try_ready(&mut self) -> Result<bool, WireError> {
        if self.ready {
            return Ok(true);
        }
        if self.service.dynamic_config().number_of_publishers() == 0 {
            return Ok(false);
        }
        self.subscriber
            .update_connections()
            .map_err(|e| WireError::iceoryx("update connections", e))?;
        self.notifier
            .notify()
            .map_err(|e| WireError::iceoryx("ready notify", e))?;
        self.ready = true;
        self.notified = Some(Instant::now());
        Ok(true)
    }

    /// Until the first sample, repeat the ready notification every
    /// [`READY_REPEAT`]: a tunnel may bridge the ready service after the first
    /// one went out. A publisher counts distinct roles, so repeats are harmless.
    fn repeat_ready(&mut self) {
        if let Some(at) = self.notified {
            if at.elapsed() >= READY_REPEAT {
                let _ = self.notifier.notify();
                self.notified = Some(Instant::now());
            }
        }
    }

    /// Block in the handshake until ready, `timeout`, or a stop signal.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<(), WireError> {
        let start = Instant::now();
        while !self.try_ready()? {
            if stop_requested() {
                return Err(WireError::Interrupted);
            }
            if start.elapsed() > timeout {
                return Err(WireError::PublisherTimeout(self.stream.service_name()));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }

    fn ack_end(&self) {
        let _ = self
            .notifier
            .notify_with_custom_event_id(EventId::new(END_ACK_OFFSET + self.role.event_id()));
    }

    /// Non-blocking receive. Before the handshake is done this advances it.
    /// Receiving the end marker acknowledges it to the publisher.
    pub fn poll(&mut self) -> Result<Received<R>, WireError> {
        let r = self.poll_inner()?;
        if matches!(r, Received::End { .. }) {
            self.ack_end();
        }
        Ok(r)
    }

    fn poll_inner(&mut self) -> Result<Received<R>, WireError> {
        if !self.try_ready()? {
            return Ok(Received::Idle);
        }
        match self
            .subscriber
            .receive()
            .map_err(|e| WireError::iceoryx("receive", e))?
        {
            Some(s) => {
                self.notified = None;
                let h = *s.user_header();
                if h.flags & HEADER_END != 0 {
                    Ok(Received::End {
                        frames_sent: h.count,
                        header: h,
                    })
                } else {
                    Ok(Received::Frame(s))
                }
            }
            None => {
                self.repeat_ready();
                if self.last_liveness.elapsed() >= LIVENESS_PERIOD {
                    self.last_liveness = Instant::now();
                    self.node.cleanup_dead();
                    if self.service.dynamic_config().number_of_publishers() == 0 {
                        // drain what arrived between the receive and the check
                        if let Some(s) = self
                            .subscriber
                            .receive()
                            .map_err(|e| WireError::iceoryx("receive", e))?
                        {
                            let h = *s.user_header();
                            if h.flags & HEADER_END != 0 {
                                return Ok(Received::End {
                                    frames_sent: h.count,
                                    header: h,
                                });
                            }
                            return Ok(Received::Frame(s));
                        }
                        return Ok(Received::PublisherLost);
                    }
                }
                Ok(Received::Idle)
            }
        }
    }

    /// Receive, waiting up to `wait` (asleep on the run's data event between checks). Returns
    /// `Err(Interrupted)` on SIGINT/SIGTERM.
    pub fn next(&mut self, wait: Duration) -> Result<Received<R>, WireError> {
        let start = Instant::now();
        loop {
            if stop_requested() {
                return Err(WireError::Interrupted);
            }
            match self.poll()? {
                Received::Idle if start.elapsed() < wait => {
                    let left = wait.saturating_sub(start.elapsed());
                    self.node.wait_for_data(left.min(DATA_WAIT));
                }
                other => return Ok(other),
            }
        }
    }
}

/// Sleep `d` unless a stop was requested; returns `Err(Interrupted)` then.
pub fn sleep_checked(d: Duration) -> Result<(), WireError> {
    if stop_requested() {
        return Err(WireError::Interrupted);
    }
    std::thread::sleep(d);
    if stop_requested() {
        return Err(WireError::Interrupted);
    }
    Ok(())
}
