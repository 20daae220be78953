//! Moving bodies (issue 13): the prescribed pose at every output equals its
//! law, the force on a body is minus the force its ghosts exert on the fluid,
//! and a towed cylinder at Re = 20 feels a drag of the right sign and size.

mod common;

use glam::DVec2;
use sph_scene::Motion;
use sph_solver::bodies::{force_state, mean_coefficients, solid_forces, viscous_coefficient};
use sph_solver::stages::BodyTable;
use sph_solver::{Scene, Simulation};
use sph_wire::BodyState;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// A 3 × 1.5 box with a rotating rectangle (ramped ω) and a harmonically
/// oscillating circle, viscous fluid at rest.
const TWO_BODIES: &str = r#"
name = "two-moving-bodies"
dim = 2
[domain]
min = [0.0, 0.0]
max = [3.0, 1.5]
[resolution]
dx = 0.05
[time]
end = 0.3
output_interval = 0.05
[fluid]
rho0 = 1000.0
reference_velocity = 1.0
[[fluid-block]]
min = [0.0, 0.0]
max = [3.0, 1.5]
[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [3.0, 1.5] }
[[solid]]
shape = { type = "rectangle", min = [0.6, 0.55], max = [1.0, 0.95] }
wall = "no-slip"
[solid.motion]
type = "rotation"
omega = 2.0
t_ramp = 0.1
[[solid]]
shape = { type = "circle", center = [2.0, 0.75], radius = 0.2 }
wall = "free-slip"
[solid.motion]
type = "harmonic"
amplitude = [0.05, 0.02]
frequency = 2.0
phase_deg = 10.0
[effects.viscosity]
nu = 0.01
[effects.density-diffusion]
"#;

fn scene(text: &str) -> Scene {
    Scene::parse(text, Path::new("bodies-test.toml")).expect("test scene parses")
}

fn law(s: &Scene, id: usize) -> &Motion {
    s.solids[id].motion.as_ref().expect("moving")
}

/// The recorded pose of every body at every output is its law evaluated at
/// the output time, bit for bit (the solver places ghosts with the same
/// closed form), and the ghosts at the end sit where the law puts their t = 0
/// positions (bitwise: the same function of the same inputs), with RK4 and
/// with dual time stepping (which places them at every half sub-step).
/// Before moving bodies existed the scene could not be parsed and no ghost
/// moved; before dual time stepping took bodies it refused the scene.
#[test]
fn prescribed_pose_equals_the_law_at_every_output() {
    check_pose_equals_law(scene(TWO_BODIES));
    let dual = TWO_BODIES.replace("[time]\n", "[time]\nintegrator = \"dual\"\n");
    check_pose_equals_law(scene(&dual));
}

