//! Small dense linear algebra for the FTLE operator, in closed form and in log space.
//!
//! - [`sym_eigenvalues_2x2`], [`sym_eigenvalues_3x3`]: closed-form eigenvalues of
//!   symmetric matrices, accurate to `ε‖C‖` for every eigenvalue, degenerate pairs
//!   included (the 3×3 trigonometric formula is used only for the eigenvalue that
//!   is well separated; the other two come from a 2×2 deflation, so the usual
//!   `√ε` loss of the trigonometric form near a double root is avoided).
//! - [`FtleVector::ln_sigma_max`]: `ln σ_max(F) = ln √Λ_max(FᵀF)`, evaluated after
//!   scaling `F` by its largest absolute entry, so it is exact for any finite `F`
//!   (a Cauchy–Green eigenvalue of 1e600 never has to be formed).
//! - [`ln_sigma_max_of_b_kinv`]: `ln σ_max(B K⁻¹)` through the scaled adjugate of
//!   `K`, never forming an overflowing inverse.

use glam::{DMat2, DMat3, DVec2, DVec3};
use sph_core::math::{Matrix, Vector};

mod sealed {
    pub trait Sealed {}
    impl Sealed for glam::DVec2 {}
    impl Sealed for glam::DVec3 {}
}

/// The vector types the FTLE operator works on: [`glam::DVec2`] and [`glam::DVec3`].
///
/// Adds the matrix operations the operator needs on top of [`Vector`]. Sealed.
pub trait FtleVector: Vector + sealed::Sealed {
    /// Largest absolute entry of `m` (NaN propagates as NaN).
    fn max_abs(m: &Self::Matrix) -> f64;
    /// Adjugate `adj(m)` (`m · adj(m) = det(m) I`).
    fn adjugate(m: &Self::Matrix) -> Self::Matrix;
    /// `σ_max(g)` of a matrix whose entries are of order one (no scaling done).
    fn sigma_max_unscaled(g: &Self::Matrix) -> f64;

    /// `ln σ_max(m)` (`= ln √Λ_max(mᵀm)`), exact in log space for any finite `m`;
    /// `−∞` for the zero matrix; NaN when an entry is not finite.
    #[inline]
    fn ln_sigma_max(m: &Self::Matrix) -> f64 {
        let s = Self::max_abs(m);
        if !s.is_finite() {
            return f64::NAN;
        }
        if s == 0.0 {
            return f64::NEG_INFINITY;
        }
        let g = *m * (1.0 / s);
        // max-abs entry of g is 1, so σ_max(g) ∈ [1, D]: no under- or overflow.
        s.ln() + Self::sigma_max_unscaled(&g).ln()
    }
}

impl FtleVector for DVec2 {
    #[inline]
    fn max_abs(m: &DMat2) -> f64 {
        m.x_axis
            .abs()
            .max_element()
            .max(m.y_axis.abs().max_element())
    }
    #[inline]
    fn adjugate(m: &DMat2) -> DMat2 {
        // [[a, b], [c, d]] -> [[d, -b], [-c, a]]
        DMat2::from_cols(
            DVec2::new(m.y_axis.y, -m.x_axis.y),
            DVec2::new(-m.y_axis.x, m.x_axis.x),
        )
    }
    #[inline]
    fn sigma_max_unscaled(g: &DMat2) -> f64 {
        // G = [[a, b], [c, d]]: σ_max = (|(a+d, c−b)| + |(a−d, b+c)|) / 2, with no
        // cancellation between the two non-negative terms.
        let (a, b, c, d) = (g.x_axis.x, g.y_axis.x, g.x_axis.y, g.y_axis.y);
        0.5 * ((a + d).hypot(c - b) + (a - d).hypot(b + c))
    }
}

impl FtleVector for DVec3 {
    #[inline]
    fn max_abs(m: &DMat3) -> f64 {
        m.x_axis
            .abs()
            .max_element()
            .max(m.y_axis.abs().max_element())
            .max(m.z_axis.abs().max_element())
    }
    #[inline]
    fn adjugate(m: &DMat3) -> DMat3 {
        // Rows of adj(m) are the cross products of the columns of m.
        let (x, y, z) = (m.x_axis, m.y_axis, m.z_axis);
        DMat3::from_cols(y.cross(z), z.cross(x), x.cross(y)).transpose()
    }
    #[inline]
    fn sigma_max_unscaled(g: &DMat3) -> f64 {
        let c = g.transpose() * *g;
        let e = sym_eigenvalues_3x3([
            [c.x_axis.x, c.y_axis.x, c.z_axis.x],
            [c.x_axis.y, c.y_axis.y, c.z_axis.y],
            [c.x_axis.z, c.y_axis.z, c.z_axis.z],
        ]);
        e[0].max(0.0).sqrt()
    }
}

