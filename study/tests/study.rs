//! `study --quick` through the library: errors fall with resolution
//! where the method converges (Taylor–Green with RK4, the dam-break front
//! against the finest run, the FTLE on the nonlinear map x = 1.5X, y = X² + Y,
//! the double-gyre ridge as the output interval shrinks), composed FTLE
//! stays on the exact ridge where the direct evaluation saturates, f64 positions stay
//! exact where f32 overflows, every knee lies in a converging family, and the
//! Markdown, CSV and PNG outputs are written. Plus the knee rule on made-up
//! points (no timing assertions anywhere).
use sph_study::{divergence, knee, run_study, Knee, KneeRule, StudyPoint, StudyReport};

fn series<'a>(rep: &'a StudyReport, bench: &str, family: &str) -> Vec<&'a StudyPoint> {
    let mut v: Vec<&StudyPoint> = rep
        .points
        .iter()
        .filter(|p| p.bench == bench && p.family == family)
        .collect();
    v.sort_by(|a, b| b.setting.total_cmp(&a.setting));
    v
}

fn assert_falls(v: &[&StudyPoint], what: &str, min_len: usize) {
    assert!(
        v.len() >= min_len,
        "{what}: {min_len} settings, got {}",
        v.len()
    );
    let e: Vec<f64> = v.iter().map(|p| p.error).collect();
    assert!(
        e.windows(2).all(|w| w[1] < w[0]),
        "{what}: error must fall as the knob is refined: {e:?}"
    );
}

#[test]
fn quick_study_errors_fall_with_resolution_and_files_are_written() {
    let out = std::env::temp_dir().join(format!("sph-study-test-{}", std::process::id()));
    let rep = run_study(true, &out).expect("quick study runs");
    assert!(
        rep.failures.is_empty(),
        "failed settings: {:?}",
        rep.failures
    );
    for p in &rep.points {
        assert!(p.wall > 0.0, "wall time of {p:?}");
        assert!(p.error.is_finite(), "error of {p:?}");
    }
    for b in sph_study::BENCHES {
        if b.name == "launch" {
            continue; // needs the launch binary, checked below when present
        }
        assert!(
            rep.points.iter().any(|p| p.bench == b.name),
            "{} measured",
            b.name
        );
    }
    assert_falls(&series(&rep, "tgv", "rk4 h/dx=2"), "tgv rk4 h/dx=2", 3);
    assert_falls(
        &series(&rep, "dam-break-self", "rk4 h/dx=2"),
        "dam-break-self rk4 h/dx=2",
        2,
    );
    for fam in [
        "both h/dx=2",
        "back h/dx=2",
        "both h/dx=1.3",
        "back h/dx=1.3",
    ] {
        assert_falls(&series(&rep, "ftle-nonlinear", fam), fam, 3);
    }
    assert_falls(
        &series(&rep, "ftle-interval", "linear in time"),
        "ftle-interval linear",
        3,
    );
    // Direct against composed F over the window (ftle-window): the direct
    // evaluation saturates as T grows (its ridge error rises at every longer
    // window), the composed one stays within 2% of the exact tangent at every
    // window (measured 0.4-0.9% at Δx = 0.02, T = 2.5-10; 2% is the bound
    // the composed tests take for the ridge height, ftle/tests/composed.rs)
    // and below the direct one.
    for dir in ["FTLE-", "FTLE+"] {
        let mut direct = series(&rep, "ftle-window", &format!("direct {dir}"));
        let composed = series(&rep, "ftle-window", &format!("composed {dir}"));
        assert_eq!(direct.len(), 3, "ftle-window direct {dir}: three windows");
        assert_eq!(composed.len(), direct.len(), "ftle-window composed {dir}");
        direct.reverse(); // shortest window first
        let e: Vec<f64> = direct.iter().map(|p| p.error).collect();
        assert!(
            e.windows(2).all(|w| w[1] > w[0]),
            "direct {dir} saturates: its ridge error must rise with T: {e:?}"
        );
        for (c, d) in composed.iter().zip(direct.iter().rev()) {
            assert_eq!(c.setting, d.setting);
            assert!(
                c.error < 0.02 && c.error < d.error,
                "composed {dir} at T = {}: {} (direct {})",
                c.setting,
                c.error,
                d.error
            );
        }
    }
    // f64 is exact on the hyperbolic oracle up to λT = 700; f32 positions lose
    // it past e^88.7 (overflow) and are within 1e-4 below.
    for p in series(&rep, "f32-linear", "f64") {
        assert!(p.error < 1e-10, "f64 at λT = {}: {}", p.setting, p.error);
    }
    for p in series(&rep, "f32-linear", "f32") {
        if p.setting >= 90.0 {
            assert_eq!(p.error, 1.0, "f32 overflows at λT = {}", p.setting);
        } else {
            assert!(p.error < 1e-4, "f32 at λT = {}: {}", p.setting, p.error);
        }
    }
    // Every knee lies in a converging family of its benchmark.
    for (bench, k) in &rep.knees {
        if let Knee::At(i, _) = k {
            let pts = rep.bench(bench);
            assert_eq!(divergence(&pts, &pts[*i].family), None, "{bench} knee");
        }
    }
    for r in &rep.rates {
        assert!(r.steps > 0 && r.solver_wall > 0.0, "launch row {r:?}");
    }
    assert!(rep.recommended.starts_with("recommended defaults"));
    for f in ["study.md", "study.csv", "study.png"] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 0, "{f} written and non-empty");
    }
    let png = std::fs::read(out.join("study.png")).expect("png readable");
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&out);
}

