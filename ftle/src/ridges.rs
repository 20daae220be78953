//! LCS ridges: the height ridges of an FTLE field given on particles, as
//! polylines in 2D and as surface points with normals in 3D.
//!
//! 0. **Smoothing.** `smoothing` passes of the Shepard kernel average over
//!    2h (default one): particle FTLE is noisy at the particle scale and the
//!    Hessian would amplify that by 1/Δx². The threshold is taken on the
//!    values as given; the ridge test on the smoothed field.
//! 1. **Derivatives on the particles.** The gradient `g_i` and the Hessian
//!    `H_i` of the field σ come from the renormalised kernel derivative
//!    (the operator's own estimate): `g_i = Σ (σ_j − σ_i) ∇W_ij ΔV_j · L_i`,
//!    then `H_i` the same operator applied to `g` and symmetrised
//!    (`L_i = M_i⁻¹`, `M_i = Σ (x_j − x_i) ⊗ ∇W_ij ΔV_j`). Both are exact for a
//!    linear field; `H` is exact for a quadratic one up to the error of `g`.
//! 2. **The ridge test** (second-derivative test of a height ridge): with
//!    `n` the eigenvector of `H` of the most negative eigenvalue `μ_n`, the
//!    particle is a ridge particle when σ is above the threshold, `μ_n < 0`
//!    and `|μ_n| ≥ |μ_t|` (curved more across than along), and the maximum
//!    of σ along `n` in the quadratic model, at `s = −(g·n)/μ_n`, lies
//!    within one particle spacing (`|s| ≤ ΔV^{1/2}`): between the particle
//!    and its neighbour across the ridge. Its ridge point is `x_i + s n`, on
//!    the ridge rather than on the particle.
//! 2b. **One point per crossing.** A ridge that runs between two particle
//!    columns is seen from both (each places the crest about half a spacing
//!    away, on the other's side: a crest sharper than the spacing is seen
//!    further off than it is). Candidates are taken in order of |s| (the
//!    nearest particle first), and one within half a spacing of a point
//!    already taken is dropped. With half a spacing as the only allowance,
//!    such a ridge gave no point at all (the steady double gyre's
//!    separatrix between columns, `ftle/tests/ridges_double_gyre.rs`).
//! 3. **Linking.** From the strongest unvisited ridge point, a polyline grows
//!    both ways along the ridge tangent `t ⊥ n`: the next point is the
//!    nearest unvisited ridge point within the link radius (`2h`) that lies
//!    ahead (`(p − q)·t > 0`) within 45° of the tangent. Polylines with fewer
//!    than `min_points` points are dropped. A flat field (values within
//!    1e-9 of each other, relative) has no ridges.
//!
//! 4. **In 3D** ([`extract_surface`]) a ridge is a surface: the same test
//!    with `μ_n` the most negative of three eigenvalues, curved more across
//!    than along either tangent (`|μ_n| ≥ |μ_t1|, |μ_t2|`), the crest point
//!    `x_i + s n` within one spacing (`ΔV^{1/3}`), one per crossing as in 2b.
//!    The result is a point set with the surface's normal `n` at each point
//!    (no linking, no triangles): what ParaView draws as oriented points or
//!    meshes with its surface-reconstruction filters.
//!
//! Cost: one neighbour grid and two neighbour passes, O(N); linking visits
//! each ridge point's neighbourhood a bounded number of times.

use crate::linalg::{condition_frobenius, FtleVector};
use glam::{DMat3, DVec2, DVec3};
use sph_core::{Matrix, NeighborGrid, Periodicity, Vector, WendlandC2};

/// Settings of [`extract`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RidgeParams {
    /// Smoothing length of the derivative estimates (the kernel support is 2h).
    pub h: f64,
    /// Only particles whose value is at least this quantile of the finite
    /// values (0–1; the "above a percentile threshold") can be ridge
    /// particles.
    pub quantile: f64,
    /// Polylines with fewer points are dropped.
    pub min_points: usize,
    /// Passes of kernel (Shepard) smoothing of the field before it is
    /// differentiated: particle FTLE is noisy at the particle scale, and the
    /// Hessian amplifies that noise by 1/Δx².
    pub smoothing: usize,
}

