//! A minimal MCAP record walker for the tests, written from the MCAP spec and
//! independent of the `mcap` crate and of `recorder::recover`: it frames the
//! top-level records, stream-decompresses every chunk (closed or still open,
//! length fields at the writer's placeholder `u64::MAX`) with the `zstd`
//! crate's raw decoder, and keeps every message record that is complete in the
//! decompressed bytes.
#![allow(dead_code)]

use std::collections::HashMap;

/// One complete message found on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Msg {
    pub topic: String,
    pub sequence: u32,
    pub log_time: u64,
    pub data: Vec<u8>,
    /// Byte offset of the chunk it was found in.
    pub chunk: usize,
}

/// What the walk found.
#[derive(Debug, Default)]
pub struct Walk {
    pub messages: Vec<Msg>,
    /// Chunks with real length fields.
    pub closed_chunks: usize,
    /// Messages found in a chunk still open (placeholder lengths).
    pub open_chunk_messages: usize,
    /// True when the file ends inside a chunk whose length is `u64::MAX`.
    pub ends_in_open_chunk: bool,
    pub footer: bool,
    /// Every chunk, in file order.
    pub chunks: Vec<Chunk>,
}

/// Where a chunk lies in the file.
#[derive(Debug, Clone, Copy)]
pub struct Chunk {
    /// Offset of its opcode.
    pub offset: usize,
    /// Offset of its compressed data.
    pub data: usize,
    /// Compressed size from its header (`u64::MAX` as usize when open).
    pub compressed: usize,
}

/// The layout a writer killed with -9 leaves, made from a finished file: the
/// last chunk's length fields back at the placeholder `u64::MAX` (as
/// `mcap::Writer` writes them before the chunk is closed) and the file cut
/// `keep` of the way through its compressed data.
pub fn killed_layout(file: &[u8], keep: f64) -> Vec<u8> {
    let w = walk(file);
    let c = *w.chunks.last().expect("a chunk");
    let mut b = file[..c.data + (c.compressed as f64 * keep) as usize].to_vec();
    b[c.offset + 1..c.offset + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    let h = c.offset + 9;
    b[h + 16..h + 24].copy_from_slice(&u64::MAX.to_le_bytes()); // uncompressed size
    b[h + 24..h + 28].copy_from_slice(&u32::MAX.to_le_bytes()); // uncompressed crc
    b[c.data - 8..c.data].copy_from_slice(&u64::MAX.to_le_bytes()); // compressed size
    b
}

fn u16le(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}
fn u32le(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}
fn u64le(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}
fn string(b: &[u8], at: usize) -> Option<(String, usize)> {
    let n = u32le(b, at)? as usize;
    let s = b.get(at + 4..at + 4 + n)?;
    Some((String::from_utf8_lossy(s).into_owned(), at + 4 + n))
}

/// Stream-decompress as much of `data` as decodes (a truncated zstd frame
/// gives the bytes of its complete blocks).
fn unzstd_prefix(data: &[u8]) -> Vec<u8> {
    use zstd::stream::raw::{Decoder, InBuffer, Operation, OutBuffer};
    let mut dec = Decoder::new().expect("zstd decoder");
    let mut out = Vec::new();
    let mut input = InBuffer::around(data);
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let mut o = OutBuffer::around(&mut buf[..]);
        let before = input.pos();
        match dec.run(&mut input, &mut o) {
            Ok(_) => {}
            Err(_) => break,
        }
        let produced = o.pos();
        out.extend_from_slice(&buf[..produced]);
        if produced == 0 && input.pos() == before {
            break;
        }
    }
    out
}

/// Walk the records inside a chunk; returns the number of messages.
fn inner(
    records: &[u8],
    chunk: usize,
    channels: &mut HashMap<u16, String>,
    out: &mut Vec<Msg>,
) -> usize {
    let mut p = 0usize;
    let mut n = 0;
    while let (Some(&op), Some(len)) = (records.get(p), u64le(records, p + 1)) {
        let start = p + 9;
        let Some(end) = start.checked_add(len as usize) else {
            break;
        };
        let Some(body) = records.get(start..end) else {
            break;
        }; // incomplete: cut by the kill
        match op {
            0x04 => {
                if let (Some(id), Some((topic, _))) = (u16le(body, 0), string(body, 4)) {
                    channels.insert(id, topic);
                }
            }
            0x05 => {
                let ch = u16le(body, 0).expect("message channel");
                out.push(Msg {
                    topic: channels.get(&ch).cloned().unwrap_or_default(),
                    sequence: u32le(body, 2).expect("sequence"),
                    log_time: u64le(body, 6).expect("log time"),
                    data: body[22..].to_vec(),
                    chunk,
                });
                n += 1;
            }
            _ => {}
        }
        p = end;
    }
    n
}

/// Walk a whole file (zstd chunks only, as the recorder writes them).
pub fn walk(file: &[u8]) -> Walk {
    assert_eq!(&file[..8], b"\x89MCAP0\r\n", "MCAP magic");
    let mut w = Walk::default();
    let mut channels = HashMap::new();
    let mut p = 8usize;
    while let (Some(&op), Some(len)) = (file.get(p), u64le(file, p + 1)) {
        let body_start = p + 9;
        if op == 0x06 {
            // start, end, uncompressed size, uncompressed crc, compression, compressed size
            let (comp, after) = string(file, body_start + 28).expect("chunk compression");
            let csize = u64le(file, after).expect("compressed size");
            let data = &file[(after + 8).min(file.len())..];
            let open = len == u64::MAX;
            let data = if open {
                data
            } else {
                &data[..(csize as usize).min(data.len())]
            };
            assert_eq!(comp, "zstd");
            let n = inner(&unzstd_prefix(data), p, &mut channels, &mut w.messages);
            w.chunks.push(Chunk {
                offset: p,
                data: after + 8,
                compressed: csize as usize,
            });
            if open {
                w.open_chunk_messages += n;
                w.ends_in_open_chunk = true;
                break;
            }
            w.closed_chunks += 1;
        }
        if op == 0x02 {
            w.footer = true;
            break;
        }
        if len == u64::MAX {
            break;
        }
        p = body_start + len as usize;
    }
    w
}

/// Messages on `topic`.
pub fn on<'a>(w: &'a Walk, topic: &'a str) -> impl Iterator<Item = &'a Msg> + 'a {
    w.messages.iter().filter(move |m| m.topic == topic)
}
