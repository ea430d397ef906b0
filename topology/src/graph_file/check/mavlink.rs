//! An agent's `vehicle = { mavlink, autopilot, origin }` and `[mavlink]`: the MAVLink
//! vehicles of a swarm (PX4 and ArduPilot). What every family shares (every agent or
//! none, real time, the fence's rules) is `fleet.rs`.

use std::net::SocketAddr;
use toml::Spanned;

use super::super::raw::{RawAgentVehicle, RawFile, RawMavlink};
use super::super::{
    Autopilot, Fence, FollowerSpec, MavVehicle, DEFAULT_SETPOINT_RATE, DEFAULT_SYSTEM_ID,
    MIN_SETPOINT_RATE,
};
use super::fleet::agent_name;
use super::top::Top;
use super::Validator;

/// The fastest `setpoint_rate` accepted, Hz: an autopilot's offboard input is not read
/// faster, and a radio link would be flooded long before.
const MAX_SETPOINT_RATE: f64 = 500.0;

/// `MAV_COMP_ID_MISSIONPLANNER`: the component id a ground station sends from.
pub(super) const GROUND_COMPONENT: u8 = 190;

/// The connection schemes the vehicle link speaks (UDP only: a serial radio is reached
/// through a MAVLink router on its computer).
const SCHEMES: &[&str] = &["udpin", "udpout"];

/// The autopilots by their graph-file name.
const AUTOPILOTS: &[(&str, Autopilot)] =
    &[("px4", Autopilot::Px4), ("ardupilot", Autopilot::Ardupilot)];

