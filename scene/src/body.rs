//! The scene's solids as a viewer draws them: 2D (x–y) shapes with
//! inside and bounding-box queries, 3D boxes and spheres turned by a
//! quaternion (drawn by their section or projection on the x–y plane,
//! [`Body::on_plane`]), read from scene text by the typed
//! [`Shape`](crate::Shape), and the periodic axes of a scene's domain.

use crate::{Domain, Shape, Solid};
use glam::{DQuat, DVec3};
use serde::Deserialize;
use sph_core::Periodicity;

/// A solid of the scene (`[[solid]] shape`), as drawn in pictures.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Body {
    /// Box container (walls outside `[min, max]`), x–y of its corners.
    Container {
        /// Lower corner.
        min: [f64; 2],
        /// Upper corner.
        max: [f64; 2],
    },
    /// Half-space wall through `point` with `normal` into the fluid.
    Plane {
        /// A point of the wall.
        point: [f64; 2],
        /// Normal into the fluid.
        normal: [f64; 2],
    },
    /// Circle / sphere body.
    Circle {
        /// Centre.
        center: [f64; 2],
        /// Radius.
        radius: f64,
    },
    /// Axis-aligned rectangle / box body.
    Rectangle {
        /// Lower corner.
        min: [f64; 2],
        /// Upper corner.
        max: [f64; 2],
    },
    /// Ellipse body.
    Ellipse {
        /// Centre.
        center: [f64; 2],
        /// Semi-axes.
        semi_axes: [f64; 2],
        /// Rotation of the a-axis (degrees, counter-clockwise).
        angle_deg: f64,
    },
    /// Polygon body.
    Polygon {
        /// Vertices.
        vertices: Vec<[f64; 2]>,
    },
    /// 3D box body: the box `center ± half` of its own axes, turned by
    /// `rotation` (unit quaternion `[x, y, z, w]`) about its centre.
    Cuboid {
        /// Centre (m).
        center: [f64; 3],
        /// Half extents along the box's own axes (m).
        half: [f64; 3],
        /// Rotation of the box axes into the scene frame, `[x, y, z, w]`.
        rotation: [f64; 4],
    },
    /// 3D sphere body.
    Sphere {
        /// Centre (m).
        center: [f64; 3],
        /// Radius (m).
        radius: f64,
    },
}

/// How a 3D body meets the picture's x–y plane, as the particles do there
/// (`sph-render`: a slice `|z − z0| < Δx`, or every particle projected
/// along z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cut {
    /// The section by the plane z = z0.
    Section(f64),
    /// The orthographic projection along z (the body's shadow on x–y).
    Projection,
}

/// Where a body is drawn: its reference point, its angle about z (2D
/// bodies) and its orientation quaternion `[x, y, z, w]` (3D bodies), as a
/// recorded body state gives them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawnPose {
    /// Reference point (m).
    pub position: [f64; 3],
    /// Rotation about z (rad, counter-clockwise; 2D bodies).
    pub angle: f64,
    /// Rotation from the scene's orientation, `[x, y, z, w]` (3D bodies).
    pub orientation: [f64; 4],
}

/// The convex hull of `pts` (counter-clockwise, Andrew's monotone chain);
/// duplicate and collinear points are dropped.
fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let it: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in it {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop(); // the last point starts the other chain
    }
    hull
}

fn quat(q: [f64; 4]) -> DQuat {
    DQuat::from_xyzw(q[0], q[1], q[2], q[3])
}

impl Body {
    /// The eight corners of a [`Body::Cuboid`] in the scene frame.
    fn corners(center: [f64; 3], half: [f64; 3], rotation: [f64; 4]) -> [DVec3; 8] {
        let (c, r) = (DVec3::from_array(center), quat(rotation));
        std::array::from_fn(|k| {
            let s = |bit: usize| if k >> bit & 1 == 1 { 1.0 } else { -1.0 };
            c + r * DVec3::new(s(0) * half[0], s(1) * half[1], s(2) * half[2])
        })
    }

