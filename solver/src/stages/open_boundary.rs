//! Inflow and outflow buffers with particle recycling (paper §IV.B, Fig. 4,
//! eq. 19), from the scene's `[open-boundary]` table.
//!
//! Two stages, assembled only for a scene that names the table:
//! - [`HoldBuffers`] (last in each derivative evaluation): a particle in
//!   either buffer moves with the prescribed velocity U(t, x) along the axis,
//!   its acceleration is dU/dt and its density rate zero, so the integrator
//!   carries it with the prescribed stream whatever the SPH forces on it are.
//! - [`Recycle`] (last correction after each step, at the step boundary):
//!   first, one serial pass in index order moves every particle that crossed
//!   the outflow end back by the channel length into the inflow buffer and
//!   resets its reference position by eq. (19), X = x − ∫₀ᵗ U dt (closed form,
//!   [`sph_scene::OpenBoundary::displacement`]), setting `flags::REF_RESET`
//!   (cleared by the simulation after the next published frame); then every
//!   buffer particle gets the prescribed velocity and density.
//!
//! The particle count never changes (a recycled particle keeps its id, mass
//! and slot), so there is no insertion or deletion at all, and the serial
//! recycling pass makes the result independent of the thread count.

use super::{Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use crate::scene::Scene;
use sph_core::frame::flags;
use sph_core::Vector;
use sph_scene::OpenBoundary;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// The geometry and prescribed state of the two buffers.
#[derive(Debug)]
pub struct Buffers<V: Vector> {
    ob: OpenBoundary,
    axis: usize,
    inflow: (f64, f64),
    outflow: (f64, f64),
    /// Density of a buffer particle at `x`: ρ0 (1 + g⊥·(x − top)/c0²).
    rho0: f64,
    /// Gravity off the flow axis over c0² (zero without gravity).
    g_perp_c2: V,
    /// Hydrostatic reference point (the fluid's top against gravity).
    top: V,
    /// Particles recycled so far.
    recycled: AtomicU64,
}

impl<V: Vector> Buffers<V> {
    /// The buffers of `scene`, if it names `[open-boundary]`.
    pub fn from_scene(scene: &Scene, ctx: &Ctx<V>) -> Option<Arc<Self>> {
        let ob = scene.open_boundary.clone()?;
        let support = ctx.kernel.support();
        let axis = ob.axis.index();
        let mut g = ctx.gravity;
        g.set(axis, 0.0);
        let c2 = ctx.c0 * ctx.c0;
        let g_perp_c2 = if c2 > 0.0 { g * (1.0 / c2) } else { V::ZERO };
        // The same reference as the initial hydrostatic pressure: the corner
        // of the fluid blocks furthest against gravity.
        let mut top = V::ZERO;
        for k in 0..V::DIM {
            let vals =
                scene
                    .fluid_blocks
                    .iter()
                    .map(|b| if g.get(k) < 0.0 { b.max[k] } else { b.min[k] });
            let v = if g.get(k) < 0.0 {
                vals.fold(f64::NEG_INFINITY, f64::max)
            } else {
                vals.fold(f64::INFINITY, f64::min)
            };
            top.set(k, if v.is_finite() { v } else { 0.0 });
        }
        Some(Arc::new(Buffers {
            inflow: ob.inflow_span(support),
            outflow: ob.outflow_span(support),
            axis,
            ob,
            rho0: ctx.rho0,
            g_perp_c2,
            top,
            recycled: AtomicU64::new(0),
        }))
    }

    /// True when `x` lies in the inflow or the outflow buffer.
    #[inline]
    pub fn in_buffer(&self, x: V) -> bool {
        let s = x.get(self.axis);
        (s >= self.inflow.0 && s <= self.inflow.1) || (s >= self.outflow.0 && s <= self.outflow.1)
    }

    /// The prescribed velocity at `x`, time `t`.
    #[inline]
    pub fn velocity(&self, x: V, t: f64) -> V {
        let mut u = V::ZERO;
        u.set(self.axis, self.ob.velocity_at(x.to_xyz(), t));
        u
    }

    /// The prescribed density at `x`.
    #[inline]
    pub fn density(&self, x: V) -> f64 {
        self.rho0 * (1.0 + self.g_perp_c2.dot(x - self.top))
    }

    /// Eq. (19): the reference position of a particle (re)entering at `x` at
    /// time `t`, X = x − ∫₀ᵗ U dt.
    #[inline]
    pub fn reference(&self, x: V, t: f64) -> V {
        let mut r = x;
        r.set(
            self.axis,
            x.get(self.axis) - self.ob.displacement(x.to_xyz(), t),
        );
        r
    }

    /// Particles recycled so far.
    pub fn recycled(&self) -> u64 {
        self.recycled.load(Ordering::Relaxed)
    }

    /// The step-boundary pass: recycle (serially, in index order) every
    /// particle past the outflow end, then hold every buffer particle at the
    /// prescribed velocity and density at time `t`.
    pub fn recycle_and_hold(&self, f: &mut Fields<V>, t: f64) {
        let n = f.n_fluid;
        let (a, end, length) = (self.axis, self.outflow.1, self.ob.length());
        let mut count = 0;
        for i in 0..n {
            let s = f.pos[i].get(a);
            if s < end {
                continue;
            }
            // It has left the outflow buffer entirely; it re-enters one
            // channel length upstream, i.e. behind the last inflow particle of
            // its lane (the buffers move rigidly with the same stream).
            let mut x = f.pos[i];
            x.set(a, s - length);
            f.pos[i] = x;
            f.ref_pos[i] = self.reference(x, t);
            f.flags[i] |= flags::REF_RESET;
            f.deriv[i] = Default::default();
            count += 1;
        }
        if count > 0 {
            self.recycled.fetch_add(count, Ordering::Relaxed);
        }
        let lanes = (&mut f.pos[..n], &mut f.vel[..n], &mut f.rho[..n]);
        par_for_each(lanes, |_, (x, u, r)| {
            if self.in_buffer(*x) {
                *u = self.velocity(*x, t);
                *r = self.density(*x);
            }
        });
    }
}

/// Hold the buffer particles on the prescribed stream during a derivative
/// evaluation (last in the evaluation: it overrides the SPH derivatives).
#[derive(Debug)]
pub struct HoldBuffers<V: Vector>(pub Arc<Buffers<V>>);

impl<V: Vector> Stage<V> for HoldBuffers<V> {
    fn name(&self) -> &'static str {
        "open boundary (buffers)"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Vel, Array::Deriv]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        let b = &*self.0;
        let n = f.n_fluid;
        let (t, a) = (cx.time, b.axis);
        let rate = b.ob.speed * b.ob.ramp_rate(t);
        let pos = &f.pos[..n];
        let lanes = (&mut f.vel[..n], &mut f.deriv[..n]);
        par_for_each(lanes, |i, (u, d)| {
            let x = pos[i];
            if b.in_buffer(x) {
                *u = b.velocity(x, t);
                let mut acc = V::ZERO;
                acc.set(a, rate * b.ob.profile_at(x.to_xyz()));
                d.acc = acc;
                d.drho = 0.0;
            }
        });
    }
}

/// Recycle particles leaving through the outflow and hold the buffers at the
/// end of each step.
#[derive(Debug)]
pub struct Recycle<V: Vector>(pub Arc<Buffers<V>>);

impl<V: Vector> Stage<V> for Recycle<V> {
    fn name(&self) -> &'static str {
        "open boundary (recycling)"
    }
    fn writes(&self) -> &'static [Array] {
        &[
            Array::Pos,
            Array::Vel,
            Array::Rho,
            Array::RefPos,
            Array::Flags,
        ]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        self.0.recycle_and_hold(f, cx.time);
    }
}

/// Append the open-boundary stages of `scene` (if it names the table) to the
/// evaluation and to the corrections.
pub fn add_open_boundary<V: Vector>(
    scene: &Scene,
    ctx: &Ctx<V>,
    eval: &mut Vec<Box<dyn Stage<V>>>,
    post: &mut Vec<Box<dyn Stage<V>>>,
) {
    if let Some(b) = Buffers::from_scene(scene, ctx) {
        eval.push(Box::new(HoldBuffers(b.clone())));
        post.push(Box::new(Recycle(b)));
    }
}
