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

/// The body series `(t, Cd, Cl)` of body `id` in a `solver --bodies-csv`
/// file (columns `id`, `time`, `cd`, `cl`).
fn body_series(path: &std::path::Path, id: &str) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).expect(name);
    let (i_id, i_t, i_cd, i_cl) = (col("id"), col("time"), col("cd"), col("cl"));
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|r| r[i_id] == id)
        .map(|r| {
            let f = |i: usize| r[i].parse::<f64>().expect("a number");
            (f(i_t), f(i_cd), f(i_cl))
        })
        .collect()
}

/// St (D = 1 m, U = 1 m/s) and mean Cd over `[t0, t1]`, as
/// `docs/fig1/re100_w20/st.py` measures them: the peak of the Hann-windowed
/// spectrum of the lift smoothed over 1 s (the force's sample-to-sample
/// acoustic noise out), and the trapezoidal mean of Cd; with the number of
/// periods in the window.
fn st_and_cd(series: &[(f64, f64, f64)], t0: f64, t1: f64) -> (f64, f64, f64) {
    use sph_solver::shedding::{mean_over, moving_average, spectral_peak};
    let inside = |&(t, _, _): &(f64, f64, f64)| t <= t1 + 1e-9;
    let lift: Vec<(f64, f64)> = series
        .iter()
        .filter(|s| inside(s))
        .map(|s| (s.0, s.2))
        .collect();
    let drag: Vec<(f64, f64)> = series
        .iter()
        .filter(|s| inside(s))
        .map(|s| (s.0, s.1))
        .collect();
    let smooth = moving_average(&lift, 1.0);
    let f = spectral_peak(&smooth, t0).expect("the lift oscillates");
    (f, mean_over(&drag, t0, t1), f * (t1 - t0))
}

fn docs(path: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/fig1")
        .join(path)
}

/// St within 3% of 0.164 (validation.md: Williamson's fit, 0.1643; the issue's
/// bound) over at least 5 periods, and the Galilean check: mean Cd within 3%
/// of the towed cylinder's at the same blockage, resolution and scheme.
fn check_stream_against_towed(
    stream: (f64, f64, f64),
    towed: (f64, f64, f64),
) -> Result<(), String> {
    let (st, cd, periods) = stream;
    if periods < 5.0 {
        return Err(format!("{periods:.1} periods"));
    }
    if (st / 0.164 - 1.0).abs() >= 0.03 {
        return Err(format!(
            "St = {st:.4} ({:+.1}%)",
            100.0 * (st / 0.164 - 1.0)
        ));
    }
    if (cd / towed.1 - 1.0).abs() >= 0.03 {
        return Err(format!("mean Cd {cd:.3} against {:.3} towed", towed.1));
    }
    Ok(())
}

/// The documented Re = 100 validation runs at blockage 0.05 and D/Δx = 20
/// (docs/fig1/re100_w20 and re100_w20_open, their body series as committed),
/// read with the long test's own analysis. The cylinder fixed 16 D behind
/// the inflow (`open_cylinder_re100_w20_in16_kick_tic.toml`) sheds at
/// St 0.1675 (+2.1%) over t = 20–50, 5 periods, and its mean Cd (1.358) is
/// within 0.9% of the towed cylinder's (1.346, t = 20–49.9). The same run
/// with the inflow 8 D ahead is the failure this guards against: St 0.1707
/// (+4.1%), Cd 1.386 (+3.0%). A uniform inflow held that close flattens the
/// flow ahead of the cylinder (README of re100_w20_open). This checks the
/// committed evidence, not the
/// solver; the solver is checked by the `OPEN_LONG` test below.
#[test]
fn the_documented_re100_stream_run_sheds_within_three_percent_and_matches_the_towed_drag() {
    let towed = st_and_cd(
        &body_series(&docs("re100_w20/bodies_w20_kick_tic_4e0808f.csv"), "1"),
        20.0,
        49.9,
    );
    let in16 = st_and_cd(
        &body_series(&docs("re100_w20_open/bodies_w20_in16_58a2fb1.csv"), "2"),
        20.0,
        50.0,
    );
    let in8 = st_and_cd(
        &body_series(&docs("re100_w20_open/bodies_w20_l30_abe6563.csv"), "2"),
        20.0,
        50.0,
    );
    for (name, (st, cd, n)) in [
        ("towed", towed),
        ("stream, inflow 16 D ahead", in16),
        ("stream, inflow 8 D ahead", in8),
    ] {
        println!(
            "{name}: St {st:.4} ({:+.1}%), mean Cd {cd:.3}, {n:.1} periods",
            100.0 * (st / 0.164 - 1.0)
        );
    }
    check_stream_against_towed(in16, towed).expect("the 16 D run");
    assert!(
        check_stream_against_towed(in8, towed).is_err(),
        "the 8 D run misses the bound"
    );
}

