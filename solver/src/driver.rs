//! The one parallel driver of every per-particle loop: [`par_for_each`] over
//! one or several equally long slices ("lanes"), plus the reductions the
//! solver needs ([`par_any`], [`par_max2`], [`first_where`]).
//!
//! The driver owns rayon and the serial path: below [`SERIAL_BELOW`] elements
//! it runs on the calling thread, where rayon's overhead dominates. Each
//! element is written by exactly one call of the kernel, which sums over its
//! neighbours alone in the grid's fixed order, so results are bitwise
//! identical for any thread count and any split.
//!
//! It also owns the split over processes (issue 19's prototype,
//! `docs/scale-out.md`): with a [`Partition`] installed, every process holds
//! the whole store, runs each long loop's kernel over its own chunk of the
//! index range only (rank r of P: `[r·n/P, (r+1)·n/P)`, a chunk of the Morton
//! order the store is sorted in) and the chunks are then gathered into every
//! process. The rest of a step (neighbour grids, reductions, short loops)
//! runs on every process alike. For the same reason as for threads, every
//! element is then bitwise what one process computes. Without a partition
//! the cost is one load and branch per loop, not per particle.

use rayon::prelude::*;
use std::ops::Range;
use std::sync::OnceLock;

/// Processes that split every long per-particle loop between them (see the
/// module's docs). Every process must call the driver's loops in the same
/// order with the same lengths: the gathers are collective.
pub trait Partition: Send + Sync {
    /// This process's rank, `0..size()`.
    fn rank(&self) -> usize;
    /// The number of processes.
    fn size(&self) -> usize;
    /// Gather: `buf` holds `n` elements of `elem` bytes, and this process
    /// has written its own chunk ([`chunk`] of `n`); on return every chunk
    /// holds its owner's bytes, on every process.
    fn all_gather(&self, buf: &mut [u8], n: usize, elem: usize);
}

static PARTITION: OnceLock<Box<dyn Partition>> = OnceLock::new();

/// Install the split over processes for the rest of this process (once; a
/// second call is refused and returns the partition it was given).
pub fn set_partition(p: Box<dyn Partition>) -> Result<(), Box<dyn Partition>> {
    PARTITION.set(p)
}

/// The installed split over processes, if any with more than one process.
pub fn partition() -> Option<&'static dyn Partition> {
    PARTITION.get().map(|p| &**p).filter(|p| p.size() > 1)
}

/// The chunk of `0..n` that rank `rank` of `size` computes.
pub fn chunk(n: usize, rank: usize, size: usize) -> Range<usize> {
    let size = size.max(1);
    (n * rank / size)..(n * (rank + 1) / size)
}

/// The bytes of a slice of plain values, for a gather.
///
/// # Safety
/// `T` must be plain data (`Copy`, no pointers): every byte is copied to
/// another process's copy of the same array and read back as a `T` there.
unsafe fn bytes_mut<'b, T: Copy>(ptr: *mut T, n: usize) -> &'b mut [u8] {
    std::slice::from_raw_parts_mut(ptr.cast::<u8>(), n * std::mem::size_of::<T>())
}

/// Loops shorter than this run serially.
pub const SERIAL_BELOW: usize = 2048;

/// Smallest chunk one rayon task takes.
pub const MIN_CHUNK: usize = 256;

/// One or several mutable slices of equal length, driven element by element:
/// `&mut [A]`, or a tuple of two to six of them (the kernel then receives a
/// tuple of `&mut` elements).
pub trait Lanes: Send + Sized {
    /// What the kernel receives for one index.
    type Item: Send;
    /// The common length (panics when the slices differ: a programming error).
    fn lanes_len(&self) -> usize;
    /// Run `f(i, item_i)` for every index on this thread.
    fn run_serial<F: Fn(usize, Self::Item)>(self, f: &F);
    /// Run `f(i, item_i)` for every index on rayon's pool.
    fn run_parallel<F: Fn(usize, Self::Item) + Sync + Send>(self, f: &F);
    /// Run `f(i, item_i)` for this process's chunk of the indices, then
    /// gather every lane's chunks from the other processes.
    fn run_partitioned<F: Fn(usize, Self::Item) + Sync + Send>(self, p: &dyn Partition, f: &F);
}

