//! `replay` on real recordings (the real binaries under `launch`) and on
//! damaged files.

use sph_lcs_tests::procs::pipeline_bins;
use sph_replay::read::{Event, RecordingReader};
use sph_replay::{ReplayOptions, WindowSpec};
use sph_wire::FtleRecord;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sph-replay-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A real run recorded once per test process: Taylor–Green (periodic in x and
/// y) to t = 0.3 s, live sliding window 3 frames, forward lag 2.
fn recording() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let out = tmpdir("rec").join("tg.mcap");
        launch_taylor_green(&[], &out);
        out
    })
}

/// [`recording`]'s run with `extra` launch arguments, to `out`.
fn launch_taylor_green(extra: &[&str], out: &Path) {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/taylor_green_2d.toml");
    let args = [
        "--end",
        "0.3",
        "--forward-lag",
        "2",
        "--backward-window",
        "3",
    ];
    launch(&scene, &[&args[..], extra].concat(), out);
}

/// Run `launch SCENE ARGS -o OUT` to completion; panics with its stderr on failure.
fn launch(scene: &Path, args: &[&str], out: &Path) {
    let st = Command::new(pipeline_bins().join("launch"))
        .arg(scene)
        .args(args)
        .arg("-o")
        .arg(out)
        .stdin(std::process::Stdio::null())
        .output()
        .expect("launch runs");
    assert!(
        st.status.success(),
        "launch failed: {}",
        String::from_utf8_lossy(&st.stderr)
    );
}

type Ftle = BTreeMap<(String, u64), (u64, f64, Vec<FtleRecord>)>;

/// Every FTLE message by (topic, frame index): (kind, horizon, records).
fn ftle_messages(path: &Path) -> Ftle {
    let mut r = RecordingReader::open(path).expect("open");
    let mut m = Ftle::new();
    while let Some(ev) = r.next_event().expect("valid file") {
        if let Event::Ftle { topic, frame } = ev {
            assert!(frame.exact_header);
            m.insert(
                (topic, frame.header.index),
                (
                    u64::from(frame.header.kind),
                    frame.header.horizon,
                    frame.records,
                ),
            );
        }
    }
    m
}

fn assert_bitwise_equal(live: &Ftle, replayed: &Ftle) -> usize {
    assert_eq!(
        live.keys().collect::<Vec<_>>(),
        replayed.keys().collect::<Vec<_>>(),
        "same FTLE messages"
    );
    let mut n = 0;
    for (k, (kind, w, recs)) in live {
        let (kind2, w2, recs2) = &replayed[k];
        assert_eq!(kind, kind2, "{k:?}");
        assert_eq!(w.to_bits(), w2.to_bits(), "{k:?} window");
        assert_eq!(recs.len(), recs2.len(), "{k:?}");
        for (a, b) in recs.iter().zip(recs2) {
            assert_eq!(a.id, b.id);
            assert_eq!(a.flags, b.flags, "{k:?} particle {}", a.id);
            assert_eq!(a.pos, b.pos);
            assert_eq!(
                a.ftle.to_bits(),
                b.ftle.to_bits(),
                "{k:?} particle {}: live {} replay {}",
                a.id,
                a.ftle,
                b.ftle
            );
            n += 1;
        }
    }
    n
}

#[test]
fn replay_with_the_live_parameters_reproduces_the_live_ftle_channels_bit_for_bit() {
    let rec = recording();
    let dir = tmpdir("live");
    let out = dir.join("re.mcap");
    let before = std::fs::read(rec).expect("read");
    let s = sph_replay::replay_ftle(rec, &out, &ReplayOptions::default()).expect("replay");
    assert_eq!(
        s.params.backward_window,
        Some(3),
        "live window from metadata"
    );
    assert_eq!(s.params.forward_lag, 2, "live lag from metadata");
    assert!(
        s.params.periodicity.axes[0].is_some() && s.params.periodicity.axes[1].is_some(),
        "periodic axes from the attached scene"
    );
    let n = assert_bitwise_equal(&ftle_messages(rec), &ftle_messages(&out));
    assert!(n > 1000, "compared {n} values");
    assert_eq!(
        std::fs::read(rec).expect("read"),
        before,
        "original untouched"
    );
    // The output opens the same way: info sees the same channels.
    let a = sph_replay::info(rec).expect("info");
    let b = sph_replay::info(&out).expect("info");
    let topics = |i: &sph_replay::RecordingInfo| {
        let mut t: Vec<(String, u64)> = i
            .channels
            .iter()
            .map(|c| (c.topic.clone(), c.messages))
            .collect();
        t.sort();
        t
    };
    assert_eq!(topics(&a), topics(&b));
    assert!(b.metadata.contains_key("replay"));
}

