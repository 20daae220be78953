//! Particle generation: fluid lattices and fixed ghost
//! particles (Marrone et al. 2011). A ghost lies inside a solid within one kernel
//! support of its surface; its interpolation (mirror) point is its reflection
//! through the closest surface point, `x_m = 2 x_c − x_g` (corners of a
//! container are point-mirrored through the corner).
//!
//! Geometry is expressed in the solid's own frame so that a body can later move
//! (prescribed or free rigid motion) by transforming ghost and mirror points.

use crate::scene::{Scene, WallCondition};
use sph_core::Vector;

/// The shape queries (inside, closest surface point, wall distance) live in
/// `sph-scene`; re-exported here for existing callers.
pub use sph_scene::geometry::SolidGeom;

fn v<V: Vector>(c: &[f64]) -> V {
    let mut a = [0.0; 3];
    for (k, x) in c.iter().take(3).enumerate() {
        a[k] = *x;
    }
    V::from_xyz(a)
}

/// One fixed ghost particle.
#[derive(Clone, Copy, Debug)]
pub struct GhostSpec<V: Vector> {
    /// Ghost position.
    pub pos: V,
    /// Interpolation (mirror) point in the fluid.
    pub mirror: V,
    /// Unit normal from the ghost towards the fluid (mirror − ghost).
    pub normal: V,
    /// Index of the solid it belongs to.
    pub solid: u32,
    /// Velocity condition.
    pub wall: WallCondition,
}

/// The lattice points `lo + (i + ½)Δx` of the box `[lo, hi]` (inclusive of
/// points within round-off of `hi`).
pub fn lattice<V: Vector>(lo: V, hi: V, dx: f64) -> Vec<V> {
    let mut n = [1usize; 3];
    for (k, nk) in n.iter_mut().enumerate().take(V::DIM) {
        *nk = (((hi.get(k) - lo.get(k)) / dx) + 1e-9).floor().max(0.0) as usize;
    }
    let mut out = Vec::with_capacity(n.iter().product());
    for iz in 0..n[2] {
        for iy in 0..n[1] {
            for ix in 0..n[0] {
                let idx = [ix, iy, iz];
                let mut p = lo;
                for (k, &i) in idx.iter().enumerate().take(V::DIM) {
                    p.set(k, lo.get(k) + (i as f64 + 0.5) * dx);
                }
                out.push(p);
            }
        }
    }
    out
}

/// Ghost particles for every solid of the scene, on the fluid lattice aligned
/// with `domain.min`, to a depth of `depth` (the kernel support) below each
/// surface. Periodic axes are covered once over the period.
pub fn ghosts<V: Vector>(scene: &Scene, solids: &[SolidGeom<V>], depth: f64) -> Vec<GhostSpec<V>> {
    let dx = scene.resolution.dx;
    let layers = (depth / dx).ceil() + 1.0;
    let mut lo: V = v(&scene.domain.min);
    let mut hi: V = v(&scene.domain.max);
    for k in 0..V::DIM {
        let periodic = scene.domain.periodic.get(k).copied().unwrap_or(false);
        if !periodic {
            lo.set(k, lo.get(k) - layers * dx);
            hi.set(k, hi.get(k) + layers * dx);
        }
    }
    let mut out = Vec::new();
    for p in lattice(lo, hi, dx) {
        for (s, geom) in solids.iter().enumerate() {
            if !geom.contains(p) {
                continue;
            }
            let c = geom.closest_surface_point(p);
            let d = (c - p).length();
            if d < depth && d > 0.0 {
                out.push(GhostSpec {
                    pos: p,
                    mirror: c * 2.0 - p,
                    normal: (c - p) * (1.0 / d),
                    solid: s as u32,
                    wall: scene.solids[s].wall,
                });
            }
            break;
        }
    }
    out
}
