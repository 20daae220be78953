//! SPH flows through inflow/outflow buffers with recycling (paper §IV.B):
//! the shipped `open_uniform_stream_2d.toml`.
//! The coarse CI versions run the shipped resolution and end time; the long
//! uniform-stream check (10 flow-through times) is
//! `OPEN_LONG=1 cargo test --release -p sph-solver --test open_channels`.

mod common;
use glam::DVec2;
use sph_scene::Integrator;

/// The uniform stream stays uniform: at every frame the largest deviation of
/// any particle at least 0.5 m (≈ 4 kernel radii) away from both buffers from
/// U = (1, 0) m/s is below 1% of U; the fluid particle count and the total
/// mass stay within 0.5% of their start (the bounds: particles are
/// injected at the inflow and deleted at the outflow, one lane of 20 at a
/// time, and a frame every 0.5 s = 10 Δx/U sees the lattice in the same
/// phase). Shipped run: 2 flow-through times; `OPEN_LONG=1`: 10.
#[test]
fn open_uniform_stream_stays_uniform_with_constant_count_and_mass() {
    uniform_stream(false, Integrator::Rk4);
}

/// The same stream with dual time stepping (the buffers held in every
/// acoustic sub-step), with and without shifting: the same bounds. Until
/// this change dual refused `[open-boundary]`. A uniform stream feels no
/// force, so it passes even with the sub-steps' hold off (checked); the
/// open Poiseuille channel below is the check that needs the hold.
#[test]
fn open_uniform_stream_stays_uniform_with_dual_time_stepping() {
    uniform_stream(false, Integrator::Dual);
    uniform_stream(true, Integrator::Dual);
}

/// The same stream under an open-boundary background pressure of
/// 10 ρ0U² (10% of ρ0c0²), with dual time stepping against RK4. Until dual
/// took the ambient pressure's sum at each sub-step's midpoint, this stream
/// lost its background pressure at t ≈ 1 s, had 1,728 particles (+8%) at
/// t = 2 s and went non-finite at t = 4 s; RK4 and the symplectic scheme
/// kept it (1,606 and 1,608 particles at t = 20 s). Under this pressure
/// the start-up is rougher for both schemes (RK4: count 0.44% off, the
/// velocity 31% off at t = 1.5 s, where the stream without it stays within
/// 0.01%), so the bounds are RK4's, not the issue's: the count and the
/// mass within 1% (dual 0.88%), and the worst velocity error at most 10%
/// above RK4's (dual 30.0% against 30.6%).
#[test]
fn open_uniform_stream_under_a_background_pressure_with_dual_time_stepping() {
    let rk4 = stream_run(false, Integrator::Rk4, 10.0);
    let dual = stream_run(false, Integrator::Dual, 10.0);
    println!(
        "p_b = 10 rho0 U^2: count {:.3}% / {:.3}%, mass {:.3}% / {:.3}%, velocity {:.2}% / {:.2}% (RK4 / dual)",
        100.0 * rk4.count,
        100.0 * dual.count,
        100.0 * rk4.mass,
        100.0 * dual.mass,
        100.0 * rk4.velocity,
        100.0 * dual.velocity
    );
    assert!(dual.count < 0.01, "particle count off by {}", dual.count);
    assert!(dual.mass < 0.01, "mass off by {}", dual.mass);
    assert!(
        dual.velocity <= 1.1 * rk4.velocity,
        "worst velocity error {} against RK4's {}",
        dual.velocity,
        rk4.velocity
    );
}

/// The same uniform stream with particle shifting (A = 4), which leaves the
/// buffer particles in place: the same bounds (count and mass within 0.5%,
/// velocity error below 1% of U). With the buffers shifted the count grows
/// beyond the bound (checked).
#[test]
fn open_uniform_stream_with_shifting_keeps_its_count() {
    uniform_stream(true, Integrator::Rk4);
}

