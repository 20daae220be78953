//! The sph-lcs scene file, in one place.
//!
//! A scene is typed TOML ([`Scene`]) naming the geometry, fluid, resolution,
//! integrator, output interval and the list of effects. [`Scene::load`] and
//! [`Scene::parse`] read and validate it; every error ([`SceneLoadError`])
//! names the file, the key and what was expected. [`body`] holds the 2D shape
//! queries a viewer draws with ([`Body`]) and the domain's periodic axes;
//! [`shipped`] embeds the scenes in `scene/scenes/`.
//!
//! This is the only crate that parses scene TOML: the solver, `launch`, replay
//! and the live view use it. It depends on `sph-core` only (for
//! [`sph_core::flows::AnalyticFlow`] and [`sph_core::Periodicity`]).
#![warn(missing_docs)]

pub mod body;
mod scene;
pub mod shipped;

pub use body::{bodies_of_scene, periodicity_of_scene, Body};
pub use scene::*;
