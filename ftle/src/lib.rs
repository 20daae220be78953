//! FTLE on SPH particles (Sun, Colagrossi, Marrone & Zhang 2016, §II–III).
//!
//! Given particle volumes `ΔV` and the positions of the same particles at up to
//! three instants — reference `X` (t0), present `x` (t), future `x_f` (t_f) — the
//! [`FtleEvaluator`] computes per particle
//!
//! - the backward (attracting) FTLE⁽⁻⁾, eqs. (13) and (18):
//!   `F = Σ_j (X_j − X_i) ⊗ (L(x_i) ∇_i W_ij) ΔV_j`,
//! - the forward (repelling) FTLE⁽⁺⁾, eqs. (12) and (17), with `x_f` for `X`,
//!
//! with the renormalisation `L(x_i) = M⁻ᵀ`, `M = Σ_j (x_j − x_i) ⊗ ∇_i W_ij ΔV_j`
//! (the transpose makes a linear map `X = A x` come out as exactly `F = A`), the
//! Wendland C2 kernel of [`sph_core`] and its cell-linked grid; `λ = ln σ_max(F)/|T|`
//! evaluated in log space. Both directions share one neighbour pass. Eq. (16) (kernel
//! at `X`) is available through [`KernelConfiguration::Reference`].
//!
//! Per-particle problems (free surface, splash particles, coincident particles,
//! zero windows, NaN input) are reported through [`Validity`]; the output is always
//! finite. See `README.md` for the method, the flags and the saturation of particle
//! FTLE at long windows.
//!
//! ```
//! use ftle::{Configuration, FtleEvaluator, FtleInput, FtleParams};
//! use glam::DVec2;
//! let dx = 0.1;
//! let x: Vec<DVec2> = (0..400).map(|k| DVec2::new((k % 20) as f64, (k / 20) as f64) * dx).collect();
//! // Reference configuration of a pure strain u = (x, −y) over T = 1.
//! let e = 1f64.exp();
//! let x0: Vec<DVec2> = x.iter().map(|p| DVec2::new(p.x / e, p.y * e)).collect();
//! let vol = vec![dx * dx; x.len()];
//! let mut ev = FtleEvaluator::<DVec2>::new(FtleParams::new(2.0 * dx)).unwrap();
//! let out = ev.evaluate_new(&FtleInput {
//!     volume: &vol,
//!     present: Configuration::new(&x, 1.0),
//!     reference: Some(Configuration::new(&x0, 0.0)),
//!     future: None,
//! }).unwrap();
//! assert!((out.backward.lambda[210] - 1.0).abs() < 1e-12);
//! ```
#![warn(missing_docs)]

pub mod compose;
mod evaluator;
pub mod linalg;
mod params;
pub mod ridges;
pub mod structures;

pub use compose::{
    forward_factor, forward_factors, ComposedGradients, IntervalFit, IntervalGradient,
    IntervalGradients, Origin, Product,
};
pub use evaluator::FtleEvaluator;
pub use linalg::{sym_eigenvalues_2x2, sym_eigenvalues_3x3, FtleVector};
pub use params::{
    Configuration, EvaluatorCreateError, FtleEvaluateError, FtleField, FtleInput, FtleOutput,
    FtleParams, KernelConfiguration, Validity,
};
