//! `tunnel --prefix P --listen PORT | --connect HOST:PORT`: a run's services
//! across two hosts over iceoryx2's link and tunnel.
use clap::Parser;
use sph_tunnel::{Ending, Endpoint, TunnelOptions};
use std::process::ExitCode;
use std::time::Duration;

/// Bridge one run's iceoryx2 services between this host and another
/// (iceoryx2's link and tunnel over one TCP connection).
///
/// Run one tunnel on each host, in the run's prefix there: one listens,
/// the other connects. Only the streams named cross, with their ready
/// services. Nothing listens but the address given to --listen; a bare port
/// is 127.0.0.1.
#[derive(Parser, Debug)]
#[command(version)]
struct Cli {
    /// The run's iceoryx2 prefix on this host (launch prints it; the solver's
    /// --ipc-prefix).
    #[arg(long)]
    prefix: String,
    /// Listen on this address (a bare PORT is 127.0.0.1:PORT; 0 picks a free
    /// port) and take the first peer. Prints `tunnel listening ADDR` on stderr.
    #[arg(long, conflicts_with = "connect", required_unless_present = "connect")]
    listen: Option<String>,
    /// Connect to the peer tunnel listening at HOST:PORT.
    #[arg(long)]
    connect: Option<String>,
    /// The streams that cross, comma-separated: frames, bodies, probes,
    /// counts, ftle-backward, ftle-forward.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "frames,bodies,probes,counts"
    )]
    streams: Vec<String>,
    /// Seconds to wait for the peer.
    #[arg(long, default_value_t = 60.0)]
    timeout: f64,
    /// Republish the run's streams (and this side's FTLE) in this second
    /// prefix for viewers, lossy: a stopped viewer there never holds the
    /// run back. Launch gives it on the attaching side with --live or
    /// --foxglove.
    #[arg(long)]
    relay: Option<String>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tunnel: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> Result<(), String> {
    let address = |t: &str| sph_tunnel::parse_address(t);
    let endpoint = match (&cli.listen, &cli.connect) {
        (Some(l), _) => Endpoint::Listen(address(l)?),
        (None, Some(c)) => Endpoint::Connect(address(c)?),
        (None, None) => return Err("give --listen PORT or --connect HOST:PORT".into()),
    };
    if !(cli.timeout.is_finite() && cli.timeout > 0.0) {
        return Err(format!(
            "--timeout {} must be a positive number of seconds",
            cli.timeout
        ));
    }
    let streams = cli
        .streams
        .iter()
        .map(|s| sph_tunnel::stream_named(s.trim()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    let opts = TunnelOptions {
        prefix: cli.prefix.clone(),
        endpoint,
        streams,
        connect_timeout: Duration::from_secs_f64(cli.timeout),
        relay: cli.relay.clone(),
    };
    if let Some(r) = &cli.relay {
        // Refuse a bad prefix before connecting.
        sph_wire::iceoryx_config(r).map_err(|e| format!("--relay: {e}"))?;
        if *r == cli.prefix {
            return Err("--relay must name another prefix than --prefix".into());
        }
    }
    let summary = sph_tunnel::run(
        &opts,
        |addr| {
            eprintln!("tunnel listening {addr}");
        },
        || {
            eprintln!("tunnel connected");
        },
    )
    .map_err(|e| e.to_string())?;
    match &summary.relay {
        Some(Ok(r)) => eprintln!(
            "tunnel: the viewers' relay passed on {} frames and {} stream ends",
            r.frames, r.ended
        ),
        Some(Err(e)) => eprintln!("tunnel: the viewers' relay stopped early: {e}"),
        None => {}
    }
    let t = summary.traffic;
    let how = match summary.ending {
        Ending::Stopped => "stopped",
        Ending::PeerClosed => "the peer closed",
    };
    eprintln!(
        "tunnel done ({how}) after {:.1} s: sent {} frames ({:.1} MB), received {} frames ({:.1} MB){}",
        summary.connected_s,
        t.frames_out,
        t.bytes_out as f64 / 1e6,
        t.frames_in,
        t.bytes_in as f64 / 1e6,
        if t.unopened > 0 {
            format!(
                "; {} samples NOT sent: the peer had not opened their stream",
                t.unopened
            )
        } else {
            String::new()
        }
    );
    Ok(())
}