    /// The 2D body drawn for this one on the picture's plane: a 2D body is
    /// itself; a [`Body::Cuboid`] becomes the polygon of its section by
    /// z = z0 or of its projection along z (the convex hull of its corners),
    /// a [`Body::Sphere`] the circle of its section or its outline. `None`
    /// when the section misses the body.
    pub fn on_plane(&self, cut: Cut) -> Option<Body> {
        match (self, cut) {
            (
                Body::Cuboid {
                    center,
                    half,
                    rotation,
                },
                _,
            ) => {
                let c = Self::corners(*center, *half, *rotation);
                let pts: Vec<[f64; 2]> = match cut {
                    Cut::Projection => c.iter().map(|p| [p.x, p.y]).collect(),
                    Cut::Section(z) => {
                        // Each of the 12 edges (corners one bit apart) that
                        // the plane meets gives a point of the section.
                        let mut pts = Vec::new();
                        for a in 0..8 {
                            for bit in 0..3 {
                                let b = a | 1 << bit;
                                if b == a {
                                    continue;
                                }
                                let (p, q) = (c[a], c[b]);
                                let (da, db) = (p.z - z, q.z - z);
                                if da == 0.0 && db == 0.0 {
                                    pts.extend([[p.x, p.y], [q.x, q.y]]);
                                } else if da * db <= 0.0 {
                                    let t = da / (da - db);
                                    let m = p + (q - p) * t;
                                    pts.push([m.x, m.y]);
                                }
                            }
                        }
                        pts
                    }
                };
                let hull = convex_hull(pts);
                (hull.len() >= 3).then_some(Body::Polygon { vertices: hull })
            }
            (Body::Sphere { center, radius }, Cut::Projection) => Some(Body::Circle {
                center: [center[0], center[1]],
                radius: *radius,
            }),
            (Body::Sphere { center, radius }, Cut::Section(z)) => {
                let r2 = radius * radius - (z - center[2]).powi(2);
                (r2 > 0.0).then(|| Body::Circle {
                    center: [center[0], center[1]],
                    radius: r2.sqrt(),
                })
            }
            _ => Some(self.clone()),
        }
    }

    /// The closed outline of a 2D body (x–y, counter-clockwise for the
    /// round ones; a polygon's vertices as given), circles and ellipses by
    /// `n` points; `None` for containers, planes and 3D bodies.
    pub fn outline(&self, n: usize) -> Option<Vec<[f64; 2]>> {
        let round = |c: [f64; 2], a: f64, b: f64, angle: f64| {
            let (s, cs) = angle.sin_cos();
            (0..n.max(3))
                .map(|k| {
                    let t = std::f64::consts::TAU * k as f64 / n.max(3) as f64;
                    let (u, v) = (a * t.cos(), b * t.sin());
                    [c[0] + cs * u - s * v, c[1] + s * u + cs * v]
                })
                .collect()
        };
        match self {
            Body::Circle { center, radius } => Some(round(*center, *radius, *radius, 0.0)),
            Body::Ellipse {
                center,
                semi_axes,
                angle_deg,
            } => Some(round(
                *center,
                semi_axes[0],
                semi_axes[1],
                angle_deg.to_radians(),
            )),
            Body::Rectangle { min, max } => {
                Some(vec![*min, [max[0], min[1]], *max, [min[0], max[1]]])
            }
            Body::Polygon { vertices } => Some(vertices.clone()),
            _ => None,
        }
    }

    /// The body carried rigidly from its scene pose to `pose`: a 2D body by
    /// [`Body::moved`] with the pose's angle about z; a 3D body's every
    /// point x to `position + R(q) (x − reference)`, q the pose's
    /// orientation (so a box's rotation becomes q times its own).
    pub fn posed(&self, reference: [f64; 3], pose: &DrawnPose) -> Body {
        let (q, p, r) = (
            quat(pose.orientation),
            DVec3::from_array(pose.position),
            DVec3::from_array(reference),
        );
        let map = |c: [f64; 3]| (p + q * (DVec3::from_array(c) - r)).to_array();
        match self {
            Body::Cuboid {
                center,
                half,
                rotation,
            } => Body::Cuboid {
                center: map(*center),
                half: *half,
                rotation: (q * quat(*rotation)).to_array(),
            },
            Body::Sphere { center, radius } => Body::Sphere {
                center: map(*center),
                radius: *radius,
            },
            _ => self.moved(
                [reference[0], reference[1]],
                [pose.position[0], pose.position[1]],
                pose.angle,
            ),
        }
    }
}

