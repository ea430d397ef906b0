//! The commands the flight sequence sends (`COMMAND_LONG`) and how it waits for their
//! `COMMAND_ACK`: resent when no answer came within [`ACK_TIMEOUT`], given up after
//! [`COMMAND_ATTEMPTS`] sends (a landing is resent until it is answered), a refusal being
//! any result but `MAV_RESULT_ACCEPTED` and `MAV_RESULT_IN_PROGRESS`. A command answered
//! `MAV_RESULT_IN_PROGRESS` has [`IN_PROGRESS_TIMEOUT`] from that first answer to finish:
//! a vehicle that keeps saying so never holds the sequence up for longer.
//!
//! Pure: time is an argument (seconds on any one clock).

use mavlink::dialects::common::{MavCmd, MavResult, COMMAND_ACK_DATA, COMMAND_LONG_DATA};
use topology::Autopilot;

use crate::mavlink::mode::set_mode_params;
use crate::mavlink::setpoint::Addressee;

/// How long a command waits for its `COMMAND_ACK` before it is sent again, s.
pub const ACK_TIMEOUT: f64 = 1.0;
/// How often a command is sent before the sequence gives up on its answer.
pub const COMMAND_ATTEMPTS: u32 = 3;
/// How long a command the vehicle answered `MAV_RESULT_IN_PROGRESS` may take to finish,
/// s, counted from the first such answer (no resend meanwhile).
pub const IN_PROGRESS_TIMEOUT: f64 = 10.0;

/// One `COMMAND_LONG`, without its addressee (the shell adds the vehicle's ids).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// the command
    pub command: MavCmd,
    /// `param1..param7`
    pub params: [f32; 7],
    /// 0 on the first send, one more on each resend (MAVLink's command protocol)
    pub confirmation: u8,
}

impl Command {
    fn new(command: MavCmd, params: [f32; 7]) -> Self {
        Self {
            command,
            params,
            confirmation: 0,
        }
    }

    /// `MAV_CMD_COMPONENT_ARM_DISARM` arm (param1 1, not forced).
    pub fn arm() -> Self {
        Self::new(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    /// `MAV_CMD_COMPONENT_ARM_DISARM` disarm (param1 0, not forced: refused in the air).
    pub fn disarm() -> Self {
        Self::new(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7])
    }

    /// `MAV_CMD_DO_SET_MODE` into PX4's OFFBOARD or ArduCopter's GUIDED.
    pub fn set_mode(autopilot: Autopilot) -> Self {
        Self::new(MavCmd::MAV_CMD_DO_SET_MODE, set_mode_params(autopilot))
    }

    /// `MAV_CMD_NAV_TAKEOFF` to `altitude` m above the vehicle's home (param7), where it
    /// is (latitude and longitude 0: ArduCopter climbs where it stands).
    pub fn takeoff(altitude: f64) -> Self {
        Self::new(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, altitude as f32],
        )
    }

    /// `MAV_CMD_NAV_LAND` where the vehicle is (yaw, latitude, longitude and altitude
    /// NaN: the current ones, as MAVSDK sends it).
    pub fn land() -> Self {
        let n = f32::NAN;
        Self::new(MavCmd::MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, n, n, n, n])
    }

    /// `MAV_CMD_SET_MESSAGE_INTERVAL`: message `id` at `rate` Hz, to the flight stack's
    /// default address (param7 0).
    pub fn message_interval(id: u32, rate: f64) -> Self {
        let us = (1e6 / rate).round() as f32;
        Self::new(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id as f32, us, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    /// The command's MAVLink name, for messages (`MAV_CMD_NAV_LAND`).
    pub fn name(&self) -> String {
        format!("{:?}", self.command)
    }

    /// The `COMMAND_LONG` of this command to `to`.
    pub fn to_mavlink(&self, to: Addressee) -> COMMAND_LONG_DATA {
        let p = self.params;
        COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: self.command,
            target_system: to.system,
            target_component: to.component,
            confirmation: self.confirmation,
        }
    }
}

