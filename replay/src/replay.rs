//! `replay ftle`: recorded particle frames through the daemon's bookkeeping.

use crate::read::{Event, RecordingReader};
use crate::run_meta::RunMeta;
use crate::ReplayError;
use ftle::{FtleVector, KernelConfiguration};
use ftle_daemon::composed::BackwardMethod;
use ftle_daemon::daemon::{BookkeepingOptions, DaemonError, FtleBookkeeper, FtleMessage};
use glam::{DVec2, DVec3};
use recorder::{McapSink, WriterOptions, TOPIC_FTLE_BACKWARD, TOPIC_FTLE_FORWARD, TOPIC_PARTICLES};
use sph_wire::{kind, FrameHeader, FtleRecord, ParticleRecord, WireRecord};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The backward window of a replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindowSpec {
    /// What the live run used (metadata `backward_window_frames`).
    Live,
    /// The solver's reference positions, t0 = first frame.
    RefPos,
    /// A sliding window of this many frames.
    Frames(usize),
}

impl std::str::FromStr for WindowSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "live" => Ok(WindowSpec::Live),
            "ref" | "ref-pos" | "solver-ref-pos" => Ok(WindowSpec::RefPos),
            n => match n.parse::<usize>() {
                Ok(w) if w >= 1 => Ok(WindowSpec::Frames(w)),
                _ => Err(format!(
                    "expected a window in frames (>= 1), `ref` or `live`, got {s:?}"
                )),
            },
        }
    }
}

/// Parameters of a replay. `None`/[`WindowSpec::Live`] take the live run's value.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Backward window.
    pub backward_window: WindowSpec,
    /// Forward lag in frames (≥ 1); `None` = the live lag.
    pub forward_lag: Option<usize>,
    /// Forward horizon in seconds (a whole number of the attached scene's
    /// output intervals); used when `forward_lag` is `None`.
    pub forward_horizon: Option<f64>,
    /// Kernel configuration of FTLE⁽⁻⁾ (eq. 18 `Present` live, eq. 16 `Reference`).
    pub kernel: KernelConfiguration,
    /// Operator smoothing length as a multiple of the recorded h.
    pub h_factor: f64,
    /// FTLE⁽⁻⁾ by the direct evaluation or by composition; `None` = the live run's.
    pub method: Option<BackwardMethod>,
    /// Periodic axes; `None` = from the attached scene.
    pub periodicity: Option<sph_core::Periodicity>,
    /// Copy `/particles` (and their headers) into the output, so it is a
    /// complete recording; false writes only the FTLE channels.
    pub copy_particles: bool,
    /// Rayon threads for the operator (0 = all cores).
    pub threads: usize,
    /// MCAP writer settings.
    pub writer: WriterOptions,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            backward_window: WindowSpec::Live,
            forward_lag: None,
            forward_horizon: None,
            kernel: KernelConfiguration::Present,
            h_factor: 1.0,
            method: None,
            periodicity: None,
            copy_particles: true,
            threads: 0,
            writer: WriterOptions::default(),
        }
    }
}

/// Counts and figures of a replay.
#[derive(Debug, Clone)]
pub struct ReplaySummary {
    /// Output file (None when the output was discarded, as in the bench).
    pub output: Option<PathBuf>,
    /// Particle frames replayed.
    pub frames: u64,
    /// Particles summed over the frames.
    pub particles: u64,
    /// FTLE⁽⁻⁾ frames written.
    pub backward: u64,
    /// FTLE⁽⁺⁾ frames written.
    pub forward: u64,
    /// Unmatched values.
    pub unmatched: u64,
    /// The parameters used.
    pub params: BookkeepingOptions,
    /// Peak bytes held in the frame ring.
    pub ring_peak_bytes: usize,
    /// Frames skipped because their header line was missing (torn file).
    pub inexact_skipped: u64,
    /// `Some(byte)` when the input ended without its footer.
    pub truncated_at: Option<u64>,
    /// Wall time (s), total.
    pub wall_s: f64,
    /// Wall time in the bookkeeping (evaluation), s.
    pub eval_s: f64,
}

