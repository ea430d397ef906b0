//! The plant's stand-in toward real vehicles: the process (`vehicle-plant`) that takes the
//! simulated plant's place when a graph file gives every agent a `vehicle`. Toward the
//! agents it is the plant (the same services and plant side of the protocol, through
//! `plant_sim::shell`); toward the vehicles it is a ground station that flies each one
//! through its own protocol, so the agents never change.
//!
//! One module per vehicle family, each a pure core (frames, setpoints, commands, the
//! flight sequence as a state machine) tested without sockets or clocks, and a shell (one
//! vehicle's connection, and every vehicle of the family as the plant's `Remote`):
//! - [`mavlink`]: PX4 and ArduPilot vehicles over MAVLink 2 on UDP;
//! - [`crazyflie`]: Bitcraze's Crazyflies over CRTP (UDP to simulated ones).
//!
//! [`fleet`] flies every agent's vehicle, of whichever family, as the plant's `Remote`.

#![warn(missing_docs)]

pub mod crazyflie;
pub mod fleet;
pub mod mavlink;

pub use fleet::{Driver, Fleet, FleetError, FleetOptions};

use std::sync::{Mutex, MutexGuard};

use nalgebra::Vector3;
use vehicle::Setpoint;

/// The data behind a link's mutex, also after a thread panicked holding it: the threads
/// of a link share plain data, which a panic leaves whole.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// What the swarm wants of a vehicle at this step, whatever its family.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Demand {
    /// go through the sequence up to the start (world frame)
    TakeOff(Vector3<f64>),
    /// fly `setpoint`, or hold where it is when `hold` (its agent is given up)
    Fly {
        /// the swarm's setpoint of this tick
        setpoint: Setpoint,
        /// the plant gave up its agent
        hold: bool,
    },
    /// the formation's run is over: land (and disarm)
    Land,
    /// Ctrl-C: hold where it is, land after `command_timeout`
    Stop,
    /// a second Ctrl-C: stop the motors now where the family has an emergency stop (a
    /// Crazyflie's supervisor); elsewhere as [`Demand::Stop`] (a MAVLink vehicle is
    /// left to its autopilot only once its landing ran out of time)
    Kill,
    /// the swarm stopped on an error: land now (disarm a vehicle still on the ground)
    Abort,
}
