//! Throughput of the FTLE operator: particles per second for FTLE⁽⁻⁾ alone and
//! for both directions in one pass, 2D and 3D, h = 2Δx (≈ 50 neighbours in 2D,
//! ≈ 268 in 3D), on a ±10%-jittered lattice with a smooth nonlinear map for the
//! reference and future configurations. Each figure includes the grid rebuild
//! (the evaluator rebuilds it every frame) and is the best of a few repetitions
//! after one warm-up call.
//!
//! `cargo bench -p ftle --bench ftle_throughput` (all sizes), or pass a filter:
//! `-- 2d`, `-- 3d`, `-- 100k`.

use ftle::{Configuration, FtleEvaluator, FtleInput, FtleOutput, FtleParams, FtleVector};
use glam::{DVec2, DVec3};
use std::time::Instant;

struct Lcg(u64);
impl Lcg {
    fn sym(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

fn scene2(n_side: usize) -> (Vec<DVec2>, f64) {
    let dx = 1.0 / n_side as f64;
    let mut r = Lcg(1);
    let mut v = Vec::with_capacity(n_side * n_side);
    for j in 0..n_side {
        for i in 0..n_side {
            v.push(DVec2::new(i as f64 + 0.1 * r.sym(), j as f64 + 0.1 * r.sym()) * dx);
        }
    }
    (v, dx)
}

fn scene3(n_side: usize) -> (Vec<DVec3>, f64) {
    let dx = 1.0 / n_side as f64;
    let mut r = Lcg(2);
    let mut v = Vec::with_capacity(n_side.pow(3));
    for k in 0..n_side {
        for j in 0..n_side {
            for i in 0..n_side {
                v.push(
                    DVec3::new(
                        i as f64 + 0.1 * r.sym(),
                        j as f64 + 0.1 * r.sym(),
                        k as f64 + 0.1 * r.sym(),
                    ) * dx,
                );
            }
        }
    }
    (v, dx)
}

/// A smooth nonlinear map of unit strength: shear plus a sinusoidal twist.
fn warp<V: FtleVector>(p: V, s: f64) -> V {
    let c = p.to_xyz();
    V::from_xyz([
        c[0] + s * (0.5 * c[1] + 0.1 * (6.0 * c[1]).sin()),
        c[1] + s * 0.1 * (5.0 * c[0]).cos() + s * 0.2 * c[2],
        c[2] + s * 0.1 * (4.0 * c[0]).sin(),
    ])
}

fn time_it<F: FnMut()>(mut f: F, min_reps: usize) -> f64 {
    f(); // warm-up: buffers grow once
    let mut best = f64::INFINITY;
    let start = Instant::now();
    let mut reps = 0;
    while reps < min_reps || (start.elapsed().as_secs_f64() < 2.0 && reps < 10) {
        let t = Instant::now();
        f();
        best = best.min(t.elapsed().as_secs_f64());
        reps += 1;
    }
    best
}

fn run<V: FtleVector>(label: &str, x: Vec<V>, dx: f64) {
    let n = x.len();
    let x0: Vec<V> = x.iter().map(|&p| warp(p, -1.0)).collect();
    let xf: Vec<V> = x.iter().map(|&p| warp(p, 1.0)).collect();
    let vol = vec![dx.powi(V::DIM as i32); n];
    let mut ev = FtleEvaluator::<V>::new(FtleParams::new(2.0 * dx)).expect("params");
    let mut out = FtleOutput::default();
    let reps = if n > 500_000 { 1 } else { 3 };
    let back_only = time_it(
        || {
            ev.evaluate(
                &FtleInput {
                    volume: &vol,
                    present: Configuration::new(&x, 1.0),
                    reference: Some(Configuration::new(&x0, 0.0)),
                    future: None,
                },
                &mut out,
            )
            .expect("input");
        },
        reps,
    );
    let both = time_it(
        || {
            ev.evaluate(
                &FtleInput {
                    volume: &vol,
                    present: Configuration::new(&x, 1.0),
                    reference: Some(Configuration::new(&x0, 0.0)),
                    future: Some(Configuration::new(&xf, 2.0)),
                },
                &mut out,
            )
            .expect("input");
        },
        reps,
    );
    let valid = out.backward.count(ftle::Validity::Valid);
    println!(
        "| {label:<3} | {n:>9} | {:>10.3} | {:>12.3e} | {:>10.3} | {:>12.3e} | {:>6.2}% |",
        back_only,
        n as f64 / back_only,
        both,
        n as f64 / both,
        100.0 * valid as f64 / n as f64
    );
}

fn main() {
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |name: &str| filter.is_empty() || filter.iter().any(|f| name.contains(f.as_str()));
    println!(
        "rayon threads: {}; h = 2Δx; times are the best of the repetitions, grid rebuild included",
        rayon::current_num_threads()
    );
    println!("| dim |         N | FTLE⁻ (s) | FTLE⁻ part/s | both (s) | both part/s | valid |");
    println!("|-----|-----------|-----------|--------------|----------|-------------|-------|");
    if want("2d-100k") {
        let (x, dx) = scene2(317);
        run("2D", x, dx);
    }
    if want("2d-1m") {
        let (x, dx) = scene2(1000);
        run("2D", x, dx);
    }
    if want("3d-100k") {
        let (x, dx) = scene3(47);
        run("3D", x, dx);
    }
    if want("3d-1m") {
        let (x, dx) = scene3(100);
        run("3D", x, dx);
    }
}
