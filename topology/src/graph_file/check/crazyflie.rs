//! An agent's `vehicle = { crazyflie = "URI", origin }` and `[crazyflie]`: the Crazyflies
//! of a swarm, reached over CRTP by Crazyradio (`radio://`), USB (`usb://`) or, simulated,
//! UDP (`udp://`). What every family shares is `fleet.rs`.

use std::net::SocketAddr;

use super::super::raw::{RawAgentVehicle, RawFile};
use super::super::{
    CfLink, CfVehicle, Feedback, Fence, FollowerSpec, DEFAULT_CF_SETPOINT_RATE, DEFAULT_LOW_BATTERY,
};
use super::fleet::agent_name;
use super::top::Top;
use super::Validator;

/// The slowest and the fastest `[crazyflie] setpoint_rate`, Hz: the commander's watchdog
/// levels a vehicle whose setpoints stop for 500 ms, so 20 Hz leaves ten in that window;
/// above 500 Hz a radio shared by five vehicles would drop packets (its acknowledged link
/// carries about 1,000 packets a second in all).
const CF_SETPOINT_RATES: (f64, f64) = (20.0, 500.0);

/// The range of `low_battery`, V: a 1S LiPo is 3.0 V empty and 4.2 V full.
const LOW_BATTERY_RANGE: (f64, f64) = (3.0, 4.2);

/// The Crazyradio data rates a `radio://` URI may name, and the one `crazyflie-link` 0.5
/// flies (it reads the rate and ignores it: a vehicle set to another never answers).
const RATES: &[&str] = &["250K", "1M", "2M"];
const LINK_RATE: &str = "2M";

impl Validator<'_> {
    /// One agent's `vehicle = { crazyflie = "URI", origin }`; `seen` has the addresses of
    /// the agents before it.
    pub(super) fn cf_entry(
        &mut self,
        i: usize,
        v: &RawAgentVehicle,
        seen: &mut Vec<(String, usize)>,
    ) -> Option<CfVehicle> {
        let uri = v.crazyflie.as_ref()?;
        let before = self.errors.len();
        let text = uri.get_ref().trim().to_string();
        let link = match parse_uri(&text) {
            Ok(link) => Some(link),
            Err(why) => {
                self.err(
                    uri.span(),
                    format!("{}'s vehicle crazyflie = {text:?}: {why}", agent_name(i)),
                );
                None
            }
        };
        self.own_address(i, "crazyflie", &canonical(&text), uri.span(), seen);
        let origin = self.origin(i, v.origin.as_ref());
        if self.errors.len() > before {
            return None;
        }
        Some(CfVehicle {
            uri: text,
            link: link?,
            origin,
        })
    }

    /// `[crazyflie]` itself: rate, battery floor, and a fence that holds the starts of the
    /// Crazyflie `agents`; and the feedback a Crazyflie can fly.
    pub(super) fn cf_ground(
        &mut self,
        raw: &RawFile,
        top: &Top,
        followers: &[FollowerSpec],
        agents: &[usize],
    ) -> Option<(f64, Fence, f64)> {
        let t = raw.crazyflie.as_ref()?;
        let c = t.get_ref();
        if let Some(f) = raw
            .vehicle
            .as_ref()
            .and_then(|v| v.get_ref().feedback.as_ref())
        {
            if *f.get_ref() == Feedback::Measured {
                self.err(
                    f.span(),
                    "feedback = \"measured\" sends an acceleration-only setpoint, and a Crazyflie's commander takes none (its setpoints carry a position or a velocity to hold): Crazyflies fly feedback = \"reference\", the law's p, v and sat(u) as one full-state setpoint",
                );
            }
        }
        let setpoint_rate = self.setpoint_rate(
            c.setpoint_rate.as_ref(),
            "crazyflie",
            DEFAULT_CF_SETPOINT_RATE,
            CF_SETPOINT_RATES,
            "the commander's watchdog levels a vehicle whose setpoints stop for 500 ms, and a shared radio carries about 1,000 packets a second",
        );
        let low_battery = match &c.low_battery {
            None => DEFAULT_LOW_BATTERY,
            Some(b) => {
                let x = *b.get_ref();
                let (lo, hi) = LOW_BATTERY_RANGE;
                if !(x.is_finite() && (lo..=hi).contains(&x)) {
                    self.err(
                        b.span(),
                        format!("crazyflie.low_battery = {x} V must be {lo} to {hi} (a 1S LiPo: 3.0 V empty, 4.2 V full; 3.3 is usual)"),
                    );
                }
                x
            }
        };
        let Some(f) = &c.fence else {
            self.err(
                t.span(),
                "[crazyflie] needs fence = { min = [x, y, z], max = [x, y, z] } (world frame, m): no setpoint outside it is ever sent",
            );
            return None;
        };
        let fence = self.fence(f, "crazyflie", raw, top, followers, agents)?;
        Some((setpoint_rate, fence, low_battery))
    }
}

