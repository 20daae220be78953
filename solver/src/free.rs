//! Free rigid bodies in 2D (issue 13): mass properties from the body's shape
//! and density (rapier's `parry2d` shape library), an offset centre of
//! gravity, and the rigid-body equations of motion under the fluid's force
//! and torque.
//!
//! ## Mass properties
//! The mass is ρ_b A (per unit depth), ρ_b from a density or a density ratio
//! times ρ0. The moment of inertia is the shape's about its centroid (parry's
//! `mass_properties`, the same for a uniform body) moved to the centre of
//! gravity by the parallel-axis theorem, I_G = I_c + m |d|² with d the CoG
//! offset from the centroid. This is the convention for a body whose mass
//! is shifted without a stated distribution (the paper's §V.B box); it is the
//! inertia of the uniform shape about the point G.
//!
//! ## Why this integrates the body itself
//! rapier steps bodies with semi-implicit Euler (v += a dt, then x += v dt,
//! over its substeps), whose position error under a constant force is first
//! order in dt (`cargo run --release -p sph-solver --example
//! free_body_integrators` measures it: 1.25e-4 m and 2.5e-4 rad after 1 s at
//! a = 1 m/s², α = 2 rad/s², dt = 1e-3 s, rapier2d-f64 0.26 defaults; this
//! module's update: 2.2e-16 m and 4.4e-16 rad). Over a step
//! the fluid force is held at its value from the step's start, so the exact
//! update for a constant force and torque is used instead:
//! x += v dt + ½ a dt², v += a dt (and the same for θ, ω), exact to round-off
//! for constant loads and second order for the coupled problem. Contact
//! (body–wall, body–body) is for rapier's contact solver, not this module.

use rapier2d_f64::parry::math::Point;
use rapier2d_f64::parry::shape::SharedShape;
use sph_scene::Shape;

/// Mass, inertia and CoG of a rigid body (2D, per unit depth).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProps {
    /// Mass (kg per unit depth).
    pub mass: f64,
    /// Moment of inertia about the centre of gravity (kg m² per unit depth).
    pub inertia: f64,
    /// Centre of gravity in the scene frame at t = 0 (m).
    pub cog: [f64; 2],
}

/// Why a body's mass properties cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MassPropsError {
    /// Containers and planes are walls, not bodies.
    #[error("a {0} is a wall, not a free body")]
    NotABody(&'static str),
    /// The shape has no area (or the polygon is not convex-hullable).
    #[error("the shape has no area")]
    Degenerate,
    /// Density not positive and finite.
    #[error("density {0} is not a positive number")]
    Density(f64),
}

/// The shape as parry sees it, with the scene position of its local origin:
/// a ball, a cuboid, the convex hull of a polygon (scene coordinates, origin
/// at 0), an ellipse as the convex polygon of 64 points on it (contact only;
/// its mass properties are closed-form). `None` for walls and degenerate
/// shapes.
pub fn parry_shape(shape: &Shape) -> Option<(SharedShape, [f64; 2])> {
    let xy = |v: &[f64]| {
        [
            v.first().copied().unwrap_or(0.0),
            v.get(1).copied().unwrap_or(0.0),
        ]
    };
    match shape {
        // 3D only (the 2D scene refuses them); no free motion yet.
        Shape::Container { .. } | Shape::Plane { .. } | Shape::Mesh { .. } | Shape::Hull { .. } => {
            None
        }
        Shape::Circle { center, radius } => Some((SharedShape::ball(*radius), xy(center))),
        Shape::Rectangle { min, max } => {
            let (lo, hi) = (xy(min), xy(max));
            Some((
                SharedShape::cuboid(0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1])),
                [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])],
            ))
        }
        Shape::Ellipse {
            center,
            semi_axes,
            angle_deg,
        } => {
            let (s, c) = angle_deg.to_radians().sin_cos();
            let [a, b] = *semi_axes;
            let pts: Vec<Point<f64>> = (0..64)
                .map(|k| {
                    let t = 2.0 * std::f64::consts::PI * k as f64 / 64.0;
                    let (u, v) = (a * t.cos(), b * t.sin());
                    Point::new(c * u - s * v, s * u + c * v)
                })
                .collect();
            Some((SharedShape::convex_polyline(pts)?, *center))
        }
        Shape::Polygon { vertices } => {
            let pts: Vec<Point<f64>> = vertices.iter().map(|v| Point::new(v[0], v[1])).collect();
            Some((SharedShape::convex_hull(&pts)?, [0.0, 0.0]))
        }
    }
}

