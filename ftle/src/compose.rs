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
//! pass. By default ([`IntervalFit::Quadratic`]) it is the linear part of a
//! kernel-weighted least-squares fit of the earlier positions by a quadratic
//! polynomial of the present ones, `x'_j − x'_i ≈ D r + ½ rᵀ H r` with
//! `r = x_j − x_i` and weights `W_ij ΔV_j`: exact for linear and quadratic
//! maps. Where that fit is ill-posed (too few or too collinear neighbours)
//! it falls back to the operator's own renormalised estimate
//! ([`IntervalFit::Linear`]: `D = B M⁻¹`, `M = Σ (x_j − x_i) ⊗ ∇_i W_ij ΔV_j`
//! at the present frame, `B = Σ (x'_j − x'_i) ⊗ ∇_i W_ij ΔV_j` with x' the
//! earlier frame), exact for linear maps; where `M` itself is singular (the
//! neighbours lie on a line or a plane: a tracer on a wall whose neighbours
//! have been drawn away) `D` is `B M⁺` on the directions the neighbours
//! span and is completed across the others by volume preservation
//! (flagged `IllConditioned`). The linear estimate alone makes
//! each interval's error first order in h times the map's curvature, which
//! is largest where the tracers are drawn into filaments, and the product's
//! σ_max is biased upwards by it: on the unsteady double gyre at Δx = 0.01
//! the interior ridge comes out 6% high at T = 10 and 19% at T = 15, within
//! 0.1% and 0.6% with the quadratic fit (`ftle/tests/composed.rs`). Either
//! way a linear flow is exact for any window. [`ComposedGradients`] keeps each
//! particle's product, in log-scaled form so that `e^{λT}` never overflows.
//! The caller keeps the particle order of both consistent (the daemon maps
//! ids); a reset reference (eq. 19 recycling) starts a new product with
//! [`ComposedGradients::reset`], and a split daughter inherits its mother's
//! product with [`ComposedGradients::copy_from`].
//!
//! FTLE⁽⁺⁾ composes forward: `F(t_k → t_{k+L}) = F_{k+L−1} ⋯ F_k` with
//! `F_j = ∂x_{j+1}/∂x_j`, `λ⁺ T = ln σ_max(F)`. Each `F_j` is the inverse of
//! the backward gradient of the same interval at the same particle
//! ([`forward_factor`], guarded), so one neighbour pass per frame serves
//! both directions; [`ComposedGradients::push_left`] multiplies the factors
//! on the left. (Fitting `F_j` directly, with the kernel at the earlier frame,
//! is [`IntervalGradients::evaluate`] with the two frames swapped; on the
//! double gyre both meet the bounds alike, `ftle/tests/composed.rs`,
//! and it costs a second neighbour pass per frame.)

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

/// How an interval's gradient is estimated ([`IntervalGradients`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum IntervalFit {
    /// The linear part of a weighted least-squares quadratic fit (exact for
    /// quadratic maps), falling back to [`IntervalFit::Linear`] where the
    /// fit is ill-posed.
    #[default]
    Quadratic,
    /// The renormalised kernel gradient `D = B M⁻¹` (exact for linear maps).
    Linear,
}

/// Computes [`IntervalGradient`]s; holds the neighbour grid between calls.
#[derive(Clone, Debug)]
pub struct IntervalGradients<V: FtleVector> {
    params: FtleParams,
    kernel: WendlandC2,
    grid: NeighborGrid<V>,
    fit: IntervalFit,
    fallbacks: u64,
}

impl<V: FtleVector> IntervalGradients<V> {
    /// For `params` (the kernel is always at the present frame), with the
    /// default [`IntervalFit::Quadratic`].
    pub fn new(params: FtleParams) -> Result<Self, EvaluatorCreateError> {
        Self::with_fit(params, IntervalFit::default())
    }

    /// For `params` with the estimate `fit`.
    pub fn with_fit(params: FtleParams, fit: IntervalFit) -> Result<Self, EvaluatorCreateError> {
        params.validate()?;
        Ok(Self {
            params,
            kernel: WendlandC2::for_dim::<V>(params.h),
            grid: NeighborGrid::new(2.0 * params.h, params.periodicity),
            fit,
            fallbacks: 0,
        })
    }

