//! Inflow and outflow buffers with particle injection and deletion (paper
//! §IV.B, Fig. 4, eq. 19), from the scene's `[open-boundary]` table.
//!
//! Two stages, assembled only for a scene that names the table:
//! - [`HoldBuffers`] (last in each derivative evaluation): a particle in
//!   either buffer moves with the prescribed velocity U(t, x) along the axis,
//!   its acceleration is dU/dt and its density rate zero, so the integrator
//!   carries it with the prescribed stream whatever the SPH forces on it are.
//!   Its lateral velocity is zero, so it keeps its lane.
//! - [`InjectDelete`] (last correction after each step, at the step
//!   boundary), one serial pass in index order:
//!   1. every particle that has crossed the outflow end (or left upstream of
//!      the inflow) is deleted, the others keeping their order;
//!   2. the inflow buffer is an emitter (as SPHinXsys' `EmitterInflowInjection`
//!      and DualSPHysics' inlets): its lanes (the distinct lateral positions
//!      of the buffer's particles at the end of the first step) each continue
//!      the lattice upstream. Lane j's k-th new particle is at
//!      x_k(t) = x_j − k Δx + ∫ U_j dt (from the first step's end), and it is
//!      created, at the end of the list, at the first step boundary where
//!      x_k ≥ the buffer's upstream end, with the prescribed velocity and
//!      density, the lane's mass, a new id, and its reference position by
//!      eq. (19), X = x − ∫₀ᵗ U dt (closed form,
//!      [`sph_scene::OpenBoundary::displacement`]), flagged
//!      `flags::REF_RESET` (cleared by the simulation after the next published
//!      frame);
//!   3. every buffer particle gets the prescribed velocity; the outflow
//!      buffer the prescribed density (it holds the pressure level), the
//!      inflow buffer the prescribed density plus the mean offset of the
//!      fluid within one kernel radius downstream of it (a zero-gradient
//!      pressure inlet: a velocity inlet that also held the pressure would
//!      over-constrain the channel, and a start-up ramp or a body's drag
//!      then compresses and stretches the fluid against both ends; the
//!      open cylinder channel without a cylinder blew up at the inflow's
//!      wall corners at t = 4.05 s that way, and runs past 6 s with it).
//!
//! Each lane's inflow is then exactly U_j/Δx particles per second, however
//! particles drift across lanes downstream. (The earlier design moved a
//! particle leaving the outflow back by the channel length at its own height:
//! lanes over- and under-filled as particles drifted across them in shear,
//! 2 to 7 particles in a 4-particle lane of the open Poiseuille channel, and
//! its profile drifted 1–2% off.) The passes are serial and in a fixed order,
//! so the result does not depend on the thread count.

use super::{Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Deriv, Fields, Particle, NO_PARENT};
use crate::scene::Scene;
use sph_core::frame::{flags, lineage};
use sph_core::{Matrix, Vector};
use sph_scene::OpenBoundary;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// One lane of the inflow emitter.
#[derive(Clone, Copy, Debug)]
struct Lane<V: Vector> {
    /// The particle that founded the lane (its mass and lateral position).
    template: Particle<V>,
    /// Its axial position at `t_anchor`.
    anchor: f64,
    /// ∫₀^t_anchor U dt of the lane (m).
    d_anchor: f64,
    /// Particles emitted into the lane so far.
    emitted: u64,
}

/// The emitter's state, set at the end of the first step.
#[derive(Debug)]
struct Emitter<V: Vector> {
    lanes: Vec<Lane<V>>,
    /// The next new id.
    next_id: u64,
}

