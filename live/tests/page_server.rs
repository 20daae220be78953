//! The page server without a run: routes, status JSON, PNG pictures, the
//! loopback default; and the lossy contract on the wire (a live view that
//! joins mid-run and never reads does not make the publisher wait).

use sph_live::{app::App, http, store::Store, LiveOptions};
use sph_wire::frame::Frame;
use sph_wire::{
    FrameHeader, ParticleRecord, Received, Stream, StreamPublisher, StreamSubscriber,
    SubscriberRole, WireNode,
};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn get(addr: std::net::SocketAddr, path: &str) -> (u16, Vec<(String, String)>, Vec<u8>) {
    let mut s = TcpStream::connect(addr).expect("connect");
    write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").expect("write");
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).expect("read");
    let at = buf.windows(4).position(|w| w == b"\r\n\r\n").expect("head");
    let head = String::from_utf8_lossy(&buf[..at]).to_string();
    let mut lines = head.lines();
    let status = lines
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|c| c.parse().ok())
        .expect("status line");
    let headers = lines
        .filter_map(|l| l.split_once(": "))
        .map(|(k, v)| (k.to_ascii_lowercase(), v.to_string()))
        .collect();
    (status, headers, buf[at + 4..].to_vec())
}

fn decode_png(b: &[u8]) -> (u32, u32, Vec<u8>) {
    let d = png::Decoder::new(b);
    let mut r = d.read_info().expect("png header");
    let mut px = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut px).expect("png data");
    (info.width, info.height, px)
}

fn block_frame(index: u64, shift: f64) -> Frame<ParticleRecord> {
    let n = 30;
    let dx = 0.02;
    let records = (0..n * n)
        .map(|k| {
            let (x, y) = ((k % n) as f64 * dx, (k / n) as f64 * dx);
            ParticleRecord {
                pos: [x + shift, y, 0.0],
                vel: [-y, x, 0.0],
                pressure: y,
                volume: dx * dx,
                id: k as u64,
                flags: u32::from(k / n == n - 1),
                ..Default::default()
            }
        })
        .collect();
    Frame {
        header: FrameHeader {
            index,
            time: index as f64 * 0.1,
            h: 2.0 * dx,
            dim: 2,
            count: (n * n) as u64,
            ..Default::default()
        },
        log_time: 0,
        records,
        exact_header: true,
    }
}

/// Serve `app` on an ephemeral loopback port in a thread.
fn serve(app: Arc<App>) -> (std::net::SocketAddr, Arc<AtomicBool>) {
    let opts = LiveOptions {
        ipc_prefix: "unused".into(),
        bind: "127.0.0.1".parse().unwrap(),
        port: Some(0),
        status_file: None,
        scene: None,
    };
    let l = sph_live::bind(&opts).expect("bind");
    let addr = l.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    std::thread::spawn(move || http::serve(l, &s, Arc::new(move |p, q| app.handle(p, q))));
    (addr, stop)
}

#[test]
fn binds_to_loopback_unless_told_otherwise() {
    use clap::Parser;
    let o = LiveOptions::parse_from(["live-view", "--ipc-prefix", "p", "--port", "0"]);
    assert!(o.bind.is_loopback(), "default bind {}", o.bind);
    let l = sph_live::bind(&o).expect("bind");
    let a = l.local_addr().unwrap();
    assert_eq!(a.ip().to_string(), "127.0.0.1");
    assert_ne!(a.port(), 0);
    assert_eq!(
        sph_live::url_of(&l).unwrap(),
        format!("http://127.0.0.1:{}/", a.port())
    );
}

