//! Published reference data the solver is validated against, shared by its
//! tests (`tests/dam_break.rs`) and the accuracy study (`sph-study`): one
//! copy of each table and of the interpolation used to compare with it.
//!
//! Tables as in `shared/reference/validation.md`.

/// Martin & Moyce (1952, Phil. Trans. R. Soc. A 244) dam-break surge-front
/// points (T, Z) with T ≤ 2.5: T = t √(2g/L), Z = front position / L.
pub const MARTIN_MOYCE: [(f64, f64); 3] = [(0.832, 1.217), (1.219, 1.474), (1.997, 2.292)];

/// Koshizuka & Oka (1996, Nucl. Sci. Eng. 123) dam-break surge-front points
/// (T, Z) with T ≤ 2.5, in the same units as [`MARTIN_MOYCE`].
pub const KOSHIZUKA_OKA: [(f64, f64); 6] = [
    (0.381, 1.111),
    (0.769, 1.252),
    (1.153, 1.505),
    (1.537, 1.892),
    (1.935, 2.241),
    (2.323, 2.615),
];

/// Linear interpolation of a history `(t, value)` sorted by `t` at `t`
/// (extrapolated linearly from the first or last two points outside its
/// range); NaN when the history has fewer than two points.
pub fn interp(hist: &[(f64, f64)], t: f64) -> f64 {
    if hist.len() < 2 {
        return f64::NAN;
    }
    let k = hist.partition_point(|p| p.0 < t).clamp(1, hist.len() - 1);
    let (a, b) = (hist[k - 1], hist[k]);
    a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interp_is_linear_between_points_and_nan_without_two() {
        let h = [(0.0, 1.0), (1.0, 3.0), (2.0, 4.0)];
        assert_eq!(interp(&h, 0.5), 2.0);
        assert_eq!(interp(&h, 1.5), 3.5);
        assert_eq!(interp(&h, 3.0), 5.0);
        assert!(interp(&h[..1], 0.5).is_nan());
    }
}
