//! Dual time stepping (`[time] integrator = "dual"`), as SPHinXsys does it
//! (Zhang, Rezavand & Hu 2021): one advection step of
//! Δt = 0.25 h / max(max|u|, U) does the expensive, slowly varying work once —
//! the neighbour list, a pair list with each pair's kernel gradient, the
//! renormalisation matrices (and λ, normals), the ghosts' MLS weights and
//! free-surface detection, and after the step the wall guard — and
//! k acoustic sub-steps of δt = Δt / k ≤ cfl · h / (c0 + max|u|) (and the
//! viscous and body-force limits) advance density, pressure, velocity and
//! position over the frozen pairs.
//!
//! One acoustic sub-step (the kick–drift split of SPHinXsys' "1st/2nd half"),
//! after the shift of the single-step schemes for δt (∇C over the pairs):
//! ρ += ½δt D; p, ΔV from ρ; x += ½δt u; ghost p and u re-interpolated with
//! the cached weights; a = −(1/ρ_i) Σ (p_i + p_j) ∇W ΔV_j + viscosity + g, and
//! the renormalised ⟨∇ρ⟩ with the frozen L; u += δt a; x += ½δt u; ghost u
//! re-interpolated; D = δ-SPH continuity (with the δ-term); ρ += ½δt D.
//! Each sub-step walks the pair list twice (momentum, then continuity), the
//! cost of one full derivative evaluation, against two evaluations per
//! symplectic step of cfl 0.5.
//!
//! In a domain the fluid fills under a positive pressure (the lowest fluid
//! pressure of the advection step above 0), the mean fluid pressure p̄ is an
//! ambient (background) pressure: the momentum pass takes p_i + p_j − 2p̄
//! over the frozen pairs and 2p̄ Σ ∇W_ij V_j over the pairs at the
//! sub-step's midpoint positions (see [`DualStepper`]'s `momentum`).
//!
//! Open-boundary buffers (`[open-boundary]`) are held on the prescribed
//! stream in every sub-step, as the single-step schemes hold them in every
//! derivative evaluation: a buffer particle drifts with U, takes U(t) after
//! the kick and dU/dt as its acceleration, has a zero density rate and is
//! not shifted. Injection and deletion run at the end of the advection step,
//! before the next pair list is built.
//!
//! With `[time] pair_geometry = "moving"` the acoustic passes take x_ij and
//! W'/r at the sub-step's own positions (momentum at its midpoint,
//! continuity at its end) over the same pair list: frozen pairs let the
//! density drift under strong compression (the frozen gradient's error
//! δt Σ u_ijᵀ ∇∇W u_ij is quadratic in the relative velocity), moving ones
//! do not. The continuity pass then shares each pair's kernel factors with
//! the next sub-step's shift vectors.
//!
//! Every sum runs over one particle's pairs in the Verlet list's fixed order:
//! bitwise identical for any thread count.

use crate::driver::{par_for_each, par_max2};
use crate::fields::{Ctx, Fields};
use crate::scene::{Scene, WallCondition};
use crate::sim::RunError;
use crate::stages::{
    effective_viscosity, moving_wall_mirror, renormalise_over, tic_pressure, BodyTable, Buffers,
    Fixed, InteractCoeffs, Pipeline, Stage, StepCtx, WallMotion, RENORM_COND_MAX,
};
use crate::stepper::{run_stages, Stepper, CHECKS, INTEGRATION};
use crate::timers::StageTimers;
use sph_core::{Matrix, NeighborGrid, Vector};
use std::sync::Arc;
use std::time::Instant;

mod pairs;
mod shift;

use pairs::{moving_pair, offset, Pair, PairWalk, Rows};
use shift::{gradient_sum, moving_continuity_and_shift, shift_of, ShiftCx};

/// Advection Courant number: Δt_adv = 0.25 h / max(max|u|, U) (SPHinXsys'
/// value).
pub const ADVECTION_CFL: f64 = 0.25;

/// Timer of the cell grid and the pair list (x_ij, W'/r) built from it.
pub const PAIRS: &str = "cell grid + pair list";
/// Timer of the acoustic momentum pass.
pub const MOMENTUM: &str = "acoustic momentum";
/// Its name (and timer) under the tensile instability control.
pub const MOMENTUM_TIC: &str = "acoustic momentum (tensile control)";
/// Timer of the acoustic continuity pass.
pub const CONTINUITY: &str = "acoustic continuity";
/// Timer of the ghost MLS weights.
pub const GHOST_WEIGHTS: &str = "ghost MLS weights";
/// Timer of the ghost re-interpolation.
pub const GHOST_VALUES: &str = "ghost particles";
/// Timer of the renormalisation.
pub const RENORM: &str = "renormalisation";
/// Timer of the equation of state.
pub const EOS: &str = "equation of state";
/// Timer of the free-surface detection.
pub const FREE_SURFACE: &str = "free-surface detection";
/// Timer of the shifting displacements.
pub const SHIFTING: &str = "particle shifting";
/// Timer of placing the moving bodies' ghosts at the sub-step times.
pub const PLACE_BODIES: &str = "place moving bodies";
/// Timer of holding the open-boundary buffers on the prescribed stream.
pub const HOLD: &str = "open boundary (buffers)";

