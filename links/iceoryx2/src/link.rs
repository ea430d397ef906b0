//! [`wire::MemberLink`] and [`wire::PlantLink`] over iceoryx2.

use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2_bb_posix::signal::SignalHandler;
use topology::Swarm;
use wire::link::{LinkError, MemberLink, Peer, PeerView, PlantLink};
use wire::member_name;
use wire::msg::{
    CommandMsg, NeighbourMsg, StateMsg, FLAG_HEARTBEAT, FLAG_HELLO, FLAG_REPORT, FLAG_STOP,
};

use crate::latch::Latch;
use crate::neighbour::{OutReader, OutWriter};
use crate::node::{alive_nodes, ice, IoxError, SwarmConfig, SwarmNode, BRIDGE_NODE, PLANT_NODE};
use crate::payload::Shm;
use crate::service::{Keep, Pub, Services, Sub, Svc, BUFFER, EPOCH_BYTES};

/// At most one read of the node list per this period.
const NODE_LIST_EVERY: Duration = Duration::from_millis(50);

/// How a process waits for its next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Block on the wake event (no core burnt while waiting).
    Blocking,
    /// Busy-poll (lowest latency; for latency runs on spare cores).
    Spin,
}

/// Sends `msg` written in place into a loaned sample (iceoryx2's zero-copy path; a copy
/// through the stack, `send_copy`, measured 10 % slower on a one-way hop).
pub(crate) fn send<T: crate::payload::Named + std::fmt::Debug>(
    publisher: &Pub<T>,
    msg: &T,
    what: &'static str,
) -> Result<(), LinkError> {
    let sample = publisher.loan_uninit().map_err(tx(what))?;
    sample.write_payload(Shm(*msg)).send().map_err(tx(what))?;
    Ok(())
}

pub(crate) fn is_signal(flags: u16) -> bool {
    flags & (FLAG_HELLO | FLAG_HEARTBEAT | FLAG_STOP | FLAG_REPORT) != 0
}

pub(crate) fn tx<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> LinkError {
    move |e| LinkError::Transport {
        what: what.to_string(),
        detail: format!("{e:?}"),
    }
}

/// Who of the swarm is alive: iceoryx2's node list, read at most every
/// [`NODE_LIST_EVERY`], and between reads each known peer's process looked up by its pid.
/// Reading the node list touches every node's files; with a hundred processes asking at
/// once (a slow tick makes every child suspicious) it took long enough to stall the
/// swarm, while a look at `/proc/<pid>` costs a few microseconds.
pub(crate) struct NodeList {
    config: SwarmConfig,
    read_at: Option<Instant>,
    pids: Vec<(String, i32)>,
    /// when this host's bridge was last looked for, and whether it was gone
    bridge_checked: Option<(Instant, bool)>,
}

