//! The bridge end to end with a hand-written WebSocket client: a publisher
//! sends particle frames, the bridge advertises `/particles` as
//! `foxglove.PointCloud`, and a subscribed client receives the recorder's
//! message for a frame, record bytes unchanged.

use recorder::foxglove::parse_point_cloud;
use sph_wire::{
    FrameHeader, FtleRecord, ParticleRecord, Stream, StreamPublisher, WireNode, WireRecord,
};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Read one WebSocket frame from the server (unmasked): `(opcode, payload)`.
fn read_frame(s: &mut TcpStream) -> (u8, Vec<u8>) {
    let mut h = [0u8; 2];
    s.read_exact(&mut h).expect("frame header");
    let op = h[0] & 0x0f;
    let mut len = u64::from(h[1] & 0x7f);
    if len == 126 {
        let mut b = [0u8; 2];
        s.read_exact(&mut b).unwrap();
        len = u64::from(u16::from_be_bytes(b));
    } else if len == 127 {
        let mut b = [0u8; 8];
        s.read_exact(&mut b).unwrap();
        len = u64::from_be_bytes(b);
    }
    let mut p = vec![0u8; len as usize];
    s.read_exact(&mut p).expect("frame payload");
    (op, p)
}

/// Send a text frame, masked with a zero key (clients must mask).
fn send_text(s: &mut TcpStream, text: &str) {
    let b = text.as_bytes();
    let mut f = vec![0x81u8];
    if b.len() < 126 {
        f.push(0x80 | b.len() as u8);
    } else {
        f.push(0x80 | 126);
        f.extend_from_slice(&(b.len() as u16).to_be_bytes());
    }
    f.extend_from_slice(&[0, 0, 0, 0]);
    f.extend_from_slice(b);
    s.write_all(&f).unwrap();
}

fn records(k: u64) -> Vec<ParticleRecord> {
    (0..500)
        .map(|i| ParticleRecord {
            pos: [i as f64 * 0.01, k as f64, 0.0],
            vel: [1.0, 2.0, 3.0],
            id: i,
            ..Default::default()
        })
        .collect()
}

/// Start the bridge on `prefix`, connect a client and subscribe (id 7) to
/// `topic`; returns the bridge, the advertised channel and the first message
/// `(log time, payload)`.
fn bridge_and_first_message(
    prefix: &str,
    topic: &str,
    extra: &[&str],
) -> (KillOnDrop, serde_json::Value, u64, Vec<u8>) {
    let mut bridge = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_foxglove-bridge"))
            .args(["--ipc-prefix", prefix, "--port", "0", "--backlog", "4"])
            .args(extra)
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("bridge starts"),
    );
    let mut err = BufReader::new(bridge.0.stderr.take().unwrap());
    let mut line = String::new();
    let url = loop {
        line.clear();
        assert!(err.read_line(&mut line).unwrap() > 0, "bridge ended early");
        if let Some(u) = line.split_whitespace().find(|w| w.starts_with("ws://")) {
            break u.to_string();
        }
    };
    std::thread::spawn(move || {
        for l in err.lines().map_while(Result::ok) {
            eprintln!("bridge: {l}");
        }
    });
    let host = url.trim_start_matches("ws://");
    assert!(host.starts_with("127.0.0.1:"), "{host}");
    let mut s = TcpStream::connect(host).expect("connect");
    // Frames go out every 50 ms: 20 s without one is a failure, not a slow machine.
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    write!(
        s,
        "GET / HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
    )
    .unwrap();
    let mut head = Vec::new();
    while !head.ends_with(b"\r\n\r\n") {
        let mut b = [0u8; 1];
        s.read_exact(&mut b).unwrap();
        head.push(b[0]);
    }
    let head = String::from_utf8_lossy(&head);
    assert!(head.starts_with("HTTP/1.1 101"), "{head}");
    // Wait for the advertisement of the topic.
    let channel = loop {
        let (op, p) = read_frame(&mut s);
        if op != 1 {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&p).unwrap();
        if v["op"] == "advertise" {
            let ch = v["channels"]
                .as_array()
                .unwrap()
                .iter()
                .find(|c| c["topic"] == topic)
                .cloned();
            if let Some(c) = ch {
                break c;
            }
        }
    };
    let id = channel["id"].as_u64().unwrap();
    send_text(
        &mut s,
        &format!(r#"{{"op":"subscribe","subscriptions":[{{"id":7,"channelId":{id}}}]}}"#),
    );
    // The first message for subscription 7. A `status` message the server
    // sends instead (e.g. "Unknown channel ID" when the subscription was
    // refused) fails the test at once with its text.
    let (log_time, msg) = loop {
        let (op, p) = read_frame(&mut s);
        if op == 1 {
            let v: serde_json::Value = serde_json::from_slice(&p).unwrap();
            assert_ne!(v["op"], "status", "server status after subscribe: {v}");
        }
        if op == 2 && p.first() == Some(&1) {
            let sub = u32::from_le_bytes(p[1..5].try_into().unwrap());
            assert_eq!(sub, 7);
            let t = u64::from_le_bytes(p[5..13].try_into().unwrap());
            break (t, p[13..].to_vec());
        }
    };
    (bridge, channel, log_time, msg)
}

