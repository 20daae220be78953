//! Free rigid bodies two-way coupled with the fluid (issue 13; 2D, 3 degrees
//! of freedom per body).
//!
//! ## One step
//! The body state (x_G, θ, v_G, ω) is integrated by the fluid's own scheme,
//! as extra unknowns of the same ODE, so every derivative evaluation sees
//! fluid and bodies at the same stage time:
//! 1. the body's ghosts are placed at the stage pose and mirrored with the
//!    stage velocity ([`crate::stages::PlaceBodies`], the moving-ghost update);
//! 2. after the interaction pass the fluid's force and torque on each free
//!    body (minus what its ghosts exert on the fluid, [`crate::bodies`]) plus
//!    its weight give its derivative (v, F/m + g, ω, τ_G/I_G)
//!    ([`crate::stages::FreeBodyForces`]);
//! 3. RK4 combines the four stage derivatives of the body with the weights of
//!    the fluid's (1, 2, 2, 1)/6 and places each stage at y0 + c k; the
//!    symplectic scheme does its half step and its corrector on the body as
//!    on the fluid ([`Coupled::rk4_stage`], [`Coupled::half_step`],
//!    [`Coupled::finish_symplectic`]).
//!
//! The one lag: the body acceleration in the ghost pressure
//! p_g = p_m + ρ0 (g − a_b)·(x_g − x_m) is the one from the previous
//! evaluation (the current one needs the force this evaluation is computing).
//! A body's derivative at a stage is otherwise its stage state's.
//!
//! ## Contact: rapier, on the step's displacement
//! Body–wall and body–body contact is rapier's (rapier2d-f64, its narrow
//! phase and velocity solver; no contact law is written here). After each
//! step every free body is put in a rapier world at its pose at the start of
//! the step with the constant velocity that carries it to its new pose in
//! Δt, (x1 − x0)/Δt and (θ1 − θ0)/Δt, and rapier takes one step of Δt without
//! gravity or forces. Without contact rapier's step reproduces the new pose,
//! and it is not used (the coupled update stays exact). Where rapier applied
//! a contact impulse, its pose replaces the new one and the velocity change
//! it made (impulse / mass, at the contact point, so spin too) is added to
//! the body's end-of-step velocity. Walls are the container (four slabs
//! outside it), planes (half-spaces) and fixed bodies; bodies with a
//! prescribed law are not colliders (a free body can pass through one).
//! Why this and not rapier's own integration: rapier's semi-implicit Euler
//! is first order under a constant load (see [`crate::free`]) where the
//! coupled update is the fluid's scheme.

//!
//! ## One bookkeeping for 2D and 3D
//! [`Coupled`] holds the slots, the stage sums, the snapshot and the contact
//! world for any [`Rigid`] body: [`FreeBody`] here (3 degrees of freedom) and
//! [`crate::free3::FreeBody3`] in [`crate::coupled3`] (6). What differs, the
//! state's numbers, its derivative, the symplectic corrector and the rapier
//! world, is the trait's.

use crate::free::{parry_shape, FreeBody, FreeState, MassProps};
use crate::scene::{Kinematics, Motion, Scene, Shape, Solid};
use rapier2d_f64::prelude::*;
use std::fmt::Debug;

/// A free rigid body as the coupled integration sees it, in one dimension.
pub trait Rigid: Copy + Debug + PartialEq + Sized {
    /// Pose and rates.
    type State: Copy + Debug + PartialEq;
    /// The state's numbers in one array (and a derivative's).
    type Flat: Copy + Debug + PartialEq + Default + AsRef<[f64]> + AsMut<[f64]>;
    /// A force or an acceleration.
    type Lin: Copy + Debug + PartialEq + Default;
    /// A torque or an angular acceleration (scene frame).
    type Ang: Copy + Debug + PartialEq + Default;
    /// The rapier world of the contact pass.
    type Contact: Debug;