/// True while process `pid` runs (a zombie, killed but not yet reaped, does not).
fn pid_runs(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit(')')
            .next()
            .is_some_and(|rest| rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

impl NodeList {
    pub(crate) fn new(config: SwarmConfig) -> Self {
        Self {
            config,
            read_at: None,
            pids: Vec::new(),
            bridge_checked: None,
        }
    }

    /// True while this host's bridge does not run (a swarm that spans hosts). Looked up
    /// at most every [`BRIDGE_CHECK_EVERY`]: a real-time plant asks on every tick.
    fn bridge_gone(&mut self) -> bool {
        if let Some((at, gone)) = self.bridge_checked {
            if at.elapsed() < BRIDGE_CHECK_EVERY {
                return gone;
            }
        }
        let gone = self.view_named(BRIDGE_NODE) == PeerView::Gone;
        self.bridge_checked = Some((Instant::now(), gone));
        gone
    }

    fn read(&mut self) -> bool {
        if self.read_at.is_some_and(|t| t.elapsed() < NODE_LIST_EVERY) {
            return true;
        }
        match alive_nodes(&self.config) {
            Ok(nodes) => {
                self.pids = nodes;
                self.read_at = Some(Instant::now());
                true
            }
            Err(e) => {
                tracing::warn!("cannot read the node list: {e}");
                false
            }
        }
    }

    fn view(&mut self, peer: Peer) -> PeerView {
        let name = match peer {
            Peer::Plant => PLANT_NODE.to_string(),
            Peer::Member(j) => member_name(j),
        };
        self.view_named(&name)
    }

    /// The id of the running process of node `name`, if exactly one runs: by the pids
    /// known while they run, else by the node list. Two processes of one name (an
    /// impostor beside a member, or a restart racing its predecessor) give none: a reader
    /// then keeps the channel it has rather than guess.
    pub(crate) fn pid_of(&mut self, name: &str) -> Option<i32> {
        let running = |pids: &[(String, i32)]| -> Vec<i32> {
            pids.iter()
                .filter(|(n, _)| n == name)
                .map(|p| p.1)
                .filter(|&pid| pid_runs(pid))
                .collect()
        };
        let mut found = running(&self.pids);
        if found.len() != 1 {
            if !self.read() {
                return None;
            }
            found = running(&self.pids);
        }
        match found[..] {
            [pid] => Some(pid),
            _ => None,
        }
    }

    /// Whether process `pid` is the one running process of node `name`, by a fresh read
    /// of the node list: for a writer announced in the latch, which any process of the
    /// user could write, so that a child follows only the node its parent's name names.
    pub(crate) fn confirm(&mut self, name: &str, pid: i32) -> bool {
        self.read_at = None;
        self.pid_of(name) == Some(pid)
    }

    /// The process of node `name`, by its pid while that runs, else by the node list.
    fn view_named(&mut self, name: &str) -> PeerView {
        let known = |pids: &[(String, i32)]| pids.iter().find(|(n, _)| *n == name).map(|p| p.1);
        if let Some(pid) = known(&self.pids) {
            if pid_runs(pid) {
                return PeerView::Alive;
            }
        }
        // not known, or its process is gone: the node list says whether another process
        // of that name has come
        if !self.read() {
            return PeerView::Unknown;
        }
        match known(&self.pids) {
            Some(pid) if pid_runs(pid) => PeerView::Alive,
            _ => PeerView::Gone,
        }
    }
}

/// Which of a swarm's latch receivers (members `0..=n`, the plant `n + 1`) run on another
/// host than `here` (a host index; None: the swarm is on one host): their messages go
/// through this host's bridge, which a send to them rings instead of them, and what is
/// known of their processes is the bridge's word ([`Latch::view`]), not the node list.
pub(crate) fn remote_receivers(swarm: &Swarm, here: Option<usize>) -> Vec<bool> {
    let n = swarm.n();
    match (&swarm.hosts, here) {
        (Some(d), Some(h)) => (0..=n + 1)
            .map(|r| {
                if r <= n {
                    d.agents[r] != h
                } else {
                    d.plant != h
                }
            })
            .collect(),
        _ => vec![false; n + 2],
    }
}

/// How often a process looks whether its host's bridge still runs: a bridge's loss is
/// a host's (seconds of lease), so this is no hurry.
const BRIDGE_CHECK_EVERY: Duration = Duration::from_millis(20);

/// A remote peer (latch receiver `r`) as this host's bridge last said. What a bridge
/// said holds only while it runs: once it has gone (killed, crashed) nobody remote can be
/// reached, so members are gone and the plant unknown, as when the plant's host is lost
/// (a member waits for it up to its plant timeout). Before any bridge said anything the
/// view is unknown anyway, so a bridge that starts after this process is no loss.
fn remote_view(said: PeerView, peer: Peer, bridge_gone: impl FnOnce() -> bool) -> PeerView {
    if said != PeerView::Unknown && bridge_gone() {
        return match peer {
            Peer::Plant => PeerView::Unknown,
            Peer::Member(_) => PeerView::Gone,
        };
    }
    said
}

/// A remote peer as this host's bridge last said.
pub(crate) fn bridge_view(latch: Option<&Latch>, r: usize) -> PeerView {
    match latch.map(|l| l.view(r)) {
        Some(crate::latch::VIEW_ALIVE) => PeerView::Alive,
        Some(crate::latch::VIEW_GONE) => PeerView::Gone,
        _ => PeerView::Unknown,
    }
}

/// The latch receiver of a peer in a swarm of `n` followers.
fn receiver(n: usize, peer: Peer) -> usize {
    match peer {
        Peer::Plant => n + 1,
        Peer::Member(j) => j,
    }
}

/// How long a member sleeps between looks for the latch while the plant is not there.
const NO_LATCH_NAP: Duration = Duration::from_millis(5);

/// A process's termination check: iceoryx2's signal handler (which takes a lock to
/// read), looked at after every real sleep and every 64th wait that did not sleep.
#[derive(Default)]
pub(crate) struct Termination {
    fast: u32,
}

impl Termination {
    pub(crate) fn check(&mut self, slept: bool) -> Result<(), LinkError> {
        self.fast = if slept { 0 } else { self.fast + 1 };
        if (slept || self.fast >= 64) && SignalHandler::termination_requested() {
            return Err(LinkError::Interrupted);
        }
        if self.fast >= 64 {
            self.fast = 0;
        }
        Ok(())
    }
}

/// Sleeps on receiver `r`'s bell until it rings, `deadline`, or a signal (or spins once in
/// spin mode), then checks for a termination request. Returns the bell's value.
pub(crate) fn sleep_on(
    latch: &Latch,
    r: usize,
    seen: u32,
    mode: WaitMode,
    deadline: Instant,
    term: &mut Termination,
) -> Result<u32, LinkError> {
    let (bell, slept) = match mode {
        WaitMode::Spin => {
            std::hint::spin_loop();
            (latch.bell(r), false)
        }
        WaitMode::Blocking => {
            let now = latch.bell(r);
            if now != seen {
                // rang since the last look: no sleep, no clock
                (now, false)
            } else {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    (now, false)
                } else {
                    (latch.sleep(r, seen, left), true)
                }
            }
        }
    };
    // a termination signal interrupts a sleep; a process that never sleeps (spin mode, a
    // bell always rung) looks now and then
    term.check(slept)?;
    Ok(bell)
}

/// A member's link over iceoryx2.
pub struct IoxMember {
    n: usize,
    mode: WaitMode,
    swarm: String,
    node: SwarmNode,
    state_sub: Sub<StateMsg>,
    epoch_sub: Option<Subscriber<Svc, [u8], ()>>,
    /// by increasing id
    parents: Vec<(usize, OutReader)>,
    out: OutWriter,
    children: Vec<usize>,
    cmd_pub: Pub<CommandMsg>,
    nodes: NodeList,
    id: usize,
    /// opened once the plant (which creates it) is up
    latch: Option<Latch>,
    /// the bell's value when this member last woke
    seen: u32,
    term: Termination,
    /// this member's target: its live parents
    target: usize,
    /// receivers on other hosts ([`remote_receivers`])
    remote: Vec<bool>,
    _keep: Vec<Keep>,
}

impl IoxMember {
    /// Member `id`'s link on `node`: its own channels (state, command, its message to its
    /// children). Parents and children are opened by the protocol; the wake-up latch is
    /// the plant's, opened as soon as it exists.
    pub fn open(
        node: SwarmNode,
        config: SwarmConfig,
        swarm: &Swarm,
        id: usize,
        mode: WaitMode,
    ) -> Result<Self, IoxError> {
        let s = Services {
            node: &node,
            swarm: swarm.name.clone(),
            n: swarm.n(),
        };
        let mut keep: Vec<Keep> = Vec::new();
        let state = s.state(id)?;
        let state_sub = state
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(ice(format!("subscriber state/{id}")))?;
        keep.push(Box::new(state));
        let epoch_sub = if id == 0 {
            let e = s.leader_epoch()?;
            let sub = e
                .subscriber_builder()
                .buffer_size(BUFFER)
                .create()
                .map_err(ice("subscriber leader-epoch"))?;
            keep.push(Box::new(e));
            Some(sub)
        } else {
            None
        };
        let out = OutWriter::open(&s, id)?;
        let cmd = s.cmd(id)?;
        let cmd_pub = cmd.publisher_builder().create().map_err(ice(format!(
            "publisher cmd/{id} (is another agent {id} running?)"
        )))?;
        keep.push(Box::new(cmd));
        let latch = Latch::open(&swarm.name, swarm.n());
        if let Some(l) = &latch {
            l.set_writer(id, std::process::id());
        }
        let seen = latch.as_ref().map_or(0, |l| l.bell(id));
        Ok(Self {
            n: swarm.n(),
            mode,
            swarm: swarm.name.clone(),
            nodes: NodeList::new(config),
            node,
            state_sub,
            epoch_sub,
            parents: Vec::new(),
            out,
            children: Vec::new(),
            cmd_pub,
            id,
            latch,
            seen,
            term: Termination::default(),
            target: 0,
            remote: remote_receivers(swarm, swarm.hosts.as_ref().map(|d| d.agents[id])),
            _keep: keep,
        })
    }

    /// Whether a message of tick `k` to member `to` (or the plant, `n + 1`) should wake it:
    /// hellos, heartbeats and the stop message always; the rest when it completes the
    /// receiver's tick (or always, while the plant's latch is not there yet).
    fn rings(&self, to: usize, k: u64, flags: u16) -> bool {
        if is_signal(flags) {
            return true;
        }
        self.latch.as_ref().is_none_or(|l| l.arrive(to, k))
    }

    /// Whether a parent's channel is not open yet.
    fn unopened(&self) -> bool {
        self.parents.iter().any(|(_, r)| !r.is_open())
    }

    /// Makes parent `pos`'s reader follow the process that writes its channel on this
    /// host: the parent's own, or this host's bridge when the parent runs on another.
    fn follow_parent(&mut self, pos: usize) {
        let pid = self.nodes.pid_of(&self.writer_name(self.parents[pos].0));
        self.follow_writer(pos, pid);
    }

    /// The node that writes parent `j`'s channel on this host: the parent itself, or this
    /// host's bridge when the parent runs on another.
    fn writer_name(&self, j: usize) -> String {
        if self.remote[j] {
            BRIDGE_NODE.to_string()
        } else {
            member_name(j)
        }
    }

    /// Makes parent `pos`'s reader follow writer process `pid`.
    fn follow_writer(&mut self, pos: usize, pid: Option<i32>) {
        let s = Services {
            node: &self.node,
            swarm: self.swarm.clone(),
            n: self.n,
        };
        self.parents[pos].1.follow_or_report(&s, pid);
    }

    /// Follows the writer the latch announces for parent `pos` when it is another process
    /// than the one followed (a restart) and the node list confirms it; true when the
    /// reader now follows it. One atomic load when nothing changed.
    fn follow_announced(&mut self, pos: usize) -> bool {
        let j = self.parents[pos].0;
        let Some(w) = self.latch.as_ref().map(|l| l.writer(j) as i32) else {
            return false;
        };
        if w == 0 || !self.parents[pos].1.is_announcement_new(w) {
            return false;
        }
        if !self.nodes.confirm(&self.writer_name(j), w) {
            return false;
        }
        self.follow_writer(pos, Some(w));
        self.parents[pos].1.is_open()
    }

    /// Opens the channels of the parents whose writers had none yet (a parent that starts
    /// after its child); called before every sleep while one is missing.
    fn follow_unopened(&mut self) {
        for pos in 0..self.parents.len() {
            if !self.parents[pos].1.is_open() {
                self.follow_parent(pos);
            }
        }
    }
}

impl MemberLink for IoxMember {
    fn recv_state(&mut self) -> Result<Option<StateMsg>, LinkError> {
        Ok(self
            .state_sub
            .receive()
            .map_err(tx("receiving state"))?
            .map(|s| s.payload().0))
    }

    fn recv_leader_epoch(&mut self) -> Result<Option<Vec<u8>>, LinkError> {
        let Some(sub) = &self.epoch_sub else {
            return Ok(None);
        };
        Ok(sub
            .receive()
            .map_err(tx("receiving a leader epoch"))?
            .map(|s| s.payload().to_vec()))
    }

    fn recv_parent(&mut self, j: usize) -> Result<Option<NeighbourMsg>, LinkError> {
        let Ok(pos) = self.parents.binary_search_by_key(&j, |(p, _)| *p) else {
            return Ok(None);
        };
        if let Some(m) = self.parents[pos].1.read() {
            return Ok(Some(m));
        }
        if self.follow_announced(pos) {
            return Ok(self.parents[pos].1.read());
        }
        if !self.parents[pos].1.should_look() {
            return Ok(None);
        }
        // nothing new for a while: the writer may be another process now (a restart)
        self.follow_parent(pos);
        Ok(self.parents[pos].1.read())
    }

    fn publish(&mut self, msg: &NeighbourMsg) -> Result<(), LinkError> {
        self.out.write(msg);
        let mut bridge = false;
        for &c in &self.children {
            if self.remote[c] {
                bridge = true;
            } else if self.rings(c, msg.tick, msg.flags) {
                if let Some(l) = &self.latch {
                    l.ring(c);
                }
            }
        }
        if bridge {
            if let Some(l) = &self.latch {
                l.ring(crate::latch::bridge_slot(self.n));
            }
        }
        Ok(())
    }

    fn send_command(&mut self, msg: &CommandMsg) -> Result<(), LinkError> {
        send(&self.cmd_pub, msg, "sending a command")?;
        if self.remote[self.n + 1] {
            if let Some(l) = &self.latch {
                l.ring(crate::latch::bridge_slot(self.n));
            }
        } else if self.rings(self.n + 1, msg.tick, msg.flags) {
            if let Some(l) = &self.latch {
                l.ring(self.n + 1);
            }
        }
        Ok(())
    }

    fn open_parent(&mut self, j: usize) -> Result<(), LinkError> {
        let Err(pos) = self.parents.binary_search_by_key(&j, |(p, _)| *p) else {
            return Ok(());
        };
        // kept sorted by id: recv_parent, called per parent per tick, finds it by halving
        self.parents.insert(pos, (j, OutReader::new(j)));
        self.follow_parent(pos);
        Ok(())
    }

    fn close_parent(&mut self, j: usize) {
        self.parents.retain(|(p, _)| *p != j);
    }

    fn open_child(&mut self, c: usize) -> Result<(), LinkError> {
        // every reader of this member's channel sees its message; the child only needs
        // ringing
        if !self.children.contains(&c) {
            self.children.push(c);
        }
        Ok(())
    }

    fn close_child(&mut self, c: usize) {
        self.children.retain(|x| *x != c);
    }

    fn expect_parents(&mut self, n: usize) {
        self.target = n;
    }

    fn parents_complete(&mut self, k: u64) -> Option<bool> {
        match &self.latch {
            Some(l) if self.target > 0 => Some(l.complete(self.id, k)),
            _ => None,
        }
    }

    fn wait(&mut self, deadline: Instant) -> Result<(), LinkError> {
        if self.latch.is_none() {
            // the plant creates the latch: until it is up, nap and look again
            self.latch = Latch::open(&self.swarm, self.n);
            match &self.latch {
                Some(l) => {
                    l.set_writer(self.id, std::process::id());
                    self.seen = l.bell(self.id);
                    return Ok(());
                }
                None => {
                    self.term.check(true)?;
                    let left = deadline.saturating_duration_since(Instant::now());
                    std::thread::sleep(left.min(NO_LATCH_NAP));
                    return Ok(());
                }
            }
        }
        if self.unopened() {
            self.follow_unopened();
        }
        let l = self.latch.as_ref().expect("opened above");
        // stored before every sleep: cheap next to it, and right even if the plant reset
        // the latch since
        l.expect(self.id, self.target);
        self.seen = sleep_on(l, self.id, self.seen, self.mode, deadline, &mut self.term)?;
        Ok(())
    }

    fn peer(&mut self, peer: Peer) -> PeerView {
        let r = receiver(self.n, peer);
        if self.remote[r] {
            let said = bridge_view(self.latch.as_ref(), r);
            return remote_view(said, peer, || self.nodes.bridge_gone());
        }
        self.nodes.view(peer)
    }
}

/// The plant's link over iceoryx2.
pub struct IoxPlant {
    n: usize,
    mode: WaitMode,
    /// the node the ports live on (dropping it ends them)
    _node: SwarmNode,
    state_pubs: Vec<Pub<StateMsg>>,
    epoch_pub: Publisher<Svc, [u8], ()>,
    cmd_subs: Vec<Sub<CommandMsg>>,
    /// where the round robin over the command channels goes on
    cursor: usize,
    nodes: NodeList,
    latch: Latch,
    /// the bell's value when the plant last woke
    seen: u32,
    term: Termination,
    /// commands that complete a tick
    target: usize,
    /// receivers on other hosts ([`remote_receivers`])
    remote: Vec<bool>,
    _keep: Vec<Keep>,
}

impl Drop for IoxPlant {
    fn drop(&mut self) {
        self.latch.remove();
    }
}

impl IoxPlant {
    /// The plant's link on `node`: a state channel to each agent, a command channel from
    /// each, and the wake-up latch (created here: the plant comes first in every run's
    /// bookkeeping, and resets what a crashed run left).
    pub fn open(
        node: SwarmNode,
        config: SwarmConfig,
        swarm: &Swarm,
        mode: WaitMode,
    ) -> Result<Self, IoxError> {
        let n = swarm.n();
        let latch = Latch::create(&swarm.name, n).map_err(ice(format!(
            "creating the wake-up latch {}",
            crate::latch::path(&swarm.name).display()
        )))?;
        let s = Services {
            node: &node,
            swarm: swarm.name.clone(),
            n,
        };
        let mut keep: Vec<Keep> = Vec::new();
        let mut state_pubs = Vec::new();
        let mut cmd_subs = Vec::new();
        for i in 0..=n {
            let st = s.state(i)?;
            state_pubs.push(
                st.publisher_builder()
                    .create()
                    .map_err(ice(format!("publisher state/{i}")))?,
            );
            keep.push(Box::new(st));
            let cmd = s.cmd(i)?;
            cmd_subs.push(
                cmd.subscriber_builder()
                    .buffer_size(2 * BUFFER)
                    .create()
                    .map_err(ice(format!("subscriber cmd/{i}")))?,
            );
            keep.push(Box::new(cmd));
        }
        let ep = s.leader_epoch()?;
        let epoch_pub = ep
            .publisher_builder()
            .initial_max_slice_len(EPOCH_BYTES)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ice("publisher leader-epoch"))?;
        keep.push(Box::new(ep));
        let seen = latch.bell(n + 1);
        Ok(Self {
            n,
            mode,
            nodes: NodeList::new(config),
            _node: node,
            state_pubs,
            epoch_pub,
            cmd_subs,
            cursor: 0,
            latch,
            seen,
            term: Termination::default(),
            target: n + 1,
            remote: remote_receivers(swarm, swarm.hosts.as_ref().map(|d| d.plant)),
            _keep: keep,
        })
    }
}

