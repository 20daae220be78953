//! The one parallel driver of every per-particle loop: [`par_for_each`] over
//! one or several equally long slices ("lanes"), plus the reductions the
//! solver needs ([`par_any`], [`par_max2`], [`first_where`]).
//!
//! The driver owns rayon and the serial path: below [`SERIAL_BELOW`] elements
//! it runs on the calling thread, where rayon's overhead dominates. Each
//! element is written by exactly one call of the kernel, which sums over its
//! neighbours alone in the grid's fixed order, so results are bitwise
//! identical for any thread count and any split.

use rayon::prelude::*;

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
}

impl<'a, A: Send> Lanes for &'a mut [A] {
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
}

macro_rules! tuple_lanes {
    ($first:ident $fv:ident $(, $t:ident $v:ident)+) => {
        impl<'a, $first: Send $(, $t: Send)+> Lanes for (&'a mut [$first] $(, &'a mut [$t])+) {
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
        }
    };
}

tuple_lanes!(A a, B b);
tuple_lanes!(A a, B b, C c);
tuple_lanes!(A a, B b, C c, D d);
tuple_lanes!(A a, B b, C c, D d, E e);
tuple_lanes!(A a, B b, C c, D d, E e, G g);

/// Run the per-particle kernel `f(i, item_i)` for every index of `lanes`:
/// in parallel, or serially below [`SERIAL_BELOW`] elements.
#[inline]
pub fn par_for_each<L: Lanes, F: Fn(usize, L::Item) + Sync + Send>(lanes: L, f: F) {
    if lanes.lanes_len() < SERIAL_BELOW {
        lanes.run_serial(&f);
    } else {
        lanes.run_parallel(&f);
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