/// The same run from scratch, through the `solver` binary as documented
/// (`--bodies-csv`), then the checks above: St of the cylinder 16 D behind
/// the inflow within 3% of 0.164, and its mean Cd within 3% of the committed
/// towed run's. Long: `OPEN_LONG=1 cargo test --release -p sph-solver --test
/// open_scenes strouhal -- --nocapture` (1 h 21 min on one core here); without
/// `OPEN_LONG` the test only says how to run it.
#[test]
fn open_cylinder_strouhal_at_re_100_within_three_percent() {
    if std::env::var_os("OPEN_LONG").is_none() {
        eprintln!("long validation: set OPEN_LONG=1 to run it");
        return;
    }
    let dir = std::env::temp_dir().join(format!("sphlcs-open-re100-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let csv = dir.join("bodies.csv");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_solver"))
        .arg(docs(
            "re100_w20_open/open_cylinder_re100_w20_in16_kick_tic.toml",
        ))
        .arg("--bodies-csv")
        .arg(&csv)
        .arg("--quiet")
        .status()
        .expect("solver runs");
    assert!(st.success(), "solver: {st:?}");
    let towed = st_and_cd(
        &body_series(&docs("re100_w20/bodies_w20_kick_tic_4e0808f.csv"), "1"),
        20.0,
        49.9,
    );
    let stream = st_and_cd(&body_series(&csv, "2"), 20.0, 50.0);
    println!(
        "St {:.4}, mean Cd {:.3} (towed {:.3}), {:.1} periods",
        stream.0, stream.1, towed.1, stream.2
    );
    check_stream_against_towed(stream, towed).expect("the stream run");
}

/// The two set-ups of the Galilean check at Re = 20 (D = 1 m, U = 1 m/s,
/// D/Δx = 10, channel W = 8 D between free-slip walls: blockage 1/8; ν, c0,
/// δ, shifting, RK4, the background pressure p_b = 10 ρ0 U² and the start-up
/// law ½U(1 − cos(πt/T)) over `ramp` = T the same in both):
/// `open_cylinder_re20_2d.toml` cut to `length` (cylinder `x_stream` from the
/// inflow, which stays at x = 0), and `towed_cylinder_2d.toml` in a closed
/// free-slip box `towed_length` × 8 D at uniform pressure p_b, the cylinder
/// towed along −x from `x_towed`. Both run to `end` with an output every
/// 0.1 s.
fn galilean_pair(
    (length, x_stream): (f64, f64),
    (towed_length, x_towed): (f64, f64),
    ramp: f64,
    end: f64,
) -> (Scene, Scene) {
    use sph_scene::{InitialPressure, Motion, Shape};
    let mut stream = common::load("open_cylinder_re20_2d.toml");
    stream.domain.max[0] = length;
    stream.fluid_blocks[0].max[0] = length;
    stream.solids[2].shape = Shape::Circle {
        center: vec![x_stream, 4.0],
        radius: 0.5,
    };
    if let Some(ob) = stream.open_boundary.as_mut() {
        ob.outflow.position = length;
        ob.ramp = Some(ramp);
    }
    stream.time.end = end;
    let mut towed = common::load("towed_cylinder_2d.toml");
    let max = vec![towed_length, 8.0];
    towed.domain.max = max.clone();
    towed.fluid_blocks[0].max = max.clone();
    towed.fluid_blocks[0].pressure = InitialPressure::Uniform(10.0);
    towed.solids[0].shape = Shape::Container {
        min: vec![0.0, 0.0],
        max,
    };
    towed.solids[1].shape = Shape::Circle {
        center: vec![x_towed, 4.0],
        radius: 0.5,
    };
    if let Some(Motion::Ramp { t_ramp, .. }) = towed.solids[1].motion.as_mut() {
        *t_ramp = ramp;
    }
    towed.time.end = end;
    towed.time.output_interval = 0.1;
    for (s, name) in [(&stream, "stream"), (&towed, "towed")] {
        s.check(std::path::Path::new(name)).expect("valid variant");
    }
    (stream, towed)
}