/// Composed FTLE in both directions (issue 17) end to end: a live run with
/// `--ftle-method composed` is replayed with its own parameters (the method
/// comes from the run metadata) bit for bit, FTLE⁺ included; replayed with
/// `direct` instead, its FTLE⁺ differs (so the live FTLE⁺ really was
/// composed: over this short lag the two agree only to discretisation
/// error).
#[test]
fn a_composed_live_run_replays_bit_for_bit_in_both_directions() {
    let dir = tmpdir("composed");
    let rec = dir.join("tg-composed.mcap");
    launch_taylor_green(&["--ftle-method", "composed"], &rec);
    let live = ftle_messages(&rec);
    let out = dir.join("re.mcap");
    sph_replay::replay_ftle(&rec, &out, &ReplayOptions::default()).expect("replay");
    let n = assert_bitwise_equal(&live, &ftle_messages(&out));
    assert!(n > 1000, "compared {n} values");
    let forward = |m: &Ftle| -> Vec<f64> {
        m.iter()
            .filter(|((t, _), _)| t.contains("forward"))
            .flat_map(|(_, (_, _, r))| r.iter().map(|x| x.ftle))
            .collect()
    };
    assert!(!forward(&live).is_empty(), "live FTLE⁺ frames");
    let direct_out = dir.join("direct.mcap");
    let direct = ReplayOptions {
        method: Some(ftle_daemon::composed::BackwardMethod::Direct),
        ..ReplayOptions::default()
    };
    sph_replay::replay_ftle(&rec, &direct_out, &direct).expect("direct replay");
    let (c, d) = (forward(&live), forward(&ftle_messages(&direct_out)));
    assert_eq!(c.len(), d.len());
    let differ = c
        .iter()
        .zip(&d)
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count();
    assert!(
        differ > c.len() / 2,
        "{differ} of {} FTLE⁺ values differ from direct",
        c.len()
    );
}

#[test]
fn other_parameters_change_the_field_and_a_long_lag_gives_forward_ftle_offline() {
    let rec = recording();
    let dir = tmpdir("params");
    let frames = sph_replay::info(rec).expect("info").channels[0].messages as usize;
    let lag = frames - 1; // longer than the live ring (3 + 1 frames) held
    let out = dir.join("lag.mcap");
    let s = sph_replay::replay_ftle(
        rec,
        &out,
        &ReplayOptions {
            forward_lag: Some(lag),
            backward_window: WindowSpec::RefPos,
            copy_particles: false,
            ..ReplayOptions::default()
        },
    )
    .expect("replay");
    assert_eq!(s.forward, 1, "FTLE+ of frame 0 over the whole run");
    assert_eq!(s.backward as usize, frames);
    assert_eq!(s.params.forward_lag, lag);
    let m = ftle_messages(&out);
    let (_, w, f) = &m[&("/ftle/forward".to_string(), 0)];
    assert!(*w > 0.0);
    assert!(f.iter().all(|r| r.ftle.is_finite() && r.ftle >= 0.0));
    // An FTLE-only output still draws (positions come from the FTLE records).
    sph_replay::render_png(
        &out,
        Some(0),
        &dir.join("lag.png"),
        &sph_replay::RenderOptions::new(sph_replay::Field::FtleForward),
    )
    .expect("png of an FTLE-only file");
    // Eq. (16) and a wider kernel give a different, still finite field.
    let out16 = dir.join("eq16.mcap");
    sph_replay::replay_ftle(
        rec,
        &out16,
        &ReplayOptions {
            kernel: ftle::KernelConfiguration::Reference,
            h_factor: 1.5,
            ..ReplayOptions::default()
        },
    )
    .expect("replay eq16");
    let live = ftle_messages(rec);
    let e16 = ftle_messages(&out16);
    let k = ("/ftle/backward".to_string(), 2);
    let differs = live[&k]
        .2
        .iter()
        .zip(&e16[&k].2)
        .any(|(a, b)| a.ftle != b.ftle);
    assert!(differs, "other parameters, other values");
    assert!(e16[&k].2.iter().all(|r| r.ftle.is_finite()));
}

