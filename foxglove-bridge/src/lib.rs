//! `foxglove-bridge`: the frames of a running sph-lcs run, live, in the
//! Foxglove WebSocket protocol (Foxglove, Lichtblick).
//!
//! It subscribes as a lossy [`SubscriberRole::LiveView`] (a slow or absent
//! client never slows the run) and publishes, per stream, exactly the message
//! the recorder writes to its MCAP file: a `foxglove.PointCloud` built by
//! [`recorder::foxglove::point_cloud_prefix`] around the raw record bytes,
//! on the recorder's topics, with log time = simulation time. So a layout
//! made for a recording opens the live run too.
//!
//! Body states (a scene with bodies) go out as the recorder writes them too:
//! each body's [`sph_wire::BodyState`] as JSON on `/bodies` (the time series
//! for Foxglove's Plot panel, e.g. `/bodies{id==1}.cd`) and all poses as one
//! `foxglove.PosesInFrame` on `/bodies/poses` (the 3D panel draws them where
//! the bodies are); with `--scene`, each body's shape at its pose as one
//! `foxglove.SceneUpdate` on `/bodies/scene` (a cube, a sphere or a 2D
//! outline per body). Every body message that arrives is forwarded: they are a
//! few hundred bytes per output, and a plot needs them all.
//!
//! Probe samples (a scene with `[[probe]]`, given with `--scene`) go out on
//! `/probes/<name>` as the recorder writes them: one JSON message per sample
//! ([`sph_wire::probes::sample_json`]) with the recorder's JSON schema, so
//! Foxglove's Plot panel plots `/probes/sensor.p` live. Every sample is
//! forwarded (16 bytes a value).
//!
//! Memory: the WebSocket server queues up to `--backlog` messages per client
//! (the `foxglove` crate's default of 1024 would be gigabytes at our frame
//! sizes: a 300k-particle frame is 33 MB) and drops the oldest beyond that;
//! frames are encoded only while a client is subscribed to the topic.
#![warn(missing_docs)]

use foxglove::{Context, PartialMetadata, RawChannel, Schema};
use recorder::foxglove::{point_cloud_descriptor_set, point_cloud_prefix, POINT_CLOUD_SCHEMA};
use recorder::{TOPIC_FTLE_BACKWARD, TOPIC_FTLE_FORWARD, TOPIC_PARTICLES};
use sph_wire::{
    BodyRecord, BodyState, FrameHeader, FtleRecord, ParticleRecord, ProbeRecord, Received, Stream,
    StreamSubscriber, SubscriberRole, WireNode, WireRecord,
};
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// Messages a client may have queued by default (a few frames per topic).
pub const DEFAULT_BACKLOG: usize = 8;

/// Errors of the bridge.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// The shared-memory side failed.
    #[error(transparent)]
    Wire(#[from] sph_wire::WireError),
    /// The Foxglove server or a channel could not be created.
    #[error("foxglove: {0}")]
    Foxglove(String),
    /// The scene given with `--scene` could not be read.
    #[error(transparent)]
    Scene(#[from] sph_scene::SceneLoadError),
    /// A probe sample does not fit the scene's probe layouts.
    #[error("probe record (probe {probe}, slot {slot}) outside the scene's {layouts} probe layouts: is --scene the scene that runs?")]
    ProbeLayout {
        /// The record's probe index.
        probe: u32,
        /// The record's slot.
        slot: u32,
        /// Probes in the scene.
        layouts: usize,
    },
}

/// Command line of `foxglove-bridge`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "foxglove-bridge",
    version,
    about = "Serve a running sph-lcs run over the Foxglove WebSocket protocol"
)]
pub struct BridgeOptions {
    /// iceoryx2 prefix of the run (`launch` prints it).
    #[arg(long)]
    pub ipc_prefix: String,
    /// Address to serve on (default: this machine only).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// Port (0 = any free port).
    #[arg(long, default_value_t = 8766)]
    pub port: u16,
    /// Messages queued per client before the oldest are dropped.
    #[arg(long, default_value_t = DEFAULT_BACKLOG)]
    pub backlog: usize,
    /// The run's scene file: its `[[probe]]` layouts name the values of
    /// `/probes/<name>` (without it the probe stream is not forwarded).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Also the LCS ridges of each FTLE frame sent, on
    /// `/ftle/backward/ridges` and `/ftle/forward/ridges` (the recorder's
    /// `--ridges` topics), computed only while a client listens to them: as
    /// `foxglove.SceneUpdate` line strips, or, when `--scene` is 3D, as the
    /// ridge surface's points with normals (`foxglove.PointCloud`).
    #[arg(long)]
    pub ridges: bool,
}

