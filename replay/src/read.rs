//! Streaming reader of a recorder MCAP file: records are pulled from the file
//! a buffer at a time (mcap's sans-io [`LinearReader`]), so memory is bounded by
//! the largest chunk (16 MiB) and the frames the caller keeps, not the file.
//!
//! Each `foxglove.PointCloud` message is paired with the `/frame_headers` JSON
//! line the recorder writes right after it, which carries the exact
//! [`FrameHeader`] (the cloud's own timestamp is rounded to nanoseconds).

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use recorder::foxglove::parse_point_cloud;
pub use sph_wire::frame::Frame;
use sph_wire::{FrameHeader, FtleRecord, ParticleRecord, WireRecord};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Largest record (or decompressed chunk) accepted: a corrupt length beyond
/// this is an error instead of an allocation.
const RECORD_LIMIT: usize = 1 << 30;

/// Errors reading a recording.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordingReadError {
    /// The file cannot be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The MCAP structure is damaged (bad magic, bad CRC, bad record, bad chunk).
    #[error(
        "{path}: corrupt MCAP at or before byte {offset}: {source} (if its writer was killed, `recorder recover {path}` rebuilds an indexed copy of every complete message)"
    )]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Bytes of the file read when the damage was found.
        offset: u64,
        /// The mcap crate's error.
        source: mcap::McapError,
    },
    /// A message is valid MCAP but not what the recorder writes.
    #[error("{path}: {topic} message {sequence} (at or before byte {offset}): {what}")]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// Topic of the message.
        topic: String,
        /// Its sequence number.
        sequence: u32,
        /// Bytes of the file read at that point.
        offset: u64,
        /// What is wrong.
        what: String,
    },
}

/// A channel as declared in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Message encoding (`protobuf`, `json`).
    pub encoding: String,
    /// Schema name, empty when none.
    pub schema: String,
    /// Channel metadata (`record_stride`, `dim`, `kind`).
    pub metadata: BTreeMap<String, String>,
}

/// What the reader yields, in file order.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub enum Event {
    /// A metadata record.
    Metadata {
        /// Its name (`run`, `run_end`, `replay`).
        name: String,
        /// Key/value pairs.
        metadata: BTreeMap<String, String>,
    },
    /// An attachment (the scene file).
    Attachment {
        /// File name.
        name: String,
        /// Media type.
        media_type: String,
        /// Contents.
        data: Vec<u8>,
    },
    /// A `/particles` frame.
    Particles(Frame<ParticleRecord>),
    /// An FTLE frame (`/ftle/backward`, `/ftle/forward`, or any topic whose
    /// channel says `kind` 1 or 2).
    Ftle {
        /// Topic.
        topic: String,
        /// The frame; `header.index` is the evaluated frame.
        frame: Frame<FtleRecord>,
    },
    /// A message of any other channel (counted, not decoded).
    Other {
        /// Topic.
        topic: String,
        /// Log time (ns).
        log_time: u64,
        /// Payload bytes.
        len: usize,
        /// The payload (e.g. a `/bodies` JSON state).
        data: Vec<u8>,
    },
}

struct Pending {
    topic: String,
    ftle: bool,
    sequence: u32,
    log_time: u64,
    data: Vec<u8>,
}

/// Pulls [`Event`]s from a recording.
pub struct RecordingReader<R = File> {
    path: PathBuf,
    source: R,
    reader: LinearReader,
    offset: u64,
    channels: HashMap<u16, ChannelInfo>,
    schemas: HashMap<u16, String>,
    pending: Option<Pending>,
    last_header: Option<FrameHeader>,
    queue: std::collections::VecDeque<Event>,
    done: bool,
    /// The source returned end of file.
    eof: bool,
    /// Offset of a record torn by a killed writer (see `torn_record`).
    torn_at: Option<u64>,
    truncated_at: Option<u64>,
    saw_footer: bool,
    saw_summary: bool,
    messages: u64,
}

impl<R> std::fmt::Debug for RecordingReader<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingReader")
            .field("path", &self.path)
            .field("offset", &self.offset)
            .finish()
    }
}

impl RecordingReader<File> {
    /// Open `path` for streaming.
    pub fn open(path: &Path) -> Result<Self, RecordingReadError> {
        let io = |source| RecordingReadError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut file = File::open(path).map_err(io)?;
        let torn = torn_record(&mut file).map_err(io)?;
        let mut r = Self::new(path, file);
        r.torn_at = torn;
        Ok(r)
    }
}