enum Book {
    D2(FtleBookkeeper<DVec2>),
    D3(FtleBookkeeper<DVec3>),
}

/// Where the FTLE messages go.
pub(crate) trait FtleSink {
    fn particles(&mut self, h: &FrameHeader, r: &[ParticleRecord]) -> Result<(), ReplayError>;
    fn ftle(&mut self, topic: &str, h: &FrameHeader, r: &[FtleRecord]) -> Result<(), ReplayError>;
}

struct Mcap {
    sink: McapSink,
    copy_particles: bool,
}

impl FtleSink for Mcap {
    fn particles(&mut self, h: &FrameHeader, r: &[ParticleRecord]) -> Result<(), ReplayError> {
        if self.copy_particles {
            self.sink.write_frame::<ParticleRecord>(
                TOPIC_PARTICLES,
                h,
                ParticleRecord::as_bytes(r),
            )?;
        }
        Ok(())
    }
    fn ftle(&mut self, topic: &str, h: &FrameHeader, r: &[FtleRecord]) -> Result<(), ReplayError> {
        self.sink
            .write_frame::<FtleRecord>(topic, h, FtleRecord::as_bytes(r))?;
        Ok(())
    }
}

/// Discards everything (throughput measurements).
pub(crate) struct NullSink;

impl FtleSink for NullSink {
    fn particles(&mut self, _: &FrameHeader, _: &[ParticleRecord]) -> Result<(), ReplayError> {
        Ok(())
    }
    fn ftle(&mut self, _: &str, _: &FrameHeader, r: &[FtleRecord]) -> Result<(), ReplayError> {
        std::hint::black_box(r);
        Ok(())
    }
}

fn emit_into<V: FtleVector>(
    sink: &mut dyn FtleSink,
    buf: &mut Vec<FtleRecord>,
    m: FtleMessage<'_, V>,
) -> Result<(), ReplayError> {
    buf.clear();
    buf.extend((0..m.len()).map(|i| m.record(i)));
    let topic = if m.kind == kind::FTLE_BACKWARD {
        TOPIC_FTLE_BACKWARD
    } else {
        TOPIC_FTLE_FORWARD
    };
    sink.ftle(topic, &m.header(), buf)
}

/// The bookkeeping parameters for `opts` on a recording that says `meta`;
/// a horizon in seconds is turned into frames of the attached scene's output
/// interval (an error when the recording has no scene or the horizon is not
/// a whole number of intervals).
pub fn resolve_params(
    opts: &ReplayOptions,
    meta: &RunMeta,
) -> Result<BookkeepingOptions, ReplayError> {
    let horizon_lag = match (opts.forward_lag, opts.forward_horizon) {
        (None, Some(s)) => {
            let iv = meta.output_interval().ok_or_else(|| {
                ReplayError::Argument(
                    "--forward-horizon: the recording has no readable scene attached, so its output interval is unknown; give --forward-lag in frames".into(),
                )
            })?;
            Some(
                sph_scene::ftle::frames_of(s, iv)
                    .map_err(|m| ReplayError::Argument(format!("--forward-horizon: {m}")))?,
            )
        }
        (lag, _) => lag,
    };
    Ok(BookkeepingOptions {
        backward_window: match opts.backward_window {
            WindowSpec::Live => meta.backward_window(),
            WindowSpec::RefPos => None,
            WindowSpec::Frames(w) => Some(w),
        },
        forward_lag: horizon_lag.unwrap_or_else(|| meta.forward_lag()).max(1),
        periodicity: opts.periodicity.unwrap_or_else(|| meta.periodicity()),
        kernel: opts.kernel,
        h_factor: opts.h_factor,
        backward_method: opts.method.unwrap_or_else(|| meta.backward_method()),
    })
}

