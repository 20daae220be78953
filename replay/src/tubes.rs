//! `replay tubes`: count the coherent structures of one frame's FTLE as the
//! paper's Fig. 12 shows them (issue 18). The particles with λT above a
//! threshold are joined wherever two lie within a link distance (the kernel
//! support 2h by default; [`ftle::structures`]), and a structure whose
//! extent along an axis (the hull's length) reaches a given length is
//! counted as a tube. A recording made with an FTLE threshold holds exactly
//! the particles this needs.

use crate::render::{find_frame, Field};
use crate::{io_err, ReplayError};
use ftle::structures::{above, Structure};
use glam::DVec3;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What to count.
#[derive(Debug, Clone)]
pub struct TubeOptions {
    /// Frame index (default: the last frame with the field).
    pub frame: Option<u64>,
    /// `ftle-backward` (the paper's) or `ftle-forward`.
    pub field: Field,
    /// λT threshold.
    pub threshold: f64,
    /// The axis along which a tube must extend (0 = x, 1 = y, 2 = z).
    pub axis: usize,
    /// The extent along `axis` from which a structure is a tube (m).
    pub min_extent: f64,
    /// Link distance (m); default the kernel support 2h.
    pub link: Option<f64>,
    /// CSV of every particle above the threshold with its structure.
    pub csv: Option<PathBuf>,
}

/// What was found.
#[derive(Debug, Clone)]
pub struct TubeReport {
    /// Frame index.
    pub frame: u64,
    /// Its time (s).
    pub time: f64,
    /// Particles above the threshold.
    pub above: usize,
    /// The link distance used (m).
    pub link: f64,
    /// Every structure, largest first.
    pub structures: Vec<Structure>,
    /// How many extend at least `min_extent` along the axis.
    pub tubes: usize,
}

/// Count the tubes of one frame.
pub fn find_tubes(input: &Path, o: &TubeOptions) -> Result<TubeReport, ReplayError> {
    if !matches!(o.field, Field::FtleBackward | Field::FtleForward) {
        return Err(ReplayError::Argument(
            "--field: tubes are structures of ftle-backward or ftle-forward".into(),
        ));
    }
    if !(o.threshold.is_finite() && o.min_extent.is_finite() && o.min_extent >= 0.0) {
        return Err(ReplayError::Argument(
            "--threshold and --min-extent must be finite, --min-extent >= 0".into(),
        ));
    }
    if o.axis > 2 {
        return Err(ReplayError::Argument("--axis is x, y or z".into()));
    }
    // A recording that keeps only λT > θ_rec cannot tell what lies between
    // a lower threshold and θ_rec.
    let mut reader = crate::RecordingReader::open(input)?;
    let (meta, _) = crate::run_meta::RunMeta::read_leading(&mut reader)?;
    if let Some(rec) = meta
        .run(recorder::THRESHOLD_KEY)
        .and_then(|v| v.parse::<f64>().ok())
    {
        if o.threshold < rec {
            return Err(ReplayError::Content {
                path: input.to_path_buf(),
                what: format!(
                    "this recording keeps only the particles with lambda*T > {rec} (and the free surface): --threshold {} below that cannot be evaluated from it",
                    o.threshold
                ),
            });
        }
    }
    let (f, vals, _) = find_frame(input, o.frame, o.field)?;
    let h = &f.particles.header;
    let link = match o.link {
        Some(l) if l.is_finite() && l > 0.0 => l,
        Some(l) => {
            return Err(ReplayError::Argument(format!(
                "--link must be a positive length, got {l}"
            )))
        }
        None if h.h.is_finite() && h.h > 0.0 => 2.0 * h.h,
        None => {
            return Err(ReplayError::Content {
                path: input.to_path_buf(),
                what: format!("frame {} has no smoothing length; give --link", h.index),
            })
        }
    };
    let recs = &f.particles.records;
    let pos: Vec<DVec3> = recs.iter().map(|r| DVec3::from_array(r.pos)).collect();
    let structures = above(&pos, &vals, o.threshold, link);
    let tubes = structures
        .iter()
        .filter(|s| s.extent()[o.axis] >= o.min_extent)
        .count();
    if let Some(path) = &o.csv {
        let mut t = String::from("structure,id,x,y,z,value\n");
        for (k, s) in structures.iter().enumerate() {
            for &i in &s.members {
                let p = recs[i].pos;
                let _ = writeln!(
                    t,
                    "{k},{},{},{},{},{}",
                    recs[i].id, p[0], p[1], p[2], vals[i]
                );
            }
        }
        std::fs::write(path, t).map_err(io_err(path))?;
    }
    Ok(TubeReport {
        frame: h.index,
        time: h.time,
        above: structures.iter().map(|s| s.members.len()).sum(),
        link,
        structures,
        tubes,
    })
}

impl TubeReport {
    /// The report as text: a line of totals and the ten largest structures.
    pub fn table(&self, o: &TubeOptions) -> String {
        let axis = ["x", "y", "z"][o.axis.min(2)];
        let mut t = format!(
            "frame {} (t = {:.4} s): {} particles with lambda*T > {}, {} structures (link {:.4} m), {} tubes (extent along {axis} >= {} m)\n",
            self.frame,
            self.time,
            self.above,
            o.threshold,
            self.structures.len(),
            self.link,
            self.tubes,
            o.min_extent
        );
        if !self.structures.is_empty() {
            t += "  particles  extent x, y, z (m)          centroid x, y, z (m)\n";
        }
        for s in self.structures.iter().take(10) {
            let (e, c) = (s.extent(), s.centroid);
            let _ = writeln!(
                t,
                "  {:>9}  {:>7.3} {:>7.3} {:>7.3}    {:>7.3} {:>7.3} {:>7.3}{}",
                s.members.len(),
                e.x,
                e.y,
                e.z,
                c.x,
                c.y,
                c.z,
                if e[o.axis] >= o.min_extent {
                    "  tube"
                } else {
                    ""
                }
            );
        }
        t
    }
}
