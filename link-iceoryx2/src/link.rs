//! [`wire::MemberLink`] and [`wire::PlantLink`] over iceoryx2.

use std::any::Any;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use topology::Swarm;
use wire::link::{LinkError, MemberLink, Peer, PeerView, PlantLink};
use wire::member_name;
use wire::msg::{plant_id, CommandMsg, NeighbourMsg, StateMsg};

use crate::node::{alive_nodes, ice, retrying, IoxError, SwarmConfig, SwarmNode, PLANT_NODE};
use crate::payload::Shm;

type Svc = ipc::Service;
type Pub<T> = Publisher<Svc, Shm<T>, ()>;
type Sub<T> = Subscriber<Svc, Shm<T>, ()>;
type Keep = Box<dyn Any>;
type PubSub<T> = publish_subscribe::PortFactory<Svc, T, ()>;

/// How long opening a service may keep failing while another process creates it.
const OPEN_LIMIT: Duration = Duration::from_secs(10);
/// At most one read of the node list per this period.
const NODE_LIST_EVERY: Duration = Duration::from_millis(50);
/// Messages a subscriber keeps: a tick's message and a few more for a slow reader.
const BUFFER: usize = 4;
/// Largest leader-epoch message before the first resize (a CSV profile can be larger;
/// the publisher then allocates more).
const EPOCH_BYTES: usize = 4096;

/// How a process waits for its next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Block on the wake event (no core burnt while waiting).
    Blocking,
    /// Busy-poll (lowest latency; for latency runs on spare cores).
    Spin,
}

fn link_err(e: IoxError) -> LinkError {
    match e {
        IoxError::Iceoryx { what, detail } => LinkError::Transport { what, detail },
        other => LinkError::Transport {
            what: "iceoryx2".into(),
            detail: other.to_string(),
        },
    }
}

fn tx<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> LinkError {
    move |e| LinkError::Transport {
        what: what.to_string(),
        detail: format!("{e:?}"),
    }
}

/// Opens the swarm's services, with identical settings in every process (iceoryx2 refuses
/// to open a service with other limits than it was created with).
struct Services<'a> {
    node: &'a SwarmNode,
    swarm: String,
    /// followers
    n: usize,
}

impl Services<'_> {
    fn name(&self, rest: &str) -> Result<ServiceName, IoxError> {
        ServiceName::new(&format!("formation/{}/{rest}", self.swarm)).map_err(ice("service name"))
    }

    /// A publish-subscribe service of one publisher, `subscribers` subscribers that keep
    /// `buffer` samples each, and no history (a late joiner starts from the next tick).
    fn pubsub<T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        rest: &str,
        subscribers: usize,
        buffer: usize,
    ) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, IoxError> {
        let name = self.name(rest)?;
        retrying(&format!("service {rest}"), OPEN_LIMIT, || {
            self.node
                .service_builder(&name)
                .publish_subscribe::<T>()
                .max_publishers(1)
                .max_subscribers(subscribers)
                .max_nodes(subscribers + 1)
                .history_size(0)
                .subscriber_max_buffer_size(buffer)
                .open_or_create()
        })
    }

    fn state(&self, i: usize) -> Result<PubSub<Shm<StateMsg>>, IoxError> {
        self.pubsub(&format!("state/{i}"), 1, BUFFER)
    }

    /// The one service of a variable-size payload (iceoryx2 builds slices apart).
    fn leader_epoch(&self) -> Result<PubSub<[u8]>, IoxError> {
        let name = self.name("leader-epoch")?;
        retrying("service leader-epoch", OPEN_LIMIT, || {
            self.node
                .service_builder(&name)
                .publish_subscribe::<[u8]>()
                .max_publishers(1)
                .max_subscribers(1)
                .max_nodes(2)
                .history_size(0)
                .subscriber_max_buffer_size(BUFFER)
                .open_or_create()
        })
    }

    fn out(&self, j: usize) -> Result<PubSub<Shm<NeighbourMsg>>, IoxError> {
        // any follower may become a child of j after a live graph edit, so the service is
        // sized for all of them
        self.pubsub(&format!("out/{j}"), self.n.max(1), BUFFER)
    }

    fn cmd(&self, i: usize) -> Result<PubSub<Shm<CommandMsg>>, IoxError> {
        // a command, a hello and a heartbeat may be in flight
        self.pubsub(&format!("cmd/{i}"), 1, 2 * BUFFER)
    }

    fn wake(&self, who: &str) -> Result<event::PortFactory<Svc>, IoxError> {
        // the plant and every agent may notify (live edits change who is a parent)
        let notifiers = self.n + 1;
        let name = self.name(&format!("wake/{who}"))?;
        retrying(&format!("event wake/{who}"), OPEN_LIMIT, || {
            self.node
                .service_builder(&name)
                .event()
                .max_notifiers(notifiers)
                .max_listeners(1)
                .max_nodes(notifiers + 1)
                .event_id_max_value(self.n + 2)
                .open_or_create()
        })
    }
}

