//! The `ftle-daemon` process: subscribe to the solver's frames, keep what FTLE
//! needs, evaluate FTLE⁽⁻⁾ live and FTLE⁽⁺⁾ lagged, publish both.
//!
//! - **FTLE⁽⁻⁾** for every frame as it arrives. Reference configuration: the
//!   solver's `ref_pos` X per particle at the time of the first frame (default),
//!   or with a sliding window of `W` frames the positions of the frame `W`
//!   earlier, matched by particle id (the first frame while fewer than `W` have
//!   arrived; the header's `horizon` says which window was used).
//! - **FTLE⁽⁺⁾** for frame `k` once frame `k + L` has arrived (`L` = forward lag
//!   in frames, so `T_f = t_{k+L} − t_k`), matched by id; with
//!   [`BackwardMethod::Composed`] both directions are products of
//!   frame-to-frame gradients ([`crate::composed`]).
//! - Particles without a partner at the other instant (left, newly created,
//!   or whose reference was reset, `flags::REF_RESET`, after the older of the
//!   two frames up to the newer: recycled through an open boundary, so a new
//!   material point) are left out of the evaluation and published with
//!   `ftle = NaN` and [`ftle_flags::UNMATCHED`]. In ref-pos mode a reset X
//!   (eq. 19) is the particle's reference and is used.
//!   Other per-particle trouble is [`ftle_flags::DEGENERATE`] with the library's
//!   `Validity` code in bits 8..16 of `flags`.
//! - Memory: a ring of `max(L, W) + 1` frames; the peak is reported.
//!
//! The per-frame bookkeeping is [`FtleBookkeeper`], which `replay ftle` drives
//! with frames read from an MCAP file instead of iceoryx2.

use crate::composed::{BackwardMethod, Composer};
use crate::daemon_store::{FrameRing, StoredFrame};
use ftle::{
    Configuration, FtleEvaluator, FtleInput, FtleOutput, FtleParams, FtleVector,
    KernelConfiguration, Validity,
};
use glam::{DVec2, DVec3};
use sph_core::frame::lineage;
use sph_wire::{
    ftle_flags, kind, FrameHeader, FtleRecord, ParticleRecord, Received, Stream, StreamPublisher,
    StreamSubscriber, SubscriberRole, WireError, WireNode,
};
use std::time::{Duration, Instant};

/// Errors of the daemon.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DaemonError {
    /// Transport failure (includes SIGINT/SIGTERM as [`WireError::Interrupted`]).
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The frames carry a dimension other than 2 or 3.
    #[error("frame {index}: dimension {dim} is not 2 or 3")]
    Dimension {
        /// Frame index.
        index: u64,
        /// Dimension in the header.
        dim: u32,
    },
    /// The FTLE operator rejected its input.
    #[error("frame {index}: FTLE evaluation failed: {message}")]
    Evaluate {
        /// Frame index.
        index: u64,
        /// The library's message.
        message: String,
    },
    /// A thread pool could not be built.
    #[error("rayon pool: {0}")]
    Pool(String),
}

/// Daemon settings.
#[derive(Debug, Clone)]
pub struct DaemonOptions {
    /// Run prefix.
    pub prefix: String,
    /// Subscribers each FTLE stream waits for before its first message (the recorder: 1).
    pub ftle_subscribers: usize,
    /// Backward window in frames; `None` uses the solver's reference positions.
    pub backward_window: Option<usize>,
    /// Forward lag L in frames (≥ 1).
    pub forward_lag: usize,
    /// Handshake timeout.
    pub ready_timeout: Duration,
    /// Worker threads for the FTLE operator (1 leaves the other core to the solver).
    pub threads: usize,
    /// Periodic axes of the scene's domain (offsets use the minimum image).
    pub periodicity: sph_core::Periodicity,
    /// FTLE⁽⁻⁾ and FTLE⁽⁺⁾ by the direct evaluation or by composition.
    pub backward_method: BackwardMethod,
}