    /// The estimate in use.
    pub fn fit(&self) -> IntervalFit {
        self.fit
    }

    /// Particle intervals, over all calls so far, where the quadratic fit was
    /// ill-posed and the linear estimate was used instead (0 with
    /// [`IntervalFit::Linear`]).
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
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
        self.run(volume, earlier, now, out);
        Ok(())
    }

    /// As [`IntervalGradients::evaluate`], for a frame whose particle set
    /// differs from the earlier one's: `origins[i]` says where particle `i`
    /// of `now` came from. A split daughter has no earlier position of its
    /// own, and a whole region may split within one interval, so that its
    /// daughters have no other neighbours: each mother's daughters stand in
    /// the estimate as one particle at their centre (their total volume, the
    /// mother's earlier position), which is where the mother is in a linear
    /// flow, and each daughter takes that particle's gradient; exact for a
    /// linear map, as for any particle. A [`Origin::New`] particle (created,
    /// or its reference reset) takes no part and gets the identity.
    pub fn evaluate_origins(
        &mut self,
        volume: &[f64],
        now: &[V],
        origins: &[Origin<V>],
        out: &mut Vec<IntervalGradient<V::Matrix>>,
    ) -> Result<(), FtleEvaluateError> {
        self.check(volume, origins.len(), now)?;
        let per = self.params.periodicity;
        let n = now.len();
        let (mut x, mut e, mut v) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        // Per mother: her slot in the set, and the sum of her daughters'
        // offsets from the first of them (the minimum image on periodic axes).
        let mut groups: std::collections::HashMap<u32, (usize, V, f64)> =
            std::collections::HashMap::new();
        let mut slot: Vec<Option<usize>> = Vec::with_capacity(n);
        for i in 0..n {
            match origins[i] {
                Origin::Same { earlier, .. } => {
                    slot.push(Some(x.len()));
                    x.push(now[i]);
                    e.push(earlier);
                    v.push(volume[i]);
                }
                Origin::Daughter { mother, earlier } => {
                    let g = groups.entry(mother).or_insert_with(|| {
                        x.push(now[i]);
                        e.push(earlier);
                        v.push(0.0);
                        (x.len() - 1, V::ZERO, 0.0)
                    });
                    g.1 += diff(&per, now[i], x[g.0]);
                    g.2 += 1.0;
                    v[g.0] += volume[i];
                    slot.push(Some(g.0));
                }
                Origin::New => slot.push(None),
            }
        }
        for &(k, sum, count) in groups.values() {
            x[k] += sum * (1.0 / count);
        }
        let mut tmp = Vec::new();
        self.run(&v, &e, &x, &mut tmp);
        out.clear();
        out.extend(slot.iter().map(|s| match s {
            Some(k) => tmp[*k],
            None => none(Validity::Valid, V::Matrix::IDENTITY),
        }));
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

    fn run(
        &mut self,
        volume: &[f64],
        earlier: &[V],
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
            earlier,
            quadratic: (self.fit == IntervalFit::Quadratic).then_some(1.0 / self.params.h),
        };
        out.clear();
        let fell = std::sync::atomic::AtomicU64::new(0);
        out.par_extend((0..volume.len()).into_par_iter().map(|i| {
            let (g, fell_back) = gradient(&ctx, i);
            if fell_back {
                fell.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
            g
        }));
        self.fallbacks += fell.into_inner();
    }
}

/// Where a particle of a new frame came from in the frame before
/// ([`IntervalGradients::evaluate_origins`], [`ComposedGradients::advance`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Origin<V> {
    /// The same material point: index `index` there, at `earlier`.
    Same {
        /// Index in the frame before.
        index: u32,
        /// Position in the frame before.
        earlier: V,
    },
    /// A daughter of the particle at index `mother` there, which was at `earlier`.
    Daughter {
        /// The mother's index in the frame before.
        mother: u32,
        /// The mother's position in the frame before.
        earlier: V,
    },
    /// A new material point (created, or its reference reset by eq. 19).
    New,
}

