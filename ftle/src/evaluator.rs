//! The FTLE operator: one neighbour pass per frame for both directions.

use crate::linalg::{condition_frobenius, ln_sigma_max_of_b_kinv, FtleVector};
use crate::params::{
    EvaluatorCreateError, FtleEvaluateError, FtleField, FtleInput, FtleOutput, FtleParams,
    KernelConfiguration, Validity,
};
use rayon::prelude::*;
use sph_core::{Matrix, NeighborGrid, Periodicity, Vector, WendlandC2};

/// Per-particle, per-direction result before division by the window.
#[derive(Clone, Copy, Debug, Default)]
struct Sample {
    ln_sigma: f64,
    validity: Validity,
}

/// Evaluates backward and forward FTLE fields on particles (Sun et al. 2016,
/// eqs. 12–18). Holds the neighbour grid and scratch buffers, reused across
/// frames: after the first frame of a given size nothing is allocated.
///
/// Results do not depend on the rayon thread count (each particle's sums run in
/// the grid's fixed neighbour order).
#[derive(Clone, Debug)]
pub struct FtleEvaluator<V: FtleVector> {
    params: FtleParams,
    kernel: WendlandC2,
    grid: NeighborGrid<V>,
    scratch: Vec<[Sample; 2]>,
}

/// Shared read-only state of one pass.
struct Pass<'a, V: FtleVector> {
    kernel: WendlandC2,
    grid: &'a NeighborGrid<V>,
    per: Periodicity,
    periodic: bool,
    max_condition: f64,
    vol: &'a [f64],
    /// Positions the kernel is evaluated at (x, or X for eq. 16).
    kpos: &'a [V],
    /// Present positions (used for `B_x` when the kernel is at X).
    x: &'a [V],
    /// Reference positions X (empty when not needed).
    x0: &'a [V],
    /// Future positions x_f (empty when not needed).
    xf: &'a [V],
}

