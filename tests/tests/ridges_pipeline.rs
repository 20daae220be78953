//! LCS ridges through the real pipeline (issue 17): `launch --ridges` on a
//! coarse unsteady double gyre records, beside every FTLE frame, its ridges
//! on `<FTLE topic>/ridges` as a `foxglove.SceneUpdate` of line strips
//! (JSON with its schema), and they are the curves `ftle::ridges` extracts
//! from that recorded frame. Without `--ridges` no ridge topic is written.

use sph_lcs_tests::procs::{fresh_dir, pipeline_bins, Launched};
use sph_wire::FtleRecord;
use std::collections::BTreeMap;
use std::path::Path;

/// The shipped double gyre at Δx = 0.02 (5,000 tracers), to t = 6 s, a
/// frame every 0.5 s; T⁺ = 2.5 s.
fn scene() -> String {
    sph_scene::shipped::by_name("double_gyre_2d.toml")
        .expect("shipped")
        .replace("dx = 0.01", "dx = 0.02")
        .replace("end = 15.0", "end = 6.0")
}

fn launch(dir: &Path, ridges: bool) -> std::path::PathBuf {
    let scene_path = dir.join("gyre.toml");
    std::fs::write(&scene_path, scene()).expect("scene");
    let out = dir.join(if ridges { "ridges.mcap" } else { "plain.mcap" });
    let mut args = vec![
        scene_path.to_str().unwrap().to_string(),
        "-o".into(),
        out.to_str().unwrap().to_string(),
    ];
    if ridges {
        args.push("--ridges".into());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut l = Launched::start(&pipeline_bins().join("launch"), &args, dir, &[], false);
    let st = l.wait(std::time::Duration::from_secs(240));
    assert!(st.success(), "launch failed: {st:?}\n{}", l.err());
    out
}

/// log time → payload of every message on `topic`, and the topic's schema name.
fn topic(buf: &[u8], topic: &str) -> (BTreeMap<u64, Vec<u8>>, Option<String>) {
    let mut out = BTreeMap::new();
    let mut schema = None;
    for m in mcap::MessageStream::new(buf).expect("mcap") {
        let m = m.expect("valid message");
        if m.channel.topic == topic {
            schema = m.channel.schema.as_ref().map(|s| s.name.clone());
            out.insert(m.log_time, m.data.to_vec());
        }
    }
    (out, schema)
}

#[test]
fn launch_ridges_records_the_ridges_of_every_ftle_frame() {
    let dir = fresh_dir("ridges");
    let out = launch(&dir, true);
    let buf = std::fs::read(&out).expect("recording");
    for (ftle_topic, id) in [
        ("/ftle/backward", "attracting"),
        ("/ftle/forward", "repelling"),
    ] {
        let (frames, _) = topic(&buf, ftle_topic);
        let (ridges, schema) = topic(&buf, &format!("{ftle_topic}/ridges"));
        assert!(frames.len() >= 5, "{ftle_topic}: {} frames", frames.len());
        assert_eq!(schema.as_deref(), Some("foxglove.SceneUpdate"));
        assert_eq!(
            ridges.keys().collect::<Vec<_>>(),
            frames.keys().collect::<Vec<_>>(),
            "{ftle_topic}: one ridge message per FTLE frame, at its time"
        );
        let mut drawn = 0;
        for (t, msg) in &ridges {
            let v: serde_json::Value = serde_json::from_slice(msg).expect("JSON");
            let e = &v["entities"][0];
            assert_eq!(e["id"], id);
            assert_eq!(e["frame_id"], recorder::foxglove::FRAME_ID);
            let got: Vec<Vec<[f64; 2]>> = e["lines"]
                .as_array()
                .expect("lines")
                .iter()
                .map(|l| {
                    assert_eq!(l["type"], 0, "LINE_STRIP");
                    l["points"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|p| [p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap()])
                        .collect()
                })
                .collect();
            // The same extraction on the recorded frame (h = 2Δx = 0.04).
            let (_, data) =
                recorder::foxglove::parse_point_cloud(&frames[t]).expect("a PointCloud");
            let recs = FtleRecord::from_bytes(data).expect("records");
            let pos: Vec<[f64; 3]> = recs.iter().map(|r| r.pos).collect();
            let vals: Vec<f64> = recs.iter().map(|r| r.ftle).collect();
            let want: Vec<Vec<[f64; 2]>> = ftle::ridges::extract_xy(
                &pos,
                &vals,
                &[],
                0.02,
                &ftle::ridges::RidgeParams::new(0.04),
            )
            .expect("ridges")
            .iter()
            .map(|l| l.points.iter().map(|q| [q.x, q.y]).collect())
            .collect();
            assert_eq!(got, want, "{ftle_topic} at t = {t} ns");
            drawn += got.len();
        }
        assert!(drawn > 0, "{ftle_topic}: no ridge in any frame");
    }
    let plain = std::fs::read(launch(&dir, false)).expect("recording");
    assert!(topic(&plain, "/ftle/backward/ridges").0.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

/// 3D: `launch --ridges` on a kinematic ABC flow (A = 1, B = √(2/3),
/// C = √(1/3), 16³ tracers in [0, 2π]³, to t = 3 s, a frame every 0.5 s)
/// records, beside every FTLE frame, its ridge surface as a
/// `foxglove.PointCloud` of points with normals on `<FTLE topic>/ridges`,
/// and they are the points `ftle::ridges::extract_surface` gives for that
/// recorded frame (volume Δx³, h = 2Δx), bit for bit; some frame has points.
#[test]
fn launch_ridges_records_the_ridge_surface_of_every_3d_ftle_frame() {
    let dir = fresh_dir("ridges3d");
    let dx = 2.0 * std::f64::consts::PI / 16.0;
    let scene = format!(
        "name = \"abc-3d\"\nkind = \"kinematic\"\ndim = 3\n\n[domain]\nmin = [0.0, 0.0, 0.0]\nmax = [{l}, {l}, {l}]\n\n[resolution]\ndx = {dx}\nh_over_dx = 2.0\n\n[time]\nend = 3.0\noutput_interval = 0.5\ndt = 0.01\n\n[flow]\ntype = \"abc\"\na = 1.0\nb = 0.816496580927726\nc = 0.5773502691896257\n\n[[fluid-block]]\nmin = [0.0, 0.0, 0.0]\nmax = [{l}, {l}, {l}]\n\n[ftle]\nforward_horizon = 1.0\n",
        l = 2.0 * std::f64::consts::PI
    );
    let scene_path = dir.join("abc.toml");
    std::fs::write(&scene_path, scene).expect("scene");
    let out = dir.join("abc.mcap");
    let args = [
        scene_path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--ridges",
    ];
    let mut l = Launched::start(&pipeline_bins().join("launch"), &args, &dir, &[], false);
    let st = l.wait(std::time::Duration::from_secs(240));
    assert!(st.success(), "launch failed: {st:?}\n{}", l.err());
    let buf = std::fs::read(&out).expect("recording");
    let mut points = 0;
    for ftle_topic in ["/ftle/backward", "/ftle/forward"] {
        let (frames, _) = topic(&buf, ftle_topic);
        let (ridges, schema) = topic(&buf, &format!("{ftle_topic}/ridges"));
        assert!(frames.len() >= 4, "{ftle_topic}: {} frames", frames.len());
        assert_eq!(schema.as_deref(), Some("foxglove.PointCloud"));
        assert_eq!(
            ridges.keys().collect::<Vec<_>>(),
            frames.keys().collect::<Vec<_>>(),
            "{ftle_topic}: one ridge message per FTLE frame, at its time"
        );
        for (t, msg) in &ridges {
            let (stride, data) = recorder::foxglove::parse_point_cloud(msg).expect("a PointCloud");
            assert_eq!(
                stride as usize,
                std::mem::size_of::<sph_wire::RidgeSurfaceRecord>()
            );
            let got = sph_wire::RidgeSurfaceRecord::from_bytes(data).expect("records");
            let (_, fdata) =
                recorder::foxglove::parse_point_cloud(&frames[t]).expect("a PointCloud");
            let recs = FtleRecord::from_bytes(fdata).expect("records");
            let pos: Vec<glam::DVec3> = recs
                .iter()
                .map(|r| glam::DVec3::from_array(r.pos))
                .collect();
            let vals: Vec<f64> = recs.iter().map(|r| r.ftle).collect();
            let want = ftle::ridges::extract_surface(
                &pos,
                &vals,
                &vec![dx * dx * dx; recs.len()],
                &ftle::ridges::RidgeParams::new(2.0 * dx),
            )
            .expect("ridge surface");
            assert_eq!(got.len(), want.len(), "{ftle_topic} at t = {t} ns");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(g.pos, w.p.to_array());
                assert_eq!(g.normal, w.normal.to_array());
                assert_eq!(g.ftle.to_bits(), w.value.to_bits());
            }
            points += got.len();
        }
    }
    println!("{points} ridge-surface points over both directions");
    assert!(points > 0, "no ridge surface in any frame");
    let _ = std::fs::remove_dir_all(&dir);
}
