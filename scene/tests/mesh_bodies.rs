//! Bodies from STL files (issue 18): a cube read from ASCII and binary STL
//! answers inside tests and closest points as the exact cube does; an open
//! or misoriented mesh, a missing file and a mesh in a 2D scene are refused,
//! each naming what is wrong.

use glam::DVec3;
use sph_scene::mesh::{write_binary_stl, MeshLoadError};
use sph_scene::{Scene, SceneLoadError, SolidGeom};
use std::path::{Path, PathBuf};

/// A fresh directory for one test's files.
fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sph_mesh_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The unit cube [0, 1]³ as 12 triangles, counter-clockwise from outside.
fn cube() -> Vec<[[f64; 3]; 3]> {
    let c = |k: usize| [(k & 1) as f64, (k >> 1 & 1) as f64, (k >> 2 & 1) as f64];
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    quads
        .iter()
        .flat_map(|q| [[c(q[0]), c(q[1]), c(q[2])], [c(q[0]), c(q[2]), c(q[3])]])
        .collect()
}

fn ascii_stl(tris: &[[[f64; 3]; 3]]) -> String {
    let mut s = String::from("solid cube\n");
    for t in tris {
        s.push_str("  facet normal 0 0 0\n    outer loop\n");
        for v in t {
            s.push_str(&format!("      vertex {} {} {}\n", v[0], v[1], v[2]));
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid cube\n");
    s
}

/// A 3D scene whose one body is the mesh `file` shifted by `offset`.
fn scene_text(dim: usize, file: &str, offset: [f64; 3]) -> String {
    let (min, max) = if dim == 3 {
        ("[-1.0, -1.0, -1.0]", "[3.0, 3.0, 3.0]")
    } else {
        ("[-1.0, -1.0]", "[3.0, 3.0]")
    };
    format!(
        r#"name = "mesh"
dim = {dim}
[domain]
min = {min}
max = {max}
[resolution]
dx = 0.25
[time]
end = 0.1
output_interval = 0.05
[fluid]
rho0 = 1000.0
reference_velocity = 1.0
[[fluid-block]]
min = {min}
max = {max}
[[solid]]
shape = {{ type = "mesh", file = "{file}", offset = [{}, {}, {}] }}
"#,
        offset[0], offset[1], offset[2]
    )
}

/// The exact unit cube: inside, the nearest face; outside, the clamp.
fn exact_cube(p: DVec3) -> (bool, DVec3) {
    let a = p.to_array();
    let inside = a.iter().all(|x| *x > 0.0 && *x < 1.0);
    if !inside {
        return (false, DVec3::from_array(a.map(|x| x.clamp(0.0, 1.0))));
    }
    let (mut best, mut q) = (f64::INFINITY, a);
    for k in 0..3 {
        for (d, face) in [(a[k], 0.0), (1.0 - a[k], 1.0)] {
            if d < best {
                best = d;
                q = a;
                q[k] = face;
            }
        }
    }
    (true, DVec3::from_array(q))
}

/// Points spread over [−0.5, 1.5]³ (a fixed linear congruential sequence),
/// without those whose nearest two faces are within 1e-6 (inside, the
/// closest point is then not unique).
fn points() -> Vec<DVec3> {
    let mut s: u64 = 0x2545_f491_4f6c_dd1d;
    let mut u = || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::new();
    while out.len() < 2000 {
        let p = DVec3::new(2.0 * u() - 0.5, 2.0 * u() - 0.5, 2.0 * u() - 0.5);
        let mut d: Vec<f64> = (0..3)
            .flat_map(|k| [p[k].abs(), (1.0 - p[k]).abs()])
            .collect();
        d.sort_by(f64::total_cmp);
        if d[1] - d[0] > 1e-6 {
            out.push(p);
        }
    }
    out
}

/// The cube read from an ASCII and from a binary STL, shifted by (0.5, 0, 0)
/// through the scene's `offset`, answers like the exact cube at 2,000
/// points (both sides, every face, edge and corner region). The corners are
/// 0 and 1, exact in f32, so the only error is the projection's round-off:
/// 1e-12 m on a unit cube.
#[test]
fn a_cube_stl_answers_like_the_exact_cube() {
    let d = tmp("cube");
    std::fs::write(d.join("cube_ascii.stl"), ascii_stl(&cube())).expect("write");
    write_binary_stl(&d.join("cube_bin.stl"), &cube()).expect("write");
    let shift = DVec3::new(0.5, 0.0, 0.0);
    for file in ["cube_ascii.stl", "cube_bin.stl"] {
        let s = Scene::parse(&scene_text(3, file, shift.to_array()), &d.join("s.toml"))
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        let g = SolidGeom::<DVec3>::from_shape(&s.solids[0].shape);
        let (mut inside, mut outside) = (0, 0);
        for p in points() {
            let (want_in, want_c) = exact_cube(p);
            let q = p + shift;
            assert_eq!(g.contains(q), want_in, "{file}: {p}");
            let c = g.closest_surface_point(q) - shift;
            assert!(
                (c - want_c).length() < 1e-12,
                "{file}: {p}: {c} vs {want_c}"
            );
            if want_in {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        assert!(inside > 100 && outside > 100, "{inside} {outside}");
        // The reference point of a mesh body is its volume centroid.
        let r = s.solids[0].reference_point();
        assert!((DVec3::from_array(r) - DVec3::splat(0.5) - shift).length() < 1e-12);
    }
    let _ = std::fs::remove_dir_all(&d);
}

fn mesh_error(e: SceneLoadError) -> MeshLoadError {
    match e {
        SceneLoadError::Mesh { key, source, .. } => {
            assert_eq!(key, "solid[0].shape.file");
            *source
        }
        other => panic!("expected a mesh error, found {other}"),
    }
}

/// The cube with one triangle removed has a hole: refused naming the file
/// and an edge of the hole (one of the removed triangle's); with one
/// triangle flipped, refused as misoriented.
#[test]
fn an_open_or_misoriented_mesh_is_refused() {
    let d = tmp("open");
    let mut open = cube();
    let removed = open.remove(5);
    std::fs::write(d.join("open.stl"), ascii_stl(&open)).expect("write");
    let e = Scene::parse(&scene_text(3, "open.stl", [0.0; 3]), &d.join("s.toml"))
        .expect_err("open mesh");
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        msg.contains("open.stl") && msg.contains("not closed"),
        "{msg}"
    );
    match mesh_error(e) {
        MeshLoadError::OpenEdge { from, to, path, .. } => {
            assert_eq!(path, d.join("open.stl"));
            assert!(
                removed.contains(&from) && removed.contains(&to),
                "{from:?} {to:?}"
            );
        }
        other => panic!("expected an open edge, found {other}"),
    }
    let mut flipped = cube();
    flipped[7].swap(1, 2);
    write_binary_stl(&d.join("flipped.stl"), &flipped).expect("write");
    let e = Scene::parse(&scene_text(3, "flipped.stl", [0.0; 3]), &d.join("s.toml"))
        .expect_err("flipped");
    assert!(
        matches!(
            mesh_error(e),
            MeshLoadError::Misoriented { triangle: 7, .. }
        ),
        "flipped triangle 7"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// A missing file names its resolved path; a 2D scene naming a mesh is
/// refused before any file is read.
#[test]
fn a_missing_file_and_a_2d_mesh_are_refused() {
    let d = tmp("missing");
    let e = Scene::parse(&scene_text(3, "nowhere.stl", [0.0; 3]), &d.join("s.toml"))
        .expect_err("missing");
    let msg = e.to_string();
    assert!(
        msg.contains(&d.join("nowhere.stl").display().to_string()),
        "{msg}"
    );
    assert!(matches!(mesh_error(e), MeshLoadError::Read { .. }));
    let e =
        Scene::parse(&scene_text(2, "nowhere.stl", [0.0; 3]), Path::new("s.toml")).expect_err("2D");
    assert_eq!(e.key(), Some("solid[0].shape"), "{e}");
    assert!(e.to_string().contains("3D only"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// The shipped hull STL is the analytic hull's triangulation (same volume
/// to f32 round-off: 1e-6 relative).
#[test]
fn the_shipped_hull_stl_is_the_analytic_hull() {
    let p = sph_scene::shipped::dir().join("meshes/simple_hull.stl");
    let m = sph_scene::mesh::TriangleMesh::read_stl(&p).expect("shipped hull");
    let h = sph_scene::hull::Hull::SHIPPED;
    assert_eq!(m.triangle_count(), 16);
    assert!(
        (m.volume() / h.volume() - 1.0).abs() < 1e-6,
        "{}",
        m.volume()
    );
}
