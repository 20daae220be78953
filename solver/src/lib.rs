//! The sph-lcs δ-SPH solver.
#![warn(missing_docs)]