/// `(t, Cd)` at every output of the one body with coefficients in `scene`.
fn drag_history(scene: Scene) -> Vec<(f64, f64)> {
    use std::sync::{Arc, Mutex};
    let log: Arc<Mutex<Vec<(f64, f64)>>> = Arc::default();
    let mut sim = Simulation::<DVec2>::new(scene);
    let l2 = log.clone();
    sim.body_sink = Some(Box::new(move |_step, s: &[sph_wire::BodyState]| {
        let mut l = l2.lock().expect("log");
        l.extend(s.iter().filter_map(|b| Some((b.time, b.cd?))));
        Ok(())
    }));
    sim.run(&mut [], &mut |_| {}).expect("run finishes");
    let v = log.lock().expect("log").clone();
    v
}

/// Mean of the samples of `h` with t0 ≤ t ≤ t1.
fn mean_in(h: &[(f64, f64)], t0: f64, t1: f64) -> f64 {
    let v: Vec<f64> = h
        .iter()
        .filter(|p| p.0 >= t0 - 1e-9 && p.0 <= t1 + 1e-9)
        .map(|p| p.1)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

/// The Galilean check of issue 14: the fixed cylinder in a stream with
/// inflow/outflow and the cylinder towed through fluid at rest give the
/// same mean Cd at the same blockage (Re = 20: a steady wake, so the mean is
/// well defined; see [`galilean_pair`] for what is the same). What differs,
/// besides the frame: the stream enters through an inflow buffer that holds
/// U uniform 2.6 D (CI) or 7.6 D (long) upstream of the cylinder and leaves
/// through an outflow buffer that holds U and p_b downstream, where the
/// towed cylinder has a closed box whose upstream end it approaches; during
/// the ramp the stream frame accelerates, so the stream cylinder also feels
/// the pressure gradient ρ dU/dt that accelerates the fluid (the
/// Froude–Krylov force); and the whole column of fluid between the buffers
/// is set moving by sound waves, which excites the channel's quarter-wave
/// mode (velocity inlet, pressure outlet: period 4 L/c0, 3.2 s in CI, 8 s
/// long) with a Cd amplitude of ≈ 2 after a 1-s ramp, which the run hardly
/// damps. The mean is therefore taken over the last whole period of that
/// mode.
///
/// CI (L = 8 D, towed from 6.5 D, to t = 4.7 s, window [1.5, 4.7]; 28 s for
/// both runs on the 2-core machine under load): both means finite and
/// positive, and within 15% of each other. Measured: stream 2.922, towed
/// 3.121 (−6.4%); the bound is about twice that, since in a box this short
/// both set-ups still change with the cylinder's distance to the inflow or
/// to the end wall (2.6 D and 2.3–5.8 D), and the window holds one period
/// of a mode of amplitude ≈ 70% of the mean that is not yet a clean sine.
/// It fails without the inflow (no drag in the stream) or with a
/// frame-dependent force term of the size of the drag.
///
/// Long, `OPEN_LONG=1 cargo test --release -p sph-solver --test
/// open_scenes galilean -- --nocapture`: L = 20 D with the cylinder 8 D
/// behind the inflow; the towed box 24 D long, the cylinder towed from
/// 21.5 D to 5.5 D; both ramped over T = 8 s = 4 L/c0, one period of the
/// channel's mode, so that the start-up hardly excites it (the frames are
/// equivalent for any T; this T is set from L and c0, not from any result),
/// to t = 20 s, mean over [12, 20]: within 3%. Measured (the same two scenes
/// through `solver --bodies-csv`, one thread each side by side, 7.8 min on
/// the 2-core machine shared with another build): stream 2.856, towed
/// 2.813, +1.54% ([14, 20]: +1.35%; [16, 20]: +1.78%). The towed value is
/// 2.813 against the 2.252 (W = 16 D) and 2.207 (W = 32 D) of the bodies
/// issue's domain study: the 1/8 blockage raises Cd by ≈ 25%.
///
/// The first long set-up, with the shipped 1-s ramp (L = 20 D, towed box
/// 20 D from 16.5 D, t = 12 s; 94 s + 74 s here), missed: mean over [4, 12]
/// (one mode period) stream 2.946, towed 2.845, +3.55%; over [6, 12], the
/// bodies issue's window, +6.5% (3.015 vs 2.831). Its stream Cd swings
/// between −2.6 and 12.9 in the first 8 s with a period of ≈ 8 s = 4 L/c0
/// (the towed one by ±0.4 about its mean): a 1-s ramp sets the whole column
/// of fluid between the buffers moving by sound waves, and the quarter-wave
/// mode it excites decays little in 12 s. The 8-s ramp brings the two
/// frames within 1.6%: the miss was that start-up transient, not upstream
/// blockage or domain length (the geometry is the same in both long runs
/// but for the towed box's length).
#[test]
fn galilean_towed_and_stream_cylinder_give_the_same_mean_drag() {
    let long = std::env::var_os("OPEN_LONG").is_some();
    let (length, end) = if long { (20.0, 20.0) } else { (8.0, 4.7) };
    let scenes = if long {
        galilean_pair((length, 8.0), (24.0, 21.5), 8.0, end)
    } else {
        galilean_pair((length, 3.0), (length, 6.5), 1.0, end)
    };
    // The window: the last period 4 L / c0 of the open channel's acoustic
    // quarter-wave mode (c0 = 10 m/s), which the start-up excites and which
    // the run hardly damps: over a whole period its sine averages out.
    let window = (end - 4.0 * length / 10.0, end);
    let (stream, towed) = scenes;
    let t = std::time::Instant::now();
    let hs = drag_history(stream);
    eprintln!("stream run {:.1} s", t.elapsed().as_secs_f64());
    let t = std::time::Instant::now();
    let ht = drag_history(towed);
    eprintln!("towed run {:.1} s", t.elapsed().as_secs_f64());
    for (a, b) in hs.iter().zip(&ht) {
        eprintln!("t {:5.2}  Cd stream {:8.4}  towed {:8.4}", a.0, a.1, b.1);
    }
    let (cs, ct) = (
        mean_in(&hs, window.0, window.1),
        mean_in(&ht, window.0, window.1),
    );
    let diff = cs / ct - 1.0;
    eprintln!(
        "mean Cd over t in [{}, {}]: stream {cs:.4}, towed {ct:.4}, difference {:+.2}%",
        window.0,
        window.1,
        100.0 * diff
    );
    assert!(cs.is_finite() && ct.is_finite(), "{cs} {ct}");
    assert!(cs > 0.0 && ct > 0.0, "drag along the flow: {cs} {ct}");
    if long {
        assert!(
            diff.abs() < 0.03,
            "mean Cd differs by {:+.2}%",
            100.0 * diff
        );
    } else {
        assert!(
            diff.abs() < 0.15,
            "mean Cd differs by {:+.2}%",
            100.0 * diff
        );
    }
}