fn pt(family: &str, dx: f64, signed: f64, wall: f64) -> StudyPoint {
    let mut p = StudyPoint::new("tgv", family.into(), dx, 1, signed.abs(), wall);
    p.signed = Some(signed);
    p
}

#[test]
fn knee_skips_rising_and_zero_crossing_families() {
    let pts = [
        // Converges: 1e-2, 4e-3, 1.5e-3.
        pt("a", 0.1, 1e-2, 1.0),
        pt("a", 0.05, 4e-3, 8.0),
        pt("a", 0.025, 1.5e-3, 64.0),
        // Crosses zero between 0.05 and 0.025 and is accidentally tiny there.
        pt("b", 0.1, 8e-3, 0.5),
        pt("b", 0.05, 2e-3, 4.0),
        pt("b", 0.025, -1e-5, 32.0),
        // Error grows with resolution.
        pt("c", 0.1, 1e-4, 0.1),
        pt("c", 0.05, 2e-4, 0.8),
    ];
    let refs: Vec<&StudyPoint> = pts.iter().collect();
    assert_eq!(divergence(&refs, "a"), None);
    assert!(divergence(&refs, "b").unwrap().contains("crosses zero"));
    assert!(divergence(&refs, "c").unwrap().contains("rises"));
    let rule = KneeRule::Resolution { exclude: None };
    // Only family a is eligible; its best is 1.5e-3 and nothing else of a is
    // within 2x, so the knee is a's finest setting.
    match knee(&refs, rule) {
        Some(Knee::At(i, why)) => {
            assert_eq!((refs[i].family.as_str(), refs[i].setting), ("a", 0.025));
            assert!(why.contains("finest"), "{why}");
        }
        k => panic!("unexpected knee {k:?}"),
    }
    // Without a converging family there is no knee.
    let only_c: Vec<&StudyPoint> = pts.iter().filter(|p| p.family == "c").collect();
    assert!(matches!(knee(&only_c, rule), Some(Knee::NotDetermined(_))));
    // A tolerance rule takes the coarsest converging setting within tolerance.
    let tol = KneeRule::Tolerance {
        tol: 5e-3,
        exclude: None,
    };
    match knee(&refs, tol) {
        Some(Knee::At(i, _)) => assert_eq!(refs[i].setting, 0.05),
        k => panic!("unexpected knee {k:?}"),
    }
}
