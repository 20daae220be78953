//! `[splitting]`: a region in which every fluid particle is split once
//! (paper §IV.C, Fig. 5).
//!
//! The region is a box, `min = [..]`, `max = [..]` (closed: a particle on its
//! faces is in), or any scene shape, `shape = { type = "circle", center = [..],
//! radius = .. }`, in the vocabulary of `[[solid]]` (circle or sphere,
//! rectangle, ellipse, polygon, plane, container) with one reading for every
//! shape: the region is where the fluid would be split, so a body shape
//! (circle, rectangle, ellipse, polygon) means its inside, and a shape that
//! bounds fluid means its fluid side: a plane the half-space its `normal`
//! points into, a container the inside of its box (open sets: a particle on
//! the surface is out). Give either the box or a shape.
//!
//! A mother particle whose position lies in the region at a step
//! boundary becomes 2^D daughters (4 in 2D, 8 in 3D) on the vertices of a
//! square (cube) of side Δx_m/2 centred on it, Δx_m = ΔV_m^(1/D) the mother's
//! spacing: a lattice of mothers becomes the lattice of half the spacing, so
//! that the daughters neither overlap nor leave holes (the simplest of the
//! published patterns listed in validation.md). Each daughter has 1/2^D of the
//! mother's mass and volume and inherits density, velocity, smoothing length
//! (global here, as the paper keeps h equal on both sides) and reference
//! position. Daughters are never split again.

use crate::{Shape, SolidGeom};
use glam::DVec3;
use serde::Deserialize;

/// `[splitting]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Splitting {
    /// Lower corner of the splitting box (m), one entry per dimension
    /// (with `max`; empty when `shape` is given).
    #[serde(default)]
    pub min: Vec<f64>,
    /// Upper corner of the splitting box (m), one entry per dimension.
    #[serde(default)]
    pub max: Vec<f64>,
    /// The region as a scene shape instead of a box (see the module docs
    /// for which side of it is the region).
    #[serde(default)]
    pub shape: Option<Shape>,
}

/// A validated splitting region, ready for point queries.
#[derive(Clone, Debug)]
pub enum SplitRegion {
    /// The closed box `[min, max]` (first `min.len()` coordinates).
    Box {
        /// Lower corner (m).
        min: Vec<f64>,
        /// Upper corner (m).
        max: Vec<f64>,
    },
    /// A body shape: its inside.
    Inside(SolidGeom<DVec3>),
    /// A plane or a container: its fluid side (outside the solid).
    FluidSide(SolidGeom<DVec3>),
}

impl SplitRegion {
    /// True when the point `x` (padded to three coordinates, z = 0 in 2D)
    /// lies in the region.
    pub fn contains(&self, x: [f64; 3]) -> bool {
        match self {
            SplitRegion::Box { min, max } => min
                .iter()
                .zip(max)
                .enumerate()
                .all(|(k, (lo, hi))| x[k] >= *lo && x[k] <= *hi),
            SplitRegion::Inside(g) => g.contains(DVec3::from_array(x)),
            SplitRegion::FluidSide(g) => !g.contains(DVec3::from_array(x)),
        }
    }
}

impl Splitting {
    /// The region for point queries (of a validated table).
    pub fn region(&self) -> SplitRegion {
        match &self.shape {
            None => SplitRegion::Box {
                min: self.min.clone(),
                max: self.max.clone(),
            },
            Some(s @ (Shape::Plane { .. } | Shape::Container { .. })) => {
                SplitRegion::FluidSide(SolidGeom::from_shape(s))
            }
            Some(s) => SplitRegion::Inside(SolidGeom::from_shape(s)),
        }
    }

    /// True when the point `x` lies in the region (builds the region each
    /// call: use [`Splitting::region`] in a loop).
    pub fn contains(&self, x: [f64; 3]) -> bool {
        self.region().contains(x)
    }

