//! The stages of one derivative evaluation and of the post-step corrections,
//! one file per effect, and the one place where the pipeline is assembled from
//! the scene ([`Pipeline::assemble`]).
//!
//! Every stage has one shape, [`Stage`]: it reads a [`StepCtx`] (stage time,
//! step length, the run's constants, the solids) and mutates the particle
//! store; it names the arrays it writes, which are checked for non-finite
//! values right after it runs when a failed step is replayed (see
//! [`crate::stepper`]), so a report names the stage that produced the bad
//! value. Per-particle kernels run through
//! [`crate::driver::par_for_each`]. Optional terms of a stage (δ density
//! diffusion, viscosity, …) are const-generic parameters chosen once at
//! assembly: a term a scene does not name has no per-particle branch. Every sum
//! over neighbours is evaluated by one thread in the grid's fixed order:
//! results are bitwise identical for any thread count.
//!
//! Adding an effect: a new file here with a type implementing [`Stage`], its
//! `mod` line below and one `push` in [`Pipeline::assemble`].

mod bodies;
mod eos;
mod free_bodies;
mod free_surface;
mod ghosts;
mod gravity;
mod interact;
mod neighbours;
mod open_boundary;
mod renormalise;
mod shifting;
mod splitting;
mod wall_friction;
mod wall_guard;

pub use bodies::{BodyTable, MovingGhosts, MovingWallGuard, PlaceBodies};
pub use eos::{equation_of_state, EquationOfState};
pub use free_bodies::{BodyContact, FreeBodyForces};
pub use free_surface::{free_surface, free_surface_over, FreeSurfaceDetection};
pub(crate) use ghosts::moving_wall_mirror;
pub use ghosts::{mirror_ghosts, update_ghosts, Fixed, Ghosts, WallMotion};
pub use gravity::{gravity, Gravity};
pub use interact::{effective_viscosity, interact, tic_pressure, Interact, InteractCoeffs};
pub use neighbours::Neighbours;
pub use open_boundary::{add_open_boundary, Buffers, HoldBuffers, InjectDelete};
pub use renormalise::{
    min_sym_eigenvalue, renormalise, renormalise_over, Renormalise, NEAR_SURFACE_LAMBDA,
    RENORM_COND_MAX,
};
pub use shifting::{
    shift_vectors_over, BulkAtWalls, Frozen, NeighbourWalk, NoneFrozen, Shifting, WallLayer,
    WallNeighbourhood,
};
pub use splitting::Split;
pub use wall_friction::{wall_friction, WallFriction, WallLaw};
pub use wall_guard::{wall_guard, WallGuard};

use crate::fields::{Array, Ctx, Fields};
use crate::geometry::SolidGeom;
use crate::scene::Scene;
use sph_core::Vector;

/// What every stage may read besides the particle store.
#[derive(Clone, Copy, Debug)]
pub struct StepCtx<'a, V: Vector> {
    /// Time of the state the stage works on (s): the RK4 sub-stage time inside
    /// an evaluation, t + Δt for the post-step corrections.
    pub time: f64,
    /// Length of the step in progress (s).
    pub dt: f64,
    /// Index of the step in progress (1 for the first step).
    pub step: u64,
    /// Constants of the run (kernel, ρ0, c0, gravity, periodicity, …).
    pub consts: &'a Ctx<V>,
    /// The solids of the scene (walls, bodies).
    pub solids: &'a [SolidGeom<V>],
}

impl<V: Vector> StepCtx<'_, V> {
    /// The same context at another time.
    pub fn at(&self, time: f64) -> Self {
        StepCtx { time, ..*self }
    }
}

/// One stage of the pipeline.
pub trait Stage<V: Vector>: Send + Sync + std::fmt::Debug {
    /// Name in reports and timers.
    fn name(&self) -> &'static str;
    /// The per-particle arrays it writes (checked for non-finite values after
    /// it runs when a failed step is replayed).
    fn writes(&self) -> &'static [Array];
    /// Run the stage on the whole store.
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>);
    /// Add the particles it made or removed so far to `c` (stages that
    /// change the particle count; the others add nothing).
    fn add_counts(&self, _c: &mut ParticleCounts) {}
}

/// Particles made and removed during a run by the stages that change the
/// particle count: the fluid count is always
/// start + splits · (2^D − 1) + injected − deleted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ParticleCounts {
    /// Mothers split (each became 2^D daughters).
    pub splits: u64,
    /// Particles injected at an inflow.
    pub injected: u64,
    /// Particles deleted at an outflow.
    pub deleted: u64,
}

impl ParticleCounts {
    /// The fluid count these changes make of `start` particles in `dim` D.
    pub fn expected_fluid(&self, start: usize, dim: usize) -> u64 {
        start as u64 + self.splits * ((1u64 << dim) - 1) + self.injected - self.deleted
    }

    /// The counts of every stage in `stages`.
    pub fn of<V: Vector>(stages: &[Box<dyn Stage<V>>]) -> Self {
        let mut c = ParticleCounts::default();
        for s in stages {
            s.add_counts(&mut c);
        }
        c
    }
}