/// Run `f` over `lanes` in this process, serially or in parallel.
#[inline]
fn local_for_each<L: Lanes, F: Fn(usize, L::Item) + Sync + Send>(lanes: L, f: &F) {
    if lanes.lanes_len() < SERIAL_BELOW {
        lanes.run_serial(f);
    } else {
        lanes.run_parallel(f);
    }
}

impl<'a, A: Send + Copy> Lanes for &'a mut [A] {
    type Item = &'a mut A;
    fn lanes_len(&self) -> usize {
        self.len()
    }
    fn run_serial<F: Fn(usize, Self::Item)>(self, f: &F) {
        self.iter_mut().enumerate().for_each(|(i, a)| f(i, a));
    }
    fn run_parallel<F: Fn(usize, Self::Item) + Sync + Send>(self, f: &F) {
        self.par_iter_mut()
            .with_min_len(MIN_CHUNK)
            .enumerate()
            .for_each(|(i, a)| f(i, a));
    }
    fn run_partitioned<F: Fn(usize, Self::Item) + Sync + Send>(self, p: &dyn Partition, f: &F) {
        let n = self.len();
        let r = chunk(n, p.rank(), p.size());
        let ptr = self.as_mut_ptr();
        // SAFETY: `own` and then the gathered bytes are derived from the one
        // borrow `self` gave up, and `own` is the only live reference while
        // the kernel runs. A kernel could smuggle its `&mut A` out through a
        // captured lock; the driver's contract (each call writes its own
        // element, nothing more) rules that out, and no kernel here does.
        // `A` is plain data (`Copy`); every lane type here is free of padding
        // (f64, u32, glam vectors and matrices, and structs of those).
        let own: &'a mut [A] = unsafe { std::slice::from_raw_parts_mut(ptr.add(r.start), r.len()) };
        let off = r.start;
        local_for_each(own, &|i, a| f(i + off, a));
        p.all_gather(unsafe { bytes_mut(ptr, n) }, n, std::mem::size_of::<A>());
    }
}

macro_rules! tuple_lanes {
    ($first:ident $fv:ident $(, $t:ident $v:ident)+) => {
        impl<'a, $first: Send + Copy $(, $t: Send + Copy)+> Lanes for (&'a mut [$first] $(, &'a mut [$t])+) {
            type Item = (&'a mut $first $(, &'a mut $t)+);
            fn lanes_len(&self) -> usize {
                let ($fv $(, $v)+) = self;
                let n = $fv.len();
                $( assert_eq!($v.len(), n, "lanes of unequal length"); )+
                n
            }
            fn run_serial<F: Fn(usize, Self::Item)>(self, f: &F) {
                let ($fv $(, $v)+) = self;
                let mut $fv = $fv.iter_mut();
                $( let mut $v = $v.iter_mut(); )+
                let mut i = 0;
                while let (Some($fv) $(, Some($v))+) = ($fv.next() $(, $v.next())+) {
                    f(i, ($fv $(, $v)+));
                    i += 1;
                }
            }
            fn run_parallel<F: Fn(usize, Self::Item) + Sync + Send>(self, f: &F) {
                let ($fv $(, $v)+) = self;
                ($fv.par_iter_mut() $(, $v.par_iter_mut())+)
                    .into_par_iter()
                    .with_min_len(MIN_CHUNK)
                    .enumerate()
                    .for_each(|(i, item)| f(i, item));
            }
            fn run_partitioned<F: Fn(usize, Self::Item) + Sync + Send>(self, p: &dyn Partition, f: &F) {
                let n = self.lanes_len();
                let r = chunk(n, p.rank(), p.size());
                let ($fv $(, $v)+) = self;
                let $fv = $fv.as_mut_ptr();
                $( let $v = $v.as_mut_ptr(); )+
                // SAFETY: as for one lane, for each lane in turn.
                let own: Self = unsafe {
                    (
                        std::slice::from_raw_parts_mut($fv.add(r.start), r.len())
                        $(, std::slice::from_raw_parts_mut($v.add(r.start), r.len()))+
                    )
                };
                let off = r.start;
                local_for_each(own, &|i, item| f(i + off, item));
                unsafe {
                    p.all_gather(bytes_mut($fv, n), n, std::mem::size_of::<$first>());
                    $( p.all_gather(bytes_mut($v, n), n, std::mem::size_of::<$t>()); )+
                }
            }
        }
    };
}

