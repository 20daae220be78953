//! `recorder recover` on damaged files, through the binary, with the results
//! counted by the independent walker of `common`: one damaged chunk loses only
//! itself and is reported, a CRC-damaged payload never comes back as valid,
//! non-MCAP input is refused, nothing is ever overwritten.

mod common;

use recorder::{McapSink, WriterOptions};
use sph_wire::{kind, FrameHeader, ParticleRecord, WireRecord};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const FRAMES: u64 = 21;
const N: usize = 2000;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sph-recover-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Frame `k`: pseudo-random values, so zstd stores most bytes as literals and
/// a flipped compressed byte usually still decompresses (to wrong bytes that
/// only the chunk CRC can catch).
fn frame(k: u64) -> Vec<ParticleRecord> {
    let mut s = 0x2545_f491_4f6c_dd1du64 ^ (k + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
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
            rho: 1000.0,
            volume: 1e-4,
            id: i as u64,
            ..Default::default()
        })
        .collect()
}

/// 21 frames of 224 kB in 1 MiB chunks: 5 chunks, metadata and an
/// attachment before the first.
fn five_chunk_file(path: &Path) -> Vec<u8> {
    let mut sink = McapSink::create(
        path,
        &WriterOptions {
            chunk_size: 1 << 20,
            zstd_threads: 0,
            ..WriterOptions::default()
        },
    )
    .expect("sink");
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("scene_path".into(), "scenes/dam_break.toml".into());
    sink.write_metadata("run", meta).expect("metadata");
    sink.attach("s.toml", "application/toml", b"[time]\nend = 1.0\n")
        .expect("attach");
    for k in 0..FRAMES {
        let h = FrameHeader {
            index: k,
            time: k as f64 * 0.05,
            h: 0.02,
            count: N as u64,
            dim: 2,
            kind: kind::PARTICLES,
            ..Default::default()
        };
        sink.write_cloud::<ParticleRecord>(
            recorder::TOPIC_PARTICLES,
            &h,
            ParticleRecord::as_bytes(&frame(k)),
        )
        .expect("cloud");
        sink.write_header(&format!("{{\"index\":{k}}}"), &h)
            .expect("header");
    }
    sink.finish().expect("finish");
    let b = std::fs::read(path).expect("read");
    assert_eq!(common::walk(&b).chunks.len(), 5, "the file has 5 chunks");
    b
}