/// One fluid particle's MLS weight at a ghost's mirror point: the limited
/// linear fit is value_m = Σ α_j value_j (then limited to the sampled range).
#[derive(Clone, Copy, Debug, Default)]
struct GhostWeight {
    j: u32,
    alpha: f64,
}

/// Set on `j` of a ghost's last weight when its fit is the limited linear
/// one (else Shepard); a ghost with no fluid in range has no weights and
/// gets p = 0, u = 0.
const LINEAR: u32 = 1 << 31;

/// The dual-time-stepping stepper.
#[derive(Debug)]
pub struct DualStepper<V: Vector> {
    /// The post-step corrections (free surface, shifting, wall guard).
    post: Vec<Box<dyn Stage<V>>>,
    pipeline_names: Vec<&'static str>,
    /// [`MOMENTUM`] or [`MOMENTUM_TIC`].
    momentum_name: &'static str,
    cfl: f64,
    nu_eff: f64,
    u_ref: f64,
    coeffs: InteractCoeffs,
    delta: bool,
    visc: bool,
    gravity: bool,
    renorm: Option<bool>,
    /// Free-surface thresholds (λ_surface, λ_interior), when detected.
    free_surface: Option<(f64, f64)>,
    /// Whether the fluid fills its domain (no free surface anywhere): only
    /// then has it an ambient pressure.
    filled: bool,
    /// Shifting coefficient A, when the scene shifts.
    shifting: Option<f64>,
    /// The next acoustic sub-step's shift vectors.
    shift: Vec<V>,
    /// `[time] pair_geometry = "moving"`: the acoustic passes take x_ij and
    /// W'/r at the sub-step's positions, not at the advection step's start.
    moving: bool,
    /// Every particle's position at the sub-step's midpoint, where the
    /// momentum pass takes the ambient pressure's sum (with an ambient
    /// pressure, see [`Self::momentum`]).
    posm: Vec<V>,
    /// This advection step's ambient pressure p̄ (0: none).
    ambient: f64,
    /// The kicked velocities of the momentum pass.
    vel_new: Vec<V>,
    /// The cell grid of the advection step (radius: the kernel support).
    cells: NeighborGrid<V>,
    pairs: Rows<Pair>,
    /// The scene's periodic axes (x_ij of the acoustic passes).
    periodic: sph_core::Periodicity,
    /// Every particle's position when the pair list was built: x_ij of the
    /// acoustic passes.
    pos0: Vec<V>,
    ghost_w: Rows<GhostWeight>,
    /// The solids with a prescribed motion (`None`: every solid fixed).
    bodies: Option<Arc<BodyTable<V>>>,
    /// The open-boundary buffers (`None`: the scene has none), whose
    /// particles every sub-step holds on the prescribed stream.
    open: Option<Arc<Buffers<V>>>,
    /// The sub-step's buffer particles and their midpoint positions.
    held: Vec<(usize, V)>,
    /// Acoustic sub-steps taken so far.
    sub_steps: u64,
}

impl<V: Vector> DualStepper<V> {
    /// The stepper of a scene that names `integrator = "dual"` (validated:
    /// no free bodies, splitting or wall friction). Solids
    /// with a prescribed motion have their ghosts placed at every half
    /// sub-step, the pose, velocity and acceleration at that time in the
    /// ghost values; their MLS weights stay those of the advection step,
    /// as the fluid's pairs do (the body moves at most 0.25 h relative to
    /// the frame of the pairs when U bounds its speed).
    pub fn new(scene: &Scene, ctx: &Ctx<V>, has_ghosts: bool) -> Self {
        let pipeline = Pipeline::assemble(scene, ctx, has_ghosts);
        let bodies = pipeline.bodies.clone();
        let open = pipeline.open.clone();
        let e = &scene.effects;
        let (h, c0) = (scene.h(), scene.c0());
        let nu_eff = effective_viscosity(scene, V::DIM, h, c0);
        // The free-surface detection of `Pipeline::assemble`: none where the
        // fluid fills its domain. (Until this was shared, dual detected a
        // free surface there anyway and kept shifting tangential at the
        // holes: the towed ellipse's Cl rose to 4.6 at t = 2.5 against RK4's
        // 1.4.)
        let fs =
            crate::stages::free_surface_of(scene).map(|f| (f.lambda_surface, f.lambda_interior));
        let mut names = vec![PAIRS, EOS];
        if bodies.is_some() {
            names.push(PLACE_BODIES);
        }
        if has_ghosts {
            names.extend([GHOST_WEIGHTS, GHOST_VALUES]);
        }
        let renorm = (e.density_diffusion.is_some() || fs.is_some()).then_some(fs.is_some());
        if renorm.is_some() {
            names.push(RENORM);
        }
        if fs.is_some() {
            names.push(FREE_SURFACE);
        }
        if e.shifting.is_some() {
            names.push(SHIFTING);
        }
        let momentum = match ctx.tensile_control {
            true => MOMENTUM_TIC,
            false => MOMENTUM,
        };
        names.extend([momentum, CONTINUITY]);
        if open.is_some() {
            names.push(HOLD);
        }
        // Free surface and shifting run at the start of the advection step
        // (above); the wall guard stays after it.
        let post: Vec<Box<dyn Stage<V>>> = pipeline
            .post
            .into_iter()
            .filter(|s| s.name() != FREE_SURFACE && s.name() != SHIFTING)
            .collect();
        names.extend(post.iter().map(|s| s.name()));
        DualStepper {
            post,
            free_surface: fs,
            filled: scene.fluid_fills_domain(),
            shifting: e.shifting.as_ref().map(|s| s.coefficient),
            shift: Vec::new(),
            moving: scene.time.pair_geometry == crate::scene::PairGeometry::Moving,
            posm: Vec::new(),
            ambient: 0.0,
            vel_new: Vec::new(),
            pipeline_names: names,
            momentum_name: momentum,
            cfl: scene.time.cfl.unwrap_or(0.5),
            nu_eff,
            u_ref: scene.reference_velocity(),
            coeffs: InteractCoeffs {
                delta_h_c0: e.density_diffusion.as_ref().map(|d| d.delta).unwrap_or(0.0) * h * c0,
                visc: 2.0 * ctx.rho0 * nu_eff,
            },
            delta: e.density_diffusion.is_some(),
            visc: e.viscosity.is_some() || e.artificial_viscosity.is_some(),
            gravity: e.gravity.is_some(),
            renorm,
            cells: NeighborGrid::new(ctx.kernel.support(), ctx.periodic),
            pairs: Rows::default(),
            ghost_w: Rows::default(),
            pos0: Vec::new(),
            periodic: ctx.periodic,
            bodies,
            open,
            held: Vec::new(),
            sub_steps: 0,
        }
    }

