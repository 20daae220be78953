//! The state of each rigid body at an output: pose, velocity, the fluid's
//! force (pressure and viscous parts) and torque, and the force coefficients
//! when the scene gives a reference speed and length. One definition for the
//! solver that writes it, the recorder (`/bodies`, JSON) and replay (CSV).

use crate::records::{f, FieldType, PackedField, WireRecord};
use crate::series::SeriesPublisher;
use crate::transport::Stream;
use crate::{kind, FrameHeader, WireError};
use core::mem::{offset_of, size_of};
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// MCAP topic of the body time series (one JSON [`BodyState`] per body and output).
pub const BODIES_TOPIC: &str = "/bodies";
/// MCAP topic of the body poses as `foxglove.PosesInFrame` (one message per
/// output, one pose per body, in the particles' frame), so Foxglove draws
/// each body where it is.
pub const BODY_POSES_TOPIC: &str = "/bodies/poses";

/// Pose of a body: where its reference point is and its rotation about z.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BodyPose {
    /// Reference point (m; z = 0 in 2D).
    pub position: [f64; 3],
    /// Rotation from the scene's orientation (rad, counter-clockwise about z).
    pub angle: f64,
}

/// Velocity of a body's reference point and its angular velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BodyVelocity {
    /// Linear velocity (m/s).
    pub linear: [f64; 3],
    /// Angular velocity about z (rad/s).
    pub angular: f64,
}

/// One body at one output.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BodyState {
    /// Index of the solid in the scene's `[[solid]]` list.
    pub id: u32,
    /// Simulation time (s).
    pub time: f64,
    /// Pose.
    pub pose: BodyPose,
    /// Velocity.
    pub velocity: BodyVelocity,
    /// Pressure force of the fluid on the body (N; per unit depth in 2D).
    pub force_pressure: [f64; 3],
    /// Viscous force of the fluid on the body.
    pub force_viscous: [f64; 3],
    /// Torque about the reference point (N·m; the 2D torque is the z entry).
    pub torque: [f64; 3],
    /// Drag coefficient F·e / (½ ρ0 U² L^(D−1)), e the flow direction.
    pub cd: Option<f64>,
    /// Lift coefficient along ẑ × e.
    pub cl: Option<f64>,
}

/// The CSV header of [`BodyState::csv_row`].
pub const BODY_CSV_HEADER: &str = "id,time,x,y,z,angle,u,v,w,omega,fp_x,fp_y,fp_z,fv_x,fv_y,fv_z,torque_x,torque_y,torque_z,cd,cl";

impl BodyState {
    /// One CSV row (columns of [`BODY_CSV_HEADER`]; absent coefficients are empty).
    pub fn csv_row(&self) -> String {
        let mut cols = vec![self.id.to_string(), format!("{:e}", self.time)];
        let p = &self.pose;
        let v = &self.velocity;
        let mut num = |x: f64| cols.push(format!("{x:e}"));
        p.position.iter().for_each(|x| num(*x));
        num(p.angle);
        v.linear.iter().for_each(|x| num(*x));
        num(v.angular);
        for a in [&self.force_pressure, &self.force_viscous, &self.torque] {
            a.iter().for_each(|x| num(*x));
        }
        for c in [self.cd, self.cl] {
            cols.push(c.map(|x| format!("{x:e}")).unwrap_or_default());
        }
        cols.join(",")
    }
}

/// One body at one output as it travels on [`Stream::Bodies`]: the fields of
/// [`BodyState`], flat, with NaN for an absent coefficient. 168 bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sph_lcs::BodyRecord/1")]
#[repr(C)]
pub struct BodyRecord {
    /// Simulation time (s).
    pub time: f64,
    /// Reference point (m).
    pub position: [f64; 3],
    /// Rotation about z (rad).
    pub angle: f64,
    /// Linear velocity (m/s).
    pub linear: [f64; 3],
    /// Angular velocity about z (rad/s).
    pub angular: f64,
    /// Pressure force.
    pub force_pressure: [f64; 3],
    /// Viscous force.
    pub force_viscous: [f64; 3],
    /// Torque about the reference point.
    pub torque: [f64; 3],
    /// Drag coefficient (NaN: none).
    pub cd: f64,
    /// Lift coefficient (NaN: none).
    pub cl: f64,
    /// Index of the solid in the scene.
    pub id: u32,
    /// Padding, always 0.
    pub reserved: u32,
}