    /// Check the region against the scene's dimension: (key, message) on error.
    pub fn validate(&self, dim: usize) -> Result<(), (String, String)> {
        if let Some(shape) = &self.shape {
            if !self.min.is_empty() || !self.max.is_empty() {
                return Err((
                    "splitting.shape".into(),
                    "expected either a box (min, max) or a shape, not both".into(),
                ));
            }
            if matches!(shape, crate::Shape::Mesh { .. }) {
                return Err((
                    "splitting.shape".into(),
                    "a mesh cannot bound the splitting region; expected a box or an analytic shape"
                        .into(),
                ));
            }
            return crate::validate::validate_shape(dim, "splitting.shape", shape);
        }
        for (k, v) in [("min", &self.min), ("max", &self.max)] {
            if v.len() != dim {
                return Err((
                    format!("splitting.{k}"),
                    format!(
                        "expected {dim} coordinates, found {} (or give `shape` instead of a box)",
                        v.len()
                    ),
                ));
            }
            if v.iter().any(|c| !c.is_finite()) {
                return Err((
                    format!("splitting.{k}"),
                    "expected finite coordinates".into(),
                ));
            }
        }
        if self.min.iter().zip(&self.max).any(|(lo, hi)| lo >= hi) {
            return Err((
                "splitting.max".into(),
                "expected max > min on every axis".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_contains_and_validates() {
        let s = Splitting {
            min: vec![0.0, 0.0],
            max: vec![1.0, 2.0],
            shape: None,
        };
        assert!(s.validate(2).is_ok());
        assert!(s.contains([0.5, 1.5, 9.0]));
        assert!(!s.contains([1.5, 1.5, 0.0]));
        assert_eq!(s.validate(3).map_err(|e| e.0), Err("splitting.min".into()));
        let bad = Splitting {
            min: vec![0.0, 3.0],
            max: vec![1.0, 2.0],
            shape: None,
        };
        assert_eq!(
            bad.validate(2).map_err(|e| e.0),
            Err("splitting.max".into())
        );
    }

    fn parse(text: &str) -> Splitting {
        #[derive(Deserialize)]
        struct T {
            splitting: Splitting,
        }
        toml::from_str::<T>(text).expect("parses").splitting
    }

    /// A circle region holds its inside, a plane its normal's side, a
    /// container its box; the box form is closed, the shapes open.
    #[test]
    fn shape_regions_contain_the_right_side() {
        let c =
            parse("[splitting]\nshape = { type = \"circle\", center = [1.0, 1.0], radius = 0.5 }");
        assert!(c.validate(2).is_ok());
        let r = c.region();
        assert!(r.contains([1.2, 1.2, 0.0]) && !r.contains([1.5, 1.5, 0.0]));
        assert!(!r.contains([1.5, 1.0, 0.0]), "the circle is open");
        let p = parse(
            "[splitting]\nshape = { type = \"plane\", point = [-1.5, 0.0], normal = [1.0, 0.0] }",
        );
        assert!(p.region().contains([0.0, 7.0, 0.0]) && !p.region().contains([-2.0, 0.0, 0.0]));
        let b = parse(
            "[splitting]\nshape = { type = \"container\", min = [0.0, 0.0], max = [1.0, 1.0] }",
        );
        assert!(b.region().contains([0.5, 0.5, 0.0]) && !b.region().contains([1.5, 0.5, 0.0]));
        let poly = parse("[splitting]\nshape = { type = \"polygon\", vertices = [[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]] }");
        assert!(
            poly.region().contains([0.5, 0.5, 0.0]) && !poly.region().contains([1.5, 1.5, 0.0])
        );
    }

    /// Shape errors name the key under `splitting.shape`; a box and a shape
    /// together are refused.
    #[test]
    fn shape_regions_are_validated_with_their_key() {
        let bad =
            parse("[splitting]\nshape = { type = \"circle\", center = [1.0, 1.0], radius = -0.5 }");
        assert_eq!(
            bad.validate(2).map_err(|e| e.0),
            Err("splitting.shape.radius".into())
        );
        let bad = parse(
            "[splitting]\nshape = { type = \"circle\", center = [1.0, 1.0, 0.0], radius = 0.5 }",
        );
        assert_eq!(
            bad.validate(2).map_err(|e| e.0),
            Err("splitting.shape.center".into())
        );
        let both = parse("[splitting]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\nshape = { type = \"circle\", center = [1.0, 1.0], radius = 0.5 }");
        assert_eq!(
            both.validate(2).map_err(|e| e.0),
            Err("splitting.shape".into())
        );
        let poly3 = parse("[splitting]\nshape = { type = \"polygon\", vertices = [[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]] }");
        assert_eq!(
            poly3.validate(3).map_err(|e| e.0),
            Err("splitting.shape".into())
        );
    }
}
