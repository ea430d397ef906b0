//! The member side of the tick protocol (the leader and every follower), written once over
//! a [`MemberLink`]: in lockstep, per tick, wait for the own state `x_i(k)`, publish to the
//! children, wait for every live parent's tick-k message, send the command; in real time,
//! act on every new own state with the freshest message of each parent.
//!
//! Around that loop: graph epochs (announced in the state messages, switched at one tick
//! for everyone), parents that die or go silent (dropped or held by the `[faults]`
//! policy, taken back when heard again), a plant that dies, rejoining a running swarm,
//! and heartbeats while waiting.

use std::time::{Duration, Instant};

use topology::{FaultPolicy, SilentNeighbour, Swarm};

use crate::link::{LinkError, MemberLink, Peer, PeerView};
use crate::msg::{
    finite, plant_id, CommandMsg, EpochInfo, LeaderEpoch, NeighbourMsg, StateMsg, FLAG_HEARTBEAT,
    FLAG_HELLO, FLAG_STOP, MAX_STATE,
};
use crate::reject::{check_envelope, Reason, Rejected};
use crate::{member_name, ProtocolError, HEARTBEAT};

/// What a member is handed at tick k.
pub struct Tick<'a> {
    /// tick k
    pub k: u64,
    /// own state `x_i(k)`
    pub x: &'a [f64; MAX_STATE],
    /// the parents' messages, in increasing id: all of tick k in lockstep; in real time
    /// the freshest of each parent heard so far (parents never heard are left out). A
    /// lost parent is left out, or held at its last message (see `held`).
    pub parents: &'a [NeighbourMsg],
    /// the ids of the parents in `parents` that are lost and held at their last message:
    /// the leader always (a follower predicts it forward), the others under
    /// `silent_neighbour = "hold"`
    pub held: &'a [usize],
    /// ticks since the member's previous command (1 in lockstep, unless it fell behind or
    /// just joined; more in real time when it missed a state): the internal states
    /// advance by `gap * dt`
    pub gap: u64,
}

