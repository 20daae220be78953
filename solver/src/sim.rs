//! The simulation: set-up from a scene, the stepper that advances it, the
//! adaptive time step and the run loop with its output hook.
//!
//! Scheme: weakly-compressible δ-SPH (Antuono, Marrone, Colagrossi), Wendland C2
//! kernel with support 2h, linear equation of state p = c0²(ρ − ρ0). Time step
//! Δt = min(cfl · h/(c0 + max|u|), 0.125 h²/ν_eff, 0.25 √(h / max|a|)), clipped so
//! that output instants are hit exactly. The stages and their assembly live in
//! [`crate::stages`], the integrators and the kinematic advection in
//! [`crate::stepper`].

use crate::fields::{Ctx, Fields};
use crate::geometry::SolidGeom;
use crate::scene::Scene;
use crate::stages::{self, StepCtx};
use crate::stepper::{self, Stepper};
use crate::timers::StageTimers;
use sph_core::{FrameSink, FrameView, NeighborGrid, SinkWriteError, Vector};
use std::time::Instant;

/// The run stopped because the state went non-finite, or a sink failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// A NaN or ∞ appeared, or a density went to zero or below.
    #[error(
        "non-finite or non-physical state (NaN, ∞ or ρ ≤ 0) at step {step} (t = {time:.6e} s) after stage `{stage}`; first particles: {particles}"
    )]
    NonFinite {
        /// Index of the step in which it appeared (1 for the first step).
        step: u64,
        /// Time of the state the stage produced (s): its RK4 sub-stage time
        /// inside an evaluation, the step's end after the integration.
        time: f64,
        /// The stage that produced the bad value.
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

impl RunError {
    /// The report for the particles at indices `bad` (fluid, or ghosts past
    /// `n_fluid`) after `stage` produced a bad value in step `step` at `time`.
    pub fn non_finite<V: Vector>(
        f: &Fields<V>,
        bad: &[usize],
        stage: &'static str,
        step: u64,
        time: f64,
    ) -> Self {
        let list: Vec<String> = bad
            .iter()
            .map(|&i| {
                let who = if i < f.n_fluid {
                    format!("id {}", f.id[i])
                } else {
                    format!("ghost {}", i - f.n_fluid)
                };
                format!(
                    "({who}, x {:?}, u {:?}, ρ {:.6e})",
                    f.pos[i].to_xyz(),
                    f.vel[i].to_xyz(),
                    f.rho[i]
                )
            })
            .collect();
        RunError::NonFinite {
            step,
            time,
            stage,
            particles: list.join(", "),
        }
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
    /// Fluid particles at the start.
    pub fluid_particles_start: usize,
    /// Dimension (2 or 3): a split makes 2^dim daughters.
    pub dim: usize,
    /// Particles split, injected and deleted during the run.
    pub counts: stages::ParticleCounts,
    /// Per-stage wall times.
    pub timers: StageTimers,
    /// Acoustic sub-steps, for a scheme that sub-steps (dual time stepping).
    pub sub_steps: Option<u64>,
    /// The fluid's volume closure over the outputs, where the fluid fills
    /// its domain (`None` with a free surface).
    pub volume: Option<VolumeClosure>,
}

/// Where the fluid fills its domain (closed, periodic or open between its
/// buffers, bodies inside it), the particles' volumes Σ m/ρ always add up to
/// the same area or volume, whatever the density field: a change is the
/// density losing track of the particle arrangement, which makes the
/// pressure wrong by about c0² ρ times it. Measured at every output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VolumeClosure {
    /// Σ m/ρ at t = 0 (m² in 2D, m³ in 3D).
    pub start: f64,
    /// The relative change Σ m/ρ / start − 1 of largest magnitude over the
    /// outputs, and the time of that output.
    pub worst: (f64, f64),
    /// The relative change at the last output.
    pub end: f64,
}

/// Beyond this relative volume change the run summary warns (1%: the
/// weakly compressible model's own density variation at c0 = 10 U).
pub const VOLUME_DRIFT_WARN: f64 = 0.01;

/// Σ m/ρ over the fluid of `f`, summed in index order.
fn fluid_volume<V: Vector>(f: &Fields<V>) -> f64 {
    let n = f.n_fluid;
    f.mass[..n]
        .iter()
        .zip(&f.rho[..n])
        .map(|(m, r)| m / r)
        .sum()
}

impl VolumeClosure {
    fn new(start: f64) -> Self {
        VolumeClosure {
            start,
            worst: (0.0, 0.0),
            end: 0.0,
        }
    }

    fn update(&mut self, volume: f64, time: f64) {
        let d = if self.start > 0.0 {
            volume / self.start - 1.0
        } else {
            0.0
        };
        if d.abs() > self.worst.0.abs() {
            self.worst = (d, time);
        }
        self.end = d;
    }

    /// The summary line, e.g. `fluid volume Σ m/ρ: +8.92% at the end, worst
    /// +8.92% at t = 6.00 s (fixed where the fluid fills its domain)`, and a
    /// warning line after it when the worst change exceeds
    /// [`VOLUME_DRIFT_WARN`].
    pub fn lines(&self) -> Vec<String> {
        let mut out = vec![format!(
            "fluid volume Σ m/ρ: {:+.2}% at the end, worst {:+.2}% at t = {:.2} s (fixed where the fluid fills its domain)",
            100.0 * self.end,
            100.0 * self.worst.0,
            self.worst.1
        )];
        if self.worst.0.abs() > VOLUME_DRIFT_WARN {
            out.push(format!(
                "warning: the particles' volumes m/ρ changed by {:+.1}% in all (beyond {:.0}%): the density \
                 drifted from the particle arrangement, and the pressure with it by about that fraction \
                 of ρ0c0² on average (dual time stepping's frozen pairs drift where the fluid is strongly compressed; \
                 `[time] pair_geometry = \"moving\"` does not: docs/fig1/re100_w20_open/README.md)",
                100.0 * self.worst.0,
                100.0 * VOLUME_DRIFT_WARN
            ));
        }
        out
    }
}

impl RunSummary {
    /// The line that accounts for the fluid count of a run whose count
    /// changed (splitting, inflow/outflow), `None` otherwise, e.g.
    /// `fluid particles: 1200 at start + 3 × 10 splits + 512 injected − 508
    /// deleted = 1234 at end`.
    pub fn count_line(&self) -> Option<String> {
        let c = &self.counts;
        if *c == stages::ParticleCounts::default() {
            return None;
        }
        Some(format!(
            "fluid particles: {} at start + {} × {} splits + {} injected − {} deleted = {} at end",
            self.fluid_particles_start,
            (1u64 << self.dim) - 1,
            c.splits,
            c.injected,
            c.deleted,
            self.fluid_particles
        ))
    }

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
    pub(crate) solids: Vec<SolidGeom<V>>,
    /// The prescribed laws of moving solids (`None`: every solid fixed).
    bodies: Option<std::sync::Arc<stages::BodyTable<V>>>,
    stepper: Box<dyn Stepper<V>>,
    /// Simulation time (s).
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Last time step (s).
    pub dt: f64,
    frames: u64,
    /// Reorder particles along the Morton curve every this many steps.
    pub reorder_every: u64,
    /// Per-stage wall times.
    pub timers: StageTimers,
    /// Called with the step count and every body's state at each output
    /// (t = 0, step 0, included) when set; scenes without a sink never
    /// compute body forces.
    pub body_sink: Option<BodySink>,
    /// Fluid particles at the start.
    pub fluid_start: usize,
    /// The scene's probes (`None`: it has none).
    probes: Option<crate::probes::ProbeSampler>,
    /// The volume closure of a filled domain (`None` with a free surface).
    volume: Option<VolumeClosure>,
    /// Called with the probe values of every instant at which a probe is due
    /// (step, time, values); without a sink the probes are not sampled.
    pub probe_sink: Option<ProbeSink>,
}

/// Receiver of the body states at each output: `(step, states)`, the step
/// being the one of the frame written at the same output
/// ([`FrameView::step`]).
pub type BodySink = Box<dyn FnMut(u64, &[sph_wire::BodyState]) -> Result<(), SinkWriteError>>;

/// Receiver of the probe values of one instant: (step, time, values).
pub type ProbeSink =
    Box<dyn FnMut(u64, f64, &[sph_wire::ProbeRecord]) -> Result<(), SinkWriteError>>;

impl<V: Vector> Simulation<V> {
    /// Build a simulation from a validated scene whose `dim` equals `V::DIM`:
    /// constants, particles, then the scene's stepper (its pipeline assembled
    /// from the effects it names).
    pub fn new(scene: Scene) -> Self {
        assert_eq!(
            scene.dim,
            V::DIM,
            "scene dimension and solver dimension differ"
        );
        let ctx = crate::setup::constants::<V>(&scene);
        let solids: Vec<SolidGeom<V>> = scene
            .solids
            .iter()
            .map(|s| SolidGeom::from_shape(&s.shape))
            .collect();
        let fields = crate::setup::initial_fields(&scene, &ctx, &solids);
        let stepper = stepper::for_scene(&scene, &ctx, !fields.ghosts.is_empty());
        let timers = StageTimers::new(&stepper.timer_names());
        // One table for the stages and the body states: free bodies' states
        // live in it.
        let bodies = stepper
            .bodies()
            .or_else(|| stages::BodyTable::<V>::from_scene(&scene));
        if let Some(b) = &bodies {
            b.capture(&fields.ghosts);
        }
        let mut sim = Simulation {
            scene,
            ctx,
            fields,
            solids,
            bodies,
            stepper,
            time: 0.0,
            step: 0,
            dt: 0.0,
            frames: 0,
            reorder_every: 25,
            timers,
            body_sink: None,
            fluid_start: 0,
            probes: None,
            probe_sink: None,
            volume: None,
        };
        sim.probes = crate::probes::ProbeSampler::from_scene(&sim.scene);
        sim.fluid_start = sim.fields.n_fluid;
        if sim.scene.kind == sph_scene::SceneKind::Sph && sim.scene.fluid_fills_domain() {
            sim.volume = Some(VolumeClosure::new(fluid_volume(&sim.fields)));
        }
        if sim.stepper.reorders() {
            sim.reorder();
        }
        sim
    }

    /// The particles split, injected and deleted so far: the fluid count is
    /// `counts.expected_fluid(fluid_start, D)`.
    pub fn particle_counts(&self) -> stages::ParticleCounts {
        self.stepper.particle_counts()
    }

    /// Names of the stages in the pipeline, in order (for tests and the run
    /// report: an effect the scene does not name is not listed).
    pub fn stage_names(&self) -> Vec<&'static str> {
        self.stepper.stage_names()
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

    /// The time step for the next step (s).
    pub fn next_dt(&self) -> f64 {
        self.stepper.next_dt(&self.fields, &self.ctx)
    }

    /// Advance one step of length `dt`. On a non-finite state the error names
    /// the stage that produced it; time and step count stay at the step's
    /// start.
    pub fn step_by(&mut self, dt: f64) -> Result<(), RunError> {
        self.dt = dt;
        let cx = StepCtx {
            time: self.time,
            dt,
            step: self.step + 1,
            consts: &self.ctx,
            solids: &self.solids,
        };
        // The whole step runs on one of rayon's workers: its many short
        // parallel passes then fork from inside the pool instead of each
        // waking the pool from this thread and sleeping on the result (a
        // futex round trip per pass, 18% of a 1-thread dual run).
        let (stepper, fields, timers) = (&mut self.stepper, &mut self.fields, &mut self.timers);
        rayon::scope(|_| stepper.step(fields, &cx, timers))?;
        self.time += dt;
        self.step += 1;
        if self.stepper.reorders() && self.reorder_every > 0 && self.step % self.reorder_every == 0
        {
            self.reorder();
        }
        Ok(())
    }

    /// The moving and free bodies of the run (`None`: every solid fixed).
    pub fn bodies(&self) -> Option<&std::sync::Arc<stages::BodyTable<V>>> {
        self.bodies.as_ref()
    }

    /// True when the scene has a body (a solid other than a container or a
    /// plane): [`Simulation::body_states`] then has something to report.
    pub fn has_bodies(&self) -> bool {
        self.scene.has_bodies()
    }

    /// The pose, velocity and fluid force of every body at the current time
    /// (see [`crate::bodies`]). Works on a copy of the store (ghosts placed and
    /// updated at the current state), so the run itself is not touched.
    pub fn body_states(&self) -> Vec<sph_wire::BodyState> {
        crate::bodies::body_states(
            &self.scene,
            &self.ctx,
            &self.fields,
            self.bodies.as_deref(),
            self.time,
        )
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
            dx: self.ctx.dx,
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

    /// Sample the probes due now into the probe sink (nothing without
    /// probes or without a sink).
    fn sample_probes(&mut self) -> Result<(), RunError> {
        let (Some(p), Some(sink)) = (self.probes.as_mut(), self.probe_sink.as_mut()) else {
            return Ok(());
        };
        let t0 = Instant::now();
        let values = p.sample(
            &self.scene,
            &self.ctx,
            &self.fields,
            self.bodies.as_deref(),
            self.time,
        );
        if !values.is_empty() {
            sink(self.step, self.time, &values)?;
        }
        self.timers.add("probes", t0.elapsed());
        Ok(())
    }

    fn emit(&mut self, sinks: &mut [&mut dyn FrameSink<V>]) -> Result<(), RunError> {
        if let Some(c) = self.volume.as_mut() {
            c.update(fluid_volume(&self.fields), self.time);
        }
        if self.body_sink.is_some() {
            let states = self.body_states();
            if let Some(sink) = self.body_sink.as_mut() {
                sink(self.step, &states)?;
            }
        }
        let frame = self.frame();
        for s in sinks.iter_mut() {
            s.write(&frame)?;
        }
        self.frames += 1;
        if self.scene.open_boundary.is_some() {
            // A reference reset is flagged in the first frame after it only.
            let clear = !sph_core::frame::flags::REF_RESET;
            crate::driver::par_for_each(&mut self.fields.flags[..], |_, b| *b &= clear);
        }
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
            self.sample_probes()?;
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
                self.sample_probes()?;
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
            fluid_particles_start: self.fluid_start,
            dim: V::DIM,
            counts: self.particle_counts(),
            timers: self.timers.clone(),
            sub_steps: self.stepper.sub_steps(),
            volume: self.volume,
        })
    }
}