    /// The free body of `solid` (validated by sph-scene) at rest at its scene
    /// pose, with the initial velocity and spin `motion` gives; fluid density
    /// `rho0`.
    fn of_solid(solid: &Solid, motion: &Motion, rho0: f64) -> Self;
    /// The scene's gravity (zero without the effect).
    fn gravity(scene: &Scene) -> Self::Lin;
    /// The current state.
    fn state(&self) -> &Self::State;
    /// The current state, to change.
    fn state_mut(&mut self) -> &mut Self::State;
    /// The numbers of `s`.
    fn flat(s: &Self::State) -> Self::Flat;
    /// The state of numbers `y`; `end`: at a step's end (3D normalises its
    /// quaternion there).
    fn unflat(y: &Self::Flat, end: bool) -> Self::State;
    /// The time derivative of the current state under force `f` at G, torque
    /// `tau` about G and gravity `g`.
    fn derivative(&self, f: Self::Lin, tau: Self::Ang, g: Self::Lin) -> Self::Flat;
    /// The acceleration of G and the angular acceleration (scene frame) under
    /// the same load.
    fn accelerations(&self, f: Self::Lin, tau: Self::Ang, g: Self::Lin) -> (Self::Lin, Self::Ang);
    /// The symplectic corrector from `y0` with the load of the half step.
    fn corrector(&mut self, y0: &Self::State, f: Self::Lin, tau: Self::Ang, g: Self::Lin, dt: f64);
    /// Pose and rates about the t = 0 centre of gravity, with the latest
    /// accelerations `acc` and `alpha`.
    fn kinematics(&self, acc: Self::Lin, alpha: Self::Ang) -> Kinematics;
    /// True when every number of the state is finite.
    fn is_finite(&self) -> bool;
    /// The contact world of `slots` among the scene's fixed walls.
    fn contact(scene: &Scene, slots: &[Slot<Self>]) -> Self::Contact;
    /// Contact over the step just taken (see the module notes); how many
    /// bodies rapier moved.
    fn resolve(contact: &mut Self::Contact, slots: &mut [Slot<Self>], dt: f64) -> usize;
}

/// One free body of a coupled run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slot<B: Rigid> {
    /// Index of its solid in the scene.
    pub solid: usize,
    /// Mass properties and the state at the current stage.
    pub body: B,
    /// State at the start of the step.
    pub(crate) y0: B::State,
    /// RK4 weighted sums of the stage derivatives.
    ksum: B::Flat,
    /// The fluid's force on the body from the latest evaluation (N; per unit
    /// depth in 2D).
    pub force: B::Lin,
    /// The fluid's torque about G from the latest evaluation (N m; per unit
    /// depth in 2D).
    pub torque: B::Ang,
    /// Acceleration of G from the latest evaluation (m/s²).
    pub acc: B::Lin,
    /// Angular acceleration (scene frame) from the latest evaluation (rad/s²).
    pub alpha: B::Ang,
}

impl<B: Rigid> Slot<B> {
    fn deriv(&self, g: B::Lin) -> B::Flat {
        self.body.derivative(self.force, self.torque, g)
    }
}

/// The free bodies of a run: states, the integrator's bookkeeping, contact.
#[derive(Debug)]
pub struct Coupled<B: Rigid> {
    /// One per free body, in solid order.
    pub slots: Vec<Slot<B>>,
    /// Per solid: its slot, if free.
    slot_of: Vec<Option<usize>>,
    gravity: B::Lin,
    saved: Vec<Slot<B>>,
    contact: B::Contact,
}

impl<B: Rigid> Coupled<B> {
    /// The free bodies of a validated scene (`None`: none is free). Mass
    /// properties come from the shape and density; the centre of gravity is
    /// the scene's reference point of the solid.
    pub fn from_scene(scene: &Scene) -> Option<Self> {
        let rho0 = scene.fluid.as_ref().map(|f| f.rho0).unwrap_or(1.0);
        let mut slots = Vec::new();
        let mut slot_of = vec![None; scene.solids.len()];
        for (i, s) in scene.solids.iter().enumerate() {
            let Some(m) = s.motion.as_ref().filter(|m| m.is_free()) else {
                continue;
            };
            let body = B::of_solid(s, m, rho0);
            slot_of[i] = Some(slots.len());
            slots.push(Slot {
                solid: i,
                body,
                y0: *body.state(),
                ksum: B::Flat::default(),
                force: B::Lin::default(),
                torque: B::Ang::default(),
                acc: B::Lin::default(),
                alpha: B::Ang::default(),
            });
        }
        if slots.is_empty() {
            return None;
        }
        let contact = B::contact(scene, &slots);
        Some(Coupled {
            slots,
            slot_of,
            gravity: B::gravity(scene),
            saved: Vec::new(),
            contact,
        })
    }