/// How the daemon's input ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DaemonEnd {
    /// The solver ended its stream.
    Complete,
    /// The solver vanished without ending its stream.
    PublisherLost,
    /// The solver ended its stream after an error ([`sph_wire::HEADER_ABORTED`]).
    UpstreamAborted,
}

/// Counts of a daemon run.
#[derive(Debug, Clone)]
pub struct DaemonSummary {
    /// Frames received and published, unmatched values, ring size and time.
    pub counts: BookkeepingCounts,
    /// How the input ended.
    pub end: DaemonEnd,
}

/// Which partner configuration a direction uses.
enum Partner<'a, V> {
    /// The solver's `ref_pos` of the present frame at time `t0`.
    RefPos { t0: f64 },
    /// Another frame, matched by id.
    Frame(&'a StoredFrame<V>),
}

/// One evaluated direction for one frame, per particle of the present frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DirectionResult {
    /// λ (1/s); NaN when unmatched.
    pub lambda: Vec<f64>,
    /// [`ftle_flags`] per particle.
    pub flags: Vec<u32>,
    /// Window |T| (s).
    pub window: f64,
    /// Number of unmatched particles.
    pub unmatched: usize,
}

/// Evaluate one direction for `present` against `partner` (the core of the
/// daemon, public so tests can run the same matching offline).
fn evaluate_direction<V: FtleVector>(
    ev: &mut FtleEvaluator<V>,
    out: &mut FtleOutput,
    present: &StoredFrame<V>,
    partner: Partner<'_, V>,
    backward: bool,
) -> Result<DirectionResult, DaemonError> {
    let n = present.len();
    let mut sel: Vec<usize> = Vec::with_capacity(n);
    let mut x = Vec::with_capacity(n);
    let mut p = Vec::with_capacity(n);
    let mut vol = Vec::with_capacity(n);
    let per = &ev.params().periodicity;
    let partner_time = match &partner {
        Partner::RefPos { t0 } => *t0,
        Partner::Frame(f) => f.time(),
    };
    for i in 0..n {
        let other = match &partner {
            // A reset reference (eq. 19) is the particle's reference.
            Partner::RefPos { .. } => Some(present.ref_pos[i]),
            // Across a reset the namesake is another material point.
            Partner::Frame(f) => f
                .find(present.id[i])
                .filter(|&j| present.same_material_point(i, f, j))
                .map(|j| f.pos[j])
                .or_else(|| {
                    (!backward)
                        .then(|| daughters_centre(present, i, f, per))
                        .flatten()
                }),
        };
        if let Some(o) = other {
            sel.push(i);
            x.push(present.pos[i]);
            p.push(o);
            vol.push(present.volume[i]);
        }
    }
    let conf = Configuration::new(&p, partner_time);
    let input = FtleInput {
        volume: &vol,
        present: Configuration::new(&x, present.time()),
        reference: backward.then_some(conf),
        future: (!backward).then_some(conf),
    };
    let mut res = DirectionResult {
        lambda: vec![f64::NAN; n],
        flags: vec![ftle_flags::UNMATCHED; n],
        window: (present.time() - partner_time).abs(),
        unmatched: n - sel.len(),
    };
    if sel.is_empty() {
        return Ok(res);
    }
    ev.evaluate(&input, out)
        .map_err(|e| DaemonError::Evaluate {
            index: present.header.index,
            message: e.to_string(),
        })?;
    let field = if backward {
        &out.backward
    } else {
        &out.forward
    };
    for (k, &i) in sel.iter().enumerate() {
        let (Some(&l), Some(&v)) = (field.lambda.get(k), field.validity.get(k)) else {
            continue;
        };
        res.lambda[i] = l;
        res.flags[i] = if v == Validity::Valid {
            0
        } else {
            ftle_flags::DEGENERATE | (u32::from(v.code()) << 8)
        };
    }
    Ok(res)
}

