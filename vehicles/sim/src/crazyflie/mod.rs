//! Simulated Crazyflies: every Crazyflie agent's quadrotor of a graph file served over
//! CRTP on UDP, one CRTP packet a datagram, as cflib 0.1.34's UDP driver and CrazySim
//! speak it, so that Bitcraze's cflib (and the swarm's own ground side) fly it as they
//! would a real Crazyflie 2.1 running current firmware (CRTP protocol 12).
//!
//! Agent `i` (0 = the leader) listens on the address of its `crazyflie = "udp://IP:PORT"`
//! or, in a file without vehicles served with `--crazyflie` (or with a radio or USB URI),
//! on `127.0.0.1:(base + i)` (base 19850, CrazySim's and cflib's scan ports). It learns
//! its client from the datagrams it gets and answers there. Its position estimate is the
//! true state in its own frame: the world minus its `origin`. It starts on the ground
//! below its agent's start, motors off.
//!
//! - [`firmware`]: the firmware's rules (CRTP services, commanders, supervisor, battery),
//!   pure, each citing the firmware file it follows;
//! - [`planner`]: the high-level commander's 7th-order polynomials;
//! - [`sim`]: one vehicle, the quadrotor model under its SE3 controller, pure;
//! - [`serve`]: the shell: the sockets and the real-time loop.

pub mod firmware;
pub mod planner;
pub mod serve;
pub mod sim;

use std::net::{Ipv4Addr, SocketAddr};

use nalgebra::Vector3;
use topology::{CfLink, Swarm};

pub use firmware::{Control, Firmware, Options, PlannerState, SupervisorState};
pub use sim::{Physics, SimCrazyflie, PHYSICS_DT};

/// The first simulated Crazyflie's port: CrazySim's, and where cflib 0.1.34's UDP scan
/// looks (19850 to 19859).
pub const DEFAULT_BASE_PORT: u16 = 19850;

/// Why a graph file's Crazyflies cannot be served.
#[derive(Debug, thiserror::Error)]
pub enum CfError {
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
    /// `--crazyflie` on a file whose agents have vehicles already
    #[error("{path}: --crazyflie serves the agents of a file without vehicles as Crazyflies, and this file gives its agents vehicles: drop --crazyflie (each agent is served as its own vehicle says)")]
    HasVehicles {
        /// the graph file
        path: String,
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
    #[error("Crazyflie base port {base}: agent {agent}'s port {base} + {agent} does not fit below 65536")]
    Ports {
        /// the base port
        base: u16,
        /// the agent
        agent: usize,
    },
    /// the vehicle parameters cannot be flown
    #[error("{0}")]
    Vehicle(#[from] vehicle::VehicleError),
}

/// One served Crazyflie: which agent, its estimate's origin, where it stands, where it
/// listens.
#[derive(Debug, Clone, PartialEq)]
pub struct Served {
    /// the agent (0 = the leader)
    pub agent: usize,
    /// its estimate's origin in the world (ENU)
    pub origin: Vector3<f64>,
    /// where it stands (world x, y) on the ground: below its agent's start
    pub xy: [f64; 2],
    /// the UDP address it listens on
    pub addr: SocketAddr,
}

/// The Crazyflies of `swarm` to serve (all, or the agents of `only`), in agent order: the
/// agents with a `crazyflie` vehicle, or, with `all` (`--crazyflie`) in a file without
/// vehicles, every agent. Agents without a `udp://` URI listen on `127.0.0.1:(base + i)`.
pub fn served(
    swarm: &Swarm,
    base: u16,
    only: Option<&[usize]>,
    all: bool,
) -> Result<Vec<Served>, CfError> {
    if swarm.vehicle.is_none() {
        return Err(CfError::NotQuadrotors {
            path: swarm.path.display().to_string(),
            model: swarm.model.to_string(),
        });
    }
    let vehicles = swarm.flies_vehicles();
    if all && vehicles {
        return Err(CfError::HasVehicles {
            path: swarm.path.display().to_string(),
        });
    }
    let last = swarm.n();
    if let Some(&agent) = only.and_then(|ids| ids.iter().find(|&&a| a > last)) {
        return Err(CfError::NoSuchAgent { agent, last });
    }
    let mut out = Vec::new();
    for agent in 0..=last {
        if only.is_some_and(|ids| !ids.contains(&agent)) {
            continue;
        }
        let cf = swarm
            .crazyflie
            .as_ref()
            .and_then(|c| c.vehicles.get(agent).cloned().flatten());
        if cf.is_none() && !all {
            continue;
        }
        let addr = match cf.as_ref().map(|v| &v.link) {
            Some(CfLink::Udp(a)) => *a,
            _ => {
                let port = u16::try_from(usize::from(base) + agent)
                    .map_err(|_| CfError::Ports { base, agent })?;
                SocketAddr::from((Ipv4Addr::LOCALHOST, port))
            }
        };
        let x = swarm.initial_state(agent);
        out.push(Served {
            agent,
            origin: cf.map_or_else(Vector3::zeros, |v| Vector3::from(v.origin)),
            xy: [x[0], x[1]],
            addr,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
