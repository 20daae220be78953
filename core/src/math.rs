//! Dimension-generic vector and matrix traits over glam's `f64` types.
//!
//! 2D and 3D share one implementation: code is generic over `V: Vector`, which is
//! [`glam::DVec2`] or [`glam::DVec3`], and uses `V::Matrix` ([`glam::DMat2`] /
//! [`glam::DMat3`]) for second-order tensors. Matrices follow glam's column-major
//! convention; [`Vector::outer`] builds `a ⊗ b` with entries `(a ⊗ b)[r][c] = a_r b_c`.

use glam::{DMat2, DMat3, DVec2, DVec3};
use std::fmt::Debug;
use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

/// A 2D or 3D `f64` vector.
pub trait Vector:
    Copy
    + Clone
    + Send
    + Sync
    + Debug
    + Default
    + PartialEq
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<f64, Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + 'static
{
    /// Number of spatial dimensions (2 or 3).
    const DIM: usize;
    /// The matching square matrix type.
    type Matrix: Matrix<Self>;
    /// The zero vector.
    const ZERO: Self;
    /// Dot product.
    fn dot(self, o: Self) -> f64;
    /// Squared Euclidean length.
    #[inline]
    fn length_squared(self) -> f64 {
        self.dot(self)
    }
    /// Euclidean length.
    #[inline]
    fn length(self) -> f64 {
        self.length_squared().sqrt()
    }
    /// Outer product `self ⊗ o`: entry (row r, column c) is `self_r * o_c`.
    fn outer(self, o: Self) -> Self::Matrix;
    /// Component `k` (0-based, `k < DIM`).
    fn get(self, k: usize) -> f64;
    /// Set component `k` (0-based, `k < DIM`).
    fn set(&mut self, k: usize, value: f64);
    /// Build from the first `DIM` entries of `c` (3D uses all three).
    fn from_xyz(c: [f64; 3]) -> Self;
    /// The components padded with zeros to three entries.
    fn to_xyz(self) -> [f64; 3];
    /// Componentwise minimum.
    fn min_by_component(self, o: Self) -> Self;
    /// Componentwise maximum.
    fn max_by_component(self, o: Self) -> Self;
    /// True when every component is finite.
    fn is_finite_vec(self) -> bool;
    /// A vector with every component equal to `v`.
    fn splat(v: f64) -> Self;
}

/// A 2×2 or 3×3 `f64` matrix acting on `V`.
pub trait Matrix<V>:
    Copy
    + Clone
    + Send
    + Sync
    + Debug
    + PartialEq
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<f64, Output = Self>
    + AddAssign
    + 'static
{
    /// The zero matrix.
    const ZERO: Self;
    /// The identity matrix.
    const IDENTITY: Self;
    /// Matrix–vector product.
    fn mul_vec(&self, v: V) -> V;
    /// Matrix–matrix product `self · o`.
    fn mul_mat(&self, o: &Self) -> Self;
    /// Transpose.
    fn transpose(&self) -> Self;
    /// Determinant.
    fn determinant(&self) -> f64;
    /// Inverse; the caller guards singularity (see [`Matrix::condition_estimate`]).
    fn inverse(&self) -> Self;
    /// Entry at row `r`, column `c`.
    fn entry(&self, r: usize, c: usize) -> f64;
    /// Frobenius norm.
    fn frobenius(&self) -> f64;
    /// Condition number estimate in the Frobenius norm, `‖A‖_F ‖A⁻¹‖_F`;
    /// `f64::INFINITY` when the determinant is zero or not finite.
    fn condition_estimate(&self) -> f64 {
        let det = self.determinant();
        if det == 0.0 || !det.is_finite() {
            return f64::INFINITY;
        }
        let c = self.frobenius() * self.inverse().frobenius();
        if c.is_finite() {
            c
        } else {
            f64::INFINITY
        }
    }
    /// True when every entry is finite.
    fn is_finite_mat(&self) -> bool;
}

impl Vector for DVec2 {
    const DIM: usize = 2;
    type Matrix = DMat2;
    const ZERO: Self = DVec2::ZERO;
    #[inline]
    fn dot(self, o: Self) -> f64 {
        DVec2::dot(self, o)
    }
    #[inline]
    fn outer(self, o: Self) -> DMat2 {
        DMat2::from_cols(self * o.x, self * o.y)
    }
    #[inline]
    fn get(self, k: usize) -> f64 {
        self[k]
    }
    #[inline]
    fn set(&mut self, k: usize, value: f64) {
        self[k] = value;
    }
    #[inline]
    fn from_xyz(c: [f64; 3]) -> Self {
        DVec2::new(c[0], c[1])
    }
    #[inline]
    fn to_xyz(self) -> [f64; 3] {
        [self.x, self.y, 0.0]
    }
    #[inline]
    fn min_by_component(self, o: Self) -> Self {
        self.min(o)
    }
    #[inline]
    fn max_by_component(self, o: Self) -> Self {
        self.max(o)
    }
    #[inline]
    fn is_finite_vec(self) -> bool {
        self.is_finite()
    }
    #[inline]
    fn splat(v: f64) -> Self {
        DVec2::splat(v)
    }
}

