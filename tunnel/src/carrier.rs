//! [`TcpCarrier`]: the carrier under iceoryx2's tunnel, one TCP connection
//! between two peers (the run's two hosts).
//!
//! iceoryx2 0.10's link defines what a carrier must do
//! (`iceoryx2-link-carrier`): announce this side's offers in order, list the
//! peer's, and carry each bridged service's frames unchanged, to the peer
//! only, with nothing lost, repeated or reordered. TCP gives exactly that
//! (one ordered, reliable byte stream), so the carrier is only framing:
//!
//! ```text
//! message = tag (u8) | key length (u16, LE) | key | body length (u64, LE) | body
//! ```
//!
//! | tag | key | body |
//! |---|---|---|
//! | `HELLO` | `sph-lcs-tunnel/1` | this side's 16-byte peer id |
//! | `OFFER` | service hash | the service descriptor, JSON |
//! | `WITHDRAW` | service hash | — |
//! | `OPEN` | service hash | — (this side opened the service's channel) |
//! | `FRAME` | service hash | one frame: user header then payload bytes |
//! | `BYE` | — | — (clean close) |
//!
//! **Lossless by backpressure.** A reader thread takes the peer's messages
//! off the socket. It holds at most [`QUEUED_SAMPLES`] frames of a
//! publish-subscribe channel that the link has not taken yet; with more, it
//! stops reading, the socket's buffers fill and the peer's writes block, back
//! to the publisher on the far side. Event channels (a few bytes per
//! notification) are never held back, so a wait on one direction cannot
//! block the other.
//!
//! **Nothing dropped silently.** A frame is sent only on a channel the peer
//! has opened (`OPEN` travels ahead of every frame on the same stream); a
//! sample for a channel the peer has not opened, the only case in which one
//! is not sent, is counted ([`Counters::unopened`]) and reported.
//!
//! **One frame per channel per propagation.** `Channel::receive` hands out
//! at most one frame before it answers `None` once: the link publishes what
//! it ingests into the local system on a port whose own subscriber it drains
//! once per propagation, and a lossless publisher would block on that
//! subscriber's full queue if a burst were ingested at once.

use iceoryx2_bb_elementary::generation::Generation;
use iceoryx2_link_backend::service_description::{ServiceDescriptor, ServiceTypes};
use iceoryx2_link_carrier::{Announcement, Carrier, Channel, Frame, Offer, PeerId};
use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Frames of one publish-subscribe channel the reader holds before it stops
/// reading the socket (backpressure).
pub const QUEUED_SAMPLES: usize = 4;
/// The protocol name and version in `HELLO`.
pub const PROTOCOL: &str = "sph-lcs-tunnel/1";
/// Longest message body accepted, 4 GiB (a frame of 38 M particle records
/// of 112 bytes): a corrupt length is refused instead of allocated.
pub const MAX_BODY: u64 = 1 << 32;

const HELLO: u8 = 0;
const OFFER: u8 = 1;
const WITHDRAW: u8 = 2;
const OPEN: u8 = 3;
const FRAME: u8 = 4;
const BYE: u8 = 5;

/// Why the carrier failed or ended.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CarrierError {
    /// Binding, accepting or connecting failed.
    #[error("tunnel connection {addr}: {detail}")]
    Connect {
        /// The address.
        addr: String,
        /// What the OS said.
        detail: String,
    },
    /// The peer does not speak this protocol.
    #[error("tunnel peer at {addr} is not an sph-lcs tunnel ({detail})")]
    Handshake {
        /// The peer's address.
        addr: String,
        /// What was wrong.
        detail: String,
    },
    /// The connection ended: the peer closed it (`BYE`) or it was lost.
    #[error("{0}")]
    Closed(Closed),
    /// Writing to the socket failed.
    #[error("tunnel write: {0}")]
    Write(String),
    /// A descriptor could not be encoded.
    #[error("tunnel offer: {0}")]
    Encode(String),
}

/// How the connection ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Closed {
    /// The peer said `BYE` and closed the connection.
    ByPeer,
    /// The connection broke (the peer died, or the network): the reason.
    Lost(String),
    /// This side closed it ([`CarrierStatus::close`]).
    Here,
}

impl std::fmt::Display for Closed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Closed::ByPeer => write!(f, "the tunnel's peer closed the connection"),
            Closed::Lost(why) => write!(f, "the tunnel's connection was lost: {why}"),
            Closed::Here => write!(f, "the tunnel closed its connection"),
        }
    }
}

