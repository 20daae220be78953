//! Parameters, inputs, outputs and errors of the FTLE operator.

use sph_core::Periodicity;

/// Where the kernel gradients and the renormalisation matrix are evaluated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum KernelConfiguration {
    /// At the present positions `x` (paper eqs. 17–18; the default). Both
    /// directions share `L(x_i)` and `∇W(x)`.
    #[default]
    Present,
    /// At the reference positions `X` (paper eq. 16): `F_{t0}^t(X_i)` is formed
    /// with `L(X_i)`, `∇W(X)` and inverted (and, for the forward direction,
    /// composed with `F_{t0}^{tf}`). Kept for comparison; it needs a reference
    /// configuration and loses accuracy as `cond(F)` approaches `1/ε`.
    Reference,
}

/// Parameters of an [`crate::FtleEvaluator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FtleParams {
    /// Smoothing length `h` (length). The Wendland C2 support is `2h`; the paper
    /// uses `h = 2Δx` (≈ 50 neighbours in 2D).
    pub h: f64,
    /// Periodic axes of the domain. Offsets `x_j − x_i` in every configuration use
    /// the minimum image on periodic axes.
    pub periodicity: Periodicity,
    /// Where the kernel is evaluated.
    pub kernel_configuration: KernelConfiguration,
    /// Largest accepted Frobenius condition number `‖M‖_F ‖M⁻¹‖_F` of the
    /// renormalisation moment `M = Σ_j (x_j − x_i) ⊗ ∇_i W_ij ΔV_j`. `M ≈ I` in
    /// the bulk (condition `D`), `≈ I/2` at a flat free surface (still `D`);
    /// above the threshold the particle is [`Validity::IllConditioned`] and the
    /// fallback estimate is used. Default [`FtleParams::DEFAULT_MAX_CONDITION`].
    pub max_condition: f64,
    /// Windows `|T|` shorter than this (time) are [`Validity::ZeroWindow`] with
    /// `λ = 0`. Default [`FtleParams::DEFAULT_MIN_WINDOW`]; at least `1e-300`.
    pub min_window: f64,
}

impl FtleParams {
    /// Default [`FtleParams::max_condition`]: 1e3. With `M` normalised to the
    /// identity in the bulk, this accepts a neighbourhood whose worst-resolved
    /// direction carries ~1/1000 of the best-resolved one's moment, i.e. offsets
    /// across it of ~3% of the support.
    pub const DEFAULT_MAX_CONDITION: f64 = 1e3;
    /// Default [`FtleParams::min_window`]: 1e-12 (time units).
    pub const DEFAULT_MIN_WINDOW: f64 = 1e-12;

    /// Parameters for smoothing length `h`, no periodic axis, kernel at the
    /// present configuration and default thresholds.
    pub fn new(h: f64) -> Self {
        FtleParams {
            h,
            periodicity: Periodicity::NONE,
            kernel_configuration: KernelConfiguration::Present,
            max_condition: Self::DEFAULT_MAX_CONDITION,
            min_window: Self::DEFAULT_MIN_WINDOW,
        }
    }

    /// Same parameters with periodic axes.
    pub fn with_periodicity(mut self, periodicity: Periodicity) -> Self {
        self.periodicity = periodicity;
        self
    }

    /// Same parameters with the kernel evaluated at `config`.
    pub fn with_kernel_configuration(mut self, config: KernelConfiguration) -> Self {
        self.kernel_configuration = config;
        self
    }

    /// Check the parameters.
    pub fn validate(&self) -> Result<(), EvaluatorCreateError> {
        if !(self.h.is_finite() && self.h > 0.0) {
            return Err(EvaluatorCreateError::SmoothingLength(self.h));
        }
        if self.max_condition.is_nan() || self.max_condition < 1.0 {
            return Err(EvaluatorCreateError::MaxCondition(self.max_condition));
        }
        if !(self.min_window.is_finite() && self.min_window >= 1e-300) {
            return Err(EvaluatorCreateError::MinWindow(self.min_window));
        }
        for (k, ax) in self.periodicity.axes.iter().enumerate() {
            if let Some((lo, hi)) = ax {
                if !(lo.is_finite() && hi.is_finite() && hi - lo >= 4.0 * self.h) {
                    return Err(EvaluatorCreateError::Period {
                        axis: k,
                        lo: *lo,
                        hi: *hi,
                    });
                }
            }
        }
        Ok(())
    }
}

/// Particle positions at one instant.
#[derive(Clone, Copy, Debug)]
pub struct Configuration<'a, V> {
    /// Positions (length), index-aligned with every other configuration.
    pub pos: &'a [V],
    /// The instant (time).
    pub time: f64,
}

impl<'a, V> Configuration<'a, V> {
    /// Positions `pos` at time `time`.
    pub fn new(pos: &'a [V], time: f64) -> Self {
        Configuration { pos, time }
    }
}

/// One FTLE evaluation: particle volumes and up to three configurations of the
/// same particles (same particle at the same index).
///
/// The backward (attracting) FTLE⁽⁻⁾ is computed when `reference` is given, the
/// forward (repelling) FTLE⁽⁺⁾ when `future` is given; both in one neighbour pass.
#[derive(Clone, Copy, Debug)]
pub struct FtleInput<'a, V> {
    /// Particle volumes `ΔV_j` (length^D), finite and positive.
    pub volume: &'a [f64],
    /// The present configuration `x` at time `t`.
    pub present: Configuration<'a, V>,
    /// The reference configuration `X` at time `t0` (for FTLE⁽⁻⁾).
    pub reference: Option<Configuration<'a, V>>,
    /// The future configuration `x_f` at time `t_f` (for FTLE⁽⁺⁾).
    pub future: Option<Configuration<'a, V>>,
}

