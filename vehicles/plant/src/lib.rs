//! The plant's stand-in toward real vehicles: the process (`vehicle-plant`) that takes the
//! simulated plant's place when a graph file gives every agent a `vehicle`. Toward the
//! agents it is the plant (the same services and plant side of the protocol, through
//! `plant_sim::shell`); toward the vehicles it is a ground station that flies each one
//! through its own protocol, so the agents never change.
//!
//! One module per vehicle family, each a pure core (frames, setpoints, commands, the
//! flight sequence as a state machine) tested without sockets or clocks, and a shell (one
//! vehicle's connection, and every vehicle of the family as the plant's `Remote`):
//! - [`mavlink`]: PX4 and ArduPilot vehicles over MAVLink 2 on UDP.

#![warn(missing_docs)]

pub mod mavlink;

pub use self::mavlink::fleet::{FleetError, FleetOptions, MavFleet};
