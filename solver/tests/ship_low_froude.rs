//! The simplified ship at low speed (issue 18): towed at Fr = 0.05
//! (`scene/scenes/ship_low_froude_3d.toml`), the wave elevation along the
//! hull stays below 0.1 × draught, as the issue asks. The same tank with
//! the hull at the paper's Fr = 0.41 exceeds that bound within 0.6 s. That
//! run is the failure the check must catch.
//!
//! The elevation is that of the scene's four wave gauges, which stand beside
//! the hull one kernel support off its side (y = 0.145 m, x = 0.55 to
//! 1.15 m, beside the hull throughout). Each gauge's reading is taken
//! relative to its own reading at t = 0, and the maximum |η| over the
//! gauges and the run is compared with 0.1 D = 5 mm.
//!
//! Why the bound holds at Fr = 0.05: the bow's stagnation rise is
//! U²/2g = 1.25 mm = 0.025 D, and the Kelvin waves (2π Fr² L = 1.6 cm) are
//! shorter than Δx. The SPH surface itself drifts at this resolution
//! (Δx = D/2). The same tank with the hull at rest reads up to 3.7 mm =
//! 0.073 D by t = 1.5 s, measured, not asserted. So what this check
//! bounds is that drift together with the ship's own waves. At Fr = 0.41
//! the stern gauge reads a trough of 9.4 mm = 0.19 D at t = 0.6 s.

use glam::DVec3;
use sph_solver::{Scene, Simulation};
use sph_wire::ProbeRecord;
use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

const DRAUGHT: f64 = 0.05;

/// The largest |η| over the gauges and the run, and where and when.
fn max_elevation(text: &str) -> (f64, u32, f64) {
    let scene = Scene::parse(text, Path::new("ship_low_froude_3d.toml")).expect("scene parses");
    let samples: Rc<RefCell<Vec<(f64, u32, f64)>>> = Rc::default();
    let mut sim = Simulation::<DVec3>::new(scene);
    let s = samples.clone();
    sim.probe_sink = Some(Box::new(move |_, t, v: &[ProbeRecord]| {
        s.borrow_mut()
            .extend(v.iter().map(|r| (t, r.probe, r.value)));
        Ok(())
    }));
    sim.run(&mut [], &mut |_| {}).expect("the run finishes");
    let all = samples.borrow();
    let mut worst = (0.0, 0, 0.0);
    for g in 0..4u32 {
        let series: Vec<(f64, f64)> = all
            .iter()
            .filter(|x| x.1 == g)
            .map(|x| (x.0, x.2))
            .collect();
        assert!(series.len() > 20, "gauge {g}: {} samples", series.len());
        let rest = series[0].1;
        assert!(
            (rest - 0.25).abs() < 0.1 * 0.025,
            "gauge {g} reads the still surface at {rest} m, not 0.25 m"
        );
        for &(t, e) in &series {
            assert!(e.is_finite(), "gauge {g} at t = {t}: {e}");
            if (e - rest).abs() > worst.0 {
                worst = ((e - rest).abs(), g, t);
            }
        }
    }
    worst
}

#[test]
fn at_low_froude_the_elevation_along_the_hull_stays_below_a_tenth_of_the_draught() {
    let slow = sph_scene::shipped::SHIP_LOW_FROUDE_3D;
    let (eta, g, t) = max_elevation(slow);
    println!(
        "Fr = 0.05: max |eta| {eta:.5} m = {:.3} D (gauge {g}, t = {t:.2} s)",
        eta / DRAUGHT
    );
    assert!(eta < 0.1 * DRAUGHT, "Fr = 0.05: |eta| {eta} m");

    // The failure it guards against: the fast ship in the same tank.
    let fast = slow
        .replace(
            "velocity = [0.1566, 0.0, 0.0]",
            "velocity = [1.284, 0.0, 0.0]",
        )
        .replace("speed = 0.1566", "speed = 1.284")
        .replace("reference_velocity = 1.0", "reference_velocity = 2.0")
        .replace("end = 1.5", "end = 0.6");
    for new in [
        "velocity = [1.284, 0.0, 0.0]",
        "speed = 1.284",
        "reference_velocity = 2.0",
        "end = 0.6",
    ] {
        assert!(fast.contains(new), "the fast variant sets {new}");
    }
    let (eta, g, t) = max_elevation(&fast);
    println!(
        "Fr = 0.41: max |eta| {eta:.5} m = {:.3} D (gauge {g}, t = {t:.2} s)",
        eta / DRAUGHT
    );
    assert!(eta > 0.1 * DRAUGHT, "Fr = 0.41: |eta| {eta} m");
}
