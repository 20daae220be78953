//! LCS ridges as curves (2D): the height ridges of an FTLE field given on
//! particles, linked into polylines.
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
//! Cost: one neighbour grid and two neighbour passes, O(N); linking visits
//! each ridge point's neighbourhood a bounded number of times.

use crate::linalg::condition_frobenius;
use glam::{DMat2, DVec2};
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
        return Ok(Vec::new());
    }
    finite.sort_by(f64::total_cmp);
    let k = ((params.quantile * (finite.len() - 1) as f64).round() as usize).min(finite.len() - 1);
    let threshold = finite[k];
    // A flat field has no ridge: its curvature is round-off, whose sign is
    // chance (the FTLE of a linear flow is uniform to ~1e-15; without this,
    // `ftle/tests/ridges_saddle.rs` found 370 ridge points on one).
    let (lo, hi) = (finite[0], finite[finite.len() - 1]);
    if hi - lo <= FLAT * lo.abs().max(hi.abs()) {
        return Ok(Vec::new());
    }

    let kernel = WendlandC2::for_dim::<DVec2>(params.h);
    let mut grid = NeighborGrid::<DVec2>::new(2.0 * params.h, Periodicity::NONE);
    grid.rebuild(pos);
    let ok = |j: usize| value[j].is_finite() && pos[j].is_finite_vec() && volume[j] > 0.0;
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
    let raw = value;
    let value = &smooth[..];
    // Renormalisation matrices and gradients.
    let mut l = vec![None::<DMat2>; n];
    let mut g = vec![DVec2::NAN; n];
    for i in (0..n).filter(|&i| ok(i)) {
        let (mut m, mut b) = (DMat2::ZERO, DVec2::ZERO);
        grid.for_each_neighbor(pos, i, |j, xij, r2| {
            if r2 == 0.0 || !ok(j) {
                return;
            }
            let gw = xij * (kernel.dw_over_r(r2.sqrt()) * volume[j]);
            m += (-xij).outer(gw);
            b += gw * (value[j] - value[i]);
        });
        if m.is_finite_mat() && m.determinant() != 0.0 && condition_frobenius::<DVec2>(&m) < 1e6 {
            let li = m.inverse();
            l[i] = Some(li);
            // g = (Σ Δσ ∇W ΔV)ᵀ M⁻¹, i.e. g_c = Σ_r b_r (M⁻¹)_{rc}.
            g[i] = li.transpose() * b;
        }
    }
    let mut points = Vec::new();
    for i in 0..n {
        let Some(li) = l[i] else { continue };
        if raw[i] < threshold || !g[i].is_finite() {
            continue;
        }
        let mut b = DMat2::ZERO;
        let mut complete = true;
        grid.for_each_neighbor(pos, i, |j, xij, r2| {
            if r2 == 0.0 || !ok(j) {
                return;
            }
            if !g[j].is_finite() {
                complete = false;
                return;
            }
            let gw = xij * (kernel.dw_over_r(r2.sqrt()) * volume[j]);
            b += (g[j] - g[i]).outer(gw);
        });
        if !complete {
            continue;
        }
        // Row r of H: ∂g_r/∂x = (row r of B) M⁻¹; symmetrised.
        let hm = b * li;
        let (a, c) = (hm.x_axis.x, hm.y_axis.y);
        let off = 0.5 * (hm.y_axis.x + hm.x_axis.y);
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
        let s = -g[i].dot(nv) / mu_n;
        let spacing = volume[i].sqrt();
        if s.is_finite() && s.abs() <= spacing {
            points.push(RidgePoint {
                p: pos[i] + nv * s,
                t: DVec2::new(-nv.y, nv.x),
                value: raw[i],
                s: s.abs() / spacing,
                spacing,
            });
        }
    }
    Ok(link(
        one_per_crossing(points),
        2.0 * params.h,
        params.min_points,
    ))
}

/// A field whose values span at most this fraction of their magnitude is
/// flat: no ridges.
const FLAT: f64 = 1e-9;

/// Of ridge points closer than half a spacing to each other, the one whose
/// particle is nearest its crest (smallest `s`; ties by input order).
fn one_per_crossing(mut points: Vec<RidgePoint>) -> Vec<RidgePoint> {
    if points.is_empty() {
        return points;
    }
    points.sort_by(|a, b| a.s.total_cmp(&b.s));
    let radius = points.iter().map(|r| r.spacing).fold(0.0f64, f64::max);
    let mut grid = NeighborGrid::<DVec2>::new(radius, Periodicity::NONE);
    let pos: Vec<DVec2> = points.iter().map(|r| r.p).collect();
    grid.rebuild(&pos);
    let mut kept = vec![false; points.len()];
    for i in 0..points.len() {
        let half = 0.5 * points[i].spacing;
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
