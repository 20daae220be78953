//! The body shapes on `/bodies/scene` (issue 13): the recorder writes each
//! body's shape at its recorded pose as a `foxglove.SceneUpdate`, read back
//! here from the MCAP file: a 3D box is a cube whose pose is the box's
//! centre carried by the recorded pose and whose size is the scene's box, a
//! sphere a sphere at the recorded position, a 2D body a closed line at the
//! recorded pose holding the scene outline. Before the topic existed, the
//! recording had no `/bodies/scene` message and each test failed at its
//! first assertion.

use recorder::{McapSink, WriterOptions};
use sph_wire::{BodyPose, BodyRecord, BodyState, FrameHeader, BODY_SCENE_TOPIC};
use std::path::{Path, PathBuf};

/// A free 3D box 0.4 × 0.2 × 0.1 whose centre of gravity (its reference
/// point) sits 0.05 right of its centre, a fixed container (no state, no
/// entity) and a sphere moving on a law.
const SCENE_3D: &str = r#"
[[solid]]
shape = { type = "container", min = [0.0, 0.0, 0.0], max = [2.0, 2.0, 2.0] }
[[solid]]
shape = { type = "rectangle", min = [0.2, 0.3, 0.4], max = [0.6, 0.5, 0.5] }
[solid.motion]
type = "free"
density_ratio = 0.5
cog_offset = [0.05, 0.0, 0.0]
[[solid]]
shape = { type = "circle", center = [1.0, 1.0, 1.0], radius = 0.25 }
[solid.motion]
type = "harmonic"
amplitude = [0.1, 0.0, 0.0]
frequency = 1.0
"#;

/// A 2D rectangle 0.4 × 0.2 rotating about its centre.
const SCENE_2D: &str = r#"
[[solid]]
shape = { type = "rectangle", min = [0.2, 0.3], max = [0.6, 0.5] }
[solid.motion]
type = "rotation"
omega = 1.0
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rec-body-scene-{}-{name}", std::process::id()));
    let _ = std::fs::remove_file(&d);
    d
}

/// Write one output of `records` with the shapes of `scene` to `path` and
/// return the JSON of every `/bodies/scene` message.
fn record(path: &Path, scene: &str, dim: u32, records: &[BodyRecord]) -> Vec<serde_json::Value> {
    let mut sink = McapSink::create(path, &WriterOptions::default()).expect("create");
    sink.set_body_shapes(sph_scene::body_shapes_of_scene(scene));
    let h = FrameHeader {
        dim,
        time: records[0].time,
        ..Default::default()
    };
    sink.write_bodies(&h, records).expect("write");
    sink.finish().expect("finish");
    let buf = std::fs::read(path).expect("read back");
    let out = mcap::MessageStream::new(&buf)
        .expect("mcap")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == BODY_SCENE_TOPIC)
        .map(|m| {
            let s = m.channel.schema.as_ref().expect("schema");
            assert_eq!(s.name, "foxglove.SceneUpdate");
            assert_eq!(m.channel.message_encoding, "json");
            assert_eq!(m.log_time, (h.time * 1e9).round() as u64);
            serde_json::from_slice(&m.data).expect("JSON")
        })
        .collect();
    let _ = std::fs::remove_file(path);
    out
}

fn state(id: u32, pose: BodyPose) -> BodyRecord {
    BodyRecord::from(&BodyState {
        id,
        time: 0.25,
        pose,
        ..Default::default()
    })
}

fn xyz(v: &serde_json::Value) -> [f64; 3] {
    ["x", "y", "z"].map(|k| v[k].as_f64().expect("number"))
}

fn xyzw(v: &serde_json::Value) -> [f64; 4] {
    ["x", "y", "z", "w"].map(|k| v[k].as_f64().expect("number"))
}

