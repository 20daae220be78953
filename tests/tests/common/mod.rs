//! Shared by the end-to-end tests that compare whole recordings: a file's
//! particle and FTLE frames by index, with their headers, read back through
//! replay's reader.

use sph_replay::{Event, RecordingReader};
use sph_wire::{FrameHeader, FtleRecord, ParticleRecord};
use std::collections::BTreeMap;
use std::path::Path;

/// Frames by index, each with its header.
pub type Frames<R> = BTreeMap<u64, (FrameHeader, Vec<R>)>;

/// What a recording holds, run id cleared (two runs of the same scene
/// differ in it only).
#[derive(Default, Debug)]
pub struct Recording {
    pub particles: Frames<ParticleRecord>,
    pub backward: Frames<FtleRecord>,
    pub forward: Frames<FtleRecord>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// Read the whole file.
pub fn read(path: &Path) -> Recording {
    let mut r = RecordingReader::open(path).expect("open");
    let mut rec = Recording::default();
    while let Some(ev) = r.next_event().expect("read") {
        match ev {
            Event::Particles(mut f) => {
                f.header.run_id = 0;
                rec.particles.insert(f.header.index, (f.header, f.records));
            }
            Event::Ftle { topic, mut frame } => {
                frame.header.run_id = 0;
                let to = match topic.as_str() {
                    "/ftle/backward" => &mut rec.backward,
                    "/ftle/forward" => &mut rec.forward,
                    _ => continue,
                };
                to.insert(frame.header.index, (frame.header, frame.records));
            }
            Event::Metadata { name, metadata } => {
                rec.metadata.insert(name, metadata);
            }
            _ => {}
        }
    }
    rec
}