impl IoxPlant {
    /// The telemetry publisher of this swarm, on the plant's node.
    pub fn telemetry(
        &self,
        swarm: &Swarm,
    ) -> Result<crate::telemetry::TelemetryPublisher, IoxError> {
        crate::telemetry::TelemetryPublisher::open(&self._node, &swarm.name, swarm.n())
    }
}

impl PlantLink for IoxPlant {
    fn send_state(&mut self, i: usize, msg: &StateMsg) -> Result<(), LinkError> {
        send(&self.state_pubs[i], msg, "sending a state")?;
        // a member's own state always wakes it: it publishes first, and its children (in
        // a cycle, its own parents) wait for that; on another host, its bridge does
        self.latch.ring(if self.remote[i] {
            crate::latch::bridge_slot(self.n)
        } else {
            i
        });
        Ok(())
    }

    fn send_leader_epoch(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        let sample = self
            .epoch_pub
            .loan_slice_uninit(bytes.len())
            .map_err(tx("loaning a leader-epoch sample"))?;
        sample
            .write_from_slice(bytes)
            .send()
            .map_err(tx("sending a leader epoch"))?;
        self.latch.ring(if self.remote[0] {
            crate::latch::bridge_slot(self.n)
        } else {
            0
        });
        Ok(())
    }

