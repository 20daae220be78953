//! What a recording says about its run: the live FTLE parameters (metadata
//! `run`) and the scene's periodic axes (the attached scene file).

use sph_core::Periodicity;
use std::collections::BTreeMap;

/// The live daemon's parameters as the recording states them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunMeta {
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attached scene text, if any.
    pub scene: Option<(String, String)>,
}

impl RunMeta {
    /// The live forward lag (`forward_lag_frames`, launch's default 5 if absent).
    pub fn forward_lag(&self) -> usize {
        self.run("forward_lag_frames")
            .and_then(|v| v.parse().ok())
            .unwrap_or(5)
    }

    /// The live backward window: `None` = solver reference positions.
    pub fn backward_window(&self) -> Option<usize> {
        self.run("backward_window_frames")
            .and_then(|v| v.parse().ok())
    }

    /// A key of metadata `run`.
    pub fn run(&self, key: &str) -> Option<&str> {
        self.metadata.get("run")?.get(key).map(String::as_str)
    }

    /// Periodic axes from the attached scene's `[domain]` (`min`, `max`,
    /// `periodic`), as `launch` passes them to the daemon.
    pub fn periodicity(&self) -> Periodicity {
        self.scene
            .as_ref()
            .map(|(_, t)| periodicity_of_scene(t))
            .unwrap_or(Periodicity::NONE)
    }

    /// Read the metadata records and attachments that come before a
    /// recording's first message; returns them and that first other event
    /// (`None` for a file with no messages).
    pub fn read_leading(
        reader: &mut crate::RecordingReader,
    ) -> Result<(Self, Option<crate::Event>), crate::ReplayError> {
        let mut meta = Self::default();
        while let Some(ev) = reader.next_event()? {
            match ev {
                crate::Event::Metadata { .. } | crate::Event::Attachment { .. } => meta.absorb(&ev),
                other => return Ok((meta, Some(other))),
            }
        }
        Ok((meta, None))
    }

    /// Take a metadata record or attachment into account.
    pub fn absorb(&mut self, ev: &crate::Event) {
        match ev {
            crate::Event::Metadata { name, metadata } => {
                self.metadata.insert(name.clone(), metadata.clone());
            }
            crate::Event::Attachment {
                name,
                media_type,
                data,
            } if self.scene.is_none()
                && (media_type == "application/toml" || name.ends_with(".toml")) =>
            {
                self.scene = Some((name.clone(), String::from_utf8_lossy(data).into_owned()));
            }
            _ => {}
        }
    }
}

/// Periodic axes of a scene text (`[domain] min, max, periodic`); none when the
/// keys are absent or malformed.
pub fn periodicity_of_scene(text: &str) -> Periodicity {
    let mut p = Periodicity::NONE;
    let Ok(v) = toml::from_str::<toml::Table>(text) else {
        return p;
    };
    let Some(d) = v.get("domain") else {
        return p;
    };
    let arr = |k: &str| -> Vec<toml::Value> {
        d.get(k)
            .and_then(|a| a.as_array())
            .cloned()
            .unwrap_or_default()
    };
    let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    let (min, max, per) = (arr("min"), arr("max"), arr("periodic"));
    for (k, flag) in per.iter().enumerate().take(3) {
        if flag.as_bool() != Some(true) {
            continue;
        }
        if let (Some(lo), Some(hi)) = (min.get(k).and_then(num), max.get(k).and_then(num)) {
            p.axes[k] = Some((lo, hi));
        }
    }
    p
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_solids_and_periodic_axes_are_read() {
        let t = r#"
[domain]
min = [0.0, 0.0]
max = [1.0, 2.0]
periodic = [true, false]
[[solid]]
shape = { type = "container", min = [0.0, 0.0], max = [4.0, 3.0] }
[[solid]]
shape = { type = "circle", center = [1.0, 1.0], radius = 0.5 }
"#;
        let b = bodies_of_scene(t);
        assert_eq!(b.len(), 2);
        assert!(b[1].contains(1.2, 1.2) && !b[1].contains(1.6, 1.0));
        let p = periodicity_of_scene(t);
        assert_eq!(p.axes[0], Some((0.0, 1.0)));
        assert_eq!(p.axes[1], None);
    }
}
