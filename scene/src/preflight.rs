//! The checks a run passes before anything is built: the scene is valid, it
//! has fluid particles, and its size fits this machine and a sane output.
//!
//! Errors (the run cannot do anything useful, or the solver cannot hold it):
//! a fluid block with no particles (outside the domain, inside a solid, min
//! ≥ max, narrower than Δx — the last two in [`Scene::check`]); more
//! neighbour-list entries than the solver's 32-bit indices hold. Refused
//! unless large runs are allowed (`allow_large`, the `--allow-large` flags):
//! more memory than the machine has available, more than
//! [`MAX_OUTPUT_BYTES`] of frames. Warnings (a user could mean it): a block
//! partly outside the domain (drawn past a wall to fill up to it; the solver
//! drops the points inside solids), an output interval shorter than the
//! largest stable step (every step then lands on an output instant: the user
//! may want every step).

use crate::{Scene, SceneLoadError, SizeEstimate};
use std::path::Path;

/// More bytes of particle frames than this is refused unless large runs are
/// allowed (1 TB: a 10⁷-particle 3D run writing 900 frames).
pub const MAX_OUTPUT_BYTES: f64 = 1.0e12;

/// The solver's neighbour list indexes its entries with `u32`: more entries
/// than this cannot be held at all (not even with `allow_large`).
pub const MAX_NEIGHBOUR_ENTRIES: f64 = u32::MAX as f64;

/// Something in the scene a user may mean, but probably did not.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneWarning {
    /// The key, as a dotted path.
    pub key: String,
    /// What happens and why it is only a warning.
    pub message: String,
}

