//! The simplified hull (issue 18): its shipped STL
//! (`scene/scenes/meshes/simple_hull.stl`, read through the mesh path:
//! stl_io, the closed-mesh check, parry's pseudo-normal projection) and its
//! analytic definition give the same ghost layer.

use glam::DVec3;
use sph_solver::geometry::{ghosts, SolidGeom};
use sph_solver::Scene;

/// A 3D box of still water around the hull, whose one solid is `shape`.
/// The hull's transom/keel point sits at `ORIGIN`, off the lattice `(i +
/// ½)Δx` (Δx = 0.025) by fractions of Δx chosen so that no lattice point is
/// equidistant from two of the hull's planes: on a lattice aligned with the
/// faces, points on the bisector of the bilge edge are ties, whose mirror
/// point either face may rightly give (and f32 round-off in the STL picks).
fn scene(shape: &str) -> Scene {
    let shape = shape.replace("ORIGIN", "[0.5031, 0.0047, 0.2073]");
    let text = format!(
        r#"name = "hull-ghosts"
dim = 3
[domain]
min = [0.0, -0.25, 0.0]
max = [2.0, 0.25, 0.5]
[resolution]
dx = 0.025
h_over_dx = 1.3
[time]
end = 0.1
output_interval = 0.05
[fluid]
rho0 = 1000.0
reference_velocity = 1.0
[[fluid-block]]
min = [0.0, -0.25, 0.0]
max = [2.0, 0.25, 0.25]
[[solid]]
shape = {shape}
"#
    );
    let dir = sph_scene::shipped::dir();
    Scene::parse(&text, &dir.join("hull-ghosts.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// Same ghost count and positions (one lattice), every mirror point within
/// Δx/10 of the analytic one (the issue's tolerance; the STL's f32
/// coordinates alone move a surface point by about 1e-8 m, so any real
/// disagreement of the two queries would show far above it).
#[test]
fn the_hull_stl_and_the_analytic_hull_give_the_same_ghost_layer() {
    let analytic = scene(
        r#"{ type = "hull", length = 1.0, beam = 0.15, height = 0.15, bow_length = 0.25, origin = ORIGIN }"#,
    );
    let mesh = scene(r#"{ type = "mesh", file = "meshes/simple_hull.stl", offset = ORIGIN }"#);
    let support = sph_solver::setup::constants::<DVec3>(&analytic)
        .kernel
        .support();
    let geoms = |s: &Scene| -> Vec<SolidGeom<DVec3>> {
        s.solids
            .iter()
            .map(|x| SolidGeom::from_shape(&x.shape))
            .collect()
    };
    let a = ghosts(&analytic, &geoms(&analytic), support);
    let m = ghosts(&mesh, &geoms(&mesh), support);
    let dx = analytic.resolution.dx;
    // The hull (0.0197 m³) holds some 1,260 lattice points at this Δx,
    // most of them within the support 2.6Δx of its surface.
    assert!(a.len() > 1000, "{} ghosts", a.len());
    assert_eq!(a.len(), m.len(), "ghost counts");
    let mut worst: f64 = 0.0;
    for (g, h) in a.iter().zip(&m) {
        assert_eq!(g.pos, h.pos, "one lattice");
        let d = (g.mirror - h.mirror).length();
        worst = worst.max(d);
        assert!(
            d < 0.1 * dx,
            "ghost at {}: mirrors {} vs {}",
            g.pos,
            g.mirror,
            h.mirror
        );
    }
    eprintln!(
        "{} ghosts; largest mirror difference {worst:.2e} m",
        a.len()
    );
}

/// Towed by a ramp, the analytic hull and the mesh move as one rigid body:
/// placed by the same pose, they agree on inside tests at points around the
/// moved hull (the wall guard's query).
#[test]
fn a_moved_hull_and_its_mesh_agree() {
    let a = SolidGeom::<DVec3>::from_shape(
        &scene(r#"{ type = "hull", length = 1.0, beam = 0.15, height = 0.15, bow_length = 0.25, origin = ORIGIN }"#)
            .solids[0]
            .shape,
    );
    let m = SolidGeom::<DVec3>::from_shape(
        &scene(r#"{ type = "mesh", file = "meshes/simple_hull.stl", offset = ORIGIN }"#).solids[0]
            .shape,
    );
    let law = sph_scene::Motion::Ramp {
        velocity: vec![1.284, 0.0, 0.0],
        t_ramp: 0.5,
    };
    let k = law.at(0.8);
    let c = [1.0, 0.0, 0.25];
    let (a, m) = (a.moved(c, &k), m.moved(c, &k));
    let shift = DVec3::from_array(k.offset);
    assert!(shift.x > 0.5, "{shift}");
    let mut n_in = 0;
    for i in 0..60 {
        for j in 0..9 {
            for l in 0..10 {
                let p = DVec3::new(
                    0.4037 + 0.0191 * i as f64,
                    -0.1 + 0.0231 * j as f64,
                    0.15 + 0.0257 * l as f64,
                ) + shift;
                assert_eq!(a.contains(p), m.contains(p), "{p}");
                n_in += a.contains(p) as usize;
            }
        }
    }
    assert!(n_in > 100, "{n_in}");
}
