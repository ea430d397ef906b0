//! The swarm's observer: it reads the plant's telemetry ([`wire::telemetry`]) and shows
//! it live in Rerun, keeps it as `run.rrd`, and as `run.mcap`, a ROS 2 bag.
//!
//! - [`scene`]: a frame as Rerun entities on the timeline `t`.
//! - crate `bag`: a frame as standard ROS 2 messages in MCAP.
//! - [`observe`]: the loop, over any source of frame bytes: a reader thread drains the
//!   transport into a queue at once, so that the plant's buffer never fills while the
//!   writers (Rerun's encoder, zstd) take their time on a second thread.

#![warn(missing_docs)]

pub mod scene;

pub mod observe;
