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
        self.check(volume, earlier.len(), now)?;
        self.run(volume, &|j| Some(earlier[j]), now, out);
        Ok(())
    }

    /// As [`IntervalGradients::evaluate`], for a frame in which some
    /// particles have no earlier position (`None`: a split daughter, whose
    /// mother's product it continues). A neighbour without an earlier
    /// position is left out of the sums, which keeps the renormalised
    /// estimate exact for a linear map. A particle without one gets the
    /// kernel-weighted least-squares slope of `x_earlier` over `x_now` among
    /// its neighbours that have one, `D = C S⁻¹` with
    /// `C = Σ w (x'_j − x̄')⊗(x_j − x̄)`, `S = Σ w (x_j − x̄)⊗(x_j − x̄)`
    /// (weighted means x̄, x̄'): also exact for a linear map.
    pub fn evaluate_partial(
        &mut self,
        volume: &[f64],
        earlier: &[Option<V>],
        now: &[V],
        out: &mut Vec<IntervalGradient<V::Matrix>>,
    ) -> Result<(), FtleEvaluateError> {
        self.check(volume, earlier.len(), now)?;
        self.run(volume, &|j| earlier[j], now, out);
        Ok(())
    }

    fn check(&self, volume: &[f64], n_earlier: usize, now: &[V]) -> Result<(), FtleEvaluateError> {
        let n = volume.len();
        if n > u32::MAX as usize {
            return Err(FtleEvaluateError::TooManyParticles(n));
        }
        for (what, len) in [("earlier", n_earlier), ("present", now.len())] {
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
        Ok(())
    }

    fn run<E: Fn(usize) -> Option<V> + Sync>(
        &mut self,
        volume: &[f64],
        earlier: &E,
        now: &[V],
        out: &mut Vec<IntervalGradient<V::Matrix>>,
    ) {
        self.grid.rebuild(now);
        let ctx = Ctx {
            grid: &self.grid,
            kernel: self.kernel,
            per: self.params.periodicity,
            max_cond: self.params.max_condition,
            vol: volume,
            now,
        };
        out.clear();
        out.par_extend((0..volume.len()).into_par_iter().map(|i| match earlier(i) {
            Some(ei) => gradient(&ctx, earlier, ei, i),
            None => slope(&ctx, earlier, i),
        }));
    }
}

struct Ctx<'a, V: FtleVector> {
    grid: &'a NeighborGrid<V>,
    kernel: WendlandC2,
    per: Periodicity,
    max_cond: f64,
    vol: &'a [f64],
    now: &'a [V],
}

#[inline]
fn diff<V: Vector>(per: &Periodicity, a: V, b: V) -> V {
    if per.is_none() {
        a - b
    } else {
        per.diff(a, b)
    }
}

fn none<M: Copy>(validity: Validity, identity: M) -> IntervalGradient<M> {
    IntervalGradient {
        d: identity,
        validity,
    }
}

fn gradient<V: FtleVector, E: Fn(usize) -> Option<V>>(
    c: &Ctx<'_, V>,
    earlier: &E,
    ei: V,
    i: usize,
) -> IntervalGradient<V::Matrix> {
    let id = V::Matrix::IDENTITY;
    if !(c.now[i].is_finite_vec() && ei.is_finite_vec()) {
        return none(Validity::NonFinite, id);
    }
    let (mut m, mut b) = (V::Matrix::ZERO, V::Matrix::ZERO);
    let (mut n_nb, mut n_coinc) = (0u32, 0u32);
    c.grid.for_each_neighbor(c.now, i, |j, xij, r2| {
        let Some(ej) = earlier(j) else {
            return;
        };
        n_nb += 1;
        if r2 == 0.0 {
            n_coinc += 1;
            return;
        }
        let g = xij * (c.kernel.dw_over_r(r2.sqrt()) * c.vol[j]);
        m += (-xij).outer(g);
        b += diff(&c.per, ej, ei).outer(g);
    });
    if n_nb == 0 {
        return none(Validity::Isolated, id);
    }
    if n_nb == n_coinc {
        return none(Validity::NoPartner, id);
    }
    if !(m.is_finite_mat() && b.is_finite_mat()) {
        return none(Validity::NonFinite, id);
    }
    if condition_frobenius::<V>(&m) <= c.max_cond {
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
        return none(Validity::NoPartner, id);
    }
    IntervalGradient {
        d: b * (-ln_norm_m).exp(),
        validity: Validity::IllConditioned,
    }
}

/// The least-squares slope for a particle without an earlier position (see
/// [`IntervalGradients::evaluate_partial`]). Offsets are taken from the
/// particle (present) and from the first neighbour's earlier position
/// (earlier), so that periodic axes use the minimum image.
fn slope<V: FtleVector, E: Fn(usize) -> Option<V>>(
    c: &Ctx<'_, V>,
    earlier: &E,
    i: usize,
) -> IntervalGradient<V::Matrix> {
    let id = V::Matrix::IDENTITY;
    if !c.now[i].is_finite_vec() {
        return none(Validity::NonFinite, id);
    }
    // First pass: weights and weighted means of the offsets.
    let (mut sw, mut mx, mut mp) = (0.0, V::ZERO, V::ZERO);
    let mut anchor: Option<V> = None;
    let mut n_nb = 0u32;
    let mut finite = true;
    c.grid.for_each_neighbor(c.now, i, |j, xij, r2| {
        let Some(ej) = earlier(j) else {
            return;
        };
        finite &= ej.is_finite_vec();
        let a = *anchor.get_or_insert(ej);
        let w = c.kernel.w(r2.sqrt()) * c.vol[j];
        n_nb += 1;
        sw += w;
        mx += (-xij) * w;
        mp += diff(&c.per, ej, a) * w;
    });
    if n_nb == 0 {
        return none(Validity::Isolated, id);
    }
    let (Some(a), true) = (anchor, finite && sw > 0.0) else {
        return none(Validity::NonFinite, id);
    };
    let (mx, mp) = (mx * (1.0 / sw), mp * (1.0 / sw));
    let (mut cm, mut sm) = (V::Matrix::ZERO, V::Matrix::ZERO);
    c.grid.for_each_neighbor(c.now, i, |j, xij, r2| {
        let Some(ej) = earlier(j) else {
            return;
        };
        let w = c.kernel.w(r2.sqrt()) * c.vol[j];
        let dx = -xij - mx;
        cm += (diff(&c.per, ej, a) - mp).outer(dx * w);
        sm += dx.outer(dx * w);
    });
    if !(cm.is_finite_mat() && sm.is_finite_mat()) {
        return none(Validity::NonFinite, id);
    }
    if V::max_abs(&sm) == 0.0 {
        return none(Validity::NoPartner, id);
    }
    if condition_frobenius::<V>(&sm) <= c.max_cond {
        let d = cm.mul_mat(&sm.inverse());
        if d.is_finite_mat() {
            return IntervalGradient {
                d,
                validity: Validity::Valid,
            };
        }
    }
    none(Validity::IllConditioned, id)
}

