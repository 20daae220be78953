//! The MCAP side: one writer, schemas and channels registered on first use.

use crate::foxglove::{point_cloud_descriptor_set, point_cloud_prefix, POINT_CLOUD_SCHEMA};
use crate::{RecorderError, TOPIC_HEADERS};
use mcap::records::{MessageHeader, Metadata};
use sph_wire::{FrameHeader, WireRecord};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// MCAP writer settings. Defaults: zstd level 1, 2 compression threads, 16 MiB
/// chunks (measured on the 2-core machine: zstd-1/2 threads ≈ 340 MB/s, zstd-3
/// ≈ 170 MB/s, the disk with fsync ≈ 245 MB/s).
#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    /// zstd level.
    pub zstd_level: u32,
    /// zstd worker threads (0 = single-threaded).
    pub zstd_threads: u32,
    /// Target uncompressed chunk size (bytes).
    pub chunk_size: u64,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            zstd_level: 1,
            zstd_threads: 2,
            chunk_size: 16 << 20,
        }
    }
}

/// An open MCAP file.
pub struct McapSink {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    cloud_schema: Option<u16>,
    channels: HashMap<String, u16>,
    seq: HashMap<u16, u32>,
    buf: Vec<u8>,
    bytes: u64,
    probe_layouts: Vec<ProbeLayout>,
    body_shapes: crate::foxglove::BodyShapes,
}

/// A probe's name and layout (column name, length), as
/// `sph_scene::Scene::probe_layouts` gives them.
pub type ProbeLayout = (String, Vec<(String, usize)>);

impl std::fmt::Debug for McapSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapSink")
            .field("path", &self.path)
            .finish()
    }
}

