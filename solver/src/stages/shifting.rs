//! Particle shifting (Lind et al. 2012), once per step.
//!
//! In a scene with open boundaries the particles in the inflow and outflow
//! buffers are not shifted ([`Frozen`]): their positions belong to the
//! emitter's lanes, which the buffers carry with the prescribed stream. The
//! buffers' upstream and downstream ends have a truncated kernel, so their
//! ∇C is large and points out of the fluid; shifted, the lanes were pulled
//! apart and out of the buffer (the count of one open channel grew from 1200
//! to 3300). Fluid particles next to a buffer still see its particles as
//! neighbours in ∇C, so a buffer looks like more fluid to them. This is what
//! DualSPHysics does for its inlet/outlet ("inout") particles, whose
//! positions the inlet sets, and what SPHinXsys' open-channel cases do by
//! applying the transport-velocity correction to bulk particles only (the
//! buffer ends are indicated as surface there).

use super::{Buffers, Stage, StepCtx, NEAR_SURFACE_LAMBDA, RENORM_COND_MAX};
use crate::driver::par_for_each;
use crate::fields::{Array, Ctx, Fields};
use crate::geometry::SolidGeom;
use sph_core::{Matrix, Vector};
use sph_scene::NearWalls;
use std::sync::Arc;

/// Which particles shifting leaves where they are, by position.
pub trait Frozen<V: Vector>: Send + Sync + std::fmt::Debug {
    /// True when the particle at `x` is not shifted.
    fn frozen(&self, x: V) -> bool;
}

/// Every particle is shifted (a scene without open boundaries; the check
/// compiles away, so such a scene runs exactly as before).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoneFrozen;

impl<V: Vector> Frozen<V> for NoneFrozen {
    #[inline(always)]
    fn frozen(&self, _x: V) -> bool {
        false
    }
}

/// The particles in an inflow or outflow buffer are not shifted.
impl<V: Vector> Frozen<V> for Arc<Buffers<V>> {
    #[inline]
    fn frozen(&self, x: V) -> bool {
        self.in_buffer(x)
    }
}

/// What shifting does next to solid walls and bodies.
pub trait WallLayer<V: Vector>: Sync {
    /// The shift `dr` of the particle at `x`, adjusted for the walls near it.
    fn adjust(&self, x: V, dr: V) -> V;
}

/// Walls do not change the shift (`near_walls = "full"`, the default; the
/// call compiles away, so such a scene runs exactly as before).
#[derive(Clone, Copy, Debug, Default)]
pub struct BulkAtWalls;

impl<V: Vector> WallLayer<V> for BulkAtWalls {
    #[inline(always)]
    fn adjust(&self, _x: V, dr: V) -> V {
        dr
    }
}

/// Within `range` of a solid's surface the shift is tangential (`near_walls
/// = "tangential"`: its component along each near wall's normal is removed)
/// or zero (`"none"`). The solids are where they are at this step.
#[derive(Clone, Copy, Debug)]
pub struct WallNeighbourhood<'a, V: Vector> {
    /// The scene's solids at their current pose.
    pub solids: &'a [SolidGeom<V>],
    /// The layer's thickness (the kernel support, 2h).
    pub range: f64,
    /// No shift in the layer (else: tangential only).
    pub none: bool,
}

impl<V: Vector> WallLayer<V> for WallNeighbourhood<'_, V> {
    #[inline]
    fn adjust(&self, x: V, mut dr: V) -> V {
        for s in self.solids {
            if let Some((d, n)) = s.wall_distance(x) {
                if d < self.range {
                    if self.none {
                        return V::ZERO;
                    }
                    dr -= n * dr.dot(n);
                }
            }
        }
        dr
    }
}

/// The shifting stage; `SURFACE` removes the normal shift near the free
/// surface; `M` says which particles are not shifted.
#[derive(Clone, Copy, Debug)]
pub struct Shifting<const SURFACE: bool, M = NoneFrozen> {
    /// Shifting coefficient A.
    pub coefficient: f64,
    /// Reference velocity U of the scene (m/s).
    pub u_ref: f64,
    /// The particles left in place.
    pub frozen: M,
    /// Carry ρ and u to the shifted position to first order ([`correct`]).
    pub taylor_correction: bool,
    /// The shift within one kernel support of a wall ([`WallLayer`]).
    pub near_walls: NearWalls,
}