fn uniform_stream(shifting: bool, integrator: Integrator) {
    let s = stream_run(shifting, integrator, 0.0);
    assert!(s.count < 0.005, "particle count off by {}", s.count);
    assert!(s.mass < 0.005, "mass off by {}", s.mass);
    assert!(s.velocity < 0.01, "worst velocity error {}", s.velocity);
}

/// The worst deviations of a uniform-stream run over its frames (see
/// [`uniform_stream`]): |N/N0 − 1|, |M/M0 − 1| and max |u − U|/U away from
/// the buffers.
struct StreamErrors {
    count: f64,
    mass: f64,
    velocity: f64,
}

/// The shipped uniform stream with `integrator`, optionally shifting, with
/// the open boundary's background pressure set to `pb_over_rho_u2` ρ0U².
fn stream_run(shifting: bool, integrator: Integrator, pb_over_rho_u2: f64) -> StreamErrors {
    let mut scene = common::load("open_uniform_stream_2d.toml");
    scene.time.integrator = integrator;
    let rho0 = scene.fluid.as_ref().map_or(1000.0, |f| f.rho0);
    let ob = scene.open_boundary.as_mut().expect("the stream is open");
    ob.background_pressure = pb_over_rho_u2 * rho0 * ob.speed * ob.speed;
    if shifting {
        scene.effects.shifting = Some(sph_scene::Shifting {
            coefficient: 4.0,
            ..Default::default()
        });
    }
    if std::env::var_os("OPEN_LONG").is_some() {
        scene.time.end = 40.0;
        scene.time.output_interval = 2.0;
    }
    let (mut n0, mut m0) = (None, None);
    let mut e = StreamErrors {
        count: 0.0,
        mass: 0.0,
        velocity: 0.0,
    };
    let mut frames = 0;
    let sim = common::run_with::<DVec2, _>(scene, |f| {
        let n = f.id.len();
        let mass: f64 = (0..n).map(|i| f.rho[i] * f.volume[i]).sum();
        let (n0, m0) = (*n0.get_or_insert(n), *m0.get_or_insert(mass));
        let mut w = 0.0f64;
        for i in 0..n {
            let x = f.pos[i].x;
            if (0.7..=3.3).contains(&x) {
                w = w.max((f.vel[i] - DVec2::X).length());
            }
        }
        println!(
            "{integrator:?} t = {:5.2}: max |u − U|/U = {:.3}%, N = {n}, mass/mass0 − 1 = {:.2e}",
            f.time,
            100.0 * w,
            mass / m0 - 1.0
        );
        e.count = e.count.max((n as f64 / n0 as f64 - 1.0).abs());
        e.mass = e.mass.max((mass / m0 - 1.0).abs());
        e.velocity = e.velocity.max(w);
        frames += 1;
    });
    assert!(frames >= 17);
    let ids: std::collections::HashSet<u64> = sim.fields.id.iter().copied().collect();
    assert_eq!(ids.len(), sim.fields.n_fluid, "ids stay unique");
    e
}

/// Mean u_x − u_exact (in units of u_max) of each particle layer of width Δx
/// over `x_lo ≤ x ≤ x_hi`, at the layer's mean y.
fn layer_errors(f: &sph_core::FrameView<'_, DVec2>, dx: f64, span: (f64, f64)) -> Vec<f64> {
    layer_errors_of(f.pos, f.vel, dx, span)
}

/// [`layer_errors`] of the particles at `pos` with velocities `vel`.
fn layer_errors_of(pos: &[DVec2], vel: &[DVec2], dx: f64, (x_lo, x_hi): (f64, f64)) -> Vec<f64> {
    let (g, nu, d) = (0.8, 0.1, 1.0);
    let umax = g * d * d / (8.0 * nu);
    let nb = (d / dx).round() as usize;
    let mut bins = vec![(0.0, 0.0, 0usize); nb];
    for i in 0..pos.len() {
        let p = pos[i];
        if p.x < x_lo || p.x > x_hi {
            continue;
        }
        let b = ((p.y / dx) as usize).min(nb - 1);
        bins[b].0 += vel[i].x;
        bins[b].1 += p.y;
        bins[b].2 += 1;
    }
    bins.iter()
        .filter(|b| b.2 > 0)
        .map(|&(su, sy, n)| {
            let y = sy / n as f64;
            (su / n as f64 - g / (2.0 * nu) * y * (d - y)) / umax
        })
        .collect()
}

