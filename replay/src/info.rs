//! `replay info`: what a recording holds, as a table or JSON.

use crate::read::{Event, RecordingReader};
use crate::ReplayError;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One channel's statistics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ChannelStats {
    /// Topic.
    pub topic: String,
    /// Encoding / schema, e.g. `protobuf foxglove.PointCloud`.
    pub schema: String,
    /// Messages.
    pub messages: u64,
    /// First and last log time (ns).
    pub first_ns: Option<u64>,
    /// Last log time (ns).
    pub last_ns: Option<u64>,
    /// Records summed over the messages (point clouds only).
    pub records: u64,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
}

/// What a recording holds.
#[derive(Debug, Clone, Default)]
pub struct RecordingInfo {
    /// The file.
    pub path: PathBuf,
    /// File size (bytes).
    pub bytes: u64,
    /// Channels in first-seen order.
    pub channels: Vec<ChannelStats>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments: `(name, media type, bytes)`.
    pub attachments: Vec<(String, String, usize)>,
    /// The attached scene file: `(name, text)`.
    pub scene: Option<(String, String)>,
    /// Dimension, smoothing length and particle count of the first frame.
    pub dim: Option<u32>,
    /// Smoothing length h of the first frame (m).
    pub h: Option<f64>,
    /// Particles in the first frame.
    pub particles_first: Option<usize>,
    /// Simulation time of the first and last particle frames (s, exact headers).
    pub time_range: Option<(f64, f64)>,
    /// True when the file is finished and indexed.
    pub indexed: bool,
    /// `Some(byte)` when the file ends without a footer (writer killed).
    pub truncated_at: Option<u64>,
}

/// Scan `path` (streaming) and collect its [`RecordingInfo`].
pub fn info(path: &Path) -> Result<RecordingInfo, ReplayError> {
    let mut r = RecordingReader::open(path)?;
    let mut out = RecordingInfo {
        path: path.to_path_buf(),
        bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
        ..Default::default()
    };
    let mut idx: BTreeMap<String, usize> = BTreeMap::new();
    let mut headers = 0u64;
    let (mut hfirst, mut hlast) = (None, None);
    let mut count =
        |out: &mut RecordingInfo, r: &RecordingReader, topic: &str, t: u64, records: u64| {
            let i = *idx.entry(topic.to_string()).or_insert_with(|| {
                let ch = r.channels().values().find(|c| c.topic == topic);
                out.channels.push(ChannelStats {
                    topic: topic.to_string(),
                    schema: ch
                        .map(|c| format!("{} {}", c.encoding, c.schema).trim().to_string())
                        .unwrap_or_default(),
                    metadata: ch.map(|c| c.metadata.clone()).unwrap_or_default(),
                    ..Default::default()
                });
                out.channels.len() - 1
            });
            let c = &mut out.channels[i];
            c.messages += 1;
            c.records += records;
            c.first_ns = Some(c.first_ns.map_or(t, |f| f.min(t)));
            c.last_ns = Some(c.last_ns.map_or(t, |l| l.max(t)));
        };
    while let Some(ev) = r.next_event()? {
        match ev {
            Event::Metadata { name, metadata } => {
                out.metadata.insert(name, metadata);
            }
            Event::Attachment {
                name,
                media_type,
                data,
            } => {
                if out.scene.is_none()
                    && (media_type == "application/toml" || name.ends_with(".toml"))
                {
                    out.scene = Some((name.clone(), String::from_utf8_lossy(&data).into_owned()));
                }
                out.attachments.push((name, media_type, data.len()))
            }
            Event::Particles(f) => {
                if out.dim.is_none() {
                    out.dim = Some(f.header.dim);
                    out.h = Some(f.header.h);
                    out.particles_first = Some(f.records.len());
                }
                if f.exact_header {
                    hfirst.get_or_insert(f.header.time);
                    hlast = Some(f.header.time);
                    headers += 1;
                }
                count(
                    &mut out,
                    &r,
                    recorder::TOPIC_PARTICLES,
                    f.log_time,
                    f.records.len() as u64,
                );
            }
            Event::Ftle { topic, frame } => {
                if frame.exact_header {
                    headers += 1;
                }
                count(
                    &mut out,
                    &r,
                    &topic,
                    frame.log_time,
                    frame.records.len() as u64,
                )
            }
            Event::Other {
                topic, log_time, ..
            } => count(&mut out, &r, &topic, log_time, 0),
        }
    }
    if headers > 0 {
        // `/frame_headers` messages are consumed by the reader; one per cloud.
        out.channels.push(ChannelStats {
            topic: recorder::TOPIC_HEADERS.into(),
            schema: "json".into(),
            messages: headers,
            first_ns: out.channels.iter().filter_map(|c| c.first_ns).min(),
            last_ns: out.channels.iter().filter_map(|c| c.last_ns).max(),
            ..Default::default()
        });
    }
    out.time_range = hfirst.zip(hlast);
    out.indexed = r.indexed();
    out.truncated_at = r.truncated_at();
    Ok(out)
}

