//! Arming and the emergency stop. From protocol version 12 (firmware 2024.10 and later)
//! they are the supervisor's (port 9, channel 1); before it the emergency stop was the
//! localization port's and arming the platform's, which cflib 0.1.34 falls back to for an
//! older vehicle. Both forms are decoded, as the firmware's `crtp_supervisor.c` and its
//! predecessors take them.

use crate::packet::{Packet, Port};
use crate::CrtpError;

/// The supervisor's command channel.
pub const CHANNEL: u8 = 1;
/// `CMD_ARM_SYSTEM`: `[1, arm]`
pub const ARM_SYSTEM: u8 = 1;
/// `CMD_EMERGENCY_STOP`
pub const EMERGENCY_STOP: u8 = 3;
/// `CMD_EMERGENCY_STOP_WATCHDOG`: the emergency stop unless renewed within a second
pub const EMERGENCY_STOP_WATCHDOG: u8 = 4;
/// The answer's command byte to an arming request: `ARM_SYSTEM | 0x80`.
pub const ARM_ANSWER: u8 = 0x81;
/// The channel of the pre-12 forms on the localization port (`GENERIC_CH`).
pub const LEGACY_LOCALIZATION_CHANNEL: u8 = 1;
/// The channel of the pre-12 arming request on the platform port (`PLATFORM_COMMAND`).
pub const LEGACY_PLATFORM_CHANNEL: u8 = 0;

/// The supervisor's info channel: state queries.
pub const INFO_CHANNEL: u8 = 0;
/// `CMD_GET_STATE_BITFIELD` on [`INFO_CHANNEL`]: answered `[0x8C, bitfield u16 LE]`.
pub const GET_STATE_BITFIELD: u8 = 0x0C;

/// The supervisor's state bits (`supervisor.c: updateLogData`, also the log variable
/// `supervisor.info`).
pub mod bits {
    /// pre-flight checks passed, not armed yet
    pub const CAN_BE_ARMED: u16 = 0x001;
    /// armed
    pub const IS_ARMED: u16 = 0x002;
    /// the build arms by itself (a Crazyflie 2.1)
    pub const AUTO_ARM: u16 = 0x004;
    /// setpoints are flown
    pub const CAN_FLY: u16 = 0x008;
    /// flying: the motors ran within the last 2 s
    pub const IS_FLYING: u16 = 0x010;
    /// tumbled
    pub const IS_TUMBLED: u16 = 0x020;
    /// locked until restarted (emergency stop, commander watchdog)
    pub const IS_LOCKED: u16 = 0x040;
    /// crashed
    pub const IS_CRASHED: u16 = 0x080;
    /// the high-level commander flies a trajectory (flying or landing)
    pub const HL_CONTROL_ACTIVE: u16 = 0x100;
    /// the high-level commander's trajectory is finished
    pub const HL_TRAJ_FINISHED: u16 = 0x200;
    /// the high-level commander is disabled
    pub const HL_CONTROL_DISABLED: u16 = 0x400;
}

/// cflib's state query (`Supervisor._fetch_bitfield`): `9C 0C`.
pub fn state_request() -> Packet {
    Packet::new(Port::Supervisor, INFO_CHANNEL, vec![GET_STATE_BITFIELD])
}

/// Whether `p` is the state query.
pub fn is_state_request(p: &Packet) -> bool {
    p.is(Port::Supervisor, INFO_CHANNEL) && p.data.first() == Some(&GET_STATE_BITFIELD)
}

/// The supervisor's answer to the state query: `[0x8C, bitfield u16 LE]`.
pub fn state_answer(bitfield: u16) -> Packet {
    let mut d = vec![GET_STATE_BITFIELD | 0x80];
    d.extend_from_slice(&bitfield.to_le_bytes());
    Packet::new(Port::Supervisor, INFO_CHANNEL, d)
}

/// The bitfield of a state answer, if `p` is one.
pub fn decode_state_answer(p: &Packet) -> Option<u16> {
    (p.is(Port::Supervisor, INFO_CHANNEL)
        && p.data.len() >= 3
        && p.data[0] == GET_STATE_BITFIELD | 0x80)
        .then(|| u16::from_le_bytes([p.data[1], p.data[2]]))
}

