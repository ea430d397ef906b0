//! The plant side of the tick protocol, written once over a [`PlantLink`]: the start-up
//! barrier, the states of tick k out to every agent, the commands of tick k back (all of
//! them in lockstep, whatever came by the deadline in real time), and who is alive, dead
//! or silent ([`Liveness`]). What the plant does with the commands (saturate, integrate,
//! record) is the plant process's business, not the protocol's.

use std::time::{Duration, Instant};

use topology::{Graph, Swarm};

use crate::faults::{Health, Input, Liveness};
use crate::link::{LinkError, Peer, PeerView, PlantLink};
use crate::msg::{
    finite, CommandMsg, EpochInfo, Sensed, StateMsg, FLAG_HEARTBEAT, FLAG_HELLO, FLAG_REPORT,
    FLAG_STOP, MAX_STATE,
};
use crate::reject::{check_envelope, Reason, Rejected};
use crate::{member_name, ProtocolError, HEARTBEAT};

/// The longest single wait: the loop looks at deadlines at least this often.
const WAIT_SLICE: Duration = Duration::from_millis(10);
/// How often the missing agents are looked up while the plant waits for them.
const CHECK_EVERY: Duration = Duration::from_millis(50);
/// How long an agent may be quiet in real time before the link is asked about it.
const QUIET: Duration = Duration::from_millis(20);

/// The plant on its link.
pub struct PlantSide<L: PlantLink> {
    link: L,
    n: usize,
    /// who is alive, dead, silent or cut off, and what the plant applies to each
    pub health: Liveness,
    last_heard: Vec<Instant>,
    last_check: Instant,
    command_timeout: Duration,
    /// the newest leader-epoch message, sent again to a leader that rejoins
    leader_epoch: Option<Vec<u8>>,
    /// when states last went out (heartbeats fill the silences of a long wait)
    sent: Instant,
    /// messages refused, by reason
    pub rejected: Rejected,
    /// each member's refusals, as it last reported them (index = agent id)
    pub member_rejected: Vec<Rejected>,
    /// where the members run, when the swarm spans hosts (a start-up timeout names the
    /// hosts that are missing)
    hosts: Option<topology::Deployment>,
    /// per host: lost now (host_lost recorded, host_back not yet)
    host_lost: Vec<bool>,
}

/// What a command message is, once its envelope is checked.
enum Arrival {
    /// a hello or a heartbeat: the agent lives
    Signal,
    /// a command
    Command(CommandMsg),
}

impl<L: PlantLink> PlantSide<L> {
    /// The plant of `swarm` on `link`, every agent alive.
    pub fn new(link: L, swarm: &Swarm) -> Self {
        let n = swarm.n();
        let now = Instant::now();
        Self {
            link,
            n,
            health: Liveness::new(swarm),
            last_heard: vec![now; n + 1],
            last_check: now,
            command_timeout: swarm.faults.command_wait(),
            hosts: swarm.hosts.clone(),
            host_lost: vec![false; swarm.hosts.as_ref().map_or(0, |d| d.hosts.len())],
            leader_epoch: None,
            sent: now,
            rejected: Rejected::default(),
            member_rejected: vec![Rejected::default(); n + 1],
        }
    }

    /// Agents served, the leader included.
    pub fn agents(&self) -> usize {
        self.n + 1
    }

    /// The link, for the shell that owns it.
    pub fn link(&self) -> &L {
        &self.link
    }

    /// Checks the envelope of a message that came on agent `i`'s channel.
    fn arrival(&mut self, i: usize, m: CommandMsg) -> Option<Arrival> {
        if i > self.n {
            self.rejected.add(Reason::WrongSender);
            return None;
        }
        if let Some(why) = check_envelope(m.layout, m.sender, i as u32) {
            self.rejected.add(why);
            return None;
        }
        if m.flags & FLAG_REPORT != 0 {
            match Rejected::from_report(&m) {
                Some(r) => self.member_rejected[i] = r,
                None => self.rejected.add(Reason::Malformed),
            }
            return Some(Arrival::Signal);
        }
        if m.flags & (FLAG_HELLO | FLAG_HEARTBEAT) != 0 {
            return Some(Arrival::Signal);
        }
        if !finite(&m.u) || !m.gamma_hat.is_finite() || !m.alpha.is_finite() {
            self.rejected.add(Reason::NonFinite);
            return None;
        }
        Some(Arrival::Command(m))
    }

