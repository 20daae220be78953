//! SPH primitives shared by the sph-lcs solver and FTLE operator.
//!
//! - [`math`]: dimension-generic vector/matrix traits over glam (`DVec2`/`DVec3`).
//! - [`kernel`]: the Wendland C2 kernel (support `2h`).
//! - [`grid`]: the O(N) cell-linked neighbour search, with periodic axes.
//! - [`interp`]: kernel interpolation at points (probes): first-order MLS with
//!   a Shepard fallback.
//! - [`frame`]: the output hook ([`frame::FrameView`], [`frame::FrameSink`]).
//! - [`flows`]: analytic velocity fields for kinematic scenes and FTLE oracles.
#![warn(missing_docs)]

pub mod flows;
pub mod frame;
pub mod grid;
pub mod interp;
pub mod kernel;
pub mod math;

pub use frame::{FrameSink, FrameView, SinkWriteError};
pub use grid::{NeighborGrid, Periodicity, VerletList};
pub use kernel::WendlandC2;
pub use math::{Matrix, Vector};
