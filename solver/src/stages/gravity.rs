//! Gravity: a constant body force on every fluid particle.

use super::{Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use sph_core::Vector;

/// Adds `ctx.gravity` to every fluid acceleration.
#[derive(Clone, Copy, Debug)]
pub struct Gravity;

impl<V: Vector> Stage<V> for Gravity {
    fn name(&self) -> &'static str {
        "gravity"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Deriv]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        gravity(f, cx.consts);
    }
}

/// Add the gravity body force to every fluid acceleration.
pub fn gravity<V: Vector>(f: &mut Fields<V>, ctx: &Ctx<V>) {
    let g = ctx.gravity;
    let n = f.n_fluid;
    par_for_each(&mut f.deriv[..n], |_, d| d.acc += g);
}