/// Eigenvalues of the symmetric 2×2 matrix `[[a, b], [b, c]]`, descending.
#[inline]
pub fn sym_eigenvalues_2x2(a: f64, b: f64, c: f64) -> [f64; 2] {
    let m = 0.5 * (a + c);
    let r = (0.5 * (a - c)).hypot(b);
    if m >= 0.0 {
        let l1 = m + r;
        let l2 = if l1 != 0.0 { (a * c - b * b) / l1 } else { 0.0 };
        // Keep the ordering even when the product form rounds past l1.
        [l1, l2.min(l1)]
    } else {
        let l2 = m - r;
        let l1 = (a * c - b * b) / l2;
        [l1.max(l2), l2]
    }
}

/// Eigenvalues of a symmetric 3×3 matrix (row-major; only the upper triangle is
/// read), descending, in closed form.
///
/// The trigonometric form (Smith 1961) gives the eigenvalue that is farthest from
/// the other two accurately; the remaining pair comes from the 2×2 matrix of the
/// restriction to the orthogonal complement of its eigenvector.
pub fn sym_eigenvalues_3x3(m: [[f64; 3]; 3]) -> [f64; 3] {
    let (a00, a01, a02, a11, a12, a22) = (m[0][0], m[0][1], m[0][2], m[1][1], m[1][2], m[2][2]);
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let q = (a00 + a11 + a22) / 3.0;
    let (d0, d1, d2) = (a00 - q, a11 - q, a22 - q);
    let p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1;
    if p2.is_nan() || p2 <= 0.0 {
        // Zero spread (a multiple of the identity) or NaN input.
        return [q; 3];
    }
    let p = (p2 / 6.0).sqrt();
    let inv_p = 1.0 / p;
    let (b00, b11, b22) = (d0 * inv_p, d1 * inv_p, d2 * inv_p);
    let (b01, b02, b12) = (a01 * inv_p, a02 * inv_p, a12 * inv_p);
    let det_b = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02);
    let r = (0.5 * det_b).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    // r ≥ 0: the largest eigenvalue is the isolated one; r < 0: the smallest.
    let (mu, top) = if r >= 0.0 {
        (q + 2.0 * p * phi.cos(), true)
    } else {
        (
            q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos(),
            false,
        )
    };
    // Eigenvector of mu: the largest cross product of two rows of (A − mu I).
    let r0 = DVec3::new(a00 - mu, a01, a02);
    let r1 = DVec3::new(a01, a11 - mu, a12);
    let r2 = DVec3::new(a02, a12, a22 - mu);
    let cands = [r0.cross(r1), r0.cross(r2), r1.cross(r2)];
    let mut v = cands[0];
    for c in &cands[1..] {
        if c.length_squared() > v.length_squared() {
            v = *c;
        }
    }
    let vl = v.length();
    let pair = if vl > 0.0 && vl.is_finite() {
        let v = v / vl;
        // Orthonormal basis (u, w) of v⊥.
        let e = if v.x.abs() <= v.y.abs() && v.x.abs() <= v.z.abs() {
            DVec3::X
        } else if v.y.abs() <= v.z.abs() {
            DVec3::Y
        } else {
            DVec3::Z
        };
        let u = v.cross(e).normalize();
        let w = v.cross(u);
        let a = DMat3::from_cols(
            DVec3::new(a00, a01, a02),
            DVec3::new(a01, a11, a12),
            DVec3::new(a02, a12, a22),
        );
        let au = a * u;
        let aw = a * w;
        sym_eigenvalues_2x2(u.dot(au), u.dot(aw), w.dot(aw))
    } else {
        // Degenerate cross products: fall back to the trigonometric pair.
        let other = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
        let first = q + 2.0 * p * phi.cos();
        if top {
            [3.0 * q - first - other, other]
        } else {
            [first, 3.0 * q - first - other]
        }
    };
    let mut e = if top {
        [mu, pair[0], pair[1]]
    } else {
        [pair[0], pair[1], mu]
    };
    // Guarantee the descending order against last-ulp effects.
    if e[1] > e[0] {
        e.swap(0, 1);
    }
    if e[2] > e[1] {
        e.swap(1, 2);
    }
    if e[1] > e[0] {
        e.swap(0, 1);
    }
    e
}

