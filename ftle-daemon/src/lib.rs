//! FTLE on SPH particles.
