//! The simplified ship hull of the paper's §V.D (Fig. 11): a box-like hull
//! with a vertical wedge bow and a sharp (right-angled) bilge, as an
//! analytic solid with exact inside tests and closest surface points, and
//! its triangulation (the shipped `scenes/meshes/simple_hull.stl` is written
//! from it, [`Hull::triangles`]).
//!
//! In its own frame the hull is the prism `P × [0, H]`: the plan `P` (x–y)
//! is the pentagon with a parallel middle body `0 ≤ x ≤ L − L_b`, `|y| ≤
//! B/2`, and a wedge bow `L − L_b ≤ x ≤ L`, `|y| ≤ (B/2)(L − x)/L_b`; x runs
//! from the transom (x = 0) to the stem (x = L), z from the keel (z = 0) to
//! the deck (z = H), y = 0 is the centre plane. The bottom and the sides
//! meet at a right angle: the sharp bilge whose vortex the paper describes.
//! Being convex and a product of a polygon and an interval, its closest
//! point is exact: outside, the closest plan point with z clamped; inside,
//! the nearest of the side planes, keel and deck.
//!
//! The paper gives no dimensions. The shipped scene uses L = 1 m, B = 0.15
//! m (L/B ≈ 6.7), draught D = 0.05 m (B/D = 3: proportions of a fast
//! displacement hull), a bow of L_b = L/4 (a half entrance angle of
//! atan(0.075/0.25) = 16.7°, a fine wedge) and a height H = 0.15 m, whose
//! freeboard H − D = 0.1 m clears the stagnation rise U²/(2g) = 0.084 m at
//! Fr = 0.41 (so the bow wave breaks along the side instead of flooding the
//! deck).

use serde::Deserialize;

/// The hull's dimensions (m), in its own frame (see the module doc).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Hull {
    /// Length L from transom to stem (m).
    pub length: f64,
    /// Beam B, the full width of the parallel body (m).
    pub beam: f64,
    /// Height H from keel to deck (m); the draught is where the scene's
    /// water stands.
    pub height: f64,
    /// Length L_b of the wedge bow (m), `0 < L_b ≤ L`.
    pub bow_length: f64,
}

impl Hull {
    /// The shipped hull (see the module doc for why these dimensions):
    /// L = 1 m, B = 0.15 m, H = 0.15 m, L_b = 0.25 m; the shipped scene
    /// floats it at a draught of 0.05 m.
    pub const SHIPPED: Hull = Hull {
        length: 1.0,
        beam: 0.15,
        height: 0.15,
        bow_length: 0.25,
    };

    /// Write the hull's surface ([`Hull::triangles`], hull frame) as a
    /// binary STL file.
    pub fn write_stl(&self, path: &std::path::Path) -> std::io::Result<()> {
        let (v, t) = self.triangles();
        crate::mesh::write_binary_stl(path, &crate::mesh::unindexed(&v, &t))
    }
}

fn closest_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let d = [b[0] - a[0], b[1] - a[1]];
    let l2 = d[0] * d[0] + d[1] * d[1];
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    [a[0] + t * d[0], a[1] + t * d[1]]
}

impl Hull {
    /// The plan's corners, counter-clockwise seen from above (+z).
    pub fn plan(&self) -> [[f64; 2]; 5] {
        let (b, xs) = (0.5 * self.beam, self.length - self.bow_length);
        [[0.0, -b], [xs, -b], [self.length, 0.0], [xs, b], [0.0, b]]
    }

    /// Half-breadth at `x` (m; 0 outside `[0, L]`).
    pub fn half_breadth(&self, x: f64) -> f64 {
        let (b, xs) = (0.5 * self.beam, self.length - self.bow_length);
        if !(0.0..=self.length).contains(&x) {
            0.0
        } else if x <= xs {
            b
        } else {
            b * (self.length - x) / self.bow_length
        }
    }

    fn plan_contains(&self, x: f64, y: f64) -> bool {
        x > 0.0 && x < self.length && y.abs() < self.half_breadth(x)
    }

    /// The closest point of the plan's boundary to `(x, y)` and its distance.
    fn plan_boundary(&self, x: f64, y: f64) -> ([f64; 2], f64) {
        let c = self.plan();
        let mut best = ([x, y], f64::INFINITY);
        for i in 0..5 {
            let q = closest_on_segment([x, y], c[i], c[(i + 1) % 5]);
            let d = (q[0] - x).hypot(q[1] - y);
            if d < best.1 {
                best = (q, d);
            }
        }
        best
    }

