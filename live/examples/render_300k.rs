//! Server-side render time of `/frame.png` at 300k particles (2D lattice and
//! 3D block), per field, on one thread:
//! `cargo run --release -p sph-live --example render_300k`.
use sph_live::render::{render, FrameQuery, LiveField, Snapshot};
use sph_live::store::SurfaceInfo;
use sph_wire::frame::Frame;
use sph_wire::{FrameHeader, FtleRecord, ParticleRecord};
use std::sync::Arc;
use std::time::Instant;

fn frame(dims: [usize; 3]) -> Frame<ParticleRecord> {
    let dx = 1.0 / dims[0] as f64;
    let dim = if dims[2] > 1 { 3 } else { 2 };
    let n = dims[0] * dims[1] * dims[2];
    let records = (0..n)
        .map(|k| {
            let (i, j, l) = (
                k % dims[0],
                (k / dims[0]) % dims[1],
                k / (dims[0] * dims[1]),
            );
            let (x, y, z) = (i as f64 * dx, j as f64 * dx, l as f64 * dx);
            ParticleRecord {
                pos: [x, y, z],
                vel: [(6.0 * y).sin(), (6.0 * x).cos(), 0.0],
                pressure: 1000.0 * (1.0 - y),
                volume: dx.powi(dim),
                id: k as u64,
                flags: u32::from(j == dims[1] - 1),
                ..Default::default()
            }
        })
        .collect();
    Frame {
        header: FrameHeader {
            index: 1,
            time: 0.5,
            h: 2.0 * dx,
            dim: dim as u32,
            count: n as u64,
            ..Default::default()
        },
        log_time: 0,
        records,
        exact_header: true,
    }
}

fn main() {
    for dims in [[600, 500, 1], [67, 67, 67]] {
        let p = frame(dims);
        let n = p.records.len();
        let ftle = Frame {
            header: FrameHeader {
                horizon: 0.5,
                ..p.header
            },
            log_time: 0,
            records: p
                .records
                .iter()
                .map(|r| FtleRecord {
                    pos: r.pos,
                    ftle: 3.0 * (8.0 * r.pos[0]).sin().abs() * (5.0 * r.pos[1]).cos().abs(),
                    id: r.id,
                    ..Default::default()
                })
                .collect(),
            exact_header: true,
        };
        let surface = Arc::new(SurfaceInfo::of(1, &p.records));
        let snap = Snapshot {
            particles: Some(Arc::new(p)),
            backward: Some((Arc::new(ftle), Some(surface))),
            forward: None,
        };
        for (field, threshold) in [
            (LiveField::FtleBackward, None),
            (LiveField::FtleBackward, Some(2.0)),
            (LiveField::Speed, None),
            (LiveField::Vorticity, None),
        ] {
            if threshold.is_some() && dims[2] == 1 {
                continue;
            }
            let q = FrameQuery {
                field,
                range: None,
                width: 1000,
                slice_z: None,
                threshold,
                camera: None,
                surface: false,
                zoom_particles: false,
                ridges: false,
            };
            let mut vort = None;
            let t = Instant::now();
            let r = render(&snap, &q, &[], None, &mut vort).expect("render");
            let first = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let r2 = render(&snap, &q, &[], None, &mut vort).expect("render");
            let cached = t.elapsed().as_secs_f64() * 1e3;
            println!(
                "{}D {n} particles {:<13} {:<14} {first:7.1} ms (again: {cached:.1} ms), PNG {} kB",
                snap.particles.as_ref().unwrap().header.dim,
                field.name(),
                threshold
                    .map(|t| format!("lambdaT > {t}"))
                    .unwrap_or_else(|| if dims[2] > 1 {
                        "slice".into()
                    } else {
                        String::new()
                    }),
                r.png.len().max(r2.png.len()) / 1000
            );
        }
    }
}
