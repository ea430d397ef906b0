//! Every agent's `vehicle = { ... }` together: a swarm of real (or protocol-simulated)
//! vehicles, MAVLink ones (`mavlink.rs`), Crazyflies (`crazyflie.rs`) or a mix. A file
//! gives every agent a vehicle or none; such a file flies quadrotors in real time on one
//! host, takes off and lands, and keeps every setpoint in its family's fence, so that what
//! would put a vehicle where it should not be is an error here, before anything connects
//! to it.

use std::ops::Range;

use toml::Spanned;

use super::super::raw::{RawAgentVehicle, RawFence, RawFile};
use super::super::{
    CfVehicle, CrazyflieSpec, Fence, FollowerSpec, MavVehicle, MavlinkSpec, Mode, Model,
};
use super::top::Top;
use super::Validator;

/// A follower's `vehicle` entry by its id, with the span of the id.
type ById<'r> = (usize, &'r Option<Spanned<RawAgentVehicle>>, Range<usize>);

/// The vehicle families, by the key that names an agent's vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Family {
    /// `vehicle = { mavlink = "...", autopilot = "..." }`
    Mavlink,
    /// `vehicle = { crazyflie = "..." }`
    Crazyflie,
}

impl Family {
    /// What the messages call a swarm of this family.
    pub(super) fn vehicles(self) -> &'static str {
        match self {
            Family::Mavlink => "MAVLink vehicles",
            Family::Crazyflie => "Crazyflies",
        }
    }

    /// The table of the family's ground side.
    pub(super) fn table(self) -> &'static str {
        match self {
            Family::Mavlink => "mavlink",
            Family::Crazyflie => "crazyflie",
        }
    }
}

/// The setpoints one Crazyradio carries a second, at most: at 2M each packet and its
/// acknowledgement take about 1 ms with the radio's turnaround, and the telemetry rides in
/// the acknowledgements; 600 leaves room for resends (docs/crazyflie.md).
const RADIO_PACKETS: f64 = 600.0;

/// The vehicles of a file, as the swarm keeps them.
pub(in crate::graph_file) type Vehicles = (Option<MavlinkSpec>, Option<CrazyflieSpec>);

