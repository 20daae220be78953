//! What `recover` kept, dropped and could not verify.

use std::collections::BTreeMap;
use std::path::PathBuf;

/// Why bytes of the input did not make it into the output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[non_exhaustive]
pub enum DropReason {
    /// A chunk whose uncompressed CRC does not match its contents.
    ChunkCrc,
    /// A chunk whose data does not decompress to its stated size.
    ChunkDecompress,
    /// A chunk header that cannot be read (compression, lengths).
    ChunkHeader,
    /// Bytes between records that frame no valid record (skipped to resync).
    Unreadable,
    /// A record whose framing is intact but whose body is invalid
    /// (e.g. an attachment whose CRC fails).
    BadRecord,
    /// A message whose channel is defined nowhere readable.
    UnknownChannel,
    /// The incomplete record at the very end (cut off by the kill): expected
    /// after a writer died, not damage.
    TornTail,
}

impl DropReason {
    /// Short name used in reports and the recovery metadata.
    pub fn name(self) -> &'static str {
        match self {
            DropReason::ChunkCrc => "chunk_crc_mismatch",
            DropReason::ChunkDecompress => "chunk_decompress_failed",
            DropReason::ChunkHeader => "chunk_header_invalid",
            DropReason::Unreadable => "unreadable_bytes",
            DropReason::BadRecord => "invalid_record",
            DropReason::UnknownChannel => "unknown_channel",
            DropReason::TornTail => "torn_tail",
        }
    }

    /// True for real damage (everything but the torn tail of a killed writer).
    pub fn is_damage(self) -> bool {
        self != DropReason::TornTail
    }
}

/// One region (or message) that was dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dropped {
    /// Byte offset in the input.
    pub offset: u64,
    /// Bytes of the input concerned.
    pub bytes: u64,
    /// Why.
    pub reason: DropReason,
    /// Complete messages lost with it, as far as they could be counted.
    pub messages: u64,
    /// Human-readable detail.
    pub detail: String,
}

/// What `recover` did.
#[derive(Debug, Clone, Default)]
pub struct RecoverReport {
    /// The input file.
    pub input: PathBuf,
    /// The file written.
    pub output: PathBuf,
    /// Messages written.
    pub messages: u64,
    /// Of those, messages whose chunk CRC was checked and matched.
    pub verified_messages: u64,
    /// Of those, messages that carried no CRC to check (the chunk left open by
    /// a killed writer, or a chunk written without CRC).
    pub unverified_messages: u64,
    /// Metadata records copied.
    pub metadata: u64,
    /// Attachments copied (their CRC checked when present).
    pub attachments: u64,
    /// Chunks whose CRC matched.
    pub chunks_verified: u64,
    /// Byte offset of the chunk left open by a killed writer.
    pub open_chunk: Option<u64>,
    /// The input had its footer (the writer finished it).
    pub finished: bool,
    /// `Some(matched)` when the input's data-section CRC could be checked.
    pub data_section_crc: Option<bool>,
    /// Channels whose definition was taken from a chunk that failed its CRC
    /// (no intact copy anywhere): their messages are intact, their topic and
    /// schema are not verified.
    pub channels_from_damaged_chunks: Vec<u16>,
    /// Everything dropped, in file order.
    pub dropped: Vec<Dropped>,
    /// The input was itself a recovered file whose recovery was not clean.
    pub earlier_recovery_unclean: bool,
}

impl RecoverReport {
    /// True when something was damaged: dropped data, a failed data-section
    /// CRC, unverified channel definitions, or an earlier unclean recovery.
    pub fn damaged(&self) -> bool {
        self.dropped.iter().any(|d| d.reason.is_damage())
            || self.data_section_crc == Some(false)
            || !self.channels_from_damaged_chunks.is_empty()
            || self.earlier_recovery_unclean
    }

    /// Messages known to be lost.
    pub fn dropped_messages(&self) -> u64 {
        self.dropped.iter().map(|d| d.messages).sum()
    }

    /// Per reason: `(regions, bytes, messages)`.
    pub fn by_reason(&self) -> BTreeMap<&'static str, (u64, u64, u64)> {
        let mut m = BTreeMap::new();
        for d in &self.dropped {
            let e = m.entry(d.reason.name()).or_insert((0, 0, 0));
            e.0 += 1;
            e.1 += d.bytes;
            e.2 += d.messages;
        }
        m
    }

    /// The [`super::RECOVERY_METADATA`] record written into the output.
    pub fn metadata_record(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_string(), v);
        };
        put("source", self.input.display().to_string());
        put("clean", (!self.damaged()).to_string());
        put("messages", self.messages.to_string());
        put("verified_messages", self.verified_messages.to_string());
        put("unverified_messages", self.unverified_messages.to_string());
        put("dropped_messages", self.dropped_messages().to_string());
        put("source_finished", self.finished.to_string());
        put(
            "data_section_crc",
            match self.data_section_crc {
                Some(true) => "ok".into(),
                Some(false) => "mismatch".into(),
                None => "unavailable".into(),
            },
        );
        if let Some(o) = self.open_chunk {
            put("open_chunk_offset", o.to_string());
        }
        let reasons: Vec<String> = self
            .by_reason()
            .iter()
            .map(|(r, (n, b, msgs))| format!("{r}: {n} regions, {b} bytes, {msgs} messages"))
            .collect();
        put("dropped", reasons.join("; "));
        let offsets: Vec<String> = self
            .dropped
            .iter()
            .take(64)
            .map(|d| format!("{}+{} {}", d.offset, d.bytes, d.reason.name()))
            .collect();
        put("dropped_at", offsets.join(", "));
        if !self.channels_from_damaged_chunks.is_empty() {
            put(
                "channels_from_damaged_chunks",
                format!("{:?}", self.channels_from_damaged_chunks),
            );
        }
        if self.earlier_recovery_unclean {
            put("earlier_recovery_unclean", "true".into());
        }
        put("recorder_version", env!("CARGO_PKG_VERSION").into());
        m
    }

    /// The report as lines for a terminal.
    pub fn lines(&self) -> Vec<String> {
        let mut v = vec![format!(
            "recovered {} messages ({} verified by their chunk CRC, {} unverified), {} metadata, {} attachments -> {}",
            self.messages,
            self.verified_messages,
            self.unverified_messages,
            self.metadata,
            self.attachments,
            self.output.display()
        )];
        if let Some(o) = self.open_chunk {
            v.push(format!(
                "the writer was killed: its last chunk (byte {o}) was still open; its complete messages are kept but carry no CRC (unverified)"
            ));
        }
        v.push(format!(
            "input finished: {}; data-section CRC (covers metadata, which has no CRC of its own): {}",
            if self.finished { "yes" } else { "no" },
            match self.data_section_crc {
                Some(true) => "ok",
                Some(false) => "MISMATCH",
                None => "unavailable",
            }
        ));
        for (r, (n, b, msgs)) in self.by_reason() {
            v.push(format!(
                "dropped ({r}): {n} region(s), {b} bytes, {msgs} complete messages"
            ));
        }
        for d in &self.dropped {
            v.push(format!(
                "  at byte {} (+{} bytes) {}: {}",
                d.offset,
                d.bytes,
                d.reason.name(),
                d.detail
            ));
        }
        if !self.channels_from_damaged_chunks.is_empty() {
            v.push(format!(
                "channel definitions {:?} come from a chunk that failed its CRC (topic and schema unverified)",
                self.channels_from_damaged_chunks
            ));
        }
        if self.earlier_recovery_unclean {
            v.push("the input is itself a recovery that had dropped data".into());
        }
        v
    }
}
