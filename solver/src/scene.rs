//! Scene files: the typed scene now lives in the `sph-scene` crate; this module
//! re-exports it so that `sph_solver::scene::…` paths keep working.

pub use sph_scene::*;
