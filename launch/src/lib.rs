//! `launch`: run one sph-lcs scene end to end.
//!
//! Starts `recorder`, `ftle-daemon` and `solver` (found next to the `launch`
//! executable) on a fresh iceoryx2 prefix, so two launches never interfere.
//! The solver's ready handshake holds the first frame until the recorder and
//! the daemon are connected. One progress bar (sim time, steps/s, frames
//! recorded, ETA) is drawn from the recorder's progress messages. When any
//! process dies, launch says which and how, stops the others (SIGTERM, then
//! SIGKILL after a grace period), cleans the run's stale shared memory and
//! exits non-zero. SIGINT/SIGTERM to launch stop everything cleanly. A
//! lossless subscriber that holds the solver back is named within seconds,
//! and the run is stopped after `--stall-limit` seconds.
//!
//! With `--live [PORT]` launch also starts `live-view` (a lossy subscriber
//! serving a page on 127.0.0.1), prints its URL, and writes a status file it
//! reads ([`status`]); with `--foxglove [PORT]` it starts `foxglove-bridge`
//! (the same frames over the Foxglove WebSocket protocol). Both are optional:
//! if one dies, launch says so and the run goes on; they are stopped when the
//! run ends.
//!
//! The run in four steps: [`plan`] (scene read once and checked, output
//! claimed, command lines), [`supervise`] (spawn and follow), [`report`]
//! (summary from what is in the file).
#![warn(missing_docs)]

pub mod plan;
pub mod procs;
pub mod report;
pub mod scene_input;
pub mod status;
pub mod supervise;

pub use report::{print_summary, LaunchSummary};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The scene run when no scene is given (`scene/scenes/default.toml`).
pub const DEFAULT_SCENE: &str = sph_scene::shipped::DEFAULT;

/// Exit code when a process of the run failed.
pub const EXIT_PROCESS_FAILED: u8 = 2;
/// Exit code when a lossless subscriber stalled the run past `--stall-limit`.
pub const EXIT_STALLED: u8 = 4;
/// Exit code after SIGINT/SIGTERM.
pub const EXIT_INTERRUPTED: u8 = 130;
/// The solver's flag that accepts a scene over the resource estimate.
pub const SOLVER_ALLOW_LARGE_FLAG: &str = "--allow-large";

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
    /// The scene file is unreadable or invalid.
    #[error("{path}: {message}")]
    Scene {
        /// Scene path.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The scene is invalid (its file, key and what was expected).
    #[error(transparent)]
    InvalidScene(#[from] sph_scene::SceneLoadError),
    /// The output file exists (a recording is never overwritten silently).
    #[error("{0}: exists; refusing to overwrite a recording (pass --overwrite to replace it)")]
    OutputExists(PathBuf),
    /// Another run is writing the output file.
    #[error("{0}: another launch is writing this file; choose another -o")]
    OutputInUse(PathBuf),
    /// A command-line value that cannot be used (the flag and why).
    #[error("{flag}: {message}")]
    Argument {
        /// The flag, e.g. `--forward-horizon`.
        flag: &'static str,
        /// What is wrong with its value.
        message: String,
    },
    /// SIGINT/SIGTERM before the run started.
    #[error("interrupted by SIGINT/SIGTERM before the run started")]
    Interrupted,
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
    /// Also record the LCS ridges of every FTLE frame
    /// (`/ftle/backward/ridges`, `/ftle/forward/ridges`): in 2D as curves
    /// (`foxglove.SceneUpdate` line strips that Foxglove's 3D panel draws
    /// over the particles), in 3D as the ridge surface's points with normals
    /// (`foxglove.PointCloud`, fields x, y, z, nx, ny, nz, ftle).
    #[arg(long, conflicts_with = "no_ftle")]
    pub ridges: bool,
    /// Record only the particles whose λT⁽⁻⁾ exceeds this value, plus the
    /// free surface (the paper's way of storing 3D runs, §V.D); FTLE⁽⁺⁾
    /// frames keep their own λT⁽⁺⁾ above it. The summary says how much it
    /// kept. Such a file cannot be re-evaluated by `replay ftle`.
    #[arg(long, value_name = "LAMBDA_T", conflicts_with = "no_ftle")]
    pub record_threshold: Option<f64>,
    /// FTLE⁽⁺⁾ lag in output frames (default: the scene's
    /// `ftle.forward_horizon`, else a tenth of the run).
    #[arg(long, conflicts_with = "forward_horizon")]
    pub forward_lag: Option<usize>,
    /// FTLE⁽⁺⁾ horizon T in seconds, a whole number of output intervals
    /// (overrides the scene's `ftle.forward_horizon`).
    #[arg(long, value_name = "SECONDS")]
    pub forward_horizon: Option<f64>,
    /// Sliding FTLE⁽⁻⁾ window in frames (default: the scene's
    /// `ftle.backward_horizon`, else the solver's reference positions).
    #[arg(long, conflicts_with = "backward_horizon")]
    pub backward_window: Option<usize>,
    /// Sliding FTLE⁽⁻⁾ window in seconds, a whole number of output intervals
    /// (overrides the scene's `ftle.backward_horizon`).
    #[arg(long, value_name = "SECONDS")]
    pub backward_horizon: Option<f64>,
    /// FTLE method of both directions (FTLE⁽⁻⁾ and the lagged FTLE⁽⁺⁾):
    /// `direct` (the paper's eqs. 16–18) or `composed` (product of
    /// frame-to-frame gradients: no saturation at long windows).
    /// Default: the scene's `ftle.method`, else direct.
    #[arg(long, value_name = "METHOD")]
    pub ftle_method: Option<sph_scene::ftle::FtleMethod>,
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
    /// Replace the output file if it exists (never one another run is writing).
    #[arg(long)]
    pub overwrite: bool,
    /// Stop the run when a lossless subscriber (recorder, FTLE daemon) has
    /// taken no frame for this long (s); 0 = wait for ever. The stall is
    /// reported within a few seconds either way.
    #[arg(long, value_name = "SECONDS", default_value_t = 60.0)]
    pub stall_limit: f64,
    /// Run a scene over the resource estimate (passed on to the solver).
    #[arg(long)]
    pub allow_large: bool,
    /// Run only the solver here and serve its streams to one `launch SCENE
    /// --attach HOST:PORT` on another host, over iceoryx2's tunnel (the
    /// `tunnel` binary). A bare PORT listens on 127.0.0.1 only; name an
    /// address (e.g. 0.0.0.0:7447) to take a peer from the network. Give
    /// both sides the same scene and the same --no-ftle. --live and
    /// --foxglove here watch the solver's own streams, lossy as on one host.
    #[arg(
        long,
        value_name = "PORT|ADDR",
        conflicts_with_all = ["attach", "output", "ridges", "record_threshold", "overwrite"]
    )]
    pub serve: Option<String>,
    /// Run the FTLE daemon and the recorder (and --live/--foxglove) here, fed
    /// by the solver that `launch SCENE --serve PORT` runs on the host at
    /// HOST:PORT, over iceoryx2's tunnel. A live view here drains its queue
    /// and keeps the newest frame, but behind the tunnel a stopped one holds
    /// the run back: for a view that never can, use --live with --serve.
    #[arg(long, value_name = "HOST:PORT")]
    pub attach: Option<String>,
    /// With --serve or --attach: seconds to wait for the other host.
    #[arg(long, value_name = "SECONDS", default_value_t = 600.0)]
    pub remote_timeout: f64,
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

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> LaunchError {
    let what = what.into();
    move |source| LaunchError::Io { what, source }
}

