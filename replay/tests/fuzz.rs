//! The MCAP reading path on truncated and bit-flipped files: errors, never a
//! panic (proptest).

use proptest::prelude::*;
use recorder::{McapSink, WriterOptions};
use sph_replay::read::RecordingReader;
use sph_wire::{kind, FrameHeader, ParticleRecord, WireRecord};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A small recording written with the recorder's own sink: 8 frames of a
/// 12×12 lattice under a linear strain, 4 KiB chunks (so many chunks).
fn synthetic() -> &'static (PathBuf, Vec<u8>) {
    static F: OnceLock<(PathBuf, Vec<u8>)> = OnceLock::new();
    F.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("sph-replay-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("synthetic.mcap");
        let mut sink = McapSink::create(
            &path,
            &WriterOptions {
                chunk_size: 4 << 10,
                zstd_threads: 0,
                ..WriterOptions::default()
            },
        )
        .expect("sink");
        let mut meta = std::collections::BTreeMap::new();
        meta.insert("forward_lag_frames".into(), "2".into());
        sink.write_metadata("run", meta).expect("meta");
        sink.attach("s.toml", "application/toml", b"[time]\nend = 1.0\n")
            .expect("attach");
        let dx = 0.1;
        for k in 0..8u64 {
            let t = k as f64 * 0.1;
            let recs: Vec<ParticleRecord> = (0..144)
                .map(|i| {
                    let (x, y) = ((i % 12) as f64 * dx, (i / 12) as f64 * dx);
                    ParticleRecord {
                        pos: [x * t.exp(), y * (-t).exp(), 0.0],
                        ref_pos: [x, y, 0.0],
                        volume: dx * dx,
                        rho: 1000.0,
                        id: i as u64,
                        ..Default::default()
                    }
                })
                .collect();
            let h = FrameHeader {
                index: k,
                time: t,
                h: 2.0 * dx,
                count: 144,
                dim: 2,
                kind: kind::PARTICLES,
                ..Default::default()
            };
            sink.write_cloud::<ParticleRecord>(
                recorder::TOPIC_PARTICLES,
                &h,
                ParticleRecord::as_bytes(&recs),
            )
            .expect("cloud");
            sink.write_header(
                &sph_replay::read::header_json(recorder::TOPIC_PARTICLES, &h),
                &h,
            )
            .expect("header");
        }
        sink.finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read");
        (dir, bytes)
    })
}

/// Read everything; `Ok(frames)` or the error text.
fn read_all(bytes: &[u8]) -> Result<usize, String> {
    let mut r = RecordingReader::new(Path::new("fuzz.mcap"), std::io::Cursor::new(bytes));
    let mut n = 0;
    loop {
        match r.next_event() {
            Ok(Some(sph_replay::Event::Particles(_))) => n += 1,
            Ok(Some(_)) => {}
            Ok(None) => return Ok(n),
            Err(e) => return Err(e.to_string()),
        }
    }
}

#[test]
fn the_synthetic_file_reads_whole() {
    let (dir, bytes) = synthetic();
    assert_eq!(read_all(bytes), Ok(8));
    let s = sph_replay::replay_ftle(
        &dir.join("synthetic.mcap"),
        &dir.join("out.mcap"),
        &sph_replay::ReplayOptions::default(),
    )
    .expect("replay");
    assert_eq!((s.frames, s.backward, s.forward), (8, 8, 6));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]

    #[test]
    fn truncated_files_give_the_frames_they_hold_or_an_error(cut in 0usize..100_000) {
        let (_, bytes) = synthetic();
        let cut = cut % (bytes.len() + 1);
        match read_all(&bytes[..cut]) {
            Ok(n) => prop_assert!(n <= 8),
            Err(e) => prop_assert!(e.contains("fuzz.mcap"), "{}", e),
        }
    }

    #[test]
    fn bit_flipped_files_give_errors_not_panics(
        flips in proptest::collection::vec((0usize..100_000, 0u8..8), 1..6)
    ) {
        let (_, bytes) = synthetic();
        let mut b = bytes.clone();
        for (at, bit) in flips {
            let i = at % b.len();
            b[i] ^= 1 << bit;
        }
        match read_all(&b) {
            Ok(n) => prop_assert!(n <= 8),
            Err(e) => prop_assert!(e.contains("fuzz.mcap"), "{}", e),
        }
    }
}

#[test]
fn damaged_files_through_every_command_give_errors_not_panics() {
    let (dir, bytes) = synthetic();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    for case in 0..40 {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let mut b = bytes.clone();
        if case % 2 == 0 {
            b.truncate((rng as usize) % b.len());
        } else {
            let i = (rng as usize) % b.len();
            b[i] ^= 1 << (rng >> 60);
        }
        let p = dir.join(format!("damaged-{case}.mcap"));
        std::fs::write(&p, &b).expect("write");
        let _ = sph_replay::info(&p);
        let _ = sph_replay::replay_ftle(
            &p,
            &dir.join("o.mcap"),
            &sph_replay::ReplayOptions::default(),
        );
        let _ = sph_replay::export_vtk(&p, &dir.join("vtk"));
        let _ = sph_replay::render_png(
            &p,
            None,
            &dir.join("o.png"),
            &sph_replay::RenderOptions::new(sph_replay::Field::Speed),
        );
        let _ = std::fs::remove_file(&p);
    }
}
