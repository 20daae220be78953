//! Measurements for a distributed-memory solver (issue 19's plan,
//! `docs/scale-out.md`): how a run's particles would split over P ranks and
//! what each rank would have to receive per step. Nothing here runs on
//! several processes; it measures the solver's own frames.
//!
//! - **Decompositions.** `Slabs`: P slabs of equal particle count along the
//!   axis of the largest extent. `Curve`: P equal chunks of the Morton order
//!   the solver already sorts its particles by ([`NeighborGrid::spatial_order`]
//!   over cells of the kernel support), the space-filling-curve version of
//!   recursive bisection.
//! - **Halo.** Rank r needs every particle of another rank within the halo
//!   width of one of its own: the kernel support 2h plus a skin for what
//!   moves before the next exchange of positions. A particle is counted
//!   once for each other rank that needs it (it is sent once to each).
//! - **Migration.** Between two frames, the particles whose rank changed
//!   with each frame decomposed afresh (matched by id); and over an FTLE⁺
//!   lag, those whose rank at frame k + L differs from frame k: the
//!   daemon's matching partners that live on another rank.
//!
//! Cost: one neighbour grid and one neighbour pass, O(N) per frame and per
//! P.

use sph_core::{FrameView, NeighborGrid, Periodicity, Vector};
use std::collections::HashMap;

/// How the particles are split over ranks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Decomposition {
    /// Equal-count slabs along the axis of the largest extent.
    Slabs,
    /// Equal chunks of the Morton order over kernel-support cells.
    Curve,
}

impl Decomposition {
    /// The name used in tables.
    pub fn name(self) -> &'static str {
        match self {
            Decomposition::Slabs => "slabs",
            Decomposition::Curve => "curve",
        }
    }
}

/// The rank (0..ranks) of every particle at `pos` (`cell`: the cell size of
/// the Morton order, the kernel support).
pub fn assign<V: Vector>(pos: &[V], ranks: usize, d: Decomposition, cell: f64) -> Vec<u32> {
    let n = pos.len();
    let order: Vec<u32> = match d {
        Decomposition::Slabs => {
            let (lo, hi) = pos.iter().fold(
                (V::splat(f64::INFINITY), V::splat(f64::NEG_INFINITY)),
                |(lo, hi), &p| (lo.min_by_component(p), hi.max_by_component(p)),
            );
            let ext = hi - lo;
            let axis = (0..V::DIM)
                .max_by(|&a, &b| ext.get(a).total_cmp(&ext.get(b)))
                .unwrap_or(0);
            let mut o: Vec<u32> = (0..n as u32).collect();
            o.sort_by(|&a, &b| {
                pos[a as usize]
                    .get(axis)
                    .total_cmp(&pos[b as usize].get(axis))
            });
            o
        }
        Decomposition::Curve => {
            let mut grid = NeighborGrid::<V>::new(cell, Periodicity::NONE);
            grid.rebuild(pos);
            grid.spatial_order(pos)
        }
    };
    let mut rank = vec![0u32; n];
    let ranks = ranks.max(1);
    for (k, &i) in order.iter().enumerate() {
        rank[i as usize] = ((k * ranks) / n.max(1)) as u32;
    }
    rank
}

/// What the ranks of one decomposition exchange per halo update.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HaloStats {
    /// Particles per rank, most loaded.
    pub max_own: usize,
    /// Halo particles received, summed over ranks.
    pub halo_total: usize,
    /// Halo particles received by the rank that receives most.
    pub halo_max: usize,
    /// The most other ranks one rank receives from.
    pub partners_max: usize,
}

/// The halo of the decomposition `rank` of the particles at `pos` for a
/// halo width `radius`.
pub fn halo<V: Vector>(pos: &[V], rank: &[u32], ranks: usize, radius: f64) -> HaloStats {
    let mut grid = NeighborGrid::<V>::new(radius, Periodicity::NONE);
    grid.rebuild(pos);
    let mut own = vec![0usize; ranks];
    let mut recv = vec![0usize; ranks];
    let mut partners = vec![vec![false; ranks]; ranks];
    let mut seen: Vec<u32> = Vec::new();
    for i in 0..pos.len() {
        let ri = rank[i];
        own[ri as usize] += 1;
        seen.clear();
        grid.for_each_neighbor(pos, i, |j, _, _| {
            let rj = rank[j];
            if rj != ri && !seen.contains(&rj) {
                seen.push(rj);
            }
        });
        for &r in &seen {
            recv[r as usize] += 1;
            partners[r as usize][ri as usize] = true;
        }
    }
    HaloStats {
        max_own: own.iter().copied().max().unwrap_or(0),
        halo_total: recv.iter().sum(),
        halo_max: recv.iter().copied().max().unwrap_or(0),
        partners_max: partners
            .iter()
            .map(|p| p.iter().filter(|b| **b).count())
            .max()
            .unwrap_or(0),
    }
}

/// Particles (matched by id) whose rank differs between two assignments;
/// ids present in only one of them are not counted.
pub fn migrated(a: &HashMap<u64, u32>, ids: &[u64], rank: &[u32]) -> usize {
    ids.iter()
        .zip(rank)
        .filter(|(id, r)| a.get(id).is_some_and(|ra| ra != *r))
        .count()
}

