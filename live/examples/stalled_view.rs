//! A live-view subscriber that connects to every stream of a run and never
//! reads (for `live/bench/stalled_ratio.sh`): `stalled_view PREFIX`. Ends on
//! SIGINT/SIGTERM.
use sph_wire::{FtleRecord, ParticleRecord, Stream, StreamSubscriber, SubscriberRole, WireNode};
use std::time::Duration;

fn main() -> Result<(), sph_wire::WireError> {
    let prefix = std::env::args().nth(1).unwrap_or_default();
    let node = WireNode::create(&prefix, "stalled-view")?;
    let role = SubscriberRole::LiveView(3);
    let mut p = StreamSubscriber::<ParticleRecord>::create(&node, Stream::Frames, role)?;
    let mut b = StreamSubscriber::<FtleRecord>::create(&node, Stream::FtleBackward, role)?;
    let mut f = StreamSubscriber::<FtleRecord>::create(&node, Stream::FtleForward, role)?;
    while !sph_wire::stop_requested() {
        // Connect (handshake) but never receive.
        p.try_ready()?;
        b.try_ready()?;
        f.try_ready()?;
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}
