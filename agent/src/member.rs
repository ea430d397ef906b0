//! A follower on the wire protocol: the [`Follower`] controller behind
//! [`wire::member::Controller`]. Messages in, messages out; the protocol decides when.

use nalgebra::SVector;
use topology::math::dynamics::coast;
use topology::math::noise::measured;
use topology::{Disturbance, Swarm};
use wire::member::{Controller, Tick};
use wire::msg::{CommandMsg, EpochInfo, LeaderEpoch, NeighbourMsg, MAX_INPUT, MAX_STATE};

use crate::{DelayLine, Follower, Neighbour};

/// A wire state as a state vector of `N` components.
fn state<const N: usize>(x: &[f64; MAX_STATE]) -> SVector<f64, N> {
    SVector::from_fn(|k, _| x[k])
}

/// Follower `id` flying its controller from the messages the protocol hands it.
pub struct FollowerMember<const D: usize, const N: usize> {
    follower: Follower<D, N>,
    dt: f64,
    disturbance: Disturbance,
    line: DelayLine<N>,
    inbox: Vec<Neighbour<N>>,
    delayed: Vec<Neighbour<N>>,
    ids: Vec<usize>,
    /// the measured own state of the last tick asked: publish and command of one tick
    /// use the same draw, made once
    seen: Option<(u64, SVector<f64, N>)>,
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
            disturbance: swarm.disturbance,
            line: DelayLine::new(swarm.disturbance.link_delay),
            inbox: Vec::new(),
            delayed: Vec::new(),
            ids: Vec::new(),
            seen: None,
        }
    }

    /// The controller, for its final internal states.
    pub fn follower(&self) -> &Follower<D, N> {
        &self.follower
    }

    /// What the follower measures of its own state at tick `k` (position noise).
    fn measured(&mut self, k: u64, x: &[f64; MAX_STATE]) -> SVector<f64, N> {
        if let Some((tick, m)) = self.seen {
            if tick == k {
                return m;
            }
        }
        let d = &self.disturbance;
        let m = measured::<D, N>(
            &state::<N>(x),
            d.position_noise,
            d.seed,
            self.follower.id,
            k,
        );
        self.seen = Some((k, m));
        m
    }
}

impl<const D: usize, const N: usize> Controller for FollowerMember<D, N> {
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg {
        let own = self.measured(k, x);
        self.follower.frame_at(k);
        let xb = self.follower.xbar(&own);
        let mut out = [0.0; MAX_STATE];
        out[..N].copy_from_slice(xb.as_slice());
        NeighbourMsg::new(self.follower.id, k, out, self.follower.gamma_hat())
    }

    fn command(&mut self, t: &Tick<'_>) -> CommandMsg {
        self.inbox.clear();
        let (k, dt) = (t.k, self.dt);
        let as_neighbour = |m: &NeighbourMsg| Neighbour {
            id: m.sender as usize,
            xbar: state::<N>(&m.xbar),
            gamma: m.gamma,
        };
        if self.line.is_active() {
            self.ids.clear();
            for m in t.parents {
                self.line.push(m.tick, as_neighbour(m));
                self.ids.push(m.sender as usize);
            }
            self.line.at(k, &self.ids, &mut self.delayed);
            std::mem::swap(&mut self.inbox, &mut self.delayed);
        } else {
            self.inbox.extend(t.parents.iter().map(as_neighbour));
        }
        if let Some(m) = t.parents.iter().find(|m| m.sender == 0) {
            if t.held.contains(&0) {
                // the leader is lost: fly about its last state, predicted with zero input
                // to now (past any link delay: the prediction is of the present)
                let xbar = coast::<D, N>(&state::<N>(&m.xbar), (k - m.tick.min(k)) as f64 * dt);
                if let Some(n) = self.inbox.iter_mut().find(|n| n.id == 0) {
                    n.xbar = xbar;
                }
            }
        }
        let gamma_hat = self.follower.gamma_hat();
        let alpha = self.follower.alpha();
        let x = self.measured(k, t.x);
        // a compute tick, or the held command; in real time a missed state leaves a gap
        // that the internal states integrate over
        let u = self.follower.tick(k, &x, &self.inbox, t.sensed, dt);
        let mut uu = [0.0; MAX_INPUT];
        uu[..D].copy_from_slice(u.as_slice());
        let mut c = CommandMsg::new(self.follower.id, t.k, uu, gamma_hat, alpha);
        c.safety = self.follower.safety_bits();
        c
    }

    fn apply_epoch(&mut self, info: &EpochInfo, _leader: Option<&LeaderEpoch>) {
        // the new offset p_di and, for the static protocol, the new graph's mu2
        self.follower
            .offset_to(SVector::from_fn(|k, _| info.offset[k]), info.tick);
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