/// Walk the top-level record framing (opcode, u64 length) without reading
/// the bodies: the offset of the first record that runs past the end of the
/// file or still has the writer's placeholder length `!0` (a chunk being
/// written when the writer was killed), `None` when the framing is whole.
fn torn_record(file: &mut File) -> std::io::Result<Option<u64>> {
    use std::io::{Seek, SeekFrom};
    let size = file.metadata()?.len();
    let mut pos = 8u64;
    let mut head = [0u8; 9];
    let found = loop {
        if pos >= size {
            break None;
        }
        if pos + 9 > size {
            break Some(pos);
        }
        file.seek(SeekFrom::Start(pos))?;
        file.read_exact(&mut head)?;
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0xff; 8]));
        let end = pos.checked_add(9).and_then(|p| p.checked_add(len));
        match end {
            Some(e) if len != u64::MAX && e <= size => {
                if head[0] == mcap::records::op::FOOTER {
                    break None;
                }
                pos = e;
            }
            _ => break Some(pos),
        }
    };
    file.seek(SeekFrom::Start(0))?;
    Ok(found)
}

impl<R: Read> RecordingReader<R> {
    /// Read from any byte source; `path` names it in errors.
    pub fn new(path: &Path, source: R) -> Self {
        // Prevalidate: a chunk is decompressed whole and its CRC checked
        // before any message in it is returned. Validation at the chunk's end
        // (`with_validate_chunk_crcs`) yields its messages first, so a chunk
        // cut off by the end of the file gave its messages unchecked — a
        // flipped bit in one came back as a genuine frame. A chunk that is
        // open or cut off is skipped whole here; `recorder recover` salvages
        // its messages and marks them unverified.
        let opts = LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT);
        Self {
            path: path.to_path_buf(),
            source,
            reader: LinearReader::new_with_options(opts),
            offset: 0,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            pending: None,
            last_header: None,
            queue: Default::default(),
            done: false,
            eof: false,
            torn_at: None,
            truncated_at: None,
            saw_footer: false,
            saw_summary: false,
            messages: 0,
        }
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Channels declared so far, by id.
    pub fn channels(&self) -> &HashMap<u16, ChannelInfo> {
        &self.channels
    }

    /// Bytes of the file read so far.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// After the last event: `Some(bytes)` when the file ended without its
    /// footer (a writer killed with -9): every message of every chunk that
    /// closed, and passed its CRC, before that point was returned. The chunk
    /// left open is not read (it has no CRC yet); `recorder recover` keeps
    /// its complete messages, marked unverified.
    pub fn truncated_at(&self) -> Option<u64> {
        self.truncated_at
    }

    /// After the last event: true when the file had a summary section (a
    /// finished, indexed recording).
    pub fn indexed(&self) -> bool {
        self.saw_summary && self.saw_footer
    }

    /// Messages read so far (all channels).
    pub fn messages(&self) -> u64 {
        self.messages
    }

    fn corrupt(&self, source: mcap::McapError) -> RecordingReadError {
        RecordingReadError::Corrupt {
            path: self.path.clone(),
            offset: self.offset,
            source,
        }
    }

    /// The next event, `Ok(None)` at the end of the file (or of its complete
    /// part: see [`RecordingReader::truncated_at`]).
    pub fn next_event(&mut self) -> Result<Option<Event>, RecordingReadError> {
        loop {
            if let Some(e) = self.queue.pop_front() {
                return Ok(Some(e));
            }
            if self.done {
                return Ok(None);
            }
            self.pump()?;
        }
    }

