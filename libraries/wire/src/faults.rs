//! What the plant knows about its agents' health, and what it does about it: who is
//! alive, dead or silent, which followers are cut off from the leader, and the input it
//! applies in their place. Pure bookkeeping, so that the rules are tested without
//! processes; the plant side of the protocol ([`crate::plant`]) feeds it what it sees.

use serde::{Deserialize, Serialize};
use topology::{DeadFollower, Graph, Swarm};

/// What happened to an agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// its process is gone
    Dead,
    /// alive, but no command within `command_timeout`
    Silent,
    /// a dead one is back
    Rejoined,
    /// a silent one answers again
    Back,
    /// every path from the leader runs through a dead or silent agent
    CutOff,
    /// a path from the leader is back
    Reconnected,
    /// a host of a swarm that spans hosts is unreachable (a cut link, its bridge gone);
    /// its members then get their own events
    HostLost,
    /// a lost host is reachable again
    HostBack,
}

impl FaultKind {
    /// The name in `summary.json` and the logs.
    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::Dead => "dead",
            FaultKind::Silent => "silent",
            FaultKind::Rejoined => "rejoined",
            FaultKind::Back => "back",
            FaultKind::CutOff => "cut_off",
            FaultKind::Reconnected => "reconnected",
            FaultKind::HostLost => "host_lost",
            FaultKind::HostBack => "host_back",
        }
    }
}

/// One entry of `faults` in `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FaultEvent {
    /// simulated time, s
    pub t: f64,
    /// agent id (0 = leader); null for an event of a host
    pub agent: Option<usize>,
    /// what happened
    pub event: FaultKind,
    /// the host, for `host_lost` and `host_back` (absent otherwise)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

impl FaultEvent {
    /// Who it happened to, for logs and plots: `agent-3`, `leader`, `host air1`.
    pub fn who(&self) -> String {
        match (&self.host, self.agent) {
            (Some(h), _) => format!("host {h}"),
            (None, Some(a)) => crate::member_name(a),
            (None, None) => "?".to_string(),
        }
    }
}

/// The health of one agent as the plant sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Health {
    /// commands arrive; the plant waits for them in lockstep
    Alive,
    /// its process is gone
    Dead,
    /// its process lives but it does not answer
    Silent,
}

/// What the plant applies to an agent this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// the command it sent (or, in real time, the newest it has)
    Commanded,
    /// its last command again
    HoldLast,
    /// zero
    Zero,
    /// the input that brings it to rest at its own bound and holds it there
    /// (`topology::math::dynamics::brake`), from the plant's state of it
    Brake,
    /// the follower's own law, computed by the plant from the states it has
    /// (`dead_follower = "law"`)
    Law,
}

/// The plant's record of who is alive.
#[derive(Debug, Clone)]
pub struct Liveness {
    health: Vec<Health>,
    cut_off: Vec<bool>,
    graph: Graph,
    dead_follower: DeadFollower,
    dt: f64,
    /// every event so far, in order
    pub events: Vec<FaultEvent>,
}

impl Liveness {
    /// Everyone alive, on the graph of `swarm`.
    pub fn new(swarm: &Swarm) -> Self {
        let n = swarm.n();
        Self {
            health: vec![Health::Alive; n + 1],
            cut_off: vec![false; n + 1],
            graph: swarm.graph.clone(),
            dead_follower: swarm.faults.dead_follower,
            dt: swarm.dt,
            events: Vec::new(),
        }
    }

    /// The health of agent `i`.
    pub fn health(&self, i: usize) -> Health {
        self.health[i]
    }

    /// True when the plant waits for agent `i`'s command (lockstep).
    pub fn expected(&self, i: usize) -> bool {
        self.health[i] == Health::Alive
    }

    /// What to apply to agent `i`: its command while alive; for a lost leader zero (the
    /// plant integrates it unforced, which is what its followers predict); for a lost
    /// follower the `dead_follower` policy.
    pub fn input(&self, i: usize) -> Input {
        match (self.health[i], i) {
            (Health::Alive, _) => Input::Commanded,
            (_, 0) => Input::Zero,
            _ => match self.dead_follower {
                DeadFollower::Brake => Input::Brake,
                DeadFollower::HoldLast => Input::HoldLast,
                DeadFollower::Zero => Input::Zero,
                DeadFollower::Law => Input::Law,
            },
        }
    }

