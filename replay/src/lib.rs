//! `sph-replay`: ask new questions of a recorded sph-lcs run without re-running
//! the solver.
//!
//! - [`info`]: channels, message counts, time range, scene and run metadata.
//! - [`replay_ftle`]: stream the recorded particle frames through the live
//!   daemon's own bookkeeping ([`ftle_daemon::daemon::FtleBookkeeper`]) with other
//!   parameters (window, lag, eq. 16 vs 18, kernel radius) and write a new MCAP
//!   with the same channels and layouts as the recorder's. With the live
//!   parameters it reproduces the live FTLE channels bit for bit.
//! - [`export_vtk`]: one `.vtp` per frame plus a `.pvd` time series (ParaView).
//! - [`render_png`]: a frame's λT, speed or pressure as a PNG with a colour bar.
//! - [`probe`]: a field's time series at points (first-order MLS over the
//!   recorded fluid particles), as CSV.
//! - [`study_windows`]: FTLE⁽⁻⁾ for several windows T from one recording
//!   (the paper's Fig. 9), pictures and a Markdown table.
//!
//! Every reader streams ([`read::RecordingReader`]): memory is bounded by the
//! window and lag, never by the file size. Damaged input is an error naming the
//! file and byte offset; a file whose writer was killed is read up to its last
//! closed chunk, each chunk checked against its CRC before any of it is used.
#![warn(missing_docs)]

pub mod assemble;
pub mod bench;
pub mod bodies;
pub mod cli;
pub mod info;
pub mod probe;
pub mod probes;
pub mod read;
pub mod render;
pub mod replay;
pub mod ridges;
pub mod run_meta;
pub mod study;
pub mod tubes;
pub mod vtk;

pub use bodies::{bodies_at, export_bodies_csv, read_bodies};
pub use info::{info, RecordingInfo};
pub use probe::{probe, ProbeField, ProbeSeries};
pub use read::{Event, Frame, RecordingReadError, RecordingReader};
pub use render::{find_frame, render_png, Field, RenderOptions};
pub use replay::{replay_ftle, ReplayOptions, ReplaySummary, WindowSpec};
pub use ridges::{export_ridge_set, export_ridges, RidgeOptions, RidgeSet};
pub use study::{study_windows, StudyOptions, WindowRow};
pub use tubes::{find_tubes, TubeOptions, TubeReport};
pub use vtk::{export_vtk, ExportSummary};

use std::path::PathBuf;

/// Errors of the replay tools.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReplayError {
    /// Reading the recording failed.
    #[error(transparent)]
    Read(#[from] RecordingReadError),
    /// Writing the output MCAP failed.
    #[error(transparent)]
    Write(#[from] recorder::RecorderError),
    /// The FTLE bookkeeping failed.
    #[error("{path}: {source}")]
    Ftle {
        /// The recording.
        path: PathBuf,
        /// The daemon library's error.
        source: ftle_daemon::daemon::DaemonError,
    },
    /// Writing an output file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The recording holds nothing usable for the request.
    #[error("{path}: {what}")]
    Content {
        /// The recording.
        path: PathBuf,
        /// What is missing.
        what: String,
    },
    /// A bad argument.
    #[error("{0}")]
    Argument(String),
}

impl From<ftle_daemon::daemon::DaemonError> for ReplayError {
    fn from(source: ftle_daemon::daemon::DaemonError) -> Self {
        ReplayError::Ftle {
            path: PathBuf::new(),
            source,
        }
    }
}

impl From<sph_render::PngWriteError> for ReplayError {
    fn from(e: sph_render::PngWriteError) -> Self {
        match e {
            sph_render::PngWriteError::Io { path, source } => ReplayError::Io { path, source },
            other => ReplayError::Io {
                path: PathBuf::new(),
                source: std::io::Error::other(other.to_string()),
            },
        }
    }
}

pub(crate) fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> ReplayError + '_ {
    move |source| ReplayError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Peak resident set size of this process (VmHWM, bytes), when /proc has it.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
