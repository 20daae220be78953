//! Finding the workspace binaries and reading the files they write.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// `target/<profile>/` of the running test executable (`…/deps/<test>` → `…`).
pub fn target_profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let deps = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    deps.parent().map(Path::to_path_buf).unwrap_or(deps)
}

/// Build the pipeline binaries (solver, ftle-daemon, recorder, launch, replay, tunnel) with the
/// same cargo, profile and target directory as the running tests, once per
/// test process, and return the directory holding them.
pub fn pipeline_bins() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = target_profile_dir();
        let profile = match dir.file_name().and_then(|n| n.to_str()) {
            Some("debug") | None => "dev".to_string(),
            Some(p) => p.to_string(),
        };
        let target = dir
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| dir.clone());
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
        let status = Command::new(cargo)
            .args(["build", "--bins", "--profile", &profile])
            .args([
                "-p",
                "sph-solver",
                "-p",
                "ftle-daemon",
                "-p",
                "recorder",
                "-p",
                "launch",
                "-p",
                "sph-lcs-tests",
                "-p",
                "sph-replay",
                "-p",
                "sph-tunnel",
            ])
            .arg("--manifest-path")
            .arg(&manifest)
            .env("CARGO_TARGET_DIR", &target)
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building the pipeline binaries failed");
        dir
    })
}

/// A bin directory for `launch --bin-dir` where `solver` is the synthetic
/// publisher and the other binaries are the real ones.
pub fn synthetic_bin_dir(tmp: &Path) -> PathBuf {
    let real = pipeline_bins();
    let d = tmp.join("bin");
    std::fs::create_dir_all(&d).expect("temp dir");
    for (link, target) in [
        ("solver", "synthetic-solver"),
        ("ftle-daemon", "ftle-daemon"),
        ("recorder", "recorder"),
    ] {
        let l = d.join(link);
        let _ = std::fs::remove_file(&l);
        std::os::unix::fs::symlink(real.join(target), &l).expect("symlink");
    }
    d
}

/// A `launch` (or any binary) started by a test, its stdout and stderr going
/// to files in the test's directory.
#[derive(Debug)]
pub struct Launched {
    /// The process.
    pub child: std::process::Child,
    /// Its stderr file.
    pub stderr: PathBuf,
    /// Its stdout file.
    pub stdout: PathBuf,
}

impl Launched {
    /// Start `exe args…` with `env`, output to `dir/launch-N.{err,out}` (N:
    /// the argument count). `own_group`: in a new process group (as a shell
    /// job), so a Ctrl-C can be simulated by signalling the whole group.
    pub fn start(
        exe: &Path,
        args: &[&str],
        dir: &Path,
        env: &[(&str, &str)],
        own_group: bool,
    ) -> Self {
        use std::os::unix::process::CommandExt;
        use std::process::Stdio;
        let stderr = dir.join(format!("launch-{}.err", args.len()));
        let stdout = dir.join(format!("launch-{}.out", args.len()));
        let _ = std::fs::remove_file(&stderr);
        let mut cmd = Command::new(exe);
        if own_group {
            cmd.process_group(0);
        }
        let child = cmd
            .args(args)
            .envs(env.iter().copied())
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).expect("stdout file"))
            .stderr(std::fs::File::create(&stderr).expect("stderr file"))
            .spawn()
            .expect("launch starts");
        Self {
            child,
            stderr,
            stdout,
        }
    }

    /// Wait for the exit; kill it and panic (with its stderr) after `guard`.
    pub fn wait(&mut self, guard: std::time::Duration) -> std::process::ExitStatus {
        let t = std::time::Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().expect("wait") {
                return st;
            }
            if t.elapsed() > guard {
                let _ = self.child.kill();
                panic!("launch still running after {guard:?}:\n{}", self.err());
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }

    /// Its stderr so far.
    pub fn err(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Its stdout so far.
    pub fn out(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    /// `(prefix, name → pid)` from launch's first lines; panics after 30 s.
    pub fn pids(&self) -> (String, Vec<(String, i32)>) {
        let t = std::time::Instant::now();
        loop {
            let e = self.err();
            if let Some(line) = e.lines().find(|l| l.starts_with("launch: pids")) {
                let pids = line
                    .trim_start_matches("launch: pids")
                    .split_whitespace()
                    .filter_map(|kv| kv.split_once('='))
                    .map(|(k, v)| (k.to_string(), v.parse().expect("pid")))
                    .collect();
                let prefix = e
                    .lines()
                    .find_map(|l| l.split(" prefix ").nth(1))
                    .and_then(|r| r.split(':').next())
                    .expect("prefix line")
                    .to_string();
                return (prefix, pids);
            }
            assert!(
                t.elapsed() < std::time::Duration::from_secs(30),
                "no pids line:\n{e}"
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }

    /// The first stderr line containing `needle`; panics after `guard`.
    pub fn wait_line(&self, needle: &str, guard: std::time::Duration) -> String {
        let t = std::time::Instant::now();
        loop {
            if let Some(l) = self.err().lines().find(|l| l.contains(needle)) {
                return l.to_string();
            }
            assert!(
                t.elapsed() < guard,
                "no line with {needle:?} after {guard:?}:\n{}",
                self.err()
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}

/// A fresh temporary directory for an end-to-end test named `name`.
pub fn fresh_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sphlcs-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Write `scene` to `dir/<file>`, run `launch` on it without FTLE into
/// `dir/run.mcap` (panicking with launch's stderr if it fails or takes more
/// than 240 s) and return the recording's path.
pub fn launch_recorded(dir: &Path, file: &str, scene: &str) -> PathBuf {
    let scene_path = dir.join(file);
    std::fs::write(&scene_path, scene).expect("scene");
    let out = dir.join("run.mcap");
    let mut l = Launched::start(
        &pipeline_bins().join("launch"),
        &[
            scene_path.to_str().expect("UTF-8 path"),
            "-o",
            out.to_str().expect("UTF-8 path"),
            "--no-ftle",
        ],
        dir,
        &[],
        false,
    );
    let st = l.wait(std::time::Duration::from_secs(240));
    assert!(st.success(), "launch failed: {st:?}\n{}", l.err());
    out
}
