//! The sph-lcs scene file, in one place.
//!
//! A scene is typed TOML ([`Scene`]) naming the geometry, fluid, resolution,
//! integrator, output interval and the list of effects. [`Scene::load`] and
//! [`Scene::parse`] read (with bounds: [`read_scene_text`]) and validate it;
//! every error ([`SceneLoadError`]) names the file, the key and what was
//! expected. [`Scene::preflight`] is what a run calls before it builds
//! anything: it estimates the particle count and memory ([`SizeEstimate`])
//! and refuses what cannot run here. [`geometry`] holds the shape queries the
//! solver's ghost generation uses; [`body`] the 2D shapes a viewer draws
//! ([`Body`]) and the domain's periodic axes; [`shipped`] embeds the scenes
//! in `scene/scenes/`.
//!
//! This is the only crate that parses scene TOML: the solver, `launch`, replay
//! and the live view use it. It depends on `sph-core` (for
//! [`sph_core::flows::AnalyticFlow`], [`sph_core::Periodicity`], the vector
//! types and the kernel support), never on the solver, wire or recorder.
#![warn(missing_docs)]

pub mod body;
pub mod edit;
pub mod estimate;
pub mod ftle;
pub mod geometry;
pub mod hull;
pub mod mesh;
pub mod motion;
pub mod open_boundary;
pub mod preflight;
pub mod probes;
pub mod read;
mod scene;
pub mod shipped;
pub mod splitting;
pub mod validate;

pub use body::{
    bodies_of_scene, bodies_of_scene_at, body_shapes_of_scene, periodicity_of_scene, Body, Cut,
    DrawnPose,
};
pub use estimate::{BlockSurvey, SizeEstimate};
pub use ftle::FtleWindows;
pub use geometry::SolidGeom;
pub use motion::{InitialSpin, Kinematics, Motion, Spin};
pub use open_boundary::{InflowProfile, OpenBoundary};
pub use preflight::{MachineMemory, Preflight, SceneWarning};
pub use probes::{Probe, ProbeField, ProbeInterpolation, ProbeKind};
pub use read::read_scene_text;
pub use scene::*;
pub use splitting::Splitting;