/// Frobenius condition estimate `‖K‖_F ‖K⁻¹‖_F` (scale-invariant), or `∞` when
/// `K` is singular or not finite. `D` for the identity.
#[inline]
pub fn condition_frobenius<V: FtleVector>(k: &V::Matrix) -> f64 {
    let s = V::max_abs(k);
    if !(s.is_finite() && s > 0.0) {
        return f64::INFINITY;
    }
    let g = *k * (1.0 / s);
    let det = g.determinant();
    if det == 0.0 || !det.is_finite() {
        return f64::INFINITY;
    }
    // Rank ≤ D − 2 (in 3D: every neighbour on one line): the adjugate's
    // entries, the 2 × 2 minors, are round-off like the determinant, and
    // their ratio below is arbitrary (about 230 for a skew line). With
    // max |g| = 1, ‖adj g‖ ≥ σ1σ2 ≥ σ2/√D, so ‖adj g‖ < 1e-12 means σ2 below
    // 2e-12: the condition is beyond any usable bound.
    let adj = V::adjugate(&g).frobenius();
    if V::DIM == 3 && adj < 1e-12 {
        return f64::INFINITY;
    }
    let c = g.frobenius() * adj / det.abs();
    if c.is_finite() {
        c
    } else {
        f64::INFINITY
    }
}

