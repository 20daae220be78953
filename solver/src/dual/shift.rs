//! The dual scheme's sums over the pair list at the current positions: the
//! shift vectors, and the ambient pressure's gradient sums.

use super::pairs::{offset, Pair};
use crate::stages::NEAR_SURFACE_LAMBDA;
use sph_core::Vector;

/// The constants of one advection step's shift vectors.
#[derive(Clone, Copy, Debug)]
pub(super) struct ShiftCx {
    /// −A h U δt (0 without shifting).
    pub(super) coeff: f64,
    pub(super) kernel: sph_core::WendlandC2,
    /// 1 / W(Δx).
    pub(super) inv_wdx: f64,
    /// The cap on |δr|: 0.1 Δx.
    pub(super) cap: f64,
    pub(super) periodic: sph_core::Periodicity,
    /// Whether the scene detects a free surface (else no particle is
    /// flagged and the shift is never made tangential).
    pub(super) surface: bool,
}

/// The shift vector of fluid particle `i` over its `row` of pairs at the
/// current positions: the formula of
/// [`crate::stages::shift_vectors_over`] with the free-surface correction
/// (tangential only on surface particles and those with
/// λ < [`NEAR_SURFACE_LAMBDA`]) and the 0.1 Δx cap. It is this scheme's
/// hottest loop (30–35% of a run), so it works in blocks of pairs, shares W
/// and W'/r, multiplies by 1/W(Δx) and scales x_ij once: the same sum to
/// round-off, not bit for bit.
#[inline]
pub(super) fn shift_of<V: Vector>(
    i: usize,
    row: &[Pair],
    (pos, vol, flags, normal, lambda): (&[V], &[f64], &[u32], &[V], &[f64]),
    sh: &ShiftCx,
) -> V {
    let kernel = &sh.kernel;
    // The factors W'/r (1 + 0.2 q⁴) V_j (pairs that moved out of the
    // support get W = W' = 0).
    let gc = blocked_sum(i, row, (pos, vol), &sh.periodic, |r2| {
        shift_factor(kernel.w_and_dw_over_r_sq(r2), sh.inv_wdx)
    });
    finish_shift(i, gc, (flags, normal, lambda), sh)
}

/// The shift's pair factor W'/r (1 + 0.2 q⁴), q = W / W(Δx), of a pair's
/// (W, W'/r).
#[inline(always)]
fn shift_factor((w, fw): (f64, f64), inv_wdx: f64) -> f64 {
    let q = w * inv_wdx;
    let q2 = q * q;
    fw * (1.0 + 0.2 * q2 * q2)
}

/// The shift vector of particle `i` from its sum Σ x_ij factor V_j: scaled,
/// tangential on the free surface, capped.
#[inline(always)]
fn finish_shift<V: Vector>(
    i: usize,
    gc: V,
    (flags, normal, lambda): (&[u32], &[V], &[f64]),
    sh: &ShiftCx,
) -> V {
    let mut dr = gc * sh.coeff;
    if sh.surface
        && (flags[i] & sph_core::frame::flags::FREE_SURFACE != 0 || lambda[i] < NEAR_SURFACE_LAMBDA)
    {
        let nr = normal[i];
        dr -= nr * dr.dot(nr);
    }
    let l = dr.length();
    if l > sh.cap {
        dr = dr * (sh.cap / l);
    }
    dr
}

