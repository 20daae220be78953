//! Probes through the real pipeline (issue 16): `launch` runs solver and
//! recorder on a small dam break with probes; each probe is its own MCAP
//! topic `/probes/<name>` (JSON with a JSON schema, the layout in the
//! channel metadata), `replay probes --csv` exports the same values bit for
//! bit, `--png` draws them, and a probe sampled every step equals `replay
//! probe` applied afterwards to frames written every step.

use sph_lcs_tests::procs::{fresh_dir, launch_recorded, pipeline_bins};
use std::path::Path;
use std::process::Command;

/// A 1 m × 0.6 m tank with a 0.4 m × 0.4 m water column at the left. With
/// U = 3 m/s (c0 = 30 m/s) and h = 0.04 m the CFL step is about 0.0013 s, so
/// the output interval of 0.001 s sets every step: a frame is written at
/// the end of each step.
const DAM: &str = r#"
name = "probed-dam"
dim = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 0.6]
[resolution]
dx = 0.02
[time]
end = 0.06
output_interval = 0.001
[fluid]
rho0 = 1000.0
reference_velocity = 3.0
[[fluid-block]]
min = [0.0, 0.0]
max = [0.4, 0.4]
pressure = "hydrostatic"
[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [1.0, 0.6] }
[effects.gravity]
g = [0.0, -9.81]
[effects.density-diffusion]
[effects.artificial-viscosity]
alpha = 0.02

[[probe]]
name = "inside"
kind = "point"
at = [0.2, 0.15]
fields = ["pressure", "velocity"]
every_step = true

[[probe]]
name = "profile"
kind = "line"
from = [0.1, 0.1]
to = [0.3, 0.3]
points = 4
every_step = true

[[probe]]
name = "gauge"
kind = "gauge"
from = [0.6, 0.0]
to = [0.6, 0.6]
interval = 0.01

[[probe]]
name = "energy"
kind = "global"
interval = 0.01
"#;

/// `(channel metadata, JSON payload)` of every message on `topic`.
fn messages(
    path: &Path,
    topic: &str,
) -> Vec<(
    std::collections::BTreeMap<String, String>,
    serde_json::Value,
)> {
    let buf = std::fs::read(path).expect("recording");
    mcap::MessageStream::new(&buf)
        .expect("mcap")
        .map(|m| m.expect("valid message"))
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            assert_eq!(m.channel.message_encoding, "json", "{topic}");
            let schema = m.channel.schema.as_ref().expect("a schema");
            assert_eq!(schema.encoding, "jsonschema");
            let _: serde_json::Value =
                serde_json::from_slice(&schema.data).expect("the schema is JSON");
            (
                m.channel.metadata.clone(),
                serde_json::from_slice(&m.data).expect("JSON"),
            )
        })
        .collect()
}

