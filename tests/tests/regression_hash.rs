//! Behaviour pin: a short run of one 2D and one 3D scene under `launch` must
//! give the same `/particles` and `/ftle/*` payload bytes as the code at
//! `ba3b8e7` (before the restructuring of issue 11). The hashes below were
//! recorded from that commit with this very test (`PRINT_HASHES=1` prints the
//! current ones). A change that alters the physics on purpose updates the hash
//! in the same commit and says why in its message.
//!
//! Why a hash and no tolerance: the restructuring promises bit-for-bit the same
//! behaviour, and the solver is deterministic (1 vs 2 threads bitwise identical,
//! see solver/tests), so any difference at all is a behaviour change.

use sph_lcs_tests::procs::{pipeline_bins, Launched};
use sph_lcs_tests::recording::payload_hashes;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sphlcs-regress-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn run(name: &str, scene: Option<&Path>, end: &str, lag: &str) -> BTreeMap<String, (usize, u64)> {
    let dir = tmpdir(name);
    let out = dir.join("run.mcap");
    let mut args: Vec<String> = Vec::new();
    if let Some(s) = scene {
        args.push(s.display().to_string());
    }
    for a in [
        "-o",
        out.to_str().expect("utf-8 temp path"),
        "--end",
        end,
        "--forward-lag",
        lag,
    ] {
        args.push(a.to_string());
    }
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut l = Launched::start(&pipeline_bins().join("launch"), &argv, &dir, &[], false);
    let st = l.wait(Duration::from_secs(300));
    assert!(st.success(), "launch failed: {st:?}\n{}", l.err());
    let h = payload_hashes(&out);
    if std::env::var_os("PRINT_HASHES").is_some() {
        eprintln!("{name}: {h:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    h
}

fn expect(got: &BTreeMap<String, (usize, u64)>, want: &[(&str, usize, u64)]) {
    let want: BTreeMap<String, (usize, u64)> = want
        .iter()
        .map(|(t, n, h)| (t.to_string(), (*n, *h)))
        .collect();
    assert_eq!(
        got, &want,
        "payloads differ from the recorded ba3b8e7 run (topic -> (messages, FNV-1a))"
    );
}

#[test]
fn default_2d_dam_break_payloads_are_unchanged() {
    let got = run("default2d", None, "0.1", "2");
    expect(
        &got,
        &[
            ("/ftle/backward", 6, 5529083298011642548),
            ("/ftle/forward", 4, 13907122688735375803),
            ("/particles", 6, 2298177124594415195),
        ],
    );
}

#[test]
fn dam_break_3d_payloads_are_unchanged() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/dam_break_3d.toml");
    let got = run("dambreak3d", Some(&scene), "0.1", "2");
    expect(
        &got,
        &[
            ("/ftle/backward", 3, 3595688608993661845),
            ("/ftle/forward", 1, 2844874433980527656),
            ("/particles", 3, 1369623554926938897),
        ],
    );
}