#[test]
fn info_reports_channels_counts_time_range_and_run_metadata() {
    let i = sph_replay::info(recording()).expect("info");
    assert!(i.indexed && i.truncated_at.is_none());
    let by: BTreeMap<_, _> = i
        .channels
        .iter()
        .map(|c| (c.topic.as_str(), c.messages))
        .collect();
    let n = by["/particles"];
    assert!(n >= 3);
    assert_eq!(by["/ftle/backward"], n);
    assert_eq!(by["/ftle/forward"], n - 2);
    assert_eq!(by["/frame_headers"], n + n + n - 2);
    assert_eq!(i.dim, Some(2));
    let (t0, t1) = i.time_range.expect("time range");
    assert!(t0 == 0.0 && (t1 - 0.3).abs() < 1e-9, "{t0} {t1}");
    assert_eq!(i.metadata["run"]["forward_lag_frames"], "2");
    assert_eq!(i.attachments.len(), 1);
    let j = i.json();
    assert_eq!(j["channels"][0]["topic"], "/particles");
    assert_eq!(j["metadata"]["run_end"]["end"], "Complete");
    assert!(i.table().contains("/ftle/forward"));
    let (_, scene) = i.scene.as_ref().expect("scene attached");
    assert!(scene.contains("periodic"), "the Taylor–Green scene text");
    assert!(j["scene"]["text"]
        .as_str()
        .is_some_and(|t| t.contains("[domain]")));
}

#[test]
fn export_writes_a_vtp_per_frame_and_a_pvd_series_with_ftle_fields() {
    let dir = tmpdir("vtk");
    let s = sph_replay::export_vtk(recording(), &dir).expect("export");
    assert!(s.frames >= 3);
    assert_eq!(s.with_backward, s.frames);
    assert_eq!(s.with_forward, s.frames - 2);
    let pvd = std::fs::read_to_string(&s.pvd).expect("pvd");
    assert_eq!(pvd.matches("<DataSet").count() as u64, s.frames);
    let v = std::fs::read_to_string(dir.join("frame_000000.vtp")).expect("vtp");
    for name in [
        "velocity",
        "pressure",
        "density",
        "\"id\"",
        "flags",
        "ftle_backward_lambdaT",
        "ftle_forward_lambdaT",
        "\"vorticity\" NumberOfComponents=\"3\"",
        "q_criterion",
        "Points",
    ] {
        assert!(v.contains(name), "{name} in the vtp");
    }
}