impl RidgeParams {
    /// Quantile 0.9, polylines of at least 5 points.
    pub fn new(h: f64) -> Self {
        Self {
            h,
            quantile: 0.9,
            min_points: 5,
            smoothing: 1,
        }
    }
}

/// One ridge: points along it and the field's value at each (the value of
/// the particle the point came from).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Polyline {
    /// Points, in order along the ridge.
    pub points: Vec<DVec2>,
    /// The field at each point.
    pub values: Vec<f64>,
}

/// Why ridges cannot be extracted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RidgeError {
    /// Positions, values and volumes differ in length.
    #[error("{what}: {found} entries, expected {expected}")]
    LengthMismatch {
        /// Which slice.
        what: &'static str,
        /// Number of positions.
        expected: usize,
        /// Its length.
        found: usize,
    },
    /// A setting is out of range.
    #[error("{0}")]
    Params(String),
}

/// A particle that passed the ridge test.
#[derive(Clone, Copy, Debug)]
struct RidgePoint {
    p: DVec2,
    t: DVec2,
    value: f64,
    /// Distance from the particle along `n`, over the particle spacing.
    s: f64,
    /// The particle spacing `ΔV^{1/2}`.
    spacing: f64,
}

/// The ridges of `value` (NaN: no value, never a ridge) given on particles
/// at `pos` with volumes `volume`.
pub fn extract(
    pos: &[DVec2],
    value: &[f64],
    volume: &[f64],
    params: &RidgeParams,
) -> Result<Vec<Polyline>, RidgeError> {
    let n = pos.len();
    let Some(threshold) = threshold(n, value, volume, params)? else {
        return Ok(Vec::new());
    };
    let d = Derivatives::new(pos, value, volume, params);
    let mut points = Vec::new();
    for i in 0..n {
        if value[i] < threshold {
            continue;
        }
        // Symmetric already (`Derivatives::hessian`).
        let Some(hm) = d.hessian(pos, i) else {
            continue;
        };
        let (a, c, off) = (hm.x_axis.x, hm.y_axis.y, hm.y_axis.x);
        let [mu_n, mu_t] = crate::linalg::sym_eigenvalues_2x2(a, off, c);
        let (mu_n, mu_t) = if mu_n <= mu_t {
            (mu_n, mu_t)
        } else {
            (mu_t, mu_n)
        };
        if !(mu_n < 0.0 && mu_n.abs() >= mu_t.abs()) {
            continue;
        }
        // Eigenvector of μ_n: (off, μ_n − a) or (μ_n − c, off), whichever is longer.
        let v1 = DVec2::new(off, mu_n - a);
        let v2 = DVec2::new(mu_n - c, off);
        let nv = if v1.length_squared() >= v2.length_squared() {
            v1
        } else {
            v2
        };
        let nv = if nv.length_squared() > 0.0 {
            nv.normalize()
        } else if a <= c {
            DVec2::X
        } else {
            DVec2::Y
        };
        let s = -d.g[i].dot(nv) / mu_n;
        let spacing = volume[i].sqrt();
        if s.is_finite() && s.abs() <= spacing {
            points.push(RidgePoint {
                p: pos[i] + nv * s,
                t: DVec2::new(-nv.y, nv.x),
                value: value[i],
                s: s.abs() / spacing,
                spacing,
            });
        }
    }
    Ok(link(
        one_per_crossing(points, |r: &RidgePoint| (r.p, r.s, r.spacing)),
        2.0 * params.h,
        params.min_points,
    ))
}

/// One point of a ridge surface (3D): on the crest, with the surface's unit
/// normal (the direction across the ridge; its sign is arbitrary).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The point on the crest.
    pub p: DVec3,
    /// The unit normal of the ridge surface at `p`.
    pub normal: DVec3,
    /// The field's value (of the particle the point came from).
    pub value: f64,
}

