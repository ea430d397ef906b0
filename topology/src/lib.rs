//! The swarm's description and its analysis: the graph file ([`config`]), graph algebra
//! ([`graph`]), the low-gain Riccati solver ([`riccati`]) and the checks of
//! `topology check` ([`analysis`]). Every process of a swarm reads the same file through
//! this crate, so they agree on what the swarm is.
//!
//! With the `ipc` feature, [`wire`] holds the iceoryx2 contract (payloads, service names)
//! that the process binaries share.

pub mod analysis;
pub mod config;
pub mod generate;
pub mod graph;
pub mod riccati;
#[cfg(feature = "ipc")]
pub mod wire;

pub use config::{
    ConfigError, DeadFollower, Diagnostic, FaultPolicy, FollowerSpec, LeaderInput, Model, Mu2,
    Protocol, SilentNeighbour, Swarm,
};
pub use graph::{Edge, Graph};

/// Runs `$body` with `const D` (inputs) and `const N` (states) bound to the sizes of
/// `$model` and `$dim`, so that the control code can use statically sized nalgebra types
/// while the graph file picks the sizes at run time. `$dim` must be validated (2 or 3).
#[macro_export]
macro_rules! with_dims {
    ($model:expr, $dim:expr, |$d:ident, $n:ident| $body:expr) => {
        match ($model, $dim) {
            ($crate::Model::DoubleIntegrator, 2) => {
                const $d: usize = 2;
                const $n: usize = 4;
                $body
            }
            ($crate::Model::DoubleIntegrator, _) => {
                const $d: usize = 3;
                const $n: usize = 6;
                $body
            }
            ($crate::Model::SingleIntegrator, 2) => {
                const $d: usize = 2;
                const $n: usize = 2;
                $body
            }
            ($crate::Model::SingleIntegrator, _) => {
                const $d: usize = 3;
                const $n: usize = 3;
                $body
            }
        }
    };
}
