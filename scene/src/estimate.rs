//! How big a run is, from the scene alone and before anything is allocated:
//! fluid and ghost particle counts, peak memory, output frames and a lower
//! bound on the steps.
//!
//! Counts are exact (the solver's own lattices and shape tests, walked
//! without storing them) while a lattice has at most [`EXACT_POINTS`] points;
//! a larger fluid block is sampled on a sub-lattice (its volume fraction
//! outside the solids), and larger ghost layers are counted on a coarser
//! lattice with the same number of layers and scaled by the surface ratio
//! `s^(D−1)`.
//!
//! Memory model, calibrated from the peak RSS (`VmHWM` in `/proc/PID/status`,
//! polled every 20 ms) of real `solver` runs of the dam breaks at
//! 88k–545k particles (see the crate README for the runs and figures):
//! `FIXED_BYTES + max(n · (BASE_BYTES + BYTES_PER_NEIGHBOUR · n_nb),
//! lattice · 8 D)`, with `n` fluid + ghost particles, `n_nb` the lattice points
//! within the Verlet radius 2.4 h, and `lattice` the padded-domain lattice the
//! ghost generation walks (stored while it runs).

use crate::geometry::{lattice_counts, v, SolidGeom};
use crate::{Scene, SceneKind};
use glam::{DVec2, DVec3};
use sph_core::{Vector, WendlandC2};

/// Lattices up to this many points are counted point by point.
pub const EXACT_POINTS: f64 = 4.0e6;
/// Shape tests an estimate may make in all (points × solids over every
/// lattice walked): bounds its time for a scene of many blocks and solids.
pub const MAX_SHAPE_TESTS: f64 = 4.0e7;
/// Bytes of one particle record on the wire (`sph_wire::ParticleRecord`,
/// pinned against it by a solver test; this crate does not link the wire).
pub const WIRE_BYTES_PER_PARTICLE: f64 = 112.0;
/// Bytes of a frame header on the wire (`sph_wire::FrameHeader`).
pub const WIRE_FRAME_HEADER_BYTES: f64 = 96.0;
/// Process memory that does not grow with the particles (binary, thread pool).
pub const FIXED_BYTES: f64 = 4.0e6;
/// Per-particle bytes besides the neighbour list (fields, RK4 stages, grids).
pub const BASE_BYTES: f64 = 400.0;
/// Bytes per neighbour-list entry (u32 index, with the list's slack).
pub const BYTES_PER_NEIGHBOUR: f64 = 3.6;
/// The Verlet list's search radius over h (support 2h plus a 20 % skin).
const VERLET_RADIUS_OVER_H: f64 = 2.4;

/// The size of a run, as far as the scene tells it.
#[derive(Clone, Debug, PartialEq)]
pub struct SizeEstimate {
    /// Fluid particles (lattice points of the blocks outside every solid).
    pub fluid: f64,
    /// Fixed ghost particles of the solids.
    pub ghosts: f64,
    /// Points of the padded-domain lattice walked by the ghost generation.
    pub ghost_lattice: f64,
    /// Neighbours per particle in the Verlet list (lattice estimate).
    pub neighbours: f64,
    /// Peak memory (bytes).
    pub bytes: f64,
    /// Output frames, the t = 0 frame included.
    pub frames: f64,
    /// Bytes of one particle frame on the wire.
    pub frame_bytes: f64,
    /// A lower bound on the time steps (Δt never exceeds the CFL bound
    /// `cfl · h / c0`, the fixed `dt` of a kinematic scene, nor the output
    /// interval).
    pub min_steps: f64,
    /// The largest time step the scene allows (s).
    pub max_dt: f64,
    /// True when every count is exact (no sampling).
    pub exact: bool,
    /// Per fluid block, in scene order.
    pub blocks: Vec<BlockSurvey>,
}

impl SizeEstimate {
    /// Fluid + ghost particles.
    pub fn particles(&self) -> f64 {
        self.fluid + self.ghosts
    }

    /// Bytes of all output frames on the wire.
    pub fn output_bytes(&self) -> f64 {
        self.frames * self.frame_bytes
    }
}

