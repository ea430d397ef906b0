//! The iceoryx2 contract of a swarm: payloads, service names, and the ports of each
//! process, sized from the graph.
//!
//! Services (every name under `formation/<swarm name>/`, and every file under the
//! iceoryx2 prefix `iox2_<swarm name>_`, so that two swarms never meet):
//! - `state/<i>`: plant -> agent i, its own `x_i(k)` ([`StateMsg`]); nobody else subscribes.
//! - `out/<j>`: agent j -> its children, `xbar_j(k)` and `gamma_j(k)` ([`NeighbourMsg`]).
//! - `cmd`: every agent -> plant, `u_i(k)` ([`CommandMsg`]); one fan-in service.
//! - events `wake/<i>` and `wake/plant`: subscribers cannot block in iceoryx2 0.10, so
//!   every sample is followed by a notification on the receiver's own wake event, on which
//!   the receiver blocks. Receivers always drain and tolerate spurious wake-ups.
//!
//! Liveness needs no service of its own: a peer is dead when its node is gone from
//! iceoryx2's node list ([`alive_nodes`]), silent when nothing came within a deadline
//! (`[faults]` of the graph file). A process that starts into a running swarm adopts the
//! tick of the first state it gets, and is waited for again once it is heard.

use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use thiserror::Error;

use crate::config::{FaultPolicy, SilentNeighbour};
use crate::Swarm;

/// A node of a swarm process (re-exported so that users need not depend on iceoryx2).
pub type SwarmNode = Node<ipc::Service>;
/// iceoryx2's configuration, as [`config`] makes it for a swarm.
pub type SwarmConfig = Config;

/// Largest state dimension carried (3-D double integrator).
pub const MAX_STATE: usize = 6;
/// Largest input dimension carried.
pub const MAX_INPUT: usize = 3;
/// [`StateMsg::flags`]: the run is over, exit.
pub const FLAG_STOP: u32 = 1;
/// [`CommandMsg::flags`]: `alpha` is meaningful (adaptive protocol).
pub const FLAG_HAS_ALPHA: u32 = 2;
/// [`CommandMsg::flags`]: not a command but "my ports are up" (start-up barrier).
pub const FLAG_HELLO: u32 = 4;

/// Plant -> agent i: the agent's own state at tick k.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("formation::StateMsg")]
pub struct StateMsg {
    /// tick k
    pub tick: u64,
    /// sender id: the plant is `N + 1`
    pub sender: u32,
    /// [`FLAG_STOP`]
    pub flags: u32,
    /// `x_i(k)`, first `n` entries used
    pub x: [f64; MAX_STATE],
    /// the newest graph epoch announced to this agent (see [`EpochInfo`])
    pub epoch: u32,
    /// reserved, zero
    pub reserved: u32,
    /// the tick from which `epoch` holds
    pub epoch_tick: u64,
    /// `mu2` of that epoch (static protocol)
    pub mu2: f64,
    /// this agent's formation offset `p_di` in that epoch
    pub offset: [f64; MAX_INPUT],
    /// the agents this one receives in that epoch (bit j = agent j)
    pub parents: [u64; ID_WORDS],
    /// the agents that receive this one in that epoch
    pub children: [u64; ID_WORDS],
}

/// Words of an agent-id bitmap: ids 0..[`MAX_AGENTS`].
pub const ID_WORDS: usize = 4;
/// Agents (leader included) the wire format can address.
pub const MAX_AGENTS: usize = 64 * ID_WORDS;

/// One agent's part of a graph epoch: what the plant tells agent i about a new graph, and
/// only about agent i (its parents, children, offset and mu2), so that a live edit hands
/// out no global information either. Takes effect at `tick` for everyone at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochInfo {
    /// epoch number, 0 for the graph the swarm started with
    pub epoch: u32,
    /// first tick of the epoch
    pub tick: u64,
    /// `mu2` in force (static protocol; 0 for adaptive)
    pub mu2: f64,
    /// `p_di` of the agent
    pub offset: [f64; MAX_INPUT],
    /// in-neighbours, as a bitmap
    pub parents: [u64; ID_WORDS],
    /// out-neighbours, as a bitmap
    pub children: [u64; ID_WORDS],
}

fn bits(ids: &[usize]) -> [u64; ID_WORDS] {
    let mut b = [0u64; ID_WORDS];
    for &i in ids {
        b[i / 64] |= 1 << (i % 64);
    }
    b
}

fn ids(b: &[u64; ID_WORDS]) -> Vec<usize> {
    (0..MAX_AGENTS)
        .filter(|&i| b[i / 64] >> (i % 64) & 1 == 1)
        .collect()
}

impl EpochInfo {
    /// Agent `i`'s part of `swarm` as epoch `epoch` from tick `tick`.
    pub fn for_agent(swarm: &Swarm, i: usize, epoch: u32, tick: u64) -> Self {
        let mut offset = [0.0; MAX_INPUT];
        if let Some(f) = swarm.follower(i) {
            offset[..f.offset.len()].copy_from_slice(&f.offset);
        }
        Self {
            epoch,
            tick,
            mu2: swarm.mu2_value().unwrap_or(0.0),
            offset,
            parents: bits(&swarm.graph.in_neighbours(i)),
            children: bits(&swarm.graph.children(i)),
        }
    }

    fn of(m: &StateMsg) -> Self {
        Self {
            epoch: m.epoch,
            tick: m.epoch_tick,
            mu2: m.mu2,
            offset: m.offset,
            parents: m.parents,
            children: m.children,
        }
    }

    /// The in-neighbours, in increasing id.
    pub fn parents(&self) -> Vec<usize> {
        ids(&self.parents)
    }

    /// The out-neighbours, in increasing id.
    pub fn children(&self) -> Vec<usize> {
        ids(&self.children)
    }
}

