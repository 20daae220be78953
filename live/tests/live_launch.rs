//! `launch --live` end to end: the real solver, daemon, recorder and
//! live-view, a real headless browser (Debian's `chromium`) opening the page,
//! and a client that stops reading.
//!
//! The browser test fails when chromium is missing, unless
//! `SPH_LCS_SKIP_BROWSER=1` is set (`SPH_LCS_CHROMIUM` names another binary).

use sph_lcs_tests::procs::{pipeline_bins, Launched};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sphlcs-live-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The directory holding launch, solver, ftle-daemon, recorder and live-view.
fn bins() -> &'static Path {
    let d = pipeline_bins();
    let lv = Path::new(env!("CARGO_BIN_EXE_live-view"));
    assert_eq!(lv.parent(), Some(d), "live-view is built next to launch");
    d
}

fn scene(dir: &Path) -> PathBuf {
    let p = dir.join("scene.toml");
    std::fs::write(&p, launch::DEFAULT_SCENE).expect("scene");
    p
}

fn start_launch(dir: &Path, args: &[&str]) -> Launched {
    Launched::start(&bins().join("launch"), args, dir, &[], false)
}

fn http_get(url: &str, path: &str) -> Vec<u8> {
    let host = url
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .to_string();
    let mut s = TcpStream::connect(&host).expect("connect to live-view");
    write!(s, "GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n").expect("request");
    let mut b = Vec::new();
    s.read_to_end(&mut b).expect("response");
    let at = b.windows(4).position(|w| w == b"\r\n\r\n").expect("head") + 4;
    b[at..].to_vec()
}

fn status(url: &str) -> serde_json::Value {
    serde_json::from_slice(&http_get(url, "/status.json")).expect("status JSON")
}

fn frames_recorded(url: &str) -> u64 {
    status(url)["launch"]["frames"].as_u64().unwrap_or(0)
}