/// The node list, read at most every [`NODE_LIST_EVERY`].
struct NodeList {
    config: SwarmConfig,
    read_at: Option<Instant>,
    names: Vec<String>,
}

impl NodeList {
    fn new(config: SwarmConfig) -> Self {
        Self {
            config,
            read_at: None,
            names: Vec::new(),
        }
    }

    fn view(&mut self, peer: Peer) -> PeerView {
        if self.read_at.is_none_or(|t| t.elapsed() >= NODE_LIST_EVERY) {
            match alive_nodes(&self.config) {
                Ok(nodes) => {
                    self.names = nodes.into_iter().map(|(n, _)| n).collect();
                    self.read_at = Some(Instant::now());
                }
                Err(e) => {
                    tracing::warn!("cannot read the node list: {e}");
                    return PeerView::Unknown;
                }
            }
        }
        let name = match peer {
            Peer::Plant => PLANT_NODE.to_string(),
            Peer::Member(j) => member_name(j),
        };
        if self.names.contains(&name) {
            PeerView::Alive
        } else {
            PeerView::Gone
        }
    }
}

/// Waits on `listener` until `deadline` (or polls once in spin mode), after checking for
/// a termination request. A signal that interrupts the wait (SIGCONT after a stop,
/// SIGCHLD) counts as a spurious wake-up. `on` gets the event id of every notification.
fn wait_on(
    node: &SwarmNode,
    listener: &Listener<Svc>,
    mode: WaitMode,
    deadline: Instant,
    mut on: impl FnMut(usize),
) -> Result<bool, LinkError> {
    if node.wait(Duration::ZERO).is_err() {
        return Err(LinkError::Interrupted);
    }
    let mut woken = false;
    let mut cb = |a: iceoryx2::port::EventActivation| {
        woken = true;
        on(a.id.as_value());
    };
    let r = match mode {
        WaitMode::Spin => {
            let r = listener.try_wait(&mut cb);
            std::hint::spin_loop();
            r
        }
        WaitMode::Blocking => {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                listener.try_wait(&mut cb)
            } else {
                listener.timed_wait(&mut cb, left)
            }
        }
    };
    match r {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(woken),
        Err(e) => Err(tx("waiting on the wake event")(e)),
    }
}

/// A member's link over iceoryx2.
pub struct IoxMember {
    n: usize,
    mode: WaitMode,
    swarm: String,
    node: SwarmNode,
    state_sub: Sub<StateMsg>,
    epoch_sub: Option<Subscriber<Svc, [u8], ()>>,
    parents: Vec<(usize, Sub<NeighbourMsg>, Keep)>,
    out_pub: Pub<NeighbourMsg>,
    children: Vec<(usize, Notifier<Svc>, Keep)>,
    cmd_pub: Pub<CommandMsg>,
    plant_wake: Notifier<Svc>,
    listener: Listener<Svc>,
    nodes: NodeList,
    own_id: EventId,
    _keep: Vec<Keep>,
}

