//! Inputs that must be refused (or warned about) before anything starts
//! (issue 12). Each case was accepted silently by `Scene::parse` at the start
//! commit (ba3b8e7), which had no preflight: the solver then built and ran it.

use sph_scene::{shipped, MachineMemory, Scene, SceneLoadError};
use std::path::Path;

/// A machine with 16 GB available of 32 GB, so that refusals do not depend on
/// the machine the test runs on.
const MEM: Option<MachineMemory> = Some(MachineMemory {
    available: 16_000_000_000,
    total: 32_000_000_000,
});

fn base() -> String {
    shipped::HYDROSTATIC_2D.to_string()
}

fn with(from: &str, to: &str) -> String {
    let b = base();
    assert!(b.contains(from), "base scene has no `{from}`");
    b.replacen(from, to, 1)
}

/// Parse and preflight; the error's message, which must name its key.
fn refused(text: &str, allow_large: bool) -> (String, String) {
    let r = Scene::parse(text, Path::new("s.toml"))
        .and_then(|s| s.preflight_with(Path::new("s.toml"), allow_large, MEM));
    match r {
        Ok(p) => panic!("accepted ({:?}):\n{text}", p.estimate),
        Err(e) => {
            let key = e.key().expect("names a key").to_string();
            let m = e.to_string();
            assert!(m.starts_with("s.toml: `"), "{m}");
            assert!(m.contains(&format!("`{key}`")), "{m}");
            (key, m)
        }
    }
}

fn warnings(text: &str) -> Vec<String> {
    Scene::parse(text, Path::new("s.toml"))
        .and_then(|s| s.preflight_with(Path::new("s.toml"), false, MEM))
        .unwrap_or_else(|e| panic!("{e}"))
        .warnings
        .iter()
        .map(|w| w.to_string())
        .collect()
}

const BLOCK: &str = "[[fluid-block]]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]";

#[test]
fn block_outside_the_domain_is_an_error() {
    let (k, m) = refused(
        &with(BLOCK, "[[fluid-block]]\nmin = [2.0, 0.0]\nmax = [3.0, 1.0]"),
        false,
    );
    assert_eq!(k, "fluid-block[0]");
    assert!(
        m.contains("outside the domain") && m.contains("no fluid particles"),
        "{m}"
    );
}

#[test]
fn block_with_min_above_max_is_an_error() {
    let (k, m) = refused(
        &with(BLOCK, "[[fluid-block]]\nmin = [0.0, 1.0]\nmax = [1.0, 0.0]"),
        false,
    );
    assert_eq!(k, "fluid-block[0].max");
    assert!(
        m.contains("axis 1") && m.contains("no fluid particles"),
        "{m}"
    );
}

#[test]
fn block_inside_a_solid_is_an_error() {
    let text = base()
        + "\n[[solid]]\nshape = { type = \"rectangle\", min = [-0.5, -0.5], max = [1.5, 1.1] }\n";
    let (k, m) = refused(&text, false);
    assert_eq!(k, "fluid-block[0]");
    assert!(m.contains("inside solid[1] (rectangle)"), "{m}");
}

#[test]
fn block_narrower_than_dx_is_an_error() {
    let (k, m) = refused(
        &with(
            BLOCK,
            "[[fluid-block]]\nmin = [0.0, 0.0]\nmax = [0.01, 1.0]",
        ),
        false,
    );
    assert_eq!(k, "fluid-block[0]");
    assert!(m.contains("less than resolution.dx = 0.02"), "{m}");
}

#[test]
fn kinematic_scene_without_tracers_is_an_error() {
    let text = shipped::DOUBLE_GYRE_2D.replace("[[fluid-block]]", "[[no-block]]");
    let cut = text.find("[[no-block]]").expect("block");
    let text = &text[..cut];
    let (k, _) = refused(text, false);
    assert_eq!(k, "fluid-block");
}

#[test]
fn block_partly_outside_the_domain_is_a_warning_with_the_fraction() {
    let w = warnings(&with(
        BLOCK,
        "[[fluid-block]]\nmin = [0.0, 0.0]\nmax = [2.0, 1.0]",
    ));
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].starts_with("`fluid-block[0]`: 50 % of the block lies outside"),
        "{w:?}"
    );
}

#[test]
fn output_interval_longer_than_the_run_is_an_error() {
    let (k, m) = refused(
        &with("output_interval = 0.1", "output_interval = 3.0"),
        false,
    );
    assert_eq!(k, "time.output_interval");
    assert!(m.contains("only the t = 0 frame"), "{m}");
}

#[test]
fn absurdly_small_output_interval_is_an_error() {
    let (k, m) = refused(
        &with("output_interval = 0.1", "output_interval = 1e-12"),
        false,
    );
    assert_eq!(k, "time.output_interval");
    assert!(m.contains("time steps"), "{m}");
}

