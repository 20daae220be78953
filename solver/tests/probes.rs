//! Probes (issue 16): what the solver's `[[probe]]` samples read against
//! exact solutions, and that sampling never changes the run.
mod common;
use glam::DVec2;
use sph_solver::{Scene, Simulation};
use sph_wire::ProbeRecord;
use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

/// Every sample of a run: (time, probe, slot, value).
type Samples = Rc<RefCell<Vec<(f64, u32, u32, f64)>>>;

/// Run `scene` with a probe sink collecting every sample; the final state.
fn run_probed(scene: Scene) -> (Simulation<DVec2>, Samples) {
    let samples: Samples = Rc::default();
    let mut sim = Simulation::<DVec2>::new(scene);
    let s = samples.clone();
    sim.probe_sink = Some(Box::new(move |_, t, v: &[ProbeRecord]| {
        s.borrow_mut()
            .extend(v.iter().map(|r| (t, r.probe, r.slot, r.value)));
        Ok(())
    }));
    sim.run(&mut [], &mut |_| {}).expect("run finishes");
    (sim, samples)
}

fn with_probes(file: &str, probes: &str) -> Scene {
    let text = std::fs::read_to_string(common::scene_path(file)).expect("scene") + probes;
    Scene::parse(&text, Path::new(file)).expect("scene with probes parses")
}

/// The mean over t ∈ [t0, end] of probe `k`'s slot `slot`.
fn mean(s: &Samples, k: u32, slot: u32, t0: f64) -> f64 {
    let v: Vec<f64> = s
        .borrow()
        .iter()
        .filter(|x| x.1 == k && x.2 == slot && x.0 >= t0)
        .map(|x| x.3)
        .collect();
    assert!(!v.is_empty(), "probe {k} slot {slot}: no sample after {t0}");
    v.iter().sum::<f64>() / v.len() as f64
}

const HYDRO_PROBES: &str = r#"
[[probe]]
name = "bottom"
kind = "point"
at = [0.5, 0.0]
every_step = true

[[probe]]
name = "wall"
kind = "point"
at = [0.0, 0.5]
fields = ["pressure", "velocity"]
every_step = true

[[probe]]
name = "column"
kind = "line"
from = [0.5, 0.25]
to = [0.5, 0.75]
points = 3
every_step = true

[[probe]]
name = "gauge"
kind = "gauge"
from = [0.3, 0.0]
to = [0.3, 1.2]
interval = 0.1

[[probe]]
name = "dry"
kind = "gauge"
from = [0.3, 1.06]
to = [0.3, 1.2]
interval = 0.5

[[probe]]
name = "energy"
kind = "global"
interval = 0.1
"#;