/// What a member computes: the control law behind the protocol (the leader's input
/// profile, a follower's controller). Pure with respect to the link: the protocol decides
/// when it runs and with which messages.
pub trait Controller {
    /// Step 1 of tick k: the message to the children, from the own state `x_i(k)`.
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg;
    /// Steps 2 and 4 of tick k: the command to the plant from the own state and the
    /// parents' messages; then the member advances its internal state.
    fn command(&mut self, tick: &Tick<'_>) -> CommandMsg;
    /// A new graph epoch takes effect now (before this tick's `publish`): new offset,
    /// new mu2, and for the leader the new input profile when the epoch changed it; the
    /// channels have already switched to the new parents and children.
    fn apply_epoch(&mut self, _info: &EpochInfo, _leader: Option<&LeaderEpoch>) {}
}

/// How long a parent may be quiet before the link is asked whether it died: short,
/// because asking is cheap next to the tick it saves, and a live parent is never dropped
/// for it (only a dead one, or one silent past `neighbour_timeout`).
const SUSPECT_AFTER: Duration = Duration::from_millis(20);
/// How long the plant may be quiet before the link is asked whether it is still there.
const PLANT_QUIET: Duration = Duration::from_secs(2);
/// Past this without a word from the plant (not even a heartbeat) a member whose link
/// cannot see the plant's process gives up on it.
const PLANT_TIMEOUT: Duration = Duration::from_secs(10);
/// The longest single wait: the loop looks at deadlines at least this often.
const WAIT_SLICE: Duration = Duration::from_millis(10);
/// How often a member that has not started repeats its hello (the plant's channel may not
/// have existed when it first said it; a hello is idempotent).
const HELLO_EVERY: Duration = Duration::from_millis(20);
/// How far ahead of the own newest state a parent's tick may be before it is refused as
/// forged: a live parent is at most a tick or two ahead; a rejoining member may lag a
/// little more.
const FUTURE_TICKS: u64 = 1_000;
/// How often a member tells the plant its refusal counts, when they changed.
const REPORT_EVERY: Duration = Duration::from_secs(1);

/// How a member runs.
#[derive(Debug, Clone, Copy)]
pub struct MemberOptions {
    /// How long to wait for the plant's first state before giving up: at least as long
    /// as the plant waits for the members, so that a slow start is never a failure.
    pub startup_timeout: Duration,
}

impl Default for MemberOptions {
    fn default() -> Self {
        Self {
            startup_timeout: Duration::from_secs(60),
        }
    }
}

/// One in-neighbour: what it sent, and whether it is treated as lost.
struct Parent {
    id: usize,
    /// lockstep: its message of the tick being computed; real time: its newest
    slot: Option<NeighbourMsg>,
    /// the newest message it ever sent (what `hold` keeps using)
    last: Option<NeighbourMsg>,
    /// when its newest message arrived
    heard_at: Option<Instant>,
    /// dead or silent past the timeout: not waited for, dropped or held by the policy
    lost: bool,
}

impl Parent {
    fn new(id: usize) -> Self {
        Self {
            id,
            slot: None,
            last: None,
            heard_at: None,
            lost: false,
        }
    }
}

/// A member of the swarm on its link.
pub struct Member<L: MemberLink> {
    link: L,
    id: usize,
    plant_sender: u32,
    dt: f64,
    /// the in-neighbours in force, in increasing id
    parents: Vec<Parent>,
    /// the out-neighbours in force
    children: Vec<usize>,
    /// the graph epoch in force
    epoch: u32,
    /// an announced epoch, its new channels already open
    pending: Option<EpochInfo>,
    /// the epoch in force, as this member was told of it
    info: EpochInfo,
    /// leader inputs of announced epochs, until they take effect
    leader_epochs: Vec<LeaderEpoch>,
    /// the epoch of the leader input in force (None: the graph file's)
    leader_applied: Option<u32>,
    faults: FaultPolicy,
    /// real time: how long to wait for the parents' messages of a tick, s
    parent_wait: f64,
    /// whether parents' messages should wake this member (lockstep, or real time with a
    /// parent wait)
    waits_for_parents: bool,
    opts: MemberOptions,
    /// when the last message went to the plant (heartbeats fill the silences)
    sent_to_plant: Instant,
    /// the clock, read once per turn of the loop: a tick's bookkeeping needs no finer
    /// time, and reading the clock is a good part of a tick's cost on a busy machine
    now: Instant,
    /// the newest own state seen, for refusing forged far-future ticks
    newest: u64,
    /// messages refused, by reason
    pub rejected: Rejected,
    /// the counts the plant was last told, and when
    reported: (Rejected, Instant),
}

impl<L: MemberLink> Member<L> {
    /// Member `id` of `swarm` on `link`; opens the channels of its parents and children
    /// in the file's graph (an agent has no channel to anyone else).
    pub fn new(
        mut link: L,
        swarm: &Swarm,
        id: usize,
        opts: MemberOptions,
    ) -> Result<Self, LinkError> {
        let parents: Vec<Parent> = swarm
            .graph
            .in_neighbours(id)
            .into_iter()
            .map(Parent::new)
            .collect();
        for p in &parents {
            link.open_parent(p.id)?;
        }
        let children = swarm.graph.children(id);
        for &c in &children {
            link.open_child(c)?;
        }
        link.expect_parents(parents.len());
        Ok(Self {
            link,
            id,
            plant_sender: plant_id(swarm.n()),
            dt: swarm.dt,
            parents,
            children,
            epoch: 0,
            pending: None,
            info: EpochInfo::for_agent(swarm, id, 0, 0),
            leader_epochs: Vec::new(),
            leader_applied: None,
            faults: swarm.faults,
            // a share of the plant's period, whose end is the deadline of every command
            // (also under a longer control period: its command is due at its own tick)
            parent_wait: swarm.realtime.parent_wait_seconds(swarm.dt),
            waits_for_parents: true,
            opts,
            sent_to_plant: Instant::now(),
            now: Instant::now(),
            newest: 0,
            rejected: Rejected::default(),
            reported: (Rejected::default(), Instant::now()),
        })
    }

    /// The link, for the shell that owns it (its own counters, its teardown).
    pub fn link(&self) -> &L {
        &self.link
    }

    /// Tells the link how many parents' messages complete a tick: the live ones; none at
    /// all (never ring for parents) while the member does not wait for them (real time
    /// with no parent wait).
    fn expect_parents(&mut self) {
        let live = self.parents.iter().filter(|p| !p.lost).count();
        let n = if self.waits_for_parents {
            live
        } else {
            usize::MAX
        };
        self.link.expect_parents(n);
    }

