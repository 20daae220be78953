//! The paper's §V.B (Fig. 9): a box L × 0.5L of density 2ρ_f, CoG 0.25L right
//! of its centre, released at rest in a 4L × 10L tank, rotates and sinks
//! (`scene/scenes/sinking_box_2d.toml`; the scene's comments give the origin
//! read and the choices the paper does not state).
//!
//! CI: a coarse run (L/Δx = 10, 22 s here) with no fluid particle ever
//! inside the box and every state finite. `BODIES_LONG=1 cargo test
//! --release -p sph-solver --test sinking_box -- --nocapture` runs the
//! validation resolution L/Δx = 40 (13 min here) and asserts the time at
//! which the gap to the bottom falls below Δx is within 10 % of the paper's
//! t√(g/L) = 9.87.
//!
//! Measured on the 2-core machine (`solver` with `dx` set, the same run as
//! this test's; the L/10 figure is this test's own print):
//!
//! | L/Δx | fluid particles | t√(g/L) at gap < Δx | vs 9.87 |
//! |---|---|---|---|
//! | 10 | 3,950 | 8.71 | −11.8 % |
//! | 20 (the scene's default) | 15,800 | 10.89 | +10.3 % |
//! | 40 | 63,200 | 9.55 | −3.2 % |
//!
//! The touch time is not monotone in Δx. Up to t√(g/L) ≈ 3 the L/20 and
//! L/40 runs agree to three digits in position, angle and speed; after that
//! the box sheds its wake and the two paths part (at the bottom the L/40 box
//! is 0.6 L further left; its fastest fall is 3.3 m/s against 2.7 m/s): the descent
//! of a heavy plate is sensitive to its wake, so a coarse resolution may be
//! off by ±10 % either way. L/40 is the validation resolution because it is
//! the finest that runs here in minutes and the first with two particles
//! across the box's boundary layer (displacement thickness ≈ 1.7 L/√Re =
//! 0.054 L at Re = 1000; L/20 puts one particle there). No parameter was
//! adjusted to the paper's value.

mod common;

use glam::DVec2;
use sph_scene::geometry::SolidGeom;
use sph_solver::{Scene, Simulation};
use sph_wire::BodyState;
use std::sync::{Arc, Mutex};

/// The lowest point of the box (its lowest corner) at a recorded pose.
fn lowest(sc: &Scene, s: &BodyState) -> f64 {
    let r = sc.solids[1].reference_point();
    let (sn, cs) = s.pose.angle.sin_cos();
    [[0.0, 7.25], [1.0, 7.25], [1.0, 7.75], [0.0, 7.75]]
        .iter()
        .map(|c| {
            let (dx, dy) = (c[0] - r[0], c[1] - r[1]);
            s.pose.position[1] + sn * dx + cs * dy
        })
        .fold(f64::INFINITY, f64::min)
}

/// Run `sc`, checking at every output that no fluid particle is inside the
/// box where it is and that everything is finite; returns the body records.
fn run_checked(sc: Scene) -> Vec<BodyState> {
    let log: Arc<Mutex<Vec<BodyState>>> = Arc::default();
    let mut sim = Simulation::<DVec2>::new(sc.clone());
    let l2 = log.clone();
    sim.body_sink = Some(Box::new(move |_step, s: &[BodyState]| {
        l2.lock().unwrap().extend_from_slice(s);
        Ok(())
    }));
    let geom = SolidGeom::<DVec2>::from_shape(&sc.solids[1].shape);
    let pivot = sc.solids[1].reference_point();
    let log2 = log.clone();
    let mut inside_max = 0usize;
    let mut sink = common::FnSink(|f: &sph_core::FrameView<'_, DVec2>| {
        let states = log2.lock().unwrap();
        let s = states.last().expect("body state before the frame");
        assert_eq!(s.time, f.time);
        let k = sph_scene::Kinematics {
            offset: [
                s.pose.position[0] - pivot[0],
                s.pose.position[1] - pivot[1],
                0.0,
            ],
            angle: s.pose.angle,
            ..Default::default()
        };
        let now = geom.moved(pivot, &k);
        let inside = f.pos.iter().filter(|x| now.contains(**x)).count();
        inside_max = inside_max.max(inside);
        assert_eq!(
            inside, 0,
            "t {}: {inside} fluid particles inside the box",
            f.time
        );
        assert!(
            f.pos.iter().chain(f.vel).all(|x| x.is_finite()),
            "t {}",
            f.time
        );
        assert!(f.rho.iter().chain(f.pressure).all(|x| x.is_finite()));
    });
    let mut sinks: Vec<&mut dyn sph_core::FrameSink<DVec2>> = vec![&mut sink];
    sim.run(&mut sinks, &mut |_| {}).expect("run finishes");
    let log = log.lock().unwrap().clone();
    for s in &log {
        let all = s
            .force_pressure
            .iter()
            .chain(&s.force_viscous)
            .chain(&s.torque);
        assert!(all.clone().all(|x| x.is_finite()), "{s:?}");
    }
    log
}

/// The first time (interpolated between outputs) the gap falls below `dx`.
fn touch_time(sc: &Scene, log: &[BodyState], dx: f64) -> Option<f64> {
    let gaps: Vec<(f64, f64)> = log.iter().map(|s| (s.time, lowest(sc, s))).collect();
    for w in gaps.windows(2) {
        let ((t0, g0), (t1, g1)) = (w[0], w[1]);
        if g1 < dx {
            return Some(t0 + (t1 - t0) * (g0 - dx) / (g0 - g1));
        }
    }
    None
}

/// Coarse (L/Δx = 10) to t√(g/L) = 11: the box rotates clockwise (its CoG is
/// right of its centre: θ < 0 after 0.5 s) and sinks; no fluid particle is
/// ever inside it where it is at any output (before contact with the bottom
/// and after), all states and forces are finite. Without free bodies the box
/// would not move and the rotation assertion fails.
#[test]
fn sinking_box_coarse_keeps_the_fluid_out_and_stays_finite() {
    let mut sc = common::load("sinking_box_2d.toml");
    // L/10 in CI, the validation resolution L/40 for the long run (module
    // notes).
    sc.resolution.dx = match std::env::var_os("BODIES_LONG") {
        Some(_) => 0.025,
        None => 0.1,
    };
    let dx = sc.resolution.dx;
    let log = run_checked(sc.clone());
    let scale = (9.81f64).sqrt();
    for s in log.iter().step_by(5) {
        eprintln!(
            "t√(g/L) {:.3} G ({:+.3}, {:.3}) θ {:+.3} gap {:.3}",
            s.time * scale,
            s.pose.position[0],
            s.pose.position[1],
            s.pose.angle,
            lowest(&sc, s)
        );
    }
    let t = touch_time(&sc, &log, dx).map(|t| t * scale);
    eprintln!("gap < Δx = {dx} at t√(g/L) = {t:?} (paper 9.87)");
    let first = log.iter().find(|s| s.time > 0.5).expect("records");
    assert!(
        first.pose.angle < 0.0,
        "rotates clockwise: {}",
        first.pose.angle
    );
    if std::env::var_os("BODIES_LONG").is_some() {
        let t = t.expect("the box reaches the bottom");
        assert!((t / 9.87 - 1.0).abs() < 0.10, "t√(g/L) = {t}, paper 9.87");
    }
}
