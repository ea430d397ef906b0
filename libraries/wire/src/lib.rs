//! The swarm's wire messages and its tick protocol.
//!
//! - [`msg`]: the payloads every link carries, a public byte-level contract.
//! - [`link`]: what the protocol needs of a transport, as two small traits.
//! - [`member`]: the protocol of the leader and of every follower, written once.
//! - [`plant`]: the protocol of the plant, written once.
//! - [`faults`]: the plant's record of who is alive, dead, silent or cut off.
//! - [`telemetry`]: the frames the plant publishes for observers (live view, recorders).
//! - [`mem`]: a link in memory (threads and channels in one process), on which the
//!   protocol's epoch, fault and rejoin logic is tested without processes.
//!
//! iceoryx2 (crate `link-iceoryx2`) and the bridge between hosts implement [`link`]; the
//! protocol never sees a transport type.

#![warn(missing_docs)]

use std::time::Duration;

use thiserror::Error;

pub mod faults;
pub mod hosts;
pub mod link;
pub mod mem;
pub mod member;
pub mod msg;
pub mod plant;
pub mod reject;
pub mod remote;
pub mod sense;
pub mod telemetry;

pub use link::{LinkError, MemberLink, Peer, PeerView, PlantLink};
pub use msg::{
    CommandMsg, EpochInfo, LeaderEpoch, NeighbourMsg, Sensed, SensedVehicle, StateMsg, MAX_INPUT,
    MAX_SENSED, MAX_STATE,
};

/// How long a process lets a peer go without a message before it sends a heartbeat: a
/// waiting peer stays distinguishable from a gone one on links that cannot see processes.
pub const HEARTBEAT: Duration = Duration::from_millis(100);

/// Why the protocol stopped.
#[derive(Debug, Error)]
pub enum ProtocolError {
    /// The link failed (or a termination request arrived).
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A peer the protocol cannot go on without is gone or never came.
    #[error("{0}")]
    PeerLost(String),
    /// A wait computed from the swarm's settings is no `Duration`. A swarm that
    /// `Swarm::load` accepted never gives one (its waits are bounded); one built in code may.
    #[error("{what} = {seconds} s is no wait a member can keep: give 0 to topology::graph_file::MAX_TIMEOUT seconds")]
    BadWait {
        /// the setting the wait comes from
        what: &'static str,
        /// the seconds it gave
        seconds: f64,
    },
}

/// The name of agent `id` in logs, messages and node lists: `leader` for 0, else
/// `agent-<id>`.
pub fn member_name(id: usize) -> String {
    if id == 0 {
        "leader".to_string()
    } else {
        format!("agent-{id}")
    }
}
