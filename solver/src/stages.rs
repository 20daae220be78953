//! The stages of one derivative evaluation and of the post-step corrections.
//!
//! Each stage is a per-particle kernel driven by [`par_fluid`], which owns rayon.
//! Optional terms of the interaction pass (δ density diffusion, viscosity) are
//! const-generic parameters: the pass is monomorphised per combination, so a term
//! a scene does not name has no per-particle branch. Every sum over neighbours is
//! evaluated by one thread in the grid's fixed order: results are bitwise
//! identical for any thread count.

use crate::fields::{Ctx, Deriv, Fields};
use crate::scene::WallCondition;
use rayon::prelude::*;
use sph_core::{Matrix, Vector};

/// Condition-number bound of the renormalisation matrix; above it (near a free
/// surface, an isolated particle) the stage falls back to L = I.
pub const RENORM_COND_MAX: f64 = 1.0e3;

/// Smallest eigenvalue of L⁻¹ below which a particle counts as near the free
/// surface for the shifting correction (interior particles have λ ≈ 1).
pub const NEAR_SURFACE_LAMBDA: f64 = 0.9;

/// Run `f(i, &mut out[i])` for every element of `out` in parallel (serial below
/// 2048 elements, where rayon's overhead dominates).
#[inline]
pub fn par_fluid<T: Send, F: Fn(usize, &mut T) + Sync + Send>(out: &mut [T], f: F) {
    if out.len() < 2048 {
        out.iter_mut().enumerate().for_each(|(i, o)| f(i, o));
    } else {
        out.par_iter_mut()
            .with_min_len(256)
            .enumerate()
            .for_each(|(i, o)| f(i, o));
    }
}

/// Equation of state p = c0² (ρ − ρ0) and volume m/ρ for the fluid.
pub fn equation_of_state<V: Vector>(f: &mut Fields<V>, ctx: &Ctx<V>) {
    let n = f.n_fluid;
    let c2 = ctx.c0 * ctx.c0;
    let rho0 = ctx.rho0;
    let (rho, mass) = (&f.rho[..n], &f.mass[..n]);
    f.pressure[..n]
        .par_iter_mut()
        .zip(f.vol[..n].par_iter_mut())
        .enumerate()
        .with_min_len(1024)
        .for_each(|(i, (p, v))| {
            *p = c2 * (rho[i] - rho0);
            *v = mass[i] / rho[i];
        });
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
    let n = f.n_fluid;
    let ng = f.ghosts.len();
    if ng == 0 {
        return;
    }
    // A fluid-only grid at the interpolation radius: mirror-point queries then
    // never scan the (often far more numerous) ghosts.
    f.fluid_grid.rebuild(&f.pos[..n]);
    let (pos, vel, pressure, vol, grid, ghosts) = (
        &f.pos[..n],
        &f.vel,
        &f.pressure,
        &f.vol,
        &f.fluid_grid,
        &f.ghosts,
    );
    let kernel = &ctx.interp_kernel;
    let r2max = kernel.support2();
    let mut out: Vec<(f64, V)> = vec![(0.0, V::ZERO); ng];
    par_fluid(&mut out, |g, o| {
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
        if sw <= 0.0 {
            *o = (0.0, V::ZERO);
            return;
        }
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
        *o = (pg, ug);
    });
    let c2 = ctx.c0 * ctx.c0;
    for (g, (p, u)) in out.into_iter().enumerate() {
        let k = n + g;
        f.pressure[k] = p;
        f.rho[k] = ctx.rho0 + p / c2;
        f.vel[k] = u;
        f.vol[k] = ctx.ghost_vol;
    }
}

