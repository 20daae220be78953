//! Plan: everything decided before a process starts — which binaries, the
//! scene (read once, checked), the output file (refused when it exists or
//! another run holds it), and each process's command line. Pure except for
//! [`Plan::make`]'s file system look-ups, so the command lines are unit-tested.

use crate::scene_input::{RunDir, SceneFacts, SceneText};
use crate::{LaunchError, LaunchOptions, LivePort};
use std::path::{Path, PathBuf};

/// One process to start.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcSpec {
    /// Short name (`solver`, `ftle-daemon`, `recorder`, `live-view`, `foxglove-bridge`).
    pub name: &'static str,
    /// The executable.
    pub exe: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
    /// The run fails when an essential process fails; optional ones are reported.
    pub essential: bool,
    /// Pipe its stdout to launch (the recorder's progress lines).
    pub stdout: bool,
    /// Serves the others and does not end by itself (the tunnel): the run
    /// ends when the other essential processes have, then launch stops it.
    /// Its failure before that fails the run.
    pub companion: bool,
}

/// Where the run's parts are: all here, or split over two hosts joined by
/// iceoryx2's tunnel.
#[derive(Debug, Clone, PartialEq)]
pub enum Site {
    /// Solver, daemon and recorder here.
    Local,
    /// Only the solver here, served on this address (`--serve`).
    Serve(std::net::SocketAddr),
    /// Daemon and recorder here, fed by the solver served at this address
    /// (`--attach`).
    Attach(std::net::SocketAddr),
}

/// The whole run, decided.
#[derive(Debug)]
pub struct Plan {
    /// iceoryx2 prefix of the run.
    pub prefix: String,
    /// Run id (headers, metadata).
    pub run_id: u64,
    /// The scene as the user named it (for messages).
    pub scene_label: String,
    /// The private copy every process reads.
    pub scene_path: PathBuf,
    /// End time of the run (s).
    pub t_end: f64,
    /// The MCAP file.
    pub output: PathBuf,
    /// Status file for the live view (with `--live`).
    pub status_file: Option<PathBuf>,
    /// Processes in start order: optional ones first (so they are connected
    /// before the first frame), then recorder, daemon, solver.
    pub procs: Vec<ProcSpec>,
    /// Stall limit (s).
    pub stall_limit: f64,
    /// The FTLE daemon runs.
    pub ftle: bool,
    /// FTLE⁽⁺⁾ lag (frames).
    pub forward_lag: usize,
    /// Where the parts run.
    pub site: Site,
    /// The viewers' prefix on the attaching side (`--attach` with `--live`
    /// or `--foxglove`): the tunnel republishes the run there, lossy
    /// (`sph_tunnel::relay`).
    pub relay_prefix: Option<String>,
}

impl Plan {
    /// A recorder runs here (not with `--serve`).
    pub fn records(&self) -> bool {
        !matches!(self.site, Site::Serve(_))
    }
}

/// `--serve`/`--attach`, checked.
fn site(opts: &LaunchOptions) -> Result<Site, LaunchError> {
    let addr = |flag: &'static str, text: &str| {
        sph_tunnel::parse_address(text).map_err(|message| LaunchError::Argument { flag, message })
    };
    if opts.serve.is_some() || opts.attach.is_some() {
        let t = opts.remote_timeout;
        if !(t.is_finite() && t > 0.0) {
            return Err(LaunchError::Argument {
                flag: "--remote-timeout",
                message: format!("{t}: give a positive number of seconds"),
            });
        }
    }
    Ok(match (&opts.serve, &opts.attach) {
        (Some(a), _) => Site::Serve(addr("--serve", a)?),
        (None, Some(a)) => Site::Attach(addr("--attach", a)?),
        (None, None) => Site::Local,
    })
}