    /// The acoustic sub-step bound: cfl · h / (c0 + max|u|), 0.125 h²/ν_eff
    /// and 0.25 √(h / max|a|).
    fn acoustic_dt(&self, f: &Fields<V>, ctx: &Ctx<V>) -> f64 {
        let n = f.n_fluid;
        let h = ctx.kernel.h;
        let (vel, deriv) = (&f.vel[..n], &f.deriv[..n]);
        let (umax2, amax2) = par_max2(n, |i| {
            (vel[i].length_squared(), deriv[i].acc.length_squared())
        });
        let mut dt = self.cfl * h / (ctx.c0 + umax2.sqrt());
        if self.nu_eff > 0.0 {
            dt = dt.min(0.125 * h * h / self.nu_eff);
        }
        if amax2 > 0.0 {
            dt = dt.min(0.25 * (h / amax2.sqrt()).sqrt());
        }
        dt
    }

    /// The cell grid over all particles at the current positions (radius:
    /// the kernel support) and the pair list of the fluid particles from it,
    /// in one pass.
    fn build_pairs(&mut self, f: &Fields<V>, ctx: &Ctx<V>) {
        let pos = &f.pos;
        self.cells.rebuild(pos);
        let grid = &self.cells;
        let kernel = &ctx.kernel;
        self.pairs.build(f.n_fluid, |i, row| {
            grid.for_each_neighbor(pos, i, |j, _, r2| {
                row.push(Pair {
                    j: j as u32,
                    fw: kernel.dw_over_r(r2.sqrt()),
                });
            });
        });
        self.pos0.clear();
        self.pos0.extend_from_slice(pos);
    }

    /// The ghosts' MLS weights at their mirror points (the fit of
    /// [`crate::stages::mirror_ghosts`] for fixed walls, written as weights
    /// on the fluid values so the sub-steps only re-interpolate).
    fn build_ghost_weights(&mut self, f: &mut Fields<V>, ctx: &Ctx<V>) {
        let n = f.n_fluid;
        f.fluid_grid.rebuild(&f.pos[..n]);
        let (pos, grid, ghosts, vol) = (&f.pos[..n], &f.fluid_grid, &f.ghosts, &f.vol[..n]);
        let kernel = &ctx.interp_kernel;
        let r2max = kernel.support2();
        let ng = ghosts.len();
        self.ghost_w.build(ng, |g, data| {
            let m = ghosts[g].mirror;
            let (mut sw, mut sd, mut sdd) = (0.0, V::ZERO, V::Matrix::ZERO);
            let s = data.len();
            grid.for_each_near(pos, m, |j, dmj, r2| {
                if r2 >= r2max {
                    return;
                }
                let w = kernel.w(r2.sqrt()) * vol[j];
                let d = -dmj;
                sw += w;
                sd += d * w;
                sdd += d.outer(d) * w;
                data.push(GhostWeight {
                    j: j as u32,
                    alpha: w,
                });
            });
            if sw <= 0.0 {
                return;
            }
            let row = &mut data[s..];
            let inv = 1.0 / sw;
            let xb = sd * inv;
            let cov = sdd * inv - xb.outer(xb);
            if cov.condition_estimate() < RENORM_COND_MAX {
                // value_m = value_b − ∇value · x̄ with the weighted
                // least-squares gradient: α_j = w_j/Σw (1 − (d_j − x̄)·C⁻¹x̄).
                let cx = cov.inverse().mul_vec(xb);
                for e in row.iter_mut() {
                    let d = pos[e.j as usize] - m;
                    e.alpha *= inv * (1.0 - (d - xb).dot(cx));
                }
                // Marks the row as a limited linear fit (see `ghost_values`).
                if let Some(e) = row.last_mut() {
                    e.j |= LINEAR;
                }
            } else {
                for e in row.iter_mut() {
                    e.alpha *= inv;
                }
            }
        });
    }