/// What the lattice of one fluid block holds.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockSurvey {
    /// Lattice points of the block (before removing those inside solids).
    pub lattice: f64,
    /// Points kept: outside every solid (estimated when sampled).
    pub kept: f64,
    /// Points outside the domain box (estimated when sampled).
    pub outside_domain: f64,
    /// The first solid holding a removed point, if any.
    pub first_solid: Option<usize>,
    /// Counted point by point.
    pub exact: bool,
}

impl Scene {
    /// Estimate the run's size without allocating per-particle storage
    /// (cost: at most a few times [`EXACT_POINTS`] shape tests). The scene
    /// should be validated (`dim` 2 or 3, vector lengths).
    pub fn estimate(&self) -> SizeEstimate {
        match self.dim {
            3 => estimate_dim::<DVec3>(self),
            _ => estimate_dim::<DVec2>(self),
        }
    }
}

fn estimate_dim<V: Vector>(scene: &Scene) -> SizeEstimate {
    let d = V::DIM as i32;
    let solids: Vec<SolidGeom<V>> = scene
        .solids
        .iter()
        .map(|s| SolidGeom::from_shape(&s.shape))
        .collect();
    let lattices = scene.fluid_blocks.len() as f64 + 1.0;
    let limit = EXACT_POINTS.min(MAX_SHAPE_TESTS / lattices / solids.len().max(1) as f64);
    let blocks: Vec<BlockSurvey> = scene
        .fluid_blocks
        .iter()
        .map(|b| survey_block::<V>(scene, &solids, &b.min, &b.max, limit))
        .collect();
    let fluid: f64 = blocks.iter().map(|b| b.kept).sum();
    let sph = scene.kind == SceneKind::Sph;
    let (ghosts, ghost_lattice, ghosts_exact) = if sph {
        count_ghosts::<V>(scene, &solids, limit)
    } else {
        (0.0, 0.0, true)
    };
    let r = VERLET_RADIUS_OVER_H * scene.resolution.h_over_dx;
    let neighbours = if !sph {
        0.0
    } else if d == 2 {
        std::f64::consts::PI * r * r
    } else {
        4.0 / 3.0 * std::f64::consts::PI * r * r * r
    };
    let n = fluid + ghosts;
    let steady = n * (BASE_BYTES + BYTES_PER_NEIGHBOUR * neighbours);
    let transient = ghost_lattice * 8.0 * d as f64 + fluid * 3.0 * 8.0 * d as f64;
    let t = &scene.time;
    let max_dt = scene.max_dt();
    SizeEstimate {
        fluid,
        ghosts,
        ghost_lattice,
        neighbours,
        bytes: FIXED_BYTES + steady.max(transient),
        frames: (t.end / t.output_interval + 1e-9).floor() + 1.0,
        frame_bytes: WIRE_FRAME_HEADER_BYTES + WIRE_BYTES_PER_PARTICLE * fluid,
        min_steps: (t.end / max_dt.min(t.output_interval)).ceil(),
        max_dt,
        exact: ghosts_exact && blocks.iter().all(|b| b.exact),
        blocks,
    }
}

/// The sampling stride per axis that keeps a lattice of `total` points to
/// about `limit` samples (1 = every point).
fn stride(total: f64, dim: usize, limit: f64) -> f64 {
    if total <= limit {
        1.0
    } else {
        (total / limit).powf(1.0 / dim as f64).ceil()
    }
}

/// Samples per axis at most (keeps the index lists small on a lopsided lattice).
const AXIS_CAP: f64 = 1.0e5;

/// Call `f` on the points `lo + (i + ½)Δx` of the lattice with `n` points per
/// axis, every `step`-th point per axis or sparser where an axis would give
/// over [`AXIS_CAP`] samples (the solver's order: x fastest). Returns true
/// when every point was visited.
fn walk<V: Vector>(lo: V, n: [f64; 3], dx: f64, step: f64, mut f: impl FnMut(V)) -> bool {
    let mut every = true;
    let mut idx = |k: usize| -> Vec<f64> {
        let st = step.max((n[k] / AXIS_CAP).ceil()).max(1.0);
        every &= st == 1.0 || n[k] <= 1.0;
        let m = (n[k] / st).ceil().min(AXIS_CAP) as u64;
        (0..m)
            .map(|j| j as f64 * st)
            .filter(|&i| i < n[k])
            .collect()
    };
    let (xs, ys, zs) = (idx(0), idx(1), idx(2));
    for &iz in &zs {
        for &iy in &ys {
            for &ix in &xs {
                let mut p = lo;
                for (k, &i) in [ix, iy, iz].iter().enumerate().take(V::DIM) {
                    p.set(k, lo.get(k) + (i + 0.5) * dx);
                }
                f(p);
            }
        }
    }
    every
}

