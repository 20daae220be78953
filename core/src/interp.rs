//! Kernel interpolation at arbitrary points: the one definition the solver's
//! probes and `replay probe` share, so a probe sampled during a run and the
//! same probe applied afterwards to the recorded frames agree to round-off.
//!
//! At a point x the estimate is the first-order (linear) moving-least-squares
//! fit over the particles within the kernel support 2h: minimise
//! Σ_j W(|x_j − x|) ΔV_j (f_j − a − g·(x_j − x))² and report a. It reproduces
//! a linear field exactly, also where the support holds particles on one side
//! only (a free surface, or a wall when the ghost particles are left out).
//! Where the fit is ill-conditioned (the particles in the support do not span
//! the D + 1 basis functions, e.g. a lone droplet) or would amplify the
//! particle values by more than [`AMPLIFICATION_MAX`] (a point off a thin
//! filament of particles), it falls back to the Shepard average
//! Σ W ΔV f / Σ W ΔV; with no particle in the support there is no estimate.
//!
//! The estimate is linear in the sampled values, a = Σ_j w_j f_j, so
//! [`Interpolator::weights`] computes the weights w_j once per point and any
//! number of fields (pressure, density, each velocity component) reuse them.

use crate::grid::NeighborGrid;
use crate::kernel::WendlandC2;
use crate::math::Vector;

/// How an estimate was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fit {
    /// The first-order (linear) MLS fit.
    Linear,
    /// The Shepard average (the linear fit was ill-conditioned).
    Shepard,
}

/// Pivot below this fraction of the largest diagonal entry of the moment
/// matrix: the fit is ill-conditioned.
pub const PIVOT_MIN: f64 = 1e-6;

/// Largest amplification Σ_j |w_j| of a linear fit: the estimate is
/// Σ_j w_j f_j, so particle noise is multiplied by up to this. In the bulk it
/// is 1; on a straight edge about 2, in a quarter-support corner 2.9, and at
/// a point one spacing outside an edge 4.3 (jittered lattice, h = 1.3Δx,
/// the unit tests). Above it the point lies outside the span of the
/// particles (off a thin jet or a filament of a few particles: a Buchner
/// run at H/80 read 1288 ρgH 4Δx from the wall where the Shepard average
/// read 18) and the Shepard average is used instead.
pub const AMPLIFICATION_MAX: f64 = 5.0;

/// Particles indexed for interpolation: positions, volumes ΔV and a cell grid
/// of search radius ≥ the kernel support built over those positions.
#[derive(Clone, Copy, Debug)]
pub struct Interpolator<'a, V: Vector> {
    /// Particle positions.
    pub pos: &'a [V],
    /// Particle volumes ΔV.
    pub vol: &'a [f64],
    /// The grid over `pos` (its radius must be at least the kernel support).
    pub grid: &'a NeighborGrid<V>,
    /// The kernel (support 2h).
    pub kernel: WendlandC2,
    /// Spatial dimension of the data (2 or 3; 2D data may be stored as 3D
    /// vectors with z = 0).
    pub dim: usize,
}

