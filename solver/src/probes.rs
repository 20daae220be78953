//! Probes (issue 16): the scene's `[[probe]]` list sampled during the run,
//! each at its own interval (down to every step), independent of the frame
//! output. A scene without probes builds no sampler: the run loop's only
//! cost is one `None` check per step.
//!
//! - **Point and line probes** interpolate with [`sph_core::interp`] (first-
//!   order MLS, Shepard fallback) over the fluid *and the ghost particles*
//!   within the support, so a probe on a wall reads the wall pressure the
//!   fluid sees. They work on a copy of the store with the equation of state
//!   and the ghost update applied at the sample time
//!   ([`crate::bodies::force_state`]), so sampling never changes the run.
//! - **Wave gauges** report the free-surface elevation along a vertical
//!   segment: walking down from its top end in steps of Δx/4, the first
//!   point where the fluid's kernel sum Σ_j W ΔV_j (fluid only, ≈ 1 inside
//!   the water, ≈ ½ on a flat surface) reaches ½, linearly interpolated
//!   between the last two points. NaN when the segment is dry; its top end
//!   when it is flooded.
//! - **Global series**: kinetic energy Σ ½ m|u|², potential energy
//!   −Σ m g·x (zero without gravity), fluid mass Σ m, fluid particle count,
//!   and the fluid force and torque on each body ([`crate::bodies`]).

use crate::fields::{Ctx, Fields};
use crate::scene::Scene;
use crate::stages::BodyTable;
use sph_core::interp::Interpolator;
use sph_core::{NeighborGrid, Vector};
use sph_scene::probes::{Probe, ProbeField, ProbeInterpolation, ProbeKind, Schedule};
use sph_wire::ProbeRecord;

/// The run's probes and their schedule.
#[derive(Debug)]
pub struct ProbeSampler {
    probes: Vec<Probe>,
    schedule: Schedule,
    bodies: Vec<usize>,
    due: Vec<usize>,
}

impl ProbeSampler {
    /// The sampler of `scene`'s probes; `None` when it has none.
    pub fn from_scene(scene: &Scene) -> Option<Self> {
        if scene.probes.is_empty() {
            return None;
        }
        Some(ProbeSampler {
            probes: scene.probes.clone(),
            schedule: Schedule::new(&scene.probes),
            bodies: scene.body_indices(),
            due: Vec::new(),
        })
    }

    /// The values of every probe due at time `t` (empty when none is due),
    /// one record per value. `f` is the store at `t`; `table` the moving
    /// bodies.
    pub fn sample<V: Vector>(
        &mut self,
        scene: &Scene,
        ctx: &Ctx<V>,
        f: &Fields<V>,
        table: Option<&BodyTable<V>>,
        t: f64,
    ) -> Vec<ProbeRecord> {
        self.schedule.due(t, &mut self.due);
        let mut out = Vec::new();
        if self.due.is_empty() {
            return out;
        }
        let needs_state = self
            .due
            .iter()
            .any(|&k| matches!(self.probes[k].kind, ProbeKind::Point | ProbeKind::Line));
        // Ghost values at t: a copy, the run's store is not touched.
        let state = needs_state.then(|| crate::bodies::force_state(scene, ctx, f, table, t));
        let grid = state.as_ref().map(|s| {
            let mut g = NeighborGrid::<V>::new(ctx.kernel.support(), ctx.periodic);
            g.rebuild(&s.pos);
            g
        });
        let mut bodies_now = None;
        for &k in &self.due {
            let p = &self.probes[k];
            let values: Vec<f64> = match p.kind {
                ProbeKind::Point | ProbeKind::Line => {
                    let (Some(s), Some(g)) = (&state, &grid) else {
                        continue;
                    };
                    interpolate(p, s, g, ctx)
                }
                ProbeKind::Gauge => vec![elevation(p, f, ctx)],
                ProbeKind::Global => {
                    let mut v = global(f, ctx);
                    if !self.bodies.is_empty() {
                        let states = bodies_now.get_or_insert_with(|| {
                            crate::bodies::body_states(scene, ctx, f, table, t)
                        });
                        for b in states.iter() {
                            let ft = [
                                b.force_pressure[0] + b.force_viscous[0],
                                b.force_pressure[1] + b.force_viscous[1],
                                b.force_pressure[2] + b.force_viscous[2],
                            ];
                            if V::DIM == 3 {
                                v.extend(ft);
                                v.extend(b.torque);
                            } else {
                                v.extend([ft[0], ft[1], b.torque[2]]);
                            }
                        }
                    }
                    v
                }
            };
            out.extend(
                values
                    .into_iter()
                    .enumerate()
                    .map(|(slot, value)| ProbeRecord {
                        value,
                        probe: k as u32,
                        slot: slot as u32,
                    }),
            );
        }
        out
    }
}