impl Validator<'_> {
    /// One agent's `vehicle = { mavlink, autopilot, origin }` (both keys there: `fleet.rs`
    /// decided the family); `seen` has the addresses of the agents before it.
    pub(super) fn mav_entry(
        &mut self,
        i: usize,
        v: &RawAgentVehicle,
        seen: &mut Vec<(String, usize)>,
    ) -> Option<MavVehicle> {
        let (Some(link), Some(ap)) = (&v.mavlink, &v.autopilot) else {
            return None;
        };
        let before = self.errors.len();
        let address = link.get_ref().trim().to_string();
        match address.split_once(':') {
            Some((scheme, rest)) if SCHEMES.contains(&scheme) => {
                if rest.parse::<SocketAddr>().is_err() {
                    self.err(
                        link.span(),
                        format!(
                            "{}'s vehicle mavlink = {address:?}: {rest:?} is no IP:PORT (e.g. \"udpin:0.0.0.0:14541\"; a host name is not looked up: give its address)",
                            agent_name(i)
                        ),
                    );
                }
            }
            _ => self.err(
                link.span(),
                format!(
                    "{}'s vehicle mavlink = {address:?} is no connection this link speaks: use \"udpin:IP:PORT\" (listen: the vehicle sends here) or \"udpout:IP:PORT\" (send to the vehicle there)",
                    agent_name(i)
                ),
            ),
        }
        self.own_address(i, "mavlink", &address, link.span(), seen);
        let name = ap.get_ref().as_str();
        let autopilot = match AUTOPILOTS.iter().find(|(n, _)| *n == name) {
            Some((_, a)) => *a,
            None => {
                let names: Vec<&str> = AUTOPILOTS.iter().map(|(n, _)| *n).collect();
                self.err(
                    ap.span(),
                    format!(
                        "{}'s vehicle autopilot = {name:?} is none of {names:?}",
                        agent_name(i)
                    ),
                );
                Autopilot::Px4
            }
        };
        let origin = self.origin(i, v.origin.as_ref());
        (self.errors.len() == before).then_some(MavVehicle {
            address,
            autopilot,
            origin,
        })
    }

    /// `[mavlink]` itself: system id, rate, and a fence that holds the starts of the
    /// MAVLink `agents` and the ground below them.
    pub(super) fn mav_ground(
        &mut self,
        raw: &RawFile,
        top: &Top,
        followers: &[FollowerSpec],
        agents: &[usize],
    ) -> Option<(u8, f64, Fence)> {
        let t: &Spanned<RawMavlink> = raw.mavlink.as_ref()?;
        let m = t.get_ref();
        let system_id = match &m.system_id {
            None => DEFAULT_SYSTEM_ID,
            Some(s) => match u8::try_from(*s.get_ref()) {
                Ok(id) if id > 0 => id,
                _ => {
                    self.err(
                        s.span(),
                        format!(
                            "mavlink.system_id = {} must be 1 to 255 (255 is the usual ground station's)",
                            s.get_ref()
                        ),
                    );
                    DEFAULT_SYSTEM_ID
                }
            },
        };
        let setpoint_rate = self.setpoint_rate(
            m.setpoint_rate.as_ref(),
            "mavlink",
            DEFAULT_SETPOINT_RATE,
            (MIN_SETPOINT_RATE, MAX_SETPOINT_RATE),
            "PX4 leaves OFFBOARD when setpoints come slower than 2 Hz; a moving reference wants tens",
        );
        let Some(f) = &m.fence else {
            self.err(
                t.span(),
                "[mavlink] needs fence = { min = [x, y, z], max = [x, y, z] } (world frame, m): no setpoint outside it is ever sent",
            );
            return None;
        };
        let fence = self.fence(f, "mavlink", raw, top, followers, agents)?;
        Some((system_id, setpoint_rate, fence))
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::Swarm;
    use std::path::Path;

    /// A flyable swarm of MAVLink vehicles, with `extra` lines spliced in where they go.
    fn file(top: &str, mavlink: &str, leader_vehicle: &str, follower_vehicle: &str) -> String {
        format!(
            "name = \"m\"\nprotocol = \"adaptive\"\nmodel = \"quadrotor\"\ndim = 2\nepsilon = 0.1\ndt = 0.01\nduration = 1.0\n{top}\n[vehicle]\naltitude = 1.0\ntakeoff_speed = 0.3\n{mavlink}\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n{leader_vehicle}\n[followers]\ninput_bound = 2.0\n[[follower]]\nid = 1\np = [1.0, 0.0]\n{follower_vehicle}\n[graph]\nedges = [\"0 -> 1\"]\n"
        )
    }

    const RT: &str = "mode = \"realtime\"";
    const GROUND: &str = "[mavlink]\nfence = { min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 2.5] }";
    const LV: &str = "vehicle = { mavlink = \"udpin:0.0.0.0:14540\", autopilot = \"ardupilot\" }";
    const FV: &str =
        "vehicle = { mavlink = \"udpin:0.0.0.0:14541\", autopilot = \"px4\", origin = [1.0, 0.0, 0.0] }";

    fn errors(text: &str) -> Vec<String> {
        match Swarm::parse(text, Path::new("t.toml")) {
            Ok(_) => Vec::new(),
            Err(e) => e.to_string().lines().map(str::to_string).collect(),
        }
    }

    #[test]
    fn a_swarm_of_vehicles_is_read_with_its_defaults() {
        let s = Swarm::parse(&file(RT, GROUND, LV, FV), Path::new("t.toml")).unwrap();
        let m = s.mavlink.expect("vehicles");
        assert_eq!(m.system_id, 255);
        assert_eq!(m.setpoint_rate, 50.0);
        assert_eq!(m.vehicles.len(), 2);
        let v = |i: usize| m.vehicles[i].as_ref().expect("a MAVLink vehicle");
        assert_eq!(v(0).autopilot, super::Autopilot::Ardupilot);
        assert_eq!(v(1).address, "udpin:0.0.0.0:14541");
        assert_eq!(v(1).origin, [1.0, 0.0, 0.0]);
        assert!(m.fence.contains(&[5.0, -5.0, 0.0]) && !m.fence.contains(&[5.1, 0.0, 1.0]));
    }

    #[test]
    fn every_agent_or_none_has_a_vehicle() {
        let e = errors(&file(RT, GROUND, LV, ""));
        assert!(
            e.iter().any(|l| l.contains("t.toml:21:")
                && l.contains("follower 1 has no vehicle while 1 of the 2 agents do")),
            "{e:?}"
        );
        let e = errors(&file("", GROUND, "", ""));
        assert!(
            e.iter()
                .any(|l| l.contains("[mavlink] is for a swarm of MAVLink vehicles")),
            "{e:?}"
        );
    }

    #[test]
    fn vehicles_fly_in_real_time_with_a_fence() {
        let e = errors(&file("", GROUND, LV, FV));
        assert!(
            e.iter().any(|l| l.contains("real time only: add mode")),
            "{e:?}"
        );
        let e = errors(&file("mode = \"lockstep\"", GROUND, LV, FV));
        assert!(
            e.iter()
                .any(|l| l.contains("t.toml:8:8") && l.contains("set mode = \"realtime\"")),
            "{e:?}"
        );
        let e = errors(&file(RT, "", LV, FV));
        assert!(
            e.iter()
                .any(|l| l.contains("needs a [mavlink] table with a fence")),
            "{e:?}"
        );
        let no_table = file(RT, GROUND, LV, FV)
            .replace("[vehicle]\naltitude = 1.0\ntakeoff_speed = 0.3\n", "")
            .replace("dim = 2", "dim = 3")
            .replace("p = [0.0, 0.0]", "p = [0.0, 0.0, 1.0]")
            .replace("p = [1.0, 0.0]", "p = [1.0, 0.0, 1.0]");
        let e = errors(&no_table);
        assert!(
            e.iter()
                .any(|l| l.contains("add a [vehicle] table with takeoff_speed")),
            "{e:?}"
        );
        let e = errors(&file(RT, "[mavlink]\nsetpoint_rate = 50.0", LV, FV));
        assert!(
            e.iter().any(|l| l.contains("[mavlink] needs fence")),
            "{e:?}"
        );
    }

    #[test]
    fn bad_entries_are_named_at_their_line() {
        let bad =
            "vehicle = { mavlink = \"serial:/dev/ttyUSB0:57600\", autopilot = \"betaflight\" }";
        let e = errors(&file(RT, GROUND, bad, FV));
        assert!(
            e.iter()
                .any(|l| l.contains("t.toml:17:") && l.contains("no connection this link speaks")),
            "{e:?}"
        );
        assert!(
            e.iter()
                .any(|l| l.contains("autopilot = \"betaflight\" is none of")),
            "{e:?}"
        );
        let twice = "vehicle = { mavlink = \"udpin:0.0.0.0:14541\", autopilot = \"px4\" }";
        let e = errors(&file(RT, GROUND, twice, FV));
        assert!(e.iter().any(|l| l.contains("is the leader's too")), "{e:?}");
        let host = "vehicle = { mavlink = \"udpout:drone-1:14541\", autopilot = \"px4\" }";
        let e = errors(&file(RT, GROUND, LV, host));
        assert!(e.iter().any(|l| l.contains("is no IP:PORT")), "{e:?}");
    }

    #[test]
    fn the_fence_holds_every_start_and_the_ground() {
        let small = "[mavlink]\nfence = { min = [-0.5, -5.0, 0.0], max = [0.5, 5.0, 2.5] }";
        let e = errors(&file(RT, small, LV, FV));
        assert!(
            e.iter().any(|l| l.contains("t.toml:22:5")
                && l.contains("follower 1's start [1.0, 0.0, 1.0] is outside")),
            "{e:?}"
        );
        let high = "[mavlink]\nfence = { min = [-5.0, -5.0, 0.5], max = [5.0, 5.0, 2.5] }";
        let e = errors(&file(RT, high, LV, FV));
        assert!(e.iter().any(|l| l.contains("above the ground")), "{e:?}");
        let flat = "[mavlink]\nsystem_id = 0\nsetpoint_rate = 5.0\nfence = { min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 0.0] }";
        let e = errors(&file(RT, flat, LV, FV));
        assert!(
            e.iter()
                .any(|l| l.contains("system_id = 0 must be 1 to 255")),
            "{e:?}"
        );
        assert!(
            e.iter()
                .any(|l| l.contains("setpoint_rate = 5 Hz must be 20 to 500")),
            "{e:?}"
        );
        assert!(
            e.iter()
                .any(|l| l.contains("min[2] = 0 is not below max[2] = 0")),
            "{e:?}"
        );
    }
}