/// One frame's measurements for every rank count and decomposition.
#[derive(Clone, Debug)]
pub struct FrameHalo {
    /// Frame time (s).
    pub time: f64,
    /// Fluid particles.
    pub particles: usize,
    /// Per (ranks, decomposition): the halo, the particles whose rank
    /// changed since the previous frame, and those whose rank differs from
    /// the frame `lag` frames earlier.
    pub rows: Vec<(usize, Decomposition, HaloStats, usize, Option<usize>)>,
}

/// A [`sph_core::FrameSink`] that measures the halo of every frame for each
/// rank count and decomposition.
pub struct HaloSink {
    /// Rank counts to measure.
    pub ranks: Vec<usize>,
    /// The halo width (m): 2h plus the skin.
    pub radius: f64,
    /// The FTLE⁺ lag (frames) for the partner-migration count.
    pub lag: usize,
    /// The measurements, one per frame.
    pub frames: Vec<FrameHalo>,
    history: Vec<HashMap<(usize, Decomposition), HashMap<u64, u32>>>,
}

impl HaloSink {
    /// Measure `ranks` with halo width `radius` and FTLE⁺ lag `lag` frames.
    pub fn new(ranks: Vec<usize>, radius: f64, lag: usize) -> Self {
        Self {
            ranks,
            radius,
            lag,
            frames: Vec::new(),
            history: Vec::new(),
        }
    }
}

impl<V: Vector> sph_core::FrameSink<V> for HaloSink {
    fn write(&mut self, f: &FrameView<'_, V>) -> Result<(), sph_core::SinkWriteError> {
        let cell = 2.0 * f.h;
        let mut rows = Vec::new();
        let mut now = HashMap::new();
        for &p in &self.ranks {
            for d in [Decomposition::Slabs, Decomposition::Curve] {
                let rank = assign(f.pos, p, d, cell);
                let stats = halo(f.pos, &rank, p, self.radius);
                let prev = self.history.last().and_then(|h| h.get(&(p, d)));
                let moved = prev.map_or(0, |a| migrated(a, f.id, &rank));
                let lagged = self
                    .history
                    .len()
                    .checked_sub(self.lag)
                    .and_then(|k| self.history[k].get(&(p, d)))
                    .map(|a| migrated(a, f.id, &rank));
                rows.push((p, d, stats, moved, lagged));
                now.insert((p, d), f.id.iter().copied().zip(rank).collect());
            }
        }
        self.history.push(now);
        if self.history.len() > self.lag + 1 {
            self.history.remove(0);
        }
        self.frames.push(FrameHalo {
            time: f.time,
            particles: f.pos.len(),
            rows,
        });
        Ok(())
    }
}

/// Options of `solver halo`.
#[derive(Debug, clap::Args, Clone)]
pub struct HaloArgs {
    /// Scene file (TOML).
    pub scene: std::path::PathBuf,
    /// Rank counts, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "2,4,8,16,32,64")]
    pub ranks: Vec<usize>,
    /// Override the scene's end time (s).
    #[arg(long)]
    pub end: Option<f64>,
    /// FTLE⁺ lag in frames for the partner-migration count (default: the
    /// scene's forward horizon, else a tenth of the frames).
    #[arg(long)]
    pub lag: Option<usize>,
    /// Bytes of one halo particle per exchange (default: position,
    /// velocity, density, pressure and volume in f64: 56 in 2D, 72 in 3D).
    #[arg(long)]
    pub bytes: Option<usize>,
}

/// A link's bandwidth (bit/s) and per-message latency (s).
pub const LINKS: [(&str, f64, f64); 2] = [("10 Gb/s", 10e9, 20e-6), ("100 Gb/s", 100e9, 2e-6)];