/// The tunnel's command line: this side's prefix, listen or connect, and the
/// solver's streams this scene publishes.
fn tunnel_args(prefix: &str, site: &Site, facts: &SceneFacts, timeout: f64) -> Vec<String> {
    let mut streams = vec!["frames"];
    for (on, name) in [
        (facts.bodies, "bodies"),
        (facts.probes, "probes"),
        (facts.counts, "counts"),
    ] {
        if on {
            streams.push(name);
        }
    }
    let mut a = vec!["--prefix".to_string(), prefix.to_string()];
    match site {
        Site::Serve(addr) => a.extend(["--listen".into(), addr.to_string()]),
        Site::Attach(addr) => a.extend(["--connect".into(), addr.to_string()]),
        Site::Local => {}
    }
    a.extend([
        "--streams".into(),
        streams.join(","),
        "--timeout".into(),
        timeout.to_string(),
    ]);
    a
}

/// The binaries of a run, found next to launch (or in `--bin-dir`).
#[derive(Debug, Clone)]
pub struct Bins {
    dir: PathBuf,
}

impl Bins {
    /// `--bin-dir` or launch's own directory.
    pub fn locate(opts: &LaunchOptions) -> Result<Self, LaunchError> {
        let dir = match &opts.bin_dir {
            Some(d) => d.clone(),
            None => std::env::current_exe()
                .map_err(crate::io("locating launch's executable"))?
                .parent()
                .map(Path::to_path_buf)
                .unwrap_or_default(),
        };
        Ok(Self { dir })
    }

    /// A binary; an error naming it when it is missing.
    pub fn get(&self, name: &str) -> Result<PathBuf, LaunchError> {
        let p = self.dir.join(name);
        if p.is_file() {
            Ok(p)
        } else {
            Err(LaunchError::MissingBinary(p))
        }
    }
}

/// The identity of a run: its prefix, id and private directory.
#[derive(Debug, Clone)]
pub struct RunIds {
    /// iceoryx2 prefix (`sphlcs_<pid>_<nanos>_`).
    pub prefix: String,
    /// Run id.
    pub run_id: u64,
    /// The command line recorded in the file's metadata.
    pub cmdline: String,
}

impl RunIds {
    /// A fresh identity for this process.
    pub fn fresh() -> Self {
        let run_id = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0)
            ^ (u64::from(std::process::id()) << 32);
        Self {
            prefix: sph_wire::new_run_prefix(),
            run_id,
            cmdline: std::env::args().collect::<Vec<_>>().join(" "),
        }
    }
}

