//! The dual scheme's pair list: one fluid particle's neighbours at the start
//! of the advection step, in chunked rows built in one parallel pass.

use sph_core::Vector;

/// Rows per chunk of [`Rows`] (a power of two).
const CHUNK: usize = 256;

/// Rows of compressed data, built in one pass: chunk `c` holds rows
/// `c·CHUNK..`, row `r` is `data[start[k]..start[k + 1]]` of its chunk with
/// `k = r mod CHUNK`. Each chunk is filled by one task, in row order, so the
/// layout does not depend on the thread count.
#[derive(Debug, Default)]
pub(super) struct Rows<T> {
    chunks: Vec<Chunk<T>>,
}

#[derive(Debug, Default)]
struct Chunk<T> {
    start: Vec<u32>,
    data: Vec<T>,
}

impl<T: Copy + Send + Sync> Rows<T> {
    /// Rebuild `rows` rows, `fill(r, data)` appending row `r` to `data`
    /// (it may rewrite what it appended). Allocation-free once grown.
    pub(super) fn build(&mut self, rows: usize, fill: impl Fn(usize, &mut Vec<T>) + Sync) {
        use rayon::prelude::*;
        let nc = rows.div_ceil(CHUNK);
        self.chunks.truncate(nc);
        self.chunks.resize_with(nc, || Chunk {
            start: Vec::new(),
            data: Vec::new(),
        });
        self.chunks.par_iter_mut().enumerate().for_each(|(c, ch)| {
            ch.start.clear();
            ch.data.clear();
            ch.start.push(0);
            for r in c * CHUNK..((c + 1) * CHUNK).min(rows) {
                fill(r, &mut ch.data);
                ch.start.push(ch.data.len() as u32);
            }
        });
    }

    #[inline]
    pub(super) fn row(&self, r: usize) -> &[T] {
        let ch = &self.chunks[r / CHUNK];
        let k = r % CHUNK;
        &ch.data[ch.start[k] as usize..ch.start[k + 1] as usize]
    }
}

/// One fluid particle's neighbour j (fluid or ghost) as it was at the start of
/// the advection step: W'(r)/r, so ∇_i W_ij = x_ij · fw with x_ij recomputed
/// from the positions of that moment ([`super::DualStepper`]'s `pos0`), bit for bit
/// the value the pair list was built from. 12 bytes (packed to 4-byte
/// alignment; fields are read by value): storing x_ij too made a 2D pair 32
/// bytes, and at 320k particles the acoustic passes streamed 430 MB per
/// sub-step from memory (momentum and continuity 1.9× slower per particle
/// than at 20k, where the list stays in cache). 32 → 16 → 12 bytes took the
/// 2D log-log slope of cost against N from 1.15 to 1.10 to 1.03.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, packed(4))]
pub(super) struct Pair {
    pub(super) j: u32,
    pub(super) fw: f64,
}

/// x_a − x_b, through the periodic images when `periodic` (hoisted out of the
/// pair loops: `per.is_none()` once per particle, not per pair), the same
/// arithmetic as the cell grid that built the pairs.
#[inline]
pub(super) fn offset<V: Vector>(per: &sph_core::Periodicity, periodic: bool, a: V, b: V) -> V {
    if periodic {
        per.diff(a, b)
    } else {
        a - b
    }
}

/// x_ij and W'(r)/r of a pair at the positions `a` and `b` (moving pairs,
/// `[time] pair_geometry = "moving"`): W'/r is 0 beyond the support, with no
/// branch ([`sph_core::WendlandC2::w_and_dw_over_r_sq`]).
#[inline(always)]
pub(super) fn moving_pair<V: Vector>(
    per: &sph_core::Periodicity,
    periodic: bool,
    kernel: &sph_core::WendlandC2,
    a: V,
    b: V,
) -> (V, f64) {
    let d = offset(per, periodic, a, b);
    (d, kernel.w_and_dw_over_r_sq(d.length_squared()).1)
}

/// The pair list as a neighbour walk at the current positions (the pairs of
/// the advection step, distances recomputed, those beyond the support
/// dropped).
pub(super) struct PairWalk<'a> {
    pub(super) pairs: &'a Rows<Pair>,
    pub(super) periodic: sph_core::Periodicity,
    pub(super) radius2: f64,
}

impl<V: Vector> crate::stages::NeighbourWalk<V> for PairWalk<'_> {
    #[inline]
    fn walk<F: FnMut(usize, V, f64)>(&self, pos: &[V], i: usize, mut f: F) {
        let xi = pos[i];
        let periodic = !self.periodic.is_none();
        for e in self.pairs.row(i) {
            let j = e.j as usize;
            let d = offset(&self.periodic, periodic, xi, pos[j]);
            let r2 = d.length_squared();
            if r2 < self.radius2 {
                f(j, d, r2);
            }
        }
    }
}