/// What crossed the connection (for the tunnel's summary and the
/// throughput figures).
#[derive(Debug, Default)]
pub struct Counters {
    /// Frames sent to the peer.
    pub frames_out: AtomicU64,
    /// Frame bytes sent.
    pub bytes_out: AtomicU64,
    /// Frames received from the peer and handed to the link.
    pub frames_in: AtomicU64,
    /// Frame bytes received.
    pub bytes_in: AtomicU64,
    /// Samples not sent because the peer had not opened their channel.
    pub unopened: AtomicU64,
    /// Notifications not sent because the peer had not opened their channel
    /// (as a notification with no listener; the ready handshake repeats
    /// its own).
    pub unopened_events: AtomicU64,
}

/// A snapshot of [`Counters`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Traffic {
    /// Frames sent.
    pub frames_out: u64,
    /// Bytes sent.
    pub bytes_out: u64,
    /// Frames received.
    pub frames_in: u64,
    /// Bytes received.
    pub bytes_in: u64,
    /// Samples not sent (channel not opened by the peer).
    pub unopened: u64,
    /// Notifications not sent (channel not opened by the peer).
    pub unopened_events: u64,
}

#[derive(Default)]
struct State {
    /// The peer's offers by service hash.
    offers: BTreeMap<String, ServiceDescriptor>,
    /// Moves on every change of `offers`.
    generation: u64,
    /// Channels the peer has opened.
    peer_open: HashSet<String>,
    /// Channels this side opened, true for publish-subscribe ones.
    open: HashMap<String, bool>,
    /// Received frames not yet taken, by channel.
    queues: HashMap<String, VecDeque<Vec<u8>>>,
    closed: Option<Closed>,
}

struct Shared {
    state: Mutex<State>,
    /// Signalled when a queue shrinks or the connection ends.
    space: Condvar,
    writer: Mutex<TcpStream>,
    counters: Counters,
    peer: PeerId,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock leaves plain data behind: keep going.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn closed(&self) -> Option<Closed> {
        self.lock().closed.clone()
    }

    fn send(&self, tag: u8, key: &str, body: &[&[u8]]) -> Result<(), CarrierError> {
        if let Some(c) = self.closed() {
            return Err(CarrierError::Closed(c));
        }
        let len: usize = body.iter().map(|b| b.len()).sum();
        let mut head = Vec::with_capacity(11 + key.len());
        head.push(tag);
        head.extend_from_slice(&(key.len() as u16).to_le_bytes());
        head.extend_from_slice(key.as_bytes());
        head.extend_from_slice(&(len as u64).to_le_bytes());
        let mut w = self.writer.lock().unwrap_or_else(|e| e.into_inner());
        let mut write = || -> std::io::Result<()> {
            w.write_all(&head)?;
            for b in body {
                w.write_all(b)?;
            }
            Ok(())
        };
        write().map_err(|e| CarrierError::Write(e.to_string()))
    }
}

/// A handle on a carrier's connection that outlives its move into the
/// tunnel: how it ended, what crossed it, and the clean close.
#[derive(Clone)]
pub struct CarrierStatus(Arc<Shared>);

impl CarrierStatus {
    /// `Some` once the connection has ended.
    pub fn closed(&self) -> Option<Closed> {
        self.0.closed()
    }

    /// What crossed so far.
    pub fn traffic(&self) -> Traffic {
        let c = &self.0.counters;
        Traffic {
            frames_out: c.frames_out.load(Ordering::Relaxed),
            bytes_out: c.bytes_out.load(Ordering::Relaxed),
            frames_in: c.frames_in.load(Ordering::Relaxed),
            bytes_in: c.bytes_in.load(Ordering::Relaxed),
            unopened: c.unopened.load(Ordering::Relaxed),
            unopened_events: c.unopened_events.load(Ordering::Relaxed),
        }
    }

    /// Say `BYE` and close: the peer ends cleanly instead of reporting a
    /// lost connection.
    pub fn close(&self) {
        let _ = self.0.send(BYE, "", &[]);
        {
            let mut st = self.0.lock();
            if st.closed.is_none() {
                st.closed = Some(Closed::Here);
            }
        }
        // The reader stops waiting for queue space and ends.
        self.0.space.notify_all();
        let w = self.0.writer.lock().unwrap_or_else(|e| e.into_inner());
        let _ = w.shutdown(std::net::Shutdown::Both);
    }
}

/// The carrier: one TCP connection to the one peer.
pub struct TcpCarrier {
    shared: Arc<Shared>,
}