impl IoxMember {
    /// Member `id`'s link on `node`: its own channels (state, command, its message to its
    /// children, its wake event). Parents and children are opened by the protocol.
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
        let out = s.out(id)?;
        let out_pub = out
            .publisher_builder()
            .create()
            .map_err(ice(format!("publisher out/{id}")))?;
        keep.push(Box::new(out));
        let cmd = s.cmd(id)?;
        let cmd_pub = cmd.publisher_builder().create().map_err(ice(format!(
            "publisher cmd/{id} (is another agent {id} running?)"
        )))?;
        keep.push(Box::new(cmd));
        let plant_ev = s.wake("plant")?;
        let plant_wake = plant_ev
            .notifier_builder()
            .create()
            .map_err(ice("notifier wake/plant"))?;
        keep.push(Box::new(plant_ev));
        let own = s.wake(&id.to_string())?;
        let listener = own
            .listener_builder()
            .create()
            .map_err(ice(format!("listener wake/{id}")))?;
        keep.push(Box::new(own));
        Ok(Self {
            n: swarm.n(),
            mode,
            swarm: swarm.name.clone(),
            nodes: NodeList::new(config),
            node,
            state_sub,
            epoch_sub,
            parents: Vec::new(),
            out_pub,
            children: Vec::new(),
            cmd_pub,
            plant_wake,
            listener,
            own_id: EventId::new(id),
            _keep: keep,
        })
    }

    fn services(&self) -> Services<'_> {
        Services {
            node: &self.node,
            swarm: self.swarm.clone(),
            n: self.n,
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
        let Some((_, sub, _)) = self.parents.iter().find(|(p, _, _)| *p == j) else {
            return Ok(None);
        };
        Ok(sub
            .receive()
            .map_err(tx("receiving a neighbour"))?
            .map(|s| s.payload().0))
    }

    fn publish(&mut self, msg: &NeighbourMsg) -> Result<(), LinkError> {
        self.out_pub
            .send_copy(Shm(*msg))
            .map_err(tx("publishing to children"))?;
        for (_, w, _) in &self.children {
            w.notify_with_custom_event_id(self.own_id)
                .map_err(tx("notifying a child"))?;
        }
        Ok(())
    }

    fn send_command(&mut self, msg: &CommandMsg) -> Result<(), LinkError> {
        self.cmd_pub
            .send_copy(Shm(*msg))
            .map_err(tx("sending a command"))?;
        self.plant_wake
            .notify_with_custom_event_id(self.own_id)
            .map_err(tx("notifying the plant"))?;
        Ok(())
    }

    fn open_parent(&mut self, j: usize) -> Result<(), LinkError> {
        if self.parents.iter().any(|(p, _, _)| *p == j) {
            return Ok(());
        }
        let svc = self.services().out(j).map_err(link_err)?;
        let sub = svc
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(tx("subscribing to a neighbour"))?;
        self.parents.push((j, sub, Box::new(svc)));
        Ok(())
    }

    fn close_parent(&mut self, j: usize) {
        self.parents.retain(|(p, _, _)| *p != j);
    }

    fn open_child(&mut self, c: usize) -> Result<(), LinkError> {
        if self.children.iter().any(|(x, _, _)| *x == c) {
            return Ok(());
        }
        let ev = self.services().wake(&c.to_string()).map_err(link_err)?;
        let n = ev
            .notifier_builder()
            .create()
            .map_err(tx("notifier of a child"))?;
        self.children.push((c, n, Box::new(ev)));
        Ok(())
    }

    fn close_child(&mut self, c: usize) {
        self.children.retain(|(x, _, _)| *x != c);
    }

    fn wait(&mut self, deadline: Instant) -> Result<(), LinkError> {
        wait_on(&self.node, &self.listener, self.mode, deadline, |_| {}).map(|_| ())
    }

    fn peer(&mut self, peer: Peer) -> PeerView {
        self.nodes.view(peer)
    }
}

