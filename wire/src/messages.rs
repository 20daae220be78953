//! The messages between the processes of a run, as serde types: one
//! definition used by the writer and every reader.
//!
//! - Lines on a process's stdout/stderr: a human-readable line stays where a
//!   user reads it; the machine copy is one JSON [`Message`] on a line marked
//!   [`MARK`] ([`Message::line`], [`Message::parse`]).
//! - The status file `launch` writes for the live view: [`RunStatus`].

use serde::{Deserialize, Serialize};

/// The marker that starts a machine line (the JSON [`Message`] follows).
pub const MARK: &str = "@sph-lcs ";

/// One machine line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "msg", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Message {
    /// The recorder wrote one message to the file (stdout, with `--progress-lines`).
    Recorded(Recorded),
    /// A publisher is waiting on a full lossless subscriber (stderr, about
    /// once a second while the wait lasts).
    Stall(Stall),
    /// The solver's closing summary (stderr).
    SolverDone(SolverDone),
    /// The recorder's closing summary (stderr).
    RecorderDone(RecorderDone),
    /// The FTLE daemon's closing summary (stderr).
    DaemonDone(DaemonDone),
}

impl Message {
    /// The marked line (no newline).
    pub fn line(&self) -> String {
        // Serialising these plain structs cannot fail; an empty object keeps
        // the line parseable as "not a message" if it ever did.
        let json = serde_json::to_string(self).unwrap_or_else(|_| "{}".into());
        format!("{MARK}{json}")
    }

    /// The message on `line` (leading whitespace and a `name: ` prefix
    /// allowed), `None` for any other line.
    pub fn parse(line: &str) -> Option<Message> {
        let at = line.find(MARK)?;
        serde_json::from_str(line[at + MARK.len()..].trim()).ok()
    }
}

/// The recorder wrote one message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recorded {
    /// MCAP topic (`/particles`, `/ftle/backward`, `/ftle/forward`).
    pub topic: String,
    /// Frame index from the header.
    pub index: u64,
    /// Simulation time (s).
    pub time: f64,
    /// Solver step.
    pub step: u64,
}

/// A publisher has been waiting `waited_s` seconds for `subscriber` to take
/// a sample on `stream` (its queue is full): the run is held back by it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stall {
    /// The publishing process's node (`solver`, `ftle-daemon`).
    pub publisher: String,
    /// Service name of the stream (`sph-lcs/frames`, …).
    pub stream: String,
    /// The lossless subscriber that does not take samples (`recorder`,
    /// `ftle-daemon`, `subscriber-K`).
    pub subscriber: String,
    /// How long the current delivery has waited (s).
    pub waited_s: f64,
}

/// The solver's closing summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverDone {
    /// Fluid particles.
    pub fluid_particles: u64,
    /// Ghost (wall) particles.
    pub ghost_particles: u64,
    /// Steps taken.
    pub steps: u64,
    /// Frames written to the sinks.
    pub frames: u64,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Fluid particles × steps / wall time.
    pub particle_steps_per_s: f64,
    /// Fluid particles at the start (0 from a solver that did not say).
    #[serde(default)]
    pub fluid_particles_start: u64,
    /// Mothers split during the run (each became 2^D daughters).
    #[serde(default)]
    pub splits: u64,
    /// Particles injected at an inflow.
    #[serde(default)]
    pub injected: u64,
    /// Particles deleted at an outflow.
    #[serde(default)]
    pub deleted: u64,
    /// Where the fluid fills its domain: Σ m/ρ over the fluid at the output
    /// farthest from its start, relative to the start (`None` from a solver
    /// that did not say, or for a scene with a free surface).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume_drift_worst: Option<f64>,
}

