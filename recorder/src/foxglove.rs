//! `foxglove.PointCloud` in protobuf, encoded by hand (a few dozen bytes of
//! framing around the record bytes; no protobuf code generator needed).
//!
//! [`point_cloud_descriptor_set`] is the schema data of the MCAP `Schema`
//! record: a serialized `google.protobuf.FileDescriptorSet` holding
//! `foxglove/PointCloud.proto` and the files it imports.

use sph_wire::{FieldType, PackedField};

/// Schema name of the MCAP schema record.
pub const POINT_CLOUD_SCHEMA: &str = "foxglove.PointCloud";

/// Minimal protobuf writer.
#[derive(Default)]
struct Pb(Vec<u8>);

impl Pb {
    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.0.push((v as u8) | 0x80);
            v >>= 7;
        }
        self.0.push(v as u8);
    }
    fn key(&mut self, field: u32, wire: u32) {
        self.varint(u64::from(field << 3 | wire));
    }
    fn uint(&mut self, field: u32, v: u64) {
        self.key(field, 0);
        self.varint(v);
    }
    fn bytes(&mut self, field: u32, b: &[u8]) {
        self.key(field, 2);
        self.varint(b.len() as u64);
        self.0.extend_from_slice(b);
    }
    fn str(&mut self, field: u32, s: &str) {
        self.bytes(field, s.as_bytes());
    }
    fn msg(&mut self, field: u32, m: Pb) {
        self.bytes(field, &m.0);
    }
    fn fixed32(&mut self, field: u32, v: u32) {
        self.key(field, 5);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn double(&mut self, field: u32, v: f64) {
        self.key(field, 1);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
}

// FieldDescriptorProto.Type values.
const T_DOUBLE: u64 = 1;
const T_INT64: u64 = 3;
const T_INT32: u64 = 5;
const T_FIXED32: u64 = 7;
const T_STRING: u64 = 9;
const T_MESSAGE: u64 = 11;
const T_BYTES: u64 = 12;
const T_ENUM: u64 = 14;
const LABEL_OPTIONAL: u64 = 1;
const LABEL_REPEATED: u64 = 3;

fn field(name: &str, number: u64, ty: u64, type_name: Option<&str>, repeated: bool) -> Pb {
    let mut f = Pb::default();
    f.str(1, name);
    f.uint(3, number);
    f.uint(
        4,
        if repeated {
            LABEL_REPEATED
        } else {
            LABEL_OPTIONAL
        },
    );
    f.uint(5, ty);
    if let Some(t) = type_name {
        f.str(6, t);
    }
    f
}

fn message(name: &str, fields: Vec<Pb>, enums: Vec<Pb>) -> Pb {
    let mut m = Pb::default();
    m.str(1, name);
    for f in fields {
        m.msg(2, f);
    }
    for e in enums {
        m.msg(4, e);
    }
    m
}

fn file(name: &str, package: &str, deps: &[&str], messages: Vec<Pb>) -> Pb {
    let mut f = Pb::default();
    f.str(1, name);
    f.str(2, package);
    for d in deps {
        f.str(3, d);
    }
    for m in messages {
        f.msg(4, m);
    }
    f.str(12, "proto3");
    f
}

/// Serialized `FileDescriptorSet` for `foxglove.PointCloud` and its imports.
pub fn point_cloud_descriptor_set() -> Vec<u8> {
    let timestamp = file(
        "google/protobuf/timestamp.proto",
        "google.protobuf",
        &[],
        vec![message(
            "Timestamp",
            vec![
                field("seconds", 1, T_INT64, None, false),
                field("nanos", 2, T_INT32, None, false),
            ],
            vec![],
        )],
    );
    let vector3 = file(
        "foxglove/Vector3.proto",
        "foxglove",
        &[],
        vec![message(
            "Vector3",
            vec![
                field("x", 1, T_DOUBLE, None, false),
                field("y", 2, T_DOUBLE, None, false),
                field("z", 3, T_DOUBLE, None, false),
            ],
            vec![],
        )],
    );
    let quaternion = file(
        "foxglove/Quaternion.proto",
        "foxglove",
        &[],
        vec![message(
            "Quaternion",
            vec![
                field("x", 1, T_DOUBLE, None, false),
                field("y", 2, T_DOUBLE, None, false),
                field("z", 3, T_DOUBLE, None, false),
                field("w", 4, T_DOUBLE, None, false),
            ],
            vec![],
        )],
    );
    let pose = file(
        "foxglove/Pose.proto",
        "foxglove",
        &["foxglove/Quaternion.proto", "foxglove/Vector3.proto"],
        vec![message(
            "Pose",
            vec![
                field("position", 1, T_MESSAGE, Some(".foxglove.Vector3"), false),
                field(
                    "orientation",
                    2,
                    T_MESSAGE,
                    Some(".foxglove.Quaternion"),
                    false,
                ),
            ],
            vec![],
        )],
    );
    let mut numeric = Pb::default();
    numeric.str(1, "NumericType");
    for (i, n) in [
        "UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32", "FLOAT32", "FLOAT64",
    ]
    .iter()
    .enumerate()
    {
        let mut v = Pb::default();
        v.str(1, n);
        v.uint(2, i as u64);
        numeric.msg(2, v);
    }
    let packed = file(
        "foxglove/PackedElementField.proto",
        "foxglove",
        &[],
        vec![message(
            "PackedElementField",
            vec![
                field("name", 1, T_STRING, None, false),
                field("offset", 2, T_FIXED32, None, false),
                field(
                    "type",
                    3,
                    T_ENUM,
                    Some(".foxglove.PackedElementField.NumericType"),
                    false,
                ),
            ],
            vec![numeric],
        )],
    );
    let cloud = file(
        "foxglove/PointCloud.proto",
        "foxglove",
        &[
            "foxglove/PackedElementField.proto",
            "foxglove/Pose.proto",
            "google/protobuf/timestamp.proto",
        ],
        vec![message(
            "PointCloud",
            vec![
                field(
                    "timestamp",
                    1,
                    T_MESSAGE,
                    Some(".google.protobuf.Timestamp"),
                    false,
                ),
                field("frame_id", 2, T_STRING, None, false),
                field("pose", 3, T_MESSAGE, Some(".foxglove.Pose"), false),
                field("point_stride", 4, T_FIXED32, None, false),
                field(
                    "fields",
                    5,
                    T_MESSAGE,
                    Some(".foxglove.PackedElementField"),
                    true,
                ),
                field("data", 6, T_BYTES, None, false),
            ],
            vec![],
        )],
    );
    let mut set = Pb::default();
    for f in [timestamp, vector3, quaternion, pose, packed, cloud] {
        set.msg(1, f);
    }
    set.0
}

/// Frame id every cloud is published in.
pub const FRAME_ID: &str = "sim";

/// The protobuf bytes before the record data of a `PointCloud` message:
/// everything up to and including the `data` field's key and length, so the
/// caller appends the record bytes without copying them into a new buffer first.
pub fn point_cloud_prefix(
    time_s: f64,
    stride: usize,
    fields: &[PackedField],
    data_len: usize,
) -> Vec<u8> {
    let mut m = Pb::default();
    let secs = time_s.floor();
    let mut ts = Pb::default();
    ts.uint(1, secs as i64 as u64);
    ts.uint(2, ((time_s - secs) * 1e9).round().min(999_999_999.0) as u64);
    m.msg(1, ts);
    m.str(2, FRAME_ID);
    let mut pose = Pb::default();
    pose.msg(1, Pb::default());
    let mut q = Pb::default();
    q.double(4, 1.0);
    pose.msg(2, q);
    m.msg(3, pose);
    m.fixed32(4, stride as u32);
    for f in fields {
        let mut pf = Pb::default();
        pf.str(1, f.name);
        pf.fixed32(2, f.offset as u32);
        pf.uint(
            3,
            match f.ty {
                FieldType::U32 => 5,
                FieldType::F64 => 8,
            },
        );
        m.msg(5, pf);
    }
    m.key(6, 2);
    m.varint(data_len as u64);
    m.0
}

/// Parse a `PointCloud` message written by [`point_cloud_prefix`]: returns
/// `(point_stride, data)`. Only what this crate writes is understood.
pub fn parse_point_cloud(msg: &[u8]) -> Option<(u32, &[u8])> {
    let mut i = 0;
    let mut stride = None;
    let mut data = None;
    while i < msg.len() {
        let (key, n) = read_varint(&msg[i..])?;
        i += n;
        let (field, wire) = ((key >> 3) as u32, (key & 7) as u32);
        match wire {
            0 => {
                let (_, n) = read_varint(&msg[i..])?;
                i += n;
            }
            1 => i += 8,
            5 => {
                if field == 4 {
                    let b: [u8; 4] = msg.get(i..i + 4)?.try_into().ok()?;
                    stride = Some(u32::from_le_bytes(b));
                }
                i += 4;
            }
            2 => {
                let (len, n) = read_varint(&msg[i..])?;
                i += n;
                let end = i.checked_add(len as usize)?;
                let body = msg.get(i..end)?;
                if field == 6 {
                    data = Some(body);
                }
                i = end;
            }
            _ => return None,
        }
    }
    Some((stride?, data?))
}

fn read_varint(b: &[u8]) -> Option<(u64, usize)> {
    let mut v = 0u64;
    for (i, byte) in b.iter().enumerate().take(10) {
        v |= u64::from(byte & 0x7f) << (7 * i);
        if byte & 0x80 == 0 {
            return Some((v, i + 1));
        }
    }
    None
}

/// JSON schema of the `/bodies` messages ([`sph_wire::BodyState`]).
pub const BODY_STATE_JSON_SCHEMA: &str = r#"{"type":"object","properties":{"id":{"type":"integer"},"time":{"type":"number"},"pose":{"type":"object","properties":{"position":{"type":"array","items":{"type":"number"}},"angle":{"type":"number"},"orientation":{"type":"array","items":{"type":"number"},"description":"unit quaternion [x, y, z, w]"}}},"velocity":{"type":"object","properties":{"linear":{"type":"array","items":{"type":"number"}},"angular":{"type":"number"},"angular_velocity":{"type":"array","items":{"type":"number"}}}},"force_pressure":{"type":"array","items":{"type":"number"}},"force_viscous":{"type":"array","items":{"type":"number"}},"torque":{"type":"array","items":{"type":"number"}},"cd":{"type":["number","null"]},"cl":{"type":["number","null"]}}}"#;

/// JSON schema of `foxglove.PosesInFrame` (Foxglove's published schema,
/// the fields this recorder writes).
pub const POSES_IN_FRAME_JSON_SCHEMA: &str = r#"{"title":"foxglove.PosesInFrame","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"poses":{"type":"array","items":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}}"#;

/// A `foxglove.PosesInFrame` JSON message: one pose per body (its reference
/// point and its orientation quaternion, [`sph_wire::BodyPose::orientation`]:
/// a 3D body is drawn turned as it is), in [`FRAME_ID`].
pub fn poses_in_frame_json(time: f64, states: &[sph_wire::BodyState]) -> String {
    let ns = if time.is_finite() && time > 0.0 {
        (time * 1e9).round() as u64
    } else {
        0
    };
    let poses: Vec<String> = states
        .iter()
        .map(|s| {
            let p = s.pose.position;
            let q = s.pose.orientation;
            format!(
                "{{\"position\":{{\"x\":{:e},\"y\":{:e},\"z\":{:e}}},\"orientation\":{{\"x\":{:e},\"y\":{:e},\"z\":{:e},\"w\":{:e}}}}}",
                p[0], p[1], p[2], q[0], q[1], q[2], q[3]
            )
        })
        .collect();
    format!(
        "{{\"timestamp\":{{\"sec\":{},\"nsec\":{}}},\"frame_id\":\"{FRAME_ID}\",\"poses\":[{}]}}",
        ns / 1_000_000_000,
        ns % 1_000_000_000,
        poses.join(",")
    )
}

// Pieces of the `foxglove.SceneUpdate` schema (Foxglove's published
// schema, the fields written here).
macro_rules! xyz {
    () => {
        r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#
    };
}
macro_rules! rgba {
    () => {
        r#"{"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}}}"#
    };
}
macro_rules! pose {
    () => {
        concat!(
            r#"{"type":"object","properties":{"position":"#,
            xyz!(),
            r#","orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#
        )
    };
}
macro_rules! solid_primitive {
    () => {
        concat!(
            r#"{"type":"array","items":{"type":"object","properties":{"pose":"#,
            pose!(),
            r#","size":"#,
            xyz!(),
            r#","color":"#,
            rgba!(),
            "}}}"
        )
    };
}

/// JSON schema of the `foxglove.SceneUpdate` messages (the subset written):
/// entities with line strips and loops (the LCS ridges of the ridge
/// topics, the outlines of 2D bodies on [`sph_wire::BODY_SCENE_TOPIC`]),
/// cubes and spheres (3D bodies), so Foxglove's 3D panel draws them over
/// the particles.
pub const SCENE_UPDATE_JSON_SCHEMA: &str = concat!(
    r#"{"title":"foxglove.SceneUpdate","type":"object","properties":{"deletions":{"type":"array"},"entities":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"id":{"type":"string"},"lifetime":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_locked":{"type":"boolean"},"cubes":"#,
    solid_primitive!(),
    r#","spheres":"#,
    solid_primitive!(),
    r#","lines":{"type":"array","items":{"type":"object","properties":{"type":{"type":"integer"},"pose":"#,
    pose!(),
    r#","thickness":{"type":"number"},"scale_invariant":{"type":"boolean"},"points":{"type":"array","items":"#,
    xyz!(),
    r#"},"color":"#,
    rgba!(),
    "}}}}}}}}"
);

/// One `foxglove.SceneUpdate` JSON message: entity `id` in [`FRAME_ID`]
/// holding each polyline (x, y; z = 0) as a red LINE_STRIP (type 0) 3 px
/// wide. It replaces the entity of the same id (the previous frame's
/// ridges); lifetime 0 = until replaced.
pub fn ridges_scene_update_json(time: f64, id: &str, lines: &[Vec<[f64; 2]>]) -> String {
    let ns = if time.is_finite() && time > 0.0 {
        (time * 1e9).round() as u64
    } else {
        0
    };
    let stamp = format!(
        "{{\"sec\":{},\"nsec\":{}}}",
        ns / 1_000_000_000,
        ns % 1_000_000_000
    );
    let lines: Vec<String> = lines
        .iter()
        .map(|l| {
            let pts: Vec<String> = l
                .iter()
                .map(|p| format!("{{\"x\":{:e},\"y\":{:e},\"z\":0}}", p[0], p[1]))
                .collect();
            format!(
                "{{\"type\":0,\"pose\":{{\"position\":{{\"x\":0,\"y\":0,\"z\":0}},\"orientation\":{{\"x\":0,\"y\":0,\"z\":0,\"w\":1}}}},\"thickness\":3,\"scale_invariant\":true,\"points\":[{}],\"color\":{{\"r\":0.86,\"g\":0.08,\"b\":0.08,\"a\":1}},\"colors\":[],\"indices\":[]}}",
                pts.join(",")
            )
        })
        .collect();
    format!(
        "{{\"deletions\":[],\"entities\":[{{\"timestamp\":{stamp},\"frame_id\":\"{FRAME_ID}\",\"id\":\"{id}\",\"lifetime\":{{\"sec\":0,\"nsec\":0}},\"frame_locked\":false,\"metadata\":[],\"arrows\":[],\"cubes\":[],\"spheres\":[],\"cylinders\":[],\"lines\":[{}],\"triangles\":[],\"texts\":[],\"models\":[]}}]}}",
        lines.join(",")
    )
}

/// The shape of each `[[solid]]` of the run's scene as drawn at t = 0
/// with its reference point ([`sph_scene::body_shapes_of_scene`]), by
/// solid index: what [`bodies_scene_update_json`] places at each recorded
/// pose.
pub type BodyShapes = Vec<Option<(sph_scene::Body, [f64; 3])>>;

/// Segments of the outline of a round 2D body (circle, ellipse).
const OUTLINE_POINTS: usize = 64;

/// The `foxglove.SceneUpdate` entity id of body `id` (its solid index).
pub fn body_entity(id: u32) -> String {
    format!("body-{id}")
}

/// One `foxglove.SceneUpdate` JSON message (on
/// [`sph_wire::BODY_SCENE_TOPIC`]) with one entity per body state whose
/// solid has a shape in `shapes`, in [`FRAME_ID`], each replacing the
/// previous output's ([`body_entity`] ids; lifetime 0 = until replaced):
/// - a 3D box as a `CubePrimitive` at its posed centre turned by its posed
///   rotation (the state's quaternion), size its full extents;
/// - a sphere as a `SpherePrimitive` at its posed centre, size its diameter;
/// - a 2D body as a closed `LinePrimitive` (LINE_LOOP, type 1) at the
///   state's pose (reference point, quaternion), its points the scene
///   outline relative to the reference point (circles and ellipses by 64
///   points).
pub fn bodies_scene_update_json(
    time: f64,
    states: &[sph_wire::BodyState],
    shapes: &[Option<(sph_scene::Body, [f64; 3])>],
) -> String {
    use serde_json::json;
    use sph_scene::Body;
    let ns = if time.is_finite() && time > 0.0 {
        (time * 1e9).round() as u64
    } else {
        0
    };
    let stamp = json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000});
    let colour = json!({"r": 0.47, "g": 0.47, "b": 0.47, "a": 0.85});
    let pose = |p: [f64; 3], q: [f64; 4]| {
        json!({
            "position": {"x": p[0], "y": p[1], "z": p[2]},
            "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
        })
    };
    let entities: Vec<serde_json::Value> = states
        .iter()
        .filter_map(|s| {
            let (shape, reference) = shapes.get(s.id as usize)?.as_ref()?;
            let drawn = sph_scene::DrawnPose {
                position: s.pose.position,
                angle: s.pose.angle,
                orientation: s.pose.orientation,
            };
            let (mut cubes, mut spheres, mut lines) = (vec![], vec![], vec![]);
            match shape.posed(*reference, &drawn) {
                Body::Cuboid {
                    center,
                    half,
                    rotation,
                } => cubes.push(json!({
                    "pose": pose(center, rotation),
                    "size": {"x": 2.0 * half[0], "y": 2.0 * half[1], "z": 2.0 * half[2]},
                    "color": colour,
                })),
                Body::Sphere { center, radius } => spheres.push(json!({
                    "pose": pose(center, s.pose.orientation),
                    "size": {"x": 2.0 * radius, "y": 2.0 * radius, "z": 2.0 * radius},
                    "color": colour,
                })),
                _ => {
                    let outline = shape.outline(OUTLINE_POINTS)?;
                    let points: Vec<serde_json::Value> = outline
                        .iter()
                        .map(|v| json!({"x": v[0] - reference[0], "y": v[1] - reference[1], "z": 0.0}))
                        .collect();
                    lines.push(json!({
                        "type": 1,
                        "pose": pose(s.pose.position, s.pose.orientation),
                        "thickness": 2.0,
                        "scale_invariant": true,
                        "points": points,
                        "color": colour,
                        "colors": [],
                        "indices": [],
                    }));
                }
            }
            Some(json!({
                "timestamp": stamp,
                "frame_id": FRAME_ID,
                "id": body_entity(s.id),
                "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": false,
                "metadata": [],
                "arrows": [],
                "cubes": cubes,
                "spheres": spheres,
                "cylinders": [],
                "lines": lines,
                "triangles": [],
                "texts": [],
                "models": [],
            }))
        })
        .collect();
    json!({"deletions": [], "entities": entities}).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sph_wire::{ParticleRecord, WireRecord};

    #[test]
    fn point_cloud_round_trips_stride_and_data() {
        let data = vec![7u8; 3 * ParticleRecord::STRIDE];
        let mut msg = point_cloud_prefix(
            1.25,
            ParticleRecord::STRIDE,
            ParticleRecord::FIELDS,
            data.len(),
        );
        msg.extend_from_slice(&data);
        let (stride, back) = parse_point_cloud(&msg).unwrap();
        assert_eq!(stride as usize, ParticleRecord::STRIDE);
        assert_eq!(back, &data[..]);
    }

    #[test]
    fn descriptor_set_names_point_cloud() {
        let d = point_cloud_descriptor_set();
        let needle = b"PointCloud";
        assert!(d.windows(needle.len()).any(|w| w == needle));
    }
}

/// The JSON schema of probe `name`'s messages (one number, or an array for a
/// line probe, per column; null where there is no value), so Foxglove's Plot
/// panel offers `/probes/<name>.<column>`.
pub fn probe_json_schema(name: &str, columns: &[(String, usize)]) -> String {
    let value = r#"{"type":["number","null"]}"#;
    let mut props = vec![
        r#""time":{"type":"number","description":"simulation time (s)"}"#.to_string(),
        r#""step":{"type":"integer","description":"solver step"}"#.to_string(),
    ];
    for (c, len) in columns {
        if *len == 1 {
            props.push(format!("\"{c}\":{value}"));
        } else {
            props.push(format!(
                "\"{c}\":{{\"type\":\"array\",\"items\":{value},\"minItems\":{len},\"maxItems\":{len}}}"
            ));
        }
    }
    format!(
        "{{\"title\":\"sph_lcs.Probe.{name}\",\"type\":\"object\",\"properties\":{{{}}}}}",
        props.join(",")
    )
}
