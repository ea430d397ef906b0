//! The high-level commander (port 8, channel 0): take-off, land, go-to and stop, planned
//! on board. Encoders as cflib's `HighLevelCommander` (0.1.34), decoders and the answer as
//! the firmware's `crtp_commander_high_level.c`.

use crate::packet::{Packet, Port};
use crate::{CrtpError, Reader};

/// The channel of the high-level commander's commands.
pub const CHANNEL: u8 = 0;
/// Every group: a command for all vehicles whatever their group mask.
pub const ALL_GROUPS: u8 = 0;

/// `COMMAND_SET_GROUP_MASK`
pub const SET_GROUP_MASK: u8 = 0;
/// `COMMAND_STOP`
pub const STOP: u8 = 3;
/// `COMMAND_TAKEOFF_2`
pub const TAKEOFF_2: u8 = 7;
/// `COMMAND_LAND_2`
pub const LAND_2: u8 = 8;
/// `COMMAND_GO_TO_2` (with the `linear` flag)
pub const GO_TO_2: u8 = 12;

/// A high-level command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// `set_group_mask(mask)`
    SetGroupMask(u8),
    /// `stop(group_mask)`: motors off, the plan ends
    Stop {
        /// the groups it is for
        group: u8,
    },
    /// `takeoff(height, duration, group_mask, yaw)`
    Takeoff {
        /// the groups it is for
        group: u8,
        /// the absolute height to climb to, m
        height: f32,
        /// the yaw to turn to, rad (unless `use_current_yaw`)
        yaw: f32,
        /// keep the yaw it has
        use_current_yaw: bool,
        /// how long the climb takes, s
        duration: f32,
    },
    /// `land(height, duration, group_mask, yaw)`
    Land {
        /// the groups it is for
        group: u8,
        /// the absolute height to come down to, m
        height: f32,
        /// rad
        yaw: f32,
        /// keep the yaw it has
        use_current_yaw: bool,
        /// how long the descent takes, s
        duration: f32,
    },
    /// `go_to(x, y, z, yaw, duration, relative, linear, group_mask)`
    GoTo {
        /// the groups it is for
        group: u8,
        /// relative to where it is
        relative: bool,
        /// a straight line at constant speed instead of the smooth polynomial
        linear: bool,
        /// m
        p: [f32; 3],
        /// rad
        yaw: f32,
        /// s
        duration: f32,
    },
    /// a command this vehicle does not fly (trajectories, spirals, ...)
    Other(u8),
}

/// The command as cflib 0.1.34 encodes it: `<BBff?f` for take-off and landing,
/// `<BBBBfffff` for go-to, `<BB` for stop and the group mask.
pub fn encode(c: &Command) -> Packet {
    let mut d = Vec::with_capacity(24);
    let f = |d: &mut Vec<u8>, x: f32| d.extend_from_slice(&x.to_le_bytes());
    match *c {
        Command::SetGroupMask(mask) => d.extend_from_slice(&[SET_GROUP_MASK, mask]),
        Command::Stop { group } => d.extend_from_slice(&[STOP, group]),
        Command::Takeoff {
            group,
            height,
            yaw,
            use_current_yaw,
            duration,
        }
        | Command::Land {
            group,
            height,
            yaw,
            use_current_yaw,
            duration,
        } => {
            let cmd = if matches!(c, Command::Takeoff { .. }) {
                TAKEOFF_2
            } else {
                LAND_2
            };
            d.extend_from_slice(&[cmd, group]);
            f(&mut d, height);
            f(&mut d, yaw);
            d.push(u8::from(use_current_yaw));
            f(&mut d, duration);
        }
        Command::GoTo {
            group,
            relative,
            linear,
            p,
            yaw,
            duration,
        } => {
            d.extend_from_slice(&[GO_TO_2, group, u8::from(relative), u8::from(linear)]);
            for x in [p[0], p[1], p[2], yaw, duration] {
                f(&mut d, x);
            }
        }
        Command::Other(cmd) => d.push(cmd),
    }
    Packet::new(Port::SetpointHl, CHANNEL, d)
}

/// The command a packet carries.
pub fn decode(p: &Packet) -> Result<Command, CrtpError> {
    if !p.is(Port::SetpointHl, CHANNEL) {
        return Err(CrtpError::Kind("high-level command"));
    }
    let mut r = Reader::new(&p.data, "high-level command");
    Ok(match r.u8()? {
        SET_GROUP_MASK => Command::SetGroupMask(r.u8()?),
        STOP => Command::Stop { group: r.u8()? },
        cmd @ (TAKEOFF_2 | LAND_2) => {
            let group = r.u8()?;
            let height = r.f32()?;
            let yaw = r.f32()?;
            let use_current_yaw = r.u8()? != 0;
            let duration = r.f32()?;
            if cmd == TAKEOFF_2 {
                Command::Takeoff {
                    group,
                    height,
                    yaw,
                    use_current_yaw,
                    duration,
                }
            } else {
                Command::Land {
                    group,
                    height,
                    yaw,
                    use_current_yaw,
                    duration,
                }
            }
        }
        GO_TO_2 => Command::GoTo {
            group: r.u8()?,
            relative: r.u8()? != 0,
            linear: r.u8()? != 0,
            p: [r.f32()?, r.f32()?, r.f32()?],
            yaw: r.f32()?,
            duration: r.f32()?,
        },
        other => Command::Other(other),
    })
}

/// The firmware's answer to a command: its first three data bytes (zero-padded) and the
/// result (`0`: accepted; otherwise a negative errno as a byte, e.g. `ENOEXEC` for a
/// take-off refused while the vehicle is not allowed to fly).
pub fn answer(request: &Packet, result: u8) -> Packet {
    let mut d: Vec<u8> = request
        .data
        .iter()
        .copied()
        .chain([0, 0, 0])
        .take(3)
        .collect();
    d.push(result);
    Packet::new(Port::SetpointHl, CHANNEL, d)
}

/// The result byte of an answer to `cmd`, if `p` is one.
pub fn result_of(p: &Packet, cmd: u8) -> Option<u8> {
    (p.is(Port::SetpointHl, CHANNEL) && p.data.len() >= 4 && p.data[0] == cmd).then(|| p.data[3])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(p: &Packet) -> String {
        p.to_bytes().iter().map(|b| format!("{b:02x}")).collect()
    }

    #[test]
    fn commands_are_cflibs_and_decode_back() {
        let takeoff = Command::Takeoff {
            group: ALL_GROUPS,
            height: 0.5,
            yaw: 0.0,
            use_current_yaw: false,
            duration: 2.0,
        };
        assert_eq!(hex(&encode(&takeoff)), "8c07000000003f000000000000000040");
        let go = Command::GoTo {
            group: 3,
            relative: true,
            linear: true,
            p: [1.0, 2.0, 0.5],
            yaw: 0.0,
            duration: 1.5,
        };
        assert_eq!(
            hex(&encode(&go)),
            "8c0c0301010000803f000000400000003f000000000000c03f"
        );
        assert_eq!(hex(&encode(&Command::Stop { group: 0 })), "8c0300");
        for c in [
            takeoff,
            go,
            Command::Stop { group: 0 },
            Command::SetGroupMask(5),
        ] {
            assert_eq!(decode(&encode(&c)).unwrap(), c);
        }
        let a = answer(&encode(&takeoff), 0);
        assert_eq!(a.data, vec![7, 0, 0, 0]);
        assert_eq!(result_of(&a, TAKEOFF_2), Some(0));
        assert_eq!(result_of(&a, LAND_2), None);
    }
}