/// The link of a Crazyflie URI, or what is wrong with it. The forms are Bitcraze's:
/// `radio://N/CHANNEL/RATE/ADDRESS` as `crazyflie-link` parses it (all three path parts,
/// channel 0 to 125, rate 250K, 1M or 2M, an address of up to 10 hex digits, options
/// after `?`), `usb://N` (the N-th Crazyflie on USB, as cflib counts, or its serial as
/// `crazyflie-link` lists it) and `udp://IP:PORT` (cflib's UDP driver; CrazySim).
pub(crate) fn parse_uri(uri: &str) -> Result<CfLink, String> {
    let Some((scheme, rest)) = uri.split_once("://") else {
        return Err(
            "is no Crazyflie URI: use \"radio://0/80/2M/E7E7E7E701\", \"usb://0\" or \"udp://127.0.0.1:19850\""
                .into(),
        );
    };
    match scheme {
        "udp" => rest.parse::<SocketAddr>().map(CfLink::Udp).map_err(|_| {
            format!("{rest:?} is no IP:PORT (e.g. \"udp://127.0.0.1:19851\"; a host name is not looked up: give its address)")
        }),
        "usb" => {
            if !rest.is_empty() && rest.chars().all(|c| c.is_ascii_alphanumeric()) {
                Ok(CfLink::Usb)
            } else {
                Err(format!("{rest:?} is no USB device: give its index (\"usb://0\") or its serial as `crazyflie-link` scans it"))
            }
        }
        "radio" => {
            let path = rest.split_once('?').map_or(rest, |(p, _)| p);
            let parts: Vec<&str> = path.split('/').collect();
            let [radio, channel, rate, address] = parts[..] else {
                return Err(format!(
                    "{rest:?} is not N/CHANNEL/RATE/ADDRESS: write all four, as in \"radio://0/80/2M/E7E7E7E701\" (crazyflie-link needs the rate and the address)"
                ));
            };
            if radio.parse::<u8>().is_err() {
                return Err(format!("radio {radio:?} is no Crazyradio index (0 for the first)"));
            }
            match channel.parse::<u8>() {
                Ok(c) if c <= 125 => {}
                _ => return Err(format!("channel {channel:?} is not 0 to 125")),
            }
            if !RATES.contains(&rate) {
                return Err(format!("rate {rate:?} is none of {RATES:?}"));
            }
            if rate != LINK_RATE {
                return Err(format!(
                    "rate {rate:?}: Bitcraze's crazyflie-link 0.5 flies every radio link at {LINK_RATE}, so a vehicle set to {rate} would never answer: set the vehicle to {LINK_RATE} (the Crazyflie client's Connect > Configure 2.x) and write {LINK_RATE}"
                ));
            }
            if address.is_empty()
                || address.len() > 10
                || !address.chars().all(|c| c.is_ascii_hexdigit())
            {
                return Err(format!(
                    "address {address:?} is not up to 10 hex digits (a Crazyflie's default is E7E7E7E7E7)"
                ));
            }
            Ok(CfLink::Radio)
        }
        other => Err(format!(
            "scheme {other:?} is none of radio://, usb:// or udp:// (the links Bitcraze's libraries speak)"
        )),
    }
}

/// A URI as the same vehicle is named whatever its case, options, radio or rate: two
/// agents on one channel and address (or on one USB index) are one vehicle.
fn canonical(uri: &str) -> String {
    let base = uri.split_once('?').map_or(uri, |(b, _)| b);
    if let Some(rest) = base.strip_prefix("radio://") {
        let parts: Vec<String> = rest.split('/').map(str::to_uppercase).collect();
        if let [_, channel, _, address] = &parts[..] {
            // the address's leading zeros are implied (crazyflie-link pads it to 10 digits)
            let channel = channel
                .parse::<u8>()
                .map_or(channel.clone(), |c| c.to_string());
            return format!("radio://{channel}/{address:0>10}");
        }
    } else if let Some(rest) = base.strip_prefix("usb://") {
        if let Ok(n) = rest.parse::<u32>() {
            return format!("usb://{n}");
        }
    }
    base.to_string()
}

#[cfg(test)]
mod tests {
    use super::super::super::{CfLink, Swarm};
    use super::{canonical, parse_uri};
    use std::path::Path;

