//! Free-surface detection (Marrone et al. 2010), once per step.

use super::{NeighbourWalk, Stage, StepCtx};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use sph_core::Vector;

/// The free-surface detection stage with its two λ thresholds.
#[derive(Clone, Copy, Debug)]
pub struct FreeSurfaceDetection {
    /// λ at or below which a particle is on the surface.
    pub lambda_surface: f64,
    /// λ above which a particle is interior.
    pub lambda_interior: f64,
}

impl<V: Vector> Stage<V> for FreeSurfaceDetection {
    fn name(&self) -> &'static str {
        "free-surface detection"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Flags]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        free_surface(f, cx.consts, self.lambda_surface, self.lambda_interior);
    }
}

/// Free-surface flags (Marrone et al. 2010): λ ≤ λ_s → surface; λ > λ_i →
/// interior; in between, surface unless a neighbour lies in the scan region
/// (the cone of half-angle π/4 about n_i within √2 h, or the ball of radius h
/// around x_i + h n_i beyond it).
pub fn free_surface<V: Vector>(
    f: &mut Fields<V>,
    ctx: &Ctx<V>,
    lambda_surface: f64,
    lambda_interior: f64,
) {
    let grid = &f.grid;
    free_surface_kernel(
        (&f.pos, &f.lambda, &f.normal),
        grid,
        ctx,
        (lambda_surface, lambda_interior),
        &mut f.flags[..f.n_fluid],
    );
}

/// [`free_surface`] over the neighbours `walk` names (the dual scheme's pair
/// list).
pub fn free_surface_over<V: Vector, G: NeighbourWalk<V>>(
    f: &mut Fields<V>,
    walk: &G,
    ctx: &Ctx<V>,
    lambda_surface: f64,
    lambda_interior: f64,
) {
    free_surface_kernel(
        (&f.pos, &f.lambda, &f.normal),
        walk,
        ctx,
        (lambda_surface, lambda_interior),
        &mut f.flags[..f.n_fluid],
    );
}

fn free_surface_kernel<V: Vector, G: NeighbourWalk<V>>(
    (pos, lambda, normal): (&[V], &[f64], &[V]),
    grid: &G,
    ctx: &Ctx<V>,
    (lambda_surface, lambda_interior): (f64, f64),
    flags: &mut [u32],
) {
    let h = ctx.kernel.h;
    let sqrt2h2 = 2.0 * h * h;
    let cos45 = std::f64::consts::FRAC_1_SQRT_2;
    par_for_each(flags, |i, fl| {
        let lam = lambda[i];
        let surface = if lam <= lambda_surface {
            true
        } else if lam > lambda_interior {
            false
        } else {
            let nrm = normal[i];
            let t = nrm * h;
            let mut blocked = false;
            grid.walk(pos, i, |_, xij, r2| {
                if blocked {
                    return;
                }
                let xji = -xij;
                if r2 >= sqrt2h2 {
                    if (xji - t).length_squared() < h * h {
                        blocked = true;
                    }
                } else if xji.dot(nrm) > cos45 * r2.sqrt() {
                    blocked = true;
                }
            });
            !blocked
        };
        use sph_core::frame::flags::FREE_SURFACE;
        if surface {
            *fl |= FREE_SURFACE;
        } else {
            *fl &= !FREE_SURFACE;
        }
    });
}
