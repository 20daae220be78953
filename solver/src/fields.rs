//! The particle store (struct of arrays) and the constants every stage reads.
//!
//! Fluid particles occupy indices `0..n_fluid`; fixed ghost particles follow at
//! `n_fluid..n_fluid + n_ghost`. `pos`, `vel`, `rho`, `pressure` and `vol` span
//! both; the per-fluid arrays (`mass`, `id`, `ref_pos`, `flags`, scratch) span the
//! fluid only. Later effects (moving bodies, inflow/outflow, splitting) add
//! particles or change `mass`/`vol` per particle: nothing assumes equal masses.

use crate::geometry::GhostSpec;
use sph_core::{NeighborGrid, Periodicity, Vector, VerletList, WendlandC2};

/// Time derivatives of one fluid particle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Deriv<V: Vector> {
    /// Acceleration du/dt (m/s²).
    pub acc: V,
    /// Density rate dρ/dt (kg/m^D/s).
    pub drho: f64,
}

/// All particle data.
#[derive(Clone, Debug)]
pub struct Fields<V: Vector> {
    /// Number of fluid particles.
    pub n_fluid: usize,
    /// Positions (fluid, then ghosts).
    pub pos: Vec<V>,
    /// Velocities (fluid, then ghosts).
    pub vel: Vec<V>,
    /// Densities (fluid, then ghosts).
    pub rho: Vec<f64>,
    /// Pressures from the equation of state (fluid, then ghosts).
    pub pressure: Vec<f64>,
    /// Volumes ΔV = m/ρ (fluid) and Δx^D (ghosts).
    pub vol: Vec<f64>,
    /// Fluid masses.
    pub mass: Vec<f64>,
    /// Stable fluid ids.
    pub id: Vec<u64>,
    /// FTLE reference positions X (fluid).
    pub ref_pos: Vec<V>,
    /// Flag bits (fluid), see `sph_core::frame::flags`.
    pub flags: Vec<u32>,
    /// Ghost geometry (index g is particle `n_fluid + g`).
    pub ghosts: Vec<GhostSpec<V>>,
    /// Renormalisation matrices L_i (fluid), when a stage computes them.
    pub renorm: Vec<V::Matrix>,
    /// Renormalised density gradients (fluid), for the δ term.
    pub grad_rho: Vec<V>,
    /// Smallest eigenvalue of L_i⁻¹ (fluid), for free-surface detection.
    pub lambda: Vec<f64>,
    /// Outward unit normals estimated at the free surface (fluid).
    pub normal: Vec<V>,
    /// Derivatives from the last evaluation (fluid).
    pub deriv: Vec<Deriv<V>>,
    /// The Verlet neighbour list over all particles (radius 2h, skin 0.2 · 2h).
    pub grid: VerletList<V>,
    /// A grid over the fluid only, at the ghost interpolation radius.
    pub fluid_grid: NeighborGrid<V>,
}

/// Constants of a run, derived once from the scene.
#[derive(Clone, Debug)]
pub struct Ctx<V: Vector> {
    /// Kernel (Wendland C2, support 2h).
    pub kernel: WendlandC2,
    /// Kernel of the ghost mirror-point interpolation: h_i = max(h/2, 0.8Δx).
    pub interp_kernel: WendlandC2,
    /// Particle spacing Δx (m).
    pub dx: f64,
    /// Reference density ρ0.
    pub rho0: f64,
    /// Sound speed c0.
    pub c0: f64,
    /// Gravity (zero when the effect is absent; only stages that exist read it).
    pub gravity: V,
    /// Periodic axes.
    pub periodic: Periodicity,
    /// Ghost volume Δx^D.
    pub ghost_vol: f64,
}

impl<V: Vector> Fields<V> {
    /// Total particle count (fluid + ghosts).
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when there are no particles at all.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Permute the fluid particles: `perm[new] = old`. Keeps every per-fluid
    /// array consistent; ghosts stay where they are.
    pub fn permute_fluid(&mut self, perm: &[u32]) {
        fn apply<T: Copy>(v: &mut [T], perm: &[u32]) {
            let old: Vec<T> = v[..perm.len()].to_vec();
            for (new, &o) in perm.iter().enumerate() {
                v[new] = old[o as usize];
            }
        }
        apply(&mut self.pos, perm);
        apply(&mut self.vel, perm);
        apply(&mut self.rho, perm);
        apply(&mut self.pressure, perm);
        apply(&mut self.vol, perm);
        apply(&mut self.mass, perm);
        apply(&mut self.id, perm);
        apply(&mut self.ref_pos, perm);
        apply(&mut self.flags, perm);
        apply(&mut self.deriv, perm);
        apply(&mut self.normal, perm);
        apply(&mut self.lambda, perm);
        apply(&mut self.renorm, perm);
        apply(&mut self.grad_rho, perm);
    }
}