impl Plan {
    /// Decide the run: `scene` was read once ([`SceneText`]) and copied into
    /// the run's directory; `facts` are what launch needs from it.
    pub fn build(
        opts: &LaunchOptions,
        bins: &Bins,
        ids: &RunIds,
        scene: &SceneText,
        facts: &SceneFacts,
        dir: &RunDir,
    ) -> Result<Self, LaunchError> {
        let site = site(opts)?;
        let serve = matches!(site, Site::Serve(_));
        let solver = (!matches!(site, Site::Attach(_)))
            .then(|| bins.get("solver"))
            .transpose()?;
        let recorder = (!serve).then(|| bins.get("recorder")).transpose()?;
        let daemon = (!opts.no_ftle && !serve)
            .then(|| bins.get("ftle-daemon"))
            .transpose()?;
        let tunnel = (site != Site::Local)
            .then(|| bins.get("tunnel"))
            .transpose()?;
        // The other side waits this long for this one: the handshakes too.
        let remote_wait = (site != Site::Local).then(|| opts.remote_timeout.to_string());
        let live_bin = opts.live.map(|_| bins.get("live-view")).transpose()?;
        let fox_bin = opts
            .foxglove
            .map(|_| bins.get("foxglove-bridge"))
            .transpose()?;
        let t_end = opts.end.unwrap_or(facts.end);
        let win = FtleWindows::resolve(opts, facts)?;
        let output = opts.output.clone().unwrap_or_else(|| {
            PathBuf::from(format!("{}-{:x}.mcap", facts.file_stem(), ids.run_id))
        });
        let scene_path = dir.scene_path(scene);
        let sp = scene_path.display().to_string();
        let status_file = live_bin.as_ref().map(|_| dir.path().join("status.json"));
        let prefix = ids.prefix.clone();
        // On the attaching side the link's publisher waits for every
        // subscriber, so viewers subscribe to the tunnel's lossy relay.
        let relay_prefix = (matches!(site, Site::Attach(_))
            && (live_bin.is_some() || fox_bin.is_some()))
        .then(|| format!("{prefix}live_"));
        let view_prefix = relay_prefix.clone().unwrap_or_else(|| prefix.clone());
        let mut procs = Vec::new();
        if let Some(exe) = tunnel {
            let mut args = tunnel_args(&prefix, &site, facts, opts.remote_timeout);
            if let Some(r) = &relay_prefix {
                args.extend(["--relay".into(), r.clone()]);
            }
            procs.push(ProcSpec {
                essential: true,
                companion: true,
                ..optional("tunnel", exe, args)
            });
        }
        if let (Some(exe), Some(port)) = (fox_bin, opts.foxglove) {
            let mut args = vec![
                "--ipc-prefix".to_string(),
                view_prefix.clone(),
                "--scene".into(),
                sp.clone(),
            ];
            if opts.ridges && !opts.no_ftle {
                args.push("--ridges".into());
            }
            push_port(&mut args, port);
            procs.push(optional("foxglove-bridge", exe, args));
        }
        if let (Some(exe), Some(port), Some(sf)) = (live_bin, opts.live, &status_file) {
            let mut args = vec![
                "--ipc-prefix".into(),
                view_prefix.clone(),
                "--status-file".into(),
                sf.display().to_string(),
                "--scene".into(),
                sp.clone(),
            ];
            push_port(&mut args, port);
            procs.push(optional("live-view", exe, args));
        }
        if let Some(recorder) = recorder {
            let mut args = recorder_args(
                &win,
                facts,
                ids,
                &scene.label,
                &sp,
                &output,
                t_end,
                daemon.is_some(),
                opts.ridges,
                opts.record_threshold,
                facts.bodies,
            );
            if let Some(w) = &remote_wait {
                args.extend(["--ready-timeout".into(), w.clone()]);
            }
            procs.push(ProcSpec {
                stdout: true,
                essential: true,
                ..optional("recorder", recorder, args)
            });
        }
        if let Some(exe) = daemon.clone() {
            let mut args = vec![
                "--ipc-prefix".into(),
                prefix.clone(),
                "--forward-lag".into(),
                win.forward_lag.to_string(),
                "--threads".into(),
                opts.ftle_threads.to_string(),
            ];
            if let Some(w) = win.backward_window {
                args.extend(["--backward-window".into(), w.to_string()]);
            }
            args.extend(["--backward-method".into(), win.method.name().into()]);
            for p in &facts.periodic {
                args.extend(["--periodic".into(), p.clone()]);
            }
            if let Some(w) = &remote_wait {
                args.extend(["--ready-timeout".into(), w.clone()]);
            }
            procs.push(ProcSpec {
                essential: true,
                ..optional("ftle-daemon", exe, args)
            });
        }
        if let Some(solver) = solver {
            let mut args = vec![
                sp,
                "--ipc-prefix".into(),
                prefix.clone(),
                "--ipc-subscribers".into(),
                if opts.no_ftle { "1" } else { "2" }.into(),
                "--run-id".into(),
                ids.run_id.to_string(),
                "--quiet".into(),
            ];
            if facts.bodies {
                args.extend(["--ipc-body-subscribers".into(), "1".into()]);
            }
            if facts.probes {
                args.extend(["--ipc-probe-subscribers".into(), "1".into()]);
            }
            if facts.counts {
                args.extend(["--ipc-count-subscribers".into(), "1".into()]);
            }
            if let Some(e) = opts.end {
                args.extend(["--end".into(), e.to_string()]);
            }
            if let Some(t) = opts.solver_threads {
                args.extend(["--threads".into(), t.to_string()]);
            }
            if opts.allow_large {
                args.push(crate::SOLVER_ALLOW_LARGE_FLAG.into());
            }
            if let Some(w) = &remote_wait {
                args.extend(["--ipc-ready-timeout".into(), w.clone()]);
            }
            procs.push(ProcSpec {
                essential: true,
                ..optional("solver", solver, args)
            });
        }
        Ok(Plan {
            prefix,
            run_id: ids.run_id,
            scene_label: scene.label.clone(),
            scene_path,
            t_end,
            output,
            status_file,
            procs,
            stall_limit: opts.stall_limit,
            ftle: !opts.no_ftle,
            forward_lag: win.forward_lag,
            site,
            relay_prefix,
        })
    }
}