fn check_pose_equals_law(sc: Scene) {
    let rest = Simulation::<DVec2>::new(sc.clone()).fields.ghosts.clone();
    let log: Arc<Mutex<Vec<BodyState>>> = Arc::default();
    let mut sim = Simulation::<DVec2>::new(sc.clone());
    let l2 = log.clone();
    sim.body_sink = Some(Box::new(move |_step, s: &[BodyState]| {
        l2.lock().unwrap().extend_from_slice(s);
        Ok(())
    }));
    let mut times = Vec::new();
    let mut sink = common::FnSink(|f: &sph_core::FrameView<'_, DVec2>| times.push(f.time));
    let mut sinks: Vec<&mut dyn sph_core::FrameSink<DVec2>> = vec![&mut sink];
    sim.run(&mut sinks, &mut |_| {}).expect("run finishes");
    let log = log.lock().unwrap();
    assert_eq!(log.len(), 2 * times.len(), "two bodies per output");
    for (k, &t) in times.iter().enumerate() {
        for s in &log[2 * k..2 * k + 2] {
            assert_eq!(s.time, t);
            let id = s.id as usize;
            let kin = law(&sc, id).at(t);
            let c = sc.solids[id].reference_point();
            assert_eq!(s.pose.position, kin.place(c, c), "body {id} at t = {t}");
            assert_eq!(s.pose.angle, kin.angle, "body {id} at t = {t}");
            assert_eq!(s.velocity.linear, kin.velocity);
            assert_eq!(s.velocity.angular, kin.omega);
            assert!(s.force_pressure.iter().all(|x| x.is_finite()));
        }
    }
    // The rotation ramps: θ(t_end) = ω (t − T/2) = 2 · 0.25 = 0.5 rad.
    let last = &log[log.len() - 2];
    assert!((last.pose.angle - 0.5).abs() < 1e-12, "{}", last.pose.angle);
    let t = sim.time;
    let mut moved = 0;
    for (g, (now, then)) in sim.fields.ghosts.iter().zip(&rest).enumerate() {
        let s = then.solid as usize;
        let Some(m) = sc.solids[s].motion.as_ref() else {
            assert_eq!(now.pos, then.pos, "fixed ghost {g} moved");
            continue;
        };
        let (kin, c) = (m.at(t), sc.solids[s].reference_point());
        let want = kin.place(c, then.pos.extend(0.0).to_array());
        assert_eq!(now.pos.to_array(), [want[0], want[1]], "ghost {g}");
        let wm = kin.place(c, then.mirror.extend(0.0).to_array());
        assert_eq!(now.mirror.to_array(), [wm[0], wm[1]], "mirror of ghost {g}");
        moved += 1;
    }
    assert!(moved > 100, "{moved} moving ghosts");
    // No fluid particle is inside a body where it is now.
    let table = BodyTable::<DVec2>::from_scene(&sc).expect("moving bodies");
    let geoms: Vec<_> = sc
        .solids
        .iter()
        .map(|s| sph_scene::geometry::SolidGeom::<DVec2>::from_shape(&s.shape))
        .collect();
    let now = table.solids_at(&geoms, t);
    for x in &sim.fields.pos[..sim.fields.n_fluid] {
        assert!(
            !now[1].contains(*x) && !now[2].contains(*x),
            "fluid at {x} inside a body"
        );
    }
}

/// Action equals reaction: the force `solid_forces` reports on each body is
/// minus the force that body's ghosts exert on the fluid in the interaction
/// pass, found independently as Σ_i m_i (a_i − a_i without the body's ghosts)
/// (removing a ghost's volume removes its every term). The two sums add the
/// same pair terms in different orders, so they agree to round-off: 1e-12 of
/// the sum of the fluid's |m_i a_i| near the body (each term is exact to a few
/// ulps, and that sum bounds the accumulated error).
#[test]
fn action_equals_reaction_on_every_body() {
    let sc = scene(TWO_BODIES);
    let mut sim = Simulation::<DVec2>::new(sc.clone());
    for _ in 0..20 {
        let dt = sim.next_dt();
        sim.step_by(dt).expect("step");
    }
    let table = BodyTable::<DVec2>::from_scene(&sc).expect("moving");
    table.capture(&Simulation::<DVec2>::new(sc.clone()).fields.ghosts);
    let mut f = force_state(&sc, &sim.ctx, &sim.fields, Some(&table), sim.time);
    f.grid.rebuild(&f.pos);
    let visc = viscous_coefficient(&sc, &sim.ctx);
    assert!(visc > 0.0);
    let centres: Vec<[f64; 3]> = sc
        .solids
        .iter()
        .enumerate()
        .map(|(s, so)| {
            let c = so.reference_point();
            table
                .kinematics(s, sim.time)
                .unwrap_or_default()
                .place(c, c)
        })
        .collect();
    let forces = solid_forces(&f, &sim.ctx, visc, &centres);
    for body in [1u32, 2] {
        for (part, v) in [("pressure", 0.0), ("pressure + viscous", visc)] {
            let (on_fluid, scale) = common::bodies::ghost_force_on_fluid(&f, &sim.ctx, v, body);
            let fo = forces[body as usize];
            let on_body = if v == 0.0 {
                DVec2::new(fo.pressure[0], fo.pressure[1])
            } else {
                let t = fo.total();
                DVec2::new(t[0], t[1])
            };
            let err = (on_body + on_fluid).length();
            assert!(scale > 0.0, "body {body} touches the fluid");
            assert!(
                err <= 1e-12 * scale,
                "body {body} {part}: on body {on_body}, on fluid {on_fluid}, |sum| {err:e}, scale {scale:e}"
            );
        }
    }
}

/// The states of a run of `sc` (every output).
fn body_log(sc: Scene) -> Vec<BodyState> {
    common::bodies::run_logged::<DVec2>(sc).1
}

/// Every force and torque of every output is finite; from `t0` on, the drag
/// (pressure and viscous parts) points along the flow past the body (+x).
fn check_finite_and_drag_sign(log: &[BodyState], t0: f64) {
    for s in log {
        let all = s
            .force_pressure
            .iter()
            .chain(&s.force_viscous)
            .chain(&s.torque);
        assert!(all.clone().all(|x| x.is_finite()), "{s:?}");
        if s.time >= t0 {
            assert!(
                s.force_pressure[0] > 0.0 && s.force_viscous[0] > 0.0,
                "{s:?}"
            );
        }
    }
}

/// The shipped towed cylinder in a box `width` D wide and 40 D long, towed
/// from x = 36.5 D for 28 s (27.5 D; it stops 9 D short of the end wall)
/// with an output every 0.1 s: the `BODIES_LONG` domain study.
fn re20_in_box(width: f64) -> Scene {
    let mut sc = common::load("towed_cylinder_2d.toml");
    let max = vec![40.0, width];
    sc.domain.max = max.clone();
    sc.fluid_blocks[0].max = max.clone();
    sc.solids[0].shape = sph_scene::Shape::Container {
        min: vec![0.0, 0.0],
        max,
    };
    sc.solids[1].shape = sph_scene::Shape::Circle {
        center: vec![36.5, 0.5 * width],
        radius: 0.5,
    };
    sc.time.end = 28.0;
    sc.time.output_interval = 0.1;
    sc.check(Path::new("re20_in_box")).expect("valid variant");
    sc
}

/// The shipped towed cylinder (Re = 20, D/Δx = 10, blockage D/W = 1/8),
/// run to t = 5 (4 D of steady towing after the 1 s ramp): the drag points
/// along the flow past the body (+x, the cylinder moves along −x), every
/// force is finite, the lift is zero to round-off (the set-up is symmetric
/// about y = 4 and the sums are over mirror-image pairs up to round-off), and
/// the mean Cd over t ∈ [3, 5] lies in [1.8, 3.2]: the unconfined reference is
/// 2.05 (validation.md; Dennis & Chang 2.045), the 1/8 blockage raises it by
/// roughly 10–25 % and the coarse resolution and weakly compressible
/// acoustics (±15 % oscillation seen) widen the band. Measured 2.4–2.6 here.
///
/// `BODIES_LONG=1 cargo test --release -p sph-solver --test bodies towed --
/// --nocapture` adds the domain study ([`re20_in_box`], D/Δx = 10, a box
/// 40 D long, towed from x = 36.5 D for 28 s, widths 32 D and 64 D: blockage
/// 1/32 and 1/64; Δt = h/(c0 + |u|) ≈ 0.017 s, acoustic — the viscous bound
/// 0.125 h²/ν = 0.1 s does not bind at this resolution): the mean Cd over
/// t ∈ [18, 28] (after 17 D of steady towing, when the mean over 3-s
/// windows has stopped falling: 2.094, 2.090, 2.089, 2.082 at W = 32 D)
/// changes by less than 2 % when the width doubles from 32 D, and the
/// W = 32 D box's Cd is within 5 % of Dennis & Chang's 2.045
/// (validation.md). Measured (the same scenes through `solver
/// --bodies-csv`, 11.8 and 28 min on the shared 2-core machine): 2.0880
/// (W = 32 D) and 2.0625 (64 D), a change of 1.24 %; +2.1 % from 2.045
/// (64 D: +0.9 %). W = 16 D gives 2.1885, 4.8 % above 32 D: too narrow.
/// The earlier study in a 20 D box towed for 12 s failed both (2.252 and
/// 2.207, +7.9 %): the start-up transient of a Re = 20 wake lasts about
/// 15 D.
/// The shipped towed cylinder (Re = 20) to t = 5 with its RK4 (shared by
/// the tests of this file).
fn towed_re20_rk4() -> &'static [BodyState] {
    static LOG: std::sync::OnceLock<Vec<BodyState>> = std::sync::OnceLock::new();
    LOG.get_or_init(|| {
        let mut sc = common::load("towed_cylinder_2d.toml");
        sc.time.end = 5.0;
        // Outputs every 0.05 s (the scene's 0.25 s samples the tank's
        // acoustic oscillation too sparsely for a 1% comparison of means).
        sc.time.output_interval = 0.05;
        body_log(sc)
    })
}

