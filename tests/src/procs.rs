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

/// Build the pipeline binaries (solver, ftle-daemon, recorder, launch) with the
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
                "ftle",
                "-p",
                "recorder",
                "-p",
                "launch",
                "-p",
                "sph-lcs-tests",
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
