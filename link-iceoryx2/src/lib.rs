//! The swarm's link inside one host: iceoryx2 zero-copy publish-subscribe and events over
//! shared memory. This is the one crate that knows iceoryx2 (the benchmark aside); the
//! protocol it carries is [`wire`]'s, and the process binaries are thin shells around
//! [`shell`].
//!
//! Services, each under `formation/<swarm name>/`, and every file under the iceoryx2 prefix
//! `iox2_<swarm name>_`, so that two swarms never meet:
//! - `state/<i>`: plant -> agent i, its own `x_i(k)`; nobody else subscribes.
//! - `leader-epoch`: plant -> leader, the input profile of a graph epoch (bytes).
//! - `out/<j>`: agent j -> its children, `xbar_j(k)` and `gamma_j(k)`.
//! - `cmd/<i>`: agent i -> plant, `u_i(k)`: one service per agent with a single publisher,
//!   so the channel a command came on names its sender.
//! - events `wake/<i>` and `wake/plant`: subscribers cannot block in iceoryx2 0.10, so every
//!   sample is followed by a notification on the receiver's own wake event, whose event id
//!   is the sender's agent id (the plant's is N + 1).
//!
//! Liveness has a fast path here: a peer whose iceoryx2 node is gone from the node list is
//! dead at once (a SIGKILL shows there immediately), without waiting for a deadline.

mod link;
mod node;
mod payload;
pub mod shell;

pub use link::{IoxMember, IoxPlant, WaitMode};
pub use node::{
    alive_nodes, claim_member, claim_swarm, cleanup_dead_nodes, config, config_toml, node,
    release_swarm, IoxError, SwarmConfig, SwarmNode, PLANT_NODE,
};
