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
/// MCAP topic of the body shapes as `foxglove.SceneUpdate` (one message per
/// output, one entity per body: a cube, a sphere or a 2D outline at the
/// body's pose), so Foxglove's 3D panel draws each body as it is.
pub const BODY_SCENE_TOPIC: &str = "/bodies/scene";

/// Pose of a body: where its reference point is and how it is turned.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyPose {
    /// Reference point (m; z = 0 in 2D).
    pub position: [f64; 3],
    /// Rotation about z from the scene's orientation (rad, counter-clockwise).
    /// 2D: the body's angle (not wrapped; `2·atan2(q_z, q_w)` of
    /// [`Self::orientation`] up to whole turns). 3D: the twist about z of
    /// the orientation, `2·atan2(q_z, q_w)` in (−2π, 2π] (the whole rotation
    /// when the body turns about z only).
    pub angle: f64,
    /// Rotation from the scene's orientation as a unit quaternion
    /// `[x, y, z, w]` (2D: `[0, 0, sin θ/2, cos θ/2]`). Added in body state
    /// layout 2 ([`BODY_STATE_LAYOUT`]).
    pub orientation: [f64; 4],
}

impl Default for BodyPose {
    fn default() -> Self {
        Self {
            position: [0.0; 3],
            angle: 0.0,
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

/// Velocity of a body's reference point and its angular velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BodyVelocity {
    /// Linear velocity (m/s).
    pub linear: [f64; 3],
    /// Angular velocity about z (rad/s; the z entry of
    /// [`Self::angular_velocity`]).
    pub angular: f64,
    /// Angular velocity vector in the scene frame (rad/s; 2D: `[0, 0, ω]`).
    /// Added in body state layout 2.
    pub angular_velocity: [f64; 3],
}

impl BodyPose {
    /// A 2D pose: `position` turned by `angle` about z.
    pub fn planar(position: [f64; 3], angle: f64) -> Self {
        let (s, c) = (0.5 * angle).sin_cos();
        Self {
            position,
            angle,
            orientation: [0.0, 0.0, s, c],
        }
    }

    /// A 3D pose: `position` turned by the unit quaternion `q` (`[x, y, z,
    /// w]`); [`Self::angle`] is its twist about z.
    pub fn spatial(position: [f64; 3], q: [f64; 4]) -> Self {
        Self {
            position,
            angle: 2.0 * q[2].atan2(q[3]),
            orientation: q,
        }
    }
}

impl BodyVelocity {
    /// A 2D velocity: `linear` and ω about z.
    pub fn planar(linear: [f64; 3], omega: f64) -> Self {
        Self {
            linear,
            angular: omega,
            angular_velocity: [0.0, 0.0, omega],
        }
    }

    /// A 3D velocity: `linear` and the angular velocity vector `omega`.
    pub fn spatial(linear: [f64; 3], omega: [f64; 3]) -> Self {
        Self {
            linear,
            angular: omega[2],
            angular_velocity: omega,
        }
    }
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

/// The layout of the `/bodies` JSON states (and of [`BodyRecord`]): 1 had
/// one angle about z only (a 3D body was recorded unturned), 2 adds the
/// orientation quaternion and the angular velocity vector. Written in the
/// `/bodies` channel metadata as `body_state_layout`.
pub const BODY_STATE_LAYOUT: u32 = 2;

/// The CSV header of [`BodyState::csv_row`] (layout 2 appends the
/// orientation quaternion and the angular velocity vector to layout 1's
/// columns, so earlier columns keep their place).
pub const BODY_CSV_HEADER: &str = "id,time,x,y,z,angle,u,v,w,omega,fp_x,fp_y,fp_z,fv_x,fv_y,fv_z,torque_x,torque_y,torque_z,cd,cl,qx,qy,qz,qw,wx,wy,wz";

/// Why a recorded `/bodies` message could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BodyStateReadError {
    /// Not a body state of any layout.
    #[error("not a body state: {0}")]
    Json(#[from] serde_json::Error),
    /// A layout-1 state of a 3D run: its orientation was not recorded.
    #[error(
        "a body state of layout 1 (recorded before 3D orientations were): body {id} at t = {time} \
         of this 3D run has no recorded orientation (layout 1 wrote angle 0 for a turned 3D \
         body); re-record the run to read its body poses"
    )]
    NoOrientation3d {
        /// The body.
        id: u32,
        /// Its time.
        time: f64,
    },
}

/// A layout-1 `/bodies` state (no orientation quaternion, no angular
/// velocity vector).
#[derive(Deserialize)]
struct BodyStateV1 {
    id: u32,
    time: f64,
    pose: PoseV1,
    velocity: VelocityV1,
    force_pressure: [f64; 3],
    force_viscous: [f64; 3],
    torque: [f64; 3],
    cd: Option<f64>,
    cl: Option<f64>,
}

#[derive(Deserialize)]
struct PoseV1 {
    position: [f64; 3],
    angle: f64,
}

#[derive(Deserialize)]
struct VelocityV1 {
    linear: [f64; 3],
    angular: f64,
}

impl BodyState {
    /// Read one recorded `/bodies` JSON message of a `dim`-dimensional run
    /// (the channel's `dim` metadata; 0 when unknown). A layout-2 state is
    /// read as it is; a layout-1 state of a 2D run gets its orientation and
    /// angular velocity vector from its angle and ω (exactly what layout 2
    /// writes for it); a layout-1 state of any other run is refused
    /// ([`BodyStateReadError::NoOrientation3d`]) rather than read as unturned.
    pub fn from_json(data: &[u8], dim: u32) -> Result<Self, BodyStateReadError> {
        let err = match serde_json::from_slice::<BodyState>(data) {
            Ok(s) => return Ok(s),
            Err(e) => e,
        };
        let Ok(v1) = serde_json::from_slice::<BodyStateV1>(data) else {
            return Err(err.into());
        };
        if dim != 2 {
            return Err(BodyStateReadError::NoOrientation3d {
                id: v1.id,
                time: v1.time,
            });
        }
        Ok(BodyState {
            id: v1.id,
            time: v1.time,
            pose: BodyPose::planar(v1.pose.position, v1.pose.angle),
            velocity: BodyVelocity::planar(v1.velocity.linear, v1.velocity.angular),
            force_pressure: v1.force_pressure,
            force_viscous: v1.force_viscous,
            torque: v1.torque,
            cd: v1.cd,
            cl: v1.cl,
        })
    }

