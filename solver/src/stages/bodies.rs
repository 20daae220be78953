//! Moving bodies (prescribed rigid motion, `[solid.motion]`): the fixed-ghost
//! boundary of Marrone et al. (2011) carried in each body's frame.
//!
//! The ghosts and mirror points of a moving solid are captured in the body
//! frame once (at t = 0, where every law is the identity pose) and placed by
//! the pose at the stage time on every derivative evaluation (each RK4
//! sub-stage) and before the post-step corrections; the ghost update then
//! mirrors velocities relative to the body and adds its acceleration to the
//! pressure ([`super::ghosts::mirror_ghosts`]); the wall guard tests the body
//! where it is and removes only the velocity into the wall relative to it.
//! Only scenes with a moving solid get these stages: fixed scenes run the
//! [`super::Ghosts`] and [`super::WallGuard`] stages unchanged.

use super::ghosts::{mirror_ghosts, WallMotion};
use super::{Stage, StepCtx};
use crate::coupled::FreeBodies;
use crate::driver::par_for_each;
use crate::fields::{Array, Fields};
use crate::geometry::{GhostSpec, SolidGeom};
use crate::scene::{Kinematics, Motion, Scene};
use sph_core::Vector;
use std::sync::{Arc, Mutex, OnceLock};

/// The body-frame (t = 0) ghost geometry of the moving solids.
#[derive(Clone, Debug)]
struct Rest<V: Vector> {
    /// Ghost index g (particle `n_fluid + g`).
    idx: Vec<u32>,
    /// Ghost position, mirror point, normal at t = 0.
    geom: Vec<(V, V, V)>,
}

/// The prescribed laws of a scene's solids and their body-frame ghosts.
#[derive(Debug)]
pub struct BodyTable<V: Vector> {
    /// Per solid: its law, if it moves.
    pub laws: Vec<Option<Motion>>,
    /// Per solid: its reference point (pivot) at t = 0 (a free body's centre
    /// of gravity).
    pub pivots: Vec<[f64; 3]>,
    rest: OnceLock<Rest<V>>,
    /// The free bodies' states (`None`: no free body; see [`crate::coupled`]).
    free: Option<Mutex<FreeBodies>>,
}

impl<V: Vector> BodyTable<V> {
    /// The table of a scene, or `None` when no solid moves.
    pub fn from_scene(scene: &Scene) -> Option<Arc<Self>> {
        let laws: Vec<Option<Motion>> = scene.solids.iter().map(|s| s.motion.clone()).collect();
        if laws.iter().all(Option::is_none) {
            return None;
        }
        Some(Arc::new(BodyTable {
            laws,
            pivots: scene.solids.iter().map(|s| s.reference_point()).collect(),
            rest: OnceLock::new(),
            free: FreeBodies::from_scene(scene).map(Mutex::new),
        }))
    }

    /// True when a solid is a free body.
    pub fn has_free(&self) -> bool {
        self.free.is_some()
    }

    /// Run `op` on the free bodies' states (`None`: no free body).
    pub fn with_free<R>(&self, op: impl FnOnce(&mut FreeBodies) -> R) -> Option<R> {
        let m = self.free.as_ref()?;
        let mut g = m.lock().unwrap_or_else(|e| e.into_inner());
        Some(op(&mut g))
    }

    /// Pose and derivatives of solid `s` at time `t` (`None`: fixed); a free
    /// body's at the current stage whatever `t`.
    pub fn kinematics(&self, s: usize, t: f64) -> Option<Kinematics> {
        match self.laws.get(s)?.as_ref()? {
            m if m.is_free() => self.with_free(|c| c.kinematics(s)).flatten(),
            m => Some(m.at(t)),
        }
    }

    /// The solids placed at time `t` (fixed ones as they are).
    pub fn solids_at(&self, solids: &[SolidGeom<V>], t: f64) -> Vec<SolidGeom<V>> {
        solids
            .iter()
            .enumerate()
            .map(|(s, g)| match self.kinematics(s, t) {
                Some(k) => g.moved(self.pivots[s], &k),
                None => g.clone(),
            })
            .collect()
    }

    /// Capture the body-frame ghosts from the store (first call only; the
    /// store's ghosts must still be at their t = 0 positions then).
    pub fn capture(&self, ghosts: &[GhostSpec<V>]) {
        self.rest.get_or_init(|| {
            let mut r = Rest {
                idx: Vec::new(),
                geom: Vec::new(),
            };
            for (g, spec) in ghosts.iter().enumerate() {
                if self
                    .laws
                    .get(spec.solid as usize)
                    .is_some_and(Option::is_some)
                {
                    r.idx.push(g as u32);
                    r.geom.push((spec.pos, spec.mirror, spec.normal));
                }
            }
            r
        });
    }

    /// Place every moving solid's ghosts (position, mirror point, normal) at
    /// time `t`.
    pub fn place(&self, f: &mut Fields<V>, t: f64) {
        self.capture(&f.ghosts);
        let Some(rest) = self.rest.get() else {
            return;
        };
        let kin: Vec<Option<Kinematics>> = (0..self.laws.len())
            .map(|s| self.kinematics(s, t))
            .collect();
        let n = f.n_fluid;
        for (&g, &(x0, m0, n0)) in rest.idx.iter().zip(&rest.geom) {
            let g = g as usize;
            let s = f.ghosts[g].solid as usize;
            let (Some(k), c) = (kin[s], self.pivots[s]) else {
                continue;
            };
            let x = V::from_xyz(k.place(c, x0.to_xyz()));
            let spec = &mut f.ghosts[g];
            spec.pos = x;
            spec.mirror = V::from_xyz(k.place(c, m0.to_xyz()));
            spec.normal = V::from_xyz(k.rotate(n0.to_xyz()));
            f.pos[n + g] = x;
        }
    }
}

