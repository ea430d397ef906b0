//! Simulated MAVLink vehicles: every agent's quadrotor of a graph file with
//! `model = "quadrotor"` served as a PX4 or ArduPilot Copter vehicle on its own UDP ports,
//! the way PX4 SITL instance `i` is, so that the hardware path (`vehicle-plant`, MAVSDK,
//! pymavlink) flies here against something that behaves as the autopilots document.
//!
//! Agent `i` (0 = the leader) is MAVLink system `i + 1`, component 1 (the autopilot). It
//! sends from a UDP socket bound to `0.0.0.0:(base + 40 + i)` to `127.0.0.1:(base + i)`
//! (`--gcs HOST` replaces 127.0.0.1), and, like PX4's MAVLink UDP instance, answers
//! whoever last sent to it there. Its autopilot is the graph file's
//! `vehicle = { autopilot = ... }` (PX4 when the file has no vehicles), its local NED
//! origin the vehicle's `origin` (world ENU). It starts on the ground below its agent's
//! start, level, facing north, rotors stopped, disarmed.
//!
//! - [`autopilot`]: the autopilot's rules (modes, arming, setpoints, failsafes,
//!   telemetry), pure, each citing where its autopilot documents it;
//! - `vehicle::frame`: world ENU against local NED, attitudes, the geodetic position
//!   (shared with the ground side);
//! - [`sim`]: one vehicle, the quadrotor model under its SE3 controller flying what its
//!   autopilot says, pure;
//! - [`serve`]: the shell: the sockets and the real-time loop.

pub mod autopilot;
pub mod serve;
pub mod sim;

use nalgebra::Vector3;
use topology::Swarm;

pub use autopilot::{Autopilot, Control, Firmware, Mode, Params};
pub use sim::{Physics, SimVehicle, PHYSICS_DT};

/// PX4 SITL's first ground port: instance `i` sends to `14540 + i`.
pub const DEFAULT_BASE_PORT: u16 = 14540;

/// How far above the ground port a vehicle's own port is: PX4 SITL instance `i` listens on
/// `14580 + i`.
pub const OWN_PORT_OFFSET: u16 = 40;

/// Why the vehicles of a graph file cannot be served.
#[derive(Debug, thiserror::Error)]
pub enum SitlError {
    /// the graph file flies no quadrotors
    #[error(
        "{path}: vehicle-sim serves quadrotors, and this file has model = \"{model}\": give it model = \"quadrotor\" and a [vehicle] table"
    )]
    NotQuadrotors {
        /// the graph file
        path: String,
        /// its model
        model: String,
    },
    /// `--only` names an agent the file does not have
    #[error("--only {agent}: the swarm has agents 0 (the leader) to {last}")]
    NoSuchAgent {
        /// the id asked for
        agent: usize,
        /// the highest id
        last: usize,
    },
    /// a port beyond 65535
    #[error("--base-port {base}: agent {agent}'s ports {base} + {agent} and + {offset} do not fit below 65536")]
    Ports {
        /// the base port
        base: u16,
        /// the agent
        agent: usize,
        /// [`OWN_PORT_OFFSET`]
        offset: u16,
    },
    /// the vehicle parameters cannot be flown
    #[error("{0}")]
    Vehicle(#[from] vehicle::VehicleError),
}

impl From<topology::Autopilot> for Firmware {
    fn from(a: topology::Autopilot) -> Self {
        match a {
            topology::Autopilot::Px4 => Firmware::Px4,
            topology::Autopilot::Ardupilot => Firmware::ArduCopter,
        }
    }
}

/// One served vehicle: which agent, its autopilot, its origin, where it stands, its ports.
#[derive(Debug, Clone, PartialEq)]
pub struct Served {
    /// the agent (0 = the leader); system id `agent + 1`
    pub agent: usize,
    /// its autopilot
    pub firmware: Firmware,
    /// its local NED origin in the world (ENU)
    pub origin: Vector3<f64>,
    /// where it stands (world x, y) on the ground: below its agent's start
    pub xy: [f64; 2],
    /// the ground's port it sends to
    pub ground_port: u16,
    /// its own port, where it listens
    pub own_port: u16,
}

