//! The stages of free, two-way coupled bodies (issue 13; see
//! [`crate::coupled`]): the fluid's load on each free body after the
//! interaction pass, and rapier's contact pass after each step. Assembled only
//! for a scene with a free body.

use super::{BodyTable, Stage, StepCtx};
use crate::bodies::solid_forces_among;
use crate::fields::{Array, Fields};
use sph_core::Vector;
use std::sync::{Arc, OnceLock};

/// The fluid's force and torque on every free body, from the state of this
/// evaluation (ghosts placed and mirrored at the stage pose), set as the
/// body's load: its derivative for the integrator.
#[derive(Debug)]
pub struct FreeBodyForces<V: Vector> {
    /// The scene's bodies.
    pub table: Arc<BodyTable<V>>,
    /// 2ρ0ν_eff of the interaction pass (0 without a viscous term).
    pub visc: f64,
    /// The free bodies' ghosts (indices into the ghost list), found once.
    ghosts: OnceLock<Vec<u32>>,
}

impl<V: Vector> FreeBodyForces<V> {
    /// The stage for `table` with the interaction pass's viscous coefficient.
    pub fn new(table: Arc<BodyTable<V>>, visc: f64) -> Self {
        FreeBodyForces {
            table,
            visc,
            ghosts: OnceLock::new(),
        }
    }
}

impl<V: Vector> Stage<V> for FreeBodyForces<V> {
    fn name(&self) -> &'static str {
        "free bodies: fluid force and torque"
    }
    fn writes(&self) -> &'static [Array] {
        &[]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        let t = &self.table;
        let ids = self.ghosts.get_or_init(|| {
            (0..f.ghosts.len() as u32)
                .filter(|&g| {
                    let s = f.ghosts[g as usize].solid as usize;
                    t.laws
                        .get(s)
                        .and_then(Option::as_ref)
                        .is_some_and(|m| m.is_free())
                })
                .collect()
        });
        let centres: Vec<[f64; 3]> = (0..t.laws.len())
            .map(|s| {
                t.kinematics(s, cx.time)
                    .map_or(t.pivots[s], |k| k.place(t.pivots[s], t.pivots[s]))
            })
            .collect();
        let forces = solid_forces_among(f, cx.consts, self.visc, &centres, Some(ids));
        t.with_free(|c| {
            for (s, fs) in forces.iter().enumerate() {
                c.set_load(s, fs.total(), fs.torque);
            }
        });
    }
}

/// Body–wall and body–body contact over the step just taken (rapier), before
/// the ghosts are placed at the step's end.
#[derive(Debug)]
pub struct BodyContact<V: Vector>(pub Arc<BodyTable<V>>);

impl<V: Vector> Stage<V> for BodyContact<V> {
    fn name(&self) -> &'static str {
        "free bodies: contact (rapier)"
    }
    fn writes(&self) -> &'static [Array] {
        &[]
    }
    fn run(&self, _: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        self.0.with_free(|c| c.resolve_contacts(cx.dt));
    }
}
