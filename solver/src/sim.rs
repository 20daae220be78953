//! The simulation: set-up from a scene, the stage pipeline, the integrators,
//! the adaptive time step and the run loop with its output hook.
//!
//! Scheme: weakly-compressible δ-SPH (Antuono, Marrone, Colagrossi), Wendland C2
//! kernel with support 2h, linear equation of state p = c0²(ρ − ρ0). Time step
//! Δt = min(cfl · h/(c0 + max|u|), 0.125 h²/ν_eff, 0.25 √(h / max|a|)), clipped so
//! that output instants are hit exactly.

use crate::fields::{Ctx, Deriv, Fields};
use crate::geometry::{self, SolidGeom};
use crate::scene::{InitialPressure, InitialVelocity, Integrator, Scene, SceneKind};
use crate::stages::{self, InteractCoeffs};
use crate::timers::StageTimers;
use rayon::prelude::*;
use sph_core::flows::AnalyticFlow;
use sph_core::{
    FrameSink, FrameView, Matrix, NeighborGrid, Periodicity, SinkWriteError, Vector, VerletList,
    WendlandC2,
};
use std::time::Instant;

/// One stage of a derivative evaluation, assembled from the scene's effects.
#[derive(Clone, Copy, Debug)]
enum EvalStage {
    Neighbours,
    EquationOfState,
    Ghosts {
        gravity: bool,
    },
    Renormalise {
        free_surface: bool,
    },
    Interact {
        delta: bool,
        visc: bool,
        coeffs: InteractCoeffs,
    },
    Gravity,
    WallFriction(stages::WallLaw),
}

/// A correction applied once after each full step.
#[derive(Clone, Copy, Debug)]
enum PostStage {
    FreeSurface {
        lambda_surface: f64,
        lambda_interior: f64,
    },
    Shifting {
        coefficient: f64,
        surface: bool,
    },
    WallGuard,
}

impl EvalStage {
    fn name(&self) -> &'static str {
        match self {
            EvalStage::Neighbours => "neighbour search",
            EvalStage::EquationOfState => "equation of state",
            EvalStage::Ghosts { .. } => "ghost particles",
            EvalStage::Renormalise { .. } => "renormalisation",
            EvalStage::Interact { .. } => "continuity + momentum",
            EvalStage::Gravity => "gravity",
            EvalStage::WallFriction(_) => "wall friction (log law)",
        }
    }
}

impl PostStage {
    fn name(&self) -> &'static str {
        match self {
            PostStage::FreeSurface { .. } => "free-surface detection",
            PostStage::Shifting { .. } => "particle shifting",
            PostStage::WallGuard => "wall penetration guard",
        }
    }
}

/// The run stopped because the state went non-finite, or a sink failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// A NaN or ∞ appeared, or a density went to zero or below.
    #[error(
        "non-finite or non-physical state (NaN, ∞ or ρ ≤ 0) at step {step} (t = {time:.6e} s) after stage `{stage}`; first particles: {particles}"
    )]
    NonFinite {
        /// Step index.
        step: u64,
        /// Simulation time.
        time: f64,
        /// The stage after which it was detected.
        stage: &'static str,
        /// The first offending particles, formatted.
        particles: String,
    },
    /// An output sink failed (or asked the run to stop). Its message is in
    /// this one's text, so it is not also a `source` (an error chain would
    /// print it twice: "shm: interrupted …: shm: interrupted …").
    #[error("output: {0}")]
    Sink(SinkWriteError),
}

impl From<SinkWriteError> for RunError {
    fn from(e: SinkWriteError) -> Self {
        RunError::Sink(e)
    }
}

/// Progress of a run, passed to the progress callback.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Simulation time (s).
    pub time: f64,
    /// End time (s).
    pub end: f64,
    /// Steps taken.
    pub step: u64,
    /// Frames written.
    pub frames: u64,
    /// Last Δt (s).
    pub dt: f64,
}

/// Summary of a finished run.
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// Steps taken.
    pub steps: u64,
    /// Frames written (including the initial one).
    pub frames: u64,
    /// Wall time (s).
    pub wall: f64,
    /// Fluid particles.
    pub fluid_particles: usize,
    /// Ghost particles.
    pub ghost_particles: usize,
    /// Per-stage wall times.
    pub timers: StageTimers,
}