fn survey_block<V: Vector>(
    scene: &Scene,
    solids: &[SolidGeom<V>],
    min: &[f64],
    max: &[f64],
    limit: f64,
) -> BlockSurvey {
    let dx = scene.resolution.dx;
    let n = lattice_counts(min, max, dx);
    let total: f64 = n.iter().take(V::DIM).product();
    let step = stride(total, V::DIM, limit);
    let (mut seen, mut kept, mut outside) = (0u64, 0u64, 0u64);
    let mut first_solid = None;
    let (dmin, dmax) = (&scene.domain.min, &scene.domain.max);
    let exact = walk::<V>(v(min), n, dx, step, |p| {
        seen += 1;
        if (0..V::DIM).any(|k| p.get(k) < dmin[k] || p.get(k) > dmax[k]) {
            outside += 1;
        }
        match solids.iter().position(|s| s.contains(p)) {
            Some(s) => {
                first_solid.get_or_insert(s);
            }
            None => kept += 1,
        }
    });
    let scale = if exact || seen == 0 {
        1.0
    } else {
        total / seen as f64
    };
    BlockSurvey {
        lattice: total,
        kept: kept as f64 * scale,
        outside_domain: outside as f64 * scale,
        first_solid,
        exact,
    }
}

/// Ghosts as the solver's `ghosts` makes them: `(count, padded lattice
/// points, exact)`; a padded lattice over `limit` points is counted at
/// `s Δx` with the same layers and scaled by `s^(D−1)`.
fn count_ghosts<V: Vector>(scene: &Scene, solids: &[SolidGeom<V>], limit: f64) -> (f64, f64, bool) {
    let dx = scene.resolution.dx;
    let depth = WendlandC2::for_dim::<V>(scene.h()).support();
    let layers = (depth / dx).ceil() + 1.0;
    let padded = |dx: f64| -> (V, [f64; 3]) {
        let mut lo: V = v(&scene.domain.min);
        let mut hi: V = v(&scene.domain.max);
        for k in 0..V::DIM {
            if !scene.domain.periodic.get(k).copied().unwrap_or(false) {
                lo.set(k, lo.get(k) - layers * dx);
                hi.set(k, hi.get(k) + layers * dx);
            }
        }
        let (l, h): (Vec<f64>, Vec<f64>) = (0..V::DIM).map(|k| (lo.get(k), hi.get(k))).unzip();
        (lo, lattice_counts(&l, &h, dx))
    };
    let (_, n) = padded(dx);
    let total: f64 = n.iter().take(V::DIM).product();
    if solids.is_empty() {
        return (0.0, total, true);
    }
    let s = stride(total, V::DIM, limit);
    let (cdx, cdepth) = (dx * s, depth * s);
    let (lo, cn) = padded(cdx);
    let mut count = 0u64;
    let every = walk::<V>(lo, cn, cdx, 1.0, |p| {
        for geom in solids {
            if !geom.contains(p) {
                continue;
            }
            let c = geom.closest_surface_point(p);
            let d = (c - p).length();
            if d < cdepth && d > 0.0 {
                count += 1;
            }
            break;
        }
    });
    let (ctotal, mut scale) = (
        cn.iter().take(V::DIM).product::<f64>(),
        s.powi(V::DIM as i32 - 1),
    );
    if !every {
        // Sparser than the coarse lattice on some axis: scale by the samples.
        let seen: f64 = cn
            .iter()
            .take(V::DIM)
            .map(|&m| m.min(AXIS_CAP).max(1.0))
            .product();
        scale *= ctotal / seen.max(1.0);
    }
    (count as f64 * scale, total, s == 1.0 && every)
}