/// A supervisor command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// arm (`true`) or disarm
    Arm(bool),
    /// motors off at once, and locked until the vehicle is restarted
    EmergencyStop,
    /// the emergency stop's watchdog: renewed by sending it again
    EmergencyStopWatchdog,
}

/// cflib's `supervisor.send_arming_request`, `send_emergency_stop`,
/// `send_emergency_stop_watchdog` (protocol 12 and later).
pub fn encode(c: Command) -> Packet {
    let d = match c {
        Command::Arm(arm) => vec![ARM_SYSTEM, u8::from(arm)],
        Command::EmergencyStop => vec![EMERGENCY_STOP],
        Command::EmergencyStopWatchdog => vec![EMERGENCY_STOP_WATCHDOG],
    };
    Packet::new(Port::Supervisor, CHANNEL, d)
}

/// The command a packet carries, in either form.
pub fn decode(p: &Packet) -> Result<Command, CrtpError> {
    let legacy_loc = p.is(Port::Localization, LEGACY_LOCALIZATION_CHANNEL);
    let legacy_arm = p.is(Port::Platform, LEGACY_PLATFORM_CHANNEL);
    if !(p.is(Port::Supervisor, CHANNEL) || legacy_loc || legacy_arm) {
        return Err(CrtpError::Kind("supervisor command"));
    }
    match (p.data.first().copied(), p.data.get(1)) {
        (Some(ARM_SYSTEM), Some(&a)) if !legacy_loc => Ok(Command::Arm(a != 0)),
        (Some(EMERGENCY_STOP), _) if !legacy_arm => Ok(Command::EmergencyStop),
        (Some(EMERGENCY_STOP_WATCHDOG), _) if !legacy_arm => Ok(Command::EmergencyStopWatchdog),
        _ => Err(CrtpError::Kind("supervisor command")),
    }
}

/// The supervisor's answer to an arming request: whether it was done, and whether the
/// vehicle is armed now.
pub fn arm_answer(success: bool, armed: bool) -> Packet {
    Packet::new(
        Port::Supervisor,
        CHANNEL,
        vec![ARM_ANSWER, u8::from(success), u8::from(armed)],
    )
}

/// `(success, armed)` of an arming answer, if `p` is one.
pub fn decode_arm_answer(p: &Packet) -> Option<(bool, bool)> {
    (p.is(Port::Supervisor, CHANNEL) && p.data.len() >= 3 && p.data[0] == ARM_ANSWER)
        .then(|| (p.data[1] != 0, p.data[2] != 0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_forms_decode_and_ours_are_cflibs() {
        assert_eq!(encode(Command::Arm(true)).to_bytes(), vec![0x9D, 1, 1]);
        assert_eq!(encode(Command::EmergencyStop).to_bytes(), vec![0x9D, 3]);
        assert_eq!(
            encode(Command::EmergencyStopWatchdog).to_bytes(),
            vec![0x9D, 4]
        );
        let legacy_stop = Packet::from_bytes(&[0x6D, 3]).unwrap();
        assert_eq!(decode(&legacy_stop), Ok(Command::EmergencyStop));
        let legacy_arm = Packet::from_bytes(&[0xDC, 1, 1]).unwrap();
        assert_eq!(decode(&legacy_arm), Ok(Command::Arm(true)));
        assert!(decode(&Packet::from_bytes(&[0x6D, 0]).unwrap()).is_err());
        assert_eq!(
            decode_arm_answer(&arm_answer(true, true)),
            Some((true, true))
        );
        assert_eq!(state_request().to_bytes(), vec![0x9C, 0x0C]);
        assert!(is_state_request(&state_request()));
        let a = state_answer(bits::CAN_FLY | bits::IS_LOCKED);
        assert_eq!(a.data, vec![0x8C, 0x48, 0]);
        assert_eq!(decode_state_answer(&a), Some(0x48));
    }
}
