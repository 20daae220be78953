//! Output-interval sweeps of `study`.
//!
//! - `ftle-interval`: how well the backward FTLE of the kinematic double gyre
//!   (scene/scenes/double_gyre_2d.toml: reference positions at t0 = 0, as
//!   `launch` runs it) is resolved in time when frames come every Δ instead of
//!   every `FINE` s. Computed in process with [`ftle::FtleEvaluator`] on
//!   RK4-advected tracers; a coarse interval's frames are a subset of the fine
//!   ones (same trajectory, same step), so only the sampling differs.
//! - `launch-*`: the solver's steps/s under the real pipeline (`launch`:
//!   solver → ftle-daemon → recorder over iceoryx2) for several output
//!   intervals, by spawning the `launch` binary built next to `solver`. The
//!   solver crate does not depend on launch; without the binary this part is
//!   skipped with a note.

use super::{push, RateRow, StudyPoint, StudyReport, DEFAULT_SCENE, DOUBLE_GYRE};
use ftle::{Configuration, FtleEvaluator, FtleInput, FtleOutput, FtleParams};
use glam::DVec2;
use sph_scene::edit::{with_output_interval, without_ftle_windows};
use sph_solver::scene::Scene;
use sph_wire::messages::Message;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// Fraction of particles (largest λT at each instant) that make up the ridge.
const RIDGE_FRACTION: f64 = 0.1;

/// λT of the ridge particles: the top [`RIDGE_FRACTION`] of `lt`.
fn ridge_threshold(lt: &[f64]) -> f64 {
    let mut v = lt.to_vec();
    let k = ((1.0 - RIDGE_FRACTION) * v.len() as f64) as usize;
    let k = k.min(v.len().saturating_sub(1));
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// The `ftle-interval` benchmark.
pub(super) fn ridge_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    let scene = Scene::parse(DOUBLE_GYRE, Path::new("double_gyre_2d.toml"))?;
    let flow = scene
        .flow
        .ok_or_else(|| anyhow::anyhow!("double_gyre_2d.toml: no [flow] table"))?;
    let dt = scene.time.dt.unwrap_or(0.01);
    // --quick: tracers at twice the scene's spacing, half a period.
    let dx = scene.resolution.dx * if quick { 2.0 } else { 1.0 };
    let h = scene.resolution.h_over_dx * dx;
    let (t_a, t_b, fine) = if quick {
        (5.0, 10.0, 0.1)
    } else {
        (5.0, 15.0, 0.05)
    };
    let intervals: &[f64] = if quick {
        &[0.5, 1.0, 2.5]
    } else {
        &[0.1, 0.25, 0.5, 1.0, 2.5]
    };
    let lo = DVec2::from_array([scene.domain.min[0], scene.domain.min[1]]);
    let hi = DVec2::from_array([scene.domain.max[0], scene.domain.max[1]]);
    let x0: Vec<DVec2> = sph_solver::geometry::lattice(lo, hi, dx);
    let vol = vec![dx * dx; x0.len()];
    let mut x = x0.clone();
    let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(h))?;
    let mut out = FtleOutput::default();
    let steps_per_frame = (fine / dt).round() as usize;
    let mut t = 0.0;
    let mut step = 0usize;
    while (step as f64) * dt < t_a - 1e-9 {
        flow.advect_all(&mut x, t, dt);
        step += 1;
        t = step as f64 * dt;
    }
    let n_frames = ((t_b - t_a) / fine).round() as usize + 1;
    let mut fields: Vec<Vec<f64>> = Vec::with_capacity(n_frames);
    let mut eval_wall = 0.0;
    for k in 0..n_frames {
        if k > 0 {
            for _ in 0..steps_per_frame {
                flow.advect_all(&mut x, t, dt);
                step += 1;
                t = step as f64 * dt;
            }
        }
        let t0 = Instant::now();
        ev.evaluate(
            &FtleInput {
                volume: &vol,
                present: Configuration::new(&x, t),
                reference: Some(Configuration::new(&x0, 0.0)),
                future: None,
            },
            &mut out,
        )?;
        eval_wall += t0.elapsed().as_secs_f64();
        fields.push(out.backward.lambda_t.clone());
    }
    let eval_mean = eval_wall / n_frames as f64;
    rep.notes.push(format!(
        "ftle-interval: double gyre of double_gyre_2d.toml, {} tracers (Δx = {dx}, h = {h}), RK4 Δt = {dt}; backward FTLE with the t0 = 0 reference (what `launch` records), evaluated every {fine} s over t = {t_a}..{t_b} as the reference; a coarser interval Δ keeps every (Δ/{fine})-th frame; error = time mean over the fine instants of mean |λT_Δ - λT_fine| / mean λT_fine on the ridge (top {:.0}% of λT_fine at that instant); 'linear' interpolates each particle's λT between kept frames, 'held' shows the last kept frame; cost = FTLE wall per simulated second = {:.2e} s per evaluation / Δ",
        x0.len(),
        RIDGE_FRACTION * 100.0,
        eval_mean
    ));
    let ridge: Vec<(f64, f64)> = fields
        .iter()
        .map(|f| {
            let thr = ridge_threshold(f);
            let s: f64 = f.iter().filter(|&&v| v >= thr).sum();
            (thr, s)
        })
        .collect();
    for &iv in intervals {
        let m = (iv / fine).round() as usize;
        let rem = (n_frames - 1) % m;
        if m < 2 || rem != 0 {
            rep.failures
                .push(format!("ftle-interval Δ = {iv}: not a multiple of {fine}"));
            continue;
        }
        let (mut e_lin, mut e_held) = (0.0, 0.0);
        for (k, fk) in fields.iter().enumerate() {
            let k0 = k / m * m;
            if k0 == k {
                continue; // a kept frame: no error
            }
            let k1 = k0 + m;
            let w = (k - k0) as f64 / m as f64;
            let (thr, sum) = ridge[k];
            let (mut dl, mut dh) = (0.0, 0.0);
            for (i, &f) in fk.iter().enumerate() {
                if f >= thr {
                    let (a, b) = (fields[k0][i], fields[k1][i]);
                    dl += ((1.0 - w) * a + w * b - f).abs();
                    dh += (a - f).abs();
                }
            }
            e_lin += dl / sum.max(1e-300);
            e_held += dh / sum.max(1e-300);
        }
        let nf = n_frames as f64;
        let cost = eval_mean / iv;
        let np = x0.len();
        let lin = "linear in time".to_string();
        push(
            rep,
            StudyPoint::new("ftle-interval", lin, iv, np, e_lin / nf, cost),
        );
        let held = "held (last frame)".to_string();
        push(
            rep,
            StudyPoint::new("ftle-interval", held, iv, np, e_held / nf, cost),
        );
    }
    Ok(())
}

