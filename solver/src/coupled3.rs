//! Free rigid bodies two-way coupled with the fluid in 3D (issue 13, 6
//! degrees of freedom per body): the 2D scheme of [`crate::coupled`] with
//! the state of [`crate::free3`].
//!
//! The body state (x_G, q, v_G, ω_b) is integrated by the fluid's scheme as
//! extra unknowns of the same ODE: RK4 with the fluid's weights and stage
//! times, or the symplectic predictor/corrector (the rotation by the midpoint
//! rule q1 = q0 + Δt q̇(½)). The fluid's force and torque about G come from
//! the same evaluation ([`crate::stages::FreeBodyForces`]); the derivative is
//! [`crate::free3::derivative`], Euler's equations in the body frame. The
//! ghost-pressure acceleration lags by one evaluation, as in 2D.
//!
//! Contact is rapier3d-f64's, run on each step's displacement exactly as in
//! 2D ([`crate::coupled`]): every free body starts the rapier step at its
//! pose at the step's start with the constant linear and angular velocity
//! that carry it to its new pose in Δt; where rapier applies a contact
//! impulse its pose replaces the new one and its velocity change is added.
//! Walls are the container (six slabs outside it), planes and fixed bodies.
//! The bookkeeping (slots, stage sums, snapshot) is [`crate::coupled::Coupled`]'s.

use crate::coupled::{Coupled, Rigid, Slot};
use crate::free3::{derivative, FreeBody3, FreeState3, MassProps3};
use crate::scene::{Kinematics, Motion, Scene, Shape, Solid, Spin};
use glam::{DQuat, DVec3};
use rapier3d_f64::na::{Matrix3, Quaternion, Translation3, UnitQuaternion};
use rapier3d_f64::prelude::*;

/// One free body of a coupled 3D run.
pub type Slot3 = Slot<FreeBody3>;

/// The free bodies of a 3D run.
pub type Coupled3 = Coupled<FreeBody3>;

impl Rigid for FreeBody3 {
    type State = FreeState3;
    /// [`FreeState3::flat`]'s numbers.
    type Flat = [f64; 13];
    type Lin = DVec3;
    type Ang = DVec3;
    type Contact = world::World;

    fn of_solid(solid: &Solid, m: &Motion, rho0: f64) -> Self {
        let density = m.free_density(rho0).unwrap_or(rho0);
        // sph-scene validates a 3D free body: a box or a sphere of positive
        // density with its CoG inside.
        let mut props = MassProps3::of(&solid.shape, density, m.cog_offset())
            .expect("a validated 3D free body has mass properties");
        props.cog = solid.reference_point();
        let mut body = FreeBody3::at_rest(props);
        if let Motion::Free {
            velocity: Some(v), ..
        } = m
        {
            body.state.vel = DVec3::new(v[0], v[1], v.get(2).copied().unwrap_or(0.0));
        }
        // ω in the scene frame; at t = 0 the body frame is the scene's.
        body.state.omega_b = DVec3::from_array(m.initial_spin());
        body
    }

    fn gravity(scene: &Scene) -> DVec3 {
        let g = scene.effects.gravity.as_ref();
        g.map(|g| DVec3::new(g.g[0], g.g[1], g.g.get(2).copied().unwrap_or(0.0)))
            .unwrap_or(DVec3::ZERO)
    }

    fn state(&self) -> &FreeState3 {
        &self.state
    }

    fn state_mut(&mut self) -> &mut FreeState3 {
        &mut self.state
    }

    fn flat(s: &FreeState3) -> [f64; 13] {
        s.flat()
    }

    fn unflat(y: &[f64; 13], end: bool) -> FreeState3 {
        let mut s = FreeState3::from_flat(y);
        if end {
            s.rot = s.rot.normalize();
        }
        s
    }

    fn derivative(&self, f: DVec3, tau: DVec3, g: DVec3) -> [f64; 13] {
        derivative(&self.props, &self.state, f, tau, g).0
    }

    fn accelerations(&self, f: DVec3, tau: DVec3, g: DVec3) -> (DVec3, DVec3) {
        let (_, wdot) = derivative(&self.props, &self.state, f, tau, g);
        (
            f / self.props.mass + g,
            self.state.rotation().mul_vec3(wdot),
        )
    }

    /// ω_b1 = ω_b0 + Δt ω̇_b(½), q1 = q0 + Δt q̇(½), normalised.
    fn corrector(&mut self, y0: &FreeState3, f: DVec3, tau: DVec3, g: DVec3, dt: f64) {
        let d = Rigid::derivative(self, f, tau, g);
        let s = &mut self.state;
        let a = DVec3::new(d[7], d[8], d[9]);
        let wdot = DVec3::new(d[10], d[11], d[12]);
        let qd = DQuat::from_xyzw(d[3], d[4], d[5], d[6]);
        s.vel = y0.vel + a * dt;
        s.cog = y0.cog + (y0.vel + s.vel) * (0.5 * dt);
        s.omega_b = y0.omega_b + wdot * dt;
        s.rot = (y0.rot + qd * dt).normalize();
    }

    /// The rotation as [`Kinematics::spin`].
    fn kinematics(&self, acc: DVec3, alpha: DVec3) -> Kinematics {
        let st = &self.state;
        Kinematics {
            offset: (st.cog - DVec3::from_array(self.props.cog)).to_array(),
            velocity: st.vel.to_array(),
            acceleration: acc.to_array(),
            spin: Some(Spin {
                rotation: st.rotation(),
                omega: st.omega().to_array(),
                alpha: alpha.to_array(),
            }),
            ..Kinematics::default()
        }
    }