    /// Ghost pressure, density, velocity and volume from the cached weights
    /// (with `pressure`; else the velocity only), at time `t` for the moving
    /// bodies (their ghosts placed at `t` first).
    fn ghost_values(&self, f: &mut Fields<V>, ctx: &Ctx<V>, pressure: bool, t: f64) {
        match &self.bodies {
            Some(b) => self.ghost_values_with(f, ctx, pressure, &b.at_time(t)),
            None => self.ghost_values_with(f, ctx, pressure, &Fixed),
        }
    }

    /// [`Self::ghost_values`] with the walls' motion: with `W::MOVING` the
    /// formulas of [`crate::stages::mirror_ghosts`] for moving walls (the
    /// fluid's velocity relative to the body reflected, the body's
    /// acceleration in the pressure).
    fn ghost_values_with<W: WallMotion<V>>(
        &self,
        f: &mut Fields<V>,
        ctx: &Ctx<V>,
        pressure: bool,
        motion: &W,
    ) {
        let n = f.n_fluid;
        if f.ghosts.is_empty() {
            return;
        }
        let (vel, vel_g) = f.vel.split_at_mut(n);
        let (p, p_g) = f.pressure.split_at_mut(n);
        let (vel, p) = (&*vel, &*p);
        let rho_g = &mut f.rho[n..];
        let vol_g = &mut f.vol[n..];
        let ghosts = &f.ghosts;
        let w = &self.ghost_w;
        let c2 = ctx.c0 * ctx.c0;
        let g = if self.gravity { ctx.gravity } else { V::ZERO };
        par_for_each(
            (p_g, rho_g, vel_g, vol_g),
            |k, (p_out, rho_out, u_out, vol_out)| {
                let row = w.row(k);
                let spec = &ghosts[k];
                let (ub_g, ub_m, ab_m) = if W::MOVING {
                    motion.wall(spec)
                } else {
                    (V::ZERO, V::ZERO, V::ZERO)
                };
                let Some(last) = row.last() else {
                    if pressure {
                        *p_out = 0.0;
                        *rho_out = ctx.rho0;
                        *vol_out = ctx.ghost_vol;
                    }
                    *u_out = ub_g;
                    return;
                };
                let linear = last.j & LINEAR != 0;
                let (mut pm, mut um) = (0.0, V::ZERO);
                let (mut pmin, mut pmax, mut umax2) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
                for e in row {
                    let j = (e.j & !LINEAR) as usize;
                    if pressure {
                        pm += e.alpha * p[j];
                        pmin = pmin.min(p[j]);
                        pmax = pmax.max(p[j]);
                    }
                    um += vel[j] * e.alpha;
                    umax2 = umax2.max(vel[j].length_squared());
                }
                if linear {
                    if pressure {
                        pm = pm.clamp(pmin, pmax);
                    }
                    let ul2 = um.length_squared();
                    if ul2 > umax2 {
                        um = um * (umax2 / ul2).sqrt();
                    }
                }
                let (pg, ug) = if W::MOVING {
                    moving_wall_mirror(spec, pm, um, (ub_g, ub_m, ab_m), g, ctx.rho0)
                } else {
                    let ug = match spec.wall {
                        WallCondition::FreeSlip => um - spec.normal * (2.0 * um.dot(spec.normal)),
                        WallCondition::NoSlip => -um,
                    };
                    (pm + ctx.rho0 * g.dot(spec.pos - spec.mirror), ug)
                };
                if pressure {
                    *p_out = pg;
                    *rho_out = ctx.rho0 + pg / c2;
                    *vol_out = ctx.ghost_vol;
                }
                *u_out = ug;
            },
        );
    }