    /// Read until at least one record was handled (or the end).
    fn pump(&mut self) -> Result<(), RecordingReadError> {
        let Some(ev) = self.reader.next_event() else {
            self.finish_pending();
            self.done = true;
            return Ok(());
        };
        match ev {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = self.reader.insert(need);
                let n = loop {
                    match self.source.read(buf) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(source) => {
                            self.done = true;
                            return Err(RecordingReadError::Io {
                                path: self.path.clone(),
                                source,
                            });
                        }
                    }
                };
                self.offset += n as u64;
                self.eof |= n == 0;
                self.reader.notify_read(n);
                Ok(())
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                let rec = match mcap::parse_record(opcode, data) {
                    Ok(r) => r.into_owned(),
                    Err(e) => {
                        self.done = true;
                        return Err(self.corrupt(e));
                    }
                };
                self.on_record(rec)
            }
            Err(mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc)
                if self.offset > 8
                    && (self.eof || self.torn_at.is_some_and(|t| self.offset > t)) =>
            {
                // The file ends inside a record or chunk: a writer killed
                // with -9. Keep what was complete.
                self.finish_pending();
                self.truncated_at = Some(self.torn_at.unwrap_or(self.offset).min(self.offset));
                self.done = true;
                Ok(())
            }
            Err(e) => {
                self.done = true;
                Err(self.corrupt(e))
            }
        }
    }

    fn on_record(&mut self, rec: Record<'static>) -> Result<(), RecordingReadError> {
        match rec {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                self.channels.insert(
                    c.id,
                    ChannelInfo {
                        id: c.id,
                        topic: c.topic,
                        encoding: c.message_encoding,
                        schema,
                        metadata: c.metadata,
                    },
                );
            }
            Record::Message { header, data } => {
                self.messages += 1;
                self.on_message(header, data.into_owned())?;
            }
            Record::Metadata(m) => self.queue.push_back(Event::Metadata {
                name: m.name,
                metadata: m.metadata,
            }),
            Record::Attachment { header, data, .. } => self.queue.push_back(Event::Attachment {
                name: header.name,
                media_type: header.media_type,
                data: data.into_owned(),
            }),
            Record::DataEnd(_) => self.finish_pending(),
            Record::Statistics(_) | Record::ChunkIndex(_) | Record::SummaryOffset(_) => {
                self.saw_summary = true
            }
            Record::Footer(_) => self.saw_footer = true,
            _ => {}
        }
        Ok(())
    }

    fn bad(&self, topic: &str, sequence: u32, what: impl Into<String>) -> RecordingReadError {
        RecordingReadError::BadMessage {
            path: self.path.clone(),
            topic: topic.to_string(),
            sequence,
            offset: self.offset,
            what: what.into(),
        }
    }

    fn on_message(
        &mut self,
        header: mcap::records::MessageHeader,
        data: Vec<u8>,
    ) -> Result<(), RecordingReadError> {
        let Some(ch) = self.channels.get(&header.channel_id) else {
            return Err(self.corrupt(mcap::McapError::UnknownChannel(
                header.sequence,
                header.channel_id,
            )));
        };
        let topic = ch.topic.clone();
        if topic == recorder::TOPIC_HEADERS {
            let text = std::str::from_utf8(&data)
                .map_err(|_| self.bad(&topic, header.sequence, "header is not UTF-8"))?;
            let (htopic, h) = parse_header_json(text)
                .ok_or_else(|| self.bad(&topic, header.sequence, format!("bad header {text:?}")))?;
            self.last_header = Some(h);
            if let Some(p) = self.pending.take() {
                if p.topic == htopic {
                    self.emit(p, h, true)?;
                } else {
                    self.flush(p)?;
                }
            }
            return Ok(());
        }
        let kind = ch.metadata.get("kind").and_then(|k| k.parse::<u32>().ok());
        let is_cloud = ch.schema == recorder::foxglove::POINT_CLOUD_SCHEMA;
        if !is_cloud {
            self.queue.push_back(Event::Other {
                topic,
                log_time: header.log_time,
                len: data.len(),
                data,
            });
            return Ok(());
        }
        let ftle = match kind {
            Some(sph_wire::kind::PARTICLES) => false,
            Some(sph_wire::kind::FTLE_BACKWARD | sph_wire::kind::FTLE_FORWARD) => true,
            _ => topic != recorder::TOPIC_PARTICLES,
        };
        if let Some(p) = self.pending.take() {
            self.flush(p)?;
        }
        self.pending = Some(Pending {
            topic,
            ftle,
            sequence: header.sequence,
            log_time: header.log_time,
            data,
        });
        Ok(())
    }

    /// A cloud whose header line never came: approximate the header.
    fn flush(&mut self, p: Pending) -> Result<(), RecordingReadError> {
        let ch = self.channels.values().find(|c| c.topic == p.topic);
        let meta = |k: &str| {
            ch.and_then(|c| c.metadata.get(k))
                .and_then(|v| v.parse::<u32>().ok())
        };
        let base = self.last_header.unwrap_or_default();
        let h = FrameHeader {
            time: p.log_time as f64 * 1e-9,
            dim: meta("dim").unwrap_or(base.dim),
            kind: meta("kind").unwrap_or(base.kind),
            index: base.index + 1,
            horizon: 0.0,
            ..base
        };
        self.emit(p, h, false)
    }

    fn finish_pending(&mut self) {
        if let Some(p) = self.pending.take() {
            // Without its header line the frame is still returned, marked inexact.
            let _ = self.flush(p);
        }
    }

    fn emit(&mut self, p: Pending, h: FrameHeader, exact: bool) -> Result<(), RecordingReadError> {
        let Some((stride, data)) = parse_point_cloud(&p.data) else {
            return Err(self.bad(&p.topic, p.sequence, "not a foxglove.PointCloud"));
        };
        let want = if p.ftle {
            FtleRecord::STRIDE
        } else {
            ParticleRecord::STRIDE
        };
        if stride as usize != want {
            return Err(self.bad(
                &p.topic,
                p.sequence,
                format!("point_stride {stride}, expected {want}"),
            ));
        }
        let ev = if p.ftle {
            let records = FtleRecord::from_bytes(data).ok_or_else(|| {
                self.bad(
                    &p.topic,
                    p.sequence,
                    "data is not a whole number of records",
                )
            })?;
            Event::Ftle {
                topic: p.topic,
                frame: Frame {
                    header: h,
                    log_time: p.log_time,
                    records,
                    exact_header: exact,
                },
            }
        } else {
            let records = ParticleRecord::from_bytes(data).ok_or_else(|| {
                self.bad(
                    &p.topic,
                    p.sequence,
                    "data is not a whole number of records",
                )
            })?;
            Event::Particles(Frame {
                header: h,
                log_time: p.log_time,
                records,
                exact_header: exact,
            })
        };
        self.queue.push_back(ev);
        Ok(())
    }
}

