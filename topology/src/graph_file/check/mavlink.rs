//! Every agent's `vehicle = { mavlink, autopilot, origin }` and `[mavlink]`: a swarm of
//! real (or MAVLink-simulated) vehicles. A file gives every agent a vehicle or none; such
//! a file flies quadrotors in real time, takes off and lands, and keeps every setpoint in
//! its fence, so that what would put a vehicle where it should not be is an error here,
//! before anything connects to it.

use std::net::SocketAddr;
use std::ops::Range;

use toml::Spanned;

use super::super::raw::{RawFile, RawMavVehicle, RawMavlink};
use super::super::{
    Autopilot, Fence, FollowerSpec, MavVehicle, MavlinkSpec, Mode, Model, DEFAULT_SETPOINT_RATE,
    DEFAULT_SYSTEM_ID, MIN_SETPOINT_RATE,
};
use super::top::Top;
use super::Validator;

/// The fastest `setpoint_rate` accepted, Hz: an autopilot's offboard input is not read
/// faster, and a radio link would be flooded long before.
const MAX_SETPOINT_RATE: f64 = 500.0;

/// `MAV_COMP_ID_MISSIONPLANNER`: the component id a ground station sends from.
const GROUND_COMPONENT: u8 = 190;

/// The connection schemes the vehicle link speaks (UDP only: a serial radio is reached
/// through a MAVLink router on its computer).
const SCHEMES: &[&str] = &["udpin", "udpout"];

/// A follower's `vehicle` entry by its id, with the span of the id.
type ById<'r> = (usize, &'r Option<Spanned<RawMavVehicle>>, Range<usize>);

/// The autopilots by their graph-file name.
const AUTOPILOTS: &[(&str, Autopilot)] =
    &[("px4", Autopilot::Px4), ("ardupilot", Autopilot::Ardupilot)];