impl Body {
    /// True when `(x, y)` is inside the solid of a closed body (not
    /// containers or planes; a 3D body: inside its projection along z).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        match self {
            Body::Circle { center, radius } => {
                (x - center[0]).powi(2) + (y - center[1]).powi(2) <= radius * radius
            }
            Body::Rectangle { min, max } => {
                x >= min[0] && x <= max[0] && y >= min[1] && y <= max[1]
            }
            Body::Ellipse {
                center,
                semi_axes,
                angle_deg,
            } => {
                let (s, c) = angle_deg.to_radians().sin_cos();
                let (dx, dy) = (x - center[0], y - center[1]);
                let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                (u / semi_axes[0]).powi(2) + (v / semi_axes[1]).powi(2) <= 1.0
            }
            Body::Polygon { vertices } => {
                let mut inside = false;
                let n = vertices.len();
                for i in 0..n {
                    let (a, b) = (vertices[i], vertices[(i + n - 1) % n]);
                    if (a[1] > y) != (b[1] > y)
                        && x < (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]) + a[0]
                    {
                        inside = !inside;
                    }
                }
                inside
            }
            Body::Container { .. } | Body::Plane { .. } => false,
            Body::Cuboid { .. } | Body::Sphere { .. } => self
                .on_plane(Cut::Projection)
                .is_some_and(|b| b.contains(x, y)),
        }
    }

    /// x–y bounding box of a closed body (a 3D body: of its projection).
    pub fn bbox(&self) -> Option<([f64; 2], [f64; 2])> {
        match self {
            Body::Circle { center, radius } => Some((
                [center[0] - radius, center[1] - radius],
                [center[0] + radius, center[1] + radius],
            )),
            Body::Rectangle { min, max } => Some((*min, *max)),
            Body::Ellipse {
                center, semi_axes, ..
            } => {
                let r = semi_axes[0].max(semi_axes[1]);
                Some((
                    [center[0] - r, center[1] - r],
                    [center[0] + r, center[1] + r],
                ))
            }
            Body::Polygon { vertices } => vertices.iter().fold(None, |acc, v| {
                let (lo, hi) = acc.unwrap_or((*v, *v));
                Some((
                    [lo[0].min(v[0]), lo[1].min(v[1])],
                    [hi[0].max(v[0]), hi[1].max(v[1])],
                ))
            }),
            Body::Container { .. } | Body::Plane { .. } => None,
            Body::Cuboid { .. } | Body::Sphere { .. } => {
                self.on_plane(Cut::Projection).and_then(|b| b.bbox())
            }
        }
    }
}

impl Body {
    /// The drawn form of a scene shape: x–y of its points, except a 3D box
    /// (`rectangle` with three coordinates) and a sphere (`circle` with a
    /// 3D centre), which stay 3D ([`Body::Cuboid`], [`Body::Sphere`]).
    /// `None` for a shape with fewer than two coordinates, a polygon with
    /// fewer than three vertices, a mesh or a hull.
    pub fn from_shape(s: &Shape) -> Option<Body> {
        let xy = |a: &[f64]| -> Option<[f64; 2]> { Some([*a.first()?, *a.get(1)?]) };
        match s {
            Shape::Container { min, max } => Some(Body::Container {
                min: xy(min)?,
                max: xy(max)?,
            }),
            Shape::Plane { point, normal } => Some(Body::Plane {
                point: xy(point)?,
                normal: xy(normal)?,
            }),
            Shape::Circle { center, radius } if center.len() == 3 => Some(Body::Sphere {
                center: [center[0], center[1], center[2]],
                radius: *radius,
            }),
            Shape::Rectangle { min, max } if min.len() == 3 && max.len() == 3 => {
                Some(Body::Cuboid {
                    center: std::array::from_fn(|k| 0.5 * (min[k] + max[k])),
                    half: std::array::from_fn(|k| 0.5 * (max[k] - min[k])),
                    rotation: [0.0, 0.0, 0.0, 1.0],
                })
            }
            Shape::Circle { center, radius } => Some(Body::Circle {
                center: xy(center)?,
                radius: *radius,
            }),
            Shape::Rectangle { min, max } => Some(Body::Rectangle {
                min: xy(min)?,
                max: xy(max)?,
            }),
            Shape::Ellipse {
                center,
                semi_axes,
                angle_deg,
            } => Some(Body::Ellipse {
                center: *center,
                semi_axes: *semi_axes,
                angle_deg: *angle_deg,
            }),
            Shape::Polygon { vertices } => (vertices.len() >= 3).then(|| Body::Polygon {
                vertices: vertices.clone(),
            }),
            // Not drawn yet: a picture shows their ghost particles.
            Shape::Mesh { .. } | Shape::Hull { .. } => None,
        }
    }
}

