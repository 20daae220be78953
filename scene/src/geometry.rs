//! Solid shapes as the solver and a viewer query them: inside tests, the
//! closest surface point and the distance to a wall, in dimension-generic form
//! ([`SolidGeom`], built from a scene [`Shape`]). Ghost-particle generation
//! stays in the solver (`sph_solver::geometry`), which re-exports this type.
//!
//! Geometry is expressed in the solid's own frame so that a body can later move
//! (prescribed or free rigid motion) by transforming ghost and mirror points.

use crate::Shape;
use sph_core::Vector;

/// A solid's geometry in dimension-generic form.
#[derive(Clone, Debug)]
pub enum SolidGeom<V: Vector> {
    /// Everything outside the box `[min, max]` is solid.
    Container {
        /// Lower corner.
        min: V,
        /// Upper corner.
        max: V,
    },
    /// Half-space opposite to `normal` (unit) is solid.
    Plane {
        /// A point on the wall.
        point: V,
        /// Unit normal into the fluid.
        normal: V,
    },
    /// Ball.
    Circle {
        /// Centre.
        center: V,
        /// Radius.
        radius: f64,
    },
    /// Axis-aligned box body.
    Rectangle {
        /// Lower corner.
        min: V,
        /// Upper corner.
        max: V,
    },
    /// 2D ellipse body.
    Ellipse {
        /// Centre.
        center: V,
        /// Semi-axes.
        a: f64,
        /// Semi-axes.
        b: f64,
        /// cos and sin of the rotation angle.
        rot: (f64, f64),
    },
    /// 2D polygon body.
    Polygon {
        /// Vertices.
        vertices: Vec<(f64, f64)>,
    },
    /// A box turned in space (a 3D free body's box where it is now): the
    /// points `center + R b` with `|b_k| ≤ half_k`.
    OrientedBox {
        /// Centre (m).
        center: [f64; 3],
        /// Half-sizes along the box's own axes (m).
        half: [f64; 3],
        /// Rotation R from the scene axes to the box's.
        rotation: glam::DQuat,
    },
    /// A closed triangle mesh (3D): the points `origin + R m` with `m`
    /// inside the mesh. `None` only for a shape whose file was never read
    /// (a scene not loaded by [`crate::Scene::parse`]): it then holds no
    /// point.
    Mesh {
        /// The checked mesh.
        mesh: Option<std::sync::Arc<crate::mesh::TriangleMesh>>,
        /// Where the mesh's origin is (m).
        origin: [f64; 3],
        /// Rotation R of the mesh's axes into the scene's.
        rotation: glam::DQuat,
    },
    /// The simplified hull ([`crate::hull::Hull`], 3D): the points `origin +
    /// R h` with `h` inside the hull in its own frame.
    Hull {
        /// Dimensions.
        hull: crate::hull::Hull,
        /// Where the hull frame's origin (keel, transom, centre plane) is (m).
        origin: [f64; 3],
        /// Rotation R of the hull's axes into the scene's.
        rotation: glam::DQuat,
    },
}

/// `p` in a frame placed at `origin`, turned by `rotation`.
fn to_frame<V: Vector>(p: V, origin: [f64; 3], rotation: glam::DQuat) -> [f64; 3] {
    let d = glam::DVec3::from_array(p.to_xyz()) - glam::DVec3::from_array(origin);
    rotation.inverse().mul_vec3(d).to_array()
}

/// A point of that frame in the scene.
fn from_frame<V: Vector>(q: [f64; 3], origin: [f64; 3], rotation: glam::DQuat) -> V {
    let p = glam::DVec3::from_array(origin) + rotation.mul_vec3(glam::DVec3::from_array(q));
    V::from_xyz(p.to_array())
}

impl<V: Vector> SolidGeom<V> {
    /// `p` in an oriented box's frame (`None`: not an oriented box).
    fn box_local(&self, p: V) -> Option<glam::DVec3> {
        let SolidGeom::OrientedBox {
            center, rotation, ..
        } = self
        else {
            return None;
        };
        let d = glam::DVec3::from_array(p.to_xyz()) - glam::DVec3::from_array(*center);
        Some(rotation.inverse().mul_vec3(d))
    }
}

