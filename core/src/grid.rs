//! O(N) cell-linked neighbour search.
//!
//! Cells are at least one search radius wide, so the neighbours of a point lie in
//! its own cell and the 3^D cells around it. The grid is rebuilt from scratch by a
//! counting sort (O(N), deterministic); cells follow the particles' bounding box on
//! open axes and the period on periodic axes (minimum-image distances).
//!
//! The visit order of neighbours is fixed by the particle order and the cell
//! layout, never by thread scheduling, so sums over neighbours are bitwise
//! reproducible for any rayon pool size.

use crate::math::Vector;
use rayon::prelude::*;
use std::marker::PhantomData;

/// Periodic axes of a domain: `Some((lo, hi))` wraps that axis with period `hi − lo`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Periodicity {
    /// Per axis (x, y, z) the periodic interval, or `None` for an open axis.
    pub axes: [Option<(f64, f64)>; 3],
}

impl Periodicity {
    /// No periodic axis.
    pub const NONE: Periodicity = Periodicity { axes: [None; 3] };

    /// True when no axis is periodic.
    pub fn is_none(&self) -> bool {
        self.axes.iter().all(|a| a.is_none())
    }

    /// Wrap a position into the periodic intervals (open axes unchanged).
    #[inline]
    pub fn wrap<V: Vector>(&self, mut x: V) -> V {
        for k in 0..V::DIM {
            if let Some((lo, hi)) = self.axes[k] {
                let l = hi - lo;
                let mut c = x.get(k);
                if c < lo || c >= hi {
                    c = lo + (c - lo).rem_euclid(l);
                    if c >= hi {
                        c = lo;
                    }
                    x.set(k, c);
                }
            }
        }
        x
    }

    /// Minimum-image difference `a − b`.
    #[inline]
    pub fn diff<V: Vector>(&self, a: V, b: V) -> V {
        let mut d = a - b;
        for k in 0..V::DIM {
            if let Some((lo, hi)) = self.axes[k] {
                let l = hi - lo;
                let c = d.get(k);
                d.set(k, c - l * (c / l).round());
            }
        }
        d
    }
}

/// A cell-linked list over a set of positions.
#[derive(Clone, Debug)]
pub struct NeighborGrid<V: Vector> {
    radius: f64,
    radius2: f64,
    origin: [f64; 3],
    inv_cell: [f64; 3],
    dims: [usize; 3],
    periodic: Periodicity,
    cell_start: Vec<u32>,
    entries: Vec<u32>,
    cell_of: Vec<u32>,
    _v: PhantomData<V>,
}

impl<V: Vector> NeighborGrid<V> {
    /// An empty grid for search radius `radius` (> 0). Periodic axes must be at
    /// least `2·radius` long (checked by scene validation).
    pub fn new(radius: f64, periodic: Periodicity) -> Self {
        NeighborGrid {
            radius,
            radius2: radius * radius,
            origin: [0.0; 3],
            inv_cell: [1.0; 3],
            dims: [1; 3],
            periodic,
            cell_start: vec![0, 0],
            entries: Vec::new(),
            cell_of: Vec::new(),
            _v: PhantomData,
        }
    }

    /// Search radius.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Periodic axes.
    pub fn periodicity(&self) -> &Periodicity {
        &self.periodic
    }

