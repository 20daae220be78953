//! SPH flows through inflow/outflow buffers with recycling (paper §IV.B):
//! the shipped `open_uniform_stream_2d.toml`.
//! The coarse CI versions run the shipped resolution and end time; the long
//! uniform-stream check (10 flow-through times) is
//! `OPEN_LONG=1 cargo test --release -p sph-solver --test open_channels`.

mod common;
use glam::DVec2;

/// The uniform stream stays uniform: at every frame the largest deviation of
/// any particle at least 0.5 m (≈ 4 kernel radii) away from both buffers from
/// U = (1, 0) m/s is below 1% of U; the fluid particle count and the total
/// mass never change (recycling moves particles, it neither adds nor removes
/// any: equality, stricter than the 0.5%). Shipped run: 2
/// flow-through times; `OPEN_LONG=1`: 10.
#[test]
fn open_uniform_stream_stays_uniform_with_constant_count_and_mass() {
    let mut scene = common::load("open_uniform_stream_2d.toml");
    if std::env::var_os("OPEN_LONG").is_some() {
        scene.time.end = 40.0;
        scene.time.output_interval = 2.0;
    }
    let (mut n0, mut m0) = (None, None);
    let mut worst = 0.0f64;
    let mut frames = 0;
    let sim = common::run_with::<DVec2, _>(scene, |f| {
        let n = f.id.len();
        let mass: f64 = (0..n).map(|i| f.rho[i] * f.volume[i]).sum();
        let (n0, m0) = (*n0.get_or_insert(n), *m0.get_or_insert(mass));
        assert_eq!(n, n0, "t = {}: particle count", f.time);
        // Mass from ρ·ΔV = m exactly up to the division's round-off.
        assert!(
            ((mass - m0) / m0).abs() < 1e-12,
            "t = {}: mass {mass} vs {m0}",
            f.time
        );
        let mut w = 0.0f64;
        for i in 0..n {
            let x = f.pos[i].x;
            if (0.7..=3.3).contains(&x) {
                w = w.max((f.vel[i] - DVec2::X).length());
            }
        }
        println!("t = {:5.2}: max |u − U|/U = {:.3}%", f.time, 100.0 * w);
        worst = worst.max(w);
        frames += 1;
    });
    assert!(frames >= 17);
    let ids: std::collections::HashSet<u64> = sim.fields.id.iter().copied().collect();
    assert_eq!(ids.len(), sim.fields.n_fluid, "ids stay unique");
    assert!(worst < 0.01, "worst velocity error {worst}");
}
