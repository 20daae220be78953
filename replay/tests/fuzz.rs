//! The MCAP reading path and `recorder recover` on truncated and bit-flipped
//! files (proptest): errors, never a panic, never a hang, and never silent
//! wrong data — every frame that comes back is byte-identical to the frame
//! written, unless `recover` reported it as unverified.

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
            let recs = lattice(k);
            let h = FrameHeader {
                index: k,
                time: t,
                h: 2.0 * dx,
                count: 144,
                dim: 2,
                kind: kind::PARTICLES,
                ..Default::default()
            };
            sink.write_frame::<ParticleRecord>(
                recorder::TOPIC_PARTICLES,
                &h,
                ParticleRecord::as_bytes(&recs),
            )
            .expect("frame");
        }
        sink.finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read");
        (dir, bytes)
    })
}

/// Frame `k` of the synthetic file.
fn lattice(k: u64) -> Vec<ParticleRecord> {
    let (dx, t) = (0.1, k as f64 * 0.1);
    (0..144)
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
        .collect()
}

/// The synthetic file as a writer killed with -9 leaves it: the last chunk's
/// length fields at the placeholder `u64::MAX` (as `mcap::Writer` writes them
/// while a chunk is open), the file cut half-way through its compressed data.
fn killed() -> &'static Vec<u8> {
    static K: OnceLock<Vec<u8>> = OnceLock::new();
    K.get_or_init(|| {
        let (_, b) = synthetic();
        let u64_at = |b: &[u8], at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
        let (mut p, mut last) = (8usize, None);
        while p < b.len() && b[p] != 0x0f {
            if b[p] == 0x06 {
                last = Some(p);
            }
            p += 9 + u64_at(b, p + 1) as usize;
        }
        let c = last.expect("a chunk");
        let n = u32::from_le_bytes(b[c + 37..c + 41].try_into().unwrap()) as usize;
        let data = c + 41 + n + 8;
        let compressed = u64_at(b, data - 8) as usize;
        let mut k = b[..data + compressed / 2].to_vec();
        k[c + 1..c + 9].copy_from_slice(&u64::MAX.to_le_bytes());
        k[c + 25..c + 33].copy_from_slice(&u64::MAX.to_le_bytes());
        k[c + 33..c + 37].copy_from_slice(&u32::MAX.to_le_bytes());
        k[data - 8..data].copy_from_slice(&u64::MAX.to_le_bytes());
        k
    })
}

/// The particle frames a reader returns, each checked against the frame
/// written at its log time: `(frames, frames that differ)`, or the error.
fn frames_checked(path: &Path, source: impl std::io::Read) -> Result<(usize, usize), String> {
    let mut r = RecordingReader::new(path, source);
    let (mut n, mut wrong) = (0, 0);
    loop {
        match r.next_event() {
            Ok(Some(sph_replay::Event::Particles(f))) => {
                n += 1;
                let k = (f.log_time as f64 * 1e-8).round() as u64;
                let genuine = (f.log_time == (k as f64 * 0.1 * 1e9).round() as u64)
                    && ParticleRecord::as_bytes(&f.records)
                        == ParticleRecord::as_bytes(&lattice(k));
                wrong += usize::from(!genuine);
            }
            Ok(Some(_)) => {}
            Ok(None) => return Ok((n, wrong)),
            Err(e) => return Err(e.to_string()),
        }
    }
}