/// Renormalisation pass: L_i = [Σ_j (x_j − x_i) ⊗ ∇_i W_ij ΔV_j]⁻¹ (guarded by
/// [`RENORM_COND_MAX`]) and the renormalised density gradient L_i Σ_j (ρ_j − ρ_i)
/// ∇_i W_ij ΔV_j; with `FREE_SURFACE`, also λ_min(L_i⁻¹) and the surface normal
/// n_i = −L_i Σ_j ∇_i W_ij ΔV_j / |·| (Marrone et al. 2010).
pub fn renormalise<V: Vector, const FREE_SURFACE: bool>(f: &mut Fields<V>, ctx: &Ctx<V>) {
    let n = f.n_fluid;
    let (pos, rho, vol, grid) = (&f.pos, &f.rho, &f.vol, &f.grid);
    let kernel = &ctx.kernel;
    let mut out: Vec<(V::Matrix, V, f64, V)> =
        vec![(V::Matrix::IDENTITY, V::ZERO, 1.0, V::ZERO); n];
    par_fluid(&mut out, |i, o| {
        let mut m = V::Matrix::ZERO;
        let mut gr = V::ZERO;
        let mut gc = V::ZERO;
        let rhoi = rho[i];
        grid.for_each_neighbor(pos, i, |j, xij, r2| {
            let gw = kernel.grad(xij, r2.sqrt()) * vol[j];
            m += (-xij).outer(gw);
            gr += gw * (rho[j] - rhoi);
            if FREE_SURFACE {
                gc += gw;
            }
        });
        let (l, lam) = if m.condition_estimate() < RENORM_COND_MAX {
            let lam = if FREE_SURFACE {
                min_sym_eigenvalue(&m)
            } else {
                1.0
            };
            (m.inverse(), lam)
        } else {
            (
                V::Matrix::IDENTITY,
                if FREE_SURFACE {
                    min_sym_eigenvalue(&m)
                } else {
                    0.0
                },
            )
        };
        let lt = l.transpose();
        let nrm = if FREE_SURFACE {
            let v = -lt.mul_vec(gc);
            let len = v.length();
            if len > 0.0 {
                v * (1.0 / len)
            } else {
                V::ZERO
            }
        } else {
            V::ZERO
        };
        *o = (l, lt.mul_vec(gr), lam, nrm);
    });
    for (i, (l, g, lam, nrm)) in out.into_iter().enumerate() {
        f.renorm[i] = l;
        f.grad_rho[i] = g;
        f.lambda[i] = lam;
        f.normal[i] = nrm;
    }
}

