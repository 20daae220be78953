//! Recorder write speed on 8 MB particle frames:
//! `cargo run --release -p recorder --example write_speed -- DIR [FRAMES]`.
//! Writes FRAMES frames through the recorder's MCAP sink (zstd-1 with 2 threads,
//! then zstd-3), fsyncs, and prints MB/s; compare with
//! `dd if=/dev/zero of=DIR/dd.bin bs=8M count=FRAMES conv=fsync`.
use recorder::{McapSink, WriterOptions, TOPIC_PARTICLES};
use sph_wire::{FrameHeader, ParticleRecord, WireRecord};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(args.next().unwrap_or_else(|| "/tmp".into()));
    let frames: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(100);
    let n = 8_000_000 / std::mem::size_of::<ParticleRecord>();
    // A fluid-like state: a jittered lattice with smooth fields.
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let side = (n as f64).sqrt() as usize;
    let recs: Vec<ParticleRecord> = (0..n)
        .map(|i| {
            let (x, y) = (
                (i % side) as f64 * 0.01 + 1e-3 * rnd(),
                (i / side) as f64 * 0.01 + 1e-3 * rnd(),
            );
            ParticleRecord {
                pos: [x, y, 0.0],
                vel: [(y * 3.0).sin() + 1e-3 * rnd(), (x * 3.0).cos(), 0.0],
                ref_pos: [x - 0.001, y, 0.0],
                rho: 1000.0 + rnd(),
                pressure: 9.81 * 1000.0 * (1.0 - y) + rnd(),
                volume: 1e-4,
                id: i as u64,
                flags: 0,
                reserved: 0,
            }
        })
        .collect();
    let bytes = ParticleRecord::as_bytes(&recs);
    for (label, o) in [
        ("zstd-1, 2 threads", WriterOptions::default()),
        (
            "zstd-3, 2 threads",
            WriterOptions {
                zstd_level: 3,
                ..WriterOptions::default()
            },
        ),
    ] {
        let path = dir.join("write_speed.mcap");
        let t = Instant::now();
        let mut sink = McapSink::create(&path, &o).expect("create");
        for k in 0..frames {
            let h = FrameHeader {
                index: k,
                time: k as f64 * 0.01,
                dim: 2,
                ..Default::default()
            };
            sink.write_cloud::<ParticleRecord>(TOPIC_PARTICLES, &h, bytes)
                .expect("write");
        }
        let payload = sink.finish().expect("finish");
        std::fs::File::open(&path)
            .and_then(|f| f.sync_all())
            .expect("fsync");
        let s = t.elapsed().as_secs_f64();
        let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        println!(
            "{label}: {:.0} MB/s of frame data ({} frames x 8 MB in {s:.2} s, file {:.0} MB, ratio {:.2})",
            payload as f64 / 1e6 / s,
            frames,
            size as f64 / 1e6,
            payload as f64 / size.max(1) as f64
        );
        let _ = std::fs::remove_file(&path);
    }
}