    /// The slot of solid `s`, if it is free.
    pub fn slot(&self, s: usize) -> Option<&Slot<B>> {
        self.slots.get(self.slot_of.get(s).copied().flatten()?)
    }

    /// Pose and rates of free solid `s` at the current stage, as a
    /// [`Kinematics`] about its t = 0 centre of gravity (the acceleration is
    /// the latest evaluation's).
    pub fn kinematics(&self, s: usize) -> Option<Kinematics> {
        let sl = self.slot(s)?;
        Some(sl.body.kinematics(sl.acc, sl.alpha))
    }

    /// Set the fluid's force and torque about G on free solid `s`: its
    /// derivative becomes a = F/m + g and the angular acceleration from
    /// Euler's equations (τ/I in 2D).
    pub fn set_load(&mut self, s: usize, force: B::Lin, torque: B::Ang) {
        let g = self.gravity;
        let Some(k) = self.slot_of.get(s).copied().flatten() else {
            return;
        };
        let sl = &mut self.slots[k];
        sl.force = force;
        sl.torque = torque;
        (sl.acc, sl.alpha) = sl.body.accelerations(force, torque, g);
    }

    /// Start a step: keep the state as y0.
    pub fn begin_step(&mut self) {
        for sl in &mut self.slots {
            sl.y0 = *sl.body.state();
            sl.ksum = B::Flat::default();
        }
    }

    /// After RK4 evaluation with weight `w`: accumulate the stage derivative;
    /// place the next stage at y0 + `c` k, or with `last` the step's end at
    /// y0 + `d6` Σ w k (d6 = Δt/6).
    pub fn rk4_stage(&mut self, w: f64, c: f64, last: bool, d6: f64) {
        let g = self.gravity;
        for sl in &mut self.slots {
            let (d, y0) = (sl.deriv(g), B::flat(&sl.y0));
            let mut y = y0;
            let parts = sl.ksum.as_mut().iter_mut().zip(y.as_mut());
            for ((ks, y), (d, y0)) in parts.zip(d.as_ref().iter().zip(y0.as_ref())) {
                *ks += d * w;
                *y = if last { y0 + *ks * d6 } else { y0 + d * c };
            }
            *sl.body.state_mut() = B::unflat(&y, last);
        }
    }

    /// The symplectic scheme's predictor: keep y0, then move by `half` with
    /// the derivative of the evaluation at the step's start.
    pub fn half_step(&mut self, half: f64) {
        self.begin_step();
        let g = self.gravity;
        for sl in &mut self.slots {
            let (d, mut y) = (sl.deriv(g), B::flat(&sl.y0));
            for (y, d) in y.as_mut().iter_mut().zip(d.as_ref()) {
                *y += d * half;
            }
            *sl.body.state_mut() = B::unflat(&y, false);
        }
    }

    /// The symplectic corrector: v1 = v0 + Δt a_½, x1 = x0 + Δt/2 (v0 + v1),
    /// and the rotation as [`Rigid::corrector`] says.
    pub fn finish_symplectic(&mut self, dt: f64) {
        let g = self.gravity;
        for sl in &mut self.slots {
            let y0 = sl.y0;
            sl.body.corrector(&y0, sl.force, sl.torque, g, dt);
        }
    }

    /// Keep the whole state (a failed step is replayed from it).
    pub fn snapshot(&mut self) {
        self.saved.clone_from(&self.slots);
    }

    /// Put back the state of [`Self::snapshot`].
    pub fn restore(&mut self) {
        if self.saved.len() == self.slots.len() {
            self.slots.clone_from(&self.saved);
        }
    }