    /// A flyable swarm of two Crazyflies (or a mix), `extra` lines where they go.
    fn file(top: &str, tables: &str, leader_vehicle: &str, follower_vehicle: &str) -> String {
        format!(
            "name = \"c\"\nprotocol = \"adaptive\"\nmodel = \"quadrotor\"\ndim = 2\nepsilon = 0.1\ndt = 0.01\nduration = 1.0\n{top}\n[vehicle]\naltitude = 1.0\ntakeoff_speed = 0.3\n{tables}\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n{leader_vehicle}\n[followers]\ninput_bound = 2.0\n[[follower]]\nid = 1\np = [1.0, 0.0]\n{follower_vehicle}\n[graph]\nedges = [\"0 -> 1\"]\n"
        )
    }

    const RT: &str = "mode = \"realtime\"";
    const CF: &str = "[crazyflie]\nfence = { min = [-2.0, -2.0, 0.0], max = [2.0, 2.0, 2.0] }";
    const MAV: &str = "[mavlink]\nfence = { min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 2.5] }";
    const LV: &str =
        "vehicle = { crazyflie = \"udp://127.0.0.1:19850\", origin = [0.0, 0.0, 0.0] }";
    const FV: &str = "vehicle = { crazyflie = \"radio://0/80/2M/E7E7E7E701\" }";

    fn errors(text: &str) -> Vec<String> {
        match Swarm::parse(text, Path::new("c.toml")) {
            Ok(_) => Vec::new(),
            Err(e) => e.to_string().lines().map(str::to_string).collect(),
        }
    }

    #[test]
    fn a_swarm_of_crazyflies_is_read_with_its_defaults() {
        let s = Swarm::parse(&file(RT, CF, LV, FV), Path::new("c.toml")).unwrap();
        assert!(s.mavlink.is_none() && s.flies_vehicles());
        let c = s.crazyflie.expect("crazyflies");
        assert_eq!((c.setpoint_rate, c.low_battery), (100.0, 3.3));
        let v = |i: usize| c.vehicles[i].clone().expect("a Crazyflie");
        assert_eq!(v(0).link, CfLink::Udp("127.0.0.1:19850".parse().unwrap()));
        assert_eq!(v(1).link, CfLink::Radio);
        assert_eq!(v(1).uri, "radio://0/80/2M/E7E7E7E701");
        assert_eq!(c.fence.max, [2.0, 2.0, 2.0]);
    }

    #[test]
    fn a_mixed_swarm_keeps_each_family_to_its_table_and_fence() {
        let mv = "vehicle = { mavlink = \"udpin:0.0.0.0:14541\", autopilot = \"px4\" }";
        let s = Swarm::parse(
            &file(RT, &format!("{CF}\n{MAV}"), LV, mv),
            Path::new("c.toml"),
        )
        .unwrap();
        let (m, c) = (s.mavlink.unwrap(), s.crazyflie.unwrap());
        assert!(m.vehicles[0].is_none() && m.vehicles[1].is_some());
        assert!(c.vehicles[0].is_some() && c.vehicles[1].is_none());
        // the follower at x = 1 flies MAVLink: only the [mavlink] fence must hold it
        let narrow = "[crazyflie]\nfence = { min = [-0.5, -0.5, 0.0], max = [0.5, 0.5, 2.0] }";
        assert!(errors(&file(RT, &format!("{narrow}\n{MAV}"), LV, mv)).is_empty());
        let e = errors(&file(RT, &format!("{narrow}\n{MAV}"), mv, LV));
        assert!(
            e.iter().any(
                |l| l.contains("follower 1's start [1.0, 0.0, 1.0] is outside crazyflie.fence")
            ),
            "{e:?}"
        );
        // each family needs its table, and a table needs its family
        let e = errors(&file(RT, CF, LV, mv));
        assert!(
            e.iter()
                .any(|l| l.contains("a swarm of MAVLink vehicles needs a [mavlink] table")),
            "{e:?}"
        );
        let e = errors(&file(RT, &format!("{CF}\n{MAV}"), LV, FV));
        assert!(
            e.iter()
                .any(|l| l.contains("[mavlink] is for MAVLink vehicles, and no agent flies one")),
            "{e:?}"
        );
    }