impl Body {
    /// The body carried rigidly from its scene pose to a recorded one: every
    /// point x goes to `position + R(angle) (x − reference)`, with
    /// `reference` the solid's reference point at t = 0
    /// ([`Solid::reference_point`]) and `angle` counter-clockwise about z.
    /// A rotated rectangle becomes the polygon of its corners; containers
    /// and planes do not move; a 3D body turns about the z axis through
    /// `reference` (z = 0; see [`Body::posed`] for a 3D pose).
    pub fn moved(&self, reference: [f64; 2], position: [f64; 2], angle: f64) -> Body {
        let (sn, cs) = angle.sin_cos();
        let map = |x: [f64; 2]| {
            let (dx, dy) = (x[0] - reference[0], x[1] - reference[1]);
            [
                position[0] + cs * dx - sn * dy,
                position[1] + sn * dx + cs * dy,
            ]
        };
        match self {
            Body::Container { .. } | Body::Plane { .. } => self.clone(),
            Body::Cuboid { .. } | Body::Sphere { .. } => {
                let (s, c) = (0.5 * angle).sin_cos();
                self.posed(
                    [reference[0], reference[1], 0.0],
                    &DrawnPose {
                        position: [position[0], position[1], 0.0],
                        angle,
                        orientation: [0.0, 0.0, s, c],
                    },
                )
            }
            Body::Circle { center, radius } => Body::Circle {
                center: map(*center),
                radius: *radius,
            },
            Body::Rectangle { min, max } if angle == 0.0 => Body::Rectangle {
                min: map(*min),
                max: map(*max),
            },
            Body::Rectangle { min, max } => Body::Polygon {
                vertices: vec![
                    map(*min),
                    map([max[0], min[1]]),
                    map(*max),
                    map([min[0], max[1]]),
                ],
            },
            Body::Ellipse {
                center,
                semi_axes,
                angle_deg,
            } => Body::Ellipse {
                center: map(*center),
                semi_axes: *semi_axes,
                angle_deg: angle_deg + angle.to_degrees(),
            },
            Body::Polygon { vertices } => Body::Polygon {
                vertices: vertices.iter().map(|v| map(*v)).collect(),
            },
        }
    }
}

/// The solids of a scene text drawn where they are: solid `k` (its index in
/// the `[[solid]]` list) carried to `pose(k)` when that is `Some` (see
/// [`Body::posed`]: 2D bodies by the angle, 3D bodies by the quaternion),
/// else at its scene pose. Solids that do not read are left out, as in
/// [`bodies_of_scene`].
pub fn bodies_of_scene_at(text: &str, pose: impl Fn(usize) -> Option<DrawnPose>) -> Vec<Body> {
    body_shapes_of_scene(text)
        .into_iter()
        .enumerate()
        .filter_map(|(k, s)| {
            let (b, r) = s?;
            Some(match pose(k) {
                Some(p) => b.posed(r, &p),
                None => b,
            })
        })
        .collect()
}

/// Every `[[solid]]` entry of a scene text as drawn at t = 0 with its
/// reference point ([`Solid::reference_point`], the point a recorded pose
/// places), `None` where one does not read or has no drawn form.
pub fn body_shapes_of_scene(text: &str) -> Vec<Option<(Body, [f64; 3])>> {
    solids_of_scene(text)
        .into_iter()
        .map(|s| {
            let s = s?;
            Some((Body::from_shape(&s.shape)?, s.reference_point()))
        })
        .collect()
}

