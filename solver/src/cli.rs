//! The `solver` command: run a scene standalone (progress bar, per-stage time
//! breakdown) or as the publishing process of a co-simulation.

use crate::scene::Scene;
use crate::sim::{Progress, RunSummary, Simulation};
use clap::{Args, Parser, Subcommand};
use glam::{DVec2, DVec3};
use sph_core::{FrameSink, Vector};
use std::path::{Path, PathBuf};
use std::time::Duration;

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
    /// Seconds to wait in the ready handshake for the subscribers of each
    /// published stream (`launch --serve` waits for the other host).
    #[arg(long, default_value_t = 30.0, value_name = "SECONDS")]
    pub ipc_ready_timeout: f64,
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
    /// Write every body's pose, velocity, force and torque at each output to
    /// this CSV file (refused if it exists: a recording is never overwritten).
    #[arg(long)]
    pub bodies_csv: Option<PathBuf>,
    /// With `--ipc-prefix` and a scene with a body: also publish every
    /// body's state at each output on the bodies service, waiting for this
    /// many subscribers (launch passes 1, the recorder). 0: not published.
    #[arg(long, default_value_t = 0)]
    pub ipc_body_subscribers: usize,
    /// Write each `[[probe]]`'s samples to `DIR/<name>.csv` (the directory is
    /// created if needed; an existing CSV is refused, never overwritten).
    #[arg(long, value_name = "DIR")]
    pub probes_csv: Option<PathBuf>,
    /// With `--ipc-prefix` and a scene with probes: also publish the probe
    /// samples on the probes service, waiting for this many subscribers
    /// (launch passes 1, the recorder). 0: not published.
    #[arg(long, default_value_t = 0)]
    pub ipc_probe_subscribers: usize,
    /// With `--ipc-prefix` and a scene whose particle set changes
    /// (`[open-boundary]` or `[splitting]`): also publish the run's particle
    /// counts once at its end on the counts service, waiting for this many
    /// subscribers (launch passes 1, the recorder). 0: not published.
    #[arg(long, default_value_t = 0)]
    pub ipc_count_subscribers: usize,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Benchmark particle-steps per second on the standard cases.
    Bench(crate::bench::BenchArgs),
    /// Measure, from a run's own frames, the halo a distributed solver would
    /// exchange (slabs and space-filling-curve chunks over 2–64 ranks), the
    /// particles that change rank, and the communication-to-computation
    /// ratio per step over a 10 and a 100 Gb/s link (docs/scale-out.md).
    Halo(crate::decompose::HaloArgs),
}