/// What became of a command waiting for its answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reply {
    /// `MAV_RESULT_ACCEPTED`
    Accepted,
    /// any other result but `MAV_RESULT_IN_PROGRESS`
    Refused(MavResult),
    /// no answer yet
    Waiting,
    /// no answer within [`ACK_TIMEOUT`]: send this again
    Resend(Command),
    /// no answer after [`COMMAND_ATTEMPTS`] sends (or in progress for longer than
    /// [`IN_PROGRESS_TIMEOUT`]): what to say
    NoAnswer(&'static str),
}

/// A command sent and not yet answered.
#[derive(Debug, Clone, PartialEq)]
pub struct Pending {
    /// the command as last sent
    pub command: Command,
    sent: f64,
    attempts: u32,
    in_progress: Option<f64>,
    resend_forever: bool,
}

impl Pending {
    /// `command`, sent (for the first time) at `now`.
    pub fn new(command: Command, now: f64) -> Self {
        Self {
            command,
            sent: now,
            attempts: 1,
            in_progress: None,
            resend_forever: false,
        }
    }

    /// `command`, sent at `now` and resent every [`ACK_TIMEOUT`] until it is accepted or
    /// refused (a landing: its caller has its own deadline, and sends it again after a
    /// refusal); an `IN_PROGRESS` that does not end within [`IN_PROGRESS_TIMEOUT`] is
    /// resent too.
    pub fn until_answered(command: Command, now: f64) -> Self {
        Self {
            resend_forever: true,
            ..Self::new(command, now)
        }
    }

    /// The answer among `acks` (the vehicle's `COMMAND_ACK`s since the last look), or
    /// what to do without one at `now`.
    pub fn poll(&mut self, now: f64, acks: &[COMMAND_ACK_DATA]) -> Reply {
        for ack in acks.iter().filter(|a| a.command == self.command.command) {
            match ack.result {
                MavResult::MAV_RESULT_ACCEPTED => return Reply::Accepted,
                // from the first IN_PROGRESS: each further one is no more time
                MavResult::MAV_RESULT_IN_PROGRESS => {
                    self.in_progress.get_or_insert(now);
                }
                other => return Reply::Refused(other),
            }
        }
        if let Some(since) = self.in_progress {
            if now - since <= IN_PROGRESS_TIMEOUT {
                return Reply::Waiting;
            }
            if !self.resend_forever {
                return Reply::NoAnswer(
                    "in progress for more than 10 s without a final COMMAND_ACK",
                );
            }
            // a landing in progress that never ends is no answer: sent again
            self.in_progress = None;
            self.sent = f64::NEG_INFINITY;
        }
        if now - self.sent < ACK_TIMEOUT {
            return Reply::Waiting;
        }
        if self.attempts >= COMMAND_ATTEMPTS && !self.resend_forever {
            return Reply::NoAnswer("no COMMAND_ACK after 3 sends 1 s apart");
        }
        self.attempts += 1;
        self.sent = now;
        self.command.confirmation = self.command.confirmation.saturating_add(1);
        Reply::Resend(self.command)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ack(command: MavCmd, result: MavResult) -> COMMAND_ACK_DATA {
        COMMAND_ACK_DATA { command, result }
    }

    #[test]
    fn commands_carry_their_documented_params() {
        let a = Command::arm().to_mavlink(Addressee {
            system: 2,
            component: 1,
        });
        assert_eq!(a.command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        assert_eq!(
            (a.param1, a.param2, a.target_system, a.target_component),
            (1.0, 0.0, 2, 1)
        );
        assert_eq!(Command::disarm().params[0], 0.0);
        assert_eq!(Command::takeoff(1.5).params[6], 1.5);
        let i = Command::message_interval(32, 50.0);
        assert_eq!((i.params[0], i.params[1]), (32.0, 20_000.0));
        let l = Command::land();
        assert_eq!(l.command, MavCmd::MAV_CMD_NAV_LAND);
        assert!(l.params[3].is_nan() && l.params[6].is_nan());
        assert_eq!(Command::set_mode(Autopilot::Px4).params[1], 6.0);
    }

    #[test]
    fn an_accepted_command_is_done_and_a_refused_one_says_why() {
        let mut p = Pending::new(Command::arm(), 0.0);
        assert_eq!(p.poll(0.1, &[]), Reply::Waiting);
        // an answer to another command is not this one's
        let other = ack(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            MavResult::MAV_RESULT_DENIED,
        );
        assert_eq!(p.poll(0.2, &[other]), Reply::Waiting);
        let denied = ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_DENIED,
        );
        assert_eq!(
            p.poll(0.3, &[denied]),
            Reply::Refused(MavResult::MAV_RESULT_DENIED)
        );
        let ok = ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_ACCEPTED,
        );
        assert_eq!(
            Pending::new(Command::arm(), 0.0).poll(0.3, &[ok]),
            Reply::Accepted
        );
    }