/// Every `[[solid]]` entry of a scene text, `None` where one does not read.
fn solids_of_scene(text: &str) -> Vec<Option<Solid>> {
    #[derive(Deserialize)]
    struct Solids {
        #[serde(default)]
        solid: Vec<toml::Value>,
    }
    let Ok(s) = toml::from_str::<Solids>(text) else {
        return Vec::new();
    };
    s.solid
        .into_iter()
        .map(|v| Solid::deserialize(v).ok())
        .collect()
}

/// The solids of a scene text (`[[solid]] shape = { type = … }`), read with
/// the typed [`Solid`]; a solid that does not read (or the whole text, when it
/// is not TOML) is left out: a picture is a picture, the solver validates.
/// The rest of the scene is not looked at, so a recording's attached scene
/// from an older version still draws its bodies.
pub fn bodies_of_scene(text: &str) -> Vec<Body> {
    #[derive(Deserialize)]
    struct Solids {
        #[serde(default)]
        solid: Vec<toml::Value>,
    }
    let Ok(s) = toml::from_str::<Solids>(text) else {
        return Vec::new();
    };
    s.solid
        .into_iter()
        .filter_map(|v| Solid::deserialize(v).ok())
        .filter_map(|s| Body::from_shape(&s.shape))
        .collect()
}

/// Periodic axes of a scene text (`[domain] min, max, periodic`), read with
/// the typed [`Domain`]; none when the table is absent or does not read.
pub fn periodicity_of_scene(text: &str) -> Periodicity {
    #[derive(Deserialize)]
    struct DomainOnly {
        domain: Domain,
    }
    match toml::from_str::<DomainOnly>(text) {
        Ok(d) => d.domain.periodicity(),
        Err(_) => Periodicity::NONE,
    }
}

impl Domain {
    /// The periodic axes as `(min, max)` per axis (the first three axes).
    pub fn periodicity(&self) -> Periodicity {
        let mut p = Periodicity::NONE;
        for (k, &flag) in self.periodic.iter().enumerate().take(3) {
            if let (true, Some(&lo), Some(&hi)) = (flag, self.min.get(k), self.max.get(k)) {
                p.axes[k] = Some((lo, hi));
            }
        }
        p
    }
}

impl Domain {
    /// `AXIS=LO:HI` for each periodic axis (`x=0:1`), as `launch` passes
    /// them to the FTLE daemon's `--periodic`.
    pub fn periodic_axis_specs(&self) -> Vec<String> {
        let p = self.periodicity();
        p.axes
            .iter()
            .zip(["x", "y", "z"])
            .filter_map(|(a, name)| a.map(|(lo, hi)| format!("{name}={lo}:{hi}")))
            .collect()
    }
}