/// The ridge surfaces of `value` in 3D (NaN: no value, never a ridge) as
/// points with normals, one per particle crossing (module doc, step 4).
pub fn extract_surface(
    pos: &[DVec3],
    value: &[f64],
    volume: &[f64],
    params: &RidgeParams,
) -> Result<Vec<SurfacePoint>, RidgeError> {
    let n = pos.len();
    let Some(threshold) = threshold(n, value, volume, params)? else {
        return Ok(Vec::new());
    };
    let d = Derivatives::new(pos, value, volume, params);
    let mut points: Vec<(SurfacePoint, f64, f64)> = Vec::new();
    for i in 0..n {
        if value[i] < threshold {
            continue;
        }
        let Some(hm) = d.hessian(pos, i) else {
            continue;
        };
        let m = [0, 1, 2].map(|r| [0, 1, 2].map(|c| sph_core::Matrix::entry(&hm, r, c)));
        let [mu_a, mu_b, mu_n] = crate::linalg::sym_eigenvalues_3x3(m);
        // Curved down across, more than along either tangent.
        if !(mu_n < 0.0 && mu_n.abs() >= mu_a.abs().max(mu_b.abs())) {
            continue;
        }
        let Some(nv) = eigenvector_3x3(&hm, mu_n) else {
            continue;
        };
        let s = -d.g[i].dot(nv) / mu_n;
        let spacing = volume[i].cbrt();
        if s.is_finite() && s.abs() <= spacing {
            points.push((
                SurfacePoint {
                    p: pos[i] + nv * s,
                    normal: nv,
                    value: value[i],
                },
                s.abs() / spacing,
                spacing,
            ));
        }
    }
    let kept = one_per_crossing(points, |(q, s, spacing)| (q.p, *s, *spacing));
    Ok(kept.into_iter().map(|(q, _, _)| q).collect())
}

/// Unit eigenvector of the symmetric `h` for its eigenvalue `mu`: the
/// longest cross product of two rows of `h − mu I`; `None` when all are
/// zero (a repeated eigenvalue: no single direction across).
fn eigenvector_3x3(h: &DMat3, mu: f64) -> Option<DVec3> {
    let r = |k: usize| {
        let mut v = h.row(k);
        v[k] -= mu;
        v
    };
    let (r0, r1, r2) = (r(0), r(1), r(2));
    let v = [r0.cross(r1), r0.cross(r2), r1.cross(r2)]
        .into_iter()
        .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))?;
    let scale = h.to_cols_array().iter().fold(0.0f64, |m, x| m.max(x.abs()));
    (v.length_squared() > (1e-12 * scale * scale).powi(2)).then(|| v.normalize())
}

/// Check the inputs of an extraction and give the value threshold (the
/// `quantile` of the finite values); `None` when there is nothing to
/// extract: no finite value, or a flat field.
fn threshold(
    n: usize,
    value: &[f64],
    volume: &[f64],
    params: &RidgeParams,
) -> Result<Option<f64>, RidgeError> {
    for (what, len) in [("values", value.len()), ("volumes", volume.len())] {
        if len != n {
            return Err(RidgeError::LengthMismatch {
                what,
                expected: n,
                found: len,
            });
        }
    }
    if !(params.h.is_finite() && params.h > 0.0) {
        return Err(RidgeError::Params(format!(
            "the smoothing length {} is not a positive length",
            params.h
        )));
    }
    if !(0.0..=1.0).contains(&params.quantile) {
        return Err(RidgeError::Params(format!(
            "the quantile {} is not between 0 and 1",
            params.quantile
        )));
    }
    let mut finite: Vec<f64> = value.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return Ok(None);
    }
    finite.sort_by(f64::total_cmp);
    let k = ((params.quantile * (finite.len() - 1) as f64).round() as usize).min(finite.len() - 1);
    let threshold = finite[k];
    // A flat field has no ridge: its curvature is round-off, whose sign is
    // chance (the FTLE of a linear flow is uniform to ~1e-15; without this,
    // `ftle/tests/ridges_saddle.rs` found 370 ridge points on one).
    let (lo, hi) = (finite[0], finite[finite.len() - 1]);
    if hi - lo <= FLAT * lo.abs().max(hi.abs()) {
        return Ok(None);
    }
    Ok(Some(threshold))
}

/// A field whose values span at most this fraction of their magnitude is
/// flat: no ridges.
const FLAT: f64 = 1e-9;

