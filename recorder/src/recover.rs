//! `recorder recover`: rebuild a damaged or unfinished MCAP file into a new,
//! finished and indexed one, keeping every message that can be read and
//! reporting — never hiding — what could not.
//!
//! The input is walked record by record from its own bytes (not with the
//! `mcap` crate's readers, which stop at the first error):
//! - a **closed chunk** is decompressed and its uncompressed CRC checked; a
//!   chunk whose CRC fails, or that does not decompress, is dropped whole and
//!   reported (its bytes are never re-encoded with a fresh CRC);
//! - the **chunk a killed writer left open** (its length fields still at the
//!   placeholder `u64::MAX`) is stream-decompressed up to the end of the file
//!   and every message complete in it is kept; those messages carry no CRC
//!   yet, so they are counted as *unverified*, and the incomplete record at
//!   its end is reported as the torn tail;
//! - after an **unreadable region** the walk resyncs on the next offset that
//!   frames a plausible record (known opcode, length inside the file, a body
//!   that parses and is followed by another plausible record; a chunk must
//!   also pass its CRC), so one damaged chunk or metadata record loses only
//!   itself;
//! - metadata records (which MCAP gives no CRC) are verified only through the
//!   data-section CRC, which exists only in a finished file.
//!
//! The output gets a metadata record [`RECOVERY_METADATA`] describing all of
//! this, so `replay info` tells a recovered file from a clean one.

mod report;

pub use report::{DropReason, Dropped, RecoverReport};

use crate::{McapSink, RecorderError, WriterOptions};
use mcap::records::{op, Record};
use std::borrow::Cow;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The MCAP magic (file start and end).
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Name of the metadata record `recover` writes into its output.
pub const RECOVERY_METADATA: &str = "recovery";
/// Largest uncompressed chunk accepted (a guard against lengths that were
/// damaged into huge values; the recorder's chunks are 16 MiB, a single
/// message larger than that gets a chunk of its own).
const MAX_CHUNK: u64 = 8 << 30;

/// Options of [`recover`].
#[derive(Debug, Clone, Copy, Default)]
pub struct RecoverOptions {
    /// Replace an existing output file.
    pub overwrite: bool,
    /// Writer settings of the output.
    pub writer: WriterOptions,
}

/// The default output beside `input`: `run.mcap` → `run.recovered.mcap`.
pub fn default_output(input: &Path) -> PathBuf {
    let name = input
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording".into());
    let stem = name.strip_suffix(".mcap").unwrap_or(&name);
    input.with_file_name(format!("{stem}.recovered.mcap"))
}

fn same_file(a: &Path, b: &Path) -> bool {
    let canon = |p: &Path| {
        let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
        let dir = dir.unwrap_or(Path::new("."));
        dir.canonicalize()
            .ok()
            .map(|d| d.join(p.file_name().unwrap_or_default()))
    };
    matches!((canon(a), canon(b)), (Some(x), Some(y)) if x == y)
}

