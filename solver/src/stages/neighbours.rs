//! Neighbour search: bring the Verlet list up to date with the positions.

use super::{Stage, StepCtx};
use crate::fields::{Array, Fields};
use sph_core::Vector;

/// Updates `fields.grid` (rebuilt when a particle moved more than half the
/// skin or the particle count changed).
#[derive(Clone, Copy, Debug)]
pub struct Neighbours;

impl<V: Vector> Stage<V> for Neighbours {
    fn name(&self) -> &'static str {
        "neighbour search"
    }
    fn writes(&self) -> &'static [Array] {
        &[]
    }
    fn run(&self, f: &mut Fields<V>, _cx: &StepCtx<'_, V>) {
        let Fields { grid, pos, .. } = f;
        grid.update(pos);
    }
}
