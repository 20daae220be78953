//! Particle shifting (Lind et al. 2012), once per step.
//!
//! In a scene with open boundaries the particles in the inflow and outflow
//! buffers are not shifted ([`Frozen`]): their positions belong to the
//! emitter's lanes, which the buffers carry with the prescribed stream. The
//! buffers' upstream and downstream ends have a truncated kernel, so their
//! ∇C is large and points out of the fluid; shifted, the lanes were pulled
//! apart and out of the buffer (the count of one open channel grew from 1200
//! to 3300). Fluid particles next to a buffer still see its particles as
//! neighbours in ∇C, so a buffer looks like more fluid to them. This is what
//! DualSPHysics does for its inlet/outlet ("inout") particles, whose
//! positions the inlet sets, and what SPHinXsys' open-channel cases do by
//! applying the transport-velocity correction to bulk particles only (the
//! buffer ends are indicated as surface there).

use super::{Buffers, Stage, StepCtx, NEAR_SURFACE_LAMBDA};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use sph_core::Vector;
use std::sync::Arc;

/// Which particles shifting leaves where they are, by position.
pub trait Frozen<V: Vector>: Send + Sync + std::fmt::Debug {
    /// True when the particle at `x` is not shifted.
    fn frozen(&self, x: V) -> bool;
}

/// Every particle is shifted (a scene without open boundaries; the check
/// compiles away, so such a scene runs exactly as before).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoneFrozen;

impl<V: Vector> Frozen<V> for NoneFrozen {
    #[inline(always)]
    fn frozen(&self, _x: V) -> bool {
        false
    }
}

/// The particles in an inflow or outflow buffer are not shifted.
impl<V: Vector> Frozen<V> for Arc<Buffers<V>> {
    #[inline]
    fn frozen(&self, x: V) -> bool {
        self.in_buffer(x)
    }
}

/// The shifting stage; `SURFACE` removes the normal shift near the free
/// surface; `M` says which particles are not shifted.
#[derive(Clone, Copy, Debug)]
pub struct Shifting<const SURFACE: bool, M = NoneFrozen> {
    /// Shifting coefficient A.
    pub coefficient: f64,
    /// Reference velocity U of the scene (m/s).
    pub u_ref: f64,
    /// The particles left in place.
    pub frozen: M,
}

impl Shifting<false> {
    /// The stage, monomorphised on whether free-surface data exists and on
    /// whether there are open-boundary buffers (whose particles it skips).
    pub fn new<V: Vector>(
        coefficient: f64,
        u_ref: f64,
        surface: bool,
        buffers: Option<Arc<Buffers<V>>>,
    ) -> Box<dyn Stage<V>> {
        match (surface, buffers) {
            (true, None) => Box::new(Shifting::<true> {
                coefficient,
                u_ref,
                frozen: NoneFrozen,
            }),
            (false, None) => Box::new(Shifting::<false> {
                coefficient,
                u_ref,
                frozen: NoneFrozen,
            }),
            (true, Some(b)) => Box::new(Shifting::<true, _> {
                coefficient,
                u_ref,
                frozen: b,
            }),
            (false, Some(b)) => Box::new(Shifting::<false, _> {
                coefficient,
                u_ref,
                frozen: b,
            }),
        }
    }
}

impl<V: Vector, const SURFACE: bool, M: Frozen<V>> Stage<V> for Shifting<SURFACE, M> {
    fn name(&self) -> &'static str {
        "particle shifting"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Pos, Array::RefPos]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        f.grid.update(&f.pos);
        shift::<V, SURFACE, M>(
            f,
            cx.consts,
            self.coefficient,
            self.u_ref,
            cx.dt,
            &self.frozen,
        );
        f.wrap_fluid(&cx.consts.periodic);
    }
}

/// Particle shifting (Lind et al. 2012, in the δ⁺-SPH scaling of Sun et al.
/// 2017): δr_i = −A h U Δt ∇C_i with the reference velocity U (not the local
/// |u_i|, which vanishes at stagnation points where disorder starts), with
/// ∇C_i = Σ_j [1 + 0.2 (W_ij / W(Δx))⁴] ∇_i W_ij ΔV_j; on free-surface particles
/// the normal component is removed, δr = (I − n⊗n) δr, on free-surface
/// particles and on particles with λ < [`NEAR_SURFACE_LAMBDA`]. |δr| is capped
/// at 0.1 Δx. Particles that `frozen` names are not shifted (they still
/// count as neighbours of the others).
pub fn shift<V: Vector, const SURFACE: bool, M: Frozen<V>>(
    f: &mut Fields<V>,
    ctx: &Ctx<V>,
    a: f64,
    u_ref: f64,
    dt: f64,
    frozen: &M,
) {
    let n = f.n_fluid;
    let mut out = Vec::new();
    shift_vectors::<V, SURFACE, M>(f, ctx, (a, u_ref, dt), frozen, &mut out);
    par_for_each((&mut f.pos[..n], &mut out[..]), |_, (x, d)| *x += *d);
}

/// The displacements δr_i of [`shift`] for a step of `dt` (coefficients
/// `(A, U, Δt)`), into `out` (one per fluid particle), without moving any
/// particle: the dual scheme applies them once per acoustic sub-step.
pub fn shift_vectors<V: Vector, const SURFACE: bool, M: Frozen<V>>(
    f: &Fields<V>,
    ctx: &Ctx<V>,
    coeffs: (f64, f64, f64),
    frozen: &M,
    out: &mut Vec<V>,
) {
    shift_vectors_over::<V, SURFACE, M, _>(f, &f.grid, ctx, coeffs, frozen, out);
}

/// Who a particle's neighbours are, for [`shift_vectors_over`]: the Verlet
/// list, or the dual scheme's pair list of the advection step.
pub trait NeighbourWalk<V: Vector>: Sync {
    /// Call `f(j, x_i − x_j, r²)` for every neighbour `j ≠ i` within the
    /// kernel support at the positions `pos`.
    fn walk<F: FnMut(usize, V, f64)>(&self, pos: &[V], i: usize, f: F);
}

impl<V: Vector> NeighbourWalk<V> for sph_core::VerletList<V> {
    #[inline]
    fn walk<F: FnMut(usize, V, f64)>(&self, pos: &[V], i: usize, f: F) {
        self.for_each_neighbor(pos, i, f)
    }
}

/// [`shift_vectors`] over the neighbours `walk` names.
pub fn shift_vectors_over<V: Vector, const SURFACE: bool, M: Frozen<V>, G: NeighbourWalk<V>>(
    f: &Fields<V>,
    grid: &G,
    ctx: &Ctx<V>,
    (a, u_ref, dt): (f64, f64, f64),
    frozen: &M,
    out: &mut Vec<V>,
) {
    let n = f.n_fluid;
    let (pos, vol, flags, normal, lambda) = (&f.pos, &f.vol, &f.flags, &f.normal, &f.lambda);
    let kernel = &ctx.kernel;
    let wdx = kernel.w(ctx.dx);
    let h = kernel.h;
    let cap = 0.1 * ctx.dx;
    out.clear();
    out.resize(n, V::ZERO);
    par_for_each(&mut out[..], |i, o| {
        if frozen.frozen(pos[i]) {
            return;
        }
        let mut gc = V::ZERO;
        grid.walk(pos, i, |j, xij, r2| {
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
}
