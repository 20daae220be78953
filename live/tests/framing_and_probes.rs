//! Issue 16's live-view parts: the picture frames the scene's domain (the
//! tank), not the particles' bounding box, unless `zoom=particles`; a scene's
//! probe series are kept (bounded) from the wire and plotted on
//! `/probes.png`, and `/status.json` lists them.

use sph_live::{app::App, store::ProbeHistory, store::Store};
use sph_wire::frame::Frame;
use sph_wire::{FrameHeader, ParticleRecord, ProbeRecord};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn decode_png(b: &[u8]) -> (u32, u32, Vec<u8>) {
    let d = png::Decoder::new(b);
    let mut r = d.read_info().expect("png header");
    let mut px = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut px).expect("png data");
    (info.width, info.height, px)
}

/// A 30 × 30 block of particles filling [0, 0.6) × [0, 0.6).
fn block_frame() -> Frame<ParticleRecord> {
    let (n, dx) = (30usize, 0.02);
    let records = (0..n * n)
        .map(|k| ParticleRecord {
            pos: [(k % n) as f64 * dx + 0.01, (k / n) as f64 * dx + 0.01, 0.0],
            vel: [(k % n) as f64, 0.0, 0.0],
            volume: dx * dx,
            id: k as u64,
            ..Default::default()
        })
        .collect();
    Frame {
        header: FrameHeader {
            index: 1,
            time: 0.1,
            h: 2.0 * dx,
            dx,
            dim: 2,
            count: (n * n) as u64,
            ..Default::default()
        },
        log_time: 0,
        records,
        exact_header: true,
    }
}

/// The rightmost pixel column of the plot area (left of the colour bar)
/// holding a colour that is not a grey: a particle drawn in viridis.
fn rightmost_particle_column(w: u32, h: u32, px: &[u8], plot_right: u32) -> u32 {
    let mut right = 0;
    for y in 0..h {
        for x in 0..plot_right.min(w) {
            let i = 3 * (y * w + x) as usize;
            let (r, g, b) = (px[i], px[i + 1], px[i + 2]);
            if !(r == g && g == b) {
                right = right.max(x);
            }
        }
    }
    right
}

/// The default scene's tank is 4 m × 3 m; the particles fill 0.6 m × 0.6 m
/// of it. Framed on the domain they take the left 15% of the plot and the
/// picture has the tank's aspect; zoomed they fill it. Before the fix the
/// picture was the zoomed one whatever the query (the bounding box).
#[test]
fn the_picture_frames_the_scene_domain_unless_zoomed() {
    let store = Arc::new(Store::new());
    store.lock().particles = Some(Arc::new(block_frame()));
    let app = App::new(
        store,
        Some(sph_scene::shipped::DEFAULT),
        None,
        "http://test/".into(),
    );
    // sph-render's layout: 40 px margins, a 150 px colour-bar strip, a 30 px title.
    let width = 1000u32;
    let plot_w = width - 2 * 40 - 150;
    let draw = |zoom: &str| {
        let q = sph_live::FrameQuery::parse(&format!("field=speed&w={width}{zoom}")).unwrap();
        let r = app.picture(&q).expect("a picture");
        decode_png(&r.png)
    };
    let (w, h, px) = draw("");
    assert_eq!(w, width);
    let plot_h = (f64::from(plot_w) * 3.0 / 4.0).round() as u32;
    assert_eq!(h, plot_h + 2 * 40 + 30, "the tank's aspect 4:3");
    let right = rightmost_particle_column(w, h, &px, 40 + plot_w);
    // 0.6 m of 4 m is 15% of the plot width (+ a disc radius).
    let expect = 40.0 + 0.15 * f64::from(plot_w);
    assert!(
        (f64::from(right) - expect).abs() < 0.02 * f64::from(plot_w),
        "rightmost particle at x = {right} px, expected ≈ {expect:.0}"
    );
    let (w, h, px) = draw("&zoom=particles");
    let right = rightmost_particle_column(w, h, &px, 40 + plot_w);
    assert!(
        right > 40 + plot_w * 9 / 10,
        "zoomed: the particles fill the plot, rightmost at {right} of {plot_w} px"
    );
    assert!(sph_live::FrameQuery::parse("zoom=everything").is_err());
}

/// Probe samples kept for the plot: bounded, newest last.
#[test]
fn the_probe_history_is_bounded_and_keeps_the_newest() {
    use sph_live::store::PROBE_HISTORY;
    let mut h = ProbeHistory::new(vec![("s".into(), vec![("p".into(), 1)])]);
    for k in 0..=PROBE_HISTORY as u64 {
        h.push(k as f64, k, vec![Some(vec![k as f64])]);
    }
    let s = &h.series[0].samples;
    assert_eq!(s.len(), PROBE_HISTORY / 2 + 1);
    assert_eq!(h.dropped, (PROBE_HISTORY / 2) as u64);
    assert_eq!(h.received, PROBE_HISTORY as u64 + 1);
    assert_eq!(s.last().unwrap().2, vec![PROBE_HISTORY as f64]);
    assert!(s.windows(2).all(|w| w[1].1 == w[0].1 + 1), "contiguous");
}

