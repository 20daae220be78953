//! `kill -9` of a real recorder process in the middle of a chunk: the file it
//! leaves ends in a chunk still open (length fields at the writer's placeholder
//! `u64::MAX`), and `recorder recover` must give back every message that is
//! complete on disk, counted by an independent walker (`common::walk`).

mod common;

use sph_wire::{FrameHeader, ParticleRecord, Stream, StreamPublisher, WireNode, WireRecord};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Particles per frame: 10 000 × 112 B ≈ 1.1 MB, so a 16 MiB chunk closes
/// after about 15 frames and the kill lands in the second chunk.
const N: usize = 10_000;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sph-recorder-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Frame `k`: pseudo-random positions (poorly compressible, so compressed
/// bytes reach the disk while the chunk is still open).
fn frame(k: u64) -> Vec<ParticleRecord> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64 ^ k.wrapping_mul(0xd1b5_4a32_d192_ed03);
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..N)
        .map(|i| ParticleRecord {
            pos: [next(), next(), 0.0],
            vel: [next(), next(), 0.0],
            ref_pos: [next(), next(), 0.0],
            rho: 1000.0 + next(),
            volume: 1e-4,
            id: i as u64,
            ..Default::default()
        })
        .collect()
}

fn publish(prefix: String, stop: Arc<AtomicBool>) {
    let node = WireNode::create(&prefix, "test-publisher").expect("node");
    let mut publisher = StreamPublisher::<ParticleRecord>::create(
        &node,
        Stream::Frames,
        1,
        N,
        Duration::from_secs(60),
    )
    .expect("publisher: recorder ready");
    for k in 0..200u64 {
        if stop.load(Ordering::Relaxed) {
            return;
        }
        let recs = frame(k);
        let h = FrameHeader {
            index: k,
            time: k as f64 * 0.01,
            h: 0.02,
            count: N as u64,
            dim: 2,
            kind: sph_wire::kind::PARTICLES,
            ..Default::default()
        };
        if publisher.send_with(h, N, |i| recs[i]).is_err() {
            return; // the recorder was killed
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn recover(file: &Path, out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_recorder"))
        .arg("recover")
        .arg(file)
        .arg("-o")
        .arg(out)
        .output()
        .expect("run recorder recover")
}

#[test]
fn kill_9_mid_chunk_then_recover_returns_every_complete_frame_on_disk() {
    let dir = tmpdir("kill9");
    let file = dir.join("run.mcap");
    let prefix = sph_wire::new_run_prefix();
    let mut rec = Command::new(env!("CARGO_BIN_EXE_recorder"))
        .args(["record", "--ipc-prefix", &prefix, "-o"])
        .arg(&file)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("recorder.err")).expect("stderr file"))
        .spawn()
        .expect("start recorder");
    let stop = Arc::new(AtomicBool::new(false));
    let publisher = {
        let (p, s) = (prefix.clone(), stop.clone());
        std::thread::spawn(move || publish(p, s))
    };
    // Kill once the second chunk is open and holds at least two complete frames.
    let t0 = Instant::now();
    loop {
        let bytes = std::fs::read(&file).unwrap_or_default();
        let w = (bytes.len() > 8).then(|| common::walk(&bytes));
        if let Some(w) = &w {
            if w.closed_chunks >= 1 && w.ends_in_open_chunk && w.open_chunk_messages >= 2 {
                break;
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(90),
            "the recorder never reached an open second chunk: {} bytes, {:?}, recorder: {}",
            bytes.len(),
            w.map(|w| (w.closed_chunks, w.ends_in_open_chunk, w.open_chunk_messages)),
            std::fs::read_to_string(dir.join("recorder.err")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    rec.kill().expect("kill -9 the recorder"); // SIGKILL
    let _ = rec.wait();
    stop.store(true, Ordering::Relaxed);
    let _ = publisher.join();

    let on_disk = common::walk(&std::fs::read(&file).expect("read killed file"));
    assert!(
        on_disk.ends_in_open_chunk,
        "the real layout: last chunk open"
    );
    assert!(!on_disk.footer);
    let frames: Vec<&common::Msg> = common::on(&on_disk, recorder::TOPIC_PARTICLES).collect();
    eprintln!(
        "on disk: {} closed chunks, {} messages in the open chunk, {} complete particle frames",
        on_disk.closed_chunks,
        on_disk.open_chunk_messages,
        frames.len()
    );
    // Each frame on disk is what was published (independent of the writer).
    for m in &frames {
        let want = frame(u64::from(m.sequence) - 1);
        assert!(m.data.ends_with(ParticleRecord::as_bytes(&want)));
    }

    let input_before = std::fs::read(&file).expect("read");
    let out = dir.join("run.recovered.mcap");
    let o = recover(&file, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    eprintln!("{err}");
    assert!(o.status.success(), "recover failed: {err}");
    assert_eq!(
        std::fs::read(&file).expect("read"),
        input_before,
        "input untouched"
    );
    let back = common::walk(&std::fs::read(&out).expect("recovered file"));
    assert!(back.footer, "the recovered file is finished");
    let got: Vec<&common::Msg> = common::on(&back, recorder::TOPIC_PARTICLES).collect();
    assert_eq!(
        got.len(),
        frames.len(),
        "recover returns every complete frame on disk"
    );
    for (a, b) in got.iter().zip(&frames) {
        assert_eq!((a.sequence, a.log_time), (b.sequence, b.log_time));
        assert!(a.data == b.data, "frame {} differs", a.sequence);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
