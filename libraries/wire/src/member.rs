//! The member side of the tick protocol (the leader and every follower), written once over
//! a [`MemberLink`]: in lockstep, per tick, wait for the own state `x_i(k)`, publish to the
//! children, wait for every live parent's tick-k message, send the command; in real time,
//! act on every new own state with the freshest message of each parent.
//!
//! Around that loop: graph epochs (announced in the state messages, switched at one tick
//! for everyone), parents that die or go silent (dropped or held by the `[faults]`
//! policy, taken back when heard again), a plant that dies, rejoining a running swarm,
//! and heartbeats while waiting.
//!
//! Both modes run one event loop (`Run`), whose steps are methods: join, take an own
//! state, change epoch, publish, gather the parents and command, check liveness, stop.
//! What differs between them, which own states are taken and when a command is due, is
//! a `Schedule` (`Lockstep`, `Realtime`).

use std::time::{Duration, Instant};

use topology::graph_file::MAX_TIMEOUT;
use topology::{FaultPolicy, SilentNeighbour, Swarm};

use crate::link::{LinkError, MemberLink, Peer, PeerView};
use crate::msg::{
    finite, plant_id, CommandMsg, EpochInfo, LeaderEpoch, NeighbourMsg, SensedVehicle, StateMsg,
    FLAG_HEARTBEAT, FLAG_HELLO, FLAG_STOP, MAX_STATE,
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
    /// the vehicles the member senses near it at tick k, nearest first (empty without
    /// `[safety] sensing_radius`): what a safety filter keeps the command away from
    pub sensed: &'a [SensedVehicle],
}

/// What a member computes: the control law behind the protocol (the leader's input
/// profile, a follower's controller). Pure with respect to the link: the protocol decides
/// when it runs and with which messages.
///
/// # Example
///
/// A follower law of one's own, a linear consensus on the first coordinate,
/// `u_i = -k sum_j (x_i - x_j)` over the parents `j`, and the two calls the protocol makes
/// of it at tick 7, by hand. On a link, a [`Member`] makes them; examples/custom_law.rs
/// flies a whole swarm of such followers.
///
/// ```
/// use wire::member::{Controller, Tick};
/// use wire::msg::{CommandMsg, NeighbourMsg, MAX_INPUT, MAX_STATE};
///
/// struct Linear {
///     id: usize,
///     k: f64,
/// }
///
/// impl Controller for Linear {
///     fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg {
///         // no formation offset and no observer of gamma here: x_i as it is, gamma 1
///         NeighbourMsg::new(self.id, k, *x, 1.0)
///     }
///
///     fn command(&mut self, tick: &Tick<'_>) -> CommandMsg {
///         let mut u = [0.0; MAX_INPUT];
///         for parent in tick.parents {
///             u[0] -= self.k * (tick.x[0] - parent.xbar[0]);
///         }
///         CommandMsg::new(self.id, tick.k, u, 1.0, None)
///     }
/// }
///
/// let mut law = Linear { id: 2, k: 0.5 };
/// let x = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0];
/// // step 1: the message to the children
/// let mine = law.publish(7, &x);
/// assert_eq!((mine.sender, mine.tick, mine.xbar), (2, 7, x));
/// // step 2: the command, from the parents' messages of the same tick
/// let parent = NeighbourMsg::new(1, 7, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0);
/// let tick = Tick { k: 7, x: &x, parents: &[parent], held: &[], gap: 1, sensed: &[] };
/// let command = law.command(&tick);
/// assert_eq!((command.sender, command.tick, command.u[0]), (2, 7, -1.0));
/// ```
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

    /// Whether tick `k` waits no longer for this parent: it is lost, or its message of
    /// tick k (or a later one) is in.
    fn done(&self, k: u64) -> bool {
        self.lost || self.slot.is_some_and(|m| m.tick >= k)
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
                    // the first message heard from a parent may be what it said before
                    // this member came (a link shows a newly opened channel's newest
                    // message): no fault of the sender's; later ones are
                    if p.last.is_some() {
                        self.rejected.add(Reason::StaleTick);
                    }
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
        let timeout = self.faults.neighbour_wait();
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

    /// Whether every parent is [`Parent::done`] with tick `k`.
    fn all_in(&self, k: u64) -> bool {
        self.parents.iter().all(|p| p.done(k))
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
        let run = Run::join(self, ctl)?;
        run.turns(&mut Lockstep {
            expected: 0,
            state: None,
            published: None,
        })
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
        let seconds = self.parent_wait;
        let budget = Duration::try_from_secs_f64(seconds)
            .ok()
            .filter(|d| d.as_secs_f64() <= MAX_TIMEOUT)
            .ok_or(ProtocolError::BadWait {
                what: "[realtime] parent_wait",
                seconds,
            })?;
        let run = Run::join(self, ctl)?;
        run.m.waits_for_parents = run.m.parent_wait > 0.0;
        run.m.expect_parents();
        run.turns(&mut Realtime {
            budget,
            fresh: None,
            pending: None,
        })
    }
}