/// Recover `input` into `output` (never in place; an existing `output` is
/// refused unless [`RecoverOptions::overwrite`]). The input is only read.
pub fn recover(
    input: &Path,
    output: &Path,
    opts: &RecoverOptions,
) -> Result<RecoverReport, RecorderError> {
    let not_mcap = |detail: String| RecorderError::NotMcap {
        path: input.to_path_buf(),
        detail,
    };
    if same_file(input, output) {
        return Err(RecorderError::OutputIsInput {
            path: output.to_path_buf(),
        });
    }
    if !opts.overwrite && output.exists() {
        return Err(RecorderError::OutputExists {
            path: output.to_path_buf(),
        });
    }
    let buf = std::fs::read(input).map_err(|source| RecorderError::Io {
        path: input.to_path_buf(),
        source,
    })?;
    check_magic(&buf).map_err(not_mcap)?;
    // Write beside the output, move into place only when complete.
    let tmp = output.with_file_name(format!(
        ".{}.partial-{}",
        output
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        std::process::id()
    ));
    let result = (|| {
        let sink = McapSink::create(&tmp, &opts.writer)?;
        let mut scan = Scan::new(&buf, sink);
        scan.run()?;
        let Scan {
            mut report,
            mut sink,
            ..
        } = scan;
        if report.messages == 0 && report.metadata == 0 && report.attachments == 0 {
            return Err(not_mcap(
                "no complete message, metadata or attachment in it".into(),
            ));
        }
        report.input = input.to_path_buf();
        report.output = output.to_path_buf();
        sink.write_metadata(RECOVERY_METADATA, report.metadata_record())?;
        sink.finish()?;
        Ok(report)
    })();
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let io = |source| RecorderError::Io {
        path: output.to_path_buf(),
        source,
    };
    if opts.overwrite {
        std::fs::rename(&tmp, output).map_err(io)?;
    } else {
        // hard_link fails if `output` appeared meanwhile: never clobbered.
        // (Where hard links are unsupported: rename after a last check.)
        let linked = match std::fs::hard_link(&tmp, output) {
            Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists && !output.exists() => {
                std::fs::rename(&tmp, output)
            }
            r => r,
        };
        let _ = std::fs::remove_file(&tmp);
        linked.map_err(|source| {
            if source.kind() == std::io::ErrorKind::AlreadyExists {
                RecorderError::OutputExists {
                    path: output.to_path_buf(),
                }
            } else {
                io(source)
            }
        })?;
    }
    Ok(report)
}

/// The magic, or (magic damaged) a header record right after it.
fn check_magic(buf: &[u8]) -> Result<(), String> {
    if buf.is_empty() {
        return Err("the file is empty".into());
    }
    if buf.len() < 8 + 9 {
        return Err(format!("{} bytes: too short for MCAP", buf.len()));
    }
    if &buf[..8] == MAGIC {
        return Ok(());
    }
    match frame_at(buf, 8) {
        Frame::Whole {
            op: op::HEADER,
            end,
        } if mcap::parse_record(op::HEADER, &buf[17..end]).is_ok() => Ok(()),
        _ => Err("no MCAP magic (\\x89MCAP0\\r\\n) and no MCAP header record".into()),
    }
}

/// The framing of the record at `q`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Frame {
    Eof,
    /// Fewer than 9 bytes left.
    Short,
    /// Unknown opcode.
    Invalid,
    /// A chunk with the placeholder length (writer killed).
    OpenChunk,
    /// A record that runs past the end of the file.
    PastEnd {
        op: u8,
    },
    Whole {
        op: u8,
        end: usize,
    },
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(
        b.get(at..at.checked_add(8)?)?.try_into().ok()?,
    ))
}
fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(
        b.get(at..at.checked_add(4)?)?.try_into().ok()?,
    ))
}

fn frame_at(buf: &[u8], q: usize) -> Frame {
    if q >= buf.len() {
        return Frame::Eof;
    }
    let Some(len) = u64_at(buf, q + 1) else {
        return Frame::Short;
    };
    let op = buf[q];
    if !(op::HEADER..=op::DATA_END).contains(&op) {
        return Frame::Invalid;
    }
    if op == op::CHUNK && len == u64::MAX {
        return Frame::OpenChunk;
    }
    match usize::try_from(len)
        .ok()
        .and_then(|l| (q + 9).checked_add(l))
    {
        Some(end) if end <= buf.len() => Frame::Whole { op, end },
        _ => Frame::PastEnd { op },
    }
}

/// A chunk header as written (the fields before the compressed data).
#[derive(Debug, Clone)]
struct ChunkHead {
    start: u64,
    end: u64,
    uncompressed: u64,
    crc: u32,
    compression: String,
    compressed: u64,
    /// Offset of the compressed data in the file.
    data: usize,
}

fn chunk_head(buf: &[u8], q: usize) -> Option<ChunkHead> {
    let b = q + 9;
    let n = u32_at(buf, b + 28)? as usize;
    if n > 16 {
        return None;
    }
    let s = buf.get(b + 32..b + 32 + n)?;
    let compression = std::str::from_utf8(s).ok()?.to_string();
    if !matches!(compression.as_str(), "" | "zstd" | "lz4") {
        return None;
    }
    Some(ChunkHead {
        start: u64_at(buf, b)?,
        end: u64_at(buf, b + 8)?,
        uncompressed: u64_at(buf, b + 16)?,
        crc: u32_at(buf, b + 24)?,
        compression,
        compressed: u64_at(buf, b + 32 + n)?,
        data: b + 32 + n + 8,
    })
}