#[test]
fn page_status_and_pictures_are_served() {
    let store = Arc::new(Store::new());
    let status = std::env::temp_dir().join(format!("live-status-{}.json", std::process::id()));
    std::fs::write(
        &status,
        r#"{"phase":"running","frames":3,"processes":[{"name":"solver","alive":true,"essential":true}]}"#,
    )
    .unwrap();
    let scene = "[[solid]]\nshape = { type = \"container\", min = [0.0, 0.0], max = [1.0, 1.0] }\n";
    let app = Arc::new(App::new(
        store.clone(),
        Some(scene),
        Some(status.clone()),
        "http://test/".into(),
    ));
    let (addr, _stop) = serve(app);

    // The page is self-contained: no external script, style or image.
    let (code, h, body) = get(addr, "/");
    assert_eq!(code, 200);
    assert!(h
        .iter()
        .any(|(k, v)| k == "content-type" && v.starts_with("text/html")));
    let page = String::from_utf8(body).unwrap();
    assert!(page.contains("<script>") && page.contains("/status.json"));
    for needle in ["http://", "https://", "src=\"//"] {
        assert!(!page.contains(needle), "page refers to {needle}");
    }

    // Before any frame: a "waiting" picture, still a PNG.
    let (code, h, body) = get(addr, "/frame.png?field=speed");
    assert_eq!(code, 200);
    assert!(h.iter().any(|(k, v)| k == "x-frame-index" && v == "none"));
    decode_png(&body);

    // With frames: every field draws, at the requested width.
    {
        let mut l = store.lock();
        let f = block_frame(4, 0.0);
        l.push_surface(sph_live::store::SurfaceInfo::of(4, &f.records));
        l.particles_count.count(&f.header);
        let ftle = Frame {
            header: FrameHeader {
                horizon: 0.4,
                kind: sph_wire::kind::FTLE_BACKWARD,
                ..f.header
            },
            log_time: 0,
            records: f
                .records
                .iter()
                .map(|r| sph_wire::FtleRecord {
                    pos: r.pos,
                    ftle: r.pos[0],
                    id: r.id,
                    ..Default::default()
                })
                .collect(),
            exact_header: true,
        };
        l.backward_count.count(&ftle.header);
        l.backward = Some(Arc::new(ftle));
        l.particles = Some(Arc::new(f));
    }
    let mut pictures = Vec::new();
    for field in ["ftle_backward", "speed", "pressure", "vorticity"] {
        let (code, h, body) = get(addr, &format!("/frame.png?field={field}&w=500&range=auto"));
        assert_eq!(code, 200, "{field}");
        assert!(
            h.iter().any(|(k, v)| k == "x-frame-index" && v == "4"),
            "{field}: {h:?}"
        );
        let (w, _, px) = decode_png(&body);
        assert_eq!(w, 500);
        pictures.push(px);
    }
    assert_ne!(pictures[0], pictures[1], "fields draw differently");
    // FTLE⁺ has not arrived: a waiting picture, not an error.
    let (_, h, _) = get(addr, "/frame.png?field=ftle_forward");
    assert!(h.iter().any(|(k, v)| k == "x-frame-index" && v == "none"));
    // A fixed range changes the picture.
    let (_, _, fixed) = get(addr, "/frame.png?field=speed&w=500&range=0,100");
    assert_ne!(decode_png(&fixed).2, pictures[1]);
    // Bad queries are 400 with a message naming the key.
    let (code, _, body) = get(addr, "/frame.png?field=speed&range=2,1");
    assert_eq!(code, 400);
    assert!(String::from_utf8_lossy(&body).contains("range"));
    assert_eq!(get(addr, "/nope").0, 404);

    // Status: the view's counters plus launch's file.
    let (code, _, body) = get(addr, "/status.json");
    assert_eq!(code, 200);
    let v: serde_json::Value = serde_json::from_slice(&body).expect("status is JSON");
    assert_eq!(v["streams"]["particles"]["index"], 4);
    assert_eq!(v["streams"]["particles"]["received"], 1);
    assert_eq!(v["streams"]["ftle_forward"]["received"], 0);
    assert_eq!(v["lag"]["ftle_backward"]["frames"], 0);
    assert_eq!(v["launch"]["phase"], "running");
    assert_eq!(v["launch"]["processes"][0]["name"], "solver");
    assert_eq!(v["launch_stale"], false);
    assert!(v["render"]["count"].as_u64().unwrap() >= 5);
    let _ = std::fs::remove_file(&status);
}

#[test]
fn a_stalled_client_costs_the_server_one_thread_not_the_pictures() {
    let store = Arc::new(Store::new());
    store.lock().particles = Some(Arc::new(block_frame(1, 0.0)));
    let app = Arc::new(App::new(store, None, None, "http://test/".into()));
    let (addr, _stop) = serve(app);
    // Connects, sends half a request line and never reads.
    let mut stalled = TcpStream::connect(addr).unwrap();
    stalled.write_all(b"GET /frame.png?fie").unwrap();
    let t = Instant::now();
    let (code, _, body) = get(addr, "/frame.png?field=speed");
    assert_eq!(code, 200);
    decode_png(&body);
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    drop(stalled);
}