/// The later position of particle `i` of `present` that split before the
/// `later` frame: the mass-weighted centre of its 2^D daughters there. The
/// daughters carry exactly 1/2^D of the mother's mass each (and SPH particles
/// keep their mass), so it is their mean, taken as offsets from the first
/// daughter (the minimum image on periodic axes). In a linear flow it is
/// exactly where the mother would be: the daughters sit on a square (cube)
/// centred on her. `None` unless every daughter is there and none was reset
/// after `present`.
fn daughters_centre<V: FtleVector>(
    present: &StoredFrame<V>,
    i: usize,
    later: &StoredFrame<V>,
    per: &sph_core::Periodicity,
) -> Option<V> {
    let n = 1u64 << present.header.dim.clamp(2, 3);
    let mut first: Option<V> = None;
    let mut sum = V::ZERO;
    for k in 0..n {
        let j = later.find(lineage::daughter_id(present.id[i], k)?)?;
        if later.reset_seq[j] > present.seq() {
            return None;
        }
        let a = *first.get_or_insert(later.pos[j]);
        sum += if per.is_none() {
            later.pos[j] - a
        } else {
            per.diff(later.pos[j], a)
        };
    }
    Some(first? + sum * (1.0 / n as f64))
}

/// FTLE⁽⁻⁾ of `present` with the solver's reference positions at time `t0`.
pub fn backward_from_ref_pos<V: FtleVector>(
    ev: &mut FtleEvaluator<V>,
    present: &StoredFrame<V>,
    t0: f64,
) -> Result<DirectionResult, DaemonError> {
    evaluate_direction(
        ev,
        &mut FtleOutput::default(),
        present,
        Partner::RefPos { t0 },
        true,
    )
}

/// FTLE of `present` against another frame matched by id: backward when
/// `partner` is earlier, forward when later.
pub fn against_frame<V: FtleVector>(
    ev: &mut FtleEvaluator<V>,
    present: &StoredFrame<V>,
    partner: &StoredFrame<V>,
) -> Result<DirectionResult, DaemonError> {
    let backward = partner.time() <= present.time();
    evaluate_direction(
        ev,
        &mut FtleOutput::default(),
        present,
        Partner::Frame(partner),
        backward,
    )
}

struct Publishers {
    backward: StreamPublisher<FtleRecord>,
    forward: StreamPublisher<FtleRecord>,
}

/// Settings of the per-frame FTLE bookkeeping ([`FtleBookkeeper`]), shared by
/// the live daemon and offline replay (`sph-replay`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BookkeepingOptions {
    /// Backward window in frames; `None` uses the solver's reference positions
    /// with `t0` = the time of the first frame seen.
    pub backward_window: Option<usize>,
    /// Forward lag L in frames: FTLE⁽⁺⁾ of frame k once frame k + L is in
    /// (the daemon uses ≥ 1; 0 computes no FTLE⁽⁺⁾, for backward-only studies).
    pub forward_lag: usize,
    /// Periodic axes of the scene's domain.
    pub periodicity: sph_core::Periodicity,
    /// Where FTLE⁽⁻⁾ evaluates the kernel: [`KernelConfiguration::Present`]
    /// (eq. 18, the live default) or [`KernelConfiguration::Reference`] (eq. 16).
    /// FTLE⁽⁺⁾ always uses the present frame: it is the initial configuration of
    /// the forward map, where eq. 16 and eq. 17 place the kernel alike.
    pub kernel: KernelConfiguration,
    /// Smoothing length of the operator as a multiple of the frames' `h`
    /// (1 live; the kernel support is 2·h_factor·h).
    pub h_factor: f64,
    /// FTLE⁽⁻⁾ and FTLE⁽⁺⁾ by the direct evaluation or by composition
    /// ([`crate::composed`]); composition always places the kernel at the
    /// present frame, so `kernel` applies to the direct evaluation only.
    pub backward_method: BackwardMethod,
}

impl BookkeepingOptions {
    /// The live daemon's defaults: solver reference positions, lag `forward_lag`,
    /// no periodic axis, eq. 18, the solver's h.
    pub fn new(forward_lag: usize) -> Self {
        Self {
            backward_window: None,
            forward_lag: forward_lag.max(1),
            periodicity: sph_core::Periodicity::NONE,
            kernel: KernelConfiguration::Present,
            h_factor: 1.0,
            backward_method: BackwardMethod::Direct,
        }
    }

