//! The Wendland C2 kernel with compact support radius `2h` (Wendland 1995), as the
//! paper uses (§III.A): `W(q) = α_D (1 − q/2)⁴ (2q + 1)` for `q = r/h ≤ 2`, with
//! `α_2 = 7 / (4π h²)` and `α_3 = 21 / (16π h³)`.

use crate::math::Vector;
use std::f64::consts::PI;

/// Wendland C2 kernel for dimension `dim` and smoothing length `h` (support `2h`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WendlandC2 {
    /// Smoothing length h (length units). The support radius is `2h`.
    pub h: f64,
    inv_h: f64,
    alpha: f64,
    support: f64,
    support2: f64,
}

impl WendlandC2 {
    /// A kernel for `dim` = 2 or 3 dimensions and smoothing length `h > 0`.
    pub fn new(dim: usize, h: f64) -> Self {
        let alpha = if dim == 2 {
            7.0 / (4.0 * PI * h * h)
        } else {
            21.0 / (16.0 * PI * h * h * h)
        };
        WendlandC2 {
            h,
            inv_h: 1.0 / h,
            alpha,
            support: 2.0 * h,
            support2: 4.0 * h * h,
        }
    }

    /// A kernel for the dimension of `V`.
    pub fn for_dim<V: Vector>(h: f64) -> Self {
        Self::new(V::DIM, h)
    }

    /// Support radius `2h`.
    #[inline]
    pub fn support(&self) -> f64 {
        self.support
    }

    /// Squared support radius `4h²`.
    #[inline]
    pub fn support2(&self) -> f64 {
        self.support2
    }

    /// Kernel value `W(r)`.
    #[inline]
    pub fn w(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        if q >= 2.0 {
            return 0.0;
        }
        let t = 1.0 - 0.5 * q;
        let t2 = t * t;
        self.alpha * t2 * t2 * (2.0 * q + 1.0)
    }

    /// `W'(r) / r` (units 1/length^(D+2)); finite at `r = 0` (limit `−5α/h²`).
    ///
    /// The gradient is `∇_i W_ij = (x_i − x_j) · dw_over_r(r_ij)`.
    #[inline]
    pub fn dw_over_r(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        if q >= 2.0 {
            return 0.0;
        }
        let t = 1.0 - 0.5 * q;
        -5.0 * self.alpha * self.inv_h * self.inv_h * t * t * t
    }

    /// `(W(r), W'(r) / r)` from `r²`, without a branch: `1 − q/2` is
    /// clamped at 0, so both are 0 at and beyond the support. Inside it, bit
    /// for bit [`WendlandC2::w`] and [`WendlandC2::dw_over_r`] of `√r²`,
    /// sharing `q` and `1 − q/2`. A loop over pairs written with it
    /// vectorises (one `sqrtpd` for two pairs).
    #[inline(always)]
    pub fn w_and_dw_over_r_sq(&self, r2: f64) -> (f64, f64) {
        let q = r2.sqrt() * self.inv_h;
        let t = 1.0 - 0.5 * q;
        let t = if t > 0.0 { t } else { 0.0 };
        let t2 = t * t;
        (
            self.alpha * t2 * t2 * (2.0 * q + 1.0),
            -5.0 * self.alpha * self.inv_h * self.inv_h * t * t * t,
        )
    }

    /// `∇_i W(|x_i − x_j|)` given `xij = x_i − x_j` and `r = |xij|`.
    #[inline]
    pub fn grad<V: Vector>(&self, xij: V, r: f64) -> V {
        xij * self.dw_over_r(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integrate W over the plane/space on a fine lattice: must be 1 (normalisation).
    #[test]
    fn kernel_is_normalised_in_2d_and_3d() {
        let h = 0.1;
        let k2 = WendlandC2::new(2, h);
        let d = h / 40.0;
        let n = (2.0 * h / d) as i64 + 1;
        let mut s = 0.0;
        for i in -n..=n {
            for j in -n..=n {
                let r = ((i * i + j * j) as f64).sqrt() * d;
                s += k2.w(r) * d * d;
            }
        }
        assert!((s - 1.0).abs() < 1e-6, "2D integral {s}");
        let k3 = WendlandC2::new(3, h);
        let d = h / 20.0;
        let n = (2.0 * h / d) as i64 + 1;
        let mut s = 0.0;
        for i in -n..=n {
            for j in -n..=n {
                for k in -n..=n {
                    let r = ((i * i + j * j + k * k) as f64).sqrt() * d;
                    s += k3.w(r) * d * d * d;
                }
            }
        }
        assert!((s - 1.0).abs() < 1e-5, "3D integral {s}");
    }

    #[test]
    fn derivative_matches_finite_difference() {
        let k = WendlandC2::new(2, 0.3);
        for &r in &[0.01, 0.1, 0.3, 0.45, 0.59] {
            let fd = (k.w(r + 1e-7) - k.w(r - 1e-7)) / 2e-7;
            let an = k.dw_over_r(r) * r;
            assert!(
                (fd - an).abs() < 1e-6 * an.abs().max(1.0),
                "r={r}: {fd} vs {an}"
            );
        }
        for &r in &[0.0f64, 0.01, 0.1, 0.3, 0.45, 0.59, 0.6, 0.7] {
            let s = (r * r).sqrt();
            assert_eq!(
                k.w_and_dw_over_r_sq(r * r),
                (k.w(s), k.dw_over_r(s)),
                "r={r}"
            );
        }
        assert_eq!(k.w(0.6), 0.0);
        assert_eq!(k.dw_over_r(0.6), 0.0);
    }
}