fn pool(threads: usize) -> Result<rayon::ThreadPool, ReplayError> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if threads > 0 {
        b = b.num_threads(threads);
    }
    b.build()
        .map_err(|e| ReplayError::Argument(format!("rayon pool: {e}")))
}

/// Replay `input` into a new MCAP `output` (which must not be `input`).
pub fn replay_ftle(
    input: &Path,
    output: &Path,
    opts: &ReplayOptions,
) -> Result<ReplaySummary, ReplayError> {
    if let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize()) {
        if a == b {
            return Err(ReplayError::Argument(format!(
                "{}: the output must be a new file, never the recording itself",
                output.display()
            )));
        }
    }
    let mut reader = RecordingReader::open(input)?;
    // Metadata and the scene come before any message: read them first so the
    // output's `replay` record can name the parameters actually used.
    let (meta, first) = RunMeta::read_leading(&mut reader)?;
    meta.require_complete(
        input,
        "replay ftle (the FTLE fit over each particle's neighbours)",
    )?;
    let params = resolve_params(opts, &meta)?;
    let mut sink = McapSink::create(output, &opts.writer)?;
    let mut rmeta = BTreeMap::new();
    rmeta.insert("source".into(), input.display().to_string());
    rmeta.insert("replay_version".into(), env!("CARGO_PKG_VERSION").into());
    rmeta.insert(
        "replay_command_line".into(),
        std::env::args().collect::<Vec<_>>().join(" "),
    );
    rmeta.insert("forward_lag_frames".into(), params.forward_lag.to_string());
    rmeta.insert(
        "backward_window_frames".into(),
        params
            .backward_window
            .map(|w| w.to_string())
            .unwrap_or_else(|| "solver-ref-pos".into()),
    );
    rmeta.insert("kernel".into(), format!("{:?}", params.kernel));
    rmeta.insert(
        "ftle_backward_method".into(),
        params.backward_method.name().into(),
    );
    rmeta.insert("h_factor".into(), params.h_factor.to_string());
    rmeta.insert(
        "particles".into(),
        if opts.copy_particles {
            "copied"
        } else {
            "omitted"
        }
        .into(),
    );
    for (name, m) in &meta.metadata {
        let mut m = m.clone();
        if name == "run" {
            // The output describes the replayed FTLE.
            for k in [
                "forward_lag_frames",
                "backward_window_frames",
                "ftle_backward_method",
            ] {
                if let Some(v) = rmeta.get(k) {
                    m.insert(k.into(), v.clone());
                }
            }
        }
        let out_name = if name == "run_end" {
            "source_run_end"
        } else {
            name
        };
        sink.write_metadata(out_name, m)?;
    }
    sink.write_metadata("replay", rmeta)?;
    if let Some((name, text)) = &meta.scene {
        sink.attach(name, "application/toml", text.as_bytes())?;
    }
    let mut out = Mcap {
        sink,
        copy_particles: opts.copy_particles,
    };
    let s = pool(opts.threads)?.install(|| run(&mut reader, first, &params, &mut out))?;
    let mut end = BTreeMap::new();
    end.insert("frames".into(), s.frames.to_string());
    end.insert("ftle_backward".into(), s.backward.to_string());
    end.insert("ftle_forward".into(), s.forward.to_string());
    end.insert(
        "end".into(),
        match s.truncated_at {
            None => "Complete".into(),
            Some(b) => format!("SourceTruncated({b})"),
        },
    );
    out.sink.write_metadata("run_end", end)?;
    out.sink.finish()?;
    Ok(ReplaySummary {
        output: Some(output.to_path_buf()),
        ..s
    })
}