/// One particle's composed gradient `G = ∂X/∂x`, stored as `(G / s, ln s)`
/// with `s` the largest absolute entry of `G`, so that `e^{λT}` never
/// overflows; with the count of factors that were not `Valid`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Product<M> {
    g: M,
    ln_scale: f64,
    degraded: u32,
}

impl<M: Copy> Product<M> {
    /// Intervals since the start of this product whose gradient was not `Valid`.
    pub fn degraded(&self) -> u32 {
        self.degraded
    }
}

impl<V: FtleVector> Default for ComposedGradients<V> {
    fn default() -> Self {
        Self { p: Vec::new() }
    }
}

/// `G = I`.
pub fn identity<V: FtleVector>() -> Product<V::Matrix> {
    Product {
        g: V::Matrix::IDENTITY,
        ln_scale: 0.0,
        degraded: 0,
    }
}

/// `G · D`. A singular or non-finite product has lost its reference and
/// starts again at `I` (counted as degraded).
pub fn times<V: FtleVector>(
    p: &Product<V::Matrix>,
    d: &IntervalGradient<V::Matrix>,
) -> Product<V::Matrix> {
    let degraded = p.degraded + u32::from(d.validity != Validity::Valid);
    let q = p.g.mul_mat(&d.d);
    let s = V::max_abs(&q);
    if s.is_finite() && s > 0.0 {
        Product {
            g: q * (1.0 / s),
            ln_scale: p.ln_scale + s.ln(),
            degraded,
        }
    } else {
        Product {
            degraded: degraded + 1,
            ..identity::<V>()
        }
    }
}

/// `λ⁻ |T| = max(0, ln σ_max(G))`.
pub fn lambda_t<V: FtleVector>(p: &Product<V::Matrix>) -> f64 {
    (p.ln_scale + V::ln_sigma_max(&p.g)).max(0.0)
}

/// Each particle's composed gradient `G = ∂X/∂x` since its reference.
#[derive(Clone, Debug)]
pub struct ComposedGradients<V: FtleVector> {
    p: Vec<Product<V::Matrix>>,
}

impl<V: FtleVector> ComposedGradients<V> {
    /// `n` particles at their reference (`G = I`).
    pub fn new(n: usize) -> Self {
        Self {
            p: vec![identity::<V>(); n],
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.p.len()
    }

    /// True with no particle.
    pub fn is_empty(&self) -> bool {
        self.p.is_empty()
    }

    /// `G_i ← G_i · D_i` for every particle (`d` in the same order).
    pub fn push(&mut self, d: &[IntervalGradient<V::Matrix>]) {
        assert_eq!(d.len(), self.p.len(), "one interval gradient per particle");
        self.p
            .par_iter_mut()
            .zip(d.par_iter())
            .for_each(|(p, d)| *p = times::<V>(p, d));
    }

    /// The products of the next frame, whose particle order may differ:
    /// particle `i` of that frame continues product `origin[i]` of this one
    /// (itself, or for a split daughter its mother) times `d[i]`, or starts
    /// at `G = I` with `None` (a new material point: created, or its
    /// reference reset by eq. 19).
    pub fn advance(&self, origin: &[Option<u32>], d: &[IntervalGradient<V::Matrix>]) -> Self {
        assert_eq!(d.len(), origin.len(), "one interval gradient per particle");
        let p = origin
            .par_iter()
            .zip(d.par_iter())
            .map(|(o, d)| match o.and_then(|j| self.p.get(j as usize)) {
                Some(p) => times::<V>(p, d),
                None => identity::<V>(),
            })
            .collect();
        Self { p }
    }

    /// Start particle `i`'s product again (`G = I`): its reference was reset.
    pub fn reset(&mut self, i: usize) {
        self.p[i] = identity::<V>();
    }

    /// Particle `dst` takes `src`'s product (a split daughter, its mother's).
    pub fn copy_from(&mut self, dst: usize, src: usize) {
        self.p[dst] = self.p[src];
    }

    /// Particle `i`'s product.
    pub fn product(&self, i: usize) -> &Product<V::Matrix> {
        &self.p[i]
    }

    /// `λ⁻ |T| = max(0, ln σ_max(G_i))`.
    pub fn lambda_t(&self, i: usize) -> f64 {
        lambda_t::<V>(&self.p[i])
    }

    /// Intervals of particle `i` since its reset whose gradient was not `Valid`.
    pub fn degraded(&self, i: usize) -> u32 {
        self.p[i].degraded
    }
}