    #[test]
    fn an_unanswered_command_is_resent_twice_then_given_up() {
        let mut p = Pending::new(Command::arm(), 0.0);
        let Reply::Resend(c) = p.poll(1.0, &[]) else {
            panic!("no resend")
        };
        assert_eq!(c.confirmation, 1);
        assert_eq!(p.poll(1.5, &[]), Reply::Waiting);
        let Reply::Resend(c) = p.poll(2.0, &[]) else {
            panic!("no second resend")
        };
        assert_eq!(c.confirmation, 2);
        assert!(matches!(p.poll(3.0, &[]), Reply::NoAnswer(_)));
    }

    #[test]
    fn in_progress_waits_without_resending_until_its_own_timeout() {
        let mut p = Pending::new(Command::takeoff(1.0), 0.0);
        let busy = ack(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            MavResult::MAV_RESULT_IN_PROGRESS,
        );
        assert_eq!(p.poll(0.5, &[busy]), Reply::Waiting);
        assert_eq!(p.poll(5.0, &[]), Reply::Waiting);
        assert!(matches!(p.poll(10.6, &[]), Reply::NoAnswer(_)));
    }

    #[test]
    fn in_progress_said_again_and_again_still_times_out_from_the_first() {
        let mut p = Pending::new(Command::takeoff(1.0), 0.0);
        let busy = ack(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            MavResult::MAV_RESULT_IN_PROGRESS,
        );
        assert_eq!(p.poll(0.5, std::slice::from_ref(&busy)), Reply::Waiting);
        for t in [3.0, 6.0, 9.0, 10.4] {
            assert_eq!(
                p.poll(t, std::slice::from_ref(&busy)),
                Reply::Waiting,
                "at {t}"
            );
        }
        // 10 s after the first IN_PROGRESS, however many came since
        assert!(matches!(p.poll(10.6, &[busy]), Reply::NoAnswer(_)));
    }

    #[test]
    fn a_landing_is_resent_until_answered() {
        let mut p = Pending::until_answered(Command::land(), 0.0);
        for k in 1..10 {
            assert!(matches!(p.poll(k as f64, &[]), Reply::Resend(_)));
        }
    }

    #[test]
    fn a_landing_in_progress_for_too_long_is_sent_again() {
        let mut p = Pending::until_answered(Command::land(), 0.0);
        let busy = ack(MavCmd::MAV_CMD_NAV_LAND, MavResult::MAV_RESULT_IN_PROGRESS);
        assert_eq!(p.poll(0.1, &[busy]), Reply::Waiting);
        assert_eq!(p.poll(10.0, &[]), Reply::Waiting);
        assert!(matches!(p.poll(10.2, &[]), Reply::Resend(_)));
        assert_eq!(p.poll(10.3, &[]), Reply::Waiting);
        assert!(matches!(p.poll(11.3, &[]), Reply::Resend(_)));
    }
}
