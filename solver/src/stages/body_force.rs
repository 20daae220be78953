//! Toy effect (experiment): a constant body force on every fluid particle.

use super::{Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Fields};
use sph_core::Vector;

/// Adds a constant acceleration to every fluid particle.
#[derive(Clone, Copy, Debug)]
pub struct BodyForce<V: Vector>(pub V);

impl<V: Vector> Stage<V> for BodyForce<V> {
    fn name(&self) -> &'static str {
        "body force (toy)"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Deriv]
    }
    fn run(&self, f: &mut Fields<V>, _cx: &StepCtx<'_, V>) {
        let (a, n) = (self.0, f.n_fluid);
        par_for_each(&mut f.deriv[..n], |_, d| d.acc += a);
    }
}