fn csv(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .expect("csv")
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// Without the probes service, the recorder's `/probes/<name>` channels and
/// `replay probes` this fails at its first assertion (no topic).
#[test]
fn probes_are_recorded_exported_and_match_replay_probe() {
    let dir = fresh_dir("probes");
    let out = launch_recorded(&dir, "dam.toml", DAM);

    let inside = messages(&out, "/probes/inside");
    assert!(inside.len() > 20, "{} samples", inside.len());
    assert_eq!(inside[0].0["columns"], "p:1,u:1,v:1");
    let profile = messages(&out, "/probes/profile");
    assert_eq!(profile[0].0["columns"], "p:4");
    assert_eq!(profile[0].1["p"].as_array().map(Vec::len), Some(4));
    let gauge = messages(&out, "/probes/gauge");
    assert_eq!(gauge.len(), 7, "t = 0, 0.01, …, 0.06");
    // The front has not reached x = 0.6 m by t = 0.06 s: the gauge is dry.
    assert!(gauge.iter().all(|g| g.1["elevation"].is_null()));
    let energy = messages(&out, "/probes/energy");
    assert_eq!(energy.len(), 7);
    let (pe0, ke_end) = (
        energy[0].1["potential_energy"].as_f64().unwrap(),
        energy[6].1["kinetic_energy"].as_f64().unwrap(),
    );
    assert!(ke_end > 0.0 && pe0 > 0.0, "the column has started to fall");

    // replay probes --csv: the JSON values, bit for bit; --png draws them.
    let csv_dir = dir.join("csv");
    let png = dir.join("probes.png");
    let st = Command::new(pipeline_bins().join("replay"))
        .args(["probes", out.to_str().unwrap(), "--csv"])
        .arg(&csv_dir)
        .arg("--png")
        .arg(&png)
        .status()
        .expect("replay runs");
    assert!(st.success(), "replay probes failed");
    assert!(std::fs::metadata(&png).expect("png").len() > 1000);
    let rows = csv(&csv_dir.join("inside.csv"));
    assert_eq!(rows[0], ["time", "step", "p", "u", "v"]);
    assert_eq!(rows.len() - 1, inside.len());
    for (row, (_, j)) in rows[1..].iter().zip(&inside) {
        let f = |i: usize| row[i].parse::<f64>().expect("number");
        assert_eq!(f(0), j["time"].as_f64().unwrap());
        assert_eq!(f(2), j["p"].as_f64().unwrap());
        assert_eq!(f(3), j["u"].as_f64().unwrap());
        assert_eq!(f(4), j["v"].as_f64().unwrap());
    }
    let prow = csv(&csv_dir.join("profile.csv"));
    assert_eq!(prow[0], ["time", "step", "p[0]", "p[1]", "p[2]", "p[3]"]);

    // replay probe on the recorded frames (one per step) at the same point:
    // the same interpolation over the same particles (no ghost within 2h of
    // (0.2, 0.15)), so the series agree to round-off (the summation order
    // of the two neighbour grids differs).
    let replayed = dir.join("replayed.csv");
    let st = Command::new(pipeline_bins().join("replay"))
        .args(["probe", out.to_str().unwrap(), "--at", "0.2,0.15", "--csv"])
        .arg(&replayed)
        .status()
        .expect("replay runs");
    assert!(st.success(), "replay probe failed");
    let r = csv(&replayed);
    assert_eq!(r.len() - 1, inside.len(), "one frame per probe sample");
    let mut worst = 0.0f64;
    for (row, (_, j)) in r[1..].iter().zip(&inside) {
        let t: f64 = row[0].parse().unwrap();
        assert!((t - j["time"].as_f64().unwrap()).abs() < 1e-12, "{t}");
        let p: f64 = row[1].parse().unwrap();
        let q = j["p"].as_f64().unwrap();
        worst = worst.max((p - q).abs() / q.abs().max(1.0));
    }
    println!("probe vs replay probe: worst relative difference {worst:.2e}");
    assert!(worst < 1e-9, "{worst}");

    // The README's Python snippet reads the same samples back, bit for bit.
    python_reads_back(&out, &inside);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The code block after `<!-- probes-python -->` in the README.
fn readme_python_snippet() -> String {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"))
        .expect("README.md");
    let at = readme
        .find("<!-- probes-python -->")
        .expect("the README marks its probe snippet");
    let rest = &readme[at..];
    let start = rest.find("```python\n").expect("a python block") + "```python\n".len();
    let len = rest[start..].find("```").expect("the block ends");
    rest[start..start + len].to_string()
}

/// Run the README snippet with `python3` on `/probes/inside` and compare
/// each printed (time, p) with the recorded JSON. Needs `python3` with the
/// `mcap` and `zstandard` packages (`.ci/run` installs them from
/// `.ci/requirements.txt`); `SPH_LCS_SKIP_PYTHON=1` skips it, saying so.
fn python_reads_back(
    out: &Path,
    inside: &[(
        std::collections::BTreeMap<String, String>,
        serde_json::Value,
    )],
) {
    if std::env::var("SPH_LCS_SKIP_PYTHON").as_deref() == Ok("1") {
        eprintln!("SKIPPED: the README's Python snippet (SPH_LCS_SKIP_PYTHON=1)");
        return;
    }
    let py = std::env::var("SPH_LCS_PYTHON").unwrap_or_else(|_| "python3".into());
    let o = Command::new(&py)
        .arg("-c")
        .arg(readme_python_snippet())
        .arg(out)
        .args(["/probes/inside", "p"])
        .output()
        .unwrap_or_else(|e| panic!("{py}: {e} (set SPH_LCS_SKIP_PYTHON=1 to skip)"));
    assert!(
        o.status.success(),
        "the README snippet failed (pip install mcap zstandard, or SPH_LCS_SKIP_PYTHON=1):\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = String::from_utf8(o.stdout).expect("utf-8");
    let rows: Vec<(f64, f64)> = text
        .lines()
        .map(|l| {
            let (t, p) = l.split_once(' ').expect("time and value");
            (t.parse().expect("time"), p.parse().expect("value"))
        })
        .collect();
    assert_eq!(rows.len(), inside.len(), "one line per sample");
    for ((t, p), (_, j)) in rows.iter().zip(inside) {
        assert_eq!(*t, j["time"].as_f64().unwrap());
        assert_eq!(*p, j["p"].as_f64().unwrap());
    }
}
