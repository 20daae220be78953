//! Particle shifting (Lind et al. 2012), once per step.

use super::{Stage, StepCtx, NEAR_SURFACE_LAMBDA};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use sph_core::Vector;

/// The shifting stage; `SURFACE` removes the normal shift near the free surface.
#[derive(Clone, Copy, Debug)]
pub struct Shifting<const SURFACE: bool> {
    /// Shifting coefficient A.
    pub coefficient: f64,
    /// Reference velocity U of the scene (m/s).
    pub u_ref: f64,
}

impl Shifting<false> {
    /// The stage, monomorphised on whether free-surface data exists.
    pub fn new<V: Vector>(coefficient: f64, u_ref: f64, surface: bool) -> Box<dyn Stage<V>> {
        if surface {
            Box::new(Shifting::<true> { coefficient, u_ref })
        } else {
            Box::new(Shifting::<false> { coefficient, u_ref })
        }
    }
}

impl<V: Vector, const SURFACE: bool> Stage<V> for Shifting<SURFACE> {
    fn name(&self) -> &'static str {
        "particle shifting"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Pos, Array::RefPos]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        f.grid.update(&f.pos);
        shift::<V, SURFACE>(f, cx.consts, self.coefficient, self.u_ref, cx.dt);
        f.wrap_fluid(&cx.consts.periodic);
    }
}

/// Particle shifting (Lind et al. 2012, in the δ⁺-SPH scaling of Sun et al.
/// 2017): δr_i = −A h U Δt ∇C_i with the reference velocity U (not the local
/// |u_i|, which vanishes at stagnation points where disorder starts), with
/// ∇C_i = Σ_j [1 + 0.2 (W_ij / W(Δx))⁴] ∇_i W_ij ΔV_j; on free-surface particles
/// the normal component is removed, δr = (I − n⊗n) δr, on free-surface
/// particles and on particles with λ < [`NEAR_SURFACE_LAMBDA`]. |δr| is capped
/// at 0.1 Δx.
pub fn shift<V: Vector, const SURFACE: bool>(
    f: &mut Fields<V>,
    ctx: &Ctx<V>,
    a: f64,
    u_ref: f64,
    dt: f64,
) {
    let n = f.n_fluid;
    let (pos, vol, grid, flags, normal, lambda) =
        (&f.pos, &f.vol, &f.grid, &f.flags, &f.normal, &f.lambda);
    let kernel = &ctx.kernel;
    let wdx = kernel.w(ctx.dx);
    let h = kernel.h;
    let cap = 0.1 * ctx.dx;
    let mut out = vec![V::ZERO; n];
    par_for_each(&mut out[..], |i, o| {
        let mut gc = V::ZERO;
        grid.for_each_neighbor(pos, i, |j, xij, r2| {
            let r = r2.sqrt();
            let q = kernel.w(r) / wdx;
            let q2 = q * q;
            gc += kernel.grad(xij, r) * ((1.0 + 0.2 * q2 * q2) * vol[j]);
        });
        let mut dr = gc * (-a * h * u_ref * dt);
        // Free-surface particles and their neighbourhood (kernel deficiency
        // λ < NEAR_SURFACE_LAMBDA) shift only tangentially: a normal shift there
        // would inflate the free surface and add potential energy.
        if SURFACE
            && (flags[i] & sph_core::frame::flags::FREE_SURFACE != 0
                || lambda[i] < NEAR_SURFACE_LAMBDA)
        {
            let nr = normal[i];
            dr -= nr * dr.dot(nr);
        }
        let l = dr.length();
        if l > cap {
            dr = dr * (cap / l);
        }
        *o = dr;
    });
    par_for_each((&mut f.pos[..n], &mut out[..]), |_, (x, d)| *x += *d);
}
