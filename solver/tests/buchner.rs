//! Wall pressure of the 2D dam break against Buchner (2002) at the right-wall
//! sensor y = 0.2H (issue 16; validation.md), with the shipped scene
//! `buchner_wall_pressure_2d.toml` (SPHinXsys's geometry, H = 1, g = 1, so
//! t* = t and p/(ρgH) = p) and its every-step point probe on the wall.
//!
//! CI runs the scene at H/20. The criterion, the plateau mean within
//! 10% of 0.546 at two resolutions, is the long test at H/60 and H/80:
//! `BUCHNER_LONG=1 cargo test --release -p sph-solver --test buchner -- --nocapture`
//! (717 s on the 2-core machine beside a CI run). It also prints the onset and the
//! noise, which the other two criteria bound; neither is met (the
//! README's Buchner section and the issue note say why), so neither is
//! asserted here.
mod common;
use glam::DVec2;
use sph_solver::validation::{wall_pressure, WallPressure, BUCHNER_ONSET, BUCHNER_PLATEAU};
use sph_solver::{Scene, Simulation};
use std::cell::RefCell;
use std::rc::Rc;

/// The sensor's every-step series `(t*, p/(ρgH))` to t* = 4.3 at Δx = H/`n`,
/// and its statistics (onset at 0.2, plateau over 3.2–4.2, noise about a
/// 0.2-wide moving mean).
fn sensor(n: u32) -> (Vec<(f64, f64)>, WallPressure) {
    let path = common::scene_path("buchner_wall_pressure_2d.toml");
    let text = std::fs::read_to_string(&path).expect("scene");
    assert!(text.contains("dx = 0.025") && text.contains("end = 7.5"));
    let text = text
        .replace("dx = 0.025", &format!("dx = {}", 1.0 / n as f64))
        .replace("end = 7.5", "end = 4.3");
    let scene = Scene::parse(&text, &path).expect("scene parses");
    let k = scene
        .probes
        .iter()
        .position(|p| p.name == "sensor")
        .expect("the sensor probe") as u32;
    let series: Rc<RefCell<Vec<(f64, f64)>>> = Rc::default();
    let mut sim = Simulation::<DVec2>::new(scene);
    let s = series.clone();
    sim.probe_sink = Some(Box::new(move |_, t, v: &[sph_wire::ProbeRecord]| {
        s.borrow_mut()
            .extend(v.iter().filter(|r| r.probe == k).map(|r| (t, r.value)));
        Ok(())
    }));
    sim.run(&mut [], &mut |_| {}).expect("run finishes");
    let series = series.take();
    let (level, (t0, t1, _)) = (BUCHNER_ONSET.0, BUCHNER_PLATEAU);
    let stats = wall_pressure(&series, level, (t0, t1), 0.2).expect("plateau samples");
    println!(
        "H/{n}: {} samples, onset {:?} (Buchner {}), plateau mean {:.4} ({:+.1}% of {}), noise σ {:.4}",
        series.len(),
        stats.onset,
        BUCHNER_ONSET.1,
        stats.plateau_mean,
        100.0 * (stats.plateau_mean / BUCHNER_PLATEAU.2 - 1.0),
        BUCHNER_PLATEAU.2,
        stats.noise_std
    );
    (series, stats)
}

/// Coarse, in CI: at H/20 the sensor reads a finite every-step signal that
/// stays at zero until the front arrives and then rises past the onset level.
/// Bounds: the onset within 0.2 of the experiment's 2.51 (the front of a
/// coarse run arrives a few Δx/√(gH) early or late; H/40–H/80 give
/// 2.45–2.47), and the plateau mean within 30% of 0.546 (H/40 reads +25%,
/// H/60 +1.4%, H/80 −7.5%; the 10% criterion is the long test's). Before the
/// front (t* < 2) the wall carries no water at 0.2H: |p| < 0.01.
#[test]
fn the_sensor_on_the_wall_reads_the_impact_and_the_plateau() {
    let (series, s) = sensor(20);
    assert!(
        series.len() > 1000,
        "{} samples: one per step",
        series.len()
    );
    assert!(series.iter().all(|(t, p)| t.is_finite() && p.is_finite()));
    let dry = series
        .iter()
        .filter(|(t, _)| *t < 2.0)
        .map(|(_, p)| p.abs());
    assert!(dry.fold(0.0, f64::max) < 0.01, "the dry wall reads zero");
    let onset = s.onset.expect("the sensor is loaded");
    assert!((onset - BUCHNER_ONSET.1).abs() < 0.2, "onset {onset}");
    let rel = s.plateau_mean / BUCHNER_PLATEAU.2 - 1.0;
    assert!(
        rel.abs() < 0.3,
        "plateau {} ({:+.1}%)",
        s.plateau_mean,
        100.0 * rel
    );
}

/// The plateau criterion at two resolutions (long: `BUCHNER_LONG=1`).
/// Bound: 10% of the experiment's 0.546, the issue's.
#[test]
fn the_plateau_is_within_ten_percent_of_buchner_at_two_resolutions() {
    if std::env::var_os("BUCHNER_LONG").is_none() {
        eprintln!("skipped: set BUCHNER_LONG=1 (H/60 and H/80, about 12 min here)");
        return;
    }
    for n in [60, 80] {
        let (_, s) = sensor(n);
        let rel = s.plateau_mean / BUCHNER_PLATEAU.2 - 1.0;
        assert!(
            rel.abs() < 0.10,
            "H/{n}: plateau {} ({:+.1}%)",
            s.plateau_mean,
            100.0 * rel
        );
    }
}