/// The smoothed field and its renormalised gradient on the particles, the
/// first half of [`extract`] and [`extract_surface`] (module doc, steps 0
/// and 1).
struct Derivatives<'a, V: FtleVector> {
    grid: NeighborGrid<V>,
    kernel: WendlandC2,
    volume: &'a [f64],
    /// Particles with a finite value and position and a positive volume:
    /// the only ones that enter a sum.
    usable: Vec<bool>,
    /// `L_i = M_i⁻¹`, `None` where `M_i` is singular or ill-conditioned.
    l: Vec<Option<V::Matrix>>,
    /// `g_i`, NaN where `L_i` is `None`.
    g: Vec<V>,
}

impl<'a, V: FtleVector> Derivatives<'a, V> {
    fn new(pos: &[V], value: &[f64], volume: &'a [f64], params: &RidgeParams) -> Self {
        let n = pos.len();
        let kernel = WendlandC2::for_dim::<V>(params.h);
        let mut grid = NeighborGrid::<V>::new(2.0 * params.h, Periodicity::NONE);
        grid.rebuild(pos);
        let usable: Vec<bool> = (0..n)
            .map(|j| value[j].is_finite() && pos[j].is_finite_vec() && volume[j] > 0.0)
            .collect();
        let ok = |j: usize| usable[j];
        let mut smooth = value.to_vec();
        for _ in 0..params.smoothing {
            let prev = smooth.clone();
            for i in (0..n).filter(|&i| ok(i)) {
                let (mut sw, mut sv) = (
                    kernel.w(0.0) * volume[i],
                    kernel.w(0.0) * volume[i] * prev[i],
                );
                grid.for_each_neighbor(pos, i, |j, _, r2| {
                    if r2 == 0.0 || !ok(j) {
                        return;
                    }
                    let w = kernel.w(r2.sqrt()) * volume[j];
                    sw += w;
                    sv += w * prev[j];
                });
                smooth[i] = sv / sw;
            }
        }
        let mut l = vec![None::<V::Matrix>; n];
        let mut g = vec![V::splat(f64::NAN); n];
        for i in (0..n).filter(|&i| ok(i)) {
            let (mut m, mut b) = (V::Matrix::ZERO, V::ZERO);
            grid.for_each_neighbor(pos, i, |j, xij, r2| {
                if r2 == 0.0 || !ok(j) {
                    return;
                }
                let gw = xij * (kernel.dw_over_r(r2.sqrt()) * volume[j]);
                m += (-xij).outer(gw);
                b += gw * (smooth[j] - smooth[i]);
            });
            if m.is_finite_mat() && m.determinant() != 0.0 && condition_frobenius::<V>(&m) < 1e6 {
                let li = m.inverse();
                l[i] = Some(li);
                // g = (Σ Δσ ∇W ΔV)ᵀ M⁻¹, i.e. g_c = Σ_r b_r (M⁻¹)_{rc}.
                g[i] = li.transpose().mul_vec(b);
            }
        }
        Self {
            grid,
            kernel,
            volume,
            usable,
            l,
            g,
        }
    }

    /// The symmetrised Hessian `H_i` (the operator applied to `g`), `None`
    /// when `L_i` or a neighbour's gradient is missing.
    fn hessian(&self, pos: &[V], i: usize) -> Option<V::Matrix> {
        let li = self.l[i]?;
        let gi = self.g[i];
        if !gi.is_finite_vec() {
            return None;
        }
        let (usable, volume) = (&self.usable, self.volume);
        let mut b = V::Matrix::ZERO;
        let mut complete = true;
        self.grid.for_each_neighbor(pos, i, |j, xij, r2| {
            if r2 == 0.0 || !usable[j] {
                return;
            }
            if !self.g[j].is_finite_vec() {
                complete = false;
                return;
            }
            let gw = xij * (self.kernel.dw_over_r(r2.sqrt()) * volume[j]);
            b += (self.g[j] - gi).outer(gw);
        });
        if !complete {
            return None;
        }
        // Row r of H: ∂g_r/∂x = (row r of B) M⁻¹; symmetrised.
        let hm = b.mul_mat(&li);
        Some((hm + hm.transpose()) * 0.5)
    }
}

