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
        let state = needs_state.then(|| {
            let boxes: Vec<([f64; 3], [f64; 3])> = self
                .due
                .iter()
                .filter_map(|&k| point_box(&self.probes[k]))
                .collect();
            local_state(scene, ctx, f, table, t, &boxes)
        });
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

/// The box spanned by a point or line probe's sample points.
fn point_box(p: &Probe) -> Option<([f64; 3], [f64; 3])> {
    let pts = p.sample_points();
    let first = *pts.first()?;
    Some(pts.iter().fold((first, first), |(lo, hi), x| {
        (
            [0, 1, 2].map(|k| lo[k].min(x[k])),
            [0, 1, 2].map(|k| hi[k].max(x[k])),
        )
    }))
}

/// The store a probe reads at time `t`: the equation of state and the ghost
/// update applied ([`crate::bodies::force_state`]), but only over what the
/// probes' sample points (inside `boxes`) can see: the ghosts within one
/// kernel support of a box, and the fluid within reach of those ghosts'
/// mirror-point interpolation or of the points themselves. Every value an
/// interpolation at the points uses is then what the whole store gives, up
/// to the order of the sums (round-off); the cost is that of the probes'
/// neighbourhood, not of the run. Moving bodies (whose ghost table is indexed
/// over all ghosts) and periodic domains (whose reach wraps) use the whole
/// store.
fn local_state<V: Vector>(
    scene: &Scene,
    ctx: &Ctx<V>,
    f: &Fields<V>,
    table: Option<&BodyTable<V>>,
    t: f64,
    boxes: &[([f64; 3], [f64; 3])],
) -> Fields<V> {
    if table.is_some() || !ctx.periodic.is_none() {
        return crate::bodies::force_state(scene, ctx, f, table, t);
    }
    let n = f.n_fluid;
    let near = |x: V, margin: f64| {
        let x = x.to_xyz();
        boxes
            .iter()
            .any(|(lo, hi)| (0..V::DIM).all(|k| x[k] >= lo[k] - margin && x[k] <= hi[k] + margin))
    };
    let support = ctx.kernel.support();
    let ghosts: Vec<usize> = (0..f.ghosts.len())
        .filter(|&g| near(f.pos[n + g], support))
        .collect();
    let reach = ghosts
        .iter()
        .map(|&g| (f.ghosts[g].mirror - f.ghosts[g].pos).length())
        .fold(0.0f64, f64::max);
    let margin = support + reach + ctx.interp_kernel.support();
    let fluid: Vec<usize> = (0..n).filter(|&i| near(f.pos[i], margin)).collect();
    let all = || fluid.iter().copied().chain(ghosts.iter().map(|&g| n + g));
    let sub = Fields::new(
        fluid.len(),
        (
            all().map(|i| f.pos[i]).collect(),
            all().map(|i| f.vel[i]).collect(),
            all().map(|i| f.rho[i]).collect(),
        ),
        fluid.iter().map(|&i| f.mass[i]).collect(),
        ghosts.iter().map(|&g| f.ghosts[g]).collect(),
        ctx.ghost_vol,
        (
            sph_core::VerletList::new(support, 0.2 * support, ctx.periodic),
            NeighborGrid::new(ctx.interp_kernel.support(), ctx.periodic),
        ),
    );
    crate::bodies::force_state(scene, ctx, &sub, None, t)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Simulation;
    use glam::DVec2;

    /// The probes' local store gives what the whole store gives, at a
    /// state where that is not trivial: the Buchner dam break at Δx = H/20
    /// just after the impact on the right wall (t* = 2.6), where the wall
    /// pressure is far from linear (a first-order MLS of a linear field would
    /// hide a missing neighbour). Probes: the sensor on the wall, the bottom
    /// corner, a point inside the impact jet, a line across the tank's floor.
    /// Bound: 1e-10 relative to the largest value: the values differ only by
    /// the order of the sums. A margin of one kernel support (without the
    /// reach of the ghosts' mirror-point interpolation) misses fluid that
    /// the wall's ghosts read, and fails it (4.8e-7 of 5.6 at the sensor,
    /// checked by hand).
    #[test]
    fn the_local_store_reads_what_the_whole_store_reads() {
        let text = include_str!("../../scene/scenes/buchner_wall_pressure_2d.toml")
            .replace("dx = 0.025", "dx = 0.05")
            .replace("end = 7.5", "end = 2.6");
        let extra = r#"
[[probe]]
name = "corner"
kind = "point"
at = [5.366, 0.0]
fields = ["pressure", "density", "velocity"]
interval = 0.5
[[probe]]
name = "jet"
kind = "point"
at = [5.25, 0.35]
fields = ["pressure", "velocity"]
interval = 0.5
[[probe]]
name = "floor"
kind = "line"
from = [3.0, 0.02]
to = [5.366, 0.02]
points = 25
interval = 0.5
"#;
        let scene = Scene::parse(&(text + extra), std::path::Path::new("b.toml")).expect("probes");
        let mut sim = Simulation::<DVec2>::new(scene);
        sim.run(&mut [], &mut |_| {}).expect("run");
        let (scene, ctx, f) = (&sim.scene, &sim.ctx, &sim.fields);
        let whole = crate::bodies::force_state(scene, ctx, f, None, sim.time);
        let mut whole_grid = NeighborGrid::<DVec2>::new(ctx.kernel.support(), ctx.periodic);
        whole_grid.rebuild(&whole.pos);
        let mut peak = 0.0f64;
        for p in &scene.probes {
            let Some(b) = point_box(p) else { continue };
            let local = local_state(scene, ctx, f, None, sim.time, &[b]);
            let mut grid = NeighborGrid::<DVec2>::new(ctx.kernel.support(), ctx.periodic);
            grid.rebuild(&local.pos);
            let (a, w) = (
                interpolate(p, &local, &grid, ctx),
                interpolate(p, &whole, &whole_grid, ctx),
            );
            assert_eq!(a.len(), w.len());
            let scale = w.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let worst = a
                .iter()
                .zip(&w)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(worst <= 1e-10 * scale, "{}: {worst} of {scale}", p.name);
            if p.name == "sensor" {
                peak = w[0];
                // The point probes read a small part of the store.
                assert!(
                    3 * local.len() < whole.len(),
                    "{} of {}",
                    local.len(),
                    whole.len()
                );
            }
        }
        assert!(peak > 0.5, "the sensor is loaded at t* = 2.6: p = {peak}");
    }
}
