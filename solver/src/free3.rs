//! Free rigid bodies in 3D (issue 13, 6 degrees of freedom): mass properties
//! of a box or a sphere with an offset centre of gravity, and the rigid-body
//! equations of motion with the orientation as a unit quaternion.
//!
//! ## Mass properties
//! m = ρ_b V. About the centroid a box of sides (a, b, c) has
//! I_c = m/12 diag(b² + c², a² + c², a² + b²) and a sphere I_c = 2/5 m r² E.
//! A centre of gravity offset by d from the centroid gets the parallel-axis
//! tensor I_G = I_c + m (|d|² E − d dᵀ) (as in 2D, the uniform shape's inertia
//! about G; [`crate::free`]). The tensor is in the body frame, the scene axes
//! at t = 0; with an offset off a symmetry axis it is not diagonal, and the
//! equations below take the full tensor.
//!
//! ## Equations of motion
//! State (x_G, q, v_G, ω_b): ω_b the angular velocity in the body frame, q
//! the rotation from the t = 0 orientation. With the load F (N) at G and the
//! torque τ (N m) about G, both in the scene frame, and gravity g:
//! ẋ = v, q̇ = ½ q ⊗ (0, ω_b), v̇ = F/m + g, and Euler's equations in the body
//! frame I ω̇_b = τ_b − ω_b × I ω_b with τ_b = q⁻¹ τ q. The gyroscopic term
//! ω_b × I ω_b is what makes a torque-free body precess (the
//! `torque_free_symmetric_top_precesses` test checks the closed form). The
//! quaternion is integrated as four numbers and normalised at the end of each
//! step (its rotations use q/|q|, so the ODE is smooth off the unit sphere
//! and its exact solution stays on it).
//!
//! [`FreeBody3::step`] takes one classical RK4 step under a load held fixed
//! over the step (the no-fluid dynamics tests); the coupled run integrates
//! the same derivative with the fluid's scheme ([`crate::coupled3`]).

use glam::{DMat3, DQuat, DVec3};
use sph_scene::Shape;

pub use crate::free::MassPropsError;

/// Mass, inertia tensor and CoG of a 3D rigid body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProps3 {
    /// Mass (kg).
    pub mass: f64,
    /// Inertia tensor about G in the body frame (kg m²).
    pub inertia: DMat3,
    /// Its inverse.
    pub inv_inertia: DMat3,
    /// Centre of gravity in the scene frame at t = 0 (m).
    pub cog: [f64; 3],
}

fn v3(v: &[f64]) -> DVec3 {
    DVec3::new(
        v.first().copied().unwrap_or(0.0),
        v.get(1).copied().unwrap_or(0.0),
        v.get(2).copied().unwrap_or(0.0),
    )
}

impl MassProps3 {
    /// Mass properties of a box (`rectangle`) or sphere (`circle`) of
    /// `density` (kg/m³) with the CoG `cog_offset` from its centroid.
    pub fn of(shape: &Shape, density: f64, cog_offset: [f64; 3]) -> Result<Self, MassPropsError> {
        if !(density.is_finite() && density > 0.0) {
            return Err(MassPropsError::Density(density));
        }
        let (mass, ic, c) = match shape {
            Shape::Container { .. } => return Err(MassPropsError::NotABody("container")),
            Shape::Plane { .. } => return Err(MassPropsError::NotABody("plane")),
            Shape::Rectangle { min, max } => {
                let (lo, hi) = (v3(min), v3(max));
                let s = hi - lo;
                let m = density * s.x * s.y * s.z;
                let d = DVec3::new(
                    s.y * s.y + s.z * s.z,
                    s.x * s.x + s.z * s.z,
                    s.x * s.x + s.y * s.y,
                ) * (m / 12.0);
                (m, DMat3::from_diagonal(d), 0.5 * (lo + hi))
            }
            Shape::Circle { center, radius } => {
                let m = density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
                (
                    m,
                    DMat3::from_diagonal(DVec3::splat(0.4 * m * radius * radius)),
                    v3(center),
                )
            }
            _ => return Err(MassPropsError::Degenerate),
        };
        if !(mass.is_finite() && mass > 0.0) {
            return Err(MassPropsError::Degenerate);
        }
        let d = DVec3::from_array(cog_offset);
        let outer = DMat3::from_cols(d * d.x, d * d.y, d * d.z);
        let inertia = ic + (DMat3::IDENTITY * d.length_squared() - outer) * mass;
        let inv = inertia.inverse();
        if !inv.is_finite() {
            return Err(MassPropsError::Degenerate);
        }
        Ok(Self {
            mass,
            inertia,
            inv_inertia: inv,
            cog: (c + d).to_array(),
        })
    }
}

