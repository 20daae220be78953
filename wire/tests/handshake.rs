//! The ready handshake makes the lossless publisher deliver every frame even
//! when the subscriber starts after the publisher (the iceoryx2 pitfall).

use glam::DVec2;
use sph_core::FrameView;
use sph_wire::{
    ParticleRecord, PublishOptions, Received, ShmFrameSink, Stream, StreamSubscriber,
    SubscriberRole, WireNode,
};
use std::time::Duration;

fn publish(prefix: String, frames: u64) -> u64 {
    publish_and_end(prefix, frames, 64).0
}

/// Publish `frames` frames of `n` particles once one subscriber is ready,
/// then the end marker: (frames sent, subscribers that did not acknowledge
/// the end, how long the end took).
fn publish_and_end(prefix: String, frames: u64, n: usize) -> (u64, usize, Duration) {
    let mut sink = ShmFrameSink::create(&PublishOptions {
        prefix,
        expected_subscribers: 1,
        run_id: 7,
        scene_hash: 9,
        ready_timeout: Duration::from_secs(20),
    })
    .expect("handshake");
    let id: Vec<u64> = (0..n as u64).collect();
    let pos: Vec<DVec2> = (0..n).map(|i| DVec2::new(i as f64, 0.0)).collect();
    let s = vec![1.0; n];
    let fl = vec![0u32; n];
    for k in 0..frames {
        let v = FrameView {
            index: k,
            step: k,
            time: k as f64,
            dt: 1.0,
            h: 1.0,
            dx: 0.5,
            id: &id,
            pos: &pos,
            vel: &pos,
            rho: &s,
            pressure: &s,
            volume: &s,
            ref_pos: &pos,
            flags: &fl,
        };
        sink.publish(&v).expect("publish");
    }
    let t = std::time::Instant::now();
    sink.end().expect("end");
    (
        sink.frames_sent(),
        sink.stats().end_unacknowledged,
        t.elapsed(),
    )
}

#[test]
fn late_subscriber_receives_every_frame_after_the_handshake() {
    for round in 0..5 {
        let prefix = format!("hs_{}_{round}_", std::process::id());
        let p = prefix.clone();
        // The publisher starts first and sends as soon as the subscriber is ready.
        let publisher = std::thread::spawn(move || publish(p, 500));
        std::thread::sleep(Duration::from_millis(50));
        let node = WireNode::create(&prefix, "sub").expect("node");
        let mut sub = StreamSubscriber::<ParticleRecord>::create(
            &node,
            Stream::Frames,
            SubscriberRole::Other(0),
        )
        .expect("sub");
        let mut got = 0u64;
        let mut next_index = 0u64;
        let sent = loop {
            match sub.next(Duration::from_secs(10)).expect("receive") {
                Received::Frame(s) => {
                    assert_eq!(s.user_header().index, next_index, "in order, none lost");
                    assert_eq!(s.user_header().dim, 2);
                    assert_eq!(s.payload().len(), 64);
                    next_index += 1;
                    got += 1;
                }
                Received::End { frames_sent, .. } => break frames_sent,
                Received::PublisherLost => panic!("publisher lost"),
                Received::Idle => panic!("timed out after {got} frames"),
            }
        };
        assert_eq!(publisher.join().expect("publisher thread"), 500);
        assert_eq!((got, sent), (500, 500), "round {round}");
    }
}

fn count(prefix: String, role: SubscriberRole, pause: Duration) -> u64 {
    let node = WireNode::create(&prefix, "counter").expect("node");
    let mut sub =
        StreamSubscriber::<ParticleRecord>::create(&node, Stream::Frames, role).expect("sub");
    let mut got = 0;
    loop {
        match sub.next(Duration::from_secs(10)).expect("receive") {
            Received::Frame(_) => {
                got += 1;
                std::thread::sleep(pause);
            }
            Received::End { .. } | Received::PublisherLost => return got,
            Received::Idle => panic!("timed out after {got} frames ({role:?})"),
        }
    }
}

#[test]
fn slow_live_view_drops_frames_while_the_lossless_subscriber_gets_all() {
    let prefix = format!("lv_{}_", std::process::id());
    let p = prefix.clone();
    let publisher = std::thread::spawn(move || publish(p, 200));
    std::thread::sleep(Duration::from_millis(100));
    let p = prefix.clone();
    let view =
        std::thread::spawn(move || count(p, SubscriberRole::LiveView(0), Duration::from_millis(5)));
    std::thread::sleep(Duration::from_millis(300));
    let p = prefix.clone();
    let recorder = std::thread::spawn(move || count(p, SubscriberRole::Recorder, Duration::ZERO));
    assert_eq!(publisher.join().expect("publisher"), 200);
    let (r, v) = (
        recorder.join().expect("recorder"),
        view.join().expect("view"),
    );
    assert_eq!(r, 200, "lossless subscriber lost frames");
    assert!(
        v < 200,
        "the slow live view should have dropped frames (got {v})"
    );
    eprintln!("recorder {r}/200, slow live view {v}/200");
}

/// A publisher whose subscriber took the frames but never the end marker
/// says so (the case of a recorder cut off behind a tunnel while the
/// solver's side ended): `end_unacknowledged` counts it, after
/// `END_ACK_TIMEOUT`. One that read the end marker counts nothing.
#[test]
fn an_end_marker_nobody_acknowledged_is_counted_not_ignored() {
    for read_the_end in [true, false] {
        let prefix = format!("ack_{}_{read_the_end}_", std::process::id());
        let p = prefix.clone();
        let publisher = std::thread::spawn(move || publish_and_end(p, 3, 1));
        let node = WireNode::create(&prefix, "sub").expect("node");
        let mut sub = StreamSubscriber::<ParticleRecord>::create(
            &node,
            Stream::Frames,
            SubscriberRole::Recorder,
        )
        .expect("subscriber");
        sub.wait_ready(Duration::from_secs(20)).expect("ready");
        let mut frames = 0;
        while frames < 3 {
            if let Received::Frame(_) = sub.next(Duration::from_secs(5)).expect("receive") {
                frames += 1;
            }
        }
        if read_the_end {
            loop {
                if let Received::End { frames_sent, .. } =
                    sub.next(Duration::from_secs(5)).expect("receive")
                {
                    assert_eq!(frames_sent, 3);
                    break;
                }
            }
        }
        // Alive, but (in the second round) never reading the end marker.
        let (sent, missing, waited) = publisher.join().expect("publisher");
        assert_eq!(sent, 3);
        drop(sub);
        if read_the_end {
            assert_eq!(missing, 0);
            assert!(waited < sph_wire::transport::END_ACK_TIMEOUT, "{waited:?}");
        } else {
            assert_eq!(missing, 1, "the silent subscriber is counted");
            assert!(waited >= sph_wire::transport::END_ACK_TIMEOUT, "{waited:?}");
        }
    }
}
