//! Bitcraze's Crazyflies over CRTP: what the plant's stand-in says to them, and how it
//! flies them through their flight sequence (docs/crazyflie.md).
//!
//! A pure core, tested without sockets or clocks (the packets are the `crtp` crate's,
//! byte for byte cflib's):
//! - [`connect`]: the connection, as a state machine: the protocol version, the log and
//!   parameter TOCs, `commander.enHighLevel = 1`, the two log blocks (the estimate at the
//!   setpoint rate, the battery at 2 Hz);
//! - [`sequence`]: one vehicle's flight sequence and safety rules as a state machine.
//!
//! And the shell: [`link`] (one vehicle's CRTP link: a receiver and a sender thread, the
//! fleet's `Driver` of a Crazyflie) over UDP or, by Crazyradio and USB, [`radio`]
//! (Bitcraze's `crazyflie-link`).

pub mod connect;
pub mod link;
pub mod radio;
pub mod sequence;