/// The still tank of `hydrostatic_2d.toml` (H = 1 m, Δx = H/50, t = 2 s):
/// probes sampled every step and averaged over t = 1.5–2 s (about 35
/// acoustic periods 2H/c0, which the time mean removes) read
/// p = ρ0 g (H − y) within 0.5% at five heights: on the bottom, on the side
/// wall (x = 0) and at three interior heights. The bound is the issue's: the
/// MLS estimate is exact for the linear hydrostatic field, including on a
/// wall with the ghosts in the support, so what remains is the weak
/// compressibility (the bottom row itself is +0.1–0.2% in
/// `hydrostatic.rs`). A Shepard average alone is biased by about
/// h ρ0 g / 2 ≈ 4% at the bottom (the sph-core interp tests show the bias),
/// which this test would catch.
///
/// The wave gauge reads the surface at H within 0.1 Δx (the ½-level of the
/// kernel sum lies on a flat continuum surface; lattice and compression
/// errors are smaller), a gauge above the water reads nothing, and the global
/// series keeps the fluid mass (to round-off), the count at 2500, and the potential
/// energy at M g H/2 within 0.5%.
#[test]
fn hydrostatic_probes_read_rho_g_depth_on_walls_and_inside() {
    let scene = with_probes("hydrostatic_2d.toml", HYDRO_PROBES);
    let (rho0, g, h, dx) = (1000.0, 9.81, 1.0, scene.resolution.dx);
    let (sim, s) = run_probed(scene);
    let exact = |y: f64| rho0 * g * (h - y);
    let checks = [
        ("bottom", 0u32, 0u32, 0.0),
        ("wall", 1, 0, 0.5),
        ("column y = 0.25", 2, 0, 0.25),
        ("column y = 0.5", 2, 1, 0.5),
        ("column y = 0.75", 2, 2, 0.75),
    ];
    for (what, k, slot, y) in checks {
        let p = mean(&s, k, slot, 1.5);
        let e = (p - exact(y)) / exact(y);
        println!(
            "{what}: p = {p:.2} Pa, exact {:.2}, error {:+.3}%",
            exact(y),
            100.0 * e
        );
        assert!(e.abs() < 0.005, "{what}: {p} vs {}", exact(y));
    }
    // Velocity on the free-slip wall: the normal component vanishes with the
    // mirrored ghosts to round-off of the tank's sloshing noise.
    let u = mean(&s, 1, 1, 1.5);
    assert!(u.abs() < 1e-3 * (g * h).sqrt(), "wall-normal u {u}");

    let all = s.borrow();
    let gauge: Vec<f64> = all.iter().filter(|x| x.1 == 3).map(|x| x.3).collect();
    assert_eq!(gauge.len(), 21, "t = 0, 0.1, …, 2.0");
    for e in &gauge {
        assert!((e - h).abs() < 0.1 * dx, "gauge {e}");
    }
    println!(
        "gauge: {:.5} .. {:.5} m",
        gauge.iter().cloned().fold(f64::INFINITY, f64::min),
        gauge.iter().cloned().fold(0.0, f64::max)
    );
    assert!(
        all.iter().filter(|x| x.1 == 4).all(|x| x.3.is_nan()),
        "dry gauge"
    );
    let energy = |slot: u32| -> Vec<f64> {
        all.iter()
            .filter(|x| x.1 == 5 && x.2 == slot)
            .map(|x| x.3)
            .collect()
    };
    let (ke, pe, mass, count) = (energy(0), energy(1), energy(2), energy(3));
    let m: f64 = sim.fields.mass.iter().sum();
    // Constant to the round-off of summing in the particles' (reordered)
    // storage order.
    assert!(mass.iter().all(|x| (x - m).abs() < 1e-12 * m), "{mass:?}");
    assert!(count.iter().all(|c| *c == 2500.0));
    let pe_exact = m * g * h / 2.0;
    assert!(
        pe.iter().all(|p| (p - pe_exact).abs() < 0.005 * pe_exact),
        "{pe:?}"
    );
    // Still water: the kinetic energy stays far below M g H.
    assert!(ke.iter().all(|k| *k < 1e-5 * m * g * h), "{ke:?}");
}

/// Plane Poiseuille flow (`poiseuille_2d.toml`, d/40, t = 6 s): a line probe
/// of 21 points across the channel, wall to wall, reads the analytic
/// u(y) = g/(2ν) y (d − y) within 1% of u_max at every point, the walls
/// included (the no-slip ghosts carry u = 0 into the support). The bound is
/// the issue's and the layer-averaged profile's in `poiseuille.rs`.
#[test]
fn poiseuille_line_probe_reads_the_analytic_profile() {
    let probes = r#"
[[probe]]
name = "profile"
kind = "line"
from = [0.25, 0.0]
to = [0.25, 1.0]
points = 21
fields = ["velocity"]
interval = 0.5
"#;
    let scene = with_probes("poiseuille_2d.toml", probes);
    let (g, nu, d) = (0.8, 0.1, 1.0);
    let umax = g * d * d / (8.0 * nu);
    let (_, s) = run_probed(scene);
    let all = s.borrow();
    let t_end = all.iter().map(|x| x.0).fold(0.0, f64::max);
    assert!((t_end - 6.0).abs() < 1e-9);
    let mut worst = 0.0f64;
    for i in 0..21u32 {
        let y = i as f64 / 20.0;
        let u = all
            .iter()
            .find(|x| x.0 == t_end && x.2 == i)
            .expect("u sample")
            .3;
        let exact = g / (2.0 * nu) * y * (d - y);
        worst = worst.max((u - exact).abs() / umax);
    }
    println!(
        "worst |u − u_exact| / u_max on the line probe: {:.3}%",
        100.0 * worst
    );
    assert!(worst < 0.01, "worst {worst}");
}

/// Sampling works on a copy of the store: a run with every kind of probe,
/// sampled every step, ends bit for bit where the run without probes ends.
#[test]
fn sampling_probes_never_changes_the_run() {
    let mut with = with_probes("hydrostatic_2d.toml", HYDRO_PROBES);
    with.time.end = 0.05;
    let mut without = common::load("hydrostatic_2d.toml");
    without.time.end = 0.05;
    let (a, s) = run_probed(with);
    assert!(s.borrow().len() > 100, "probes were sampled");
    let b = common::run_with::<DVec2, _>(without, |_| {});
    assert_eq!(a.step, b.step);
    assert_eq!(a.fields.pos, b.fields.pos);
    assert_eq!(a.fields.vel, b.fields.vel);
    assert_eq!(a.fields.rho, b.fields.rho);
}