/// Entry point of the `solver` binary.
pub fn main_with(cli: Cli) -> anyhow::Result<()> {
    if let Some(t) = cli.run.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()?;
    }
    match &cli.command {
        Some(Command::Bench(b)) => return crate::bench::run(b),
        Some(Command::Halo(a)) => {
            print!("{}", crate::decompose::report(a)?);
            return Ok(());
        }
        None => {}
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
    let done = sph_wire::messages::Message::SolverDone(sph_wire::messages::SolverDone {
        fluid_particles: summary.fluid_particles as u64,
        ghost_particles: summary.ghost_particles as u64,
        steps: summary.steps,
        frames: summary.frames,
        wall_s: summary.wall,
        particle_steps_per_s: summary.particle_steps_per_second(),
        fluid_particles_start: summary.fluid_particles_start as u64,
        splits: summary.counts.splits,
        injected: summary.counts.injected,
        deleted: summary.counts.deleted,
        volume_drift_worst: summary.volume.map(|v| v.worst.0),
    });
    if let Some(k) = summary.sub_steps {
        eprintln!(
            "{k} acoustic sub-steps, {:.2} per step",
            k as f64 / summary.steps.max(1) as f64
        );
    }
    if let Some(line) = summary.count_line() {
        eprintln!("{line}");
    }
    for line in summary.volume.iter().flat_map(|v| v.lines()) {
        eprintln!("{line}");
    }
    eprintln!("{}", done.line());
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
    if !(args.ipc_ready_timeout.is_finite() && args.ipc_ready_timeout >= 0.0) {
        anyhow::bail!(
            "--ipc-ready-timeout {}: give a number of seconds, 0 or more",
            args.ipc_ready_timeout
        );
    }
    let ready_timeout = Duration::from_secs_f64(args.ipc_ready_timeout);
    let mut publisher = match &args.ipc_prefix {
        Some(prefix) => Some(sph_wire::ShmFrameSink::create(&sph_wire::PublishOptions {
            prefix: prefix.clone(),
            expected_subscribers: args.ipc_subscribers,
            run_id: args.run_id,
            scene_hash: scene_hash(text),
            ready_timeout: ready_timeout,
        })?),
        None => None,
    };
    let mut sinks: Vec<&mut dyn FrameSink<V>> = Vec::new();
    if let Some(p) = publisher.as_mut() {
        sinks.push(p);
    }
    let csv = match &args.bodies_csv {
        Some(path) => Some(bodies_csv_sink(path)?),
        None => None,
    };
    let body_pub = match (&args.ipc_prefix, args.ipc_body_subscribers) {
        (Some(prefix), n) if n > 0 && sim.scene.has_bodies() => Some(std::rc::Rc::new(
            std::cell::RefCell::new(sph_wire::BodyPublisher::create(
                prefix,
                n,
                args.run_id,
                scene_hash(text),
                V::DIM as u32,
                ready_timeout,
            )?),
        )),
        _ => None,
    };
    if csv.is_some() || body_pub.is_some() {
        let publ = body_pub.clone();
        let publish = publ.map(|p| {
            move |index: u64, step: u64, states: &[sph_wire::BodyState]| {
                p.borrow_mut()
                    .publish(index, step, states)
                    .map_err(|e| sph_core::SinkWriteError {
                        sink: "shm bodies".into(),
                        message: e.to_string(),
                    })
            }
        });
        sim.body_sink = Some(body_output(csv, publish));
    }
    let probe_pub = match (&args.ipc_prefix, args.ipc_probe_subscribers) {
        (Some(prefix), n) if n > 0 && !sim.scene.probes.is_empty() => {
            let base = sph_wire::FrameHeader {
                run_id: args.run_id,
                scene_hash: scene_hash(text),
                dim: V::DIM as u32,
                h: sim.ctx.kernel.h,
                dx: sim.ctx.dx,
                ..Default::default()
            };
            Some(std::rc::Rc::new(std::cell::RefCell::new(
                sph_wire::ProbePublisher::create(prefix, n, base, ready_timeout)?,
            )))
        }
        _ => None,
    };
    let mut probe_csv = match &args.probes_csv {
        Some(dir) => Some(probes_csv_sink(dir, &sim.scene)?),
        None => None,
    };
    if probe_csv.is_some() || probe_pub.is_some() {
        let publ = probe_pub.clone();
        sim.probe_sink = Some(Box::new(
            move |step: u64, time: f64, values: &[sph_wire::ProbeRecord]| {
                if let Some(c) = probe_csv.as_mut() {
                    c(step, time, values)?;
                }
                if let Some(p) = &publ {
                    p.borrow_mut().publish(step, time, values).map_err(|e| {
                        sph_core::SinkWriteError {
                            sink: "shm probes".into(),
                            message: e.to_string(),
                        }
                    })?;
                }
                Ok(())
            },
        ));
    }
    let changes = sim.scene.open_boundary.is_some() || sim.scene.splitting.is_some();
    let mut count_pub = match (&args.ipc_prefix, args.ipc_count_subscribers) {
        (Some(prefix), n) if n > 0 && changes => {
            let base = sph_wire::FrameHeader {
                run_id: args.run_id,
                scene_hash: scene_hash(text),
                dim: V::DIM as u32,
                ..Default::default()
            };
            Some(sph_wire::CountsPublisher::create(
                prefix,
                n,
                base,
                ready_timeout,
            )?)
        }
        _ => None,
    };
    let mut bar = ProgressLine::new(args.quiet);
    let result = sim.run(&mut sinks, &mut |p| bar.update(p));
    bar.finish();
    if let Some(p) = count_pub.as_mut() {
        match &result {
            Ok(s) => p.publish_and_end(
                (s.steps, sim.time),
                sph_wire::CountsRecord {
                    fluid_start: s.fluid_particles_start as u64,
                    splits: s.counts.splits,
                    injected: s.counts.injected,
                    deleted: s.counts.deleted,
                    fluid_end: s.fluid_particles as u64,
                },
                false,
            )?,
            Err(_) => p.end(true)?,
        }
    }
    if let Some(p) = &body_pub {
        p.borrow_mut().end(result.is_err())?;
    }
    if let Some(p) = &probe_pub {
        p.borrow_mut().end(result.is_err())?;
    }
    Ok(result?)
}