/// The shape's area centroid and, for `density`, mass and inertia about the
/// centroid (parry's mass properties; an ellipse in closed form, parry has
/// none: m = ρπab, I = m(a² + b²)/4). A polygon's are its convex hull's.
fn shape_props(shape: &Shape, density: f64) -> Result<(f64, f64, [f64; 2]), MassPropsError> {
    match shape {
        Shape::Container { .. } => return Err(MassPropsError::NotABody("container")),
        Shape::Plane { .. } => return Err(MassPropsError::NotABody("plane")),
        Shape::Ellipse {
            center, semi_axes, ..
        } => {
            let [a, b] = *semi_axes;
            let m = density * std::f64::consts::PI * a * b;
            return Ok((m, 0.25 * m * (a * a + b * b), *center));
        }
        _ => {}
    }
    let (s, offset) = parry_shape(shape).ok_or(MassPropsError::Degenerate)?;
    let mp = s.mass_properties(density);
    let c = [offset[0] + mp.local_com.x, offset[1] + mp.local_com.y];
    Ok((mp.mass(), mp.principal_inertia(), c))
}

impl MassProps {
    /// Mass properties of `shape` at `density` (kg/m²) with the centre of
    /// gravity `cog_offset` from the shape's centroid (see the module notes).
    pub fn of(shape: &Shape, density: f64, cog_offset: [f64; 2]) -> Result<Self, MassPropsError> {
        if !(density.is_finite() && density > 0.0) {
            return Err(MassPropsError::Density(density));
        }
        let (mass, ic, c) = shape_props(shape, density)?;
        if !(mass.is_finite() && mass > 0.0) {
            return Err(MassPropsError::Degenerate);
        }
        let d2 = cog_offset[0].powi(2) + cog_offset[1].powi(2);
        Ok(Self {
            mass,
            inertia: ic + mass * d2,
            cog: [c[0] + cog_offset[0], c[1] + cog_offset[1]],
        })
    }
}

/// The state of a free body: its centre of gravity, rotation from the scene
/// orientation, and their rates.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FreeState {
    /// Centre of gravity (m).
    pub cog: [f64; 2],
    /// Rotation (rad, counter-clockwise).
    pub angle: f64,
    /// Velocity of the CoG (m/s).
    pub vel: [f64; 2],
    /// Angular velocity (rad/s).
    pub omega: f64,
}

/// A free rigid body: mass properties and state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeBody {
    /// Mass properties.
    pub props: MassProps,
    /// Current state.
    pub state: FreeState,
}

impl FreeBody {
    /// A body at rest at its scene pose.
    pub fn at_rest(props: MassProps) -> Self {
        Self {
            props,
            state: FreeState {
                cog: props.cog,
                ..FreeState::default()
            },
        }
    }

    /// Advance by `dt` under `force` (N) at the CoG and `torque` (N m) about
    /// the CoG, both held constant over the step (plus gravity `g`, m/s²):
    /// the exact update for constant loads.
    pub fn step(&mut self, force: [f64; 2], torque: f64, g: [f64; 2], dt: f64) {
        let m = self.props.mass;
        let a = [force[0] / m + g[0], force[1] / m + g[1]];
        let alpha = torque / self.props.inertia;
        let s = &mut self.state;
        for ((x, v), a) in s.cog.iter_mut().zip(s.vel.iter_mut()).zip(a) {
            *x += *v * dt + 0.5 * a * dt * dt;
            *v += a * dt;
        }
        s.angle += s.omega * dt + 0.5 * alpha * dt * dt;
        s.omega += alpha * dt;
    }

    /// Where a point `x0` of the body at t = 0 is now.
    pub fn place(&self, x0: [f64; 2]) -> [f64; 2] {
        let (sn, cs) = self.state.angle.sin_cos();
        let (dx, dy) = (x0[0] - self.props.cog[0], x0[1] - self.props.cog[1]);
        [
            self.state.cog[0] + cs * dx - sn * dy,
            self.state.cog[1] + sn * dx + cs * dy,
        ]
    }

    /// The torque about the CoG of a force `f` with torque `tau_ref` about
    /// the point `c` (as [`crate::bodies`] reports them, about the body's
    /// reference point where it is now): τ_G = τ_c + (c − x_G) × f.
    pub fn torque_about_cog(&self, c: [f64; 2], f: [f64; 2], tau_ref: f64) -> f64 {
        let r = [c[0] - self.state.cog[0], c[1] - self.state.cog[1]];
        tau_ref + r[0] * f[1] - r[1] * f[0]
    }
}