/// Stop the bridge with SIGTERM; it must exit cleanly.
fn stop_bridge(mut bridge: KillOnDrop) {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(bridge.0.id() as i32, libc::SIGTERM) };
    let st = bridge.0.wait().unwrap();
    assert!(st.success(), "bridge exit {st:?}");
}

/// Kills the bridge if the test fails before stopping it.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

// Was ignored: it failed in about 1 of 10 runs on a loaded machine. The
// cause was a race in foxglove 0.30 for channels created after a client
// connected (see `foxglove_bridge::run`): the subscribe was refused with
// "Unknown channel ID". The bridge now creates its channels before it
// serves, and this test fails at once on any status message after the
// subscribe instead of waiting for a frame that cannot come.
#[test]
fn a_subscribed_client_gets_the_recorders_point_cloud_of_a_live_frame() {
    let prefix = format!("fgbridge_{}_", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let (p, st) = (prefix.clone(), stop.clone());
    let publisher = std::thread::spawn(move || {
        let node = WireNode::create(&p, "publisher").unwrap();
        let mut pb = StreamPublisher::<ParticleRecord>::create(
            &node,
            Stream::Frames,
            0,
            1000,
            Duration::from_secs(5),
        )
        .unwrap();
        let t = Instant::now();
        let mut k = 0;
        while !st.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(60) {
            let r = records(k);
            let h = FrameHeader {
                index: k,
                time: k as f64 * 0.5,
                dim: 2,
                ..Default::default()
            };
            pb.send_with(h, r.len(), |i| r[i]).unwrap();
            k += 1;
            std::thread::sleep(Duration::from_millis(50));
        }
        pb.send_end(FrameHeader::default()).unwrap();
    });
    let (bridge, channel, log_time, msg) = bridge_and_first_message(&prefix, "/particles", &[]);
    assert_eq!(channel["schemaName"], "foxglove.PointCloud");
    assert_eq!(channel["encoding"], "protobuf");
    stop.store(true, Ordering::SeqCst);
    let (stride, data) = parse_point_cloud(&msg).expect("a PointCloud");
    assert_eq!(stride as usize, ParticleRecord::STRIDE);
    let got = ParticleRecord::from_bytes(data).expect("whole records");
    let k = got[0].pos[1] as u64;
    assert_eq!(got, records(k), "record bytes as published");
    assert_eq!(
        log_time,
        (k as f64 * 0.5 * 1e9) as u64,
        "log time = sim time"
    );
    publisher.join().unwrap();
    stop_bridge(bridge);
}

/// A scene with bodies: the client subscribed to `/bodies/poses` gets the
/// recorder's `foxglove.PosesInFrame` for a live output, with the pose the
/// solver published (a 3D body moving along x at 1 m/s, turned by t rad
/// about (1, 1, 1)/√3), and `/bodies` carries the JSON state of the time
/// series.
#[test]
fn a_subscribed_client_gets_the_body_poses_of_a_live_output() {
    let prefix = format!("fgbodies_{}_", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let (p, st) = (prefix.clone(), stop.clone());
    let publisher = std::thread::spawn(move || {
        let mut pb =
            sph_wire::BodyPublisher::create(&p, 0, 1, 2, 3, Duration::from_secs(5)).unwrap();
        let t = Instant::now();
        let mut k = 0u64;
        while !st.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(60) {
            let time = k as f64 * 0.25;
            let s = sph_wire::BodyState {
                id: 1,
                time,
                // Turned by `time` rad about (1, 1, 1)/√3: a 3D orientation.
                pose: sph_wire::BodyPose::spatial([time, 0.5, 0.0], {
                    let (s, c) = (0.5 * time).sin_cos();
                    let s = s / 3f64.sqrt();
                    [s, s, s, c]
                }),
                cd: Some(2.0),
                ..Default::default()
            };
            pb.publish(k, 10 * k, &[s]).unwrap();
            k += 1;
            std::thread::sleep(Duration::from_millis(50));
        }
        pb.end(false).unwrap();
    });
    let (bridge, channel, log_time, msg) = bridge_and_first_message(&prefix, "/bodies/poses", &[]);
    stop.store(true, Ordering::SeqCst);
    assert_eq!(channel["schemaName"], "foxglove.PosesInFrame");
    assert_eq!(channel["encoding"], "json");
    let v: serde_json::Value = serde_json::from_slice(&msg).expect("JSON");
    let t = log_time as f64 * 1e-9;
    let pose = &v["poses"][0];
    assert_eq!(v["frame_id"], recorder::foxglove::FRAME_ID);
    assert!(
        (pose["position"]["x"].as_f64().unwrap() - t).abs() < 1e-9,
        "{v}"
    );
    assert_eq!(pose["position"]["y"].as_f64(), Some(0.5));
    // Rotation by t about (1, 1, 1)/√3: q = (s, s, s, cos t/2), s = sin(t/2)/√3
    // (1e-9: t is the log time in ns, rounded).
    for axis in ["x", "y", "z"] {
        assert!(
            (pose["orientation"][axis].as_f64().unwrap() - (t / 2.0).sin() / 3f64.sqrt()).abs()
                < 1e-9,
            "{v}"
        );
    }
    assert!(
        (pose["orientation"]["w"].as_f64().unwrap() - (t / 2.0).cos()).abs() < 1e-9,
        "{v}"
    );
    publisher.join().unwrap();
    stop_bridge(bridge);
}

/// A scene with a 3D free box (`--scene`: the shipped floating box, solid 1,
/// 0.4 × 0.4 × 0.2, reference point its centre): the client subscribed to
/// `/bodies/scene` gets a `foxglove.SceneUpdate` whose entity `body-1` is a
/// cube at the pose the solver published (moving along x, turned by t rad
/// about (1, 1, 1)/√3) and of the scene box's size. Without the shapes the
/// topic is not advertised and the helper fails on its read timeout.
#[test]
fn a_subscribed_client_gets_the_body_shapes_at_their_live_pose() {
    let prefix = format!("fgbodyscene_{}_", std::process::id());
    let dir = std::env::temp_dir().join(format!("fgbodyscene_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene_path = dir.join("floating_box_3d.toml");
    std::fs::write(&scene_path, sph_scene::shipped::FLOATING_BOX_3D).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let (p, st) = (prefix.clone(), stop.clone());
    let q_of = |time: f64| {
        let (s, c) = (0.5 * time).sin_cos();
        let s = s / 3f64.sqrt();
        [s, s, s, c]
    };
    let publisher = std::thread::spawn(move || {
        let mut pb =
            sph_wire::BodyPublisher::create(&p, 0, 1, 3, 3, Duration::from_secs(5)).unwrap();
        let t = Instant::now();
        let mut k = 0u64;
        while !st.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(60) {
            let time = k as f64 * 0.25;
            let s = sph_wire::BodyState {
                id: 1,
                time,
                pose: sph_wire::BodyPose::spatial([0.4 + time, 0.4, 0.3], q_of(time)),
                ..Default::default()
            };
            pb.publish(k, 10 * k, &[s]).unwrap();
            k += 1;
            std::thread::sleep(Duration::from_millis(50));
        }
        pb.end(false).unwrap();
    });
    let sp = scene_path.display().to_string();
    let (bridge, channel, log_time, msg) =
        bridge_and_first_message(&prefix, "/bodies/scene", &["--scene", &sp]);
    stop.store(true, Ordering::SeqCst);
    assert_eq!(channel["schemaName"], "foxglove.SceneUpdate");
    assert_eq!(channel["encoding"], "json");
    let v: serde_json::Value = serde_json::from_slice(&msg).expect("JSON");
    let e = &v["entities"][0];
    assert_eq!(e["id"], "body-1");
    assert_eq!(e["frame_id"], recorder::foxglove::FRAME_ID);
    let cube = &e["cubes"][0];
    let num = |x: &serde_json::Value| x.as_f64().expect("number");
    // The time of the output sent is k · 0.25 s; the log time is it in ns.
    let t = (log_time as f64 * 1e-9 / 0.25).round() * 0.25;
    let q = q_of(t);
    for (axis, qk) in ["x", "y", "z", "w"].iter().zip(q) {
        assert_eq!(num(&cube["pose"]["orientation"][axis]), qk, "{v}");
    }
    // The centre is the reference point: the published position (to
    // round-off of a rotation of the zero offset).
    for (axis, pk) in ["x", "y", "z"].iter().zip([0.4 + t, 0.4, 0.3]) {
        assert!(
            (num(&cube["pose"]["position"][axis]) - pk).abs() < 1e-15,
            "{v}"
        );
    }
    for (axis, sk) in ["x", "y", "z"]
        .iter()
        .zip([0.6 - 0.2, 0.6 - 0.2, 0.4 - 0.2])
    {
        assert_eq!(num(&cube["size"][axis]), sk, "{v}");
    }
    publisher.join().unwrap();
    stop_bridge(bridge);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A scene with probes (`--scene`): the client subscribed to
/// `/probes/sensor` gets the recorder's JSON sample for a live instant, with
/// the value the solver published (p = 2t at step 10k) and the recorder's
/// JSON schema. Without the probe forwarding the topic is never advertised
/// and the test fails on its 20 s read timeout (checked: it does without
/// `--scene`).
#[test]
fn a_subscribed_client_gets_the_probe_samples_of_a_live_run() {
    let prefix = format!("fgprobes_{}_", std::process::id());
    let dir = std::env::temp_dir().join(format!("fgprobes_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene_path = dir.join("buchner.toml");
    std::fs::write(&scene_path, sph_scene::shipped::BUCHNER_WALL_PRESSURE_2D).unwrap();
    let scene = sph_scene::Scene::load(&scene_path).unwrap();
    let layouts = scene.probe_layouts();
    assert_eq!(layouts[0].0, "sensor");
    let width: usize = layouts[0].1.iter().map(|c| c.1).sum();
    let stop = Arc::new(AtomicBool::new(false));
    let (p, st) = (prefix.clone(), stop.clone());
    let publisher = std::thread::spawn(move || {
        let base = FrameHeader {
            dim: 2,
            ..Default::default()
        };
        let mut pb = sph_wire::ProbePublisher::create(&p, 0, base, Duration::from_secs(5)).unwrap();
        let t = Instant::now();
        let mut k = 0u64;
        while !st.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(60) {
            let time = k as f64 * 0.25;
            let recs: Vec<sph_wire::ProbeRecord> = (0..width)
                .map(|slot| sph_wire::ProbeRecord {
                    value: 2.0 * time + slot as f64,
                    probe: 0,
                    slot: slot as u32,
                })
                .collect();
            pb.publish(10 * k, time, &recs).unwrap();
            k += 1;
            std::thread::sleep(Duration::from_millis(50));
        }
        pb.end(false).unwrap();
    });
    let sp = scene_path.display().to_string();
    let (bridge, channel, log_time, msg) =
        bridge_and_first_message(&prefix, "/probes/sensor", &["--scene", &sp]);
    stop.store(true, Ordering::SeqCst);
    assert_eq!(channel["schemaName"], "sph_lcs.Probe.sensor");
    assert_eq!(channel["encoding"], "json");
    assert_eq!(
        channel["schema"].as_str(),
        Some(recorder::foxglove::probe_json_schema("sensor", &layouts[0].1).as_str())
    );
    let v: serde_json::Value = serde_json::from_slice(&msg).expect("JSON");
    let t = log_time as f64 * 1e-9;
    assert!((v["time"].as_f64().unwrap() - t).abs() < 1e-9, "{v}");
    let k = (t / 0.25).round() as u64;
    assert_eq!(v["step"].as_u64(), Some(10 * k), "{v}");
    let first = &layouts[0].1[0].0;
    assert!(
        (v[first.as_str()].as_f64().unwrap() - 2.0 * t).abs() < 1e-12,
        "{v}"
    );
    publisher.join().unwrap();
    stop_bridge(bridge);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--ridges`: a client subscribed to `/ftle/backward/ridges` gets a
/// `foxglove.SceneUpdate` with the ridge of a live FTLE⁽⁻⁾ frame. The field
/// is a Gaussian ridge λ = exp(−((y − y0)/0.1)²) on a 40 × 40 lattice of
/// the unit square, y0 on the lattice row 20 (a ridge exactly between two
/// rows is not found by the extractor: a known limit, issue 17): every point
/// of the drawn lines lies within Δx of y0, and they span most of the square
/// in x. Without `--ridges` the topic is not advertised (the
/// helper would wait forever: the test would time out instead of passing).
#[test]
fn a_subscribed_client_gets_the_ridges_of_a_live_ftle_frame() {
    const Y0: f64 = 20.5 / 40.0;
    let prefix = format!("fgridges_{}_", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let (n, dx) = (40usize, 1.0 / 40.0);
    let recs: Vec<FtleRecord> = (0..n * n)
        .map(|k| {
            let (x, y) = (((k % n) as f64 + 0.5) * dx, ((k / n) as f64 + 0.5) * dx);
            FtleRecord {
                pos: [x, y, 0.0],
                ftle: (-((y - Y0) / 0.1).powi(2)).exp(),
                id: k as u64,
                ..Default::default()
            }
        })
        .collect();
    let publisher = publish_ftle_backward(&prefix, &stop, recs, 2, dx);
    let (bridge, channel, _, msg) =
        bridge_and_first_message(&prefix, "/ftle/backward/ridges", &["--ridges"]);
    stop.store(true, Ordering::SeqCst);
    assert_eq!(channel["schemaName"], "foxglove.SceneUpdate");
    assert_eq!(channel["encoding"], "json");
    let v: serde_json::Value = serde_json::from_slice(&msg).expect("JSON");
    let e = &v["entities"][0];
    assert_eq!(e["id"], "attracting");
    let lines = e["lines"].as_array().expect("lines");
    assert!(!lines.is_empty(), "no ridge drawn: {v}");
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    for l in lines {
        for q in l["points"].as_array().unwrap() {
            let (x, y) = (q["x"].as_f64().unwrap(), q["y"].as_f64().unwrap());
            assert!((y - Y0).abs() < dx, "ridge point ({x}, {y}) off y = {Y0}");
            (x0, x1) = (x0.min(x), x1.max(x));
        }
    }
    assert!(x1 - x0 > 0.6, "the ridge spans x {x0}..{x1}");
    publisher.join().unwrap();
    stop_bridge(bridge);
}

/// `--ridges` with a 3D `--scene`: `/ftle/backward/ridges` is advertised as
/// a `foxglove.PointCloud` of the ridge surface's points with normals
/// (x, y, z, nx, ny, nz, ftle: `sph_wire::RidgeSurfaceRecord`), the
/// recorder's 3D layout. The frames are a Gaussian ridge on the sphere of
/// radius 0.3 on a 21³ lattice (Δx = 0.05, h = 2Δx): every point lies
/// within Δx of the sphere (the operator's accuracy is `ftle`'s
/// `ridge_surfaces.rs`) with a unit normal, and there are more than 100.
#[test]
fn a_subscribed_client_gets_the_ridge_surface_of_a_live_3d_ftle_frame() {
    let prefix = format!("fgsurf_{}_", std::process::id());
    let dir = std::env::temp_dir().join(format!("fgsurf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("abc.toml");
    std::fs::write(
        &scene,
        "name = \"abc\"\nkind = \"kinematic\"\ndim = 3\n\n[domain]\nmin = [0.0, 0.0, 0.0]\nmax = [1.0, 1.0, 1.0]\n\n[resolution]\ndx = 0.05\nh_over_dx = 2.0\n\n[time]\nend = 1.0\noutput_interval = 0.1\ndt = 0.01\n\n[flow]\ntype = \"abc\"\na = 1.0\nb = 1.0\nc = 1.0\n\n[[fluid-block]]\nmin = [0.0, 0.0, 0.0]\nmax = [1.0, 1.0, 1.0]\n",
    )
    .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let (n, dx, r0) = (21usize, 0.05, 0.3);
    let recs: Vec<FtleRecord> = (0..n * n * n)
        .map(|k| {
            let c = [k % n, (k / n) % n, k / (n * n)].map(|i| i as f64 * dx - 0.5);
            let d = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() - r0;
            FtleRecord {
                pos: c,
                ftle: (-(d / 0.1).powi(2)).exp(),
                id: k as u64,
                ..Default::default()
            }
        })
        .collect();
    let publisher = publish_ftle_backward(&prefix, &stop, recs, 3, dx);
    let scene_arg = scene.to_str().unwrap().to_string();
    let (bridge, channel, _, msg) = bridge_and_first_message(
        &prefix,
        "/ftle/backward/ridges",
        &["--ridges", "--scene", &scene_arg],
    );
    stop.store(true, Ordering::SeqCst);
    assert_eq!(channel["schemaName"], "foxglove.PointCloud");
    let (stride, data) = parse_point_cloud(&msg).expect("a PointCloud");
    assert_eq!(
        stride as usize,
        std::mem::size_of::<sph_wire::RidgeSurfaceRecord>()
    );
    let pts = sph_wire::RidgeSurfaceRecord::from_bytes(data).expect("records");
    assert!(pts.len() > 100, "{} surface points", pts.len());
    for q in &pts {
        let r = (q.pos[0].powi(2) + q.pos[1].powi(2) + q.pos[2].powi(2)).sqrt();
        assert!((r - r0).abs() <= dx, "point {:?} off the sphere", q.pos);
        let l = (q.normal[0].powi(2) + q.normal[1].powi(2) + q.normal[2].powi(2)).sqrt();
        assert!((l - 1.0).abs() < 1e-12);
    }
    publisher.join().unwrap();
    stop_bridge(bridge);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A thread publishing `recs` as FTLE⁻ frames of dimension `dim` (h = 2Δx)
/// on `prefix` every 50 ms until `stop` (at most 60 s), then the end marker.
fn publish_ftle_backward(
    prefix: &str,
    stop: &Arc<AtomicBool>,
    recs: Vec<FtleRecord>,
    dim: u32,
    dx: f64,
) -> std::thread::JoinHandle<()> {
    let (p, st) = (prefix.to_string(), stop.clone());
    std::thread::spawn(move || {
        let node = WireNode::create(&p, "publisher").unwrap();
        let mut pb = StreamPublisher::<FtleRecord>::create(
            &node,
            Stream::FtleBackward,
            0,
            recs.len(),
            Duration::from_secs(5),
        )
        .unwrap();
        let t = Instant::now();
        let mut k = 0;
        while !st.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(60) {
            let h = FrameHeader {
                index: k,
                time: k as f64 * 0.5,
                dim,
                h: 2.0 * dx,
                dx,
                ..Default::default()
            };
            pb.send_with(h, recs.len(), |i| recs[i]).unwrap();
            k += 1;
            std::thread::sleep(Duration::from_millis(50));
        }
        pb.send_end(FrameHeader::default()).unwrap();
    })
}
