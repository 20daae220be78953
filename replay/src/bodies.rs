//! The body states of a recording (`/bodies`): read them back and export
//! them as CSV (`replay bodies`).

use crate::read::{Event, RecordingReader};
use crate::{io_err, ReplayError};
use sph_wire::{BodyState, BODIES_TOPIC, BODY_CSV_HEADER};
use std::io::Write;
use std::path::Path;

/// One `/bodies` message of `reader`'s file: layout 2 as it is, layout 1
/// of a 2D run with the orientation its angle implies, layout 1 of a 3D run
/// refused with a message saying why ([`BodyState::from_json`]).
fn parse(reader: &RecordingReader, file: &Path, data: &[u8]) -> Result<BodyState, ReplayError> {
    let dim = reader
        .channels()
        .values()
        .find(|c| c.topic == BODIES_TOPIC)
        .and_then(|c| c.metadata.get("dim"))
        .and_then(|d| d.parse::<u32>().ok())
        .unwrap_or(0);
    BodyState::from_json(data, dim).map_err(|e| ReplayError::Content {
        path: file.to_path_buf(),
        what: format!("{BODIES_TOPIC}: {e}"),
    })
}

/// Where a recorded pose draws its body ([`sph_scene::bodies_of_scene_at`]):
/// 2D bodies by the angle, 3D bodies by the orientation quaternion.
pub fn drawn_pose(p: &sph_wire::BodyPose) -> sph_scene::DrawnPose {
    sph_scene::DrawnPose {
        position: p.position,
        angle: p.angle,
        orientation: p.orientation,
    }
}

/// Every body state recorded on [`BODIES_TOPIC`], in file order (per output,
/// the bodies in scene order).
pub fn read_bodies(file: &Path) -> Result<Vec<BodyState>, ReplayError> {
    let mut reader = RecordingReader::open(file)?;
    let mut out = Vec::new();
    while let Some(ev) = reader.next_event()? {
        if let Event::Other { topic, data, .. } = ev {
            if topic == BODIES_TOPIC {
                let s = parse(&reader, file, &data)?;
                out.push(s);
            }
        }
    }
    Ok(out)
}

/// The body states recorded at simulation time `time` (exactly; the solver
/// writes a frame and its body states at the same time), reading only as far
/// as the first later state.
pub fn bodies_at(file: &Path, time: f64) -> Result<Vec<BodyState>, ReplayError> {
    let mut reader = RecordingReader::open(file)?;
    let mut out = Vec::new();
    while let Some(ev) = reader.next_event()? {
        if let Event::Other { topic, data, .. } = ev {
            if topic == BODIES_TOPIC {
                let s = parse(&reader, file, &data)?;
                if s.time > time {
                    break;
                }
                if s.time == time {
                    out.push(s);
                }
            }
        }
    }
    Ok(out)
}

/// Write the recording's body states as CSV ([`BODY_CSV_HEADER`] columns)
/// to `output` (refused if it exists) or stdout; returns the rows written.
pub fn export_bodies_csv(file: &Path, output: Option<&Path>) -> Result<usize, ReplayError> {
    let states = read_bodies(file)?;
    if states.is_empty() {
        return Err(ReplayError::Content {
            path: file.to_path_buf(),
            what: format!("no {BODIES_TOPIC} messages (the scene has no body, or it was recorded without them)"),
        });
    }
    let mut text = String::with_capacity(states.len() * 200);
    text.push_str(BODY_CSV_HEADER);
    text.push('\n');
    for s in &states {
        text.push_str(&s.csv_row());
        text.push('\n');
    }
    match output {
        Some(p) => {
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(p)
                .map_err(io_err(p))?;
            f.write_all(text.as_bytes()).map_err(io_err(p))?;
        }
        None => {
            let mut o = std::io::stdout().lock();
            o.write_all(text.as_bytes())
                .map_err(io_err(Path::new("<stdout>")))?;
        }
    }
    Ok(states.len())
}
