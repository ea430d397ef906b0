//! The leader on the wire protocol: its input [`Profile`] behind
//! [`wire::member::Controller`]. It tells its children `x_0` and gamma, and takes a new
//! profile when a graph epoch brings one.

use nalgebra::SVector;
use topology::math::dynamics::split_pv;
use topology::math::noise::measured;
use topology::{Disturbance, LeaderInput, Swarm};
use wire::member::{Controller, Tick};
use wire::msg::{CommandMsg, EpochInfo, LeaderEpoch, NeighbourMsg, MAX_INPUT, MAX_STATE};

use crate::Profile;

/// The leader flying its input profile.
pub struct LeaderMember<const D: usize, const N: usize> {
    profile: Profile<D>,
    gamma: f64,
    dt: f64,
    disturbance: Disturbance,
    /// the measured own state of the last tick asked, drawn once for publish and command
    seen: Option<(u64, SVector<f64, N>)>,
    input: LeaderInput,
    /// a new input profile, built at the next command from the leader's position then
    pending: Option<LeaderInput>,
}

impl<const D: usize, const N: usize> LeaderMember<D, N> {
    /// The leader of `swarm`.
    pub fn new(swarm: &Swarm) -> Self {
        Self {
            profile: Profile::new(&swarm.leader.input, swarm.leader.gamma, &swarm.leader.p),
            gamma: swarm.leader.gamma,
            dt: swarm.dt,
            disturbance: swarm.disturbance,
            seen: None,
            input: swarm.leader.input.clone(),
            pending: None,
        }
    }
}

impl<const D: usize, const N: usize> LeaderMember<D, N> {
    /// What the leader measures of its own state at tick `k` (position noise).
    fn measured(&mut self, k: u64, x: &[f64; MAX_STATE]) -> SVector<f64, N> {
        if let Some((tick, m)) = self.seen {
            if tick == k {
                return m;
            }
        }
        let d = &self.disturbance;
        let x = SVector::<f64, N>::from_fn(|r, _| x[r]);
        let m = measured::<D, N>(&x, d.position_noise, d.seed, 0, k);
        self.seen = Some((k, m));
        m
    }
}

impl<const D: usize, const N: usize> Controller for LeaderMember<D, N> {
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg {
        let mut out = *x;
        out[..N].copy_from_slice(self.measured(k, x).as_slice());
        NeighbourMsg::new(0, k, out, self.gamma)
    }

    fn command(&mut self, t: &Tick<'_>) -> CommandMsg {
        let x = self.measured(t.k, t.x);
        let (p, v) = split_pv::<D, N>(&x);
        let now = t.k as f64 * self.dt;
        if let Some(input) = self.pending.take() {
            // a new profile starts where the leader is, at this tick
            self.profile = Profile::starting_at(&input, self.gamma, p.as_slice(), now);
            self.input = input;
        }
        let u = self.profile.input(now, &p, &v);
        let mut uu = [0.0; MAX_INPUT];
        uu[..D].copy_from_slice(u.as_slice());
        CommandMsg::new(0, t.k, uu, self.gamma, None)
    }

    fn apply_epoch(&mut self, info: &EpochInfo, leader: Option<&LeaderEpoch>) {
        match leader {
            Some(e) if e.input != self.input => {
                tracing::info!(
                    epoch = info.epoch,
                    "new input profile from tick {}",
                    info.tick
                );
                self.pending = Some(e.input.clone());
            }
            Some(_) => {}
            None => tracing::info!(epoch = info.epoch, "graph epoch {} in force", info.epoch),
        }
    }
}