tuple_lanes!(A a, B b);
tuple_lanes!(A a, B b, C c);
tuple_lanes!(A a, B b, C c, D d);
tuple_lanes!(A a, B b, C c, D d, E e);
tuple_lanes!(A a, B b, C c, D d, E e, G g);

/// Run the per-particle kernel `f(i, item_i)` for every index of `lanes`:
/// in parallel, or serially below [`SERIAL_BELOW`] elements; with a
/// [`Partition`], each process its own chunk, then gathered.
#[inline]
pub fn par_for_each<L: Lanes, F: Fn(usize, L::Item) + Sync + Send>(lanes: L, f: F) {
    match partition() {
        // Short loops stay whole on every process: a gather costs more.
        Some(p) if lanes.lanes_len() >= SERIAL_BELOW => lanes.run_partitioned(p, &f),
        _ => local_for_each(lanes, &f),
    }
}

/// True when `pred(i)` holds for some `i < n`.
pub fn par_any<F: Fn(usize) -> bool + Sync + Send>(n: usize, pred: F) -> bool {
    if n < SERIAL_BELOW {
        (0..n).any(pred)
    } else {
        (0..n).into_par_iter().with_min_len(MIN_CHUNK).any(pred)
    }
}

/// The component-wise maximum of `f(i)` over `i < n`, starting from (0, 0).
/// `f64::max` is commutative and associative, so the result does not depend on
/// the split.
pub fn par_max2<F: Fn(usize) -> (f64, f64) + Sync + Send>(n: usize, f: F) -> (f64, f64) {
    let max2 = |a: (f64, f64), b: (f64, f64)| (a.0.max(b.0), a.1.max(b.1));
    if n < SERIAL_BELOW {
        (0..n).map(f).fold((0.0, 0.0), max2)
    } else {
        (0..n)
            .into_par_iter()
            .with_min_len(MIN_CHUNK)
            .map(f)
            .reduce(|| (0.0, 0.0), max2)
    }
}

/// Below this many elements [`first_where`] scans on the calling thread: the
/// scan is a branch-free fold, cheaper than waking rayon's pool for it.
pub const SCAN_SERIAL_BELOW: usize = 1 << 17;