fn optional(name: &'static str, exe: PathBuf, args: Vec<String>) -> ProcSpec {
    ProcSpec {
        name,
        exe,
        args,
        companion: false,
        essential: false,
        stdout: false,
    }
}

fn push_port(args: &mut Vec<String>, port: LivePort) {
    if let LivePort::Port(p) = port {
        args.extend(["--port".into(), p.to_string()]);
    }
}

/// The FTLE windows of a run, in frames and seconds: a frames flag, else a
/// seconds flag, else the scene's `[ftle]` (with its default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FtleWindows {
    /// FTLE⁽⁺⁾ lag (frames, ≥ 1).
    pub forward_lag: usize,
    /// Sliding FTLE⁽⁻⁾ window (frames); `None`: the solver's reference positions.
    pub backward_window: Option<usize>,
    /// The scene's output interval (s): T = frames × interval.
    pub output_interval: f64,
    /// FTLE method (both directions): `--ftle-method`, else the scene's.
    pub method: sph_scene::ftle::FtleMethod,
}

impl FtleWindows {
    /// Resolve the flags against the scene.
    pub fn resolve(opts: &LaunchOptions, facts: &SceneFacts) -> Result<Self, LaunchError> {
        let iv = facts.output_interval;
        let secs = |flag: &'static str, s: f64| {
            sph_scene::ftle::frames_of(s, iv)
                .map_err(|message| LaunchError::Argument { flag, message })
        };
        let forward_lag = match (opts.forward_lag, opts.forward_horizon) {
            (Some(0), _) => {
                return Err(LaunchError::Argument {
                    flag: "--forward-lag",
                    message: "expected at least 1 frame".into(),
                })
            }
            (Some(l), _) => l,
            (None, Some(s)) => secs("--forward-horizon", s)?,
            (None, None) => facts.forward_lag,
        };
        if let Some(t) = opts.record_threshold.filter(|t| !t.is_finite()) {
            return Err(LaunchError::Argument {
                flag: "--record-threshold",
                message: format!("expected a finite lambda*T, got {t}"),
            });
        }
        let backward_window = match (opts.backward_window, opts.backward_horizon) {
            (Some(0), _) => {
                return Err(LaunchError::Argument {
                    flag: "--backward-window",
                    message: "expected at least 1 frame".into(),
                })
            }
            (Some(w), _) => Some(w),
            (None, Some(s)) => Some(secs("--backward-horizon", s)?),
            (None, None) => facts.backward_window,
        };
        Ok(Self {
            forward_lag,
            backward_window,
            output_interval: iv,
            method: opts.ftle_method.unwrap_or(facts.ftle_method),
        })
    }

    /// FTLE⁽⁺⁾ horizon T (s).
    pub fn forward_horizon(&self) -> f64 {
        seconds(self.forward_lag, self.output_interval)
    }

    /// Sliding FTLE⁽⁻⁾ window (s), if any.
    pub fn backward_horizon(&self) -> Option<f64> {
        self.backward_window
            .map(|w| seconds(w, self.output_interval))
    }
}

/// `frames` output intervals in seconds, rounded to 1 ns so that 7 × 0.05
/// reads 0.35 and not 0.35000000000000003.
fn seconds(frames: usize, interval: f64) -> f64 {
    (frames as f64 * interval * 1e9).round() / 1e9
}