    fn refuse(&mut self, why: Reason) {
        self.rejected.add(why);
    }

    fn send(&mut self, msg: CommandMsg) -> Result<(), LinkError> {
        self.link.send_command(&msg)?;
        self.sent_to_plant = self.now;
        Ok(())
    }

    /// Tells the plant the refusal counts at tick `tick` when they changed and the last
    /// report is `every` old (`Duration::ZERO`: now, at the end of the run).
    fn report(&mut self, tick: u64, every: Duration) -> Result<(), LinkError> {
        if self.rejected != self.reported.0 && self.reported.1.elapsed() >= every {
            self.send(self.rejected.report(self.id, tick))?;
            self.reported = (self.rejected, Instant::now());
        }
        Ok(())
    }

    /// The next valid message from the plant, refusing (and counting) the others.
    fn next_state(&mut self) -> Result<Option<StateMsg>, LinkError> {
        while let Some(m) = self.link.recv_state()? {
            if let Some(why) = check_envelope(m.layout, m.sender, self.plant_sender) {
                self.refuse(why);
                continue;
            }
            if !finite(&m.x) || !m.epoch.mu2.is_finite() || !finite(&m.epoch.offset) {
                self.refuse(Reason::NonFinite);
                continue;
            }
            return Ok(Some(m));
        }
        Ok(None)
    }

    /// Takes the leader-epoch messages that arrived (the leader's only). One for an
    /// epoch already in force (the plant sends it again to a leader that rejoins) is
    /// applied at once, unless a newer one was.
    fn drain_leader_epochs(
        &mut self,
        ctl: &mut (impl Controller + ?Sized),
    ) -> Result<(), LinkError> {
        while let Some(bytes) = self.link.recv_leader_epoch()? {
            match LeaderEpoch::from_bytes(&bytes) {
                Some(e) if e.epoch > self.epoch => self.leader_epochs.push(e),
                Some(e) if self.leader_applied.is_none_or(|a| a < e.epoch) => {
                    self.leader_applied = Some(e.epoch);
                    ctl.apply_epoch(&self.info, Some(&e));
                }
                Some(_) => {}
                None => self.refuse(Reason::Malformed),
            }
        }
        Ok(())
    }

    /// Notes the epoch a state message announces; opens the channels to the new parents
    /// and children at once, ticks before they are needed, so that no message of the
    /// first tick of the epoch can be missed.
    fn note_epoch(&mut self, info: &EpochInfo) -> Result<(), LinkError> {
        let newer = info.epoch > self.epoch && self.pending.is_none_or(|p| p.epoch < info.epoch);
        if !newer {
            return Ok(());
        }
        if let Some(old) = self.pending.take() {
            // an epoch announced and overtaken before it took effect: close what only it
            // opened
            self.close_unused(&old, info);
        }
        for j in info.parents() {
            if !self.parents.iter().any(|p| p.id == j) {
                self.link.open_parent(j)?;
            }
        }
        for c in info.children() {
            if !self.children.contains(&c) {
                self.link.open_child(c)?;
            }
        }
        self.pending = Some(*info);
        Ok(())
    }

    /// Closes what `old` opened that neither the epoch in force nor `next` uses.
    fn close_unused(&mut self, old: &EpochInfo, next: &EpochInfo) {
        let (np, nc) = (next.parents(), next.children());
        for j in old.parents() {
            if !self.parents.iter().any(|p| p.id == j) && !np.contains(&j) {
                self.link.close_parent(j);
            }
        }
        for c in old.children() {
            if !self.children.contains(&c) && !nc.contains(&c) {
                self.link.close_child(c);
            }
        }
    }