#[test]
fn towed_cylinder_re20_drag_sign_and_range() {
    let log = towed_re20_rk4();
    let late: Vec<&BodyState> = log.iter().filter(|s| s.time >= 3.0).collect();
    assert!(late.len() >= 8, "{} late outputs", late.len());
    check_finite_and_drag_sign(log, 3.0);
    for s in &late {
        assert!(s.cl.unwrap().abs() < 1e-3, "lift {:?} at {}", s.cl, s.time);
    }
    let (cd, _) = mean_coefficients(log, 1, 3.0, 5.0).expect("coefficients");
    eprintln!("towed cylinder Re = 20: mean Cd over t in [3, 5] = {cd:.3}");
    assert!((1.8..=3.2).contains(&cd), "mean Cd {cd}");
    if std::env::var_os("BODIES_LONG").is_none() {
        return;
    }
    let cds: Vec<f64> = [32.0, 64.0]
        .iter()
        .map(|&w| {
            let log = body_log(re20_in_box(w));
            check_finite_and_drag_sign(&log, 3.0);
            let (cd, _) = mean_coefficients(&log, 1, 18.0, 28.0).expect("coefficients");
            eprintln!("Re = 20, width {w} D: mean Cd over t in [18, 28] = {cd:.4}");
            cd
        })
        .collect();
    let change = (cds[0] - cds[1]).abs() / cds[1];
    assert!(
        change < 0.02,
        "doubling the width changes Cd by {change:.4}"
    );
    // The domain the issue asks for is the one whose doubling changes Cd
    // by less than 2 %: W = 32 D. Its Cd against the reference:
    let off = cds[0] / 2.045 - 1.0;
    assert!(off.abs() < 0.05, "Cd {} is {off:+.4} from 2.045", cds[0]);
}

