//! `replay study-windows`: FTLE⁽⁻⁾ of one frame for several backward windows
//! T from one recording (the paper's Fig. 9), a PNG per window and a Markdown
//! table of how the ridge field changes with T.
//!
//! The frames stream through one [`FrameRing`] of `max(W) + 1` frames; each
//! window is evaluated with the daemon's own [`ftle_daemon::daemon::against_frame`]
//! (the same matching by id and flags as the live sliding window).

use crate::assemble::FullFrame;
use crate::read::{Event, RecordingReader};
use crate::render::{draw, Field, RenderOptions};
use crate::run_meta::RunMeta;
use crate::{io_err, ReplayError};
use ftle::{FtleEvaluator, FtleParams, FtleVector};
use ftle_daemon::composed::{BackwardMethod, Composer};
use ftle_daemon::daemon::{against_frame, DaemonError, DirectionResult};
use ftle_daemon::daemon_store::{FrameRing, StoredFrame};
use glam::{DVec2, DVec3};
use sph_wire::{FrameHeader, ParticleRecord};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Parameters of the study.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// Windows in frames.
    pub windows: Vec<usize>,
    /// Frame index to evaluate at (`None` = the last frame).
    pub frame: Option<u64>,
    /// λT threshold for the "ridge fraction" column (the paper plots λT > 2).
    pub threshold: f64,
    /// Operator h as a multiple of the recorded h.
    pub h_factor: f64,
    /// Image width.
    pub width: u32,
    /// FTLE⁽⁻⁾ by the direct evaluation or by composition (every recorded
    /// frame between the window's ends is then used).
    pub method: BackwardMethod,
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowRow {
    /// Window in frames.
    pub frames: usize,
    /// Window T (s).
    pub window_s: f64,
    /// Mean λT over matched particles.
    pub mean: f64,
    /// 95th percentile of λT.
    pub p95: f64,
    /// Largest λT.
    pub max: f64,
    /// Fraction of matched particles with λT > threshold.
    pub above: f64,
    /// Matched particles.
    pub matched: usize,
    /// The PNG written.
    pub png: PathBuf,
}

fn stats(r: &DirectionResult, threshold: f64) -> (f64, f64, f64, f64, usize) {
    let mut v: Vec<f64> = r
        .lambda
        .iter()
        .filter(|l| l.is_finite())
        .map(|l| l * r.window)
        .collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN, 0);
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let mean = v.iter().sum::<f64>() / n as f64;
    let p95 = v[((0.95 * (n - 1) as f64).round() as usize).min(n - 1)];
    let above = v.iter().filter(|&&x| x > threshold).count() as f64 / n as f64;
    (mean, p95, v[n - 1], above, n)
}

struct Study<V: FtleVector> {
    ring: FrameRing<V>,
    last: Option<(FrameHeader, Vec<ParticleRecord>)>,
    /// With [`BackwardMethod::Composed`]: the frame-to-frame products.
    composer: Option<Composer<V>>,
}

impl<V: FtleVector> Study<V> {
    fn new(cap: usize) -> Self {
        Self {
            ring: FrameRing::new(cap),
            last: None,
            composer: None,
        }
    }

    fn push(
        &mut self,
        header: FrameHeader,
        records: Vec<ParticleRecord>,
        o: &StudyOptions,
        meta: &RunMeta,
    ) -> Result<(), DaemonError> {
        self.ring.push(StoredFrame::from_records(header, &records));
        if o.method == BackwardMethod::Composed {
            if self.composer.is_none() {
                let params =
                    FtleParams::new(header.h * o.h_factor).with_periodicity(meta.periodicity());
                let keep = o.windows.iter().copied().max().unwrap_or(1);
                self.composer = Some(Composer::new(params, Some(keep))?);
            }
            if let (Some(c), Some(present)) = (self.composer.as_mut(), self.ring.back(0)) {
                c.on_frame(self.ring.back(1), present)?;
            }
        }
        self.last = Some((header, records));
        Ok(())
    }
}

/// Run the study on `input`, writing `DIR/window_W.png` and `DIR/windows.md`.
pub fn study_windows(
    input: &Path,
    dir: &Path,
    o: &StudyOptions,
) -> Result<(Vec<WindowRow>, PathBuf), ReplayError> {
    if o.windows.is_empty() || o.windows.contains(&0) {
        return Err(ReplayError::Argument(
            "--windows needs one or more windows of at least 1 frame".into(),
        ));
    }
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut reader = RecordingReader::open(input)?;
    let mut meta = RunMeta::default();
    let cap = o.windows.iter().copied().max().unwrap_or(1) + 1;
    let mut s2 = Study::<DVec2>::new(cap);
    let mut s3 = Study::<DVec3>::new(cap);
    let mut dim = 0;
    while let Some(ev) = reader.next_event()? {
        match ev {
            Event::Particles(f) if f.exact_header => {
                dim = f.header.dim;
                let stop = o.frame == Some(f.header.index);
                match dim {
                    3 => s3.push(f.header, f.records, o, &meta)?,
                    _ => s2.push(f.header, f.records, o, &meta)?,
                }
                if stop {
                    break;
                }
            }
            ev @ (Event::Metadata { .. } | Event::Attachment { .. }) => {
                meta.absorb(&ev);
                meta.require_complete(input, "replay study-windows (the FTLE over each window)")?;
            }
            _ => {}
        }
    }
    let rows = if dim == 3 {
        evaluate(&s3, input, dir, o, &meta)?
    } else {
        evaluate(&s2, input, dir, o, &meta)?
    };
    let md = dir.join("windows.md");
    std::fs::write(&md, table(&rows, o, input)).map_err(io_err(&md))?;
    Ok((rows, md))
}