impl crate::Scene {
    /// The scene's name with every character but ASCII letters, digits, `-`
    /// and `_` replaced by `_` (for output file names).
    pub fn file_stem(&self) -> String {
        self.name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_solids_and_periodic_axes_are_read() {
        let t = r#"
[domain]
min = [0.0, 0.0]
max = [1, 2.0]
periodic = [true, false]
[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [4.0, 3.0] }
[[solid]]
shape = { type = "circle", center = [1.0, 1.0], radius = 0.5 }
[[solid]]
shape = { type = "no-such-shape" }
"#;
        let b = bodies_of_scene(t);
        assert_eq!(b.len(), 2);
        assert!(b[1].contains(1.2, 1.2) && !b[1].contains(1.6, 1.0));
        let p = periodicity_of_scene(t);
        assert_eq!(p.axes[0], Some((0.0, 1.0)));
        assert_eq!(p.axes[1], None);
        let d: DomainOnlyForTest = toml::from_str(t).expect("domain");
        assert_eq!(d.domain.periodic_axis_specs(), vec!["x=0:1".to_string()]);
    }

    #[derive(Deserialize)]
    struct DomainOnlyForTest {
        domain: Domain,
    }

    #[test]
    fn bodies_are_drawn_at_their_recorded_pose() {
        let t = r#"
[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [4.0, 3.0] }
[[solid]]
shape = { type = "rectangle", min = [1.0, 1.0], max = [2.0, 1.5] }
"#;
        let at_rest = bodies_of_scene_at(t, |_| None);
        assert_eq!(at_rest, bodies_of_scene(t));
        // Quarter turn about the centre (1.5, 1.25), then moved by (1, 0).
        let b = bodies_of_scene_at(t, |k| {
            (k == 1).then_some(DrawnPose {
                position: [2.5, 1.25, 0.0],
                angle: std::f64::consts::FRAC_PI_2,
                orientation: [0.0; 4], // not used by a 2D body
            })
        });
        assert_eq!(b[0], at_rest[0], "the container does not move");
        assert!(b[1].contains(2.5, 1.7) && !b[1].contains(3.1, 1.25));
        assert!(!at_rest[1].contains(2.5, 1.7));
        let (lo, hi) = b[1].bbox().expect("closed");
        for (got, want) in lo.iter().chain(&hi).zip([2.25, 0.75, 2.75, 1.75]) {
            assert!((got - want).abs() < 1e-15, "{lo:?} {hi:?}");
        }
    }

    /// A 3D box 2 × 1 × 0.4 (centre (1, 0.5, 0.2)) moved to (5, 5, 5) and
    /// turned a quarter turn about x: its x–y projection is 2 × 0.4 (the
    /// box's z extent now lies along y) and its section by z = 5 + 0.4 is
    /// the same 2 × 0.4 rectangle (the y extent 1 now lies along z), by
    /// z = 5.6 empty. The z-only drawing (the twist about z of this
    /// quaternion is 0) drew the unturned 2 × 1 x–y rectangle. Corners to
    /// 1e-12 (round-off of a quaternion rotation of numbers of order 5).
    #[test]
    fn a_3d_box_is_drawn_at_its_quaternion_pose() {
        let t = r#"
[[solid]]
shape = { type = "rectangle", min = [0.0, 0.0, 0.0], max = [2.0, 1.0, 0.4] }
[[solid]]
shape = { type = "circle", center = [3.0, 3.0, 3.0], radius = 0.5 }
"#;
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let pose = DrawnPose {
            position: [5.0, 5.0, 5.0],
            angle: 0.0,
            orientation: [h, 0.0, 0.0, h],
        };
        let b = bodies_of_scene_at(t, |_| Some(pose));
        let bbox = |b: Option<Body>| b.and_then(|b| b.bbox()).expect("drawn");
        let near = |got: ([f64; 2], [f64; 2]), want: [f64; 4]| {
            let g = [got.0[0], got.0[1], got.1[0], got.1[1]];
            assert!(
                g.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
                "{g:?} vs {want:?}"
            );
        };
        near(bbox(b[0].on_plane(Cut::Projection)), [4.0, 4.8, 6.0, 5.2]);
        near(bbox(b[0].on_plane(Cut::Section(5.4))), [4.0, 4.8, 6.0, 5.2]);
        assert!(b[0].on_plane(Cut::Section(5.6)).is_none(), "above the box");
        assert!(b[0].contains(5.0, 5.1) && !b[0].contains(5.0, 5.3));
        // The same box at rest is its own x–y rectangle, and a section through it.
        let rest = bodies_of_scene(t);
        near(
            bbox(rest[0].on_plane(Cut::Section(0.1))),
            [0.0, 0.0, 2.0, 1.0],
        );
        assert!(rest[0].on_plane(Cut::Section(0.5)).is_none());
        // The sphere (reference: its centre) is at the pose's position; a
        // section 0.3 off its centre is the circle of radius 0.4.
        match b[1].on_plane(Cut::Section(5.3)) {
            Some(Body::Circle { center, radius }) => {
                assert_eq!(center, [5.0, 5.0]);
                assert!((radius - 0.4).abs() < 1e-12, "{radius}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn file_stem_replaces_odd_characters() {
        let mut s = crate::Scene::parse(crate::shipped::DEFAULT, std::path::Path::new("d"))
            .expect("default");
        s.name = "tg 2d/ä".into();
        assert_eq!(s.file_stem(), "tg_2d__");
    }

    #[test]
    fn text_that_is_not_a_scene_gives_no_bodies_and_no_periodic_axes() {
        assert!(bodies_of_scene("\0\0 not toml [[").is_empty());
        assert_eq!(periodicity_of_scene("name = 1"), Periodicity::NONE);
    }
}