#[allow(clippy::too_many_arguments)] // the recorder's command line, one argument per fact
fn recorder_args(
    win: &FtleWindows,
    facts: &SceneFacts,
    ids: &RunIds,
    scene_label: &str,
    scene_path: &str,
    output: &Path,
    t_end: f64,
    ftle: bool,
    ridges: bool,
    threshold: Option<f64>,
    bodies: bool,
) -> Vec<String> {
    let mut a: Vec<String> = vec![
        "record".into(),
        "--ipc-prefix".into(),
        ids.prefix.clone(),
        "-o".into(),
        output.display().to_string(),
        "--scene".into(),
        scene_path.into(),
        "--progress-lines".into(),
    ];
    if ftle {
        a.push("--ftle".into());
        if ridges {
            a.push("--ridges".into());
        }
        if let Some(t) = threshold {
            a.push("--ftle-threshold".into());
            a.push(t.to_string());
        }
    }
    if bodies {
        a.push("--bodies".into());
    }
    if facts.probes {
        a.push("--probes".into());
    }
    if facts.counts {
        a.push("--counts".into());
    }
    for (k, v) in [
        ("launch_command_line", ids.cmdline.clone()),
        ("launch_version", env!("CARGO_PKG_VERSION").to_string()),
        ("run_id", ids.run_id.to_string()),
        ("scene_path", scene_label.to_string()),
        ("scene_end", t_end.to_string()),
        ("dx", facts.dx.to_string()),
        ("h_over_dx", facts.h_over_dx.to_string()),
        ("output_interval", facts.output_interval.to_string()),
        ("ftle", ftle.to_string()),
        ("forward_lag_frames", win.forward_lag.to_string()),
        ("forward_horizon_s", win.forward_horizon().to_string()),
        (
            "backward_window_frames",
            win.backward_window
                .map(|w| w.to_string())
                .unwrap_or_else(|| "solver-ref-pos".into()),
        ),
        ("ftle_backward_method", win.method.name().to_string()),
        (
            "backward_horizon_s",
            win.backward_horizon()
                .map(|s| s.to_string())
                .unwrap_or_else(|| "solver-ref-pos".into()),
        ),
    ] {
        a.push("--meta".into());
        a.push(format!("{k}={v}"));
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn fake_bins(names: &[&str]) -> (tempdir::Dir, Bins) {
        let d = tempdir::Dir::new("plan-bins");
        for n in names {
            std::fs::write(d.0.join(n), "").unwrap();
        }
        let b = Bins { dir: d.0.clone() };
        (d, b)
    }

    mod tempdir {
        /// A directory removed on drop.
        pub struct Dir(pub std::path::PathBuf);
        impl Dir {
            pub fn new(tag: &str) -> Self {
                let p = std::env::temp_dir().join(format!(
                    "launch-test-{tag}-{}-{:?}",
                    std::process::id(),
                    std::thread::current().id()
                ));
                let _ = std::fs::remove_dir_all(&p);
                std::fs::create_dir_all(&p).unwrap();
                Self(p)
            }
        }
        impl Drop for Dir {
            fn drop(&mut self) {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    fn plan_for(args: &[&str], bins: &[&str]) -> Result<Plan, LaunchError> {
        plan_for_scene(args, bins, sph_scene::shipped::TAYLOR_GREEN_2D)
    }

    fn plan_for_scene(args: &[&str], bins: &[&str], text: &str) -> Result<Plan, LaunchError> {
        let (_d, b) = fake_bins(bins);
        let opts = LaunchOptions::try_parse_from(args).unwrap();
        let ids = RunIds {
            prefix: "sphlcs_1_2_".into(),
            run_id: 0xab,
            cmdline: "launch x".into(),
        };
        let scene = SceneText {
            label: "s.toml".into(),
            file_name: "s.toml".into(),
            text: text.into(),
        };
        let facts = SceneFacts::read(&scene).unwrap();
        let dir = RunDir::at(_d.0.join("run"));
        Plan::build(&opts, &b, &ids, &scene, &facts, &dir)
    }

    const ALL: &[&str] = &[
        "solver",
        "recorder",
        "ftle-daemon",
        "live-view",
        "tunnel",
        "foxglove-bridge",
    ];

    #[test]
    fn serve_runs_the_solver_and_a_listening_tunnel_attach_the_rest() {
        let at = |a: &[String], k: &str| a.iter().position(|x| x == k).map(|i| a[i + 1].clone());
        let p = plan_for(&["launch", "s.toml", "--serve", "7447"], ALL).unwrap();
        let names: Vec<_> = p.procs.iter().map(|s| s.name).collect();
        assert_eq!(names, ["tunnel", "solver"]);
        assert!(!p.records() && p.procs[0].companion && p.procs[0].essential);
        let t = &p.procs[0].args;
        assert_eq!(
            at(t, "--listen").as_deref(),
            Some("127.0.0.1:7447"),
            "loopback by default"
        );
        assert_eq!(at(t, "--prefix").as_deref(), Some("sphlcs_1_2_"));
        assert_eq!(at(t, "--streams").as_deref(), Some("frames"));
        let s = &p.procs[1].args;
        assert_eq!(
            at(s, "--ipc-subscribers").as_deref(),
            Some("2"),
            "daemon and recorder"
        );
        assert_eq!(at(s, "--ipc-ready-timeout").as_deref(), Some("600"));

        let p = plan_for(
            &[
                "launch",
                "s.toml",
                "--attach",
                "10.1.2.3:7447",
                "--remote-timeout",
                "30",
            ],
            ALL,
        )
        .unwrap();
        let names: Vec<_> = p.procs.iter().map(|s| s.name).collect();
        assert_eq!(names, ["tunnel", "recorder", "ftle-daemon"]);
        assert!(p.records());
        assert_eq!(
            at(&p.procs[0].args, "--connect").as_deref(),
            Some("10.1.2.3:7447")
        );
        for proc in &p.procs[1..] {
            assert_eq!(
                at(&proc.args, "--ready-timeout").as_deref(),
                Some("30"),
                "{}",
                proc.name
            );
        }
        let local = plan_for(&["launch", "s.toml"], ALL).unwrap();
        assert!(local
            .procs
            .iter()
            .all(|s| s.name != "tunnel" && !s.companion));

        let e = plan_for(&["launch", "s.toml", "--attach", "somewhere"], ALL).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("--attach: \"somewhere\" is neither"),
            "{e}"
        );
        let e = plan_for(
            &["launch", "s.toml", "--serve", "0", "--remote-timeout", "0"],
            ALL,
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("--remote-timeout"), "{e}");
        let e = LaunchOptions::try_parse_from(["launch", "--serve", "1", "-o", "x.mcap"]);
        assert!(e.is_err(), "the recording is made on the attaching host");
        // A live view beside the solver: lossy, as on one host.
        let p = plan_for(&["launch", "s.toml", "--serve", "7447", "--live"], ALL).unwrap();
        let names: Vec<_> = p.procs.iter().map(|s| s.name).collect();
        assert_eq!(names, ["tunnel", "live-view", "solver"]);
        assert_eq!(p.relay_prefix, None);
        assert!(!p.procs[0].args.contains(&"--relay".to_string()));
        // Viewers on the attaching side: behind the tunnel's lossy relay.
        let p = plan_for(
            &[
                "launch",
                "s.toml",
                "--attach",
                "7447",
                "--live",
                "--foxglove",
            ],
            ALL,
        )
        .unwrap();
        let relay = p.relay_prefix.clone().expect("a relay");
        assert_eq!(relay, "sphlcs_1_2_live_");
        assert_eq!(
            at(&p.procs[0].args, "--relay").as_deref(),
            Some(relay.as_str())
        );
        for s in &p.procs {
            let want = match s.name {
                "live-view" | "foxglove-bridge" => relay.as_str(),
                _ => "sphlcs_1_2_",
            };
            let got = at(&s.args, "--ipc-prefix").or_else(|| at(&s.args, "--prefix"));
            assert_eq!(got.as_deref(), Some(want), "{}", s.name);
        }
        // Without viewers there is none.
        let p = plan_for(&["launch", "s.toml", "--attach", "7447"], ALL).unwrap();
        assert_eq!(p.relay_prefix, None);
    }

    #[test]
    fn plan_starts_recorder_daemon_solver_with_the_run_prefix() {
        let p = plan_for(&["launch", "s.toml", "--end", "0.5"], ALL).unwrap();
        let names: Vec<_> = p.procs.iter().map(|s| s.name).collect();
        assert_eq!(names, ["recorder", "ftle-daemon", "solver"]);
        assert!(p.procs.iter().all(|s| s.essential));
        assert_eq!(p.t_end, 0.5);
        assert_eq!(p.output, PathBuf::from("taylor-green-2d-ab.mcap"));
        let solver = &p.procs[2].args;
        assert_eq!(solver[0], p.scene_path.display().to_string());
        let at = |a: &[String], k: &str| a.iter().position(|x| x == k).map(|i| a[i + 1].clone());
        assert_eq!(at(solver, "--ipc-subscribers").as_deref(), Some("2"));
        assert_eq!(at(solver, "--end").as_deref(), Some("0.5"));
        let per: Vec<_> = p.procs[1]
            .args
            .windows(2)
            .filter(|w| w[0] == "--periodic")
            .map(|w| w[1].as_str())
            .collect();
        assert_eq!(per, ["x=0:1", "y=0:1"]);
        for s in &p.procs {
            assert_eq!(at(&s.args, "--ipc-prefix").as_deref(), Some("sphlcs_1_2_"));
        }
        let rec = &p.procs[0];
        assert!(rec.stdout && rec.args.contains(&"--ftle".to_string()));
        assert!(rec.args.contains(&"scene_path=s.toml".to_string()));
        // No body in the scene: no bodies service, nothing recorded for it.
        assert!(!rec.args.contains(&"--bodies".to_string()));
        assert_eq!(at(solver, "--ipc-body-subscribers"), None);
    }

    #[test]
    fn a_scene_with_a_body_publishes_and_records_its_states() {
        let text = sph_scene::shipped::TOWED_CYLINDER_2D;
        let p = plan_for_scene(&["launch", "s.toml", "--no-ftle"], ALL, text).unwrap();
        let names: Vec<_> = p.procs.iter().map(|s| s.name).collect();
        assert_eq!(names, ["recorder", "solver"]);
        let s = &p.procs[1].args;
        let i = s
            .iter()
            .position(|x| x == "--ipc-body-subscribers")
            .unwrap();
        assert_eq!(s[i + 1], "1", "the recorder is the one required subscriber");
        assert!(p.procs[0].args.contains(&"--bodies".to_string()));
    }

    #[test]
    fn plan_without_ftle_waits_for_one_subscriber_and_live_starts_first() {
        let p = plan_for(&["launch", "s.toml", "--no-ftle", "--live=0"], ALL).unwrap();
        let names: Vec<_> = p.procs.iter().map(|s| s.name).collect();
        assert_eq!(names, ["live-view", "recorder", "solver"]);
        assert!(!p.procs[0].essential);
        let s = &p.procs[2].args;
        let i = s.iter().position(|x| x == "--ipc-subscribers").unwrap();
        assert_eq!(s[i + 1], "1");
        assert!(p.status_file.is_some());
        assert!(p.procs[0].args.contains(&"0".to_string()));
    }

    /// `--record-threshold 2`: the recorder selects (`--ftle-threshold 2`);
    /// a non-finite value is refused before anything starts.
    #[test]
    fn record_threshold_goes_to_the_recorder() {
        let p = plan_for(&["launch", "s.toml", "--record-threshold", "2"], ALL).unwrap();
        let s = &p.procs.iter().find(|s| s.name == "recorder").unwrap().args;
        let i = s.iter().position(|x| x == "--ftle-threshold").unwrap();
        assert_eq!(s[i + 1], "2");
        let p = plan_for(&["launch", "s.toml"], ALL).unwrap();
        let s = &p.procs.iter().find(|s| s.name == "recorder").unwrap().args;
        assert!(!s.contains(&"--ftle-threshold".to_string()));
        let e = plan_for(&["launch", "s.toml", "--record-threshold", "NaN"], ALL).unwrap_err();
        assert!(e.to_string().contains("--record-threshold"), "{e}");
    }

    /// `--ridges --foxglove`: the recorder and the bridge both get `--ridges`.
    #[test]
    fn ridges_go_to_the_recorder_and_the_foxglove_bridge() {
        let bins = ["solver", "recorder", "ftle-daemon", "foxglove-bridge"];
        let p = plan_for(&["launch", "s.toml", "--ridges", "--foxglove=0"], &bins).unwrap();
        for name in ["recorder", "foxglove-bridge"] {
            let s = p.procs.iter().find(|s| s.name == name).unwrap();
            assert!(
                s.args.contains(&"--ridges".to_string()),
                "{name}: {:?}",
                s.args
            );
        }
        let p = plan_for(&["launch", "s.toml", "--foxglove=0"], &bins).unwrap();
        let s = p
            .procs
            .iter()
            .find(|s| s.name == "foxglove-bridge")
            .unwrap();
        assert!(!s.args.contains(&"--ridges".to_string()));
    }

    #[test]
    fn plan_names_a_missing_binary() {
        let e = plan_for(&["launch", "s.toml"], &["solver", "recorder"]).unwrap_err();
        assert!(e.to_string().contains("ftle-daemon: not found"), "{e}");
    }

    /// The daemon's lag and window, and the recorded metadata, from the
    /// flags in frames, the flags in seconds or the scene (Taylor–Green:
    /// end 1 s, output every 0.05 s, no `[ftle]`: a tenth of the run, 2 frames).
    #[test]
    fn ftle_windows_come_from_frames_seconds_or_the_scene() {
        let at = |a: &[String], k: &str| a.iter().position(|x| x == k).map(|i| a[i + 1].clone());
        let meta = |p: &Plan, k: &str| {
            p.procs[0]
                .args
                .iter()
                .find_map(|a| a.strip_prefix(&format!("{k}=")).map(str::to_string))
        };
        let p = plan_for(&["launch", "s.toml"], ALL).unwrap();
        assert_eq!(p.forward_lag, 2);
        assert_eq!(at(&p.procs[1].args, "--forward-lag").as_deref(), Some("2"));
        assert_eq!(at(&p.procs[1].args, "--backward-window"), None);
        assert_eq!(meta(&p, "forward_horizon_s").as_deref(), Some("0.1"));
        assert_eq!(
            meta(&p, "backward_horizon_s").as_deref(),
            Some("solver-ref-pos")
        );
        // The resolution, so a reader of the file knows Δx and not only h.
        assert_eq!(meta(&p, "dx").as_deref(), Some("0.02"));
        assert_eq!(meta(&p, "h_over_dx").as_deref(), Some("2"));
        assert_eq!(meta(&p, "output_interval").as_deref(), Some("0.05"));
        // --end does not shrink the scene's window.
        let p = plan_for(&["launch", "s.toml", "--end", "0.2"], ALL).unwrap();
        assert_eq!(p.forward_lag, 2);
        let p = plan_for(
            &[
                "launch",
                "s.toml",
                "--forward-horizon",
                "0.25",
                "--backward-horizon",
                "0.5",
            ],
            ALL,
        )
        .unwrap();
        assert_eq!(at(&p.procs[1].args, "--forward-lag").as_deref(), Some("5"));
        assert_eq!(
            at(&p.procs[1].args, "--backward-window").as_deref(),
            Some("10")
        );
        assert_eq!(meta(&p, "backward_window_frames").as_deref(), Some("10"));
        assert_eq!(meta(&p, "backward_horizon_s").as_deref(), Some("0.5"));
        let p = plan_for(&["launch", "s.toml", "--forward-lag", "7"], ALL).unwrap();
        assert_eq!(p.forward_lag, 7);
        assert_eq!(meta(&p, "forward_horizon_s").as_deref(), Some("0.35"));
        let e = plan_for(&["launch", "s.toml", "--forward-horizon", "0.12"], ALL).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("--forward-horizon: 0.12 s is 2.4000 output intervals"),
            "{e}"
        );
        // The FTLE⁻ method: direct unless asked, passed on and recorded.
        assert_eq!(
            at(&p.procs[1].args, "--backward-method").as_deref(),
            Some("direct")
        );
        let p = plan_for(&["launch", "s.toml", "--ftle-method", "composed"], ALL).unwrap();
        assert_eq!(
            at(&p.procs[1].args, "--backward-method").as_deref(),
            Some("composed")
        );
        assert_eq!(
            meta(&p, "ftle_backward_method").as_deref(),
            Some("composed")
        );
        assert!(LaunchOptions::try_parse_from(["launch", "--ftle-method", "grid"]).is_err());
        let e = plan_for(&["launch", "s.toml", "--forward-lag", "0"], ALL).unwrap_err();
        assert!(e.to_string().contains("--forward-lag"), "{e}");
        assert!(LaunchOptions::try_parse_from([
            "launch",
            "--forward-lag",
            "3",
            "--forward-horizon",
            "1"
        ])
        .is_err());
    }
}