/// Per-particle outcome of an FTLE evaluation. `#[repr(u8)]` for wire formats.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Validity {
    /// Renormalised gradient (eqs. 12–13 with 17–18) with a well-conditioned `M`.
    #[default]
    Valid = 0,
    /// `cond_F(M)` above [`FtleParams::max_condition`] (e.g. a splash particle
    /// with one or two neighbours, or neighbours nearly on a line). The fallback
    /// `F ≈ B / ‖M‖₂` is used: the un-renormalised gradient normalised so that
    /// the best-resolved direction is exact; it never exceeds the true stretch of
    /// a linear map. λ is finite but approximate.
    IllConditioned = 1,
    /// No other particle within the support `2h`: λ = 0.
    Isolated = 2,
    /// Neighbours exist but all coincide with the particle (`r = 0`), so there
    /// is no offset to differentiate along (with the kernel at `X`: they all
    /// coincide with it in the present configuration): λ = 0.
    NoPartner = 3,
    /// The time window `|T|` is below [`FtleParams::min_window`]: λ = 0.
    ZeroWindow = 4,
    /// A position of the particle, or of a neighbour in a configuration it
    /// needs, is NaN/∞: λ = 0.
    NonFinite = 5,
}

impl Validity {
    /// All variants, in code order.
    pub const ALL: [Validity; 6] = [
        Validity::Valid,
        Validity::IllConditioned,
        Validity::Isolated,
        Validity::NoPartner,
        Validity::ZeroWindow,
        Validity::NonFinite,
    ];

    /// The `u8` code.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The variant of a `u8` code.
    pub fn from_code(code: u8) -> Option<Validity> {
        Self::ALL.get(code as usize).copied()
    }

    /// True when λ is the full renormalised estimate.
    pub fn is_valid(self) -> bool {
        self == Validity::Valid
    }
}

/// One direction's FTLE field; empty when the direction was not requested.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FtleField {
    /// λ (1/time): `ln √Λ_max(C) / |T|`, clamped to `≥ 0`, always finite.
    pub lambda: Vec<f64>,
    /// `λ|T| = ln √Λ_max(C)` (dimensionless, as in the paper's figures).
    pub lambda_t: Vec<f64>,
    /// Per-particle validity.
    pub validity: Vec<Validity>,
    /// The window `|T|` (time): `|t − t0|` backward, `|t_f − t|` forward.
    pub window: f64,
}

impl FtleField {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.lambda.len()
    }

    /// True when the field is empty (direction not requested or no particle).
    pub fn is_empty(&self) -> bool {
        self.lambda.is_empty()
    }

    /// Number of particles flagged `v`.
    pub fn count(&self, v: Validity) -> usize {
        self.validity.iter().filter(|&&x| x == v).count()
    }

    pub(crate) fn clear(&mut self) {
        self.lambda.clear();
        self.lambda_t.clear();
        self.validity.clear();
        self.window = 0.0;
    }
}

/// Both directions' fields. Reuse one across frames to avoid reallocation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FtleOutput {
    /// Backward (attracting) FTLE⁽⁻⁾ over `[t0, t]`, eq. (13).
    pub backward: FtleField,
    /// Forward (repelling) FTLE⁽⁺⁾ over `[t, t_f]`, eq. (12).
    pub forward: FtleField,
}

/// Invalid [`FtleParams`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EvaluatorCreateError {
    /// `h` must be finite and positive.
    #[error("smoothing length h must be finite and > 0, got {0}")]
    SmoothingLength(f64),
    /// `max_condition` must be ≥ 1.
    #[error("max_condition must be >= 1, got {0}")]
    MaxCondition(f64),
    /// `min_window` must be finite and ≥ 1e-300.
    #[error("min_window must be finite and >= 1e-300, got {0}")]
    MinWindow(f64),
    /// A periodic axis must be finite and at least `4h` (two supports) long.
    #[error("periodic axis {axis} = [{lo}, {hi}) must be finite and at least 4h long")]
    Period {
        /// Axis index (0 = x).
        axis: usize,
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
}

/// An [`FtleInput`] the operator cannot evaluate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FtleEvaluateError {
    /// A configuration's length differs from the number of volumes.
    #[error("{what} has {found} positions, expected {expected} (one per volume)")]
    LengthMismatch {
        /// Which configuration.
        what: &'static str,
        /// Number of volumes.
        expected: usize,
        /// Number of positions.
        found: usize,
    },
    /// A volume is not finite or not positive.
    #[error("volume of particle {index} must be finite and > 0, got {value}")]
    InvalidVolume {
        /// Particle index.
        index: usize,
        /// The volume.
        value: f64,
    },
    /// A configuration's time is NaN or infinite.
    #[error("time of the {what} configuration must be finite, got {value}")]
    NonFiniteTime {
        /// Which configuration.
        what: &'static str,
        /// The time.
        value: f64,
    },
    /// [`KernelConfiguration::Reference`] needs a reference configuration.
    #[error("kernel at the reference configuration (eq. 16) needs a reference configuration")]
    MissingReference,
    /// More particles than the neighbour grid can index (`u32`).
    #[error("{0} particles exceed the neighbour grid's u32 index range")]
    TooManyParticles(usize),
}