/// The JSON header line the recorder writes on `/frame_headers` (its own
/// function, so writer and reader agree by construction).
pub use recorder::header_json;

fn json_raw<'a>(json: &'a str, key: &str) -> Option<&'a str> {
    let pat = format!("\"{key}\":");
    let start = json.find(&pat)? + pat.len();
    let rest = json.get(start..)?;
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    Some(rest.get(..end)?.trim())
}

/// Parse a `/frame_headers` line: `(topic, header)`. Floats are written with
/// Rust's shortest round-trip form and parsed back to the same bits.
pub fn parse_header_json(json: &str) -> Option<(String, FrameHeader)> {
    let topic = json_raw(json, "topic")?.trim_matches('"').to_string();
    let u = |k: &str| json_raw(json, k)?.parse::<u64>().ok();
    let f = |k: &str| json_raw(json, k)?.parse::<f64>().ok();
    let h = FrameHeader {
        run_id: u("run_id")?,
        scene_hash: u("scene_hash")?,
        index: u("index")?,
        step: u("step")?,
        time: f("time")?,
        dt: f("dt")?,
        h: f("h")?,
        horizon: f("horizon")?,
        // Recordings before Δx was in the header have no `dx`: 0 (unknown).
        dx: f("dx").unwrap_or(0.0),
        count: u("count")?,
        dim: u32::try_from(u("dim")?).ok()?,
        kind: u32::try_from(u("kind")?).ok()?,
        flags: 0,
        reserved: 0,
    };
    Some((topic, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_json_round_trips_bits() {
        let h = FrameHeader {
            run_id: 7,
            scene_hash: u64::MAX,
            index: 3,
            step: 99,
            time: 0.1 + 0.2,
            dt: 1.234_567_890_123_456_7e-5,
            h: 0.02,
            horizon: 1.0 / 3.0,
            dx: 0.01,
            count: 12,
            dim: 2,
            kind: 1,
            flags: 0,
            reserved: 0,
        };
        let (t, back) = parse_header_json(&header_json("/ftle/backward", &h)).unwrap();
        assert_eq!(t, "/ftle/backward");
        assert_eq!(back, h);
        assert_eq!(back.time.to_bits(), h.time.to_bits());
    }
}
