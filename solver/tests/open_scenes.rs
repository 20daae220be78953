//! The shipped open-flow scenes of the paper (issue 14): the Fig. 1 cylinder
//! at Re = 100 with inflow/outflow (`open_cylinder_2d.toml`) and the §V.C
//! ellipse beneath a free surface with splitting (`ellipse_free_surface_2d.toml`).
//! CI runs each briefly (coarsened where it says so): the run stays finite and
//! the particle count changes only by what the stages report.

mod common;
use glam::DVec2;
use sph_solver::{Scene, Simulation};

/// Step `scene` to its end, checking after every step that the fluid count
/// is start + 3 · splits + injected − deleted; returns the simulation.
fn run_counting(scene: Scene) -> Simulation<DVec2> {
    let end = scene.time.end;
    let mut sim = Simulation::<DVec2>::new(scene);
    let n0 = sim.fields.n_fluid;
    while sim.time < end - 1e-12 {
        let dt = sim.next_dt().min(end - sim.time);
        common::step_counted(&mut sim, dt, n0);
    }
    let f = &sim.fields;
    let n = f.n_fluid;
    assert!(f.pos[..n].iter().all(|x| x.is_finite()));
    assert!(f.vel[..n].iter().all(|u| u.is_finite()));
    let ids: std::collections::HashSet<u64> = f.id.iter().copied().collect();
    assert_eq!(ids.len(), n, "ids stay unique");
    sim
}

/// The cylinder in a stream at its shipped resolution (D/Δx = 10) for 1 s:
/// particles are injected and deleted (the ramp has moved the stream by
/// ≈ 0.18 m, about two lattice columns), the count adds up at every step,
/// and Cd, Cl of the fixed cylinder are finite.
///
/// The drag at t = 1 s, mid-ramp (U = ½U∞(1 − cos(πt/2)) = 0.5 m/s,
/// dU/dt = (π/4)U∞ = 0.785 m/s²), has the stream's sign and Morison's size:
/// the inertial force (1 + C_a) ρ (π D²/4) dU/dt with C_a = 1 (potential
/// flow; blockage 0.1 adds about 2%) is Cd = 2.47 in units of ½ρU∞²D, plus
/// the steady drag at Re = 50, Cd ≈ 1.5 (validation.md: 1.52 at Re = 40)
/// times (U/U∞)² = 0.25: 2.84 in all. The bound ±20% leaves room for the
/// history (Basset) force and the coarse boundary layer; measured 2.73 (with
/// shifting). The steady part alone would be 0.38, a drag of the wrong sign
/// negative.
#[test]
fn open_cylinder_short_run_is_finite_and_its_count_adds_up() {
    let mut scene = common::load("open_cylinder_2d.toml");
    scene.time.end = 1.0;
    let sim = run_counting(scene);
    let c = sim.particle_counts();
    assert!(c.injected > 0 && c.deleted > 0 && c.splits == 0, "{c:?}");
    let states = sim.body_states();
    assert_eq!(states.len(), 1);
    let s = &states[0];
    assert!(
        s.cd.is_some_and(f64::is_finite) && s.cl.is_some_and(f64::is_finite),
        "{s:?}"
    );
    let cd = s.cd.unwrap_or(f64::NAN);
    let morison =
        2.0 * std::f64::consts::FRAC_PI_4 * std::f64::consts::FRAC_PI_4 * 2.0 + 1.5 * 0.25;
    assert!(
        (cd / morison - 1.0).abs() < 0.2,
        "Cd {cd} vs Morison {morison}"
    );
}

