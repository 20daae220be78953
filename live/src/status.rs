//! `/status.json`: the view's own stream counters joined with the status
//! file `launch` writes every half second.

use crate::store::{Latest, StreamCounts};
use serde_json::{json, Value};
use sph_wire::messages::RunStatus;
use std::path::Path;
use std::time::SystemTime;

/// After this long without a rewrite the launch status counts as stale
/// (launch itself is gone or hung).
pub const STALE_S: f64 = 3.0;

fn stream(c: &StreamCounts) -> Value {
    match &c.last {
        Some(h) => json!({
            "received": c.received,
            "skipped": c.skipped,
            "index": h.index,
            "time": h.time,
            "step": h.step,
            "particles": h.count,
            "horizon": h.horizon,
            "dim": h.dim,
            "ended": c.ended,
            "lost": c.lost,
        }),
        None => json!({ "received": 0, "ended": c.ended, "lost": c.lost }),
    }
}

/// Resident and peak memory of this process (MB), from /proc.
pub fn own_memory_mb() -> (Option<f64>, Option<f64>) {
    sph_wire::proc_memory_mb("self")
}

/// The launch status file ([`RunStatus`], the type launch writes) plus its
/// age (s); `None` without a readable file.
pub fn read_launch_status(path: &Path) -> (Option<RunStatus>, Option<f64>) {
    let age = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok())
        .map(|d| d.as_secs_f64());
    let v = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<RunStatus>(&t).ok());
    (v, age)
}

/// The launch status file as JSON plus its age (s); `Null` without a file.
pub fn launch_status(path: &Path) -> (Value, Option<f64>) {
    let (v, age) = read_launch_status(path);
    let v = v
        .and_then(|s| serde_json::to_value(s).ok())
        .unwrap_or(Value::Null);
    (v, age)
}

/// Lag of stream `b` behind `a` in frames and seconds.
fn lag(a: &StreamCounts, b: &StreamCounts) -> Value {
    match (&a.last, &b.last) {
        (Some(a), Some(b)) => json!({
            "frames": a.index as i64 - b.index as i64,
            "seconds": a.time - b.time,
        }),
        _ => Value::Null,
    }
}

/// The whole status document.
pub fn status_json(
    l: &Latest,
    url: &str,
    uptime: f64,
    render: Value,
    status_file: Option<&Path>,
) -> Value {
    let (rss, hwm) = own_memory_mb();
    let (launch, age) = match status_file {
        Some(p) => launch_status(p),
        None => (Value::Null, None),
    };
    json!({
        "url": url,
        "uptime_s": uptime,
        "streams": {
            "particles": stream(&l.particles_count),
            "ftle_backward": stream(&l.backward_count),
            "ftle_forward": stream(&l.forward_count),
        },
        "lag": {
            "ftle_backward": lag(&l.particles_count, &l.backward_count),
            "ftle_forward": lag(&l.particles_count, &l.forward_count),
        },
        "render": render,
        "live_view": { "rss_mb": rss, "peak_mb": hwm },
        "subscriber_error": l.error,
        "launch": launch,
        "launch_age_s": age,
        "launch_stale": age.map(|a| a > STALE_S),
    })
}