/// Publish `n` frames as fast as the lossless subscriber takes them, with a
/// live view that joins after `join_after` frames and then never reads.
#[test]
fn a_live_view_that_stops_reading_never_makes_the_publisher_wait() {
    // Before the fix this test exercises, the publisher blocked forever on a
    // view that joined between two reads of the subscriber list: fail loudly
    // instead of hanging the test run.
    std::thread::spawn(|| {
        std::thread::sleep(Duration::from_secs(120));
        eprintln!("a_live_view_that_stops_reading…: publisher still blocked after 120 s");
        std::process::exit(1);
    });
    let prefix = format!("livestall_{}_", std::process::id());
    let n = 120u64;
    let (p2, p3) = (prefix.clone(), prefix.clone());
    // Lossless reader (the recorder's role), slowed a little so the publisher
    // does wait for it now and then: those waits must be the only ones.
    let reader = std::thread::spawn(move || {
        let node = WireNode::create(&p2, "reader").unwrap();
        let mut sub = StreamSubscriber::<ParticleRecord>::create(
            &node,
            Stream::Frames,
            SubscriberRole::Other(0),
        )
        .unwrap();
        let mut got = 0u64;
        loop {
            match sub.next(Duration::from_secs(20)).unwrap() {
                Received::Frame(_) => {
                    got += 1;
                    std::thread::sleep(Duration::from_millis(2));
                }
                Received::End { frames_sent, .. } => return (got, frames_sent),
                Received::PublisherLost => panic!("publisher lost"),
                Received::Idle => panic!("idle after {got}"),
            }
        }
    });
    let joined = Arc::new(AtomicBool::new(false));
    let release = Arc::new(AtomicBool::new(false));
    let (j, r) = (joined.clone(), release.clone());
    let stalled = std::thread::spawn(move || {
        // Wait until the publisher exists, then join mid-run.
        std::thread::sleep(Duration::from_millis(300));
        let node = WireNode::create(&p3, "stalled-view").unwrap();
        let mut sub = StreamSubscriber::<ParticleRecord>::create(
            &node,
            Stream::Frames,
            SubscriberRole::LiveView(0),
        )
        .unwrap();
        sub.wait_ready(Duration::from_secs(10)).unwrap();
        j.store(true, std::sync::atomic::Ordering::SeqCst);
        while !r.load(std::sync::atomic::Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(5));
        }
        // Only what fit in its queue ever reached it.
        let mut queued = 0;
        while let Ok(Received::Frame(_)) = sub.poll() {
            queued += 1;
        }
        queued
    });
    let node = WireNode::create(&prefix, "publisher").unwrap();
    let mut publisher = StreamPublisher::<ParticleRecord>::create(
        &node,
        Stream::Frames,
        1,
        1000,
        Duration::from_secs(20),
    )
    .unwrap();
    let frame = block_frame(0, 0.0);
    let mut k = 0;
    while k < n {
        let h = FrameHeader {
            index: k,
            ..frame.header
        };
        publisher
            .send_with(h, frame.records.len(), |i| frame.records[i])
            .unwrap();
        k += 1;
        if k == 10 {
            // Hold on until the view has joined, so most frames go out with it stalled.
            let t = Instant::now();
            while !joined.load(std::sync::atomic::Ordering::SeqCst) {
                assert!(t.elapsed() < Duration::from_secs(20), "view never joined");
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
    let stats = publisher.stats();
    publisher.send_end(frame.header).unwrap();
    release.store(true, std::sync::atomic::Ordering::SeqCst);
    let (got, sent) = reader.join().unwrap();
    let queued = stalled.join().unwrap();
    eprintln!("lossless reader {got}/{n}, stalled view held {queued}, stats {stats:?}");
    assert_eq!((got, sent), (n, n), "the lossless subscriber lost frames");
    assert!(
        stats.live_view_discards > 0,
        "the stalled view's queue never filled: {stats:?}"
    );
    assert!(
        !stats.waited_on_live_view,
        "the publisher waited on the stalled live view: {stats:?}"
    );
    assert!(queued <= sph_wire::transport::SUBSCRIBER_BUFFER, "{queued}");
}