    /// Frames the ring holds: `max(L, W) + 1`.
    pub fn ring_capacity(&self) -> usize {
        self.forward_lag.max(self.backward_window.unwrap_or(0)) + 1
    }
}

/// Running counts of an [`FtleBookkeeper`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BookkeepingCounts {
    /// Frames received.
    pub frames: u64,
    /// FTLE⁽⁻⁾ frames emitted.
    pub backward: u64,
    /// FTLE⁽⁺⁾ frames emitted.
    pub forward: u64,
    /// Particle values emitted as unmatched, over all frames and directions.
    pub unmatched: u64,
    /// Peak bytes held in the frame ring.
    pub peak_bytes: usize,
    /// Frames the ring holds at most.
    pub ring_capacity: usize,
    /// Wall time spent evaluating and emitting (s).
    pub eval_s: f64,
}

/// One FTLE message produced by [`FtleBookkeeper::on_frame`]: the evaluated
/// frame and its direction result.
#[derive(Debug, Clone, Copy)]
pub struct FtleMessage<'a, V> {
    /// The evaluated frame (for FTLE⁽⁺⁾ the older one, `L` frames back).
    pub frame: &'a StoredFrame<V>,
    /// The evaluated direction.
    pub result: &'a DirectionResult,
    /// [`kind::FTLE_BACKWARD`] or [`kind::FTLE_FORWARD`].
    pub kind: u32,
}

impl<V: FtleVector> FtleMessage<'_, V> {
    /// The header published with this message: the frame's, with the window
    /// as `horizon` and the kind.
    pub fn header(&self) -> FrameHeader {
        FrameHeader {
            horizon: self.result.window,
            kind: self.kind,
            ..self.frame.header
        }
    }

    /// Record `i` (index into the frame) as published.
    pub fn record(&self, i: usize) -> FtleRecord {
        FtleRecord {
            pos: self.frame.pos[i].to_xyz(),
            ftle: self.result.lambda[i],
            id: self.frame.id[i],
            flags: self.result.flags[i],
            reserved: 0,
        }
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.frame.len()
    }

    /// True when the frame has no particle.
    pub fn is_empty(&self) -> bool {
        self.frame.is_empty()
    }
}

fn publish(
    publisher: &mut StreamPublisher<FtleRecord>,
    m: &FtleMessage<'_, impl FtleVector>,
) -> Result<(), WireError> {
    publisher.send_with(m.header(), m.len(), |i| m.record(i))
}

/// The per-frame FTLE bookkeeping: the frame ring, the reference time, which
/// partner each direction uses, the evaluation and the unmatched/degenerate
/// flags. The live daemon and `replay ftle` both drive this one type, so a
/// replay with the live parameters gives the live values bit for bit.
#[derive(Debug)]
pub struct FtleBookkeeper<V: FtleVector> {
    opts: BookkeepingOptions,
    ring: FrameRing<V>,
    ev: FtleEvaluator<V>,
    /// Evaluator of FTLE⁽⁺⁾ when FTLE⁽⁻⁾ uses eq. 16 (kernel at X).
    ev_forward: Option<FtleEvaluator<V>>,
    out: FtleOutput,
    t0: Option<f64>,
    counts: BookkeepingCounts,
    /// id → seq of the frame of its latest reference reset.
    last_reset: std::collections::HashMap<u64, u64>,
    /// The products of frame-to-frame gradients, with
    /// [`BackwardMethod::Composed`].
    composer: Option<Composer<V>>,
}