impl TcpCarrier {
    /// Listen on `addr` and take the first peer that connects within
    /// `timeout`.
    pub fn listen(addr: SocketAddr, timeout: Duration) -> Result<Self, CarrierError> {
        let err = |e: std::io::Error| CarrierError::Connect {
            addr: addr.to_string(),
            detail: e.to_string(),
        };
        let listener = TcpListener::bind(addr).map_err(err)?;
        Self::accept(listener, timeout)
    }

    /// Take the first peer that connects to `listener` within `timeout`.
    pub fn accept(listener: TcpListener, timeout: Duration) -> Result<Self, CarrierError> {
        let addr = listener
            .local_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        let err = |e: std::io::Error| CarrierError::Connect {
            addr: addr.clone(),
            detail: e.to_string(),
        };
        listener.set_nonblocking(true).map_err(err)?;
        let start = Instant::now();
        let stream = loop {
            match listener.accept() {
                Ok((s, _)) => break s,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if start.elapsed() > timeout {
                        return Err(CarrierError::Connect {
                            addr,
                            detail: format!("no peer connected within {} s", timeout.as_secs()),
                        });
                    }
                    if sph_wire::transport::stop_requested() {
                        return Err(CarrierError::Connect {
                            addr,
                            detail: "interrupted while waiting for the peer".into(),
                        });
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
                Err(e) => return Err(err(e)),
            }
        };
        stream.set_nonblocking(false).map_err(err)?;
        Self::start(stream)
    }

    /// Connect to the peer listening on `addr`, retrying for `timeout`.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, CarrierError> {
        let start = Instant::now();
        loop {
            match TcpStream::connect_timeout(&addr, Duration::from_secs(1)) {
                Ok(s) => return Self::start(s),
                Err(e) => {
                    if start.elapsed() > timeout || sph_wire::transport::stop_requested() {
                        return Err(CarrierError::Connect {
                            addr: addr.to_string(),
                            detail: e.to_string(),
                        });
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        }
    }

    fn start(stream: TcpStream) -> Result<Self, CarrierError> {
        let addr = stream
            .peer_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        let io = |e: std::io::Error| CarrierError::Connect {
            addr: addr.clone(),
            detail: e.to_string(),
        };
        stream.set_nodelay(true).map_err(io)?;
        let mut reader = stream.try_clone().map_err(io)?;
        let me = own_peer_id();
        // HELLO both ways, then the reader thread.
        let mut hello = Vec::new();
        hello.push(HELLO);
        hello.extend_from_slice(&(PROTOCOL.len() as u16).to_le_bytes());
        hello.extend_from_slice(PROTOCOL.as_bytes());
        hello.extend_from_slice(&(PeerId::LENGTH as u64).to_le_bytes());
        hello.extend_from_slice(me.as_bytes());
        (&stream).write_all(&hello).map_err(io)?;
        reader
            .set_read_timeout(Some(Duration::from_secs(10)))
            .map_err(io)?;
        let bad = |detail: String| CarrierError::Handshake {
            addr: addr.clone(),
            detail,
        };
        let (tag, key, body) = read_message(&mut reader).map_err(|e| bad(e.to_string()))?;
        if tag != HELLO || key != PROTOCOL || body.len() != PeerId::LENGTH {
            return Err(bad(format!("first message: tag {tag}, key {key:?}")));
        }
        let mut id = [0u8; PeerId::LENGTH];
        id.copy_from_slice(&body);
        reader.set_read_timeout(None).map_err(io)?;
        let shared = Arc::new(Shared {
            state: Mutex::new(State::default()),
            space: Condvar::new(),
            writer: Mutex::new(stream),
            counters: Counters::default(),
            peer: PeerId::new(id),
        });
        let s = shared.clone();
        std::thread::Builder::new()
            .name("tunnel-reader".into())
            .spawn(move || read_loop(&s, &mut reader))
            .map_err(io)?;
        Ok(Self { shared })
    }

    /// The handle to keep once the carrier is moved into the tunnel.
    pub fn status(&self) -> CarrierStatus {
        CarrierStatus(self.shared.clone())
    }
}

/// 16 bytes that differ between processes and runs: pid, time, address.
fn own_peer_id() -> PeerId {
    let mut id = [0u8; PeerId::LENGTH];
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    id[..4].copy_from_slice(&std::process::id().to_le_bytes());
    id[4..12].copy_from_slice(&nanos.to_le_bytes());
    let here = &id as *const _ as usize as u32;
    id[12..].copy_from_slice(&here.to_le_bytes());
    PeerId::new(id)
}

fn read_message(r: &mut impl Read) -> std::io::Result<(u8, String, Vec<u8>)> {
    let mut tag = [0u8; 1];
    r.read_exact(&mut tag)?;
    let mut kl = [0u8; 2];
    r.read_exact(&mut kl)?;
    let mut key = vec![0u8; u16::from_le_bytes(kl) as usize];
    r.read_exact(&mut key)?;
    let mut bl = [0u8; 8];
    r.read_exact(&mut bl)?;
    let len = u64::from_le_bytes(bl);
    if len > MAX_BODY {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("a message of {len} bytes (limit {MAX_BODY})"),
        ));
    }
    let mut body = vec![0u8; len as usize];
    r.read_exact(&mut body)?;
    let key = String::from_utf8(key)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "a key not UTF-8"))?;
    Ok((tag[0], key, body))
}