fn png_size(p: &Path) -> (u32, u32) {
    let b = std::fs::read(p).expect("png");
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n");
    let w = u32::from_be_bytes(b[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(b[20..24].try_into().unwrap());
    (w, h)
}

#[test]
fn png_and_the_window_study_write_pictures_and_a_table() {
    let dir = tmpdir("png");
    let out = dir.join("f.png");
    let k = sph_replay::render_png(
        recording(),
        Some(1),
        &out,
        &sph_replay::RenderOptions::new(sph_replay::Field::FtleForward),
    )
    .expect("png");
    assert_eq!(k, 1);
    assert_eq!(png_size(&out).0, 1000);
    let err = sph_replay::render_png(
        recording(),
        Some(9999),
        &out,
        &sph_replay::RenderOptions::new(sph_replay::Field::Speed),
    )
    .expect_err("no such frame");
    assert!(err.to_string().contains("9999"));
    let o = sph_replay::StudyOptions {
        windows: vec![1, 2, 3, 4],
        frame: None,
        threshold: 2.0,
        h_factor: 1.0,
        width: 600,
        method: ftle_daemon::composed::BackwardMethod::Direct,
    };
    let (rows, md) = sph_replay::study_windows(recording(), &dir, &o).expect("study");
    assert_eq!(rows.len(), 4);
    assert!(rows.windows(2).all(|w| w[1].window_s > w[0].window_s));
    // Stretching grows with the window in Taylor–Green's strain.
    assert!(rows[3].mean > rows[0].mean, "{rows:?}");
    for r in &rows {
        assert_eq!(png_size(&r.png).0, 600);
    }
    let t = std::fs::read_to_string(md).expect("table");
    assert!(t.matches("| ").count() > 20, "{t}");
    // The composed evaluation (its interval gradients from the quadratic
    // least-squares fit, `ftle::IntervalFit::Quadratic`): over 1–4 intervals
    // of this smooth flow, where neighbours stay within the support, it
    // agrees with the direct one (eq. 18, the renormalised linear estimate)
    // to discretisation error (measured: see the print; over one interval
    // mean λT 0.34% apart, max 2.2%, where the two estimates differ most).
    let cdir = dir.join("composed");
    let oc = sph_replay::StudyOptions {
        method: ftle_daemon::composed::BackwardMethod::Composed,
        ..o.clone()
    };
    let (crows, _) = sph_replay::study_windows(recording(), &cdir, &oc).expect("composed study");
    for (d, c) in rows.iter().zip(&crows) {
        println!(
            "W = {}: direct mean {:.6} max {:.6}, composed mean {:.6} max {:.6}",
            d.frames, d.mean, d.max, c.mean, c.max
        );
        assert_eq!(d.matched, c.matched);
        // Measured: mean λT within 0.5% for W = 1–4; 2% leaves room for
        // platform round-off in the recording, and a wrong product (a
        // factor lost or doubled) is off by 25% or more at W = 4.
        assert!(
            (c.mean - d.mean).abs() <= 0.02 * d.mean,
            "W = {}: {} vs {}",
            d.frames,
            c.mean,
            d.mean
        );
    }
}

/// Every prefix of a real file reads without panicking: each is either the
/// frames it holds (a killed writer) or an error naming the file and offset.
#[test]
fn a_truncated_recording_replays_the_frames_it_holds() {
    let rec = recording();
    let bytes = std::fs::read(rec).expect("read");
    let dir = tmpdir("trunc");
    let cut = dir.join("cut.mcap");
    // The recorder's chunks are 16 MiB: a small run is one chunk, so cut the
    // uncompressed-chunk-free way: rewrite with small chunks first.
    let small = dir.join("small.mcap");
    sph_replay::replay_ftle(
        rec,
        &small,
        &ReplayOptions {
            writer: recorder::WriterOptions {
                chunk_size: 64 << 10,
                ..recorder::WriterOptions::default()
            },
            ..ReplayOptions::default()
        },
    )
    .expect("rewrite");
    let small_bytes = std::fs::read(&small).expect("read");
    let full = sph_replay::info(&small).expect("info").channels[0].messages;
    std::fs::write(&cut, &small_bytes[..small_bytes.len() * 6 / 10]).expect("write");
    let i = sph_replay::info(&cut).expect("a truncated file is readable");
    assert!(i.truncated_at.is_some());
    let held = i.channels[0].messages;
    assert!(held > 0 && held < full, "{held} of {full}");
    let s = sph_replay::replay_ftle(&cut, &dir.join("re.mcap"), &ReplayOptions::default())
        .expect("replay of a truncated file");
    assert!(s.truncated_at.is_some());
    assert!(s.frames > 0 && s.frames <= held);
    // A prefix that is not even a header: an error naming the file.
    std::fs::write(&cut, &bytes[..5]).expect("write");
    let e = sph_replay::info(&cut).expect_err("5 bytes are not a recording");
    assert!(e.to_string().contains("cut.mcap"), "{e}");
}

#[test]
fn a_corrupt_byte_is_an_error_naming_the_file_and_offset() {
    let rec = recording();
    let mut bytes = std::fs::read(rec).expect("read");
    let dir = tmpdir("corrupt");
    let bad = dir.join("bad.mcap");
    let at = bytes.len() / 2;
    bytes[at] ^= 0x5a;
    std::fs::write(&bad, &bytes).expect("write");
    let e = sph_replay::replay_ftle(&bad, &dir.join("o.mcap"), &ReplayOptions::default())
        .expect_err("corrupt chunk");
    let msg = e.to_string();
    assert!(msg.contains("bad.mcap") && msg.contains("byte"), "{msg}");
    assert!(msg.contains("recorder recover"), "{msg}");
}

/// A real crash: the recorder is killed with -9 mid-run (its file has no
/// summary and maybe a torn chunk); replay works on the frames it holds.
#[test]
fn a_recording_from_a_killed_recorder_replays_the_frames_it_holds() {
    use std::time::{Duration, Instant};
    let dir = tmpdir("kill9");
    let out = dir.join("gyre.mcap");
    let err = dir.join("launch.err");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/double_gyre_2d.toml");
    let mut child = Command::new(pipeline_bins().join("launch"))
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&err).expect("stderr file"))
        .spawn()
        .expect("launch starts");
    let t = Instant::now();
    let pid: i32 = loop {
        let e = std::fs::read_to_string(&err).unwrap_or_default();
        if let Some(p) = e
            .lines()
            .find(|l| l.starts_with("launch: pids"))
            .and_then(|l| {
                l.split_whitespace()
                    .find_map(|kv| kv.strip_prefix("recorder="))
            })
        {
            break p.parse().expect("pid");
        }
        assert!(t.elapsed() < Duration::from_secs(60), "no pids line:\n{e}");
        std::thread::sleep(Duration::from_millis(20));
    };
    // Wait until a few chunks are on disk, then kill the recorder.
    while std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0) < 12 << 20 {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "recording did not grow"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // SAFETY: plain kill(2) of a child process we started (through launch).
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    let st = child.wait().expect("launch exits");
    assert!(!st.success(), "launch reports the killed recorder");
    let i = sph_replay::info(&out).expect("a crashed run's file is readable");
    assert!(!i.indexed, "no summary after kill -9");
    let held = i
        .channels
        .iter()
        .find(|c| c.topic == "/particles")
        .map_or(0, |c| c.messages);
    assert!(held >= 2, "frames held: {held}");
    let s = sph_replay::replay_ftle(&out, &dir.join("re.mcap"), &ReplayOptions::default())
        .expect("replay of a crashed run");
    assert!(s.frames >= 2 && s.frames <= held);
    assert_eq!(s.backward, s.frames);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording of `n` particle frames (a 10×10 lattice) and no FTLE at all,
/// written with the recorder's own sink (a `launch --no-ftle` file).
fn particles_only(path: &Path, n: u64) {
    use sph_wire::{kind, FrameHeader, ParticleRecord, WireRecord};
    let mut sink =
        recorder::McapSink::create(path, &recorder::WriterOptions::default()).expect("sink");
    for k in 0..n {
        let recs: Vec<ParticleRecord> = (0..100)
            .map(|i| ParticleRecord {
                pos: [(i % 10) as f64 * 0.1, (i / 10) as f64 * 0.1, 0.0],
                volume: 0.01,
                rho: 1000.0,
                id: i as u64,
                ..Default::default()
            })
            .collect();
        let h = FrameHeader {
            index: k,
            time: k as f64 * 0.1,
            h: 0.2,
            count: 100,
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
}

/// Issue 12: `replay png` without `--frame` draws the last frame that has the
/// requested field (FTLE⁽⁺⁾ of the last L frames is never computed), and a
/// frame without FTLE⁽⁻⁾ gets an error about FTLE⁽⁻⁾, not FTLE⁽⁺⁾'s lag.
#[test]
fn png_default_frame_is_the_last_with_the_field_and_errors_name_the_field() {
    let dir = tmpdir("png-default");
    let out = dir.join("f.png");
    let last_forward = ftle_messages(recording())
        .keys()
        .filter(|(t, _)| t == "/ftle/forward")
        .map(|(_, k)| *k)
        .max()
        .expect("the recording has FTLE+");
    let k = sph_replay::render_png(
        recording(),
        None,
        &out,
        &sph_replay::RenderOptions::new(sph_replay::Field::FtleForward),
    )
    .expect("the last frame with FTLE+ is drawn");
    assert_eq!(k, last_forward);
    assert_eq!(png_size(&out).0, 1000);

    let none = dir.join("no-ftle.mcap");
    particles_only(&none, 3);
    let backward = sph_replay::RenderOptions::new(sph_replay::Field::FtleBackward);
    for frame in [Some(1), None] {
        let e = sph_replay::render_png(&none, frame, &out, &backward)
            .expect_err("no FTLE- in the file")
            .to_string();
        assert!(e.contains("FTLE⁽⁻⁾"), "{frame:?}: names FTLE-: {e}");
        assert!(!e.contains("FTLE⁽⁺⁾"), "{frame:?}: not FTLE+: {e}");
        assert!(
            e.contains("replay ftle"),
            "{frame:?}: says how to get it: {e}"
        );
        if frame.is_some() {
            assert!(e.contains("frame 1"), "names the frame: {e}");
        }
    }
    // Speed exists on every frame: the default is the last frame.
    let k = sph_replay::render_png(
        &none,
        None,
        &out,
        &sph_replay::RenderOptions::new(sph_replay::Field::Speed),
    )
    .expect("speed");
    assert_eq!(k, 2);
}

/// `--forward-horizon` in seconds: 0.1 s is two of Taylor–Green's 0.05 s
/// intervals, so the FTLE⁺ of frame 0 has horizon 0.1 s and the bookkeeping
/// lag is 2; 0.12 s (2.4 intervals) is refused, naming the flag.
#[test]
fn a_forward_horizon_in_seconds_becomes_frames_of_the_recorded_interval() {
    let rec = recording();
    let dir = tmpdir("horizon");
    let out = dir.join("h.mcap");
    let opts = |s: f64| ReplayOptions {
        forward_horizon: Some(s),
        copy_particles: false,
        ..ReplayOptions::default()
    };
    let s = sph_replay::replay_ftle(rec, &out, &opts(0.1)).expect("replay");
    assert_eq!(s.params.forward_lag, 2);
    let m = ftle_messages(&out);
    let (_, w, _) = &m[&("/ftle/forward".to_string(), 0)];
    assert!((w - 0.1).abs() < 1e-9, "horizon {w}");
    let e = sph_replay::replay_ftle(rec, &dir.join("bad.mcap"), &opts(0.12)).expect_err("2.4");
    assert!(e.to_string().contains("--forward-horizon"), "{e}");
    assert!(e.to_string().contains("2.4000 output intervals"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `replay probe` on a real run of the still tank (`hydrostatic_2d.toml`:
/// H = 1 m of water, Δx = 0.02 m, h = 0.04 m, to t = 2 s) at five points,
/// including one on the left wall and one on the bottom, where the kernel
/// support holds fluid on one side only (the recording has no ghosts).
///
/// - Time mean over t ∈ [0.5, 2] s within 0.5% of ρ0 g (H − y): the issue's
///   tolerance. Measured +0.11% to +0.31%.
/// - Every frame within 1%: the weakly compressible tank rings acoustically
///   (period ≈ 1 s here, ±0.35% about the mean), a physical oscillation of
///   the run, not of the probe.
///
/// A Shepard average alone (no linear correction; checked by forcing the
/// fallback) reads the bottom 1.6% low (9651 vs 9810 Pa at t = 2 s: the
/// one-sided support averages particles about 0.4h above the point) and
/// fails both bounds there.
#[test]
fn probe_reads_the_hydrostatic_pressure_in_the_bulk_on_the_wall_and_the_bottom() {
    let dir = tmpdir("probe");
    let out = dir.join("hs.mcap");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/hydrostatic_2d.toml");
    launch(&scene, &["--no-ftle"], &out);
    let points = [
        [0.5, 0.0, 0.0],
        [0.0, 0.5, 0.0],
        [0.5, 0.25, 0.0],
        [0.5, 0.5, 0.0],
        [0.5, 0.75, 0.0],
    ];
    let s = sph_replay::probe(&out, &points, sph_replay::ProbeField::Pressure).expect("probe");
    assert_eq!(s.columns[1], "p@(0,0.5)");
    assert_eq!(s.times.len(), 21);
    assert_eq!(s.empty_cells(), 0);
    assert_eq!(s.shepard_fallbacks, 0);
    let (rho0, g, h) = (1000.0, 9.81, 1.0);
    for (k, p) in points.iter().enumerate() {
        let exact = rho0 * g * (h - p[1]);
        let late: Vec<f64> = s
            .times
            .iter()
            .zip(&s.rows)
            .filter(|(t, _)| **t >= 0.5 - 1e-9)
            .map(|(_, r)| r[k].expect("value"))
            .collect();
        let mean = late.iter().sum::<f64>() / late.len() as f64;
        assert!(
            (mean / exact - 1.0).abs() < 5e-3,
            "{p:?}: mean {mean} vs {exact}"
        );
        for v in &late {
            assert!((v / exact - 1.0).abs() < 1e-2, "{p:?}: {v} vs {exact}");
        }
    }
    // The CLI writes the same numbers as CSV.
    let csv = dir.join("p.csv");
    let st = Command::new(pipeline_bins().join("replay"))
        .args(["probe"])
        .arg(&out)
        .args(["--at", "0.5,0", "--line", "0.5,0.25:0.5,0.75:3", "--csv"])
        .arg(&csv)
        .output()
        .expect("replay runs");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let text = std::fs::read_to_string(&csv).expect("csv");
    let last: Vec<f64> = text
        .lines()
        .last()
        .expect("rows")
        .split(',')
        .map(|x| x.parse().expect("number"))
        .collect();
    let want = s.rows.last().expect("rows");
    assert_eq!(last[0], 2.0);
    assert_eq!(last[1], want[0].expect("p"));
    assert_eq!(
        last[2..],
        [want[2].unwrap(), want[3].unwrap(), want[4].unwrap()]
    );
    assert!(text.starts_with("t,p@(0.5;0),p@(0.5;0.25)"), "{text:.60}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `replay ridges` end to end on a recording: the ridges found are written
/// consistently to all three outputs (the VTK file's point and line counts,
/// one CSV row per point, the PNG),
/// each point lies inside the domain, and a field that is not FTLE is
/// refused with the reason.
#[test]
fn ridges_are_written_as_vtk_polylines_csv_and_a_picture() {
    let dir = tmpdir("ridges");
    let o = sph_replay::RidgeOptions {
        frame: None,
        field: sph_replay::Field::FtleBackward,
        quantile: 0.8,
        min_points: 3,
        vtk: Some(dir.join("r.vtp")),
        csv: Some(dir.join("r.csv")),
        png: Some(dir.join("r.png")),
        width: 500,
        view: None,
    };
    let (k, lines) = sph_replay::export_ridges(recording(), &o).expect("ridges");
    let n: usize = lines.iter().map(|l| l.points.len()).sum();
    println!("frame {k}: {} ridges, {n} points", lines.len());
    let vtp = std::fs::read_to_string(dir.join("r.vtp")).expect("vtp");
    assert!(vtp.contains(&format!("NumberOfPoints=\"{n}\"")), "{vtp}");
    assert!(vtp.contains(&format!("NumberOfLines=\"{}\"", lines.len())));
    let rows = std::fs::read_to_string(dir.join("r.csv")).expect("csv");
    assert_eq!(rows.lines().count(), n + 1);
    assert_eq!(png_size(&dir.join("r.png")).0, 500);
    for l in &lines {
        assert!(l.points.len() >= 3);
        for p in &l.points {
            assert!(p.x.is_finite() && p.y.is_finite());
        }
    }
    let e = sph_replay::export_ridges(
        recording(),
        &sph_replay::RidgeOptions {
            field: sph_replay::Field::Speed,
            ..o.clone()
        },
    )
    .expect_err("speed has no LCS ridges");
    assert!(e.to_string().contains("ftle-backward"), "{e}");
}

/// `replay ridges` on a 3D frame writes the FTLE⁻ ridge surface as points
/// with normals. The recording is written with the recorder's own sink: one
/// particle frame of a 21³ lattice (Δx = 0.05, h = 2Δx) and its FTLE⁻ frame
/// holding a Gaussian ridge on the sphere of radius 0.3 (6Δx; `ftle`'s
/// `ridge_surfaces.rs` tests the operator itself). Asserted: a surface (not
/// curves), the VTK file's point and vertex counts and one CSV row per
/// point, every point within Δx of the sphere (the operator's accuracy is
/// `ridge_surfaces.rs`'; on a sphere of only 6Δx the kernel's inward bias,
/// about 2σ²/R = 0.36Δx, adds to the scatter: worst 0.53Δx here) with a unit
/// normal within 5° of the radius, and `--png` refused for a 3D frame with
/// the reason.
#[test]
fn ridges_of_a_3d_frame_are_written_as_surface_points_with_normals() {
    use sph_wire::{kind, FrameHeader, FtleRecord, ParticleRecord, WireRecord};
    let dir = tmpdir("ridges3d");
    let path = dir.join("s3.mcap");
    let (dx, r0) = (0.05, 0.3);
    let recs: Vec<ParticleRecord> = (0..21 * 21 * 21)
        .map(|i| {
            let c = [i % 21, (i / 21) % 21, i / 441].map(|k| k as f64 * dx - 0.5);
            ParticleRecord {
                pos: c,
                ref_pos: c,
                volume: dx * dx * dx,
                rho: 1000.0,
                id: i as u64,
                ..Default::default()
            }
        })
        .collect();
    let ftle: Vec<FtleRecord> = recs
        .iter()
        .map(|r| {
            let d = glam::DVec3::from_array(r.pos).length() - r0;
            FtleRecord {
                pos: r.pos,
                ftle: (-(d / 0.1).powi(2)).exp(),
                id: r.id,
                ..Default::default()
            }
        })
        .collect();
    let mut sink =
        recorder::McapSink::create(&path, &recorder::WriterOptions::default()).expect("sink");
    // As launch writes it: the run had FTLE, so a frame waits for its FTLE⁻.
    let meta = std::collections::BTreeMap::from([("ftle".to_string(), "true".to_string())]);
    sink.write_metadata("run", meta).expect("metadata");
    let h = FrameHeader {
        index: 0,
        time: 1.0,
        h: 2.0 * dx,
        dx,
        count: recs.len() as u64,
        dim: 3,
        kind: kind::PARTICLES,
        ..Default::default()
    };
    sink.write_frame::<ParticleRecord>(
        recorder::TOPIC_PARTICLES,
        &h,
        ParticleRecord::as_bytes(&recs),
    )
    .expect("frame");
    let hb = FrameHeader {
        kind: kind::FTLE_BACKWARD,
        horizon: 1.0,
        ..h
    };
    sink.write_frame::<FtleRecord>(
        recorder::TOPIC_FTLE_BACKWARD,
        &hb,
        FtleRecord::as_bytes(&ftle),
    )
    .expect("ftle frame");
    sink.finish().expect("finish");
    let o = sph_replay::RidgeOptions {
        frame: None,
        field: sph_replay::Field::FtleBackward,
        quantile: 0.9,
        min_points: 5,
        vtk: Some(dir.join("s.vtp")),
        csv: Some(dir.join("s.csv")),
        png: None,
        width: 500,
        view: None,
    };
    let (k, set) = sph_replay::export_ridge_set(&path, &o).expect("ridges");
    let sph_replay::RidgeSet::Surface(pts) = set else {
        panic!("a 3D frame gave curves");
    };
    let n = pts.len();
    println!("frame {k}: {n} surface points");
    assert!(n > 100, "{n} points");
    let vtp = std::fs::read_to_string(dir.join("s.vtp")).expect("vtp");
    assert!(
        vtp.contains(&format!("NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\"")),
        "{vtp}"
    );
    assert!(vtp.contains("Name=\"Normals\""));
    let rows = std::fs::read_to_string(dir.join("s.csv")).expect("csv");
    assert_eq!(rows.lines().count(), n + 1);
    for q in &pts {
        assert!(
            (q.p.length() - r0).abs() <= dx,
            "point {:?} off the sphere",
            q.p
        );
        assert!((q.normal.length() - 1.0).abs() < 1e-12);
        let cos = q.normal.dot(q.p.normalize()).abs();
        assert!(
            cos >= 5f64.to_radians().cos(),
            "normal {:?} at {:?}",
            q.normal,
            q.p
        );
    }
    let e = sph_replay::export_ridge_set(
        &path,
        &sph_replay::RidgeOptions {
            png: Some(dir.join("s.png")),
            ..o.clone()
        },
    )
    .expect_err("a 3D ridge surface is not drawn");
    assert!(e.to_string().contains("3D"), "{e}");
    assert!(!dir.join("s.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Vorticity and Q of a recorded Taylor–Green frame against the exact field:
/// u = −U cos kx sin ky, v = U sin kx cos ky, decaying as e^{−8π² t/Re}, so
/// ω = 2Uk cos kx cos ky and Q = (Uk)² (cos²kx cos²ky − sin²kx sin²ky), times
/// the decay (squared for Q). Particles within 2h of the box edge are left
/// out: the frame does not say the box is periodic, so their support is
/// one-sided there. The frame is the one at t = 0.05 s, where the solver's
/// velocity is within 0.25% (RMS) of the exact field; at this Δx = 1/50 the
/// run's velocity field degrades after t ≈ 0.15 s (26% RMS at t = 0.3 s,
/// noted on the solver issue), which would test the solver, not this.
/// Tolerance: relative RMS error below 5% for ω and 10% for Q (a product of
/// two gradients). Measured on the initial lattice: 1.75% for ω, the
/// corrected gradient's own O(Δx²) error at h = 2Δx. A curl of the wrong
/// sign (checked) gives 200%, and Q with strain and rotation swapped, −Q,
/// gives 200% too.
#[test]
fn vorticity_and_q_of_taylor_green_match_the_exact_field() {
    use std::f64::consts::PI;
    let (u, re, k) = (1.0, 100.0, 2.0 * PI);
    for field in [sph_replay::Field::Vorticity, sph_replay::Field::Q] {
        let (f, vals, _) = sph_replay::find_frame(recording(), Some(1), field).expect("frame");
        let t = f.particles.header.time;
        let h = f.particles.header.h;
        assert!((t - 0.05).abs() < 1e-9, "frame 1 is at t = {t}");
        let decay = (-8.0 * PI * PI * t / re).exp();
        let (mut num, mut den, mut n) = (0.0, 0.0, 0);
        for (r, v) in f.particles.records.iter().zip(&vals) {
            let (x, y) = (r.pos[0], r.pos[1]);
            if x < 2.0 * h || x > 1.0 - 2.0 * h || y < 2.0 * h || y > 1.0 - 2.0 * h {
                continue;
            }
            let (c, s) = ((k * x).cos() * (k * y).cos(), (k * x).sin() * (k * y).sin());
            let exact = match field {
                sph_replay::Field::Vorticity => 2.0 * u * k * c * decay,
                _ => (u * k * decay).powi(2) * (c * c - s * s),
            };
            assert!(v.is_finite(), "{field:?} at ({x}, {y})");
            num += (v - exact).powi(2);
            den += exact * exact;
            n += 1;
        }
        let err = (num / den).sqrt();
        println!("{field:?} at t = {t}: relative RMS error {err:.4} over {n} particles");
        let bound = if field == sph_replay::Field::Q {
            0.10
        } else {
            0.05
        };
        assert!(n > 1000 && err < bound, "{field:?}: {err} over {n}");
    }
}