impl Shifting<false> {
    /// The stage, monomorphised on whether free-surface data exists and on
    /// whether there are open-boundary buffers (whose particles it skips).
    pub fn new<V: Vector>(
        coefficient: f64,
        u_ref: f64,
        surface: bool,
        buffers: Option<Arc<Buffers<V>>>,
        taylor_correction: bool,
        near_walls: NearWalls,
    ) -> Box<dyn Stage<V>> {
        match (surface, buffers) {
            (true, None) => Box::new(Shifting::<true> {
                coefficient,
                u_ref,
                frozen: NoneFrozen,
                taylor_correction,
                near_walls,
            }),
            (false, None) => Box::new(Shifting::<false> {
                coefficient,
                u_ref,
                frozen: NoneFrozen,
                taylor_correction,
                near_walls,
            }),
            (true, Some(b)) => Box::new(Shifting::<true, _> {
                coefficient,
                u_ref,
                frozen: b,
                taylor_correction,
                near_walls,
            }),
            (false, Some(b)) => Box::new(Shifting::<false, _> {
                coefficient,
                u_ref,
                frozen: b,
                taylor_correction,
                near_walls,
            }),
        }
    }
}

impl<V: Vector, const SURFACE: bool, M: Frozen<V>> Stage<V> for Shifting<SURFACE, M> {
    fn name(&self) -> &'static str {
        "particle shifting"
    }
    fn writes(&self) -> &'static [Array] {
        if self.taylor_correction {
            &[
                Array::Pos,
                Array::RefPos,
                Array::Rho,
                Array::Vel,
                Array::Pressure,
                Array::Vol,
            ]
        } else {
            &[Array::Pos, Array::RefPos]
        }
    }
    fn run(&self, f: &mut Fields<V>, cx: &StepCtx<'_, V>) {
        f.grid.update(&f.pos);
        let n = f.n_fluid;
        let mut out = Vec::new();
        let coeffs = (self.coefficient, self.u_ref, cx.dt);
        // One dispatch per step on the wall treatment, none per particle.
        match self.near_walls {
            NearWalls::Full => shift_vectors_over::<V, SURFACE, M, _, _>(
                f,
                &f.grid,
                cx.consts,
                coeffs,
                &self.frozen,
                &BulkAtWalls,
                &mut out,
            ),
            mode => {
                let layer = WallNeighbourhood {
                    solids: cx.solids,
                    range: cx.consts.kernel.support(),
                    none: mode == NearWalls::None,
                };
                shift_vectors_over::<V, SURFACE, M, _, _>(
                    f,
                    &f.grid,
                    cx.consts,
                    coeffs,
                    &self.frozen,
                    &layer,
                    &mut out,
                )
            }
        }
        if self.taylor_correction {
            correct(f, cx.consts, &out);
        }
        par_for_each((&mut f.pos[..n], &mut out[..]), |_, (x, d)| *x += *d);
        f.wrap_fluid(&cx.consts.periodic);
    }
}

