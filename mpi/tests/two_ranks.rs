//! Issue 19's prototype: `mpirun -np 2 solver-mpi` on the 2D dam break
//! agrees with the one-process run bit for bit, at every frame and in every
//! field (see the crate docs for why bitwise agreement is possible).
//! Needs OpenMPI (`mpirun`); built and run with `--features mpi`, which
//! `.ci/run` does after installing it.
#![cfg(feature = "mpi")]

use sph_mpi::{compare, load, run, Agreement};
use std::path::{Path, PathBuf};
use std::process::Command;

fn scene_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sph-mpi-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// `mpirun -np 2 solver-mpi SCENE --end END --dump OUT --threads 1`; returns
/// the ranks' report lines.
fn two_ranks(scene: &Path, end: f64, out: &Path) -> Vec<String> {
    let o = Command::new("mpirun")
        .args(["-np", "2", "--oversubscribe", "--bind-to", "none"])
        .arg(env!("CARGO_BIN_EXE_solver-mpi"))
        .arg(scene)
        .args(["--end", &end.to_string(), "--threads", "1", "--dump"])
        .arg(out)
        // CI runs as root, which OpenMPI refuses unless told.
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .expect("mpirun: install OpenMPI (apt-get install openmpi-bin libopenmpi-dev)");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "mpirun failed ({}):\n{err}", o.status);
    err.lines()
        .filter(|l| l.starts_with("solver-mpi: rank"))
        .map(str::to_owned)
        .collect()
}

/// The gathers a rank's report line counts.
fn gathers(line: &str) -> u64 {
    line.split(';')
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or(0)
}

fn agree_on(scene: &Path, end: f64, dir: &Path) -> usize {
    let one = dir.join("one.bin");
    let two = dir.join("two.bin");
    let o = run(load(scene, Some(end)).expect("scene"), Some(&one)).expect("one-process run");
    let lines = two_ranks(scene, end, &two);
    // Both ranks ran, and split the loops: without the split the test would
    // compare a run with itself.
    assert_eq!(lines.len(), 2, "{lines:?}");
    for l in &lines {
        assert!(
            l.contains(&format!("{} steps", o.steps)),
            "{l}, one process took {} steps",
            o.steps
        );
        assert!(gathers(l) > 1000, "{l}: the loops were not split");
    }
    match compare(&one, &two).expect("dumps") {
        Agreement::Bitwise { frames } => {
            assert_eq!(frames as u64, o.frames);
            frames
        }
        Agreement::Differs(d) => panic!("2 ranks differ from 1 process: {d}"),
    }
}

/// The SPHinXsys dam break (Δx = 0.025, 3,200 fluid and 2,292 ghost
/// particles, symplectic, as shipped) to t = 1 s: 1,342 steps, 101 frames.
#[test]
fn two_ranks_agree_bit_for_bit_with_one_process_on_the_2d_dam_break() {
    let dir = scratch("symplectic");
    let frames = agree_on(&scene_dir().join("sphinxsys_dam_break_2d.toml"), 1.0, &dir);
    assert!(frames > 50);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same with dual time stepping (its advection step builds a pair list
/// with its own parallel loops, which every rank runs whole).
#[test]
fn two_ranks_agree_bit_for_bit_with_dual_time_stepping() {
    let dir = scratch("dual");
    let text =
        std::fs::read_to_string(scene_dir().join("sphinxsys_dam_break_2d.toml")).expect("scene");
    assert!(text.contains("integrator = \"symplectic\""));
    let scene = dir.join("dual.toml");
    std::fs::write(
        &scene,
        text.replace("integrator = \"symplectic\"", "integrator = \"dual\""),
    )
    .expect("write");
    agree_on(&scene, 1.0, &dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The check itself can fail: one flipped bit in one density is found and
/// named (frame, field, particle).
#[test]
fn compare_names_the_first_differing_field() {
    let dir = scratch("flip");
    let scene = scene_dir().join("sphinxsys_dam_break_2d.toml");
    let a = dir.join("a.bin");
    run(load(&scene, Some(0.05)).expect("scene"), Some(&a)).expect("run");
    let mut bytes = std::fs::read(&a).expect("dump");
    let b = dir.join("b.bin");
    std::fs::write(&b, &bytes).expect("copy");
    assert!(matches!(
        compare(&a, &b).expect("dumps"),
        Agreement::Bitwise { .. }
    ));
    // Frame 0's record: length, header (48 B), ids, pos, vel, then rho.
    let n = u64::from_le_bytes(bytes[8 + 16..8 + 24].try_into().expect("8 bytes")) as usize;
    let rho7 = 8 + 48 + 8 * n + 2 * 16 * n + 8 * 7;
    bytes[rho7] ^= 1;
    std::fs::write(&b, &bytes).expect("write");
    match compare(&a, &b).expect("dumps") {
        Agreement::Differs(d) => {
            assert!(d.starts_with("frame 0 (step 0): rho of particle 7:"), "{d}")
        }
        other => panic!("a flipped bit was not found: {other:?}"),
    }
    // A dump is never overwritten.
    let e = run(load(&scene, Some(0.05)).expect("scene"), Some(&a)).expect_err("existing dump");
    assert!(format!("{e:#}").contains("must not exist"), "{e:#}");
    let _ = std::fs::remove_dir_all(&dir);
}
