//! The state of each rigid body at an output: pose, velocity, the fluid's
//! force (pressure and viscous parts) and torque, and the force coefficients
//! when the scene gives a reference speed and length. One definition for the
//! solver that writes it, the recorder (`/bodies`, JSON) and replay (CSV).

use serde::{Deserialize, Serialize};

/// MCAP topic of the body time series.
pub const BODIES_TOPIC: &str = "/bodies";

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
    }
}