    /// Switches to the announced epoch when `tick` reached it; returns its info and, for
    /// the leader, its new input.
    fn switch_if_due(&mut self, tick: u64) -> Option<(EpochInfo, Option<LeaderEpoch>)> {
        let info = self.pending.filter(|p| p.tick <= tick)?;
        self.pending = None;
        let new_parents = info.parents();
        let mut old = std::mem::take(&mut self.parents);
        for p in &old {
            if !new_parents.contains(&p.id) {
                self.link.close_parent(p.id);
            }
        }
        for j in new_parents {
            if let Some(pos) = old.iter().position(|p| p.id == j) {
                self.parents.push(old.swap_remove(pos));
            } else {
                // what a new parent sent before the epoch belongs to no tick used here:
                // drain_parents refuses it as stale against the epoch's first tick
                let mut p = Parent::new(j);
                p.heard_at = Some(self.now);
                self.parents.push(p);
            }
        }
        let new_children = info.children();
        for &c in &self.children {
            if !new_children.contains(&c) {
                self.link.close_child(c);
            }
        }
        self.children = new_children;
        self.epoch = info.epoch;
        self.expect_parents();
        // the newest input up to this epoch: an epoch that did not change the input
        // brings none, and a rejoined leader may get one of an earlier epoch
        let leader = self
            .leader_epochs
            .iter()
            .filter(|e| e.epoch <= info.epoch)
            .max_by_key(|e| e.epoch)
            .cloned();
        self.leader_epochs.retain(|e| e.epoch > info.epoch);
        if leader.is_some() {
            self.leader_applied = self.leader_applied.max(Some(info.epoch));
        }
        self.info = info;
        Some((info, leader))
    }

    /// Drains every parent's channel: in lockstep (`want` = tick k) a message of tick k
    /// or later fills the slot, in real time (`want` None) any newer message does. A
    /// message from a lost parent brings it back.
    fn drain_parents(&mut self, want: Option<u64>, epoch_tick: u64) -> Result<(), LinkError> {
        let limit = self.newest + FUTURE_TICKS;
        let mut back = false;
        for pos in 0..self.parents.len() {
            let id = self.parents[pos].id;
            let p = &self.parents[pos];
            if let (Some(k), false, Some(m)) = (want, p.lost, p.slot) {
                if m.tick >= k {
                    // lockstep: this tick's message is here; a live parent sends no other
                    continue;
                }
            }
            while let Some(m) = self.link.recv_parent(id)? {
                if let Some(why) = check_envelope(m.layout, m.sender, id as u32) {
                    self.rejected.add(why);
                    continue;
                }
                if m.flags & FLAG_HEARTBEAT != 0 {
                    self.parents[pos].heard_at = Some(self.now);
                    continue;
                }
                if !finite(&m.xbar) || !m.gamma.is_finite() {
                    self.rejected.add(Reason::NonFinite);
                    continue;
                }
                if m.tick > limit {
                    self.rejected.add(Reason::FutureTick);
                    continue;
                }
                if m.tick < epoch_tick {
                    // sent to its children of the old graph: no tick used here, and no
                    // fault of the sender's either
                    continue;
                }
                let p = &mut self.parents[pos];
                let fresh = match want {
                    Some(k) => m.tick >= k,
                    None => p.slot.is_none_or(|old| m.tick > old.tick),
                };
                if !fresh {
                    self.rejected.add(Reason::StaleTick);
                    continue;
                }
                if p.lost {
                    p.lost = false;
                    back = true;
                    tracing::info!(
                        neighbour = p.id,
                        tick = m.tick,
                        "neighbour {} is back; using it again",
                        member_name(p.id)
                    );
                }
                p.slot = Some(m);
                p.last = Some(m);
                p.heard_at = Some(self.now);
                if want.is_some() {
                    // lockstep: a parent sends one message a tick, and this is it; what
                    // else it queued is for later ticks
                    break;
                }
            }
        }
        if back {
            self.expect_parents();
        }
        Ok(())
    }

    /// Marks parent `pos` lost and says what the policy does with it.
    fn lose(&mut self, pos: usize, why: &str) {
        let policy = self.faults.silent_neighbour;
        let p = &mut self.parents[pos];
        p.lost = true;
        let what = if p.id == 0 {
            "keeping the formation about its last state, predicted with zero input"
        } else if policy == SilentNeighbour::Hold {
            "holding its last message (silent_neighbour = \"hold\")"
        } else {
            "dropping it from zeta (silent_neighbour = \"drop\")"
        };
        tracing::warn!(
            neighbour = p.id,
            "neighbour {} {why}: {what}",
            member_name(p.id)
        );
        self.expect_parents();
    }

