//! PX4 and ArduPilot vehicles over MAVLink 2: what the plant's stand-in says to them, and
//! how it flies them through their flight sequence.
//!
//! A pure core, tested without sockets or clocks (the frames are `vehicle::frame`, shared
//! with the simulated vehicles):
//! - [`setpoint`]: a `vehicle::Setpoint` as `SET_POSITION_TARGET_LOCAL_NED`, its type
//!   mask, and the hold;
//! - [`fence`]: what is sent instead of a setpoint outside the fence;
//! - [`mode`]: PX4's and ArduCopter's modes in a heartbeat, and the mode switch;
//! - [`command`]: the commands sent and how their answers are awaited;
//! - [`sequence`]: one vehicle's flight sequence and safety rules as a state machine.
//!
//! And the shell: [`link`] (one vehicle's connection: a receiver and a sender thread, the
//! fleet's `Driver` of a MAVLink vehicle; `crate::fleet` flies every agent's).

pub mod command;
pub mod fence;
pub mod link;
pub mod mode;
pub mod sequence;
pub mod setpoint;