impl Validator<'_> {
    /// The MAVLink vehicles of the file, `None` when it has none (or errors, which are
    /// in `errors`).
    pub(in crate::graph_file) fn mavlink(
        &mut self,
        raw: &RawFile,
        top: &Top,
        followers: &[FollowerSpec],
    ) -> Option<MavlinkSpec> {
        // index = agent id: the leader's, then the followers' in id order
        let mut given: Vec<Option<&Spanned<RawMavVehicle>>> =
            vec![raw.leader.get_ref().vehicle.as_ref()];
        let mut spans: Vec<Range<usize>> = vec![raw.leader.span()];
        let mut by_id: Vec<ById<'_>> = raw
            .follower
            .iter()
            .map(|f| (*f.id.get_ref() as usize, &f.vehicle, f.id.span()))
            .collect();
        by_id.sort_by_key(|(id, _, _)| *id);
        for (_, v, span) in by_id {
            given.push(v.as_ref());
            spans.push(span);
        }
        let with: Vec<usize> = (0..given.len()).filter(|&i| given[i].is_some()).collect();
        let table = raw.mavlink.as_ref();
        if with.is_empty() {
            if let Some(t) = table {
                self.err(
                    t.span(),
                    "[mavlink] is for a swarm of MAVLink vehicles, and no agent has a vehicle = { mavlink = ..., autopilot = ... }: give every agent one, or remove [mavlink]",
                );
            }
            return None;
        }
        let before = self.errors.len();
        if with.len() < given.len() {
            let without: Vec<String> = (0..given.len())
                .filter(|i| given[*i].is_none())
                .map(agent_name)
                .collect();
            let first = (0..given.len()).find(|i| given[*i].is_none()).unwrap_or(0);
            self.err(
                spans[first].clone(),
                format!(
                    "{} ha{} no vehicle while {} of the {} agents do: a file gives every agent a vehicle = {{ mavlink = ..., autopilot = ... }} (a real swarm) or none (simulated)",
                    without.join(", "),
                    if without.len() == 1 { "s" } else { "ve" },
                    with.len(),
                    given.len()
                ),
            );
        }
        let first_vehicle = given[with[0]].map_or(0..0, |v| v.span());
        self.flight_rules(raw, top, first_vehicle.clone());

        let mut vehicles = Vec::with_capacity(given.len());
        let mut seen: Vec<(String, usize)> = Vec::new();
        for (i, v) in given.iter().enumerate() {
            let Some(v) = v else {
                vehicles.push(None);
                continue;
            };
            vehicles.push(self.vehicle_entry(i, v.get_ref(), &mut seen));
        }
        let spec = match table {
            None => {
                self.err(
                    first_vehicle,
                    "a swarm of MAVLink vehicles needs a [mavlink] table with a fence = { min = [x, y, z], max = [x, y, z] } (world frame, m): no setpoint outside it is ever sent",
                );
                None
            }
            Some(t) => self.ground(t, raw, top, followers),
        };
        if self.errors.len() > before {
            return None;
        }
        let (system_id, setpoint_rate, fence) = spec?;
        Some(MavlinkSpec {
            system_id,
            component_id: GROUND_COMPONENT,
            setpoint_rate,
            fence,
            vehicles: vehicles.into_iter().collect::<Option<Vec<_>>>()?,
        })
    }

    /// What a swarm of real vehicles must be: quadrotors with a take-off, in real time,
    /// on one host.
    fn flight_rules(&mut self, raw: &RawFile, top: &Top, at: Range<usize>) {
        if top.model != Model::Quadrotor {
            self.err(
                raw.model.as_ref().map_or(at.clone(), |m| m.span()),
                "agents with a MAVLink vehicle fly quadrotors: set model = \"quadrotor\" and give a [vehicle] table (feedback, altitude, takeoff_speed)",
            );
        } else {
            match &raw.vehicle {
                Some(t) if t.get_ref().takeoff_speed.is_some() => {}
                Some(t) => self.err(
                    t.span(),
                    "MAVLink vehicles start on the ground and land at the end: give [vehicle] takeoff_speed (m/s, e.g. 0.3)",
                ),
                None => self.err(
                    at.clone(),
                    "MAVLink vehicles start on the ground and land at the end: add a [vehicle] table with takeoff_speed (m/s, e.g. 0.3), feedback and, with dim = 2, altitude",
                ),
            }
        }
        match &raw.mode {
            Some(m) if top.mode == Mode::Realtime => {
                let _ = m;
            }
            Some(m) => self.err(
                m.span(),
                "a swarm of MAVLink vehicles flies in real time only: set mode = \"realtime\"",
            ),
            None => self.err(
                at.clone(),
                "a swarm of MAVLink vehicles flies in real time only: add mode = \"realtime\" at the top of the file",
            ),
        }
        if let Some(h) = raw.host.first() {
            self.err(
                h.span(),
                "MAVLink vehicles and [[host]] tables together are not supported: the vehicle link runs beside the agents on one host (reach remote vehicles over UDP instead: docs/real-vehicles.md)",
            );
        }
    }

    /// One agent's `vehicle = { ... }`; `seen` has the addresses of the agents before it.
    fn vehicle_entry(
        &mut self,
        i: usize,
        v: &RawMavVehicle,
        seen: &mut Vec<(String, usize)>,
    ) -> Option<MavVehicle> {
        let before = self.errors.len();
        let address = v.mavlink.get_ref().trim().to_string();
        match address.split_once(':') {
            Some((scheme, rest)) if SCHEMES.contains(&scheme) => {
                if rest.parse::<SocketAddr>().is_err() {
                    self.err(
                        v.mavlink.span(),
                        format!(
                            "{}'s vehicle mavlink = {address:?}: {rest:?} is no IP:PORT (e.g. \"udpin:0.0.0.0:14541\"; a host name is not looked up: give its address)",
                            agent_name(i)
                        ),
                    );
                }
            }
            _ => self.err(
                v.mavlink.span(),
                format!(
                    "{}'s vehicle mavlink = {address:?} is no connection this link speaks: use \"udpin:IP:PORT\" (listen: the vehicle sends here) or \"udpout:IP:PORT\" (send to the vehicle there)",
                    agent_name(i)
                ),
            ),
        }
        if let Some((_, other)) = seen.iter().find(|(a, _)| *a == address) {
            self.err(
                v.mavlink.span(),
                format!(
                    "{}'s vehicle mavlink = {address:?} is {}'s too: give each vehicle its own port",
                    agent_name(i),
                    agent_name(*other)
                ),
            );
        }
        seen.push((address.clone(), i));
        let name = v.autopilot.get_ref().as_str();
        let autopilot = match AUTOPILOTS.iter().find(|(n, _)| *n == name) {
            Some((_, a)) => *a,
            None => {
                let names: Vec<&str> = AUTOPILOTS.iter().map(|(n, _)| *n).collect();
                self.err(
                    v.autopilot.span(),
                    format!(
                        "{}'s vehicle autopilot = {name:?} is none of {names:?}",
                        agent_name(i)
                    ),
                );
                Autopilot::Px4
            }
        };
        let origin = match &v.origin {
            None => [0.0; 3],
            Some(o) => self.point(o, &format!("{}'s vehicle origin", agent_name(i))),
        };
        (self.errors.len() == before).then_some(MavVehicle {
            address,
            autopilot,
            origin,
        })
    }

    /// `[mavlink]` itself: system id, rate, and a fence that holds every start and the
    /// ground below it.
    fn ground(
        &mut self,
        t: &Spanned<RawMavlink>,
        raw: &RawFile,
        top: &Top,
        followers: &[FollowerSpec],
    ) -> Option<(u8, f64, Fence)> {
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
        let setpoint_rate = match &m.setpoint_rate {
            None => DEFAULT_SETPOINT_RATE,
            Some(r) => {
                let x = *r.get_ref();
                if !(x.is_finite() && (MIN_SETPOINT_RATE..=MAX_SETPOINT_RATE).contains(&x)) {
                    self.err(
                        r.span(),
                        format!(
                            "mavlink.setpoint_rate = {x} Hz must be {MIN_SETPOINT_RATE} to {MAX_SETPOINT_RATE} (PX4 leaves OFFBOARD when setpoints come slower than 2 Hz; a moving reference wants tens)"
                        ),
                    );
                }
                x
            }
        };
        let Some(f) = &m.fence else {
            self.err(
                t.span(),
                "[mavlink] needs fence = { min = [x, y, z], max = [x, y, z] } (world frame, m): no setpoint outside it is ever sent",
            );
            return None;
        };
        let min = self.point(&f.get_ref().min, "mavlink.fence.min");
        let max = self.point(&f.get_ref().max, "mavlink.fence.max");
        if let Some(r) = (0..3).find(|&r| min[r] >= max[r]) {
            self.err(
                f.span(),
                format!(
                    "mavlink.fence: min[{r}] = {} is not below max[{r}] = {}: min is the lower corner, max the upper",
                    min[r], max[r]
                ),
            );
            return None;
        }
        if min[2] > 0.0 {
            self.err(
                f.get_ref().min.span(),
                format!(
                    "mavlink.fence.min z = {} is above the ground (z = 0), where the vehicles take off from and land: set it to 0 or below",
                    min[2]
                ),
            );
        }
        let fence = Fence { min, max };
        let altitude = raw
            .vehicle
            .as_ref()
            .and_then(|v| v.get_ref().altitude.as_ref())
            .map(|a| *a.get_ref());
        let start = |p: &[f64]| -> [f64; 3] {
            match (top.dim, altitude) {
                (2, h) => [p[0], p[1], h.unwrap_or(0.0)],
                _ => [p[0], p[1], p.get(2).copied().unwrap_or(0.0)],
            }
        };
        let leader_p = raw.leader.get_ref().p.get_ref();
        if leader_p.len() == top.dim {
            let s = start(leader_p);
            if !fence.contains(&s) {
                self.err(
                    raw.leader.get_ref().p.span(),
                    format!("the leader's start {s:?} is outside mavlink.fence: widen the fence or move the start"),
                );
            }
        }
        for f in followers {
            let s = start(&f.p);
            if !fence.contains(&s) {
                let span = raw
                    .follower
                    .iter()
                    .find(|r| *r.id.get_ref() as usize == f.id)
                    .map_or(0..0, |r| r.p.span());
                self.err(
                    span,
                    format!(
                        "follower {}'s start {s:?} is outside mavlink.fence: widen the fence or move the start",
                        f.id
                    ),
                );
            }
        }
        Some((system_id, setpoint_rate, fence))
    }

    /// Three finite numbers.
    fn point(&mut self, v: &Spanned<Vec<f64>>, what: &str) -> [f64; 3] {
        let x = v.get_ref();
        if x.len() != 3 || x.iter().any(|c| !c.is_finite()) {
            self.err(
                v.span(),
                format!("{what} = {x:?} must be three finite numbers [x, y, z] (world frame: east, north, up; m)"),
            );
            return [0.0; 3];
        }
        [x[0], x[1], x[2]]
    }
}

/// "the leader", "follower 3".
fn agent_name(i: usize) -> String {
    if i == 0 {
        "the leader".to_string()
    } else {
        format!("follower {i}")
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
        assert_eq!(m.vehicles[0].autopilot, super::Autopilot::Ardupilot);
        assert_eq!(m.vehicles[1].address, "udpin:0.0.0.0:14541");
        assert_eq!(m.vehicles[1].origin, [1.0, 0.0, 0.0]);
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
