//! Wall penetration guard, once per step.

use super::{Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Fields};
use crate::geometry::SolidGeom;
use sph_core::Vector;

/// The wall-guard stage.
#[derive(Clone, Copy, Debug)]
pub struct WallGuard;

impl<V: Vector> Stage<V> for WallGuard {
    fn name(&self) -> &'static str {
        "wall penetration guard"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Pos, Array::Vel]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        wall_guard(f, cx.solids, cx.consts.dx);
    }
}

/// Safeguard of the ghost-particle walls: a fluid particle found inside a solid
/// after a step (violent impacts at coarse resolution can push one through the
/// pressure barrier) is put back on the fluid side of the closest surface point,
/// 0.1 Δx from it, and loses its velocity component into the wall.
pub fn wall_guard<V: Vector>(f: &mut Fields<V>, solids: &[SolidGeom<V>], dx: f64) {
    let n = f.n_fluid;
    par_for_each((&mut f.pos[..n], &mut f.vel[..n]), |_, (x, u)| {
        for s in solids {
            if s.contains(*x) {
                let c = s.closest_surface_point(*x);
                let d = c - *x;
                let l = d.length();
                if l > 0.0 {
                    let nrm = d * (1.0 / l);
                    *x = c + nrm * (0.1 * dx);
                    let un = u.dot(nrm);
                    if un < 0.0 {
                        *u -= nrm * un;
                    }
                }
            }
        }
    });
}
