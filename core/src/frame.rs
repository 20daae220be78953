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
    /// Initial particle spacing Δx (m); h/Δx is the kernel's ratio.
    pub dx: f64,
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

/// Particle lineage carried in the id itself, so that the wire, the recording
/// and every reader know a daughter's mother without a new record field: a
/// daughter made by splitting has id [`lineage::DAUGHTER`] | mother id · 8 + k
/// (k < 8 its vertex); any other id has the top bit clear. Daughters are never
/// split again, and mother ids stay below 2^60 (ids are 0.. at the start).
pub mod lineage {
    /// Top bit: the id is a daughter's.
    pub const DAUGHTER: u64 = 1 << 63;
    /// Largest mother id a daughter id can encode.
    pub const MAX_MOTHER: u64 = (1 << 60) - 1;

    /// The id of daughter `k` (< 8) of the particle with id `mother`
    /// (≤ [`MAX_MOTHER`], not itself a daughter); `None` otherwise.
    pub fn daughter_id(mother: u64, k: u64) -> Option<u64> {
        (mother <= MAX_MOTHER && k < 8).then_some(DAUGHTER | (mother << 3) | k)
    }

    /// The mother's id of a daughter id; `None` for any other id.
    pub fn mother_of(id: u64) -> Option<u64> {
        (id & DAUGHTER != 0).then_some((id & !DAUGHTER) >> 3)
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn daughter_ids_round_trip_and_are_distinct() {
            let mut seen = std::collections::HashSet::new();
            for m in [0, 1, 7, 12345, MAX_MOTHER] {
                assert_eq!(mother_of(m), None);
                for k in 0..8 {
                    let d = daughter_id(m, k).expect("encodable");
                    assert_eq!(mother_of(d), Some(m));
                    assert!(seen.insert(d));
                }
            }
            assert_eq!(daughter_id(MAX_MOTHER + 1, 0), None);
            assert_eq!(daughter_id(3, 8), None);
        }
    }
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