/// Agent j -> its children: what eq. 4 and eq. 25 need of a neighbour.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("formation::NeighbourMsg")]
pub struct NeighbourMsg {
    /// tick k
    pub tick: u64,
    /// sender agent id j
    pub sender: u32,
    /// reserved, zero
    pub flags: u32,
    /// `xbar_j(k)` (`x_0(k)` from the leader)
    pub xbar: [f64; MAX_STATE],
    /// `gamma_j(k)` (`gamma` from the leader)
    pub gamma: f64,
}

/// Agent i -> plant: the unsaturated command of tick k, and the internal states the
/// record needs (the plant never feeds them back to anyone).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("formation::CommandMsg")]
pub struct CommandMsg {
    /// tick k
    pub tick: u64,
    /// sender agent id i
    pub sender: u32,
    /// [`FLAG_HAS_ALPHA`], [`FLAG_HELLO`]
    pub flags: u32,
    /// `u_i(k)` before saturation, first `d` entries used
    pub u: [f64; MAX_INPUT],
    /// `gamma_hat_i(k)`
    pub gamma_hat: f64,
    /// `alpha_i(k)` when [`FLAG_HAS_ALPHA`]
    pub alpha: f64,
    /// age in ticks of the oldest neighbour message used for this command (real time)
    pub age: u32,
    /// reserved, zero
    pub reserved: u32,
}

/// Why a process could not join or talk to its swarm.
#[derive(Debug, Error)]
pub enum WireError {
    /// An iceoryx2 call failed; `what` says which port or service.
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx {
        /// what was being set up or used
        what: String,
        /// iceoryx2's own error
        detail: String,
    },
    /// A swarm of this name is already running.
    #[error("a swarm named {name:?} is already running ({who}); stop it first, or change `name` in the graph file")]
    AlreadyRunning {
        /// the swarm name
        name: String,
        /// the live processes found, "plant-sim (pid 123)"
        who: String,
    },
    /// A termination signal arrived.
    #[error("interrupted by a termination signal")]
    Interrupted,
    /// A peer disappeared or stayed silent past the deadline.
    #[error("{0}")]
    PeerLost(String),
}

fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> WireError {
    let what = what.into();
    move |e| WireError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 config of a swarm: the default one with a prefix of its own, so that its
/// shared-memory files, nodes and services are invisible to other swarms.
pub fn config(swarm_name: &str) -> Result<Config, WireError> {
    // iceoryx2 warns on stdout that no config file was loaded: the defaults are intended.
    set_log_level(LogLevel::Error);
    let mut c = Config::global_config().clone();
    let prefix = format!("iox2_{swarm_name}_");
    c.global.prefix = FileName::new(prefix.as_bytes()).map_err(ice("swarm prefix"))?;
    Ok(c)
}

/// The iceoryx2 prefix of a swarm's files (for scripts and tests that look for leftovers).
pub fn prefix(swarm_name: &str) -> String {
    format!("iox2_{swarm_name}_")
}

/// Creates this process's node, named e.g. `plant-sim`, `leader`, `agent-3`.
pub fn node(config: &Config, name: &str) -> Result<Node<ipc::Service>, WireError> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ice("node name"))?)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(ice(format!("node {name}")))
}

/// Live nodes of a swarm as `(name, pid)`.
pub fn alive_nodes(config: &Config) -> Result<Vec<(String, i32)>, WireError> {
    let mut out = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Alive(view) = &state {
            if let Some(d) = view.details() {
                out.push((d.name().as_str().to_string(), d.process_id().value()));
            }
        }
        CallbackProgression::Continue
    })
    .map_err(ice("listing nodes"))?;
    Ok(out)
}

/// True when `name` is among the live nodes `alive` (from [`alive_nodes`]).
pub fn running(alive: &[(String, i32)], name: &str) -> bool {
    alive.iter().any(|(n, _)| n == name)
}

/// Removes what dead nodes of this swarm left behind (a crashed or SIGKILLed run), and
/// returns how many dead nodes were cleaned.
pub fn cleanup_dead_nodes(config: &Config) -> Result<usize, WireError> {
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(ice("listing nodes"))?;
    let n = dead.len();
    for view in dead {
        // Another process may be cleaning the same node; that is fine.
        let _ = view.try_remove_stale_resources();
    }
    Ok(n)
}

/// Checks for a termination request (SIGINT, SIGTERM) without waiting.
pub fn check_termination(node: &Node<ipc::Service>) -> Result<(), WireError> {
    match node.wait(Duration::ZERO) {
        Ok(()) => Ok(()),
        Err(_) => Err(WireError::Interrupted),
    }
}

/// The id the plant uses as a sender.
pub fn plant_id(swarm: &Swarm) -> u32 {
    swarm.n() as u32 + 1
}

fn svc(swarm: &Swarm, rest: &str) -> Result<ServiceName, WireError> {
    ServiceName::new(&format!("formation/{}/{rest}", swarm.name)).map_err(ice("service name"))
}

type Svc = ipc::Service;