impl<V: FtleVector> FtleEvaluator<V> {
    /// An evaluator for `params` (checked).
    pub fn new(params: FtleParams) -> Result<Self, EvaluatorCreateError> {
        params.validate()?;
        Ok(FtleEvaluator {
            params,
            kernel: WendlandC2::for_dim::<V>(params.h),
            grid: NeighborGrid::new(2.0 * params.h, params.periodicity),
            scratch: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &FtleParams {
        &self.params
    }

    /// Replace the parameters (e.g. a new smoothing length); keeps the buffers.
    pub fn set_params(&mut self, params: FtleParams) -> Result<(), EvaluatorCreateError> {
        params.validate()?;
        self.params = params;
        self.kernel = WendlandC2::for_dim::<V>(params.h);
        self.grid = NeighborGrid::new(2.0 * params.h, params.periodicity);
        Ok(())
    }

    /// Evaluate into a fresh [`FtleOutput`].
    pub fn evaluate_new(&mut self, input: &FtleInput<V>) -> Result<FtleOutput, FtleEvaluateError> {
        let mut out = FtleOutput::default();
        self.evaluate(input, &mut out)?;
        Ok(out)
    }

    /// Evaluate FTLE⁽⁻⁾ (when `input.reference` is given) and FTLE⁽⁺⁾ (when
    /// `input.future` is given) for every particle, into `out` (resized; a field
    /// whose direction is not requested is left empty).
    ///
    /// Errors only on malformed input (lengths, volumes, times); per-particle
    /// trouble is reported in the validity flags and never yields NaN or ∞.
    pub fn evaluate(
        &mut self,
        input: &FtleInput<V>,
        out: &mut FtleOutput,
    ) -> Result<(), FtleEvaluateError> {
        let n = input.volume.len();
        check_input(input)?;
        if self.params.kernel_configuration == KernelConfiguration::Reference
            && input.reference.is_none()
        {
            return Err(FtleEvaluateError::MissingReference);
        }
        out.backward.clear();
        out.forward.clear();
        let t = input.present.time;
        let win_b = input.reference.map(|r| (t - r.time).abs());
        let win_f = input.future.map(|f| (f.time - t).abs());
        let min_w = self.params.min_window;
        // A direction is computed when requested and its window is long enough.
        let back = win_b.is_some_and(|w| w >= min_w);
        let fwd = win_f.is_some_and(|w| w >= min_w);

        if back || fwd {
            let reference_kernel =
                self.params.kernel_configuration == KernelConfiguration::Reference;
            let empty: &[V] = &[];
            let x = input.present.pos;
            let x0 = input.reference.map_or(empty, |r| r.pos);
            let xf = input.future.map_or(empty, |f| f.pos);
            let kpos = if reference_kernel { x0 } else { x };
            self.grid.rebuild(kpos);
            self.scratch.resize(n, [Sample::default(); 2]);
            let pass = Pass {
                kernel: self.kernel,
                grid: &self.grid,
                per: self.params.periodicity,
                periodic: !self.params.periodicity.is_none(),
                max_condition: self.params.max_condition,
                vol: input.volume,
                kpos,
                x,
                x0: if back || reference_kernel { x0 } else { empty },
                xf: if fwd { xf } else { empty },
            };
            let scratch = &mut self.scratch[..n];
            // Dispatch once on (kernel configuration, directions); the
            // per-particle loop is monomorphised.
            match (reference_kernel, back, fwd) {
                (false, true, true) => run::<V, false, true, true>(&pass, scratch),
                (false, true, false) => run::<V, false, true, false>(&pass, scratch),
                (false, false, true) => run::<V, false, false, true>(&pass, scratch),
                (true, true, true) => run::<V, true, true, true>(&pass, scratch),
                (true, true, false) => run::<V, true, true, false>(&pass, scratch),
                (true, false, true) => run::<V, true, false, true>(&pass, scratch),
                (_, false, false) => {}
            }
        }
        if let Some(w) = win_b {
            fill(&mut out.backward, &self.scratch, 0, n, w, back);
        }
        if let Some(w) = win_f {
            fill(&mut out.forward, &self.scratch, 1, n, w, fwd);
        }
        Ok(())
    }
}

fn check_input<V: FtleVector>(input: &FtleInput<V>) -> Result<(), FtleEvaluateError> {
    let n = input.volume.len();
    if n > u32::MAX as usize {
        return Err(FtleEvaluateError::TooManyParticles(n));
    }
    let configs = [
        ("present", Some(input.present)),
        ("reference", input.reference),
        ("future", input.future),
    ];
    for (what, c) in configs {
        if let Some(c) = c {
            if c.pos.len() != n {
                return Err(FtleEvaluateError::LengthMismatch {
                    what,
                    expected: n,
                    found: c.pos.len(),
                });
            }
            if !c.time.is_finite() {
                return Err(FtleEvaluateError::NonFiniteTime {
                    what,
                    value: c.time,
                });
            }
        }
    }
    if let Some(index) = input
        .volume
        .par_iter()
        .position_first(|v| !(v.is_finite() && *v > 0.0))
    {
        return Err(FtleEvaluateError::InvalidVolume {
            index,
            value: input.volume[index],
        });
    }
    Ok(())
}

/// Turn the scratch column `dir` into a field: `λT = max(ln σ, 0)`, `λ = λT / |T|`.
fn fill(field: &mut FtleField, scratch: &[[Sample; 2]], dir: usize, n: usize, w: f64, ok: bool) {
    field.window = w;
    field.lambda.resize(n, 0.0);
    field.lambda_t.resize(n, 0.0);
    field.validity.resize(n, Validity::ZeroWindow);
    if !ok {
        field.lambda.fill(0.0);
        field.lambda_t.fill(0.0);
        field.validity.fill(Validity::ZeroWindow);
        return;
    }
    let inv_w = 1.0 / w;
    field
        .lambda
        .par_iter_mut()
        .zip(field.lambda_t.par_iter_mut())
        .zip(field.validity.par_iter_mut())
        .zip(scratch[..n].par_iter())
        .for_each(|(((l, lt), v), s)| {
            let s = s[dir];
            *lt = s.ln_sigma;
            *l = s.ln_sigma * inv_w;
            *v = s.validity;
        });
}

fn run<V: FtleVector, const REF: bool, const BACK: bool, const FWD: bool>(
    pass: &Pass<V>,
    scratch: &mut [[Sample; 2]],
) {
    scratch.par_iter_mut().enumerate().for_each(|(i, s)| {
        *s = particle::<V, REF, BACK, FWD>(pass, i);
    });
}

#[inline]
fn diff<V: Vector>(per: &Periodicity, periodic: bool, a: V, b: V) -> V {
    if periodic {
        per.diff(a, b)
    } else {
        a - b
    }
}

/// The per-particle kernel: accumulate the moments, then finish each direction.
///
/// With `g_j = ∇_i W_ij ΔV_j` at the kernel configuration K:
/// `M = Σ (K_j − K_i) ⊗ g_j`, `B_x = Σ (x_j − x_i) ⊗ g_j`,
/// `B_0 = Σ (X_j − X_i) ⊗ g_j`, `B_f = Σ (x_fj − x_fi) ⊗ g_j`.
/// `F⁽⁻⁾ = B_0 B_x⁻¹`, `F⁽⁺⁾ = B_f B_x⁻¹` (with K = x, `B_x = M` and
/// `L = M⁻ᵀ`; with K = X this equals inverting eq. 16).
#[inline]
fn particle<V: FtleVector, const REF: bool, const BACK: bool, const FWD: bool>(
    p: &Pass<V>,
    i: usize,
) -> [Sample; 2] {
    let nonfinite = Sample {
        ln_sigma: 0.0,
        validity: Validity::NonFinite,
    };
    // The particle's own positions: x (and X when the kernel is at X) for both
    // directions, X for the backward one, x_f for the forward one.
    let shared_finite = p.x[i].is_finite_vec() && (!REF || p.x0[i].is_finite_vec());
    let back_finite = !BACK || p.x0[i].is_finite_vec();
    let fwd_finite = !FWD || p.xf[i].is_finite_vec();
    if !shared_finite || !(back_finite || fwd_finite) {
        return [nonfinite; 2];
    }
    let mut m = V::Matrix::ZERO;
    let mut bx = V::Matrix::ZERO;
    let mut b0 = V::Matrix::ZERO;
    let mut bf = V::Matrix::ZERO;
    let mut n_nb = 0u32;
    let mut n_coinc = 0u32;
    let (xi, x0i, xfi) = (
        p.x[i],
        if BACK && !REF { p.x0[i] } else { V::ZERO },
        if FWD { p.xf[i] } else { V::ZERO },
    );
    p.grid.for_each_neighbor(p.kpos, i, |j, kij, r2| {
        n_nb += 1;
        if r2 == 0.0 {
            n_coinc += 1;
            return;
        }
        let g = kij * (p.kernel.dw_over_r(r2.sqrt()) * p.vol[j]);
        m += (-kij).outer(g);
        if REF {
            bx += diff(&p.per, p.periodic, p.x[j], xi).outer(g);
        } else if BACK {
            b0 += diff(&p.per, p.periodic, p.x0[j], x0i).outer(g);
        }
        if FWD {
            bf += diff(&p.per, p.periodic, p.xf[j], xfi).outer(g);
        }
    });
    if REF {
        b0 = m;
    } else {
        bx = m;
    }
    let flag = |v: Validity| Sample {
        ln_sigma: 0.0,
        validity: v,
    };
    if n_nb == 0 {
        return [flag(Validity::Isolated); 2];
    }
    if n_nb == n_coinc {
        return [flag(Validity::NoPartner); 2];
    }
    if !(m.is_finite_mat() && bx.is_finite_mat()) {
        return [nonfinite; 2];
    }
    let well = condition_frobenius::<V>(&m) <= p.max_condition;
    let finish = |b: &V::Matrix| -> Sample {
        let (ln_sigma, validity) = match ln_sigma_max_of_b_kinv::<V>(b, &bx) {
            Some(l) if well => (l, Validity::Valid),
            // Ill-conditioned M, or B_x singular in floating point (possible
            // with the kernel at X): F ≈ B / ‖B_x‖₂ (scalar normalisation).
            _ => {
                let ln_norm_bx = V::ln_sigma_max(&bx);
                if ln_norm_bx == f64::NEG_INFINITY {
                    // B_x = 0: every neighbour coincides with i at present.
                    return flag(Validity::NoPartner);
                }
                (V::ln_sigma_max(b) - ln_norm_bx, Validity::IllConditioned)
            }
        };
        if ln_sigma.is_nan() || ln_sigma == f64::INFINITY {
            return nonfinite;
        }
        // Λ_max < 1 (round-off, or a purely contracting neighbourhood): λ = 0.
        Sample {
            ln_sigma: ln_sigma.max(0.0),
            validity,
        }
    };
    let sb = match (BACK, back_finite) {
        (true, true) => finish(&b0),
        (true, false) => nonfinite,
        _ => Sample::default(),
    };
    let sf = match (FWD, fwd_finite) {
        (true, true) => finish(&bf),
        (true, false) => nonfinite,
        _ => Sample::default(),
    };
    [sb, sf]
}