fn channel(context: &Arc<Context>, topic: &str) -> Result<Arc<RawChannel>, BridgeError> {
    context
        .channel_builder(topic)
        .message_encoding("protobuf")
        .schema(Schema::new(
            POINT_CLOUD_SCHEMA,
            "protobuf",
            point_cloud_descriptor_set(),
        ))
        .build_raw()
        .map_err(|e| BridgeError::Foxglove(e.to_string()))
}

fn json_channel(
    context: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: &str,
) -> Result<Arc<RawChannel>, BridgeError> {
    context
        .channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(
            schema_name,
            "jsonschema",
            schema.as_bytes().to_vec(),
        ))
        .build_raw()
        .map_err(|e| BridgeError::Foxglove(e.to_string()))
}

/// Poll `sub` until its queue is empty, handing each message's header and
/// records to `each`. Returns true when something (a message or the end
/// marker) arrived.
fn drain_all<R: WireRecord>(
    sub: &mut StreamSubscriber<R>,
    mut each: impl FnMut(&FrameHeader, &[R]) -> Result<(), BridgeError>,
) -> Result<bool, BridgeError> {
    let mut got = false;
    loop {
        match sub.poll()? {
            Received::Frame(s) => {
                got = true;
                each(s.user_header(), s.payload())?;
            }
            Received::End { .. } => got = true,
            Received::Idle | Received::PublisherLost => return Ok(got),
        }
    }
}

/// The body stream: `/bodies` (one JSON state per body), `/bodies/poses`
/// and, with the scene's shapes, `/bodies/scene`.
struct BodiesTopic {
    sub: StreamSubscriber<BodyRecord>,
    states: Arc<RawChannel>,
    poses: Arc<RawChannel>,
    scene: Option<(Arc<RawChannel>, recorder::foxglove::BodyShapes)>,
    sent: u64,
}

impl BodiesTopic {
    fn new(
        node: &WireNode,
        context: &Arc<Context>,
        shapes: recorder::foxglove::BodyShapes,
    ) -> Result<Self, BridgeError> {
        let scene = match shapes.iter().any(Option::is_some) {
            true => Some((
                json_channel(
                    context,
                    sph_wire::BODY_SCENE_TOPIC,
                    "foxglove.SceneUpdate",
                    recorder::foxglove::SCENE_UPDATE_JSON_SCHEMA,
                )?,
                shapes,
            )),
            false => None,
        };
        Ok(Self {
            sub: StreamSubscriber::create(node, Stream::Bodies, SubscriberRole::LiveView(2))?,
            states: json_channel(
                context,
                sph_wire::BODIES_TOPIC,
                "sph_lcs.BodyState",
                recorder::foxglove::BODY_STATE_JSON_SCHEMA,
            )?,
            poses: json_channel(
                context,
                sph_wire::BODY_POSES_TOPIC,
                "foxglove.PosesInFrame",
                recorder::foxglove::POSES_IN_FRAME_JSON_SCHEMA,
            )?,
            scene,
            sent: 0,
        })
    }

