//! The swarm's link inside one host: iceoryx2 zero-copy publish-subscribe and blackboards
//! over shared memory. This is the one crate that knows iceoryx2 (the test tools of crate
//! `swarm-tests` aside, which forge and time its services; [`bench`] has the ends of the
//! tunnel benchmark); the protocol it carries is [`wire`]'s. It is only a link: the shell
//! every process starts with (logging, CPU placement, the member start-up) is crate
//! `swarm-shell`.
//!
//! Services, each under `formation/<swarm name>/`, and every file under the iceoryx2 prefix
//! `iox2_<swarm name>_`, so that two swarms never meet:
//! - `state/<i>`: plant -> agent i, its own `x_i(k)`; nobody else subscribes.
//! - `leader-epoch`: plant -> leader, the input profile of a graph epoch (bytes).
//! - `out/<j>`: agent j -> its children, `xbar_j(k)` and `gamma_j(k)`: a blackboard of
//!   one entry, the newest message, which each child reads in place (`neighbour.rs`).
//! - `cmd/<i>`: agent i -> plant, `u_i(k)`: one service per agent with a single publisher,
//!   so the channel a command came on names its sender.
//! - `telemetry`: plant -> observers (live view, recorders), every recorded tick's
//!   frame ([`telemetry`]); no agent opens it.
//!
//! Subscribers and readers cannot block in iceoryx2 0.10, so receivers sleep on a bell of
//! their own in the swarm's latch file (`/dev/shm/iox2_<swarm name>_latch`, [`latch`]): a
//! member's own state rings it, and the parent message that completes its tick; the
//! command that completes the plant's tick rings the plant. iceoryx2's own event (a Unix
//! datagram socket) costs several system calls a wait; the bell one futex call, and none
//! when nobody sleeps (BENCHMARKS.md).
//!
//! Liveness has a fast path here: a peer whose iceoryx2 node is gone from the node list is
//! dead at once (a SIGKILL shows there immediately), without waiting for a deadline.

#![warn(missing_docs)]

pub mod bench;
pub mod latch;
mod link;
mod neighbour;
mod node;
mod payload;
pub mod relay;
mod service;
pub mod telemetry;

pub use link::{IoxMember, IoxPlant, WaitMode};
pub use node::{
    alive_nodes, claim_member, claim_swarm, cleanup_dead_nodes, config, config_toml, node, pause,
    release_swarm, restrict_to_owner, IoxError, Pause, SwarmConfig, SwarmNode, BRIDGE_NODE,
    PLANT_NODE,
};
