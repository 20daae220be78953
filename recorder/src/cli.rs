//! Command line of the `recorder` binary.

use crate::{
    default_output, record, recover, EndReason, RecordOptions, RecoverOptions, WriterOptions,
};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// `recorder record …` / `recorder recover FILE`.
#[derive(Debug, clap::Parser)]
#[command(name = "recorder", version, about = "Record an sph-lcs run to MCAP")]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Subscribe to a run and write one MCAP file.
    Record {
        /// iceoryx2 prefix of the run.
        #[arg(long)]
        ipc_prefix: String,
        /// Output MCAP file.
        #[arg(short, long)]
        output: PathBuf,
        /// Also record the FTLE⁽⁻⁾ and FTLE⁽⁺⁾ streams.
        #[arg(long)]
        ftle: bool,
        /// With --ftle: also the LCS ridges of each FTLE frame on
        /// `/ftle/backward/ridges` and `/ftle/forward/ridges`
        /// (2D: `foxglove.SceneUpdate` line strips; 3D: the ridge surface's
        /// points with normals as a `foxglove.PointCloud`).
        #[arg(long, requires = "ftle")]
        ridges: bool,
        /// With --ftle: record only the particles whose λT⁽⁻⁾ = FTLE⁽⁻⁾·|T|
        /// exceeds this value, plus the free-surface particles (the paper's
        /// §V.D way of storing 3D runs); FTLE⁽⁺⁾ frames keep their own
        /// λT⁽⁺⁾ above it. The `run` metadata states the selection.
        #[arg(long, requires = "ftle", value_name = "LAMBDA_T")]
        ftle_threshold: Option<f64>,
        /// Also record the solver's body states (`/bodies`, `/bodies/poses`).
        #[arg(long)]
        bodies: bool,
        /// Also record the solver's probe samples (`/probes/<name>`); needs
        /// `--scene`, whose `[[probe]]` list names the values.
        #[arg(long, requires = "scene")]
        probes: bool,
        /// Also record the solver's particle counts at the end of a run whose
        /// particle set changes, as the metadata record `particle_counts`.
        #[arg(long)]
        counts: bool,
        /// Scene file to embed.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Extra run metadata, `key=value` (repeatable).
        #[arg(long = "meta", value_parser = parse_kv)]
        meta: Vec<(String, String)>,
        /// Seconds to wait for the publishers.
        #[arg(long, default_value_t = 60.0)]
        ready_timeout: f64,
        /// Print one `@sph-lcs {"msg":"recorded",…}` line per message on stdout.
        #[arg(long)]
        progress_lines: bool,
        /// zstd level (1 keeps up with the disk here; 3 does not).
        #[arg(long, default_value_t = 1)]
        zstd_level: u32,
        /// zstd threads.
        #[arg(long, default_value_t = 2)]
        zstd_threads: u32,
    },
    /// Rebuild a killed or damaged recording into a new, indexed file beside
    /// it (the input is only read); reports everything dropped.
    Recover {
        /// The damaged file.
        file: PathBuf,
        /// Output (default: FILE with `.mcap` replaced by `.recovered.mcap`).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Replace the output if it exists (never the input).
        #[arg(long)]
        overwrite: bool,
    },
}

fn parse_kv(s: &str) -> Result<(String, String), String> {
    s.split_once('=')
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .ok_or_else(|| format!("expected key=value, got {s:?}"))
}

/// Exit code when a publisher died without ending its stream.
pub const EXIT_PUBLISHER_LOST: u8 = 3;
/// Exit code of `recover` when it had to drop damaged data (the recovered
/// file is written; the report says what is missing).
pub const EXIT_DATA_DROPPED: u8 = 4;
/// Exit code after SIGINT/SIGTERM (the file is still finished).
pub const EXIT_INTERRUPTED: u8 = 130;

/// Run the command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Record {
            ipc_prefix,
            output,
            ftle,
            ridges,
            ftle_threshold,
            bodies,
            probes,
            counts,
            scene,
            meta,
            ready_timeout,
            progress_lines,
            zstd_level,
            zstd_threads,
        } => {
            if let Some(t) = ftle_threshold {
                if !t.is_finite() {
                    anyhow::bail!("--ftle-threshold must be a finite number, got {t}");
                }
            }
            let probes = match (probes, &scene) {
                (true, Some(path)) => Some(sph_scene::Scene::load(path)?.probe_layouts()),
                _ => None,
            };
            let opts = RecordOptions {
                probes,
                prefix: ipc_prefix,
                output,
                ftle,
                ridges,
                ftle_threshold,
                bodies,
                counts,
                scene,
                metadata: meta.into_iter().collect::<BTreeMap<_, _>>(),
                ready_timeout: Duration::from_secs_f64(ready_timeout.max(0.0)),
                progress_lines,
                writer: WriterOptions {
                    zstd_level,
                    zstd_threads,
                    ..WriterOptions::default()
                },
            };
            let s = record(&opts)?;
            eprintln!(
                "recorder: {} particle frames (solver sent {}), {} FTLE- , {} FTLE+ frames, {} body outputs, {:.1} MB in {:.2} s -> {} ({:?})",
                s.frames,
                s.frames_sent.map(|n| n.to_string()).unwrap_or_else(|| "?".into()),
                s.ftle_backward,
                s.ftle_forward,
                s.body_outputs,
                s.bytes as f64 / 1e6,
                s.active_s,
                s.output.display(),
                s.end
            );
            let selection = s.selection.map(|(theta, st)| st.line(theta));
            if let Some(l) = &selection {
                eprintln!("recorder: {l}");
            }
            let done =
                sph_wire::messages::Message::RecorderDone(sph_wire::messages::RecorderDone {
                    selection,
                    frames: s.frames,
                    frames_sent: s.frames_sent,
                    ftle_backward: s.ftle_backward,
                    ftle_forward: s.ftle_forward,
                    bytes: s.bytes,
                    output: s.output.display().to_string(),
                    end: format!("{:?}", s.end),
                });
            eprintln!("{}", done.line());
            Ok(match s.end {
                EndReason::Complete => ExitCode::SUCCESS,
                EndReason::PublisherLost(stream) => {
                    eprintln!(
                        "recorder: publisher of {} vanished without ending its stream",
                        stream.service_name()
                    );
                    ExitCode::from(EXIT_PUBLISHER_LOST)
                }
                EndReason::Interrupted => ExitCode::from(EXIT_INTERRUPTED),
                EndReason::Aborted(stream) => {
                    eprintln!(
                        "recorder: publisher of {} aborted its stream",
                        stream.service_name()
                    );
                    ExitCode::from(EXIT_PUBLISHER_LOST)
                }
            })
        }
        Command::Recover {
            file,
            output,
            overwrite,
        } => {
            let out = output.unwrap_or_else(|| default_output(&file));
            let opts = RecoverOptions {
                overwrite,
                writer: WriterOptions::default(),
            };
            let report = recover(&file, &out, &opts)?;
            for line in report.lines() {
                eprintln!("recorder: {line}");
            }
            if report.damaged() {
                eprintln!(
                    "recorder: DAMAGED input: the data listed above was dropped; {} is untouched",
                    file.display()
                );
                return Ok(ExitCode::from(EXIT_DATA_DROPPED));
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
