//! A run's iceoryx2 services across two hosts (issue 19).
//!
//! The `tunnel` process runs iceoryx2's own link (`iceoryx2-link`) with its
//! tunnel backend (`iceoryx2-link-tunnel`) in the run's shared-memory domain on
//! each host. The two are joined by one TCP connection, the
//! [`carrier::TcpCarrier`]. The link finds the run's services on one side and
//! mirrors them on the other, with the same names, types and record layout,
//! so the solver on one host and the daemon and recorder on the other run
//! unchanged, each in its own domain.
//!
//! iceoryx2 0.10 ships the link, the tunnel and the carrier contract, but no
//! carrier (the 0.8 Zenoh tunnel crates stop at 0.8 and cannot share memory
//! with 0.10 processes). The carrier here is the framing of a TCP stream; the
//! discovery, the mirroring and the relaying of samples and notifications are
//! iceoryx2's.
//!
//! - **Only the run's services cross:** the streams named (by default the
//!   solver's: frames, bodies, probes, counts) and their ready services; the
//!   link's filter refuses everything else.
//! - **Lossless:** a mirrored service is created with the run's own settings
//!   (no overflow, [`sph_wire::transport::SUBSCRIBER_BUFFER`]), the link's
//!   publisher waits for every lossless subscriber, and the carrier holds
//!   back the socket when the far side has not taken what it received, so a
//!   slow recorder holds the solver back across the hosts, as it does on one.
//!   Frames dropped because the far side had not opened a stream are counted
//!   in the summary, never silent.
//! - **A death is reported:** the peer's `kill -9` ends the connection
//!   without a goodbye, a dead process of this side's run is found by the
//!   liveness scan, and the tunnel exits with an error naming which. The
//!   processes on either side see the tunnel's node die or go and fail as
//!   they do when a local peer dies.

pub mod carrier;
pub mod relay;

pub use carrier::{CarrierError, CarrierStatus, Closed, TcpCarrier, Traffic};

use iceoryx2::prelude::*;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use sph_wire::transport::{self, Stream, TUNNEL_NODE};
use sph_wire::WireError;
use std::net::{SocketAddr, TcpListener};
use std::time::{Duration, Instant};

/// How often the link looks for new and withdrawn services.
pub const DISCOVERY_PERIOD: Duration = Duration::from_millis(20);
/// How often the tunnel scans its side of the run for dead processes.
pub const LIVENESS_PERIOD: Duration = Duration::from_millis(200);
/// Sleep between propagations when nothing crossed.
const IDLE: Duration = Duration::from_micros(300);

/// Which end of the connection this tunnel is.
#[derive(Debug, Clone)]
pub enum Endpoint {
    /// Listen on the address and take the first peer.
    Listen(SocketAddr),
    /// Connect to a listening peer.
    Connect(SocketAddr),
}

/// What a tunnel runs.
#[derive(Debug, Clone)]
pub struct TunnelOptions {
    /// The run's iceoryx2 prefix on this host.
    pub prefix: String,
    /// Listen or connect.
    pub endpoint: Endpoint,
    /// The streams that cross (with their ready services).
    pub streams: Vec<Stream>,
    /// How long to wait for the peer.
    pub connect_timeout: Duration,
    /// Republish the run's streams for viewers in this prefix, lossy
    /// ([`relay`]); the attaching side's live view and Foxglove bridge
    /// subscribe there.
    pub relay: Option<String>,
}

/// The streams a tunnel carries by default: the solver's.
pub const SOLVER_STREAMS: [Stream; 4] = [
    Stream::Frames,
    Stream::Bodies,
    Stream::Probes,
    Stream::Counts,
];

