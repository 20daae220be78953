//! `launch`: run one sph-lcs scene end to end.
//!
//! Starts `recorder`, `ftle-daemon` and `solver` (found next to the `launch`
//! executable) on a fresh iceoryx2 prefix, so two launches never interfere.
//! The solver's ready handshake holds the first frame until the recorder and
//! the daemon are connected. One progress bar (sim time, steps/s, frames
//! recorded, ETA) is drawn from the recorder's progress lines. When any
//! process dies, launch says which and how, stops the others (SIGTERM, then
//! SIGKILL after a grace period), cleans the run's stale shared memory and
//! exits non-zero. SIGINT/SIGTERM to launch stop everything cleanly.
//!
//! With `--live [PORT]` launch also starts `live-view` (a lossy subscriber
//! serving a page on 127.0.0.1), prints its URL, and writes a status file it
//! reads ([`status`]); with `--foxglove [PORT]` it starts `foxglove-bridge`
//! (the same frames over the Foxglove WebSocket protocol). Both are optional:
//! if one dies, launch says so and the run goes on; they are stopped when the
//! run ends.
#![warn(missing_docs)]

pub mod procs;
pub mod status;

use procs::{describe, Proc};
use serde_json::json;
use status::{process_json, StatusFile, StepRate};
use std::io::{BufRead, BufReader, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The scene run when no scene is given (`scene/scenes/default.toml`).
pub const DEFAULT_SCENE: &str = sph_scene::shipped::DEFAULT;

/// Exit code when a process of the run failed.
pub const EXIT_PROCESS_FAILED: u8 = 2;
/// Exit code after SIGINT/SIGTERM.
pub const EXIT_INTERRUPTED: u8 = 130;
/// How long stopped processes get before SIGKILL.
const GRACE: Duration = Duration::from_secs(5);

/// Errors before the run starts.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LaunchError {
    /// A binary is missing next to launch.
    #[error("{0}: not found (build the workspace binaries: cargo build --release --bins)")]
    MissingBinary(PathBuf),
    /// File or process I/O.
    #[error("{what}: {source}")]
    Io {
        /// What was attempted.
        what: String,
        /// The error.
        source: std::io::Error,
    },
    /// The scene file is not readable TOML with `[time] end`.
    #[error("{path}: {message}")]
    Scene {
        /// Scene path.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// What to run.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "launch",
    version,
    about = "Run an sph-lcs scene: solver -> ftle-daemon -> recorder"
)]
pub struct LaunchOptions {
    /// Scene file (default: the embedded default scene).
    pub scene: Option<PathBuf>,
    /// MCAP file to write (default: `<scene name>-<run id>.mcap`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Run without the FTLE daemon.
    #[arg(long)]
    pub no_ftle: bool,
    /// FTLE⁽⁺⁾ lag in output frames.
    #[arg(long, default_value_t = 5)]
    pub forward_lag: usize,
    /// Sliding FTLE⁽⁻⁾ window in frames (default: the solver's reference positions).
    #[arg(long)]
    pub backward_window: Option<usize>,
    /// Override the scene's end time (s).
    #[arg(long)]
    pub end: Option<f64>,
    /// Solver worker threads (default: all cores).
    #[arg(long)]
    pub solver_threads: Option<usize>,
    /// FTLE worker threads.
    #[arg(long, default_value_t = 1)]
    pub ftle_threads: usize,
    /// Watch the run in a browser: start `live-view` on 127.0.0.1 and print
    /// its URL. `--live` uses port 8765 (a free port when it is taken),
    /// `--live=PORT` that port (0 = any free port). Its failure does not stop the run.
    #[arg(
        long,
        value_name = "PORT",
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = "default"
    )]
    pub live: Option<LivePort>,
    /// Serve the run to Foxglove/Lichtblick: start `foxglove-bridge` on
    /// ws://127.0.0.1:8766 (`--foxglove=PORT` another port) and print its URL.
    /// Its failure does not stop the run.
    #[arg(
        long,
        value_name = "PORT",
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = "default"
    )]
    pub foxglove: Option<LivePort>,
    /// Directory holding solver, ftle-daemon and recorder (default: launch's own).
    #[arg(long, hide = true)]
    pub bin_dir: Option<PathBuf>,
}

