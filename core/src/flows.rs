//! Analytic velocity fields for kinematic scenes and FTLE validation.
//!
//! A scene file names one flow as a tagged table, for example
//!
//! ```toml
//! [flow]
//! type = "double-gyre"   # Shadden, Lekien & Marsden (2005)
//! a = 0.1                # stream-function amplitude A (length²/time)
//! epsilon = 0.25         # oscillation amplitude ε (dimensionless)
//! omega = 0.6283185307   # angular frequency ω (1/time)
//! ```
//!
//! or `type = "linear"` with a 3×3 row-major velocity-gradient matrix `a`
//! (`u = a·x`; 2D uses the top-left 2×2 block), or `type = "abc"` with `a`, `b`, `c`
//! (Arnold–Beltrami–Childress flow, 3D). Unknown keys are errors.
//!
//! Positions and velocities are `[f64; 3]` (2D flows ignore and return zero for the
//! third component). [`AnalyticFlow::rk4_step`] is the classical fourth-order
//! Runge–Kutta step; [`AnalyticFlow::advect_all`] applies it to a particle set in
//! parallel (deterministic: each particle is independent).

use crate::math::Vector;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// An analytic velocity field `u(x, t)`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum AnalyticFlow {
    /// The double gyre on `[0, 2] × [0, 1]` (Shadden, Lekien & Marsden 2005, Physica D
    /// 212, 271–304): `ψ = A sin(π f(x,t)) sin(π y)`,
    /// `f = ε sin(ωt) x² + (1 − 2ε sin(ωt)) x`, `u = −∂ψ/∂y`, `v = ∂ψ/∂x`. 2D only.
    DoubleGyre {
        /// Amplitude `A` of the stream function (length²/time; 0.1 in the paper).
        a: f64,
        /// Oscillation amplitude `ε` (dimensionless; 0 gives the steady gyre).
        epsilon: f64,
        /// Angular frequency `ω` of the oscillation (1/time; 2π/10 in the paper).
        omega: f64,
    },
    /// A linear field `u = a·x` with a constant velocity gradient `a` (1/time),
    /// row-major: `u_r = Σ_c a[r][c] x_c`. In 2D only the top-left 2×2 block acts.
    /// The exact flow map over a time `T` is `expm(a T)` ([`expm3`]).
    Linear {
        /// Velocity gradient, row-major (1/time).
        a: [[f64; 3]; 3],
    },
    /// The Arnold–Beltrami–Childress flow (3D, 2π-periodic):
    /// `u = A sin z + C cos y`, `v = B sin x + A cos z`, `w = C sin y + B cos x`.
    Abc {
        /// Coefficient `A` (length/time).
        a: f64,
        /// Coefficient `B` (length/time).
        b: f64,
        /// Coefficient `C` (length/time).
        c: f64,
    },
    /// A uniform stream `u = value` (length/time), 2D and 3D (the third
    /// component is ignored in 2D); for channels with inflow and outflow.
    Uniform {
        /// The velocity, three components (length/time).
        value: [f64; 3],
    },
}

/// Why an [`AnalyticFlow`] is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FlowValidateError {
    /// A parameter is NaN or infinite.
    #[error("flow parameter `{key}` must be finite, got {value}")]
    NonFinite {
        /// The scene-file key of the parameter.
        key: &'static str,
        /// Its value.
        value: f64,
    },
    /// The flow exists only in another dimension.
    #[error("flow `{flow}` is {flow_dim}D, the scene is {scene_dim}D")]
    WrongDimension {
        /// The flow's `type` name.
        flow: &'static str,
        /// The dimension the flow is defined in.
        flow_dim: usize,
        /// The dimension asked for.
        scene_dim: usize,
    },
}