impl WireRecord for BodyRecord {
    const STRIDE: usize = size_of::<BodyRecord>();
    const FIELDS: &'static [PackedField] = &[
        f("x", offset_of!(BodyRecord, position), FieldType::F64),
        f("y", offset_of!(BodyRecord, position) + 8, FieldType::F64),
        f("z", offset_of!(BodyRecord, position) + 16, FieldType::F64),
        f("angle", offset_of!(BodyRecord, angle), FieldType::F64),
        f("id", offset_of!(BodyRecord, id), FieldType::U32),
    ];
}

fn opt(x: f64) -> Option<f64> {
    (!x.is_nan()).then_some(x)
}

impl From<&BodyState> for BodyRecord {
    fn from(s: &BodyState) -> Self {
        Self {
            time: s.time,
            position: s.pose.position,
            angle: s.pose.angle,
            linear: s.velocity.linear,
            angular: s.velocity.angular,
            force_pressure: s.force_pressure,
            force_viscous: s.force_viscous,
            torque: s.torque,
            cd: s.cd.unwrap_or(f64::NAN),
            cl: s.cl.unwrap_or(f64::NAN),
            id: s.id,
            reserved: 0,
        }
    }
}

impl From<&BodyRecord> for BodyState {
    fn from(r: &BodyRecord) -> Self {
        Self {
            id: r.id,
            time: r.time,
            pose: BodyPose {
                position: r.position,
                angle: r.angle,
            },
            velocity: BodyVelocity {
                linear: r.linear,
                angular: r.angular,
            },
            force_pressure: r.force_pressure,
            force_viscous: r.force_viscous,
            torque: r.torque,
            cd: opt(r.cd),
            cl: opt(r.cl),
        }
    }
}

impl BodyPose {
    /// The rotation as a unit quaternion `[x, y, z, w]` (about z).
    pub fn quaternion(&self) -> [f64; 4] {
        let (s, c) = (0.5 * self.angle).sin_cos();
        [0.0, 0.0, s, c]
    }
}

/// Publishes the body states of each output on [`Stream::Bodies`] (lossless,
/// with the ready handshake, like the particle frames).
#[derive(Debug)]
pub struct BodyPublisher(SeriesPublisher<BodyRecord>);

impl BodyPublisher {
    /// Create the publisher on the solver's node name `solver-bodies` and
    /// block until `expected` subscribers are ready.
    pub fn create(
        prefix: &str,
        expected: usize,
        run_id: u64,
        scene_hash: u64,
        dim: u32,
        timeout: Duration,
    ) -> Result<Self, WireError> {
        let base = FrameHeader {
            run_id,
            scene_hash,
            dim,
            kind: kind::BODIES,
            ..FrameHeader::default()
        };
        SeriesPublisher::create(
            prefix,
            "solver-bodies",
            Stream::Bodies,
            expected,
            base,
            timeout,
        )
        .map(Self)
    }

    /// Publish the states of output `index` (step `step`).
    pub fn publish(
        &mut self,
        index: u64,
        step: u64,
        states: &[BodyState],
    ) -> Result<(), WireError> {
        let time = states.first().map(|s| s.time).unwrap_or(0.0);
        self.0.publish((index, step, time), states.len(), |i| {
            BodyRecord::from(&states[i])
        })
    }

    /// Send the end marker (idempotent; [`crate::HEADER_ABORTED`] after a
    /// failure or when `aborted`).
    pub fn end(&mut self, aborted: bool) -> Result<(), WireError> {
        self.0.end(aborted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_and_csv_columns() {
        let s = BodyState {
            id: 2,
            time: 0.5,
            pose: BodyPose {
                position: [1.0, 2.0, 0.0],
                angle: 0.1,
            },
            cd: Some(2.0),
            ..Default::default()
        };
        let j = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<BodyState>(&j).unwrap(), s);
        let row = s.csv_row();
        assert_eq!(
            row.split(',').count(),
            BODY_CSV_HEADER.split(',').count(),
            "{row}"
        );
        assert!(row.ends_with("2e0,"), "{row}");
        let r = BodyRecord::from(&s);
        assert_eq!(size_of::<BodyRecord>(), 168);
        assert_eq!(BodyState::from(&r), s);
    }
}