fn recover_cli(args: &[&Path], extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_recorder"))
        .arg("recover")
        .args(args)
        .args(extra)
        .output()
        .expect("run recorder recover")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Recover `bytes` (written to `dir/name`); returns the exit code, stderr and
/// the particle frames of the output (as the walker sees them).
fn recover_bytes(dir: &Path, name: &str, bytes: &[u8]) -> (Option<i32>, String, Vec<common::Msg>) {
    let input = dir.join(name);
    std::fs::write(&input, bytes).expect("write input");
    let out = recorder::default_output(&input);
    let _ = std::fs::remove_file(&out);
    let o = recover_cli(&[&input], &[]);
    assert_eq!(
        std::fs::read(&input).expect("input"),
        bytes,
        "input untouched"
    );
    let frames = std::fs::read(&out)
        .map(|b| {
            let w = common::walk(&b);
            assert!(w.footer, "the output is finished");
            common::on(&w, recorder::TOPIC_PARTICLES).cloned().collect()
        })
        .unwrap_or_default();
    (o.status.code(), stderr(&o), frames)
}

/// Every recovered frame is byte-identical to the frame written with its
/// sequence number.
fn assert_all_genuine(frames: &[common::Msg]) {
    for m in frames {
        let want = frame(u64::from(m.sequence) - 1);
        assert!(
            m.data.ends_with(ParticleRecord::as_bytes(&want)),
            "frame {} came back altered",
            m.sequence
        );
    }
}

fn sequences(frames: &[common::Msg]) -> Vec<u32> {
    frames.iter().map(|m| m.sequence).collect()
}

#[test]
fn a_clean_file_is_recovered_whole_with_exit_0() {
    let dir = tmpdir("clean");
    let b = five_chunk_file(&dir.join("src.mcap"));
    let (code, err, frames) = recover_bytes(&dir, "clean.mcap", &b);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(sequences(&frames), (1..=FRAMES as u32).collect::<Vec<_>>());
    assert_all_genuine(&frames);
    assert!(
        err.contains("data-section CRC (covers metadata, which has no CRC of its own): ok"),
        "{err}"
    );
}

#[test]
fn one_damaged_chunk_of_five_loses_only_its_own_frames_and_reports_them() {
    let dir = tmpdir("chunk");
    let b = five_chunk_file(&dir.join("src.mcap"));
    let w = common::walk(&b);
    for killed in [false, true] {
        let base = if killed {
            common::killed_layout(&b, 0.6)
        } else {
            b.clone()
        };
        let on_disk = common::walk(&base);
        for damaged in [0usize, 2] {
            let c = w.chunks[damaged];
            let mut d = base.clone();
            d[c.data + c.compressed / 2] ^= 0x40;
            let (expect, lost): (Vec<_>, Vec<_>) =
                common::on(&on_disk, recorder::TOPIC_PARTICLES).partition(|m| m.chunk != c.offset);
            let expect: Vec<u32> = expect.iter().map(|m| m.sequence).collect();
            let lost = lost.len();
            let (code, err, frames) = recover_bytes(&dir, "damaged.mcap", &d);
            assert_eq!(code, Some(4), "damage gives exit code 4: {err}");
            assert_eq!(
                sequences(&frames),
                expect,
                "killed {killed}, chunk {damaged}: {err}"
            );
            assert!(lost >= 4, "the damaged chunk held frames");
            assert_all_genuine(&frames);
            assert!(
                err.contains("chunk_crc_mismatch") || err.contains("chunk_decompress_failed"),
                "{err}"
            );
            assert!(
                err.contains(&format!("at byte {}", c.offset)),
                "offset reported: {err}"
            );
            assert!(err.contains("messages dropped"), "{err}");
        }
    }
}

#[test]
fn a_flipped_length_byte_in_chunk_1_or_in_the_metadata_loses_no_frame() {
    let dir = tmpdir("length");
    let b = five_chunk_file(&dir.join("src.mcap"));
    let w = common::walk(&b);
    // The metadata record is the first record after the header.
    let header_len = u64::from_le_bytes(b[9..17].try_into().unwrap()) as usize;
    let metadata = 8 + 9 + header_len;
    assert_eq!(b[metadata], 0x0c, "metadata record");
    for killed in [false, true] {
        let base = if killed {
            common::killed_layout(&b, 0.6)
        } else {
            b.clone()
        };
        let expect: Vec<u32> = common::on(&common::walk(&base), recorder::TOPIC_PARTICLES)
            .map(|m| m.sequence)
            .collect();
        for at in [w.chunks[0].offset + 3, metadata + 2, metadata + 1] {
            let mut d = base.clone();
            d[at] ^= 0x10;
            let (code, err, frames) = recover_bytes(&dir, "length.mcap", &d);
            assert_eq!(code, Some(4), "damage is reported: {err}");
            assert_eq!(
                sequences(&frames),
                expect,
                "flip at {at}, killed {killed}: {err}"
            );
            assert_all_genuine(&frames);
        }
    }
}

#[test]
fn a_crc_damaged_payload_is_never_passed_off_as_valid() {
    let dir = tmpdir("crc");
    let b = five_chunk_file(&dir.join("src.mcap"));
    let c = common::walk(&b).chunks[1];
    let mut crc_cases = 0;
    for i in 1..24 {
        let mut d = b.clone();
        d[c.data + c.compressed * i / 24] ^= 0x04;
        let (code, err, frames) = recover_bytes(&dir, "crc.mcap", &d);
        assert_all_genuine(&frames);
        assert_eq!(code, Some(4), "{err}");
        assert!(
            frames.len() < FRAMES as usize,
            "the damaged chunk's frames are dropped"
        );
        crc_cases += usize::from(err.contains("chunk_crc_mismatch"));
    }
    assert!(
        crc_cases > 0,
        "some flips decompress and are caught by the CRC alone"
    );
}

#[test]
fn input_that_is_not_mcap_is_refused() {
    let dir = tmpdir("notmcap");
    let mut rng = 7u64;
    let random: Vec<u8> = (0..4096)
        .map(|_| {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 56) as u8
        })
        .collect();
    for (name, bytes) in [
        ("empty.mcap", Vec::new()),
        (
            "text.mcap",
            b"name = \"dam break\"\n[time]\nend = 1.0\n".to_vec(),
        ),
        ("random.mcap", random),
    ] {
        let input = dir.join(name);
        std::fs::write(&input, &bytes).expect("write");
        let o = recover_cli(&[&input], &[]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains("is not an MCAP recording"), "{name}: {err}");
        assert_eq!(
            std::fs::read(&input).expect("read"),
            bytes,
            "{name} untouched"
        );
        assert!(
            !recorder::default_output(&input).exists(),
            "{name}: no output"
        );
    }
}

#[test]
fn recover_never_overwrites_and_a_second_run_destroys_nothing() {
    let dir = tmpdir("twice");
    let b = five_chunk_file(&dir.join("src.mcap"));
    let input = dir.join("run.mcap");
    let killed = common::killed_layout(&b, 0.5);
    std::fs::write(&input, &killed).expect("write");
    let out = dir.join("run.recovered.mcap");
    assert_eq!(recorder::default_output(&input), out);
    let first = recover_cli(&[&input], &[]);
    assert!(first.status.success(), "{}", stderr(&first));
    let recovered = std::fs::read(&out).expect("recovered beside the input");
    let second = recover_cli(&[&input], &[]);
    assert_eq!(second.status.code(), Some(1));
    assert!(
        stderr(&second).contains("already exists"),
        "{}",
        stderr(&second)
    );
    assert_eq!(
        std::fs::read(&out).expect("out"),
        recovered,
        "first output kept"
    );
    assert_eq!(std::fs::read(&input).expect("in"), killed, "input kept");
    // Never in place, not even when asked to overwrite.
    let inplace = recover_cli(&[&input], &["-o", input.to_str().unwrap(), "--overwrite"]);
    assert_eq!(inplace.status.code(), Some(1));
    assert_eq!(std::fs::read(&input).expect("in"), killed, "input kept");
    // --overwrite replaces the output only.
    let again = recover_cli(&[&input], &["--overwrite"]);
    assert!(again.status.success(), "{}", stderr(&again));
    // Recovering the recovered file works and keeps every frame.
    let o2 = recover_cli(&[&out], &[]);
    assert!(o2.status.success(), "{}", stderr(&o2));
    let w1 = common::walk(&recovered);
    let w2 = common::walk(&std::fs::read(dir.join("run.recovered.recovered.mcap")).expect("2nd"));
    assert_eq!(
        sequences(
            &common::on(&w1, recorder::TOPIC_PARTICLES)
                .cloned()
                .collect::<Vec<_>>()
        ),
        sequences(
            &common::on(&w2, recorder::TOPIC_PARTICLES)
                .cloned()
                .collect::<Vec<_>>()
        )
    );
}