/// One run of the protocol on a member, as an event loop: what a turn of the loop
/// carries to the next, and its steps as methods (join, the own state, the epoch
/// change, publish, command, liveness, stop). Lockstep and real time share all of it;
/// what differs (which own states are taken, when to command, how long to sleep) is a
/// [`Schedule`]. Everything a tick needs is allocated here, once: a turn allocates
/// nothing and receives nothing more than the two loops did when they were written out.
struct Run<'m, L: MemberLink, C: Controller + ?Sized> {
    m: &'m mut Member<L>,
    ctl: &'m mut C,
    /// when the member said hello: the start-up timeout counts from here
    since: Instant,
    /// when the first own state came (None: not joined yet)
    started: Option<Instant>,
    /// when the plant was last heard (or seen alive by the link)
    plant_heard: Instant,
    /// the first tick of the epoch in force: parents' messages older than it were sent
    /// to the children of the old graph
    epoch_tick: u64,
    /// the tick of the last command sent
    last_cmd: Option<u64>,
    /// commands sent
    commands: u64,
    /// the parents' messages handed to the controller, and which of them are held
    heard: Vec<NeighbourMsg>,
    held: Vec<usize>,
}

/// What lockstep and real time do differently within a [`Run`]'s turn.
trait Schedule {
    /// An own state came (neither stop nor heartbeat): take it or refuse it as stale.
    fn own_state<L: MemberLink, C: Controller + ?Sized>(
        &mut self,
        run: &mut Run<'_, L, C>,
        s: StateMsg,
    ) -> Result<(), LinkError>;
    /// After the own states of this turn: publish, gather the parents, command when due.
    fn act<L: MemberLink, C: Controller + ?Sized>(
        &mut self,
        run: &mut Run<'_, L, C>,
    ) -> Result<(), LinkError>;
    /// The latest moment to wake up at, from the turn's clock `now`.
    fn wake_by(&self, now: Instant) -> Instant;
    /// The tick named in heartbeats and in the errors of a lost plant.
    fn tick(&self, last_cmd: Option<u64>) -> u64;
}

impl<'m, L: MemberLink, C: Controller + ?Sized> Run<'m, L, C> {
    /// Join: say hello to the plant; the start-up timeout and the plant's silence count
    /// from now.
    fn join(m: &'m mut Member<L>, ctl: &'m mut C) -> Result<Self, LinkError> {
        m.send(CommandMsg::signal(m.id, 0, FLAG_HELLO))?;
        Ok(Self {
            m,
            ctl,
            since: Instant::now(),
            started: None,
            plant_heard: Instant::now(),
            epoch_tick: 0,
            last_cmd: None,
            commands: 0,
            heard: Vec::new(),
            held: Vec::new(),
        })
    }

    /// The loop: per turn, the leader epochs and every own state that came, then the
    /// schedule's step, then a wait until something rings or a deadline is due, then the
    /// liveness checks. Returns the commands sent when the plant says stop.
    fn turns(mut self, sched: &mut impl Schedule) -> Result<u64, ProtocolError> {
        loop {
            self.m.now = Instant::now();
            self.m.drain_leader_epochs(self.ctl)?;
            while let Some(s) = self.m.next_state()? {
                self.plant_heard = self.m.now;
                if s.flags & FLAG_STOP != 0 {
                    return self.stop(s.tick);
                }
                if s.flags & FLAG_HEARTBEAT != 0 {
                    continue;
                }
                sched.own_state(&mut self, s)?;
            }
            sched.act(&mut self)?;
            let until = sched.wake_by(self.m.now);
            self.m.link.wait(until)?;
            self.m.now = Instant::now();
            self.liveness(sched.tick(self.last_cmd))?;
        }
    }

    /// An own state of tick `tick` was taken: the first one makes the member started (a
    /// first tick past 0 means it joined a running swarm).
    fn joined(&mut self, tick: u64) {
        if self.started.is_none() {
            if tick > 0 {
                tracing::info!(tick, "joining a running swarm at tick {tick}");
            }
            self.started = Some(Instant::now());
        }
    }

