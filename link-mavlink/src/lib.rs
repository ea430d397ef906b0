//! The vehicle link: what the swarm's plant stand-in says to PX4 and ArduPilot vehicles
//! over MAVLink 2, and how it flies them through their flight sequence.
//!
//! A pure core, tested without sockets or clocks:
//! - [`frame`]: the swarm's world frame (ENU) and each vehicle's local NED frame and body
//!   frame;
//! - [`setpoint`]: a `vehicle::Setpoint` as `SET_POSITION_TARGET_LOCAL_NED`, its type
//!   mask, and the hold;
//! - [`fence`]: what is sent instead of a setpoint outside the fence;
//! - [`mode`]: PX4's and ArduCopter's modes in a heartbeat, and the mode switch;
//! - [`command`]: the commands sent and how their answers are awaited;
//! - [`sequence`]: one vehicle's flight sequence and safety rules as a state machine.

#![warn(missing_docs)]

pub mod command;
pub mod fence;
pub mod frame;
pub mod mode;
pub mod sequence;
pub mod setpoint;