    /// Number of cells per axis (z is 1 in 2D).
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Rebuild for `pos`. O(N); allocation-free once the buffers have grown.
    pub fn rebuild(&mut self, pos: &[V]) {
        let n = pos.len();
        // Bounding box of finite positions (non-finite ones land in a clamped cell
        // and are reported by the solver's finiteness check, not here).
        let (lo, hi) = pos
            .par_iter()
            .filter(|p| p.is_finite_vec())
            .fold(
                || (V::splat(f64::INFINITY), V::splat(f64::NEG_INFINITY)),
                |(lo, hi), &p| (lo.min_by_component(p), hi.max_by_component(p)),
            )
            .reduce(
                || (V::splat(f64::INFINITY), V::splat(f64::NEG_INFINITY)),
                |a, b| (a.0.min_by_component(b.0), a.1.max_by_component(b.1)),
            );
        let mut cell = [self.radius; 3];
        for k in 0..3 {
            if k >= V::DIM {
                self.origin[k] = 0.0;
                self.dims[k] = 1;
                cell[k] = 1.0;
                continue;
            }
            if let Some((plo, phi)) = self.periodic.axes[k] {
                let l = phi - plo;
                let d = ((l / self.radius).floor() as usize).max(1);
                self.origin[k] = plo;
                self.dims[k] = d;
                cell[k] = l / d as f64;
            } else {
                let (a, b) = (lo.get(k), hi.get(k));
                let (a, b) = if a.is_finite() && b.is_finite() {
                    (a, b)
                } else {
                    (0.0, 0.0)
                };
                self.origin[k] = a;
                self.dims[k] = (((b - a) / self.radius).floor() as usize + 1).max(1);
            }
        }
        // Cap the cell count so a far-flung splash particle cannot blow up memory:
        // wider cells on open axes keep the search exact, only a little slower.
        let cap = (4 * n).max(64);
        while self.dims.iter().product::<usize>() > cap {
            let mut grew = false;
            for k in 0..V::DIM {
                if self.periodic.axes[k].is_none() && self.dims[k] > 1 {
                    cell[k] *= 2.0;
                    self.dims[k] = self.dims[k].div_ceil(2);
                    grew = true;
                }
            }
            if !grew {
                break;
            }
        }
        for k in 0..3 {
            self.inv_cell[k] = 1.0 / cell[k];
        }
        let ncells: usize = self.dims.iter().product();

        self.cell_of.resize(n, 0);
        let mut cell_of = std::mem::take(&mut self.cell_of);
        let this = &*self;
        cell_of
            .par_iter_mut()
            .zip(pos.par_iter())
            .for_each(|(c, &p)| *c = this.cell_index(this.cell_coords(p)) as u32);
        self.cell_of = cell_of;

        self.cell_start.clear();
        self.cell_start.resize(ncells + 1, 0);
        for &c in &self.cell_of {
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..ncells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.entries.resize(n, 0);
        // Stable scatter: within a cell particles keep their index order.
        let mut fill: Vec<u32> = self.cell_start[..ncells].to_vec();
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut fill[c as usize];
            self.entries[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    #[inline]
    fn cell_coords(&self, p: V) -> [usize; 3] {
        let mut c = [0usize; 3];
        for (k, ck) in c.iter_mut().enumerate().take(V::DIM) {
            let f = ((p.get(k) - self.origin[k]) * self.inv_cell[k]).floor();
            // `as` saturates (NaN → 0), then clamp into the grid.
            *ck = (f.max(0.0) as usize).min(self.dims[k] - 1);
        }
        c
    }

    #[inline]
    fn cell_index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Offsets of the cells to visit along axis `k` around cell coordinate `c`.
    #[inline]
    fn axis_range(&self, k: usize, c: usize, out: &mut [usize; 3]) -> usize {
        let d = self.dims[k];
        if k >= V::DIM {
            out[0] = 0;
            return 1;
        }
        if self.periodic.axes[k].is_some() {
            if d >= 3 {
                out[0] = (c + d - 1) % d;
                out[1] = c;
                out[2] = (c + 1) % d;
                3
            } else {
                for (i, o) in out.iter_mut().enumerate().take(d) {
                    *o = i;
                }
                d
            }
        } else {
            let mut m = 0;
            let lo = c.saturating_sub(1);
            let hi = (c + 1).min(d - 1);
            for v in lo..=hi {
                out[m] = v;
                m += 1;
            }
            m
        }
    }

    /// Call `f(j, x − x_j, r²)` for every indexed position `x_j` within the search
    /// radius of the point `x` (minimum-image difference on periodic axes). A
    /// particle at `x` itself is included with `r² = 0`.
    #[inline]
    pub fn for_each_near<F: FnMut(usize, V, f64)>(&self, pos: &[V], x: V, mut f: F) {
        let c = self.cell_coords(x);
        let (mut ax, mut ay, mut az) = ([0; 3], [0; 3], [0; 3]);
        let nx = self.axis_range(0, c[0], &mut ax);
        let ny = self.axis_range(1, c[1], &mut ay);
        let nz = self.axis_range(2, c[2], &mut az);
        let periodic = !self.periodic.is_none();
        for &cz in &az[..nz] {
            for &cy in &ay[..ny] {
                let row = (cz * self.dims[1] + cy) * self.dims[0];
                // Cells adjacent in x are adjacent in memory: one contiguous run
                // when the x range does not wrap.
                let contiguous = nx == 3 && ax[0] + 1 == ax[1] && ax[1] + 1 == ax[2]
                    || nx == 2 && ax[0] + 1 == ax[1]
                    || nx == 1;
                if contiguous {
                    let s = self.cell_start[row + ax[0]] as usize;
                    let e = self.cell_start[row + ax[nx - 1] + 1] as usize;
                    self.visit(pos, x, &self.entries[s..e], periodic, &mut f);
                } else {
                    for &cx in &ax[..nx] {
                        let s = self.cell_start[row + cx] as usize;
                        let e = self.cell_start[row + cx + 1] as usize;
                        self.visit(pos, x, &self.entries[s..e], periodic, &mut f);
                    }
                }
            }
        }
    }

    #[inline(always)]
    fn visit<F: FnMut(usize, V, f64)>(
        &self,
        pos: &[V],
        x: V,
        run: &[u32],
        periodic: bool,
        f: &mut F,
    ) {
        for &j in run {
            let j = j as usize;
            let d = if periodic {
                self.periodic.diff(x, pos[j])
            } else {
                x - pos[j]
            };
            let r2 = d.length_squared();
            if r2 < self.radius2 {
                f(j, d, r2);
            }
        }
    }

    /// Call `f(j, x_i − x_j, r²)` for every neighbour `j ≠ i` of particle `i`.
    #[inline]
    pub fn for_each_neighbor<F: FnMut(usize, V, f64)>(&self, pos: &[V], i: usize, mut f: F) {
        self.for_each_near(pos, pos[i], |j, d, r2| {
            if j != i {
                f(j, d, r2)
            }
        })
    }

    /// A permutation that orders `pos` along a Morton (Z-order) curve over the
    /// grid cells, for cache-friendly particle storage. `perm[new] = old`.
    pub fn spatial_order(&self, pos: &[V]) -> Vec<u32> {
        let mut keys: Vec<(u64, u32)> = pos
            .par_iter()
            .enumerate()
            .map(|(i, &p)| (morton(self.cell_coords(p)), i as u32))
            .collect();
        keys.par_sort_unstable();
        keys.into_iter().map(|(_, i)| i).collect()
    }
}

/// A Verlet neighbour list: the pairs within `radius + skin`, found once with
/// a [`NeighborGrid`] and reused while no particle has moved more than
/// `skin / 2` since the build (then every pair closer than `radius` is still in
/// the list). Queries recompute distances from the current positions and keep
/// pairs closer than `radius`, in the build's fixed order (deterministic).
#[derive(Clone, Debug)]
pub struct VerletList<V: Vector> {
    grid: NeighborGrid<V>,
    radius2: f64,
    skin: f64,
    start: Vec<u32>,
    nbrs: Vec<u32>,
    built: Vec<V>,
    rebuilds: u64,
}

impl<V: Vector> VerletList<V> {
    /// A list for search radius `radius` with extra `skin` (both > 0).
    pub fn new(radius: f64, skin: f64, periodic: Periodicity) -> Self {
        VerletList {
            grid: NeighborGrid::new(radius + skin, periodic),
            radius2: radius * radius,
            skin,
            start: vec![0],
            nbrs: Vec::new(),
            built: Vec::new(),
            rebuilds: 0,
        }
    }

    /// How many times the list was rebuilt.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Make the list valid for `pos`: rebuild when the particle count changed
    /// or some particle moved more than `skin / 2` since the last build.
    /// Returns true when it rebuilt.
    pub fn update(&mut self, pos: &[V]) -> bool {
        let per = *self.grid.periodicity();
        let lim2 = 0.25 * self.skin * self.skin;
        let stale = pos.len() != self.built.len()
            || pos
                .par_iter()
                .zip(self.built.par_iter())
                .any(|(a, b)| !(per.diff(*a, *b).length_squared() <= lim2));
        if stale {
            self.rebuild(pos);
        }
        stale
    }

    /// Forget the positions the list was built for, so that the next
    /// [`VerletList::update`] rebuilds it: for a caller that re-indexed the
    /// particles (removed some, inserted others) even where their number did
    /// not change.
    pub fn invalidate(&mut self) {
        self.built.clear();
    }

    /// Rebuild unconditionally.
    pub fn rebuild(&mut self, pos: &[V]) {
        self.grid.rebuild(pos);
        let n = pos.len();
        let grid = &self.grid;
        let r2 = grid.radius2;
        // Count, prefix-sum, fill: two scans, allocation only when growing.
        let mut counts = vec![0u32; n];
        counts.par_iter_mut().enumerate().for_each(|(i, c)| {
            let mut k = 0u32;
            grid.for_each_near(pos, pos[i], |j, _, d2| {
                if j != i && d2 < r2 {
                    k += 1;
                }
            });
            *c = k;
        });
        self.start.clear();
        self.start.reserve(n + 1);
        self.start.push(0);
        let mut acc = 0u32;
        for c in &counts {
            acc += c;
            self.start.push(acc);
        }
        self.nbrs.resize(acc as usize, 0);
        let start = &self.start;
        // Split the flat array into per-particle slices for parallel filling.
        let mut slices: Vec<&mut [u32]> = Vec::with_capacity(n);
        let mut rest: &mut [u32] = &mut self.nbrs;
        for i in 0..n {
            let (a, b) = rest.split_at_mut((start[i + 1] - start[i]) as usize);
            slices.push(a);
            rest = b;
        }
        slices.par_iter_mut().enumerate().for_each(|(i, out)| {
            let mut k = 0;
            grid.for_each_near(pos, pos[i], |j, _, d2| {
                if j != i && d2 < r2 {
                    out[k] = j as u32;
                    k += 1;
                }
            });
        });
        self.built.clear();
        self.built.extend_from_slice(pos);
        self.rebuilds += 1;
    }

    /// Call `f(j, x_i − x_j, r²)` for every `j ≠ i` within the radius of
    /// particle `i` (the list must be valid for `pos`, see [`VerletList::update`]).
    #[inline]
    pub fn for_each_neighbor<F: FnMut(usize, V, f64)>(&self, pos: &[V], i: usize, mut f: F) {
        let xi = pos[i];
        let (s, e) = (self.start[i] as usize, self.start[i + 1] as usize);
        let periodic = !self.grid.periodic.is_none();
        for &j in &self.nbrs[s..e] {
            let j = j as usize;
            let d = if periodic {
                self.grid.periodic.diff(xi, pos[j])
            } else {
                xi - pos[j]
            };
            let r2 = d.length_squared();
            if r2 < self.radius2 {
                f(j, d, r2);
            }
        }
    }

    /// The grid of the last build (radius + skin).
    pub fn grid(&self) -> &NeighborGrid<V> {
        &self.grid
    }
}

/// Interleave the low 21 bits of three cell coordinates.
fn morton(c: [usize; 3]) -> u64 {
    fn spread(v: u64) -> u64 {
        let mut x = v & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        x = (x | x << 2) & 0x1249249249249249;
        x
    }
    spread(c[0] as u64) | spread(c[1] as u64) << 1 | spread(c[2] as u64) << 2
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec2, DVec3};
    use proptest::prelude::*;

    fn brute<V: Vector>(pos: &[V], x: V, r: f64, per: &Periodicity) -> Vec<usize> {
        let mut v: Vec<usize> = (0..pos.len())
            .filter(|&j| per.diff(x, pos[j]).length_squared() < r * r)
            .collect();
        v.sort();
        v
    }

    proptest! {
        #[test]
        fn grid_matches_brute_force_2d(pts in prop::collection::vec((0.0f64..3.0, -1.0f64..1.0), 1..200),
                                       r in 0.05f64..0.8, periodic_x in any::<bool>()) {
            let pos: Vec<DVec2> = pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
            let per = if periodic_x && r * 2.0 <= 3.0 {
                Periodicity { axes: [Some((0.0, 3.0)), None, None] }
            } else { Periodicity::NONE };
            let mut g = NeighborGrid::new(r, per);
            g.rebuild(&pos);
            for &x in pos.iter().take(20) {
                let mut got = Vec::new();
                g.for_each_near(&pos, x, |j, _, _| got.push(j));
                got.sort();
                prop_assert_eq!(got, brute(&pos, x, r, &per));
            }
        }

        #[test]
        fn grid_matches_brute_force_3d(pts in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 1..150),
                                       r in 0.1f64..0.5) {
            let pos: Vec<DVec3> = pts.iter().map(|&(x, y, z)| DVec3::new(x, y, z)).collect();
            let per = Periodicity { axes: [None, Some((0.0, 1.0)), Some((0.0, 1.0))] };
            let mut g = NeighborGrid::new(r, per);
            g.rebuild(&pos);
            for &x in pos.iter().take(20) {
                let mut got = Vec::new();
                g.for_each_near(&pos, x, |j, _, _| got.push(j));
                got.sort();
                prop_assert_eq!(got, brute(&pos, x, r, &per));
            }
        }
    }

    #[test]
    fn far_splash_particle_does_not_blow_up_the_grid() {
        let mut pos: Vec<DVec2> = (0..100).map(|i| DVec2::new(i as f64 * 0.01, 0.0)).collect();
        pos.push(DVec2::new(1e9, -1e9));
        pos.push(DVec2::new(f64::NAN, 0.0));
        let mut g = NeighborGrid::new(0.02, Periodicity::NONE);
        g.rebuild(&pos);
        assert!(g.dims().iter().product::<usize>() <= 4 * pos.len());
        let mut n = 0;
        g.for_each_neighbor(&pos, 50, |_, _, _| n += 1);
        assert_eq!(n, 2);
    }

    #[test]
    fn verlet_list_matches_grid_until_skin_is_used_up() {
        let mut pos: Vec<DVec2> = (0..400)
            .map(|i| DVec2::new((i % 20) as f64 * 0.05, (i / 20) as f64 * 0.05))
            .collect();
        let mut list = VerletList::new(0.11, 0.04, Periodicity::NONE);
        let mut grid = NeighborGrid::new(0.11, Periodicity::NONE);
        for step in 0..30 {
            // Shear the lattice a little each step.
            for p in pos.iter_mut() {
                p.x += 0.004 * p.y;
            }
            list.update(&pos);
            grid.rebuild(&pos);
            for i in [0usize, 57, 210, 399] {
                let (mut a, mut b) = (Vec::new(), Vec::new());
                list.for_each_neighbor(&pos, i, |j, _, _| a.push(j));
                grid.for_each_neighbor(&pos, i, |j, _, _| b.push(j));
                a.sort();
                b.sort();
                assert_eq!(a, b, "step {step} particle {i}");
            }
        }
        assert!(list.rebuilds() < 30 && list.rebuilds() > 1);
    }

    #[test]
    fn spatial_order_is_a_permutation() {
        let pos: Vec<DVec2> = (0..500)
            .map(|i| DVec2::new((i * 37 % 101) as f64 * 0.01, (i * 53 % 97) as f64 * 0.01))
            .collect();
        let mut g = NeighborGrid::new(0.05, Periodicity::NONE);
        g.rebuild(&pos);
        let mut p = g.spatial_order(&pos);
        p.sort();
        assert_eq!(p, (0..500).collect::<Vec<u32>>());
    }
}
