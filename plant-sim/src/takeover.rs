//! `[faults] dead_follower = "law"`: the plant flies a lost follower's own law in its
//! place, as a ground station that has every vehicle's state can.
//!
//! Why: a follower whose host is cut off keeps its vehicle, but the plant stops hearing
//! its commands. Holding the last one holds one sample of the law's switching term
//! (`gamma_i f_i`, up to the leader's whole bound) for as long as the cut lasts, and
//! braking stops the vehicle while the leader flies on: either way the follower is metres
//! off at the return, and the law's sliding surface `B^T P zeta_i = 0` closes an error at
//! only `sqrt(eps) / sqrt(2 sqrt(eps) + eps)` per second (0.22/s at `eps = 0.01`), so the
//! formation takes 13 to 20 s to come back (docs/faults.md "A host cut off"). The law itself, computed from the
//! states the plant has, keeps the follower in formation through the cut.
//!
//! What the plant computes is the agent's [`agent::Follower::command`], on the states the
//! plant integrates (the agent's own view, without its link delay or position noise),
//! for the in-neighbours of the graph epoch in force, with the `gamma_hat_i` and
//! `alpha_i` the agent last reported, held (not integrated): `alpha_i' = |w_i|^2` is
//! nearly zero in formation and `gamma_hat_i` has converged. An agent whose process lived
//! through the gap goes on from nearly those values (its first command after the gap
//! steps them over the gap with its last rates); a restarted one starts from the file's.
//! The plant computes the law at every tick, also under a control period `M > 1`, where
//! the agent would hold it for `M` ticks.

use nalgebra::{DMatrix, SVector};
use topology::Swarm;
use wire::CommandMsg;

use crate::record::TickState;
use crate::summary::TakenOver;

/// A live agent's command this old (at least) is replaced by the law, in real time.
pub const STALE_AFTER_S: f64 = 0.05;

/// The plant's copies of the followers' laws and the book of when it flew them.
pub struct Takeover<const D: usize, const N: usize> {
    /// index = id - 1
    laws: Vec<agent::Follower<D, N>>,
    /// a live agent's newest command is stale from this many ticks after its own tick
    stale_after: u64,
    /// `mu2` of the static protocol and the graph it is of
    mu2: Option<(Vec<topology::Edge>, f64)>,
    /// per follower (index = id): ticks flown by the plant, first and last of them
    ticks: Vec<u64>,
    first: Vec<Option<u64>>,
    last: Vec<Option<u64>>,
}

impl<const D: usize, const N: usize> Takeover<D, N> {
    /// The followers' laws of `swarm` with their `P`, when its policy is `"law"`.
    pub fn of(swarm: &Swarm, p: &DMatrix<f64>) -> Option<Self> {
        if swarm.faults.dead_follower != topology::DeadFollower::Law {
            return None;
        }
        let n = swarm.n();
        let m = swarm.laws.control_ticks;
        let stale_after =
            (2 * m + swarm.disturbance.link_delay).max((STALE_AFTER_S / swarm.dt).ceil() as u64);
        Some(Self {
            laws: (1..=n)
                .map(|i| agent::Follower::from_swarm(swarm, i, p))
                .collect(),
            stale_after,
            mu2: None,
            ticks: vec![0; n + 1],
            first: vec![None; n + 1],
            last: vec![None; n + 1],
        })
    }

    /// A new graph epoch in force from tick `k`: each law takes its offset as the agent
    /// does ([`agent::Follower::offset_to`]), so that under `[live] transition` the
    /// plant's law blends it too.
    pub fn offsets_from(&mut self, swarm: &Swarm, k: u64) {
        for (law, f) in self.laws.iter_mut().zip(&swarm.followers) {
            law.offset_to(SVector::from_fn(|r, _| f.offset[r]), k);
        }
    }

    /// Whether follower `i`'s newest command `cmd` is too old at tick `k` to be held (real
    /// time): two control periods (and the link delay) or [`STALE_AFTER_S`], the longer.
    pub fn stale(&self, i: usize, k: u64, cmd: Option<&CommandMsg>) -> bool {
        i > 0 && k >= cmd.map_or(0, |c| c.tick) + self.stale_after
    }

