//! The scene's solids as a viewer draws them: 2D (x–y) shapes with
//! inside and bounding-box queries, read from scene text by the typed
//! [`Shape`](crate::Shape), and the periodic axes of a scene's domain.

use crate::{Domain, Shape, Solid};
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
}

impl Body {
    /// True when `(x, y)` is inside the solid of a closed body (not containers or planes).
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
        }
    }

    /// x–y bounding box of a closed body.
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
        }
    }
}

impl Body {
    /// The drawn form of a scene shape (x–y of its points; 3D shapes are
    /// drawn by their x–y section through the first two coordinates).
    /// `None` for a shape with fewer than two coordinates or a polygon with
    /// fewer than three vertices.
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
        }
    }
}

impl Body {
    /// The body carried rigidly from its scene pose to a recorded one: every
    /// point x goes to `position + R(angle) (x − reference)`, with
    /// `reference` the solid's reference point at t = 0
    /// ([`Solid::reference_point`]) and `angle` counter-clockwise about z.
    /// A rotated rectangle becomes the polygon of its corners; containers
    /// and planes do not move.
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
/// the `[[solid]]` list) moved to `pose(k)` = `(position, angle)` when that
/// is `Some` (see [`Body::moved`]), else at its scene pose. Solids that do
/// not read are left out, as in [`bodies_of_scene`].
pub fn bodies_of_scene_at(
    text: &str,
    pose: impl Fn(usize) -> Option<([f64; 3], f64)>,
) -> Vec<Body> {
    solids_of_scene(text)
        .into_iter()
        .enumerate()
        .filter_map(|(k, s)| {
            let b = Body::from_shape(&s.as_ref()?.shape)?;
            Some(match (pose(k), s) {
                (Some((p, a)), Some(s)) => {
                    let r = s.reference_point();
                    b.moved([r[0], r[1]], [p[0], p[1]], a)
                }
                _ => b,
            })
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
            (k == 1).then_some(([2.5, 1.25, 0.0], std::f64::consts::FRAC_PI_2))
        });
        assert_eq!(b[0], at_rest[0], "the container does not move");
        assert!(b[1].contains(2.5, 1.7) && !b[1].contains(3.1, 1.25));
        assert!(!at_rest[1].contains(2.5, 1.7));
        let (lo, hi) = b[1].bbox().expect("closed");
        for (got, want) in lo.iter().chain(&hi).zip([2.25, 0.75, 2.75, 1.75]) {
            assert!((got - want).abs() < 1e-15, "{lo:?} {hi:?}");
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
