//! Finding and starting the binaries.
