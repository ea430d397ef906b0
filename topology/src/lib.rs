//! The swarm's description and its analysis: the graph file ([`config`]), graph algebra
//! ([`graph`]), the low-gain Riccati solver ([`riccati`]) and the checks of
//! `topology check` ([`analysis`]). Every process of a swarm reads the same file through
//! this crate, so they agree on what the swarm is.
//!
//! With the `ipc` feature, [`wire`] holds the iceoryx2 contract (payloads, service names)
//! that the process binaries share.

pub mod analysis;
pub mod config;
pub mod graph;
pub mod riccati;
#[cfg(feature = "ipc")]
pub mod wire;

pub use config::{ConfigError, Diagnostic, FollowerSpec, LeaderInput, Model, Mu2, Protocol, Swarm};
pub use graph::{Edge, Graph};
