//! Probe samples (issue 16) on the wire and in the recording: one message per
//! solver instant at which some probe is due, one [`ProbeRecord`] per value;
//! the recorder writes each probe as JSON on `/probes/<name>` (Foxglove's Plot
//! panel plots `/probes/<name>.p`, or `.p[3]` for a line probe's fourth
//! point), and replay exports CSV. The layout of each probe's values (which
//! columns, how long each) comes from the scene (`sph_scene::probes`); the
//! recorder stores it in the channel metadata as [`COLUMNS_KEY`].

use crate::records::{f, FieldType, PackedField, WireRecord};
use crate::series::SeriesPublisher;
use crate::transport::Stream;
use crate::{kind, FrameHeader, WireError};
use core::mem::{offset_of, size_of};
use iceoryx2::prelude::ZeroCopySend;
use std::time::Duration;

/// Prefix of the MCAP topic of each probe: `/probes/<name>`.
pub const PROBES_TOPIC_PREFIX: &str = "/probes/";

/// Channel-metadata key of a probe topic's layout, e.g. `p:1,u:1,v:1` or
/// `p:21` (name:length, in the order the values travel).
pub const COLUMNS_KEY: &str = "columns";

/// One value of one probe at one instant. 16 bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sph_lcs::ProbeRecord/1")]
#[repr(C)]
pub struct ProbeRecord {
    /// The value; NaN where there is none (no particle within the support,
    /// a dry gauge).
    pub value: f64,
    /// Index of the probe in the scene's `[[probe]]` list.
    pub probe: u32,
    /// Index of the value within the probe's sample (columns flattened).
    pub slot: u32,
}

impl WireRecord for ProbeRecord {
    const STRIDE: usize = size_of::<ProbeRecord>();
    const FIELDS: &'static [PackedField] = &[
        f("value", offset_of!(ProbeRecord, value), FieldType::F64),
        f("probe", offset_of!(ProbeRecord, probe), FieldType::U32),
        f("slot", offset_of!(ProbeRecord, slot), FieldType::U32),
    ];
}