/// End to end on the wire: a probe publisher (as the solver's) and the live
/// view's subscriber thread; every sample the view holds carries the value
/// published for its step, and `/probes.png` and `/status.json` show them.
#[test]
fn probe_samples_from_the_wire_are_plotted_and_listed() {
    let text = sph_scene::shipped::BUCHNER_WALL_PRESSURE_2D;
    let path = Path::new("buchner_wall_pressure_2d.toml");
    let store = Arc::new(Store::new());
    let history = ProbeHistory::of_scene(text, path).expect("the scene has probes");
    assert_eq!(history.series[0].name, "sensor");
    let width = history.series[0].width();
    store.lock().probes = Some(history);
    assert!(ProbeHistory::of_scene(sph_scene::shipped::DEFAULT, path).is_none());

    let prefix = format!("liveprobes_{}_", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let sub = {
        let (store, stop, prefix) = (store.clone(), stop.clone(), prefix.clone());
        std::thread::spawn(move || sph_live::subscribe::run_subscriber(&prefix, &store, &stop))
    };
    let base = FrameHeader {
        dim: 2,
        ..Default::default()
    };
    let mut pb = sph_wire::ProbePublisher::create(&prefix, 0, base, Duration::from_secs(5))
        .expect("publisher");
    // The view is lossy and may join late: publish until it holds 40 samples.
    let t0 = Instant::now();
    let mut k = 0u64;
    while store
        .lock()
        .probes
        .as_ref()
        .map_or(0, |p| p.series[0].samples.len())
        < 40
    {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the view got no samples"
        );
        let time = k as f64 * 0.01;
        let recs: Vec<ProbeRecord> = (0..width)
            .map(|slot| ProbeRecord {
                value: (3.0 * time).sin() + slot as f64,
                probe: 0,
                slot: slot as u32,
            })
            .collect();
        pb.publish(k, time, &recs).expect("publish");
        k += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
    pb.end(false).expect("end");
    stop.store(true, Ordering::Relaxed);
    sub.join().expect("subscriber thread").expect("subscriber");
    {
        let l = store.lock();
        let h = l.probes.as_ref().unwrap();
        for (t, step, v) in &h.series[0].samples {
            assert_eq!(*t, *step as f64 * 0.01);
            assert_eq!(v[0], (3.0 * t).sin(), "step {step}");
        }
        assert!(h.series[1].samples.is_empty(), "energy was never published");
    }

    let app = App::new(store, Some(text), None, "http://test/".into());
    let png = app.probe_plot("").expect("a plot");
    let (w, h, px) = decode_png(&png);
    assert!(w > 0 && h > 0);
    assert!(
        px.chunks(3).any(|c| !(c[0] == c[1] && c[1] == c[2])),
        "a coloured curve is drawn"
    );
    assert!(app.probe_plot("only=sensor").is_ok());
    let e = app.probe_plot("only=nope").unwrap_err();
    assert!(e.contains("nope"), "{e}");
    let v = app.status();
    assert_eq!(v["probes"]["series"][0]["name"], "sensor");
    assert!(v["probes"]["series"][0]["samples"].as_u64().unwrap() >= 40);
    let plain = App::new(Arc::new(Store::new()), None, None, "http://test/".into());
    assert!(plain.probe_plot("").is_err());
    assert!(plain.status().get("probes").is_none());
}

/// `ridges=1` draws the FTLE field's ridge over the particles: a field
/// peaked along the particle column x = 0.31 m of a 0.6 m block gets a red curve at that x, and
/// none without the option (nor for a field that is not an FTLE).
#[test]
fn ridges_are_drawn_over_the_ftle_field_on_request() {
    let store = Arc::new(Store::new());
    let p = block_frame();
    let ftle = Frame {
        header: FrameHeader {
            kind: sph_wire::kind::FTLE_BACKWARD,
            horizon: 1.0,
            ..p.header
        },
        log_time: 0,
        records: p
            .records
            .iter()
            .map(|r| sph_wire::FtleRecord {
                pos: r.pos,
                ftle: (-((r.pos[0] - 0.31) / 0.06).powi(2)).exp(),
                id: r.id,
                ..Default::default()
            })
            .collect(),
        exact_header: true,
    };
    {
        let mut l = store.lock();
        l.backward = Some(Arc::new(ftle));
        l.particles = Some(Arc::new(p));
    }
    let app = App::new(store, None, None, "http://test/".into());
    let red = |query: &str| {
        let q = sph_live::FrameQuery::parse(query).unwrap();
        let (w, h, px) = decode_png(&app.picture(&q).expect("a picture").png);
        let xs: Vec<u32> = (0..w * h)
            .filter(|&k| {
                let i = 3 * k as usize;
                px[i] > 180 && px[i + 1] < 60 && px[i + 2] < 60
            })
            .map(|k| k % w)
            .collect();
        (w, xs)
    };
    let (w, xs) = red("field=ftle_backward&w=800&ridges=1");
    assert!(xs.len() > 100, "{} red pixels", xs.len());
    // Zoomed on the particles (no scene): x = 0.01..0.59 m spans the plot.
    let plot_w = f64::from(w - 2 * 40 - 150);
    let mean = xs.iter().map(|&x| f64::from(x)).sum::<f64>() / xs.len() as f64;
    let x_m = (mean - 40.0) / plot_w * (0.58 + 2.0 * 0.02) - 0.01;
    assert!((x_m - 0.31).abs() < 0.02, "ridge drawn at x = {x_m:.3} m");
    assert!(
        red("field=ftle_backward&w=800").1.is_empty(),
        "no ridges asked"
    );
    assert!(
        red("field=speed&w=800&ridges=1").1.is_empty(),
        "speed has no ridges"
    );
    assert!(sph_live::FrameQuery::parse("ridges=maybe").is_err());
}
