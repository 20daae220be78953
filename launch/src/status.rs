//! The run's status file for the live view: written atomically (temp file +
//! rename) about twice a second while the run goes, so a reader never sees a
//! half-written document.

use crate::procs::{describe, Proc};
use sph_wire::messages::{ProcessStatus, RunStatus};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How often the status file is rewritten.
pub const STATUS_PERIOD: Duration = Duration::from_millis(500);
/// Window of the steps/s estimate.
const RATE_WINDOW: Duration = Duration::from_secs(3);

/// Solver steps/s over the last few seconds, from the recorded frames' step counts.
#[derive(Debug, Default)]
pub struct StepRate {
    samples: VecDeque<(Instant, u64)>,
}

impl StepRate {
    /// Add the step count of a newly recorded frame.
    pub fn push(&mut self, step: u64) {
        let now = Instant::now();
        self.samples.push_back((now, step));
        while self.samples.len() > 2 && now - self.samples[0].0 > RATE_WINDOW {
            self.samples.pop_front();
        }
    }

    /// Steps per second over the window (`None` before two frames).
    pub fn per_s(&self) -> Option<f64> {
        let (a, b) = (self.samples.front()?, self.samples.back()?);
        let dt = (b.0 - a.0).as_secs_f64();
        (dt > 0.0).then(|| b.1.saturating_sub(a.1) as f64 / dt)
    }
}

/// What the status file says about one process.
pub fn process_status(p: &Proc, essential: bool) -> ProcessStatus {
    let (rss_mb, peak_mb) = p.memory_mb();
    let (status, failed) = match &p.ended {
        Some((_, st)) => (describe(st), !st.success() && !p.stop_sent),
        None => ("running".to_string(), false),
    };
    ProcessStatus {
        name: p.name.to_string(),
        pid: p.pid(),
        essential,
        alive: p.running(),
        status,
        failed,
        rss_mb,
        peak_mb,
        wall_s: p.wall().as_secs_f64(),
    }
}

/// Writes the status file.
#[derive(Debug)]
pub struct StatusFile {
    path: PathBuf,
    last: Option<Instant>,
}

impl StatusFile {
    /// A status file at `path` (written on the first [`StatusFile::write`]).
    pub fn new(path: PathBuf) -> Self {
        Self { path, last: None }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// True when a rewrite is due.
    pub fn due(&self) -> bool {
        self.last.is_none_or(|t| t.elapsed() >= STATUS_PERIOD)
    }

    /// Replace the file with `v` (temp file + rename; errors are ignored: the
    /// status is a convenience and must never stop a run).
    pub fn write(&mut self, v: &RunStatus) {
        self.last = Some(Instant::now());
        let tmp = self.path.with_extension("json.tmp");
        let Ok(text) = serde_json::to_string(v) else {
            return;
        };
        if std::fs::write(&tmp, text).is_ok() {
            let _ = std::fs::rename(&tmp, &self.path);
        }
    }

    /// Remove the file.
    pub fn remove(&self) {
        let _ = std::fs::remove_file(&self.path);
        let _ = std::fs::remove_file(self.path.with_extension("json.tmp"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_rate_is_steps_over_wall_time() {
        let mut r = StepRate::default();
        assert_eq!(r.per_s(), None);
        r.push(0);
        std::thread::sleep(Duration::from_millis(50));
        r.push(100);
        let v = r.per_s().unwrap();
        assert!(v > 100.0 && v < 2100.0, "{v}");
    }

    fn status(frames: u64) -> RunStatus {
        RunStatus {
            run_id: "ab".into(),
            scene: "s.toml".into(),
            output: "o.mcap".into(),
            phase: "running".into(),
            sim_time: 0.5,
            t_end: 1.0,
            step: 10,
            steps_per_s: None,
            frames,
            ftle_backward: 0,
            ftle_forward: 0,
            ftle: true,
            forward_lag: 5,
            wall_s: 1.0,
            processes: Vec::new(),
            failures: Vec::new(),
            live_url: None,
            stall: None,
        }
    }

    #[test]
    fn status_file_is_replaced_whole_and_reads_back_typed() {
        let p = std::env::temp_dir().join(format!("launch-status-{}.json", std::process::id()));
        let mut f = StatusFile::new(p.clone());
        assert!(f.due());
        f.write(&status(1));
        f.write(&status(2));
        let v: RunStatus = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        assert_eq!(v, status(2));
        assert!(!p.with_extension("json.tmp").exists());
        f.remove();
        assert!(!p.exists());
    }
}
