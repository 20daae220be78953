//! `frame-sink --ipc-prefix P`: a lossless subscriber of a run's particle
//! frames that only counts them (role `Other(0)`), for the tunnel's
//! throughput benchmark (`tunnel/bench.sh`): it reads every record (a
//! checksum of ids and x), and prints the frames, the bytes and the seconds
//! from the first frame to the end marker, so the transport is measured
//! without a recorder's writing.
use clap::Parser;
use sph_wire::{ParticleRecord, Received, Stream, StreamSubscriber, SubscriberRole, WireNode};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Cli {
    #[arg(long)]
    ipc_prefix: String,
    /// Seconds to wait for the publisher.
    #[arg(long, default_value_t = 60.0)]
    ready_timeout: f64,
}

fn main() -> ExitCode {
    let c = Cli::parse();
    match run(&c) {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("frame-sink: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(c: &Cli) -> Result<String, sph_wire::WireError> {
    let node = WireNode::create(&c.ipc_prefix, "subscriber-0")?;
    let mut sub: StreamSubscriber<ParticleRecord> =
        StreamSubscriber::create(&node, Stream::Frames, SubscriberRole::Other(0))?;
    sub.wait_ready(Duration::from_secs_f64(c.ready_timeout.max(0.0)))?;
    let (mut frames, mut bytes, mut first, mut sum) = (0u64, 0u64, None::<Instant>, 0u64);
    loop {
        match sub.next(Duration::from_secs(60))? {
            Received::Frame(s) => {
                first.get_or_insert_with(Instant::now);
                frames += 1;
                // Read every record, as a consumer does (a zero-copy frame
                // that is never touched would cost nothing).
                for r in s.payload() {
                    sum = sum.wrapping_add(r.id).wrapping_add(r.pos[0].to_bits());
                }
                bytes += std::mem::size_of_val(s.payload()) as u64;
            }
            Received::End { frames_sent, .. } => {
                let secs = first.map_or(0.0, |t| t.elapsed().as_secs_f64());
                return Ok(format!(
                    "frame-sink: {frames} frames of {frames_sent} sent, {:.1} MB in {secs:.3} s from the first frame: {:.1} MB/s, {:.2} frames/s (checksum {sum:x})",
                    bytes as f64 / 1e6,
                    bytes as f64 / 1e6 / secs.max(1e-9),
                    (frames.saturating_sub(1)) as f64 / secs.max(1e-9)
                ));
            }
            Received::PublisherLost => {
                return Err(sph_wire::WireError::PublisherTimeout("sph-lcs/frames"))
            }
            Received::Idle => {}
        }
    }
}