    /// Forward every output that arrived. Returns true when something did.
    fn pump(&mut self) -> Result<bool, BridgeError> {
        let (states_ch, poses_ch, sent) = (&self.states, &self.poses, &mut self.sent);
        let scene = &self.scene;
        drain_all(&mut self.sub, |h, payload| {
            let states: Vec<BodyState> = payload.iter().map(BodyState::from).collect();
            let t = (h.time.max(0.0) * 1e9).round() as u64;
            let meta = PartialMetadata { log_time: Some(t) };
            if states_ch.has_sinks() {
                for st in &states {
                    if let Ok(json) = serde_json::to_string(st) {
                        states_ch.log_with_meta(json.as_bytes(), meta);
                    }
                }
            }
            if poses_ch.has_sinks() {
                let json = recorder::foxglove::poses_in_frame_json(h.time, &states);
                poses_ch.log_with_meta(json.as_bytes(), meta);
            }
            if let Some((ch, shapes)) = scene.as_ref().filter(|(ch, _)| ch.has_sinks()) {
                let json = recorder::foxglove::bodies_scene_update_json(h.time, &states, shapes);
                ch.log_with_meta(json.as_bytes(), meta);
            }
            *sent += 1;
            Ok(())
        })
    }
}

/// The probe stream: one `/probes/<name>` JSON channel per probe of the scene.
struct ProbesTopic {
    sub: StreamSubscriber<ProbeRecord>,
    layouts: Vec<(String, Vec<(String, usize)>)>,
    widths: Vec<usize>,
    channels: Vec<Arc<RawChannel>>,
    sent: u64,
}

impl ProbesTopic {
    fn new(
        node: &WireNode,
        context: &Arc<Context>,
        layouts: Vec<(String, Vec<(String, usize)>)>,
    ) -> Result<Self, BridgeError> {
        let channels = layouts
            .iter()
            .map(|(name, cols)| {
                json_channel(
                    context,
                    &format!("{}{name}", sph_wire::PROBES_TOPIC_PREFIX),
                    &format!("sph_lcs.Probe.{name}"),
                    &recorder::foxglove::probe_json_schema(name, cols),
                )
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            sub: StreamSubscriber::create(node, Stream::Probes, SubscriberRole::LiveView(2))?,
            widths: layouts
                .iter()
                .map(|(_, c)| c.iter().map(|(_, l)| l).sum())
                .collect(),
            layouts,
            channels,
            sent: 0,
        })
    }

    /// Forward every sample that arrived. Returns true when something did.
    fn pump(&mut self) -> Result<bool, BridgeError> {
        let (widths, layouts, channels, sent) =
            (&self.widths, &self.layouts, &self.channels, &mut self.sent);
        drain_all(&mut self.sub, |h, payload| {
            let rows =
                sph_wire::probes::group(payload, widths).map_err(|r| BridgeError::ProbeLayout {
                    probe: r.probe,
                    slot: r.slot,
                    layouts: widths.len(),
                })?;
            let meta = PartialMetadata {
                log_time: Some((h.time.max(0.0) * 1e9).round() as u64),
            };
            for (k, row) in rows.into_iter().enumerate() {
                let Some(row) = row else { continue };
                if channels[k].has_sinks() {
                    let json = sph_wire::probes::sample_json(h.time, h.step, &layouts[k].1, &row);
                    channels[k].log_with_meta(json.as_bytes(), meta);
                }
            }
            *sent += 1;
            Ok(())
        })
    }
}

/// Lines drawn from one frame's records (the FTLE ridges), `None` when the
/// frame has none to draw (3D).
type LinesOf<R> = fn(&FrameHeader, &[R]) -> Option<Vec<Vec<[f64; 2]>>>;

/// A 3D frame's ridge surface from its records, `None` for a 2D frame.
type SurfaceOf<R> = fn(&FrameHeader, &[R]) -> Option<Vec<sph_wire::RidgeSurfaceRecord>>;

