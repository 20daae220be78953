//! Inflow/outflow with particle recycling (paper §IV.B, eq. 19).

mod common;

use glam::DVec2;
use sph_core::frame::flags;
use sph_solver::{Scene, Simulation};
use std::collections::HashSet;

/// A 2D channel [0, 1] × [0, 0.3], periodic across (y), open along x, filled
/// with fluid streaming at `speed`, inflow buffer at 0, outflow end at 1.
fn stream(dx: f64, speed: f64, ramp: Option<f64>, end: f64) -> Scene {
    let ramp = ramp.map(|t| format!("ramp = {t}\n")).unwrap_or_default();
    let text = format!(
        r#"name = "open-stream"
dim = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 0.3]
periodic = [false, true]
[resolution]
dx = {dx}
h_over_dx = 1.3
[time]
end = {end}
output_interval = {end}
[fluid]
rho0 = 1000.0
c0 = 10.0
[[fluid-block]]
min = [0.0, 0.0]
max = [1.0, 0.3]
velocity = {{ type = "uniform", value = [{v0}, 0.0] }}
[effects.density-diffusion]
delta = 0.1
[open-boundary]
axis = "x"
inflow = {{ position = 0.0, thickness = 1.0 }}
outflow = {{ position = 1.0, thickness = 1.0 }}
speed = {speed}
{ramp}"#,
        v0 = if ramp.is_empty() { speed } else { 0.0 },
    );
    Scene::parse(&text, std::path::Path::new("open-stream.toml")).expect("scene")
}

/// ∫₀ᵗ r(s) ds by composite Simpson with 20 000 intervals on each side of the
/// ramp's end (r is smooth on each piece): an oracle independent of the
/// closed form in `sph_scene`, accurate to ~1e-15 s here.
fn simpson_ramp(t: f64, ramp: Option<f64>) -> f64 {
    let r = |s: f64| match ramp {
        Some(tr) if s < tr => 0.5 * (1.0 - (std::f64::consts::PI * s / tr).cos()),
        _ => 1.0,
    };
    let piece = |a: f64, b: f64| {
        let n = 20_000;
        let h = (b - a) / n as f64;
        let mut s = r(a) + r(b);
        for k in 1..n {
            s += r(a + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    };
    match ramp {
        Some(tr) if t > tr => piece(0.0, tr) + piece(tr, t),
        _ => piece(0.0, t),
    }
}

/// Eq. (19) for every recycled particle, at the step it was recycled:
/// X = x − U ∫₀ᵗ r dt, for a steady and a ramped inflow, to round-off
/// (1e-12 m on coordinates of order 1 m: the closed form and the oracle
/// differ by ~1e-15 s, times U = 1 m/s). A new particle enters inside the
/// inflow buffer with the lattice mass, and the fluid count is always
/// start + injected − deleted.
#[test]
fn recycled_reference_satisfies_eq_19_for_steady_and_ramped_inflow() {
    for ramp in [None, Some(0.05)] {
        let mut sim = Simulation::<DVec2>::new(stream(0.05, 1.0, ramp, 1.0));
        let n0 = sim.fields.n_fluid;
        let m0 = sim.fields.mass[0];
        let support = sim.ctx.kernel.support();
        let mut seen = HashSet::new();
        let mut checked = 0;
        while sim.time < 0.2 {
            let dt = sim.next_dt();
            sim.step_by(dt).expect("step");
            let f = &sim.fields;
            for i in 0..f.n_fluid {
                if f.flags[i] & flags::REF_RESET == 0 || !seen.insert(f.id[i]) {
                    continue;
                }
                let (x, xr) = (f.pos[i], f.ref_pos[i]);
                let want = x.x - 1.0 * simpson_ramp(sim.time, ramp);
                assert!(
                    (xr.x - want).abs() < 1e-12 && xr.y == x.y,
                    "ramp {ramp:?}, id {}: X {xr:?}, x {x:?}, t {}, expected X.x {want}",
                    f.id[i],
                    sim.time
                );
                assert!(x.x >= 0.0 && x.x <= support, "entered at {x:?}");
                assert_eq!(f.mass[i], m0, "lattice mass");
                checked += 1;
            }
            let c = sim.particle_counts();
            assert_eq!(c.expected_fluid(n0, 2), f.n_fluid as u64, "{c:?}");
        }
        assert!(checked >= 6, "ramp {ramp:?}: only {checked} injected");
        let c = sim.particle_counts();
        assert!(c.injected >= 6 && c.deleted >= 6, "{c:?}");
    }
}

/// The flag is set in the first frame after the reset only.
#[test]
fn ref_reset_flag_lasts_until_the_next_frame() {
    let mut scene = stream(0.05, 1.0, None, 0.3);
    scene.time.output_interval = 0.05;
    let mut flagged: Vec<HashSet<u64>> = Vec::new();
    common::run_with::<DVec2, _>(scene, |fr| {
        let s: HashSet<u64> = (0..fr.id.len())
            .filter(|&i| fr.flags[i] & flags::REF_RESET != 0)
            .map(|i| fr.id[i])
            .collect();
        flagged.push(s);
    });
    assert_eq!(flagged.len(), 7);
    assert!(flagged[0].is_empty());
    // 0.05 s at 1 m/s moves one lane of 6 particles by one dx per 0.05 s.
    for (k, s) in flagged.iter().enumerate().skip(1) {
        assert_eq!(s.len(), 6, "frame {k}: {s:?}");
    }
    for k in 2..flagged.len() {
        assert!(
            flagged[k].is_disjoint(&flagged[k - 1]),
            "frame {k} repeats a flag"
        );
    }
}

/// Recycling and buffers give bitwise the same state on 1 and 2 threads
/// (3 000 particles: above the driver's serial threshold, so the parallel
/// path runs).
#[test]
fn open_boundary_is_bitwise_identical_on_1_and_2_threads() {
    same_on_1_and_2_threads(sph_scene::Integrator::Rk4);
}

/// The same with dual time stepping (its buffers held in every acoustic
/// sub-step, in index order).
#[test]
fn open_boundary_is_bitwise_identical_on_1_and_2_threads_with_dual_time_stepping() {
    same_on_1_and_2_threads(sph_scene::Integrator::Dual);
}

fn same_on_1_and_2_threads(integrator: sph_scene::Integrator) {
    let run = |threads: usize| {
        common::on_threads(threads, || {
            let mut sc = stream(0.01, 1.0, Some(0.02), 1.0);
            sc.time.integrator = integrator;
            let mut sim = Simulation::<DVec2>::new(sc);
            assert!(sim.fields.n_fluid > 2048);
            for _ in 0..25 {
                let dt = sim.next_dt();
                sim.step_by(dt).expect("step");
            }
            let f = &sim.fields;
            let reset = f
                .flags
                .iter()
                .filter(|b| *b & flags::REF_RESET != 0)
                .count();
            assert!(reset > 0, "no particle recycled");
            (
                f.id.clone(),
                f.pos.clone(),
                f.vel.clone(),
                f.rho.clone(),
                f.ref_pos.clone(),
            )
        })
    };
    let (a, b) = (run(1), run(2));
    assert!(a == b, "1 and 2 threads differ");
}
