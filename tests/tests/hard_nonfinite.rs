//! Hard case (issue 7): a run that goes non-finite, end to end. The real
//! `solver`, `ftle-daemon` and `recorder` under `launch`, on a scene that
//! genuinely blows up (no test hook): the solver must stop with a report naming
//! the step, the stage and the particles, launch must report the failure, and
//! the recording must hold every frame published before the failure.

use sph_lcs_tests::procs::pipeline_bins;
use sph_lcs_tests::recording;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The 2D dam break at Δx = 0.05 (800 fluid particles) run outside the
/// stability limit of its integrator: the symplectic position-Verlet scheme is
/// stable for acoustic waves up to c0Δt/h ≈ 2 and `cfl = 3` asks for 3 (the
/// scene validator allows up to 3), with h = Δx (few neighbours) and neither
/// δ-term nor viscosity to damp the growing mode. Measured: velocities reach
/// ~10⁴ m/s and a density turns negative at step 498 (t ≈ 0.17 s), after 17
/// frames. The same scene with h/Δx = 2 runs to the end, so this is the
/// instability, not a broken set-up.
const BLOW_UP: &str = r#"name = "blow-up"
dim = 2

[domain]
min = [0.0, 0.0]
max = [4.0, 3.0]

[resolution]
dx = 0.05
h_over_dx = 1.0

[time]
end = 1.0
output_interval = 0.01
integrator = "symplectic"
cfl = 3.0

[fluid]
rho0 = 1000.0
reference_velocity = 6.26

[[fluid-block]]
min = [0.0, 0.0]
max = [1.0, 2.0]
pressure = "hydrostatic"

[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [4.0, 3.0] }

[effects.gravity]
g = [0.0, -9.81]
"#;

const OUTPUT_INTERVAL: f64 = 0.01;
const FLUID_PARTICLES: usize = 800;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sphlcs-hard-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The solver's report, parsed from its `error: non-finite or non-physical
/// state (NaN, ∞ or ρ ≤ 0) at step S
/// (t = T s) after stage `STAGE`; first particles: (id I, …), …` line.
#[derive(Debug)]
struct Report {
    step: u64,
    time: f64,
    stage: String,
    ids: Vec<u64>,
}

fn parse_report(text: &str) -> Option<Report> {
    let line = text.lines().find(|l| l.contains("non-physical state"))?;
    let rest = line.split(" at step ").nth(1)?;
    let step = rest.split_whitespace().next()?.parse().ok()?;
    let time = rest
        .split("(t = ")
        .nth(1)?
        .split(' ')
        .next()?
        .parse()
        .ok()?;
    let stage = rest
        .split("after stage `")
        .nth(1)?
        .split('`')
        .next()?
        .to_string();
    let ids = rest
        .split("(id ")
        .skip(1)
        .filter_map(|s| s.split(',').next()?.trim().parse().ok())
        .collect();
    Some(Report {
        step,
        time,
        stage,
        ids,
    })
}

/// Exit code 2 from launch naming the solver; the solver's own report (relayed
/// by launch) names step, stage and particles; the recording is finished and
/// holds exactly the frames at k·Δt_out < t_fail (the failing step is never
/// published), each complete and finite, and the solver's end marker counts
/// the same number, so nothing published was lost.
#[test]
fn blow_up_stops_with_a_report_and_the_recording_keeps_every_frame_before_it() {
    let dir = tmpdir("nonfinite");
    let scene = dir.join("blow_up.toml");
    std::fs::write(&scene, BLOW_UP).expect("scene");
    let out = dir.join("run.mcap");
    let (err_path, out_path) = (dir.join("launch.err"), dir.join("launch.out"));
    let mut child = Command::new(pipeline_bins().join("launch"))
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).expect("stdout file"))
        .stderr(std::fs::File::create(&err_path).expect("stderr file"))
        .spawn()
        .expect("launch starts");
    let t = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break st;
        }
        if t.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("launch still running after 120 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = std::fs::read_to_string(&err_path).unwrap_or_default();
    let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
    eprintln!("{err}\n{stdout}");

    assert_eq!(status.code(), Some(2), "launch exits with 2:\n{err}");
    assert!(
        err.lines()
            .any(|l| l.starts_with("launch: solver (pid") && l.ends_with("exit code 1")),
        "launch names the failed solver:\n{err}"
    );
    let report = parse_report(&err).unwrap_or_else(|| panic!("no solver report:\n{err}"));
    eprintln!("parsed report: {report:?}");
    assert!(report.step > 0 && report.time > 0.0, "{report:?}");
    assert!(
        ["integration", "continuity + momentum"].contains(&report.stage.as_str()),
        "a stage of the pipeline: {report:?}"
    );
    assert!(
        !report.ids.is_empty() && report.ids.iter().all(|&i| i < FLUID_PARTICLES as u64),
        "fluid particle ids: {report:?}"
    );

    let rec = recording::read(&out);
    assert!(rec.indexed, "the recording is finished (summary written)");
    // Frames at t = k·Δt_out strictly before the failing step's end time (a
    // frame due at exactly t_fail is not published: the step failed).
    let expected = (0u64..)
        .take_while(|&k| (k as f64) * OUTPUT_INTERVAL < report.time * (1.0 - 1e-9))
        .count();
    assert!(expected >= 2, "the run fails after some frames: {report:?}");
    assert_eq!(
        rec.particles.len(),
        expected,
        "every frame before t = {} s is recorded",
        report.time
    );
    let sent: usize = rec.metadata["run_end"]["frames_sent"]
        .parse()
        .expect("the solver's end marker reached the recorder");
    assert_eq!(sent, expected, "frames the solver reports sending");
    for (k, m) in rec.particles.iter().enumerate() {
        let t_ns = (k as f64 * OUTPUT_INTERVAL * 1e9).round() as i64;
        assert!(
            (m.log_time as i64 - t_ns).abs() <= 1,
            "frame {k} at {} ns",
            m.log_time
        );
        assert_eq!(m.records.len(), FLUID_PARTICLES, "frame {k} complete");
        assert!(
            m.records.iter().all(|r| r.pos.iter().all(|x| x.is_finite())
                && r.vel.iter().all(|x| x.is_finite())
                && r.rho.is_finite()
                && r.rho > 0.0),
            "frame {k} is a valid state"
        );
    }
    // FTLE of those frames may be cut short (launch stops the daemon once the
    // solver failed), never invented.
    assert!(rec.backward.len() <= expected && rec.forward.len() <= expected);
    // The particles the report names are in the recorded frames.
    let last = &rec.particles[expected - 1].records;
    for id in &report.ids {
        assert!(last.iter().any(|r| r.id == *id), "particle {id} recorded");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