    /// True when `p` (hull frame) is strictly inside.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        p[2] > 0.0 && p[2] < self.height && self.plan_contains(p[0], p[1])
    }

    /// The closest surface point to `p` (hull frame).
    pub fn closest_surface_point(&self, p: [f64; 3]) -> [f64; 3] {
        let [x, y, z] = p;
        let inside_plan = self.plan_contains(x, y);
        let (q, d) = self.plan_boundary(x, y);
        if inside_plan && z > 0.0 && z < self.height {
            // Inside: the nearest of the side planes, keel and deck.
            let (dk, dd) = (z, self.height - z);
            if d <= dk && d <= dd {
                [q[0], q[1], z]
            } else if dk <= dd {
                [x, y, 0.0]
            } else {
                [x, y, self.height]
            }
        } else {
            let zc = z.clamp(0.0, self.height);
            if inside_plan {
                [x, y, zc]
            } else {
                [q[0], q[1], zc]
            }
        }
    }

    /// Volume (m³): the plan's area B (L − L_b/2) times H.
    pub fn volume(&self) -> f64 {
        self.beam * (self.length - 0.5 * self.bow_length) * self.height
    }

    /// Centroid of the volume (m, hull frame).
    pub fn centroid(&self) -> [f64; 3] {
        let (b, lb) = (self.beam, self.bow_length);
        let xs = self.length - lb;
        let (a1, a2) = (b * xs, 0.5 * b * lb);
        let x = (a1 * 0.5 * xs + a2 * (xs + lb / 3.0)) / (a1 + a2);
        [x, 0.0, 0.5 * self.height]
    }

    /// The surface as an indexed triangle mesh (10 vertices, 16 triangles,
    /// counter-clockwise seen from outside): the plan at the keel and at the
    /// deck, fanned from the transom corner, and two triangles per side.
    pub fn triangles(&self) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let c = self.plan();
        let mut v: Vec<[f64; 3]> = c.iter().map(|p| [p[0], p[1], 0.0]).collect();
        v.extend(c.iter().map(|p| [p[0], p[1], self.height]));
        let mut t = Vec::with_capacity(16);
        for i in 1..4u32 {
            t.push([0, i + 1, i]); // keel, seen from below
            t.push([5, 5 + i, 5 + i + 1]); // deck, seen from above
        }
        for i in 0..5u32 {
            let j = (i + 1) % 5;
            t.push([i, j, 5 + j]);
            t.push([i, 5 + j, 5 + i]);
        }
        (v, t)
    }

    /// Check the dimensions; the error is (key suffix, message).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (k, x) in [
            ("length", self.length),
            ("beam", self.beam),
            ("height", self.height),
            ("bow_length", self.bow_length),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err((k, format!("expected a positive length (m), found {x}")));
            }
        }
        if self.bow_length > self.length {
            return Err((
                "bow_length",
                format!(
                    "expected at most the hull's length {} m, found {} m",
                    self.length, self.bow_length
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hull() -> Hull {
        Hull::SHIPPED
    }

    /// Points on the wedge side, the bilge edge and off the stem: closest
    /// points by hand (to 1e-15, round-off of numbers of order 1).
    #[test]
    fn closest_points_by_hand() {
        let h = hull();
        // Inside near the keel: straight down.
        assert_eq!(h.closest_surface_point([0.5, 0.0, 0.01]), [0.5, 0.0, 0.0]);
        // Outside below the bilge edge (y > B/2, z < 0): the edge itself.
        assert_eq!(
            h.closest_surface_point([0.5, 0.1, -0.02]),
            [0.5, 0.075, 0.0]
        );
        // Ahead of the stem: the stem line.
        assert_eq!(h.closest_surface_point([1.2, 0.0, 0.05]), [1.0, 0.0, 0.05]);
        // Beside the wedge: its foot along the wedge's normal.
        let p = [0.9, 0.1, 0.05];
        let q = h.closest_surface_point(p);
        assert!((q[1] - h.half_breadth(q[0])).abs() < 1e-15, "{q:?}");
        let (t, n) = ([0.25, -0.075], [0.075, 0.25]); // wedge tangent, normal
        let d = [p[0] - q[0], p[1] - q[1]];
        assert!((d[0] * t[0] + d[1] * t[1]).abs() < 1e-15);
        assert!(d[0] * n[0] + d[1] * n[1] > 0.0);
        assert!(!h.contains(p) && h.contains([0.9, 0.02, 0.05]));
    }

    #[test]
    fn the_triangulation_is_a_closed_mesh_of_the_hull_volume() {
        let h = hull();
        let (v, t) = h.triangles();
        let m = crate::mesh::TriangleMesh::from_indexed(std::path::Path::new("hull"), v, t)
            .expect("closed");
        assert!((m.volume() - h.volume()).abs() < 1e-15, "{}", m.volume());
        let (c, g) = (m.centroid(), h.centroid());
        assert!((0..3).all(|k| (c[k] - g[k]).abs() < 1e-14), "{c:?} {g:?}");
    }
}
