//! `mpirun -np 2 solver-mpi SCENE.toml --dump run.bin`: the solver split over
//! MPI ranks (issue 19's prototype; see the `sph_mpi` crate's docs).
use clap::Parser;
use std::path::PathBuf;

/// Run a scene with every long per-particle loop split over the MPI ranks.
#[derive(Parser, Debug)]
#[command(name = "solver-mpi", version)]
struct Args {
    /// Scene file (TOML), as for `solver`.
    scene: PathBuf,
    /// End time (s), in place of the scene's.
    #[arg(long)]
    end: Option<f64>,
    /// Write every frame's state here (rank 0; the file must not exist).
    #[arg(long)]
    dump: Option<PathBuf>,
    /// Worker threads per rank (default: rayon's choice).
    #[arg(long)]
    threads: Option<usize>,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(feature = "mpi")]
fn run(a: Args) -> anyhow::Result<()> {
    if let Some(t) = a.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()?;
    }
    let world = sph_mpi::world::World::init()?;
    let (rank, size) = (world.rank(), world.size());
    // Load and check on every rank: each holds the whole store.
    let scene = sph_mpi::load(&a.scene, a.end)?;
    let stats = world.install();
    let dump = a.dump.as_deref().filter(|_| rank == 0);
    let o = sph_mpi::run(scene, dump)?;
    let (gathers, bytes) = stats.totals();
    eprintln!(
        "solver-mpi: rank {rank} of {size}: {} fluid particles, {} steps, {} frames in {:.2} s; {gathers} gathers, {:.1} MB received",
        o.fluid,
        o.steps,
        o.frames,
        o.wall,
        bytes as f64 / 1e6
    );
    Ok(())
}

#[cfg(not(feature = "mpi"))]
fn run(_: Args) -> anyhow::Result<()> {
    anyhow::bail!(
        "solver-mpi was built without MPI. Install OpenMPI (Debian: apt-get install openmpi-bin \
         libopenmpi-dev libclang-dev) and build it with `cargo build --release -p sph-mpi --features mpi`"
    )
}
