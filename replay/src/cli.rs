//! Command line of the `replay` binary.

use crate::render::{Field, RenderOptions};
use crate::replay::{ReplayOptions, WindowSpec};
use crate::study::StudyOptions;
use crate::ReplayError;
use ftle::KernelConfiguration;
use std::path::PathBuf;

/// `replay info|ftle|export|png|study-windows|bench FILE …`.
#[derive(Debug, clap::Parser)]
#[command(
    name = "replay",
    version,
    about = "Ask new questions of a recorded sph-lcs MCAP run"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Kernel placement for FTLE⁽⁻⁾.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Kernel {
    /// Kernel at the present positions, eq. (18) (the live daemon's).
    Present,
    /// Kernel at the reference positions, eq. (16).
    Reference,
}

/// Subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Channels, message counts, time range, scene and run metadata.
    Info {
        /// The recording.
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Re-evaluate FTLE into a new MCAP (the original is never touched).
    Ftle {
        /// The recording.
        file: PathBuf,
        /// Output MCAP.
        #[arg(short, long)]
        output: PathBuf,
        /// Backward window: frames, `ref` (solver reference positions) or `live`.
        #[arg(long, default_value = "live")]
        backward_window: WindowSpec,
        /// Forward lag in frames (default: the live lag).
        #[arg(long, conflicts_with = "forward_horizon")]
        forward_lag: Option<usize>,
        /// Forward horizon T in seconds, a whole number of the recorded
        /// scene's output intervals.
        #[arg(long, value_name = "SECONDS")]
        forward_horizon: Option<f64>,
        /// Kernel of FTLE⁽⁻⁾: eq. (18) `present` or eq. (16) `reference`.
        #[arg(long, value_enum, default_value_t = Kernel::Present)]
        kernel: Kernel,
        /// Operator smoothing length as a multiple of the recorded h.
        #[arg(long, default_value_t = 1.0)]
        h_factor: f64,
        /// Write only the FTLE channels (no copy of /particles).
        #[arg(long)]
        ftle_only: bool,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// VTK export: a .vtp per frame and a .pvd time series (ParaView).
    Export {
        /// The recording.
        file: PathBuf,
        /// Output directory.
        #[arg(long)]
        vtk: PathBuf,
    },
    /// Render one frame to PNG.
    Png {
        /// The recording.
        file: PathBuf,
        /// Frame index (default: the last frame that has the field).
        #[arg(long)]
        frame: Option<u64>,
        /// ftle-backward, ftle-forward, speed or pressure.
        #[arg(long, default_value = "ftle-backward")]
        field: Field,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// 3D: show only λT > threshold, projected (Fig. 12); 2D: grey below it.
        #[arg(long)]
        threshold: Option<f64>,
        /// 3D slice centre z0 (m).
        #[arg(long)]
        slice_z: Option<f64>,
        /// Image width (px).
        #[arg(long, default_value_t = 1000)]
        width: u32,
    },
    /// FTLE⁽⁻⁾ for several windows from one recording (Fig. 9), PNGs and a table.
    StudyWindows {
        /// The recording.
        file: PathBuf,
        /// Windows in frames, comma separated.
        #[arg(long, value_delimiter = ',', default_value = "5,10,20,40")]
        windows: Vec<usize>,
        /// Frame index to evaluate at (default: the last frame).
        #[arg(long)]
        frame: Option<u64>,
        /// λT threshold of the ridge-fraction column.
        #[arg(long, default_value_t = 2.0)]
        threshold: f64,
        /// Operator smoothing length as a multiple of the recorded h.
        #[arg(long, default_value_t = 1.0)]
        h_factor: f64,
        /// Output directory.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Throughput: read only, read + FTLE bookkeeping, full replay to a file.
    Bench {
        /// The recording.
        file: PathBuf,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
}

fn mb(b: u64) -> f64 {
    b as f64 / 1e6
}

/// Run the command line.
pub fn run(cli: Cli) -> Result<(), ReplayError> {
    match cli.command {
        Command::Info { file, json } => {
            let i = crate::info(&file)?;
            if json {
                out(&(serde_json::to_string_pretty(&i.json()).unwrap_or_default() + "\n"));
            } else {
                out(&i.table());
            }
        }
        Command::Ftle {
            file,
            output,
            backward_window,
            forward_lag,
            forward_horizon,
            kernel,
            h_factor,
            ftle_only,
            threads,
        } => {
            if !(h_factor.is_finite() && h_factor > 0.0) {
                return Err(ReplayError::Argument(format!(
                    "--h-factor must be finite and > 0, got {h_factor}"
                )));
            }
            if forward_lag == Some(0) {
                return Err(ReplayError::Argument("--forward-lag must be >= 1".into()));
            }
            let opts = ReplayOptions {
                backward_window,
                forward_lag,
                forward_horizon,
                kernel: match kernel {
                    Kernel::Present => KernelConfiguration::Present,
                    Kernel::Reference => KernelConfiguration::Reference,
                },
                h_factor,
                copy_particles: !ftle_only,
                threads,
                ..ReplayOptions::default()
            };
            let s = crate::replay_ftle(&file, &output, &opts)?;
            eprintln!(
                "replay: {} frames ({} particles) -> {} FTLE- and {} FTLE+ frames in {}, window {}, lag {}, {:?} kernel, h x{}; ring peak {:.1} MB, peak RSS {:.1} MB, {:.2} s ({:.2} s evaluating)",
                s.frames,
                s.particles,
                s.backward,
                s.forward,
                output.display(),
                s.params
                    .backward_window
                    .map(|w| format!("{w} frames"))
                    .unwrap_or_else(|| "solver ref-pos".into()),
                s.params.forward_lag,
                s.params.kernel,
                s.params.h_factor,
                mb(s.ring_peak_bytes as u64),
                mb(crate::peak_rss_bytes().unwrap_or(0)),
                s.wall_s,
                s.eval_s
            );
            warn_truncated(&file, s.truncated_at, s.inexact_skipped);
        }
        Command::Export { file, vtk } => {
            let s = crate::export_vtk(&file, &vtk)?;
            eprintln!(
                "replay: {} frames ({} with FTLE-, {} with FTLE+) -> {}",
                s.frames,
                s.with_backward,
                s.with_forward,
                s.pvd.display()
            );
            warn_truncated(&file, s.truncated_at, 0);
        }
        Command::Png {
            file,
            frame,
            field,
            output,
            threshold,
            slice_z,
            width,
        } => {
            let mut o = RenderOptions::new(field);
            o.threshold = threshold;
            o.slice_z = slice_z;
            o.width = width.clamp(200, 8000);
            let k = crate::render_png(&file, frame, &output, &o)?;
            eprintln!("replay: frame {k} -> {}", output.display());
        }
        Command::StudyWindows {
            file,
            windows,
            frame,
            threshold,
            h_factor,
            output,
        } => {
            let o = StudyOptions {
                windows,
                frame,
                threshold,
                h_factor,
                width: 900,
            };
            let (rows, md) = crate::study_windows(&file, &output, &o)?;
            out(&crate::study::table(&rows, &o, &file));
            eprintln!("replay: table -> {}", md.display());
        }
        Command::Bench { file, threads } => crate::bench::bench(&file, threads)?,
    }
    Ok(())
}

/// Write to stdout; a closed pipe (`| head`) is not an error.
pub(crate) fn out(s: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    let _ = o.write_all(s.as_bytes()).and_then(|()| o.flush());
}

fn warn_truncated(file: &std::path::Path, at: Option<u64>, inexact: u64) {
    if let Some(b) = at {
        eprintln!(
            "replay: warning: {} ends without its footer at byte {b} (writer killed?); used every complete frame before it{}. `recorder recover {}` rebuilds an indexed copy.",
            file.display(),
            if inexact > 0 {
                format!(", skipped {inexact} without its header line")
            } else {
                String::new()
            },
            file.display()
        );
    }
}