fn read_loop(shared: &Shared, r: &mut TcpStream) {
    let end = loop {
        let (tag, key, body) = match read_message(r) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break Closed::Lost(
                "the peer's end closed without a goodbye (its tunnel died, or the network dropped)"
                    .into(),
            ),
            Err(e) => break Closed::Lost(e.to_string()),
        };
        let mut st = shared.lock();
        match tag {
            OFFER => match serde_json::from_slice::<ServiceDescriptor>(&body) {
                Ok(d) => {
                    st.offers.insert(key, d);
                    st.generation += 1;
                }
                Err(e) => break Closed::Lost(format!("an offer that does not parse: {e}")),
            },
            WITHDRAW => {
                st.offers.remove(&key);
                st.generation += 1;
            }
            OPEN => {
                st.peer_open.insert(key);
            }
            FRAME => {
                let bounded = st.open.get(&key).copied().unwrap_or(true);
                while bounded
                    && st.closed.is_none()
                    && st.queues.get(&key).map_or(0, VecDeque::len) >= QUEUED_SAMPLES
                {
                    st = shared
                        .space
                        .wait_timeout(st, Duration::from_millis(100))
                        .unwrap_or_else(|e| e.into_inner())
                        .0;
                }
                if st.closed.is_some() {
                    return;
                }
                st.queues.entry(key).or_default().push_back(body);
            }
            BYE => break Closed::ByPeer,
            other => break Closed::Lost(format!("an unknown message (tag {other})")),
        }
    };
    let mut st = shared.lock();
    if st.closed.is_none() {
        st.closed = Some(end);
    }
    drop(st);
    shared.space.notify_all();
}

impl Carrier for TcpCarrier {
    type AnnouncementError = CarrierError;
    type ListError = CarrierError;
    type ChannelError = CarrierError;
    type Channel = TcpChannel;

    fn announce(&mut self, announcement: Announcement) -> Result<(), CarrierError> {
        match announcement {
            Announcement::Offered { descriptor } => {
                let body = serde_json::to_vec(&descriptor)
                    .map_err(|e| CarrierError::Encode(e.to_string()))?;
                self.shared.send(OFFER, descriptor.hash.as_str(), &[&body])
            }
            Announcement::Withdrawn { hash } => self.shared.send(WITHDRAW, hash.as_str(), &[]),
        }
    }

    fn generation(&self) -> Generation {
        Generation::At(self.shared.lock().generation)
    }

    fn offers(&self, callback: &mut dyn FnMut(Offer)) -> Result<(), CarrierError> {
        let offers: Vec<ServiceDescriptor> = {
            let st = self.shared.lock();
            if let Some(Closed::Lost(why)) = &st.closed {
                return Err(CarrierError::Closed(Closed::Lost(why.clone())));
            }
            st.offers.values().cloned().collect()
        };
        for descriptor in offers {
            callback(Offer {
                peer: self.shared.peer,
                descriptor,
            });
        }
        Ok(())
    }

    fn open_channel(&mut self, descriptor: &ServiceDescriptor) -> Result<TcpChannel, CarrierError> {
        let key = descriptor.hash.as_str().to_string();
        let pubsub = matches!(descriptor.types, ServiceTypes::PublishSubscribe(_));
        self.shared.lock().open.insert(key.clone(), pubsub);
        self.shared.send(OPEN, &key, &[])?;
        Ok(TcpChannel {
            shared: self.shared.clone(),
            key,
            pubsub,
            handed: false,
        })
    }
}