impl AnalyticFlow {
    /// The scene-file `type` name of this flow.
    pub fn type_name(&self) -> &'static str {
        match self {
            AnalyticFlow::DoubleGyre { .. } => "double-gyre",
            AnalyticFlow::Linear { .. } => "linear",
            AnalyticFlow::Abc { .. } => "abc",
            AnalyticFlow::Uniform { .. } => "uniform",
        }
    }

    /// The dimension the flow is defined in; `None` when it works in 2D and 3D.
    pub fn dim(&self) -> Option<usize> {
        match self {
            AnalyticFlow::DoubleGyre { .. } => Some(2),
            AnalyticFlow::Linear { .. } => None,
            AnalyticFlow::Abc { .. } => Some(3),
            AnalyticFlow::Uniform { .. } => None,
        }
    }

    /// Check that every parameter is finite and, when `scene_dim` is given, that
    /// the flow exists in that dimension.
    pub fn validate(&self, scene_dim: Option<usize>) -> Result<(), FlowValidateError> {
        let check = |key: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(FlowValidateError::NonFinite { key, value })
            }
        };
        match self {
            AnalyticFlow::DoubleGyre { a, epsilon, omega } => {
                check("a", *a)?;
                check("epsilon", *epsilon)?;
                check("omega", *omega)?;
            }
            AnalyticFlow::Linear { a } => {
                for v in a.iter().flatten() {
                    check("a", *v)?;
                }
            }
            AnalyticFlow::Abc { a, b, c } => {
                check("a", *a)?;
                check("b", *b)?;
                check("c", *c)?;
            }
            AnalyticFlow::Uniform { value } => {
                for v in value {
                    check("value", *v)?;
                }
            }
        }
        if let (Some(flow_dim), Some(scene_dim)) = (self.dim(), scene_dim) {
            if flow_dim != scene_dim {
                return Err(FlowValidateError::WrongDimension {
                    flow: self.type_name(),
                    flow_dim,
                    scene_dim,
                });
            }
        }
        Ok(())
    }

    /// Velocity `u(x, t)` (length/time) at position `x` (length) and time `t`.
    #[inline]
    pub fn velocity(&self, x: [f64; 3], t: f64) -> [f64; 3] {
        match *self {
            AnalyticFlow::DoubleGyre { a, epsilon, omega } => {
                let s = epsilon * (omega * t).sin();
                let f = s * x[0] * x[0] + (1.0 - 2.0 * s) * x[0];
                let dfdx = 2.0 * s * x[0] + 1.0 - 2.0 * s;
                let (sf, cf) = (PI * f).sin_cos();
                let (sy, cy) = (PI * x[1]).sin_cos();
                [-PI * a * sf * cy, PI * a * cf * sy * dfdx, 0.0]
            }
            AnalyticFlow::Linear { a } => [
                a[0][0] * x[0] + a[0][1] * x[1] + a[0][2] * x[2],
                a[1][0] * x[0] + a[1][1] * x[1] + a[1][2] * x[2],
                a[2][0] * x[0] + a[2][1] * x[1] + a[2][2] * x[2],
            ],
            AnalyticFlow::Abc { a, b, c } => {
                let (sx, cx) = x[0].sin_cos();
                let (sy, cy) = x[1].sin_cos();
                let (sz, cz) = x[2].sin_cos();
                [a * sz + c * cy, b * sx + a * cz, c * sy + b * cx]
            }
            AnalyticFlow::Uniform { value } => value,
        }
    }

    /// One classical RK4 step of `dx/dt = u(x, t)` from `(x, t)` over `dt`, in all
    /// three components (for 2D use [`AnalyticFlow::advect_all`], which keeps the
    /// third component at zero).
    #[inline]
    pub fn rk4_step(&self, x: [f64; 3], t: f64, dt: f64) -> [f64; 3] {
        self.rk4_step_dim(x, t, dt, 3)
    }

    /// RK4 step in the first `dim` components (the others stay as given).
    #[inline]
    fn rk4_step_dim(&self, x: [f64; 3], t: f64, dt: f64, dim: usize) -> [f64; 3] {
        let axpy = |x: [f64; 3], k: [f64; 3], s: f64| {
            let mut y = x;
            for d in 0..dim {
                y[d] += s * k[d];
            }
            y
        };
        let k1 = self.velocity(x, t);
        let k2 = self.velocity(axpy(x, k1, 0.5 * dt), t + 0.5 * dt);
        let k3 = self.velocity(axpy(x, k2, 0.5 * dt), t + 0.5 * dt);
        let k4 = self.velocity(axpy(x, k3, dt), t + dt);
        let mut y = x;
        for d in 0..dim {
            y[d] += dt / 6.0 * (k1[d] + 2.0 * k2[d] + 2.0 * k3[d] + k4[d]);
        }
        y
    }

    /// Advance every position in `pos` by one RK4 step from `t` over `dt` (rayon;
    /// the result does not depend on the thread count). 2D positions use the
    /// top-left 2×2 block of a linear flow.
    pub fn advect_all<V: Vector>(&self, pos: &mut [V], t: f64, dt: f64) {
        pos.par_iter_mut().for_each(|p| {
            let y = self.rk4_step_dim(p.to_xyz(), t, dt, V::DIM);
            *p = V::from_xyz(y);
        });
    }

    /// The velocity gradient `∂u_r/∂x_c` (1/time) at `x` and `t`, row-major,
    /// in closed form (2D flows: zero third row and column).
    pub fn velocity_gradient(&self, x: [f64; 3], t: f64) -> [[f64; 3]; 3] {
        match *self {
            AnalyticFlow::DoubleGyre { a, epsilon, omega } => {
                let s = epsilon * (omega * t).sin();
                let f = s * x[0] * x[0] + (1.0 - 2.0 * s) * x[0];
                let fx = 2.0 * s * x[0] + 1.0 - 2.0 * s;
                let (sf, cf) = (PI * f).sin_cos();
                let (sy, cy) = (PI * x[1]).sin_cos();
                let k = PI * PI * a;
                [
                    [-k * cf * fx * cy, k * sf * sy, 0.0],
                    [
                        PI * a * sy * (-PI * sf * fx * fx + 2.0 * s * cf),
                        k * cf * cy * fx,
                        0.0,
                    ],
                    [0.0; 3],
                ]
            }
            AnalyticFlow::Linear { a } => a,
            AnalyticFlow::Abc { a, b, c } => {
                let (sx, cx) = x[0].sin_cos();
                let (sy, cy) = x[1].sin_cos();
                let (sz, cz) = x[2].sin_cos();
                [
                    [0.0, -c * sy, a * cz],
                    [b * cx, 0.0, -a * sz],
                    [-b * sx, c * cy, 0.0],
                ]
            }
            AnalyticFlow::Uniform { .. } => [[0.0; 3]; 3],
        }
    }

    /// One RK4 step of a tracer and of its flow-map gradient `F = ∂x/∂X`
    /// (row-major) in the first `dim` components: `dx/dt = u`,
    /// `dF/dt = ∇u F`, stage by stage as [`AnalyticFlow::advect_all`] moves
    /// the tracer, so `F` is the exact derivative of the discrete RK4 map
    /// the tracers follow (no finite-difference offset; the FTLE reference
    /// of the study and the composed-FTLE tests).
    pub fn tangent_rk4_step(
        &self,
        x: [f64; 3],
        f: [[f64; 3]; 3],
        t: f64,
        dt: f64,
        dim: usize,
    ) -> ([f64; 3], [[f64; 3]; 3]) {
        let dim = dim.min(3);
        type M = [[f64; 3]; 3];
        let rhs = |x: [f64; 3], f: &M, t: f64| {
            let u = self.velocity(x, t);
            let g = self.velocity_gradient(x, t);
            let mut l = [[0.0; 3]; 3];
            for r in 0..dim {
                for c in 0..dim {
                    l[r][c] = (0..dim).map(|k| g[r][k] * f[k][c]).sum();
                }
            }
            (u, l)
        };
        let axpy = |x: [f64; 3], f: &M, k: [f64; 3], l: &M, s: f64| {
            let (mut y, mut g) = (x, *f);
            for r in 0..dim {
                y[r] += s * k[r];
                for c in 0..dim {
                    g[r][c] += s * l[r][c];
                }
            }
            (y, g)
        };
        let (k1, l1) = rhs(x, &f, t);
        let (x2, f2) = axpy(x, &f, k1, &l1, 0.5 * dt);
        let (k2, l2) = rhs(x2, &f2, t + 0.5 * dt);
        let (x3, f3) = axpy(x, &f, k2, &l2, 0.5 * dt);
        let (k3, l3) = rhs(x3, &f3, t + 0.5 * dt);
        let (x4, f4) = axpy(x, &f, k3, &l3, dt);
        let (k4, l4) = rhs(x4, &f4, t + dt);
        let (mut y, mut g) = (x, f);
        for r in 0..dim {
            y[r] += dt / 6.0 * (k1[r] + 2.0 * k2[r] + 2.0 * k3[r] + k4[r]);
            for c in 0..dim {
                g[r][c] += dt / 6.0 * (l1[r][c] + 2.0 * l2[r][c] + 2.0 * l3[r][c] + l4[r][c]);
            }
        }
        (y, g)
    }

    /// Integrate one position from `t0` to `t1` with `steps` equal RK4 steps in
    /// the first `dim` components (2 or 3; `steps = 0` returns `x`).
    pub fn integrate(&self, x: [f64; 3], t0: f64, t1: f64, steps: usize, dim: usize) -> [f64; 3] {
        if steps == 0 {
            return x;
        }
        let dt = (t1 - t0) / steps as f64;
        let mut y = x;
        for s in 0..steps {
            y = self.rk4_step_dim(y, t0 + s as f64 * dt, dt, dim.min(3));
        }
        y
    }
}

