//! The `solver` command: run a scene standalone (progress bar, per-stage time
//! breakdown) or as the publishing process of a co-simulation.

use crate::scene::Scene;
use crate::sim::{Progress, RunSummary, Simulation};
use clap::{Args, Parser, Subcommand};
use glam::{DVec2, DVec3};
use sph_core::{FrameSink, Vector};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// δ-SPH solver of sph-lcs.
#[derive(Debug, Parser)]
#[command(name = "solver", version, about)]
pub struct Cli {
    /// Scene file (TOML), see scene/scenes/.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    /// Run options.
    pub run: RunArgs,
    /// Subcommands (benchmarks).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Options of a run.
#[derive(Debug, Args, Clone)]
pub struct RunArgs {
    /// Publish frames over iceoryx2 shared memory under this per-run prefix.
    #[arg(long)]
    pub ipc_prefix: Option<String>,
    /// Subscribers to wait for (ready handshake) before the first frame.
    #[arg(long, default_value_t = 0)]
    pub ipc_subscribers: usize,
    /// Run id written into every published frame header.
    #[arg(long, default_value_t = 0)]
    pub run_id: u64,
    /// Rayon worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar (machine-readable progress lines on stderr instead).
    #[arg(long)]
    pub quiet: bool,
    /// Override the scene's end time (s).
    #[arg(long)]
    pub end: Option<f64>,
    /// Run even when the scene's estimated memory exceeds this machine's
    /// available memory, or its frames exceed 1 TB (see sph-scene's preflight).
    #[arg(long)]
    pub allow_large: bool,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Benchmark particle-steps per second on the standard cases.
    Bench(crate::bench::BenchArgs),
}

/// Entry point of the `solver` binary.
pub fn main_with(cli: Cli) -> anyhow::Result<()> {
    if let Some(t) = cli.run.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()?;
    }
    if let Some(Command::Bench(b)) = &cli.command {
        return crate::bench::run(b);
    }
    let Some(path) = cli.scene.as_deref() else {
        anyhow::bail!("no scene file given; try `solver scene/scenes/dam_break_2d.toml`");
    };
    let text = sph_scene::read_scene_text(path)?;
    let mut scene = Scene::parse(&text, path)?;
    if let Some(end) = cli.run.end {
        scene.time.end = end;
    }
    // Size and sanity checks before anything is allocated (issue 12).
    let preflight = scene.preflight(path, cli.run.allow_large)?;
    for w in &preflight.warnings {
        eprintln!("solver: warning: {}: {w}", path.display());
    }
    let summary = match scene.dim {
        2 => run_dim::<DVec2>(scene, &text, &cli.run)?,
        _ => run_dim::<DVec3>(scene, &text, &cli.run)?,
    };
    eprintln!();
    eprintln!(
        "{} fluid + {} ghost particles, {} steps, {} frames in {:.2} s: {:.3e} particle-steps/s",
        summary.fluid_particles,
        summary.ghost_particles,
        summary.steps,
        summary.frames,
        summary.wall,
        summary.particle_steps_per_second()
    );
    eprint!("{}", summary.timers.table());
    Ok(())
}

/// FNV-1a hash of the scene text (the wire header's scene hash).
pub fn scene_hash(text: &str) -> u64 {
    text.bytes().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

fn run_dim<V: Vector>(scene: Scene, text: &str, args: &RunArgs) -> anyhow::Result<RunSummary> {
    let name = scene.name.clone();
    let mut sim = Simulation::<V>::new(scene);
    eprintln!(
        "scene `{}`: {}D, {} fluid + {} ghost particles, stages: {}",
        name,
        V::DIM,
        sim.fields.n_fluid,
        sim.fields.ghosts.len(),
        sim.stage_names().join(" → ")
    );
    let mut publisher = match &args.ipc_prefix {
        Some(prefix) => Some(sph_wire::ShmFrameSink::create(&sph_wire::PublishOptions {
            prefix: prefix.clone(),
            expected_subscribers: args.ipc_subscribers,
            run_id: args.run_id,
            scene_hash: scene_hash(text),
            ready_timeout: Duration::from_secs(30),
        })?),
        None => None,
    };
    let mut sinks: Vec<&mut dyn FrameSink<V>> = Vec::new();
    if let Some(p) = publisher.as_mut() {
        sinks.push(p);
    }
    let mut bar = ProgressLine::new(args.quiet);
    let summary = sim.run(&mut sinks, &mut |p| bar.update(p))?;
    bar.finish();
    Ok(summary)
}

/// A one-line progress bar on stderr: sim time, steps/s, ETA.
pub struct ProgressLine {
    start: Instant,
    last: Instant,
    quiet: bool,
    last_step: u64,
}

impl ProgressLine {
    /// A new progress line; `quiet` prints a plain line every 5 s instead.
    pub fn new(quiet: bool) -> Self {
        let now = Instant::now();
        ProgressLine {
            start: now,
            last: now,
            quiet,
            last_step: 0,
        }
    }

    /// Redraw (at most 5 times a second).
    pub fn update(&mut self, p: &Progress) {
        let now = Instant::now();
        let period = if self.quiet { 5.0 } else { 0.2 };
        if (now - self.last).as_secs_f64() < period && p.time < p.end {
            return;
        }
        let wall = (now - self.start).as_secs_f64();
        let rate = (p.step - self.last_step) as f64 / (now - self.last).as_secs_f64().max(1e-9);
        self.last = now;
        self.last_step = p.step;
        let frac = (p.time / p.end).clamp(0.0, 1.0);
        let eta = if frac > 0.0 {
            wall * (1.0 - frac) / frac
        } else {
            f64::NAN
        };
        let width = 30;
        let filled = (frac * width as f64) as usize;
        let bar: String = "#".repeat(filled) + &"-".repeat(width - filled);
        let mut err = std::io::stderr().lock();
        if self.quiet {
            let _ = writeln!(
                err,
                "progress t={:.4} end={} step={} frames={} steps_per_s={:.1} eta_s={:.0}",
                p.time, p.end, p.step, p.frames, rate, eta
            );
        } else {
            let _ = write!(
                err,
                "\r[{bar}] t = {:.4}/{} s  step {}  {:.0} steps/s  frames {}  ETA {}   ",
                p.time,
                p.end,
                p.step,
                rate,
                p.frames,
                fmt_eta(eta)
            );
        }
        let _ = err.flush();
    }

    /// End the line.
    pub fn finish(&mut self) {
        if !self.quiet {
            eprintln!();
        }
    }
}

fn fmt_eta(s: f64) -> String {
    if !s.is_finite() {
        return "--".into();
    }
    let s = s.round() as u64;
    format!("{}:{:02}", s / 60, s % 60)
}

/// Load a scene file (convenience for tests and tools).
pub fn load_scene(path: &Path) -> Result<Scene, crate::scene::SceneLoadError> {
    Scene::load(path)
}