/// `ln σ_max(B K⁻¹)` in log space: with `G_B = B/s_B`, `G_K = K/s_K`,
/// `B K⁻¹ = (s_B / (s_K det G_K)) · G_B adj(G_K)`. `None` when `K` is singular or
/// not finite; `−∞` when `B = 0`; NaN when `B` is not finite.
#[inline]
pub fn ln_sigma_max_of_b_kinv<V: FtleVector>(b: &V::Matrix, k: &V::Matrix) -> Option<f64> {
    let sk = V::max_abs(k);
    if !(sk.is_finite() && sk > 0.0) {
        return None;
    }
    let gk = *k * (1.0 / sk);
    let det = gk.determinant();
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let sb = V::max_abs(b);
    if !sb.is_finite() {
        return Some(f64::NAN);
    }
    if sb == 0.0 {
        return Some(f64::NEG_INFINITY);
    }
    let h = (*b * (1.0 / sb)).mul_mat(&V::adjugate(&gk));
    Some(sb.ln() - sk.ln() - det.abs().ln() + V::ln_sigma_max(&h))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot3(ax: DVec3, ang: f64) -> DMat3 {
        DMat3::from_axis_angle(ax.normalize(), ang)
    }

    fn to_rows(m: DMat3) -> [[f64; 3]; 3] {
        std::array::from_fn(|i| std::array::from_fn(|j| m.entry(i, j)))
    }

    /// Rotated diagonal matrices with known spectra, degenerate pairs included:
    /// relative error ≤ 1e-14 of the spectral norm (round-off of the rotation).
    #[test]
    fn eigenvalues_3x3_match_known_spectra_including_degenerate_pairs() {
        let spectra = [
            [3.0, 2.0, 1.0],
            [5.0, 5.0, 1e-3],
            [7.0, 1.0, 1.0],
            [1.0, 1.0, 1.0],
            [1e8, 1e8, 1e-8],
            [4.0, 4.0 * (1.0 + 1e-12), -2.0],
        ];
        for (n, s) in spectra.iter().enumerate() {
            let r = rot3(DVec3::new(0.3, -0.7, 0.5 + n as f64 * 0.1), 0.9 + n as f64);
            let m = r * DMat3::from_diagonal(DVec3::from_array(*s)) * r.transpose();
            let e = sym_eigenvalues_3x3(to_rows(m));
            let mut want = *s;
            want.sort_by(|a, b| b.partial_cmp(a).unwrap());
            let scale = want.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for k in 0..3 {
                assert!(
                    (e[k] - want[k]).abs() <= 1e-14 * scale,
                    "spectrum {s:?}: got {e:?}"
                );
            }
        }
    }

    proptest::proptest! {
        /// Random rotations of random spectra, with exact ties half of the time:
        /// every eigenvalue within 2e-14 of the spectral radius.
        #[test]
        fn eigenvalues_3x3_of_random_rotated_spectra(ax in -1.0f64..1.0, ay in -1.0f64..1.0,
                                                    ang in -3.2f64..3.2, l0 in -1e3f64..1e3,
                                                    l1 in -1e3f64..1e3, l2 in -1e3f64..1e3,
                                                    tie in 0usize..4) {
            let mut s = [l0, l1, l2];
            match tie {
                1 => s[1] = s[0],
                2 => s[2] = s[1],
                _ => {}
            }
            let r = rot3(DVec3::new(ax, ay, 0.3), ang);
            let m = r * DMat3::from_diagonal(DVec3::from_array(s)) * r.transpose();
            let e = sym_eigenvalues_3x3(to_rows(m));
            s.sort_by(|a, b| b.total_cmp(a));
            let scale = s.iter().fold(1e-300f64, |a, v| a.max(v.abs()));
            for k in 0..3 {
                proptest::prop_assert!((e[k] - s[k]).abs() <= 2e-14 * scale, "{:?} vs {:?}", e, s);
            }
        }
    }

    #[test]
    fn eigenvalues_2x2_are_exact_for_diagonal_and_rotated() {
        assert_eq!(sym_eigenvalues_2x2(2.0, 0.0, 5.0), [5.0, 2.0]);
        let (c, s) = (0.6f64, 0.8f64);
        // R diag(9, 1) Rᵀ
        let a = 9.0 * c * c + s * s;
        let b = (9.0 - 1.0) * c * s;
        let d = 9.0 * s * s + c * c;
        let e = sym_eigenvalues_2x2(a, b, d);
        assert!((e[0] - 9.0).abs() < 1e-14 && (e[1] - 1.0).abs() < 1e-14);
        let e = sym_eigenvalues_2x2(-3.0, 0.0, -1.0);
        assert_eq!(e, [-1.0, -3.0]);
    }

    /// σ_max of F with entries ~1e300 (Λ_max ~ 1e600 would overflow if C were
    /// formed): ln σ_max exact to 1e-15 relative.
    #[test]
    fn ln_sigma_max_survives_entries_near_overflow() {
        let s = 1e300f64;
        let f2 = DMat2::from_cols(DVec2::new(s, 0.0), DVec2::new(0.0, 1.0 / s));
        let r = DMat2::from_angle(0.4);
        let f2 = r * f2 * DMat2::from_angle(-1.1);
        let got = DVec2::ln_sigma_max(&f2);
        assert!((got - s.ln()).abs() < 1e-12, "{got}");
        let f3 = rot3(DVec3::new(1.0, 2.0, 3.0), 0.7)
            * DMat3::from_diagonal(DVec3::new(1e-150, s, 1e-150))
            * rot3(DVec3::new(-1.0, 0.5, 0.2), 2.0);
        let got = DVec3::ln_sigma_max(&f3);
        assert!((got - s.ln()).abs() < 1e-12, "{got}");
        assert_eq!(DVec3::ln_sigma_max(&DMat3::ZERO), f64::NEG_INFINITY);
        assert!(DVec2::ln_sigma_max(&(DMat2::IDENTITY * f64::NAN)).is_nan());
    }

    #[test]
    fn b_kinv_in_log_space_matches_direct_product() {
        let k = DMat3::from_cols(
            DVec3::new(1.2, 0.1, -0.3),
            DVec3::new(0.2, 0.9, 0.05),
            DVec3::new(0.0, 0.1, 1.1),
        );
        let a = DMat3::from_diagonal(DVec3::new(1e120, 1.0, 1e-120));
        let b = a * k;
        let got = ln_sigma_max_of_b_kinv::<DVec3>(&b, &k).unwrap();
        assert!((got - 1e120f64.ln()).abs() < 1e-12);
        assert!(ln_sigma_max_of_b_kinv::<DVec3>(&b, &DMat3::ZERO).is_none());
        let c = condition_frobenius::<DVec3>(&DMat3::IDENTITY);
        assert!((c - 3.0).abs() < 1e-15);
        assert_eq!(
            condition_frobenius::<DVec2>(&DVec2::X.outer(DVec2::X)),
            f64::INFINITY
        );
    }
}
