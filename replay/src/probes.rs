//! The probe samples a run recorded (`/probes/<name>`, issue 16): read them
//! back, export them as CSV (`replay probes FILE --csv DIR`) and plot them
//! (`--png FILE`). The layout of each probe's values comes from its
//! channel's metadata ([`sph_wire::probes::COLUMNS_KEY`]).

use crate::read::{Event, RecordingReader};
use crate::{io_err, ReplayError};
use sph_wire::probes::{csv_header, csv_row, parse_columns, COLUMNS_KEY};
use sph_wire::PROBES_TOPIC_PREFIX;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One probe's recorded series.
pub type RecordedProbe = sph_wire::probes::ProbeSeries;

/// Every probe recorded in `file`, in the order their topics first appear.
pub fn read_probes(file: &Path) -> Result<Vec<RecordedProbe>, ReplayError> {
    let content = |what: String| ReplayError::Content {
        path: file.to_path_buf(),
        what,
    };
    let mut reader = RecordingReader::open(file)?;
    let mut out: Vec<RecordedProbe> = Vec::new();
    while let Some(ev) = reader.next_event()? {
        let Event::Other { topic, data, .. } = ev else {
            continue;
        };
        let Some(name) = topic.strip_prefix(PROBES_TOPIC_PREFIX) else {
            continue;
        };
        let k = match out.iter().position(|p| p.name == name) {
            Some(k) => k,
            None => {
                let meta = reader
                    .channels()
                    .values()
                    .find(|c| c.topic == topic)
                    .and_then(|c| c.metadata.get(COLUMNS_KEY).cloned());
                let columns = meta.as_deref().and_then(parse_columns).ok_or_else(|| {
                    content(format!(
                        "{topic}: the channel has no readable `{COLUMNS_KEY}` layout"
                    ))
                })?;
                out.push(RecordedProbe {
                    name: name.to_string(),
                    columns,
                    samples: Vec::new(),
                });
                out.len() - 1
            }
        };
        let v: serde_json::Value = serde_json::from_slice(&data)
            .map_err(|e| content(format!("{topic}: not a probe sample: {e}")))?;
        let p = &mut out[k];
        let num = |x: &serde_json::Value| x.as_f64().unwrap_or(f64::NAN);
        let time = v.get("time").and_then(|t| t.as_f64());
        let step = v.get("step").and_then(|t| t.as_u64());
        let (Some(time), Some(step)) = (time, step) else {
            return Err(content(format!("{topic}: a sample without time or step")));
        };
        let mut values = Vec::new();
        for (c, len) in &p.columns {
            match (v.get(c), *len) {
                (Some(x), 1) => values.push(num(x)),
                (Some(serde_json::Value::Array(a)), n) if a.len() == n => {
                    values.extend(a.iter().map(num))
                }
                _ => {
                    return Err(content(format!(
                        "{topic}: sample at t = {time} lacks column `{c}` of length {len}"
                    )))
                }
            }
        }
        p.samples.push((time, step, values));
    }
    Ok(out)
}

/// Write each recorded probe to `dir/<name>.csv` (the directory is created;
/// an existing file is refused); returns the files and their row counts.
pub fn export_probes_csv(file: &Path, dir: &Path) -> Result<Vec<(PathBuf, usize)>, ReplayError> {
    let probes = read_probes(file)?;
    if probes.is_empty() {
        return Err(ReplayError::Content {
            path: file.to_path_buf(),
            what: format!(
                "no {PROBES_TOPIC_PREFIX}<name> topic (the scene has no [[probe]], or it was recorded without them)"
            ),
        });
    }
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut written = Vec::new();
    for p in &probes {
        let path = dir.join(format!("{}.csv", p.name));
        let mut text = csv_header(&p.columns);
        text.push('\n');
        for (t, s, v) in &p.samples {
            text.push_str(&csv_row(*t, *s, v));
            text.push('\n');
        }
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(io_err(&path))?;
        f.write_all(text.as_bytes()).map_err(io_err(&path))?;
        written.push((path, p.samples.len()));
    }
    Ok(written)
}

/// Which probes a plot shows and how.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlotView {
    /// Only these probes (empty: all).
    pub only: Vec<String>,
    /// The y range of every panel (`None`: the data's).
    pub y_range: Option<(f64, f64)>,
}

/// A reference series to draw over the probes (e.g. an experiment): its
/// label, the probes it applies to (`None`: every panel) and its points.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Legend text.
    pub label: String,
    /// Draw it on this probe's panel only (`None`: on every panel).
    pub probe: Option<String>,
    /// (t, value) points.
    pub points: Vec<(f64, f64)>,
}

/// Read a reference series from a CSV of `t,value` rows (a header line and
/// `#` comments are skipped), given as `[PROBE=]FILE`; the label is the file
/// stem. Errors name the file and line.
pub fn read_reference(arg: &str) -> Result<Reference, ReplayError> {
    let (probe, path) = match arg.split_once('=') {
        Some((p, f)) => (Some(p.to_string()), Path::new(f)),
        None => (None, Path::new(arg)),
    };
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut points = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = l.split(',').map(str::trim).collect();
        let parsed = match cols.as_slice() {
            [t, v, ..] => t.parse::<f64>().ok().zip(v.parse::<f64>().ok()),
            _ => None,
        };
        match parsed {
            Some(p) => points.push(p),
            None if points.is_empty() => {} // a header line
            None => {
                return Err(ReplayError::Argument(format!(
                    "--reference {}: line {}: expected `t,value`, found {l:?}",
                    path.display(),
                    n + 1
                )))
            }
        }
    }
    if points.is_empty() {
        return Err(ReplayError::Argument(format!(
            "--reference {}: no `t,value` row",
            path.display()
        )));
    }
    let label = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "reference".into());
    Ok(Reference {
        label,
        probe,
        points,
    })
}

/// Plot every recorded probe: one panel per probe, one curve per scalar
/// column against time (a line probe's points as separate curves, up to 8
/// of them evenly chosen), linear axes, with the `references` drawn as
/// discs; written as one PNG.
pub fn plot_probes(
    file: &Path,
    png: &Path,
    references: &[Reference],
    view: &PlotView,
) -> Result<usize, ReplayError> {
    use sph_render::plot::{probe_panels, write_panels, Marker, Series};
    let mut probes = read_probes(file)?;
    if !view.only.is_empty() {
        if let Some(n) = view
            .only
            .iter()
            .find(|n| !probes.iter().any(|p| &p.name == *n))
        {
            return Err(ReplayError::Argument(format!(
                "--only {n}: no such probe in the recording (it has {})",
                probes
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        probes.retain(|p| view.only.contains(&p.name));
    }
    if probes.is_empty() {
        return Err(ReplayError::Content {
            path: file.to_path_buf(),
            what: format!("no {PROBES_TOPIC_PREFIX}<name> topic to plot"),
        });
    }
    let mut panels = probe_panels(&probes, view.y_range);
    for (panel, p) in panels.iter_mut().zip(&probes) {
        for r in references
            .iter()
            .filter(|r| r.probe.as_deref().is_none_or(|n| n == p.name))
        {
            panel.series.push(Series {
                label: r.label.clone(),
                color: [0, 0, 0],
                marker: Marker::Disc,
                points: r.points.clone(),
            });
        }
    }
    write_panels(&panels, panels.len().min(2), png).map_err(|e| ReplayError::Io {
        path: png.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    })?;
    Ok(panels.len())
}