/// Recover `bytes`; on success check the output: readable whole, and every
/// frame genuine unless the report counts unverified messages; fewer frames
/// than the input had only with a report of what is missing.
fn recover_checked(bytes: &[u8], tag: &str) -> Result<(), TestCaseError> {
    let (dir, _) = synthetic();
    let input = dir.join(format!("rec-{tag}-{:?}.mcap", std::thread::current().id()));
    let output = recorder::default_output(&input);
    std::fs::write(&input, bytes).expect("write");
    let opts = recorder::RecoverOptions {
        overwrite: true,
        ..Default::default()
    };
    let result = recorder::recover(&input, &output, &opts);
    prop_assert_eq!(
        std::fs::read(&input).expect("read"),
        bytes,
        "input untouched"
    );
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.contains(&input.display().to_string()), "{}", msg);
            return Ok(());
        }
    };
    let file = std::fs::File::open(&output).expect("output");
    let got = frames_checked(&output, file);
    // A message recover could not verify (the open or cut-off chunk has no
    // CRC, and zstd without a content checksum can decode a flipped bit into
    // other bytes) may be garbage; the reader then stops with an error on it,
    // which is loud, not silent. Only a file with nothing unverified must
    // read whole.
    if report.unverified_messages > 0 && got.is_err() {
        return Ok(());
    }
    prop_assert!(got.is_ok(), "the recovered file reads whole: {:?}", got);
    let (n, wrong) = got.unwrap_or_default();
    prop_assert!(
        wrong as u64 <= report.unverified_messages,
        "{} altered frames but only {} reported unverified: {:?}",
        wrong,
        report.unverified_messages,
        report.lines()
    );
    let reported = report.damaged()
        || !report.finished
        || report.unverified_messages > 0
        || !report.dropped.is_empty();
    prop_assert!(n == 8 || reported, "{} of 8 frames and nothing reported", n);
    Ok(())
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
    fn truncated_or_flipped_files_never_give_altered_frames(
        cut in 0usize..100_000,
        flips in proptest::collection::vec((0usize..100_000, 0u8..8), 0..4)
    ) {
        let (_, bytes) = synthetic();
        let mut b = bytes[..cut % (bytes.len() + 1)].to_vec();
        for (at, bit) in flips {
            if !b.is_empty() {
                let i = at % b.len();
                b[i] ^= 1 << bit;
            }
        }
        if let Ok((_, wrong)) = frames_checked(Path::new("fuzz.mcap"), std::io::Cursor::new(&b)) {
            prop_assert_eq!(wrong, 0, "a frame came back altered without an error");
        }
    }

    #[test]
    fn recover_of_truncated_or_flipped_files_reports_what_it_cannot_vouch_for(
        killed_layout in any::<bool>(),
        cut in 0usize..100_000,
        flips in proptest::collection::vec((0usize..100_000, 0u8..8), 0..4)
    ) {
        let (_, finished) = synthetic();
        let src = if killed_layout { killed() } else { finished };
        let mut b = src[..src.len() - cut % (src.len() / 4 + 1)].to_vec();
        for (at, bit) in flips {
            let i = at % b.len();
            b[i] ^= 1 << bit;
        }
        recover_checked(&b, "prop")?;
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
fn the_killed_layout_is_recovered_to_its_complete_frames() {
    let (_, finished) = synthetic();
    // Independent of the layout: the killed file's complete frames are those
    // the finished file holds minus at most the half-chunk that was cut.
    recover_checked(killed(), "killed").expect("checked");
    let (dir, _) = synthetic();
    let input = dir.join("killed.mcap");
    std::fs::write(&input, killed()).expect("write");
    let out = dir.join("killed.recovered.mcap");
    let _ = std::fs::remove_file(&out);
    let r = recorder::recover(&input, &out, &Default::default()).expect("recover");
    assert!(r.open_chunk.is_some() && !r.damaged(), "{:?}", r.lines());
    let (n, wrong) = frames_checked(&out, std::fs::File::open(&out).expect("out")).expect("read");
    assert_eq!(wrong, 0);
    assert!((6..=8).contains(&n), "{n} frames");
    assert_eq!(read_all(finished), Ok(8));
}

#[test]
fn damaged_files_through_every_command_give_errors_not_panics() {
    // No hang: the whole sweep must finish in bounded time.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        every_command_sweep();
        let _ = tx.send(());
    });
    match rx.recv_timeout(std::time::Duration::from_secs(240)) {
        Ok(()) => {}
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
            panic!("a command hung on a damaged file")
        }
        Err(e) => panic!("the sweep panicked: {e}"),
    }
}

fn every_command_sweep() {
    let (dir, bytes) = synthetic();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    for case in 0..60 {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let mut b = if case % 3 == 2 {
            killed().clone()
        } else {
            bytes.clone()
        };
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
        let rec = dir.join(format!("damaged-{case}.recovered.mcap"));
        let _ = recorder::recover(&p, &rec, &recorder::RecoverOptions::default());
        let _ = sph_replay::info(&rec);
        let _ = std::fs::remove_file(&p);
        let _ = std::fs::remove_file(&rec);
    }
}

