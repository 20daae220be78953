//! `solver study --quick` through the library: errors fall with resolution
//! where the method converges (Taylor–Green with RK4, the FTLE on the
//! nonlinear map x = 1.5X, y = X² + Y), every point is measured (wall > 0,
//! finite error), and the Markdown, CSV and PNG outputs are written.
use sph_solver::study::{run_study, StudyPoint, StudyReport};

fn series<'a>(rep: &'a StudyReport, bench: &str, family: &str) -> Vec<&'a StudyPoint> {
    let mut v: Vec<&StudyPoint> = rep
        .points
        .iter()
        .filter(|p| p.bench == bench && p.family == family)
        .collect();
    v.sort_by(|a, b| b.dx.total_cmp(&a.dx));
    v
}

fn assert_falls(v: &[&StudyPoint], what: &str) {
    assert!(v.len() >= 3, "{what}: three resolutions, got {}", v.len());
    let e: Vec<f64> = v.iter().map(|p| p.error).collect();
    assert!(
        e.windows(2).all(|w| w[1] < w[0]),
        "{what}: error must fall as Δx falls: {e:?}"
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
    for bench in sph_solver::study::BENCHES {
        assert!(
            rep.points.iter().any(|p| p.bench == bench),
            "{bench} measured"
        );
    }
    assert_falls(&series(&rep, "tgv", "rk4 h/dx=2"), "tgv rk4 h/dx=2");
    for fam in [
        "both h/dx=2",
        "back h/dx=2",
        "both h/dx=1.3",
        "back h/dx=1.3",
    ] {
        assert_falls(&series(&rep, "ftle-nonlinear", fam), fam);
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