/// The report of `solver halo`: the scene run to its end on this process,
/// every frame's halo measured, and a Markdown table of the last frame with
/// the communication-to-computation ratio per step it implies.
pub fn report(a: &HaloArgs) -> anyhow::Result<String> {
    use std::fmt::Write as _;
    let text = sph_scene::read_scene_text(&a.scene)?;
    let mut scene = crate::scene::Scene::parse(&text, &a.scene)?;
    if let Some(end) = a.end {
        scene.time.end = end;
    }
    scene.preflight(&a.scene, false)?;
    let frames_total = (scene.time.end / scene.time.output_interval)
        .round()
        .max(1.0) as usize;
    let lag = a.lag.unwrap_or_else(|| {
        scene
            .ftle
            .forward_horizon
            .map(|t| (t / scene.time.output_interval).round() as usize)
            .unwrap_or(frames_total / 10)
            .max(1)
    });
    let dim = scene.dim;
    let h = scene.h();
    let integrator = scene.time.integrator;
    let (sink, summary) = if dim == 2 {
        run_with::<glam::DVec2>(scene, &a.ranks, h, lag)?
    } else {
        run_with::<glam::DVec3>(scene, &a.ranks, h, lag)?
    };
    let bytes = a.bytes.unwrap_or(if dim == 2 { 56 } else { 72 });
    let threads = rayon::current_num_threads();
    // Core time of one particle-step on this machine, from this run.
    let t_ps = summary.wall * threads as f64
        / (summary.fluid_particles as f64 * summary.steps.max(1) as f64);
    let exchanges = match summary.sub_steps {
        // Dual: the advection step's rebuild and two passes per sub-step.
        Some(k) => 1.0 + 2.0 * k as f64 / summary.steps.max(1) as f64,
        // RK4 / symplectic: each derivative evaluation and the post-step
        // corrections see moved neighbours.
        None if integrator == sph_scene::Integrator::Rk4 => 5.0,
        None => 3.0,
    };
    let last = sink
        .frames
        .last()
        .ok_or_else(|| anyhow::anyhow!("no frame was written"))?;
    let mean_moved = |p: usize, d: Decomposition| {
        let v: Vec<usize> = sink.frames[1..]
            .iter()
            .flat_map(|f| f.rows.iter().filter(|r| r.0 == p && r.1 == d).map(|r| r.3))
            .collect();
        v.iter().sum::<usize>() as f64 / v.len().max(1) as f64
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: {dim}D, {} fluid particles at t = {:.3} s, {} steps, h = {h:.4} m, halo width {:.4} m (2h plus the skin), {integrator:?}, {exchanges:.1} halo exchanges per step, {bytes} B per halo particle, {:.3e} core-s per particle-step here ({threads} threads)",
        a.scene.display(),
        last.particles,
        last.time,
        summary.steps,
        sink.radius,
        t_ps
    );
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "| ranks | split | particles/rank | halo (max rank) | halo/own | partners | moved/frame | moved over L = {lag} | comm/comp {} | comm/comp {} |",
        LINKS[0].0, LINKS[1].0
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for (p, d, st, _, lagged) in &last.rows {
        let comp = st.max_own as f64 * t_ps;
        let ratio = |(_, bw, lat): (&str, f64, f64)| {
            exchanges * (lat * st.partners_max as f64 + (st.halo_max * bytes * 8) as f64 / bw)
                / comp
        };
        let _ = writeln!(
            out,
            "| {p} | {} | {} | {} | {:.1}% | {} | {:.0} | {} | {:.3} | {:.3} |",
            d.name(),
            st.max_own,
            st.halo_max,
            100.0 * st.halo_max as f64 / st.max_own.max(1) as f64,
            st.partners_max,
            mean_moved(*p, *d),
            lagged.map_or("–".to_string(), |m| m.to_string()),
            ratio(LINKS[0]),
            ratio(LINKS[1]),
        );
    }
    Ok(out)
}

fn run_with<V: Vector>(
    scene: crate::scene::Scene,
    ranks: &[usize],
    h: f64,
    lag: usize,
) -> anyhow::Result<(HaloSink, crate::sim::RunSummary)> {
    let mut sim = crate::sim::Simulation::<V>::new(scene);
    // Skin: what the fastest particle moves in one step at the scene's
    // reference velocity (the exchange happens once per derivative pass).
    let dt = sim.next_dt();
    let u = sim.scene.reference_velocity();
    let mut sink = HaloSink::new(ranks.to_vec(), 2.0 * h + u * dt, lag);
    let summary = sim.run(&mut [&mut sink], &mut |_| {})?;
    Ok((sink, summary))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    /// A 100 × 50 lattice of spacing 1 cut into 2 slabs along x (its long
    /// axis) with a halo width of 2.5: each rank receives the 2 columns
    /// beside the cut (x ≤ 2.5 away: columns 47–48 for the right rank, 50–51
    /// for the left), 2 × 50 particles each, 200 in all, from one partner;
    /// the curve's halves of a Morton order are as balanced and their cut is
    /// no shorter here.
    #[test]
    fn two_slabs_of_a_lattice_exchange_the_columns_within_the_halo_width() {
        let pos: Vec<DVec2> = (0..5000)
            .map(|i| DVec2::new((i % 100) as f64, (i / 100) as f64))
            .collect();
        let rank = assign(&pos, 2, Decomposition::Slabs, 2.5);
        assert_eq!(rank.iter().filter(|r| **r == 0).count(), 2500);
        assert!(pos
            .iter()
            .zip(&rank)
            .all(|(p, r)| (p.x < 50.0) == (*r == 0)));
        let s = halo(&pos, &rank, 2, 2.5);
        assert_eq!(s.max_own, 2500);
        assert_eq!(s.halo_total, 200);
        assert_eq!(s.halo_max, 100);
        assert_eq!(s.partners_max, 1);
        let c = assign(&pos, 2, Decomposition::Curve, 2.5);
        assert_eq!(c.iter().filter(|r| **r == 0).count(), 2500);
        assert!(halo(&pos, &c, 2, 2.5).halo_total >= 200);
    }

    #[test]
    fn migration_counts_particles_whose_rank_changed_by_id() {
        let before: HashMap<u64, u32> = [(1, 0), (2, 0), (3, 1)].into_iter().collect();
        assert_eq!(migrated(&before, &[3, 2, 1, 9], &[1, 1, 0, 0]), 1);
    }
}