/// The first (up to `limit`) indices of `v` where `bad` holds, in order; the
/// common all-good case is one branch-free scan (parallel in chunks for very
/// long arrays).
pub fn first_where<T: Sync, F: Fn(&T) -> bool + Sync + Send>(
    v: &[T],
    limit: usize,
    bad: F,
) -> Vec<usize> {
    let any = if v.len() < SCAN_SERIAL_BELOW {
        v.iter().fold(false, |acc, x| acc | bad(x))
    } else {
        v.par_chunks(SCAN_SERIAL_BELOW / 4)
            .map(|c| c.iter().fold(false, |acc, x| acc | bad(x)))
            .reduce(|| false, |a, b| a | b)
    };
    if !any {
        return Vec::new();
    }
    (0..v.len()).filter(|&i| bad(&v[i])).take(limit).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Serial and parallel paths visit every index once with the right
    /// elements, for one lane and for a tuple of lanes.
    #[test]
    fn every_index_is_visited_once_with_its_elements() {
        for n in [0, 5, SERIAL_BELOW - 1, SERIAL_BELOW, 3 * SERIAL_BELOW + 7] {
            let mut a: Vec<usize> = vec![0; n];
            par_for_each(&mut a[..], |i, x| *x += i + 1);
            assert!(a.iter().enumerate().all(|(i, &x)| x == i + 1), "n = {n}");
            let mut b: Vec<f64> = (0..n).map(|i| i as f64).collect();
            let mut c: Vec<u32> = vec![7; n];
            par_for_each((&mut a[..], &mut b[..], &mut c[..]), |i, (x, y, z)| {
                *x += 1;
                *y *= 2.0;
                *z += i as u32;
            });
            for i in 0..n {
                assert_eq!((a[i], b[i], c[i]), (i + 2, 2.0 * i as f64, 7 + i as u32));
            }
        }
    }

    /// Two ranks simulated by two threads, each with its own copy of the
    /// arrays, gathering through a shared board.
    struct Board {
        rank: usize,
        bytes: std::sync::Arc<std::sync::Mutex<Vec<u8>>>,
        barrier: std::sync::Arc<std::sync::Barrier>,
    }

    impl Partition for Board {
        fn rank(&self) -> usize {
            self.rank
        }
        fn size(&self) -> usize {
            2
        }
        fn all_gather(&self, buf: &mut [u8], n: usize, elem: usize) {
            let own = chunk(n, self.rank, 2);
            {
                let mut b = self.bytes.lock().expect("board");
                b.resize(buf.len(), 0);
                b[own.start * elem..own.end * elem]
                    .copy_from_slice(&buf[own.start * elem..own.end * elem]);
            }
            self.barrier.wait();
            buf.copy_from_slice(&self.bytes.lock().expect("board"));
            self.barrier.wait();
        }
    }

    /// Each rank computes its own chunk only (the kernel sees the global
    /// index), and after the gather both copies hold every element: one
    /// lane and three lanes of different element sizes. Without the gather
    /// each copy would keep its initial values outside its chunk.
    #[test]
    fn a_partitioned_loop_computes_each_chunk_once_and_gathers_them_everywhere() {
        let n = 5 * SERIAL_BELOW + 3;
        let bytes = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let barrier = std::sync::Arc::new(std::sync::Barrier::new(2));
        let visited: Vec<Vec<usize>> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..2)
                .map(|rank| {
                    let p = Board {
                        rank,
                        bytes: bytes.clone(),
                        barrier: barrier.clone(),
                    };
                    s.spawn(move || {
                        let mut a: Vec<f64> = vec![-1.0; n];
                        let seen = std::sync::Mutex::new(Vec::new());
                        a[..].run_partitioned(&p, &|i, x| {
                            *x = (i as f64).sqrt();
                            seen.lock().expect("seen").push(i);
                        });
                        let (mut b, mut c, mut d) =
                            (vec![0u8; n], vec![0u32; n], vec![[0.0f64; 3]; n]);
                        (&mut b[..], &mut c[..], &mut d[..]).run_partitioned(
                            &p,
                            &|i, (x, y, z)| {
                                *x = (i % 251) as u8;
                                *y = 3 * i as u32;
                                *z = [i as f64, a[i], -(i as f64)];
                            },
                        );
                        for i in 0..n {
                            assert_eq!(a[i], (i as f64).sqrt(), "rank {rank}, a[{i}]");
                            assert_eq!(
                                (b[i], c[i]),
                                ((i % 251) as u8, 3 * i as u32),
                                "rank {rank}, {i}"
                            );
                            assert_eq!(d[i], [i as f64, (i as f64).sqrt(), -(i as f64)]);
                        }
                        let mut seen = seen.into_inner().expect("seen");
                        seen.sort_unstable();
                        seen
                    })
                })
                .collect();
            hs.into_iter()
                .map(|h| h.join().expect("rank thread"))
                .collect()
        });
        for (rank, v) in visited.iter().enumerate() {
            assert_eq!(
                *v,
                chunk(n, rank, 2).collect::<Vec<_>>(),
                "rank {rank} ran its chunk only"
            );
        }
        assert_eq!(chunk(n, 0, 2).end, chunk(n, 1, 2).start);
        assert_eq!((chunk(n, 0, 2).start, chunk(n, 1, 2).end), (0, n));
    }

    #[test]
    #[should_panic(expected = "lanes of unequal length")]
    fn unequal_lanes_are_refused() {
        let (mut a, mut b) = (vec![0.0; 3], vec![0.0; 4]);
        par_for_each((&mut a[..], &mut b[..]), |_, _| {});
    }

    #[test]
    fn reductions_match_serial_definitions() {
        let n = 3 * SERIAL_BELOW + 1;
        let v: Vec<f64> = (0..n).map(|i| ((i * 37) % 101) as f64).collect();
        assert_eq!(par_max2(n, |i| (v[i], -v[i])), (100.0, 0.0));
        assert!(par_any(n, |i| v[i] == 100.0));
        assert!(!par_any(n, |i| v[i] > 100.0));
        let mut w = v.clone();
        w[5000] = f64::NAN;
        w[9] = f64::INFINITY;
        assert_eq!(first_where(&w, 5, |x| !x.is_finite()), vec![9, 5000]);
        let mut long = vec![1.0f64; 3 * SCAN_SERIAL_BELOW];
        assert!(first_where(&long, 5, |x| !x.is_finite()).is_empty());
        long[2 * SCAN_SERIAL_BELOW + 3] = f64::NAN;
        assert_eq!(
            first_where(&long, 5, |x| !x.is_finite()),
            vec![2 * SCAN_SERIAL_BELOW + 3]
        );
    }
}
