//! The sph-lcs δ-SPH solver.
//!
//! A [`scene::Scene`] (typed TOML) names the geometry, fluid, resolution,
//! integrator and effects; [`sim::Simulation`] assembles only the named effects
//! into its stage pipeline and runs it, handing frames to
//! [`sph_core::FrameSink`]s (progress, shared-memory publisher, tests).
//!
//! Numerics: Wendland C2 kernel, support 2h, h/Δx = 2 by default; linear
//! equation of state with c0 = 10 U (Mach 0.1); δ-SPH density diffusion with
//! renormalised gradients; laminar (Morris-type) and artificial viscosity; fixed
//! ghost particles for walls and bodies; Lind shifting; Marrone free-surface
//! detection; RK4 or symplectic kick–drift–kick integration with an adaptive Δt.
#![warn(missing_docs)]

pub mod bench;
pub mod bodies;
pub mod cli;
pub mod coupled;
pub mod coupled3;
pub mod decompose;
pub mod driver;
pub mod dual;
pub mod fields;
pub mod free;
pub mod free3;
pub mod geometry;
pub mod probes;
mod rapier_world;
pub mod scaling;
pub mod scene;
pub mod setup;
pub mod shedding;
pub mod sim;
pub mod stages;
pub mod stepper;
pub mod timers;
pub mod validation;

pub use scene::{Scene, SceneLoadError};
pub use sim::{Progress, RunError, RunSummary, Simulation, VolumeClosure, VOLUME_DRIFT_WARN};