    fn push(&mut self, k: u64, agent: usize, event: FaultKind) {
        let t = topology::tick_time(k, self.dt);
        tracing::warn!(
            agent,
            tick = k,
            "fault: {} {} at t = {t:.3} s",
            crate::member_name(agent),
            event.as_str()
        );
        self.events.push(FaultEvent {
            t,
            agent: Some(agent),
            event,
            host: None,
        });
    }

    /// Host `host` was lost (`lost`) or is back at tick `k`.
    pub fn host_event(&mut self, k: u64, host: &str, lost: bool) {
        let t = topology::tick_time(k, self.dt);
        let event = if lost {
            FaultKind::HostLost
        } else {
            FaultKind::HostBack
        };
        tracing::warn!(
            host,
            tick = k,
            "fault: host {host} {} at t = {t:.3} s",
            event.as_str()
        );
        self.events.push(FaultEvent {
            t,
            agent: None,
            event,
            host: Some(host.to_string()),
        });
    }

    /// Agent `i` was found dead (`dead`) or silent at tick `k`. No-op when it is
    /// already lost that way.
    pub fn lose(&mut self, i: usize, k: u64, dead: bool) {
        let h = if dead { Health::Dead } else { Health::Silent };
        if self.health[i] == h {
            return;
        }
        self.health[i] = h;
        self.push(
            k,
            i,
            if dead {
                FaultKind::Dead
            } else {
                FaultKind::Silent
            },
        );
        self.update_cut_off(k);
    }

    /// Agent `i` was heard at tick `k` (a command or a hello): a lost one is back.
    /// Returns true when it was lost until now.
    pub fn heard(&mut self, i: usize, k: u64) -> bool {
        let event = match self.health[i] {
            Health::Alive => return false,
            Health::Dead => FaultKind::Rejoined,
            Health::Silent => FaultKind::Back,
        };
        self.health[i] = Health::Alive;
        self.push(k, i, event);
        self.update_cut_off(k);
        true
    }

    /// A new graph epoch took effect at tick `k`: who is cut off may change.
    pub fn set_graph(&mut self, graph: &Graph, k: u64) {
        self.graph = graph.clone();
        self.update_cut_off(k);
    }

    /// The followers that are alive but have no path from the leader through live
    /// followers. The leader counts as the root even when dead: its children keep the
    /// formation about its last state, so a dead leader is its own event, not N cut-offs.
    pub fn cut_off(&self) -> Vec<usize> {
        (1..self.health.len())
            .filter(|&i| self.cut_off[i])
            .collect()
    }

