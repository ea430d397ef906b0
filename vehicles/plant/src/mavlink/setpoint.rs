//! What a vehicle is sent: the swarm's setpoint (world frame) as
//! `SET_POSITION_TARGET_LOCAL_NED` in `MAV_FRAME_LOCAL_NED`, or a hold where it is.
//!
//! The type mask says which fields the autopilot is to use. A `vehicle::Setpoint` carries
//! per world axis an optional position and velocity and an acceleration feed-forward that
//! is always there, so the mask follows from its `Option`s, axis by axis (world x is NED
//! east, world y NED north, world z NED down):
//! - `feedback = "reference"`: position, velocity and acceleration on every axis
//!   ([`MASK_REFERENCE`]);
//! - `feedback = "measured"`: acceleration alone on the formation's axes
//!   ([`MASK_MEASURED_3D`]); with `dim = 2` the held height keeps its z position and
//!   velocity (and its zero acceleration) while x and y fly the acceleration alone
//!   ([`MASK_MEASURED_2D`]). PX4 reads the mask axis by axis; ArduPilot Copter reads the
//!   position bits and the velocity bits all or nothing, so it takes this mixed mask as
//!   acceleration alone on every axis (its z acceleration 0: the height drifts with its
//!   estimate): fly ArduPilot vehicles with `feedback = "reference"` or `dim = 3`.
//!
//! Yaw is sent as 0 (north) on every setpoint and the yaw rate is ignored: the formation
//! does not steer the heading, the vehicles keep one, and the attitude flown is reported
//! back as it is. A hold is position alone ([`MASK_HOLD`]).
//!
//! Pure functions.

use mavlink::dialects::common::{
    MavFrame, PositionTargetTypemask as M, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use nalgebra::Vector3;
use vehicle::Setpoint;

use vehicle::frame::{vector_world_to_ned, world_to_ned};

/// The ignore bit of the position on each world axis (x east, y north, z up): world x
/// is NED y (east), world y NED x (north).
pub const IGNORE_POSITION: [M; 3] = [
    M::POSITION_TARGET_TYPEMASK_Y_IGNORE,
    M::POSITION_TARGET_TYPEMASK_X_IGNORE,
    M::POSITION_TARGET_TYPEMASK_Z_IGNORE,
];

/// The ignore bit of the velocity on each world axis (x east, y north, z up).
pub const IGNORE_VELOCITY: [M; 3] = [
    M::POSITION_TARGET_TYPEMASK_VY_IGNORE,
    M::POSITION_TARGET_TYPEMASK_VX_IGNORE,
    M::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
];

/// The acceleration on every axis ignored (a hold).
pub const IGNORE_ACCELERATION: M = M::POSITION_TARGET_TYPEMASK_AX_IGNORE
    .union(M::POSITION_TARGET_TYPEMASK_AY_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_AZ_IGNORE);

/// `feedback = "reference"`: position, velocity and acceleration on every axis, yaw;
/// only the yaw rate ignored (0x0800).
pub const MASK_REFERENCE: M = M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;

/// `feedback = "measured"` with `dim = 3`: acceleration alone, yaw (0x083F).
pub const MASK_MEASURED_3D: M = MASK_REFERENCE
    .union(M::POSITION_TARGET_TYPEMASK_X_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_Y_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_Z_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_VX_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_VY_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_VZ_IGNORE);

/// `feedback = "measured"` with `dim = 2`: acceleration alone on north and east, the
/// held height by its z position, velocity and (zero) acceleration, yaw (0x081B).
pub const MASK_MEASURED_2D: M = MASK_REFERENCE
    .union(M::POSITION_TARGET_TYPEMASK_X_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_Y_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_VX_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_VY_IGNORE);

/// A hold: position alone on every axis, yaw (0x09F8).
pub const MASK_HOLD: M = MASK_REFERENCE
    .union(M::POSITION_TARGET_TYPEMASK_VX_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_VY_IGNORE)
    .union(M::POSITION_TARGET_TYPEMASK_VZ_IGNORE)
    .union(IGNORE_ACCELERATION);

/// The MAVLink system and component a message is for: the vehicle's autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Addressee {
    /// its system id (from its heartbeat)
    pub system: u8,
    /// its component id (from its heartbeat; 1 for an autopilot)
    pub component: u8,
}