#[test]
fn output_interval_below_the_stable_step_is_a_warning() {
    // Δt ≤ cfl h / c0 = 0.04 / 44.3 ≈ 9.0e-4 s; a frame every 1e-4 s cuts
    // every step to 1e-4 s: legal (a user may want every step), 9× slower.
    let w = warnings(&with("output_interval = 0.1", "output_interval = 1e-4"));
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].starts_with("`time.output_interval`: 0.0001 s is shorter"),
        "{w:?}"
    );
}

#[test]
fn huge_end_time_is_an_error() {
    let (k, m) = refused(&with("end = 2.0", "end = 1e300"), false);
    assert_eq!(k, "time.end");
    assert!(m.contains("1.1e303 time steps"), "{m}");
}

#[test]
fn non_finite_shape_numbers_are_errors() {
    let text = base() + "\n[[solid]]\nshape = { type = \"ellipse\", center = [0.5, nan], semi_axes = [0.1, 0.1] }\n";
    let (k, _) = refused(&text, false);
    assert_eq!(k, "solid[1].shape.center");
    let text = base() + "\n[[solid]]\nshape = { type = \"polygon\", vertices = [[0.1, 0.1], [0.2, inf], [0.3, 0.1]] }\n";
    let (k, _) = refused(&text, false);
    assert_eq!(k, "solid[1].shape.vertices");
}

#[test]
fn a_micrometre_lattice_is_refused_before_anything_is_allocated() {
    // dx = 1e-6 in a 1 m box: the solver aborted on a 32 TB allocation.
    let text = with("dx = 0.02", "dx = 1e-6");
    let (k, m) = refused(&text, false);
    assert_eq!(k, "resolution.dx");
    assert!(m.contains("1.00e12 fluid"), "{m}");
    assert!(m.contains("16.0 GB available of 32.0 GB total"), "{m}");
    // Not even with the override: the neighbour list would overflow u32.
    let (k, m) = refused(&text, true);
    assert_eq!(k, "resolution.dx");
    assert!(
        m.contains("32-bit") && m.contains("even with --allow-large"),
        "{m}"
    );
}

#[test]
fn a_scene_over_the_available_memory_is_refused_unless_allowed() {
    // dx = 1e-4 in a 1 m box: 10⁸ particles; the solver ground for 40 s and
    // then asked for 19 GB.
    // (h/Δx = 1.3: at the base scene's 2.0 the neighbour list overflows.)
    let text = with("dx = 0.02", "dx = 1e-4").replace("h_over_dx = 2.0", "h_over_dx = 1.3");
    let (k, m) = refused(&text, false);
    assert_eq!(k, "resolution.dx");
    assert!(
        m.contains("1.00e8 fluid") && m.contains("--allow-large"),
        "{m}"
    );
    let s = Scene::parse(&text, Path::new("s.toml")).expect("valid");
    let p = s
        .preflight_with(Path::new("s.toml"), true, MEM)
        .expect("allowed");
    assert!(p.estimate.bytes > MEM.unwrap().available as f64);
}

#[test]
fn frames_over_the_output_bound_are_refused_unless_allowed() {
    // 320,000 fluid particles (36 MB a frame) every 1 ms for 1000 s: 36 TB.
    let text = shipped::DEFAULT
        .replace("dx = 0.025", "dx = 0.0025")
        .replace("end = 1.0", "end = 1000.0")
        .replace("output_interval = 0.02", "output_interval = 0.001");
    let (k, m) = refused(&text, false);
    assert_eq!(k, "time.output_interval");
    assert!(m.contains("1000001 frames of 35.8 MB"), "{m}");
    let s = Scene::parse(&text, Path::new("s.toml")).expect("valid");
    assert!(s.preflight_with(Path::new("s.toml"), true, MEM).is_ok());
}

#[test]
fn reading_dev_zero_is_refused() {
    let e = Scene::load(Path::new("/dev/zero")).expect_err("a device");
    assert!(matches!(e, SceneLoadError::NotAFile { .. }), "{e}");
}

#[test]
fn every_shipped_scene_passes_the_preflight_without_warnings() {
    for (name, text) in shipped::ALL {
        let s = Scene::parse(text, Path::new(name)).unwrap_or_else(|e| panic!("{e}"));
        let p = s
            .preflight_with(Path::new(name), false, MEM)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(p.warnings.is_empty(), "{name}: {:?}", p.warnings);
        assert!(p.estimate.exact, "{name}");
    }
}

#[test]
fn meminfo_is_parsed() {
    let m = MachineMemory::parse(
        "MemTotal:       131072 kB\nMemFree: 1 kB\nMemAvailable:    65536 kB\n",
    )
    .expect("parses");
    assert_eq!(m.total, 131072 * 1024);
    assert_eq!(m.available, 65536 * 1024);
    assert_eq!(MachineMemory::parse("nothing"), None);
}