/// The plant's link over iceoryx2.
pub struct IoxPlant {
    n: usize,
    mode: WaitMode,
    node: SwarmNode,
    state_pubs: Vec<Pub<StateMsg>>,
    wakes: Vec<Notifier<Svc>>,
    epoch_pub: Publisher<Svc, [u8], ()>,
    cmd_subs: Vec<Sub<CommandMsg>>,
    listener: Listener<Svc>,
    /// channels notified and not yet read empty
    ready: Vec<bool>,
    /// read every channel once (after a wait that no notification ended)
    sweep: bool,
    cursor: usize,
    nodes: NodeList,
    plant_id: EventId,
    _keep: Vec<Keep>,
}

impl IoxPlant {
    /// The plant's link on `node`: a state channel and a wake notifier per agent, a
    /// command channel from each, and its own wake event.
    pub fn open(
        node: SwarmNode,
        config: SwarmConfig,
        swarm: &Swarm,
        mode: WaitMode,
    ) -> Result<Self, IoxError> {
        let n = swarm.n();
        let s = Services {
            node: &node,
            swarm: swarm.name.clone(),
            n,
        };
        let mut keep: Vec<Keep> = Vec::new();
        let mut state_pubs = Vec::new();
        let mut wakes = Vec::new();
        let mut cmd_subs = Vec::new();
        for i in 0..=n {
            let st = s.state(i)?;
            state_pubs.push(
                st.publisher_builder()
                    .create()
                    .map_err(ice(format!("publisher state/{i}")))?,
            );
            keep.push(Box::new(st));
            let ev = s.wake(&i.to_string())?;
            wakes.push(
                ev.notifier_builder()
                    .create()
                    .map_err(ice(format!("notifier wake/{i}")))?,
            );
            keep.push(Box::new(ev));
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
        let ev = s.wake("plant")?;
        let listener = ev
            .listener_builder()
            .create()
            .map_err(ice("listener wake/plant"))?;
        keep.push(Box::new(ev));
        Ok(Self {
            n,
            mode,
            nodes: NodeList::new(config),
            node,
            state_pubs,
            wakes,
            epoch_pub,
            cmd_subs,
            listener,
            ready: vec![false; n + 1],
            sweep: true,
            cursor: 0,
            plant_id: EventId::new(plant_id(n) as usize),
            _keep: keep,
        })
    }
}

impl PlantLink for IoxPlant {
    fn send_state(&mut self, i: usize, msg: &StateMsg) -> Result<(), LinkError> {
        self.state_pubs[i]
            .send_copy(Shm(*msg))
            .map_err(tx("sending a state"))?;
        self.wakes[i]
            .notify_with_custom_event_id(self.plant_id)
            .map_err(tx("waking an agent"))?;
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
        self.wakes[0]
            .notify_with_custom_event_id(self.plant_id)
            .map_err(tx("waking the leader"))?;
        Ok(())
    }

    fn recv_command(&mut self) -> Result<Option<(usize, CommandMsg)>, LinkError> {
        let n = self.n;
        let ready = &mut self.ready;
        self.listener
            .try_wait(|a| {
                if let Some(r) = ready.get_mut(a.id.as_value()) {
                    *r = true;
                }
            })
            .map_err(tx("polling the wake event"))?;
        let sweep = std::mem::take(&mut self.sweep);
        for _ in 0..=n {
            let i = self.cursor;
            if self.ready[i] || sweep {
                if let Some(s) = self.cmd_subs[i]
                    .receive()
                    .map_err(tx("receiving commands"))?
                {
                    // read this channel first again, it may hold more; a sweep cut short
                    // goes on at the next call
                    self.ready[i] = true;
                    self.sweep = sweep;
                    return Ok(Some((i, s.payload().0)));
                }
                self.ready[i] = false;
            }
            self.cursor = (i + 1) % (n + 1);
        }
        Ok(None)
    }

    fn wait(&mut self, deadline: Instant) -> Result<(), LinkError> {
        let ready = &mut self.ready;
        let woken = wait_on(&self.node, &self.listener, self.mode, deadline, |id| {
            if let Some(r) = ready.get_mut(id) {
                *r = true;
            }
        })?;
        if !woken {
            self.sweep = true;
        }
        Ok(())
    }

    fn peer(&mut self, peer: Peer) -> PeerView {
        self.nodes.view(peer)
    }
}
