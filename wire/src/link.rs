//! What the protocol needs of a transport, and nothing more: the link traits. The member
//! side ([`crate::member`]) and the plant side ([`crate::plant`]) are written once over
//! them; iceoryx2 (crate `link-iceoryx2`), the bridge between hosts and the in-memory link
//! of the tests ([`crate::mem`]) implement them.
//!
//! Every receive is non-blocking and every send is fire-and-forget: the protocol decides
//! what to wait for and how long, with [`MemberLink::wait`] / [`PlantLink::wait`], which
//! return when something may have arrived (spurious returns are allowed) or at the
//! deadline. A link vouches only for the channel a message came on; what is in it
//! (sender id, tick, numbers) is checked by the protocol, which counts what it refuses.

use std::time::Instant;

use thiserror::Error;

use crate::msg::{CommandMsg, NeighbourMsg, StateMsg};

/// A peer a link may be asked about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Peer {
    /// the plant
    Plant,
    /// agent `i` (0 = leader)
    Member(usize),
}

/// What a link can tell of a peer's process from where it sits. A link that sees
/// processes (iceoryx2's node list on one host, a bridge's view of a remote host) answers
/// `Alive` or `Gone` at once; one that cannot says `Unknown`, and the protocol falls back
/// on deadlines and heartbeats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerView {
    /// its process runs
    Alive,
    /// its process is gone (a crash, a kill, its host lost)
    Gone,
    /// the link cannot tell
    Unknown,
}

/// What a link knows of a host of a swarm that spans hosts: its bridge's word, as this
/// host's bridge passes it on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HostView {
    /// reachable (`Alive`), lost (`Gone`, a cut link or a dead bridge), or not known yet
    pub reach: PeerView,
    /// the age of that host's data on arrival here (sender's clock to receiver's), µs:
    /// p50, p99 and max so far; None before any arrived
    pub age_us: Option<[u32; 3]>,
}

impl HostView {
    /// Nothing known (a link without hosts).
    pub const UNKNOWN: HostView = HostView {
        reach: PeerView::Unknown,
        age_us: None,
    };
}

/// Why a link failed.
#[derive(Debug, Error)]
pub enum LinkError {
    /// A termination request (SIGINT, SIGTERM) arrived while waiting.
    #[error("interrupted by a termination signal")]
    Interrupted,
    /// The transport failed; `what` says which channel or call.
    #[error("{what}: {detail}")]
    Transport {
        /// what was being set up or used
        what: String,
        /// the transport's own error
        detail: String,
    },
    /// The link was shut under this process (the in-memory link's "kill").
    #[error("the link is closed")]
    Closed,
}

/// A member's (the leader's or a follower's) link: its own state from the plant, its
/// parents' messages, its message to its children, its command to the plant.
pub trait MemberLink {
    /// The next message from the plant on this member's own channel.
    fn recv_state(&mut self) -> Result<Option<StateMsg>, LinkError>;
    /// The next leader-epoch message ([`crate::msg::LeaderEpoch`] bytes); the leader only.
    fn recv_leader_epoch(&mut self) -> Result<Option<Vec<u8>>, LinkError>;
    /// The next message on parent `j`'s channel (opened with [`MemberLink::open_parent`]).
    fn recv_parent(&mut self, j: usize) -> Result<Option<NeighbourMsg>, LinkError>;
    /// Sends this member's message to every open child.
    fn publish(&mut self, msg: &NeighbourMsg) -> Result<(), LinkError>;
    /// Sends a command (or a hello, a heartbeat) to the plant.
    fn send_command(&mut self, msg: &CommandMsg) -> Result<(), LinkError>;
    /// Starts receiving parent `j` (a new epoch opens it ticks before it is needed).
    fn open_parent(&mut self, j: usize) -> Result<(), LinkError>;
    /// Stops receiving parent `j`.
    fn close_parent(&mut self, j: usize);
    /// Starts delivering [`MemberLink::publish`] to child `c`.
    fn open_child(&mut self, c: usize) -> Result<(), LinkError>;
    /// Stops delivering to child `c`.
    fn close_child(&mut self, c: usize);
    /// A hint: this many parents' messages complete a tick in lockstep (the own state
    /// must wake the member anyway, since it publishes first), so that a link may wake the
    /// member once for its state and once for its parents instead of once per message.
    /// Links without such a mechanism ignore it.
    fn expect_parents(&mut self, _n: usize) {}
    /// A hint: whether every live parent's message of tick `k` has arrived, when the link
    /// counts arrivals (None when it cannot tell). The protocol then skips looking at
    /// parents it would only find empty.
    fn parents_complete(&mut self, _k: u64) -> Option<bool> {
        None
    }
    /// Blocks until something may have arrived, or `deadline`.
    fn wait(&mut self, deadline: Instant) -> Result<(), LinkError>;
    /// What the link knows of `peer`'s process.
    fn peer(&mut self, peer: Peer) -> PeerView;
}

/// The plant's link: a channel to each agent and one from each agent.
pub trait PlantLink {
    /// Sends agent `i` its state (or the stop message, a heartbeat).
    fn send_state(&mut self, i: usize, msg: &StateMsg) -> Result<(), LinkError>;
    /// Sends the leader a [`crate::msg::LeaderEpoch`] (bytes).
    fn send_leader_epoch(&mut self, bytes: &[u8]) -> Result<(), LinkError>;
    /// The next command, with the id of the agent whose channel it came on.
    fn recv_command(&mut self) -> Result<Option<(usize, CommandMsg)>, LinkError>;
    /// A hint: this many commands complete a tick in lockstep (see
    /// [`MemberLink::expect_parents`]).
    fn expect_commands(&mut self, _n: usize) {}
    /// What the link knows of host `h` of the graph file's `[[host]]` tables (links on
    /// one host know nothing: [`HostView::UNKNOWN`]).
    fn host(&mut self, _h: usize) -> HostView {
        HostView::UNKNOWN
    }
    /// Blocks until something may have arrived, or `deadline`.
    fn wait(&mut self, deadline: Instant) -> Result<(), LinkError>;
    /// What the link knows of `peer`'s process.
    fn peer(&mut self, peer: Peer) -> PeerView;
}