/// A probe's layout as text for [`COLUMNS_KEY`].
pub fn columns_text(columns: &[(String, usize)]) -> String {
    columns
        .iter()
        .map(|(n, l)| format!("{n}:{l}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// The layout from [`columns_text`]'s text; `None` if malformed.
pub fn parse_columns(text: &str) -> Option<Vec<(String, usize)>> {
    text.split(',')
        .map(|c| {
            let (n, l) = c.rsplit_once(':')?;
            let l: usize = l.parse().ok()?;
            (!n.is_empty() && l > 0).then(|| (n.to_string(), l))
        })
        .collect()
}

fn json_number(x: f64) -> String {
    if x.is_finite() {
        // Shortest round-trip form; JSON has no NaN.
        format!("{x:?}")
    } else {
        "null".into()
    }
}

/// One probe sample as JSON: `{"time":…,"step":…,"<column>":value or
/// [values…], …}` (null where there is no value). `values` are the probe's
/// values in slot order.
pub fn sample_json(time: f64, step: u64, columns: &[(String, usize)], values: &[f64]) -> String {
    let mut out = format!("{{\"time\":{},\"step\":{step}", json_number(time));
    let mut k = 0;
    for (name, len) in columns {
        out.push_str(&format!(",\"{name}\":"));
        let v = |i: usize| values.get(i).copied().unwrap_or(f64::NAN);
        if *len == 1 {
            out.push_str(&json_number(v(k)));
        } else {
            let items: Vec<String> = (k..k + len).map(|i| json_number(v(i))).collect();
            out.push('[');
            out.push_str(&items.join(","));
            out.push(']');
        }
        k += len;
    }
    out.push('}');
    out
}

/// One probe's series: its name, layout (column name and length, in value
/// order) and samples (time, step, values in slot order; NaN where there is
/// none). What replay reads back from a recording and the live view keeps.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ProbeSeries {
    /// The probe's name (topic `/probes/<name>`).
    pub name: String,
    /// Its layout: column name and length, in value order.
    pub columns: Vec<(String, usize)>,
    /// (time, step, values in slot order).
    pub samples: Vec<(f64, u64, Vec<f64>)>,
}

impl ProbeSeries {
    /// An empty series of probe `name` with layout `columns`.
    pub fn new(name: &str, columns: Vec<(String, usize)>) -> Self {
        Self {
            name: name.to_string(),
            columns,
            samples: Vec::new(),
        }
    }

    /// Values per sample (the layout's lengths summed).
    pub fn width(&self) -> usize {
        self.columns.iter().map(|(_, l)| l).sum()
    }
}

/// One instant's records grouped per probe: `rows[k]` holds probe k's
/// values in slot order (NaN where a slot got no record), `None` when probe k
/// was not due. `widths[k]` is probe k's value count. A record naming a probe
/// or slot outside `widths` is returned as the error.
pub fn group(
    records: &[ProbeRecord],
    widths: &[usize],
) -> Result<Vec<Option<Vec<f64>>>, ProbeRecord> {
    let mut rows: Vec<Option<Vec<f64>>> = vec![None; widths.len()];
    for r in records {
        let k = r.probe as usize;
        let (Some(row), Some(w)) = (rows.get_mut(k), widths.get(k)) else {
            return Err(*r);
        };
        match row
            .get_or_insert_with(|| vec![f64::NAN; *w])
            .get_mut(r.slot as usize)
        {
            Some(v) => *v = r.value,
            None => return Err(*r),
        }
    }
    Ok(rows)
}

/// The CSV header of a probe: `time,step`, then one column per value (`p`,
/// or `p[0]`, `p[1]`, … for a line probe).
pub fn csv_header(columns: &[(String, usize)]) -> String {
    let mut out = String::from("time,step");
    for (name, len) in columns {
        if *len == 1 {
            out.push_str(&format!(",{name}"));
        } else {
            for i in 0..*len {
                out.push_str(&format!(",{name}[{i}]"));
            }
        }
    }
    out
}

/// One CSV row (an empty cell where there is no value).
pub fn csv_row(time: f64, step: u64, values: &[f64]) -> String {
    let mut out = format!("{time:?},{step}");
    for v in values {
        out.push(',');
        if v.is_finite() {
            out.push_str(&format!("{v:?}"));
        }
    }
    out
}

/// Publishes the probe samples on [`Stream::Probes`] (lossless, with the
/// ready handshake, like the particle frames).
#[derive(Debug)]
pub struct ProbePublisher {
    series: SeriesPublisher<ProbeRecord>,
    sent: u64,
}

impl ProbePublisher {
    /// Create the publisher on the solver's node name `solver-probes` and
    /// block until `expected` subscribers are ready.
    pub fn create(
        prefix: &str,
        expected: usize,
        base: FrameHeader,
        timeout: Duration,
    ) -> Result<Self, WireError> {
        let base = FrameHeader {
            kind: kind::PROBES,
            ..base
        };
        let series = SeriesPublisher::create(
            prefix,
            "solver-probes",
            Stream::Probes,
            expected,
            base,
            timeout,
        )?;
        Ok(Self { series, sent: 0 })
    }

    /// Publish one instant's values.
    pub fn publish(
        &mut self,
        step: u64,
        time: f64,
        values: &[ProbeRecord],
    ) -> Result<(), WireError> {
        let index = self.sent;
        self.series
            .publish((index, step, time), values.len(), |i| values[i])?;
        self.sent += 1;
        Ok(())
    }

    /// Send the end marker (idempotent; aborted after a failure or when
    /// `aborted`).
    pub fn end(&mut self, aborted: bool) -> Result<(), WireError> {
        self.series.end(aborted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_json_and_csv() {
        let cols = vec![("p".to_string(), 1), ("u".to_string(), 3)];
        let text = columns_text(&cols);
        assert_eq!(text, "p:1,u:3");
        assert_eq!(parse_columns(&text), Some(cols.clone()));
        assert_eq!(parse_columns("p"), None);
        assert_eq!(parse_columns("p:0"), None);
        let v = [1.5, 0.1, f64::NAN, -2e-7];
        let j = sample_json(0.25, 7, &cols, &v);
        assert_eq!(j, r#"{"time":0.25,"step":7,"p":1.5,"u":[0.1,null,-2e-7]}"#);
        let parsed: serde_json::Value = serde_json::from_str(&j).unwrap();
        assert_eq!(parsed["u"][0].as_f64(), Some(0.1));
        assert_eq!(csv_header(&cols), "time,step,p,u[0],u[1],u[2]");
        assert_eq!(csv_row(0.25, 7, &v), "0.25,7,1.5,0.1,,-2e-7");
        assert_eq!(size_of::<ProbeRecord>(), 16);
    }
}
