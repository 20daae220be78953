//! The `ftle-daemon` process (Sun, Colagrossi, Marrone & Zhang 2016, §III):
//! it subscribes to the solver's particle frames over iceoryx2, keeps the
//! frames an FTLE window needs ([`daemon_store::FrameRing`]), evaluates FTLE⁽⁻⁾
//! for every frame as it arrives and FTLE⁽⁺⁾ once the frame t + T is in, with
//! the operator of the [`ftle`] crate, and publishes the fields. The
//! bookkeeping ([`daemon::FtleBookkeeper`]) is a library type, so `replay`
//! recomputes FTLE offline with the same code.
#![warn(missing_docs)]

pub mod composed;
pub mod daemon;
pub mod daemon_store;
