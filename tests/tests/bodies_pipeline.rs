//! Moving bodies through the real pipeline (issue 13): `launch` runs solver
//! and recorder on a scene with a rotating and an oscillating body; the
//! recorded `/bodies` time series and `/bodies/poses` (foxglove.PosesInFrame)
//! hold each body's pose equal to its prescribed law at every frame, and
//! `replay bodies` exports the same states as CSV, bit for bit.

use sph_lcs_tests::procs::{fresh_dir, launch_recorded, pipeline_bins};
use sph_scene::Scene;
use sph_wire::{BodyState, BODIES_TOPIC, BODY_CSV_HEADER, BODY_POSES_TOPIC, BODY_SCENE_TOPIC};
use std::path::Path;
use std::process::Command;

/// A 3 × 1.5 box with a rotating rectangle (ramped ω about its centre) and a
/// harmonically oscillating circle, viscous fluid at rest.
const TWO_BODIES: &str = r#"
name = "two-moving-bodies"
dim = 2
[domain]
min = [0.0, 0.0]
max = [3.0, 1.5]
[resolution]
dx = 0.05
[time]
end = 0.3
output_interval = 0.05
[fluid]
rho0 = 1000.0
reference_velocity = 1.0
[[fluid-block]]
min = [0.0, 0.0]
max = [3.0, 1.5]
[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [3.0, 1.5] }
[[solid]]
shape = { type = "rectangle", min = [0.6, 0.55], max = [1.0, 0.95] }
wall = "no-slip"
[solid.motion]
type = "rotation"
omega = 2.0
t_ramp = 0.1
[[solid]]
shape = { type = "circle", center = [2.0, 0.75], radius = 0.2 }
wall = "free-slip"
[solid.motion]
type = "harmonic"
amplitude = [0.05, 0.02]
frequency = 2.0
phase_deg = 10.0
[effects.viscosity]
nu = 0.01
[effects.density-diffusion]
"#;

/// `(log time, JSON payload)` of every message on `topic`, in file order.
fn messages(path: &Path, topic: &str) -> Vec<(u64, serde_json::Value)> {
    let buf = std::fs::read(path).expect("recording");
    mcap::MessageStream::new(&buf)
        .expect("mcap")
        .map(|m| m.expect("valid message"))
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            assert_eq!(m.channel.message_encoding, "json", "{topic}");
            (m.log_time, serde_json::from_slice(&m.data).expect("JSON"))
        })
        .collect()
}

/// The CSV `replay bodies` writes for recording `out` (into `dir`).
fn replay_bodies_csv(dir: &Path, out: &Path) -> String {
    let csv = dir.join("bodies.csv");
    let st = Command::new(pipeline_bins().join("replay"))
        .args(["bodies", out.to_str().unwrap(), "-o", csv.to_str().unwrap()])
        .status()
        .expect("replay runs");
    assert!(st.success(), "replay bodies failed");
    std::fs::read_to_string(&csv).expect("csv")
}

fn num(v: &serde_json::Value) -> f64 {
    v.as_f64().expect("number")
}