/// A point or line probe's values in slot order (field-major: every point of
/// the first field, then the next field).
fn interpolate<V: Vector>(
    p: &Probe,
    s: &Fields<V>,
    grid: &NeighborGrid<V>,
    ctx: &Ctx<V>,
) -> Vec<f64> {
    let ip = Interpolator {
        pos: &s.pos,
        vol: &s.vol,
        grid,
        kernel: ctx.kernel,
        dim: V::DIM,
    };
    let points = p.sample_points();
    let weights: Vec<Option<Vec<(usize, f64)>>> = points
        .iter()
        .map(|x| {
            let mut w = Vec::new();
            match p.interpolation {
                ProbeInterpolation::Mls => ip.weights(V::from_xyz(*x), &mut w),
                ProbeInterpolation::Shepard => ip.shepard_weights(V::from_xyz(*x), &mut w),
            }
            .map(|_| w)
        })
        .collect();
    let mut out = Vec::new();
    let mut column = |g: &dyn Fn(usize) -> f64| {
        for w in &weights {
            out.push(match w {
                Some(w) => sph_core::interp::apply(w, g),
                None => f64::NAN,
            });
        }
    };
    for field in p.fields() {
        match field {
            ProbeField::Pressure => column(&|j| s.pressure[j]),
            ProbeField::Density => column(&|j| s.rho[j]),
            ProbeField::Velocity => {
                for c in 0..V::DIM {
                    column(&|j| s.vel[j].to_xyz()[c]);
                }
            }
        }
    }
    out
}

/// The free-surface elevation along a gauge's vertical segment (see the
/// module doc).
fn elevation<V: Vector>(p: &Probe, f: &Fields<V>, ctx: &Ctx<V>) -> f64 {
    let (Some(a), Some(b)) = (p.from.as_deref(), p.to.as_deref()) else {
        return f64::NAN;
    };
    let d = V::DIM - 1;
    let (bottom, top) = (a[d], b[d]);
    let n = f.n_fluid;
    let mut grid = NeighborGrid::<V>::new(ctx.kernel.support(), ctx.periodic);
    grid.rebuild(&f.pos[..n]);
    let s2 = ctx.kernel.support2();
    let at = |y: f64| {
        let mut x = [0.0; 3];
        x[..d].copy_from_slice(&a[..d]);
        x[d] = y;
        let mut sum = 0.0;
        grid.for_each_near(&f.pos[..n], V::from_xyz(x), |j, _, r2| {
            if r2 < s2 {
                sum += ctx.kernel.w(r2.sqrt()) * f.vol[j];
            }
        });
        sum
    };
    let step = 0.25 * ctx.dx;
    let steps = ((top - bottom) / step).ceil().max(1.0) as usize;
    let mut above = (top, at(top));
    if above.1 >= 0.5 {
        return top;
    }
    for i in 1..=steps {
        let y = (top - i as f64 * step).max(bottom);
        let s = at(y);
        if s >= 0.5 {
            // Linear crossing between y (≥ ½) and the point above (< ½).
            let (ya, sa) = above;
            let w = (0.5 - s) / (sa - s);
            return y + w * (ya - y);
        }
        above = (y, s);
    }
    f64::NAN
}

/// Kinetic energy, potential energy, fluid mass and count of the fluid.
fn global<V: Vector>(f: &Fields<V>, ctx: &Ctx<V>) -> Vec<f64> {
    let n = f.n_fluid;
    let (mut ke, mut pe, mut mass) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let m = f.mass[i];
        ke += 0.5 * m * f.vel[i].length_squared();
        pe -= m * ctx.gravity.dot(f.pos[i]);
        mass += m;
    }
    vec![ke, pe, mass, n as f64]
}