/// Dual time stepping with a prescribed body: the shipped towed cylinder at
/// Re = 20 to t = 5 with `integrator = "dual"` (the ghosts placed at every
/// half sub-step, the body's velocity and acceleration in their values, MLS
/// weights frozen over the advection step as the pairs are) gives the drag
/// of the RK4 run: mean Cd over t ∈ [3, 5] at 0.05 s outputs within 2% of
/// RK4's (measured 2.562 against 2.536, +1.0%: dual's own error, its pair
/// geometry frozen over an advection step of 0.25 h/U; 2% is two fifths of
/// the 5% the Re = 20 reference is asked to), the drag's sign at every
/// output, zero lift. (The scene's own 0.25 s outputs sample the tank's
/// acoustic oscillation: 2.535 against 2.530 there, a lucky 0.2%.) The dual run was 3.7× quicker here (2.9 s against 10.6 s,
/// `solver --bodies-csv`). With the ghosts given fixed-wall values instead
/// (the moving body seen at rest) the mean Cd came out 4.32 (+71%); before
/// this change the scene was refused.
#[test]
fn dual_time_stepping_tows_the_cylinder_with_the_drag_of_rk4() {
    let mut sc = common::load("towed_cylinder_2d.toml");
    sc.time.end = 5.0;
    sc.time.output_interval = 0.05;
    sc.time.integrator = sph_scene::Integrator::Dual;
    sc.check(Path::new("towed_dual"))
        .expect("dual takes a prescribed body");
    let log = body_log(sc);
    check_finite_and_drag_sign(&log, 3.0);
    for s in log.iter().filter(|s| s.time >= 3.0) {
        assert!(s.cl.unwrap().abs() < 1e-3, "lift {:?} at {}", s.cl, s.time);
    }
    let (cd, _) = mean_coefficients(&log, 1, 3.0, 5.0).expect("coefficients");
    let (cd_rk4, _) = mean_coefficients(towed_re20_rk4(), 1, 3.0, 5.0).expect("coefficients");
    eprintln!("towed cylinder Re = 20, mean Cd over t in [3, 5]: dual {cd:.4}, RK4 {cd_rk4:.4}");
    assert!(
        (cd / cd_rk4 - 1.0).abs() < 0.02,
        "dual Cd {cd} against RK4 {cd_rk4}"
    );
}