impl<V: Vector> Interpolator<'_, V> {
    /// The weights `(j, w_j)` of the estimate at `x` into `out` (cleared
    /// first), in the grid's fixed visiting order, and how they were made;
    /// `None` (and `out` empty) when no particle lies within the support.
    pub fn weights(&self, x: V, out: &mut Vec<(usize, f64)>) -> Option<Fit> {
        out.clear();
        let (s2, h) = (self.kernel.support2(), self.kernel.h);
        let n = self.dim.clamp(2, 3) + 1;
        let inv_h = 1.0 / h;
        // Normal equations of the weighted linear fit, offsets scaled by 1/h
        // so the entries are O(1). `out` first holds the raw weights W ΔV.
        let mut m = [[0.0f64; 4]; 4];
        let mut sw = 0.0;
        let mut offsets: Vec<[f64; 4]> = Vec::new();
        self.grid.for_each_near(self.pos, x, |j, xd, d2| {
            if d2 >= s2 {
                return;
            }
            let w = self.kernel.w(d2.sqrt()) * self.vol[j];
            if !(w > 0.0 && w.is_finite()) {
                return;
            }
            let d = (-xd).to_xyz(); // x_j − x
            let basis = [1.0, d[0] * inv_h, d[1] * inv_h, d[2] * inv_h];
            for a in 0..n {
                for b in 0..n {
                    m[a][b] += w * basis[a] * basis[b];
                }
            }
            sw += w;
            out.push((j, w));
            offsets.push(basis);
        });
        if out.is_empty() || !(sw > 0.0) {
            out.clear();
            return None;
        }
        // a = e1ᵀ M⁻¹ Σ_j W_j P_j f_j = Σ_j (W_j y·P_j) f_j with M y = e1
        // (M is symmetric).
        if let Some(y) = solve(m, [1.0, 0.0, 0.0, 0.0], n) {
            let lin: Vec<f64> = out
                .iter()
                .zip(&offsets)
                .map(|((_, w), p)| w * (0..n).map(|a| y[a] * p[a]).sum::<f64>())
                .collect();
            let amplification: f64 = lin.iter().map(|w| w.abs()).sum();
            if lin.iter().all(|w| w.is_finite()) && amplification <= AMPLIFICATION_MAX {
                for ((_, w), l) in out.iter_mut().zip(lin) {
                    *w = l;
                }
                return Some(Fit::Linear);
            }
        }
        let inv = 1.0 / sw;
        for (_, w) in out.iter_mut() {
            *w *= inv;
        }
        Some(Fit::Shepard)
    }

    /// The Shepard weights W_j ΔV_j / Σ W ΔV at `x` into `out` (cleared
    /// first): a convex average, never amplifying the particle values;
    /// `None` (and `out` empty) when no particle lies within the support.
    pub fn shepard_weights(&self, x: V, out: &mut Vec<(usize, f64)>) -> Option<Fit> {
        out.clear();
        let s2 = self.kernel.support2();
        let mut sw = 0.0;
        self.grid.for_each_near(self.pos, x, |j, _, d2| {
            if d2 >= s2 {
                return;
            }
            let w = self.kernel.w(d2.sqrt()) * self.vol[j];
            if w > 0.0 && w.is_finite() {
                sw += w;
                out.push((j, w));
            }
        });
        if out.is_empty() || !(sw > 0.0) {
            out.clear();
            return None;
        }
        let inv = 1.0 / sw;
        for (_, w) in out.iter_mut() {
            *w *= inv;
        }
        Some(Fit::Shepard)
    }

    /// The estimate of `f` at `x` and how it was made; `None` with no
    /// particle within the support.
    pub fn value(&self, x: V, f: impl Fn(usize) -> f64) -> Option<(f64, Fit)> {
        let mut w = Vec::new();
        let fit = self.weights(x, &mut w)?;
        Some((apply(&w, f), fit))
    }

    /// The kernel sum Σ_j W(|x_j − x|) ΔV_j at `x` (the Shepard
    /// normalisation; ≈ 1 inside a filled region, ≈ ½ on a flat free surface).
    pub fn kernel_sum(&self, x: V) -> f64 {
        let s2 = self.kernel.support2();
        let mut sw = 0.0;
        self.grid.for_each_near(self.pos, x, |j, _, d2| {
            if d2 < s2 {
                sw += self.kernel.w(d2.sqrt()) * self.vol[j];
            }
        });
        sw
    }
}

/// Σ_j w_j f(j) over weights from [`Interpolator::weights`].
pub fn apply(weights: &[(usize, f64)], f: impl Fn(usize) -> f64) -> f64 {
    weights.iter().map(|&(j, w)| w * f(j)).sum()
}