/// Why a tunnel stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum TunnelError {
    /// The run's iceoryx2 configuration or the tunnel's node.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// Connecting, or the connection.
    #[error(transparent)]
    Carrier(#[from] CarrierError),
    /// A process of this side of the run died (its iceoryx2 node is dead).
    #[error("a process of the run on this side died (a dead iceoryx2 node in prefix {0}): the tunnel stops so that the far side sees it")]
    LocalPeerDied(String),
    /// An iceoryx2 call failed.
    #[error("tunnel: iceoryx2 {0}")]
    Iceoryx(String),
    /// A stream name that is not one of the run's.
    #[error(
        "unknown stream {0:?}: use frames, bodies, probes, counts, ftle-backward or ftle-forward"
    )]
    UnknownStream(String),
}

/// How a tunnel ended without an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// SIGINT or SIGTERM: it said goodbye to the peer.
    Stopped,
    /// The peer said goodbye.
    PeerClosed,
}

/// What a tunnel did.
#[derive(Debug, Clone)]
pub struct TunnelSummary {
    /// How it ended.
    pub ending: Ending,
    /// What crossed.
    pub traffic: Traffic,
    /// Seconds connected.
    pub connected_s: f64,
    /// What the viewers' relay passed on, or why it stopped early (`None`:
    /// no relay).
    pub relay: Option<Result<relay::RelaySummary, String>>,
}

/// Every stream of a run: the solver's, then the FTLE daemon's.
pub const ALL_STREAMS: [Stream; 6] = [
    Stream::Frames,
    Stream::Bodies,
    Stream::Probes,
    Stream::Counts,
    Stream::FtleBackward,
    Stream::FtleForward,
];

/// The stream of a short name (`frames`, `ftle-backward`, ...).
pub fn stream_named(name: &str) -> Result<Stream, TunnelError> {
    ALL_STREAMS
        .into_iter()
        .find(|s| s.service_name().strip_prefix("sph-lcs/") == Some(name))
        .ok_or_else(|| TunnelError::UnknownStream(name.to_string()))
}

/// The service names a tunnel of `streams` lets across.
pub fn carried_services(streams: &[Stream]) -> Vec<String> {
    streams
        .iter()
        .flat_map(|s| [s.service_name().to_string(), s.ready_name()])
        .collect()
}

/// Connect (or accept), then bridge the run's services until a stop signal,
/// the peer's goodbye, or an error. `on_listening` is called with the bound
/// address before a listening tunnel waits for its peer (a port of 0 binds a
/// free one), `on_connected` once the peer is there.
pub fn run(
    opts: &TunnelOptions,
    on_listening: impl FnOnce(SocketAddr),
    on_connected: impl FnOnce(),
) -> Result<TunnelSummary, TunnelError> {
    let config = transport::iceoryx_config(&opts.prefix)?;
    let carrier = match opts.endpoint {
        Endpoint::Listen(addr) => {
            let listener = TcpListener::bind(addr).map_err(|e| CarrierError::Connect {
                addr: addr.to_string(),
                detail: e.to_string(),
            })?;
            on_listening(listener.local_addr().unwrap_or(addr));
            TcpCarrier::accept(listener, opts.connect_timeout)?
        }
        Endpoint::Connect(addr) => TcpCarrier::connect(addr, opts.connect_timeout)?,
    };
    on_connected();
    // The relay starts after the connection, so that a tunnel that never
    // connects leaves no second prefix behind.
    let relay = opts
        .relay
        .as_ref()
        .map(|to| relay::spawn(opts.prefix.clone(), to.clone()));
    let status = carrier.status();
    let name = NodeName::new(TUNNEL_NODE).map_err(|e| TunnelError::Iceoryx(format!("{e:?}")))?;
    let node = NodeBuilder::new()
        .name(&name)
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| TunnelError::Iceoryx(format!("node create: {e:?}")))?;
    let data = transport::data_notifier(&node)?;
    let carried = carried_services(&opts.streams);
    let mut link = Link::new(node, Tunnel::new(carrier, &config))
        .with_filter(move |n: &ServiceName| carried.iter().any(|c| c.as_str() == n.as_str()));
    let start = Instant::now();
    let (mut last_discovery, mut last_liveness) = (None::<Instant>, Instant::now());
    let result = loop {
        if transport::stop_requested() {
            status.close();
            break Ok(Ending::Stopped);
        }
        match status.closed() {
            Some(Closed::ByPeer) => break Ok(Ending::PeerClosed),
            Some(Closed::Here) => break Ok(Ending::Stopped),
            Some(lost @ Closed::Lost(_)) => break Err(CarrierError::Closed(lost).into()),
            None => {}
        }
        if last_discovery.is_none_or(|t| t.elapsed() >= DISCOVERY_PERIOD) {
            // A failed discovery leaves the link usable; a lost connection
            // is caught above on the next turn.
            let _ = link.discover();
            last_discovery = Some(Instant::now());
        }
        let before = status.traffic();
        let _ = link.propagate();
        let after = status.traffic();
        if after.frames_in > before.frames_in {
            let _ = data.notify();
        }
        if last_liveness.elapsed() >= LIVENESS_PERIOD {
            last_liveness = Instant::now();
            if link.node().try_cleanup_dead_nodes().cleanups > 0
                || transport::any_dead_node(&config)
            {
                status.close();
                break Err(TunnelError::LocalPeerDied(opts.prefix.clone()));
            }
        }
        if after == before {
            std::thread::sleep(IDLE);
        }
    };
    let relay = relay.map(|(stop, h)| {
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        match h.join() {
            Ok(r) => r.map_err(|e| e.to_string()),
            Err(_) => Err("the relay thread panicked".to_string()),
        }
    });
    let ending = result?;
    Ok(TunnelSummary {
        ending,
        traffic: status.traffic(),
        connected_s: start.elapsed().as_secs_f64(),
        relay,
    })
}