/// A probe sink writing each probe's samples to `dir/<name>.csv` (columns of
/// [`sph_wire::probes::csv_header`]); every file must be new.
fn probes_csv_sink(dir: &Path, scene: &Scene) -> anyhow::Result<crate::sim::ProbeSink> {
    use anyhow::Context;
    use std::io::Write;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create the probes directory", dir.display()))?;
    let layouts = scene.probe_layouts();
    let mut files = Vec::new();
    for (name, cols) in &layouts {
        let path = dir.join(format!("{name}.csv"));
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .with_context(|| {
                format!(
                    "{}: cannot create the probe CSV (it must not exist)",
                    path.display()
                )
            })?;
        let mut w = std::io::BufWriter::new(file);
        writeln!(w, "{}", sph_wire::probes::csv_header(cols))?;
        files.push((path.display().to_string(), w));
    }
    let widths: Vec<usize> = layouts
        .iter()
        .map(|(_, c)| c.iter().map(|(_, l)| l).sum())
        .collect();
    Ok(Box::new(move |step, time, values| {
        let rows =
            sph_wire::probes::group(values, &widths).map_err(|r| sph_core::SinkWriteError {
                sink: "probes CSV".into(),
                message: format!("record outside the scene's probes: {r:?}"),
            })?;
        for ((name, w), row) in files.iter_mut().zip(rows) {
            let Some(row) = row else { continue };
            writeln!(w, "{}", sph_wire::probes::csv_row(time, step, &row))
                .and_then(|_| w.flush())
                .map_err(|e| sph_core::SinkWriteError {
                    sink: name.clone(),
                    message: e.to_string(),
                })?;
        }
        Ok(())
    }))
}

/// The run's body sink: each output's states to the CSV writer `csv` (if
/// any) and to `publish(index, step, states)` (if any), with the output's
/// index (0 at t = 0) and the solver step of the frame written with it.
pub fn body_output<P>(
    mut csv: Option<crate::sim::BodySink>,
    mut publish: Option<P>,
) -> crate::sim::BodySink
where
    P: FnMut(u64, u64, &[sph_wire::BodyState]) -> Result<(), sph_core::SinkWriteError> + 'static,
{
    let mut index = 0u64;
    Box::new(move |step: u64, states: &[sph_wire::BodyState]| {
        if let Some(c) = csv.as_mut() {
            c(step, states)?;
        }
        if let Some(p) = publish.as_mut() {
            p(index, step, states)?;
        }
        index += 1;
        Ok(())
    })
}

/// A body sink appending [`sph_wire::BodyState`] rows to a new CSV file.
fn bodies_csv_sink(path: &Path) -> anyhow::Result<crate::sim::BodySink> {
    use anyhow::Context;
    use std::io::Write;
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .with_context(|| {
            format!(
                "{}: cannot create the bodies CSV (it must not exist)",
                path.display()
            )
        })?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "{}", sph_wire::BODY_CSV_HEADER)?;
    let name = path.display().to_string();
    Ok(Box::new(move |_step, states: &[sph_wire::BodyState]| {
        let res = states
            .iter()
            .try_for_each(|s| writeln!(w, "{}", s.csv_row()))
            .and_then(|_| w.flush());
        res.map_err(|e| sph_core::SinkWriteError {
            sink: name.clone(),
            message: e.to_string(),
        })
    }))
}