/// Matrix exponential `expm(a)` of a 3×3 row-major matrix by scaling and squaring
/// of an 18-term Taylor series (accurate to a few ulps for the moderate norms of
/// `a·T` in tests; the flow map of [`AnalyticFlow::Linear`] over `T` is `expm(a T)`).
pub fn expm3(a: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let norm = a
        .iter()
        .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if !norm.is_finite() {
        return [[f64::NAN; 3]; 3];
    }
    let mut squarings = 0u32;
    let mut scale = 1.0;
    while norm * scale > 0.5 && squarings < 1100 {
        scale *= 0.5;
        squarings += 1;
    }
    let mul = |x: &[[f64; 3]; 3], y: &[[f64; 3]; 3]| {
        let mut z = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                z[r][c] = (0..3).map(|k| x[r][k] * y[k][c]).sum();
            }
        }
        z
    };
    let mut s = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            s[r][c] = a[r][c] * scale;
        }
    }
    let mut result = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut term = result;
    for k in 1..=18 {
        term = mul(&term, &s);
        for row in term.iter_mut() {
            for v in row.iter_mut() {
                *v /= k as f64;
            }
        }
        for r in 0..3 {
            for c in 0..3 {
                result[r][c] += term[r][c];
            }
        }
    }
    for _ in 0..squarings {
        result = mul(&result, &result);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    /// Double gyre velocity against central differences of ψ (u = −∂ψ/∂y, v = ∂ψ/∂x).
    #[test]
    fn double_gyre_velocity_is_the_curl_of_psi() {
        let (a, eps, om) = (0.1, 0.25, 2.0 * PI / 10.0);
        let flow = AnalyticFlow::DoubleGyre {
            a,
            epsilon: eps,
            omega: om,
        };
        let psi = |x: f64, y: f64, t: f64| {
            let s = eps * (om * t).sin();
            let f = s * x * x + (1.0 - 2.0 * s) * x;
            a * (PI * f).sin() * (PI * y).sin()
        };
        let d = 1e-6;
        for &(x, y, t) in &[(0.3, 0.2, 0.0), (1.2, 0.7, 2.5), (1.9, 0.9, 7.1)] {
            let u = flow.velocity([x, y, 0.0], t);
            let dpdy = (psi(x, y + d, t) - psi(x, y - d, t)) / (2.0 * d);
            let dpdx = (psi(x + d, y, t) - psi(x - d, y, t)) / (2.0 * d);
            assert!((u[0] + dpdy).abs() < 1e-8, "u at ({x},{y},{t})");
            assert!((u[1] - dpdx).abs() < 1e-8, "v at ({x},{y},{t})");
            assert_eq!(u[2], 0.0);
        }
    }

    /// The closed-form gradient of every flow against central differences
    /// of its velocity (offset 1e-6: truncation ~1e-12, round-off ~1e-10).
    #[test]
    fn velocity_gradient_matches_central_differences() {
        let flows = [
            (
                AnalyticFlow::DoubleGyre {
                    a: 0.1,
                    epsilon: 0.25,
                    omega: PI / 5.0,
                },
                2,
            ),
            (
                AnalyticFlow::Linear {
                    a: [[0.3, 1.0, -0.2], [-0.5, -0.3, 0.2], [0.1, 0.4, 0.0]],
                },
                3,
            ),
            (
                AnalyticFlow::Abc {
                    a: 3f64.sqrt(),
                    b: 2f64.sqrt(),
                    c: 1.0,
                },
                3,
            ),
            (
                AnalyticFlow::Uniform {
                    value: [1.0, 2.0, 3.0],
                },
                3,
            ),
        ];
        let d = 1e-6;
        for (flow, dim) in flows {
            for &(x, t) in &[
                ([0.3, 0.2, 0.4], 0.0),
                ([1.2, 0.7, 2.0], 2.5),
                ([1.9, 0.9, 5.0], 7.1),
            ] {
                let g = flow.velocity_gradient(x, t);
                for c in 0..dim {
                    let (mut xp, mut xm) = (x, x);
                    xp[c] += d;
                    xm[c] -= d;
                    let (up, um) = (flow.velocity(xp, t), flow.velocity(xm, t));
                    for r in 0..3 {
                        let fd = (up[r] - um[r]) / (2.0 * d);
                        assert!(
                            (g[r][c] - fd).abs() < 1e-8,
                            "{} d u{r}/d x{c} at {x:?}, t = {t}: {} against {fd}",
                            flow.type_name(),
                            g[r][c]
                        );
                    }
                }
            }
        }
    }

    /// The tangent step's F is the derivative of the RK4 map: central
    /// differences of 50 RK4 steps of the double gyre and the ABC flow agree
    /// to 1e-7, and the tracer moves exactly as `advect_all` moves it.
    #[test]
    fn tangent_rk4_step_is_the_derivative_of_the_rk4_map() {
        let gyre = AnalyticFlow::DoubleGyre {
            a: 0.1,
            epsilon: 0.25,
            omega: PI / 5.0,
        };
        let abc = AnalyticFlow::Abc {
            a: 3f64.sqrt(),
            b: 2f64.sqrt(),
            c: 1.0,
        };
        let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        for (flow, dim, x0) in [(gyre, 2, [0.7, 0.4, 0.0]), (abc, 3, [1.0, 2.0, 0.5])] {
            let (dt, steps) = (0.02, 50);
            let (mut x, mut f) = (x0, eye);
            for s in 0..steps {
                (x, f) = flow.tangent_rk4_step(x, f, s as f64 * dt, dt, dim);
            }
            let plain = flow.integrate(x0, 0.0, dt * steps as f64, steps, dim);
            assert_eq!(x, plain, "{}: the tracer", flow.type_name());
            let d = 1e-6;
            for c in 0..dim {
                let (mut xp, mut xm) = (x0, x0);
                xp[c] += d;
                xm[c] -= d;
                let yp = flow.integrate(xp, 0.0, dt * steps as f64, steps, dim);
                let ym = flow.integrate(xm, 0.0, dt * steps as f64, steps, dim);
                for r in 0..3 {
                    let fd = if r < dim {
                        (yp[r] - ym[r]) / (2.0 * d)
                    } else {
                        f[r][c]
                    };
                    assert!(
                        (f[r][c] - fd).abs() < 1e-7,
                        "{} F[{r}][{c}]: {} against {fd}",
                        flow.type_name(),
                        f[r][c]
                    );
                }
            }
        }
    }

    /// RK4 on a linear field matches expm(A T): global error O(dt⁴).
    #[test]
    fn rk4_matches_expm_for_linear_flow() {
        let a = [[0.3, 1.0, 0.0], [-0.5, -0.3, 0.2], [0.1, 0.0, 0.0]];
        let flow = AnalyticFlow::Linear { a };
        let x0 = [0.4, -0.2, 0.7];
        let y = flow.integrate(x0, 0.0, 2.0, 200, 3);
        let mut a2 = a;
        a2.iter_mut().flatten().for_each(|v| *v *= 2.0);
        let e = expm3(a2);
        for r in 0..3 {
            let exact: f64 = (0..3).map(|c| e[r][c] * x0[c]).sum();
            assert!((y[r] - exact).abs() < 1e-9, "component {r}");
        }
    }

    /// 2D advection ignores the third row/column of a linear flow.
    #[test]
    fn advect_all_2d_uses_top_left_block() {
        let flow = AnalyticFlow::Linear {
            a: [[0.0, 1.0, 5.0], [0.0, 0.0, 5.0], [7.0, 7.0, 7.0]],
        };
        let mut pos = vec![DVec2::new(0.0, 1.0); 3];
        flow.advect_all(&mut pos, 0.0, 0.5);
        for p in &pos {
            assert!((p.x - 0.5).abs() < 1e-15 && (p.y - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn expm_of_rotation_generator_is_rotation() {
        let th = 1.3;
        let e = expm3([[0.0, -th, 0.0], [th, 0.0, 0.0], [0.0, 0.0, 0.0]]);
        assert!((e[0][0] - th.cos()).abs() < 1e-14);
        assert!((e[1][0] - th.sin()).abs() < 1e-14);
        assert!((e[2][2] - 1.0).abs() < 1e-14);
    }

    #[test]
    fn validate_rejects_nan_and_wrong_dimension() {
        let f = AnalyticFlow::Abc {
            a: 1.0,
            b: f64::NAN,
            c: 1.0,
        };
        assert!(matches!(
            f.validate(None),
            Err(FlowValidateError::NonFinite { key: "b", .. })
        ));
        let g = AnalyticFlow::DoubleGyre {
            a: 0.1,
            epsilon: 0.0,
            omega: 0.0,
        };
        assert!(g.validate(Some(2)).is_ok());
        assert!(matches!(
            g.validate(Some(3)),
            Err(FlowValidateError::WrongDimension { .. })
        ));
    }
}