impl Validator<'_> {
    /// The vehicles of the file by family, `(None, None)` when it has none (or errors,
    /// which are in `errors`).
    pub(in crate::graph_file) fn vehicles(
        &mut self,
        raw: &RawFile,
        top: &Top,
        followers: &[FollowerSpec],
    ) -> Vehicles {
        // index = agent id: the leader's, then the followers' in id order
        let mut given: Vec<Option<&Spanned<RawAgentVehicle>>> =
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
        if with.is_empty() {
            if let Some(t) = &raw.mavlink {
                self.err(
                    t.span(),
                    "[mavlink] is for a swarm of MAVLink vehicles, and no agent has a vehicle = { mavlink = ..., autopilot = ... }: give every agent one, or remove [mavlink]",
                );
            }
            if let Some(t) = &raw.crazyflie {
                self.err(
                    t.span(),
                    "[crazyflie] is for a swarm of Crazyflies, and no agent has a vehicle = { crazyflie = \"URI\" }: give every agent one, or remove [crazyflie]",
                );
            }
            return (None, None);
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
                    "{} ha{} no vehicle while {} of the {} agents do: a file gives every agent a vehicle = {{ mavlink = ..., autopilot = ... }} or {{ crazyflie = \"URI\" }} (a real swarm) or none (simulated)",
                    without.join(", "),
                    if without.len() == 1 { "s" } else { "ve" },
                    with.len(),
                    given.len()
                ),
            );
        }
        // each entry's family, from its keys
        let families: Vec<Option<Family>> = given
            .iter()
            .enumerate()
            .map(|(i, v)| v.and_then(|v| self.family(i, v)))
            .collect();
        let has = |f: Family| families.contains(&Some(f));
        let words = match (has(Family::Mavlink), has(Family::Crazyflie)) {
            (true, false) => Family::Mavlink.vehicles(),
            (false, true) => Family::Crazyflie.vehicles(),
            _ => "vehicles",
        };
        let first_vehicle = given[with[0]].map_or(0..0, |v| v.span());
        self.flight_rules(raw, top, first_vehicle.clone(), words);

        let mut mav: Vec<Option<MavVehicle>> = vec![None; given.len()];
        let mut cf: Vec<Option<CfVehicle>> = vec![None; given.len()];
        let mut seen: Vec<(String, usize)> = Vec::new();
        for (i, (v, f)) in given.iter().zip(&families).enumerate() {
            let (Some(v), Some(f)) = (v, f) else {
                continue;
            };
            match f {
                Family::Mavlink => mav[i] = self.mav_entry(i, v.get_ref(), &mut seen),
                Family::Crazyflie => cf[i] = self.cf_entry(i, v.get_ref(), &mut seen),
            }
        }
        let agents_of = |f: Family| -> Vec<usize> {
            (0..families.len())
                .filter(|&i| families[i] == Some(f))
                .collect()
        };
        let mavlink = self.family_table(
            Family::Mavlink,
            raw.mavlink.as_ref().map(|t| t.span()),
            &agents_of(Family::Mavlink),
            first_vehicle.clone(),
            |v| v.mav_ground(raw, top, followers, &agents_of(Family::Mavlink)),
        );
        let crazyflie = self.family_table(
            Family::Crazyflie,
            raw.crazyflie.as_ref().map(|t| t.span()),
            &agents_of(Family::Crazyflie),
            first_vehicle,
            |v| v.cf_ground(raw, top, followers, &agents_of(Family::Crazyflie)),
        );
        if let Some(Some((rate, _, _))) = &crazyflie {
            self.radio_load(raw, &cf, *rate);
        }
        if self.errors.len() > before {
            return (None, None);
        }
        let mavlink = match mavlink {
            Some(Some((system_id, setpoint_rate, fence))) => Some(MavlinkSpec {
                system_id,
                component_id: super::mavlink::GROUND_COMPONENT,
                setpoint_rate,
                fence,
                vehicles: mav,
            }),
            _ => None,
        };
        let crazyflie = match crazyflie {
            Some(Some((setpoint_rate, fence, low_battery))) => Some(CrazyflieSpec {
                setpoint_rate,
                fence,
                low_battery,
                vehicles: cf,
            }),
            _ => None,
        };
        (mavlink, crazyflie)
    }

    /// The setpoints a Crazyradio must carry: every Crazyflie on it at the setpoint rate,
    /// at most [`RADIO_PACKETS`] a second (a setpoint a packet, each acknowledged), or the
    /// vehicles' setpoints would queue behind one another and arrive late.
    fn radio_load(&mut self, raw: &RawFile, cf: &[Option<CfVehicle>], rate: f64) {
        let mut per_radio: Vec<(String, usize)> = Vec::new();
        for v in cf.iter().flatten() {
            let Some(radio) = v
                .uri
                .strip_prefix("radio://")
                .and_then(|r| r.split('/').next())
            else {
                continue;
            };
            match per_radio.iter_mut().find(|(r, _)| r == radio) {
                Some((_, n)) => *n += 1,
                None => per_radio.push((radio.to_string(), 1)),
            }
        }
        let Some((radio, n)) = per_radio.into_iter().max_by_key(|(_, n)| *n) else {
            return;
        };
        if rate * n as f64 > RADIO_PACKETS {
            let span = raw.crazyflie.as_ref().map_or(0..0, |t| {
                t.get_ref()
                    .setpoint_rate
                    .as_ref()
                    .map_or(t.span(), |r| r.span())
            });
            self.err(
                span,
                format!(
                    "{n} Crazyflies on Crazyradio {radio} at crazyflie.setpoint_rate = {rate} Hz are {} setpoints a second, and one radio carries about {RADIO_PACKETS}: lower setpoint_rate, or put some on a second Crazyradio (radio://1/...) on another channel",
                    rate * n as f64
                ),
            );
        }
    }

    /// Which family an agent's `vehicle = { ... }` is, from its keys.
    fn family(&mut self, i: usize, v: &Spanned<RawAgentVehicle>) -> Option<Family> {
        let r = v.get_ref();
        match (r.mavlink.is_some(), r.crazyflie.is_some()) {
            (true, false) => {
                if r.autopilot.is_none() {
                    self.err(
                        v.span(),
                        format!(
                            "{}'s vehicle has mavlink and no autopilot: add autopilot = \"px4\" or \"ardupilot\"",
                            agent_name(i)
                        ),
                    );
                    return None;
                }
                Some(Family::Mavlink)
            }
            (false, true) => {
                if let Some(a) = &r.autopilot {
                    self.err(
                        a.span(),
                        format!(
                            "{}'s vehicle is a Crazyflie, whose firmware is Bitcraze's: remove autopilot (it is for vehicle = {{ mavlink = ... }})",
                            agent_name(i)
                        ),
                    );
                    return None;
                }
                Some(Family::Crazyflie)
            }
            (true, true) => {
                self.err(
                    v.span(),
                    format!(
                        "{}'s vehicle has both mavlink and crazyflie: one vehicle speaks one protocol, keep the one it speaks",
                        agent_name(i)
                    ),
                );
                None
            }
            (false, false) => {
                self.err(
                    v.span(),
                    format!(
                        "{}'s vehicle names no link: give vehicle = {{ mavlink = \"udpin:IP:PORT\", autopilot = \"px4\" }} or vehicle = {{ crazyflie = \"radio://0/80/2M/E7E7E7E701\" }}",
                        agent_name(i)
                    ),
                );
                None
            }
        }
    }

    /// A family's table: needed when `agents` fly the family, refused when none does.
    /// `Some(x)` is what `read` made of a table that agents need (itself `None` on an
    /// error), `None` when the family flies no agent.
    fn family_table<T>(
        &mut self,
        family: Family,
        table: Option<Range<usize>>,
        agents: &[usize],
        first_vehicle: Range<usize>,
        read: impl FnOnce(&mut Self) -> Option<T>,
    ) -> Option<Option<T>> {
        match (table, agents.is_empty()) {
            (None, true) => None,
            (Some(span), true) => {
                self.err(
                    span,
                    format!(
                        "[{}] is for {}, and no agent flies one: remove [{}], or give the agents that fly one their vehicle",
                        family.table(),
                        family.vehicles(),
                        family.table()
                    ),
                );
                None
            }
            (None, false) => {
                self.err(
                    first_vehicle,
                    format!(
                        "a swarm of {} needs a [{}] table with a fence = {{ min = [x, y, z], max = [x, y, z] }} (world frame, m): no setpoint outside it is ever sent",
                        family.vehicles(),
                        family.table()
                    ),
                );
                Some(None)
            }
            (Some(_), false) => Some(read(self)),
        }
    }

    /// What a swarm of real vehicles must be: quadrotors with a take-off, in real time,
    /// on one host. `words` names the swarm's vehicles in the messages.
    fn flight_rules(&mut self, raw: &RawFile, top: &Top, at: Range<usize>, words: &str) {
        if top.model != Model::Quadrotor {
            self.err(
                raw.model.as_ref().map_or(at.clone(), |m| m.span()),
                format!("agents with {words} fly quadrotors: set model = \"quadrotor\" and give a [vehicle] table (feedback, altitude, takeoff_speed)"),
            );
        } else {
            match &raw.vehicle {
                Some(t) if t.get_ref().takeoff_speed.is_some() => {}
                Some(t) => self.err(
                    t.span(),
                    format!("{words} start on the ground and land at the end: give [vehicle] takeoff_speed (m/s, e.g. 0.3)"),
                ),
                None => self.err(
                    at.clone(),
                    format!("{words} start on the ground and land at the end: add a [vehicle] table with takeoff_speed (m/s, e.g. 0.3), feedback and, with dim = 2, altitude"),
                ),
            }
        }
        match &raw.mode {
            Some(_) if top.mode == Mode::Realtime => {}
            Some(m) => self.err(
                m.span(),
                format!("a swarm of {words} flies in real time only: set mode = \"realtime\""),
            ),
            None => self.err(
                at.clone(),
                format!("a swarm of {words} flies in real time only: add mode = \"realtime\" at the top of the file"),
            ),
        }
        if let Some(h) = raw.host.first() {
            self.err(
                h.span(),
                format!("{words} and [[host]] tables together are not supported: the vehicle link runs beside the agents on one host (reach remote vehicles over UDP instead: docs/real-vehicles.md)"),
            );
        }
    }

    /// A family's `fence`: a box with the ground in it that holds the starts of `agents`
    /// (index = agent id) and the ground below them.
    pub(super) fn fence(
        &mut self,
        f: &Spanned<RawFence>,
        table: &str,
        raw: &RawFile,
        top: &Top,
        followers: &[FollowerSpec],
        agents: &[usize],
    ) -> Option<Fence> {
        let min = self.point(&f.get_ref().min, &format!("{table}.fence.min"));
        let max = self.point(&f.get_ref().max, &format!("{table}.fence.max"));
        if let Some(r) = (0..3).find(|&r| min[r] >= max[r]) {
            self.err(
                f.span(),
                format!(
                    "{table}.fence: min[{r}] = {} is not below max[{r}] = {}: min is the lower corner, max the upper",
                    min[r], max[r]
                ),
            );
            return None;
        }
        if min[2] > 0.0 {
            self.err(
                f.get_ref().min.span(),
                format!(
                    "{table}.fence.min z = {} is above the ground (z = 0), where the vehicles take off from and land: set it to 0 or below",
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
        if agents.contains(&0) && leader_p.len() == top.dim {
            let s = start(leader_p);
            if !fence.contains(&s) {
                self.err(
                    raw.leader.get_ref().p.span(),
                    format!("the leader's start {s:?} is outside {table}.fence: widen the fence or move the start"),
                );
            }
        }
        for f in followers.iter().filter(|f| agents.contains(&f.id)) {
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
                        "follower {}'s start {s:?} is outside {table}.fence: widen the fence or move the start",
                        f.id
                    ),
                );
            }
        }
        Some(fence)
    }

    /// A setpoint rate of `table`, Hz, from `min` to `max` (`why` says why not slower).
    pub(super) fn setpoint_rate(
        &mut self,
        r: Option<&Spanned<f64>>,
        table: &str,
        default: f64,
        (min, max): (f64, f64),
        why: &str,
    ) -> f64 {
        let Some(r) = r else {
            return default;
        };
        let x = *r.get_ref();
        if !(x.is_finite() && (min..=max).contains(&x)) {
            self.err(
                r.span(),
                format!("{table}.setpoint_rate = {x} Hz must be {min} to {max} ({why})"),
            );
        }
        x
    }

    /// An agent's `origin`, [0, 0, 0] unless given.
    pub(super) fn origin(&mut self, i: usize, o: Option<&Spanned<Vec<f64>>>) -> [f64; 3] {
        match o {
            None => [0.0; 3],
            Some(o) => self.point(o, &format!("{}'s vehicle origin", agent_name(i))),
        }
    }

    /// An address no other agent's vehicle has (`seen`: those before agent `i`).
    pub(super) fn own_address(
        &mut self,
        i: usize,
        key: &str,
        address: &str,
        span: Range<usize>,
        seen: &mut Vec<(String, usize)>,
    ) {
        if let Some((_, other)) = seen.iter().find(|(a, _)| a == address) {
            self.err(
                span,
                format!(
                    "{}'s vehicle {key} = {address:?} is {}'s too: give each vehicle its own {}",
                    agent_name(i),
                    agent_name(*other),
                    if key == "mavlink" { "port" } else { "address" }
                ),
            );
        }
        seen.push((address.to_string(), i));
    }

    /// Three finite numbers.
    pub(super) fn point(&mut self, v: &Spanned<Vec<f64>>, what: &str) -> [f64; 3] {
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
pub(super) fn agent_name(i: usize) -> String {
    if i == 0 {
        "the leader".to_string()
    } else {
        format!("follower {i}")
    }
}
