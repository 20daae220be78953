//! Print the preflight estimate of scene files (particles, memory, frames,
//! steps) and what the preflight says, without running anything:
//! `cargo run --release -p sph-scene --example estimate -- SCENE.toml…`
use sph_scene::preflight::fmt_bytes;
use sph_scene::Scene;
use std::path::Path;

fn main() {
    for a in std::env::args().skip(1) {
        let path = Path::new(&a);
        let scene = match Scene::load(path) {
            Ok(s) => s,
            Err(e) => {
                println!("{e}");
                continue;
            }
        };
        let e = scene.estimate();
        println!(
            "{a}: {:.0} fluid + {:.0} ghosts (exact: {}), {:.1} neighbours, {} peak memory, {:.0} frames of {}, ≥ {:.0} steps",
            e.fluid,
            e.ghosts,
            e.exact,
            e.neighbours,
            fmt_bytes(e.bytes),
            e.frames,
            fmt_bytes(e.frame_bytes),
            e.min_steps
        );
        match scene.preflight(path, false) {
            Ok(p) => p.warnings.iter().for_each(|w| println!("  warning: {w}")),
            Err(e) => println!("  refused: {e}"),
        }
    }
}