    fn update_cut_off(&mut self, k: u64) {
        let n = self.health.len() - 1;
        let mut reached = vec![false; n + 1];
        reached[0] = true;
        let mut stack = vec![0usize];
        while let Some(j) = stack.pop() {
            for c in self.graph.children(j) {
                if c <= n && !reached[c] && self.health[c] == Health::Alive {
                    reached[c] = true;
                    stack.push(c);
                }
            }
        }
        for (i, &r) in reached.iter().enumerate().skip(1) {
            let now = self.health[i] == Health::Alive && !r;
            if now != self.cut_off[i] {
                self.cut_off[i] = now;
                let kind = if now {
                    FaultKind::CutOff
                } else {
                    FaultKind::Reconnected
                };
                self.push(k, i, kind);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Swarm {
        // 0 -> 1 -> 2 -> 3, and 0 -> 4
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../graphs/paper-adaptive.toml"
        ))
        .unwrap()
        .replace(
            r#"edges = ["0 -> 1", "1 -> 2", "2 -> 3", "1 -> 4", "2 -> 4"]"#,
            r#"edges = ["0 -> 1", "1 -> 2", "2 -> 3", "0 -> 4"]"#,
        );
        Swarm::parse(&text, std::path::Path::new("chain.toml")).unwrap()
    }

    fn events(l: &Liveness) -> Vec<(usize, &'static str)> {
        l.events
            .iter()
            .map(|e| (e.agent.unwrap_or(usize::MAX), e.event.as_str()))
            .collect()
    }

    #[test]
    fn a_dead_follower_cuts_off_those_behind_it_and_a_rejoin_reconnects_them() {
        let s = chain();
        let mut l = Liveness::new(&s);
        l.lose(2, 100, true);
        assert_eq!(l.cut_off(), vec![3]);
        assert!(!l.expected(2) && l.expected(3));
        assert_eq!(events(&l), vec![(2, "dead"), (3, "cut_off")]);
        assert_eq!(l.events[0].t, 100.0 * s.dt);
        l.lose(2, 101, true); // seen again: no new event
        assert_eq!(l.events.len(), 2);
        l.heard(2, 200);
        assert!(l.cut_off().is_empty());
        assert_eq!(events(&l)[2..], [(2, "rejoined"), (3, "reconnected")]);
        l.heard(2, 201); // alive already: nothing
        assert_eq!(l.events.len(), 4);
    }

    #[test]
    fn a_silent_agent_comes_back_and_the_policy_decides_its_input() {
        let mut s = chain();
        let mut l = Liveness::new(&s);
        l.lose(4, 5, false);
        assert_eq!(l.health(4), Health::Silent);
        // the default: brake it to rest
        assert_eq!(l.input(4), Input::Brake);
        assert_eq!(l.input(1), Input::Commanded);
        l.heard(4, 6);
        assert_eq!(events(&l), vec![(4, "silent"), (4, "back")]);
        assert_eq!(l.input(4), Input::Commanded);
        for (policy, input) in [
            (DeadFollower::Zero, Input::Zero),
            (DeadFollower::HoldLast, Input::HoldLast),
            (DeadFollower::Brake, Input::Brake),
            (DeadFollower::Law, Input::Law),
        ] {
            s.faults.dead_follower = policy;
            let mut l = Liveness::new(&s);
            l.lose(4, 5, true);
            assert_eq!(l.input(4), input, "{policy}");
            // a follower cut off behind a dead one is alive: its commands are applied
            l.lose(2, 6, true);
            assert_eq!(l.cut_off(), vec![3]);
            assert_eq!(l.input(3), Input::Commanded);
        }
    }

    #[test]
    fn the_default_policy_is_brake_for_every_model() {
        let base = chain().source;
        let files = [
            base.clone(),
            // no velocity state
            base.replace(
                "model = \"double-integrator\"",
                "model = \"single-integrator\"",
            )
            .lines()
            .filter(|l| !l.starts_with("v = "))
            .collect::<Vec<_>>()
            .join("\n"),
            base.replace("model = \"double-integrator\"", "model = \"quadrotor\"")
                + "\n[vehicle]\naltitude = 1.0\n",
        ];
        for text in files {
            let s = Swarm::parse(&text, std::path::Path::new("chain.toml"))
                .unwrap_or_else(|e| panic!("{e:?}"));
            assert_eq!(s.faults.dead_follower, DeadFollower::Brake, "{}", s.model);
            let mut l = Liveness::new(&s);
            l.lose(4, 1, true);
            assert_eq!(l.input(4), Input::Brake, "{}", s.model);
            // a dead leader is never braked: its followers predict it with zero input
            l.lose(0, 2, true);
            assert_eq!(l.input(0), Input::Zero);
        }
    }

    #[test]
    fn a_dead_leader_gets_zero_input_and_cuts_off_nobody() {
        let s = chain();
        let mut l = Liveness::new(&s);
        l.lose(0, 10, true);
        assert_eq!(l.input(0), Input::Zero);
        assert!(l.cut_off().is_empty());
        assert_eq!(events(&l), vec![(0, "dead")]);
    }

    #[test]
    fn a_new_graph_can_reconnect_a_cut_off_follower() {
        let s = chain();
        let mut l = Liveness::new(&s);
        l.lose(1, 10, true);
        assert_eq!(l.cut_off(), vec![2, 3]);
        let g = Graph::new(
            s.n(),
            s.graph
                .edges()
                .iter()
                .copied()
                .chain([topology::Edge { from: 0, to: 2 }]),
        );
        l.set_graph(&g, 20);
        assert!(l.cut_off().is_empty());
    }
}
