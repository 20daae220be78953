//! Every shipped scene parses; broken scenes give one clear message naming the
//! file, the key and what was expected.
use sph_solver::{Scene, SceneLoadError};
use std::path::Path;

#[test]
fn every_shipped_scene_parses() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).expect("scenes dir") {
        let p = e.expect("entry").path();
        if p.extension().is_some_and(|x| x == "toml") {
            Scene::load(&p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 6, "only {n} scenes");
}

fn broken(body: &str) -> String {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/hydrostatic_2d.toml"),
    )
    .expect("base scene");
    let text = body.replace("{base}", &base);
    match Scene::parse(&text, Path::new("broken.toml")) {
        Ok(_) => panic!("scene should be rejected:\n{text}"),
        Err(e) => {
            assert!(matches!(
                e,
                SceneLoadError::Parse { .. } | SceneLoadError::Invalid { .. }
            ));
            e.to_string()
        }
    }
}

#[test]
fn missing_key_is_named() {
    let m = broken("name = \"x\"\ndim = 2\n[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[time]\nend = 1.0\noutput_interval = 0.1\n");
    assert!(m.starts_with("broken.toml"), "{m}");
    assert!(m.contains("resolution"), "{m}");
}

#[test]
fn wrong_type_is_named() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/hydrostatic_2d.toml"),
    )
    .expect("base")
    .replace("dx = 0.02", "dx = \"fine\"");
    let e = Scene::parse(&text, Path::new("broken.toml")).expect_err("wrong type");
    let m = e.to_string();
    assert!(
        m.contains("dx") && m.contains("expected f64") && m.contains("line 11"),
        "{m}"
    );
}

#[test]
fn unknown_effect_is_named() {
    let m = broken("{base}\n[effects.surface-tension]\nsigma = 0.07\n");
    assert!(
        m.contains("surface-tension") && m.contains("expected one of"),
        "{m}"
    );
}

#[test]
fn negative_resolution_is_rejected() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/hydrostatic_2d.toml"),
    )
    .expect("base")
    .replace("dx = 0.02", "dx = -0.02");
    let m = Scene::parse(&text, Path::new("broken.toml"))
        .expect_err("negative dx")
        .to_string();
    assert!(m.contains("resolution.dx") && m.contains("positive"), "{m}");
}

#[test]
fn wrong_vector_length_is_rejected() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/hydrostatic_2d.toml"),
    )
    .expect("base")
    .replace("g = [0.0, -9.81]", "g = [0.0, -9.81, 0.0]");
    let m = Scene::parse(&text, Path::new("broken.toml"))
        .expect_err("3-vector in 2D")
        .to_string();
    assert!(
        m.contains("effects.gravity.g") && m.contains("expected 2 numbers"),
        "{m}"
    );
}

#[test]
fn wall_friction_needs_a_positive_viscosity_and_a_wall() {
    let m = broken("{base}\n[effects.wall-friction]\nnu = 0.0\n");
    assert!(
        m.contains("effects.wall-friction.nu") && m.contains("positive"),
        "{m}"
    );
    let m = broken(
        "name = \"x\"\ndim = 2\n[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\nperiodic = [true, true]\n\
         [resolution]\ndx = 0.05\n[time]\nend = 1.0\noutput_interval = 0.1\n[fluid]\nrho0 = 1.0\n\
         reference_velocity = 1.0\n[[fluid-block]]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n\
         [effects.wall-friction]\nnu = 1.0e-6\n",
    );
    assert!(m.contains("no [[solid]]"), "{m}");
}

/// The preflight's particle counts are the solver's own: every shipped SPH
/// scene's estimate equals the fluid and ghost counts `Simulation::new`
/// builds (counted exactly: no shipped lattice exceeds the exact bound).
#[test]
fn the_size_estimate_counts_what_the_solver_builds() {
    use glam::{DVec2, DVec3};
    for (name, text) in sph_scene::shipped::ALL {
        let scene = Scene::parse(text, Path::new(name)).expect("parses");
        let est = scene.estimate();
        assert!(est.exact, "{name}");
        let (nf, ng) = match scene.dim {
            2 => {
                let s = sph_solver::Simulation::<DVec2>::new(scene);
                (s.fields.n_fluid, s.fields.ghosts.len())
            }
            _ => {
                let s = sph_solver::Simulation::<DVec3>::new(scene);
                (s.fields.n_fluid, s.fields.ghosts.len())
            }
        };
        assert_eq!((est.fluid, est.ghosts), (nf as f64, ng as f64), "{name}");
    }
}

/// sph-scene does not link the wire; its frame-size constants must match it.
#[test]
fn the_estimate_uses_the_wire_record_sizes() {
    assert_eq!(
        sph_scene::estimate::WIRE_BYTES_PER_PARTICLE,
        std::mem::size_of::<sph_wire::ParticleRecord>() as f64
    );
    assert_eq!(
        sph_scene::estimate::WIRE_FRAME_HEADER_BYTES,
        std::mem::size_of::<sph_wire::FrameHeader>() as f64
    );
}

/// `solver` refuses a scene too large for the machine before it allocates
/// anything (at ba3b8e7, dx = 1e-6 aborted on a 32 TB allocation with a
/// backtrace), and names the key, the particle count and the memory.
#[test]
fn the_solver_refuses_a_huge_scene_before_building_it() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scene/scenes/hydrostatic_2d.toml"),
    )
    .expect("base")
    .replace("dx = 0.02", "dx = 1e-6");
    let p = std::env::temp_dir().join(format!("sph_huge_{}.toml", std::process::id()));
    std::fs::write(&p, text).expect("write");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_solver"))
        .arg(&p)
        .arg("--quiet")
        .output()
        .expect("solver runs");
    let _ = std::fs::remove_file(&p);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("`resolution.dx`") && err.contains("particles") && err.contains("memory"),
        "{err}"
    );
    assert!(
        !err.contains("panicked") && !err.contains("memory allocation"),
        "{err}"
    );
}