/// The first-order Taylor correction of a shift by `dr` (one per fluid
/// particle, not yet applied): ρ_i ← ρ_i + δr_i · ∇ρ_i and u_i ← u_i +
/// (∇u_i) δr_i, with the renormalised gradients ∇φ_i = L_iᵀ Σ_j (φ_j − φ_i)
/// ∇_i W_ij ΔV_j over the current neighbours (ghosts included), all taken
/// before any particle moves. Exact for linear ρ and u where L_i is well
/// conditioned; elsewhere L_i = I. Pressure and volume follow the new ρ
/// (p = c0² (ρ − ρ0), ΔV = m/ρ), so the output is consistent. The mass of each
/// particle is unchanged; the momentum changes by m_i (∇u_i) δr_i.
pub fn correct<V: Vector>(f: &mut Fields<V>, ctx: &Ctx<V>, dr: &[V]) {
    let n = f.n_fluid;
    let kernel = &ctx.kernel;
    let mut delta: Vec<(f64, V)> = vec![(0.0, V::ZERO); n];
    {
        let (pos, rho, vel, vol, grid) = (&f.pos, &f.rho, &f.vel, &f.vol, &f.grid);
        par_for_each(&mut delta[..], |i, d| {
            let s = dr[i];
            if s.length_squared() == 0.0 {
                return;
            }
            let (mut m, mut gr, mut gu) = (V::Matrix::ZERO, V::ZERO, V::Matrix::ZERO);
            let (rhoi, ui) = (rho[i], vel[i]);
            grid.for_each_neighbor(pos, i, |j, xij, r2| {
                let gw = kernel.grad(xij, r2.sqrt()) * vol[j];
                m += (-xij).outer(gw);
                gr += gw * (rho[j] - rhoi);
                gu += (vel[j] - ui).outer(gw);
            });
            let l = if m.condition_estimate() < RENORM_COND_MAX {
                m.inverse()
            } else {
                V::Matrix::IDENTITY
            };
            // ∇ρ = Lᵀ gr; ∇u = G L, (∇u)[a][c] ≈ ∂u_a/∂x_c.
            *d = (l.transpose().mul_vec(gr).dot(s), gu.mul_mat(&l).mul_vec(s));
        });
    }
    let c2 = ctx.c0 * ctx.c0;
    let rho0 = ctx.rho0;
    let mass = &f.mass[..n];
    let lanes = (
        &mut f.rho[..n],
        &mut f.vel[..n],
        &mut f.pressure[..n],
        &mut f.vol[..n],
    );
    par_for_each(lanes, |i, (r, u, p, v)| {
        let (drho, du) = delta[i];
        *r += drho;
        *u += du;
        *p = c2 * (*r - rho0);
        *v = mass[i] / *r;
    });
}

/// Who a particle's neighbours are, for [`shift_vectors_over`]: the Verlet
/// list, or the dual scheme's pair list of the advection step.
pub trait NeighbourWalk<V: Vector>: Sync {
    /// Call `f(j, x_i − x_j, r²)` for every neighbour `j ≠ i` within the
    /// kernel support at the positions `pos`.
    fn walk<F: FnMut(usize, V, f64)>(&self, pos: &[V], i: usize, f: F);
}

impl<V: Vector> NeighbourWalk<V> for sph_core::VerletList<V> {
    #[inline]
    fn walk<F: FnMut(usize, V, f64)>(&self, pos: &[V], i: usize, f: F) {
        self.for_each_neighbor(pos, i, f)
    }
}

/// Particle shifting (Lind et al. 2012, in the δ⁺-SPH scaling of Sun et al.
/// 2017): δr_i = −A h U Δt ∇C_i with the reference velocity U (not the local
/// |u_i|, which vanishes at stagnation points where disorder starts), with
/// ∇C_i = Σ_j [1 + 0.2 (W_ij / W(Δx))⁴] ∇_i W_ij ΔV_j; on free-surface particles
/// the normal component is removed, δr = (I − n⊗n) δr, on free-surface
/// particles and on particles with λ < [`NEAR_SURFACE_LAMBDA`]. |δr| is capped
/// at 0.1 Δx. Particles that `frozen` names are not shifted (they still
/// count as neighbours of the others).
///
/// The displacements for a step of `dt` (coefficients `(A, U, Δt)`) go into
/// `out` (one per fluid particle) without moving any particle: the stage
/// adds them, the dual scheme applies them once per acoustic sub-step.
/// `grid` names the neighbours (the Verlet list, or the dual scheme's pair
/// list); `walls` adjusts the shift next to solids ([`WallLayer`]).
pub fn shift_vectors_over<
    V: Vector,
    const SURFACE: bool,
    M: Frozen<V>,
    G: NeighbourWalk<V>,
    W: WallLayer<V>,
