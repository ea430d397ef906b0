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
///
/// # Example
///
/// One tick by hand on the in-memory link ([`crate::mem`], a whole implementation of both
/// traits in one file): the plant hands follower 1 its state, the leader publishes to its
/// child, and the follower's command reaches the plant on follower 1's own channel. A
/// [`crate::member::Member`] makes these calls, with the waiting and checking between.
///
/// ```
/// use std::time::{Duration, Instant};
/// use wire::link::{MemberLink, Peer, PeerView, PlantLink};
/// use wire::mem::Hub;
/// use wire::msg::{CommandMsg, EpochInfo, NeighbourMsg, StateMsg, MAX_INPUT, MAX_STATE};
///
/// # fn main() -> Result<(), wire::link::LinkError> {
/// let hub = Hub::new(1); // channels for a plant, the leader (0) and follower 1
/// let mut plant = hub.plant();
/// let mut leader = hub.member(0);
/// let mut follower = hub.member(1);
/// follower.open_parent(0)?; // the edge 0 -> 1, from both ends
/// leader.open_child(1)?;
///
/// // tick 0: the plant sends follower 1 its own state x_1(0)
/// let x = [1.0, 2.0, 0.0, -0.5, 0.0, 0.0];
/// let epoch: EpochInfo = bytemuck::Zeroable::zeroed();
/// plant.send_state(1, &StateMsg::new(1, 0, x, 0, epoch))?;
/// follower.wait(Instant::now() + Duration::from_secs(1))?;
/// let state = follower.recv_state()?.expect("the state of tick 0");
/// assert_eq!((state.tick, state.x), (0, x));
///
/// // the leader publishes x_0(0) and gamma to its children
/// leader.publish(&NeighbourMsg::new(0, 0, [0.0; MAX_STATE], 1.0))?;
/// let heard = follower.recv_parent(0)?.expect("the leader's message");
/// assert_eq!((heard.sender, heard.tick, heard.gamma), (0, 0, 1.0));
///
/// // the command goes to the plant, which learns whose channel it came on
/// follower.send_command(&CommandMsg::new(1, 0, [0.5; MAX_INPUT], 1.0, None))?;
/// let (from, command) = plant.recv_command()?.expect("the command of tick 0");
/// assert_eq!((from, command.tick, command.u[0]), (1, 0, 0.5));
/// assert_eq!(follower.peer(Peer::Plant), PeerView::Alive);
/// # Ok(())
/// # }
/// ```
pub trait MemberLink {
    /// The next message from the plant on this member's own channel.
    fn recv_state(&mut self) -> Result<Option<StateMsg>, LinkError>;
    /// The next leader-epoch message ([`crate::msg::LeaderEpoch`] bytes); the leader only.
    fn recv_leader_epoch(&mut self) -> Result<Option<Vec<u8>>, LinkError>;
    /// The next message on parent `j`'s channel (opened with [`MemberLink::open_parent`]).
    /// A link that keeps only a channel's newest message (iceoryx2's blackboard) gives, on
    /// a newly opened channel, first the message its writer sent last, however old.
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
///
/// # Example
///
/// What the plant's link knows of the processes, on the in-memory link: a member that
/// runs is `Alive`, one that never started or died is `Gone`, and a link of one host
/// knows nothing of hosts.
///
/// ```
/// use wire::link::{HostView, Peer, PeerView, PlantLink};
/// use wire::mem::Hub;
///
/// let hub = Hub::new(2); // a plant, the leader and followers 1 and 2
/// let mut plant = hub.plant();
/// let _leader = hub.member(0);
/// let _one = hub.member(1); // follower 2 is not started
/// assert_eq!(plant.peer(Peer::Member(1)), PeerView::Alive);
/// assert_eq!(plant.peer(Peer::Member(2)), PeerView::Gone);
/// assert_eq!(plant.host(0), HostView::UNKNOWN);
/// // nobody commanded yet: a receive never blocks, it finds nothing
/// assert!(plant.recv_command().unwrap().is_none());
/// ```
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
