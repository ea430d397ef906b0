//! Flight modes: what a vehicle's `HEARTBEAT` says it is doing, and the
//! `MAV_CMD_DO_SET_MODE` that puts it where the swarm flies it (PX4's OFFBOARD,
//! ArduCopter's GUIDED).
//!
//! PX4 packs its mode into `custom_mode` as `main_mode << 16 | sub_mode << 24`
//! (px4_custom_mode.h): main modes 1 MANUAL, 2 ALTCTL, 3 POSCTL, 4 AUTO (sub modes 1 READY,
//! 2 TAKEOFF, 3 LOITER, 4 MISSION, 5 RTL, 6 LAND), 5 ACRO, 6 OFFBOARD, 7 STABILIZED.
//! ArduCopter's `custom_mode` is its mode number (0 STABILIZE, 2 ALT_HOLD, 3 AUTO,
//! 4 GUIDED, 5 LOITER, 6 RTL, 9 LAND, 17 BRAKE, ...).
//!
//! Pure functions.

use mavlink::dialects::common::{MavAutopilot, MavModeFlag, HEARTBEAT_DATA};
use topology::Autopilot;

/// PX4's main mode OFFBOARD.
pub const PX4_MAIN_OFFBOARD: u8 = 6;
/// ArduCopter's GUIDED.
pub const COPTER_GUIDED: u32 = 4;
/// ArduCopter's LAND.
pub const COPTER_LAND: u32 = 9;
/// PX4's main mode AUTO.
pub const PX4_MAIN_AUTO: u8 = 4;
/// PX4's AUTO sub mode LAND.
pub const PX4_SUB_LAND: u8 = 6;

/// PX4's `custom_mode` of a main and sub mode.
pub fn px4_custom_mode(main: u8, sub: u8) -> u32 {
    (main as u32) << 16 | (sub as u32) << 24
}

/// PX4's mode name of a `custom_mode` (`AUTO_LAND`, `OFFBOARD`, ...; `PX4_MODE(m, s)` for
/// one not known here).
pub fn px4_mode_name(custom_mode: u32) -> String {
    let main = (custom_mode >> 16) & 0xFF;
    let sub = (custom_mode >> 24) & 0xFF;
    let name = match (main, sub) {
        (1, _) => "MANUAL",
        (2, _) => "ALTCTL",
        (3, _) => "POSCTL",
        (4, 1) => "AUTO_READY",
        (4, 2) => "AUTO_TAKEOFF",
        (4, 3) => "AUTO_LOITER",
        (4, 4) => "AUTO_MISSION",
        (4, 5) => "AUTO_RTL",
        (4, 6) => "AUTO_LAND",
        (5, _) => "ACRO",
        (6, _) => "OFFBOARD",
        (7, _) => "STABILIZED",
        _ => return format!("PX4_MODE({main}, {sub})"),
    };
    name.to_string()
}

/// ArduCopter's mode name of a `custom_mode` (`COPTER_MODE(n)` for one not known here).
pub fn ardupilot_mode_name(custom_mode: u32) -> String {
    let name = match custom_mode {
        0 => "STABILIZE",
        1 => "ACRO",
        2 => "ALT_HOLD",
        3 => "AUTO",
        4 => "GUIDED",
        5 => "LOITER",
        6 => "RTL",
        7 => "CIRCLE",
        9 => "LAND",
        11 => "DRIFT",
        13 => "SPORT",
        16 => "POSHOLD",
        17 => "BRAKE",
        18 => "THROW",
        20 => "GUIDED_NOGPS",
        21 => "SMART_RTL",
        _ => return format!("COPTER_MODE({custom_mode})"),
    };
    name.to_string()
}

/// What a heartbeat says, for the flight sequence.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decoded {
    /// `MAV_MODE_FLAG_SAFETY_ARMED`
    pub armed: bool,
    /// the mode's name
    pub mode: String,
    /// the mode the swarm flies in: PX4 OFFBOARD, ArduCopter GUIDED
    pub ours: bool,
    /// the landing mode `MAV_CMD_NAV_LAND` switches to: PX4 AUTO_LAND, ArduCopter LAND
    /// (leaving it during the landing is a pilot's takeover)
    pub land: bool,
}

/// Decodes `hb` from a vehicle running `autopilot`.
pub fn decode(hb: &HEARTBEAT_DATA, autopilot: Autopilot) -> Decoded {
    let armed = hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
    let (mode, ours, land) = match autopilot {
        Autopilot::Px4 => (
            px4_mode_name(hb.custom_mode),
            (hb.custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD as u32,
            hb.custom_mode & 0xFFFF_0000 == px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_LAND),
        ),
        Autopilot::Ardupilot => (
            ardupilot_mode_name(hb.custom_mode),
            hb.custom_mode == COPTER_GUIDED,
            hb.custom_mode == COPTER_LAND,
        ),
    };
    Decoded {
        armed,
        mode,
        ours,
        land,
    }
}