/// The state of a 3D free body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeState3 {
    /// Centre of gravity (m).
    pub cog: DVec3,
    /// Rotation from the t = 0 orientation (normalised at step ends).
    pub rot: DQuat,
    /// Velocity of G (m/s).
    pub vel: DVec3,
    /// Angular velocity in the body frame (rad/s).
    pub omega_b: DVec3,
}

impl FreeState3 {
    /// At rest at `cog`, not turned.
    pub fn at_rest(cog: [f64; 3]) -> Self {
        Self {
            cog: DVec3::from_array(cog),
            rot: DQuat::IDENTITY,
            vel: DVec3::ZERO,
            omega_b: DVec3::ZERO,
        }
    }

    /// The unit rotation.
    pub fn rotation(&self) -> DQuat {
        self.rot.normalize()
    }

    /// Angular velocity in the scene frame (rad/s).
    pub fn omega(&self) -> DVec3 {
        self.rotation().mul_vec3(self.omega_b)
    }

    /// The 13 numbers (x, q as x y z w, v, ω_b).
    pub fn flat(&self) -> [f64; 13] {
        let (x, q, v, w) = (self.cog, self.rot, self.vel, self.omega_b);
        [
            x.x, x.y, x.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z, w.x, w.y, w.z,
        ]
    }

    /// From [`Self::flat`]'s numbers.
    pub fn from_flat(y: &[f64; 13]) -> Self {
        Self {
            cog: DVec3::new(y[0], y[1], y[2]),
            rot: DQuat::from_xyzw(y[3], y[4], y[5], y[6]),
            vel: DVec3::new(y[7], y[8], y[9]),
            omega_b: DVec3::new(y[10], y[11], y[12]),
        }
    }

    /// True when every number is finite.
    pub fn is_finite(&self) -> bool {
        self.flat().iter().all(|x| x.is_finite())
    }
}

/// The time derivative of the state under force `f` and torque `tau` (scene
/// frame, about G) and gravity `g`, as [`FreeState3::flat`]'s numbers; also
/// the body-frame angular acceleration.
pub fn derivative(
    p: &MassProps3,
    s: &FreeState3,
    f: DVec3,
    tau: DVec3,
    g: DVec3,
) -> ([f64; 13], DVec3) {
    let a = f / p.mass + g;
    let tau_b = s.rotation().inverse().mul_vec3(tau);
    let w = s.omega_b;
    let wdot = p.inv_inertia * (tau_b - w.cross(p.inertia * w));
    let qd = s.rot * DQuat::from_xyzw(w.x, w.y, w.z, 0.0) * 0.5;
    let v = s.vel;
    (
        [
            v.x, v.y, v.z, qd.x, qd.y, qd.z, qd.w, a.x, a.y, a.z, wdot.x, wdot.y, wdot.z,
        ],
        wdot,
    )
}

/// A 3D free rigid body: mass properties and state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeBody3 {
    /// Mass properties.
    pub props: MassProps3,
    /// Current state.
    pub state: FreeState3,
}

impl FreeBody3 {
    /// A body at rest at its scene pose.
    pub fn at_rest(props: MassProps3) -> Self {
        Self {
            props,
            state: FreeState3::at_rest(props.cog),
        }
    }

    /// One RK4 step of `dt` under `force` (N, at G) and `torque` (N m, about
    /// G), both in the scene frame and held over the step, plus gravity `g`.
    pub fn step(&mut self, force: [f64; 3], torque: [f64; 3], g: [f64; 3], dt: f64) {
        let (f, tau, g) = (
            DVec3::from_array(force),
            DVec3::from_array(torque),
            DVec3::from_array(g),
        );
        let y0 = self.state.flat();
        let mut sum = [0.0; 13];
        let mut y = y0;
        for (w, c) in [(1.0, 0.5), (2.0, 0.5), (2.0, 1.0), (1.0, 0.0)] {
            let (k, _) = derivative(&self.props, &FreeState3::from_flat(&y), f, tau, g);
            for i in 0..13 {
                sum[i] += w * k[i];
                y[i] = y0[i] + c * dt * k[i];
            }
        }
        for i in 0..13 {
            y[i] = y0[i] + dt / 6.0 * sum[i];
        }
        let mut s = FreeState3::from_flat(&y);
        s.rot = s.rot.normalize();
        self.state = s;
    }

    /// Where a point `x0` of the body at t = 0 is now.
    pub fn place(&self, x0: [f64; 3]) -> [f64; 3] {
        let r = DVec3::from_array(x0) - DVec3::from_array(self.props.cog);
        (self.state.cog + self.state.rotation().mul_vec3(r)).to_array()
    }
}