/// One bridged service's frames on the connection.
pub struct TcpChannel {
    shared: Arc<Shared>,
    key: String,
    /// A publish-subscribe channel (else an event channel).
    pubsub: bool,
    /// A frame was handed out by the last `receive`: the next one answers
    /// `None` (one frame per propagation).
    handed: bool,
}

impl Channel for TcpChannel {
    type Error = CarrierError;

    fn send(&mut self, frame: Frame<'_>) -> Result<(), CarrierError> {
        let open = {
            let st = self.shared.lock();
            if let Some(c) = &st.closed {
                return Err(CarrierError::Closed(c.clone()));
            }
            st.peer_open.contains(&self.key)
        };
        let c = &self.shared.counters;
        if !open {
            let n = if self.pubsub {
                &c.unopened
            } else {
                &c.unopened_events
            };
            n.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        self.shared
            .send(FRAME, &self.key, &[frame.header, frame.payload])?;
        c.frames_out.fetch_add(1, Ordering::Relaxed);
        c.bytes_out.fetch_add(
            (frame.header.len() + frame.payload.len()) as u64,
            Ordering::Relaxed,
        );
        Ok(())
    }

    fn receive<R>(&mut self, on_frame: impl FnOnce(&[u8]) -> R) -> Result<Option<R>, CarrierError> {
        if self.handed {
            self.handed = false;
            return Ok(None);
        }
        let bytes = {
            let mut st = self.shared.lock();
            let b = st.queues.get_mut(&self.key).and_then(VecDeque::pop_front);
            if b.is_none() {
                if let Some(Closed::Lost(why)) = &st.closed {
                    return Err(CarrierError::Closed(Closed::Lost(why.clone())));
                }
            }
            b
        };
        let Some(bytes) = bytes else {
            return Ok(None);
        };
        self.shared.space.notify_all();
        self.handed = true;
        let c = &self.shared.counters;
        c.frames_in.fetch_add(1, Ordering::Relaxed);
        c.bytes_in.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        Ok(Some(on_frame(&bytes)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::service::service_hash::ServiceHash;
    use iceoryx2::service::service_name::ServiceName;
    use iceoryx2::service::static_config::message_type_details::TypeVariant;
    use iceoryx2_link_backend::service_description::{PublishSubscribeTypes, TypeDescription};

    /// Two carriers joined on 127.0.0.1 (a free port).
    fn pair() -> (TcpCarrier, TcpCarrier) {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let addr = listener.local_addr().expect("addr");
        let server = std::thread::spawn(move || {
            TcpCarrier::accept(listener, Duration::from_secs(10)).expect("accept")
        });
        let client = TcpCarrier::connect(addr, Duration::from_secs(10)).expect("connect");
        (server.join().expect("server"), client)
    }

    fn descriptor(name: &str, hash: &str, pubsub: bool) -> ServiceDescriptor {
        let t = |n: &str, size| TypeDescription {
            variant: TypeVariant::FixedSize,
            type_name: n.into(),
            size,
            alignment: 1,
        };
        ServiceDescriptor {
            name: ServiceName::new(name).expect("name"),
            hash: ServiceHash::try_from(hash).expect("hash"),
            types: if pubsub {
                ServiceTypes::PublishSubscribe(PublishSubscribeTypes {
                    payload: t("u8x3", 3),
                    user_header: t("u8x2", 2),
                })
            } else {
                ServiceTypes::Event
            },
        }
    }

    fn offers(c: &TcpCarrier) -> Vec<String> {
        let mut v = Vec::new();
        c.offers(&mut |o| v.push(o.descriptor.name.to_string()))
            .expect("offers");
        v
    }

    /// Wait (bounded) until `f` holds.
    fn eventually(what: &str, mut f: impl FnMut() -> bool) {
        let t = Instant::now();
        while !f() {
            assert!(t.elapsed() < Duration::from_secs(10), "{what}");
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    #[test]
    fn offers_cross_in_order_and_the_generation_moves_only_with_them() {
        let (mut a, b) = pair();
        let g0 = b.generation();
        let d = descriptor("sph-lcs/frames", "h1", true);
        a.announce(Announcement::Offered {
            descriptor: d.clone(),
        })
        .expect("offer");
        eventually("the offer arrives", || offers(&b) == ["sph-lcs/frames"]);
        let g1 = b.generation();
        assert!(!g1.unchanged_since(g0));
        assert!(b.generation().unchanged_since(g1), "holds still");
        assert!(offers(&a).is_empty(), "a side does not list its own offers");
        a.announce(Announcement::Withdrawn { hash: d.hash })
            .expect("withdraw");
        eventually("the withdrawal arrives", || offers(&b).is_empty());
    }

    #[test]
    fn frames_arrive_unchanged_in_order_one_per_propagation_and_only_on_opened_channels() {
        let (mut a, mut b) = pair();
        let d = descriptor("sph-lcs/frames", "h2", true);
        let mut tx = a.open_channel(&d).expect("open a");
        // b has not opened it: a frame is not sent, and counted.
        tx.send(Frame {
            header: &[9, 9],
            payload: &[9, 9, 9],
        })
        .expect("send");
        assert_eq!(a.status().traffic().unopened, 1);
        let mut rx = b.open_channel(&d).expect("open b");
        eventually("b's OPEN reaches a", || {
            a.shared.lock().peer_open.contains("h2")
        });
        for k in 0..3u8 {
            tx.send(Frame {
                header: &[k, k],
                payload: &[k, 1, 2],
            })
            .expect("send");
        }
        let mut got = Vec::new();
        eventually("three frames", || {
            if let Some(f) = rx.receive(|bytes| bytes.to_vec()).expect("receive") {
                got.push(f);
                // One frame per propagation: the next call ends it.
                assert_eq!(rx.receive(|b| b.to_vec()).expect("receive"), None);
            }
            got.len() == 3
        });
        assert_eq!(
            got,
            vec![
                vec![0, 0, 0, 1, 2],
                vec![1, 1, 1, 1, 2],
                vec![2, 2, 2, 1, 2]
            ]
        );
        let t = b.status().traffic();
        assert_eq!((t.frames_in, t.bytes_in), (3, 15));
    }

    #[test]
    fn a_publish_subscribe_channel_holds_back_the_socket_past_its_queue() {
        let (mut a, mut b) = pair();
        let d = descriptor("sph-lcs/frames", "h3", true);
        let mut tx = a.open_channel(&d).expect("open a");
        let _rx = b.open_channel(&d).expect("open b");
        eventually("b's OPEN reaches a", || {
            a.shared.lock().peer_open.contains("h3")
        });
        // 1 MB frames: the socket's buffers hold a few; the reader takes
        // QUEUED_SAMPLES and then stops reading, so the sender blocks.
        let big = vec![7u8; 1 << 20];
        let sender = std::thread::spawn(move || {
            for _ in 0..64 {
                if tx
                    .send(Frame {
                        header: &[0, 0],
                        payload: &big,
                    })
                    .is_err()
                {
                    break;
                }
            }
            tx
        });
        let queued = || b.shared.lock().queues.get("h3").map_or(0, VecDeque::len);
        eventually("the reader fills its queue", || queued() >= QUEUED_SAMPLES);
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(
            queued(),
            QUEUED_SAMPLES,
            "the reader holds no more than this"
        );
        assert!(!sender.is_finished(), "the sender is held back");
        // Closing ends the wait instead of hanging.
        b.status().close();
        drop(b);
        drop(_rx);
        let _ = sender.join();
    }

    #[test]
    fn a_goodbye_and_a_vanished_peer_end_the_connection_differently() {
        let (a, b) = pair();
        a.status().close();
        eventually("BYE", || b.status().closed() == Some(Closed::ByPeer));
        let (a, b) = pair();
        // Dropping every handle without BYE: the socket closes (EOF).
        let w = a.shared.writer.lock().expect("writer");
        let _ = w.shutdown(std::net::Shutdown::Both);
        drop(w);
        eventually("lost", || {
            matches!(b.status().closed(), Some(Closed::Lost(_)))
        });
        let mut sink = Vec::new();
        assert!(matches!(
            b.offers(&mut |o| sink.push(o)),
            Err(CarrierError::Closed(Closed::Lost(_)))
        ));
    }

    #[test]
    fn a_peer_that_is_not_a_tunnel_is_refused() {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let addr = listener.local_addr().expect("addr");
        let t = std::thread::spawn(move || {
            let (mut s, _) = listener.accept().expect("accept");
            let _ = s.write_all(b"HTTP/1.1 200 OK\r\n\r\n");
            std::thread::sleep(Duration::from_millis(200));
        });
        let e = TcpCarrier::connect(addr, Duration::from_secs(5))
            .err()
            .expect("refused");
        assert!(matches!(e, CarrierError::Handshake { .. }), "{e}");
        let _ = t.join();
    }
}