fn wait_frames(url: &str, n: u64, guard: Duration) {
    let t = Instant::now();
    while frames_recorded(url) < n {
        assert!(t.elapsed() < guard, "fewer than {n} frames after {guard:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The chromium binary, or `None` when the test may skip the browser.
fn chromium() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("SPH_LCS_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    for c in ["/usr/bin/chromium", "/usr/bin/chromium-browser"] {
        if Path::new(c).is_file() {
            return Some(PathBuf::from(c));
        }
    }
    if std::env::var("SPH_LCS_SKIP_BROWSER").as_deref() == Ok("1") {
        eprintln!("SKIPPED: no chromium and SPH_LCS_SKIP_BROWSER=1");
        return None;
    }
    panic!(
        "chromium not found (/usr/bin/chromium): install it (apt-get install -y chromium, as .ci/run does), \
         point SPH_LCS_CHROMIUM at a binary, or set SPH_LCS_SKIP_BROWSER=1 to skip the browser test"
    );
}

/// Headless chromium with the flags that keep it off the (closed) network.
fn browser(bin: &Path, profile: &Path) -> Command {
    let mut c = Command::new(bin);
    c.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .stdin(Stdio::null())
    .stderr(Stdio::null());
    c
}

/// The page's DOM after its scripts ran for a few (virtual) seconds.
fn dump_dom(bin: &Path, profile: &Path, url: &str) -> String {
    let out = browser(bin, profile)
        .args(["--virtual-time-budget=4000", "--dump-dom", url])
        .output()
        .expect("chromium runs");
    assert!(out.status.success(), "chromium --dump-dom failed");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn screenshot(bin: &Path, profile: &Path, url: &str, file: &Path) -> (u32, u32, Vec<u8>) {
    let st = browser(bin, profile)
        .args(["--virtual-time-budget=4000", "--window-size=1300,900"])
        .arg(format!("--screenshot={}", file.display()))
        .arg(url)
        .stdout(Stdio::null())
        .status()
        .expect("chromium runs");
    assert!(st.success(), "chromium --screenshot failed");
    let d = png::Decoder::new(std::fs::File::open(file).expect("screenshot written"));
    let mut r = d.read_info().expect("png");
    let mut px = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut px).expect("png data");
    px.truncate(info.buffer_size());
    let ch = info.color_type.samples();
    // Keep RGB only.
    let rgb = px
        .chunks(ch)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect::<Vec<u8>>();
    (info.width, info.height, rgb)
}

/// The `data-frame` of the page's picture, when it shows a frame.
fn shown_frame(dom: &str) -> Option<u64> {
    let img = &dom[dom.find("id=\"frame\"")?..];
    let img = &img[..img.find('>')?];
    let v = &img[img.find("data-frame=\"")? + 12..];
    v[..v.find('"')?].parse().ok()
}

fn alive_in_dom(dom: &str, name: &str) -> bool {
    dom.split("<li ")
        .any(|li| li.contains(&format!("id=\"proc-{name}\"")) && li.contains("data-alive=\"true\""))
}

#[test]
fn browser_shows_the_picture_changing_and_every_process_running() {
    let Some(chrome) = chromium() else { return };
    let dir = tmpdir("browser");
    let sc = scene(&dir);
    let out = dir.join("run.mcap");
    let mut l = start_launch(
        &dir,
        &[
            sc.to_str().unwrap(),
            "--end",
            "0.6",
            "-o",
            out.to_str().unwrap(),
            "--live=0",
        ],
    );
    let line = l.wait_line(
        "launch: live view at http://127.0.0.1:",
        Duration::from_secs(60),
    );
    let url = line.rsplit(' ').next().unwrap().to_string();
    wait_frames(&url, 3, Duration::from_secs(120));
    let profile = dir.join("chromium-profile");
    let dom1 = dump_dom(&chrome, &profile, &url);
    let shot1 = screenshot(&chrome, &profile, &url, &dir.join("shot1.png"));
    let f1 = shown_frame(&dom1).unwrap_or_else(|| panic!("no frame shown:\n{dom1}"));
    for p in ["solver", "ftle-daemon", "recorder", "live-view"] {
        assert!(alive_in_dom(&dom1, p), "{p} not shown running:\n{dom1}");
    }
    assert!(dom1.contains("id=\"steps\""), "status panel missing");
    let later = frames_recorded(&url) + 4;
    wait_frames(&url, later, Duration::from_secs(120));
    let dom2 = dump_dom(&chrome, &profile, &url);
    let shot2 = screenshot(&chrome, &profile, &url, &dir.join("shot2.png"));
    let f2 = shown_frame(&dom2).unwrap_or_else(|| panic!("no frame shown:\n{dom2}"));
    assert!(f2 > f1, "the page showed frame {f1}, then {f2}");
    // The picture area (left of the status panel, below the controls) changed.
    let (w, h, a) = &shot1;
    let (_, _, b) = &shot2;
    let region = |px: &Vec<u8>| -> Vec<u8> {
        (130..*h as usize)
            .flat_map(|y| {
                let row = y * *w as usize * 3;
                px[row..row + (*w as usize * 6 / 10) * 3].to_vec()
            })
            .collect()
    };
    let (ra, rb) = (region(a), region(b));
    let changed = ra
        .chunks(3)
        .zip(rb.chunks(3))
        .filter(|(x, y)| x != y)
        .count();
    assert!(
        changed > 1000,
        "only {changed} pixels of the picture changed"
    );
    // Viridis colours are on screen (the picture was drawn, not a blank page).
    let purple = ra
        .chunks(3)
        .filter(|p| p[2] > 60 && p[0] < 90 && p[1] < 90)
        .count();
    assert!(purple > 1000, "no viridis-coloured particles on the page");
    let st = l.wait(Duration::from_secs(300));
    assert!(st.success(), "launch failed: {st:?}\n{}", l.err());
    assert!(
        l.out().contains("live      http://127.0.0.1:"),
        "{}",
        l.out()
    );
    eprintln!("page showed frames {f1} then {f2}; {changed} pixels changed");
}

/// `(particle-steps/s, frames recorded, frames the solver sent)` from launch's output.
fn run_figures(l: &Launched) -> (f64, u64, u64) {
    let e = l.err();
    let rate = e
        .lines()
        .find(|x| x.contains("particle-steps/s"))
        .and_then(|x| x.split(": ").last())
        .and_then(|x| x.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no solver rate:\n{e}"));
    let rec = e
        .lines()
        .find(|x| x.contains("particle frames (solver sent"))
        .unwrap_or_else(|| panic!("no recorder line:\n{e}"));
    let got: u64 = rec
        .split("recorder: ")
        .nth(1)
        .and_then(|x| x.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .expect("recorded count");
    let sent: u64 = rec
        .split("solver sent ")
        .nth(1)
        .and_then(|x| x.split(')').next())
        .and_then(|x| x.parse().ok())
        .expect("sent count");
    (rate, got, sent)
}

#[test]
fn a_client_that_stops_reading_neither_slows_the_solver_nor_loses_frames() {
    let dir = tmpdir("stall");
    let sc = scene(&dir);
    let end = "0.3";
    // Without any viewer.
    let out_a = dir.join("plain.mcap");
    let mut a = start_launch(
        &dir,
        &[
            sc.to_str().unwrap(),
            "--end",
            end,
            "-o",
            out_a.to_str().unwrap(),
        ],
    );
    assert!(a.wait(Duration::from_secs(300)).success(), "{}", a.err());
    let (rate_a, got_a, sent_a) = run_figures(&a);
    assert_eq!(got_a, sent_a);

    // With the live view, an HTTP client that stalls mid-request, and a
    // live-view subscriber that joins and never reads.
    let out_b = dir.join("stalled.mcap");
    let mut b = start_launch(
        &dir,
        &[
            sc.to_str().unwrap(),
            "--end",
            end,
            "-o",
            out_b.to_str().unwrap(),
            "--live=0",
            "--forward-lag",
            "5",
        ],
    );
    let prefix_line = b.wait_line(" prefix ", Duration::from_secs(60));
    let prefix = prefix_line
        .split(" prefix ")
        .nth(1)
        .and_then(|r| r.split(':').next())
        .expect("prefix")
        .to_string();
    let node = sph_wire::WireNode::create(&prefix, "stalled-test-view").expect("node");
    let mut stalled = sph_wire::StreamSubscriber::<sph_wire::ParticleRecord>::create(
        &node,
        sph_wire::Stream::Frames,
        sph_wire::SubscriberRole::LiveView(1),
    )
    .expect("stalled subscriber");
    stalled
        .wait_ready(Duration::from_secs(60))
        .expect("the solver's publisher appears");
    let url_line = b.wait_line("launch: live view at ", Duration::from_secs(60));
    let url = url_line.rsplit(' ').next().unwrap().to_string();
    let host = url.trim_start_matches("http://").trim_end_matches('/');
    let mut http_stall = TcpStream::connect(host).expect("connect");
    http_stall
        .write_all(b"GET /frame.png?field=ftle_backward HTTP/1.1\r\n")
        .expect("half a request");
    assert!(b.wait(Duration::from_secs(300)).success(), "{}", b.err());
    let (rate_b, got_b, sent_b) = run_figures(&b);
    // Every frame the solver sent is in the recording.
    assert_eq!(got_b, sent_b, "frames lost from the recording");
    assert!(sent_b > sph_wire::transport::SUBSCRIBER_BUFFER as u64);
    // The stalled subscriber's queue (4) was full from the 5th frame on: the
    // publisher discarded its copies instead of waiting (had it waited, the
    // run would never have finished). It is not read afterwards: the frames
    // it holds point into data segments the finished solver has unmapped.
    drop(stalled);
    drop(http_stall);
    let ratio = rate_b / rate_a;
    eprintln!(
        "solver particle-steps/s: {rate_a:.4e} without a viewer, {rate_b:.4e} with live-view + stalled clients: ratio {ratio:.3}; \
         frames {got_b}/{sent_b} recorded"
    );
    // Gross failure only (timings are for benchmarks): a publisher blocked on
    // the stalled view would not finish at all.
    assert!(ratio > 0.3, "ratio {ratio}");
}

#[test]
fn a_live_view_that_cannot_start_is_reported_and_the_run_goes_on() {
    let dir = tmpdir("busy-port");
    let sc = scene(&dir);
    let out = dir.join("run.mcap");
    // Hold the port the live view is told to use.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a port");
    let port = taken.local_addr().unwrap().port();
    let live = format!("--live={port}");
    let mut l = start_launch(
        &dir,
        &[
            sc.to_str().unwrap(),
            "--end",
            "0.1",
            "-o",
            out.to_str().unwrap(),
            &live,
        ],
    );
    let st = l.wait(Duration::from_secs(300));
    assert!(
        st.success(),
        "the run failed with the live view: {st:?}\n{}",
        l.err()
    );
    let e = l.err();
    assert!(
        e.contains("launch: live-view (pid") && e.contains("the run goes on without it"),
        "{e}"
    );
    assert!(
        e.contains("cannot listen on 127.0.0.1:"),
        "live-view's reason shown:\n{e}"
    );
    assert!(l.out().contains("warning   live-view"), "{}", l.out());
    let (_, got, sent) = run_figures(&l);
    assert_eq!(got, sent);
    drop(taken);
}