impl<V: FtleVector> FtleBookkeeper<V> {
    /// Bookkeeping for frames of smoothing length `h` (the first frame's).
    pub fn new(opts: &BookkeepingOptions, h: f64) -> Result<Self, DaemonError> {
        let cap = opts.ring_capacity();
        let params = FtleParams::new(h * opts.h_factor).with_periodicity(opts.periodicity);
        let make = |p: FtleParams| {
            FtleEvaluator::new(p).map_err(|e| DaemonError::Evaluate {
                index: 0,
                message: e.to_string(),
            })
        };
        let ev = make(params.with_kernel_configuration(opts.kernel))?;
        let ev_forward = match opts.kernel {
            KernelConfiguration::Present => None,
            _ => Some(make(params)?),
        };
        let composer = match opts.backward_method {
            BackwardMethod::Direct => None,
            BackwardMethod::Composed => Some(
                Composer::new(params, opts.backward_window)?.with_forward_lag(opts.forward_lag),
            ),
        };
        Ok(Self {
            composer,
            opts: *opts,
            ring: FrameRing::new(cap),
            ev,
            ev_forward,
            out: FtleOutput::default(),
            t0: None,
            last_reset: std::collections::HashMap::new(),
            counts: BookkeepingCounts {
                ring_capacity: cap,
                ..BookkeepingCounts::default()
            },
        })
    }

    /// The counts so far.
    pub fn counts(&self) -> &BookkeepingCounts {
        &self.counts
    }

    /// Take in the next frame: FTLE⁽⁻⁾ of it, then FTLE⁽⁺⁾ of the frame `L`
    /// back if the ring holds it; each is handed to `emit` in that order.
    pub fn on_frame<E: From<DaemonError>>(
        &mut self,
        header: FrameHeader,
        records: &[ParticleRecord],
        mut emit: impl FnMut(FtleMessage<'_, V>) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut frame = StoredFrame::from_records(header, records);
        frame.note_resets(&mut self.last_reset);
        self.ring.push(frame);
        self.counts.frames += 1;
        let t0 = *self.t0.get_or_insert(header.time);
        let start = Instant::now();
        let Some(present) = self.ring.back(0) else {
            return Ok(());
        };
        let back = self
            .opts
            .backward_window
            .map(|w| w.min(self.ring.len() - 1));
        let b = if let Some(c) = self.composer.as_mut() {
            c.on_frame(self.ring.back(1), present)?;
            let partner_time = back
                .and_then(|k| self.ring.back(k))
                .map_or(t0, StoredFrame::time);
            c.backward(present.len(), present.time() - partner_time, back)
        } else {
            let partner = match back.and_then(|k| self.ring.back(k)) {
                Some(f) => Partner::Frame(f),
                None => Partner::RefPos { t0 },
            };
            evaluate_direction(&mut self.ev, &mut self.out, present, partner, true)?
        };
        emit(FtleMessage {
            frame: present,
            result: &b,
            kind: kind::FTLE_BACKWARD,
        })?;
        self.counts.backward += 1;
        self.counts.unmatched += b.unmatched as u64;
        let lag = self.opts.forward_lag;
        if let (true, Some(old), Some(newest)) = (lag > 0, self.ring.back(lag), self.ring.back(0)) {
            let f = if let Some(c) = self.composer.as_ref() {
                c.forward(old.len(), newest.time() - old.time(), lag)
            } else {
                let ev = self.ev_forward.as_mut().unwrap_or(&mut self.ev);
                evaluate_direction(ev, &mut self.out, old, Partner::Frame(newest), false)?
            };
            emit(FtleMessage {
                frame: old,
                result: &f,
                kind: kind::FTLE_FORWARD,
            })?;
            self.counts.forward += 1;
            self.counts.unmatched += f.unmatched as u64;
        }
        self.counts.eval_s += start.elapsed().as_secs_f64();
        self.counts.peak_bytes = self.ring.peak_bytes();
        Ok(())
    }
}

struct State<V: FtleVector> {
    book: FtleBookkeeper<V>,
}

impl<V: FtleVector> State<V> {
    fn new(opts: &DaemonOptions, h: f64) -> Result<Self, DaemonError> {
        let book = BookkeepingOptions {
            backward_window: opts.backward_window,
            periodicity: opts.periodicity,
            backward_method: opts.backward_method,
            ..BookkeepingOptions::new(opts.forward_lag)
        };
        Ok(Self {
            book: FtleBookkeeper::new(&book, h)?,
        })
    }