/// The port of `--live` and `--foxglove`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LivePort {
    /// The server's default (live-view: 8765, falling back to a free port;
    /// foxglove-bridge: 8766).
    Default,
    /// This port (0 = any free port).
    Port(u16),
}

impl std::str::FromStr for LivePort {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "default" {
            return Ok(LivePort::Default);
        }
        s.parse::<u16>()
            .map(LivePort::Port)
            .map_err(|_| format!("expected a port number 0-65535, got {s:?}"))
    }
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct LaunchSummary {
    /// MCAP file.
    pub output: PathBuf,
    /// Particle frames recorded.
    pub frames: u64,
    /// FTLE⁽⁻⁾ frames recorded.
    pub ftle_backward: u64,
    /// FTLE⁽⁺⁾ frames recorded.
    pub ftle_forward: u64,
    /// `(name, wall s, how it ended)` per process.
    pub processes: Vec<(String, f64, String)>,
    /// Total wall time (s).
    pub wall: f64,
    /// Exit code launch should return.
    pub exit_code: u8,
    /// One line per failure (which process, how).
    pub failures: Vec<String>,
    /// The live view's URL (with `--live`, once it printed it).
    pub live_url: Option<String>,
    /// The Foxglove WebSocket URL (with `--foxglove`, once it printed it).
    pub foxglove_url: Option<String>,
    /// Problems of optional processes (the live view), which did not stop the run.
    pub warnings: Vec<String>,
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> LaunchError {
    let what = what.into();
    move |source| LaunchError::Io { what, source }
}

fn bin(dir: &Path, name: &str) -> Result<PathBuf, LaunchError> {
    let p = dir.join(name);
    if p.is_file() {
        Ok(p)
    } else {
        Err(LaunchError::MissingBinary(p))
    }
}

/// `AXIS=LO:HI` for each periodic axis of `[domain]` (`min`, `max`, `periodic`).
fn periodic_axes(v: &toml::Table) -> Vec<String> {
    let Some(d) = v.get("domain") else {
        return Vec::new();
    };
    let arr = |k: &str| -> Vec<toml::Value> {
        d.get(k)
            .and_then(|a| a.as_array())
            .cloned()
            .unwrap_or_default()
    };
    let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    let (min, max, per) = (arr("min"), arr("max"), arr("periodic"));
    per.iter()
        .enumerate()
        .filter(|(_, p)| p.as_bool() == Some(true))
        .filter_map(|(k, _)| {
            let lo = num(min.get(k)?)?;
            let hi = num(max.get(k)?)?;
            let axis = ["x", "y", "z"].get(k)?;
            Some(format!("{axis}={lo}:{hi}"))
        })
        .collect()
}

/// `(scene name, end time, periodic axes)` from the scene text (only these keys
/// are read; the solver validates the rest).
fn scene_info(text: &str, path: &Path) -> Result<(String, f64, Vec<String>), LaunchError> {
    let v: toml::Table = toml::from_str(text).map_err(|e| LaunchError::Scene {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let name = v
        .get("name")
        .and_then(|n| n.as_str())
        .unwrap_or("scene")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let end = v
        .get("time")
        .and_then(|t| t.get("end"))
        .and_then(|e| e.as_float().or_else(|| e.as_integer().map(|i| i as f64)))
        .ok_or_else(|| LaunchError::Scene {
            path: path.to_path_buf(),
            message: "key `time.end` (simulation end time, s) missing or not a number".into(),
        })?;
    Ok((name, end, periodic_axes(&v)))
}

/// One recorder progress line.
struct Rec {
    topic: String,
    time: f64,
    step: u64,
}

fn parse_rec(line: &str) -> Option<Rec> {
    let mut it = line.split_whitespace();
    if it.next()? != "REC" {
        return None;
    }
    let topic = it.next()?.to_string();
    let _index: u64 = it.next()?.parse().ok()?;
    let time: f64 = it.next()?.parse().ok()?;
    let step: u64 = it.next()?.parse().ok()?;
    Some(Rec { topic, time, step })
}

struct Bar {
    tty: bool,
    last_draw: Instant,
    t_end: f64,
    start: Instant,
    rate_t0: Option<(Instant, u64)>,
}

impl Bar {
    fn draw(&mut self, sim_t: f64, step: u64, frames: u64, fb: u64, ff: u64, force: bool) {
        let period = if self.tty {
            Duration::from_millis(200)
        } else {
            Duration::from_secs(5)
        };
        if !force && self.last_draw.elapsed() < period {
            return;
        }
        self.last_draw = Instant::now();
        let (t0, s0) = *self.rate_t0.get_or_insert((Instant::now(), step));
        let dt = t0.elapsed().as_secs_f64();
        let steps_s = if dt > 0.0 {
            (step - s0.min(step)) as f64 / dt
        } else {
            0.0
        };
        let frac = if self.t_end > 0.0 {
            (sim_t / self.t_end).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let wall = self.start.elapsed().as_secs_f64();
        let eta = if frac > 0.0 {
            wall * (1.0 - frac) / frac
        } else {
            f64::NAN
        };
        let w = 24;
        let filled = (frac * w as f64).round() as usize;
        let line = format!(
            "[{}{}] t {:.3}/{:.3} s | {:.0} steps/s | frames {} (FTLE- {}, FTLE+ {}) | ETA {}",
            "#".repeat(filled),
            ".".repeat(w - filled),
            sim_t,
            self.t_end,
            steps_s,
            frames,
            fb,
            ff,
            if eta.is_finite() {
                format!("{:.0} s", eta)
            } else {
                "?".into()
            }
        );
        let mut e = std::io::stderr();
        if self.tty {
            let _ = write!(e, "\r{line}\x1b[K");
        } else {
            let _ = writeln!(e, "{line}");
        }
        let _ = e.flush();
    }
}

/// Run a scene end to end. Errors only when the run cannot start; a failed
/// process is reported in [`LaunchSummary::failures`] and the exit code.
pub fn launch(opts: &LaunchOptions) -> Result<LaunchSummary, LaunchError> {
    let t_start = Instant::now();
    let _ = sph_wire::stop_requested(); // install the SIGINT/SIGTERM latch
    let dir = match &opts.bin_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .map_err(io("locating launch's executable"))?
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default(),
    };
    let solver = bin(&dir, "solver")?;
    let recorder = bin(&dir, "recorder")?;
    let daemon = if opts.no_ftle {
        None
    } else {
        Some(bin(&dir, "ftle-daemon")?)
    };
    let live_bin = match opts.live {
        Some(_) => Some(bin(&dir, "live-view")?),
        None => None,
    };
    let foxglove_bin = match opts.foxglove {
        Some(_) => Some(bin(&dir, "foxglove-bridge")?),
        None => None,
    };

    let prefix = sph_wire::new_run_prefix();
    let run_id = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
        ^ (u64::from(std::process::id()) << 32);
    let mut tmp_scene: Option<PathBuf> = None;
    let scene_path = match &opts.scene {
        Some(p) => p.clone(),
        None => {
            if DEFAULT_SCENE.is_empty() {
                return Err(LaunchError::Scene {
                    path: "scene/scenes/default.toml".into(),
                    message: "no default scene was embedded at build time".into(),
                });
            }
            let p = std::env::temp_dir().join(format!("{prefix}default.toml"));
            std::fs::write(&p, DEFAULT_SCENE).map_err(io("writing the default scene"))?;
            tmp_scene = Some(p.clone());
            p
        }
    };
    let text = std::fs::read_to_string(&scene_path)
        .map_err(io(format!("reading {}", scene_path.display())))?;
    let (name, scene_end, periodic) = scene_info(&text, &scene_path)?;
    let t_end = opts.end.unwrap_or(scene_end);
    let output = opts
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{name}-{run_id:x}.mcap")));
    let cmdline = std::env::args().collect::<Vec<_>>().join(" ");

    let mut rec_args: Vec<String> = vec![
        "record".into(),
        "--ipc-prefix".into(),
        prefix.clone(),
        "-o".into(),
        output.display().to_string(),
        "--scene".into(),
        scene_path.display().to_string(),
        "--progress-lines".into(),
    ];
    if daemon.is_some() {
        rec_args.push("--ftle".into());
    }
    for (k, v) in [
        ("launch_command_line", cmdline.clone()),
        ("launch_version", env!("CARGO_PKG_VERSION").to_string()),
        ("run_id", run_id.to_string()),
        ("scene_path", scene_path.display().to_string()),
        ("scene_end", t_end.to_string()),
        ("ftle", (daemon.is_some()).to_string()),
        ("forward_lag_frames", opts.forward_lag.to_string()),
        (
            "backward_window_frames",
            opts.backward_window
                .map(|w| w.to_string())
                .unwrap_or_else(|| "solver-ref-pos".into()),
        ),
    ] {
        rec_args.push("--meta".into());
        rec_args.push(format!("{k}={v}"));
    }
    // The live view starts first, so it is connected (and known to the
    // publishers as lossy) before the first frame.
    let mut status_file = live_bin
        .as_ref()
        .map(|_| StatusFile::new(std::env::temp_dir().join(format!("{prefix}status.json"))));
    // Optional processes: their failure is reported, not fatal.
    let mut live: Vec<Proc> = Vec::new();
    if let (Some(fb), Some(port)) = (&foxglove_bin, opts.foxglove) {
        let mut a = vec!["--ipc-prefix".to_string(), prefix.clone()];
        if let LivePort::Port(p) = port {
            a.push("--port".into());
            a.push(p.to_string());
        }
        let (p, _) = Proc::spawn("foxglove-bridge", fb, &a, false)
            .map_err(io("starting foxglove-bridge"))?;
        live.push(p);
    }
    if let (Some(lb), Some(port), Some(sf)) = (&live_bin, opts.live, &status_file) {
        let mut a = vec![
            "--ipc-prefix".into(),
            prefix.clone(),
            "--status-file".into(),
            sf.path().display().to_string(),
            "--scene".into(),
            scene_path.display().to_string(),
        ];
        if let LivePort::Port(p) = port {
            a.push("--port".into());
            a.push(p.to_string());
        }
        let (p, _) = Proc::spawn("live-view", lb, &a, false).map_err(io("starting live-view"))?;
        live.push(p);
    }
    let mut procs: Vec<Proc> = Vec::new();
    let (rec, rec_out) =
        Proc::spawn("recorder", &recorder, &rec_args, true).map_err(io("starting recorder"))?;
    procs.push(rec);
    if let Some(d) = &daemon {
        let mut a = vec![
            "--ipc-prefix".into(),
            prefix.clone(),
            "--forward-lag".into(),
            opts.forward_lag.to_string(),
            "--threads".into(),
            opts.ftle_threads.to_string(),
        ];
        if let Some(w) = opts.backward_window {
            a.push("--backward-window".into());
            a.push(w.to_string());
        }
        for p in &periodic {
            a.push("--periodic".into());
            a.push(p.clone());
        }
        let (p, _) =
            Proc::spawn("ftle-daemon", d, &a, false).map_err(io("starting ftle-daemon"))?;
        procs.push(p);
    }
    let mut sa = vec![
        scene_path.display().to_string(),
        "--ipc-prefix".into(),
        prefix.clone(),
        "--ipc-subscribers".into(),
        if daemon.is_some() { "2" } else { "1" }.into(),
        "--run-id".into(),
        run_id.to_string(),
        "--quiet".into(),
    ];
    if let Some(e) = opts.end {
        sa.push("--end".into());
        sa.push(e.to_string());
    }
    if let Some(t) = opts.solver_threads {
        sa.push("--threads".into());
        sa.push(t.to_string());
    }
    let (p, _) = Proc::spawn("solver", &solver, &sa, false).map_err(io("starting solver"))?;
    procs.push(p);
    eprintln!(
        "launch: run {run_id:x} prefix {prefix}: {} -> {}",
        scene_path.display(),
        output.display()
    );
    eprintln!(
        "launch: pids {}",
        procs
            .iter()
            .chain(live.iter())
            .map(|p| format!("{}={}", p.name, p.pid()))
            .collect::<Vec<_>>()
            .join(" ")
    );

    let (tx, rx) = mpsc::channel::<Rec>();
    if let Some(out) = rec_out {
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if let Some(r) = parse_rec(&line) {
                    if tx.send(r).is_err() {
                        break;
                    }
                }
            }
        });
    }

    let mut bar = Bar {
        tty: std::io::stderr().is_terminal(),
        last_draw: Instant::now() - Duration::from_secs(10),
        t_end,
        start: Instant::now(),
        rate_t0: None,
    };
    let (mut frames, mut fb, mut ff, mut sim_t, mut step) = (0u64, 0u64, 0u64, 0.0f64, 0u64);
    let mut failures: Vec<String> = Vec::new();
    let mut warnings: Vec<String> = Vec::new();
    let mut live_url: Option<String> = None;
    let mut foxglove_url: Option<String> = None;
    let mut rate = StepRate::default();
    let mut interrupted = false;
    let mut stopping: Option<Instant> = None;
    let run_json = |phase: &str,
                    procs: &[Proc],
                    live: &[Proc],
                    (sim_t, step, frames, fb, ff): (f64, u64, u64, u64, u64),
                    rate: &StepRate,
                    failures: &[String],
                    live_url: &Option<String>| {
        let mut ps: Vec<_> = procs.iter().map(|p| process_json(p, true)).collect();
        ps.extend(live.iter().map(|p| process_json(p, false)));
        json!({
            "run_id": format!("{run_id:x}"),
            "scene": scene_path.display().to_string(),
            "output": output.display().to_string(),
            "phase": phase,
            "sim_time": sim_t,
            "t_end": t_end,
            "step": step,
            "steps_per_s": rate.per_s(),
            "frames": frames,
            "ftle_backward": fb,
            "ftle_forward": ff,
            "ftle": daemon.is_some(),
            "forward_lag": opts.forward_lag,
            "wall_s": t_start.elapsed().as_secs_f64(),
            "processes": ps,
            "failures": failures,
            "live_url": live_url,
        })
    };
    loop {
        while let Ok(r) = rx.try_recv() {
            match r.topic.as_str() {
                "/particles" => {
                    frames += 1;
                    sim_t = r.time;
                    step = r.step;
                    rate.push(step);
                }
                "/ftle/backward" => fb += 1,
                "/ftle/forward" => ff += 1,
                _ => {}
            }
        }
        // A Ctrl-C reaches the children too: look at our own signal first so
        // their exit code 130 is not taken for a failure.
        if !interrupted && sph_wire::stop_requested() {
            interrupted = true;
            for p in procs.iter_mut().chain(live.iter_mut()) {
                p.signal(libc::SIGTERM);
            }
            stopping.get_or_insert_with(Instant::now);
        }
        for lp in live.iter_mut() {
            let (needle, scheme, what, url) = if lp.name == "live-view" {
                ("live-view: http", "http", "live view", &mut live_url)
            } else {
                (
                    "foxglove-bridge: ws",
                    "ws",
                    "Foxglove WebSocket",
                    &mut foxglove_url,
                )
            };
            if url.is_none() {
                if let Some(u) = lp
                    .grep(needle)
                    .first()
                    .and_then(|l| l.split_whitespace().find(|w| w.starts_with(scheme)))
                {
                    *url = Some(u.to_string());
                    if bar.tty {
                        eprint!("\r\x1b[K");
                    }
                    eprintln!("launch: {what} at {u}");
                }
            }
            if let Some(st) = lp.poll() {
                let by_signal = (interrupted && st.code() == Some(130)) || lp.stop_sent;
                if !by_signal {
                    let w = format!(
                        "{} (pid {}) {}; the run goes on without it",
                        lp.name,
                        lp.pid(),
                        describe(&st)
                    );
                    if bar.tty {
                        eprint!("\r\x1b[K");
                    }
                    eprintln!("launch: {w}");
                    for l in lp.tail(6) {
                        eprintln!("  {l}");
                    }
                    warnings.push(w);
                }
            }
        }
        for p in procs.iter_mut() {
            if let Some(st) = p.poll() {
                let by_signal = interrupted && st.code() == Some(130);
                if !st.success() && !p.stop_sent && !by_signal {
                    failures.push(format!("{} (pid {}) {}", p.name, p.pid(), describe(&st)));
                }
            }
        }
        if !failures.is_empty() && stopping.is_none() {
            for p in procs.iter_mut() {
                p.signal(libc::SIGTERM);
            }
            stopping = Some(Instant::now());
        }
        if let Some(t) = stopping {
            if t.elapsed() > GRACE {
                for p in procs.iter_mut() {
                    p.signal(libc::SIGKILL);
                }
            }
        }
        if let Some(sf) = status_file.as_mut().filter(|f| f.due()) {
            let phase = if stopping.is_some() {
                "stopping"
            } else if frames == 0 {
                "starting"
            } else {
                "running"
            };
            let v = run_json(
                phase,
                &procs,
                &live,
                (sim_t, step, frames, fb, ff),
                &rate,
                &failures,
                &live_url,
            );
            sf.write(&v);
        }
        if procs.iter().all(|p| !p.running()) {
            break;
        }
        bar.draw(sim_t, step, frames, fb, ff, false);
        std::thread::sleep(Duration::from_millis(20));
    }
    while let Ok(r) = rx.recv_timeout(Duration::from_millis(200)) {
        match r.topic.as_str() {
            "/particles" => {
                frames += 1;
                sim_t = r.time;
                step = r.step;
            }
            "/ftle/backward" => fb += 1,
            "/ftle/forward" => ff += 1,
            _ => {}
        }
    }
    bar.draw(sim_t, step, frames, fb, ff, true);
    if bar.tty {
        eprintln!();
    }
    // The run is over: one last status, then stop the optional processes.
    if let Some(sf) = status_file.as_mut() {
        let v = run_json(
            "done",
            &procs,
            &live,
            (sim_t, step, frames, fb, ff),
            &rate,
            &failures,
            &live_url,
        );
        sf.write(&v);
    }
    for lp in live.iter_mut() {
        lp.signal(libc::SIGTERM);
    }
    let t = Instant::now();
    while live.iter().any(|p| p.running()) {
        for lp in live.iter_mut() {
            lp.poll();
            if t.elapsed() > GRACE {
                lp.signal(libc::SIGKILL);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if let Some(sf) = &status_file {
        sf.remove();
    }
    // Stale shared memory of killed processes of this run.
    let _ = sph_wire::cleanup_dead_nodes(&prefix);
    if let Some(p) = &tmp_scene {
        let _ = std::fs::remove_file(p);
    }

    // Failures in order of cause: deaths by signal first, then own errors,
    // then the peers that only reported a lost partner (exit code 3).
    failures.sort_by_key(|f| {
        if f.contains("killed by") {
            0
        } else if f.ends_with("exit code 3") {
            2
        } else {
            1
        }
    });
    let exit_code = if interrupted {
        EXIT_INTERRUPTED
    } else if failures.is_empty() {
        0
    } else {
        EXIT_PROCESS_FAILED
    };
    if !failures.is_empty() {
        for f in &failures {
            eprintln!("launch: {f}");
        }
        for p in procs.iter() {
            if let Some((_, st)) = &p.ended {
                if !st.success() {
                    eprintln!("launch: --- last lines of {} ---", p.name);
                    for l in p.tail(8) {
                        eprintln!("  {l}");
                    }
                }
            }
        }
    }
    let processes = procs
        .iter()
        .chain(live.iter())
        .map(|p| {
            let how = p
                .ended
                .as_ref()
                .map(|(_, st)| describe(st))
                .unwrap_or_default();
            (p.name.to_string(), p.wall().as_secs_f64(), how)
        })
        .collect();
    for (name, needle) in [
        ("solver", "particle-steps/s"),
        ("ftle-daemon", "peak"),
        ("recorder", "particle frames"),
    ] {
        if let Some(p) = procs.iter().find(|p| p.name == name) {
            for l in p.grep(needle) {
                eprintln!(
                    "launch: {name}: {}",
                    l.trim_start_matches(&format!("{name}: "))
                );
            }
        }
    }
    Ok(LaunchSummary {
        output,
        frames,
        ftle_backward: fb,
        ftle_forward: ff,
        processes,
        wall: t_start.elapsed().as_secs_f64(),
        exit_code,
        failures,
        live_url,
        foxglove_url,
        warnings,
    })
}

/// Print the end-of-run summary (stdout).
pub fn print_summary(s: &LaunchSummary) {
    let size = std::fs::metadata(&s.output).map(|m| m.len()).unwrap_or(0);
    println!(
        "file      {} ({:.1} MB)",
        s.output.display(),
        size as f64 / 1e6
    );
    println!("frames    {}", s.frames);
    println!(
        "ftle      {} backward, {} forward",
        s.ftle_backward, s.ftle_forward
    );
    for (name, wall, how) in &s.processes {
        println!("process   {name:<15} {wall:>8.2} s  {how}");
    }
    println!("wall      {:.2} s", s.wall);
    if let Some(u) = &s.live_url {
        println!("live      {u} (stopped with the run)");
    }
    if let Some(u) = &s.foxglove_url {
        println!("foxglove  {u} (stopped with the run)");
    }
    for w in &s.warnings {
        println!("warning   {w}");
    }
    if !s.failures.is_empty() {
        println!("failed    {}", s.failures.join("; "));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_info_reads_name_end_and_periodic_axes() {
        let text = "name = \"tg 2d\"\n[domain]\nmin = [0.0, -1]\nmax = [1.0, 2.5]\nperiodic = [true, false]\n[time]\nend = 2\n";
        let (name, end, per) = scene_info(text, Path::new("x.toml")).unwrap();
        assert_eq!((name.as_str(), end), ("tg_2d", 2.0));
        assert_eq!(per, vec!["x=0:1".to_string()]);
    }

    #[test]
    fn scene_without_end_time_names_the_key() {
        let e = scene_info("name = \"a\"\n", Path::new("s.toml")).unwrap_err();
        assert!(e.to_string().contains("time.end"), "{e}");
    }

    #[test]
    fn live_flag_takes_an_optional_port() {
        use clap::Parser;
        let p = |a: &[&str]| LaunchOptions::try_parse_from(a).map(|o| o.live);
        assert_eq!(p(&["launch"]).unwrap(), None);
        assert_eq!(p(&["launch", "--live"]).unwrap(), Some(LivePort::Default));
        assert_eq!(p(&["launch", "--live=0"]).unwrap(), Some(LivePort::Port(0)));
        assert_eq!(
            p(&["launch", "s.toml", "--live=9000"]).unwrap(),
            Some(LivePort::Port(9000))
        );
        // `--live SCENE` must not take the scene for a port.
        let o = LaunchOptions::try_parse_from(["launch", "--live", "s.toml"]).unwrap();
        assert_eq!(o.live, Some(LivePort::Default));
        assert_eq!(o.scene.as_deref(), Some(Path::new("s.toml")));
        assert!(p(&["launch", "--live=x"]).is_err());
        let o = LaunchOptions::try_parse_from(["launch", "--foxglove=0", "--live"]).unwrap();
        assert_eq!(
            (o.foxglove, o.live),
            (Some(LivePort::Port(0)), Some(LivePort::Default))
        );
    }

    #[test]
    fn recorder_progress_lines_parse() {
        let r = parse_rec("REC /particles 3 1.5e-1 42").unwrap();
        assert_eq!((r.topic.as_str(), r.time, r.step), ("/particles", 0.15, 42));
        assert!(parse_rec("recorder: done").is_none());
    }
}