/// The continuity pass's sums of fluid particle `i` with moving pairs
/// (x_ij and W'/r at the current positions `pos`), and its next shift
/// vector, in one walk of its `row`: both need the same x_ij and kernel
/// factors, so each pair's square root and kernel polynomial are taken
/// once, in blocks as in [`shift_of`]. Returns (Σ u_ij·∇W_ij V_j, the
/// δ-term's −Σ ψ_ij W'/r V_j, the shift vector), bit for bit the separate
/// continuity loop's sums and [`shift_of`]'s vector (the same products in
/// the same order).
#[inline]
#[allow(clippy::too_many_arguments)]
pub(super) fn moving_continuity_and_shift<V: Vector, const DELTA: bool>(
    i: usize,
    n: usize,
    row: &[Pair],
    (pos, vol, flags, normal, lambda): (&[V], &[f64], &[u32], &[V], &[f64]),
    (vel, rho, grad_rho): (&[V], &[f64], &[V]),
    sh: &ShiftCx,
) -> (f64, f64, V) {
    let kernel = &sh.kernel;
    let per = &sh.periodic;
    let periodic = !per.is_none();
    let (xi, ui, rhoi) = (pos[i], vel[i], rho[i]);
    let gri = if DELTA { grad_rho[i] } else { V::ZERO };
    let (mut div, mut diff, mut gc) = (0.0, 0.0, V::ZERO);
    const BLOCK: usize = 64;
    let mut xij = [V::ZERO; BLOCK];
    let mut r2 = [0.0f64; BLOCK];
    let mut fws = [0.0f64; BLOCK];
    let mut fac = [0.0f64; BLOCK];
    for block in row.chunks(BLOCK) {
        let m = block.len();
        for (k, e) in block.iter().enumerate() {
            let d = offset(per, periodic, xi, pos[e.j as usize]);
            xij[k] = d;
            r2[k] = d.length_squared();
        }
        for k in 0..m {
            let wf = kernel.w_and_dw_over_r_sq(r2[k]);
            fws[k] = wf.1;
            fac[k] = shift_factor(wf, sh.inv_wdx);
        }
        for (k, e) in block.iter().enumerate() {
            let j = e.j as usize;
            let (d, fw, vj) = (xij[k], fws[k], vol[j]);
            div += (ui - vel[j]).dot(d * fw) * vj;
            if DELTA {
                let grj = if j < n { grad_rho[j] } else { gri };
                let psi = 2.0 * (rho[j] - rhoi) + (gri + grj).dot(d);
                diff -= psi * fw * vj;
            }
            gc += d * (vj * fac[k]);
        }
    }
    (div, diff, finish_shift(i, gc, (flags, normal, lambda), sh))
}

/// Σ_j ∇W_ij V_j of fluid particle `i` over its `row` of pairs at the
/// positions `pos` (the ambient pressure's share of the momentum sum, see
/// [`super::DualStepper`]'s `momentum`): pairs that moved out of the support
/// add nothing.
#[inline]
pub(super) fn gradient_sum<V: Vector>(
    i: usize,
    row: &[Pair],
    (pos, vol): (&[V], &[f64]),
    kernel: &sph_core::WendlandC2,
    per: &sph_core::Periodicity,
) -> V {
    blocked_sum(i, row, (pos, vol), per, |r2| {
        kernel.w_and_dw_over_r_sq(r2).1
    })
}

/// Σ_j x_ij V_j factor(r²_ij) of fluid particle `i` over its `row` of pairs
/// at the positions `pos`, in blocks of pairs: gather x_ij, r² and V_j, then
/// the factors over plain arrays without a branch, which vectorises, then
/// the sum in pair order.
#[inline(always)]
fn blocked_sum<V: Vector>(
    i: usize,
    row: &[Pair],
    (pos, vol): (&[V], &[f64]),
    per: &sph_core::Periodicity,
    factor: impl Fn(f64) -> f64,
) -> V {
    let periodic = !per.is_none();
    let xi = pos[i];
    let mut g = V::ZERO;
    const BLOCK: usize = 64;
    let mut xij = [V::ZERO; BLOCK];
    let mut r2 = [0.0f64; BLOCK];
    let mut fac = [0.0f64; BLOCK];
    for block in row.chunks(BLOCK) {
        let m = block.len();
        for (k, e) in block.iter().enumerate() {
            let j = e.j as usize;
            let d = offset(per, periodic, xi, pos[j]);
            xij[k] = d;
            r2[k] = d.length_squared();
            fac[k] = vol[j];
        }
        for (f, &r2) in fac[..m].iter_mut().zip(&r2[..m]) {
            *f *= factor(r2);
        }
        for (d, &f) in xij[..m].iter().zip(&fac[..m]) {
            g += *d * f;
        }
    }
    g
}
