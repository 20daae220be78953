//! The MPI side of the prototype: rsmpi's world communicator as the solver
//! driver's [`Partition`].

use mpi::datatype::PartitionMut;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;
use sph_solver::driver::{chunk, set_partition, Partition};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// Values per rank in [`World::all_values`].
pub const REPORT: usize = 6;

/// Why MPI could not be used.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// MPI_Init_thread failed or MPI was initialised already.
    #[error("MPI could not be initialised (run under mpirun, or MPI was initialised already)")]
    Init,
    /// The library cannot take calls from a worker thread.
    #[error("the MPI library gives thread level {0:?}; the solver's gathers run on a worker thread and need Serialized")]
    Threading(mpi::Threading),
}

/// The MPI environment of this process; MPI is finalised when it drops.
pub struct World {
    universe: mpi::environment::Universe,
}

/// Gathers done and bytes received by this rank.
#[derive(Debug, Default)]
pub struct Stats {
    gathers: AtomicU64,
    bytes: AtomicU64,
}

impl Stats {
    /// (gathers, bytes received from the other ranks).
    pub fn totals(&self) -> (u64, u64) {
        (
            self.gathers.load(Ordering::Relaxed),
            self.bytes.load(Ordering::Relaxed),
        )
    }
}

impl World {
    /// Initialise MPI with calls allowed from one thread at a time.
    pub fn init() -> Result<Self, WorldError> {
        let (universe, level) =
            mpi::initialize_with_threading(mpi::Threading::Serialized).ok_or(WorldError::Init)?;
        if level < mpi::Threading::Serialized {
            return Err(WorldError::Threading(level));
        }
        Ok(World { universe })
    }

    /// This process's rank.
    pub fn rank(&self) -> usize {
        self.universe.world().rank() as usize
    }

    /// The number of ranks.
    pub fn size(&self) -> usize {
        self.universe.world().size() as usize
    }

    /// Every rank's `values`, in rank order, on every rank (one line of
    /// report each, printed by rank 0: the ranks' own stderr lines may
    /// interleave under mpirun).
    pub fn all_values(&self, values: [u64; REPORT]) -> Vec<[u64; REPORT]> {
        let comm = self.universe.world();
        let mut all = vec![0u64; REPORT * comm.size() as usize];
        comm.all_gather_into(&values[..], &mut all[..]);
        all.chunks(REPORT)
            .map(|c| {
                let mut v = [0u64; REPORT];
                v.copy_from_slice(c);
                v
            })
            .collect()
    }

    /// Split the solver's loops over the ranks from now on (nothing to do
    /// on one rank); returns the gather counters.
    pub fn install(&self) -> Arc<Stats> {
        let stats = Arc::new(Stats::default());
        let comm = self.universe.world();
        let (rank, size) = (comm.rank() as usize, comm.size() as usize);
        if size > 1 {
            let p = MpiPartition {
                comm,
                rank,
                size,
                stats: stats.clone(),
                busy: AtomicBool::new(false),
            };
            if set_partition(Box::new(p)).is_err() {
                // A partition is installed already: this process's loops are
                // split, and the new counters stay at zero.
                eprintln!("solver-mpi: a partition was installed already");
            }
        }
        stats
    }
}

struct MpiPartition {
    comm: SimpleCommunicator,
    rank: usize,
    size: usize,
    stats: Arc<Stats>,
    busy: AtomicBool,
}

// SAFETY: MPI was initialised with `Threading::Serialized`, so any thread may
// call it as long as no two do at once. The driver gathers from the thread
// that runs the step, never from inside a kernel, and `busy` turns a
// concurrent call (a programming error) into a panic before MPI is entered.
unsafe impl Send for MpiPartition {}
unsafe impl Sync for MpiPartition {}

impl Partition for MpiPartition {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.size
    }
    fn all_gather(&self, buf: &mut [u8], n: usize, elem: usize) {
        assert!(
            !self.busy.swap(true, Ordering::Acquire),
            "two gathers at once: a parallel loop was started from inside a kernel"
        );
        let count = |k: usize| {
            Count::try_from(k * elem).unwrap_or_else(|_| {
                panic!("a loop of {n} elements of {elem} B exceeds MPI's 2 GiB count per gather")
            })
        };
        let counts: Vec<Count> = (0..self.size)
            .map(|r| count(chunk(n, r, self.size).len()))
            .collect();
        let displs: Vec<Count> = (0..self.size)
            .map(|r| count(chunk(n, r, self.size).start))
            .collect();
        let own = chunk(n, self.rank, self.size);
        let send = buf[own.start * elem..own.end * elem].to_vec();
        {
            let mut part = PartitionMut::new(&mut buf[..], counts, displs);
            self.comm.all_gather_varcount_into(&send[..], &mut part);
        }
        self.stats.gathers.fetch_add(1, Ordering::Relaxed);
        self.stats
            .bytes
            .fetch_add(((n - own.len()) * elem) as u64, Ordering::Relaxed);
        self.busy.store(false, Ordering::Release);
    }
}
