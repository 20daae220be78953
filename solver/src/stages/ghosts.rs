//! Fixed ghost particles: pressure and velocity mirrored from the fluid.

use super::{Stage, StepCtx, RENORM_COND_MAX};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use crate::geometry::GhostSpec;
use crate::scene::WallCondition;
use sph_core::{Matrix, Vector};

/// The ghost update; `GRAVITY` adds the hydrostatic offset ρ0 g·(x_g − x_m).
#[derive(Clone, Copy, Debug)]
pub struct Ghosts<const GRAVITY: bool>;

impl Ghosts<false> {
    /// The stage, monomorphised on whether gravity acts.
    pub fn new<V: Vector>(gravity: bool) -> Box<dyn Stage<V>> {
        if gravity {
            Box::new(Ghosts::<true>)
        } else {
            Box::new(Ghosts::<false>)
        }
    }
}

impl<V: Vector, const GRAVITY: bool> Stage<V> for Ghosts<GRAVITY> {
    fn name(&self) -> &'static str {
        "ghost particles"
    }
    fn writes(&self) -> &'static [Array] {
        &[Array::Pressure, Array::Rho, Array::Vel, Array::Vol]
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        update_ghosts::<V, GRAVITY>(f, cx.consts);
    }
}

/// Fixed ghost particles (Marrone et al. 2011): pressure and velocity are
/// interpolated at each ghost's mirror point by first-order moving least
/// squares over the fluid within the narrower support of `ctx.interp_kernel`
/// (the fit's bias on curved profiles scales with the support squared),
/// limited to the range of the sampled values (exact for linear fields; Shepard fallback where the
/// moment matrix is ill-conditioned), then mirrored: p_g = p_m + ρ0 g·(x_g − x_m)
/// with gravity, ρ_g from the equation of state; free-slip reverses the normal
/// velocity, no-slip the whole velocity.
pub fn update_ghosts<V: Vector, const GRAVITY: bool>(f: &mut Fields<V>, ctx: &Ctx<V>) {
    mirror_ghosts::<V, GRAVITY, Fixed>(f, ctx, &Fixed);
}

/// The motion of the wall a ghost belongs to, as the ghost update needs it.
/// `MOVING = false` compiles the fixed-wall formulas unchanged.
pub trait WallMotion<V: Vector>: Sync {
    /// Whether any wall moves (false: `wall` is never called).
    const MOVING: bool;
    /// For ghost `spec`: the body velocity at the ghost and at its mirror
    /// point, and the body acceleration at the mirror point (zeros for a
    /// fixed solid).
    fn wall(&self, spec: &GhostSpec<V>) -> (V, V, V);
}

/// Every wall at rest.
#[derive(Clone, Copy, Debug)]
pub struct Fixed;

impl<V: Vector> WallMotion<V> for Fixed {
    const MOVING: bool = false;
    fn wall(&self, _: &GhostSpec<V>) -> (V, V, V) {
        (V::ZERO, V::ZERO, V::ZERO)
    }
}