    fn on_frame(
        &mut self,
        header: FrameHeader,
        records: &[ParticleRecord],
        pubs: &mut Publishers,
    ) -> Result<(), DaemonError> {
        self.book
            .on_frame(header, records, |m: FtleMessage<'_, V>| {
                let p = if m.kind == kind::FTLE_BACKWARD {
                    &mut pubs.backward
                } else {
                    &mut pubs.forward
                };
                publish(p, &m).map_err(DaemonError::from)
            })
    }

    fn summary(&self) -> DaemonSummary {
        DaemonSummary {
            counts: self.book.counts().clone(),
            end: DaemonEnd::Complete,
        }
    }
}

/// Run the daemon until the solver's stream ends (or it dies, or a signal).
pub fn run_daemon(opts: &DaemonOptions) -> Result<DaemonSummary, DaemonError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .build()
        .map_err(|e| DaemonError::Pool(e.to_string()))?;
    pool.install(|| run_inner(opts))
}

fn run_inner(opts: &DaemonOptions) -> Result<DaemonSummary, DaemonError> {
    let node = WireNode::create(&opts.prefix, "ftle-daemon")?;
    let mut frames = StreamSubscriber::<ParticleRecord>::create(
        &node,
        Stream::Frames,
        SubscriberRole::FtleDaemon,
    )?;
    // Announce readiness on the frames as soon as the solver exists, while our
    // own publishers wait for the recorder (neither handshake blocks the other).
    let _ = frames.try_ready()?;
    let mut pubs = Publishers {
        backward: StreamPublisher::create(
            &node,
            Stream::FtleBackward,
            opts.ftle_subscribers,
            1024,
            opts.ready_timeout,
        )?,
        forward: StreamPublisher::create(
            &node,
            Stream::FtleForward,
            opts.ftle_subscribers,
            1024,
            opts.ready_timeout,
        )?,
    };
    frames.wait_ready(opts.ready_timeout)?;
    let mut s2: Option<State<DVec2>> = None;
    let mut s3: Option<State<DVec3>> = None;
    let end = loop {
        match frames.next(Duration::from_millis(100))? {
            Received::Frame(sample) => {
                let h = *sample.user_header();
                match h.dim {
                    2 => {
                        if s2.is_none() {
                            s2 = Some(State::new(opts, h.h)?);
                        }
                        if let Some(s) = s2.as_mut() {
                            s.on_frame(h, sample.payload(), &mut pubs)?;
                        }
                    }
                    3 => {
                        if s3.is_none() {
                            s3 = Some(State::new(opts, h.h)?);
                        }
                        if let Some(s) = s3.as_mut() {
                            s.on_frame(h, sample.payload(), &mut pubs)?;
                        }
                    }
                    dim => {
                        return Err(DaemonError::Dimension {
                            index: h.index,
                            dim,
                        })
                    }
                }
            }
            Received::End { header, .. } if header.flags & sph_wire::HEADER_ABORTED != 0 => {
                break DaemonEnd::UpstreamAborted
            }
            Received::End { .. } => break DaemonEnd::Complete,
            Received::PublisherLost => break DaemonEnd::PublisherLost,
            Received::Idle => {
                pubs.backward.check_peers()?;
                pubs.forward.check_peers()?;
            }
        }
    };
    let last = FrameHeader {
        flags: if end == DaemonEnd::Complete {
            0
        } else {
            sph_wire::HEADER_ABORTED
        },
        ..FrameHeader::default()
    };
    pubs.backward.send_end(last)?;
    pubs.forward.send_end(last)?;
    let mut summary = match (s2, s3) {
        (Some(s), _) => s.summary(),
        (None, Some(s)) => s.summary(),
        (None, None) => State::<DVec2>::new(opts, 1.0)?.summary(),
    };
    summary.end = end;
    Ok(summary)
}

