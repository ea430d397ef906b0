//! A simulated MAVLink vehicle: the quadrotor of `model = "quadrotor"` (its `[vehicle]`
//! table: parameters, substeps) under its onboard SE3 controller, which flies what its
//! [`Autopilot`] says. Pure: the shell feeds it messages and sends what it answers.

use mavlink::dialects::common::MavMessage;
use nalgebra::{Vector3, Vector4};
use topology::VehicleSpec;
use vehicle::{Quadrotor, Se3Control, State, VehicleError};

use super::autopilot::{Autopilot, Control, Firmware, Params};
use vehicle::frame::{self as frames, Geodetic, LocalFrame};

/// The physics step (s): 1 kHz, each step `[vehicle] substeps` RK4 steps.
pub const PHYSICS_DT: f64 = 0.001;

/// The rotors' idle speed, armed on the ground, as a fraction of hover: they spin (PX4's
/// idle throttle, ArduCopter's `MOT_SPIN_ARM`) with a tenth of the weight's thrust or less,
/// which does not lift the vehicle.
pub const IDLE_FRACTION: f64 = 0.3;

/// What every simulated vehicle of a swarm shares: the model, its controller, the step.
#[derive(Debug, Clone)]
pub struct Physics {
    model: Quadrotor,
    control: Se3Control,
    substeps: u32,
    idle: f64,
    /// the take-off's climb rate of the `[vehicle]` table, for the autopilots' parameters
    pub takeoff_speed: Option<f64>,
}

impl Physics {
    /// The physics of `spec` (the graph file's `[vehicle]` table).
    pub fn new(spec: &VehicleSpec) -> Result<Self, VehicleError> {
        Ok(Self {
            model: Quadrotor::new(spec.params.clone())?,
            control: Se3Control::new(&spec.params)?,
            substeps: spec.substeps.max(1),
            idle: IDLE_FRACTION * spec.params.hover_rotor_speed(),
            takeoff_speed: spec.takeoff_speed,
        })
    }

    /// The model flown.
    pub fn model(&self) -> &Quadrotor {
        &self.model
    }
}

/// One simulated vehicle: its true state and its autopilot.
#[derive(Debug, Clone)]
pub struct SimVehicle {
    /// the agent it stands for (0 = the leader)
    pub agent: usize,
    /// the true state, world frame
    pub state: State,
    /// its autopilot
    pub autopilot: Autopilot,
    /// what the controller did in the last step
    pub control: Control,
}

impl SimVehicle {
    /// Agent `agent`'s vehicle, standing on the ground at world `(x, y, 0)`, level, facing
    /// north (NED yaw 0, the yaw the swarm's setpoints ask for), rotors stopped, disarmed;
    /// system id `agent + 1`.
    pub fn new(
        agent: usize,
        xy: [f64; 2],
        firmware: Firmware,
        origin: Vector3<f64>,
        geo: Geodetic,
        physics: &Physics,
    ) -> Self {
        let mut state = State::level(Vector3::new(xy[0], xy[1], 0.0), 0.0);
        state.q = frames::level(std::f64::consts::FRAC_PI_2);
        let sysid = u8::try_from(agent + 1).unwrap_or(u8::MAX);
        let autopilot = Autopilot::new(
            firmware,
            sysid,
            LocalFrame { origin },
            geo,
            Params::with_takeoff_speed(physics.takeoff_speed),
            &state,
        );
        Self {
            agent,
            state,
            autopilot,
            control: Control::Off,
        }
    }

    /// A message from the ground at time `t`; the answers go to `out`.
    pub fn receive(&mut self, t: f64, msg: &MavMessage, out: &mut Vec<MavMessage>) {
        self.autopilot.receive(t, msg, out);
    }