/// The towed cylinder at Re = 20 under a background pressure of 10 ρU²
/// (`pressure = { uniform = 10.0 }`, as the Re = 100 scene has), output
/// every 0.05 s to t = 4.
fn towed_re20_background(integrator: sph_scene::Integrator) -> Vec<BodyState> {
    let mut sc = common::load("towed_cylinder_2d.toml");
    sc.time.end = 4.0;
    sc.time.output_interval = 0.05;
    sc.time.integrator = integrator;
    sc.fluid_blocks[0].pressure = sph_scene::InitialPressure::Uniform(10.0);
    body_log(sc)
}

/// The sample-to-sample noise of Cd over t ∈ [t0, t1]: the rms second
/// difference over √6 (for white noise of standard deviation σ this is σ;
/// the flow's own change between 0.05 s outputs adds almost nothing).
fn cd_noise(log: &[BodyState], t0: f64, t1: f64) -> f64 {
    let cd: Vec<f64> = log
        .iter()
        .filter(|s| s.id == 1 && s.time >= t0 && s.time <= t1)
        .map(|s| s.cd.expect("coefficients"))
        .collect();
    assert!(cd.len() > 20, "{} outputs", cd.len());
    let d2: Vec<f64> = cd.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
    (d2.iter().map(|x| x * x).sum::<f64>() / d2.len() as f64 / 6.0).sqrt()
}

/// Dual time stepping under a background pressure: the drag is no noisier
/// than RK4's (within 2×; measured 0.047 against RK4's 0.051 over
/// t ∈ [2, 4] at 0.05 s outputs; without the background pressure both give
/// about 0.038). Over frozen pairs alone the background pressure's
/// restoring force on the particle arrangement is sampled once per
/// advection step: the noise was 0.52, 10× RK4's, and this test failed
/// (halving the advection step cut it 4×). The ambient pressure is now
/// taken over the pairs at each sub-step's midpoint positions
/// (`solver::dual`; at the sub-step's start positions it was 0.053).
/// Mean Cd over t ∈ [2, 4] within 10% of RK4's (measured 2.80 against
/// 3.02, −7%; 2.89 at the start positions; both lie above the 2.65 of the
/// scene without a background pressure, RK4 by 14%: an open question of
/// the ghost boundary under a background pressure, see the README).
#[test]
fn dual_drag_under_a_background_pressure_is_as_quiet_as_rk4() {
    let dual = towed_re20_background(sph_scene::Integrator::Dual);
    let rk4 = towed_re20_background(sph_scene::Integrator::Rk4);
    check_finite_and_drag_sign(&dual, 2.0);
    let (nd, nr) = (cd_noise(&dual, 2.0, 4.0), cd_noise(&rk4, 2.0, 4.0));
    let (cd, _) = mean_coefficients(&dual, 1, 2.0, 4.0).expect("coefficients");
    let (cd_rk4, _) = mean_coefficients(&rk4, 1, 2.0, 4.0).expect("coefficients");
    eprintln!(
        "Re = 20, p_b = 10 rho U^2, t in [2, 4]: Cd noise dual {nd:.4}, RK4 {nr:.4}; \
         mean Cd dual {cd:.4}, RK4 {cd_rk4:.4}"
    );
    assert!(nd < 2.0 * nr, "dual Cd noise {nd} against RK4's {nr}");
    assert!(
        (cd / cd_rk4 - 1.0).abs() < 0.1,
        "dual Cd {cd} against RK4 {cd_rk4}"
    );
}