fn state_service(
    node: &Node<Svc>,
    swarm: &Swarm,
    i: usize,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, StateMsg, ()>,
    WireError,
> {
    node.service_builder(&svc(swarm, &format!("state/{i}"))?)
        .publish_subscribe::<StateMsg>()
        .max_publishers(1)
        .max_subscribers(1)
        .max_nodes(2)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .open_or_create()
        .map_err(ice(format!("service state/{i}")))
}

fn out_service(
    node: &Node<Svc>,
    swarm: &Swarm,
    j: usize,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, NeighbourMsg, ()>,
    WireError,
> {
    // Any follower may become a child of j after a live graph edit, so the service is
    // sized for all of them (and identically in every process, as opening requires).
    let children = swarm.n().max(1);
    node.service_builder(&svc(swarm, &format!("out/{j}"))?)
        .publish_subscribe::<NeighbourMsg>()
        .max_publishers(1)
        .max_subscribers(children)
        .max_nodes(children + 1)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .open_or_create()
        .map_err(ice(format!("service out/{j}")))
}

fn cmd_service(
    node: &Node<Svc>,
    swarm: &Swarm,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, CommandMsg, ()>,
    WireError,
> {
    let agents = swarm.n() + 1;
    node.service_builder(&svc(swarm, "cmd")?)
        .publish_subscribe::<CommandMsg>()
        .max_publishers(agents)
        .max_subscribers(1)
        .max_nodes(agents + 1)
        .history_size(0)
        // every agent has at most one command and one hello in flight
        .subscriber_max_buffer_size(2 * agents)
        .open_or_create()
        .map_err(ice("service cmd"))
}

fn wake_service(
    node: &Node<Svc>,
    swarm: &Swarm,
    who: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, WireError> {
    // the plant and every agent may notify (live edits change who is a parent)
    let notifiers = swarm.n() + 1;
    node.service_builder(&svc(swarm, &format!("wake/{who}"))?)
        .event()
        .max_notifiers(notifiers.max(1))
        .max_listeners(1)
        .max_nodes(notifiers + 1)
        .event_id_max_value(swarm.n() + 2)
        .open_or_create()
        .map_err(ice(format!("event wake/{who}")))
}

/// How a process waits for its next sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Block on the wake event (no core burnt while waiting).
    Blocking,
    /// Busy-poll (lowest latency; for latency runs on spare cores).
    Spin,
}

/// Blocks on `listener` for up to `timeout`. A signal that interrupts the wait (SIGCONT
/// after a stop, SIGCHLD) counts as a spurious wake-up: termination requests are seen by
/// [`check_termination`], which every loop calls.
fn timed_wait(listener: &Listener<Svc>, timeout: Duration, what: &str) -> Result<(), WireError> {
    match listener.timed_wait(|_| {}, timeout) {
        Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(ice(what)(e)),
    }
}

/// Waits on `listener` for up to `timeout` (or polls once in spin mode).
fn wait_on(listener: &Listener<Svc>, mode: WaitMode, timeout: Duration) -> Result<(), WireError> {
    match mode {
        WaitMode::Blocking => timed_wait(listener, timeout, "waiting on the wake event"),
        WaitMode::Spin => {
            listener
                .try_wait(|_| {})
                .map_err(ice("polling the wake event"))?;
            std::hint::spin_loop();
            Ok(())
        }
    }
}

/// The ports of one agent (the leader or a follower): its own state from the plant, its
/// parents' messages, its message to its children, its command to the plant.
pub struct MemberPorts {
    id: usize,
    plant_sender: u32,
    state_sub: Subscriber<Svc, StateMsg, ()>,
    /// the in-neighbours in force, in increasing id
    parents: Vec<Parent>,
    out_pub: Publisher<Svc, NeighbourMsg, ()>,
    child_wakes: Vec<(usize, Notifier<Svc>)>,
    /// the graph epoch in force
    epoch: u32,
    /// an announced epoch, with the ports to its new neighbours already open
    pending: Option<PendingEpoch>,
    /// the swarm file the ports were sized from (its name and N)
    sizing: Swarm,
    /// what to do with a dead or silent parent
    faults: FaultPolicy,
    /// when the node list was last read for dead parents
    last_check: Instant,
    cmd_pub: Publisher<Svc, CommandMsg, ()>,
    plant_wake: Notifier<Svc>,
    listener: Listener<Svc>,
    /// samples rejected: wrong sender, stale tick or non-finite
    pub rejected: u64,
    // kept alive with the ports
    _services: Vec<Box<dyn std::any::Any>>,
}

/// One in-neighbour: its subscriber, what it sent, and whether it is treated as lost.
struct Parent {
    id: usize,
    sub: Subscriber<Svc, NeighbourMsg, ()>,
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
    fn new(id: usize, sub: Subscriber<Svc, NeighbourMsg, ()>) -> Self {
        Self {
            id,
            sub,
            slot: None,
            last: None,
            heard_at: None,
            lost: false,
        }
    }

    fn name(&self) -> String {
        member_name(self.id)
    }
}

/// The node name of agent `id`: `leader` for 0, else `agent-<id>`.
pub fn member_name(id: usize) -> String {
    if id == 0 {
        "leader".to_string()
    } else {
        format!("agent-{id}")
    }
}

struct PendingEpoch {
    info: EpochInfo,
    subs: Vec<(usize, Subscriber<Svc, NeighbourMsg, ()>)>,
    wakes: Vec<(usize, Notifier<Svc>)>,
}

/// What an agent is handed at tick k.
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
    /// the leader always (an agent predicts it forward, see `agent`), the others under
    /// `silent_neighbour = "hold"`
    pub held: &'a [usize],
    /// ticks since the agent's previous command (1 in lockstep, unless the agent fell
    /// behind or just joined; more in real time when the agent missed a state): the
    /// internal states advance by `gap * dt`
    pub gap: u64,
}

/// An agent's side of the lockstep protocol: what it publishes and what it commands.
pub trait LockstepAgent {
    /// Step 1 of tick k: the message to the children, from the own state `x_i(k)`.
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg;
    /// Steps 2 and 4 of tick k: the command to the plant from the own state and the
    /// parents' messages; then the agent advances its internal state.
    fn command(&mut self, tick: &Tick<'_>) -> CommandMsg;
    /// A new graph epoch takes effect now (before this tick's `publish`): new offset,
    /// new mu2; the ports have already switched to the new parents and children.
    fn apply_epoch(&mut self, _info: &EpochInfo) {}
}

fn finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

/// How long a parent may be quiet before the node list is read to see whether it died:
/// short, because reading the list is cheap next to the tick it saves, and a live parent
/// is never dropped for it (only a dead one, or one silent past `neighbour_timeout`).
const DEAD_CHECK_AFTER: Duration = Duration::from_millis(20);
/// At most one read of the node list per this period.
const DEAD_CHECK_EVERY: Duration = Duration::from_millis(50);

impl MemberPorts {
    /// Opens (or creates) every port agent `id` needs, sized from the graph. The parents
    /// are exactly the in-neighbours of the graph file: an agent has no port to anyone else.
    pub fn open(node: &Node<Svc>, swarm: &Swarm, id: usize) -> Result<Self, WireError> {
        let parents_ids = swarm.graph.in_neighbours(id);
        let state = state_service(node, swarm, id)?;
        let state_sub = state
            .subscriber_builder()
            .buffer_size(4)
            .create()
            .map_err(ice(format!("subscriber state/{id}")))?;
        let mut services: Vec<Box<dyn std::any::Any>> = vec![Box::new(state)];
        let mut parents = Vec::new();
        for &j in &parents_ids {
            let s = out_service(node, swarm, j)?;
            let sub = s
                .subscriber_builder()
                .buffer_size(4)
                .create()
                .map_err(ice(format!("subscriber out/{j}")))?;
            parents.push(Parent::new(j, sub));
            services.push(Box::new(s));
        }
        let out = out_service(node, swarm, id)?;
        let out_pub = out
            .publisher_builder()
            .create()
            .map_err(ice(format!("publisher out/{id}")))?;
        services.push(Box::new(out));
        let mut child_wakes = Vec::new();
        for c in swarm.graph.children(id) {
            let ev = wake_service(node, swarm, &c.to_string())?;
            child_wakes.push((
                c,
                ev.notifier_builder()
                    .create()
                    .map_err(ice(format!("notifier wake/{c}")))?,
            ));
            services.push(Box::new(ev));
        }
        let cmd = cmd_service(node, swarm)?;
        let cmd_pub = cmd
            .publisher_builder()
            .create()
            .map_err(ice("publisher cmd"))?;
        services.push(Box::new(cmd));
        let plant_ev = wake_service(node, swarm, "plant")?;
        let plant_wake = plant_ev
            .notifier_builder()
            .create()
            .map_err(ice("notifier wake/plant"))?;
        services.push(Box::new(plant_ev));
        let own = wake_service(node, swarm, &id.to_string())?;
        let listener = own
            .listener_builder()
            .create()
            .map_err(ice(format!("listener wake/{id}")))?;
        services.push(Box::new(own));
        Ok(Self {
            id,
            plant_sender: plant_id(swarm),
            state_sub,
            parents,
            out_pub,
            child_wakes,
            epoch: 0,
            pending: None,
            sizing: swarm.clone(),
            faults: swarm.faults,
            last_check: Instant::now(),
            cmd_pub,
            plant_wake,
            listener,
            rejected: 0,
            _services: services,
        })
    }

    /// Notes the epoch a state message announces; opens the ports to the new parents and
    /// children at once, ticks before they are needed, so that no message of the first
    /// tick of the epoch can be missed.
    fn note_epoch(&mut self, node: &Node<Svc>, m: &StateMsg) -> Result<(), WireError> {
        let info = EpochInfo::of(m);
        let newer = info.epoch > self.epoch
            && self
                .pending
                .as_ref()
                .is_none_or(|p| p.info.epoch < info.epoch);
        if !newer {
            return Ok(());
        }
        let mut subs = Vec::new();
        for j in info.parents() {
            if !self.parents.iter().any(|p| p.id == j) {
                let svc = out_service(node, &self.sizing, j)?;
                let sub = svc
                    .subscriber_builder()
                    .buffer_size(4)
                    .create()
                    .map_err(ice(format!("subscriber out/{j}")))?;
                self._services.push(Box::new(svc));
                subs.push((j, sub));
            }
        }
        let mut wakes = Vec::new();
        for c in info.children() {
            if !self.child_wakes.iter().any(|(x, _)| *x == c) {
                let ev = wake_service(node, &self.sizing, &c.to_string())?;
                let n = ev
                    .notifier_builder()
                    .create()
                    .map_err(ice(format!("notifier wake/{c}")))?;
                self._services.push(Box::new(ev));
                wakes.push((c, n));
            }
        }
        self.pending = Some(PendingEpoch { info, subs, wakes });
        Ok(())
    }

    /// Switches to the announced epoch when `tick` reached it; returns its info.
    fn switch_if_due(&mut self, tick: u64) -> Option<EpochInfo> {
        if self.pending.as_ref().is_none_or(|p| p.info.tick > tick) {
            return None;
        }
        let p = self.pending.take().expect("checked");
        let mut old_parents = std::mem::take(&mut self.parents);
        let mut new_subs = p.subs;
        for j in p.info.parents() {
            if let Some(pos) = old_parents.iter().position(|x| x.id == j) {
                self.parents.push(old_parents.swap_remove(pos));
            } else if let Some(pos) = new_subs.iter().position(|(x, _)| *x == j) {
                let (id, sub) = new_subs.swap_remove(pos);
                // what a new parent sent before the epoch belongs to no tick we use
                let mut parent = Parent::new(id, sub);
                parent.heard_at = Some(Instant::now());
                while let Ok(Some(s)) = parent.sub.receive() {
                    if s.payload().tick >= tick {
                        parent.slot = Some(*s.payload());
                        parent.last = parent.slot;
                        parent.heard_at = Some(Instant::now());
                    }
                }
                self.parents.push(parent);
            }
        }
        let mut old_wakes = std::mem::take(&mut self.child_wakes);
        let mut new_wakes = p.wakes;
        for c in p.info.children() {
            if let Some(pos) = old_wakes.iter().position(|(x, _)| *x == c) {
                self.child_wakes.push(old_wakes.swap_remove(pos));
            } else if let Some(pos) = new_wakes.iter().position(|(x, _)| *x == c) {
                self.child_wakes.push(new_wakes.swap_remove(pos));
            }
        }
        self.epoch = p.info.epoch;
        Some(p.info)
    }

    /// The graph epoch in force.
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    fn send_cmd(&self, msg: CommandMsg) -> Result<(), WireError> {
        self.cmd_pub.send_copy(msg).map_err(ice("sending on cmd"))?;
        self.plant_wake
            .notify()
            .map_err(ice("notifying the plant"))?;
        Ok(())
    }

    fn hello(&self) -> CommandMsg {
        CommandMsg {
            tick: 0,
            sender: self.id as u32,
            flags: FLAG_HELLO,
            u: [0.0; MAX_INPUT],
            gamma_hat: 0.0,
            alpha: 0.0,
            age: 0,
            reserved: 0,
        }
    }

    /// Drains every parent subscriber: in lockstep (`want` = tick k) a message of tick k
    /// or later fills the slot, in real time (`want` None) any newer message does. A
    /// message from a lost parent brings it back.
    fn drain_parents(&mut self, want: Option<u64>) -> Result<(), WireError> {
        for p in &mut self.parents {
            while let Some(s) = p.sub.receive().map_err(ice("receiving a neighbour"))? {
                let m = *s.payload();
                let ok_sender = m.sender as usize == p.id && finite(&m.xbar) && m.gamma.is_finite();
                let ok_tick = match want {
                    Some(k) => m.tick >= k,
                    None => p.slot.is_none_or(|old| m.tick > old.tick),
                };
                if !(ok_sender && ok_tick) {
                    self.rejected += 1;
                    continue;
                }
                if p.lost {
                    p.lost = false;
                    tracing::info!(
                        neighbour = p.id,
                        tick = m.tick,
                        "neighbour {} is back; using it again",
                        p.name()
                    );
                }
                p.slot = Some(m);
                p.last = Some(m);
                p.heard_at = Some(Instant::now());
            }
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
        tracing::warn!(neighbour = p.id, "neighbour {} {why}: {what}", p.name());
    }

    /// Finds parents that are dead (their node is gone) or silent past the timeout among
    /// those the agent is still waiting for (`quiet` tells which), and marks them lost.
    fn check_parents(
        &mut self,
        config: &Config,
        quiet: impl Fn(&Parent) -> Option<Duration>,
    ) -> Result<(), WireError> {
        let timeout = Duration::from_secs_f64(self.faults.neighbour_timeout);
        let soonest = timeout.min(DEAD_CHECK_AFTER);
        // the common case, every tick while parents are on their way: nothing to do
        if !self
            .parents
            .iter()
            .any(|p| !p.lost && quiet(p).is_some_and(|q| q > soonest))
        {
            return Ok(());
        }
        let waiting: Vec<(usize, Duration)> = self
            .parents
            .iter()
            .enumerate()
            .filter(|(_, p)| !p.lost)
            .filter_map(|(pos, p)| quiet(p).map(|q| (pos, q)))
            .collect();
        for &(pos, q) in &waiting {
            if q > timeout {
                self.lose(pos, &format!("silent for {:.3} s", q.as_secs_f64()));
            }
        }
        let suspects: Vec<usize> = waiting
            .iter()
            .filter(|(pos, q)| *q > DEAD_CHECK_AFTER && !self.parents[*pos].lost)
            .map(|(pos, _)| *pos)
            .collect();
        if suspects.is_empty() || self.last_check.elapsed() < DEAD_CHECK_EVERY {
            return Ok(());
        }
        self.last_check = Instant::now();
        let alive = alive_nodes(config)?;
        for pos in suspects {
            let name = self.parents[pos].name();
            if !running(&alive, &name) {
                self.lose(pos, "is dead (its process is gone)");
            }
        }
        Ok(())
    }

    /// What the agent uses of its parents now: the slots of the live ones (taken in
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

    /// Checks the plant is alive after a silence; repeats the hello until started.
    fn after_wait(
        &self,
        config: &Config,
        started: bool,
        quiet_since: &mut Instant,
        silence: Duration,
        at: &str,
    ) -> Result<(), WireError> {
        if !started && quiet_since.elapsed() > Duration::from_millis(20) {
            // The plant's subscriber may not have existed when we said hello; a hello
            // is idempotent, so repeat it until the first state arrives.
            self.send_cmd(self.hello())?;
        }
        if quiet_since.elapsed() > silence {
            let alive = alive_nodes(config)?;
            if !running(&alive, "plant-sim") {
                return Err(WireError::PeerLost(format!(
                    "the plant (plant-sim) is not running ({at})"
                )));
            }
            *quiet_since = Instant::now();
        }
        Ok(())
    }

    fn publish(&self, msg: NeighbourMsg) -> Result<(), WireError> {
        self.out_pub
            .send_copy(msg)
            .map_err(ice("publishing to children"))?;
        for (_, w) in &self.child_wakes {
            w.notify().map_err(ice("notifying a child"))?;
        }
        Ok(())
    }

    /// Runs the lockstep protocol until the plant says stop: per tick, wait for `x_i(k)`,
    /// publish to the children, wait for every live parent's tick-k message, send the
    /// command. Publishing before waiting is what keeps cycles of the graph free of
    /// deadlock. A parent that dies, or stays silent past `neighbour_timeout`, is no longer
    /// waited for (the policy drops or holds it) until it is heard again.
    ///
    /// The first state decides the tick: a process started into a running swarm (a
    /// rejoin) adopts the plant's tick, and one the plant left behind (it was silent)
    /// jumps to the newest.
    ///
    /// `silence` bounds how long the plant may stay silent before the agent checks whether
    /// it is still alive; a dead plant ends the run with [`WireError::PeerLost`].
    pub fn run_lockstep(
        &mut self,
        node: &Node<Svc>,
        config: &Config,
        mode: WaitMode,
        silence: Duration,
        agent: &mut impl LockstepAgent,
    ) -> Result<u64, WireError> {
        self.send_cmd(self.hello())?;
        let mut started = false;
        let mut expected: u64 = 0;
        let mut last_cmd: Option<u64> = None;
        let mut state: Option<[f64; MAX_STATE]> = None;
        let mut published: Option<Instant> = None;
        let mut heard: Vec<NeighbourMsg> = Vec::new();
        let mut held: Vec<usize> = Vec::new();
        let mut quiet_since = Instant::now();
        let mut commands = 0u64;
        loop {
            check_termination(node)?;
            while let Some(s) = self.state_sub.receive().map_err(ice("receiving state"))? {
                let m = *s.payload();
                if m.sender != self.plant_sender || !finite(&m.x) {
                    self.rejected += 1;
                    continue;
                }
                if m.flags & FLAG_STOP != 0 {
                    return Ok(commands);
                }
                if m.tick < expected || (m.tick == expected && state.is_some()) {
                    self.rejected += 1;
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
                    } else if !started {
                        tracing::info!(tick = m.tick, "joining a running swarm at tick {}", m.tick);
                    }
                    expected = m.tick;
                    published = None;
                }
                self.note_epoch(node, &m)?;
                if let Some(info) = self.switch_if_due(expected) {
                    agent.apply_epoch(&info);
                }
                state = Some(m.x);
                started = true;
                quiet_since = Instant::now();
            }
            self.drain_parents(Some(expected))?;
            if let (Some(x), None) = (&state, published) {
                self.publish(agent.publish(expected, x))?;
                published = Some(Instant::now());
            }
            if let Some(since) = published {
                let k = expected;
                let ready = |p: &Parent| p.lost || p.slot.is_some_and(|m| m.tick >= k);
                if !self.parents.iter().all(ready) {
                    let waited = since.elapsed();
                    self.check_parents(config, |p| (!ready(p)).then_some(waited))?;
                }
                if self.parents.iter().all(ready) {
                    self.gather(true, &mut heard, &mut held);
                    let x = state.take().expect("published implies state");
                    let cmd = agent.command(&Tick {
                        k,
                        x: &x,
                        parents: &heard,
                        held: &held,
                        gap: last_cmd.map_or(1, |t| k - t),
                    });
                    self.send_cmd(cmd)?;
                    last_cmd = Some(k);
                    commands += 1;
                    expected += 1;
                    published = None;
                    continue;
                }
            }
            wait_on(&self.listener, mode, Duration::from_millis(10))?;
            let at = format!("waiting for tick {expected}");
            self.after_wait(config, started, &mut quiet_since, silence, &at)?;
        }
    }

    /// Runs against the wall clock until the plant says stop: on every new own state
    /// `x_i(k)` (the newest, when several queued up), publish to the children, then command
    /// at once from the freshest message of each parent. Nobody waits for anybody: a slow
    /// parent shows up as older data (`CommandMsg::age`), a slow agent as missed ticks at
    /// the plant. A parent that died, or is silent past `neighbour_timeout`, is dropped or
    /// held by the policy until it is heard again.
    pub fn run_realtime(
        &mut self,
        node: &Node<Svc>,
        config: &Config,
        mode: WaitMode,
        silence: Duration,
        agent: &mut impl LockstepAgent,
    ) -> Result<u64, WireError> {
        self.send_cmd(self.hello())?;
        let mut started: Option<Instant> = None;
        let mut last_tick: Option<u64> = None;
        let mut heard: Vec<NeighbourMsg> = Vec::new();
        let mut held: Vec<usize> = Vec::new();
        let mut commands: u64 = 0;
        let mut quiet_since = Instant::now();
        loop {
            check_termination(node)?;
            let mut newest: Option<StateMsg> = None;
            while let Some(s) = self.state_sub.receive().map_err(ice("receiving state"))? {
                let m = *s.payload();
                if m.sender != self.plant_sender || !finite(&m.x) {
                    self.rejected += 1;
                    continue;
                }
                if m.flags & FLAG_STOP != 0 {
                    return Ok(commands);
                }
                if last_tick.is_some_and(|t| m.tick <= t) {
                    self.rejected += 1;
                    continue;
                }
                if started.is_none() && m.tick > 0 {
                    tracing::info!(tick = m.tick, "joining a running swarm at tick {}", m.tick);
                }
                newest = Some(m);
                started.get_or_insert_with(Instant::now);
                quiet_since = Instant::now();
            }
            if let Some(m) = newest {
                self.note_epoch(node, &m)?;
                if let Some(info) = self.switch_if_due(m.tick) {
                    agent.apply_epoch(&info);
                }
            }
            self.drain_parents(None)?;
            if let Some(since) = started {
                // a parent never heard counts as quiet since this agent started
                self.check_parents(config, |p| Some(p.heard_at.unwrap_or(since).elapsed()))?;
            }
            if let Some(m) = newest {
                self.publish(agent.publish(m.tick, &m.x))?;
                self.gather(false, &mut heard, &mut held);
                let age = heard
                    .iter()
                    .filter(|h| !held.contains(&(h.sender as usize)))
                    .map(|h| m.tick.saturating_sub(h.tick))
                    .max()
                    .unwrap_or(0);
                let gap = last_tick.map_or(1, |t| m.tick - t);
                let mut cmd = agent.command(&Tick {
                    k: m.tick,
                    x: &m.x,
                    parents: &heard,
                    held: &held,
                    gap,
                });
                cmd.age = u32::try_from(age).unwrap_or(u32::MAX);
                self.send_cmd(cmd)?;
                last_tick = Some(m.tick);
                commands += 1;
                continue;
            }
            wait_on(&self.listener, mode, Duration::from_millis(20))?;
            let at = format!("last tick {last_tick:?}");
            self.after_wait(config, started.is_some(), &mut quiet_since, silence, &at)?;
        }
    }
}

/// The plant's ports: a state publisher per agent, the command fan-in, a wake notifier
/// per agent and its own wake listener.
pub struct PlantPorts {
    n: usize,
    sender: u32,
    state_pubs: Vec<Publisher<Svc, StateMsg, ()>>,
    wakes: Vec<Notifier<Svc>>,
    cmd_sub: Subscriber<Svc, CommandMsg, ()>,
    listener: Listener<Svc>,
    /// samples rejected: wrong sender, stale tick or non-finite
    pub rejected: u64,
    _services: Vec<Box<dyn std::any::Any>>,
}

impl PlantPorts {
    /// Opens the plant's ports. Fails with [`WireError::AlreadyRunning`] when a live
    /// plant of the same swarm exists, after cleaning up what dead nodes left.
    pub fn open(node: &Node<Svc>, swarm: &Swarm) -> Result<Self, WireError> {
        let n = swarm.n();
        let mut services: Vec<Box<dyn std::any::Any>> = Vec::new();
        let mut state_pubs = Vec::new();
        let mut wakes = Vec::new();
        for i in 0..=n {
            let s = state_service(node, swarm, i)?;
            state_pubs.push(
                s.publisher_builder()
                    .create()
                    .map_err(ice(format!("publisher state/{i}")))?,
            );
            services.push(Box::new(s));
            let ev = wake_service(node, swarm, &i.to_string())?;
            wakes.push(
                ev.notifier_builder()
                    .create()
                    .map_err(ice(format!("notifier wake/{i}")))?,
            );
            services.push(Box::new(ev));
        }
        let cmd = cmd_service(node, swarm)?;
        let cmd_sub = cmd
            .subscriber_builder()
            .buffer_size(2 * (n + 1))
            .create()
            .map_err(ice("subscriber cmd"))?;
        services.push(Box::new(cmd));
        let ev = wake_service(node, swarm, "plant")?;
        let listener = ev
            .listener_builder()
            .create()
            .map_err(ice("listener wake/plant"))?;
        services.push(Box::new(ev));
        Ok(Self {
            n,
            sender: plant_id(swarm),
            state_pubs,
            wakes,
            cmd_sub,
            listener,
            rejected: 0,
            _services: services,
        })
    }

    /// Number of agents the plant serves, the leader included.
    pub fn agents(&self) -> usize {
        self.n + 1
    }

    /// Sends agent `i` its state of tick `k` (or the stop message).
    pub fn send_state(
        &self,
        i: usize,
        k: u64,
        x: &[f64; MAX_STATE],
        flags: u32,
        epoch: &EpochInfo,
    ) -> Result<(), WireError> {
        self.state_pubs[i]
            .send_copy(StateMsg {
                tick: k,
                sender: self.sender,
                flags,
                x: *x,
                epoch: epoch.epoch,
                reserved: 0,
                epoch_tick: epoch.tick,
                mu2: epoch.mu2,
                offset: epoch.offset,
                parents: epoch.parents,
                children: epoch.children,
            })
            .map_err(ice(format!("sending state/{i}")))?;
        self.wakes[i]
            .notify()
            .map_err(ice(format!("waking agent {i}")))?;
        Ok(())
    }

    /// Waits until every agent 0..=N has said hello (its ports are up), or `timeout`.
    pub fn await_hellos(&mut self, node: &Node<Svc>, timeout: Duration) -> Result<(), WireError> {
        let mut seen = vec![false; self.n + 1];
        let start = std::time::Instant::now();
        loop {
            check_termination(node)?;
            while let Some(s) = self.cmd_sub.receive().map_err(ice("receiving hello"))? {
                let m = *s.payload();
                if m.flags & FLAG_HELLO != 0 && (m.sender as usize) <= self.n {
                    seen[m.sender as usize] = true;
                }
            }
            if seen.iter().all(|&s| s) {
                return Ok(());
            }
            if start.elapsed() > timeout {
                let missing: Vec<String> = seen
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| !**s)
                    .map(|(i, _)| {
                        if i == 0 {
                            "leader".to_string()
                        } else {
                            format!("agent {i}")
                        }
                    })
                    .collect();
                return Err(WireError::PeerLost(format!(
                    "after {:.1} s these never joined: {}; start them with the same graph file",
                    timeout.as_secs_f64(),
                    missing.join(", ")
                )));
            }
            wait_on(
                &self.listener,
                WaitMode::Blocking,
                Duration::from_millis(50),
            )?;
        }
    }

    /// Real time: takes every command that has arrived, keeping the newest per agent in
    /// `latest` (index = agent id), until `deadline`. Returns the commands that arrived
    /// for ticks before `k` (late: their deadline had passed).
    /// `heard` gets the id of every agent heard (command or hello), in arrival order.
    pub fn collect_until(
        &mut self,
        node: &Node<Svc>,
        k: u64,
        deadline: Instant,
        latest: &mut [Option<CommandMsg>],
        late: &mut [u64],
        heard: &mut Vec<usize>,
    ) -> Result<(), WireError> {
        loop {
            while let Some(s) = self.cmd_sub.receive().map_err(ice("receiving commands"))? {
                let m = *s.payload();
                if m.flags & FLAG_HELLO != 0 {
                    if (m.sender as usize) <= self.n {
                        heard.push(m.sender as usize);
                    }
                    continue;
                }
                let i = m.sender as usize;
                if i > self.n
                    || m.tick > k
                    || !finite(&m.u)
                    || !m.gamma_hat.is_finite()
                    || !m.alpha.is_finite()
                {
                    self.rejected += 1;
                    continue;
                }
                if m.tick < k {
                    late[i] += 1;
                }
                heard.push(i);
                if latest[i].is_none_or(|old| m.tick >= old.tick) {
                    latest[i] = Some(m);
                }
            }
            check_termination(node)?;
            let now = Instant::now();
            if now >= deadline {
                return Ok(());
            }
            if latest.iter().all(|c| c.is_some_and(|c| c.tick == k)) {
                // everyone answered: sleep out the rest of the period precisely
                std::thread::sleep(deadline - now);
                return Ok(());
            }
            let left = deadline - now;
            // the listener's timeout is coarse; wake a little early and poll the rest
            if left > Duration::from_micros(200) {
                timed_wait(
                    &self.listener,
                    left - Duration::from_micros(150),
                    "waiting for commands",
                )?;
            } else {
                std::hint::spin_loop();
            }
        }
    }

    /// Collects the commands of tick `k` into `out` (index = agent id) until every agent
    /// marked in `expect` has sent its own. Rejects and counts wrong senders, stale ticks
    /// and non-finite numbers; a command of tick k from an agent not expected (one that
    /// rejoins) is taken too. `heard` gets the id of every agent heard (command or hello).
    /// While agents are missing, `on_wait` is called every `every` with the time waited
    /// and the missing ids, and returns those to stop waiting for (dead or silent); an
    /// error from it ends the wait.
    #[allow(clippy::too_many_arguments)]
    pub fn collect_commands(
        &mut self,
        node: &Node<Svc>,
        k: u64,
        mode: WaitMode,
        out: &mut [Option<CommandMsg>],
        expect: &mut [bool],
        heard: &mut Vec<usize>,
        every: Duration,
        mut on_wait: impl FnMut(Duration, &[usize]) -> Result<Vec<usize>, WireError>,
    ) -> Result<(), WireError> {
        out.iter_mut().for_each(|o| *o = None);
        let start = Instant::now();
        let mut last_call = start;
        loop {
            while let Some(s) = self.cmd_sub.receive().map_err(ice("receiving commands"))? {
                let m = *s.payload();
                let i = m.sender as usize;
                if m.flags & FLAG_HELLO != 0 {
                    if i <= self.n {
                        heard.push(i);
                    }
                    continue;
                }
                if i > self.n
                    || m.tick != k
                    || !finite(&m.u)
                    || !m.gamma_hat.is_finite()
                    || !m.alpha.is_finite()
                {
                    self.rejected += 1;
                    continue;
                }
                out[i] = Some(m);
                heard.push(i);
            }
            if (0..=self.n).all(|i| !expect[i] || out[i].is_some()) {
                return Ok(());
            }
            check_termination(node)?;
            wait_on(&self.listener, mode, Duration::from_millis(10))?;
            if last_call.elapsed() >= every {
                last_call = Instant::now();
                let missing: Vec<usize> = (0..=self.n)
                    .filter(|&i| expect[i] && out[i].is_none())
                    .collect();
                for i in on_wait(start.elapsed(), &missing)? {
                    expect[i] = false;
                }
            }
        }
    }
}

/// Refuses to start a second process under this node name in this swarm (e.g. two
/// `agent --id 3`), which would cross channels with the first.
/// Returns how many dead nodes' resources it removed on the way.
pub fn claim_member(config: &Config, node_name: &str) -> Result<usize, WireError> {
    let cleaned = cleanup_dead_nodes(config)?;
    let alive = alive_nodes(config)?;
    if let Some((n, pid)) = alive.iter().find(|(n, _)| n == node_name) {
        return Err(WireError::PeerLost(format!(
            "{n} of this swarm is already running (pid {pid}); stop it first"
        )));
    }
    Ok(cleaned)
}

/// Releases a finished swarm's shared memory: removes what dead nodes left and, when no
/// node of the swarm is alive any more, the per-prefix management segment that iceoryx2
/// keeps across runs. Returns true when nothing of the swarm is left.
pub fn release_swarm(config: &Config) -> Result<bool, WireError> {
    cleanup_dead_nodes(config)?;
    if !alive_nodes(config)?.is_empty() {
        return Ok(false);
    }
    // SAFETY: no node of this swarm's prefix is alive (checked just above), and the prefix
    // is the swarm's own, so no other process uses this iceoryx2 domain.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(config) }
        .map_err(ice("removing the management segment"))?;
    Ok(true)
}

/// Where the plant leaves the validated text of graph epoch `epoch` for the leader, whose
/// input profile is variable-sized and so does not fit a fixed-size payload.
pub fn snapshot_path(swarm_name: &str, epoch: u32) -> std::path::PathBuf {
    std::env::temp_dir()
        .join(format!("formation-{swarm_name}"))
        .join(format!("epoch-{epoch}.toml"))
}

/// Sets up `tracing` for a process: to `log` when given (no colours), else to stderr.
/// `RUST_LOG` filters as usual; the default is `info`.
pub fn init_logging(log: Option<&std::path::Path>) -> std::io::Result<()> {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    match log {
        Some(path) => {
            let file = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)?;
            builder
                .with_ansi(false)
                .with_writer(std::sync::Mutex::new(file))
                .init();
        }
        None => builder.with_writer(std::io::stderr).init(),
    }
    Ok(())
}

/// Refuses to start when a live node of the swarm exists (two swarms with one name would
/// cross their channels), after removing what dead nodes left behind.
pub fn claim_swarm(config: &Config, swarm_name: &str) -> Result<usize, WireError> {
    let cleaned = cleanup_dead_nodes(config)?;
    let alive = alive_nodes(config)?;
    let plants: Vec<String> = alive
        .iter()
        .filter(|(n, _)| n == "plant-sim")
        .map(|(n, pid)| format!("{n} (pid {pid})"))
        .collect();
    if !plants.is_empty() {
        return Err(WireError::AlreadyRunning {
            name: swarm_name.to_string(),
            who: plants.join(", "),
        });
    }
    Ok(cleaned)
}
