//! Shared helpers for the physics tests.
#![allow(dead_code)]

pub mod bodies;

use sph_core::{FrameSink, FrameView, SinkWriteError, Vector};
use sph_solver::{Scene, Simulation};
use std::path::{Path, PathBuf};

/// Path of a shipped scene.
pub fn scene_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scene/scenes")
        .join(name)
}

/// Load a shipped scene and apply TOML-level overrides via a closure.
pub fn load(name: &str) -> Scene {
    Scene::load(&scene_path(name)).expect("shipped scene parses")
}

/// A sink that calls a closure on every frame.
pub struct FnSink<F>(pub F);

impl<V: Vector, F: FnMut(&FrameView<'_, V>)> FrameSink<V> for FnSink<F> {
    fn write(&mut self, frame: &FrameView<'_, V>) -> Result<(), SinkWriteError> {
        (self.0)(frame);
        Ok(())
    }
}

/// Run a scene, calling `f` on each frame.
pub fn run_with<V: Vector, F: FnMut(&FrameView<'_, V>)>(scene: Scene, f: F) -> Simulation<V> {
    let mut sim = Simulation::<V>::new(scene);
    let mut sink = FnSink(f);
    let mut sinks: Vec<&mut dyn FrameSink<V>> = vec![&mut sink];
    sim.run(&mut sinks, &mut |_| {}).expect("run finishes");
    sim
}

/// Step `sim` by `dt` (a non-finite state is the run's own error, naming the
/// stage), then check that the fluid count is the start count `n0` plus
/// (2^D − 1) per split, plus injected, minus deleted.
pub fn step_counted<V: Vector>(sim: &mut Simulation<V>, dt: f64, n0: usize) {
    sim.step_by(dt).expect("the run stays finite");
    let c = sim.particle_counts();
    assert_eq!(
        c.expected_fluid(n0, V::DIM),
        sim.fields.n_fluid as u64,
        "t = {}: {c:?}",
        sim.time
    );
}

/// `f` run on a rayon pool of `threads` threads (the 1-vs-2-thread parity tests).
pub fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool")
        .install(f)
}