/// The `autopilot` field a vehicle of `autopilot` sends in its heartbeat.
pub fn mav_autopilot(autopilot: Autopilot) -> MavAutopilot {
    match autopilot {
        Autopilot::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
        Autopilot::Ardupilot => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
    }
}

/// The name of the mode the swarm flies in, as the event records it: `offboard`,
/// `guided`.
pub fn ours_event(autopilot: Autopilot) -> &'static str {
    match autopilot {
        Autopilot::Px4 => "offboard",
        Autopilot::Ardupilot => "guided",
    }
}

/// `MAV_CMD_DO_SET_MODE`'s params into the swarm's mode: base mode
/// `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`, then PX4's main mode 6 (OFFBOARD) and sub mode 0,
/// or ArduCopter's mode 4 (GUIDED).
pub fn set_mode_params(autopilot: Autopilot) -> [f32; 7] {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    match autopilot {
        Autopilot::Px4 => [custom, PX4_MAIN_OFFBOARD as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
        Autopilot::Ardupilot => [custom, COPTER_GUIDED as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavState, MavType};

    fn hb(base: MavModeFlag, custom_mode: u32, autopilot: MavAutopilot) -> HEARTBEAT_DATA {
        HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot,
            base_mode: base,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }
    }

    #[test]
    fn px4_modes_pack_main_and_sub_mode() {
        assert_eq!(px4_custom_mode(6, 0), 0x0006_0000);
        assert_eq!(px4_custom_mode(4, 6), 0x0604_0000);
        assert_eq!(px4_mode_name(px4_custom_mode(6, 0)), "OFFBOARD");
        assert_eq!(px4_mode_name(px4_custom_mode(4, 6)), "AUTO_LAND");
        assert_eq!(px4_mode_name(px4_custom_mode(4, 3)), "AUTO_LOITER");
        assert_eq!(px4_mode_name(px4_custom_mode(3, 0)), "POSCTL");
        assert_eq!(px4_mode_name(px4_custom_mode(9, 0)), "PX4_MODE(9, 0)");
    }

    #[test]
    fn a_px4_heartbeat_decodes_armed_and_offboard() {
        let armed = MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        let d = decode(
            &hb(
                armed,
                px4_custom_mode(6, 0),
                MavAutopilot::MAV_AUTOPILOT_PX4,
            ),
            Autopilot::Px4,
        );
        assert_eq!(
            d,
            Decoded {
                armed: true,
                mode: "OFFBOARD".into(),
                ours: true,
                land: false,
            }
        );
        let d = decode(
            &hb(
                MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                px4_custom_mode(3, 0),
                MavAutopilot::MAV_AUTOPILOT_PX4,
            ),
            Autopilot::Px4,
        );
        assert!(!d.armed && !d.ours && !d.land);
        assert_eq!(d.mode, "POSCTL");
        let land = decode(
            &hb(
                armed,
                px4_custom_mode(4, 6),
                MavAutopilot::MAV_AUTOPILOT_PX4,
            ),
            Autopilot::Px4,
        );
        assert!(land.land && !land.ours);
        // AUTO_LOITER is no landing
        let hold = decode(
            &hb(
                armed,
                px4_custom_mode(4, 3),
                MavAutopilot::MAV_AUTOPILOT_PX4,
            ),
            Autopilot::Px4,
        );
        assert!(!hold.land);
    }

    #[test]
    fn an_ardupilot_heartbeat_decodes_guided_and_land() {
        let base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        let a = MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
        assert!(decode(&hb(base, 4, a), Autopilot::Ardupilot).ours);
        let land = decode(&hb(base, 9, a), Autopilot::Ardupilot);
        assert_eq!(land.mode, "LAND");
        assert!(!land.ours && land.land);
        assert!(!decode(&hb(base, 5, a), Autopilot::Ardupilot).land);
        assert_eq!(ardupilot_mode_name(17), "BRAKE");
        assert_eq!(ardupilot_mode_name(2), "ALT_HOLD");
    }

    #[test]
    fn set_mode_asks_for_the_custom_mode_of_each_autopilot() {
        assert_eq!(
            set_mode_params(Autopilot::Px4),
            [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(
            set_mode_params(Autopilot::Ardupilot),
            [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(ours_event(Autopilot::Px4), "offboard");
        assert_eq!(
            mav_autopilot(Autopilot::Ardupilot),
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
        );
    }
}