impl std::fmt::Display for SceneWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`: {}", self.key, self.message)
    }
}

/// The machine's memory (`/proc/meminfo`), bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MachineMemory {
    /// `MemAvailable`.
    pub available: u64,
    /// `MemTotal`.
    pub total: u64,
}

impl MachineMemory {
    /// This machine's memory; `None` where `/proc/meminfo` cannot be read.
    pub fn of_this_machine() -> Option<MachineMemory> {
        Self::parse(&std::fs::read_to_string("/proc/meminfo").ok()?)
    }

    /// Parse `/proc/meminfo` text (`MemTotal:  131072 kB` …).
    pub fn parse(text: &str) -> Option<MachineMemory> {
        let kb = |key: &str| -> Option<u64> {
            let line = text.lines().find(|l| l.starts_with(key))?;
            let n: u64 = line[key.len()..]
                .trim()
                .trim_end_matches("kB")
                .trim()
                .parse()
                .ok()?;
            Some(n.saturating_mul(1024))
        };
        let total = kb("MemTotal:")?;
        Some(MachineMemory {
            available: kb("MemAvailable:").unwrap_or(total),
            total,
        })
    }
}

/// A scene that passed the preflight: its size and the warnings to print.
#[derive(Clone, Debug)]
pub struct Preflight {
    /// The size estimate.
    pub estimate: SizeEstimate,
    /// Warnings, for the caller to print.
    pub warnings: Vec<SceneWarning>,
    /// The machine's memory the estimate was compared with.
    pub memory: Option<MachineMemory>,
}

/// `12.3 GB`-style decimal size.
pub fn fmt_bytes(b: f64) -> String {
    const UNITS: [&str; 6] = ["B", "kB", "MB", "GB", "TB", "PB"];
    let mut x = b;
    for u in UNITS {
        if x < 1000.0 || u == "PB" {
            return if u == "B" {
                format!("{x:.0} {u}")
            } else {
                format!("{x:.1} {u}")
            };
        }
        x /= 1000.0;
    }
    format!("{b:.1e} B")
}

fn fmt_count(n: f64) -> String {
    if n < 1.0e7 {
        format!("{n:.0}")
    } else {
        format!("{n:.2e}")
    }
}

impl Scene {
    /// Everything a run checks before it builds anything, against this
    /// machine's memory: [`Scene::check`], then the size estimate.
    pub fn preflight(&self, path: &Path, allow_large: bool) -> Result<Preflight, SceneLoadError> {
        self.preflight_with(path, allow_large, MachineMemory::of_this_machine())
    }

    /// [`Scene::preflight`] against the given memory (`None`: unknown, no
    /// memory limit but the hard ones).
    pub fn preflight_with(
        &self,
        path: &Path,
        allow_large: bool,
        memory: Option<MachineMemory>,
    ) -> Result<Preflight, SceneLoadError> {
        self.check(path)?;
        let est = self.estimate();
        let invalid = |key: String, message: String| SceneLoadError::Invalid {
            path: path.to_owned(),
            key,
            message,
        };
        let mut warnings = Vec::new();
        for (i, b) in est.blocks.iter().enumerate() {
            let key = format!("fluid-block[{i}]");
            let (lo, hi) = (&self.domain.min, &self.domain.max);
            if b.kept < 0.5 {
                let why = if b.outside_domain >= b.lattice {
                    format!("lies entirely outside the domain {lo:?}–{hi:?}")
                } else {
                    let j = b.first_solid.unwrap_or(0);
                    format!(
                        "lies entirely inside solid[{j}] ({}): every lattice point is removed",
                        self.solids.get(j).map(|s| s.shape.kind()).unwrap_or("?")
                    )
                };
                return Err(invalid(key, format!("{why}; no fluid particles")));
            }
            if b.outside_domain > 0.0 {
                warnings.push(SceneWarning {
                    key,
                    message: format!(
                        "{:.0} % of the block lies outside the domain {lo:?}–{hi:?}; points inside a solid are dropped, others start outside the domain",
                        100.0 * b.outside_domain / b.lattice
                    ),
                });
            }
        }
        warnings.extend(self.ftle_warnings());
        let t = &self.time;
        if t.output_interval < est.max_dt {
            warnings.push(SceneWarning {
                key: "time.output_interval".into(),
                message: format!(
                    "{} s is shorter than the largest stable step ≈ {:.3e} s: every step is cut to land on an output instant ({:.0}× the steps the physics needs)",
                    t.output_interval,
                    est.max_dt,
                    est.max_dt / t.output_interval
                ),
            });
        }
        let size = format!(
            "about {} particles ({} fluid + {} ghosts) and {} of memory{}",
            fmt_count(est.particles()),
            fmt_count(est.fluid),
            fmt_count(est.ghosts),
            fmt_bytes(est.bytes),
            if est.exact { "" } else { " (counts sampled)" },
        );
        if !allow_large {
            self.refuse_large(path, &est, &size, memory)?;
        }
        let entries = est.particles() * est.neighbours.max(1.0);
        if entries > MAX_NEIGHBOUR_ENTRIES {
            return Err(invalid(
                "resolution.dx".into(),
                format!(
                    "this scene needs {size}; its neighbour list (≈ {} entries) exceeds the solver's 32-bit indices ({MAX_NEIGHBOUR_ENTRIES:.0}), so it cannot run even with --allow-large; expected a coarser dx or a smaller domain",
                    fmt_count(entries)
                ),
            ));
        }
        Ok(Preflight {
            estimate: est,
            warnings,
            memory,
        })
    }

    fn refuse_large(
        &self,
        path: &Path,
        est: &SizeEstimate,
        size: &str,
        memory: Option<MachineMemory>,
    ) -> Result<(), SceneLoadError> {
        let too_large = |key: &str, message: String| SceneLoadError::TooLarge {
            path: path.to_owned(),
            key: key.into(),
            message,
            estimate: Box::new(est.clone()),
        };
        if let Some(m) = memory {
            if est.bytes > m.available as f64 {
                return Err(too_large(
                    "resolution.dx",
                    format!(
                        "this scene needs {size}, more than this machine has available ({} available of {} total); expected a coarser dx or a smaller domain, or pass --allow-large to run anyway",
                        fmt_bytes(m.available as f64),
                        fmt_bytes(m.total as f64)
                    ),
                ));
            }
        }
        if est.output_bytes() > MAX_OUTPUT_BYTES {
            return Err(too_large(
                "time.output_interval",
                format!(
                    "{} frames of {} each make {} of output, over the limit of {}; expected a longer output interval, or pass --allow-large to run anyway",
                    fmt_count(est.frames),
                    fmt_bytes(est.frame_bytes),
                    fmt_bytes(est.output_bytes()),
                    fmt_bytes(MAX_OUTPUT_BYTES)
                ),
            ));
        }
        Ok(())
    }
}
