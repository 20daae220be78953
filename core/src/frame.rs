//! The solver's output hook: every output interval the run loop hands a
//! [`FrameView`] of the fluid particles to each registered [`FrameSink`]
//! (progress printer, shared-memory publisher, test collector, …).

use crate::math::Vector;

/// A borrowed view of the fluid particles at one output instant. All slices have
/// the same length (the fluid particle count) and the same particle order.
#[derive(Debug)]
pub struct FrameView<'a, V: Vector> {
    /// Output frame index (0 for the initial state).
    pub index: u64,
    /// Solver step count at this frame.
    pub step: u64,
    /// Simulation time (s).
    pub time: f64,
    /// Last time step (s).
    pub dt: f64,
    /// Smoothing length h of the run (m); the kernel support is 2h.
    pub h: f64,
    /// Stable particle ids.
    pub id: &'a [u64],
    /// Positions x (m).
    pub pos: &'a [V],
    /// Velocities (m/s).
    pub vel: &'a [V],
    /// Densities (kg/m^D).
    pub rho: &'a [f64],
    /// Pressures (Pa).
    pub pressure: &'a [f64],
    /// Particle volumes ΔV = m/ρ (m^D).
    pub volume: &'a [f64],
    /// FTLE reference positions X (m): initial positions, inherited through
    /// splitting, reset by eq. (19) on inflow recycling.
    pub ref_pos: &'a [V],
    /// Per-particle flag bits ([`flags`]).
    pub flags: &'a [u32],
}

/// Per-particle flag bits carried in [`FrameView::flags`].
pub mod flags {
    /// The particle is on the free surface (when free-surface detection runs).
    pub const FREE_SURFACE: u32 = 1;
    /// The particle's reference position was reset this window (recycled / inflow).
    pub const REF_RESET: u32 = 1 << 1;
    /// The particle was created by splitting.
    pub const SPLIT: u32 = 1 << 2;
}

/// Error from a frame sink; the run stops and reports it.
#[derive(Debug, thiserror::Error)]
#[error("{sink}: {message}")]
pub struct SinkWriteError {
    /// Which sink failed.
    pub sink: String,
    /// What went wrong.
    pub message: String,
}

/// A consumer of output frames.
pub trait FrameSink<V: Vector> {
    /// Receive one frame. Called from the run loop thread.
    fn write(&mut self, frame: &FrameView<'_, V>) -> Result<(), SinkWriteError>;
    /// The run ended (normally or not); flush and release resources.
    fn finish(&mut self) -> Result<(), SinkWriteError> {
        Ok(())
    }
}
