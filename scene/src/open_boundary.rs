//! `[open-boundary]`: an inflow and an outflow buffer zone on one axis, with
//! particle recycling (paper §IV.B, Fig. 4, eq. 19).
//!
//! The stream goes towards +`axis`. The inflow buffer is
//! `[inflow.position, inflow.position + inflow.thickness · 2h]`, the outflow
//! buffer `[outflow.position − outflow.thickness · 2h, outflow.position]`
//! (thickness in kernel radii, the Wendland C2 support 2h; at least 1, so that
//! no free fluid particle sees a truncated kernel). Particles in either buffer
//! are held at the prescribed state: velocity U(t, x) along `axis`, density
//! ρ0 (plus the hydrostatic part of gravity off the axis). The inflow buffer
//! is an emitter: each lane of its lattice moves rigidly with the prescribed
//! stream, and whenever a lane has moved by one Δx a new particle enters at
//! the buffer's upstream end, its reference position set by eq. (19),
//! X = x − ∫₀ᵗ U dt. A particle that has crossed `outflow.position` is
//! deleted.
//!
//! Velocity U(t, x) = f(x) · r(t) · `speed`: f = 1 (`uniform`) or the
//! parabola 4 s (1 − s) with s = (x_across − lo)/(hi − lo) (`parabolic`);
//! r(t) = ½ (1 − cos(π t / T)) for t < T (`ramp = T`) and 1 after, or 1
//! without a ramp. ∫₀ᵗ r = ½ (t − T/π · sin(π t / T)) for t < T and
//! T/2 + (t − T) after: eq. (19) is evaluated in closed form.

use serde::Deserialize;
use std::f64::consts::PI;

/// An axis name in a scene file.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Axis {
    /// Axis 0.
    X,
    /// Axis 1.
    Y,
    /// Axis 2.
    Z,
}

impl Axis {
    /// The axis index (0, 1, 2).
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// One buffer zone.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    /// Coordinate on the axis (m): the upstream end of the inflow buffer, or
    /// the downstream end of the outflow buffer.
    pub position: f64,
    /// Thickness in kernel radii (units of the support 2h), ≥ 1. Default 1.
    #[serde(default = "default_thickness")]
    pub thickness: f64,
}

fn default_thickness() -> f64 {
    1.0
}

/// The spatial shape of the prescribed velocity.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum InflowProfile {
    /// The same speed everywhere.
    Uniform,
    /// Plane Poiseuille: 4 s (1 − s) · speed, s = (x_across − lo)/(hi − lo),
    /// zero at the walls `lo`, `hi` (m) and `speed` on the centre line.
    Parabolic {
        /// The axis across the channel.
        across: Axis,
        /// Lower wall coordinate (m).
        lo: f64,
        /// Upper wall coordinate (m).
        hi: f64,
    },
}

/// `[open-boundary]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenBoundary {
    /// Flow axis; the stream goes towards +axis.
    pub axis: Axis,
    /// The inflow buffer.
    pub inflow: Zone,
    /// The outflow buffer.
    pub outflow: Zone,
    /// Peak (steady, centre-line) speed U (m/s), > 0.
    pub speed: f64,
    /// Spatial shape of the velocity (default uniform).
    #[serde(default = "default_profile")]
    pub profile: InflowProfile,
    /// Start-up ramp time T (s): r(t) = ½ (1 − cos(π t/T)) for t < T.
    #[serde(default)]
    pub ramp: Option<f64>,
    /// Background pressure p_b (Pa, ≥ 0; default 0): the buffers are held at
    /// ρ0 + p_b/c0² (plus the hydrostatic part) and the initial fluid starts
    /// at p + p_b, so the pressure level inside stays near p_b. Without it
    /// p ≈ 0 in the channel, the symmetric pressure force has nothing to
    /// keep the particles ordered, and shear disorders them (the outflow
    /// "suction" users of open boundaries report).
    #[serde(default)]
    pub background_pressure: f64,
}

fn default_profile() -> InflowProfile {
    InflowProfile::Uniform
}

impl OpenBoundary {
    /// The spatial factor f(x) of the velocity at a point with coordinates `x`.
    pub fn profile_at(&self, x: [f64; 3]) -> f64 {
        match self.profile {
            InflowProfile::Uniform => 1.0,
            InflowProfile::Parabolic { across, lo, hi } => {
                let s = (x[across.index()] - lo) / (hi - lo);
                (4.0 * s * (1.0 - s)).max(0.0)
            }
        }
    }