impl<V> Origin<V> {
    /// The index of the product this particle continues.
    pub fn index(&self) -> Option<u32> {
        match self {
            Origin::Same { index, .. } => Some(*index),
            Origin::Daughter { mother, .. } => Some(*mother),
            Origin::New => None,
        }
    }
}

struct Ctx<'a, V: FtleVector> {
    grid: &'a NeighborGrid<V>,
    kernel: WendlandC2,
    per: Periodicity,
    max_cond: f64,
    vol: &'a [f64],
    now: &'a [V],
    earlier: &'a [V],
    /// `Some(1/h)`: fit a quadratic (offsets scaled by 1/h).
    quadratic: Option<f64>,
}

/// Unknowns of the quadratic fit in 3D: 3 linear and 6 quadratic terms.
const QMAX: usize = 9;

/// Normal equations of the weighted quadratic fit of one particle: `a c = b`
/// with the basis `[r_k; r_a r_b (a ≤ b)]` of the scaled offset r.
struct QuadFit {
    n: usize,
    a: [[f64; QMAX]; QMAX],
    b: [[f64; 3]; QMAX],
}

impl QuadFit {
    fn new(dim: usize) -> Self {
        Self {
            n: dim + dim * (dim + 1) / 2,
            a: [[0.0; QMAX]; QMAX],
            b: [[0.0; 3]; QMAX],
        }
    }

    /// Add the neighbour at scaled offset `r` whose earlier offset is `y`.
    #[inline]
    fn add<V: Vector>(&mut self, r: V, y: V, w: f64) {
        let d = V::DIM;
        let mut p = [0.0; QMAX];
        for k in 0..d {
            p[k] = r.get(k);
        }
        let mut m = d;
        for a in 0..d {
            for b in a..d {
                p[m] = p[a] * p[b];
                m += 1;
            }
        }
        for u in 0..self.n {
            let wp = w * p[u];
            for v in u..self.n {
                self.a[u][v] += wp * p[v];
            }
            for k in 0..d {
                self.b[u][k] += wp * y.get(k);
            }
        }
    }