/// What a vehicle is to fly, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// the swarm's setpoint (or a take-off leg), with the fields its `Option`s give
    Track(Setpoint),
    /// hold this position (position alone)
    Hold(Vector3<f64>),
}

impl Target {
    /// A hold at `p`.
    pub fn hold(p: Vector3<f64>) -> Self {
        Target::Hold(p)
    }

    /// The setpoint as the record writes it (`vehicles.csv`): a hold is its position
    /// with no velocity and a zero acceleration.
    pub fn setpoint(&self) -> Setpoint {
        match self {
            Target::Track(sp) => *sp,
            Target::Hold(p) => Setpoint {
                p: [Some(p.x), Some(p.y), Some(p.z)],
                v: [None; 3],
                a: Vector3::zeros(),
                yaw: 0.0,
                yaw_rate: 0.0,
            },
        }
    }

    /// The position the vehicle is sent to on each world axis that has one.
    pub fn position(&self) -> [Option<f64>; 3] {
        match self {
            Target::Track(sp) => sp.p,
            Target::Hold(p) => [Some(p.x), Some(p.y), Some(p.z)],
        }
    }

    /// The type mask: each world axis's position and velocity ignored where the setpoint
    /// has none, the acceleration used (ignored for a hold), yaw used, yaw rate ignored.
    pub fn type_mask(&self) -> M {
        match self {
            Target::Hold(_) => MASK_HOLD,
            Target::Track(sp) => {
                let mut m = MASK_REFERENCE;
                for r in 0..3 {
                    if sp.p[r].is_none() {
                        m |= IGNORE_POSITION[r];
                    }
                    if sp.v[r].is_none() {
                        m |= IGNORE_VELOCITY[r];
                    }
                }
                m
            }
        }
    }

    /// `SET_POSITION_TARGET_LOCAL_NED` in `MAV_FRAME_LOCAL_NED` for the vehicle whose
    /// local origin sits at `origin` (world frame); ignored fields are 0, yaw 0.
    pub fn to_mavlink(
        &self,
        origin: &Vector3<f64>,
        to: Addressee,
        time_boot_ms: u32,
    ) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
        let sp = self.setpoint();
        // an ignored axis is sent as 0: fill the world vector with the origin's
        // coordinate there, so that it maps to 0 in NED
        let world_p = Vector3::from_fn(|r, _| sp.p[r].unwrap_or(origin[r]));
        let p = world_to_ned(&world_p, origin);
        let v = vector_world_to_ned(&Vector3::from_fn(|r, _| sp.v[r].unwrap_or(0.0)));
        let a = match self {
            Target::Hold(_) => Vector3::zeros(),
            Target::Track(sp) => vector_world_to_ned(&sp.a),
        };
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            vx: v.x as f32,
            vy: v.y as f32,
            vz: v.z as f32,
            afx: a.x as f32,
            afy: a.y as f32,
            afz: a.z as f32,
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: self.type_mask(),
            target_system: to.system,
            target_component: to.component,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TO: Addressee = Addressee {
        system: 3,
        component: 1,
    };

    #[test]
    fn the_named_masks_have_their_documented_bits() {
        assert_eq!(MASK_REFERENCE.bits(), 0x0800);
        assert_eq!(MASK_MEASURED_3D.bits(), 0x083F);
        assert_eq!(MASK_MEASURED_2D.bits(), 0x081B);
        assert_eq!(MASK_HOLD.bits(), 0x09F8);
    }