/// Places the moving bodies' ghosts at the stage time; the flag names the
/// post-step instance apart in the timers.
#[derive(Debug)]
pub struct PlaceBodies<V: Vector>(pub Arc<BodyTable<V>>, pub bool);

impl<V: Vector> Stage<V> for PlaceBodies<V> {
    fn name(&self) -> &'static str {
        if self.1 {
            "place moving bodies (after step)"
        } else {
            "place moving bodies"
        }
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Pos]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        self.0.place(f, cx.time);
    }
}

/// The body motion of every solid at one time, for the ghost update.
struct AtTime<V: Vector> {
    /// Per solid: pivot now... as (pivot at t = 0, pose) when it moves.
    kin: Vec<Option<([f64; 3], Kinematics)>>,
    _v: std::marker::PhantomData<V>,
}

impl<V: Vector> WallMotion<V> for AtTime<V> {
    const MOVING: bool = true;
    fn wall(&self, spec: &GhostSpec<V>) -> (V, V, V) {
        match self.kin.get(spec.solid as usize).copied().flatten() {
            Some((c, k)) => {
                let m = spec.mirror.to_xyz();
                (
                    V::from_xyz(k.velocity_at(c, spec.pos.to_xyz())),
                    V::from_xyz(k.velocity_at(c, m)),
                    V::from_xyz(k.acceleration_at(c, m)),
                )
            }
            None => (V::ZERO, V::ZERO, V::ZERO),
        }
    }
}

impl<V: Vector> BodyTable<V> {
    /// The bodies' motion at time `t`, as the ghost update reads it.
    pub fn at_time(&self, t: f64) -> impl WallMotion<V> + use<V> {
        self.motion_at(t)
    }

    fn motion_at(&self, t: f64) -> AtTime<V> {
        AtTime {
            kin: (0..self.laws.len())
                .map(|s| self.kinematics(s, t).map(|k| (self.pivots[s], k)))
                .collect(),
            _v: std::marker::PhantomData,
        }
    }

    /// The ghost update with the bodies' motion at time `t`.
    pub fn update_ghosts<const GRAVITY: bool>(
        &self,
        f: &mut Fields<V>,
        ctx: &crate::fields::Ctx<V>,
        t: f64,
    ) {
        mirror_ghosts::<V, GRAVITY, AtTime<V>>(f, ctx, &self.motion_at(t));
    }
}

/// The ghost update of a scene with moving bodies.
#[derive(Debug)]
pub struct MovingGhosts<V: Vector, const GRAVITY: bool>(pub Arc<BodyTable<V>>);

impl<V: Vector> MovingGhosts<V, false> {
    /// The stage, monomorphised on whether gravity acts.
    pub fn boxed(table: &Arc<BodyTable<V>>, gravity: bool) -> Box<dyn Stage<V>> {
        if gravity {
            Box::new(MovingGhosts::<V, true>(table.clone()))
        } else {
            Box::new(MovingGhosts::<V, false>(table.clone()))
        }
    }
}

impl<V: Vector, const GRAVITY: bool> Stage<V> for MovingGhosts<V, GRAVITY> {
    fn name(&self) -> &'static str {
        "ghost particles (moving bodies)"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Pressure, Array::Rho, Array::Vel, Array::Vol]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        self.0.update_ghosts::<GRAVITY>(f, cx.consts, cx.time);
    }
}

/// The wall guard with moving bodies: solids tested where they are at the
/// stage time; a particle put back loses only its velocity into the wall
/// relative to the body.
#[derive(Debug)]
pub struct MovingWallGuard<V: Vector>(pub Arc<BodyTable<V>>);

impl<V: Vector> Stage<V> for MovingWallGuard<V> {
    fn name(&self) -> &'static str {
        "wall penetration guard (moving bodies)"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Pos, Array::Vel]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        let t = cx.time;
        let solids = self.0.solids_at(cx.solids, t);
        let at = self.0.motion_at(t);
        let dx = cx.consts.dx;
        let n = f.n_fluid;
        par_for_each((&mut f.pos[..n], &mut f.vel[..n]), |_, (x, u)| {
            for (s, geom) in solids.iter().enumerate() {
                if !geom.contains(*x) {
                    continue;
                }
                let c = geom.closest_surface_point(*x);
                let d = c - *x;
                let l = d.length();
                if l > 0.0 {
                    let nrm = d * (1.0 / l);
                    *x = c + nrm * (0.1 * dx);
                    let ub = match at.kin[s] {
                        Some((p, k)) => V::from_xyz(k.velocity_at(p, x.to_xyz())),
                        None => V::ZERO,
                    };
                    let un = (*u - ub).dot(nrm);
                    if un < 0.0 {
                        *u -= nrm * un;
                    }
                }
            }
        });
    }
}