    /// The linear coefficients (`∂x'_k/∂r_c` as `[c][k]`), or `None` when a
    /// pivot falls below 1e-8 of the largest diagonal entry (too few or
    /// too collinear neighbours for a quadratic).
    fn solve(mut self, dim: usize) -> Option<[[f64; 3]; 3]> {
        let n = self.n;
        for u in 0..n {
            for v in 0..u {
                self.a[u][v] = self.a[v][u];
            }
        }
        let scale = (0..n).map(|i| self.a[i][i]).fold(0.0f64, f64::max);
        if !(scale.is_finite() && scale > 0.0) {
            return None;
        }
        for c in 0..n {
            let p = (c..n)
                .max_by(|&x, &y| self.a[x][c].abs().total_cmp(&self.a[y][c].abs()))
                .unwrap_or(c);
            if !(self.a[p][c].abs() >= 1e-8 * scale) {
                return None;
            }
            self.a.swap(c, p);
            self.b.swap(c, p);
            let piv = self.a[c][c];
            for r in c + 1..n {
                let f = self.a[r][c] / piv;
                if f != 0.0 {
                    for k in c..n {
                        self.a[r][k] -= f * self.a[c][k];
                    }
                    for k in 0..dim {
                        self.b[r][k] -= f * self.b[c][k];
                    }
                }
            }
        }
        for c in (0..n).rev() {
            for k in 0..dim {
                let mut v = self.b[c][k];
                for j in c + 1..n {
                    v -= self.a[c][j] * self.b[j][k];
                }
                self.b[c][k] = v / self.a[c][c];
            }
        }
        let mut out = [[0.0; 3]; 3];
        for (c, row) in out.iter_mut().enumerate().take(dim) {
            row[..dim].copy_from_slice(&self.b[c][..dim]);
        }
        out.iter().flatten().all(|v| v.is_finite()).then_some(out)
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

fn none<M: Copy>(validity: Validity, identity: M) -> IntervalGradient<M> {
    IntervalGradient {
        d: identity,
        validity,
    }
}

/// Particle `i`'s interval gradient, and whether a wanted quadratic fit
/// was ill-posed so that the linear estimate was used.
fn gradient<V: FtleVector>(c: &Ctx<'_, V>, i: usize) -> (IntervalGradient<V::Matrix>, bool) {
    let id = V::Matrix::IDENTITY;
    let ei = c.earlier[i];
    if !(c.now[i].is_finite_vec() && ei.is_finite_vec()) {
        return (none(Validity::NonFinite, id), false);
    }
    let (mut m, mut b) = (V::Matrix::ZERO, V::Matrix::ZERO);
    let (mut n_nb, mut n_coinc) = (0u32, 0u32);
    let mut q = c.quadratic.map(|_| QuadFit::new(V::DIM));
    let inv_h = c.quadratic.unwrap_or(1.0);
    c.grid.for_each_neighbor(c.now, i, |j, xij, r2| {
        n_nb += 1;
        if r2 == 0.0 {
            n_coinc += 1;
            return;
        }
        let r = r2.sqrt();
        let g = xij * (c.kernel.dw_over_r(r) * c.vol[j]);
        let y = diff(&c.per, c.earlier[j], ei);
        m += (-xij).outer(g);
        b += y.outer(g);
        if let Some(q) = q.as_mut() {
            q.add((-xij) * inv_h, y, c.kernel.w(r) * c.vol[j]);
        }
    });
    if n_nb == 0 {
        return (none(Validity::Isolated, id), false);
    }
    if n_nb == n_coinc {
        return (none(Validity::NoPartner, id), false);
    }
    if !(m.is_finite_mat() && b.is_finite_mat()) {
        return (none(Validity::NonFinite, id), false);
    }
    let wanted = q.is_some();
    if let Some(cols) = q.and_then(|q| q.solve(V::DIM)) {
        // Column c of D is ∂x'/∂x_c = (coefficient of r_c) / h.
        let mut d = V::Matrix::ZERO;
        for (k, col) in cols.iter().enumerate().take(V::DIM) {
            let (mut v, mut e) = (V::ZERO, V::ZERO);
            for (a, x) in col.iter().enumerate().take(V::DIM) {
                v.set(a, x * inv_h);
            }
            e.set(k, 1.0);
            d += v.outer(e);
        }
        if d.is_finite_mat() {
            return (
                IntervalGradient {
                    d,
                    validity: Validity::Valid,
                },
                false,
            );
        }
    }
    (linear(c, m, b), wanted)
}

/// The renormalised estimate `B M⁻¹` (or, for an ill-conditioned `M`, its
/// volume completion, else the scalar-normalised fallback).
fn linear<V: FtleVector>(
    c: &Ctx<'_, V>,
    m: V::Matrix,
    b: V::Matrix,
) -> IntervalGradient<V::Matrix> {
    let id = V::Matrix::IDENTITY;
    let spectrum = SymSpectrum::<V>::of(&m);
    // The Frobenius estimate through the adjugate misses a 3D `M` of rank
    // one (a line of neighbours: adjugate and determinant are both round-off,
    // their ratio arbitrary); the spectrum of M (symmetric for a radial
    // kernel) sees it.
    let full_rank = spectrum
        .as_ref()
        .is_some_and(|s| s.ev[V::DIM - 1] >= s.ev[0] / c.max_cond);
    if full_rank && condition_frobenius::<V>(&m) <= c.max_cond {
        let d = b.mul_mat(&m.inverse());
        if d.is_finite_mat() {
            return IntervalGradient {
                d,
                validity: Validity::Valid,
            };
        }
    }
    if let Some(d) = spectrum.and_then(|s| completed::<V>(&s, &m, &b, c.max_cond)) {
        return IntervalGradient {
            d,
            validity: Validity::IllConditioned,
        };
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

/// Unit eigenvector of the symmetric `dim × dim` matrix `s` for its
/// eigenvalue `l` (simple): the largest cross product of two rows of
/// `s − l I` in 3D, the larger row normal in 2D.
fn eigenvector(s: &[[f64; 3]; 3], l: f64, dim: usize) -> Option<[f64; 3]> {
    let mut r = *s;
    for (k, row) in r.iter_mut().enumerate().take(dim) {
        row[k] -= l;
    }
    let v = if dim == 2 {
        let (a, b) = ([-r[0][1], r[0][0], 0.0], [r[1][1], -r[1][0], 0.0]);
        let n = |v: &[f64; 3]| v[0] * v[0] + v[1] * v[1];
        if n(&a) >= n(&b) {
            a
        } else {
            b
        }
    } else {
        let cross = |a: &[f64; 3], b: &[f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let n = |v: &[f64; 3]| v.iter().map(|x| x * x).sum::<f64>();
        [
            cross(&r[0], &r[1]),
            cross(&r[0], &r[2]),
            cross(&r[1], &r[2]),
        ]
        .into_iter()
        .max_by(|a, b| n(a).total_cmp(&n(b)))?
    };
    let len = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    (len.is_finite() && len > 0.0).then(|| v.map(|x| x / len))
}

/// The symmetric part of a moment matrix `M`, scaled by its largest
/// absolute entry, and its eigenvalues (descending).
struct SymSpectrum<V> {
    s: [[f64; 3]; 3],
    ev: [f64; 3],
    scale: f64,
    _v: std::marker::PhantomData<V>,
}

impl<V: FtleVector> SymSpectrum<V> {
    fn of(m: &V::Matrix) -> Option<Self> {
        let dim = V::DIM;
        let scale = V::max_abs(m);
        if !(scale.is_finite() && scale > 0.0) {
            return None;
        }
        let mut s = [[0.0; 3]; 3];
        for (r, row) in s.iter_mut().enumerate().take(dim) {
            for (col, x) in row.iter_mut().enumerate().take(dim) {
                *x = 0.5 * (m.entry(r, col) + m.entry(col, r)) / scale;
            }
        }
        let ev = if dim == 2 {
            let [a, b] = crate::linalg::sym_eigenvalues_2x2(s[0][0], s[0][1], s[1][1]);
            [a, b, b]
        } else {
            crate::linalg::sym_eigenvalues_3x3(s)
        };
        Some(Self {
            s,
            ev,
            scale,
            _v: std::marker::PhantomData,
        })
    }
}

/// `u uᵀ` of a unit vector given by components.
fn projector<V: Vector>(u: &[f64; 3]) -> V::Matrix {
    let mut v = V::ZERO;
    for (k, x) in u.iter().enumerate().take(V::DIM) {
        v.set(k, *x);
    }
    v.outer(v)
}

/// The interval gradient of a neighbourhood that has collapsed onto a line
/// or a plane (`M` ill-conditioned: a tracer on a wall whose neighbours have
/// been drawn away from it, or squeezed into a filament). Along the resolved
/// eigendirections of `M` (eigenvalues ≥ `λ_max / max_cond`) the map is seen
/// and `D = B M⁺` there, `M⁺` the inverse on that subspace (exact for a
/// linear map: `B = D M`). The `k` unresolved directions cannot be seen by
/// any neighbour; they are completed as `α P_n` (`P_n` the projector on
/// them) with `α^k det(B M⁺ + P_n) = 1`: the interval preserves volume
/// (incompressible tracers; SPH's density varies by about 1%). In a
/// collapsing region this is what carries the stretching across the
/// filament: the forward FTLE⁽⁺⁾ of a tracer whose neighbours have all
/// left it lies in exactly that direction. `None` when no direction is
/// resolved or the completion is not finite and positive.
fn completed<V: FtleVector>(
    spectrum: &SymSpectrum<V>,
    m: &V::Matrix,
    b: &V::Matrix,
    max_cond: f64,
) -> Option<V::Matrix> {
    let dim = V::DIM;
    let SymSpectrum {
        s, ev, scale: sc, ..
    } = *spectrum;
    let floor = ev[0] / max_cond;
    if !(ev[0] > 0.0) {
        return None;
    }
    let resolved = ev.iter().take(dim).filter(|&&l| l >= floor).count();
    let k = dim - resolved;
    if k == 0 {
        return None;
    }
    // P_n from the simple eigenvalue at either end of the spectrum.
    let p_n = if k == 1 {
        projector::<V>(&eigenvector(&s, ev[dim - 1], dim)?)
    } else if resolved == 1 {
        V::Matrix::IDENTITY - projector::<V>(&eigenvector(&s, ev[0], dim)?)
    } else {
        return None;
    };
    let p_r = V::Matrix::IDENTITY - p_n;
    let mn = *m * (1.0 / sc);
    let m_plus = p_r.mul_mat(&(mn + p_n * ev[0]).inverse()).mul_mat(&p_r) * (1.0 / sc);
    let a = b.mul_mat(&m_plus);
    let det = (a + p_n).determinant();
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let alpha = det.powf(-1.0 / k as f64);
    let d = a + p_n * alpha;
    d.is_finite_mat().then_some(d)
}

/// One particle's composed gradient `G = ∂X/∂x`, stored as `(G / s, ln s)`
/// with `s` the largest absolute entry of `G`, so that `e^{λT}` never
/// overflows; with the count of factors that were not `Valid`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Product<M> {
    g: M,
    ln_scale: f64,
    degraded: u32,
    worst: Validity,
}

impl<M: Copy> Product<M> {
    /// Intervals since the start of this product whose gradient was not `Valid`.
    pub fn degraded(&self) -> u32 {
        self.degraded
    }

    /// The worst validity among its factors (`Valid` when none was degraded;
    /// `NonFinite` when a product itself broke down).
    pub fn worst(&self) -> Validity {
        self.worst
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
        worst: Validity::Valid,
    }
}

/// The worse of two validities (the higher code).
fn worse(a: Validity, b: Validity) -> Validity {
    if b.code() > a.code() {
        b
    } else {
        a
    }
}

/// `G · D`. A singular or non-finite product has lost its reference and
/// starts again at `I` (counted as degraded).
pub fn times<V: FtleVector>(
    p: &Product<V::Matrix>,
    d: &IntervalGradient<V::Matrix>,
) -> Product<V::Matrix> {
    rescaled::<V>(p.g.mul_mat(&d.d), p, d)
}

/// `D · G`: the forward composition `F(t_a → t_{k+1}) = F_k · F(t_a → t_k)`,
/// each factor a [`forward_factor`]. As [`times`] otherwise.
pub fn left_times<V: FtleVector>(
    d: &IntervalGradient<V::Matrix>,
    p: &Product<V::Matrix>,
) -> Product<V::Matrix> {
    rescaled::<V>(d.d.mul_mat(&p.g), p, d)
}

/// The product `q` (of `p`'s scaled matrix and `d`) in scaled form.
#[inline]
fn rescaled<V: FtleVector>(
    q: V::Matrix,
    p: &Product<V::Matrix>,
    d: &IntervalGradient<V::Matrix>,
) -> Product<V::Matrix> {
    let degraded = p.degraded + u32::from(d.validity != Validity::Valid);
    scaled::<V>(q, p.ln_scale, degraded, worse(p.worst, d.validity))
}

/// `e^ln_base · q` in scaled form (`q` divided by its largest entry, whose
/// log joins `ln_base`); a `q` that is zero or not finite, or a base that is
/// not finite, gives a degraded identity marked `NonFinite`.
#[inline]
fn scaled<V: FtleVector>(
    q: V::Matrix,
    ln_base: f64,
    degraded: u32,
    worst: Validity,
) -> Product<V::Matrix> {
    let s = V::max_abs(&q);
    if ln_base.is_finite() && s.is_finite() && s > 0.0 {
        Product {
            g: q * (1.0 / s),
            ln_scale: ln_base + s.ln(),
            degraded,
            worst,
        }
    } else {
        Product {
            degraded: degraded + 1,
            worst: Validity::NonFinite,
            ..identity::<V>()
        }
    }
}

/// The forward factor of an interval, `F = ∂x_now/∂x_earlier = D⁻¹`, from
/// its backward gradient `D = ∂x_earlier/∂x_now` ([`IntervalGradients`]),
/// for FTLE⁽⁺⁾ by composition: `F(t_k → t_{k+L}) = F_{k+L−1} ⋯ F_k`, each
/// `F_j` the inverse of the gradient of the interval after frame `j`, taken
/// at the same particle. The inverse is exact for a linear map, as `D` is.
/// Guarded: a `D` whose Frobenius condition exceeds `max_condition`
/// ([`FtleParams::max_condition`], 1e3 by default: a stretch of ~30 within
/// one output interval, where no interval estimate is trustworthy), or whose
/// inverse is not finite, gives the identity marked
/// [`Validity::IllConditioned`] (so the product counts it as degraded,
/// rather than taking a near-singular `D` to a huge stretch); a `D` that
/// carried no information (identity, not `Valid`) stays so with its flag;
/// an ill-conditioned but invertible `D` is inverted and keeps its flag.
pub fn forward_factor<V: FtleVector>(
    d: &IntervalGradient<V::Matrix>,
    max_condition: f64,
) -> IntervalGradient<V::Matrix> {
    let id = V::Matrix::IDENTITY;
    if matches!(
        d.validity,
        Validity::Isolated | Validity::NoPartner | Validity::NonFinite
    ) {
        return none(d.validity, id);
    }
    if condition_frobenius::<V>(&d.d) <= max_condition {
        let f = d.d.inverse();
        if f.is_finite_mat() {
            return IntervalGradient {
                d: f,
                validity: d.validity,
            };
        }
    }
    none(Validity::IllConditioned, id)
}

/// [`forward_factor`] of every interval gradient of a frame.
pub fn forward_factors<V: FtleVector>(
    d: &[IntervalGradient<V::Matrix>],
    max_condition: f64,
) -> Vec<IntervalGradient<V::Matrix>> {
    d.par_iter()
        .map(|d| forward_factor::<V>(d, max_condition))
        .collect()
}

/// The mean of the products `ps` (equal weights), `None` when empty: the
/// gradient of the centre of equal masses is the mean of their gradients,
/// so a mother's forward gradient across a split into `2^D` equal daughters
/// is the mean of theirs (the daemon's FTLE⁽⁺⁾ across a split). One product
/// is returned unchanged. Degraded counts and the worst validity are the
/// worst of the members; a mean that cancels to zero or overflows is a
/// degraded identity marked `NonFinite`.
pub fn mean<V: FtleVector>(ps: &[Product<V::Matrix>]) -> Option<Product<V::Matrix>> {
    match ps {
        [] => return None,
        [p] => return Some(*p),
        _ => {}
    }
    let top = ps
        .iter()
        .map(|p| p.ln_scale)
        .fold(f64::NEG_INFINITY, f64::max);
    let degraded = ps.iter().map(|p| p.degraded).max().unwrap_or(0);
    let worst = ps.iter().fold(Validity::Valid, |w, p| worse(w, p.worst));
    let mut g = V::Matrix::ZERO;
    for p in ps {
        g += p.g * (p.ln_scale - top).exp();
    }
    let g = g * (1.0 / ps.len() as f64);
    Some(scaled::<V>(g, top, degraded, worst))
}

/// `λ⁻ |T| = max(0, ln σ_max(G))`; for a forward product `F` ([`left_times`])
/// the same, `λ⁺ T = max(0, ln σ_max(F))`.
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

    /// `G_i ← F_i · G_i` for every particle (`f` in the same order): the
    /// forward composition, with `f` the [`forward_factors`] of the newest
    /// interval, so that after frames `1..=L` each product is `F(t_0 → t_L)`
    /// of the particles of frame 0 and [`ComposedGradients::lambda_t`] is
    /// `λ⁺ T`.
    pub fn push_left(&mut self, f: &[IntervalGradient<V::Matrix>]) {
        assert_eq!(f.len(), self.p.len(), "one interval factor per particle");
        self.p
            .par_iter_mut()
            .zip(f.par_iter())
            .for_each(|(p, f)| *p = left_times::<V>(f, p));
    }

    /// The products of the next frame, whose particle set may differ:
    /// particle `i` of that frame continues the product of
    /// `origin[i].index()` of this one (itself, or for a split daughter its
    /// mother) times `d[i]`, or starts at `G = I` ([`Origin::New`]: created,
    /// or its reference reset by eq. 19).
    pub fn advance(&self, origin: &[Origin<V>], d: &[IntervalGradient<V::Matrix>]) -> Self {
        assert_eq!(d.len(), origin.len(), "one interval gradient per particle");
        let p = origin
            .par_iter()
            .zip(d.par_iter())
            .map(
                |(o, d)| match o.index().and_then(|j| self.p.get(j as usize)) {
                    Some(p) => times::<V>(p, d),
                    None => identity::<V>(),
                },
            )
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