>(
    f: &Fields<V>,
    grid: &G,
    ctx: &Ctx<V>,
    (a, u_ref, dt): (f64, f64, f64),
    frozen: &M,
    walls: &W,
    out: &mut Vec<V>,
) {
    let n = f.n_fluid;
    let (pos, vol, flags, normal, lambda) = (&f.pos, &f.vol, &f.flags, &f.normal, &f.lambda);
    let kernel = &ctx.kernel;
    let wdx = kernel.w(ctx.dx);
    let h = kernel.h;
    let cap = 0.1 * ctx.dx;
    out.clear();
    out.resize(n, V::ZERO);
    par_for_each(&mut out[..], |i, o| {
        if frozen.frozen(pos[i]) {
            return;
        }
        let mut gc = V::ZERO;
        grid.walk(pos, i, |j, xij, r2| {
            let r = r2.sqrt();
            let q = kernel.w(r) / wdx;
            let q2 = q * q;
            gc += kernel.grad(xij, r) * ((1.0 + 0.2 * q2 * q2) * vol[j]);
        });
        let mut dr = gc * (-a * h * u_ref * dt);
        // Free-surface particles and their neighbourhood (kernel deficiency
        // λ < NEAR_SURFACE_LAMBDA) shift only tangentially: a normal shift there
        // would inflate the free surface and add potential energy.
        if SURFACE
            && (flags[i] & sph_core::frame::flags::FREE_SURFACE != 0
                || lambda[i] < NEAR_SURFACE_LAMBDA)
        {
            let nr = normal[i];
            dr -= nr * dr.dot(nr);
        }
        dr = walls.adjust(pos[i], dr);
        let l = dr.length();
        if l > cap {
            dr = dr * (cap / l);
        }
        *o = dr;
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Simulation;
    use crate::Scene;
    use glam::DVec2;

    /// A 1 × 1 box of 20 × 20 particles with free edges (no walls, not
    /// periodic), jittered by up to 0.2 Δx.
    fn sim() -> Simulation<DVec2> {
        jittered("[effects.shifting]\ntaylor_correction = true\n")
    }

    /// The 1 × 1 box of [`sim`] with the scene lines `extra` appended,
    /// jittered by up to 0.2 Δx.
    fn jittered(extra: &str) -> Simulation<DVec2> {
        let text = r#"name = "box"
dim = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[resolution]
dx = 0.05
[time]
end = 0.1
output_interval = 0.05
[fluid]
rho0 = 1000.0
c0 = 10.0
[[fluid-block]]
min = [0.0, 0.0]
max = [1.0, 1.0]
"#
        .to_string()
            + extra;
        let scene = Scene::parse(&text, std::path::Path::new("box.toml")).expect("scene");
        let mut s = Simulation::<DVec2>::new(scene);
        let n = s.fields.n_fluid;
        for i in 0..n {
            let k = i as f64;
            s.fields.pos[i] += DVec2::new((1.3 * k).sin(), (0.7 * k).cos()) * 0.01;
        }
        s.fields.grid.rebuild(&s.fields.pos);
        s
    }

    /// Linear ρ and u are carried to the shifted position exactly (to
    /// round-off), edges and corners included: the renormalised gradient is
    /// exact for linear fields. Without the correction the error is
    /// |δr · ∇φ|, here up to 0.25 kg/m³ in ρ and 2.5e-3 m/s in u (checked:
    /// the assertion then fails by that much).
    #[test]
    fn linear_density_and_velocity_follow_the_shift_exactly() {
        let mut s = sim();
        let n = s.fields.n_fluid;
        let rho = |x: DVec2| 1000.0 + 5.0 * x.x - 3.0 * x.y;
        let vel = |x: DVec2| DVec2::new(0.2 + 0.05 * x.x - 0.04 * x.y, -0.1 + 0.03 * x.x);
        for i in 0..n {
            let x = s.fields.pos[i];
            s.fields.rho[i] = rho(x);
            s.fields.vel[i] = vel(x);
        }
        equation_of_state_volumes(&mut s);
        let dr: Vec<DVec2> = (0..n)
            .map(|i| {
                let k = i as f64;
                DVec2::new((2.1 * k).cos(), (0.9 * k).sin()) * 0.05 * 0.05
            })
            .collect();
        let ctx = s.ctx.clone();
        correct(&mut s.fields, &ctx, &dr);
        let (mut er, mut eu) = (0.0f64, 0.0f64);
        for i in 0..n {
            let x = s.fields.pos[i] + dr[i];
            er = er.max((s.fields.rho[i] - rho(x)).abs());
            eu = eu.max((s.fields.vel[i] - vel(x)).length());
            let p = ctx.c0 * ctx.c0 * (s.fields.rho[i] - ctx.rho0);
            assert!((s.fields.pressure[i] - p).abs() < 1e-9);
            assert!((s.fields.vol[i] - s.fields.mass[i] / s.fields.rho[i]).abs() < 1e-18);
        }
        assert!(er < 1e-9 && eu < 1e-12, "ρ off by {er}, u off by {eu}");
    }

    /// The volumes of the jittered particles that make ∇φ exact: m/ρ with the
    /// lattice mass, as the equation of state sets them.
    fn equation_of_state_volumes(s: &mut Simulation<DVec2>) {
        let ctx = s.ctx.clone();
        crate::stages::equation_of_state(&mut s.fields, &ctx);
    }

    /// `near_walls`: in a walled box with a jittered fluid, the shift of a
    /// particle within one kernel support of a wall has no component along
    /// that wall's normal (`"tangential"`) or is zero (`"none"`); beyond it,
    /// and everywhere with `"full"`, it is the bulk shift bit for bit. The
    /// jitter gives the wall particles a shift into or out of the wall
    /// (asserted, so the test would fail if the layer did nothing).
    #[test]
    fn near_walls_removes_the_normal_shift_in_the_wall_layer() {
        let mut s = jittered(
            "[[solid]]\nshape = { type = \"container\", min = [0.0, 0.0], max = [1.0, 1.0] }\n[effects.shifting]\n",
        );
        let n = s.fields.n_fluid;
        equation_of_state_volumes(&mut s);
        let (f, ctx) = (&s.fields, &s.ctx);
        let solids = s.solids.clone();
        let coeffs = (4.0, 1.0, 1e-3);
        let run = |w: &dyn Fn(&mut Vec<DVec2>)| {
            let mut out = Vec::new();
            w(&mut out);
            out
        };
        let bulk = run(&|o| {
            shift_vectors_over::<DVec2, false, NoneFrozen, _, _>(
                f,
                &f.grid,
                ctx,
                coeffs,
                &NoneFrozen,
                &BulkAtWalls,
                o,
            )
        });
        let layer = |none| WallNeighbourhood {
            solids: &solids,
            range: ctx.kernel.support(),
            none,
        };
        let (lt, ln) = (layer(false), layer(true));
        let tangential = run(&|o| {
            shift_vectors_over::<DVec2, false, NoneFrozen, _, _>(
                f,
                &f.grid,
                ctx,
                coeffs,
                &NoneFrozen,
                &lt,
                o,
            )
        });
        let none = run(&|o| {
            shift_vectors_over::<DVec2, false, NoneFrozen, _, _>(
                f,
                &f.grid,
                ctx,
                coeffs,
                &NoneFrozen,
                &ln,
                o,
            )
        });
        let support = ctx.kernel.support();
        let (mut in_layer, mut normal_bulk) = (0, 0.0f64);
        for i in 0..n {
            let x = f.pos[i];
            let near: Vec<DVec2> = solids
                .iter()
                .filter_map(|g| g.wall_distance(x))
                .filter(|(d, _)| *d < support)
                .map(|(_, nrm)| nrm)
                .collect();
            if near.is_empty() {
                assert_eq!(tangential[i], bulk[i], "particle {i} away from the walls");
                assert_eq!(none[i], bulk[i], "particle {i} away from the walls");
                continue;
            }
            in_layer += 1;
            assert_eq!(none[i], DVec2::ZERO, "particle {i}");
            for nrm in near {
                normal_bulk = normal_bulk.max(bulk[i].dot(nrm).abs());
                assert!(
                    tangential[i].dot(nrm).abs() < 1e-18,
                    "particle {i}: {}",
                    tangential[i]
                );
            }
        }
        assert!(
            in_layer > 50 && in_layer < n,
            "{in_layer} of {n} in the layer"
        );
        assert!(
            normal_bulk > 1e-6,
            "the bulk shift has a normal part: {normal_bulk}"
        );
    }
}