/// Open Poiseuille (`open_poiseuille_2d.toml`): once developed (t ≥ 6 s =
/// 0.6 d²/ν, the slowest transient mode down to e^(−0.6π²) ≈ 0.3%), at every
/// frame the mean u_x of each particle layer of width Δx in the middle of the
/// channel (1 ≤ x ≤ 2 m, 4 kernel radii from either buffer) is within 1% of
/// u_max of the analytic u(y) at the layer's mean y: the bound. The
/// periodic channel at the same d/20 is off by up to 0.82% (a resolution
/// error of the wall layer, poiseuille_2d.toml at dx 0.05), so the bound
/// leaves 0.18% for the open boundaries. Inflow with recycling at the
/// particle's own height gave 2.3%, the emitter without a background
/// pressure 3.1% (checked). CI: d/20 to 8 s; `OPEN_LONG=1`: d/40.
#[test]
fn open_poiseuille_developed_profile_within_one_percent() {
    open_poiseuille(Integrator::Rk4);
}

/// The same channel with dual time stepping: the same 1% bound. Without the
/// buffers held in the acoustic sub-steps (only at the step's end), the
/// buffer particles take the SPH kick: the count grows from 1200 to 2536 by
/// t = 6 s and the profile is 28% off. With a hold that recomputed the
/// midpoint from the kicked position, round-off moved the lanes' lateral
/// coordinates, the emitter founded extra lanes, and the count grew to 1308
/// by t = 8 s, the profile 8.6% off (both checked). Measured: 0.8% (RK4
/// 0.75%); the run injects 2,010 and deletes 2,014 particles, as RK4's.
#[test]
fn open_poiseuille_developed_profile_within_one_percent_with_dual_time_stepping() {
    open_poiseuille(Integrator::Dual);
}

fn open_poiseuille(integrator: Integrator) {
    let mut scene = common::load("open_poiseuille_2d.toml");
    scene.time.integrator = integrator;
    if std::env::var_os("OPEN_LONG").is_some() {
        scene.resolution.dx = 0.025;
    }
    let dx = scene.resolution.dx;
    let mut worst = 0.0f64;
    let mut frames = 0;
    let sim = common::run_with::<DVec2, _>(scene, |f| {
        if f.time < 6.0 - 1e-9 {
            return;
        }
        let e = layer_errors(f, dx, (1.0, 2.0));
        assert_eq!(e.len(), (1.0 / dx).round() as usize, "every layer occupied");
        let w = e.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        println!(
            "t = {:4.1}: worst layer |u − u_exact|/u_max = {:.3}%",
            f.time,
            100.0 * w
        );
        worst = worst.max(w);
        frames += 1;
    });
    assert_eq!(frames, 5);
    let ids: std::collections::HashSet<u64> = sim.fields.id.iter().copied().collect();
    assert_eq!(ids.len(), sim.fields.n_fluid, "ids stay unique");
    assert!(worst < 0.01, "worst layer deviation {worst}");
}

