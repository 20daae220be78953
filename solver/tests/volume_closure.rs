//! The run summary's volume closure (`RunSummary::volume`): where the fluid
//! fills its domain, Σ m/ρ over the fluid is fixed whatever the density
//! field, so its change is the density drifting from the particle
//! arrangement. The water hammer below is the smallest case in which dual
//! time stepping drifts (docs/fig1/re100_w20_open/README.md): a 50 m × 2 m
//! box closed by free-slip walls at both ends (periodic in y) whose fluid
//! starts at +1 m/s, c0 = 10 m/s, Δx = 0.2 m (2,500 particles), to t = 6 s.

use glam::DVec2;
use sph_core::FrameSink;
use sph_solver::{RunSummary, Scene, Simulation, VOLUME_DRIFT_WARN};
use std::collections::HashMap;
use std::path::Path;

mod common;

fn water_hammer(integrator: &str) -> Scene {
    let text = format!(
        r#"
name = "water-hammer-box"
dim = 2
[domain]
min = [0.0, 0.0]
max = [50.0, 2.0]
periodic = [false, true]
[resolution]
dx = 0.2
h_over_dx = 2.0
[time]
end = 6.0
output_interval = 0.5
integrator = "{integrator}"
[fluid]
rho0 = 1.0
reference_velocity = 1.0
[[fluid-block]]
min = [0.0, 0.0]
max = [50.0, 2.0]
velocity = {{ type = "uniform", value = [1.0, 0.0] }}
[[solid]]
shape = {{ type = "plane", point = [0.0, 0.0], normal = [1.0, 0.0] }}
wall = "free-slip"
[[solid]]
shape = {{ type = "plane", point = [50.0, 0.0], normal = [-1.0, 0.0] }}
wall = "free-slip"
[effects.viscosity]
reynolds = 100.0
length = 1.0
[effects.density-diffusion]
delta = 0.1
[effects.shifting]
[effects.tensile-control]
"#
    );
    Scene::parse(&text, Path::new("water_hammer.toml")).expect("the test scene parses")
}

/// Run `scene` (a fixed set of particles); return the summary and Σ m/ρ of
/// every frame, summed here from the frames (independently of the summary):
/// each particle's mass is ρ ΔV of the first frame, where ΔV = m/ρ exactly,
/// found again by its id.
fn run(scene: Scene) -> (RunSummary, Vec<f64>) {
    let mut volumes = Vec::new();
    let mut mass: HashMap<u64, f64> = HashMap::new();
    let mut sim = Simulation::<DVec2>::new(scene);
    let mut sink = common::FnSink(|f: &sph_core::FrameView<'_, DVec2>| {
        let n = f.id.len();
        if mass.is_empty() {
            mass = (0..n).map(|i| (f.id[i], f.rho[i] * f.volume[i])).collect();
        }
        volumes.push((0..n).map(|i| mass[&f.id[i]] / f.rho[i]).sum::<f64>());
    });
    let summary = {
        let mut sinks: Vec<&mut dyn FrameSink<DVec2>> = vec![&mut sink];
        sim.run(&mut sinks, &mut |_| {}).expect("run finishes")
    };
    (summary, volumes)
}

/// RK4 keeps the box's volume: Σ m/ρ within 0.5% at every output (measured
/// −0.06% at t = 6 s; −0.21% at t = 15 s with Δx = 0.1). No warning. The
/// summary's numbers are the frames' own: its worst and end changes equal
/// the frames' Σ V / Σ V(0) − 1 to round-off.
#[test]
fn rk4_water_hammer_keeps_its_volume_and_the_summary_says_so() {
    let (s, vols) = run(water_hammer("rk4"));
    let c = s.volume.expect("a filled domain reports its volume");
    let rel: Vec<f64> = vols.iter().map(|v| v / vols[0] - 1.0).collect();
    println!("RK4 volume change per output: {rel:?}");
    let worst = rel
        .iter()
        .copied()
        .fold(0.0f64, |a, b| if b.abs() > a.abs() { b } else { a });
    assert!(
        (c.end - rel[rel.len() - 1]).abs() < 1e-9,
        "{c:?} against {rel:?}"
    );
    assert!((c.worst.0 - worst).abs() < 1e-9, "{c:?} against {rel:?}");
    assert!(c.worst.0.abs() < 0.005, "RK4 volume change {}", c.worst.0);
    assert_eq!(c.lines().len(), 1, "no warning: {:?}", c.lines());
}

/// Dual time stepping's continuity drifts in the same box: Σ m/ρ grew
/// 8.9% by t = 6 s (the mean density fell as much; RK4 −0.06%), and the
/// summary warns. The bound, 3%, is three times the warning's threshold
/// and a third of the measured drift: it fails if the monitor misses it,
/// and it is to be lowered with the drift when that is fixed.
#[test]
fn dual_water_hammer_drift_is_reported_with_a_warning() {
    let (s, vols) = run(water_hammer("dual"));
    let c = s.volume.expect("a filled domain reports its volume");
    let rel = vols[vols.len() - 1] / vols[0] - 1.0;
    println!("dual volume change {:+.3}%: {:?}", 100.0 * rel, c.lines());
    assert!((c.end - rel).abs() < 1e-9, "{c:?} against {rel}");
    assert!(c.worst.0.abs() > 3.0 * VOLUME_DRIFT_WARN, "{c:?}");
    let lines = c.lines();
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(lines[1].starts_with("warning:"), "{lines:?}");
}

/// Moving pairs (`[time] pair_geometry = "moving"`) take the continuity
/// pass's kernel gradients at the sub-step's positions: dual then keeps the
/// box's volume as RK4 does, within the same 0.5% at every output and with
/// no warning. With the frozen pairs of the test above the same box drifts
/// +8.9%, which is what this guards against: the drift is the frozen
/// gradient's error δt Σ u_ijᵀ ∇∇W u_ij, one-signed (quadratic in the
/// relative velocity).
#[test]
fn dual_with_moving_pairs_keeps_the_water_hammer_volume() {
    let mut scene = water_hammer("dual");
    scene.time.pair_geometry = sph_solver::scene::PairGeometry::Moving;
    let (s, vols) = run(scene);
    let c = s.volume.expect("a filled domain reports its volume");
    let rel: Vec<f64> = vols.iter().map(|v| v / vols[0] - 1.0).collect();
    println!("dual, moving pairs: volume change per output: {rel:?}");
    assert!(
        (c.end - rel[rel.len() - 1]).abs() < 1e-9,
        "{c:?} against {rel:?}"
    );
    assert!(
        c.worst.0.abs() < 0.005,
        "dual (moving pairs) volume change {}",
        c.worst.0
    );
    assert_eq!(c.lines().len(), 1, "no warning: {:?}", c.lines());
}

/// A scene with a free surface has no fixed volume: no closure is reported.
#[test]
fn a_free_surface_scene_reports_no_volume_closure() {
    let mut scene = common::load("dam_break_2d.toml");
    scene.time.end = scene.time.output_interval;
    let (s, _) = run(scene);
    assert!(s.volume.is_none(), "{:?}", s.volume);
}