/// What a stream's second channel carries.
enum Ridges<R> {
    /// Line strips (2D) as one SceneUpdate: entity id, how.
    Lines(&'static str, LinesOf<R>),
    /// Surface points with normals (3D) as a PointCloud.
    Surface(SurfaceOf<R>),
}

/// One stream: subscriber, channel, message buffer; optionally a second
/// channel of lines derived from each frame sent (entity id, channel, how).
struct Topic<R: WireRecord> {
    sub: StreamSubscriber<R>,
    channel: Arc<RawChannel>,
    buf: Vec<u8>,
    sent: u64,
    lines: Option<(Arc<RawChannel>, Ridges<R>)>,
}

impl<R: WireRecord> Topic<R> {
    fn new(
        node: &WireNode,
        context: &Arc<Context>,
        stream: Stream,
        topic: &str,
    ) -> Result<Self, BridgeError> {
        Ok(Self {
            sub: StreamSubscriber::create(node, stream, SubscriberRole::LiveView(2))?,
            channel: channel(context, topic)?,
            buf: Vec::new(),
            sent: 0,
            lines: None,
        })
    }

    /// Also publish `how(frame)` on `<topic>/ridges` as a SceneUpdate.
    fn with_lines(
        mut self,
        context: &Arc<Context>,
        topic: &str,
        how: LinesOf<R>,
    ) -> Result<Self, BridgeError> {
        let ch = json_channel(
            context,
            &format!("{topic}/ridges"),
            "foxglove.SceneUpdate",
            recorder::foxglove::SCENE_UPDATE_JSON_SCHEMA,
        )?;
        self.lines = Some((ch, Ridges::Lines(recorder::ridge_entity(topic), how)));
        Ok(self)
    }

    /// Also publish `how(frame)` on `<topic>/ridges` as a PointCloud (3D).
    fn with_surface(
        mut self,
        context: &Arc<Context>,
        topic: &str,
        how: SurfaceOf<R>,
    ) -> Result<Self, BridgeError> {
        let ch = channel(context, &format!("{topic}/ridges"))?;
        self.lines = Some((ch, Ridges::Surface(how)));
        Ok(self)
    }