    /// The ramp factor r(t).
    pub fn ramp_at(&self, t: f64) -> f64 {
        match self.ramp {
            Some(tr) if t < tr => 0.5 * (1.0 - (PI * t / tr).cos()),
            _ => 1.0,
        }
    }

    /// dr/dt (1/s).
    pub fn ramp_rate(&self, t: f64) -> f64 {
        match self.ramp {
            Some(tr) if t < tr => 0.5 * PI / tr * (PI * t / tr).sin(),
            _ => 0.0,
        }
    }

    /// ∫₀ᵗ r(s) ds (s), in closed form (t ≥ 0).
    pub fn ramp_integral(&self, t: f64) -> f64 {
        match self.ramp {
            Some(tr) if t < tr => 0.5 * (t - tr / PI * (PI * t / tr).sin()),
            Some(tr) => 0.5 * tr + (t - tr),
            None => t,
        }
    }

    /// Speed along the axis at `x`, time `t` (m/s).
    pub fn velocity_at(&self, x: [f64; 3], t: f64) -> f64 {
        self.speed * self.profile_at(x) * self.ramp_at(t)
    }

    /// Displacement along the axis from time 0 to `t` of a particle moving
    /// with the prescribed velocity at lateral position `x` (m): the integral
    /// of eq. (19).
    pub fn displacement(&self, x: [f64; 3], t: f64) -> f64 {
        self.speed * self.profile_at(x) * self.ramp_integral(t)
    }

    /// The inflow buffer `[lo, hi]` on the axis for support radius `support`.
    pub fn inflow_span(&self, support: f64) -> (f64, f64) {
        let p = self.inflow.position;
        (p, p + self.inflow.thickness * support)
    }

    /// The outflow buffer `[lo, hi]` on the axis for support radius `support`.
    pub fn outflow_span(&self, support: f64) -> (f64, f64) {
        let p = self.outflow.position;
        (p - self.outflow.thickness * support, p)
    }

    /// Length between the inflow and the outflow positions (m).
    pub fn length(&self) -> f64 {
        self.outflow.position - self.inflow.position
    }

    /// Check that the inflow buffer is full of fluid at t = 0: the emitter
    /// founds its lanes on the particles in the buffer at the end of the
    /// first step, so an empty or half-filled buffer would feed no or too
    /// few lanes. `blocks` are the fluid blocks' extents `(min, max)` along
    /// the flow axis; their union must cover the buffer `[lo, hi]` (to
    /// 1e-9 of the support). Errors are `(key, what was expected)`.
    pub fn validate_inflow_filled(
        &self,
        blocks: &[(f64, f64)],
        support: f64,
    ) -> Result<(), (String, String)> {
        let (lo, hi) = self.inflow_span(support);
        let tol = 1e-9 * support;
        let mut spans: Vec<(f64, f64)> = blocks.to_vec();
        spans.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut reach = lo;
        for (a, b) in spans {
            if a <= reach + tol && b > reach {
                reach = b;
            }
        }
        if reach + tol >= hi {
            return Ok(());
        }
        Err((
            "open-boundary.inflow".into(),
            format!(
                "expected the inflow buffer [{lo}, {hi}] on the {:?} axis to be filled with fluid at t = 0 (a [[fluid-block]] covering it; the emitter's lanes are the buffer's particles), but the fluid blocks cover it only up to {reach}",
                self.axis
            ),
        ))
    }

