//! End-to-end test support for sph-lcs: a synthetic publisher with an exact
//! analytic motion (so FTLE has a known value), and helpers that find and start
//! the real binaries.
#![warn(missing_docs)]

pub mod offline;
pub mod procs;
pub mod recording;
pub mod synthetic;
