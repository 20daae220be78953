//! Renormalisation: the kernel-gradient correction matrices, the renormalised
//! density gradient and, for free-surface detection, λ_min and the normal.

use super::{NeighbourWalk, Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use sph_core::{Matrix, Vector};

/// Condition-number bound of the renormalisation matrix; above it (near a free
/// surface, an isolated particle) the stage falls back to L = I.
pub const RENORM_COND_MAX: f64 = 1.0e3;

/// Smallest eigenvalue of L⁻¹ below which a particle counts as near the free
/// surface for the shifting correction (interior particles have λ ≈ 1).
pub const NEAR_SURFACE_LAMBDA: f64 = 0.9;

/// The renormalisation stage; `FREE_SURFACE` also computes λ and the normal.
#[derive(Clone, Copy, Debug)]
pub struct Renormalise<const FREE_SURFACE: bool>;

impl Renormalise<false> {
    /// The stage, monomorphised on whether free-surface data is needed.
    pub fn new<V: Vector>(free_surface: bool) -> Box<dyn Stage<V>> {
        if free_surface {
            Box::new(Renormalise::<true>)
        } else {
            Box::new(Renormalise::<false>)
        }
    }
}

impl<V: Vector, const FREE_SURFACE: bool> Stage<V> for Renormalise<FREE_SURFACE> {
    fn name(&self) -> &'static str {
        "renormalisation"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Renorm, Array::GradRho, Array::Lambda, Array::Normal]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        renormalise::<V, FREE_SURFACE>(f, cx.consts);
    }
}

/// Renormalisation pass: L_i = [Σ_j (x_j − x_i) ⊗ ∇_i W_ij ΔV_j]⁻¹ (guarded by
/// [`RENORM_COND_MAX`]) and the renormalised density gradient L_i Σ_j (ρ_j − ρ_i)
/// ∇_i W_ij ΔV_j; with `FREE_SURFACE`, also λ_min(L_i⁻¹) and the surface normal
/// n_i = −L_i Σ_j ∇_i W_ij ΔV_j / |·| (Marrone et al. 2010).
pub fn renormalise<V: Vector, const FREE_SURFACE: bool>(f: &mut Fields<V>, ctx: &Ctx<V>) {
    let n = f.n_fluid;
    let (pos, rho, vol, grid) = (&f.pos, &f.rho, &f.vol, &f.grid);
    let lanes = (
        &mut f.renorm[..n],
        &mut f.grad_rho[..n],
        &mut f.lambda[..n],
        &mut f.normal[..n],
    );
    renormalise_kernel::<V, FREE_SURFACE, _>((pos, rho, vol), grid, ctx, lanes);
}

/// [`renormalise`] over the neighbours `walk` names (the dual scheme's pair
/// list).
pub fn renormalise_over<V: Vector, const FREE_SURFACE: bool, G: NeighbourWalk<V>>(
    f: &mut Fields<V>,
    walk: &G,
    ctx: &Ctx<V>,
) {
    let n = f.n_fluid;
    let (pos, rho, vol) = (&f.pos, &f.rho, &f.vol);
    let lanes = (
        &mut f.renorm[..n],
        &mut f.grad_rho[..n],
        &mut f.lambda[..n],
        &mut f.normal[..n],
    );
    renormalise_kernel::<V, FREE_SURFACE, _>((pos, rho, vol), walk, ctx, lanes);
}

type RenormLanes<'a, V> = (
    &'a mut [<V as Vector>::Matrix],
    &'a mut [V],
    &'a mut [f64],
    &'a mut [V],
);

fn renormalise_kernel<V: Vector, const FREE_SURFACE: bool, G: NeighbourWalk<V>>(
    (pos, rho, vol): (&[V], &[f64], &[f64]),
    grid: &G,
    ctx: &Ctx<V>,
    lanes: RenormLanes<'_, V>,
) {
    let kernel = &ctx.kernel;
    par_for_each(lanes, |i, (l_out, g_out, lam_out, n_out)| {
        let mut m = V::Matrix::ZERO;
        let mut gr = V::ZERO;
        let mut gc = V::ZERO;
        let rhoi = rho[i];
        grid.walk(pos, i, |j, xij, r2| {
            let gw = kernel.grad(xij, r2.sqrt()) * vol[j];
            m += (-xij).outer(gw);
            gr += gw * (rho[j] - rhoi);
            if FREE_SURFACE {
                gc += gw;
            }
        });
        let (l, lam) = if m.condition_estimate() < RENORM_COND_MAX {
            let lam = if FREE_SURFACE {
                min_sym_eigenvalue(&m)
            } else {
                1.0
            };
            (m.inverse(), lam)
        } else {
            (
                V::Matrix::IDENTITY,
                if FREE_SURFACE {
                    min_sym_eigenvalue(&m)
                } else {
                    0.0
                },
            )
        };
        let lt = l.transpose();
        let nrm = if FREE_SURFACE {
            let v = -lt.mul_vec(gc);
            let len = v.length();
            if len > 0.0 {
                v * (1.0 / len)
            } else {
                V::ZERO
            }
        } else {
            V::ZERO
        };
        *l_out = l;
        *g_out = lt.mul_vec(gr);
        *lam_out = lam;
        *n_out = nrm;
    });
}
/// Smallest eigenvalue of a symmetric 2×2 or 3×3 matrix (closed form).
pub fn min_sym_eigenvalue<M: Matrix<V>, V: Vector>(m: &M) -> f64 {
    if V::DIM == 2 {
        let (a, b, d) = (
            m.entry(0, 0),
            0.5 * (m.entry(0, 1) + m.entry(1, 0)),
            m.entry(1, 1),
        );
        let tr = 0.5 * (a + d);
        let disc = (0.25 * (a - d) * (a - d) + b * b).sqrt();
        tr - disc
    } else {
        // Trigonometric method for symmetric 3×3 (Smith 1961).
        let s = |r: usize, c: usize| 0.5 * (m.entry(r, c) + m.entry(c, r));
        let p1 = s(0, 1).powi(2) + s(0, 2).powi(2) + s(1, 2).powi(2);
        let q = (s(0, 0) + s(1, 1) + s(2, 2)) / 3.0;
        if p1 == 0.0 {
            return s(0, 0).min(s(1, 1)).min(s(2, 2));
        }
        let p2 = (s(0, 0) - q).powi(2) + (s(1, 1) - q).powi(2) + (s(2, 2) - q).powi(2) + 2.0 * p1;
        let p = (p2 / 6.0).sqrt();
        let b = |r: usize, c: usize| (s(r, c) - if r == c { q } else { 0.0 }) / p;
        let detb = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
            - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
            + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
        let r = (detb / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        let e1 = q + 2.0 * p * phi.cos();
        let e3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
        let e2 = 3.0 * q - e1 - e3;
        e1.min(e2).min(e3)
    }
}