/// Decompress a whole chunk: exactly `expect` bytes or an error.
fn decompress(compression: &str, data: &[u8], expect: u64) -> Result<Vec<u8>, String> {
    let (out, err) = match compression {
        "" => (data.to_vec(), None),
        "zstd" => unzstd(data, expect, true),
        "lz4" => unlz4(data, expect, true),
        other => return Err(format!("unknown compression {other:?}")),
    };
    if let Some(e) = err {
        return Err(e);
    }
    if out.len() as u64 != expect {
        return Err(format!(
            "decompressed to {} bytes, header says {expect}",
            out.len()
        ));
    }
    Ok(out)
}

/// Decompress as much of a chunk's data as decodes (a chunk left open or
/// damaged): the bytes, and the error that stopped it before the end of the
/// input, if any (running out of input is not an error).
fn decompress_prefix(compression: &str, data: &[u8]) -> (Vec<u8>, Option<String>) {
    match compression {
        "" => (data.to_vec(), None),
        "zstd" => unzstd(data, MAX_CHUNK, false),
        "lz4" => unlz4(data, MAX_CHUNK, false),
        other => (Vec::new(), Some(format!("unknown compression {other:?}"))),
    }
}

fn unzstd(data: &[u8], cap: u64, whole: bool) -> (Vec<u8>, Option<String>) {
    use zstd::stream::raw::{Decoder, InBuffer, Operation, OutBuffer};
    let mut out = Vec::new();
    let mut dec = match Decoder::new() {
        Ok(d) => d,
        Err(e) => return (out, Some(format!("zstd: {e}"))),
    };
    let mut input = InBuffer::around(data);
    let mut block = vec![0u8; 1 << 20];
    loop {
        let before = input.pos();
        let mut o = OutBuffer::around(&mut block[..]);
        let r = dec.run(&mut input, &mut o);
        let produced = o.pos();
        out.extend_from_slice(&block[..produced]);
        if let Err(e) = r {
            let at = before;
            return (out, Some(format!("zstd at compressed byte {at}: {e}")));
        }
        if out.len() as u64 > cap {
            return (out, Some(format!("decompresses to more than {cap} bytes")));
        }
        if produced == 0 && input.pos() == before {
            break;
        }
    }
    if whole && input.pos() != data.len() {
        return (out, Some("zstd: trailing bytes after the frame".into()));
    }
    (out, None)
}

/// lz4 frames: an error after the last complete block is indistinguishable
/// from a cut frame, so prefix decoding keeps what came before it.
fn unlz4(data: &[u8], cap: u64, whole: bool) -> (Vec<u8>, Option<String>) {
    use std::io::Read;
    let mut out = Vec::new();
    let mut dec = match lz4::Decoder::new(data) {
        Ok(d) => d,
        Err(e) => return (out, Some(format!("lz4: {e}"))),
    };
    let mut block = vec![0u8; 1 << 16];
    loop {
        match dec.read(&mut block) {
            Ok(0) => break,
            Ok(n) => out.extend_from_slice(&block[..n]),
            Err(e) if whole => return (out, Some(format!("lz4: {e}"))),
            Err(_) => break,
        }
        if out.len() as u64 > cap {
            return (out, Some(format!("decompresses to more than {cap} bytes")));
        }
    }
    (out, None)
}

/// An attachment body whose lengths add up (`mcap::parse_record` slices
/// without checking that the CRC field fits).
fn attachment_ok(body: &[u8]) -> Result<(), String> {
    let s1 = u32_at(body, 16).ok_or("short")? as usize;
    let p = 20usize.checked_add(s1).ok_or("length")?;
    let s2 = u32_at(body, p).ok_or("short")? as usize;
    let p = p.checked_add(4 + s2).ok_or("length")?;
    let n = u64_at(body, p).ok_or("short")?;
    let end = usize::try_from(n)
        .ok()
        .and_then(|n| (p + 8).checked_add(n))
        .and_then(|e| e.checked_add(4))
        .ok_or("length")?;
    if end != body.len() {
        return Err(format!(
            "attachment lengths add up to {end} bytes, the record has {}",
            body.len()
        ));
    }
    let crc = u32_at(body, end - 4).ok_or("short")?;
    if crc != 0 && crc32fast::hash(&body[..end - 4]) != crc {
        return Err("attachment CRC mismatch".into());
    }
    Ok(())
}