/// Open Poiseuille with a split band across the channel from x = 1.25 m to
/// the outflow (as the paper's Fig. 10 splits where x/c > −1.5): every
/// particle entering it becomes 4 daughters of ¼ the mass on the
/// half-spacing lattice, which flow on to the outflow and are deleted there.
/// - At every step the fluid count is start + 3 · splits + injected −
///   deleted (exact: each stage reports what it made and removed), and the
///   run's summary says the same.
/// - Once developed (t ≥ 6 s, as the unsplit test) the layer profile is within
///   1% of u_max of the analytic one upstream of the band (mothers,
///   0.5 ≤ x ≤ 1.2) and in it (daughters only, 1.5 ≤ x ≤ 1.95, 0.1 m before
///   the outflow buffer):
///   the bound for a channel with a split band. The band is crossed
///   by ≈ 60 lanes' worth of mothers per second, so splits, injections and
///   deletions all happen (asserted).
#[test]
fn open_poiseuille_with_a_split_band_keeps_its_profile_and_counts() {
    let mut scene = common::load("open_poiseuille_2d.toml");
    scene.splitting = Some(sph_scene::Splitting {
        min: vec![1.25, -1.0],
        max: vec![4.0, 2.0],
        shape: None,
    });
    // A shorter channel (outflow at 2.25 m): daughters cost 16 times a
    // mother's area (4 × the particles, 4 × the neighbours each).
    scene.domain.max[0] = 2.25;
    scene.fluid_blocks[0].max[0] = 2.25;
    if let Some(ob) = scene.open_boundary.as_mut() {
        ob.outflow.position = 2.25;
    }
    let dx = scene.resolution.dx;
    let end = scene.time.end;
    let mut sim = sph_solver::Simulation::<DVec2>::new(scene);
    let n0 = sim.fields.n_fluid;
    let (mut worst_m, mut worst_d, mut checks) = (0.0f64, 0.0f64, 0);
    let mut next = 6.0;
    while sim.time < end - 1e-9 {
        let dt = sim.next_dt().min(next - sim.time);
        common::step_counted(&mut sim, dt, n0);
        if sim.time >= next - 1e-9 {
            let f = &sim.fields;
            let n = f.n_fluid;
            let (pos, vel) = (&f.pos[..n], &f.vel[..n]);
            let down = (1.5, 1.95);
            assert!(
                (0..n).all(|i| !(down.0..=down.1).contains(&pos[i].x)
                    || f.flags[i] & sph_core::frame::flags::SPLIT != 0),
                "only daughters downstream of the band"
            );
            let w = |e: Vec<f64>| {
                assert_eq!(e.len(), (1.0 / dx).round() as usize);
                e.iter().fold(0.0f64, |a, b| a.max(b.abs()))
            };
            let (m, d) = (
                w(layer_errors_of(pos, vel, dx, (0.5, 1.2))),
                w(layer_errors_of(pos, vel, dx, down)),
            );
            println!(
                "t = {:4.1}: N = {n}, worst layer error mothers {:.3}%, daughters {:.3}%",
                sim.time,
                100.0 * m,
                100.0 * d
            );
            worst_m = worst_m.max(m);
            worst_d = worst_d.max(d);
            checks += 1;
            next += 0.5;
        }
    }
    assert_eq!(checks, 5);
    let c = sim.particle_counts();
    assert!(c.splits > 0 && c.injected > 0 && c.deleted > 0, "{c:?}");
    assert!(worst_m < 0.01, "mothers: worst layer deviation {worst_m}");
    assert!(worst_d < 0.01, "daughters: worst layer deviation {worst_d}");
}

