//! `run.mcap`: the plant's telemetry frames ([`wire::telemetry`]) as a ROS 2 bag.
//!
//! - [`ros`]: the standard ROS 2 message types the bag carries, as serde structs, their
//!   CDR encoding and their `ros2msg` schemas.
//! - [`mod@bag`]: the MCAP writer: topics, channels, one frame's messages.
//!
//! A crate apart from the observer (`swarm-view`) so that its tests build without Rerun's
//! SDK: the test harness needs every dependency built again with unwinding panics, and
//! Rerun's is the largest tree of the workspace.

#![warn(missing_docs)]

pub mod bag;
pub mod ros;

pub use bag::{color, Bag, BagError};
