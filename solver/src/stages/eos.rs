//! Equation of state p = c0² (ρ − ρ0) and volume m/ρ for the fluid.

use super::{Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use sph_core::Vector;

/// The equation-of-state stage.
#[derive(Clone, Copy, Debug)]
pub struct EquationOfState;

impl<V: Vector> Stage<V> for EquationOfState {
    fn name(&self) -> &'static str {
        "equation of state"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Pressure, Array::Vol]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        equation_of_state(f, cx.consts);
    }
}

/// Equation of state p = c0² (ρ − ρ0) and volume m/ρ for the fluid.
pub fn equation_of_state<V: Vector>(f: &mut Fields<V>, ctx: &Ctx<V>) {
    let n = f.n_fluid;
    let c2 = ctx.c0 * ctx.c0;
    let rho0 = ctx.rho0;
    let (rho, mass) = (&f.rho[..n], &f.mass[..n]);
    par_for_each((&mut f.pressure[..n], &mut f.vol[..n]), |i, (p, v)| {
        *p = c2 * (rho[i] - rho0);
        *v = mass[i] / rho[i];
    });
}
