//! Per-stage wall-clock accounting, printed at the end of a run.

use std::time::Duration;

/// Accumulated wall time per named stage, in pipeline order.
#[derive(Clone, Debug, Default)]
pub struct StageTimers {
    entries: Vec<(&'static str, Duration)>,
}

impl StageTimers {
    /// Timers for the given stage names (in report order).
    pub fn new(names: &[&'static str]) -> Self {
        StageTimers {
            entries: names.iter().map(|n| (*n, Duration::ZERO)).collect(),
        }
    }

    /// Add `d` to stage `name` (a name not seen before is appended).
    pub fn add(&mut self, name: &'static str, d: Duration) {
        match self.entries.iter_mut().find(|(n, _)| *n == name) {
            Some(e) => e.1 += d,
            None => self.entries.push((name, d)),
        }
    }

    /// (name, seconds) per stage.
    pub fn seconds(&self) -> Vec<(&'static str, f64)> {
        self.entries
            .iter()
            .map(|(n, d)| (*n, d.as_secs_f64()))
            .collect()
    }

    /// Total seconds over all stages.
    pub fn total(&self) -> f64 {
        self.entries.iter().map(|(_, d)| d.as_secs_f64()).sum()
    }

    /// A table of stage, seconds and share of the total.
    pub fn table(&self) -> String {
        let total = self.total().max(1e-12);
        let mut s = format!("{:<26} {:>10} {:>7}\n", "stage", "seconds", "share");
        for (n, t) in self.seconds() {
            s += &format!("{:<26} {:>10.3} {:>6.1}%\n", n, t, 100.0 * t / total);
        }
        s
    }
}
