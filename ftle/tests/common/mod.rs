//! Shared helpers of the FTLE integration tests: particle lattices, exact linear
//! flow maps, and a one-call evaluation.
#![allow(dead_code)]

use ftle::{Configuration, FtleEvaluator, FtleInput, FtleOutput, FtleParams, FtleVector};
use glam::{DVec2, DVec3};
use sph_core::flows::{expm3, AnalyticFlow};

/// splitmix64: a tiny deterministic generator, so tests need no `rand`.
pub struct Rng(pub u64);

impl Rng {
    /// Next raw 64-bit value.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// `nx × ny` lattice of spacing `dx` from `origin`, each point moved by up to
/// `jitter·dx` per axis (uniform random).
pub fn lattice2(
    nx: usize,
    ny: usize,
    dx: f64,
    origin: DVec2,
    jitter: f64,
    seed: u64,
) -> Vec<DVec2> {
    let mut rng = Rng(seed);
    let mut v = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let p = origin + DVec2::new(i as f64, j as f64) * dx;
            v.push(p + DVec2::new(rng.sym(), rng.sym()) * (jitter * dx));
        }
    }
    v
}

/// `n³` lattice of spacing `dx` centred on the origin, jittered like [`lattice2`].
pub fn lattice3(n: usize, dx: f64, jitter: f64, seed: u64) -> Vec<DVec3> {
    let mut rng = Rng(seed);
    let c = (n as f64 - 1.0) * 0.5;
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = DVec3::new(i as f64 - c, j as f64 - c, k as f64 - c) * dx;
                v.push(p + DVec3::new(rng.sym(), rng.sym(), rng.sym()) * (jitter * dx));
            }
        }
    }
    v
}

/// `expm(a·t)` of a row-major velocity gradient.
pub fn flow_map(a: [[f64; 3]; 3], t: f64) -> [[f64; 3]; 3] {
    let mut at = a;
    at.iter_mut().flatten().for_each(|v| *v *= t);
    expm3(at)
}

/// Apply a row-major 3×3 map to 2D points (top-left block).
pub fn apply2(m: &[[f64; 3]; 3], pos: &[DVec2]) -> Vec<DVec2> {
    pos.iter()
        .map(|p| DVec2::new(m[0][0] * p.x + m[0][1] * p.y, m[1][0] * p.x + m[1][1] * p.y))
        .collect()
}

/// Apply a row-major 3×3 map to 3D points.
pub fn apply3(m: &[[f64; 3]; 3], pos: &[DVec3]) -> Vec<DVec3> {
    pos.iter()
        .map(|p| {
            let a = p.to_array();
            DVec3::new(
                (0..3).map(|c| m[0][c] * a[c]).sum(),
                (0..3).map(|c| m[1][c] * a[c]).sum(),
                (0..3).map(|c| m[2][c] * a[c]).sum(),
            )
        })
        .collect()
}

/// Evaluate both directions (when given) with default parameters for `h`.
pub fn evaluate<V: FtleVector>(
    params: FtleParams,
    vol: &[f64],
    x: &[V],
    t: f64,
    reference: Option<(&[V], f64)>,
    future: Option<(&[V], f64)>,
) -> FtleOutput {
    let mut ev = FtleEvaluator::<V>::new(params).expect("valid params");
    ev.evaluate_new(&FtleInput {
        volume: vol,
        present: Configuration::new(x, t),
        reference: reference.map(|(p, t)| Configuration::new(p, t)),
        future: future.map(|(p, t)| Configuration::new(p, t)),
    })
    .expect("valid input")
}

/// Largest |λ − want| over all particles of a field.
pub fn max_err(lambda: &[f64], want: f64) -> f64 {
    lambda.iter().map(|l| (l - want).abs()).fold(0.0, f64::max)
}

/// Time step of [`advect`]: RK4 at 0.01 s, as the double-gyre scene.
pub const ADVECT_DT: f64 = 0.01;

/// Advect tracers `p` through `flow` from `t0` to `t1` by RK4 steps of
/// [`ADVECT_DT`].
pub fn advect(flow: &AnalyticFlow, p: &mut [DVec2], t0: f64, t1: f64) {
    let steps = ((t1 - t0) / ADVECT_DT).round() as usize;
    for k in 0..steps {
        flow.advect_all(p, t0 + k as f64 * ADVECT_DT, ADVECT_DT);
    }
}

/// `0.5 ln Λ_max(FᵀF)` = ln σ_max of a 2×2 matrix.
pub fn ln_sigma(f: glam::DMat2) -> f64 {
    let c = f.transpose() * f;
    let (tr, det) = (c.x_axis.x + c.y_axis.y, c.determinant());
    let lmax = 0.5 * (tr + (tr * tr - 4.0 * det).max(0.0).sqrt());
    0.5 * lmax.ln()
}
