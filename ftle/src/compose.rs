//! FTLE⁽⁻⁾ over long windows without saturation: the deformation gradient as
//! a product of short-interval gradients.
//!
//! The direct evaluation (eqs. 16–18) estimates `∂X/∂x` from the neighbours a
//! particle has now. Once the window is long, those neighbours started far
//! apart (they separate like `2h·e^{λT}`), and the kernel estimate saturates:
//! on the unsteady double gyre at Δx = 0.01 the ridges come out 19–25% low at
//! T = 10 and 15. Over one output interval the neighbours are still close, so
//! each interval's gradient `D_k = ∂x_{k−1}/∂x_k` is accurate, and the chain
//! rule composes them:
//!
//! `G_k = ∂X/∂x_k = G_{k−1} · D_k`, `G_0 = I`, `λ⁻ |T| = ln σ_max(G_k)`.
//!
//! [`IntervalGradients`] computes `D_k` for every particle in one neighbour
//! pass with the operator's own renormalised estimate (`D = B M⁻¹`,
//! `M = Σ (x_j − x_i) ⊗ ∇_i W_ij ΔV_j` at the present frame,
//! `B = Σ (x'_j − x'_i) ⊗ ∇_i W_ij ΔV_j` with x' the earlier frame), so a
//! linear flow is exact for any window. [`ComposedGradients`] keeps each
//! particle's product, in log-scaled form so that `e^{λT}` never overflows.
//! The caller keeps the particle order of both consistent (the daemon maps
//! ids); a reset reference (eq. 19 recycling) starts a new product with
//! [`ComposedGradients::reset`], and a split daughter inherits its mother's
//! product with [`ComposedGradients::copy_from`].

use crate::linalg::{condition_frobenius, FtleVector};
use crate::params::{EvaluatorCreateError, FtleEvaluateError, FtleParams, Validity};
use rayon::prelude::*;
use sph_core::{Matrix, NeighborGrid, Periodicity, Vector, WendlandC2};

/// One interval's gradient of one particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntervalGradient<M> {
    /// `D = ∂x_{k−1}/∂x_k` (identity when there is no information).
    pub d: M,
    /// How it was obtained: `Valid`; `IllConditioned` (the scalar-normalised
    /// fallback `B / ‖M‖₂`, as the direct operator uses); `Isolated`,
    /// `NoPartner` or `NonFinite` (then `d` is the identity).
    pub validity: Validity,
}

/// Computes [`IntervalGradient`]s; holds the neighbour grid between calls.
#[derive(Clone, Debug)]
pub struct IntervalGradients<V: FtleVector> {
    params: FtleParams,
    kernel: WendlandC2,
    grid: NeighborGrid<V>,
}

impl<V: FtleVector> IntervalGradients<V> {
    /// For `params` (the kernel is always at the present frame).
    pub fn new(params: FtleParams) -> Result<Self, EvaluatorCreateError> {
        params.validate()?;
        Ok(Self {
            params,
            kernel: WendlandC2::for_dim::<V>(params.h),
            grid: NeighborGrid::new(2.0 * params.h, params.periodicity),
        })
    }

    /// `D_i = ∂x_earlier/∂x_now` for every particle `i` (same order in both
    /// slices), into `out` (resized).
    pub fn evaluate(
        &mut self,
        volume: &[f64],
        earlier: &[V],
        now: &[V],
        out: &mut Vec<IntervalGradient<V::Matrix>>,
    ) -> Result<(), FtleEvaluateError> {
        let n = volume.len();
        if n > u32::MAX as usize {
            return Err(FtleEvaluateError::TooManyParticles(n));
        }
        for (what, len) in [("earlier", earlier.len()), ("present", now.len())] {
            if len != n {
                return Err(FtleEvaluateError::LengthMismatch {
                    what,
                    expected: n,
                    found: len,
                });
            }
        }
        if let Some(index) = volume.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(FtleEvaluateError::InvalidVolume {
                index,
                value: volume[index],
            });
        }
        self.grid.rebuild(now);
        let (grid, kernel, per) = (&self.grid, self.kernel, self.params.periodicity);
        let max_cond = self.params.max_condition;
        out.clear();
        out.par_extend(
            (0..n)
                .into_par_iter()
                .map(|i| gradient(grid, &kernel, &per, max_cond, volume, earlier, now, i)),
        );
        Ok(())
    }
}

#[inline]
fn diff<V: Vector>(per: &Periodicity, a: V, b: V) -> V {
    if per.is_none() {
        a - b
    } else {
        per.diff(a, b)
    }
}