    /// The momentum pass with the kick and the half drift: acceleration
    /// and, with `DELTA`, the renormalised density gradient with the frozen
    /// L; u_new = u + δt a into `vel_new` (swapped in by the caller: the
    /// viscous term reads the old u of the neighbours), x += ½δt u_new.
    ///
    /// With `AMB`, the ambient pressure p̄ of a filled domain is taken out of
    /// the pair sum and added back over the pairs at the sub-step's midpoint
    /// positions, where the kick is evaluated: Σ (p_i + p_j − 2p̄) ∇W⁰_ij V_j +
    /// 2p̄ Σ ∇W_ij V_j. 2p̄ Σ ∇W_ij V_j is the background pressure's
    /// restoring force on an irregular particle arrangement, a stiffness:
    /// over the frozen pairs alone it was sampled once per advection step,
    /// and under p̄ = 10 ρU² the towed cylinder's Cd at Re = 20 had 10× RK4's
    /// sample-to-sample noise, falling 4× with each halving of the advection
    /// step. Sampled at the sub-step's start instead of its midpoint, it is
    /// the force of a spring taken one half-step early, which feeds energy
    /// into the arrangement: an open uniform stream under p_b = 10 ρ0U²
    /// lost its background pressure at t ≈ 1 s, gained 27% of its particles
    /// by t = 3.8 s and went non-finite at t = 4 s (with one sub-step per
    /// advection step too), and an empty open channel at Re = 100 gained 8%
    /// in 15 s. p̄ is the mean pressure, so that the frozen part
    /// p_i + p_j − 2p̄ is small; with the lowest pressure as p̄ the stream
    /// still went non-finite at t = 9.8 s. Taking the whole pressure sum at
    /// the midpoint instead, the pressure gradient and the continuity
    /// pass's divergence no longer share a geometry: Taylor–Green's KE(1)
    /// error at 1/50 rose from 0.6% to 6.5%. Only the constant part is
    /// taken that way: taking a moving body's ghost pairs at the current
    /// positions as well (the fluid's pairs frozen) mixed two frames in one
    /// particle's sum and took the Re = 100 cylinder's mean Cd over
    /// t = 5–10 from 1.45 to 1.05 (RK4: 1.65).
    ///
    /// With `TIC`, p_i is [`tic_pressure`]'s (never with `AMB`, which is
    /// taken only when no fluid pressure is negative).
    ///
    /// With `MOV` (`[time] pair_geometry = "moving"`), x_ij and W'/r are
    /// taken at the sub-step's midpoint positions (the pair list still
    /// names the neighbours), never with `AMB`: the whole sum is then at the
    /// midpoint already.
    fn momentum<
        const DELTA: bool,
        const VISC: bool,
        const AMB: bool,
        const TIC: bool,
        const MOV: bool,
    >(
        &mut self,
        f: &mut Fields<V>,
        ctx: &Ctx<V>,
        dt: f64,
    ) {
        let n = f.n_fluid;
        let (vel, rho, p, vol, renorm) = (&f.vel, &f.rho, &f.pressure, &f.vol, &f.renorm);
        let (flags, lambda) = (&f.flags, &f.lambda);
        let (pairs, pos0, per) = (&self.pairs, &self.pos0, self.periodic);
        let periodic = !per.is_none();
        let g = if self.gravity { ctx.gravity } else { V::ZERO };
        let visc = self.coeffs.visc;
        let half = 0.5 * dt;
        let two_pbar = 2.0 * self.ambient;
        if AMB || MOV {
            self.posm.clear();
            self.posm.extend_from_slice(&f.pos);
        }
        let (posm, kernel) = (&self.posm, &ctx.kernel);
        self.vel_new.resize(n, V::ZERO);
        par_for_each(
            (
                &mut f.deriv[..n],
                &mut f.grad_rho[..n],
                &mut self.vel_new[..],
                &mut f.pos[..n],
            ),
            |i, (d, gr_out, u_out, x)| {
                let (ui, rhoi, xi0) = (vel[i], rho[i], pos0[i]);
                // p_i − 2p̄: p_i itself, bit for bit, when p̄ = 0.
                let pi = if AMB {
                    p[i] - two_pbar
                } else if TIC {
                    tic_pressure(p[i], flags[i], lambda[i])
                } else {
                    p[i]
                };
                let (mut fp, mut fv, mut gr) = (V::ZERO, V::ZERO, V::ZERO);
                let xi = if MOV { posm[i] } else { xi0 };
                for e in pairs.row(i) {
                    let j = e.j as usize;
                    let (xij, fw) = if MOV {
                        moving_pair(&per, periodic, kernel, xi, posm[j])
                    } else {
                        (offset(&per, periodic, xi, pos0[j]), e.fw)
                    };
                    let gw = xij * fw;
                    let vj = vol[j];
                    fp += gw * ((pi + p[j]) * vj);
                    if VISC {
                        fv += (ui - vel[j]) * (fw * vj);
                    }
                    if DELTA {
                        gr += gw * ((rho[j] - rhoi) * vj);
                    }
                }
                if AMB {
                    fp += gradient_sum(i, pairs.row(i), (posm, vol), kernel, &per) * two_pbar;
                }
                let inv_rho = 1.0 / rhoi;
                let mut acc = fp * (-inv_rho) + g;
                if VISC {
                    acc += fv * (visc * inv_rho);
                }
                d.acc = acc;
                if DELTA {
                    *gr_out = renorm[i].transpose().mul_vec(gr);
                }
                let u = ui + acc * dt;
                *u_out = u;
                *x += u * half;
            },
        );
        f.vel[..n].swap_with_slice(&mut self.vel_new[..]);
    }

    /// The continuity pass with the optional δ-term: dρ/dt into
    /// `deriv.drho`; with `sh`, also the next sub-step's shift vectors over
    /// the same pairs at the current positions (see [`shift_of`]).
    ///
    /// With `MOV`, x_ij and W'/r at the current positions (the sub-step's
    /// end), as the momentum pass takes them at its midpoint.
    fn continuity<const DELTA: bool, const MOV: bool>(
        &mut self,
        f: &mut Fields<V>,
        kernel: &sph_core::WendlandC2,
        sh: Option<&ShiftCx>,
    ) {
        let n = f.n_fluid;
        let (vel, rho, vol, grad_rho) = (&f.vel, &f.rho, &f.vol, &f.grad_rho);
        let (pairs, pos0, per) = (&self.pairs, &self.pos0, self.periodic);
        let periodic = !per.is_none();
        let dhc0 = self.coeffs.delta_h_c0;
        self.shift.resize(n, V::ZERO);
        let fl = (
            &f.pos[..],
            &f.vol[..],
            &f.flags[..],
            &f.normal[..],
            &f.lambda[..],
        );
        let pos = fl.0;
        if let (true, Some(sh)) = (MOV, sh) {
            par_for_each((&mut f.deriv[..n], &mut self.shift[..]), |i, (d, shift)| {
                let (div, diff, dr) = moving_continuity_and_shift::<V, DELTA>(
                    i,
                    n,
                    pairs.row(i),
                    fl,
                    (vel, rho, grad_rho),
                    sh,
                );
                let mut drho = rho[i] * div;
                if DELTA {
                    drho += dhc0 * diff;
                }
                d.drho = drho;
                *shift = dr;
            });
            return;
        }
        par_for_each((&mut f.deriv[..n], &mut self.shift[..]), |i, (d, shift)| {
            let (ui, rhoi) = (vel[i], rho[i]);
            let xi = if MOV { pos[i] } else { pos0[i] };
            let gri = if DELTA { grad_rho[i] } else { V::ZERO };
            let (mut div, mut diff) = (0.0, 0.0);
            let row = pairs.row(i);
            for e in row {
                let j = e.j as usize;
                let vj = vol[j];
                let (xij, fw) = if MOV {
                    moving_pair(&per, periodic, kernel, xi, pos[j])
                } else {
                    (offset(&per, periodic, xi, pos0[j]), e.fw)
                };
                div += (ui - vel[j]).dot(xij * fw) * vj;
                if DELTA {
                    let grj = if j < n { grad_rho[j] } else { gri };
                    let psi = 2.0 * (rho[j] - rhoi) + (gri + grj).dot(xij);
                    diff -= psi * fw * vj;
                }
            }
            let mut drho = rhoi * div;
            if DELTA {
                drho += dhc0 * diff;
            }
            d.drho = drho;
            if let Some(sh) = sh {
                *shift = shift_of(i, row, fl, sh);
            }
        });
    }

