//! Publish cost per frame at 1, 8 and 20 MB: `cargo run --release -p sph-wire --example publish_cost`.
//!
//! Compares `ShmFrameSink::publish` (loan, fill straight from the FrameView,
//! send) with filling a plain heap `Vec` of the same records (writing the state
//! once). A subscriber thread receives and releases every frame.
use glam::DVec2;
use sph_core::FrameView;
use sph_wire::{
    ParticleRecord, PublishOptions, Received, ShmFrameSink, Stream, StreamSubscriber,
    SubscriberRole, WireNode,
};
use std::time::{Duration, Instant};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let frames = 60;
    for mb in [1usize, 8, 20] {
        let n = mb * 1_000_000 / std::mem::size_of::<ParticleRecord>();
        let prefix = format!("bench_{}_{mb}_", std::process::id());
        let p2 = prefix.clone();
        let sub = std::thread::spawn(move || {
            let node = WireNode::create(&p2, "bench-sub").expect("node");
            let mut s = StreamSubscriber::<ParticleRecord>::create(
                &node,
                Stream::Frames,
                SubscriberRole::Other(1),
            )
            .expect("sub");
            let mut got = 0;
            loop {
                match s.next(Duration::from_secs(30)).expect("recv") {
                    Received::Frame(_) => got += 1,
                    _ => break got,
                }
            }
        });
        let mut sink = ShmFrameSink::create(&PublishOptions {
            prefix,
            expected_subscribers: 1,
            run_id: 1,
            scene_hash: 1,
            ready_timeout: Duration::from_secs(30),
        })
        .expect("sink");
        let id: Vec<u64> = (0..n as u64).collect();
        let pos: Vec<DVec2> = (0..n).map(|i| DVec2::new(i as f64, 1.0)).collect();
        let s: Vec<f64> = vec![1.0; n];
        let fl = vec![0u32; n];
        let mut heap: Vec<ParticleRecord> = Vec::with_capacity(n);
        let (mut t_pub, mut t_fill) = (Vec::new(), Vec::new());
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
            let t = Instant::now();
            heap.clear();
            heap.extend((0..n).map(|i| ParticleRecord::from_view(&v, i)));
            std::hint::black_box(&heap);
            t_fill.push(t.elapsed().as_secs_f64());
            let t = Instant::now();
            sink.publish(&v).expect("publish");
            t_pub.push(t.elapsed().as_secs_f64());
        }
        sink.end().expect("end");
        drop(sink);
        let got = sub.join().expect("sub thread");
        let (p, f) = (median(&mut t_pub[5..]), median(&mut t_fill[5..]));
        println!(
            "{mb:>3} MB ({n} particles): publish {:.3} ms/frame, heap fill {:.3} ms/frame, publish - fill {:+.3} ms ({:.1} GB/s into shm); subscriber got {got}/{frames}",
            p * 1e3,
            f * 1e3,
            (p - f) * 1e3,
            mb as f64 / 1e3 / p
        );
    }
}