/// Command line of `ftle-daemon`.
#[derive(Debug, clap::Parser)]
#[command(
    name = "ftle-daemon",
    version,
    about = "Live FTLE of an sph-lcs run over iceoryx2"
)]
pub struct Cli {
    /// iceoryx2 prefix of the run.
    #[arg(long)]
    pub ipc_prefix: String,
    /// Subscribers each FTLE stream waits for (the recorder).
    #[arg(long, default_value_t = 1)]
    pub ftle_subscribers: usize,
    /// Sliding backward window in frames (default: the solver's reference positions).
    #[arg(long)]
    pub backward_window: Option<usize>,
    /// Forward lag L in frames: FTLE⁽⁺⁾ of frame k is published when frame k+L arrives.
    #[arg(long, default_value_t = 5)]
    pub forward_lag: usize,
    /// Seconds to wait for the solver and the recorder.
    #[arg(long, default_value_t = 60.0)]
    pub ready_timeout: f64,
    /// Worker threads of the FTLE operator.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// A periodic axis of the domain, `AXIS=LO:HI` with AXIS x, y or z (repeatable).
    #[arg(long = "periodic", value_parser = parse_periodic)]
    pub periodic: Vec<(usize, f64, f64)>,
    /// FTLE method of both directions: `direct` (the paper's eqs. 16–18) or
    /// `composed` (the product of frame-to-frame gradients: no saturation at
    /// long windows).
    #[arg(long, default_value = "direct")]
    pub backward_method: BackwardMethod,
}

fn parse_periodic(s: &str) -> Result<(usize, f64, f64), String> {
    let err = || format!("expected AXIS=LO:HI (AXIS x, y or z), got {s:?}");
    let (axis, range) = s.split_once('=').ok_or_else(err)?;
    let k = match axis {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        _ => return Err(err()),
    };
    let (lo, hi) = range.split_once(':').ok_or_else(err)?;
    let lo: f64 = lo.parse().map_err(|_| err())?;
    let hi: f64 = hi.parse().map_err(|_| err())?;
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(err());
    }
    Ok((k, lo, hi))
}

/// Exit code when the solver vanished without ending its stream.
pub const EXIT_PUBLISHER_LOST: u8 = 3;
/// Exit code after SIGINT/SIGTERM.
pub const EXIT_INTERRUPTED: u8 = 130;

/// Run the command line; returns the process exit code.
pub fn run_cli(cli: Cli) -> Result<u8, DaemonError> {
    let opts = DaemonOptions {
        prefix: cli.ipc_prefix,
        ftle_subscribers: cli.ftle_subscribers,
        backward_window: cli.backward_window,
        forward_lag: cli.forward_lag.max(1),
        ready_timeout: Duration::from_secs_f64(cli.ready_timeout.max(0.0)),
        threads: cli.threads,
        backward_method: cli.backward_method,
        periodicity: {
            let mut p = sph_core::Periodicity::NONE;
            for (k, lo, hi) in cli.periodic {
                p.axes[k] = Some((lo, hi));
            }
            p
        },
    };
    match run_daemon(&opts) {
        Ok(s) => {
            let c = &s.counts;
            eprintln!(
                "ftle-daemon: {} frames in, {} FTLE- and {} FTLE+ out, {} unmatched values, ring {} frames, peak {:.1} MB held, {:.2} s evaluating ({:?})",
                c.frames,
                c.backward,
                c.forward,
                c.unmatched,
                c.ring_capacity,
                c.peak_bytes as f64 / 1e6,
                c.eval_s,
                s.end
            );
            let done = sph_wire::messages::Message::DaemonDone(sph_wire::messages::DaemonDone {
                frames: c.frames as u64,
                backward: c.backward as u64,
                forward: c.forward as u64,
                peak_mb: c.peak_bytes as f64 / 1e6,
                end: format!("{:?}", s.end),
            });
            eprintln!("{}", done.line());
            Ok(match s.end {
                DaemonEnd::Complete => 0,
                DaemonEnd::PublisherLost => {
                    eprintln!("ftle-daemon: the solver vanished without ending its stream");
                    EXIT_PUBLISHER_LOST
                }
                DaemonEnd::UpstreamAborted => {
                    eprintln!("ftle-daemon: the solver aborted its stream");
                    EXIT_PUBLISHER_LOST
                }
            })
        }
        Err(DaemonError::Wire(WireError::Interrupted)) => {
            eprintln!("ftle-daemon: interrupted");
            Ok(EXIT_INTERRUPTED)
        }
        Err(e) => Err(e),
    }
}