pub(crate) fn v<V: Vector>(c: &[f64]) -> V {
    let mut a = [0.0; 3];
    for (k, x) in c.iter().take(3).enumerate() {
        a[k] = *x;
    }
    V::from_xyz(a)
}

impl<V: Vector> SolidGeom<V> {
    /// Build from a (validated) scene shape.
    pub fn from_shape(s: &Shape) -> Self {
        match s {
            Shape::Container { min, max } => SolidGeom::Container {
                min: v(min),
                max: v(max),
            },
            Shape::Plane { point, normal } => {
                let n: V = v(normal);
                SolidGeom::Plane {
                    point: v(point),
                    normal: n * (1.0 / n.length()),
                }
            }
            Shape::Circle { center, radius } => SolidGeom::Circle {
                center: v(center),
                radius: *radius,
            },
            Shape::Rectangle { min, max } => SolidGeom::Rectangle {
                min: v(min),
                max: v(max),
            },
            Shape::Ellipse {
                center,
                semi_axes,
                angle_deg,
            } => {
                let t = angle_deg.to_radians();
                SolidGeom::Ellipse {
                    center: v(center),
                    a: semi_axes[0],
                    b: semi_axes[1],
                    rot: (t.cos(), t.sin()),
                }
            }
            Shape::Polygon { vertices } => SolidGeom::Polygon {
                vertices: vertices.iter().map(|p| (p[0], p[1])).collect(),
            },
            Shape::Mesh { offset, mesh, .. } => SolidGeom::Mesh {
                mesh: mesh.clone(),
                origin: *offset,
                rotation: glam::DQuat::IDENTITY,
            },
            Shape::Hull { .. } => match s.hull() {
                Some((hull, origin)) => SolidGeom::Hull {
                    hull,
                    origin,
                    rotation: glam::DQuat::IDENTITY,
                },
                None => unreachable!("Shape::hull is Some for a Shape::Hull"),
            },
        }
    }

    /// True when `p` lies inside the solid.
    pub fn contains(&self, p: V) -> bool {
        match self {
            SolidGeom::Container { min, max } => {
                (0..V::DIM).any(|k| p.get(k) < min.get(k) || p.get(k) > max.get(k))
            }
            SolidGeom::Plane { point, normal } => (p - *point).dot(*normal) < 0.0,
            SolidGeom::Circle { center, radius } => {
                (p - *center).length_squared() < radius * radius
            }
            SolidGeom::Rectangle { min, max } => {
                (0..V::DIM).all(|k| p.get(k) > min.get(k) && p.get(k) < max.get(k))
            }
            SolidGeom::Ellipse { center, a, b, rot } => {
                let (x, y) = ellipse_local(p - *center, *rot);
                (x / a).powi(2) + (y / b).powi(2) < 1.0
            }
            SolidGeom::Polygon { vertices } => point_in_polygon((p.get(0), p.get(1)), vertices),
            SolidGeom::OrientedBox { half, .. } => {
                let b = self.box_local(p).unwrap_or_default().to_array();
                (0..3).all(|k| b[k].abs() < half[k])
            }
            SolidGeom::Mesh {
                mesh,
                origin,
                rotation,
            } => mesh
                .as_ref()
                .is_some_and(|m| m.contains(to_frame(p, *origin, *rotation))),
            SolidGeom::Hull {
                hull,
                origin,
                rotation,
            } => hull.contains(to_frame(p, *origin, *rotation)),
        }
    }

