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
