//! Read back an MCAP file written by the recorder.

use mcap::records::Record;
use recorder::foxglove::parse_point_cloud;
use sph_wire::{FtleRecord, ParticleRecord};
use std::collections::BTreeMap;
use std::path::Path;

/// One recorded message of a point-cloud topic.
#[derive(Debug, Clone)]
pub struct Recorded<R> {
    /// Log time (ns) = simulation time.
    pub log_time: u64,
    /// The records.
    pub records: Vec<R>,
}

/// Everything in a recording, decoded.
#[derive(Debug, Default)]
pub struct Recording {
    /// `/particles` messages in file order.
    pub particles: Vec<Recorded<ParticleRecord>>,
    /// `/ftle/backward` messages.
    pub backward: Vec<Recorded<FtleRecord>>,
    /// `/ftle/forward` messages.
    pub forward: Vec<Recorded<FtleRecord>>,
    /// `/frame_headers` JSON texts.
    pub headers: Vec<String>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachment names.
    pub attachments: Vec<String>,
    /// True when the file has a summary section (finished, indexed).
    pub indexed: bool,
}

/// A numeric field of a header JSON line (as the recorder writes it).
pub fn json_field(json: &str, key: &str) -> Option<f64> {
    let pat = format!("\"{key}\":");
    let start = json.find(&pat)? + pat.len();
    let rest = &json[start..];
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    rest[..end].trim().parse().ok()
}

/// Read and decode `path`; panics with a message when the file is not valid MCAP.
pub fn read(path: &Path) -> Recording {
    let buf = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut rec = Recording {
        indexed: matches!(mcap::Summary::read(&buf), Ok(Some(_))),
        ..Default::default()
    };
    for r in mcap::read::LinearReader::new(&buf).expect("mcap header") {
        match r.expect("valid mcap record") {
            Record::Metadata(m) => {
                rec.metadata.insert(m.name, m.metadata);
            }
            Record::Attachment { header, .. } => rec.attachments.push(header.name),
            _ => {}
        }
    }
    for m in mcap::MessageStream::new(&buf).expect("mcap header") {
        let m = m.expect("valid mcap message");
        let topic = m.channel.topic.as_str();
        if topic == recorder::TOPIC_HEADERS {
            rec.headers
                .push(String::from_utf8_lossy(&m.data).into_owned());
            continue;
        }
        let (stride, data) = parse_point_cloud(&m.data).expect("foxglove.PointCloud message");
        match topic {
            recorder::TOPIC_PARTICLES => {
                assert_eq!(stride as usize, std::mem::size_of::<ParticleRecord>());
                rec.particles.push(Recorded {
                    log_time: m.log_time,
                    records: ParticleRecord::from_bytes(data).expect("whole records"),
                });
            }
            recorder::TOPIC_FTLE_BACKWARD | recorder::TOPIC_FTLE_FORWARD => {
                assert_eq!(stride as usize, std::mem::size_of::<FtleRecord>());
                let r = Recorded {
                    log_time: m.log_time,
                    records: FtleRecord::from_bytes(data).expect("whole records"),
                };
                if topic == recorder::TOPIC_FTLE_BACKWARD {
                    rec.backward.push(r);
                } else {
                    rec.forward.push(r);
                }
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    rec
}

/// FNV-1a (64 bit) over bytes, continuing from `h` (start with [`FNV_OFFSET`]).
pub fn fnv1a(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// FNV-1a's offset basis.
pub const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// Per point-cloud topic: the number of messages and one FNV-1a hash over their
/// record bytes (the PointCloud `data` field, which is the wire records
/// unchanged) and log times, in file order. The frame-header JSON is left out:
/// it carries wall-clock figures.
pub fn payload_hashes(path: &Path) -> BTreeMap<String, (usize, u64)> {
    let buf = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out: BTreeMap<String, (usize, u64)> = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).expect("mcap header") {
        let m = m.expect("valid mcap message");
        if m.channel.topic == recorder::TOPIC_HEADERS {
            continue;
        }
        let (_, data) = parse_point_cloud(&m.data).expect("foxglove.PointCloud message");
        let e = out
            .entry(m.channel.topic.clone())
            .or_insert((0, FNV_OFFSET));
        e.0 += 1;
        e.1 = fnv1a(e.1, &m.log_time.to_le_bytes());
        e.1 = fnv1a(e.1, data);
    }
    out
}