/// The solution of the n × n system `m y = rhs` by Gaussian elimination with
/// partial pivoting; `None` when a pivot is below [`PIVOT_MIN`] of the scale.
fn solve(mut m: [[f64; 4]; 4], mut rhs: [f64; 4], n: usize) -> Option<[f64; 4]> {
    let scale = (0..n).map(|i| m[i][i].abs()).fold(0.0, f64::max);
    if !(scale > 0.0) {
        return None;
    }
    for c in 0..n {
        let p = (c..n).max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))?;
        if m[p][c].abs() < PIVOT_MIN * scale {
            return None;
        }
        m.swap(c, p);
        rhs.swap(c, p);
        for r in c + 1..n {
            let k = m[r][c] / m[c][c];
            for j in c..n {
                m[r][j] -= k * m[c][j];
            }
            rhs[r] -= k * rhs[c];
        }
    }
    let mut x = [0.0f64; 4];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|j| m[r][j] * x[j]).sum();
        x[r] = (rhs[r] - s) / m[r][r];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Periodicity;
    use glam::{DVec2, DVec3};

    fn lattice(dx: f64, n: usize) -> Vec<DVec2> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                // Jittered lattice: the fit must not rely on symmetry.
                let jit = 0.2 * dx * (((i * 7 + j * 13) % 11) as f64 / 11.0 - 0.5);
                v.push(DVec2::new(
                    (i as f64 + 0.5) * dx + jit,
                    (j as f64 + 0.5) * dx - jit,
                ));
            }
        }
        v
    }

    fn grid_of<V: Vector>(pos: &[V], k: &WendlandC2) -> NeighborGrid<V> {
        let mut grid = NeighborGrid::new(k.support(), Periodicity::NONE);
        grid.rebuild(pos);
        grid
    }

    /// An interpolator over 2D data.
    fn planar<'a, V: Vector>(
        pos: &'a [V],
        vol: &'a [f64],
        grid: &'a NeighborGrid<V>,
        kernel: WendlandC2,
    ) -> Interpolator<'a, V> {
        Interpolator {
            pos,
            vol,
            grid,
            kernel,
            dim: 2,
        }
    }

    /// A linear field is reproduced to round-off inside, on the edge (a
    /// one-sided support, as at a wall) and at the corner; the Shepard average
    /// alone is off by O(h |∇f|) at the edge, which is why the fit is first
    /// order.
    #[test]
    fn linear_fields_are_exact_in_the_bulk_and_at_the_boundary() {
        let f = |x: DVec2| 1000.0 - 9810.0 * x.y + 3.0 * x.x;
        let (dx, h) = (0.02, 0.04);
        let pos = lattice(dx, 40);
        let vol = vec![dx * dx; pos.len()];
        let k = WendlandC2::new(2, h);
        let grid = grid_of(&pos, &k);
        let ip = planar(&pos, &vol, &grid, k);
        for x in [[0.4, 0.4], [0.0, 0.3], [0.3, 0.0], [0.0, 0.0]] {
            let x = DVec2::from_array(x);
            let (v, fit) = ip.value(x, |j| f(pos[j])).unwrap();
            assert_eq!(fit, Fit::Linear);
            let e = (v - f(x)).abs();
            assert!(e < 1e-8 * 9810.0, "{x:?}: {v} vs {} ({e})", f(x));
        }
        // Shepard at the bottom edge: biased upwards by about h·|∂f/∂y|.
        let x = DVec2::new(0.3, 0.0);
        let shep = pos
            .iter()
            .map(|p| k.w(p.distance(x)) * dx * dx * f(*p))
            .sum::<f64>()
            / ip.kernel_sum(x);
        assert!((shep - f(x)).abs() > 50.0, "Shepard bias {shep}");
        // Half a support on a straight edge: the kernel sum is about ½.
        let s = ip.kernel_sum(DVec2::new(0.4, 0.0));
        assert!((s - 0.5).abs() < 0.03, "{s}");
    }

    /// 2D data stored as 3D vectors (z = 0), as replay reads a 2D recording,
    /// gives the 2D fit, not a singular 3D one.
    #[test]
    fn planar_data_in_3d_vectors_uses_the_2d_fit() {
        let (dx, h) = (0.02, 0.04);
        let pos: Vec<DVec3> = lattice(dx, 20).iter().map(|p| p.extend(0.0)).collect();
        let vol = vec![dx * dx; pos.len()];
        let k = WendlandC2::new(2, h);
        let grid = grid_of(&pos, &k);
        let ip = planar(&pos, &vol, &grid, k);
        let (v, fit) = ip.value(DVec3::new(0.2, 0.0, 0.0), |j| pos[j].y).unwrap();
        assert_eq!(fit, Fit::Linear);
        assert!(v.abs() < 1e-12, "{v}");
    }

    #[test]
    fn outside_the_support_is_empty_and_a_lone_particle_falls_back() {
        let pos = vec![DVec2::new(0.1, 0.1)];
        let vol = vec![4e-4];
        let k = WendlandC2::new(2, 0.04);
        let grid = grid_of(&pos, &k);
        let ip = planar(&pos, &vol, &grid, k);
        assert!(ip.value(DVec2::new(3.0, 3.0), |_| 5.0).is_none());
        let (v, fit) = ip.value(DVec2::new(0.11, 0.1), |_| 5.0).unwrap();
        assert_eq!(fit, Fit::Shepard);
        assert!((v - 5.0).abs() < 1e-15);
    }

    /// Off a thin sheet of particles (two rows, as a jet running up a wall)
    /// the linear fit extrapolates: its weights sum to 1 but their absolute
    /// sum, the factor by which particle noise is amplified, is far above 1.
    /// The Shepard weights are a convex average: non-negative, summing to 1,
    /// so the estimate stays within the particle values.
    #[test]
    fn shepard_weights_are_convex_where_the_linear_fit_extrapolates() {
        let (dx, h) = (0.02, 0.026);
        let mut pos = Vec::new();
        for i in 0..30 {
            for j in 0..2 {
                pos.push(DVec2::new(i as f64 * dx, j as f64 * dx));
            }
        }
        let vol = vec![dx * dx; pos.len()];
        let k = WendlandC2::new(2, h);
        let grid = grid_of(&pos, &k);
        let ip = planar(&pos, &vol, &grid, k);
        let x = DVec2::new(0.3, dx + 0.8 * h);
        let mut w = Vec::new();
        assert_eq!(ip.weights(x, &mut w), Some(Fit::Linear));
        let (sum, abs) = w
            .iter()
            .fold((0.0, 0.0), |(s, a), (_, v)| (s + v, a + v.abs()));
        assert!((sum - 1.0).abs() < 1e-9, "{sum}");
        assert!(abs > 3.0, "linear-fit amplification {abs}");
        assert_eq!(ip.shepard_weights(x, &mut w), Some(Fit::Shepard));
        let sum: f64 = w.iter().map(|(_, v)| v).sum();
        assert!((sum - 1.0).abs() < 1e-12, "{sum}");
        assert!(w.iter().all(|(_, v)| *v >= 0.0));
        // Alternating noise ±1: the Shepard estimate stays within it.
        let noise = |j: usize| if j % 2 == 0 { 1.0 } else { -1.0 };
        assert!(apply(&w, noise).abs() <= 1.0);
        assert!(ip.shepard_weights(DVec2::new(3.0, 3.0), &mut w).is_none());
    }

    /// Beside a filament of particles (one row with a small transverse
    /// jitter, as a jet tip) the linear fit would read the transverse
    /// gradient off the jitter and amplify the values many times over; the
    /// estimate falls back to Shepard there. Legitimate one-sided fits (up to
    /// one spacing outside an edge) stay linear and within the bound.
    #[test]
    fn fits_that_would_amplify_noise_fall_back_to_shepard() {
        let (dx, h) = (0.02, 0.026);
        let pos: Vec<DVec2> = (0..30)
            .map(|i| DVec2::new(i as f64 * dx, if i % 2 == 0 { 0.02 } else { -0.02 } * dx))
            .collect();
        let vol = vec![dx * dx; pos.len()];
        let k = WendlandC2::new(2, h);
        let grid = grid_of(&pos, &k);
        let ip = planar(&pos, &vol, &grid, k);
        let mut w = Vec::new();
        let x = DVec2::new(0.3, 0.6 * h);
        assert_eq!(ip.weights(x, &mut w), Some(Fit::Shepard));
        assert!(w.iter().all(|(_, v)| *v >= 0.0));
        // The edge of a jittered lattice, moved out to one spacing beyond it.
        let pos = lattice(dx, 40);
        let vol = vec![dx * dx; pos.len()];
        let grid = grid_of(&pos, &k);
        let ip = planar(&pos, &vol, &grid, k);
        for s in 0..=20 {
            let x = DVec2::new(-0.001 * s as f64, 0.3);
            assert_eq!(ip.weights(x, &mut w), Some(Fit::Linear), "{x:?}");
            let a: f64 = w.iter().map(|(_, v)| v.abs()).sum();
            assert!(a <= AMPLIFICATION_MAX, "{x:?}: {a}");
        }
    }
}
