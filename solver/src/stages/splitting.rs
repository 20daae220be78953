//! Particle splitting at the step boundary (paper §IV.C, Fig. 5), from the
//! scene's `[splitting]` table ([`sph_scene::Splitting`]).
//!
//! One serial pass in index order over the fluid particles present at the
//! start of the pass: a particle in the box that is not itself a daughter
//! (no `flags::SPLIT`) becomes 2^D daughters on the vertices of a square
//! (cube) of side Δx_m/2 centred on it, Δx_m = ΔV_m^(1/D). The first daughter
//! takes the mother's slot, the others are appended after the last fluid
//! particle ([`Fields::push_fluid`]), so the order, and with it every result,
//! does not depend on the thread count. Each daughter has mass and volume
//! m/2^D, ΔV/2^D (exact in binary floating point: the daughters' masses and
//! momenta sum to the mother's to the last bit), inherits every other array
//! (ρ, u, p, X, derivatives, normal, L), gets a new id (one past the largest
//! id so far), `parent` = the mother's id and `flags::SPLIT`. The
//! neighbour list rebuilds at its next update (the particle count changed).

use super::{Stage, StepCtx};
use crate::fields::{Array, Fields};
use sph_core::frame::flags;
use sph_core::Vector;
use sph_scene::Splitting;
use std::sync::atomic::{AtomicU64, Ordering};

/// The splitting stage (a correction after each step).
#[derive(Debug)]
pub struct Split {
    region: Splitting,
    /// The next free id (u64::MAX until the first pass reads the store).
    next_id: AtomicU64,
    /// Mothers split so far.
    splits: AtomicU64,
}

impl Split {
    /// The stage for `region`.
    pub fn new(region: Splitting) -> Self {
        Split {
            region,
            next_id: AtomicU64::new(u64::MAX),
            splits: AtomicU64::new(0),
        }
    }

    /// Mothers split so far.
    pub fn splits(&self) -> u64 {
        self.splits.load(Ordering::Relaxed)
    }

    /// Split every eligible particle of `f` (see the module docs); returns the
    /// number of mothers split.
    pub fn split_all<V: Vector>(&self, f: &mut Fields<V>) -> u64 {
        let mut next = self.next_id.load(Ordering::Relaxed);
        if next == u64::MAX {
            next = f.id[..f.n_fluid].iter().max().map_or(0, |m| m + 1);
        }
        let nd = 1usize << V::DIM;
        let frac = 1.0 / nd as f64;
        let n0 = f.n_fluid;
        let mut count = 0;
        for i in 0..n0 {
            if f.flags[i] & flags::SPLIT != 0 || !self.region.contains(f.pos[i].to_xyz()) {
                continue;
            }
            let mother = f.particle(i);
            let spacing = if V::DIM == 2 {
                mother.vol.sqrt()
            } else {
                mother.vol.cbrt()
            };
            let q = 0.25 * spacing;
            for k in 0..nd {
                let mut d = mother;
                let mut x = mother.pos;
                for a in 0..V::DIM {
                    let s = if (k >> a) & 1 == 0 { -q } else { q };
                    x.set(a, x.get(a) + s);
                }
                d.pos = x;
                d.mass = mother.mass * frac;
                d.vol = mother.vol * frac;
                d.id = next;
                next += 1;
                d.parent = mother.id;
                d.flags = mother.flags | flags::SPLIT;
                if k == 0 {
                    f.set_fluid(i, d);
                } else {
                    f.push_fluid(d);
                }
            }
            count += 1;
        }
        self.next_id.store(next, Ordering::Relaxed);
        self.splits.fetch_add(count, Ordering::Relaxed);
        count
    }
}

impl<V: Vector> Stage<V> for Split {
    fn name(&self) -> &'static str {
        "splitting"
    }
    fn writes(&self) -> &'static [Array] {
        Array::ALL
    }
    fn run(&self, f: &mut Fields<V>, _cx: &StepCtx<'_, V>) {
        self.split_all(f);
    }
}
