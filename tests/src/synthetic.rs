//! A stand-in solver: particles on a grid moving with the steady hyperbolic
//! strain `u = (a x, −a y)`, published through [`sph_wire::ShmFrameSink`]
//! exactly as the real solver does. Exact motion `x = X e^{a t}`, `y = Y e^{−a t}`,
//! so FTLE⁽⁻⁾ and FTLE⁽⁺⁾ are `a` for every window.

use glam::DVec2;
use sph_core::{FrameSink, FrameView};
use sph_wire::{PublishOptions, ShmFrameSink, WireError};
use std::time::Duration;

/// Parameters of a synthetic run.
#[derive(Debug, Clone, clap::Args)]
pub struct SyntheticParams {
    /// Particles along x.
    #[arg(long, default_value_t = 40)]
    pub nx: usize,
    /// Particles along y.
    #[arg(long, default_value_t = 40)]
    pub ny: usize,
    /// Frames to publish (including frame 0).
    #[arg(long, default_value_t = 20)]
    pub frames: u64,
    /// Simulation time between frames (s).
    #[arg(long, default_value_t = 0.05)]
    pub frame_dt: f64,
    /// Strain rate a (1/s).
    #[arg(long, default_value_t = 1.0)]
    pub strain: f64,
    /// Wall-clock pause between frames (ms), to simulate solver work.
    #[arg(long, default_value_t = 0)]
    pub sleep_ms: u64,
    /// Outflow: frame k holds only the particles with id ≥ k (one leaves per frame).
    #[arg(long)]
    pub outflow: bool,
}

/// Apply `SYNTH_FRAMES`, `SYNTH_SLEEP_MS`, `SYNTH_NX` (also sets ny) overrides.
pub fn apply_env(p: &mut SyntheticParams) {
    let get = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<u64>().ok());
    if let Some(v) = get("SYNTH_FRAMES") {
        p.frames = v;
    }
    if let Some(v) = get("SYNTH_SLEEP_MS") {
        p.sleep_ms = v;
    }
    if let Some(v) = get("SYNTH_NX") {
        p.nx = v as usize;
        p.ny = v as usize;
    }
    if get("SYNTH_OUTFLOW") == Some(1) {
        p.outflow = true;
    }
}

/// Publish a synthetic run; returns the number of frames sent.
pub fn run(opts: &PublishOptions, p: &SyntheticParams) -> Result<u64, WireError> {
    let dx = 1.0 / p.nx.max(1) as f64;
    let n = p.nx * p.ny;
    let reference: Vec<DVec2> = (0..n)
        .map(|k| {
            DVec2::new((k % p.nx) as f64 + 0.5, (k / p.nx) as f64 + 0.5) * dx
                - DVec2::splat(0.5 * p.nx as f64 * dx)
        })
        .collect();
    let id: Vec<u64> = (0..n as u64).collect();
    let rho = vec![1000.0; n];
    let pressure = vec![0.0; n];
    let volume = vec![dx * dx; n];
    let flags = vec![0u32; n];
    let mut sink = ShmFrameSink::create(opts)?;
    let mut pos = reference.clone();
    let mut vel = vec![DVec2::ZERO; n];
    for k in 0..p.frames {
        let t = k as f64 * p.frame_dt;
        let (ex, ey) = ((p.strain * t).exp(), (-p.strain * t).exp());
        for i in 0..n {
            pos[i] = DVec2::new(reference[i].x * ex, reference[i].y * ey);
            vel[i] = DVec2::new(p.strain * pos[i].x, -p.strain * pos[i].y);
        }
        let s = if p.outflow { (k as usize).min(n) } else { 0 };
        let view = FrameView {
            index: k,
            step: k * 10,
            time: t,
            dt: p.frame_dt / 10.0,
            h: 2.0 * dx,
            dx,
            id: &id[s..],
            pos: &pos[s..],
            vel: &vel[s..],
            rho: &rho[s..],
            pressure: &pressure[s..],
            volume: &volume[s..],
            ref_pos: &reference[s..],
            flags: &flags[s..],
        };
        sink.publish(&view)?;
        if p.sleep_ms > 0 {
            sph_wire::sleep_checked(Duration::from_millis(p.sleep_ms))?;
        }
    }
    let sent = sink.frames_sent();
    FrameSink::<DVec2>::finish(&mut sink).map_err(|e| WireError::Iceoryx {
        op: "finish".into(),
        detail: e.to_string(),
    })?;
    Ok(sent)
}