/// Fig. 1, Re = 100 (`towed_cylinder_re100_2d.toml`: D/Δx = 10, box 60 D ×
/// 12 D, blockage 1/12, dual, tensile instability control). CI: the first
/// 16 D of the box (cylinder from x = 12 D) to t = 3: finite forces, drag
/// along the flow past the body from the end of the ramp on, and a mean Cd
/// over t ∈ [1.5, 3] in [1, 4] (the start-up drag of an accelerated cylinder
/// lies above the periodic mean of 1.33–1.38 (validation.md), raised further
/// by the blockage; measured 1.475, and 1.89 with RK4 under a background
/// pressure).
///
/// `BODIES_LONG=1` runs the validation scene instead,
/// `docs/fig1/re100_w20/towed_cylinder_re100_w20_kick_tic.toml` (blockage
/// 0.05, D/Δx = 20, 479,684 particles, to t = 50 s; 63 min through `solver`
/// on the 2-core machine), and asserts St from the lift over t = 20–49.9
/// (the Hann-windowed spectral peak, [`sph_solver::shedding::spectral_peak`])
/// within 3 % of Williamson's 0.164 over at least 3 periods, and the mean Cd
/// over the same window in the published 1.33–1.38 (validation.md;
/// unconfined). The window stops short of t = 50 s, where the pose table
/// ends and the body is brought to rest at the last output (Cd −6.4 there).
/// Measured through `solver --bodies-csv` (README, docs/fig1/re100_w20):
/// St 0.1678 (+2.3%), mean Cd 1.346; this test itself was not run to the
/// end this session.
#[test]
fn towed_cylinder_re100_sheds_at_the_strouhal_number() {
    let long = std::env::var_os("BODIES_LONG").is_some();
    let sc = if long {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../docs/fig1/re100_w20/towed_cylinder_re100_w20_kick_tic.toml");
        Scene::load(&path).expect("the validation scene")
    } else {
        let mut sc = common::load("towed_cylinder_re100_2d.toml");
        let max = vec![16.0, 12.0];
        sc.domain.max = max.clone();
        sc.fluid_blocks[0].max = max.clone();
        sc.solids[0].shape = sph_scene::Shape::Container {
            min: vec![0.0, 0.0],
            max,
        };
        sc.solids[1].shape = sph_scene::Shape::Circle {
            center: vec![12.0, 6.0],
            radius: 0.5,
        };
        sc.time.end = 3.0;
        sc.check(Path::new("re100_ci")).expect("valid variant");
        sc
    };
    let log = body_log(sc);
    check_finite_and_drag_sign(&log, 1.0);
    if !long {
        let (cd, _) = mean_coefficients(&log, 1, 1.5, 3.0).expect("coefficients");
        eprintln!("towed cylinder Re = 100, start-up: mean Cd over t in [1.5, 3] = {cd:.3}");
        assert!((1.0..=4.0).contains(&cd), "mean Cd {cd}");
        return;
    }
    let end = 49.95;
    let lift: Vec<(f64, f64)> = log
        .iter()
        .filter(|s| s.id == 1 && s.time <= end)
        .map(|s| (s.time, s.cl.unwrap_or(f64::NAN)))
        .collect();
    let f = sph_solver::shedding::spectral_peak(&lift, 20.0).expect("the lift oscillates");
    let st = f * 1.0 / 1.0; // f D / U with D = 1 m, U = 1 m/s
    let periods = f * (lift.last().map_or(0.0, |p| p.0) - 20.0);
    let (cd, _) = mean_coefficients(&log, 1, 20.0, end).expect("coefficients");
    eprintln!("Re = 100: St = {st:.4} over {periods:.1} periods, mean Cd = {cd:.3}");
    assert!(periods >= 3.0, "{periods} periods");
    assert!((st / 0.164 - 1.0).abs() < 0.03, "St {st}");
    assert!((1.33..=1.38).contains(&cd), "mean Cd {cd}");
}