    /// Contact over the step just taken (length `dt`): see the module notes.
    /// Returns how many bodies rapier moved.
    pub fn resolve_contacts(&mut self, dt: f64) -> usize {
        if !(dt > 0.0) {
            return 0;
        }
        B::resolve(&mut self.contact, &mut self.slots, dt)
    }

    /// A report on the first free body whose state is not finite.
    pub fn non_finite(&self) -> Option<String> {
        let sl = self.slots.iter().find(|sl| !sl.body.is_finite())?;
        Some(format!(
            "(free body: solid {}, state {:?}, last fluid force {:?}, torque {:?})",
            sl.solid,
            sl.body.state(),
            sl.force,
            sl.torque
        ))
    }
}

/// The 2D free bodies of a run.
pub type Coupled2 = Coupled<FreeBody>;

impl Rigid for FreeBody {
    type State = FreeState;
    /// (x_G, y_G, θ, u, v, ω).
    type Flat = [f64; 6];
    type Lin = [f64; 2];
    type Ang = f64;
    type Contact = world::World;

    fn of_solid(solid: &Solid, m: &Motion, rho0: f64) -> Self {
        let density = m.free_density(rho0).unwrap_or(rho0);
        let o = m.cog_offset();
        // sph-scene validates free bodies (2D, positive density, a shape
        // with area), so the mass properties exist.
        let mut props = MassProps::of(&solid.shape, density, [o[0], o[1]])
            .expect("a validated free body has mass properties");
        let g = solid.reference_point();
        props.cog = [g[0], g[1]];
        let mut body = FreeBody::at_rest(props);
        if let Motion::Free {
            velocity: Some(v), ..
        } = m
        {
            body.state.vel = [v[0], v[1]];
        }
        body.state.omega = m.initial_spin()[2];
        body
    }

    fn gravity(scene: &Scene) -> [f64; 2] {
        let g = scene.effects.gravity.as_ref();
        g.map(|g| [g.g[0], g.g[1]]).unwrap_or([0.0; 2])
    }

    fn state(&self) -> &FreeState {
        &self.state
    }

    fn state_mut(&mut self) -> &mut FreeState {
        &mut self.state
    }

    fn flat(s: &FreeState) -> [f64; 6] {
        [s.cog[0], s.cog[1], s.angle, s.vel[0], s.vel[1], s.omega]
    }

    fn unflat(y: &[f64; 6], _end: bool) -> FreeState {
        FreeState {
            cog: [y[0], y[1]],
            angle: y[2],
            vel: [y[3], y[4]],
            omega: y[5],
        }
    }

    fn derivative(&self, f: [f64; 2], tau: f64, g: [f64; 2]) -> [f64; 6] {
        let ([ax, ay], alpha) = self.accelerations(f, tau, g);
        let s = &self.state;
        [s.vel[0], s.vel[1], s.omega, ax, ay, alpha]
    }

    fn accelerations(&self, f: [f64; 2], tau: f64, g: [f64; 2]) -> ([f64; 2], f64) {
        let (m, inertia) = (self.props.mass, self.props.inertia);
        ([f[0] / m + g[0], f[1] / m + g[1]], tau / inertia)
    }

    /// θ1 = θ0 + Δt/2 (ω0 + ω1), ω1 = ω0 + Δt α_½.
    fn corrector(&mut self, y0: &FreeState, f: [f64; 2], tau: f64, g: [f64; 2], dt: f64) {
        let (acc, alpha) = self.accelerations(f, tau, g);
        let s = &mut self.state;
        for k in 0..2 {
            s.vel[k] = y0.vel[k] + dt * acc[k];
            s.cog[k] = y0.cog[k] + 0.5 * dt * (y0.vel[k] + s.vel[k]);
        }
        s.omega = y0.omega + dt * alpha;
        s.angle = y0.angle + 0.5 * dt * (y0.omega + s.omega);
    }