impl RunSummary {
    /// Fluid particle-steps per second.
    pub fn particle_steps_per_second(&self) -> f64 {
        self.fluid_particles as f64 * self.steps as f64 / self.wall.max(1e-12)
    }
}

/// A running simulation.
pub struct Simulation<V: Vector> {
    /// The scene it runs.
    pub scene: Scene,
    /// Constants of the run.
    pub ctx: Ctx<V>,
    /// Particle data.
    pub fields: Fields<V>,
    eval: Vec<EvalStage>,
    post: Vec<PostStage>,
    solids: Vec<SolidGeom<V>>,
    integrator: Integrator,
    cfl: f64,
    nu_eff: f64,
    flow: Option<AnalyticFlow>,
    /// Simulation time (s).
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Last time step (s).
    pub dt: f64,
    frames: u64,
    have_deriv: bool,
    y0: (Vec<V>, Vec<V>, Vec<f64>),
    ksum: (Vec<V>, Vec<V>, Vec<f64>),
    /// Reorder particles along the Morton curve every this many steps.
    pub reorder_every: u64,
    /// Per-stage wall times.
    pub timers: StageTimers,
}

fn vec_of<V: Vector>(c: &[f64]) -> V {
    let mut a = [0.0; 3];
    for (k, x) in c.iter().take(3).enumerate() {
        a[k] = *x;
    }
    V::from_xyz(a)
}