/// Smallest eigenvalue of a symmetric 2×2 or 3×3 matrix (closed form).
pub fn min_sym_eigenvalue<M: Matrix<V>, V: Vector>(m: &M) -> f64 {
    if V::DIM == 2 {
        let (a, b, d) = (
            m.entry(0, 0),
            0.5 * (m.entry(0, 1) + m.entry(1, 0)),
            m.entry(1, 1),
        );
        let tr = 0.5 * (a + d);
        let disc = (0.25 * (a - d) * (a - d) + b * b).sqrt();
        tr - disc
    } else {
        // Trigonometric method for symmetric 3×3 (Smith 1961).
        let s = |r: usize, c: usize| 0.5 * (m.entry(r, c) + m.entry(c, r));
        let p1 = s(0, 1).powi(2) + s(0, 2).powi(2) + s(1, 2).powi(2);
        let q = (s(0, 0) + s(1, 1) + s(2, 2)) / 3.0;
        if p1 == 0.0 {
            return s(0, 0).min(s(1, 1)).min(s(2, 2));
        }
        let p2 = (s(0, 0) - q).powi(2) + (s(1, 1) - q).powi(2) + (s(2, 2) - q).powi(2) + 2.0 * p1;
        let p = (p2 / 6.0).sqrt();
        let b = |r: usize, c: usize| (s(r, c) - if r == c { q } else { 0.0 }) / p;
        let detb = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
            - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
            + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
        let r = (detb / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        let e1 = q + 2.0 * p * phi.cos();
        let e3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
        let e2 = 3.0 * q - e1 - e3;
        e1.min(e2).min(e3)
    }
}

/// Coefficients of the interaction pass.
#[derive(Clone, Copy, Debug)]
pub struct InteractCoeffs {
    /// δ h c0 of the density-diffusion term.
    pub delta_h_c0: f64,
    /// 2 ρ0 ν_eff of the viscous term.
    pub visc: f64,
}

/// The interaction pass over fluid particles: continuity with optional δ-term,
/// momentum with pressure gradient (p_i + p_j) and optional viscosity.
///
/// dρ_i/dt = −ρ_i Σ_j (u_j − u_i)·∇_i W_ij ΔV_j + δ h c0 Σ_j ψ_ji (x_ji·∇_i W_ij)/|x_ji|² ΔV_j,
/// ψ_ji = 2(ρ_j − ρ_i) − (⟨∇ρ⟩_i + ⟨∇ρ⟩_j)·x_ji (Antuono et al. 2010, 2012);
/// du_i/dt = −(1/ρ_i) Σ_j (p_j + p_i) ∇_i W_ij ΔV_j + 2 ν_eff (ρ0/ρ_i) Σ_j (x_ij·∇_i W_ij / r²) u_ij ΔV_j
/// (Morris, Fox & Zhu 1997), ν_eff = ν + α h c0 / (2(D+2)) (Monaghan's α as an
/// equivalent viscosity). Ghost neighbours use ⟨∇ρ⟩_j = ⟨∇ρ⟩_i.
pub fn interact<V: Vector, const DELTA: bool, const VISC: bool>(
    f: &mut Fields<V>,
    ctx: &Ctx<V>,
    c: InteractCoeffs,
) {
    let n = f.n_fluid;
    let (pos, vel, rho, p, vol, grid, grad_rho) = (
        &f.pos,
        &f.vel,
        &f.rho,
        &f.pressure,
        &f.vol,
        &f.grid,
        &f.grad_rho,
    );
    let kernel = &ctx.kernel;
    par_fluid(&mut f.deriv[..n], |i, o| {
        let (ui, rhoi, pi) = (vel[i], rho[i], p[i]);
        let gri = if DELTA { grad_rho[i] } else { V::ZERO };
        let mut div = 0.0;
        let mut diff = 0.0;
        let mut fp = V::ZERO;
        let mut fv = V::ZERO;
        grid.for_each_neighbor(pos, i, |j, xij, r2| {
            let fw = kernel.dw_over_r(r2.sqrt());
            let gw = xij * fw;
            let vj = vol[j];
            let uij = ui - vel[j];
            div += uij.dot(gw) * vj;
            fp += gw * ((pi + p[j]) * vj);
            if DELTA {
                let grj = if j < n { grad_rho[j] } else { gri };
                // x_ji = −xij; (x_ji·∇_iW)/r² = −fw.
                let psi = 2.0 * (rho[j] - rhoi) + (gri + grj).dot(xij);
                diff -= psi * fw * vj;
            }
            if VISC {
                fv += uij * (fw * vj);
            }
        });
        let inv_rho = 1.0 / rhoi;
        let mut acc = fp * (-inv_rho);
        if VISC {
            acc += fv * (c.visc * inv_rho);
        }
        let mut drho = rhoi * div;
        if DELTA {
            drho += c.delta_h_c0 * diff;
        }
        *o = Deriv { acc, drho };
    });
}

/// Add the gravity body force to every fluid acceleration.
pub fn gravity<V: Vector>(f: &mut Fields<V>, ctx: &Ctx<V>) {
    let g = ctx.gravity;
    let n = f.n_fluid;
    f.deriv[..n]
        .par_iter_mut()
        .with_min_len(4096)
        .for_each(|d| d.acc += g);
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
    let n = f.n_fluid;
    let (pos, lambda, normal, grid) = (&f.pos, &f.lambda, &f.normal, &f.grid);
    let h = ctx.kernel.h;
    let sqrt2h2 = 2.0 * h * h;
    let cos45 = std::f64::consts::FRAC_1_SQRT_2;
    par_fluid(&mut f.flags[..n], |i, fl| {
        let lam = lambda[i];
        let surface = if lam <= lambda_surface {
            true
        } else if lam > lambda_interior {
            false
        } else {
            let nrm = normal[i];
            let t = nrm * h;
            let mut blocked = false;
            grid.for_each_neighbor(pos, i, |_, xij, r2| {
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

/// Particle shifting (Lind et al. 2012, in the δ⁺-SPH scaling of Sun et al.
/// 2017): δr_i = −A h U Δt ∇C_i with the reference velocity U (not the local
/// |u_i|, which vanishes at stagnation points where disorder starts), with
/// ∇C_i = Σ_j [1 + 0.2 (W_ij / W(Δx))⁴] ∇_i W_ij ΔV_j; on free-surface particles
/// the normal component is removed, δr = (I − n⊗n) δr, on free-surface
/// particles and on particles with λ < [`NEAR_SURFACE_LAMBDA`]. |δr| is capped
/// at 0.1 Δx.
pub fn shift<V: Vector, const SURFACE: bool>(
    f: &mut Fields<V>,
    ctx: &Ctx<V>,
    a: f64,
    u_ref: f64,
    dt: f64,
) {
    let n = f.n_fluid;
    let (pos, vol, grid, flags, normal, lambda) =
        (&f.pos, &f.vol, &f.grid, &f.flags, &f.normal, &f.lambda);
    let kernel = &ctx.kernel;
    let wdx = kernel.w(ctx.dx);
    let h = kernel.h;
    let cap = 0.1 * ctx.dx;
    let mut out = vec![V::ZERO; n];
    par_fluid(&mut out, |i, o| {
        let mut gc = V::ZERO;
        grid.for_each_neighbor(pos, i, |j, xij, r2| {
            let r = r2.sqrt();
            let q = kernel.w(r) / wdx;
            let q2 = q * q;
            gc += kernel.grad(xij, r) * ((1.0 + 0.2 * q2 * q2) * vol[j]);
        });
        let mut dr = gc * (-a * h * u_ref * dt);
        // Free-surface particles and their neighbourhood (kernel deficiency
        // λ < NEAR_SURFACE_LAMBDA) shift only tangentially: a normal shift there
        // would inflate the free surface and add potential energy.
        if SURFACE
            && (flags[i] & sph_core::frame::flags::FREE_SURFACE != 0
                || lambda[i] < NEAR_SURFACE_LAMBDA)
        {
            let nr = normal[i];
            dr -= nr * dr.dot(nr);
        }
        let l = dr.length();
        if l > cap {
            dr = dr * (cap / l);
        }
        *o = dr;
    });
    for (i, d) in out.into_iter().enumerate() {
        f.pos[i] += d;
    }
}

/// Safeguard of the ghost-particle walls: a fluid particle found inside a solid
/// after a step (violent impacts at coarse resolution can push one through the
/// pressure barrier) is put back on the fluid side of the closest surface point,
/// 0.1 Δx from it, and loses its velocity component into the wall.
pub fn wall_guard<V: Vector>(f: &mut Fields<V>, solids: &[crate::geometry::SolidGeom<V>], dx: f64) {
    let n = f.n_fluid;
    f.pos[..n]
        .par_iter_mut()
        .zip(f.vel[..n].par_iter_mut())
        .with_min_len(1024)
        .for_each(|(x, u)| {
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
    solids: &[crate::geometry::SolidGeom<V>],
    law: WallLaw,
) {
    let n = f.n_fluid;
    let dx = ctx.dx;
    let pos = &f.pos[..n];
    let vel = &f.vel[..n];
    f.deriv[..n]
        .par_iter_mut()
        .enumerate()
        .with_min_len(1024)
        .for_each(|(i, d)| {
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