    fn is_finite(&self) -> bool {
        self.state.is_finite()
    }

    fn contact(scene: &Scene, slots: &[Slot3]) -> world::World {
        Contact3::new(scene, slots)
    }

    fn resolve(contact: &mut world::World, slots: &mut [Slot3], dt: f64) -> usize {
        contact.resolve(slots, dt)
    }
}

fn to_na(q: DQuat) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z))
}

fn iso(x: DVec3, q: DQuat) -> Isometry<f64> {
    Isometry::from_parts(Translation3::new(x.x, x.y, x.z), to_na(q))
}

crate::rapier_world::contact_world!(rapier3d_f64);
use world::material;

/// The contact world (see [`crate::rapier_world`]).
type Contact3 = world::World;

/// A box or sphere of the scene as parry sees it, with its centre.
fn shape3(shape: &Shape) -> Option<(SharedShape, DVec3)> {
    let v = |a: &[f64]| DVec3::new(a[0], a[1], a.get(2).copied().unwrap_or(0.0));
    match shape {
        Shape::Circle { center, radius } => Some((SharedShape::ball(*radius), v(center))),
        Shape::Rectangle { min, max } => {
            let (lo, hi) = (v(min), v(max));
            let h = 0.5 * (hi - lo);
            Some((SharedShape::cuboid(h.x, h.y, h.z), 0.5 * (lo + hi)))
        }
        _ => None,
    }
}

impl Contact3 {
    fn new(scene: &Scene, slots: &[Slot3]) -> Self {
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
                    let (lo, hi) = (DVec3::from_slice(min), DVec3::from_slice(max));
                    let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo) + DVec3::splat(span));
                    let t = 0.5 * span;
                    for k in 0..3 {
                        let mut h = half;
                        h[k] = t;
                        for wall in [lo[k] - t, hi[k] + t] {
                            let mut c = mid;
                            c[k] = wall;
                            fixed(
                                ColliderBuilder::cuboid(h.x, h.y, h.z)
                                    .translation(vector![c.x, c.y, c.z]),
                            );
                        }
                    }
                }
                Shape::Plane { point, normal } => {
                    let n = Vector::new(normal[0], normal[1], normal[2]);
                    fixed(
                        ColliderBuilder::halfspace(UnitVector::new_normalize(-n))
                            .translation(vector![point[0], point[1], point[2]]),
                    );
                }
                other => {
                    if let Some((sh, c)) = shape3(other) {
                        fixed(ColliderBuilder::new(sh).translation(vector![c.x, c.y, c.z]));
                    }
                }
            }
        }
        let mut handles = Vec::new();
        let mut size = 0.0f64;
        for sl in slots {
            let p = sl.body.props;
            let (sh, c) = shape3(&scene.solids[sl.solid].shape)
                .expect("a validated 3D free body is a box or a sphere");
            let aabb = sh.compute_local_aabb();
            size = size.max((aabb.maxs - aabb.mins).norm());
            let i = p.inertia.to_cols_array();
            let rb = RigidBodyBuilder::dynamic()
                .translation(vector![p.cog[0], p.cog[1], p.cog[2]])
                .can_sleep(false)
                .additional_mass_properties(MassProperties::with_inertia_matrix(
                    point![0.0, 0.0, 0.0],
                    p.mass,
                    Matrix3::from_column_slice(&i),
                ))
                .build();
            let h = bodies.insert(rb);
            let d = c - DVec3::from_array(p.cog);
            let col = material(ColliderBuilder::new(sh))
                .translation(vector![d.x, d.y, d.z])
                .build();
            let ch = colliders.insert_with_parent(col, h, &mut bodies);
            handles.push((h, ch));
        }
        Contact3::from_sets(bodies, colliders, handles, size)
    }

    fn resolve(&mut self, slots: &mut [Slot3], dt: f64) -> usize {
        let mut mean = Vec::with_capacity(slots.len());
        for (sl, &(h, _)) in slots.iter().zip(&self.handles) {
            let (y0, y1) = (sl.y0, sl.body.state);
            let v = (y1.cog - y0.cog) / dt;
            let (q0, q1) = (y0.rotation(), y1.rotation());
            let mut dq = q1 * q0.inverse();
            if dq.w < 0.0 {
                dq = -dq;
            }
            let w = dq.to_scaled_axis() / dt;
            let rb = &mut self.bodies[h];
            rb.set_position(iso(y0.cog, q0), true);
            rb.set_linvel(vector![v.x, v.y, v.z], true);
            rb.set_angvel(vector![w.x, w.y, w.z], true);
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
            let (t, r) = (rb.translation(), rb.rotation());
            let (lv, av) = (*rb.linvel(), *rb.angvel());
            let s = &mut sl.body.state;
            let omega = s.omega() + DVec3::new(av.x, av.y, av.z) - w;
            s.cog = DVec3::new(t.x, t.y, t.z);
            s.rot = DQuat::from_xyzw(r.i, r.j, r.k, r.w).normalize();
            s.vel += DVec3::new(lv.x, lv.y, lv.z) - v;
            s.omega_b = s.rot.inverse().mul_vec3(omega);
        }
        moved
    }
}