/// Parse a non-chunk record body, with the checks `parse_record` lacks.
fn parse(op: u8, body: &[u8]) -> Result<Record<'_>, String> {
    if op == op::ATTACHMENT {
        attachment_ok(body)?;
    }
    // Records of fixed size: the `mcap` parser reads their fields and ignores
    // what follows, so a chunk whose opcode was flipped to the footer's
    // (0x06 ^ 0x04 = 0x02) would otherwise parse as a footer and end the walk.
    let fixed = match op {
        op::FOOTER => Some(20),
        op::DATA_END => Some(4),
        _ => None,
    };
    if let Some(n) = fixed.filter(|&n| n != body.len()) {
        return Err(format!(
            "a record of opcode {op:#04x} must be {n} bytes long, this one is {} (a damaged opcode or length?)",
            body.len()
        ));
    }
    mcap::parse_record(op, body).map_err(|e| e.to_string())
}

/// How far a definition can be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Trust {
    /// From a chunk that failed its CRC.
    Damaged,
    /// A top-level record (summary section) or an unverified chunk.
    Plain,
    /// From a chunk whose CRC matched.
    Verified,
}

type Schema = Arc<mcap::Schema<'static>>;

struct Pending {
    channel: u16,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
    verified: bool,
    offset: u64,
}

struct Scan<'a> {
    buf: &'a [u8],
    sink: McapSink,
    report: RecoverReport,
    schemas: HashMap<u16, (Trust, Schema)>,
    channels: HashMap<u16, (Trust, mcap::records::Channel)>,
    resolved: HashMap<u16, Arc<mcap::Channel<'static>>>,
    from_damaged: HashSet<u16>,
    pending: Vec<Pending>,
}

/// The records found inside one decompressed chunk.
struct Inner {
    messages: u64,
    /// Offset in the decompressed data where framing stopped (if not at the end).
    torn: Option<usize>,
}