/// An open channel whose fluid starts downstream of the inflow buffer (the
/// shipped uniform stream with its block moved 0.5 m downstream) is refused
/// before it runs, naming `open-boundary.inflow`: the emitter founds its
/// lanes on the buffer's particles, so an empty buffer would feed nothing.
/// The shipped scene itself loads.
#[test]
fn an_inflow_buffer_without_fluid_is_an_error() {
    let text = shipped::OPEN_UNIFORM_STREAM_2D.to_string();
    assert!(Scene::parse(&text, Path::new("s.toml")).is_ok());
    let from = "[[fluid-block]]\nmin = [0.0, 0.0]";
    assert!(text.contains(from));
    let (k, m) = refused(
        &text.replacen(from, "[[fluid-block]]\nmin = [0.5, 0.0]", 1),
        false,
    );
    assert_eq!(k, "open-boundary.inflow");
    assert!(m.contains("filled with fluid"), "{m}");
}

/// `integrator = "dual"` runs only density, pressure, ghosts, momentum and
/// gravity in its acoustic sub-steps: a scene with wall friction (a force
/// those sub-steps would skip) is refused naming the key; the plain scene is
/// accepted.
#[test]
fn dual_time_stepping_with_an_unsupported_effect_is_an_error() {
    let dual = with("integrator = \"rk4\"", "integrator = \"dual\"");
    Scene::parse(&dual, Path::new("s.toml")).expect("dual hydrostatic column");
    let text = format!("{dual}\n[effects.wall-friction]\nnu = 1e-6\n");
    let (key, m) = refused(&text, false);
    assert_eq!(key, "time.integrator", "{m}");
    assert!(m.contains("wall-friction"), "{m}");
    // The dual scheme shifts in its sub-steps without the Taylor correction.
    let text = format!("{dual}\n[effects.shifting]\ntaylor_correction = true\n");
    let (key, m) = refused(&text, false);
    assert_eq!(key, "time.integrator", "{m}");
    assert!(m.contains("taylor_correction"), "{m}");
    let text = format!("{dual}\n[effects.shifting]\ntaylor_correction = false\n");
    Scene::parse(&text, Path::new("s.toml")).expect("dual with plain shifting");
    // ... and without the wall-layer treatment.
    let text = format!("{dual}\n[effects.shifting]\nnear_walls = \"tangential\"\n");
    let (key, m) = refused(&text, false);
    assert_eq!(key, "time.integrator", "{m}");
    assert!(m.contains("near_walls"), "{m}");
    let text = format!("{dual}\n[effects.shifting]\nnear_walls = \"full\"\n");
    Scene::parse(&text, Path::new("s.toml")).expect("dual with full shifting at walls");
}

/// Dual time stepping places a prescribed-motion body's ghosts at every
/// half sub-step, so the shipped towed cylinder runs with it; a free body
/// (whose fluid load and contact the acoustic sub-steps would skip) is
/// refused naming the free body.
#[test]
fn dual_time_stepping_takes_prescribed_bodies_and_refuses_free_ones() {
    let towed = shipped::TOWED_CYLINDER_2D.replace("integrator = \"rk4\"", "integrator = \"dual\"");
    assert!(towed.contains("integrator = \"dual\""));
    Scene::parse(&towed, Path::new("s.toml")).expect("dual towed cylinder");
    let dual = shipped::SINKING_BOX_2D.replace("integrator = \"rk4\"", "integrator = \"dual\"");
    assert!(dual.contains("integrator = \"dual\""));
    let (key, m) = refused(&dual, false);
    assert_eq!(key, "time.integrator", "{m}");
    assert!(m.contains("free body"), "{m}");
}

#[test]
fn an_unknown_near_walls_mode_names_the_key() {
    let text = with(
        "integrator = \"rk4\"",
        "integrator = \"rk4\"\n[effects.shifting]\nnear_walls = \"normal\"",
    );
    let err = Scene::parse(&text, Path::new("s.toml")).expect_err("unknown mode");
    let m = err.to_string();
    assert!(m.contains("near_walls") && m.contains("normal"), "{m}");
}

/// `[time] pair_geometry` chooses where dual time stepping's sub-steps take
/// the kernel gradients: with another integrator it would do nothing, so it
/// is refused naming the key; with dual both values parse, and an unknown
/// one names the key and the value.
#[test]
fn pair_geometry_is_refused_without_dual_time_stepping() {
    let text = with(
        "integrator = \"rk4\"",
        "integrator = \"rk4\"\npair_geometry = \"moving\"",
    );
    let (key, m) = refused(&text, false);
    assert_eq!(key, "time.pair_geometry", "{m}");
    assert!(m.contains("\"rk4\"") && m.contains("dual"), "{m}");
    for g in ["moving", "frozen"] {
        let text = with(
            "integrator = \"rk4\"",
            &format!("integrator = \"dual\"\npair_geometry = \"{g}\""),
        );
        let s = Scene::parse(&text, Path::new("s.toml")).expect("dual with a pair geometry");
        assert_eq!(format!("{:?}", s.time.pair_geometry).to_lowercase(), g);
    }
    let text = with(
        "integrator = \"rk4\"",
        "integrator = \"dual\"\npair_geometry = \"midpoint\"",
    );
    let m = Scene::parse(&text, Path::new("s.toml"))
        .expect_err("unknown geometry")
        .to_string();
    assert!(m.contains("pair_geometry") && m.contains("midpoint"), "{m}");
}