    /// Follower `i`'s law at tick `k` (eq. 5 or 15, unsaturated), from the states `x`,
    /// the internal states of `ts` and the graph and offsets of `epoch`, through its
    /// safety filter (with what it senses, `sensed`) when the file has one; counted. The
    /// second number is the filter's bits ([`wire::msg::CommandMsg::safety`]).
    pub fn command(
        &mut self,
        i: usize,
        k: u64,
        x: &[SVector<f64, N>],
        ts: &TickState<D>,
        epoch: &Swarm,
        sensed: &[wire::SensedVehicle],
    ) -> (SVector<f64, D>, u32) {
        let offset = |j: usize| -> SVector<f64, D> {
            epoch
                .follower(j)
                .map_or(SVector::zeros(), |f| SVector::from_fn(|r, _| f.offset[r]))
        };
        // each follower's frame at tick k: its epoch's offset, moved by its changes
        for j in epoch.graph.in_neighbours(i).into_iter().chain([i]) {
            if j > 0 {
                let law = &mut self.laws[j - 1];
                law.set_offset(offset(j));
                law.frame_at(k);
            }
        }
        // in increasing id, as every mode sums them; the leader as it is
        let laws = &self.laws;
        let neighbours: Vec<agent::Neighbour<N>> = epoch
            .graph
            .in_neighbours(i)
            .into_iter()
            .map(|j| agent::Neighbour {
                id: j,
                xbar: if j == 0 {
                    x[0]
                } else {
                    laws[j - 1].xbar(&x[j])
                },
                gamma: ts.gamma_hat[j],
            })
            .collect();
        // mu2 "auto" is an eigenvalue problem: once per graph, not per tick
        if epoch.protocol == topology::Protocol::Static
            && self
                .mu2
                .as_ref()
                .is_none_or(|(g, _)| g != epoch.graph.edges())
        {
            self.mu2 = epoch.mu2_value().map(|m| (epoch.graph.edges().to_vec(), m));
        }
        let law = &mut self.laws[i - 1];
        if let Some((_, mu2)) = &self.mu2 {
            law.set_mu2(*mu2);
        }
        law.set_internal(ts.gamma_hat[i], ts.alpha[i]);
        self.ticks[i] += 1;
        self.first[i].get_or_insert(k);
        self.last[i] = Some(k);
        let u = law.command(&x[i], &neighbours);
        let u = law.filter(&u, &x[i], sensed);
        (u, law.safety_bits())
    }