    /// Finds parents that are dead (the link says their process is gone) or silent past
    /// `neighbour_timeout` among those the member is waiting for (`quiet` tells how long
    /// each has been quiet, None when it is not waited for), and marks them lost.
    fn check_parents(&mut self, quiet: impl Fn(&Parent) -> Option<Duration>) {
        let timeout = Duration::from_secs_f64(self.faults.neighbour_timeout);
        for pos in 0..self.parents.len() {
            let p = &self.parents[pos];
            if p.lost {
                continue;
            }
            let Some(q) = quiet(p) else { continue };
            if q > timeout {
                self.lose(pos, &format!("silent for {:.3} s", q.as_secs_f64()));
            } else if q > SUSPECT_AFTER && self.link.peer(Peer::Member(p.id)) == PeerView::Gone {
                self.lose(pos, "is dead (its process is gone)");
            }
        }
    }

    /// What the member uses of its parents now: the slots of the live ones (taken in
    /// lockstep), the last message of the lost ones the policy holds.
    fn gather(&mut self, take: bool, heard: &mut Vec<NeighbourMsg>, held: &mut Vec<usize>) {
        heard.clear();
        held.clear();
        let hold = self.faults.silent_neighbour == SilentNeighbour::Hold;
        for p in &mut self.parents {
            if p.lost {
                if let (true, Some(m)) = (p.id == 0 || hold, p.last) {
                    heard.push(m);
                    held.push(p.id);
                }
                if take {
                    p.slot = None;
                }
            } else if let Some(m) = if take { p.slot.take() } else { p.slot } {
                heard.push(m);
            }
        }
    }

    /// After a wait: repeats the hello until the first state, sends a heartbeat when the
    /// plant heard nothing for a while, and ends the run when the plant is gone.
    fn after_wait(
        &mut self,
        started: Option<Instant>,
        tick: u64,
        plant_heard: &mut Instant,
        since: Instant,
    ) -> Result<(), ProtocolError> {
        let now = self.now;
        if started.is_some() {
            self.report(tick, REPORT_EVERY)?;
        }
        let quiet = now.saturating_duration_since(self.sent_to_plant);
        match started {
            None if quiet >= HELLO_EVERY => {
                self.send(CommandMsg::signal(self.id, 0, FLAG_HELLO))?;
            }
            Some(_) if quiet >= HEARTBEAT => {
                self.send(CommandMsg::signal(self.id, tick, FLAG_HEARTBEAT))?;
            }
            _ => {}
        }
        if started.is_none() {
            // before the first state a plant that is not there yet looks just like one
            // that is gone: wait for it up to the start-up timeout
            if now.saturating_duration_since(since) > self.opts.startup_timeout {
                return Err(ProtocolError::PeerLost(format!(
                    "the plant never sent a state within {:.0} s: start plant-sim with the same graph file",
                    self.opts.startup_timeout.as_secs_f64()
                )));
            }
            return Ok(());
        }
        let heard = now.saturating_duration_since(*plant_heard);
        if heard > PLANT_QUIET {
            match self.link.peer(Peer::Plant) {
                PeerView::Gone => {
                    return Err(ProtocolError::PeerLost(format!(
                        "the plant (plant-sim) is not running (waiting for tick {tick})"
                    )))
                }
                PeerView::Alive => *plant_heard = now,
                PeerView::Unknown if heard > PLANT_TIMEOUT => {
                    return Err(ProtocolError::PeerLost(format!(
                        "nothing from the plant for {:.0} s, not even a heartbeat (waiting for tick {tick})",
                        PLANT_TIMEOUT.as_secs_f64()
                    )))
                }
                PeerView::Unknown => {}
            }
        }
        Ok(())
    }

    fn publish(&mut self, msg: NeighbourMsg) -> Result<(), LinkError> {
        self.link.publish(&msg)
    }