impl<V: Vector> Simulation<V> {
    /// Build a simulation from a validated scene whose `dim` equals `V::DIM`.
    pub fn new(scene: Scene) -> Self {
        assert_eq!(
            scene.dim,
            V::DIM,
            "scene dimension and solver dimension differ"
        );
        let dx = scene.resolution.dx;
        let h = scene.h();
        let kernel = WendlandC2::for_dim::<V>(h);
        let mut periodic = Periodicity::NONE;
        for k in 0..V::DIM {
            if scene.domain.periodic.get(k).copied().unwrap_or(false) {
                periodic.axes[k] = Some((scene.domain.min[k], scene.domain.max[k]));
            }
        }
        let rho0 = scene.fluid.as_ref().map(|f| f.rho0).unwrap_or(1.0);
        let c0 = scene.c0();
        let gravity = scene
            .effects
            .gravity
            .as_ref()
            .map(|g| vec_of::<V>(&g.g))
            .unwrap_or(V::ZERO);
        let ghost_vol = dx.powi(V::DIM as i32);
        let ctx = Ctx {
            kernel,
            interp_kernel: WendlandC2::for_dim::<V>((0.5 * h).max(0.8 * dx)),
            dx,
            rho0,
            c0,
            gravity,
            periodic,
            ghost_vol,
        };
        let solids: Vec<SolidGeom<V>> = scene
            .solids
            .iter()
            .map(|s| SolidGeom::from_shape(&s.shape))
            .collect();

        // Fluid particles on the lattice, outside every solid.
        let (mut pos, mut vel, mut rho) = (Vec::new(), Vec::new(), Vec::new());
        for b in &scene.fluid_blocks {
            let (lo, hi) = (vec_of::<V>(&b.min), vec_of::<V>(&b.max));
            // Free-surface reference point for hydrostatic pressure: the corner
            // of the block furthest against gravity.
            let mut top = lo;
            for k in 0..V::DIM {
                top.set(
                    k,
                    if gravity.get(k) < 0.0 {
                        hi.get(k)
                    } else {
                        lo.get(k)
                    },
                );
            }
            for x in geometry::lattice(lo, hi, dx) {
                if solids.iter().any(|s| s.contains(x)) {
                    continue;
                }
                let u = match &b.velocity {
                    InitialVelocity::Rest => V::ZERO,
                    InitialVelocity::Uniform { value } => vec_of(value),
                    InitialVelocity::TaylorGreen { u, length } => {
                        let k = 2.0 * std::f64::consts::PI / length;
                        let (px, py) = (x.get(0) * k, x.get(1) * k);
                        V::from_xyz([-u * px.cos() * py.sin(), u * px.sin() * py.cos(), 0.0])
                    }
                };
                let p = match &b.pressure {
                    InitialPressure::Zero => 0.0,
                    InitialPressure::Hydrostatic => rho0 * gravity.dot(x - top),
                    InitialPressure::TaylorGreen => {
                        let (uu, l) = match &b.velocity {
                            InitialVelocity::TaylorGreen { u, length } => (*u, *length),
                            _ => (0.0, 1.0),
                        };
                        let k = 4.0 * std::f64::consts::PI / l;
                        -0.25 * rho0 * uu * uu * ((x.get(0) * k).cos() + (x.get(1) * k).cos())
                    }
                };
                pos.push(x);
                vel.push(u);
                rho.push(rho0 + if c0 > 0.0 { p / (c0 * c0) } else { 0.0 });
            }
        }
        let nf = pos.len();
        let mass: Vec<f64> = rho.iter().map(|r| r * ghost_vol).collect();
        let ghosts = if scene.kind == SceneKind::Sph {
            geometry::ghosts(&scene, &solids, kernel.support())
        } else {
            Vec::new()
        };
        for g in &ghosts {
            pos.push(g.pos);
            vel.push(V::ZERO);
            rho.push(rho0);
        }
        let n = pos.len();
        let mut vol: Vec<f64> = mass.iter().zip(&rho).map(|(m, r)| m / r).collect();
        vol.resize(n, ghost_vol);
        let fields = Fields {
            n_fluid: nf,
            ref_pos: pos[..nf].to_vec(),
            pos,
            vel,
            rho,
            pressure: vec![0.0; n],
            vol,
            mass,
            id: (0..nf as u64).collect(),
            flags: vec![0; nf],
            ghosts,
            renorm: vec![V::Matrix::IDENTITY; nf],
            grad_rho: vec![V::ZERO; nf],
            lambda: vec![1.0; nf],
            normal: vec![V::ZERO; nf],
            deriv: vec![Deriv::default(); nf],
            grid: VerletList::new(kernel.support(), 0.2 * kernel.support(), periodic),
            fluid_grid: NeighborGrid::new(ctx.interp_kernel.support(), periodic),
        };

        // Assemble the pipeline from the named effects only.
        let e = &scene.effects;
        let fs = e.free_surface.clone().or_else(|| {
            e.shifting.as_ref().map(|_| crate::scene::FreeSurface {
                lambda_surface: 0.2,
                lambda_interior: 0.75,
            })
        });
        let k_visc = 2.0 * (V::DIM as f64 + 2.0);
        let nu = scene.nu().unwrap_or(0.0);
        let alpha = e
            .artificial_viscosity
            .as_ref()
            .map(|a| a.alpha)
            .unwrap_or(0.0);
        let visc = e.viscosity.is_some() || e.artificial_viscosity.is_some();
        let nu_eff = nu + alpha * h * c0 / k_visc;
        let mut eval = vec![EvalStage::Neighbours, EvalStage::EquationOfState];
        if !fields.ghosts.is_empty() {
            eval.push(EvalStage::Ghosts {
                gravity: e.gravity.is_some(),
            });
        }
        if e.density_diffusion.is_some() || fs.is_some() {
            eval.push(EvalStage::Renormalise {
                free_surface: fs.is_some(),
            });
        }
        eval.push(EvalStage::Interact {
            delta: e.density_diffusion.is_some(),
            visc,
            coeffs: InteractCoeffs {
                delta_h_c0: e.density_diffusion.as_ref().map(|d| d.delta).unwrap_or(0.0) * h * c0,
                visc: 2.0 * rho0 * nu_eff,
            },
        });
        if e.gravity.is_some() {
            eval.push(EvalStage::Gravity);
        }
        if let Some(w) = &e.wall_friction {
            eval.push(EvalStage::WallFriction(stages::WallLaw {
                nu: w.nu,
                kappa: w.kappa,
                b: w.b,
            }));
        }
        let mut post = Vec::new();
        if let Some(fs) = &fs {
            post.push(PostStage::FreeSurface {
                lambda_surface: fs.lambda_surface,
                lambda_interior: fs.lambda_interior,
            });
        }
        if let Some(s) = &e.shifting {
            post.push(PostStage::Shifting {
                coefficient: s.coefficient,
                surface: fs.is_some(),
            });
        }
        if !fields.ghosts.is_empty() {
            post.push(PostStage::WallGuard);
        }
        if scene.kind == SceneKind::Kinematic {
            eval.clear();
            post.clear();
        }
        let integrator = scene.time.integrator;
        let cfl = scene.time.cfl.unwrap_or(match integrator {
            Integrator::Rk4 => 1.0,
            Integrator::Symplectic => 0.5,
        });
        let mut names: Vec<&'static str> = eval.iter().map(|s| s.name()).collect();
        names.extend(post.iter().map(|s| s.name()));
        names.push("integration");
        names.push("reorder");
        let flow = if scene.kind == SceneKind::Kinematic {
            scene.flow.clone()
        } else {
            None
        };
        let mut sim = Simulation {
            scene,
            ctx,
            fields,
            eval,
            post,
            solids,
            integrator,
            cfl,
            nu_eff,
            flow,
            time: 0.0,
            step: 0,
            dt: 0.0,
            frames: 0,
            have_deriv: false,
            y0: (Vec::new(), Vec::new(), Vec::new()),
            ksum: (Vec::new(), Vec::new(), Vec::new()),
            reorder_every: 25,
            timers: StageTimers::new(&names),
        };
        if sim.flow.is_none() {
            sim.reorder();
        }
        sim
    }