    /// Check the keys against a scene of dimension `dim`, domain `min`/`max`,
    /// periodic axes `periodic`, spacing `dx` and support `support`.
    /// Errors are `(key, what was expected)`.
    pub fn validate(
        &self,
        dim: usize,
        (min, max): (&[f64], &[f64]),
        periodic: &[bool],
        (_dx, support): (f64, f64),
    ) -> Result<(), (String, String)> {
        let e = |k: &str, m: String| Err((format!("open-boundary.{k}"), m));
        let a = self.axis.index();
        if a >= dim {
            return e("axis", format!("expected an axis of a {dim}D scene"));
        }
        if periodic.get(a).copied().unwrap_or(false) {
            return e(
                "axis",
                "the flow axis must not be periodic (domain.periodic)".into(),
            );
        }
        for (k, z) in [("inflow", &self.inflow), ("outflow", &self.outflow)] {
            if !z.position.is_finite() || z.position < min[a] || z.position > max[a] {
                return e(
                    &format!("{k}.position"),
                    format!(
                        "expected a coordinate inside the domain [{}, {}], found {}",
                        min[a], max[a], z.position
                    ),
                );
            }
            if !(z.thickness.is_finite() && z.thickness >= 1.0) {
                return e(
                    &format!("{k}.thickness"),
                    format!(
                        "expected at least 1 kernel radius (so no fluid particle sees a truncated kernel), found {}",
                        z.thickness
                    ),
                );
            }
        }
        let (_, in_hi) = self.inflow_span(support);
        let (out_lo, _) = self.outflow_span(support);
        if in_hi >= out_lo {
            return e(
                "outflow.position",
                format!("the buffers overlap: the inflow buffer ends at {in_hi}, the outflow buffer starts at {out_lo}"),
            );
        }
        if !(self.speed.is_finite() && self.speed > 0.0) {
            return e(
                "speed",
                format!("expected a positive speed, found {}", self.speed),
            );
        }
        if !(self.background_pressure.is_finite() && self.background_pressure >= 0.0) {
            return e(
                "background_pressure",
                format!(
                    "expected a pressure ≥ 0 (Pa), found {}",
                    self.background_pressure
                ),
            );
        }
        if let Some(t) = self.ramp {
            if !(t.is_finite() && t > 0.0) {
                return e("ramp", format!("expected a positive time, found {t}"));
            }
        }
        if let InflowProfile::Parabolic { across, lo, hi } = self.profile {
            let c = across.index();
            if c >= dim || c == a {
                return e(
                    "profile.across",
                    "expected an axis of the scene other than the flow axis".into(),
                );
            }
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return e("profile.hi", format!("expected lo < hi, found {lo}, {hi}"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inflow buffer [0, 0.2] (support 0.2, thickness 1) is full when
    /// the blocks' union covers it, also as two touching blocks; a block
    /// that starts downstream of the inflow, or a gap, is refused with the
    /// key `open-boundary.inflow`.
    #[test]
    fn an_unfilled_inflow_buffer_is_refused() {
        let o = ob(None);
        let s = 0.2;
        let (lo, _) = o.inflow_span(s);
        assert!(o.validate_inflow_filled(&[(lo, 3.0)], s).is_ok());
        assert!(o
            .validate_inflow_filled(&[(lo + 0.1, 3.0), (lo, lo + 0.1)], s)
            .is_ok());
        let e = o.validate_inflow_filled(&[(lo + 0.1, 3.0)], s).unwrap_err();
        assert_eq!(e.0, "open-boundary.inflow");
        assert!(e.1.contains("filled with fluid"), "{}", e.1);
        assert!(o
            .validate_inflow_filled(&[(lo, lo + 0.05), (lo + 0.1, 3.0)], s)
            .is_err());
        assert!(o.validate_inflow_filled(&[], s).is_err());
    }

    fn ob(ramp: Option<f64>) -> OpenBoundary {
        OpenBoundary {
            axis: Axis::X,
            inflow: Zone {
                position: 0.0,
                thickness: 1.0,
            },
            outflow: Zone {
                position: 2.0,
                thickness: 1.0,
            },
            speed: 1.5,
            profile: InflowProfile::Uniform,
            ramp,
            background_pressure: 0.0,
        }
    }

    /// The closed-form ∫₀ᵗ U against composite Simpson with 20 000 intervals
    /// (error ≈ (T/n)⁴ · max|r''''| ≈ 1e-16 · π⁴/T⁴, far below the tolerance
    /// 1e-13 that round-off of the sums allows), before, at and after the ramp.
    #[test]
    fn ramp_integral_is_exact() {
        for ramp in [None, Some(0.7)] {
            let o = ob(ramp);
            for t in [0.0, 0.1, 0.35, 0.7, 1.3] {
                let n = 20_000;
                let h = t / n as f64;
                let mut s = o.ramp_at(0.0) + o.ramp_at(t);
                for k in 1..n {
                    s += o.ramp_at(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
                }
                let simpson = s * h / 3.0;
                assert!(
                    (o.ramp_integral(t) - simpson).abs() < 1e-13,
                    "ramp {ramp:?}, t {t}: {} vs {simpson}",
                    o.ramp_integral(t)
                );
            }
        }
    }
}