    /// Runs the lockstep protocol until the plant says stop; returns the commands sent.
    /// Publishing before waiting for the parents is what keeps cycles of the graph free
    /// of deadlock. A parent that dies, or stays silent past `neighbour_timeout`, is no
    /// longer waited for (the policy drops or holds it) until it is heard again.
    ///
    /// The first state decides the tick: a process started into a running swarm (a
    /// rejoin) adopts the plant's tick, and one the plant left behind (it was silent)
    /// jumps to the newest.
    pub fn run_lockstep(
        &mut self,
        ctl: &mut (impl Controller + ?Sized),
    ) -> Result<u64, ProtocolError> {
        self.send(CommandMsg::signal(self.id, 0, FLAG_HELLO))?;
        let since = Instant::now();
        let mut started: Option<Instant> = None;
        let mut expected: u64 = 0;
        let mut last_cmd: Option<u64> = None;
        let mut state: Option<[f64; MAX_STATE]> = None;
        let mut published: Option<Instant> = None;
        let mut epoch_tick = 0;
        let mut heard: Vec<NeighbourMsg> = Vec::new();
        let mut held: Vec<usize> = Vec::new();
        let mut plant_heard = Instant::now();
        let mut commands = 0u64;
        loop {
            self.now = Instant::now();
            self.drain_leader_epochs(ctl)?;
            while let Some(m) = self.next_state()? {
                plant_heard = self.now;
                if m.flags & FLAG_STOP != 0 {
                    self.report(m.tick, Duration::ZERO)?;
                    return Ok(commands);
                }
                if m.flags & FLAG_HEARTBEAT != 0 {
                    continue;
                }
                if m.tick < expected || (m.tick == expected && state.is_some()) {
                    self.refuse(Reason::StaleTick);
                    continue;
                }
                if m.tick > expected {
                    if last_cmd.is_some() {
                        tracing::warn!(
                            from = expected,
                            to = m.tick,
                            "the plant went on without this agent; resuming at tick {}",
                            m.tick
                        );
                    } else if started.is_none() {
                        tracing::info!(tick = m.tick, "joining a running swarm at tick {}", m.tick);
                    }
                    expected = m.tick;
                    published = None;
                }
                self.newest = self.newest.max(m.tick);
                self.note_epoch(&m.epoch)?;
                if let Some((info, leader)) = self.switch_if_due(expected) {
                    epoch_tick = info.tick;
                    ctl.apply_epoch(&info, leader.as_ref());
                }
                state = Some(m.x);
                started.get_or_insert_with(Instant::now);
            }
            // while this tick's parents are not all in, looking at them finds them empty
            // (the link rings when the last one comes)
            if self.link.parents_complete(expected) != Some(false) {
                self.drain_parents(Some(expected), epoch_tick)?;
            }
            if let (Some(x), None) = (&state, published) {
                let msg = ctl.publish(expected, x);
                self.publish(msg)?;
                published = Some(self.now);
            }
            if let Some(since) = published {
                let k = expected;
                let ready = |p: &Parent| p.lost || p.slot.is_some_and(|m| m.tick >= k);
                if !self.parents.iter().all(ready) {
                    let waited = self.now.saturating_duration_since(since);
                    self.check_parents(|p| (!ready(p)).then_some(waited));
                }
                if self.parents.iter().all(ready) {
                    self.gather(true, &mut heard, &mut held);
                    let x = state.take().expect("published implies state");
                    let cmd = ctl.command(&Tick {
                        k,
                        x: &x,
                        parents: &heard,
                        held: &held,
                        gap: last_cmd.map_or(1, |t| k - t),
                    });
                    self.send(cmd)?;
                    last_cmd = Some(k);
                    commands += 1;
                    expected += 1;
                    published = None;
                    // everything that came since the last wake-up has been looked at:
                    // sleep until the next state rings (a state that came meanwhile rang
                    // after that wake-up, so the sleep returns at once)
                }
            }
            self.link.wait(self.now + WAIT_SLICE)?;
            self.now = Instant::now();
            self.after_wait(started, expected, &mut plant_heard, since)?;
        }
    }

