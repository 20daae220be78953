//! The solids of a scene as pictures draw them ([`Body`]) and the reading of
//! them from a scene text ([`bodies_of_scene`]).
//!
//! Moved here from replay's `run_meta` so that the drawing does not need the
//! replay crate; the typed scene crate (`sph-scene`) takes this over.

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

/// The solids of a scene text (`[[solid]] shape = { type = … }`); shapes it
/// cannot read are left out (the picture is a picture, the solver validates).
pub fn bodies_of_scene(text: &str) -> Vec<Body> {
    let Ok(v) = toml::from_str::<toml::Table>(text) else {
        return Vec::new();
    };
    let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    let xy = |s: &toml::Value, k: &str| -> Option<[f64; 2]> {
        let a = s.get(k)?.as_array()?;
        Some([num(a.first()?)?, num(a.get(1)?)?])
    };
    let solids = v.get("solid").and_then(|s| s.as_array()).cloned();
    let mut out = Vec::new();
    for s in solids.unwrap_or_default() {
        let Some(shape) = s.get("shape") else {
            continue;
        };
        let b = match shape.get("type").and_then(|t| t.as_str()) {
            Some("container") => xy(shape, "min")
                .zip(xy(shape, "max"))
                .map(|(min, max)| Body::Container { min, max }),
            Some("plane") => xy(shape, "point")
                .zip(xy(shape, "normal"))
                .map(|(point, normal)| Body::Plane { point, normal }),
            Some("circle") => xy(shape, "center")
                .zip(shape.get("radius").and_then(num))
                .map(|(center, radius)| Body::Circle { center, radius }),
            Some("rectangle") => xy(shape, "min")
                .zip(xy(shape, "max"))
                .map(|(min, max)| Body::Rectangle { min, max }),
            Some("ellipse") => {
                xy(shape, "center")
                    .zip(xy(shape, "semi_axes"))
                    .map(|(center, semi_axes)| Body::Ellipse {
                        center,
                        semi_axes,
                        angle_deg: shape.get("angle_deg").and_then(num).unwrap_or(0.0),
                    })
            }
            Some("polygon") => shape
                .get("vertices")
                .and_then(|a| a.as_array())
                .map(|a| {
                    a.iter()
                        .filter_map(|p| {
                            let p = p.as_array()?;
                            Some([num(p.first()?)?, num(p.get(1)?)?])
                        })
                        .collect::<Vec<_>>()
                })
                .filter(|v| v.len() >= 3)
                .map(|vertices| Body::Polygon { vertices }),
            _ => None,
        };
        out.extend(b);
    }
    out
}