fn evaluate<V: FtleVector>(
    s: &Study<V>,
    input: &Path,
    dir: &Path,
    o: &StudyOptions,
    meta: &RunMeta,
) -> Result<Vec<WindowRow>, ReplayError> {
    let (Some(present), Some((header, records))) = (s.ring.back(0), s.last.as_ref()) else {
        return Err(ReplayError::Content {
            path: input.to_path_buf(),
            what: match o.frame {
                Some(k) => format!("no particle frame with index {k}"),
                None => "no particle frame".into(),
            },
        });
    };
    if let Some(k) = o.frame {
        if header.index != k {
            return Err(ReplayError::Content {
                path: input.to_path_buf(),
                what: format!("no particle frame with index {k}"),
            });
        }
    }
    // The bodies where the recording says they are at the evaluated frame.
    let body_states = crate::bodies::bodies_at(input, header.time)?;
    let params = FtleParams::new(header.h * o.h_factor).with_periodicity(meta.periodicity());
    let mut ev =
        FtleEvaluator::<V>::new(params).map_err(|e| ReplayError::Argument(e.to_string()))?;
    let mut rows = Vec::new();
    let mut results = Vec::new();
    for &w in &o.windows {
        let Some(partner) = s.ring.back(w) else {
            return Err(ReplayError::Content {
                path: input.to_path_buf(),
                what: format!(
                    "window {w} frames needs frame {} before frame {}; the recording has only {} up to it",
                    w,
                    header.index,
                    s.ring.len() - 1
                ),
            });
        };
        let r = match &s.composer {
            Some(c) => c.backward(present.len(), present.time() - partner.time(), Some(w)),
            None => against_frame(&mut ev, present, partner)?,
        };
        results.push((w, r));
    }
    // One colour range for all windows, so the pictures compare.
    let hi = results
        .iter()
        .flat_map(|(_, r)| r.lambda.iter().map(move |l| l * r.window))
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    for (w, r) in results {
        let (mean, p95, max, above, matched) = stats(&r, o.threshold);
        let lambda: Vec<f64> = r.lambda.clone();
        let full = FullFrame {
            particles: crate::read::Frame {
                header: *header,
                log_time: 0,
                records: records.clone(),
                exact_header: true,
            },
            backward: Some((lambda, r.window)),
            forward: None,
        };
        let vals: Vec<f64> = r.lambda.iter().map(|l| l * r.window).collect();
        let mut ro = RenderOptions::new(Field::FtleBackward);
        ro.width = o.width;
        ro.range = Some((0.0, hi.max(1e-12)));
        if let Some((_, text)) = &meta.scene {
            ro.bodies = sph_scene::bodies_of_scene_at(text, |k| {
                body_states
                    .iter()
                    .find(|s| s.id as usize == k)
                    .map(|s| crate::bodies::drawn_pose(&s.pose))
            });
        }
        ro.title = Some(format!(
            "FTLE- lambda*T ({})  frame {}  t = {:.3} s  T = {:.3} s ({} frames)",
            o.method.name(),
            header.index,
            header.time,
            r.window,
            w
        ));
        let png = dir.join(format!("window_{w}.png"));
        draw(&full, &vals, &ro).write_png(&png)?;
        rows.push(WindowRow {
            frames: w,
            window_s: r.window,
            mean,
            p95,
            max,
            above,
            matched,
            png,
        });
    }
    Ok(rows)
}

/// The Markdown table.
pub fn table(rows: &[WindowRow], o: &StudyOptions, input: &Path) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "FTLE⁻ window study of `{}` ({}, {} evaluation), λT over matched particles:\n",
        input.display(),
        match o.frame {
            Some(k) => format!("frame {k}"),
            None => "last frame".into(),
        },
        o.method.name()
    );
    let _ = writeln!(
        s,
        "| W (frames) | T (s) | mean λT | p95 λT | max λT | λT > {} | particles | picture |",
        o.threshold
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {:.4} | {:.3} | {:.3} | {:.3} | {:.1}% | {} | {} |",
            r.frames,
            r.window_s,
            r.mean,
            r.p95,
            r.max,
            100.0 * r.above,
            r.matched,
            r.png
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        );
    }
    s
}
