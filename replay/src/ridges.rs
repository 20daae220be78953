//! `replay ridges`: the LCS ridges of one frame's FTLE field
//! ([`ftle::ridges`]): in 2D as curves (a VTK polyline file for ParaView, a
//! CSV, and the frame's picture with the ridges drawn over it), in 3D as
//! ridge-surface points with normals (VTK vertices with `Normals`, CSV).

use crate::render::{draw_frame, find_frame, Field, RenderOptions};
use crate::{io_err, ReplayError};
use ftle::ridges::{extract, extract_surface, Polyline, RidgeParams, SurfacePoint};
use glam::{DVec2, DVec3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What to extract and where to write it.
#[derive(Debug, Clone)]
pub struct RidgeOptions {
    /// Frame index (`None`: the last frame with the field).
    pub frame: Option<u64>,
    /// `FtleBackward` (attracting LCS) or `FtleForward` (repelling).
    pub field: Field,
    /// Only values at or above this quantile can be ridges.
    pub quantile: f64,
    /// Polylines with fewer points are dropped.
    pub min_points: usize,
    /// VTK PolyData (`.vtp`) output.
    pub vtk: Option<PathBuf>,
    /// CSV output: `line,k,x,y,value`.
    pub csv: Option<PathBuf>,
    /// PNG of the frame with the ridges over it.
    pub png: Option<PathBuf>,
    /// PNG width.
    pub width: u32,
    /// The PNG's x–y window `[x0, y0, x1, y1]` (`None`: every particle).
    pub view: Option<[f64; 4]>,
}

/// A frame's ridges: curves in 2D, a surface's points with normals in 3D.
#[derive(Debug, Clone)]
pub enum RidgeSet {
    /// 2D: polylines.
    Curves(Vec<Polyline>),
    /// 3D: ridge-surface points with their normals.
    Surface(Vec<SurfacePoint>),
}

/// The frame's ridges (curves in 2D, surface points in 3D), after writing
/// the requested files; and its index. A 3D frame has no picture: `--png`
/// is refused for it before anything is written.
pub fn export_ridge_set(input: &Path, o: &RidgeOptions) -> Result<(u64, RidgeSet), ReplayError> {
    check_field(o)?;
    check_complete(input)?;
    let (f, vals, scene) = find_frame(input, o.frame, o.field)?;
    let h = &f.particles.header;
    if h.dim == 2 {
        let lines = curves(input, o, &f, &vals, scene.as_deref())?;
        return Ok((h.index, RidgeSet::Curves(lines)));
    }
    if o.png.is_some() {
        return Err(ReplayError::Argument(format!(
            "--png: frame {} is 3D, and its ridge surface is written as points with normals (--vtk, --csv), not drawn",
            h.index
        )));
    }
    let recs = &f.particles.records;
    let pos: Vec<DVec3> = recs.iter().map(|r| DVec3::from_array(r.pos)).collect();
    let vol: Vec<f64> = recs.iter().map(|r| r.volume).collect();
    let pts = extract_surface(&pos, &vals, &vol, &params(o, h.h))
        .map_err(|e| ReplayError::Argument(e.to_string()))?;
    if let Some(p) = &o.vtk {
        std::fs::write(p, surface_vtp(&pts)).map_err(io_err(p))?;
    }
    if let Some(p) = &o.csv {
        std::fs::write(p, surface_csv(&pts)).map_err(io_err(p))?;
    }
    Ok((h.index, RidgeSet::Surface(pts)))
}

/// Ridges are found over each particle's neighbours: refused on a recording
/// that keeps only the particles above a λT threshold.
fn check_complete(input: &Path) -> Result<(), ReplayError> {
    let mut reader = crate::RecordingReader::open(input)?;
    let (meta, _) = crate::run_meta::RunMeta::read_leading(&mut reader)?;
    meta.require_complete(
        input,
        "replay ridges (the crest search over the neighbours)",
    )
}

fn check_field(o: &RidgeOptions) -> Result<(), ReplayError> {
    if !matches!(o.field, Field::FtleBackward | Field::FtleForward) {
        return Err(ReplayError::Argument(
            "--field: ridges are of ftle-backward (attracting) or ftle-forward (repelling)".into(),
        ));
    }
    Ok(())
}

fn params(o: &RidgeOptions, h: f64) -> RidgeParams {
    RidgeParams {
        quantile: o.quantile,
        min_points: o.min_points,
        ..RidgeParams::new(h)
    }
}

/// The frame's ridges as curves (2D), after writing the requested files;
/// and its index. A 3D frame is refused: see [`export_ridge_set`].
pub fn export_ridges(input: &Path, o: &RidgeOptions) -> Result<(u64, Vec<Polyline>), ReplayError> {
    check_field(o)?;
    check_complete(input)?;
    let (f, vals, scene) = find_frame(input, o.frame, o.field)?;
    let h = &f.particles.header;
    if h.dim != 2 {
        return Err(ReplayError::Content {
            path: input.to_path_buf(),
            what: format!(
                "frame {} is {}D: ridges as curves are 2D (in 3D they are surfaces: `replay ridges` writes their points)",
                h.index, h.dim
            ),
        });
    }
    Ok((h.index, curves(input, o, &f, &vals, scene.as_deref())?))
}

fn curves(
    input: &Path,
    o: &RidgeOptions,
    f: &crate::assemble::FullFrame,
    vals: &[f64],
    scene: Option<&str>,
) -> Result<Vec<Polyline>, ReplayError> {
    let h = &f.particles.header;
    let recs = &f.particles.records;
    let pos: Vec<DVec2> = recs
        .iter()
        .map(|r| DVec2::new(r.pos[0], r.pos[1]))
        .collect();
    let vol: Vec<f64> = recs.iter().map(|r| r.volume).collect();
    let lines = extract(&pos, vals, &vol, &params(o, h.h))
        .map_err(|e| ReplayError::Argument(e.to_string()))?;
    if let Some(p) = &o.vtk {
        std::fs::write(p, vtp(&lines)).map_err(io_err(p))?;
    }
    if let Some(p) = &o.csv {
        std::fs::write(p, csv(&lines)).map_err(io_err(p))?;
    }
    if let Some(p) = &o.png {
        let mut ro = RenderOptions::new(o.field);
        ro.width = o.width;
        ro.view = o.view;
        ro.ridges = lines
            .iter()
            .map(|l| l.points.iter().map(|q| [q.x, q.y]).collect())
            .collect();
        draw_frame(input, f, vals, scene, &ro, p)?;
    }
    Ok(lines)
}

/// VTK XML PolyData with one line cell per ridge and its values (ASCII).
pub fn vtp(lines: &[Polyline]) -> String {
    let n: usize = lines.iter().map(|l| l.points.len()).sum();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\">\n  <PolyData>\n    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"0\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">",
        lines.len()
    );
    s.push_str("      <PointData Scalars=\"ftle\">\n        <DataArray type=\"Float64\" Name=\"ftle\" format=\"ascii\">\n");
    for l in lines {
        for v in &l.values {
            let _ = writeln!(s, "          {v:e}");
        }
    }
    s.push_str("        </DataArray>\n      </PointData>\n      <Points>\n        <DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for l in lines {
        for p in &l.points {
            let _ = writeln!(s, "          {:e} {:e} 0", p.x, p.y);
        }
    }
    s.push_str("        </DataArray>\n      </Points>\n      <Lines>\n        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    let mut k = 0usize;
    let mut offsets = Vec::with_capacity(lines.len());
    for l in lines {
        let ids: Vec<String> = (k..k + l.points.len()).map(|i| i.to_string()).collect();
        let _ = writeln!(s, "          {}", ids.join(" "));
        k += l.points.len();
        offsets.push(k.to_string());
    }
    let _ = writeln!(
        s,
        "        </DataArray>\n        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n          {}\n        </DataArray>\n      </Lines>\n    </Piece>\n  </PolyData>\n</VTKFile>",
        offsets.join(" ")
    );
    s
}

/// `line,k,x,y,value`, one row per point.
pub fn csv(lines: &[Polyline]) -> String {
    let mut s = String::from("line,k,x,y,value\n");
    for (i, l) in lines.iter().enumerate() {
        for (k, (p, v)) in l.points.iter().zip(&l.values).enumerate() {
            let _ = writeln!(s, "{i},{k},{:e},{:e},{v:e}", p.x, p.y);
        }
    }
    s
}

/// VTK XML PolyData of ridge-surface points: one vertex cell per point, the
/// FTLE value and the surface normal (`Normals`, for ParaView's glyphs and
/// surface reconstruction) as point data (ASCII).
pub fn surface_vtp(pts: &[SurfacePoint]) -> String {
    let n = pts.len();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\">\n  <PolyData>\n    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">"
    );
    s.push_str("      <PointData Scalars=\"ftle\" Normals=\"Normals\">\n        <DataArray type=\"Float64\" Name=\"ftle\" format=\"ascii\">\n");
    for q in pts {
        let _ = writeln!(s, "          {:e}", q.value);
    }
    s.push_str("        </DataArray>\n        <DataArray type=\"Float64\" Name=\"Normals\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for q in pts {
        let _ = writeln!(
            s,
            "          {:e} {:e} {:e}",
            q.normal.x, q.normal.y, q.normal.z
        );
    }
    s.push_str("        </DataArray>\n      </PointData>\n      <Points>\n        <DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for q in pts {
        let _ = writeln!(s, "          {:e} {:e} {:e}", q.p.x, q.p.y, q.p.z);
    }
    let ids: Vec<String> = (0..n).map(|i| i.to_string()).collect();
    let offsets: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
    let _ = writeln!(
        s,
        "        </DataArray>\n      </Points>\n      <Verts>\n        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n          {}\n        </DataArray>\n        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n          {}\n        </DataArray>\n      </Verts>\n    </Piece>\n  </PolyData>\n</VTKFile>",
        ids.join(" "),
        offsets.join(" ")
    );
    s
}

/// `x,y,z,nx,ny,nz,value`, one row per ridge-surface point.
pub fn surface_csv(pts: &[SurfacePoint]) -> String {
    let mut s = String::from("x,y,z,nx,ny,nz,value\n");
    for q in pts {
        let _ = writeln!(
            s,
            "{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
            q.p.x, q.p.y, q.p.z, q.normal.x, q.normal.y, q.normal.z, q.value
        );
    }
    s
}