/// The run summary accounts for the count: the solver's closing line states
/// start, splits, injections and deletions, and they add up to the count at
/// the end (a short run of the open Poiseuille channel with a split band).
#[test]
fn the_run_summary_accounts_for_the_particle_count() {
    let mut scene = common::load("open_poiseuille_2d.toml");
    scene.splitting = Some(sph_scene::Splitting {
        min: vec![1.25, -1.0],
        max: vec![1.75, 2.0],
        shape: None,
    });
    scene.time.end = 0.5;
    let mut sim = sph_solver::Simulation::<DVec2>::new(scene);
    let s = sim.run(&mut [], &mut |_| {}).expect("run");
    let c = s.counts;
    assert!(c.splits > 0 && c.injected > 0 && c.deleted > 0, "{c:?}");
    assert_eq!(
        s.fluid_particles_start as u64 + 3 * c.splits + c.injected - c.deleted,
        s.fluid_particles as u64
    );
    assert_eq!(
        s.count_line().expect("a count line"),
        format!(
            "fluid particles: {} at start + 3 × {} splits + {} injected − {} deleted = {} at end",
            s.fluid_particles_start, c.splits, c.injected, c.deleted, s.fluid_particles
        )
    );
    // A scene with neither effect has no count line.
    let mut still = common::load("hydrostatic_2d.toml");
    still.time.end = 0.01;
    let s = sph_solver::Simulation::<DVec2>::new(still)
        .run(&mut [], &mut |_| {})
        .expect("run");
    assert_eq!(s.count_line(), None);
}

/// Particle shifting in an open channel (`open_poiseuille_2d.toml` with
/// `[effects.shifting]`, A = 4): shifting leaves the buffer particles alone,
/// so the emitter's lanes stay intact.
/// - At every step the count is start + injected − deleted (exact). Every
///   0.5 s it is within one particle per lane (20 lanes: 1.7%) of its start:
///   the lanes move at different speeds, so each lane's inflow and outflow
///   ends are in different lattice phases and its count is off by up to one
///   (measured: 1196–1206 of 1200). The mean over the frames is within 0.5%
///   of the start, the bound. With the buffers shifted the count grew
///   from 1200 to 3319 and the profile was 39% off (checked: the truncated
///   ends of the buffers were pulled open).
/// - Once developed (t ≥ 6 s) every mid-channel layer is within 1% of u_max
///   of the analytic profile, the same bound as without shifting.
#[test]
fn open_poiseuille_with_shifting_keeps_its_count_and_profile() {
    let mut scene = common::load("open_poiseuille_2d.toml");
    scene.effects.shifting = Some(sph_scene::Shifting {
        coefficient: 4.0,
        ..Default::default()
    });
    let dx = scene.resolution.dx;
    let end = scene.time.end;
    let mut sim = sph_solver::Simulation::<DVec2>::new(scene);
    let n0 = sim.fields.n_fluid;
    let (mut worst, mut counts, mut checks) = (0.0f64, Vec::new(), 0);
    let mut next = 0.5;
    while sim.time < end - 1e-9 {
        let dt = sim.next_dt().min(next - sim.time);
        common::step_counted(&mut sim, dt, n0);
        if sim.time < next - 1e-9 {
            continue;
        }
        next += 0.5;
        let f = &sim.fields;
        let n = f.n_fluid;
        assert!(n.abs_diff(n0) <= 20, "t = {}: count {n} vs {n0}", sim.time);
        counts.push(n as f64);
        if sim.time < 6.0 - 1e-9 {
            continue;
        }
        let e = layer_errors_of(&f.pos[..n], &f.vel[..n], dx, (1.0, 2.0));
        assert_eq!(e.len(), (1.0 / dx).round() as usize, "every layer occupied");
        let w = e.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        println!(
            "t = {:4.1}: N = {n} (start {n0}), worst layer |u − u_exact|/u_max = {:.3}%",
            sim.time,
            100.0 * w
        );
        worst = worst.max(w);
        checks += 1;
    }
    assert_eq!(checks, 5);
    let c = sim.particle_counts();
    assert!(c.injected > 0 && c.deleted > 0, "{c:?}");
    let mean = counts.iter().sum::<f64>() / counts.len() as f64;
    let drift = (mean / n0 as f64 - 1.0).abs();
    println!(
        "mean count {mean:.2} of {n0} ({:.3}%), worst layer {:.3}%",
        100.0 * drift,
        100.0 * worst
    );
    assert_eq!(counts.len(), 16);
    assert!(drift < 0.005, "mean count {mean} vs {n0}");
    assert!(worst < 0.01, "worst layer deviation {worst}");
}
