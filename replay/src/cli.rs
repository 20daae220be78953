//! Command line of the `replay` binary.

use crate::render::{Field, RenderOptions};
use crate::replay::{ReplayOptions, WindowSpec};
use crate::study::StudyOptions;
use crate::ReplayError;
use ftle::KernelConfiguration;
use std::path::PathBuf;

/// `replay info|ftle|export|png|probe|study-windows|bodies|bench FILE …`.
#[derive(Debug, clap::Parser)]
#[command(
    name = "replay",
    version,
    about = "Ask new questions of a recorded sph-lcs MCAP run"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Kernel placement for FTLE⁽⁻⁾.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Kernel {
    /// Kernel at the present positions, eq. (18) (the live daemon's).
    Present,
    /// Kernel at the reference positions, eq. (16).
    Reference,
}

/// Subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Channels, message counts, time range, scene and run metadata.
    Info {
        /// The recording.
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Re-evaluate FTLE into a new MCAP (the original is never touched).
    Ftle {
        /// The recording.
        file: PathBuf,
        /// Output MCAP.
        #[arg(short, long)]
        output: PathBuf,
        /// Backward window: frames, `ref` (solver reference positions) or `live`.
        #[arg(long, default_value = "live")]
        backward_window: WindowSpec,
        /// Forward lag in frames (default: the live lag).
        #[arg(long, conflicts_with = "forward_horizon")]
        forward_lag: Option<usize>,
        /// Forward horizon T in seconds, a whole number of the recorded
        /// scene's output intervals.
        #[arg(long, value_name = "SECONDS")]
        forward_horizon: Option<f64>,
        /// Kernel of FTLE⁽⁻⁾: eq. (18) `present` or eq. (16) `reference`.
        #[arg(long, value_enum, default_value_t = Kernel::Present)]
        kernel: Kernel,
        /// Operator smoothing length as a multiple of the recorded h.
        #[arg(long, default_value_t = 1.0)]
        h_factor: f64,
        /// FTLE method of both directions (FTLE⁽⁻⁾ and the lagged FTLE⁽⁺⁾):
        /// `direct` (eqs. 16–18) or `composed` (product of frame-to-frame
        /// gradients, no long-window saturation); default: the live run's.
        #[arg(long)]
        method: Option<ftle_daemon::composed::BackwardMethod>,
        /// Write only the FTLE channels (no copy of /particles).
        #[arg(long)]
        ftle_only: bool,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// VTK export: a .vtp per frame and a .pvd time series (ParaView).
    Export {
        /// The recording.
        file: PathBuf,
        /// Output directory.
        #[arg(long)]
        vtk: PathBuf,
    },
    /// Render one frame to PNG.
    Png {
        /// The recording.
        file: PathBuf,
        /// Frame index (default: the last frame that has the field).
        #[arg(long)]
        frame: Option<u64>,
        /// ftle-backward, ftle-forward, speed, pressure, vorticity (ω_z in 2D,
        /// |ω| in 3D) or q (the Q-criterion).
        #[arg(long, default_value = "ftle-backward")]
        field: Field,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// 3D: show only λT > threshold, projected (Fig. 12); 2D: grey below it.
        #[arg(long)]
        threshold: Option<f64>,
        /// 3D slice centre z0 (m).
        #[arg(long)]
        slice_z: Option<f64>,
        /// Image width (px).
        #[arg(long, default_value_t = 1000)]
        width: u32,
        /// 2D FTLE: draw the LCS ridges over the particles (`replay ridges`).
        #[arg(long)]
        ridges: bool,
        /// The x–y window drawn, `x0,y0,x1,y1` in metres (default: every
        /// particle and body); particles outside it are clipped.
        #[arg(long, value_parser = parse_view)]
        view: Option<View>,
        /// 3D with --threshold: look from `AZIMUTH,ELEVATION` in degrees
        /// (parallel projection, nearer particles on top): azimuth 0 from +x,
        /// 90 from +y, 180 from −x; elevation 90 from above. --view is then in
        /// the picture's axes (right, up). Default: the x–y projection.
        #[arg(long, value_parser = parse_camera, allow_hyphen_values = true)]
        camera: Option<Camera>,
        /// 3D with --threshold: also draw the free-surface particles, in blue
        /// (the paper's Fig. 12).
        #[arg(long)]
        surface: bool,
    },
    /// LCS ridges of one frame's FTLE: curves in 2D (VTK polylines, CSV, PNG), surface points with normals in 3D (VTK, CSV).
    Ridges {
        /// The recording.
        file: PathBuf,
        /// Frame index (default: the last frame that has the field).
        #[arg(long)]
        frame: Option<u64>,
        /// ftle-backward (attracting LCS) or ftle-forward (repelling).
        #[arg(long, default_value = "ftle-backward")]
        field: Field,
        /// Only values at or above this quantile can be ridges.
        #[arg(long, default_value_t = 0.9)]
        quantile: f64,
        /// Drop ridges with fewer points.
        #[arg(long, default_value_t = 5)]
        min_points: usize,
        /// VTK PolyData output (.vtp, ParaView).
        #[arg(long)]
        vtk: Option<PathBuf>,
        /// CSV output (2D: line,k,x,y,value; 3D: x,y,z,nx,ny,nz,value).
        #[arg(long)]
        csv: Option<PathBuf>,
        /// PNG of the frame with the ridges over it.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Image width (px).
        #[arg(long, default_value_t = 1000)]
        width: u32,
    },
    /// Count the structures of one frame's FTLE (Fig. 12's vortex tubes): connected sets of particles with λT above a threshold, and those extending along an axis.
    Tubes {
        /// The recording (a `--record-threshold` one will do).
        file: PathBuf,
        /// Frame index (default: the last frame that has the field).
        #[arg(long)]
        frame: Option<u64>,
        /// ftle-backward (the paper's Fig. 12) or ftle-forward.
        #[arg(long, default_value = "ftle-backward")]
        field: Field,
        /// λT threshold.
        #[arg(long, default_value_t = 2.0)]
        threshold: f64,
        /// The axis a tube runs along (the hull's length): x, y or z.
        #[arg(long, default_value = "x", value_parser = parse_axis)]
        axis: usize,
        /// The extent along --axis from which a structure counts as a tube (m).
        #[arg(long)]
        min_extent: f64,
        /// Link distance (m): particles closer than this belong together
        /// (default: the kernel support 2h).
        #[arg(long)]
        link: Option<f64>,
        /// CSV of the particles above the threshold: structure,id,x,y,z,value.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// FTLE⁽⁻⁾ for several windows from one recording (Fig. 9), PNGs and a table.
    StudyWindows {
        /// The recording.
        file: PathBuf,
        /// Windows in frames, comma separated.
        #[arg(long, value_delimiter = ',', default_value = "5,10,20,40")]
        windows: Vec<usize>,
        /// Frame index to evaluate at (default: the last frame).
        #[arg(long)]
        frame: Option<u64>,
        /// λT threshold of the ridge-fraction column.
        #[arg(long, default_value_t = 2.0)]
        threshold: f64,
        /// Operator smoothing length as a multiple of the recorded h.
        #[arg(long, default_value_t = 1.0)]
        h_factor: f64,
        /// FTLE⁽⁻⁾ method: `direct` (eqs. 16–18) or `composed` (product of
        /// frame-to-frame gradients, no long-window saturation).
        #[arg(long, default_value = "direct")]
        method: ftle_daemon::composed::BackwardMethod,
        /// Image width (px).
        #[arg(long, default_value_t = 900)]
        width: u32,
        /// Output directory.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// A field's time series at points, interpolated from the recorded
    /// frames (first-order moving least squares over the fluid within 2h), as CSV.
    Probe {
        /// The recording.
        file: PathBuf,
        /// A probe point `X,Y` or `X,Y,Z` (m); repeat for more.
        #[arg(long = "at", value_name = "X,Y[,Z]")]
        at: Vec<String>,
        /// A line probe `X0,Y0:X1,Y1:N` (N points, ends included); repeat for more.
        #[arg(long, value_name = "A:B:N")]
        line: Vec<String>,
        /// The field.
        #[arg(long, value_enum, default_value_t = crate::probe::ProbeField::Pressure)]
        field: crate::probe::ProbeField,
        /// CSV file to write (default: standard output).
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
    },
    /// The probe series the run recorded (`/probes/<name>`, the scene's
    /// `[[probe]]` list) as one CSV per probe and/or a PNG plot.
    Probes {
        /// The recording.
        file: PathBuf,
        /// Write `DIR/<name>.csv` per probe (existing files are refused).
        #[arg(long, value_name = "DIR")]
        csv: Option<PathBuf>,
        /// Plot every probe against time into this PNG.
        #[arg(long, value_name = "FILE")]
        png: Option<PathBuf>,
        /// With `--png`: draw a `t,value` CSV (e.g. an experiment) over the
        /// panels, or over probe PROBE's panel only; repeatable.
        #[arg(long, value_name = "[PROBE=]CSV")]
        reference: Vec<String>,
        /// With `--png`: plot only this probe (repeatable).
        #[arg(long, value_name = "PROBE")]
        only: Vec<String>,
        /// With `--png`: the y range of the panels, `LO:HI`.
        #[arg(long, value_name = "LO:HI")]
        y_range: Option<String>,
    },
    /// The body states (`/bodies`) as CSV: id, time, pose, velocity,
    /// pressure and viscous force, torque, Cd, Cl per body and output.
    Bodies {
        /// The recording.
        file: PathBuf,
        /// Output CSV (refused if it exists; default: stdout).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Throughput: read only, read + FTLE bookkeeping, full replay to a file.
    Bench {
        /// The recording.
        file: PathBuf,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
}

fn mb(b: u64) -> f64 {
    b as f64 / 1e6
}

/// Run the command line.
pub fn run(cli: Cli) -> Result<(), ReplayError> {
    match cli.command {
        Command::Info { file, json } => {
            let i = crate::info(&file)?;
            if json {
                out(&(serde_json::to_string_pretty(&i.json()).unwrap_or_default() + "\n"));
            } else {
                out(&i.table());
            }
        }
        Command::Ftle {
            file,
            output,
            backward_window,
            forward_lag,
            forward_horizon,
            kernel,
            h_factor,
            method,
            ftle_only,
            threads,
        } => {
            if !(h_factor.is_finite() && h_factor > 0.0) {
                return Err(ReplayError::Argument(format!(
                    "--h-factor must be finite and > 0, got {h_factor}"
                )));
            }
            if forward_lag == Some(0) {
                return Err(ReplayError::Argument("--forward-lag must be >= 1".into()));
            }
            let opts = ReplayOptions {
                backward_window,
                forward_lag,
                forward_horizon,
                kernel: match kernel {
                    Kernel::Present => KernelConfiguration::Present,
                    Kernel::Reference => KernelConfiguration::Reference,
                },
                h_factor,
                method,
                copy_particles: !ftle_only,
                threads,
                ..ReplayOptions::default()
            };
            let s = crate::replay_ftle(&file, &output, &opts)?;
            eprintln!(
                "replay: {} frames ({} particles) -> {} FTLE- ({}) and {} FTLE+ frames in {}, window {}, lag {}, {:?} kernel, h x{}; ring peak {:.1} MB, peak RSS {:.1} MB, {:.2} s ({:.2} s evaluating)",
                s.frames,
                s.particles,
                s.backward,
                s.params.backward_method.name(),
                s.forward,
                output.display(),
                s.params
                    .backward_window
                    .map(|w| format!("{w} frames"))
                    .unwrap_or_else(|| "solver ref-pos".into()),
                s.params.forward_lag,
                s.params.kernel,
                s.params.h_factor,
                mb(s.ring_peak_bytes as u64),
                mb(crate::peak_rss_bytes().unwrap_or(0)),
                s.wall_s,
                s.eval_s
            );
            warn_truncated(&file, s.truncated_at, s.inexact_skipped);
        }
        Command::Probes {
            file,
            csv,
            png,
            reference,
            only,
            y_range,
        } => {
            if csv.is_none() && png.is_none() {
                return Err(ReplayError::Argument(
                    "replay probes: give --csv DIR and/or --png FILE".into(),
                ));
            }
            if let Some(dir) = &csv {
                for (path, rows) in crate::probes::export_probes_csv(&file, dir)? {
                    eprintln!("replay: {rows} samples -> {}", path.display());
                }
            }
            if let Some(p) = &png {
                let refs = reference
                    .iter()
                    .map(|r| crate::probes::read_reference(r))
                    .collect::<Result<Vec<_>, _>>()?;
                let y_range = match &y_range {
                    None => None,
                    Some(s) => {
                        let r = s.split_once(':').and_then(|(a, b)| {
                            Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?))
                        });
                        match r {
                            Some((a, b)) if a.is_finite() && b.is_finite() && a < b => Some((a, b)),
                            _ => {
                                return Err(ReplayError::Argument(format!(
                                    "--y-range {s:?}: expected LO:HI with LO < HI"
                                )))
                            }
                        }
                    }
                };
                let view = crate::probes::PlotView { only, y_range };
                let n = crate::probes::plot_probes(&file, p, &refs, &view)?;
                eprintln!("replay: {n} probe panels -> {}", p.display());
            }
        }
        Command::Bodies { file, output } => {
            let n = crate::export_bodies_csv(&file, output.as_deref())?;
            if let Some(o) = &output {
                eprintln!("replay: {n} body states -> {}", o.display());
            }
        }
        Command::Export { file, vtk } => {
            let s = crate::export_vtk(&file, &vtk)?;
            eprintln!(
                "replay: {} frames ({} with FTLE-, {} with FTLE+) -> {}",
                s.frames,
                s.with_backward,
                s.with_forward,
                s.pvd.display()
            );
            warn_truncated(&file, s.truncated_at, 0);
        }
        Command::Png {
            file,
            frame,
            field,
            output,
            threshold,
            slice_z,
            width,
            ridges,
            view,
            camera,
            surface,
        } => {
            if (camera.is_some() || surface) && threshold.is_none() {
                return Err(ReplayError::Argument(
                    "--camera and --surface draw a 3D threshold view: give --threshold too".into(),
                ));
            }
            let mut o = RenderOptions::new(field);
            o.view = view.map(|v| v.0);
            o.camera = camera.map(|c| c.0);
            o.surface = surface;
            o.threshold = threshold;
            o.slice_z = slice_z;
            o.width = width.clamp(200, 8000);
            let k = if ridges {
                let ro = crate::RidgeOptions {
                    frame,
                    field,
                    quantile: 0.9,
                    min_points: 5,
                    vtk: None,
                    csv: None,
                    png: Some(output.clone()),
                    width: o.width,
                    view: o.view,
                };
                crate::export_ridges(&file, &ro)?.0
            } else {
                crate::render_png(&file, frame, &output, &o)?
            };
            eprintln!("replay: frame {k} -> {}", output.display());
        }
        Command::Ridges {
            file,
            frame,
            field,
            quantile,
            min_points,
            vtk,
            csv,
            png,
            width,
        } => {
            let o = crate::RidgeOptions {
                frame,
                field,
                quantile,
                min_points,
                vtk: vtk.clone(),
                csv: csv.clone(),
                png: png.clone(),
                width: width.clamp(200, 8000),
                view: None,
            };
            let (k, set) = crate::export_ridge_set(&file, &o)?;
            let what = match &set {
                crate::RidgeSet::Curves(lines) => format!(
                    "{} ridges, {} points",
                    lines.len(),
                    lines.iter().map(|l| l.points.len()).sum::<usize>()
                ),
                crate::RidgeSet::Surface(pts) => {
                    format!("ridge surface of {} points with normals", pts.len())
                }
            };
            let mut to: Vec<String> = Vec::new();
            for p in [&vtk, &csv, &png].into_iter().flatten() {
                to.push(p.display().to_string());
            }
            eprintln!(
                "replay: frame {k}: {what}{}",
                if to.is_empty() {
                    String::new()
                } else {
                    format!(" -> {}", to.join(", "))
                }
            );
        }
        Command::Tubes {
            file,
            frame,
            field,
            threshold,
            axis,
            min_extent,
            link,
            csv,
        } => {
            let o = crate::TubeOptions {
                frame,
                field,
                threshold,
                axis,
                min_extent,
                link,
                csv,
            };
            let r = crate::find_tubes(&file, &o)?;
            out(&r.table(&o));
        }
        Command::StudyWindows {
            file,
            windows,
            frame,
            threshold,
            h_factor,
            method,
            width,
            output,
        } => {
            let o = StudyOptions {
                windows,
                frame,
                threshold,
                h_factor,
                method,
                width: width.clamp(200, 8000),
            };
            let (rows, md) = crate::study_windows(&file, &output, &o)?;
            out(&crate::study::table(&rows, &o, &file));
            eprintln!("replay: table -> {}", md.display());
        }
        Command::Probe {
            file,
            at,
            line,
            field,
            csv,
        } => {
            let mut points = Vec::new();
            for a in &at {
                points.push(
                    crate::probe::parse_point(a)
                        .map_err(|m| ReplayError::Argument(format!("--at {m}")))?,
                );
            }
            for l in &line {
                points.extend(
                    crate::probe::parse_line(l)
                        .map_err(|m| ReplayError::Argument(format!("--line {m}")))?,
                );
            }
            let s = crate::probe::probe(&file, &points, field)?;
            let text = s.csv();
            match &csv {
                Some(p) => std::fs::write(p, text).map_err(|source| ReplayError::Io {
                    path: p.clone(),
                    source,
                })?,
                None => out(&text),
            }
            eprintln!(
                "replay: {} frames x {} columns{}{}{}",
                s.times.len(),
                s.columns.len(),
                csv.as_ref().map(|p| format!(" -> {}", p.display())).unwrap_or_default(),
                match s.empty_cells() {
                    0 => String::new(),
                    n => format!("; {n} empty cells (no particle within 2h)"),
                },
                match s.shepard_fallbacks {
                    0 => String::new(),
                    n => format!("; {n} values from the Shepard average (too few particles for the linear fit)"),
                }
            );
            warn_truncated(&file, s.truncated_at, 0);
        }
        Command::Bench { file, threads } => crate::bench::bench(&file, threads)?,
    }
    Ok(())
}

/// Write to stdout; a closed pipe (`| head`) is not an error.
pub(crate) fn out(s: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    let _ = o.write_all(s.as_bytes()).and_then(|()| o.flush());
}

fn warn_truncated(file: &std::path::Path, at: Option<u64>, inexact: u64) {
    if let Some(b) = at {
        eprintln!(
            "replay: warning: {} ends without its footer at byte {b} (writer killed?); used every complete frame before it{}. `recorder recover {}` rebuilds an indexed copy.",
            file.display(),
            if inexact > 0 {
                format!(", skipped {inexact} without its header line")
            } else {
                String::new()
            },
            file.display()
        );
    }
}

/// A drawing window `x0,y0,x1,y1` (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View(pub [f64; 4]);

/// The comma-separated numbers of `s`, `what` naming them in the error.
fn numbers(s: &str, what: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("expected {what}, got {s:?}: {e}"))
}

/// Parse `--view x0,y0,x1,y1`: four finite numbers with x1 > x0 and y1 > y0.
fn parse_view(s: &str) -> Result<View, String> {
    let v = numbers(s, "x0,y0,x1,y1 (metres)")?;
    match v[..] {
        [x0, y0, x1, y1] if v.iter().all(|x| x.is_finite()) && x1 > x0 && y1 > y0 => {
            Ok(View([x0, y0, x1, y1]))
        }
        _ => Err(format!(
            "expected four finite numbers x0,y0,x1,y1 with x1 > x0 and y1 > y0, got {s:?}"
        )),
    }
}

/// Parse `--axis x|y|z`.
fn parse_axis(s: &str) -> Result<usize, String> {
    match s {
        "x" => Ok(0),
        "y" => Ok(1),
        "z" => Ok(2),
        _ => Err(format!("expected x, y or z, got {s:?}")),
    }
}

/// A camera direction `azimuth,elevation` (degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera(pub [f64; 2]);

/// Parse `--camera AZ,EL`: two finite numbers, the elevation in [−90, 90].
fn parse_camera(s: &str) -> Result<Camera, String> {
    let v = numbers(s, "azimuth,elevation (degrees)")?;
    match v[..] {
        [az, el] if az.is_finite() && el.is_finite() && el.abs() <= 90.0 => Ok(Camera([az, el])),
        _ => Err(format!(
            "expected two finite numbers azimuth,elevation (degrees) with the elevation in [-90, 90], got {s:?}"
        )),
    }
}

#[cfg(test)]
mod view_tests {
    use super::*;

    #[test]
    fn camera_parses_two_angles_and_refuses_the_rest() {
        assert_eq!(parse_camera("60,30"), Ok(Camera([60.0, 30.0])));
        assert_eq!(parse_camera("-120, 10"), Ok(Camera([-120.0, 10.0])));
        for bad in ["60", "60,30,1", "60,91", "x,1", "nan,0", ""] {
            assert!(parse_camera(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn view_parses_four_ordered_numbers_and_refuses_the_rest() {
        assert_eq!(parse_view("0,-1,2.5,1"), Ok(View([0.0, -1.0, 2.5, 1.0])));
        for bad in ["0,0,1", "0,0,1,x", "1,0,0,1", "0,0,1,nan", ""] {
            assert!(parse_view(bad).is_err(), "{bad}");
        }
    }
}
