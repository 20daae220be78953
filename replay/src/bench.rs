//! `replay bench`: replay throughput against the live daemon's per-frame work.

use crate::read::{Event, RecordingReader};
use crate::replay::{read_only, replay_discard, resolve_params, ReplayOptions};
use crate::run_meta::RunMeta;
use crate::ReplayError;
use ftle_daemon::daemon::FtleBookkeeper;
use glam::{DVec2, DVec3};
use sph_wire::{FrameHeader, ParticleRecord};
use std::path::Path;
use std::time::Instant;

/// Frames preloaded for the in-memory (daemon-equivalent) row.
const PRELOAD: usize = 200;

fn row(name: &str, frames: u64, particles: u64, s: f64) {
    crate::cli::out(&format!(
        "| {name} | {frames} | {s:.3} | {:.1} | {:.3e} |\n",
        frames as f64 / s.max(1e-12),
        particles as f64 / s.max(1e-12)
    ));
}

/// Print a Markdown table of throughputs for `input`.
pub fn bench(input: &Path, threads: usize) -> Result<(), ReplayError> {
    let opts = ReplayOptions {
        threads,
        ..ReplayOptions::default()
    };
    crate::cli::out("| stage | frames | s | frames/s | particles/s |\n|---|---|---|---|---|\n");
    let (n, p, s) = read_only(input)?;
    row("read + decode only", n, p, s);
    // The live daemon's work per frame: the same bookkeeping on frames
    // already in memory (no file, no transport).
    let mut reader = RecordingReader::open(input)?;
    let mut meta = RunMeta::default();
    let mut frames: Vec<(FrameHeader, Vec<ParticleRecord>)> = Vec::new();
    while let Some(ev) = reader.next_event()? {
        match ev {
            Event::Particles(f) if f.exact_header => {
                frames.push((f.header, f.records));
                if frames.len() == PRELOAD {
                    break;
                }
            }
            ev @ (Event::Metadata { .. } | Event::Attachment { .. }) => meta.absorb(&ev),
            _ => {}
        }
    }
    let params = resolve_params(&opts, &meta)?;
    if let Some((h0, _)) = frames.first() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .build()
            .map_err(|e| ReplayError::Argument(e.to_string()))?;
        let t = Instant::now();
        let np: u64 = frames.iter().map(|f| f.1.len() as u64).sum();
        pool.install(|| -> Result<(), ReplayError> {
            if h0.dim == 3 {
                let mut b = FtleBookkeeper::<DVec3>::new(&params, h0.h)?;
                for (h, r) in &frames {
                    b.on_frame(*h, r, |m| -> Result<(), ReplayError> {
                        std::hint::black_box((!m.is_empty()).then(|| m.record(0)));
                        Ok(())
                    })?;
                }
            } else {
                let mut b = FtleBookkeeper::<DVec2>::new(&params, h0.h)?;
                for (h, r) in &frames {
                    b.on_frame(*h, r, |m| -> Result<(), ReplayError> {
                        std::hint::black_box((!m.is_empty()).then(|| m.record(0)));
                        Ok(())
                    })?;
                }
            }
            Ok(())
        })?;
        row(
            "daemon bookkeeping, frames in memory",
            frames.len() as u64,
            np,
            t.elapsed().as_secs_f64(),
        );
    }
    drop(frames);
    let s = replay_discard(input, &opts)?;
    row(
        "read + bookkeeping (output discarded)",
        s.frames,
        s.particles,
        s.wall_s,
    );
    let tmp = std::env::temp_dir().join(format!("replay-bench-{}.mcap", std::process::id()));
    let s = crate::replay_ftle(input, &tmp, &opts)?;
    let _ = std::fs::remove_file(&tmp);
    row("replay ftle to a new MCAP", s.frames, s.particles, s.wall_s);
    crate::cli::out(&format!(
        "\n{threads} FTLE thread(s); window {:?}, lag {}; peak RSS {:.1} MB\n",
        s.params.backward_window,
        s.params.forward_lag,
        crate::peak_rss_bytes().unwrap_or(0) as f64 / 1e6
    ));
    Ok(())
}