impl Vector for DVec3 {
    const DIM: usize = 3;
    type Matrix = DMat3;
    const ZERO: Self = DVec3::ZERO;
    #[inline]
    fn dot(self, o: Self) -> f64 {
        DVec3::dot(self, o)
    }
    #[inline]
    fn outer(self, o: Self) -> DMat3 {
        DMat3::from_cols(self * o.x, self * o.y, self * o.z)
    }
    #[inline]
    fn get(self, k: usize) -> f64 {
        self[k]
    }
    #[inline]
    fn set(&mut self, k: usize, value: f64) {
        self[k] = value;
    }
    #[inline]
    fn from_xyz(c: [f64; 3]) -> Self {
        DVec3::new(c[0], c[1], c[2])
    }
    #[inline]
    fn to_xyz(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    #[inline]
    fn min_by_component(self, o: Self) -> Self {
        self.min(o)
    }
    #[inline]
    fn max_by_component(self, o: Self) -> Self {
        self.max(o)
    }
    #[inline]
    fn is_finite_vec(self) -> bool {
        self.is_finite()
    }
    #[inline]
    fn splat(v: f64) -> Self {
        DVec3::splat(v)
    }
}

impl Matrix<DVec2> for DMat2 {
    const ZERO: Self = DMat2::ZERO;
    const IDENTITY: Self = DMat2::IDENTITY;
    #[inline]
    fn mul_vec(&self, v: DVec2) -> DVec2 {
        *self * v
    }
    #[inline]
    fn mul_mat(&self, o: &Self) -> Self {
        *self * *o
    }
    #[inline]
    fn transpose(&self) -> Self {
        DMat2::transpose(self)
    }
    #[inline]
    fn determinant(&self) -> f64 {
        DMat2::determinant(self)
    }
    #[inline]
    fn inverse(&self) -> Self {
        DMat2::inverse(self)
    }
    #[inline]
    fn entry(&self, r: usize, c: usize) -> f64 {
        self.col(c)[r]
    }
    #[inline]
    fn frobenius(&self) -> f64 {
        (self.x_axis.length_squared() + self.y_axis.length_squared()).sqrt()
    }
    #[inline]
    fn is_finite_mat(&self) -> bool {
        self.is_finite()
    }
}

impl Matrix<DVec3> for DMat3 {
    const ZERO: Self = DMat3::ZERO;
    const IDENTITY: Self = DMat3::IDENTITY;
    #[inline]
    fn mul_vec(&self, v: DVec3) -> DVec3 {
        *self * v
    }
    #[inline]
    fn mul_mat(&self, o: &Self) -> Self {
        *self * *o
    }
    #[inline]
    fn transpose(&self) -> Self {
        DMat3::transpose(self)
    }
    #[inline]
    fn determinant(&self) -> f64 {
        DMat3::determinant(self)
    }
    #[inline]
    fn inverse(&self) -> Self {
        DMat3::inverse(self)
    }
    #[inline]
    fn entry(&self, r: usize, c: usize) -> f64 {
        self.col(c)[r]
    }
    #[inline]
    fn frobenius(&self) -> f64 {
        (self.x_axis.length_squared() + self.y_axis.length_squared() + self.z_axis.length_squared())
            .sqrt()
    }
    #[inline]
    fn is_finite_mat(&self) -> bool {
        self.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outer_product_convention_is_row_times_column() {
        let a = DVec2::new(1.0, 2.0);
        let b = DVec2::new(3.0, 5.0);
        let m = a.outer(b);
        assert_eq!(m.entry(0, 1), 5.0);
        assert_eq!(m.entry(1, 0), 6.0);
        // (a ⊗ b) v = a (b · v)
        let v = DVec2::new(-1.0, 4.0);
        assert_eq!(m.mul_vec(v), a * b.dot(v));
    }

    #[test]
    fn condition_of_singular_matrix_is_infinite() {
        let m = DVec3::new(1.0, 0.0, 0.0).outer(DVec3::new(0.0, 1.0, 0.0));
        assert_eq!(m.condition_estimate(), f64::INFINITY);
        assert!((DMat3::IDENTITY.condition_estimate() - 3.0).abs() < 1e-14);
    }
}
