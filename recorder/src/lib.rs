//! The sph-lcs MCAP recorder.
//!
//! Subscribes (losslessly, with the ready handshake) to the particle frames and,
//! optionally, both FTLE streams of one run and writes one MCAP file: chunked,
//! zstd level 1 with 2 threads, indexed, message log times = simulation time.
//! Payloads are `foxglove.PointCloud` protobuf messages whose `data` is the
//! received record slice as it is. See `recorder/README.md` for the channels.
//!
//! [`recover`] rebuilds a killed or damaged file into a new, indexed one beside
//! it, keeping every message it can verify or read and reporting the rest.
#![warn(missing_docs)]

pub mod cli;
pub mod foxglove;
pub mod recover;
pub mod select;
mod writer;

pub use recover::{
    default_output, recover, DropReason, Dropped, RecoverOptions, RecoverReport, RECOVERY_METADATA,
};
pub use select::{SelectionStats, Selector, SELECTION_KEY, THRESHOLD_KEY};
pub use writer::{header_json, McapSink, WriterOptions};

use sph_wire::{
    BodyRecord, CountsRecord, FrameHeader, FtleRecord, ParticleRecord, ProbeRecord, Received,
    Stream, StreamSubscriber, SubscriberRole, WireError, WireNode, WireRecord,
};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Topic of the particle frames.
pub const TOPIC_PARTICLES: &str = "/particles";
/// Topic of backward FTLE⁽⁻⁾.
pub const TOPIC_FTLE_BACKWARD: &str = "/ftle/backward";
/// Topic of forward FTLE⁽⁺⁾.
pub const TOPIC_FTLE_FORWARD: &str = "/ftle/forward";
/// Topic of the JSON frame headers (one per recorded message of any stream).
pub const TOPIC_HEADERS: &str = "/frame_headers";

/// Errors of the recorder.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecorderError {
    /// Transport failure.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// MCAP writing or reading failed.
    #[error("mcap {path}: {source}")]
    Mcap {
        /// File concerned.
        path: PathBuf,
        /// The mcap error.
        source: mcap::McapError,
    },
    /// `recover` was given something that is not an MCAP file.
    #[error("{path} is not an MCAP recording: {detail}")]
    NotMcap {
        /// File concerned.
        path: PathBuf,
        /// What was found instead.
        detail: String,
    },
    /// `recover` refuses to replace an existing file.
    #[error("{path} already exists: not overwritten (pass --overwrite to replace it, or -o another path)")]
    OutputExists {
        /// File concerned.
        path: PathBuf,
    },
    /// `recover` refuses to write over its own input.
    #[error("{path}: the output would replace the input; recovery never writes in place")]
    OutputIsInput {
        /// File concerned.
        path: PathBuf,
    },
    /// File I/O failed.
    #[error("{path}: {source}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// How a recording ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EndReason {
    /// Every stream sent its end marker.
    Complete,
    /// A publisher vanished without an end marker (killed).
    PublisherLost(Stream),
    /// SIGINT/SIGTERM.
    Interrupted,
    /// A publisher ended its stream after an error ([`sph_wire::HEADER_ABORTED`]).
    Aborted(Stream),
}

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Run prefix (iceoryx2 `global.prefix`).
    pub prefix: String,
    /// MCAP file to write.
    pub output: PathBuf,
    /// Also record both FTLE streams.
    pub ftle: bool,
    /// With `ftle`: also the LCS ridges of each FTLE frame
    /// ([`ftle::ridges`], quantile 0.9) on `<FTLE topic>/ridges`: in 2D a
    /// `foxglove.SceneUpdate` of line strips, in 3D the ridge surface's
    /// points with normals as a `foxglove.PointCloud` ([`ridge_surface`]).
    pub ridges: bool,
    /// With `ftle`: record only the particles whose λT⁽⁻⁾ exceeds this
    /// threshold, plus the free surface ([`select`]); `None` records all.
    pub ftle_threshold: Option<f64>,
    /// Also record the solver's body states ([`sph_wire::BODIES_TOPIC`] and
    /// [`sph_wire::BODY_POSES_TOPIC`]; with `scene`, the body shapes on
    /// [`sph_wire::BODY_SCENE_TOPIC`]).
    pub bodies: bool,
    /// Also record the solver's probe samples on `/probes/<name>`, named by
    /// these layouts (`sph_scene::Scene::probe_layouts` of the scene that
    /// runs; `None`: not recorded).
    pub probes: Option<Vec<writer::ProbeLayout>>,
    /// Also record the solver's particle counts (one message at the end of a
    /// run whose particle set changes) as the metadata record
    /// [`sph_wire::COUNTS_METADATA`].
    pub counts: bool,
    /// Scene file to embed as an attachment.
    pub scene: Option<PathBuf>,
    /// Extra run metadata (`key=value`, e.g. versions, parameters, command line).
    pub metadata: BTreeMap<String, String>,
    /// How long to wait for the publishers to appear.
    pub ready_timeout: Duration,
    /// Print one [`sph_wire::messages::Recorded`] line per recorded message on
    /// stdout (for `launch`'s progress bar).
    pub progress_lines: bool,
    /// MCAP writer settings.
    pub writer: WriterOptions,
}