/// The recorder's closing summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecorderDone {
    /// Particle frames written.
    pub frames: u64,
    /// Frames the solver said it sent (its end marker); `None` when it died.
    pub frames_sent: Option<u64>,
    /// FTLE⁽⁻⁾ frames written.
    pub ftle_backward: u64,
    /// FTLE⁽⁺⁾ frames written.
    pub ftle_forward: u64,
    /// Payload bytes (uncompressed).
    pub bytes: u64,
    /// The file.
    pub output: String,
    /// How the recording ended (`Complete`, …).
    pub end: String,
    /// With a λT threshold: what the selection kept, one line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection: Option<String>,
}

/// The FTLE daemon's closing summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaemonDone {
    /// Particle frames received.
    pub frames: u64,
    /// FTLE⁽⁻⁾ frames published.
    pub backward: u64,
    /// FTLE⁽⁺⁾ frames published.
    pub forward: u64,
    /// Peak memory held by the frame ring (MB).
    pub peak_mb: f64,
    /// How it ended.
    pub end: String,
}

/// What the status file says about one process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessStatus {
    /// `solver`, `ftle-daemon`, `recorder`, `live-view`, `foxglove-bridge`.
    pub name: String,
    /// Process id.
    pub pid: u32,
    /// The run stops when an essential process fails.
    pub essential: bool,
    /// Still running.
    pub alive: bool,
    /// `running`, `exit code N`, `killed by SIGKILL`.
    pub status: String,
    /// Ended unsuccessfully without launch asking it to stop.
    pub failed: bool,
    /// Resident memory (MB), while running.
    pub rss_mb: Option<f64>,
    /// Peak resident memory (MB), while running.
    pub peak_mb: Option<f64>,
    /// Wall time so far (s).
    pub wall_s: f64,
}

/// The run's status file, written by `launch` about twice a second and read
/// by the live view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStatus {
    /// Run id (hex).
    pub run_id: String,
    /// Scene as given.
    pub scene: String,
    /// The MCAP file.
    pub output: String,
    /// `starting`, `running`, `stalled`, `stopping`, `done`.
    pub phase: String,
    /// Simulation time of the last recorded frame (s).
    pub sim_time: f64,
    /// End time (s).
    pub t_end: f64,
    /// Solver step of the last recorded frame.
    pub step: u64,
    /// Steps per second over the last seconds.
    pub steps_per_s: Option<f64>,
    /// Particle frames recorded.
    pub frames: u64,
    /// FTLE⁽⁻⁾ frames recorded.
    pub ftle_backward: u64,
    /// FTLE⁽⁺⁾ frames recorded.
    pub ftle_forward: u64,
    /// The FTLE daemon runs.
    pub ftle: bool,
    /// FTLE⁽⁺⁾ lag (frames).
    pub forward_lag: usize,
    /// Wall time so far (s).
    pub wall_s: f64,
    /// Every process of the run.
    pub processes: Vec<ProcessStatus>,
    /// One line per failure.
    pub failures: Vec<String>,
    /// The live view's URL.
    pub live_url: Option<String>,
    /// The current stall, if a publisher is waiting on a subscriber.
    #[serde(default)]
    pub stall: Option<Stall>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_survives_its_line_and_other_lines_are_none() {
        let m = Message::Stall(Stall {
            publisher: "solver".into(),
            stream: "sph-lcs/frames".into(),
            subscriber: "ftle-daemon".into(),
            waited_s: 2.5,
        });
        let line = m.line();
        assert!(line.starts_with(MARK));
        assert!(!line.contains('\n'));
        assert_eq!(Message::parse(&line), Some(m.clone()));
        assert_eq!(Message::parse(&format!("  solver: {line}")), Some(m));
        assert_eq!(Message::parse("REC /particles 3 0.1 4"), None);
        assert_eq!(Message::parse("@sph-lcs {\"msg\":\"nope\"}"), None);
        let r = Message::Recorded(Recorded {
            topic: "/particles".into(),
            index: 3,
            time: 0.15,
            step: 42,
        });
        assert_eq!(Message::parse(&r.line()), Some(r));
    }
}
