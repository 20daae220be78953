//! `[splitting]`: a region in which every fluid particle is split once
//! (paper §IV.C, Fig. 5).
//!
//! A mother particle whose position lies in the box `[min, max]` at a step
//! boundary becomes 2^D daughters (4 in 2D, 8 in 3D) on the vertices of a
//! square (cube) of side Δx_m/2 centred on it, Δx_m = ΔV_m^(1/D) the mother's
//! spacing: a lattice of mothers becomes the lattice of half the spacing, so
//! that the daughters neither overlap nor leave holes (the simplest of the
//! published patterns listed in validation.md). Each daughter has 1/2^D of the
//! mother's mass and volume and inherits density, velocity, smoothing length
//! (global here, as the paper keeps h equal on both sides) and reference
//! position. Daughters are never split again.

use serde::Deserialize;

/// `[splitting]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Splitting {
    /// Lower corner of the splitting box (m), one entry per dimension.
    pub min: Vec<f64>,
    /// Upper corner of the splitting box (m), one entry per dimension.
    pub max: Vec<f64>,
}

impl Splitting {
    /// True when the point `x` (first `min.len()` coordinates used) lies in the box.
    pub fn contains(&self, x: [f64; 3]) -> bool {
        self.min
            .iter()
            .zip(&self.max)
            .enumerate()
            .all(|(k, (lo, hi))| x[k] >= *lo && x[k] <= *hi)
    }

    /// Check the box against the scene's dimension: (key, message) on error.
    pub fn validate(&self, dim: usize) -> Result<(), (String, String)> {
        for (k, v) in [("min", &self.min), ("max", &self.max)] {
            if v.len() != dim {
                return Err((
                    format!("splitting.{k}"),
                    format!("expected {dim} coordinates, found {}", v.len()),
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
        };
        assert!(s.validate(2).is_ok());
        assert!(s.contains([0.5, 1.5, 9.0]));
        assert!(!s.contains([1.5, 1.5, 0.0]));
        assert_eq!(s.validate(3).map_err(|e| e.0), Err("splitting.min".into()));
        let bad = Splitting {
            min: vec![0.0, 3.0],
            max: vec![1.0, 2.0],
        };
        assert_eq!(
            bad.validate(2).map_err(|e| e.0),
            Err("splitting.max".into())
        );
    }
}
