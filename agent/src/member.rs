//! A follower on the wire protocol: the [`Follower`] controller behind
//! [`wire::member::Controller`]. Messages in, messages out; the protocol decides when.

use nalgebra::SVector;
use topology::math::dynamics::coast;
use topology::Swarm;
use wire::member::{Controller, Tick};
use wire::msg::{CommandMsg, EpochInfo, LeaderEpoch, NeighbourMsg, MAX_INPUT, MAX_STATE};

use crate::{Follower, Neighbour};

/// A wire state as a state vector of `N` components.
fn state<const N: usize>(x: &[f64; MAX_STATE]) -> SVector<f64, N> {
    SVector::from_fn(|k, _| x[k])
}

/// Follower `id` flying its controller from the messages the protocol hands it.
pub struct FollowerMember<const D: usize, const N: usize> {
    follower: Follower<D, N>,
    dt: f64,
    inbox: Vec<Neighbour<N>>,
}

impl<const D: usize, const N: usize> FollowerMember<D, N> {
    /// Follower `id` of `swarm` with `P(epsilon)` = `p`.
    ///
    /// # Panics
    /// As [`Follower::from_swarm`]: `id` must be a follower of `swarm`.
    pub fn new(swarm: &Swarm, id: usize, p: &nalgebra::DMatrix<f64>) -> Self {
        Self {
            follower: Follower::from_swarm(swarm, id, p),
            dt: swarm.dt,
            inbox: Vec::new(),
        }
    }

    /// The controller, for its final internal states.
    pub fn follower(&self) -> &Follower<D, N> {
        &self.follower
    }
}

impl<const D: usize, const N: usize> Controller for FollowerMember<D, N> {
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg {
        let xb = self.follower.xbar(&state::<N>(x));
        let mut out = [0.0; MAX_STATE];
        out[..N].copy_from_slice(xb.as_slice());
        NeighbourMsg::new(self.follower.id, k, out, self.follower.gamma_hat())
    }

    fn command(&mut self, t: &Tick<'_>) -> CommandMsg {
        self.inbox.clear();
        let (k, dt) = (t.k, self.dt);
        self.inbox.extend(t.parents.iter().map(|m| {
            let id = m.sender as usize;
            let mut xbar = state::<N>(&m.xbar);
            if id == 0 && t.held.contains(&0) {
                // the leader is lost: fly about its last state, predicted with zero input
                xbar = coast::<D, N>(&xbar, (k - m.tick.min(k)) as f64 * dt);
            }
            Neighbour {
                id,
                xbar,
                gamma: m.gamma,
            }
        }));
        let gamma_hat = self.follower.gamma_hat();
        let alpha = self.follower.alpha();
        let u = self.follower.command(&state::<N>(t.x), &self.inbox);
        // in real time a missed state leaves a gap: integrate over all of it
        self.follower.advance(self.dt * t.gap as f64);
        let mut uu = [0.0; MAX_INPUT];
        uu[..D].copy_from_slice(u.as_slice());
        CommandMsg::new(self.follower.id, t.k, uu, gamma_hat, alpha)
    }

    fn apply_epoch(&mut self, info: &EpochInfo, _leader: Option<&LeaderEpoch>) {
        // the new offset p_di and, for the static protocol, the new graph's mu2
        self.follower
            .set_offset(SVector::from_fn(|k, _| info.offset[k]));
        self.follower.set_mu2(info.mu2);
        tracing::info!(
            epoch = info.epoch,
            tick = info.tick,
            parents = ?info.parents(),
            children = ?info.children(),
            "graph epoch {} in force",
            info.epoch
        );
    }
}