/// The progress bar of a standalone run: the shared [`sph_wire::progress`]
/// bar fed from the solver's [`Progress`] callback.
pub struct ProgressLine {
    bar: sph_wire::progress::ProgressBar,
}

impl ProgressLine {
    /// A new progress line; `quiet` prints a plain line every 5 s instead
    /// of redrawing (as it does anyway when stderr is not a terminal).
    pub fn new(quiet: bool) -> Self {
        use std::io::IsTerminal;
        let tty = !quiet && std::io::stderr().is_terminal();
        ProgressLine {
            bar: sph_wire::progress::ProgressBar::new(tty),
        }
    }

    /// Redraw when due (and at the end time).
    pub fn update(&mut self, p: &Progress) {
        let st = sph_wire::progress::ProgressState {
            time: p.time,
            end: p.end,
            step: p.step,
            frames: p.frames,
            ftle: None,
        };
        self.bar.draw(&st, p.time >= p.end);
    }

    /// End the line.
    pub fn finish(&mut self) {
        self.bar.finish();
    }
}

/// Load a scene file (convenience for tests and tools).
pub fn load_scene(path: &Path) -> Result<Scene, crate::scene::SceneLoadError> {
    Scene::load(path)
}

#[cfg(test)]
mod tests {
    use glam::DVec2;
    use std::sync::{Arc, Mutex};

    /// The body states of each output are published with the output's index
    /// and the solver step of the frame written at that output (the header's
    /// `step` was 0 at every output before: this test then fails at the
    /// first output after t = 0).
    #[test]
    fn published_body_outputs_carry_the_frame_step() {
        let mut scene = crate::scene::Scene::parse(
            sph_scene::shipped::TOWED_CYLINDER_2D,
            std::path::Path::new("towed_cylinder_2d.toml"),
        )
        .expect("shipped scene");
        scene.time.end = 0.5;
        let got: Arc<Mutex<Vec<(u64, u64, f64)>>> = Arc::default();
        let g2 = got.clone();
        let publish = move |index: u64, step: u64, s: &[sph_wire::BodyState]| {
            g2.lock().unwrap().push((index, step, s[0].time));
            Ok(())
        };
        let mut sim = crate::Simulation::<DVec2>::new(scene);
        sim.body_sink = Some(super::body_output(None, Some(publish)));
        let mut frames = Vec::new();
        struct Steps<'a>(&'a mut Vec<(u64, u64, f64)>);
        impl sph_core::FrameSink<DVec2> for Steps<'_> {
            fn write(
                &mut self,
                f: &sph_core::FrameView<'_, DVec2>,
            ) -> Result<(), sph_core::SinkWriteError> {
                self.0.push((f.index, f.step, f.time));
                Ok(())
            }
        }
        let mut sink = Steps(&mut frames);
        sim.run(&mut [&mut sink], &mut |_| {}).expect("run");
        let got = got.lock().unwrap();
        assert_eq!(*got, frames, "(index, step, time) of bodies and frames");
        assert!(
            frames.len() >= 3 && frames.last().unwrap().1 > 0,
            "{frames:?}"
        );
    }

    #[test]
    fn a_sink_error_is_printed_once_in_the_error_chain() {
        let e = crate::sim::RunError::from(sph_core::SinkWriteError {
            sink: "shm".into(),
            message: "interrupted by SIGINT/SIGTERM".into(),
        });
        let text = format!("{:#}", anyhow::Error::from(e));
        assert_eq!(text, "output: shm: interrupted by SIGINT/SIGTERM");
    }
}