#[allow(clippy::too_many_arguments)]
fn gradient<V: FtleVector>(
    grid: &NeighborGrid<V>,
    kernel: &WendlandC2,
    per: &Periodicity,
    max_cond: f64,
    vol: &[f64],
    earlier: &[V],
    now: &[V],
    i: usize,
) -> IntervalGradient<V::Matrix> {
    let none = |validity| IntervalGradient {
        d: V::Matrix::IDENTITY,
        validity,
    };
    if !(now[i].is_finite_vec() && earlier[i].is_finite_vec()) {
        return none(Validity::NonFinite);
    }
    let (mut m, mut b) = (V::Matrix::ZERO, V::Matrix::ZERO);
    let (mut n_nb, mut n_coinc) = (0u32, 0u32);
    let ei = earlier[i];
    grid.for_each_neighbor(now, i, |j, xij, r2| {
        n_nb += 1;
        if r2 == 0.0 {
            n_coinc += 1;
            return;
        }
        let g = xij * (kernel.dw_over_r(r2.sqrt()) * vol[j]);
        m += (-xij).outer(g);
        b += diff(per, earlier[j], ei).outer(g);
    });
    if n_nb == 0 {
        return none(Validity::Isolated);
    }
    if n_nb == n_coinc {
        return none(Validity::NoPartner);
    }
    if !(m.is_finite_mat() && b.is_finite_mat()) {
        return none(Validity::NonFinite);
    }
    if condition_frobenius::<V>(&m) <= max_cond {
        let d = b.mul_mat(&m.inverse());
        if d.is_finite_mat() {
            return IntervalGradient {
                d,
                validity: Validity::Valid,
            };
        }
    }
    let ln_norm_m = V::ln_sigma_max(&m);
    if !ln_norm_m.is_finite() {
        return none(Validity::NoPartner);
    }
    IntervalGradient {
        d: b * (-ln_norm_m).exp(),
        validity: Validity::IllConditioned,
    }
}

/// Each particle's composed gradient `G = ∂X/∂x` since its reference, stored
/// as `(G / s, ln s)` with `s` the largest absolute entry of `G`.
#[derive(Clone, Debug, Default)]
pub struct ComposedGradients<V: FtleVector> {
    g: Vec<V::Matrix>,
    ln_scale: Vec<f64>,
    /// Intervals whose gradient was not `Valid`, per particle since its reset.
    degraded: Vec<u32>,
}

impl<V: FtleVector> ComposedGradients<V> {
    /// `n` particles at their reference (`G = I`).
    pub fn new(n: usize) -> Self {
        Self {
            g: vec![V::Matrix::IDENTITY; n],
            ln_scale: vec![0.0; n],
            degraded: vec![0; n],
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.g.len()
    }

    /// True with no particle.
    pub fn is_empty(&self) -> bool {
        self.g.is_empty()
    }

    /// `G_i ← G_i · D_i` for every particle (`d` in the same order).
    pub fn push(&mut self, d: &[IntervalGradient<V::Matrix>]) {
        assert_eq!(d.len(), self.g.len(), "one interval gradient per particle");
        self.g
            .par_iter_mut()
            .zip(self.ln_scale.par_iter_mut())
            .zip(self.degraded.par_iter_mut())
            .zip(d.par_iter())
            .for_each(|(((g, ls), deg), d)| {
                if d.validity != Validity::Valid {
                    *deg += 1;
                }
                let p = g.mul_mat(&d.d);
                let s = V::max_abs(&p);
                if s.is_finite() && s > 0.0 {
                    *g = p * (1.0 / s);
                    *ls += s.ln();
                } else {
                    // A singular or non-finite product: the material point has
                    // lost its reference; start again.
                    *g = V::Matrix::IDENTITY;
                    *ls = 0.0;
                    *deg += 1;
                }
            });
    }

    /// Start particle `i`'s product again (`G = I`): its reference was reset.
    pub fn reset(&mut self, i: usize) {
        self.g[i] = V::Matrix::IDENTITY;
        self.ln_scale[i] = 0.0;
        self.degraded[i] = 0;
    }

    /// Particle `dst` takes `src`'s product (a split daughter, its mother's).
    pub fn copy_from(&mut self, dst: usize, src: usize) {
        self.g[dst] = self.g[src];
        self.ln_scale[dst] = self.ln_scale[src];
        self.degraded[dst] = self.degraded[src];
    }

    /// `λ⁻ |T| = max(0, ln σ_max(G_i))`.
    pub fn lambda_t(&self, i: usize) -> f64 {
        (self.ln_scale[i] + V::ln_sigma_max(&self.g[i])).max(0.0)
    }

    /// Intervals of particle `i` since its reset whose gradient was not `Valid`.
    pub fn degraded(&self, i: usize) -> u32 {
        self.degraded[i]
    }
}