    fn kinematics(&self, acc: [f64; 2], alpha: f64) -> Kinematics {
        let (st, g0) = (&self.state, self.props.cog);
        Kinematics {
            offset: [st.cog[0] - g0[0], st.cog[1] - g0[1], 0.0],
            angle: st.angle,
            velocity: [st.vel[0], st.vel[1], 0.0],
            omega: st.omega,
            acceleration: [acc[0], acc[1], 0.0],
            alpha,
            spin: None,
        }
    }

    fn is_finite(&self) -> bool {
        Self::flat(&self.state).iter().all(|x| x.is_finite())
    }

    fn contact(scene: &Scene, slots: &[Slot<Self>]) -> world::World {
        Contact::new(scene, slots)
    }

    fn resolve(contact: &mut world::World, slots: &mut [Slot<Self>], dt: f64) -> usize {
        contact.resolve(slots, dt)
    }
}

crate::rapier_world::contact_world!(rapier2d_f64);
use world::material;

/// The contact world (see [`crate::rapier_world`]).
type Contact = world::World;

impl Contact {
    fn new(scene: &Scene, slots: &[Slot<FreeBody>]) -> Self {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let span = crate::rapier_world::domain_span(scene);
        let mut fixed = |c: ColliderBuilder| {
            colliders.insert(material(c).build());
        };
        for s in &scene.solids {
            if s.motion.is_some() {
                continue;
            }
            match &s.shape {
                Shape::Container { min, max } => {
                    let (lo, hi) = ([min[0], min[1]], [max[0], max[1]]);
                    let (mx, my) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
                    let (hx, hy) = (0.5 * (hi[0] - lo[0]) + span, 0.5 * (hi[1] - lo[1]) + span);
                    let t = 0.5 * span;
                    for (c, h) in [
                        ([lo[0] - t, my], [t, hy]),
                        ([hi[0] + t, my], [t, hy]),
                        ([mx, lo[1] - t], [hx, t]),
                        ([mx, hi[1] + t], [hx, t]),
                    ] {
                        fixed(ColliderBuilder::cuboid(h[0], h[1]).translation(vector![c[0], c[1]]));
                    }
                }
                Shape::Plane { point, normal } => {
                    let n = Vector::new(normal[0], normal[1]);
                    fixed(
                        ColliderBuilder::halfspace(UnitVector::new_normalize(-n))
                            .translation(vector![point[0], point[1]]),
                    );
                }
                other => {
                    if let Some((sh, c)) = parry_shape(other) {
                        fixed(ColliderBuilder::new(sh).translation(vector![c[0], c[1]]));
                    }
                }
            }
        }
        let mut handles = Vec::new();
        let mut size = 0.0f64;
        for sl in slots {
            let p = sl.body.props;
            let shape = &scene.solids[sl.solid].shape;
            let (sh, c) = parry_shape(shape).expect("a validated free body has a parry shape");
            let aabb = sh.compute_local_aabb();
            size = size.max((aabb.maxs - aabb.mins).norm());
            let rb = RigidBodyBuilder::dynamic()
                .translation(vector![p.cog[0], p.cog[1]])
                .can_sleep(false)
                .additional_mass_properties(MassProperties::new(
                    point![0.0, 0.0],
                    p.mass,
                    p.inertia,
                ))
                .build();
            let h = bodies.insert(rb);
            let col = material(ColliderBuilder::new(sh))
                .translation(vector![c[0] - p.cog[0], c[1] - p.cog[1]])
                .build();
            let ch = colliders.insert_with_parent(col, h, &mut bodies);
            handles.push((h, ch));
        }
        Contact::from_sets(bodies, colliders, handles, size)
    }

