//! Shared by the end-to-end tests that compare whole recordings: a small
//! scene, and a file's particle and FTLE frames by index, with their
//! headers, read back through replay's reader.

use sph_replay::{Event, RecordingReader};
use sph_wire::{FrameHeader, FtleRecord, ParticleRecord};
use std::collections::BTreeMap;
use std::path::Path;

/// The shipped SPHinXsys dam break (its shifting flags the free surface) at
/// Δx = 0.05 (800 particles), a frame every 0.1 s, to `end`.
pub fn small_dam_break(end: f64) -> String {
    sph_scene::shipped::by_name("sphinxsys_dam_break_2d.toml")
        .expect("shipped")
        .lines()
        .map(|l| {
            if l.starts_with("dx = ") {
                "dx = 0.05".to_string()
            } else if l.starts_with("end = ") {
                format!("end = {end:?}")
            } else if l.starts_with("output_interval = ") {
                "output_interval = 0.1".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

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