fn ns(t: Option<u64>) -> String {
    t.map(|t| format!("{:.6}", t as f64 * 1e-9))
        .unwrap_or_else(|| "-".into())
}

impl RecordingInfo {
    /// A human-readable table.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}: {:.1} MB, {}",
            self.path.display(),
            self.bytes as f64 / 1e6,
            match (self.indexed, self.truncated_at) {
                (_, Some(b)) => format!(
                    "TRUNCATED at byte {b} (writer killed?; `recorder recover {}` rebuilds the index)",
                    self.path.display()
                ),
                (true, None) => "finished, indexed".into(),
                (false, None) => "no summary section".into(),
            }
        );
        if let Some(line) = self.recovery_line() {
            let _ = writeln!(s, "{line}");
        }
        if let (Some(d), Some(h), Some(n)) = (self.dim, self.h, self.particles_first) {
            let _ = writeln!(s, "{d}D, h = {h} m, {n} particles in the first frame");
        }
        if let Some((a, b)) = self.time_range {
            let _ = writeln!(s, "simulation time {a} .. {b} s");
        }
        // Columns as wide as their longest entry (topics like /ftle/backward/ridges).
        let tw = self
            .channels
            .iter()
            .map(|c| c.topic.len())
            .fold(16, usize::max);
        let sw = self
            .channels
            .iter()
            .map(|c| c.schema.len())
            .fold(30, usize::max);
        let _ = writeln!(
            s,
            "\n{:<tw$} {:<sw$} {:>9} {:>12} {:>12} {:>12}",
            "topic", "schema", "messages", "first (s)", "last (s)", "records"
        );
        for c in &self.channels {
            let _ = writeln!(
                s,
                "{:<tw$} {:<sw$} {:>9} {:>12} {:>12} {:>12}",
                c.topic,
                c.schema,
                c.messages,
                ns(c.first_ns),
                ns(c.last_ns),
                c.records
            );
        }
        for (name, m) in &self.metadata {
            let _ = writeln!(s, "\nmetadata {name}:");
            for (k, v) in m {
                let _ = writeln!(s, "  {k:<24} {v}");
            }
        }
        for (name, ty, n) in &self.attachments {
            let _ = writeln!(s, "\nattachment {name} ({ty}, {n} bytes)");
        }
        if let Some((name, text)) = &self.scene {
            let _ = writeln!(s, "\nscene ({name}):");
            for line in text.lines() {
                let _ = writeln!(s, "  {line}");
            }
        }
        s
    }

    /// The `recovery` metadata record `recorder recover` writes, if any.
    pub fn recovery(&self) -> Option<&BTreeMap<String, String>> {
        self.metadata.get(recorder::RECOVERY_METADATA)
    }

    /// One line telling a recovered file (and whether it lost data) from a
    /// clean recording.
    pub fn recovery_line(&self) -> Option<String> {
        let r = self.recovery()?;
        let get = |k: &str| r.get(k).map(String::as_str).unwrap_or("?");
        Some(if get("clean") == "true" {
            format!(
                "RECOVERED by `recorder recover` from {}: nothing dropped; {} messages, {} of them unverified (no CRC: the chunk a killed writer left open)",
                get("source"),
                get("messages"),
                get("unverified_messages")
            )
        } else {
            format!(
                "RECOVERED WITH DATA DROPPED by `recorder recover` from {}: {} messages kept ({} unverified), {} dropped; {}",
                get("source"),
                get("messages"),
                get("unverified_messages"),
                get("dropped_messages"),
                get("dropped")
            )
        })
    }

    /// The same as JSON.
    pub fn json(&self) -> serde_json::Value {
        use serde_json::json;
        let channels: Vec<_> = self
            .channels
            .iter()
            .map(|c| {
                json!({
                    "topic": c.topic,
                    "schema": c.schema,
                    "messages": c.messages,
                    "first_time_s": c.first_ns.map(|t| t as f64 * 1e-9),
                    "last_time_s": c.last_ns.map(|t| t as f64 * 1e-9),
                    "records": c.records,
                    "metadata": c.metadata,
                })
            })
            .collect();
        json!({
            "path": self.path.display().to_string(),
            "bytes": self.bytes,
            "indexed": self.indexed,
            "recovered": self.recovery().map(|r| json!({
                "clean": r.get("clean").map(|v| v == "true"),
                "record": r,
            })),
            "truncated_at": self.truncated_at,
            "dim": self.dim,
            "h": self.h,
            "particles_first_frame": self.particles_first,
            "time_range_s": self.time_range.map(|(a, b)| [a, b]),
            "channels": channels,
            "metadata": self.metadata,
            "scene": self.scene.as_ref().map(|(n, t)| json!({"name": n, "text": t})),
            "attachments": self.attachments.iter().map(|(n, t, b)| json!({"name": n, "media_type": t, "bytes": b})).collect::<Vec<_>>(),
        })
    }
}