/// The geometry and prescribed state of the two buffers.
#[derive(Debug)]
pub struct Buffers<V: Vector> {
    ob: OpenBoundary,
    axis: usize,
    inflow: (f64, f64),
    outflow: (f64, f64),
    /// Lattice spacing Δx (m).
    dx: f64,
    /// Prescribed density at `x`: ρ0 (1 + g⊥·(x − top)/c0²) + p_b/c0².
    rho0: f64,
    /// p_b/c0² (the background pressure's density).
    rho_b: f64,
    /// Gravity off the flow axis over c0² (zero without gravity).
    g_perp_c2: V,
    /// Hydrostatic reference point (the fluid's top against gravity).
    top: V,
    emitter: Mutex<Option<Emitter<V>>>,
    /// Particles injected at the inflow so far.
    injected: AtomicU64,
    /// Particles deleted at the outflow so far.
    deleted: AtomicU64,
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
        let rho_b = if c2 > 0.0 {
            ob.background_pressure / c2
        } else {
            0.0
        };
        Some(Arc::new(Buffers {
            inflow: ob.inflow_span(support),
            outflow: ob.outflow_span(support),
            axis,
            ob,
            dx: ctx.dx,
            rho0: ctx.rho0,
            rho_b,
            g_perp_c2,
            top,
            emitter: Mutex::new(None),
            injected: AtomicU64::new(0),
            deleted: AtomicU64::new(0),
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

    /// dU/dt at `x`, time `t`: the held particles' acceleration.
    #[inline]
    pub fn acceleration(&self, x: V, t: f64) -> V {
        let mut acc = V::ZERO;
        let rate = self.ob.speed * self.ob.ramp_rate(t);
        acc.set(self.axis, rate * self.ob.profile_at(x.to_xyz()));
        acc
    }

    /// The prescribed density at `x`.
    #[inline]
    pub fn density(&self, x: V) -> f64 {
        self.rho0 * (1.0 + self.g_perp_c2.dot(x - self.top)) + self.rho_b
    }

    /// Eq. (19): the reference position of a particle entering at `x` at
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

    /// Particles injected at the inflow so far.
    pub fn injected(&self) -> u64 {
        self.injected.load(Ordering::Relaxed)
    }

    /// Particles deleted at the outflow so far.
    pub fn deleted(&self) -> u64 {
        self.deleted.load(Ordering::Relaxed)
    }

    /// The emitter's lanes from the particles in the inflow buffer now, and
    /// the first free id.
    fn found_emitter(&self, f: &Fields<V>, t: f64) -> Emitter<V> {
        let (a, n) = (self.axis, f.n_fluid);
        let mut lanes: BTreeMap<[u64; 3], Lane<V>> = BTreeMap::new();
        for i in 0..n {
            let s = f.pos[i].get(a);
            if s < self.inflow.0 || s > self.inflow.1 {
                continue;
            }
            let mut key = f.pos[i].to_xyz();
            key[a] = 0.0;
            let key = key.map(f64::to_bits);
            let p = f.particle(i);
            let lane = Lane {
                template: p,
                anchor: s,
                d_anchor: self.ob.displacement(p.pos.to_xyz(), t),
                emitted: 0,
            };
            lanes
                .entry(key)
                .and_modify(|l| {
                    if s < l.anchor {
                        *l = lane;
                    }
                })
                .or_insert(lane);
        }
        let next_id = f.id[..n]
            .iter()
            .filter(|&&id| lineage::mother_of(id).is_none())
            .max()
            .map_or(0, |m| m + 1);
        Emitter {
            lanes: lanes.into_values().collect(),
            next_id,
        }
    }

    /// Delete (keeping the order of the others) every particle past the
    /// outflow end or upstream of the inflow; returns how many.
    fn delete_leaving(&self, f: &mut Fields<V>) -> u64 {
        let (a, n) = (self.axis, f.n_fluid);
        let (lo, end) = (self.inflow.0, self.outflow.1);
        let gone = |x: &V| {
            let s = x.get(a);
            s >= end || s < lo
        };
        if !f.pos[..n].iter().any(gone) {
            return 0;
        }
        let keep: Vec<bool> = f.pos[..n].iter().map(|x| !gone(x)).collect();
        f.retain_fluid(&keep) as u64
    }

    /// Emit the new particles of every lane at time `t`; returns how many.
    /// The inflow's density offset: the mean of ρ − ρ_prescribed over the
    /// fluid particles within one kernel radius downstream of the inflow
    /// buffer (one serial sum in index order), 0 when there are none. The
    /// inflow buffer takes the prescribed density plus this offset, i.e. the
    /// pressure of the fluid it feeds (a zero-gradient pressure inlet);
    /// only the outflow holds the pressure level.
    fn inflow_offset(&self, f: &Fields<V>) -> f64 {
        let (a, n) = (self.axis, f.n_fluid);
        let (lo, hi) = (self.inflow.1, 2.0 * self.inflow.1 - self.inflow.0);
        let (mut sum, mut count) = (0.0, 0usize);
        for i in 0..n {
            let s = f.pos[i].get(a);
            if s > lo && s <= hi {
                sum += f.rho[i] - self.density(f.pos[i]);
                count += 1;
            }
        }
        if count > 0 {
            sum / count as f64
        } else {
            0.0
        }
    }

    fn emit(&self, em: &mut Emitter<V>, f: &mut Fields<V>, t: f64, off: f64) -> u64 {
        let a = self.axis;
        let mut count = 0;
        for lane in em.lanes.iter_mut() {
            let lateral = lane.template.pos.to_xyz();
            let moved = self.ob.displacement(lateral, t) - lane.d_anchor;
            loop {
                let s = lane.anchor - (lane.emitted + 1) as f64 * self.dx + moved;
                if s < self.inflow.0 {
                    break;
                }
                let mut p = lane.template;
                p.pos.set(a, s);
                p.vel = self.velocity(p.pos, t);
                p.rho = self.density(p.pos) + off;
                p.vol = p.mass / p.rho;
                p.ref_pos = self.reference(p.pos, t);
                p.id = em.next_id;
                p.parent = NO_PARENT;
                p.flags = flags::REF_RESET;
                p.deriv = Deriv::default();
                p.normal = V::ZERO;
                p.lambda = 1.0;
                p.renorm = V::Matrix::IDENTITY;
                p.grad_rho = V::ZERO;
                f.push_fluid(p);
                em.next_id += 1;
                lane.emitted += 1;
                count += 1;
            }
        }
        count
    }

    /// The step-boundary pass at time `t` (see the module docs): delete the
    /// particles that left, emit the new inflow particles, hold every buffer
    /// particle at the prescribed velocity and density.
    pub fn inject_delete_hold(&self, f: &mut Fields<V>, t: f64) {
        let deleted = self.delete_leaving(f);
        let off = self.inflow_offset(f);
        let injected = {
            let mut guard = self.emitter.lock().unwrap_or_else(|e| e.into_inner());
            let em = guard.get_or_insert_with(|| self.found_emitter(f, t));
            self.emit(em, f, t, off)
        };
        if deleted + injected > 0 {
            // Indices moved: the neighbour list must rebuild even when the
            // count came out the same.
            f.grid.invalidate();
        }
        self.deleted.fetch_add(deleted, Ordering::Relaxed);
        self.injected.fetch_add(injected, Ordering::Relaxed);
        let n = f.n_fluid;
        let lanes = (&mut f.pos[..n], &mut f.vel[..n], &mut f.rho[..n]);
        let (a, inflow) = (self.axis, self.inflow);
        par_for_each(lanes, |_, (x, u, r)| {
            if self.in_buffer(*x) {
                *u = self.velocity(*x, t);
                let s = x.get(a);
                let inlet = s >= inflow.0 && s <= inflow.1;
                *r = self.density(*x) + if inlet { off } else { 0.0 };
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
        let t = cx.time;
        let pos = &f.pos[..n];
        let lanes = (&mut f.vel[..n], &mut f.deriv[..n]);
        par_for_each(lanes, |i, (u, d)| {
            let x = pos[i];
            if b.in_buffer(x) {
                *u = b.velocity(x, t);
                d.acc = b.acceleration(x, t);
                d.drho = 0.0;
            }
        });
    }
}

/// Delete the particles leaving through the outflow, emit new ones at the
/// inflow and hold the buffers at the end of each step.
#[derive(Debug)]
pub struct InjectDelete<V: Vector>(pub Arc<Buffers<V>>);

impl<V: Vector> Stage<V> for InjectDelete<V> {
    fn name(&self) -> &'static str {
        "open boundary (inject/delete)"
    }
    fn writes(&self) -> &'static [Array] {
        Array::ALL
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        self.0.inject_delete_hold(f, cx.time);
    }
    fn add_counts(&self, c: &mut super::ParticleCounts) {
        c.injected += self.0.injected();
        c.deleted += self.0.deleted();
    }
}

/// Append the open-boundary stages of the buffers `open`
/// ([`Buffers::from_scene`]; `None`: the scene has no `[open-boundary]`) to
/// the evaluation and to the corrections.
pub fn add_open_boundary<V: Vector>(
    open: Option<Arc<Buffers<V>>>,
    eval: &mut Vec<Box<dyn Stage<V>>>,
    post: &mut Vec<Box<dyn Stage<V>>>,
) {
    if let Some(b) = open {
        eval.push(Box::new(HoldBuffers(b.clone())));
        post.push(Box::new(InjectDelete(b)));
    }
}