/// A tabulated motion (`type = "table"`, a CSV beside the scene named by a
/// relative path): the rectangle of [`TWO_BODIES`] moved and turned by the
/// table's rows. The recorded pose at every output is the linear interpolant
/// of the rows, computed here independently, to 1e-12 m and rad (round-off:
/// the interpolant is a few operations on numbers of order 1). Before tables
/// existed the scene was refused (`unknown variant table`).
#[test]
fn tabulated_pose_is_the_linear_interpolant_at_every_output() {
    let dir = std::env::temp_dir().join(format!("sph-table-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("tables")).expect("temp dir");
    let rows = [
        [0.0, 0.0, 0.0, 0.0],
        [0.1, 0.01, 0.0, 0.05],
        [0.25, 0.03, -0.01, 0.2],
        [0.4, 0.05, 0.0, 0.3],
    ];
    let mut csv = String::from("t,x,y,theta\n");
    for r in rows {
        csv += &format!("{},{},{},{}\n", r[0], r[1], r[2], r[3]);
    }
    std::fs::write(dir.join("tables/pose.csv"), csv).expect("csv");
    let text = TWO_BODIES.replacen(
        "type = \"rotation\"\nomega = 2.0\nt_ramp = 0.1",
        "type = \"table\"\nfile = \"tables/pose.csv\"",
        1,
    );
    assert_ne!(text, TWO_BODIES);
    let path = dir.join("table.toml");
    std::fs::write(&path, &text).expect("scene");
    let sc = Scene::load(&path).expect("the table is read beside the scene");
    let log: Arc<Mutex<Vec<BodyState>>> = Arc::default();
    let mut sim = Simulation::<DVec2>::new(sc.clone());
    let l2 = log.clone();
    sim.body_sink = Some(Box::new(move |_step, s: &[BodyState]| {
        l2.lock().unwrap().extend_from_slice(s);
        Ok(())
    }));
    sim.run(&mut [], &mut |_| {}).expect("run finishes");
    let c = sc.solids[1].reference_point();
    let log = log.lock().unwrap();
    let mut seen = 0;
    for s in log.iter().filter(|s| s.id == 1) {
        let t = s.time;
        let k = rows.partition_point(|r| r[0] <= t) - 1;
        let (a, b) = (rows[k], rows[k + 1]);
        let w = (t - a[0]) / (b[0] - a[0]);
        let want: Vec<f64> = (1..4).map(|j| a[j] + w * (b[j] - a[j])).collect();
        let got = [
            s.pose.position[0] - c[0],
            s.pose.position[1] - c[1],
            s.pose.angle,
        ];
        for j in 0..3 {
            assert!(
                (got[j] - want[j]).abs() < 1e-12,
                "t = {t}: {got:?} vs {want:?}"
            );
        }
        let slope = (b[1] - a[1]) / (b[0] - a[0]);
        assert!((s.velocity.linear[0] - slope).abs() < 1e-12, "t = {t}");
        assert!(s.force_pressure.iter().all(|x| x.is_finite()));
        seen += 1;
    }
    assert_eq!(seen, 7, "t = 0, 0.05, …, 0.3");
    // The angle at t = 0.3 is between the rows: 0.2 + (0.05/0.15) · 0.1.
    let last = log.iter().rfind(|s| s.id == 1).expect("body 1");
    assert!((last.pose.angle - (0.2 + 0.1 / 3.0)).abs() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}