    /// Hold the open-boundary buffers' rates: a buffer particle's density
    /// rate is zero and the next sub-step does not shift it (its position
    /// belongs to the emitter's lane, as in the single-step schemes'
    /// shifting). With `acc_at`, at the advection step's start (time t),
    /// its acceleration is dU/dt there too; its velocity and density are
    /// the prescribed ones already (the inject/delete pass at the end of
    /// the last step set them). After the continuity pass the kick hold
    /// has set the acceleration.
    fn hold_rates(&mut self, f: &mut Fields<V>, acc_at: Option<f64>, timers: &mut StageTimers) {
        let Some(b) = &self.open else {
            return;
        };
        let t0 = Instant::now();
        let n = f.n_fluid;
        let pos = &f.pos[..n];
        self.shift.resize(n, V::ZERO);
        par_for_each((&mut f.deriv[..n], &mut self.shift[..]), |i, (d, sh)| {
            if b.in_buffer(pos[i]) {
                d.drho = 0.0;
                if let Some(t) = acc_at {
                    d.acc = b.acceleration(pos[i], t);
                }
                *sh = V::ZERO;
            }
        });
        timers.add(HOLD, t0.elapsed());
    }

    /// Before the momentum pass: the buffer particles at the sub-step's
    /// midpoint, with their positions there (in index order).
    fn find_held(&mut self, f: &Fields<V>, timers: &mut StageTimers) {
        let Some(b) = &self.open else {
            return;
        };
        use rayon::prelude::*;
        let t0 = Instant::now();
        let pos = &f.pos[..f.n_fluid];
        self.held.clear();
        // In index order (a Vec's parallel extend keeps the order).
        self.held.par_extend(
            pos.par_iter()
                .enumerate()
                .with_min_len(4096)
                .filter_map(|(i, &x)| b.in_buffer(x).then_some((i, x))),
        );
        timers.add(HOLD, t0.elapsed());
    }

    /// Hold the buffers after the momentum pass of a sub-step of `dt` that
    /// ends at `te`: a particle whose midpoint x_m (where the pass evaluated
    /// it, kept by [`Self::find_held`]) lies in a buffer takes u = U(te, x_m)
    /// and x = x_m + ½δt u instead of the SPH kick, and dU/dt as its
    /// acceleration; the drift of the sub-step's first half already used the
    /// prescribed velocity. Its lateral coordinates stay bit for bit what
    /// they were: the emitter's lanes are keyed by them.
    fn hold_after_kick(&self, f: &mut Fields<V>, dt: f64, te: f64, timers: &mut StageTimers) {
        let Some(b) = &self.open else {
            return;
        };
        let t0 = Instant::now();
        let half = 0.5 * dt;
        for &(i, xm) in &self.held {
            let un = b.velocity(xm, te);
            f.vel[i] = un;
            f.pos[i] = xm + un * half;
            f.deriv[i].acc = b.acceleration(xm, te - half);
        }
        timers.add(HOLD, t0.elapsed());
    }

    /// Place the moving bodies' ghosts at time `t` (nothing when every
    /// solid is fixed).
    fn place_bodies(&self, f: &mut Fields<V>, t: f64, timers: &mut StageTimers) {
        if let Some(b) = &self.bodies {
            let t0 = Instant::now();
            b.place(f, t);
            timers.add(PLACE_BODIES, t0.elapsed());
        }
    }