/// Run a scene end to end. Errors only when the run cannot start; a failed
/// process is reported in [`LaunchSummary::failures`] and the exit code.
pub fn launch(opts: &LaunchOptions) -> Result<LaunchSummary, LaunchError> {
    let t_start = Instant::now();
    let _ = sph_wire::stop_requested(); // install the SIGINT/SIGTERM latch
                                        // What killed runs left: their shared memory, run directories.
    let _ = sph_wire::leftovers::remove_stale_runs(&std::env::temp_dir());
    let bins = plan::Bins::locate(opts)?;
    let scene = match &opts.scene {
        Some(p) => scene_input::SceneText::read(p)?,
        None => scene_input::SceneText::default_scene(),
    };
    let facts = scene_input::SceneFacts::read_for_run(&scene, opts.end, opts.allow_large)?;
    let ids = plan::RunIds::fresh();
    let dir = scene_input::RunDir::create(&ids.prefix)?;
    let plan = plan::Plan::build(opts, &bins, &ids, &scene, &facts, &dir)?;
    // The processes read a copy in the run directory: motion tables named by
    // a relative path must still resolve against the original's directory.
    let scene = scene_input::SceneText {
        text: sph_scene::edit::with_absolute_paths(&scene.text, Path::new(&scene.label))
            .map_err(io(format!("resolving the paths of {}", scene.label)))?,
        ..scene
    };
    dir.write_scene(&scene)?;
    let claim = plan
        .records()
        .then(|| scene_input::OutputLock::claim(&plan.output, opts.overwrite))
        .transpose()?;
    let mut sup = match supervise::Supervisor::spawn(&plan) {
        Ok(s) => s,
        Err(e) => {
            if let Some(c) = claim {
                c.remove_if_unused(&plan.output);
            }
            return Err(e);
        }
    };
    match &plan.site {
        plan::Site::Serve(addr) => eprintln!(
            "launch: run {:x} prefix {}: {} -> served on {addr} to one `launch --attach` (recorded there)",
            plan.run_id, plan.prefix, plan.scene_label,
        ),
        plan::Site::Attach(addr) => eprintln!(
            "launch: run {:x} prefix {}: the solver served at {addr} ({}) -> {}",
            plan.run_id,
            plan.prefix,
            plan.scene_label,
            plan.output.display()
        ),
        plan::Site::Local => eprintln!(
            "launch: run {:x} prefix {}: {} -> {}",
            plan.run_id,
            plan.prefix,
            plan.scene_label,
            plan.output.display()
        ),
    }
    eprintln!(
        "launch: pids {}",
        sup.procs
            .iter()
            .chain(sup.optional.iter())
            .map(|p| format!("{}={}", p.name, p.pid()))
            .collect::<Vec<_>>()
            .join(" ")
    );
    sup.run();
    // Shared memory of killed processes of this run, and the last file iceoryx2 keeps.
    sph_wire::leftovers::remove_run_leftovers(&plan.prefix);
    if let Some(r) = &plan.relay_prefix {
        sph_wire::leftovers::remove_run_leftovers(r);
    }
    let summary = report::report(&mut sup, &plan.output, t_start.elapsed().as_secs_f64());
    drop(claim);
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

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
}