    /// The own state `s` of the tick being answered: notes the epoch it announces and
    /// switches to an announced one that is due at its tick.
    fn epoch_change(&mut self, s: &StateMsg) -> Result<(), LinkError> {
        self.m.newest = self.m.newest.max(s.tick);
        self.m.note_epoch(&s.epoch)?;
        if let Some((info, leader)) = self.m.switch_if_due(s.tick) {
            self.epoch_tick = info.tick;
            self.ctl.apply_epoch(&info, leader.as_ref());
        }
        Ok(())
    }

    /// Step 1 of tick `k`: the message to the children.
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> Result<(), LinkError> {
        let msg = self.ctl.publish(k, x);
        self.m.link.publish(&msg)
    }

    /// Steps 2 and 4 of tick `k`: the controller's command from the own state `s` (and
    /// what it senses) and what is used of the parents (`take`: lockstep empties the
    /// slots it used).
    fn command(&mut self, k: u64, s: &StateMsg, take: bool) -> CommandMsg {
        self.m.gather(take, &mut self.heard, &mut self.held);
        self.ctl.command(&Tick {
            k,
            x: &s.x,
            parents: &self.heard,
            held: &self.held,
            gap: self.last_cmd.map_or(1, |t| k - t),
            sensed: s.sensed.vehicles(),
        })
    }

    /// Sends tick `k`'s command to the plant.
    fn send_command(&mut self, k: u64, cmd: CommandMsg) -> Result<(), LinkError> {
        self.m.send(cmd)?;
        self.last_cmd = Some(k);
        self.commands += 1;
        Ok(())
    }

    /// The plant said stop at `tick`: the last refusal counts go out, the run ends.
    fn stop(&mut self, tick: u64) -> Result<u64, ProtocolError> {
        self.m.report(tick, Duration::ZERO)?;
        Ok(self.commands)
    }

