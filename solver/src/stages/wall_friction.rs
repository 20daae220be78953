//! Wall friction by a log-law wall function.

use super::{Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use crate::geometry::SolidGeom;
use sph_core::Vector;

/// The wall-friction stage with its law.
#[derive(Clone, Copy, Debug)]
pub struct WallFriction(pub WallLaw);

impl<V: Vector> Stage<V> for WallFriction {
    fn name(&self) -> &'static str {
        "wall friction (log law)"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Deriv]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        wall_friction(f, cx.consts, cx.solids, self.0);
    }
}

/// Constants of the log-law wall function (see [`crate::scene::WallFriction`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallLaw {
    /// Kinematic viscosity of the real fluid ν (m²/s).
    pub nu: f64,
    /// von Kármán constant κ.
    pub kappa: f64,
    /// Smooth-wall intercept B.
    pub b: f64,
}

impl WallLaw {
    /// y⁺ where the viscous sublayer u⁺ = y⁺ meets the log law.
    fn y_plus_switch(&self) -> f64 {
        // Fixed point of y = ln(y)/κ + B (11.06 for κ = 0.41, B = 5.2).
        let mut y: f64 = 11.0;
        for _ in 0..50 {
            y = y.max(1.0).ln() / self.kappa + self.b;
        }
        y
    }

    /// Friction velocity u* for tangential speed `ut` ≥ 0 at wall distance
    /// `y` > 0: the viscous sublayer below y⁺ = 11.06, the log law above it
    /// (Newton on u*, started from the sublayer value, monotone and bracketed).
    pub fn friction_velocity(&self, ut: f64, y: f64) -> f64 {
        if !(ut > 0.0 && y > 0.0) {
            return 0.0;
        }
        let lam = (self.nu * ut / y).sqrt();
        if lam * y / self.nu <= self.y_plus_switch() {
            return lam;
        }
        // g(u) = u (ln(y u / ν)/κ + B) − ut, increasing for y u/ν > e^{-1-κB}.
        let mut u = lam;
        for _ in 0..60 {
            let l = (y * u / self.nu).ln();
            let g = u * (l / self.kappa + self.b) - ut;
            let dg = (l + 1.0) / self.kappa + self.b;
            let next = (u - g / dg).max(0.5 * u);
            if (next - u).abs() <= 1e-14 * u {
                u = next;
                break;
            }
            u = next;
        }
        u
    }
}

/// Wall friction: every fluid particle within Δx of a solid surface (the
/// first layer) decelerates along its tangential velocity by u*²/Δx, the
/// log-law wall stress τ = ρ u*² acting on a layer Δx thick, with u* taken at
/// the layer's centre y = Δx/2. Normal motion is left to the ghost particles.
pub fn wall_friction<V: Vector>(
    f: &mut Fields<V>,
    ctx: &Ctx<V>,
    solids: &[SolidGeom<V>],
    law: WallLaw,
) {
    let n = f.n_fluid;
    let dx = ctx.dx;
    let pos = &f.pos[..n];
    let vel = &f.vel[..n];
    par_for_each(&mut f.deriv[..n], |i, d| {
        let x = pos[i];
        let mut best: Option<(f64, V)> = None;
        for s in solids {
            if let Some((dist, nrm)) = s.wall_distance(x) {
                if dist < dx && best.is_none_or(|b| dist < b.0) {
                    best = Some((dist, nrm));
                }
            }
        }
        if let Some((_, nrm)) = best {
            let u = vel[i];
            let ut = u - nrm * u.dot(nrm);
            let s = ut.length();
            if s > 0.0 {
                let us = law.friction_velocity(s, 0.5 * dx);
                d.acc -= ut * (us * us / (dx * s));
            }
        }
    });
}