    /// The closest point of the solid's surface to `p`.
    pub fn closest_surface_point(&self, p: V) -> V {
        match self {
            SolidGeom::Container { min, max } => {
                // For points outside the box, the clamp is the closest box point.
                let mut c = p;
                for k in 0..V::DIM {
                    c.set(k, p.get(k).clamp(min.get(k), max.get(k)));
                }
                c
            }
            SolidGeom::Plane { point, normal } => p - *normal * (p - *point).dot(*normal),
            SolidGeom::Circle { center, radius } => {
                let d = p - *center;
                let l = d.length();
                if l == 0.0 {
                    let mut e = V::ZERO;
                    e.set(0, *radius);
                    *center + e
                } else {
                    *center + d * (radius / l)
                }
            }
            SolidGeom::Rectangle { min, max } => {
                // Move to the nearest face along one axis.
                let mut best = (f64::INFINITY, 0usize, 0.0);
                for k in 0..V::DIM {
                    let dl = p.get(k) - min.get(k);
                    let du = max.get(k) - p.get(k);
                    if dl.abs() < best.0 {
                        best = (dl.abs(), k, min.get(k));
                    }
                    if du.abs() < best.0 {
                        best = (du.abs(), k, max.get(k));
                    }
                }
                let mut c = p;
                c.set(best.1, best.2);
                c
            }
            SolidGeom::Ellipse { center, a, b, rot } => {
                let (x, y) = ellipse_local(p - *center, *rot);
                let (cx, cy) = ellipse_closest(x, y, *a, *b);
                let (c, s) = *rot;
                let mut out = *center;
                out.set(0, out.get(0) + c * cx - s * cy);
                out.set(1, out.get(1) + s * cx + c * cy);
                out
            }
            SolidGeom::Polygon { vertices } => {
                let q = (p.get(0), p.get(1));
                let mut best = (f64::INFINITY, q);
                for i in 0..vertices.len() {
                    let a = vertices[i];
                    let b = vertices[(i + 1) % vertices.len()];
                    let c = closest_on_segment(q, a, b);
                    let d2 = (c.0 - q.0).powi(2) + (c.1 - q.1).powi(2);
                    if d2 < best.0 {
                        best = (d2, c);
                    }
                }
                let mut out = p;
                out.set(0, best.1 .0);
                out.set(1, best.1 .1);
                out
            }
            SolidGeom::OrientedBox {
                center,
                half,
                rotation,
            } => {
                // The Rectangle rule in the box's frame: inside, the nearest
                // face; outside, the clamp.
                let mut b = self.box_local(p).unwrap_or_default().to_array();
                if (0..3).all(|k| b[k].abs() < half[k]) {
                    let k = (0..3)
                        .min_by(|&i, &j| (half[i] - b[i].abs()).total_cmp(&(half[j] - b[j].abs())))
                        .unwrap_or(0);
                    b[k] = half[k].copysign(b[k]);
                } else {
                    for k in 0..3 {
                        b[k] = b[k].clamp(-half[k], half[k]);
                    }
                }
                let q = glam::DVec3::from_array(*center)
                    + rotation.mul_vec3(glam::DVec3::from_array(b));
                V::from_xyz(q.to_array())
            }
            SolidGeom::Mesh {
                mesh,
                origin,
                rotation,
            } => match mesh {
                Some(m) => from_frame(
                    m.closest_surface_point(to_frame(p, *origin, *rotation)),
                    *origin,
                    *rotation,
                ),
                None => p,
            },
            SolidGeom::Hull {
                hull,
                origin,
                rotation,
            } => from_frame(
                hull.closest_surface_point(to_frame(p, *origin, *rotation)),
                *origin,
                *rotation,
            ),
        }
    }
}