    /// One physics step from time `t` to `t + PHYSICS_DT`: the autopilot's update (its
    /// telemetry into `out`), the controller, the model. A state that stops being finite
    /// is put back on the ground below where it was, disarmed-like (rotors stopped), and
    /// `false` returned, so that one bad setpoint does not take the process down.
    pub fn step(&mut self, t: f64, physics: &Physics, out: &mut Vec<MavMessage>) -> bool {
        let on_ground = physics.model.on_ground(&self.state);
        self.control = self.autopilot.update(t, &self.state, on_ground, out);
        let eta_c = match &self.control {
            Control::Off => Vector4::zeros(),
            Control::Idle => Vector4::repeat(physics.idle),
            Control::Fly(sp) => physics.control.update(&self.state, sp).eta_c,
        };
        let next = physics
            .model
            .step(&self.state, &eta_c, PHYSICS_DT, physics.substeps);
        if next.is_finite() {
            self.state = next;
            true
        } else {
            let mut s = State::level(Vector3::new(self.state.p.x, self.state.p.y, 0.0), 0.0);
            s.q = frames::level(std::f64::consts::FRAC_PI_2);
            self.state = s;
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mavlink::Mode;
    use mavlink::dialects::common::*;
    use topology::Feedback;

    fn physics() -> Physics {
        Physics::new(&VehicleSpec {
            params_name: "crazyflie".into(),
            params: vehicle::Params::crazyflie(),
            overridden: Vec::new(),
            feedback: Feedback::Reference,
            altitude: Some(1.0),
            substeps: 1,
            takeoff_speed: Some(0.5),
        })
        .unwrap()
    }

    /// A vehicle flown in simulated time, 1 ms a step, messages sent in between.
    struct Flight {
        v: SimVehicle,
        physics: Physics,
        k: u64,
        /// everything the vehicle sent
        sent: Vec<MavMessage>,
    }

    impl Flight {
        fn new(firmware: Firmware) -> Self {
            let physics = physics();
            let v = SimVehicle::new(
                1,
                [1.0, 2.0],
                firmware,
                Vector3::new(0.5, 0.0, 0.0),
                Geodetic::default(),
                &physics,
            );
            Self {
                v,
                physics,
                k: 0,
                sent: Vec::new(),
            }
        }

        fn t(&self) -> f64 {
            self.k as f64 * PHYSICS_DT
        }

        /// Steps to time `until`, calling `each` at every step first (it may send).
        fn fly_to(
            &mut self,
            until: f64,
            mut each: impl FnMut(f64, &mut SimVehicle, &mut Vec<MavMessage>),
        ) {
            while self.t() < until - 1e-9 {
                let t = self.t();
                each(t, &mut self.v, &mut self.sent);
                assert!(
                    self.v.step(t, &self.physics, &mut self.sent),
                    "diverged at {t}"
                );
                self.k += 1;
            }
        }

        fn send(&mut self, msg: MavMessage) -> Vec<MavMessage> {
            let mut out = Vec::new();
            self.v.receive(self.t(), &msg, &mut out);
            out
        }

        fn command(&mut self, command: MavCmd, p: [f32; 7]) -> MavResult {
            let out = self.send(long(command, p));
            match &out[0] {
                MavMessage::COMMAND_ACK(a) => a.result,
                other => panic!("{other:?}"),
            }
        }

        fn set_mode(&mut self, custom: [f32; 2]) -> MavResult {
            self.command(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, custom[0], custom[1], 0.0, 0.0, 0.0, 0.0],
            )
        }
    }

    fn long(command: MavCmd, p: [f32; 7]) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: 2,
            target_component: 1,
            confirmation: 0,
        })
    }

    const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

    fn setpoint(
        mask: PositionTargetTypemask,
        ned: [f32; 3],
        vel: [f32; 3],
        acc: [f32; 3],
    ) -> MavMessage {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: 0,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            vx: vel[0],
            vy: vel[1],
            vz: vel[2],
            afx: acc[0],
            afy: acc[1],
            afz: acc[2],
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: mask,
            target_system: 2,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        })
    }

    /// The swarm's reference mask: position, velocity and acceleration, yaw, no yaw rate.
    fn full(ned: [f32; 3]) -> MavMessage {
        setpoint(
            PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            ned,
            [0.0; 3],
            [0.0; 3],
        )
    }

    /// Position and yaw alone.
    fn position(ned: [f32; 3]) -> MavMessage {
        use PositionTargetTypemask as T;
        let mask = T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        setpoint(mask, ned, [0.0; 3], [0.0; 3])
    }

    /// Every 50 ms (20 Hz, MAVSDK's offboard rate) from `from`.
    fn every_50ms(t: f64, from: f64) -> bool {
        t >= from && (((t - from) * 1000.0).round() as u64).is_multiple_of(50)
    }

    fn near(v: &SimVehicle, p: Vector3<f64>, tol: f64) -> bool {
        (v.state.p - p).norm() < tol && v.state.v.norm() < tol
    }

    #[test]
    fn a_px4_vehicle_takes_off_by_offboard_setpoints_flies_to_one_and_lands_and_disarms() {
        let mut f = Flight::new(Firmware::Px4);
        // world (1.5, 2.5, 1.0) with the origin at (0.5, 0, 0): N 2.5, E 1.0, D -1.0
        let goal = Vector3::new(1.5, 2.5, 1.0);
        // as MAVSDK's set_position_ned sends it: position and yaw alone
        let sp = position([2.5, 1.0, -1.0]);
        f.fly_to(1.0, |_, _, _| {});
        assert!(f.v.autopilot.landed() && !f.v.autopilot.armed());
        assert_eq!(f.v.state.p, Vector3::new(1.0, 2.0, 0.0));
        f.send(sp.clone());
        assert_eq!(
            f.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(f.set_mode([6.0, 0.0]), MavResult::MAV_RESULT_ACCEPTED);
        let stream = |t: f64, v: &mut SimVehicle, out: &mut Vec<MavMessage>| {
            if every_50ms(t, 1.0) {
                v.receive(t, &sp, out);
            }
        };
        f.fly_to(7.0, stream);
        assert!(near(&f.v, goal, 0.02), "{:?}", f.v.state);
        assert!(!f.v.autopilot.landed());
        assert!(f.v.state.tilt_deg() < 1.0);
        assert_eq!(
            f.command(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(f.v.autopilot.mode(), Mode::Px4Land);
        // 1 m at 0.7 m/s, the land detector's 1 s, COM_DISARM_LAND's 2 s
        f.fly_to(9.5, stream);
        assert!(f.v.autopilot.armed(), "not before COM_DISARM_LAND");
        f.fly_to(13.0, stream);
        assert!(!f.v.autopilot.armed() && f.v.autopilot.landed());
        assert_eq!(f.v.state.p.z, 0.0);
        assert!(
            (f.v.state.p.xy() - goal.xy()).norm() < 0.03,
            "landed where it was"
        );
        assert_eq!(f.v.control, Control::Off);
        // it said so along the way
        let landed: Vec<_> = f
            .sent
            .iter()
            .filter_map(|m| match m {
                MavMessage::EXTENDED_SYS_STATE(e) => Some(e.landed_state),
                _ => None,
            })
            .collect();
        for s in [
            MavLandedState::MAV_LANDED_STATE_IN_AIR,
            MavLandedState::MAV_LANDED_STATE_LANDING,
        ] {
            assert!(landed.contains(&s), "{s:?}");
        }
        assert_eq!(
            landed.last(),
            Some(&MavLandedState::MAV_LANDED_STATE_ON_GROUND)
        );
    }

    #[test]
    fn a_px4_vehicle_that_loses_its_setpoints_holds_where_it_is() {
        let mut f = Flight::new(Firmware::Px4);
        let sp = full([2.0, 0.5, -1.0]);
        f.fly_to(1.0, |_, _, _| {});
        f.send(sp.clone());
        f.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        f.set_mode([6.0, 0.0]);
        f.fly_to(6.0, |t, v, out| {
            if every_50ms(t, 1.0) {
                v.receive(t, &sp, out);
            }
        });
        let there = f.v.state.p;
        f.fly_to(7.1, |_, _, _| {});
        assert_eq!(f.v.autopilot.mode(), Mode::Px4Hold);
        f.fly_to(10.0, |_, _, _| {});
        assert!(near(&f.v, there, 0.03), "{:?} vs {there:?}", f.v.state);
        assert!(f.v.autopilot.armed());
    }

    #[test]
    fn an_acceleration_only_axis_flies_the_acceleration() {
        let mut f = Flight::new(Firmware::Px4);
        let hover = full([2.0, 0.5, -1.0]);
        f.fly_to(1.0, |_, _, _| {});
        f.send(hover.clone());
        f.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        f.set_mode([6.0, 0.0]);
        f.fly_to(6.0, |t, v, out| {
            if every_50ms(t, 1.0) {
                v.receive(t, &hover, out);
            }
        });
        // the measured feedback mode: x, y acceleration alone (0.5 m/s^2 east), z held
        use PositionTargetTypemask as T;
        let mask = T::POSITION_TARGET_TYPEMASK_X_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        let push = setpoint(mask, [0.0, 0.0, -1.0], [0.0; 3], [0.0, 0.5, 0.0]);
        let mut vx = [0.0; 2];
        for (n, until) in [6.5, 7.5].into_iter().enumerate() {
            f.fly_to(until, |t, v, out| {
                if every_50ms(t, 6.0) {
                    v.receive(t, &push, out);
                }
            });
            vx[n] = f.v.state.v.x;
        }
        // past the attitude's lag, east speed grows at 0.5 m/s^2 less the rotors' drag
        // (4 k_d eta_hover v / m at the window's mean speed); north and up hold still
        let p = vehicle::Params::crazyflie();
        let drag = 4.0 * p.k_d * p.hover_rotor_speed() * (vx[0] + vx[1]) / 2.0 / p.mass;
        assert!(
            (vx[1] - vx[0] - (0.5 - drag)).abs() < 0.02,
            "{vx:?} drag {drag}"
        );
        assert!(
            f.v.state.v.y.abs() < 0.02 && (f.v.state.p.z - 1.0).abs() < 0.02,
            "{:?}",
            f.v.state
        );
    }

    #[test]
    fn an_ardupilot_vehicle_takes_off_in_guided_flies_a_target_and_lands_and_disarms() {
        let mut f = Flight::new(Firmware::ArduCopter);
        f.fly_to(1.0, |_, _, _| {});
        // STABILIZE at boot: GUIDED, arm, take off to 1 m above home
        assert_eq!(f.set_mode([4.0, 0.0]), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(
            f.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let takeoff = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(
            f.command(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff),
            MavResult::MAV_RESULT_ACCEPTED
        );
        // 1 m at takeoff_speed (0.5 m/s: WPNAV_SPEED_UP = 50 cm/s)
        f.fly_to(5.0, |_, _, _| {});
        assert!(
            near(&f.v, Vector3::new(1.0, 2.0, 1.0), 0.05),
            "{:?}",
            f.v.state
        );
        let goal = Vector3::new(1.5, 2.5, 1.2);
        let sp = full([2.5, 1.0, -1.2]);
        f.fly_to(10.0, |t, v, out| {
            if every_50ms(t, 5.0) {
                v.receive(t, &sp, out);
            }
        });
        assert!(near(&f.v, goal, 0.02), "{:?}", f.v.state);
        assert_eq!(
            f.command(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(f.v.autopilot.mode(), Mode::CopterLand);
        // 1.2 m at LAND_SPEED 0.5 m/s, then the land detector's second: disarmed on landing
        f.fly_to(14.5, |_, _, _| {});
        assert!(
            !f.v.autopilot.armed() && f.v.autopilot.landed(),
            "{:?}",
            f.v.state
        );
        assert_eq!(f.v.state.p.z, 0.0);
    }
}