    fn recv_command(&mut self) -> Result<Option<(usize, CommandMsg)>, LinkError> {
        // Every channel, round robin from where the last call stopped: a tick wakes the
        // plant once, for the command that completes it, so a wake-up never says which
        // channels hold news.
        let n = self.n;
        for _ in 0..=n {
            let i = self.cursor;
            if let Some(s) = self.cmd_subs[i]
                .receive()
                .map_err(tx("receiving commands"))?
            {
                // read this channel first again next time: it may hold more
                return Ok(Some((i, s.payload().0)));
            }
            self.cursor = (i + 1) % (n + 1);
        }
        Ok(None)
    }

    fn expect_commands(&mut self, n: usize) {
        self.target = n;
        self.latch.expect(self.n + 1, n);
    }

    fn host(&mut self, h: usize) -> wire::link::HostView {
        if h >= topology::MAX_HOSTS {
            return wire::link::HostView::UNKNOWN;
        }
        let r = crate::latch::host_slot(self.n, h);
        // what this host's bridge said of a host holds while it runs, as of a member
        let said = bridge_view(Some(&self.latch), r);
        let reach = remote_view(said, Peer::Member(0), || self.nodes.bridge_gone());
        wire::link::HostView {
            reach,
            age_us: self.latch.age(r),
        }
    }