/// Every frame: the recorded pose is the law (bitwise: the solver evaluates
/// the same closed form at the same output time, and JSON and CSV floats are
/// written in shortest round-trip form), on both topics and in the CSV.
/// Without the bodies service, stream and recorder channels there is no
/// `/bodies` topic and no `replay bodies` (the test fails at its first
/// assertion).
#[test]
fn recorded_body_poses_equal_the_law_and_the_csv_round_trips() {
    let dir = fresh_dir("bodies");
    let scene = Scene::parse(TWO_BODIES, &dir.join("two_bodies.toml")).expect("scene parses");
    let out = launch_recorded(&dir, "two_bodies.toml", TWO_BODIES);

    let states: Vec<(u64, BodyState)> = messages(&out, BODIES_TOPIC)
        .into_iter()
        .map(|(t, v)| (t, serde_json::from_value(v).expect("a BodyState")))
        .collect();
    let poses = messages(&out, BODY_POSES_TOPIC);
    let frames = 7; // t = 0, 0.05, …, 0.3
    assert_eq!(states.len(), 2 * frames, "two bodies per frame");
    assert_eq!(poses.len(), frames, "one PosesInFrame per frame");
    for (k, pair) in states.chunks(2).enumerate() {
        for (log_time, s) in pair {
            let id = s.id as usize;
            let law = scene.solids[id].motion.as_ref().expect("moving body");
            let kin = law.at(s.time);
            let c = scene.solids[id].reference_point();
            assert_eq!(s.pose.position, kin.place(c, c), "body {id}, frame {k}");
            assert_eq!(s.pose.angle, kin.angle, "body {id}, frame {k}");
            assert_eq!(s.velocity.linear, kin.velocity, "body {id}, frame {k}");
            assert_eq!(s.velocity.angular, kin.omega, "body {id}, frame {k}");
            assert_eq!(*log_time, (s.time * 1e9).round() as u64);
            // Frames are written every output interval (0.05 s), to 1 ns.
            assert!((s.time - 0.05 * k as f64).abs() < 1e-9, "{}", s.time);
            let p = &poses[k].1["poses"][pair.iter().position(|x| x.1.id == s.id).unwrap()];
            // The orientation of a 2D body is its angle about z (the
            // quaternion of θ, whose 2·atan2(q_z, q_w) is θ to round-off).
            let q = s.pose.orientation;
            let (sn, cs) = (0.5 * kin.angle).sin_cos();
            assert_eq!(q, [0.0, 0.0, sn, cs], "body {id}, frame {k}");
            assert_eq!(s.velocity.angular_velocity, [0.0, 0.0, kin.omega]);
            assert_eq!(num(&p["position"]["x"]), s.pose.position[0]);
            assert_eq!(num(&p["position"]["y"]), s.pose.position[1]);
            for (axis, qk) in ["x", "y", "z", "w"].iter().zip(q) {
                assert_eq!(num(&p["orientation"][axis]), qk);
            }
        }
        assert_eq!(poses[k].1["frame_id"], "sim");
    }
    // The rotation has turned: θ(0.3) = ω (t − T/2) = 2 · 0.25 = 0.5 rad.
    let last = &states[states.len() - 2].1;
    assert!((last.pose.angle - 0.5).abs() < 1e-12, "{}", last.pose.angle);

    let text = replay_bodies_csv(&dir, &out);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(BODY_CSV_HEADER));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), states.len());
    for (row, (_, s)) in rows.iter().zip(&states) {
        let cols: Vec<&str> = row.split(',').collect();
        let f = |i: usize| cols[i].parse::<f64>().expect("number");
        assert_eq!(cols[0].parse::<u32>().unwrap(), s.id);
        assert_eq!(f(1), s.time);
        assert_eq!([f(2), f(3), f(4)], s.pose.position);
        assert_eq!(f(5), s.pose.angle);
        assert_eq!([f(6), f(7), f(8)], s.velocity.linear);
        assert_eq!(f(9), s.velocity.angular);
        assert_eq!([f(10), f(11), f(12)], s.force_pressure);
        assert_eq!([f(13), f(14), f(15)], s.force_viscous);
        assert_eq!([f(16), f(17), f(18)], s.torque);
        assert_eq!([f(21), f(22), f(23), f(24)], s.pose.orientation);
        assert_eq!([f(25), f(26), f(27)], s.velocity.angular_velocity);
        assert_eq!(row, &s.csv_row());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A tabulated motion named by a path relative to the scene file, run by
/// `launch` (which hands the solver a copy of the scene in its private run
/// directory): the table is read from the original scene's directory, and the
/// recorded pose of every frame is the table's linear interpolant (to 1e-12:
/// round-off of a few operations on numbers of order 1). Before launch made
/// the copy's table path absolute, the solver looked for `pose.csv` in the
/// run directory and the run failed.
#[test]
fn a_relative_motion_table_resolves_against_the_original_scene() {
    let dir = fresh_dir("table");
    std::fs::write(
        dir.join("pose.csv"),
        "t,x,y,theta\n0,0,0,0\n0.1,0.02,0,0.1\n0.5,0.06,0.01,0.3\n",
    )
    .expect("csv");
    let text = TWO_BODIES.replacen(
        "type = \"rotation\"\nomega = 2.0\nt_ramp = 0.1",
        "type = \"table\"\nfile = \"pose.csv\"",
        1,
    );
    let out = launch_recorded(&dir, "table.toml", &text);
    let states: Vec<BodyState> = messages(&out, BODIES_TOPIC)
        .into_iter()
        .map(|(_, v)| serde_json::from_value(v).expect("a BodyState"))
        .filter(|s: &BodyState| s.id == 1)
        .collect();
    assert_eq!(states.len(), 7, "t = 0, 0.05, …, 0.3");
    let rows = [
        [0.0, 0.0, 0.0, 0.0],
        [0.1, 0.02, 0.0, 0.1],
        [0.5, 0.06, 0.01, 0.3],
    ];
    let c = [0.8, 0.75]; // the rectangle's centre
    for s in &states {
        let k = if s.time < 0.1 { 0 } else { 1 };
        let (a, b) = (rows[k], rows[k + 1]);
        let w = (s.time - a[0]) / (b[0] - a[0]);
        let want = |j: usize| a[j] + w * (b[j] - a[j]);
        assert!((s.pose.position[0] - c[0] - want(1)).abs() < 1e-12, "{s:?}");
        assert!((s.pose.position[1] - c[1] - want(2)).abs() < 1e-12, "{s:?}");
        assert!((s.pose.angle - want(3)).abs() < 1e-12, "{s:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A 3D free box given an initial spin (`omega = [3, 2, 1]`) through the
/// real pipeline: every frame's `/bodies/poses` orientation (what Foxglove
/// draws) is the `/bodies` state's quaternion, bit for bit; the quaternion
/// is a unit one that has turned about an axis off z (a layout-1 record
/// wrote the identity for every 3D body); and `replay bodies` exports the
/// quaternion and the angular velocity vector as the `qx..qw, wx..wz`
/// columns, bit for bit; `/bodies/scene` draws the box as a cube at that
/// pose (before that topic: no message, the test fails there). That the recorded quaternion is the solver's body
/// state is `solver/tests/free_coupled_3d.rs`'s test.
#[test]
fn a_spinning_3d_body_is_recorded_at_its_true_orientation() {
    let dir = fresh_dir("bodies3d");
    let text = sph_scene::shipped::FLOATING_BOX_3D
        .replacen(
            "density_ratio = 0.5",
            "density_ratio = 0.5\nomega = [3.0, 2.0, 1.0]",
            1,
        )
        .replacen("end = 1.5", "end = 0.1", 1);
    let out = launch_recorded(&dir, "spin3d.toml", &text);
    let states: Vec<BodyState> = messages(&out, BODIES_TOPIC)
        .into_iter()
        .map(|(_, v)| serde_json::from_value(v).expect("a layout-2 BodyState"))
        .collect();
    let poses = messages(&out, BODY_POSES_TOPIC);
    assert_eq!(states.len(), 3, "t = 0, 0.05, 0.1");
    assert_eq!(poses.len(), states.len());
    for (s, (_, p)) in states.iter().zip(&poses) {
        let p = &p["poses"][0];
        for (axis, qk) in ["x", "y", "z", "w"].iter().zip(s.pose.orientation) {
            assert_eq!(num(&p["orientation"][axis]), qk, "t {}", s.time);
        }
        for (axis, xk) in ["x", "y", "z"].iter().zip(s.pose.position) {
            assert_eq!(num(&p["position"][axis]), xk, "t {}", s.time);
        }
        let n: f64 = s.pose.orientation.iter().map(|x| x * x).sum();
        assert!((n - 1.0).abs() < 1e-14, "unit quaternion: {n}");
    }
    // `/bodies/scene` (what Foxglove draws the box with): every frame a
    // cube at the state's pose (the reference point is the box centre:
    // no c.o.g. offset; 1e-15 for the rotation of the zero offset), its
    // quaternion bit for bit, the size of the scene's 0.4 × 0.4 × 0.2 box.
    let scene = messages(&out, BODY_SCENE_TOPIC);
    assert_eq!(scene.len(), states.len(), "one SceneUpdate per output");
    for (s, (_, u)) in states.iter().zip(&scene) {
        let cube = &u["entities"][0]["cubes"][0];
        assert_eq!(u["entities"][0]["id"], "body-1");
        for (axis, qk) in ["x", "y", "z", "w"].iter().zip(s.pose.orientation) {
            assert_eq!(num(&cube["pose"]["orientation"][axis]), qk, "t {}", s.time);
        }
        for (axis, xk) in ["x", "y", "z"].iter().zip(s.pose.position) {
            let c = num(&cube["pose"]["position"][axis]);
            assert!((c - xk).abs() < 1e-15, "t {}: {c} vs {xk}", s.time);
        }
        for (axis, sk) in ["x", "y", "z"]
            .iter()
            .zip([0.6 - 0.2, 0.6 - 0.2, 0.4 - 0.2])
        {
            assert_eq!(num(&cube["size"][axis]), sk, "t {}", s.time);
        }
    }
    let q = states[2].pose.orientation;
    assert!(
        q[0].abs() > 0.01 && q[1].abs() > 0.01,
        "turned off z: {q:?}"
    );
    assert_eq!(states[0].velocity.angular_velocity, [3.0, 2.0, 1.0]);

    let text = replay_bodies_csv(&dir, &out);
    let rows: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(rows.len(), states.len());
    for (row, s) in rows.iter().zip(&states) {
        let cols: Vec<f64> = row
            .split(',')
            .skip(21)
            .map(|c| c.parse().expect("number"))
            .collect();
        assert_eq!(cols[..4], s.pose.orientation);
        assert_eq!(cols[4..], s.velocity.angular_velocity);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
