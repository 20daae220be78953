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
    let mine = [
        o.fluid as u64,
        o.steps,
        o.frames,
        o.wall.to_bits(),
        gathers,
        bytes,
    ];
    // One line per rank, all from rank 0, so that they cannot interleave.
    let all = world.all_values(mine);
    if rank == 0 {
        for (r, v) in all.iter().enumerate() {
            eprintln!(
                "solver-mpi: rank {r} of {size}: {} fluid particles, {} steps, {} frames in {:.2} s; {} gathers, {:.1} MB received",
                v[0],
                v[1],
                v[2],
                f64::from_bits(v[3]),
                v[4],
                v[5] as f64 / 1e6
            );
        }
    }
    Ok(())
}

#[cfg(not(feature = "mpi"))]
fn run(_: Args) -> anyhow::Result<()> {
    anyhow::bail!(
        "solver-mpi was built without MPI. Install OpenMPI (Debian: apt-get install openmpi-bin \
         libopenmpi-dev libclang-dev) and build it with `cargo build --release -p sph-mpi --features mpi`"
    )
}