    fn wait(&mut self, deadline: Instant) -> Result<(), LinkError> {
        self.latch.expect(self.n + 1, self.target);
        self.seen = sleep_on(
            &self.latch,
            self.n + 1,
            self.seen,
            self.mode,
            deadline,
            &mut self.term,
        )?;
        Ok(())
    }

    fn peer(&mut self, peer: Peer) -> PeerView {
        let r = receiver(self.n, peer);
        if self.remote[r] {
            let said = bridge_view(Some(&self.latch), r);
            return remote_view(said, peer, || self.nodes.bridge_gone());
        }
        self.nodes.view(peer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_a_dead_bridge_said_is_stale() {
        use PeerView::*;
        let (plant, member) = (Peer::Plant, Peer::Member(3));
        // while the bridge runs, its word holds
        for said in [Alive, Gone, Unknown] {
            assert_eq!(remote_view(said, member, || false), said);
            assert_eq!(remote_view(said, plant, || false), said);
        }
        // once it has gone: nobody remote is reachable; the plant is waited for
        assert_eq!(remote_view(Alive, member, || true), Gone);
        assert_eq!(remote_view(Alive, plant, || true), Unknown);
        assert_eq!(remote_view(Gone, plant, || true), Unknown);
        // a bridge that never said anything (not started yet) is not looked for
        let looked = std::cell::Cell::new(false);
        let gone = || {
            looked.set(true);
            true
        };
        assert_eq!(remote_view(Unknown, member, gone), Unknown);
        assert!(!looked.get());
    }
}