    fn run_momentum(&mut self, f: &mut Fields<V>, ctx: &Ctx<V>, dt: f64) {
        let amb = self.ambient > 0.0;
        // Every combination of the flags, each its own instantiation (no
        // per-pair branch for an effect that is off). Under an ambient
        // pressure no fluid pressure is negative: the control has nothing to
        // do. Moving pairs take the whole sum at the midpoint: no split.
        let tic = ctx.tensile_control && !amb;
        let mov = self.moving;
        let amb = amb && !mov;
        macro_rules! go {
            ($($d:literal $v:literal $a:literal $t:literal $m:literal),*) => {
                match (self.delta, self.visc, amb, tic, mov) {
                    $(($d, $v, $a, $t, $m) => self.momentum::<$d, $v, $a, $t, $m>(f, ctx, dt),)*
                    _ => unreachable!("the control is off under an ambient pressure"),
                }
            };
        }
        go!(
            true true false false false, true false false false false,
            false true false false false, false false false false false,
            true true true false false, true false true false false,
            false true true false false, false false true false false,
            true true false true false, true false false true false,
            false true false true false, false false false true false,
            true true false false true, true false false false true,
            false true false false true, false false false false true,
            true true false true true, true false false true true,
            false true false true true, false false false true true
        )
    }

    fn run_continuity(&mut self, f: &mut Fields<V>, ctx: &Ctx<V>, sh: Option<&ShiftCx>) {
        let k = &ctx.kernel;
        match (self.delta, self.moving) {
            (true, false) => self.continuity::<true, false>(f, k, sh),
            (false, false) => self.continuity::<false, false>(f, k, sh),
            (true, true) => self.continuity::<true, true>(f, k, sh),
            (false, true) => self.continuity::<false, true>(f, k, sh),
        }
    }

    /// One advection step of `cx.dt` with its acoustic sub-steps.
    fn advance(
        &mut self,
        f: &mut Fields<V>,
        cx: &StepCtx<'_, V>,
        timers: &mut StageTimers,
    ) -> Result<(), RunError> {
        let ctx = cx.consts;
        let n = f.n_fluid;
        let has_ghosts = !f.ghosts.is_empty();
        self.place_bodies(f, cx.time, timers);
        let t0 = Instant::now();
        self.build_pairs(f, ctx);
        timers.add(PAIRS, t0.elapsed());
        let t0 = Instant::now();
        crate::stages::equation_of_state(f, ctx);
        timers.add(EOS, t0.elapsed());
        if has_ghosts {
            let t0 = Instant::now();
            self.build_ghost_weights(f, ctx);
            timers.add(GHOST_WEIGHTS, t0.elapsed());
            let t0 = Instant::now();
            self.ghost_values(f, ctx, true, cx.time);
            timers.add(GHOST_VALUES, t0.elapsed());
        }
        let walk = PairWalk {
            pairs: &self.pairs,
            periodic: ctx.periodic,
            radius2: ctx.kernel.support2(),
        };
        if let Some(fs) = self.renorm {
            let t0 = Instant::now();
            if fs {
                renormalise_over::<V, true, _>(f, &walk, ctx);
            } else {
                renormalise_over::<V, false, _>(f, &walk, ctx);
            }
            timers.add(RENORM, t0.elapsed());
        }
        if let Some((ls, li)) = self.free_surface {
            let t0 = Instant::now();
            crate::stages::free_surface_over(f, &walk, ctx, ls, li);
            timers.add(FREE_SURFACE, t0.elapsed());
        }

        let dt_ac = self.acoustic_dt(f, ctx);
        let k = (cx.dt / dt_ac).ceil().max(1.0) as usize;
        self.sub_steps += k as u64;
        let dt = cx.dt / k as f64;
        let half = 0.5 * dt;
        // Shifting in every sub-step, δr = −A h U δt ∇C capped at 0.1 Δx per
        // sub-step as in the single-step schemes, with ∇C over the pair list
        // at the current positions (flags and normals of the advection step).
        // Shifting is an explicit diffusion of diffusivity A h U: once per
        // advection step with Δt its number A h U Δt / h² = 0.25 A = 1
        // overshoots (the dam-break front fell to 4.55 against 4.66 at
        // t = 2.05); once per advection step with δt it is 1/k of the rate
        // (fronts right, but Taylor–Green's KE(1) error rose from 1.2% to 24%
        // at 1/100); the same vector applied k times is not self-limiting
        // (front 3.81).
        //
        // Five passes per sub-step, each a barrier the next one needs:
        // (shift, ρ, p, half drift) → ghosts (p, u) → momentum (kick, half
        // drift) → ghosts (u) → continuity (and the next sub-step's shift
        // vectors, at the positions that sub-step starts from). The second
        // half-update of ρ is folded into the next sub-step's first (the
        // same two additions in the same order), the last one after the loop.
        //
        // A filled domain (no free surface) whose lowest fluid pressure at
        // the advection step's start is positive has an ambient pressure p̄,
        // the mean fluid pressure: the part of every pressure that the
        // momentum pass takes over the pairs at the sub-step's midpoint (see
        // `momentum`).
        self.ambient = 0.0;
        if self.filled && n > 0 {
            use rayon::prelude::*;
            // A minimum is exact in any order; the mean sums fixed chunks
            // in order: both the same for any thread count.
            let pmin = f.pressure[..n]
                .par_iter()
                .with_min_len(4096)
                .copied()
                .reduce(|| f64::INFINITY, f64::min);
            if pmin.is_finite() && pmin > 0.0 {
                let sums: Vec<f64> = f.pressure[..n]
                    .par_chunks(4096)
                    .map(|c| c.iter().sum::<f64>())
                    .collect();
                self.ambient = sums.iter().sum::<f64>() / n as f64;
            }
        }
        let sh = self.shifting.map(|a| ShiftCx {
            coeff: -a * ctx.kernel.h * self.u_ref * dt,
            kernel: ctx.kernel,
            inv_wdx: 1.0 / ctx.kernel.w(ctx.dx),
            cap: 0.1 * ctx.dx,
            periodic: ctx.periodic,
            surface: self.free_surface.is_some(),
        });
        if let Some(sh) = &sh {
            let t0 = Instant::now();
            let fl = (
                &f.pos[..],
                &f.vol[..],
                &f.flags[..],
                &f.normal[..],
                &f.lambda[..],
            );
            let pairs = &self.pairs;
            self.shift.resize(n, V::ZERO);
            par_for_each(&mut self.shift[..], |i, o| {
                *o = shift_of(i, pairs.row(i), fl, sh);
            });
            timers.add(SHIFTING, t0.elapsed());
        }
        self.hold_rates(f, Some(cx.time), timers);
        let c2 = ctx.c0 * ctx.c0;
        let rho0 = ctx.rho0;
        for s in 0..k {
            // First half: (shift,) density, pressure, volume, half drift.
            let t0 = Instant::now();
            {
                let (deriv, vel, mass) = (&f.deriv, &f.vel[..n], &f.mass[..n]);
                let shv = self.shifting.map(|_| &self.shift[..]);
                let lanes = (
                    &mut f.rho[..n],
                    &mut f.pos[..n],
                    &mut f.pressure[..n],
                    &mut f.vol[..n],
                );
                let pending = s > 0;
                par_for_each(lanes, |i, (r, x, p, v)| {
                    if let Some(shv) = shv {
                        *x += shv[i];
                    }
                    let d = deriv[i].drho;
                    if pending {
                        *r += d * half;
                    }
                    *r += d * half;
                    *x += vel[i] * half;
                    *p = c2 * (*r - rho0);
                    *v = mass[i] / *r;
                });
            }
            timers.add(INTEGRATION, t0.elapsed());
            // The fluid is at the sub-step's midpoint: so are the bodies.
            let ts = cx.time + s as f64 * dt;
            if has_ghosts {
                self.place_bodies(f, ts + half, timers);
                let t0 = Instant::now();
                self.ghost_values(f, ctx, true, ts + half);
                timers.add(GHOST_VALUES, t0.elapsed());
            }
            // Second half: momentum, kick, half drift, continuity.
            self.find_held(f, timers);
            let t0 = Instant::now();
            self.run_momentum(f, ctx, dt);
            timers.add(self.momentum_name, t0.elapsed());
            let te = if s + 1 == k { cx.time + cx.dt } else { ts + dt };
            self.hold_after_kick(f, dt, te, timers);
            if has_ghosts {
                // The fluid is at the sub-step's end, with its new velocity.
                self.place_bodies(f, te, timers);
                let t0 = Instant::now();
                self.ghost_values(f, ctx, false, te);
                timers.add(GHOST_VALUES, t0.elapsed());
            }
            let t0 = Instant::now();
            let next = if s + 1 < k { sh.as_ref() } else { None };
            self.run_continuity(f, ctx, next);
            timers.add(CONTINUITY, t0.elapsed());
            self.hold_rates(f, None, timers);
        }
        let t0 = Instant::now();
        {
            let deriv = &f.deriv;
            par_for_each(&mut f.rho[..n], |i, r| *r += deriv[i].drho * half);
        }
        timers.add(INTEGRATION, t0.elapsed());
        let t0 = Instant::now();
        f.wrap_fluid(&ctx.periodic);
        timers.add(INTEGRATION, t0.elapsed());
        let end = cx.at(cx.time + cx.dt);
        run_stages(&self.post, f, &end, timers, false)
    }
}