fn time_ns(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

impl McapSink {
    /// Create (truncate) `path`.
    pub fn create(path: &Path, o: &WriterOptions) -> Result<Self, RecorderError> {
        let file = File::create(path).map_err(|source| RecorderError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("sph-lcs recorder ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(o.zstd_level)
            .compression_threads(o.zstd_threads)
            .chunk_size(Some(o.chunk_size))
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| mcap_err(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            cloud_schema: None,
            channels: HashMap::new(),
            seq: HashMap::new(),
            buf: Vec::new(),
            bytes: 0,
            probe_layouts: Vec::new(),
            body_shapes: Vec::new(),
        })
    }

    fn err(&self, e: mcap::McapError) -> RecorderError {
        mcap_err(&self.path, e)
    }

    fn channel(
        &mut self,
        topic: &str,
        schema: Option<(&str, &str, &[u8])>,
        encoding: &str,
        meta: BTreeMap<String, String>,
    ) -> Result<u16, RecorderError> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let schema_id = match schema {
            Some((name, enc, data)) if name == POINT_CLOUD_SCHEMA => match self.cloud_schema {
                Some(id) => id,
                None => {
                    let id = self
                        .writer
                        .add_schema(name, enc, data)
                        .map_err(|e| mcap_err(&self.path, e))?;
                    self.cloud_schema = Some(id);
                    id
                }
            },
            Some((name, enc, data)) => self
                .writer
                .add_schema(name, enc, data)
                .map_err(|e| mcap_err(&self.path, e))?,
            None => 0,
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, encoding, &meta)
            .map_err(|e| mcap_err(&self.path, e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn next_seq(&mut self, ch: u16) -> u32 {
        let s = self.seq.entry(ch).or_insert(0);
        *s = s.wrapping_add(1);
        *s
    }

    /// Write a record slice as a `foxglove.PointCloud` on `topic`, log time =
    /// the frame's simulation time.
    pub fn write_cloud<R: WireRecord>(
        &mut self,
        topic: &str,
        h: &FrameHeader,
        records: &[u8],
    ) -> Result<(), RecorderError> {
        let ch = if let Some(id) = self.channels.get(topic) {
            *id
        } else {
            let mut meta = BTreeMap::new();
            meta.insert("record_stride".into(), R::STRIDE.to_string());
            meta.insert("dim".into(), h.dim.to_string());
            meta.insert("kind".into(), h.kind.to_string());
            let desc = point_cloud_descriptor_set();
            self.channel(
                topic,
                Some((POINT_CLOUD_SCHEMA, "protobuf", &desc)),
                "protobuf",
                meta,
            )?
        };
        self.buf.clear();
        self.buf.extend_from_slice(&point_cloud_prefix(
            h.time,
            R::STRIDE,
            R::FIELDS,
            records.len(),
        ));
        self.buf.extend_from_slice(records);
        let t = time_ns(h.time);
        let sequence = self.next_seq(ch);
        let header = MessageHeader {
            channel_id: ch,
            sequence,
            log_time: t,
            publish_time: t,
        };
        self.bytes += self.buf.len() as u64;
        let r = self.writer.write_to_known_channel(&header, &self.buf);
        r.map_err(|e| self.err(e))
    }

    /// Write the JSON header of a message on [`TOPIC_HEADERS`].
    pub fn write_header(&mut self, json: &str, h: &FrameHeader) -> Result<(), RecorderError> {
        let ch = self.channel(TOPIC_HEADERS, None, "json", BTreeMap::new())?;
        let t = time_ns(h.time);
        let sequence = self.next_seq(ch);
        let header = MessageHeader {
            channel_id: ch,
            sequence,
            log_time: t,
            publish_time: t,
        };
        let r = self.writer.write_to_known_channel(&header, json.as_bytes());
        r.map_err(|e| self.err(e))
    }

    /// Write one frame: its records as a `foxglove.PointCloud` on `topic`
    /// ([`Self::write_cloud`]) and its header as JSON on [`TOPIC_HEADERS`]
    /// ([`header_json`]), the pair every reader of the file expects.
    pub fn write_frame<R: WireRecord>(
        &mut self,
        topic: &str,
        h: &FrameHeader,
        records: &[u8],
    ) -> Result<(), RecorderError> {
        self.write_cloud::<R>(topic, h, records)?;
        self.write_header(&header_json(topic, h), h)
    }

    fn write_json(&mut self, ch: u16, time: f64, json: &str) -> Result<(), RecorderError> {
        let t = time_ns(time);
        let sequence = self.next_seq(ch);
        let header = MessageHeader {
            channel_id: ch,
            sequence,
            log_time: t,
            publish_time: t,
        };
        self.bytes += json.len() as u64;
        let r = self.writer.write_to_known_channel(&header, json.as_bytes());
        r.map_err(|e| self.err(e))
    }

    /// Write the body states of one output: each body as a JSON
    /// [`sph_wire::BodyState`] on [`sph_wire::BODIES_TOPIC`] (the time
    /// series; f64 values round-trip exactly), and all poses as one
    /// `foxglove.PosesInFrame` (JSON encoding) on
    /// [`sph_wire::BODY_POSES_TOPIC`] in the particles' frame
    /// ([`crate::foxglove::FRAME_ID`]); with the scene's body shapes
    /// ([`McapSink::set_body_shapes`]) also each body's shape at its pose as
    /// one `foxglove.SceneUpdate` on [`sph_wire::BODY_SCENE_TOPIC`]
    /// ([`crate::foxglove::bodies_scene_update_json`]). Log time =
    /// simulation time.
    pub fn write_bodies(
        &mut self,
        h: &FrameHeader,
        records: &[sph_wire::BodyRecord],
    ) -> Result<(), RecorderError> {
        let mut meta = BTreeMap::new();
        meta.insert("dim".into(), h.dim.to_string());
        meta.insert(
            "body_state_layout".into(),
            sph_wire::BODY_STATE_LAYOUT.to_string(),
        );
        let ts = self.channel(
            sph_wire::BODIES_TOPIC,
            Some((
                "sph_lcs.BodyState",
                "jsonschema",
                crate::foxglove::BODY_STATE_JSON_SCHEMA.as_bytes(),
            )),
            "json",
            meta,
        )?;
        let poses = self.channel(
            sph_wire::BODY_POSES_TOPIC,
            Some((
                "foxglove.PosesInFrame",
                "jsonschema",
                crate::foxglove::POSES_IN_FRAME_JSON_SCHEMA.as_bytes(),
            )),
            "json",
            BTreeMap::new(),
        )?;
        let states: Vec<sph_wire::BodyState> =
            records.iter().map(sph_wire::BodyState::from).collect();
        for s in &states {
            let json = serde_json::to_string(s).map_err(|e| RecorderError::Io {
                path: self.path.clone(),
                source: std::io::Error::other(e),
            })?;
            self.write_json(ts, s.time, &json)?;
        }
        let json = crate::foxglove::poses_in_frame_json(h.time, &states);
        self.write_json(poses, h.time, &json)?;
        if self.body_shapes.iter().all(Option::is_none) {
            return Ok(());
        }
        let scene = self.channel(
            sph_wire::BODY_SCENE_TOPIC,
            Some((
                "foxglove.SceneUpdate",
                "jsonschema",
                crate::foxglove::SCENE_UPDATE_JSON_SCHEMA.as_bytes(),
            )),
            "json",
            BTreeMap::new(),
        )?;
        let json = crate::foxglove::bodies_scene_update_json(h.time, &states, &self.body_shapes);
        self.write_json(scene, h.time, &json)
    }

    /// The shapes [`McapSink::write_bodies`] draws the bodies with (the
    /// run's scene, [`sph_scene::body_shapes_of_scene`]).
    pub fn set_body_shapes(&mut self, shapes: crate::foxglove::BodyShapes) {
        self.body_shapes = shapes;
    }

    /// Write the LCS ridges of one FTLE frame on `topic` (e.g.
    /// `/ftle/backward/ridges`) as a `foxglove.SceneUpdate` (JSON) whose
    /// entity `id` holds one line strip per ridge. Log time = simulation time.
    pub fn write_ridges(
        &mut self,
        topic: &str,
        id: &str,
        h: &FrameHeader,
        lines: &[Vec<[f64; 2]>],
    ) -> Result<(), RecorderError> {
        let mut meta = BTreeMap::new();
        meta.insert("frame_index".into(), "per message: the FTLE frame's".into());
        let ch = self.channel(
            topic,
            Some((
                "foxglove.SceneUpdate",
                "jsonschema",
                crate::foxglove::SCENE_UPDATE_JSON_SCHEMA.as_bytes(),
            )),
            "json",
            meta,
        )?;
        let json = crate::foxglove::ridges_scene_update_json(h.time, id, lines);
        self.write_json(ch, h.time, &json)
    }

    /// The layouts [`McapSink::write_probes`] names the probe values with.
    pub fn set_probe_layouts(&mut self, layouts: Vec<ProbeLayout>) {
        self.probe_layouts = layouts;
    }

    /// Write one instant's probe samples: each probe due as one JSON message
    /// ([`sph_wire::probes::sample_json`]) on `/probes/<name>`, whose channel
    /// metadata holds the layout ([`sph_wire::probes::COLUMNS_KEY`]), the
    /// dimension and h. Log time = simulation time. A record naming a probe
    /// or slot outside the layouts is refused (the scene and the run differ).
    pub fn write_probes(
        &mut self,
        h: &FrameHeader,
        records: &[sph_wire::ProbeRecord],
    ) -> Result<(), RecorderError> {
        let widths: Vec<usize> = self
            .probe_layouts
            .iter()
            .map(|(_, cols)| cols.iter().map(|(_, l)| l).sum())
            .collect();
        let rows = sph_wire::probes::group(records, &widths).map_err(|r| RecorderError::Io {
            path: self.path.clone(),
            source: std::io::Error::other(format!(
                "probe record (probe {}, slot {}) outside the scene's {} probe layouts: is --scene the scene that runs?",
                r.probe,
                r.slot,
                self.probe_layouts.len()
            )),
        })?;
        for (k, row) in rows.into_iter().enumerate() {
            let Some(row) = row else { continue };
            let (name, cols) = self.probe_layouts[k].clone();
            let topic = format!("{}{name}", sph_wire::PROBES_TOPIC_PREFIX);
            let mut meta = BTreeMap::new();
            meta.insert(
                sph_wire::probes::COLUMNS_KEY.into(),
                sph_wire::probes::columns_text(&cols),
            );
            meta.insert("dim".into(), h.dim.to_string());
            meta.insert("h".into(), format!("{:e}", h.h));
            let schema = crate::foxglove::probe_json_schema(&name, &cols);
            let schema_name = format!("sph_lcs.Probe.{name}");
            let ch = self.channel(
                &topic,
                Some((&schema_name, "jsonschema", schema.as_bytes())),
                "json",
                meta,
            )?;
            let json = sph_wire::probes::sample_json(h.time, h.step, &cols, &row);
            self.write_json(ch, h.time, &json)?;
        }
        Ok(())
    }

    /// Copy a message read from another file (used by recovery).
    pub fn copy_message(&mut self, m: &mcap::Message<'_>) -> Result<(), RecorderError> {
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..]));
        let ch = self.channel(
            &m.channel.topic,
            schema,
            &m.channel.message_encoding,
            m.channel.metadata.clone(),
        )?;
        let header = MessageHeader {
            channel_id: ch,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        self.bytes += m.data.len() as u64;
        let r = self.writer.write_to_known_channel(&header, &m.data);
        r.map_err(|e| self.err(e))
    }

    /// Write a metadata record.
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), RecorderError> {
        let r = self.writer.write_metadata(&Metadata {
            name: name.to_string(),
            metadata,
        });
        r.map_err(|e| self.err(e))
    }

    /// Attach a file (the scene).
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
    ) -> Result<(), RecorderError> {
        let r = self.writer.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        });
        r.map_err(|e| self.err(e))
    }

    /// Write summary and indexes and flush; returns the payload bytes written.
    pub fn finish(mut self) -> Result<u64, RecorderError> {
        self.writer.finish().map_err(|e| mcap_err(&self.path, e))?;
        Ok(self.bytes)
    }
}

fn mcap_err(path: &Path, source: mcap::McapError) -> RecorderError {
    RecorderError::Mcap {
        path: path.to_path_buf(),
        source,
    }
}

/// The JSON header line written on [`TOPIC_HEADERS`] for each frame: every
/// header field, floats in `{:e}` form (shortest round-trip), so a reader
/// gets the exact bits back.
pub fn header_json(topic: &str, h: &FrameHeader) -> String {
    format!(
        "{{\"topic\":\"{topic}\",\"run_id\":{},\"scene_hash\":{},\"index\":{},\"step\":{},\"time\":{:e},\"dt\":{:e},\"h\":{:e},\"horizon\":{:e},\"dx\":{:e},\"count\":{},\"dim\":{},\"kind\":{}}}",
        h.run_id, h.scene_hash, h.index, h.step, h.time, h.dt, h.h, h.horizon, h.dx, h.count, h.dim, h.kind
    )
}