    /// Records hosts lost and back since the last look (the link's word, from the
    /// bridge), before the members' own events that follow from it.
    fn check_hosts(&mut self, k: u64) {
        let Some(d) = &self.hosts else { return };
        for h in 0..d.hosts.len() {
            if h == d.plant {
                continue;
            }
            let reach = self.link.host(h).reach;
            let lost = match reach {
                PeerView::Gone => true,
                PeerView::Alive => false,
                PeerView::Unknown => continue,
            };
            if lost != self.host_lost[h] {
                self.host_lost[h] = lost;
                self.health.host_event(k, &d.hosts[h].name, lost);
            }
        }
    }

    /// Per host of a swarm that spans hosts, the age of its data on arrival at the
    /// plant's host (p50, p99, max, µs; None for the plant's own host and before any
    /// data), as the bridge measured it.
    pub fn host_ages(&mut self) -> Vec<Option<[u32; 3]>> {
        let Some(d) = self.hosts.clone() else {
            return Vec::new();
        };
        (0..d.hosts.len())
            .map(|h| {
                if h == d.plant {
                    None
                } else {
                    self.link.host(h).age_us
                }
            })
            .collect()
    }

    /// Waits until every agent said hello (its channels are up), or `timeout`; calls
    /// `progress(joined, total)` whenever another one joins.
    pub fn await_members(
        &mut self,
        timeout: Duration,
        mut progress: impl FnMut(usize, usize),
    ) -> Result<(), ProtocolError> {
        let mut seen = vec![false; self.n + 1];
        let start = Instant::now();
        loop {
            let mut joined = false;
            while let Some((i, m)) = self.link.recv_command()? {
                if let Some(Arrival::Signal) = self.arrival(i, m) {
                    if !seen[i] {
                        seen[i] = true;
                        joined = true;
                    }
                }
            }
            let count = seen.iter().filter(|s| **s).count();
            if joined {
                progress(count, seen.len());
            }
            if count == seen.len() {
                let now = Instant::now();
                self.last_heard.iter_mut().for_each(|t| *t = now);
                return Ok(());
            }
            if start.elapsed() > timeout {
                let missing: Vec<usize> = (0..seen.len()).filter(|&i| !seen[i]).collect();
                let names = |ids: &[usize]| {
                    ids.iter()
                        .map(|&i| member_name(i))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                let what = match &self.hosts {
                    None => names(&missing),
                    Some(d) => {
                        let by_host: Vec<String> = (0..d.hosts.len())
                            .filter_map(|h| {
                                let here: Vec<usize> = missing
                                    .iter()
                                    .copied()
                                    .filter(|&i| d.agents[i] == h)
                                    .collect();
                                (!here.is_empty())
                                    .then(|| format!("host {} ({})", d.hosts[h].name, names(&here)))
                            })
                            .collect();
                        let unreached: Vec<&str> = (0..d.hosts.len())
                            .filter(|&h| h != d.plant && self.link.host(h).reach != PeerView::Alive)
                            .map(|h| d.hosts[h].name.as_str())
                            .collect();
                        let why = if unreached.is_empty() {
                            String::new()
                        } else {
                            // the bridges relay nothing until every host has said hello
                            format!(
                                "; not connected to the plant's host: {} (is scripts/swarm.sh GRAPH --host NAME running there? Its bridge log says whether its certificate or graph file was refused; until every host is in, no host's members can join)",
                                unreached.join(", ")
                            )
                        };
                        format!("{}{why}", by_host.join("; "))
                    }
                };
                return Err(ProtocolError::PeerLost(format!(
                    "after {:.1} s these never joined: {what}; start them with the same graph file",
                    timeout.as_secs_f64(),
                )));
            }
            self.link.wait(Instant::now() + WAIT_SLICE * 5)?;
        }
    }

    /// Sends every agent its state of tick `k` (`x(i)`) with its part of the newest
    /// epoch and what it senses of nearby vehicles (`sensed[i]`; none when `sensed` is
    /// empty); the followers only when `followers` (a real-time tick between two of
    /// their control ticks wakes only the leader). Dead agents too: a process that
    /// rejoins learns the tick from it.
    pub fn send_states(
        &mut self,
        k: u64,
        x: impl Fn(usize) -> [f64; MAX_STATE],
        sensed: &[Sensed],
        infos: &[EpochInfo],
        followers: bool,
    ) -> Result<(), LinkError> {
        let to = if followers { self.n + 1 } else { 1 };
        for (i, info) in infos.iter().enumerate().take(to) {
            let mut m = StateMsg::new(self.n, k, x(i), 0, *info);
            if let Some(s) = sensed.get(i) {
                m.sensed = *s;
            }
            self.link.send_state(i, &m)?;
        }
        self.sent = Instant::now();
        Ok(())
    }

    /// Tells every agent the run is over.
    pub fn stop(&mut self, k: u64, infos: &[EpochInfo]) -> Result<(), LinkError> {
        for (i, info) in infos.iter().enumerate().take(self.n + 1) {
            self.link.send_state(
                i,
                &StateMsg::new(self.n, k, [0.0; MAX_STATE], FLAG_STOP, *info),
            )?;
        }
        Ok(())
    }

    fn heartbeat(&mut self, k: u64) -> Result<(), LinkError> {
        let zero = bytemuck::Zeroable::zeroed();
        for i in 0..=self.n {
            self.link.send_state(
                i,
                &StateMsg::new(self.n, k, [0.0; MAX_STATE], FLAG_HEARTBEAT, zero),
            )?;
        }
        self.sent = Instant::now();
        Ok(())
    }

    /// Hands the leader its input of an announced epoch ([`crate::msg::LeaderEpoch`]
    /// bytes), and keeps it for a leader that rejoins.
    pub fn send_leader_epoch(&mut self, bytes: Vec<u8>) -> Result<(), LinkError> {
        self.link.send_leader_epoch(&bytes)?;
        self.leader_epoch = Some(bytes);
        Ok(())
    }

    /// Agent `i` was heard at tick `k`: a lost one is back (and a rejoined leader gets
    /// the input profile in force again).
    fn heard(&mut self, i: usize, k: u64) -> Result<(), LinkError> {
        self.last_heard[i] = Instant::now();
        if self.health.heard(i, k) && i == 0 {
            if let Some(b) = &self.leader_epoch {
                self.link.send_leader_epoch(b)?;
            }
        }
        Ok(())
    }

    /// A new graph epoch took effect at tick `k`: who is cut off may change.
    pub fn set_graph(&mut self, graph: &Graph, k: u64) {
        self.health.set_graph(graph, k);
    }

    /// What to apply to agent `i` when it sent nothing for this tick.
    pub fn input(&self, i: usize) -> Input {
        self.health.input(i)
    }

    /// Lockstep: collects the command of tick `k` of every live agent into `out` (index =
    /// agent id). A dead agent is given up at once, a silent one after
    /// `command_timeout`, and the run goes on under the `[faults]` policies; a command of
    /// tick k from an agent not waited for (one that rejoins) is taken too. While it
    /// waits, the plant sends heartbeats, so that its agents do not take it for gone.
    /// `on_wait(waited, missing)` hears every check while agents are missing.
    pub fn collect_lockstep(
        &mut self,
        k: u64,
        out: &mut [Option<CommandMsg>],
        mut on_wait: impl FnMut(Duration, &[usize]),
    ) -> Result<(), ProtocolError> {
        out.iter_mut().for_each(|o| *o = None);
        let mut expect: Vec<bool> = (0..=self.n).map(|i| self.health.expected(i)).collect();
        self.link
            .expect_commands(expect.iter().filter(|e| **e).count());
        let start = Instant::now();
        let mut last_check = start;
        let mut warned = Duration::ZERO;
        loop {
            while let Some((i, m)) = self.link.recv_command()? {
                match self.arrival(i, m) {
                    None => {}
                    Some(Arrival::Signal) => self.heard(i, k)?,
                    Some(Arrival::Command(m)) if m.tick == k => {
                        out[i] = Some(m);
                        self.heard(i, k)?;
                        if expect
                            .iter()
                            .zip(out.iter())
                            .all(|(e, o)| !e || o.is_some())
                        {
                            // the tick is complete: no need to look at every channel again
                            return Ok(());
                        }
                    }
                    Some(Arrival::Command(m)) => {
                        // a stopped process that continues sends its old command first:
                        // it is back once it answers the tick in force
                        self.rejected.add(if m.tick < k {
                            Reason::StaleTick
                        } else {
                            Reason::FutureTick
                        });
                    }
                }
            }
            if (0..=self.n).all(|i| !expect[i] || out[i].is_some()) {
                return Ok(());
            }
            self.link.wait(Instant::now() + WAIT_SLICE)?;
            if self.sent.elapsed() >= HEARTBEAT {
                self.heartbeat(k)?;
            }
            if last_check.elapsed() >= CHECK_EVERY {
                last_check = Instant::now();
                let waited = start.elapsed();
                let missing: Vec<usize> = (0..=self.n)
                    .filter(|&i| expect[i] && out[i].is_none())
                    .collect();
                self.check_hosts(k);
                for &i in &missing {
                    if self.link.peer(Peer::Member(i)) == PeerView::Gone {
                        self.health.lose(i, k, true);
                        expect[i] = false;
                    } else if waited > self.command_timeout {
                        self.health.lose(i, k, false);
                        expect[i] = false;
                    }
                }
                let left = expect.iter().filter(|e| **e).count();
                self.link.expect_commands(left);
                on_wait(waited, &missing);
                if waited > warned + Duration::from_secs(1) {
                    warned = waited;
                    tracing::info!(tick = k, ?missing, "waiting for commands");
                }
            }
        }
    }

    /// Real time: takes every command that arrives until `deadline`, keeping the newest
    /// per agent in `latest` (index = agent id) and counting in `late` those that came
    /// for a tick whose deadline had passed. Then looks up the agents quiet for a few
    /// periods: gone means dead; alive but quiet past `command_timeout`, silent.
    pub fn collect_realtime(
        &mut self,
        k: u64,
        deadline: Instant,
        latest: &mut [Option<CommandMsg>],
        late: &mut [u64],
    ) -> Result<(), ProtocolError> {
        loop {
            while let Some((i, m)) = self.link.recv_command()? {
                match self.arrival(i, m) {
                    None => {}
                    Some(Arrival::Signal) => self.heard(i, k)?,
                    Some(Arrival::Command(m)) if m.tick > k => {
                        self.rejected.add(Reason::FutureTick);
                    }
                    Some(Arrival::Command(m)) => {
                        if m.tick < k {
                            late[i] += 1;
                        }
                        if latest[i].is_none_or(|old| m.tick >= old.tick) {
                            latest[i] = Some(m);
                        }
                        self.heard(i, k)?;
                    }
                }
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            if latest.iter().all(|c| c.is_some_and(|c| c.tick == k)) {
                // everyone answered: sleep out the rest of the period precisely
                std::thread::sleep(deadline - now);
                break;
            }
            self.link.wait(deadline)?;
        }
        let after = Instant::now();
        if after - self.last_check < CHECK_EVERY {
            return Ok(());
        }
        self.check_hosts(k);
        let quiet: Vec<usize> = (0..=self.n)
            .filter(|&i| self.health.health(i) != Health::Dead)
            .filter(|&i| after - self.last_heard[i] > QUIET)
            .collect();
        if quiet.is_empty() {
            return Ok(());
        }
        self.last_check = after;
        for i in quiet {
            if self.link.peer(Peer::Member(i)) == PeerView::Gone {
                self.health.lose(i, k, true);
            } else if after - self.last_heard[i] > self.command_timeout {
                self.health.lose(i, k, false);
            }
        }
        Ok(())
    }
}