impl<V: Vector> Stepper<V> for DualStepper<V> {
    fn particle_counts(&self) -> crate::stages::ParticleCounts {
        crate::stages::ParticleCounts::of(&self.post)
    }
    fn stage_names(&self) -> Vec<&'static str> {
        self.pipeline_names.clone()
    }
    /// The advection step: 0.25 h / max(max|u|, U), never shorter than one
    /// acoustic sub-step.
    fn next_dt(&self, f: &Fields<V>, ctx: &Ctx<V>) -> f64 {
        let n = f.n_fluid;
        let vel = &f.vel[..n];
        let (umax2, _) = par_max2(n, |i| (vel[i].length_squared(), 0.0));
        let u = umax2.sqrt().max(self.u_ref);
        let adv = if u > 0.0 {
            ADVECTION_CFL * ctx.kernel.h / u
        } else {
            f64::INFINITY
        };
        adv.max(self.acoustic_dt(f, ctx))
    }
    fn sub_steps(&self) -> Option<u64> {
        Some(self.sub_steps)
    }
    fn bodies(&self) -> Option<Arc<BodyTable<V>>> {
        self.bodies.clone()
    }
    fn step(
        &mut self,
        f: &mut Fields<V>,
        cx: &StepCtx<'_, V>,
        timers: &mut StageTimers,
    ) -> Result<(), RunError> {
        self.advance(f, cx, timers)?;
        let t0 = Instant::now();
        let end = cx.at(cx.time + cx.dt);
        let r = crate::stepper::check_end_of_step(f, &end, "dual time step (acoustic sub-steps)");
        timers.add(CHECKS, t0.elapsed());
        r
    }
    fn reorders(&self) -> bool {
        true
    }
}