/// Replay with the output discarded (read + bookkeeping only).
pub(crate) fn replay_discard(
    input: &Path,
    opts: &ReplayOptions,
) -> Result<ReplaySummary, ReplayError> {
    let mut reader = RecordingReader::open(input)?;
    let (meta, first) = RunMeta::read_leading(&mut reader)?;
    meta.require_complete(input, "the FTLE replay bench")?;
    let params = resolve_params(opts, &meta)?;
    pool(opts.threads)?.install(|| run(&mut reader, first, &params, &mut NullSink))
}

fn run(
    reader: &mut RecordingReader,
    first: Option<Event>,
    params: &BookkeepingOptions,
    sink: &mut dyn FtleSink,
) -> Result<ReplaySummary, ReplayError> {
    let start = Instant::now();
    let path = reader.path().to_path_buf();
    let ftle_err = |source: DaemonError| ReplayError::Ftle {
        path: path.clone(),
        source,
    };
    let mut book: Option<Book> = None;
    let mut buf = Vec::new();
    let mut s = ReplaySummary {
        output: None,
        frames: 0,
        particles: 0,
        backward: 0,
        forward: 0,
        unmatched: 0,
        params: *params,
        ring_peak_bytes: 0,
        inexact_skipped: 0,
        truncated_at: None,
        wall_s: 0.0,
        eval_s: 0.0,
    };
    let mut next = first;
    loop {
        let ev = match next.take() {
            Some(e) => e,
            None => match reader.next_event()? {
                Some(e) => e,
                None => break,
            },
        };
        let Event::Particles(f) = ev else { continue };
        if !f.exact_header {
            s.inexact_skipped += 1;
            continue;
        }
        let h = f.header;
        if book.is_none() {
            book = Some(match h.dim {
                2 => Book::D2(FtleBookkeeper::new(params, h.h).map_err(ftle_err)?),
                3 => Book::D3(FtleBookkeeper::new(params, h.h).map_err(ftle_err)?),
                dim => {
                    return Err(ftle_err(DaemonError::Dimension {
                        index: h.index,
                        dim,
                    }))
                }
            });
        }
        sink.particles(&h, &f.records)?;
        let r = match book.as_mut() {
            Some(Book::D2(b)) if h.dim == 2 => {
                b.on_frame(h, &f.records, |m| emit_into(sink, &mut buf, m))
            }
            Some(Book::D3(b)) if h.dim == 3 => {
                b.on_frame(h, &f.records, |m| emit_into(sink, &mut buf, m))
            }
            _ => Err(ftle_err(DaemonError::Dimension {
                index: h.index,
                dim: h.dim,
            })),
        };
        r.map_err(|e| match e {
            ReplayError::Ftle { source, .. } => ftle_err(source),
            e => e,
        })?;
        s.frames += 1;
        s.particles += f.records.len() as u64;
    }
    if let Some(b) = &book {
        let c = match b {
            Book::D2(b) => b.counts().clone(),
            Book::D3(b) => b.counts().clone(),
        };
        s.backward = c.backward;
        s.forward = c.forward;
        s.unmatched = c.unmatched;
        s.ring_peak_bytes = c.peak_bytes;
        s.eval_s = c.eval_s;
    }
    s.truncated_at = reader.truncated_at();
    s.wall_s = start.elapsed().as_secs_f64();
    if s.frames == 0 {
        return Err(ReplayError::Content {
            path: reader.path().to_path_buf(),
            what: "no /particles frame to replay".into(),
        });
    }
    Ok(s)
}

/// Read every particle frame (decode only), for the bench: `(frames, particles, s)`.
pub(crate) fn read_only(input: &Path) -> Result<(u64, u64, f64), ReplayError> {
    let start = Instant::now();
    let mut reader = RecordingReader::open(input)?;
    let (mut n, mut p) = (0u64, 0u64);
    while let Some(ev) = reader.next_event()? {
        if let Event::Particles(f) = ev {
            n += 1;
            p += f.records.len() as u64;
            std::hint::black_box(&f.records);
        }
    }
    Ok((n, p, start.elapsed().as_secs_f64()))
}