/// The vehicles of `swarm` to serve from `base` (all, or the agents of `only`), in agent
/// order.
pub fn served(swarm: &Swarm, base: u16, only: Option<&[usize]>) -> Result<Vec<Served>, SitlError> {
    if swarm.vehicle.is_none() {
        return Err(SitlError::NotQuadrotors {
            path: swarm.path.display().to_string(),
            model: swarm.model.to_string(),
        });
    }
    let last = swarm.n();
    let agents: Vec<usize> = match only {
        Some(ids) => {
            if let Some(&agent) = ids.iter().find(|&&a| a > last) {
                return Err(SitlError::NoSuchAgent { agent, last });
            }
            let mut v = ids.to_vec();
            v.sort_unstable();
            v.dedup();
            v
        }
        None => (0..=last).collect(),
    };
    // in a file with vehicles, the agents whose vehicle is a MAVLink one (the others are
    // Crazyflies, served by `crate::crazyflie`); in a file without, every agent
    let mavlink_agent = |agent: &usize| match (&swarm.mavlink, &swarm.crazyflie) {
        (Some(m), _) => m.vehicles[*agent].is_some(),
        (None, Some(_)) => false,
        (None, None) => true,
    };
    let agents: Vec<usize> = agents.into_iter().filter(mavlink_agent).collect();
    agents
        .into_iter()
        .map(|agent| {
            let port = |extra: u16| {
                u16::try_from(usize::from(base) + agent + usize::from(extra)).map_err(|_| {
                    SitlError::Ports {
                        base,
                        agent,
                        offset: OWN_PORT_OFFSET,
                    }
                })
            };
            let x = swarm.initial_state(agent);
            let (firmware, origin) = match swarm
                .mavlink
                .as_ref()
                .and_then(|m| m.vehicles[agent].as_ref())
            {
                Some(v) => (Firmware::from(v.autopilot), Vector3::from(v.origin)),
                None => (Firmware::Px4, Vector3::zeros()),
            };
            Ok(Served {
                agent,
                firmware,
                origin,
                xy: [x[0], x[1]],
                ground_port: port(0)?,
                own_port: port(OWN_PORT_OFFSET)?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn swarm(vehicles: bool) -> Swarm {
        let v = |i: usize, ap: &str| {
            if vehicles {
                format!(
                    "vehicle = {{ mavlink = \"udpin:0.0.0.0:{}\", autopilot = \"{ap}\", origin = [0.5, 0.0, 0.0] }}\n",
                    14540 + i
                )
            } else {
                String::new()
            }
        };
        let mavlink = if vehicles {
            "[mavlink]\nfence = { min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 2.5] }\n"
        } else {
            ""
        };
        let text = format!(
            "name = \"s\"\nprotocol = \"adaptive\"\nmodel = \"quadrotor\"\nmode = \"realtime\"\ndim = 2\nepsilon = 0.01\ndt = 0.002\nduration = 1.0\n[vehicle]\naltitude = 1.0\ntakeoff_speed = 0.5\n{mavlink}[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n{}[followers]\ninput_bound = 3.0\n[[follower]]\nid = 1\np = [1.0, 0.5]\n{}[graph]\nedges = [\"0 -> 1\"]\n",
            v(0, "ardupilot"),
            v(1, "px4"),
        );
        Swarm::parse(&text, std::path::Path::new("s.toml")).unwrap()
    }

    #[test]
    fn each_agent_gets_px4_sitl_instance_ports_its_autopilot_and_its_start() {
        let s = served(&swarm(true), 15000, None).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].ground_port, s[0].own_port), (15000, 15040));
        assert_eq!((s[1].ground_port, s[1].own_port), (15001, 15041));
        assert_eq!(s[0].firmware, Firmware::ArduCopter);
        assert_eq!(s[1].firmware, Firmware::Px4);
        assert_eq!(s[1].xy, [1.0, 0.5]);
        assert_eq!(s[1].origin, Vector3::new(0.5, 0.0, 0.0));
    }

    #[test]
    fn a_file_without_vehicles_serves_px4_at_the_world_origin_and_only_picks_agents() {
        let s = served(&swarm(false), DEFAULT_BASE_PORT, Some(&[1])).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!((s[0].agent, s[0].firmware), (1, Firmware::Px4));
        assert_eq!(s[0].origin, Vector3::zeros());
        assert_eq!((s[0].ground_port, s[0].own_port), (14541, 14581));
        match served(&swarm(false), DEFAULT_BASE_PORT, Some(&[2])) {
            Err(SitlError::NoSuchAgent { agent: 2, last: 1 }) => {}
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            served(&swarm(false), 65500, None),
            Err(SitlError::Ports { agent: 0, .. })
        ));
    }
}