/// `launch` and `solver` next to the running executable (or one folder up,
/// for test binaries in `target/<profile>/deps/`).
fn find_bins() -> Option<(PathBuf, PathBuf)> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?.to_path_buf();
    let up = dir.parent().map(Path::to_path_buf);
    for d in std::iter::once(dir).chain(up) {
        let (l, s) = (d.join("launch"), d.join("solver"));
        if l.is_file() && s.is_file() {
            return Some((l, s));
        }
    }
    None
}

/// A binary as the study's notes print it: relative to the workspace when it
/// lies in it (`target/release/launch`), else by its name alone: committed
/// outputs name no machine's paths.
fn shown(bin: &Path) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent();
    let root = root.and_then(|r| r.canonicalize().ok());
    let bin_c = bin.canonicalize().unwrap_or_else(|_| bin.to_path_buf());
    match root.as_deref().and_then(|r| bin_c.strip_prefix(r).ok()) {
        Some(rel) => rel.display().to_string(),
        None => bin
            .file_name()
            .map_or_else(|| "launch".into(), |n| n.to_string_lossy().into_owned()),
    }
}

/// `(steps, frames, wall s)` from the solver's closing summary, the typed
/// [`SolverDone`] message line the solver writes to stderr (and `launch`
/// repeats in its closing lines).
fn parse_closing(text: &str) -> Option<(u64, u64, f64)> {
    text.lines().rev().find_map(|l| match Message::parse(l)? {
        Message::SolverDone(d) => Some((d.steps, d.frames, d.wall_s)),
        _ => None,
    })
}

struct Run {
    frames: u64,
    steps: u64,
    solver_wall: f64,
    wall: f64,
}

fn run_bin(cmd: &mut Command, what: &str) -> anyhow::Result<Run> {
    let t0 = Instant::now();
    let o = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .map_err(|e| anyhow::anyhow!("{what}: cannot start: {e}"))?;
    let wall = t0.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&o.stderr);
    if !o.status.success() {
        let tail: Vec<&str> = err.lines().rev().take(4).collect();
        anyhow::bail!("{what}: {} ({})", o.status, tail.join(" | "));
    }
    let (steps, frames, solver_wall) = parse_closing(&err)
        .ok_or_else(|| anyhow::anyhow!("{what}: no solver summary line in its output"))?;
    Ok(Run {
        frames,
        steps,
        solver_wall,
        wall,
    })
}