    /// The followers the plant flew, for `summary.json`.
    pub fn report(&self, dt: f64) -> Vec<TakenOver> {
        (1..self.ticks.len())
            .filter(|&i| self.ticks[i] > 0)
            .map(|i| TakenOver {
                agent: i,
                ticks: self.ticks[i],
                first_t: self.first[i].map_or(0.0, |k| topology::tick_time(k, dt)),
                last_t: self.last[i].map_or(0.0, |k| topology::tick_time(k, dt)),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector4;

    fn swarm(faults: &str) -> Swarm {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let path = root.join("graphs/paper-adaptive.toml");
        let text = std::fs::read_to_string(&path).unwrap() + faults;
        Swarm::parse(&text, &path).unwrap()
    }

    #[test]
    fn only_the_law_policy_takes_over() {
        let s = swarm("");
        let p = topology::analysis::riccati_p(&s, s.epsilon).unwrap();
        assert!(Takeover::<2, 4>::of(&s, &p).is_none());
    }

    #[test]
    fn the_plants_law_is_the_agents_on_the_same_states() {
        let s = swarm("\n[faults]\ndead_follower = \"law\"\n");
        let p = topology::analysis::riccati_p(&s, s.epsilon).unwrap();
        let mut t = Takeover::<2, 4>::of(&s, &p).unwrap();
        // every agent's state, and internal states the agents reported
        let x: Vec<Vector4<f64>> = (0..=4)
            .map(|i| Vector4::new(0.3 * i as f64, 2.5 + 0.1 * i as f64, 0.2, -0.1 * i as f64))
            .collect();
        let mut ts = TickState::<2>::new(&s);
        ts.gamma_hat = vec![1.0, 0.9, 0.95, 1.1, 0.8];
        ts.alpha = vec![None, Some(0.02), Some(0.5), Some(0.03), Some(2.0)];
        // follower 4's parents are 1 and 2 (L1's last row, -1 -1 0 2)
        let mut agent4 = agent::Follower::<2, 4>::from_swarm(&s, 4, &p);
        agent4.set_internal(0.8, Some(2.0));
        let want = agent4.command(
            &x[4],
            &[
                agent::Neighbour {
                    id: 1,
                    xbar: x[1],
                    gamma: 0.9,
                },
                agent::Neighbour {
                    id: 2,
                    xbar: x[2],
                    gamma: 0.95,
                },
            ],
        );
        assert_eq!(t.command(4, 17, &x, &ts, &s, &[]).0, want);
        // follower 1's only parent is the leader, with its true gamma
        let mut agent1 = agent::Follower::<2, 4>::from_swarm(&s, 1, &p);
        agent1.set_internal(0.9, Some(0.02));
        let want1 = agent1.command(
            &x[1],
            &[agent::Neighbour {
                id: 0,
                xbar: x[0],
                gamma: 1.0,
            }],
        );
        assert_eq!(t.command(1, 18, &x, &ts, &s, &[]).0, want1);
        // a different alpha is a different command: the reported one is used
        ts.alpha[4] = Some(0.01);
        assert_ne!(t.command(4, 19, &x, &ts, &s, &[]).0, want);
        let r = t.report(s.dt);
        assert_eq!(r.len(), 2);
        assert_eq!((r[0].agent, r[0].ticks), (1, 1));
        assert_eq!(
            (r[1].agent, r[1].ticks, r[1].first_t, r[1].last_t),
            (4, 2, 0.017, 0.019)
        );
    }

    /// With offsets and a formation change under way, each follower's frame is its own
    /// at that tick: the neighbours' `xbar_j` with their own moving offsets.
    #[test]
    fn the_plants_law_moves_every_frame_with_its_own_offset() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let path = root.join("graphs/formation-swap.toml");
        let text = std::fs::read_to_string(&path).unwrap().replace(
            "\n[safety]\n",
            "\n[faults]\ndead_follower = \"law\"\n\n[safety]\n",
        );
        let s = Swarm::parse(&text, &path).unwrap();
        let p = topology::analysis::riccati_p(&s, s.epsilon).unwrap();
        let mut t = Takeover::<2, 4>::of(&s, &p).unwrap();
        let x: Vec<Vector4<f64>> = (0..=4)
            .map(|i| Vector4::new(0.3 * i as f64, 2.5 + 0.1 * i as f64, 0.2, -0.1 * i as f64))
            .collect();
        let mut ts = TickState::<2>::new(&s);
        ts.alpha = vec![None, Some(0.02), Some(0.5), Some(0.03), Some(2.0)];
        // mid-swap: followers 1 and 2 move, 3 and 4 do not
        let k = 32_000;
        let mut agents: Vec<agent::Follower<2, 4>> = (1..=4)
            .map(|i| {
                let mut f = agent::Follower::<2, 4>::from_swarm(&s, i, &p);
                f.set_internal(ts.gamma_hat[i], ts.alpha[i]);
                f.frame_at(k);
                f
            })
            .collect();
        // follower 4's parents are 1 and 2, both mid-swap
        let xb: Vec<Vector4<f64>> = (1..=4).map(|j| agents[j - 1].xbar(&x[j])).collect();
        let n = |j: usize| agent::Neighbour {
            id: j,
            xbar: xb[j - 1],
            gamma: ts.gamma_hat[j],
        };
        let nb = [n(1), n(2)];
        assert_ne!(nb[0].xbar, x[1], "follower 1's frame moved");
        let want = agents[3].command(&x[4], &nb);
        assert_eq!(t.command(4, k, &x, &ts, &s, &[]).0, want);
        // follower 2 (parent 1), itself moving: its feedforward is in
        let nb = [n(1)];
        let want = agents[1].command(&x[2], &nb);
        assert_eq!(t.command(2, k, &x, &ts, &s, &[]).0, want);
    }

    #[test]
    fn a_command_is_stale_after_50_ms_or_two_control_periods() {
        let s = swarm("\n[faults]\ndead_follower = \"law\"\n");
        let p = topology::analysis::riccati_p(&s, s.epsilon).unwrap();
        let t = Takeover::<2, 4>::of(&s, &p).unwrap();
        let mut c: CommandMsg = bytemuck::Zeroable::zeroed();
        c.tick = 100;
        assert!(!t.stale(3, 149, Some(&c)));
        assert!(t.stale(3, 150, Some(&c)));
        // never the leader, and not before the first 50 ms without any command
        assert!(!t.stale(0, 10_000, Some(&c)));
        assert!(!t.stale(3, 49, None));
        assert!(t.stale(3, 50, None));
        // a control period of 40 ms: two of them
        let s = swarm("\n[faults]\ndead_follower = \"law\"\n[laws]\ncontrol_period = 0.04\n");
        let t = Takeover::<2, 4>::of(&s, &p).unwrap();
        assert!(!t.stale(3, 179, Some(&c)));
        assert!(t.stale(3, 180, Some(&c)));
    }
}
