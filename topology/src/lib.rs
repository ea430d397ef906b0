//! The swarm's description and its math: the graph file and its checks ([`graph_file`]),
//! the math every process shares ([`math`]: graph algebra, the low-gain Riccati solver,
//! saturation and the exact zero-order-hold step), the checks of `topology check`
//! ([`analysis`]) and random swarms ([`generate`]). Every process of a swarm reads the same
//! file through this crate, so they agree on what the swarm is.

#![warn(missing_docs)]

pub mod analysis;
pub mod generate;
pub mod graph_file;
pub mod math;
pub mod process;

pub use graph_file::{
    dt_decimals, tick_time, Autopilot, CfLink, CfVehicle, ConfigError, CrazyflieSpec, DeadFollower,
    Deployment, Diagnostic, Disturbance, FaultPolicy, Feedback, Fence, FollowerSpec, Host, Laws,
    LeaderInput, Live, MavVehicle, MavlinkSpec, Mode, Model, Mu2, OddRatio, ParentWait, Protocol,
    RealtimePolicy, Recording, Safety, SafetyFilter, SilentNeighbour, Swarm, VehicleSpec,
};
pub use math::graph::{Edge, Graph};

/// Agents a swarm can have, the leader included: ids 0 (the leader) to `MAX_AGENTS - 1`.
/// The wire format addresses agents by bitmaps of this many bits, and the graph file
/// refuses more followers than fit.
pub const MAX_AGENTS: usize = 256;

/// Hosts a swarm can span: each has a slot in every host's wake-up latch, where its
/// bridge says whether the host is reachable.
pub const MAX_HOSTS: usize = 32;

/// Runs `$body` with `const D` (inputs) and `const N` (states) bound to the sizes of
/// `$model` and `$dim`, so that the control code can use statically sized nalgebra types
/// while the graph file picks the sizes at run time. `$dim` must be validated (2 or 3).
#[macro_export]
macro_rules! with_dims {
    ($model:expr, $dim:expr, |$d:ident, $n:ident| $body:expr) => {
        match ($model, $dim) {
            ($crate::Model::DoubleIntegrator | $crate::Model::Quadrotor, 2) => {
                const $d: usize = 2;
                const $n: usize = 4;
                $body
            }
            ($crate::Model::DoubleIntegrator | $crate::Model::Quadrotor, _) => {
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