    /// One CSV row (columns of [`BODY_CSV_HEADER`]; absent coefficients are empty).
    pub fn csv_row(&self) -> String {
        let mut cols = vec![self.id.to_string(), format!("{:e}", self.time)];
        let p = &self.pose;
        let v = &self.velocity;
        let num = |cols: &mut Vec<String>, x: f64| cols.push(format!("{x:e}"));
        p.position.iter().for_each(|x| num(&mut cols, *x));
        num(&mut cols, p.angle);
        v.linear.iter().for_each(|x| num(&mut cols, *x));
        num(&mut cols, v.angular);
        for a in [&self.force_pressure, &self.force_viscous, &self.torque] {
            a.iter().for_each(|x| num(&mut cols, *x));
        }
        for c in [self.cd, self.cl] {
            cols.push(c.map(|x| format!("{x:e}")).unwrap_or_default());
        }
        p.orientation.iter().for_each(|x| num(&mut cols, *x));
        v.angular_velocity.iter().for_each(|x| num(&mut cols, *x));
        cols.join(",")
    }
}

/// One body at one output as it travels on [`Stream::Bodies`]: the fields of
/// [`BodyState`], flat, with NaN for an absent coefficient. 224 bytes
/// (layout 2, [`BODY_STATE_LAYOUT`]; the type name carries the layout, so a
/// subscriber of another layout does not connect).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sph_lcs::BodyRecord/2")]
#[repr(C)]
pub struct BodyRecord {
    /// Simulation time (s).
    pub time: f64,
    /// Reference point (m).
    pub position: [f64; 3],
    /// Rotation about z (rad; [`BodyPose::angle`]).
    pub angle: f64,
    /// Rotation as a unit quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// Linear velocity (m/s).
    pub linear: [f64; 3],
    /// Angular velocity about z (rad/s).
    pub angular: f64,
    /// Angular velocity vector (rad/s).
    pub angular_velocity: [f64; 3],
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
        f("qx", offset_of!(BodyRecord, orientation), FieldType::F64),
        f(
            "qy",
            offset_of!(BodyRecord, orientation) + 8,
            FieldType::F64,
        ),
        f(
            "qz",
            offset_of!(BodyRecord, orientation) + 16,
            FieldType::F64,
        ),
        f(
            "qw",
            offset_of!(BodyRecord, orientation) + 24,
            FieldType::F64,
        ),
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
            orientation: s.pose.orientation,
            linear: s.velocity.linear,
            angular: s.velocity.angular,
            angular_velocity: s.velocity.angular_velocity,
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
                orientation: r.orientation,
            },
            velocity: BodyVelocity {
                linear: r.linear,
                angular: r.angular,
                angular_velocity: r.angular_velocity,
            },
            force_pressure: r.force_pressure,
            force_viscous: r.force_viscous,
            torque: r.torque,
            cd: opt(r.cd),
            cl: opt(r.cl),
        }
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
            pose: BodyPose::planar([1.0, 2.0, 0.0], 0.1),
            velocity: BodyVelocity::planar([0.0; 3], -0.25),
            cd: Some(2.0),
            ..Default::default()
        };
        let j = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<BodyState>(&j).unwrap(), s);
        assert_eq!(BodyState::from_json(j.as_bytes(), 3).unwrap(), s);
        let row = s.csv_row();
        let cols: Vec<&str> = row.split(',').collect();
        assert_eq!(cols.len(), BODY_CSV_HEADER.split(',').count(), "{row}");
        assert_eq!(cols[20], "", "cl absent: {row}");
        assert_eq!(cols[19], "2e0", "{row}");
        // The 2D angle is 2·atan2(q_z, q_w) (round-off of sin/cos/atan2).
        let q = s.pose.orientation;
        assert!((2.0 * q[2].atan2(q[3]) - 0.1).abs() < 1e-16, "{q:?}");
        assert_eq!(cols[24].parse::<f64>().unwrap(), q[3]);
        assert_eq!(cols[27].parse::<f64>().unwrap(), -0.25);
        let r = BodyRecord::from(&s);
        assert_eq!(size_of::<BodyRecord>(), 224);
        assert_eq!(BodyState::from(&r), s);
        // A 3D orientation: the record and the JSON carry it unchanged.
        let (a, b) = (0.3f64, 0.7f64);
        let n = (a * a + b * b + 0.01 + 0.81).sqrt();
        let q = [a / n, b / n, 0.1 / n, 0.9 / n];
        let t = BodyState {
            pose: BodyPose::spatial([0.1, 0.2, 0.3], q),
            velocity: BodyVelocity::spatial([0.0; 3], [1.0, -2.0, 3.0]),
            ..s.clone()
        };
        assert_eq!(BodyState::from(&BodyRecord::from(&t)), t);
        let j = serde_json::to_string(&t).unwrap();
        assert_eq!(BodyState::from_json(j.as_bytes(), 3).unwrap(), t);
        assert_eq!(t.velocity.angular, 3.0);
    }

    /// A layout-1 message (as recorded before orientations were): read in
    /// 2D with the orientation its angle implies, refused in 3D.
    #[test]
    fn layout_1_states_read_in_2d_and_are_refused_in_3d() {
        let old = br#"{"id":1,"time":0.25,"pose":{"position":[1.0,0.5,0.0],"angle":0.5},"velocity":{"linear":[0.0,0.0,0.0],"angular":2.0},"force_pressure":[1.0,2.0,0.0],"force_viscous":[0.0,0.0,0.0],"torque":[0.0,0.0,0.1],"cd":null,"cl":null}"#;
        assert!(serde_json::from_slice::<BodyState>(old).is_err());
        let s = BodyState::from_json(old, 2).expect("a 2D layout-1 state");
        assert_eq!(s.pose, BodyPose::planar([1.0, 0.5, 0.0], 0.5));
        assert_eq!(s.velocity.angular_velocity, [0.0, 0.0, 2.0]);
        assert_eq!(s.force_pressure, [1.0, 2.0, 0.0]);
        for dim in [3, 0] {
            let e = BodyState::from_json(old, dim).expect_err("3D layout 1");
            assert!(
                matches!(e, BodyStateReadError::NoOrientation3d { id: 1, .. }),
                "{e}"
            );
            assert!(e.to_string().contains("re-record"), "{e}");
        }
        assert!(matches!(
            BodyState::from_json(b"{\"id\":1}", 2),
            Err(BodyStateReadError::Json(_))
        ));
    }
}