/// The address a `--listen`/`--connect` value names: `PORT` alone is
/// loopback (`127.0.0.1:PORT`), the default; `HOST:PORT` is resolved (its
/// first address) and an IP address taken as given.
pub fn parse_address(text: &str) -> Result<SocketAddr, String> {
    use std::net::ToSocketAddrs;
    if let Ok(port) = text.parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    if let Ok(a) = text.parse::<SocketAddr>() {
        return Ok(a);
    }
    let bad = || {
        format!(
            "{text:?} is neither a port nor an address such as 127.0.0.1:7447, [::1]:7447 or HOST:7447"
        )
    };
    if !text.contains(':') {
        return Err(bad());
    }
    match text.to_socket_addrs() {
        Ok(mut it) => it
            .next()
            .ok_or_else(|| format!("{text:?}: the host has no address")),
        Err(e) if e.kind() == std::io::ErrorKind::InvalidInput => Err(bad()),
        Err(e) => Err(format!("{text:?}: the host does not resolve ({e})")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bare_port_is_loopback_and_a_bad_address_says_what_it_wants() {
        assert_eq!(
            parse_address("7447"),
            Ok(SocketAddr::from(([127, 0, 0, 1], 7447)))
        );
        assert_eq!(
            parse_address("10.0.0.2:9000"),
            Ok(SocketAddr::from(([10, 0, 0, 2], 9000)))
        );
        let e = parse_address("localhost:x").unwrap_err();
        assert!(e.contains("neither a port nor an address"), "{e}");
        let e = parse_address("somewhere").unwrap_err();
        assert!(e.contains("neither a port nor an address"), "{e}");
        // A host name resolves (localhost needs no network).
        let a = parse_address("localhost:7447").expect("localhost resolves");
        assert!(a.ip().is_loopback() && a.port() == 7447, "{a}");
    }

    #[test]
    fn only_the_named_streams_and_their_ready_services_cross() {
        let s = carried_services(&SOLVER_STREAMS);
        assert!(s.contains(&"sph-lcs/frames".to_string()));
        assert!(s.contains(&"sph-lcs/frames/ready".to_string()));
        assert!(!s.iter().any(|n| n.contains("ftle")), "{s:?}");
        assert!(!s.contains(&"sph-lcs/data".to_string()));
        assert_eq!(
            stream_named("ftle-backward").ok(),
            Some(Stream::FtleBackward)
        );
        assert!(matches!(
            stream_named("frame"),
            Err(TunnelError::UnknownStream(_))
        ));
    }
}