    /// After a wait: repeats the hello until the first state, sends a heartbeat when the
    /// plant heard nothing for a while, and ends the run when the plant is gone.
    fn liveness(&mut self, tick: u64) -> Result<(), ProtocolError> {
        let m = &mut *self.m;
        let now = m.now;
        if self.started.is_some() {
            m.report(tick, REPORT_EVERY)?;
        }
        let quiet = now.saturating_duration_since(m.sent_to_plant);
        match self.started {
            None if quiet >= HELLO_EVERY => {
                m.send(CommandMsg::signal(m.id, 0, FLAG_HELLO))?;
            }
            Some(_) if quiet >= HEARTBEAT => {
                m.send(CommandMsg::signal(m.id, tick, FLAG_HEARTBEAT))?;
            }
            _ => {}
        }
        if self.started.is_none() {
            // before the first state a plant that is not there yet looks just like one
            // that is gone: wait for it up to the start-up timeout
            if now.saturating_duration_since(self.since) > m.opts.startup_timeout {
                return Err(ProtocolError::PeerLost(format!(
                    "the plant never sent a state within {:.0} s: start plant-sim with the same graph file",
                    m.opts.startup_timeout.as_secs_f64()
                )));
            }
            return Ok(());
        }
        let heard = now.saturating_duration_since(self.plant_heard);
        if heard > PLANT_QUIET {
            match m.link.peer(Peer::Plant) {
                PeerView::Gone => {
                    return Err(ProtocolError::PeerLost(format!(
                        "the plant (plant-sim) is not running (waiting for tick {tick})"
                    )))
                }
                PeerView::Alive => self.plant_heard = now,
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
}

/// Lockstep: tick by tick, the own state of tick k, then every live parent's message of
/// tick k, then the command; nothing is skipped unless the plant went on without this
/// member.
struct Lockstep {
    /// the tick being computed
    expected: u64,
    /// its own state, once it came
    state: Option<StateMsg>,
    /// when its message went to the children
    published: Option<Instant>,
}

impl Schedule for Lockstep {
    fn own_state<L: MemberLink, C: Controller + ?Sized>(
        &mut self,
        run: &mut Run<'_, L, C>,
        s: StateMsg,
    ) -> Result<(), LinkError> {
        if s.tick < self.expected || (s.tick == self.expected && self.state.is_some()) {
            run.m.refuse(Reason::StaleTick);
            return Ok(());
        }
        run.joined(s.tick);
        if s.tick > self.expected {
            if run.last_cmd.is_some() {
                tracing::warn!(
                    from = self.expected,
                    to = s.tick,
                    "the plant went on without this agent; resuming at tick {}",
                    s.tick
                );
            }
            self.expected = s.tick;
            self.published = None;
        }
        run.epoch_change(&s)?;
        self.state = Some(s);
        Ok(())
    }

    fn act<L: MemberLink, C: Controller + ?Sized>(
        &mut self,
        run: &mut Run<'_, L, C>,
    ) -> Result<(), LinkError> {
        let k = self.expected;
        // before the first own state there is no tick to compute: a parent's message
        // taken now would be heard at no tick (its old ones after it then stale, though
        // they are what it sent before this process came). While this tick's parents
        // are not all in, looking at them finds them empty (the link rings when the
        // last one comes)
        if run.started.is_some() && run.m.link.parents_complete(k) != Some(false) {
            run.m.drain_parents(Some(k), run.epoch_tick)?;
        }
        if let (Some(s), None) = (&self.state, self.published) {
            run.publish(k, &s.x)?;
            self.published = Some(run.m.now);
        }
        let Some(since) = self.published else {
            return Ok(());
        };
        if !run.m.all_in(k) {
            let waited = run.m.now.saturating_duration_since(since);
            run.m.check_parents(|p| (!p.done(k)).then_some(waited));
            if !run.m.all_in(k) {
                return Ok(());
            }
        }
        let s = self.state.take().expect("published implies state");
        let cmd = run.command(k, &s, true);
        run.send_command(k, cmd)?;
        self.expected += 1;
        self.published = None;
        // everything that came since the last wake-up has been looked at: sleep until
        // the next state rings (a state that came meanwhile rang after that wake-up, so
        // the sleep returns at once)
        Ok(())
    }

    fn wake_by(&self, now: Instant) -> Instant {
        now + WAIT_SLICE
    }

    fn tick(&self, _last_cmd: Option<u64>) -> u64 {
        self.expected
    }
}

/// Real time: answer the newest own state, with the freshest message of each parent,
/// as soon as all of its tick are in or the parent wait is over.
struct Realtime {
    /// `[realtime] parent_wait`: how long a state waits for its parents' messages
    budget: Duration,
    /// the newest own state taken in this turn
    fresh: Option<StateMsg>,
    /// the state being answered, and when it came
    pending: Option<(StateMsg, Instant)>,
}

impl Schedule for Realtime {
    fn own_state<L: MemberLink, C: Controller + ?Sized>(
        &mut self,
        run: &mut Run<'_, L, C>,
        s: StateMsg,
    ) -> Result<(), LinkError> {
        let known = self.fresh.or(self.pending.map(|p| p.0));
        if run.last_cmd.is_some_and(|t| s.tick <= t) || known.is_some_and(|n| s.tick <= n.tick) {
            run.m.refuse(Reason::StaleTick);
            return Ok(());
        }
        run.joined(s.tick);
        self.fresh = Some(s);
        Ok(())
    }

    fn act<L: MemberLink, C: Controller + ?Sized>(
        &mut self,
        run: &mut Run<'_, L, C>,
    ) -> Result<(), LinkError> {
        if let Some(s) = self.fresh.take() {
            // a newer state overtakes one still waiting for its parents: that tick is
            // missed, the plant holds the previous command
            run.epoch_change(&s)?;
            run.publish(s.tick, &s.x)?;
            self.pending = Some((s, run.m.now));
        }
        run.m.drain_parents(None, run.epoch_tick)?;
        if let Some(t0) = run.started {
            // a parent never heard counts as quiet since this member started
            let now = run.m.now;
            run.m
                .check_parents(|p| Some(now.saturating_duration_since(p.heard_at.unwrap_or(t0))));
        }
        let Some((s, arrived)) = self.pending else {
            return Ok(());
        };
        let k = s.tick;
        if !(run.m.all_in(k) || run.m.now >= arrived + self.budget) {
            return Ok(());
        }
        let mut cmd = run.command(k, &s, false);
        // the age of the oldest message behind the command, held ones aside (they are
        // predicted, not late)
        let oldest = run
            .heard
            .iter()
            .filter(|h| !run.held.contains(&(h.sender as usize)))
            .map(|h| h.tick)
            .min()
            .unwrap_or(k)
            .min(k);
        let age = (k - oldest) as f64 * run.m.dt + arrived.elapsed().as_secs_f64();
        cmd.age_us = (age * 1e6).min(f64::from(u32::MAX)) as u32;
        run.send_command(k, cmd)?;
        self.pending = None;
        Ok(())
    }

    fn wake_by(&self, now: Instant) -> Instant {
        match self.pending {
            Some((_, arrived)) => (arrived + self.budget).min(now + WAIT_SLICE),
            None => now + WAIT_SLICE,
        }
    }

    fn tick(&self, last_cmd: Option<u64>) -> u64 {
        last_cmd.unwrap_or(0)
    }
}