    /// Runs against the wall clock until the plant says stop: on every new own state
    /// `x_i(k)` (the newest, when several queued up), publish to the children at once, then
    /// command as soon as every live parent's message of tick k is in, or `[realtime]
    /// parent_wait` after the state came, whichever is first, with the freshest message of
    /// each parent.
    /// Nobody waits longer: a slow parent shows up as older data (`CommandMsg::age_us`), a
    /// slow member as missed ticks at the plant. A parent that died, or is silent past
    /// `neighbour_timeout`, is dropped or held by the policy until it is heard again.
    ///
    /// Why wait at all: the discrete tick (`docs/spec.md "Discrete time"`) has every
    /// follower compute from its parents' messages of the same tick. Acting on the state
    /// alone would use the previous tick's data nearly always (every member is woken at
    /// once), a delay of a whole period that the lockstep run does not have. The wait
    /// costs a second wake-up per member per tick, which fast periods on small machines
    /// cannot afford (`docs/architecture.md "Real time"`); `parent_wait = "auto"` waits
    /// only at periods of 2 ms and longer.
    pub fn run_realtime(
        &mut self,
        ctl: &mut (impl Controller + ?Sized),
    ) -> Result<u64, ProtocolError> {
        self.send(CommandMsg::signal(self.id, 0, FLAG_HELLO))?;
        let since = Instant::now();
        let budget = Duration::from_secs_f64(self.parent_wait);
        self.waits_for_parents = self.parent_wait > 0.0;
        self.expect_parents();
        let mut started: Option<Instant> = None;
        let mut last_tick: Option<u64> = None;
        let mut epoch_tick = 0;
        let mut heard: Vec<NeighbourMsg> = Vec::new();
        let mut held: Vec<usize> = Vec::new();
        let mut commands: u64 = 0;
        let mut plant_heard = Instant::now();
        // the state being answered, when it came, and when to stop waiting for parents
        let mut pending: Option<(StateMsg, Instant)> = None;
        loop {
            self.now = Instant::now();
            self.drain_leader_epochs(ctl)?;
            let mut newest: Option<StateMsg> = None;
            while let Some(m) = self.next_state()? {
                plant_heard = self.now;
                if m.flags & FLAG_STOP != 0 {
                    self.report(m.tick, Duration::ZERO)?;
                    return Ok(commands);
                }
                if m.flags & FLAG_HEARTBEAT != 0 {
                    continue;
                }
                let known = newest.or(pending.map(|p| p.0));
                if last_tick.is_some_and(|t| m.tick <= t) || known.is_some_and(|n| m.tick <= n.tick)
                {
                    self.refuse(Reason::StaleTick);
                    continue;
                }
                if started.is_none() && m.tick > 0 {
                    tracing::info!(tick = m.tick, "joining a running swarm at tick {}", m.tick);
                }
                newest = Some(m);
                started.get_or_insert_with(Instant::now);
            }
            if let Some(m) = newest {
                // a newer state overtakes one still waiting for its parents: that tick is
                // missed, the plant holds the previous command
                self.newest = self.newest.max(m.tick);
                self.note_epoch(&m.epoch)?;
                if let Some((info, leader)) = self.switch_if_due(m.tick) {
                    epoch_tick = info.tick;
                    ctl.apply_epoch(&info, leader.as_ref());
                }
                let msg = ctl.publish(m.tick, &m.x);
                self.publish(msg)?;
                pending = Some((m, self.now));
            }
            self.drain_parents(None, epoch_tick)?;
            if let Some(t0) = started {
                // a parent never heard counts as quiet since this member started
                let now = self.now;
                self.check_parents(|p| {
                    Some(now.saturating_duration_since(p.heard_at.unwrap_or(t0)))
                });
            }
            if let Some((m, arrived)) = pending {
                let k = m.tick;
                let all_in = self
                    .parents
                    .iter()
                    .all(|p| p.lost || p.slot.is_some_and(|s| s.tick >= k));
                if all_in || self.now >= arrived + budget {
                    self.gather(false, &mut heard, &mut held);
                    let oldest = heard
                        .iter()
                        .filter(|h| !held.contains(&(h.sender as usize)))
                        .map(|h| h.tick)
                        .min()
                        .unwrap_or(k)
                        .min(k);
                    let gap = last_tick.map_or(1, |t| k - t);
                    let mut cmd = ctl.command(&Tick {
                        k,
                        x: &m.x,
                        parents: &heard,
                        held: &held,
                        gap,
                    });
                    let age = (k - oldest) as f64 * self.dt + arrived.elapsed().as_secs_f64();
                    cmd.age_us = (age * 1e6).min(f64::from(u32::MAX)) as u32;
                    self.send(cmd)?;
                    last_tick = Some(k);
                    commands += 1;
                    pending = None;
                }
            }
            let until = match pending {
                Some((_, arrived)) => (arrived + budget).min(self.now + WAIT_SLICE),
                None => self.now + WAIT_SLICE,
            };
            self.link.wait(until)?;
            self.now = Instant::now();
            self.after_wait(started, last_tick.unwrap_or(0), &mut plant_heard, since)?;
        }
    }
}