/// The ellipse beneath a free surface, coarsened to c/Δx = 5 for CI, for
/// 0.3 s: every mother in the split region x/c > −1.5, y/c > −2 becomes four
/// daughters at once, the stream injects at x/c = −6 and deletes at x/c = 24,
/// and the count adds up at every step.
#[test]
fn ellipse_free_surface_short_run_is_finite_and_its_count_adds_up() {
    let mut scene = common::load("ellipse_free_surface_2d.toml");
    scene.resolution.dx = 0.2;
    scene.time.end = 0.3;
    let sim = run_counting(scene);
    let c = sim.particle_counts();
    assert!(c.splits > 0 && c.injected > 0 && c.deleted > 0, "{c:?}");
    let f = &sim.fields;
    // No mother is left in the split region (daughters never split again).
    let left = (0..f.n_fluid)
        .filter(|&i| {
            let x = f.pos[i];
            x.x > -1.5 + 0.2 && x.y > -2.0 + 0.2 && f.flags[i] & sph_core::frame::flags::SPLIT == 0
        })
        .count();
    assert_eq!(left, 0, "mothers left unsplit in the split region");
}

/// Strouhal number of the Fig. 1 cylinder at Re = 100 in the open channel
/// (`open_cylinder_2d.toml`: blockage D/W = 0.1, D/Δx = 10, shifting on),
/// from the lift coefficient at every output (0.25 s, ≈ 24 samples a
/// shedding period) after t U/D = 20, as the peak of its spectrum
/// ([`sph_solver::shedding::spectral_peak`]; ≈ 6 periods to t = 60 s):
/// within 3% of St = 0.164 (validation.md, Williamson's fit 0.1643; the
/// issue's bound). Zero crossings are no good here: at D/Δx = 10 the lift
/// is weak (amplitude ≈ 0.2) and one shedding cycle in the run falls below
/// the channel's acoustic noise (its largest peak, at 0.655 Hz), so crossings
/// drop out. The mean Cd over the same window is printed beside the
/// published 1.33–1.38 (unbounded; blockage 0.1 raises it). Measured here:
/// St = 0.1653, mean Cd 1.718 (a `solver` run of the same scene, whose steps
/// meet the outputs differently, gave 0.1705 and 1.686: the coarse wake is
/// that sensitive). Long: `OPEN_LONG=1 cargo test --release -p
/// sph-solver --test open_scenes strouhal -- --nocapture` (32 min on one
/// core under load); without `OPEN_LONG` the test only says how to run it (the CI
/// checks of this scene are in
/// `open_cylinder_short_run_is_finite_and_its_count_adds_up`).
#[test]
fn open_cylinder_strouhal_at_re_100_within_three_percent() {
    if std::env::var_os("OPEN_LONG").is_none() {
        eprintln!("long validation: set OPEN_LONG=1 to run it");
        return;
    }
    let scene = common::load("open_cylinder_2d.toml");
    let (end, every) = (scene.time.end, scene.time.output_interval);
    let mut sim = Simulation::<DVec2>::new(scene);
    let n0 = sim.fields.n_fluid;
    let (mut cd, mut cl) = (Vec::new(), Vec::new());
    let mut next = every;
    while sim.time < end - 1e-9 {
        let dt = sim.next_dt().min(next - sim.time);
        common::step_counted(&mut sim, dt, n0);
        if sim.time >= next - 1e-9 {
            next += every;
            let s = &sim.body_states()[0];
            let (d, l) = (s.cd.unwrap_or(f64::NAN), s.cl.unwrap_or(f64::NAN));
            assert!(d.is_finite() && l.is_finite(), "t = {}", sim.time);
            cd.push((sim.time, d));
            cl.push((sim.time, l));
        }
    }
    let t_from = 20.0;
    let f = sph_solver::shedding::spectral_peak(&cl, t_from).expect("a lift spectrum");
    let st = f * 1.0 / 1.0; // f D / U with D = 1 m, U = 1 m/s
    let mean_cd = sph_solver::shedding::mean_over(&cd, t_from, end);
    println!(
        "St = {st:.4} ({} periods after t = {t_from} s), mean Cd {mean_cd:.3} (published 1.33–1.38)",
        ((end - t_from) * f).floor()
    );
    assert!((end - t_from) * f >= 5.0, "at least 5 periods");
    assert!((st / 0.164 - 1.0).abs() < 0.03, "St = {st}");
}