    /// Drain the queue; publish the newest frame when a client listens.
    /// Returns true when something arrived.
    fn pump(&mut self) -> Result<bool, BridgeError> {
        let mut newest = None;
        let mut got = false;
        loop {
            match self.sub.poll()? {
                Received::Frame(s) => {
                    got = true;
                    newest = Some(s);
                }
                Received::End { .. } => got = true,
                Received::Idle | Received::PublisherLost => break,
            }
        }
        let lines_wanted = self.lines.as_ref().is_some_and(|l| l.0.has_sinks());
        if let Some(s) = newest.filter(|_| self.channel.has_sinks() || lines_wanted) {
            let h = *s.user_header();
            let t = (h.time.max(0.0) * 1e9).round() as u64;
            match self.lines.as_ref().filter(|_| lines_wanted) {
                Some((ch, Ridges::Lines(id, how))) => {
                    if let Some(l) = how(&h, s.payload()) {
                        let json = recorder::foxglove::ridges_scene_update_json(h.time, id, &l);
                        ch.log_with_meta(json.as_bytes(), PartialMetadata { log_time: Some(t) });
                    }
                }
                Some((ch, Ridges::Surface(how))) => {
                    if let Some(pts) = how(&h, s.payload()) {
                        use sph_wire::RidgeSurfaceRecord as Rs;
                        let bytes = Rs::as_bytes(&pts);
                        let mut msg =
                            point_cloud_prefix(h.time, Rs::STRIDE, Rs::FIELDS, bytes.len());
                        msg.extend_from_slice(bytes);
                        ch.log_with_meta(&msg, PartialMetadata { log_time: Some(t) });
                    }
                }
                None => {}
            }
            if !self.channel.has_sinks() {
                return Ok(got);
            }
            let bytes = R::as_bytes(s.payload());
            self.buf.clear();
            self.buf.extend_from_slice(&point_cloud_prefix(
                h.time,
                R::STRIDE,
                R::FIELDS,
                bytes.len(),
            ));
            self.buf.extend_from_slice(bytes);
            self.channel
                .log_with_meta(&self.buf, PartialMetadata { log_time: Some(t) });
            self.sent += 1;
        }
        Ok(got)
    }
}

/// Serve until SIGINT/SIGTERM; prints `foxglove-bridge: ws://HOST:PORT`
/// once everything is in place.
///
/// Order matters: the channels exist before the server accepts its first
/// client. foxglove 0.30's `ConnectedClient::advertise_channels` queues the
/// `advertise` message before it records the channel in the client's own
/// channel map; for a channel created while a client is already connected
/// (the client's poll loop running), a `subscribe` that comes back quickly
/// finds the channel unknown and is refused with a status message
/// ("Unknown channel ID"), and no frame ever reaches that client (3 of 30
/// test runs under load). Channels that exist when a client connects are
/// advertised during its registration, before its poll loop starts, so the
/// subscribe cannot overtake the bookkeeping.
pub fn run(opts: &BridgeOptions) -> Result<(), BridgeError> {
    let _ = sph_wire::stop_requested();
    let context = Context::new();
    let node = WireNode::create(&opts.ipc_prefix, "foxglove-bridge")?;
    let mut parts = Topic::<ParticleRecord>::new(&node, &context, Stream::Frames, TOPIC_PARTICLES)?;
    let mut back =
        Topic::<FtleRecord>::new(&node, &context, Stream::FtleBackward, TOPIC_FTLE_BACKWARD)?;
    let mut fwd =
        Topic::<FtleRecord>::new(&node, &context, Stream::FtleForward, TOPIC_FTLE_FORWARD)?;
    let scene = opts
        .scene
        .as_deref()
        .map(sph_scene::Scene::load)
        .transpose()?;
    if opts.ridges {
        // The channels exist before the server starts (see above), so the
        // dimension comes from the scene: without one, 2D line strips.
        if scene.as_ref().is_some_and(|s| s.dim == 3) {
            back = back.with_surface(&context, TOPIC_FTLE_BACKWARD, recorder::ridge_surface)?;
            fwd = fwd.with_surface(&context, TOPIC_FTLE_FORWARD, recorder::ridge_surface)?;
        } else {
            back = back.with_lines(&context, TOPIC_FTLE_BACKWARD, recorder::ridge_lines)?;
            fwd = fwd.with_lines(&context, TOPIC_FTLE_FORWARD, recorder::ridge_lines)?;
        }
    }
    let layouts = scene
        .as_ref()
        .map(|s| s.probe_layouts())
        .unwrap_or_default();
    // The body shapes of the scene (it loaded above, so it reads).
    let shapes = opts
        .scene
        .as_ref()
        .and_then(|p| std::fs::read_to_string(p).ok())
        .map(|t| sph_scene::body_shapes_of_scene(&t))
        .unwrap_or_default();
    let mut bodies = BodiesTopic::new(&node, &context, shapes)?;
    let mut probes = (!layouts.is_empty())
        .then(|| ProbesTopic::new(&node, &context, layouts))
        .transpose()?;
    let server = context
        .websocket_server()
        .name("sph-lcs")
        .bind(opts.bind.to_string(), opts.port)
        .message_backlog_size(opts.backlog.max(1))
        .start_blocking()
        .map_err(|e| BridgeError::Foxglove(e.to_string()))?;
    eprintln!("foxglove-bridge: ws://{}:{}", opts.bind, server.port());
    while !sph_wire::stop_requested() {
        let a = parts.pump()?;
        let b = back.pump()?;
        let c = fwd.pump()?;
        let d = bodies.pump()?;
        let e = match probes.as_mut() {
            Some(p) => p.pump()?,
            None => false,
        };
        if !(a || b || c || d || e) {
            node.wait_for_data(Duration::from_millis(50));
        }
    }
    eprintln!(
        "foxglove-bridge: sent {} particle, {} FTLE-, {} FTLE+ frames, {} body outputs, {} probe instants",
        parts.sent,
        back.sent,
        fwd.sent,
        bodies.sent,
        probes.as_ref().map_or(0, |p| p.sent)
    );
    server.stop().wait_blocking();
    Ok(())
}