impl<'a> Scan<'a> {
    fn new(buf: &'a [u8], sink: McapSink) -> Self {
        Self {
            buf,
            sink,
            report: RecoverReport::default(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            resolved: HashMap::new(),
            from_damaged: HashSet::new(),
            pending: Vec::new(),
        }
    }

    fn drop(
        &mut self,
        offset: usize,
        bytes: usize,
        reason: DropReason,
        messages: u64,
        detail: String,
    ) {
        self.report.dropped.push(Dropped {
            offset: offset as u64,
            bytes: bytes as u64,
            reason,
            messages,
            detail,
        });
    }

    fn run(&mut self) -> Result<(), RecorderError> {
        let buf = self.buf;
        let mut pos = 8usize;
        if &buf[..8] != MAGIC {
            self.drop(0, 8, DropReason::Unreadable, 0, "damaged magic".into());
        }
        loop {
            match frame_at(buf, pos) {
                Frame::Eof => break,
                Frame::Short => {
                    self.drop(
                        pos,
                        buf.len() - pos,
                        DropReason::TornTail,
                        0,
                        "incomplete record header at the end".into(),
                    );
                    break;
                }
                Frame::Invalid => pos = self.skip_damaged(pos, "unknown opcode"),
                Frame::OpenChunk => {
                    if self.open_chunk(pos)? {
                        break;
                    }
                    pos = self.skip_damaged(pos, "open chunk with an unreadable header");
                }
                Frame::PastEnd { op } => {
                    if op == op::CHUNK && self.truncated_chunk(pos)? {
                        break;
                    }
                    if op == op::CHUNK {
                        if let Some(next) = self.chunk_by_header(pos)? {
                            pos = next;
                            continue;
                        }
                    }
                    let next = resync(buf, pos + 1);
                    if next >= buf.len() {
                        self.drop(
                            pos,
                            buf.len() - pos,
                            DropReason::TornTail,
                            0,
                            format!("record (opcode {op:#04x}) cut off by the end of the file"),
                        );
                        break;
                    }
                    self.drop(
                        pos,
                        next - pos,
                        DropReason::Unreadable,
                        0,
                        format!(
                            "record (opcode {op:#04x}) whose length runs past the end of the file"
                        ),
                    );
                    pos = next;
                }
                Frame::Whole { op: op::CHUNK, end } => match self.closed_chunk(pos, end)? {
                    Ok(next) => pos = next,
                    Err((reason, messages, detail)) => {
                        let next = next_after(buf, pos, end);
                        self.drop(pos, next - pos, reason, messages, detail);
                        pos = next;
                    }
                },
                Frame::Whole { op, end } if !followed_well(buf, end) => {
                    // A damaged length that happens to frame a parsable body.
                    let next = resync(buf, pos + 1);
                    self.drop(
                        pos,
                        next - pos,
                        DropReason::BadRecord,
                        0,
                        format!("record (opcode {op:#04x}) whose length leads to no valid record"),
                    );
                    pos = next;
                }
                Frame::Whole { op, end } => match self.top_level(op, pos, end)? {
                    Ok(true) => break, // footer
                    Ok(false) => pos = end,
                    Err(detail) => {
                        let next = next_after(buf, pos, end);
                        self.drop(
                            pos,
                            next - pos,
                            DropReason::BadRecord,
                            0,
                            format!("record (opcode {op:#04x}): {detail}"),
                        );
                        pos = next;
                    }
                },
            }
        }
        self.flush_pending()
    }

    /// Resync after unreadable bytes at `pos`; returns the next offset.
    fn skip_damaged(&mut self, pos: usize, what: &str) -> usize {
        let next = resync(self.buf, pos + 1);
        self.drop(pos, next - pos, DropReason::Unreadable, 0, what.to_string());
        next
    }

    /// A top-level record; `Ok(true)` at the footer.
    fn top_level(
        &mut self,
        op: u8,
        pos: usize,
        end: usize,
    ) -> Result<Result<bool, String>, RecorderError> {
        let body = &self.buf[pos + 9..end];
        let rec = match parse(op, body) {
            Ok(r) => r,
            Err(e) => return Ok(Err(e)),
        };
        match rec {
            Record::Footer(_) => {
                // The footer is the last record: only the magic may follow.
                let rest = &self.buf[end..];
                if rest.len() > MAGIC.len() || !MAGIC.starts_with(rest) {
                    return Ok(Err(format!(
                        "a footer with {} bytes after it that are not the closing magic",
                        rest.len()
                    )));
                }
                if rest.len() < MAGIC.len() {
                    self.drop(
                        end,
                        rest.len(),
                        DropReason::TornTail,
                        0,
                        "closing magic cut off by the end of the file".into(),
                    );
                }
                self.report.finished = true;
                return Ok(Ok(true));
            }
            Record::DataEnd(d) if d.data_section_crc != 0 => {
                let ok = crc32fast::hash(&self.buf[..pos]) == d.data_section_crc;
                self.report.data_section_crc = Some(ok);
            }
            Record::Metadata(m) => {
                if m.name == RECOVERY_METADATA
                    && m.metadata.get("clean").map(String::as_str) == Some("false")
                {
                    self.report.earlier_recovery_unclean = true;
                }
                self.sink.write_metadata(&m.name, m.metadata)?;
                self.report.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                self.sink.attach(&header.name, &header.media_type, &data)?;
                self.report.attachments += 1;
            }
            rec => self.definition_or_message(rec, Trust::Plain, pos)?,
        }
        Ok(Ok(false))
    }

    fn definition_or_message(
        &mut self,
        rec: Record<'_>,
        trust: Trust,
        offset: usize,
    ) -> Result<(), RecorderError> {
        match rec {
            Record::Schema { header, data } => {
                let better = self.schemas.get(&header.id).is_none_or(|(t, _)| *t < trust);
                if better {
                    let s = mcap::Schema {
                        id: header.id,
                        name: header.name,
                        encoding: header.encoding,
                        data: Cow::Owned(data.into_owned()),
                    };
                    self.schemas.insert(header.id, (trust, Arc::new(s)));
                }
            }
            Record::Channel(c) => {
                let better = self.channels.get(&c.id).is_none_or(|(t, _)| *t < trust);
                if better {
                    self.resolved.remove(&c.id);
                    self.channels.insert(c.id, (trust, c));
                }
            }
            Record::Message { header, data } if trust > Trust::Damaged => {
                let p = Pending {
                    channel: header.channel_id,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: Vec::new(),
                    verified: trust == Trust::Verified,
                    offset: offset as u64,
                };
                if !self.write_message(&p, &data)? {
                    self.pending.push(Pending {
                        data: data.into_owned(),
                        ..p
                    });
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn channel(&mut self, id: u16) -> Option<Arc<mcap::Channel<'static>>> {
        if let Some(c) = self.resolved.get(&id) {
            return Some(c.clone());
        }
        let (trust, c) = self.channels.get(&id)?;
        let mut worst = *trust;
        let schema = if c.schema_id == 0 {
            None
        } else {
            let (t, s) = self.schemas.get(&c.schema_id)?;
            worst = worst.min(*t);
            Some(s.clone())
        };
        if worst == Trust::Damaged {
            self.from_damaged.insert(id);
        }
        let ch = Arc::new(mcap::Channel {
            id,
            topic: c.topic.clone(),
            schema,
            message_encoding: c.message_encoding.clone(),
            metadata: c.metadata.clone(),
        });
        self.resolved.insert(id, ch.clone());
        Some(ch)
    }

    /// Write one message; false when its channel is not known (yet).
    fn write_message(&mut self, p: &Pending, data: &[u8]) -> Result<bool, RecorderError> {
        let Some(channel) = self.channel(p.channel) else {
            return Ok(false);
        };
        let m = mcap::Message {
            channel,
            sequence: p.sequence,
            log_time: p.log_time,
            publish_time: p.publish_time,
            data: Cow::Borrowed(data),
        };
        self.sink.copy_message(&m)?;
        self.report.messages += 1;
        if p.verified {
            self.report.verified_messages += 1;
        } else {
            self.report.unverified_messages += 1;
        }
        Ok(true)
    }

    fn flush_pending(&mut self) -> Result<(), RecorderError> {
        for p in std::mem::take(&mut self.pending) {
            if !self.write_message(&p, &p.data)? {
                self.drop(
                    p.offset as usize,
                    p.data.len(),
                    DropReason::UnknownChannel,
                    1,
                    format!(
                        "message on channel {} (sequence {}), defined nowhere readable",
                        p.channel, p.sequence
                    ),
                );
            }
        }
        let mut ids: Vec<u16> = self.from_damaged.iter().copied().collect();
        ids.sort_unstable();
        self.report.channels_from_damaged_chunks = ids;
        Ok(())
    }

    /// Walk the records of a decompressed chunk.
    fn inner(&mut self, data: &[u8], trust: Trust, offset: usize) -> Result<Inner, RecorderError> {
        let mut p = 0usize;
        let mut n = 0;
        while p < data.len() {
            let whole = u64_at(data, p + 1)
                .and_then(|l| usize::try_from(l).ok())
                .and_then(|l| (p + 9).checked_add(l))
                .filter(|&e| e <= data.len());
            let Some(end) = whole else {
                return Ok(Inner {
                    messages: n,
                    torn: Some(p),
                });
            };
            let op = data[p];
            let Ok(rec) = parse(op, &data[p + 9..end]) else {
                return Ok(Inner {
                    messages: n,
                    torn: Some(p),
                });
            };
            if matches!(rec, Record::Message { .. }) {
                n += 1;
            }
            self.definition_or_message(rec, trust, offset)?;
            p = end;
        }
        Ok(Inner {
            messages: n,
            torn: None,
        })
    }

    /// A chunk whose record length is damaged but whose header's compressed
    /// size frames data that passes the CRC: kept (verified), the damaged
    /// length reported. Returns where the chunk really ends.
    fn chunk_by_header(&mut self, pos: usize) -> Result<Option<usize>, RecorderError> {
        let Some(h) = chunk_head(self.buf, pos) else {
            return Ok(None);
        };
        let end = usize::try_from(h.compressed)
            .ok()
            .and_then(|c| h.data.checked_add(c));
        let Some(end) = end.filter(|&e| e <= self.buf.len()) else {
            return Ok(None);
        };
        if h.crc == 0 || h.uncompressed > MAX_CHUNK {
            return Ok(None);
        }
        let data = &self.buf[h.data..end];
        let Ok(out) = decompress(&h.compression, data, h.uncompressed) else {
            return Ok(None);
        };
        if crc32fast::hash(&out) != h.crc {
            return Ok(None);
        }
        self.inner(&out, Trust::Verified, pos)?;
        self.report.chunks_verified += 1;
        self.drop(
            pos + 1,
            8,
            DropReason::ChunkHeader,
            0,
            "chunk record length damaged; its contents pass their CRC and are kept".into(),
        );
        Ok(Some(end))
    }

    /// A chunk whose record fits in the file: `Ok(next offset)`, or
    /// `Err((reason, messages, detail))` when dropped.
    fn closed_chunk(
        &mut self,
        pos: usize,
        end: usize,
    ) -> Result<Result<usize, (DropReason, u64, String)>, RecorderError> {
        let Some(h) = chunk_head(self.buf, pos) else {
            return Ok(Err((
                DropReason::ChunkHeader,
                0,
                "unreadable chunk header".into(),
            )));
        };
        let data_end = (h.data as u64).checked_add(h.compressed);
        if data_end != Some(end as u64) || h.uncompressed > MAX_CHUNK {
            if let Some(next) = self.chunk_by_header(pos)? {
                return Ok(Ok(next));
            }
            return Ok(Err((
                DropReason::ChunkHeader,
                0,
                format!(
                    "chunk lengths do not add up (record ends at {end}, compressed size {})",
                    h.compressed
                ),
            )));
        }
        let times = format!(
            "log time {:.6}..{:.6} s",
            h.start as f64 * 1e-9,
            h.end as f64 * 1e-9
        );
        let data = &self.buf[h.data..end];
        let out = match decompress(&h.compression, data, h.uncompressed) {
            Ok(o) => o,
            Err(e) => {
                // What the damaged data still frames: counted for the report,
                // its definitions kept as a last resort, no message.
                let (prefix, _) = decompress_prefix(&h.compression, data);
                let lost = count_messages(&prefix);
                self.inner(&prefix, Trust::Damaged, pos)?;
                return Ok(Err((
                    DropReason::ChunkDecompress,
                    lost,
                    format!("{e}; at least {lost} messages dropped ({times})"),
                )));
            }
        };
        let trust = if h.crc == 0 {
            Trust::Plain
        } else {
            Trust::Verified
        };
        if h.crc != 0 {
            let got = crc32fast::hash(&out);
            if got != h.crc {
                // Its definitions are kept only as a last resort; no message.
                let lost = count_messages(&out);
                self.inner(&out, Trust::Damaged, pos)?;
                return Ok(Err((
                    DropReason::ChunkCrc,
                    lost,
                    format!(
                        "CRC {got:#010x}, header says {:#010x}; {lost} messages dropped ({times})",
                        h.crc
                    ),
                )));
            }
        }
        let inner = self.inner(&out, trust, pos)?;
        if trust == Trust::Verified {
            self.report.chunks_verified += 1;
        }
        if let Some(t) = inner.torn {
            self.drop(
                pos,
                end - pos,
                DropReason::BadRecord,
                0,
                format!("chunk records end unframed at {t} of {} bytes", out.len()),
            );
        }
        Ok(Ok(end))
    }

    /// The chunk a killed writer left open; true when it was read to the end of the file.
    fn open_chunk(&mut self, pos: usize) -> Result<bool, RecorderError> {
        let Some(h) = chunk_head(self.buf, pos) else {
            return Ok(false);
        };
        if h.compressed != u64::MAX || h.uncompressed != u64::MAX {
            return Ok(false);
        }
        self.report.open_chunk = Some(pos as u64);
        self.prefix_chunk(pos, &h, "open chunk")?;
        Ok(true)
    }

    /// A closed chunk cut off by the end of the file (consistent header).
    fn truncated_chunk(&mut self, pos: usize) -> Result<bool, RecorderError> {
        let Some(h) = chunk_head(self.buf, pos) else {
            return Ok(false);
        };
        let len = u64_at(self.buf, pos + 1).unwrap_or(0);
        let framed = ((h.data - pos - 9) as u64).checked_add(h.compressed);
        if framed != Some(len) || h.uncompressed > MAX_CHUNK {
            return Ok(false);
        }
        self.prefix_chunk(pos, &h, "chunk cut off by the end of the file")?;
        Ok(true)
    }

    /// Keep the complete messages of a chunk that runs to the end of the file.
    fn prefix_chunk(&mut self, pos: usize, h: &ChunkHead, what: &str) -> Result<(), RecorderError> {
        let data = &self.buf[h.data.min(self.buf.len())..];
        let (out, err) = decompress_prefix(&h.compression, data);
        let inner = self.inner(&out, Trust::Plain, pos)?;
        let tail = self.buf.len() - pos;
        match err {
            Some(e) => self.drop(
                pos,
                tail,
                DropReason::ChunkDecompress,
                0,
                format!(
                    "{what}: {e}; the {} complete messages before it are kept (unverified), the rest is lost",
                    inner.messages
                ),
            ),
            None => {
                let torn = inner.torn.map(|t| out.len() - t).unwrap_or(0);
                self.drop(pos, tail, DropReason::TornTail, 0, format!("{what}: {} complete messages kept (unverified), {torn} decompressed bytes of an incomplete record at its end", inner.messages));
            }
        }
        Ok(())
    }
}

/// Messages framed in decompressed chunk data (for reporting a drop).
fn count_messages(data: &[u8]) -> u64 {
    let mut p = 0usize;
    let mut n = 0;
    while let (Some(&op), Some(len)) = (data.get(p), u64_at(data, p + 1)) {
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|l| (p + 9).checked_add(l))
        else {
            break;
        };
        if end > data.len() {
            break;
        }
        n += u64::from(op == op::MESSAGE);
        p = end;
    }
    n
}

/// After a dropped record at `pos` whose framing says it ends at `end`: go on
/// there if a plausible record starts there, else resync.
fn next_after(buf: &[u8], pos: usize, end: usize) -> usize {
    if end > pos && plausible(buf, end) {
        end
    } else {
        resync(buf, pos + 1)
    }
}

/// The first offset ≥ `from` where a plausible record starts (or the end).
fn resync(buf: &[u8], from: usize) -> usize {
    (from..buf.len())
        .find(|&q| plausible(buf, q))
        .unwrap_or(buf.len())
}

/// Does a valid record start at `q`? Cheap checks first; a chunk must pass
/// its CRC, any other record must parse and be followed by a valid framing.
fn plausible(buf: &[u8], q: usize) -> bool {
    match frame_at(buf, q) {
        Frame::Eof => true,
        Frame::OpenChunk => chunk_head(buf, q)
            .is_some_and(|h| h.compressed == u64::MAX && h.uncompressed == u64::MAX),
        Frame::Whole { op: op::CHUNK, end } => {
            let Some(h) = chunk_head(buf, q) else {
                return false;
            };
            if (h.data as u64).checked_add(h.compressed) != Some(end as u64)
                || h.uncompressed > MAX_CHUNK
                || h.crc == 0
            {
                return false;
            }
            decompress(&h.compression, &buf[h.data..end], h.uncompressed)
                .is_ok_and(|o| crc32fast::hash(&o) == h.crc)
        }
        Frame::Whole { op, end } => parse(op, &buf[q + 9..end]).is_ok() && followed_well(buf, end),
        _ => false,
    }
}

/// Does a record (or the end of the file, or a torn header) follow at `end`?
fn followed_well(buf: &[u8], end: usize) -> bool {
    matches!(
        frame_at(buf, end),
        Frame::Eof
            | Frame::Short
            | Frame::OpenChunk
            | Frame::Whole { .. }
            | Frame::PastEnd { op: op::CHUNK }
    )
}