impl<V: Vector> SolidGeom<V> {
    /// The solid placed by the pose `k` about pivot `c` (see
    /// [`crate::motion`]): a rotated rectangle becomes a polygon (2D only; the
    /// scene validation refuses rotation in 3D). Containers and planes do not
    /// move (validation refuses motion on them) and are returned unchanged.
    pub fn moved(&self, c: [f64; 3], k: &crate::Kinematics) -> SolidGeom<V> {
        if let Some(sp) = &k.spin {
            return self.turned(c, k, sp.rotation);
        }
        let place = |p: V| -> V {
            let q = k.place(
                c,
                [p.get(0), p.get(1), if V::DIM > 2 { p.get(2) } else { 0.0 }],
            );
            v(&q[..V::DIM])
        };
        let place2 = |p: (f64, f64)| -> (f64, f64) {
            let q = k.place(c, [p.0, p.1, 0.0]);
            (q[0], q[1])
        };
        match self {
            SolidGeom::Container { .. } | SolidGeom::Plane { .. } => self.clone(),
            SolidGeom::Circle { center, radius } => SolidGeom::Circle {
                center: place(*center),
                radius: *radius,
            },
            SolidGeom::Rectangle { min, max } if k.angle == 0.0 || V::DIM != 2 => {
                SolidGeom::Rectangle {
                    min: place(*min),
                    max: place(*max),
                }
            }
            SolidGeom::Rectangle { min, max } => {
                let (x0, y0, x1, y1) = (min.get(0), min.get(1), max.get(0), max.get(1));
                SolidGeom::Polygon {
                    vertices: [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
                        .into_iter()
                        .map(place2)
                        .collect(),
                }
            }
            SolidGeom::Ellipse { center, a, b, rot } => {
                let (s, cs) = k.angle.sin_cos();
                SolidGeom::Ellipse {
                    center: place(*center),
                    a: *a,
                    b: *b,
                    rot: (rot.0 * cs - rot.1 * s, rot.1 * cs + rot.0 * s),
                }
            }
            SolidGeom::Polygon { vertices } => SolidGeom::Polygon {
                vertices: vertices.iter().map(|p| place2(*p)).collect(),
            },
            SolidGeom::OrientedBox { .. } => self.turned(c, k, glam::DQuat::IDENTITY),
            SolidGeom::Mesh { .. } | SolidGeom::Hull { .. } => {
                self.turned(c, k, glam::DQuat::from_rotation_z(k.angle))
            }
        }
    }
}

impl<V: Vector> SolidGeom<V> {
    /// [`SolidGeom::moved`] for a pose with a 3D rotation `rot`: a sphere
    /// moves its centre, a box becomes an [`SolidGeom::OrientedBox`], a mesh
    /// or a hull moves and turns its frame; 2D
    /// shapes (never given a 3D rotation) and walls are returned unchanged.
    fn turned(&self, c: [f64; 3], k: &crate::Kinematics, rot: glam::DQuat) -> SolidGeom<V> {
        match self {
            SolidGeom::Circle { center, radius } => SolidGeom::Circle {
                center: V::from_xyz(k.place(c, center.to_xyz())),
                radius: *radius,
            },
            SolidGeom::Rectangle { min, max } => {
                let (lo, hi) = (min.to_xyz(), max.to_xyz());
                let mid = [0, 1, 2].map(|i| 0.5 * (lo[i] + hi[i]));
                SolidGeom::OrientedBox {
                    center: k.place(c, mid),
                    half: [0, 1, 2].map(|i| 0.5 * (hi[i] - lo[i])),
                    rotation: rot,
                }
            }
            SolidGeom::OrientedBox {
                center,
                half,
                rotation,
            } => SolidGeom::OrientedBox {
                center: k.place(c, *center),
                half: *half,
                rotation: rot * *rotation,
            },
            SolidGeom::Mesh {
                mesh,
                origin,
                rotation,
            } => SolidGeom::Mesh {
                mesh: mesh.clone(),
                origin: k.place(c, *origin),
                rotation: rot * *rotation,
            },
            SolidGeom::Hull {
                hull,
                origin,
                rotation,
            } => SolidGeom::Hull {
                hull: *hull,
                origin: k.place(c, *origin),
                rotation: rot * *rotation,
            },
            _ => self.clone(),
        }
    }