/// The `launch-*` throughput rows.
pub(super) fn launch_sweep(quick: bool, rep: &mut StudyReport) -> anyhow::Result<()> {
    let Some((launch, solver)) = find_bins() else {
        rep.notes.push(
            "launch-*: skipped: no `launch` and `solver` binaries next to this executable (build them: cargo build --release --bins)".into(),
        );
        return Ok(());
    };
    let tmp = std::env::temp_dir().join(format!("sph-study-launch-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let cases: [(&str, &str, f64, &[f64]); 2] = if quick {
        [
            ("dam-break", DEFAULT_SCENE, 0.1, &[0.01, 0.05]),
            ("double-gyre", DOUBLE_GYRE, 2.0, &[0.05, 0.5]),
        ]
    } else {
        [
            ("dam-break", DEFAULT_SCENE, 0.2, &[0.005, 0.01, 0.02, 0.05]),
            ("double-gyre", DOUBLE_GYRE, 3.0, &[0.02, 0.05, 0.25, 1.0]),
        ]
    };
    rep.notes.push(format!(
        "launch-*: `{}` (solver -> ftle-daemon (1 thread, FTLE- with the solver's reference positions and FTLE+ at a lag of 5 frames, --forward-lag 5) -> recorder) on default.toml (dam break L/40) and double_gyre_2d.toml (its [ftle] table dropped) with [time] output_interval = Δ and --end as listed; steps/s = the solver's steps / its own wall time from its closing summary (the SolverDone message); 'solver alone' = the solver binary without the pipeline at the scene's own interval; one run each, noisy on a shared machine: compare within one run",
        shown(&launch)
    ));
    for (name, text, end, ivs) in cases {
        let scene_path = tmp.join(format!("{name}.toml"));
        std::fs::write(&scene_path, text)?;
        let what = format!("{name} solver alone");
        let r = run_bin(
            Command::new(&solver)
                .arg(&scene_path)
                .args(["--quiet", "--end", &end.to_string()]),
            &what,
        );
        record(rep, name, "solver alone", f64::NAN, r);
        for &iv in ivs {
            let p = tmp.join(format!("{name}-{iv}.toml"));
            // The lag is given in frames (5, below), so the scene's own
            // window in seconds, which Δ might not divide, is dropped.
            let bare = without_ftle_windows(text, &p)?;
            std::fs::write(&p, with_output_interval(&bare, iv, &p)?)?;
            let mcap = tmp.join(format!("{name}-{iv}.mcap"));
            let what = format!("launch {name} Δ = {iv}");
            let r = run_bin(
                Command::new(&launch)
                    .arg(&p)
                    .args(["--end", &end.to_string(), "--forward-lag", "5", "-o"])
                    .arg(&mcap),
                &what,
            );
            let _ = std::fs::remove_file(&mcap);
            record(rep, name, "launch", iv, r);
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}

fn record(rep: &mut StudyReport, scene: &str, mode: &str, iv: f64, r: anyhow::Result<Run>) {
    match r {
        Ok(r) => rep.rates.push(RateRow {
            scene: scene.to_string(),
            mode: mode.to_string(),
            interval: iv,
            frames: r.frames,
            steps: r.steps,
            solver_wall: r.solver_wall,
            wall: r.wall,
        }),
        Err(e) => rep.failures.push(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sph_wire::messages::SolverDone;

    #[test]
    fn closing_summary_is_read_direct_and_through_launch() {
        let done = Message::SolverDone(SolverDone {
            fluid_particles: 3200,
            ghost_particles: 1480,
            steps: 812,
            frames: 11,
            wall_s: 4.52,
            particle_steps_per_s: 5.7e5,
            fluid_particles_start: 3200,
            splits: 0,
            injected: 0,
            deleted: 0,
            volume_drift_worst: None,
        })
        .line();
        let human = "3200 fluid + 1480 ghost particles, 812 steps, 11 frames in 4.52 s";
        assert_eq!(
            parse_closing(&format!("{human}\n{done}\n")),
            Some((812, 11, 4.52))
        );
        let through = format!("launch: pids x\nlaunch: solver: {human}\nlaunch: {done}\n");
        assert_eq!(parse_closing(&through), Some((812, 11, 4.52)));
        assert_eq!(parse_closing(human), None, "the human line is not parsed");
    }

    #[test]
    fn binaries_are_shown_relative_to_the_workspace_or_by_name() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let inside = root.join("study").join("Cargo.toml");
        assert_eq!(
            shown(&inside),
            Path::new("study").join("Cargo.toml").display().to_string()
        );
        let outside = Path::new("/nonexistent-sph-study-dir/release/launch");
        assert_eq!(shown(outside), "launch");
    }
}
