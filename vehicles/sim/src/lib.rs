//! Simulated vehicles, served over the protocols real ones speak, so that the swarm's
//! ground side (`vehicle-plant`) and code nobody here wrote (MAVSDK, pymavlink) fly them as
//! they would fly real vehicles. Each agent's vehicle is the swarm's quadrotor model
//! (`vehicle`: rigid body, rotor drag, motor lag, the ground) under its onboard controller,
//! flying what its simulated firmware decides.
//!
//! One module per vehicle family, each a pure core (the firmware's rules, one vehicle) and
//! a thin shell (its sockets and real-time loop):
//! - [`mavlink`]: PX4 and ArduPilot Copter vehicles over MAVLink 2 on UDP, on PX4 SITL's
//!   ports;
//! - [`crazyflie`]: Crazyflie 2.1s (current firmware, CRTP protocol 12) over CRTP on UDP,
//!   one packet a datagram, as cflib's UDP driver and CrazySim speak it.
//!
//! The binary `vehicle-sim GRAPH` (`scripts/sitl.sh`) serves every agent's vehicle of a
//! graph file, each in its own protocol, until Ctrl-C.

#![warn(missing_docs)]

pub mod crazyflie;
pub mod mavlink;