    fn resolve(&mut self, slots: &mut [Slot<FreeBody>], dt: f64) -> usize {
        let mut mean = Vec::with_capacity(slots.len());
        for (sl, &(h, _)) in slots.iter().zip(&self.handles) {
            let (y0, y1) = (sl.y0, sl.body.state);
            let v = [(y1.cog[0] - y0.cog[0]) / dt, (y1.cog[1] - y0.cog[1]) / dt];
            let w = (y1.angle - y0.angle) / dt;
            let rb = &mut self.bodies[h];
            rb.set_position(Isometry::new(vector![y0.cog[0], y0.cog[1]], y0.angle), true);
            rb.set_linvel(vector![v[0], v[1]], true);
            rb.set_angvel(w, true);
            mean.push((v, w));
        }
        self.step(dt);
        let mut moved = 0;
        for ((sl, &(h, ch)), (v, w)) in slots.iter_mut().zip(&self.handles).zip(mean) {
            if !self.touched(ch) {
                continue;
            }
            moved += 1;
            let rb = &self.bodies[h];
            let y0 = sl.y0;
            let t = rb.translation();
            let turn = (rb.rotation() * Rotation::new(-y0.angle)).angle();
            let (lv, av) = (*rb.linvel(), rb.angvel());
            let s = &mut sl.body.state;
            s.cog = [t.x, t.y];
            s.angle = y0.angle + turn;
            s.vel = [s.vel[0] + lv.x - v[0], s.vel[1] + lv.y - v[1]];
            s.omega += av - w;
        }
        moved
    }
}

/// The free bodies of a run, in the scene's dimension: 3 degrees of freedom
/// each in 2D ([`Coupled2`]), 6 in 3D ([`crate::coupled3::Coupled3`]).
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum FreeBodies {
    /// 2D.
    Plane(Coupled2),
    /// 3D.
    Space(crate::coupled3::Coupled3),
}

/// `$body` with `$c` the coupled bodies of either dimension.
macro_rules! each {
    ($self:expr, $c:ident => $body:expr) => {
        match $self {
            FreeBodies::Plane($c) => $body,
            FreeBodies::Space($c) => $body,
        }
    };
}

impl FreeBodies {
    /// The free bodies of a validated scene (`None`: none is free).
    pub fn from_scene(scene: &Scene) -> Option<Self> {
        if scene.dim == 3 {
            crate::coupled3::Coupled3::from_scene(scene).map(FreeBodies::Space)
        } else {
            Coupled2::from_scene(scene).map(FreeBodies::Plane)
        }
    }

    /// Pose and rates of free solid `s` at the current stage.
    pub fn kinematics(&self, s: usize) -> Option<Kinematics> {
        each!(self, c => c.kinematics(s))
    }

    /// The fluid's force and torque about G on free solid `s` (three entries
    /// each; in 2D the force's x, y and the torque's z are used).
    pub fn set_load(&mut self, s: usize, force: [f64; 3], torque: [f64; 3]) {
        match self {
            FreeBodies::Plane(c) => c.set_load(s, [force[0], force[1]], torque[2]),
            FreeBodies::Space(c) => c.set_load(s, force.into(), torque.into()),
        }
    }

    /// Start a step.
    pub fn begin_step(&mut self) {
        each!(self, c => c.begin_step())
    }

    /// RK4 bookkeeping ([`Coupled::rk4_stage`]).
    pub fn rk4_stage(&mut self, w: f64, c: f64, last: bool, d6: f64) {
        each!(self, b => b.rk4_stage(w, c, last, d6))
    }

    /// The symplectic predictor ([`Coupled::half_step`]).
    pub fn half_step(&mut self, half: f64) {
        each!(self, c => c.half_step(half))
    }

    /// The symplectic corrector ([`Coupled::finish_symplectic`]).
    pub fn finish_symplectic(&mut self, dt: f64) {
        each!(self, c => c.finish_symplectic(dt))
    }

    /// Keep the whole state.
    pub fn snapshot(&mut self) {
        each!(self, c => c.snapshot())
    }

    /// Put back the state of [`Self::snapshot`].
    pub fn restore(&mut self) {
        each!(self, c => c.restore())
    }

    /// Contact over the step just taken (rapier); how many bodies it moved.
    pub fn resolve_contacts(&mut self, dt: f64) -> usize {
        each!(self, c => c.resolve_contacts(dt))
    }

    /// A report on the first free body whose state is not finite.
    pub fn non_finite(&self) -> Option<String> {
        each!(self, c => c.non_finite())
    }
}