/// Counts of a finished recording.
#[derive(Debug, Clone)]
pub struct RecordSummary {
    /// File written.
    pub output: PathBuf,
    /// Particle frames recorded.
    pub frames: u64,
    /// Frames the solver reported sending in its end marker (None if it died).
    pub frames_sent: Option<u64>,
    /// FTLE⁽⁻⁾ frames recorded.
    pub ftle_backward: u64,
    /// FTLE⁽⁺⁾ frames recorded.
    pub ftle_forward: u64,
    /// Body-state outputs recorded.
    pub body_outputs: u64,
    /// Probe instants recorded (messages of the probes stream).
    pub probe_samples: u64,
    /// Payload bytes written (uncompressed).
    pub bytes: u64,
    /// Wall time from the first to the last message (s).
    pub active_s: f64,
    /// How it ended.
    pub end: EndReason,
    /// With a λT threshold: the threshold and what it kept.
    pub selection: Option<(f64, SelectionStats)>,
}

type WriteFn<R> = fn(&mut McapSink, &'static str, &FrameHeader, &[R]) -> Result<(), RecorderError>;
type SelectFn<R> =
    fn(&mut Selector, &mut McapSink, &'static str, &FrameHeader, &[R]) -> Result<(), RecorderError>;

fn write_cloud_frame<R: WireRecord>(
    sink: &mut McapSink,
    topic: &'static str,
    h: &FrameHeader,
    records: &[R],
) -> Result<(), RecorderError> {
    sink.write_frame::<R>(topic, h, R::as_bytes(records))
}

fn write_ftle_and_ridges(
    sink: &mut McapSink,
    topic: &'static str,
    h: &FrameHeader,
    records: &[FtleRecord],
) -> Result<(), RecorderError> {
    sink.write_frame::<FtleRecord>(topic, h, FtleRecord::as_bytes(records))?;
    write_ridges(sink, topic, h, records)
}

fn write_ridges(
    sink: &mut McapSink,
    topic: &'static str,
    h: &FrameHeader,
    records: &[FtleRecord],
) -> Result<(), RecorderError> {
    if let Some(points) = ridge_surface(h, records) {
        let bytes = sph_wire::RidgeSurfaceRecord::as_bytes(&points);
        return sink.write_cloud::<sph_wire::RidgeSurfaceRecord>(
            &format!("{topic}/ridges"),
            h,
            bytes,
        );
    }
    let Some(lines) = ridge_lines(h, records) else {
        return Ok(());
    };
    sink.write_ridges(&format!("{topic}/ridges"), ridge_entity(topic), h, &lines)
}

/// The LCS ridge surface of one 3D FTLE frame as points with normals
/// ([`ftle::ridges::extract_surface`] with its defaults, each particle's
/// volume Δx³: FTLE records carry none), `None` for a 2D frame or one
/// without a valid h. The recorder writes them as a `foxglove.PointCloud`
/// (fields x, y, z, nx, ny, nz, ftle) on `<FTLE topic>/ridges`.
pub fn ridge_surface(
    h: &FrameHeader,
    records: &[FtleRecord],
) -> Option<Vec<sph_wire::RidgeSurfaceRecord>> {
    if h.dim != 3 || !(h.h.is_finite() && h.h > 0.0) {
        return None;
    }
    let dx = if h.dx > 0.0 { h.dx } else { 0.5 * h.h };
    let pos: Vec<glam::DVec3> = records
        .iter()
        .map(|r| glam::DVec3::from_array(r.pos))
        .collect();
    let vals: Vec<f64> = records.iter().map(|r| r.ftle).collect();
    let vol = vec![dx * dx * dx; records.len()];
    let params = ftle::ridges::RidgeParams::new(h.h);
    Some(
        ftle::ridges::extract_surface(&pos, &vals, &vol, &params)
            .unwrap_or_default()
            .iter()
            .map(|q| sph_wire::RidgeSurfaceRecord {
                pos: q.p.to_array(),
                normal: q.normal.to_array(),
                ftle: q.value,
            })
            .collect(),
    )
}

/// The LCS ridges (x, y polylines) of one 2D FTLE frame ([`ftle::ridges`]
/// with its defaults: quantile 0.9), `None` for a 3D frame or one without a
/// valid h; a field with no ridge gives no lines. The recorder and the
/// Foxglove bridge both draw these.
pub fn ridge_lines(h: &FrameHeader, records: &[FtleRecord]) -> Option<Vec<Vec<[f64; 2]>>> {
    if h.dim != 2 || !(h.h.is_finite() && h.h > 0.0) {
        return None;
    }
    let dx = if h.dx > 0.0 { h.dx } else { 0.5 * h.h };
    let pos: Vec<[f64; 3]> = records.iter().map(|r| r.pos).collect();
    let vals: Vec<f64> = records.iter().map(|r| r.ftle).collect();
    let params = ftle::ridges::RidgeParams::new(h.h);
    Some(
        ftle::ridges::extract_xy(&pos, &vals, &[], dx, &params)
            .unwrap_or_default()
            .iter()
            .map(|l| l.points.iter().map(|q| [q.x, q.y]).collect())
            .collect(),
    )
}

/// The SceneUpdate entity id of an FTLE topic's ridges: FTLE⁽⁻⁾ ridges are
/// attracting LCS, FTLE⁽⁺⁾ ridges repelling.
pub fn ridge_entity(topic: &str) -> &'static str {
    if topic == TOPIC_FTLE_FORWARD {
        "repelling"
    } else {
        "attracting"
    }
}

fn write_probe_samples(
    sink: &mut McapSink,
    _topic: &'static str,
    h: &FrameHeader,
    records: &[ProbeRecord],
) -> Result<(), RecorderError> {
    sink.write_probes(h, records)
}

fn write_counts(
    sink: &mut McapSink,
    _topic: &'static str,
    _h: &FrameHeader,
    records: &[CountsRecord],
) -> Result<(), RecorderError> {
    for r in records {
        sink.write_metadata(sph_wire::COUNTS_METADATA, r.metadata())?;
    }
    Ok(())
}

fn write_body_states(
    sink: &mut McapSink,
    _topic: &'static str,
    h: &FrameHeader,
    records: &[BodyRecord],
) -> Result<(), RecorderError> {
    sink.write_bodies(h, records)
}

struct Tracked<R: WireRecord> {
    sub: StreamSubscriber<R>,
    topic: &'static str,
    done: bool,
    count: u64,
    write: WriteFn<R>,
    select: Option<SelectFn<R>>,
}

impl<R: WireRecord> Tracked<R> {
    fn new(sub: StreamSubscriber<R>, topic: &'static str) -> Self {
        Self {
            sub,
            topic,
            done: false,
            count: 0,
            write: write_cloud_frame::<R>,
            select: None,
        }
    }
}

impl<R: WireRecord> Tracked<R> {
    /// Record at most one message; returns true when something happened.
    fn step(
        &mut self,
        sink: &mut McapSink,
        progress: bool,
        first: &mut Option<Instant>,
        lost: &mut Option<EndReason>,
        frames_sent: &mut Option<u64>,
        selector: Option<&mut Selector>,
    ) -> Result<bool, RecorderError> {
        if self.done {
            return Ok(false);
        }
        match self.sub.poll()? {
            Received::Frame(sample) => {
                let h = *sample.user_header();
                first.get_or_insert_with(Instant::now);
                match (self.select, selector) {
                    (Some(f), Some(s)) => f(s, sink, self.topic, &h, sample.payload())?,
                    _ => (self.write)(sink, self.topic, &h, sample.payload())?,
                }
                drop(sample);
                self.count += 1;
                if progress {
                    let m = sph_wire::messages::Message::Recorded(sph_wire::messages::Recorded {
                        topic: self.topic.to_string(),
                        index: h.index,
                        time: h.time,
                        step: h.step,
                    });
                    println!("{}", m.line());
                    let _ = std::io::stdout().flush();
                }
                Ok(true)
            }
            Received::End {
                frames_sent: n,
                header,
            } => {
                if self.sub.stream() == Stream::Frames {
                    *frames_sent = Some(n);
                }
                if header.flags & sph_wire::HEADER_ABORTED != 0 {
                    lost.get_or_insert(EndReason::Aborted(self.sub.stream()));
                }
                self.done = true;
                Ok(true)
            }
            Received::PublisherLost => {
                lost.get_or_insert(EndReason::PublisherLost(self.sub.stream()));
                self.done = true;
                Ok(true)
            }
            Received::Idle => Ok(false),
        }
    }
}

/// Record one run until every stream ended (or a publisher died, or a stop
/// signal); the file is finished (summary and indexes written) in every case.
pub fn record(opts: &RecordOptions) -> Result<RecordSummary, RecorderError> {
    let node = WireNode::create(&opts.prefix, "recorder")?;
    let mut frames = Tracked::<ParticleRecord>::new(
        StreamSubscriber::create(&node, Stream::Frames, SubscriberRole::Recorder)?,
        TOPIC_PARTICLES,
    );
    let mut bodies = match opts.bodies {
        true => Some(Tracked::<BodyRecord> {
            write: write_body_states,
            ..Tracked::new(
                StreamSubscriber::create(&node, Stream::Bodies, SubscriberRole::Recorder)?,
                sph_wire::BODIES_TOPIC,
            )
        }),
        false => None,
    };
    let mut probes = match &opts.probes {
        Some(_) => Some(Tracked::<ProbeRecord> {
            write: write_probe_samples,
            ..Tracked::new(
                StreamSubscriber::create(&node, Stream::Probes, SubscriberRole::Recorder)?,
                "/probes",
            )
        }),
        None => None,
    };
    let mut counts = match opts.counts {
        true => Some(Tracked::<CountsRecord> {
            write: write_counts,
            ..Tracked::new(
                StreamSubscriber::create(&node, Stream::Counts, SubscriberRole::Recorder)?,
                "/counts",
            )
        }),
        false => None,
    };
    let mut ftle: Vec<Tracked<FtleRecord>> = Vec::new();
    if opts.ftle {
        for (stream, topic) in [
            (Stream::FtleBackward, TOPIC_FTLE_BACKWARD),
            (Stream::FtleForward, TOPIC_FTLE_FORWARD),
        ] {
            let mut t = Tracked::new(
                StreamSubscriber::create(&node, stream, SubscriberRole::Recorder)?,
                topic,
            );
            if opts.ridges {
                t.write = write_ftle_and_ridges;
            }
            if opts.ftle_threshold.is_some() {
                // The ridges come from the whole FTLE frame, before the selection.
                let f: SelectFn<FtleRecord> = match (stream == Stream::FtleBackward, opts.ridges) {
                    (true, false) => |s, k, t, h, r| s.backward(k, t, h, r),
                    (true, true) => |s, k, t, h, r| {
                        s.backward(k, t, h, r)?;
                        write_ridges(k, t, h, r)
                    },
                    (false, false) => |s, k, t, h, r| s.forward(k, t, h, r),
                    (false, true) => |s, k, t, h, r| {
                        s.forward(k, t, h, r)?;
                        write_ridges(k, t, h, r)
                    },
                };
                t.select = Some(f);
            }
            ftle.push(t);
        }
    }
    let mut selector = match opts.ftle_threshold {
        Some(theta) if opts.ftle => {
            frames.select = Some(|s, k, t, h, r| s.particles(k, t, h, r));
            Some(Selector::new(theta))
        }
        _ => None,
    };
    let mut sink = McapSink::create(&opts.output, &opts.writer)?;
    if let Some(l) = &opts.probes {
        sink.set_probe_layouts(l.clone());
    }
    let mut meta = opts.metadata.clone();
    meta.insert("prefix".into(), opts.prefix.clone());
    if let Some(s) = &selector {
        meta.insert(SELECTION_KEY.into(), select::selection_text(s.theta()));
        meta.insert(THRESHOLD_KEY.into(), s.theta().to_string());
    }
    meta.insert("recorder_version".into(), env!("CARGO_PKG_VERSION").into());
    meta.insert("iceoryx2".into(), "0.10".into());
    meta.insert("mcap_crate".into(), "0.26".into());
    meta.insert(
        "recorder_command_line".into(),
        std::env::args().collect::<Vec<_>>().join(" "),
    );
    sink.write_metadata("run", meta)?;
    if let Some(scene) = &opts.scene {
        let text = std::fs::read(scene).map_err(|source| RecorderError::Io {
            path: scene.clone(),
            source,
        })?;
        let name = scene
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene.toml".into());
        sink.attach(&name, "application/toml", &text)?;
        if opts.bodies {
            sink.set_body_shapes(sph_scene::body_shapes_of_scene(&String::from_utf8_lossy(
                &text,
            )));
        }
    }

    let result = run_loop(
        &node,
        &mut frames,
        &mut ftle,
        [
            bodies.as_mut().map(Series::Bodies),
            probes.as_mut().map(Series::Probes),
            counts.as_mut().map(Series::Counts),
        ],
        &mut sink,
        opts,
        selector.as_mut(),
    );
    if let Some(s) = selector.as_mut() {
        if let Err(e) = s.finish(&mut sink) {
            let _ = sink.finish();
            return Err(e);
        }
    }
    let (end, first, frames_sent) = match result {
        Ok(v) => v,
        Err(RecorderError::Wire(WireError::Interrupted)) => (EndReason::Interrupted, None, None),
        Err(e) => {
            let _ = sink.finish();
            return Err(e);
        }
    };
    let mut end_meta = BTreeMap::new();
    end_meta.insert("frames".into(), frames.count.to_string());
    end_meta.insert(
        "frames_sent".into(),
        frames_sent
            .map(|n| n.to_string())
            .unwrap_or_else(|| "unknown".into()),
    );
    let fb = ftle.first().map(|t| t.count).unwrap_or(0);
    let ff = ftle.get(1).map(|t| t.count).unwrap_or(0);
    end_meta.insert("ftle_backward".into(), fb.to_string());
    end_meta.insert("ftle_forward".into(), ff.to_string());
    let body_outputs = bodies.as_ref().map(|t| t.count).unwrap_or(0);
    if bodies.is_some() {
        end_meta.insert("body_outputs".into(), body_outputs.to_string());
    }
    let probe_samples = probes.as_ref().map(|t| t.count).unwrap_or(0);
    if probes.is_some() {
        end_meta.insert("probe_samples".into(), probe_samples.to_string());
    }
    if let Some(s) = &selector {
        let st = s.stats;
        for (k, v) in [
            ("selected_particles_in", st.particles_in),
            ("selected_particles_kept", st.particles_kept),
            ("selected_surface_only", st.surface_only),
            ("selected_ftle_backward_in", st.backward_in),
            ("selected_ftle_backward_kept", st.backward_kept),
            ("selected_ftle_forward_in", st.forward_in),
            ("selected_ftle_forward_kept", st.forward_kept),
            ("selected_frames_whole", st.frames_whole),
        ] {
            end_meta.insert(k.into(), v.to_string());
        }
    }
    end_meta.insert("end".into(), format!("{end:?}"));
    sink.write_metadata("run_end", end_meta)?;
    let bytes = sink.finish()?;
    Ok(RecordSummary {
        output: opts.output.clone(),
        frames: frames.count,
        frames_sent,
        ftle_backward: fb,
        ftle_forward: ff,
        body_outputs,
        probe_samples,
        bytes,
        active_s: first.map(|t| t.elapsed().as_secs_f64()).unwrap_or(0.0),
        end,
        selection: selector.map(|s| (s.theta(), s.stats)),
    })
}

type LoopEnd = (EndReason, Option<Instant>, Option<u64>);

/// A small time-series stream the loop records beside the frames.
enum Series<'a> {
    Bodies(&'a mut Tracked<BodyRecord>),
    Probes(&'a mut Tracked<ProbeRecord>),
    Counts(&'a mut Tracked<CountsRecord>),
}

impl Series<'_> {
    fn ready(&self) -> bool {
        match self {
            Series::Bodies(t) => t.sub.is_ready(),
            Series::Probes(t) => t.sub.is_ready(),
            Series::Counts(t) => t.sub.is_ready(),
        }
    }
    fn done(&self) -> bool {
        match self {
            Series::Bodies(t) => t.done,
            Series::Probes(t) => t.done,
            Series::Counts(t) => t.done,
        }
    }
    fn step(
        &mut self,
        sink: &mut McapSink,
        first: &mut Option<Instant>,
        lost: &mut Option<EndReason>,
        frames_sent: &mut Option<u64>,
    ) -> Result<bool, RecorderError> {
        match self {
            Series::Bodies(t) => t.step(sink, false, first, lost, frames_sent, None),
            Series::Probes(t) => t.step(sink, false, first, lost, frames_sent, None),
            Series::Counts(t) => t.step(sink, false, first, lost, frames_sent, None),
        }
    }
}

fn run_loop(
    node: &WireNode,
    frames: &mut Tracked<ParticleRecord>,
    ftle: &mut [Tracked<FtleRecord>],
    mut series: [Option<Series<'_>>; 3],
    sink: &mut McapSink,
    opts: &RecordOptions,
    mut selector: Option<&mut Selector>,
) -> Result<LoopEnd, RecorderError> {
    let start = Instant::now();
    let mut first = None;
    let mut lost = None;
    let mut frames_sent = None;
    loop {
        if sph_wire::stop_requested() {
            return Ok((EndReason::Interrupted, first, frames_sent));
        }
        let ready = frames.sub.is_ready()
            && ftle.iter().all(|t| t.sub.is_ready())
            && series.iter().flatten().all(|t| t.ready());
        if !ready && start.elapsed() > opts.ready_timeout {
            return Err(WireError::PublisherTimeout(Stream::Frames.service_name()).into());
        }
        let mut busy = frames.step(
            sink,
            opts.progress_lines,
            &mut first,
            &mut lost,
            &mut frames_sent,
            selector.as_deref_mut(),
        )?;
        for t in ftle.iter_mut() {
            busy |= t.step(
                sink,
                opts.progress_lines,
                &mut first,
                &mut lost,
                &mut frames_sent,
                selector.as_deref_mut(),
            )?;
        }
        for t in series.iter_mut().flatten() {
            busy |= t.step(sink, &mut first, &mut lost, &mut frames_sent)?;
        }
        if frames.done && ftle.iter().all(|t| t.done) && series.iter().flatten().all(|t| t.done()) {
            let end = lost.unwrap_or(EndReason::Complete);
            return Ok((end, first, frames_sent));
        }
        if !busy {
            node.wait_for_data(Duration::from_millis(50));
        }
    }
}