/// The ghost update of [`update_ghosts`] with walls that may move: with
/// `W::MOVING` the mirrored velocity is the fluid's velocity relative to the
/// body at the mirror point, u_rel = u_m − u_b(x_m), reflected (no-slip: all
/// of it, free-slip: its normal part) and added to the body velocity at the
/// ghost, u_g = u_b(x_g) − u_rel (no-slip; = 2 u_w − u_m for a translating
/// wall); the pressure carries the body's acceleration,
/// p_g = p_m + ρ0 (g − a_b(x_m))·(x_g − x_m).
pub fn mirror_ghosts<V: Vector, const GRAVITY: bool, W: WallMotion<V>>(
    f: &mut Fields<V>,
    ctx: &Ctx<V>,
    motion: &W,
) {
    let n = f.n_fluid;
    let ng = f.ghosts.len();
    if ng == 0 {
        return;
    }
    // A fluid-only grid at the interpolation radius: mirror-point queries then
    // never scan the (often far more numerous) ghosts.
    f.fluid_grid.rebuild(&f.pos[..n]);
    let (vel, vel_g) = f.vel.split_at_mut(n);
    let (pressure, pressure_g) = f.pressure.split_at_mut(n);
    let (vol, vol_g) = f.vol.split_at_mut(n);
    let (pos, grid, ghosts) = (&f.pos[..n], &f.fluid_grid, &f.ghosts);
    let rho_g = &mut f.rho[n..];
    let (vel, pressure, vol) = (&*vel, &*pressure, &*vol);
    let kernel = &ctx.interp_kernel;
    let r2max = kernel.support2();
    let c2 = ctx.c0 * ctx.c0;
    par_for_each(
        (pressure_g, rho_g, vel_g, vol_g),
        |g, (p_out, rho_out, u_out, vol_out)| {
            let spec = &ghosts[g];
            let m = spec.mirror;
            let (mut sw, mut sd, mut sdd) = (0.0, V::ZERO, V::Matrix::ZERO);
            let (mut sp, mut spd, mut su) = (0.0, V::ZERO, V::ZERO);
            let mut sud = V::Matrix::ZERO;
            let (mut pmin, mut pmax, mut umax2) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
            grid.for_each_near(pos, m, |j, dmj, r2| {
                if r2 >= r2max {
                    return;
                }
                let w = kernel.w(r2.sqrt()) * vol[j];
                let d = -dmj; // x_j − m
                sw += w;
                sd += d * w;
                sdd += d.outer(d) * w;
                sp += pressure[j] * w;
                spd += d * (pressure[j] * w);
                su += vel[j] * w;
                sud += vel[j].outer(d) * w;
                pmin = pmin.min(pressure[j]);
                pmax = pmax.max(pressure[j]);
                umax2 = umax2.max(vel[j].length_squared());
            });
            let (ub_g, ub_m, ab_m) = if W::MOVING {
                motion.wall(spec)
            } else {
                (V::ZERO, V::ZERO, V::ZERO)
            };
            let (pg, ug) = if sw <= 0.0 {
                (0.0, ub_g)
            } else if W::MOVING {
                let (pm, um) = mirror_fit(sw, sd, sdd, sp, spd, su, sud, (pmin, pmax, umax2));
                let g = if GRAVITY { ctx.gravity } else { V::ZERO };
                moving_wall_mirror(spec, pm, um, (ub_g, ub_m, ab_m), g, ctx.rho0)
            } else {
                let inv = 1.0 / sw;
                let (xb, pb, ub) = (sd * inv, sp * inv, su * inv);
                // Weighted covariance of positions about the mean, and cross terms.
                let cov = sdd * inv - xb.outer(xb);
                let (mut pm, mut um) = (pb, ub);
                if cov.condition_estimate() < RENORM_COND_MAX {
                    let ci = cov.inverse();
                    let gp = ci.mul_vec(spd * inv - xb * pb); // ∇p
                    let gu = (sud * inv - ub.outer(xb)).mul_mat(&ci); // ∇u, rows = components
                                                                      // Evaluate the linear fit at the mirror point (d = 0): value − grad·x̄.
                    pm = pb - gp.dot(xb);
                    um = ub - gu.mul_vec(xb);
                    // Limiter: the linear fit may interpolate, never extrapolate beyond
                    // the sampled range (sparse, splashing neighbourhoods near walls).
                    pm = pm.clamp(pmin, pmax);
                    let ul2 = um.length_squared();
                    if ul2 > umax2 {
                        um = um * (umax2 / ul2).sqrt();
                    }
                }
                let mut pg = pm;
                if GRAVITY {
                    pg += ctx.rho0 * ctx.gravity.dot(spec.pos - m);
                }
                let ug = match spec.wall {
                    WallCondition::FreeSlip => um - spec.normal * (2.0 * um.dot(spec.normal)),
                    WallCondition::NoSlip => -um,
                };
                (pg, ug)
            };
            *p_out = pg;
            *rho_out = ctx.rho0 + pg / c2;
            *u_out = ug;
            *vol_out = ctx.ghost_vol;
        },
    );
}

/// A moving wall's ghost pressure and velocity from the values `pm`, `um`
/// interpolated at its mirror point, with the body velocity at the ghost and
/// at the mirror point and the body acceleration there (`wall`, see
/// [`WallMotion::wall`]) and the gravity `g` (zero without it): the formulas
/// of [`mirror_ghosts`] for moving walls, shared with the dual scheme's
/// cached-weight ghost update.
#[inline]
pub(crate) fn moving_wall_mirror<V: Vector>(
    spec: &GhostSpec<V>,
    pm: f64,
    um: V,
    (ub_g, ub_m, ab_m): (V, V, V),
    g: V,
    rho0: f64,
) -> (f64, V) {
    let pg = pm + rho0 * (g - ab_m).dot(spec.pos - spec.mirror);
    let rel = um - ub_m;
    let ug = match spec.wall {
        WallCondition::FreeSlip => ub_g + rel - spec.normal * (2.0 * rel.dot(spec.normal)),
        WallCondition::NoSlip => ub_g - rel,
    };
    (pg, ug)
}

/// The limited first-order MLS fit at the mirror point (the same formulas as
/// the fixed-wall path of [`mirror_ghosts`]).
#[allow(clippy::too_many_arguments)]
#[inline]
fn mirror_fit<V: Vector>(
    sw: f64,
    sd: V,
    sdd: V::Matrix,
    sp: f64,
    spd: V,
    su: V,
    sud: V::Matrix,
    (pmin, pmax, umax2): (f64, f64, f64),
) -> (f64, V) {
    let inv = 1.0 / sw;
    let (xb, pb, ub) = (sd * inv, sp * inv, su * inv);
    let cov = sdd * inv - xb.outer(xb);
    let (mut pm, mut um) = (pb, ub);
    if cov.condition_estimate() < RENORM_COND_MAX {
        let ci = cov.inverse();
        let gp = ci.mul_vec(spd * inv - xb * pb);
        let gu = (sud * inv - ub.outer(xb)).mul_mat(&ci);
        pm = (pb - gp.dot(xb)).clamp(pmin, pmax);
        um = ub - gu.mul_vec(xb);
        let ul2 = um.length_squared();
        if ul2 > umax2 {
            um = um * (umax2 / ul2).sqrt();
        }
    }
    (pm, um)
}