/// The free-surface detection a scene runs: its `[effects.free-surface]`,
/// or, when it shifts, Marrone's defaults (shifting needs the flags and
/// normals), unless the fluid fills its walled or periodic domain. There a
/// flagged particle is a hole in the distribution, and a shift restricted to
/// the tangent plane there cannot close it: the Taylor–Green vortex at 50²
/// lost 23% of its energy by t = 1 that way (voids at the saddle points),
/// 3.0% without the restriction. Every time-stepping scheme takes it from
/// here.
pub fn free_surface_of(scene: &Scene) -> Option<crate::scene::FreeSurface> {
    let e = &scene.effects;
    e.free_surface.clone().or_else(|| {
        let filled = scene.fluid_fills_domain();
        e.shifting
            .as_ref()
            .filter(|_| !filled)
            .map(|_| crate::scene::FreeSurface {
                lambda_surface: 0.2,
                lambda_interior: 0.75,
            })
    })
}

/// The stages a scene names, assembled once: those of one derivative
/// evaluation (run once per RK4 sub-stage or symplectic half step) and the
/// corrections applied once after each full step.
#[derive(Debug)]
pub struct Pipeline<V: Vector> {
    /// Stages of one derivative evaluation, in order.
    pub eval: Vec<Box<dyn Stage<V>>>,
    /// Corrections after each step, in order.
    pub post: Vec<Box<dyn Stage<V>>>,
    /// The moving and free bodies its stages share (`None`: every solid
    /// fixed, or no ghosts).
    pub bodies: Option<std::sync::Arc<BodyTable<V>>>,
    /// The open-boundary buffers its stages share (`None`: the scene has no
    /// `[open-boundary]`).
    pub open: Option<std::sync::Arc<Buffers<V>>>,
}

impl<V: Vector> Pipeline<V> {
    /// The pipeline of an SPH scene: only the effects it names, plus the ghost
    /// update and wall guard when it has ghost particles.
    pub fn assemble(scene: &Scene, ctx: &Ctx<V>, has_ghosts: bool) -> Self {
        let e = &scene.effects;
        let fs = free_surface_of(scene);
        let mut eval: Vec<Box<dyn Stage<V>>> =
            vec![Box::new(Neighbours), Box::new(EquationOfState)];
        // Moving bodies (issue 13): ghosts placed at the stage time first.
        let bodies = BodyTable::<V>::from_scene(scene).filter(|_| has_ghosts);
        if let Some(b) = &bodies {
            eval.insert(0, Box::new(PlaceBodies(b.clone(), false)));
        }
        if let (true, Some(b)) = (has_ghosts, &bodies) {
            eval.push(MovingGhosts::boxed(b, e.gravity.is_some()));
        } else if has_ghosts {
            eval.push(Ghosts::new(e.gravity.is_some()));
        }
        if e.density_diffusion.is_some() || fs.is_some() {
            eval.push(Renormalise::new(fs.is_some()));
        }
        eval.push(Interact::from_scene(scene, ctx));
        if e.gravity.is_some() {
            eval.push(Box::new(Gravity));
        }
        if let Some(w) = &e.wall_friction {
            eval.push(Box::new(WallFriction(WallLaw {
                nu: w.nu,
                kappa: w.kappa,
                b: w.b,
            })));
        }
        // Free bodies (issue 13): their load after the last force term.
        let free = bodies.as_ref().filter(|b| b.has_free());
        if let Some(b) = free {
            let visc = crate::bodies::viscous_coefficient(scene, ctx);
            eval.push(Box::new(FreeBodyForces::new(b.clone(), visc)));
        }
        let mut post: Vec<Box<dyn Stage<V>>> = Vec::new();
        if let Some(b) = free {
            post.push(Box::new(BodyContact(b.clone())));
        }
        if let Some(b) = &bodies {
            post.push(Box::new(PlaceBodies(b.clone(), true)));
        }
        if let Some(fs) = &fs {
            post.push(Box::new(FreeSurfaceDetection {
                lambda_surface: fs.lambda_surface,
                lambda_interior: fs.lambda_interior,
            }));
        }
        // Open-boundary buffers (issue 14): shifting leaves their particles.
        let open = Buffers::from_scene(scene, ctx);
        if let Some(s) = &e.shifting {
            post.push(Shifting::new(
                s.coefficient,
                scene.reference_velocity(),
                fs.is_some(),
                open.clone(),
                s.taylor_correction,
                s.near_walls,
            ));
        }
        if let (true, Some(b)) = (has_ghosts, &bodies) {
            post.push(Box::new(MovingWallGuard(b.clone())));
        } else if has_ghosts {
            post.push(Box::new(WallGuard));
        }
        // Splitting first: it reads the neighbour list of the step's end
        // positions, which deleting particles would invalidate.
        if let Some(sp) = &scene.splitting {
            post.push(Box::new(Split::new(sp.clone())));
        }
        add_open_boundary(open.clone(), &mut eval, &mut post);
        Pipeline {
            eval,
            post,
            bodies,
            open,
        }
    }

    /// The particles made and removed so far.
    pub fn counts(&self) -> ParticleCounts {
        ParticleCounts::of(&self.post)
    }

    /// Names of the evaluation stages, then of the corrections.
    pub fn names(&self) -> Vec<&'static str> {
        self.eval
            .iter()
            .chain(&self.post)
            .map(|s| s.name())
            .collect()
    }
}