    #[test]
    fn crazyflies_fly_the_reference_in_real_time() {
        let measured = file(RT, CF, LV, FV).replace(
            "takeoff_speed = 0.3",
            "takeoff_speed = 0.3\nfeedback = \"measured\"",
        );
        let e = errors(&measured);
        assert!(
            e.iter()
                .any(|l| l.contains("c.toml:12:12")
                    && l.contains("a Crazyflie's commander takes none")),
            "{e:?}"
        );
        let e = errors(&file("", CF, LV, FV));
        assert!(
            e.iter()
                .any(|l| l.contains("a swarm of Crazyflies flies in real time only")),
            "{e:?}"
        );
        let e = errors(&file(RT, "", LV, FV));
        assert!(
            e.iter()
                .any(|l| l.contains("a swarm of Crazyflies needs a [crazyflie] table")),
            "{e:?}"
        );
        let e = errors(&file(
            RT,
            "[crazyflie]\nsetpoint_rate = 1000.0\nlow_battery = 2.5",
            LV,
            FV,
        ));
        assert!(
            e.iter()
                .any(|l| l.contains("crazyflie.setpoint_rate = 1000 Hz must be 20 to 500")),
            "{e:?}"
        );
        assert!(
            e.iter()
                .any(|l| l.contains("crazyflie.low_battery = 2.5 V must be 3 to 4.2")),
            "{e:?}"
        );
        assert!(
            e.iter().any(|l| l.contains("[crazyflie] needs fence")),
            "{e:?}"
        );
    }

    #[test]
    fn bad_entries_are_named_at_their_line() {
        let e = errors(&file(
            RT,
            CF,
            "vehicle = { crazyflie = \"radio://0/80\" }",
            FV,
        ));
        assert!(
            e.iter()
                .any(|l| l.contains("c.toml:17:") && l.contains("write all four")),
            "{e:?}"
        );
        let e = errors(&file(
            RT,
            CF,
            "vehicle = { crazyflie = \"radio://0/80/2M/e7e7e7e701?safelink=0\" }",
            FV,
        ));
        assert!(e.iter().any(|l| l.contains("is the leader's too")), "{e:?}");
        let e = errors(&file(
            RT,
            CF,
            "vehicle = { crazyflie = \"udp://127.0.0.1:1\", autopilot = \"px4\" }",
            FV,
        ));
        assert!(e.iter().any(|l| l.contains("remove autopilot")), "{e:?}");
        let e = errors(&file(
            RT,
            CF,
            "vehicle = { crazyflie = \"udp://127.0.0.1:1\", mavlink = \"udpin:0.0.0.0:1\" }",
            FV,
        ));
        assert!(
            e.iter()
                .any(|l| l.contains("has both mavlink and crazyflie")),
            "{e:?}"
        );
        let fast = "[crazyflie]\nsetpoint_rate = 400.0\nfence = { min = [-2.0, -2.0, 0.0], max = [2.0, 2.0, 2.0] }";
        let radio = "vehicle = { crazyflie = \"radio://0/80/2M/E7E7E7E702\" }";
        let e = errors(&file(RT, fast, radio, FV));
        assert!(
            e.iter().any(|l| l.contains("c.toml:13:17")
                && l.contains("2 Crazyflies on Crazyradio 0 at crazyflie.setpoint_rate = 400 Hz are 800 setpoints a second")),
            "{e:?}"
        );
        assert!(errors(&file(RT, &fast.replace("400.0", "300.0"), radio, FV)).is_empty());
        let e = errors(&file(RT, CF, "vehicle = { origin = [0.0, 0.0, 0.0] }", FV));
        assert!(e.iter().any(|l| l.contains("names no link")), "{e:?}");
    }

    #[test]
    fn uris_are_parsed_as_bitcrazes_libraries_take_them() {
        assert_eq!(parse_uri("usb://0"), Ok(CfLink::Usb));
        assert_eq!(
            parse_uri("radio://1/125/2M/E7?timeout=200"),
            Ok(CfLink::Radio)
        );
        for (bad, why) in [
            (
                "radio://0/126/2M/E7E7E7E7E7",
                "channel \"126\" is not 0 to 125",
            ),
            ("radio://0/80/3M/E7E7E7E7E7", "rate \"3M\" is none of"),
            (
                "radio://0/80/250K/E7E7E7E7E7",
                "flies every radio link at 2M",
            ),
            ("radio://0/80/2M/E7E7E7E7E7E7", "not up to 10 hex digits"),
            ("radio://x/80/2M/E7", "no Crazyradio index"),
            ("udp://localhost:19850", "is no IP:PORT"),
            ("usb://", "is no USB device"),
            (
                "serial:///dev/ttyACM0",
                "none of radio://, usb:// or udp://",
            ),
            ("E7E7E7E7E7", "is no Crazyflie URI"),
        ] {
            let e = parse_uri(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
        assert_eq!(
            canonical("radio://0/80/2M/e7"),
            canonical("radio://1/80/2M/00000000E7?safelink=0")
        );
        assert_ne!(
            canonical("radio://0/80/2M/E7"),
            canonical("radio://0/81/2M/E7")
        );
        // a rate or a leading zero does not make another vehicle
        assert_eq!(
            canonical("radio://0/080/1M/E7"),
            canonical("radio://0/80/2M/E7")
        );
        assert_eq!(canonical("usb://00"), canonical("usb://0"));
    }
}