    #[test]
    fn a_reference_setpoint_sends_every_field_converted_to_ned() {
        let sp = Setpoint::full(
            Vector3::new(1.0, 2.0, 1.5),
            Vector3::new(0.1, 0.2, 0.3),
            Vector3::new(-0.5, 0.25, 0.125),
        );
        let origin = Vector3::new(0.5, -1.0, 0.25);
        let m = Target::Track(sp).to_mavlink(&origin, TO, 1234);
        assert_eq!(m.type_mask, MASK_REFERENCE);
        assert_eq!(m.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!((m.target_system, m.target_component), (3, 1));
        assert_eq!(m.time_boot_ms, 1234);
        // N = y - oy, E = x - ox, D = -(z - oz)
        assert_eq!((m.x, m.y, m.z), (3.0, 0.5, -1.25));
        assert_eq!((m.vx, m.vy, m.vz), (0.2, 0.1, -0.3));
        assert_eq!((m.afx, m.afy, m.afz), (0.25, -0.5, -0.125));
        assert_eq!((m.yaw, m.yaw_rate), (0.0, 0.0));
    }

    #[test]
    fn a_measured_setpoint_in_3d_sends_the_acceleration_alone() {
        let sp = Setpoint {
            p: [None; 3],
            v: [None; 3],
            a: Vector3::new(1.0, -2.0, 0.5),
            yaw: 0.0,
            yaw_rate: 0.0,
        };
        let m = Target::Track(sp).to_mavlink(&Vector3::new(4.0, 5.0, 6.0), TO, 0);
        assert_eq!(m.type_mask, MASK_MEASURED_3D);
        assert_eq!((m.x, m.y, m.z), (0.0, 0.0, 0.0));
        assert_eq!((m.vx, m.vy, m.vz), (0.0, 0.0, 0.0));
        assert_eq!((m.afx, m.afy, m.afz), (-2.0, 1.0, -0.5));
    }

    #[test]
    fn a_measured_setpoint_in_2d_holds_its_height_by_position_and_velocity() {
        // the fleet's setpoint for dim = 2, feedback = "measured", altitude 1.0
        let sp = Setpoint {
            p: [None, None, Some(1.0)],
            v: [None, None, Some(0.0)],
            a: Vector3::new(0.3, -0.4, 0.0),
            yaw: 0.0,
            yaw_rate: 0.0,
        };
        let m = Target::Track(sp).to_mavlink(&Vector3::zeros(), TO, 0);
        assert_eq!(m.type_mask, MASK_MEASURED_2D);
        assert_eq!((m.x, m.y, m.z), (0.0, 0.0, -1.0));
        assert_eq!((m.afx, m.afy, m.afz), (-0.4, 0.3, 0.0));
    }

    #[test]
    fn each_world_axis_sets_the_ignore_bit_of_its_ned_axis() {
        // world x missing: NED y (east) ignored, not NED x
        let mut sp = Setpoint::full(Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        sp.p[0] = None;
        sp.v[1] = None;
        let mask = Target::Track(sp).type_mask();
        assert_eq!(
            mask,
            MASK_REFERENCE
                | M::POSITION_TARGET_TYPEMASK_Y_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VX_IGNORE
        );
    }

    #[test]
    fn a_hold_is_position_alone_where_the_vehicle_is() {
        let origin = Vector3::new(1.0, 1.0, 0.0);
        let t = Target::hold(Vector3::new(2.0, 3.0, 1.0));
        let m = t.to_mavlink(&origin, TO, 0);
        assert_eq!(m.type_mask, MASK_HOLD);
        assert_eq!((m.x, m.y, m.z), (2.0, 1.0, -1.0));
        assert_eq!(
            (m.vx, m.vy, m.vz, m.afx, m.afy, m.afz),
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        );
        let rec = t.setpoint();
        assert_eq!(rec.p, [Some(2.0), Some(3.0), Some(1.0)]);
        assert_eq!(rec.v, [None; 3]);
    }
}