/// A box turned a quarter turn about z and a third of a turn about x: the
/// cube's orientation is the recorded quaternion bit for bit (the box's own
/// rotation is the identity), its centre the reference point plus the
/// turned offset (−0.05, 0, 0) from it (to 1e-15: one quaternion rotation
/// of numbers of order 1), its size the scene box's 0.4 × 0.2 × 0.1
/// exactly (twice half of max − min). The sphere's centre is the recorded
/// position, its size the diameter. The container has no state and no
/// entity.
#[test]
fn a_3d_box_and_sphere_are_cube_and_sphere_at_their_recorded_pose() {
    let q = glam::DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2)
        * glam::DQuat::from_rotation_x(std::f64::consts::FRAC_PI_3);
    let p = [1.0, 1.2, 0.7];
    let recs = [
        state(1, BodyPose::spatial(p, q.to_array())),
        state(2, BodyPose::spatial([1.05, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0])),
    ];
    let msgs = record(&tmp("3d"), SCENE_3D, 3, &recs);
    assert_eq!(msgs.len(), 1, "one SceneUpdate per output");
    let e = msgs[0]["entities"].as_array().expect("entities");
    assert_eq!(e.len(), 2, "one entity per body state");
    assert_eq!(e[0]["id"], "body-1");
    assert_eq!(e[0]["frame_id"], "sim");
    let cube = &e[0]["cubes"][0];
    assert_eq!(xyzw(&cube["pose"]["orientation"]), recs[0].orientation);
    // The offset (−0.05, 0, 0) turned by q: the x-turn leaves it, the
    // quarter turn about z takes it to (0, −0.05, 0).
    let c = xyz(&cube["pose"]["position"]);
    let want = [p[0], p[1] - 0.05, p[2]];
    for k in 0..3 {
        assert!((c[k] - want[k]).abs() < 1e-15, "{c:?} vs {want:?}");
    }
    assert_eq!(xyz(&cube["size"]), [0.6 - 0.2, 0.5 - 0.3, 0.5 - 0.4]);
    assert!(e[0]["spheres"].as_array().expect("[]").is_empty());
    let sphere = &e[1]["spheres"][0];
    assert_eq!(e[1]["id"], "body-2");
    assert_eq!(xyz(&sphere["pose"]["position"]), recs[1].position);
    assert_eq!(xyz(&sphere["size"]), [0.5; 3]);
}

/// A 2D rectangle turned by 0.7 rad: a LINE_LOOP whose pose is the
/// recorded reference point and quaternion bit for bit, its points the
/// rectangle's corners relative to its centre (the reference point; exact:
/// differences of the scene's numbers).
#[test]
fn a_2d_body_is_a_closed_outline_at_its_recorded_pose() {
    let recs = [state(0, BodyPose::planar([1.5, 0.9, 0.0], 0.7))];
    let msgs = record(&tmp("2d"), SCENE_2D, 2, &recs);
    assert_eq!(msgs.len(), 1);
    let line = &msgs[0]["entities"][0]["lines"][0];
    assert_eq!(line["type"], 1, "LINE_LOOP");
    assert_eq!(xyz(&line["pose"]["position"]), recs[0].position);
    assert_eq!(xyzw(&line["pose"]["orientation"]), recs[0].orientation);
    let pts: Vec<[f64; 3]> = line["points"]
        .as_array()
        .expect("points")
        .iter()
        .map(xyz)
        .collect();
    let (cx, cy) = (0.5 * (0.2 + 0.6), 0.5 * (0.3 + 0.5));
    let want = [[0.2, 0.3], [0.6, 0.3], [0.6, 0.5], [0.2, 0.5]]
        .map(|v: [f64; 2]| [v[0] - cx, v[1] - cy, 0.0]);
    assert_eq!(pts, want);
}

/// Without the scene's shapes (a recording made without `--scene`) there
/// is no `/bodies/scene` topic: the poses alone are written, as before.
#[test]
fn without_shapes_no_scene_topic_is_written() {
    let path = tmp("none");
    let mut sink = McapSink::create(&path, &WriterOptions::default()).expect("create");
    let h = FrameHeader {
        dim: 2,
        ..Default::default()
    };
    sink.write_bodies(&h, &[state(0, BodyPose::planar([0.0; 3], 0.0))])
        .expect("write");
    sink.finish().expect("finish");
    let buf = std::fs::read(&path).expect("read back");
    let topics: Vec<String> = mcap::MessageStream::new(&buf)
        .expect("mcap")
        .map(|m| m.expect("message").channel.topic.clone())
        .collect();
    assert!(!topics.iter().any(|t| t == BODY_SCENE_TOPIC), "{topics:?}");
    assert!(topics.iter().any(|t| t == sph_wire::BODY_POSES_TOPIC));
    let _ = std::fs::remove_file(&path);
}