/// Of ridge points closer than half a spacing to each other, the one whose
/// particle is nearest its crest (smallest `s`; ties by input order).
/// `key(point)` is its position, `s` and spacing.
fn one_per_crossing<V: Vector, P>(mut points: Vec<P>, key: impl Fn(&P) -> (V, f64, f64)) -> Vec<P> {
    if points.is_empty() {
        return points;
    }
    points.sort_by(|a, b| key(a).1.total_cmp(&key(b).1));
    let radius = points.iter().map(|r| key(r).2).fold(0.0f64, f64::max);
    let mut grid = NeighborGrid::<V>::new(radius, Periodicity::NONE);
    let pos: Vec<V> = points.iter().map(|r| key(r).0).collect();
    grid.rebuild(&pos);
    let mut kept = vec![false; points.len()];
    for i in 0..points.len() {
        let half = 0.5 * key(&points[i]).2;
        let mut near = false;
        grid.for_each_near(&pos, pos[i], |j, _, r2| {
            if kept[j] && r2 < half * half {
                near = true;
            }
        });
        kept[i] = !near;
    }
    points
        .into_iter()
        .zip(kept)
        .filter_map(|(p, k)| k.then_some(p))
        .collect()
}

/// [`extract`] on frame records: positions padded to 3 components (z is
/// ignored), each particle's volume from `volume` where it is given and
/// positive, else `dx²` (a recording's FTLE frames carry no volume). What
/// the recorder, the live view and replay's pictures call.
pub fn extract_xy(
    pos: &[[f64; 3]],
    value: &[f64],
    volume: &[f64],
    dx: f64,
    params: &RidgeParams,
) -> Result<Vec<Polyline>, RidgeError> {
    let p: Vec<DVec2> = pos.iter().map(|q| DVec2::new(q[0], q[1])).collect();
    let v: Vec<f64> = (0..pos.len())
        .map(|i| {
            volume
                .get(i)
                .copied()
                .filter(|v| v.is_finite() && *v > 0.0)
                .unwrap_or(dx * dx)
        })
        .collect();
    extract(&p, value, &v, params)
}

/// Link ridge points into polylines (see the module doc).
fn link(points: Vec<RidgePoint>, radius: f64, min_points: usize) -> Vec<Polyline> {
    let pos: Vec<DVec2> = points.iter().map(|r| r.p).collect();
    let mut grid = NeighborGrid::<DVec2>::new(radius, Periodicity::NONE);
    grid.rebuild(&pos);
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| points[b].value.total_cmp(&points[a].value));
    let mut used = vec![false; points.len()];
    let cos45 = std::f64::consts::FRAC_1_SQRT_2;
    let mut out = Vec::new();
    for &start in &order {
        if used[start] {
            continue;
        }
        used[start] = true;
        let mut halves: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
        for (side, sign) in [(0usize, 1.0f64), (1, -1.0)] {
            let mut cur = start;
            let mut dir = points[start].t * sign;
            loop {
                let mut best: Option<(usize, f64)> = None;
                grid.for_each_neighbor(&pos, cur, |j, xij, r2| {
                    if used[j] || r2 == 0.0 {
                        return;
                    }
                    let d = -xij; // p_j − p_cur
                    let r = r2.sqrt();
                    if d.dot(dir) < cos45 * r {
                        return;
                    }
                    if best.is_none_or(|(_, rb)| r < rb) {
                        best = Some((j, r));
                    }
                });
                let Some((j, _)) = best else { break };
                used[j] = true;
                // Keep the tangent's orientation along the walk.
                let tj = points[j].t;
                dir = if tj.dot(dir) >= 0.0 { tj } else { -tj };
                halves[side].push(j);
                cur = j;
            }
        }
        let [fwd, back] = halves;
        let idx: Vec<usize> = back
            .into_iter()
            .rev()
            .chain(std::iter::once(start))
            .chain(fwd)
            .collect();
        if idx.len() >= min_points.max(2) {
            out.push(Polyline {
                points: idx.iter().map(|&k| points[k].p).collect(),
                values: idx.iter().map(|&k| points[k].value).collect(),
            });
        }
    }
    out
}