#[test]
fn info_tells_a_recovered_file_with_dropped_data_from_a_clean_one() {
    let (dir, finished) = synthetic();
    let orig = sph_replay::info(&dir.join("synthetic.mcap")).expect("info");
    assert!(
        orig.recovery_line().is_none(),
        "a recording is not 'recovered'"
    );
    // A killed file recovers clean (nothing dropped, open chunk unverified).
    let killed_in = dir.join("info-killed.mcap");
    std::fs::write(&killed_in, killed()).expect("write");
    let out = recorder::default_output(&killed_in);
    let _ = std::fs::remove_file(&out);
    recorder::recover(&killed_in, &out, &Default::default()).expect("recover");
    let line = sph_replay::info(&out).expect("info").recovery_line();
    assert!(
        line.as_deref()
            .is_some_and(|l| l.contains("nothing dropped")),
        "{line:?}"
    );
    // A damaged chunk: dropped and said so.
    let mid = finished.len() / 2;
    let damaged_in = dir.join("info-damaged.mcap");
    let mut found = false;
    for i in 0..64 {
        let mut b = finished.clone();
        b[mid + 97 * i] ^= 0x20;
        std::fs::write(&damaged_in, &b).expect("write");
        let out = recorder::default_output(&damaged_in);
        let _ = std::fs::remove_file(&out);
        let Ok(r) = recorder::recover(&damaged_in, &out, &Default::default()) else {
            continue;
        };
        if r.dropped_messages() > 0 {
            let info = sph_replay::info(&out).expect("info");
            let line = info.recovery_line().unwrap_or_default();
            assert!(line.contains("RECOVERED WITH DATA DROPPED"), "{line}");
            assert!(info.table().contains("RECOVERED WITH DATA DROPPED"));
            assert_eq!(info.json()["recovered"]["clean"], false);
            found = true;
            break;
        }
    }
    assert!(found, "some flip in the middle of the file drops a chunk");
}

/// CI found this one (stop 26): the finished file cut short, one bit flipped
/// in a chunk's opcode (0x06 → 0x02, the footer's). The chunk parsed as a
/// footer, the walk ended there, and `recover` gave 7 of the 8 frames with a
/// clean report.
#[test]
fn a_chunk_whose_opcode_was_flipped_to_the_footer_is_reported_not_taken_as_the_end() {
    let (dir, finished) = synthetic();
    let mut b = finished[..finished.len() - 95_243 % (finished.len() / 4 + 1)].to_vec();
    let i = 10_431 % b.len();
    assert_eq!(b[i], 0x06, "the flipped byte is a chunk opcode");
    b[i] ^= 1 << 2;
    let input = dir.join("one-flip.mcap");
    std::fs::write(&input, &b).expect("write");
    let out = dir.join("one-flip.recovered.mcap");
    let _ = std::fs::remove_file(&out);
    let r = recorder::recover(&input, &out, &Default::default()).expect("recover");
    assert!(r.damaged(), "{:?}", r.lines());
    assert!(
        r.dropped.iter().any(|d| d.offset == i as u64),
        "the fake footer is reported: {:?}",
        r.lines()
    );
    recover_checked(&b, "one-flip").expect("checked");
}

/// CI-length fuzzing found this one: the first chunk's length flipped past
/// the end of the file, and a bit flipped in its compressed data. The reader
/// streamed the chunk's messages before reaching its CRC (which the end of
/// the file never let it check) and returned frame 0 with one byte changed.
#[test]
fn a_chunk_cut_off_by_the_end_of_the_file_gives_no_unchecked_frames() {
    let (_, bytes) = synthetic();
    let mut b = bytes[..5210].to_vec();
    assert_eq!(b[178], 0x06, "a chunk starts at 178");
    b[181] ^= 1; // its length + 65 536: past the end of the cut file
    b[966] ^= 1 << 1; // inside its compressed data
    match frames_checked(Path::new("fuzz.mcap"), std::io::Cursor::new(&b)) {
        Ok((_, wrong)) => assert_eq!(wrong, 0, "an altered frame without an error"),
        Err(e) => assert!(e.contains("fuzz.mcap"), "{e}"),
    }
}