    /// Distance from a point `p` on the fluid side to the solid's surface and
    /// the unit normal pointing from the surface into the fluid; `None` when
    /// `p` is inside the solid or exactly on its surface.
    pub fn wall_distance(&self, p: V) -> Option<(f64, V)> {
        if self.contains(p) {
            return None;
        }
        if let SolidGeom::Container { min, max } = self {
            // Inside the box: the nearest of its 2·D faces.
            let mut best = (f64::INFINITY, V::ZERO);
            for k in 0..V::DIM {
                let mut e = V::ZERO;
                e.set(k, 1.0);
                let lo = p.get(k) - min.get(k);
                let hi = max.get(k) - p.get(k);
                if lo < best.0 {
                    best = (lo, e);
                }
                if hi < best.0 {
                    best = (hi, e * -1.0);
                }
            }
            return (best.0 > 0.0).then_some(best);
        }
        let d = p - self.closest_surface_point(p);
        let l = d.length();
        (l > 0.0).then(|| (l, d * (1.0 / l)))
    }
}

fn ellipse_local<V: Vector>(d: V, rot: (f64, f64)) -> (f64, f64) {
    let (c, s) = rot;
    (c * d.get(0) + s * d.get(1), -s * d.get(0) + c * d.get(1))
}

/// Closest point on the ellipse (x/a)² + (y/b)² = 1 to (x, y): Newton on the
/// angle parameter, started from the radial projection.
fn ellipse_closest(x: f64, y: f64, a: f64, b: f64) -> (f64, f64) {
    let mut t = (y / b).atan2(x / a);
    for _ in 0..30 {
        let (s, c) = t.sin_cos();
        // f(t) = d/dt ½|P − E(t)|² = (a² − b²) s c − x a s + y b c
        let f = (a * a - b * b) * s * c - x * a * s + y * b * c;
        let df = (a * a - b * b) * (c * c - s * s) - x * a * c - y * b * s;
        if df.abs() < 1e-300 {
            break;
        }
        let step = f / df;
        t -= step.clamp(-0.5, 0.5);
        if step.abs() < 1e-14 {
            break;
        }
    }
    (a * t.cos(), b * t.sin())
}

fn closest_on_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a.0 + t * dx, a.1 + t * dy)
}

fn point_in_polygon(p: (f64, f64), vs: &[(f64, f64)]) -> bool {
    let mut inside = false;
    let n = vs.len();
    let mut j = n - 1;
    for i in 0..n {
        let (xi, yi) = vs[i];
        let (xj, yj) = vs[j];
        if (yi > p.1) != (yj > p.1) && p.0 < (xj - xi) * (p.1 - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Points per axis of the lattice `lo + (i + ½)Δx` inside `[lo, hi]` (the
/// solver's `sph_solver::geometry::lattice`, counted without building it);
/// axes past `lo.len()` count 1. As `f64` so that a huge count cannot
/// overflow; NaN lengths count 0.
pub fn lattice_counts(lo: &[f64], hi: &[f64], dx: f64) -> [f64; 3] {
    let mut n = [1.0; 3];
    for (k, nk) in n.iter_mut().enumerate().take(lo.len().min(hi.len())) {
        *nk = (((hi[k] - lo[k]) / dx) + 1e-9).floor().max(0.0);
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    #[test]
    fn ellipse_closest_point_is_on_the_ellipse_and_normal() {
        let (a, b) = (2.0, 0.5);
        for &(x, y) in &[(3.0, 0.7), (0.1, 0.2), (-1.0, -1.5), (0.0, 0.3)] {
            let (cx, cy) = ellipse_closest(x, y, a, b);
            assert!(((cx / a).powi(2) + (cy / b).powi(2) - 1.0).abs() < 1e-12);
            // P − C is parallel to the ellipse normal (cx/a², cy/b²).
            let (nx, ny) = (cx / (a * a), cy / (b * b));
            let cross = (x - cx) * ny - (y - cy) * nx;
            assert!(cross.abs() < 1e-9, "({x},{y}) cross {cross}");
        }
    }

    #[test]
    fn polygon_contains_and_projects() {
        let g = SolidGeom::<DVec2>::Polygon {
            vertices: vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)],
        };
        assert!(g.contains(DVec2::new(0.5, 0.5)));
        assert!(!g.contains(DVec2::new(1.5, 0.5)));
        assert_eq!(
            g.closest_surface_point(DVec2::new(0.9, 0.5)),
            DVec2::new(1.0, 0.5)
        );
    }

    #[test]
    fn container_corner_ghost_is_point_mirrored() {
        let g = SolidGeom::<DVec2>::Container {
            min: DVec2::ZERO,
            max: DVec2::ONE,
        };
        let p = DVec2::new(-0.05, -0.15);
        assert!(g.contains(p));
        assert_eq!(g.closest_surface_point(p), DVec2::ZERO);
    }
}