    /// Names of the stages in the evaluation pipeline, in order (for tests and
    /// the run report: an effect the scene does not name is not listed).
    pub fn stage_names(&self) -> Vec<&'static str> {
        if self.flow.is_some() {
            return vec!["analytic advection (RK4)"];
        }
        self.eval
            .iter()
            .map(|s| s.name())
            .chain(self.post.iter().map(|s| s.name()))
            .collect()
    }

    /// Reorder fluid particles along a Morton curve for cache locality.
    pub fn reorder(&mut self) {
        let t0 = Instant::now();
        let n = self.fields.n_fluid;
        let mut grid = NeighborGrid::<V>::new(self.ctx.kernel.support(), self.ctx.periodic);
        grid.rebuild(&self.fields.pos[..n]);
        let perm = grid.spatial_order(&self.fields.pos[..n]);
        self.fields.permute_fluid(&perm);
        self.timers.add("reorder", t0.elapsed());
    }

    /// Evaluate derivatives for the current state into `fields.deriv`.
    fn evaluate(&mut self) {
        for s in &self.eval {
            let t0 = Instant::now();
            let f = &mut self.fields;
            let ctx = &self.ctx;
            match *s {
                EvalStage::Neighbours => {
                    let Fields { grid, pos, .. } = f;
                    grid.update(pos);
                }
                EvalStage::EquationOfState => stages::equation_of_state(f, ctx),
                EvalStage::Ghosts { gravity: true } => stages::update_ghosts::<V, true>(f, ctx),
                EvalStage::Ghosts { gravity: false } => stages::update_ghosts::<V, false>(f, ctx),
                EvalStage::Renormalise { free_surface: true } => {
                    stages::renormalise::<V, true>(f, ctx)
                }
                EvalStage::Renormalise {
                    free_surface: false,
                } => stages::renormalise::<V, false>(f, ctx),
                EvalStage::Interact {
                    delta,
                    visc,
                    coeffs,
                } => match (delta, visc) {
                    (true, true) => stages::interact::<V, true, true>(f, ctx, coeffs),
                    (true, false) => stages::interact::<V, true, false>(f, ctx, coeffs),
                    (false, true) => stages::interact::<V, false, true>(f, ctx, coeffs),
                    (false, false) => stages::interact::<V, false, false>(f, ctx, coeffs),
                },
                EvalStage::Gravity => stages::gravity(f, ctx),
                EvalStage::WallFriction(law) => stages::wall_friction(f, ctx, &self.solids, law),
            }
            self.timers.add(s.name(), t0.elapsed());
        }
    }

    fn wrap_positions(&mut self) {
        let per = self.ctx.periodic;
        if per.is_none() {
            return;
        }
        let n = self.fields.n_fluid;
        let Fields { pos, ref_pos, .. } = &mut self.fields;
        pos[..n]
            .par_iter_mut()
            .zip(ref_pos.par_iter_mut())
            .for_each(|(x, xr)| {
                let w = per.wrap(*x);
                // Shift the reference position with the particle so that
                // reference differences between neighbours stay continuous.
                *xr += w - *x;
                *x = w;
            });
    }

    /// The time step for the next step (s).
    pub fn next_dt(&self) -> f64 {
        if let Some(dt) = self.scene.time.dt.filter(|_| self.flow.is_some()) {
            return dt;
        }
        let n = self.fields.n_fluid;
        let h = self.ctx.kernel.h;
        let (umax2, amax2) = self.fields.vel[..n]
            .par_iter()
            .zip(self.fields.deriv[..n].par_iter())
            .map(|(u, d)| (u.length_squared(), d.acc.length_squared()))
            .reduce(|| (0.0, 0.0), |a, b| (a.0.max(b.0), a.1.max(b.1)));
        let mut dt = self.cfl * h / (self.ctx.c0 + umax2.sqrt());
        if self.nu_eff > 0.0 {
            dt = dt.min(0.125 * h * h / self.nu_eff);
        }
        if amax2 > 0.0 {
            dt = dt.min(0.25 * (h / amax2.sqrt()).sqrt());
        }
        dt
    }

    /// Advance one step of length `dt`.
    pub fn step_by(&mut self, dt: f64) -> Result<(), RunError> {
        self.dt = dt;
        if let Some(flow) = &self.flow {
            let t0 = Instant::now();
            flow.advect_all(&mut self.fields.pos[..self.fields.n_fluid], self.time, dt);
            self.timers.add("integration", t0.elapsed());
        } else {
            match self.integrator {
                Integrator::Rk4 => self.rk4(dt),
                Integrator::Symplectic => self.symplectic(dt),
            }
            self.check_derivatives()?;
            for s in self.post.clone() {
                let t0 = Instant::now();
                match s {
                    PostStage::FreeSurface {
                        lambda_surface,
                        lambda_interior,
                    } => stages::free_surface(
                        &mut self.fields,
                        &self.ctx,
                        lambda_surface,
                        lambda_interior,
                    ),
                    PostStage::Shifting {
                        coefficient,
                        surface,
                    } => {
                        let u_ref = self.scene.reference_velocity();
                        let f = &mut self.fields;
                        f.grid.update(&f.pos);
                        if surface {
                            stages::shift::<V, true>(f, &self.ctx, coefficient, u_ref, dt);
                        } else {
                            stages::shift::<V, false>(f, &self.ctx, coefficient, u_ref, dt);
                        }
                        self.wrap_positions();
                    }
                    PostStage::WallGuard => {
                        stages::wall_guard(&mut self.fields, &self.solids, self.ctx.dx)
                    }
                }
                self.timers.add(s.name(), t0.elapsed());
            }
        }
        self.time += dt;
        self.step += 1;
        self.check_state()?;
        if self.flow.is_none() && self.reorder_every > 0 && self.step % self.reorder_every == 0 {
            self.reorder();
            self.have_deriv = false;
        }
        Ok(())
    }

    /// Copy the fluid state (x, u, ρ) at the start of a step into `y0`.
    fn save_state(&mut self) {
        let n = self.fields.n_fluid;
        self.y0.0.clear();
        self.y0.0.extend_from_slice(&self.fields.pos[..n]);
        self.y0.1.clear();
        self.y0.1.extend_from_slice(&self.fields.vel[..n]);
        self.y0.2.clear();
        self.y0.2.extend_from_slice(&self.fields.rho[..n]);
    }

    fn rk4(&mut self, dt: f64) {
        let n = self.fields.n_fluid;
        let t0 = Instant::now();
        self.save_state();
        self.ksum.0.clear();
        self.ksum.0.resize(n, V::ZERO);
        self.ksum.1.clear();
        self.ksum.1.resize(n, V::ZERO);
        self.ksum.2.clear();
        self.ksum.2.resize(n, 0.0);
        self.timers.add("integration", t0.elapsed());
        const C: [f64; 4] = [0.5, 0.5, 1.0, 0.0];
        const W: [f64; 4] = [1.0, 2.0, 2.0, 1.0];
        for s in 0..4 {
            self.evaluate();
            let t0 = Instant::now();
            let f = &mut self.fields;
            let (y0x, y0u, y0r) = (&self.y0.0, &self.y0.1, &self.y0.2);
            let (kx, ku, kr) = (&mut self.ksum.0, &mut self.ksum.1, &mut self.ksum.2);
            let (w, c) = (W[s], C[s] * dt);
            let last = s == 3;
            let d6 = dt / 6.0;
            f.pos[..n]
                .par_iter_mut()
                .zip(f.vel[..n].par_iter_mut())
                .zip(f.rho[..n].par_iter_mut())
                .zip(
                    kx.par_iter_mut()
                        .zip(ku.par_iter_mut())
                        .zip(kr.par_iter_mut()),
                )
                .enumerate()
                .with_min_len(1024)
                .for_each(|(i, (((x, u), r), ((sx, su), sr)))| {
                    let d = f.deriv[i];
                    *sx += *u * w;
                    *su += d.acc * w;
                    *sr += d.drho * w;
                    if last {
                        *x = y0x[i] + *sx * d6;
                        *u = y0u[i] + *su * d6;
                        *r = y0r[i] + *sr * d6;
                    } else {
                        *x = y0x[i] + *u * c;
                        *u = y0u[i] + d.acc * c;
                        *r = y0r[i] + d.drho * c;
                    }
                });
            if !last {
                // Keep intermediate positions inside periodic boxes for the grid,
                // without touching reference positions (the final wrap does).
                let per = self.ctx.periodic;
                if !per.is_none() {
                    f.pos[..n].par_iter_mut().for_each(|x| *x = per.wrap(*x));
                }
            }
            self.timers.add("integration", t0.elapsed());
        }
        // Final positions are y0 + Δt/6 Σ: unwrapped relative to y0; wrap and
        // carry the reference positions along.
        self.wrap_positions();
    }

    /// Symplectic position-Verlet predictor–corrector (as in DualSPHysics;
    /// Monaghan 2005): a half step with the derivatives at t_n, one evaluation
    /// at the half step, then u_{n+1} = u_n + Δt a_½,
    /// x_{n+1} = x_n + Δt/2 (u_n + u_{n+1}), ρ_{n+1} = ρ_n (2 − ε)/(2 + ε) with
    /// ε = −Δt ρ'_½/ρ_½. Two evaluations per step; the derivatives at t_{n+1}
    /// are those of the next step's start (cached until the state changes).
    fn symplectic(&mut self, dt: f64) {
        if !self.have_deriv {
            self.evaluate();
        }
        let n = self.fields.n_fluid;
        let t0 = Instant::now();
        let half = 0.5 * dt;
        self.save_state();
        {
            let f = &mut self.fields;
            let deriv = &f.deriv;
            f.pos[..n]
                .par_iter_mut()
                .zip(f.vel[..n].par_iter_mut())
                .zip(f.rho[..n].par_iter_mut())
                .enumerate()
                .with_min_len(1024)
                .for_each(|(i, ((x, u), r))| {
                    *x += *u * half;
                    *u += deriv[i].acc * half;
                    *r += deriv[i].drho * half;
                });
            let per = self.ctx.periodic;
            if !per.is_none() {
                f.pos[..n].par_iter_mut().for_each(|x| *x = per.wrap(*x));
            }
        }
        self.timers.add("integration", t0.elapsed());
        self.evaluate();
        let t0 = Instant::now();
        {
            let f = &mut self.fields;
            let deriv = &f.deriv;
            let (x0, u0, r0) = (&self.y0.0, &self.y0.1, &self.y0.2);
            f.pos[..n]
                .par_iter_mut()
                .zip(f.vel[..n].par_iter_mut())
                .zip(f.rho[..n].par_iter_mut())
                .enumerate()
                .with_min_len(1024)
                .for_each(|(i, ((x, u), r))| {
                    let d = deriv[i];
                    let un = u0[i] + d.acc * dt;
                    *x = x0[i] + (u0[i] + un) * half;
                    *u = un;
                    let eps = -dt * d.drho / *r;
                    *r = r0[i] * (2.0 - eps) / (2.0 + eps);
                });
        }
        self.wrap_positions();
        // The derivatives in `fields.deriv` are those of the half step: the next
        // step evaluates afresh at t_{n+1}.
        self.have_deriv = false;
        self.timers.add("integration", t0.elapsed());
    }

    fn first_bad<F: Fn(usize) -> bool + Sync>(&self, bad: F) -> Option<String> {
        let n = self.fields.n_fluid;
        if !(0..n).into_par_iter().any(|i| bad(i)) {
            return None;
        }
        let list: Vec<String> = (0..n)
            .filter(|&i| bad(i))
            .take(5)
            .map(|i| {
                let f = &self.fields;
                format!(
                    "(id {}, x {:?}, u {:?}, ρ {:.6e})",
                    f.id[i],
                    f.pos[i].to_xyz(),
                    f.vel[i].to_xyz(),
                    f.rho[i]
                )
            })
            .collect();
        Some(list.join(", "))
    }

    fn check_derivatives(&self) -> Result<(), RunError> {
        let d = &self.fields.deriv;
        if let Some(particles) =
            self.first_bad(|i| !(d[i].acc.is_finite_vec() && d[i].drho.is_finite()))
        {
            return Err(RunError::NonFinite {
                step: self.step,
                time: self.time,
                stage: "continuity + momentum",
                particles,
            });
        }
        Ok(())
    }

    fn check_state(&self) -> Result<(), RunError> {
        let f = &self.fields;
        if let Some(particles) = self.first_bad(|i| {
            !(f.pos[i].is_finite_vec()
                && f.vel[i].is_finite_vec()
                && f.rho[i].is_finite()
                && f.rho[i] > 0.0)
        }) {
            return Err(RunError::NonFinite {
                step: self.step,
                time: self.time,
                stage: "integration",
                particles,
            });
        }
        Ok(())
    }

    /// A view of the current fluid state (pressure and volume refreshed).
    pub fn frame(&mut self) -> FrameView<'_, V> {
        stages::equation_of_state(&mut self.fields, &self.ctx);
        let n = self.fields.n_fluid;
        let f = &self.fields;
        FrameView {
            index: self.frames,
            step: self.step,
            time: self.time,
            dt: self.dt,
            h: self.ctx.kernel.h,
            id: &f.id,
            pos: &f.pos[..n],
            vel: &f.vel[..n],
            rho: &f.rho[..n],
            pressure: &f.pressure[..n],
            volume: &f.vol[..n],
            ref_pos: &f.ref_pos,
            flags: &f.flags,
        }
    }

    fn emit(&mut self, sinks: &mut [&mut dyn FrameSink<V>]) -> Result<(), RunError> {
        let frame = self.frame();
        for s in sinks.iter_mut() {
            s.write(&frame)?;
        }
        self.frames += 1;
        Ok(())
    }

    /// Run to the scene's end time, writing a frame at t = 0 and every output
    /// interval to every sink, and calling `progress` after each step.
    pub fn run(
        &mut self,
        sinks: &mut [&mut dyn FrameSink<V>],
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<RunSummary, RunError> {
        let start = Instant::now();
        let end = self.scene.time.end;
        let every = self.scene.time.output_interval;
        let result = (|| -> Result<(), RunError> {
            self.emit(sinks)?;
            let mut next_out = every;
            while self.time < end * (1.0 - 1e-12) {
                let mut dt = self.next_dt();
                let target = next_out.min(end);
                if self.time + dt >= target * (1.0 - 1e-12) {
                    dt = target - self.time;
                } else if self.time + 2.0 * dt > target {
                    // Split the remainder evenly instead of leaving a tiny last step.
                    dt = 0.5 * (target - self.time);
                }
                self.step_by(dt)?;
                if self.time >= target * (1.0 - 1e-12) {
                    self.time = target;
                    if target >= next_out * (1.0 - 1e-12) {
                        self.emit(sinks)?;
                        next_out = (self.frames as f64) * every;
                    }
                }
                progress(&Progress {
                    time: self.time,
                    end,
                    step: self.step,
                    frames: self.frames,
                    dt: self.dt,
                });
            }
            Ok(())
        })();
        let mut finish_err = None;
        for s in sinks.iter_mut() {
            if let Err(e) = s.finish() {
                finish_err.get_or_insert(e);
            }
        }
        result?;
        if let Some(e) = finish_err {
            return Err(e.into());
        }
        Ok(RunSummary {
            steps: self.step,
            frames: self.frames,
            wall: start.elapsed().as_secs_f64(),
            fluid_particles: self.fields.n_fluid,
            ghost_particles: self.fields.ghosts.len(),
            timers: self.timers.clone(),
        })
    }
}
