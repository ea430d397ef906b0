//! The bridge's side of a host's shared memory: it stands in, on this host, for every
//! process that runs on another. It subscribes to the services whose readers are remote
//! ([`Routes::exports`]) and publishes, in the remote writers' place, the services whose
//! writers are remote ([`Routes::imports`]), ringing the local receivers as those writers
//! would have. Local senders ring the bridge's own latch slot when a message is for a
//! remote receiver, so the bridge sleeps like every other process of the swarm.
//!
//! What comes in from another host is checked before it reaches shared memory: its
//! length, its layout version and that its sender is the one the channel belongs to.

use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2_bb_posix::signal::SignalHandler;
use topology::Swarm;
use wire::link::LinkError;
use wire::member_name;
use wire::msg::{plant_id, CommandMsg, NeighbourMsg, StateMsg, LAYOUT};
use wire::remote::{Route, Routes};

use crate::latch::{self, Latch};
use crate::link::{is_signal, send, sleep_on, tx, NodeList, Termination, WaitMode};
use crate::neighbour::{OutReader, OutWriter};
use crate::node::{alive_nodes, ice, IoxError, SwarmConfig, SwarmNode, PLANT_NODE};
use crate::service::{Keep, Pub, PubSub, Services, Sub, Svc, BUFFER, EPOCH_BYTES};

/// A local subscriber whose messages leave the host.
enum Export {
    State(Sub<StateMsg>),
    Cmd(Sub<CommandMsg>),
    /// parent j's channel, which follows j's process here
    Out(usize, Box<OutReader>),
    Epoch(Subscriber<Svc, [u8], ()>),
}

/// A local publisher, in a remote writer's place.
enum Import {
    /// to agent i
    State(usize, Pub<StateMsg>),
    /// from agent i to the plant
    Cmd(usize, Pub<CommandMsg>),
    /// from parent j to these local children
    Out(usize, Vec<usize>, Box<OutWriter>),
    Epoch(Publisher<Svc, [u8], ()>),
}

/// Why a message from another host was not passed on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    /// not the size of the channel's message
    #[error("{got} bytes where {service} carries {want}")]
    Size {
        /// the channel
        service: String,
        /// its message's size
        want: usize,
        /// what came
        got: usize,
    },
    /// another layout version
    #[error("layout {got} on {service}, this build speaks {LAYOUT}")]
    Layout {
        /// the channel
        service: String,
        /// what came
        got: u16,
    },
    /// a sender id that is not the channel's
    #[error("sender {got} on {service}, which only {want} writes")]
    Sender {
        /// the channel
        service: String,
        /// its writer
        want: u32,
        /// what came
        got: u32,
    },
    /// not valid UTF-8 JSON of a leader epoch
    #[error("a leader epoch that does not parse")]
    Epoch,
}

/// Reads a `T` from `bytes` when its size and layout are right.
fn decode<T: bytemuck::Pod>(
    bytes: &[u8],
    service: &str,
    layout: impl Fn(&T) -> u16,
) -> Result<T, Refused> {
    if bytes.len() != std::mem::size_of::<T>() {
        return Err(Refused::Size {
            service: service.to_string(),
            want: std::mem::size_of::<T>(),
            got: bytes.len(),
        });
    }
    let msg: T = bytemuck::pod_read_unaligned(bytes);
    if layout(&msg) != LAYOUT {
        return Err(Refused::Layout {
            service: service.to_string(),
            got: layout(&msg),
        });
    }
    Ok(msg)
}

fn sender_is(service: &str, want: u32, got: u32) -> Result<(), Refused> {
    if want == got {
        Ok(())
    } else {
        Err(Refused::Sender {
            service: service.to_string(),
            want,
            got,
        })
    }
}

/// Every waiting message of a fixed-size channel, as its wire bytes and whether it is a
/// signal (its `flags`).
fn drain_fixed<T: crate::payload::Named + std::fmt::Debug>(
    sub: &Sub<T>,
    what: &str,
    flags: impl Fn(&T) -> u16,
    mut out: impl FnMut(&[u8], bool),
) -> Result<(), LinkError> {
    while let Some(s) = sub.receive().map_err(|e| LinkError::Transport {
        what: format!("bridge receiving {what}"),
        detail: format!("{e:?}"),
    })? {
        let msg = &s.payload().0;
        out(bytemuck::bytes_of(msg), is_signal(flags(msg)));
    }
    Ok(())
}

/// A subscriber of `service` that keeps `buffer` samples, the service kept open in `keep`
/// for as long as the bridge runs; `what` names the port in an error.
fn subscribe<T: IceoryxSend + std::fmt::Debug + ?Sized + 'static>(
    service: PubSub<T>,
    buffer: usize,
    what: String,
    keep: &mut Vec<Keep>,
) -> Result<Subscriber<Svc, T, ()>, IoxError> {
    let sub = service
        .subscriber_builder()
        .buffer_size(buffer)
        .create()
        .map_err(ice(what))?;
    keep.push(Box::new(service));
    Ok(sub)
}

/// A handle that wakes the bridge from another thread (a Zenoh callback).
#[derive(Clone)]
pub struct Waker {
    latch: Arc<Latch>,
    slot: usize,
}

impl Waker {
    /// Rings the bridge's slot.
    pub fn wake(&self) {
        self.latch.ring(self.slot);
    }
}

/// Which of this host's processes run, as its node list says: member ids, and whether the
/// plant does.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct LocalView {
    /// ids of the members whose processes run here
    pub members: Vec<usize>,
    /// the plant's process runs here
    pub plant: bool,
}

/// The bridge's iceoryx2 side.
pub struct IoxRelay {
    n: usize,
    swarm: String,
    _node: SwarmNode,
    config: SwarmConfig,
    /// the local writers of exported neighbour channels, by process
    nodes: NodeList,
    latch: Arc<Latch>,
    exports: Vec<(Route, Export)>,
    imports: Vec<(Route, Import)>,
    seen: u32,
    term: Termination,
    _keep: Vec<Keep>,
}

impl IoxRelay {
    /// Opens this host's ends of `routes`. On the plant's host the plant creates the
    /// latch and this waits for it (up to `latch_wait`); elsewhere the bridge creates it,
    /// as it is the plant's stand-in.
    pub fn open(
        node: SwarmNode,
        config: SwarmConfig,
        swarm: &Swarm,
        routes: &Routes,
        plant_here: bool,
        latch_wait: Duration,
    ) -> Result<Self, IoxError> {
        let n = swarm.n();
        let latch = if plant_here {
            let until = Instant::now() + latch_wait;
            loop {
                if let Some(l) = Latch::open(&swarm.name, n) {
                    break l;
                }
                if Instant::now() >= until || SignalHandler::termination_requested() {
                    return Err(IoxError::Iceoryx {
                        what: format!(
                            "waiting for the plant's latch {}",
                            latch::path(&swarm.name).display()
                        ),
                        detail: format!(
                            "no plant-sim of swarm {:?} started on this host within {latch_wait:?}",
                            swarm.name
                        ),
                    });
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        } else {
            Latch::create(&swarm.name, n).map_err(ice(format!(
                "creating the wake-up latch {}",
                latch::path(&swarm.name).display()
            )))?
        };
        let s = Services {
            node: &node,
            swarm: swarm.name.clone(),
            n,
        };
        let mut keep: Vec<Keep> = Vec::new();
        let mut exports = Vec::new();
        for r in &routes.exports {
            let what = format!("bridge subscriber {}", r.service());
            let e = match r {
                Route::State(i) => Export::State(subscribe(s.state(*i)?, BUFFER, what, &mut keep)?),
                Route::Cmd(i) => Export::Cmd(subscribe(s.cmd(*i)?, 2 * BUFFER, what, &mut keep)?),
                Route::Out { j, .. } => Export::Out(*j, Box::new(OutReader::new(*j))),
                Route::LeaderEpoch => {
                    Export::Epoch(subscribe(s.leader_epoch()?, BUFFER, what, &mut keep)?)
                }
            };
            exports.push((r.clone(), e));
        }
        let mut imports = Vec::new();
        for r in &routes.imports {
            let what = format!("bridge publisher {}", r.service());
            let p = match r {
                Route::State(i) => {
                    let f = s.state(*i)?;
                    let p = f.publisher_builder().create().map_err(ice(what))?;
                    keep.push(Box::new(f));
                    Import::State(*i, p)
                }
                Route::Cmd(i) => {
                    let f = s.cmd(*i)?;
                    let p = f.publisher_builder().create().map_err(ice(what))?;
                    keep.push(Box::new(f));
                    Import::Cmd(*i, p)
                }
                Route::Out { j, children } => {
                    Import::Out(*j, children.clone(), Box::new(OutWriter::open(&s, *j)?))
                }
                Route::LeaderEpoch => {
                    let f = s.leader_epoch()?;
                    let p = f
                        .publisher_builder()
                        .initial_max_slice_len(EPOCH_BYTES)
                        .allocation_strategy(AllocationStrategy::PowerOfTwo)
                        .create()
                        .map_err(ice(what))?;
                    keep.push(Box::new(f));
                    Import::Epoch(p)
                }
            };
            imports.push((r.clone(), p));
        }
        let latch = Arc::new(latch);
        // the bridge writes the channels of the remote parents here: their children follow it
        for r in &routes.imports {
            if let Route::Out { j, .. } = r {
                latch.set_writer(*j, std::process::id());
            }
        }
        let seen = latch.bell(latch::bridge_slot(n));
        Ok(Self {
            n,
            swarm: swarm.name.clone(),
            _node: node,
            nodes: NodeList::new(config.clone()),
            config,
            latch,
            exports,
            imports,
            seen,
            term: Termination::default(),
            _keep: keep,
        })
    }

    /// A handle that wakes [`IoxRelay::wait`] from another thread.
    pub fn waker(&self) -> Waker {
        Waker {
            latch: self.latch.clone(),
            slot: latch::bridge_slot(self.n),
        }
    }

    /// Sleeps until a local process rings the bridge (a message for another host), a
    /// [`Waker`] rings, `deadline`, or a termination request.
    pub fn wait(&mut self, deadline: Instant) -> Result<(), LinkError> {
        self.seen = sleep_on(
            &self.latch,
            latch::bridge_slot(self.n),
            self.seen,
            WaitMode::Blocking,
            deadline,
            &mut self.term,
        )?;
        Ok(())
    }

    /// Every message waiting to leave the host, as `(export index, bytes, signal)`, oldest
    /// first per channel (a neighbour channel holds only its newest). `signal` marks the
    /// messages sent once that a run cannot do without (hellos, heartbeats, stops, reports,
    /// leader epochs): a real-time bridge may drop a state or a neighbour message to a
    /// congested link (the next one replaces it) but must deliver these.
    pub fn drain(&mut self, mut out: impl FnMut(usize, &[u8], bool)) -> Result<(), LinkError> {
        let s = Services {
            node: &self._node,
            swarm: self.swarm.clone(),
            n: self.n,
        };
        for (idx, (_, e)) in self.exports.iter_mut().enumerate() {
            let mut out = |b: &[u8], signal: bool| out(idx, b, signal);
            match e {
                Export::State(sub) => drain_fixed(sub, "a state", |m| m.flags, out)?,
                Export::Cmd(sub) => drain_fixed(sub, "a command", |m| m.flags, out)?,
                Export::Out(j, reader) => {
                    // only the newest: a channel that holds one message, written by
                    // whichever process is member j here now
                    let mut m = reader.read();
                    // a restarted member says so in the latch; the node list confirms it
                    let w = self.latch.writer(*j) as i32;
                    let announced = m.is_none()
                        && w != 0
                        && reader.is_announcement_new(w)
                        && self.nodes.confirm(&member_name(*j), w);
                    if announced || (m.is_none() && reader.should_look()) {
                        let pid = if announced {
                            Some(w)
                        } else {
                            self.nodes.pid_of(&member_name(*j))
                        };
                        reader.follow_or_report(&s, pid);
                        m = reader.read();
                    }
                    if let Some(m) = m {
                        out(bytemuck::bytes_of(&m), is_signal(m.flags));
                    }
                }
                Export::Epoch(sub) => {
                    while let Some(s) = sub
                        .receive()
                        .map_err(tx("bridge receiving a leader epoch"))?
                    {
                        out(s.payload(), true);
                    }
                }
            }
        }
        Ok(())
    }

    /// The import routes, in the order of [`IoxRelay::import`]'s index.
    pub fn imports(&self) -> impl Iterator<Item = &Route> {
        self.imports.iter().map(|(r, _)| r)
    }

    /// The export routes, in the order of [`IoxRelay::drain`]'s index.
    pub fn exports(&self) -> impl Iterator<Item = &Route> {
        self.exports.iter().map(|(r, _)| r)
    }

    /// Publishes a message from another host on import `idx`, as its writer would have,
    /// and rings its receivers. Returns the message's tick (None for a leader epoch).
    pub fn import(
        &mut self,
        idx: usize,
        bytes: &[u8],
    ) -> Result<Result<Option<u64>, Refused>, LinkError> {
        let n = self.n;
        let (route, p) = &self.imports[idx];
        let service = route.service();
        let latch = &self.latch;
        let ring = |r: usize, k: u64, flags: u16| {
            if is_signal(flags) || latch.arrive(r, k) {
                latch.ring(r);
            }
        };
        match p {
            Import::State(i, publ) => {
                let m: StateMsg = match decode(bytes, &service, |m: &StateMsg| m.layout) {
                    Ok(m) => m,
                    Err(e) => return Ok(Err(e)),
                };
                if let Err(e) = sender_is(&service, plant_id(n), m.sender) {
                    return Ok(Err(e));
                }
                send(publ, &m, "bridge publishing a state")?;
                latch.ring(*i);
                Ok(Ok(Some(m.tick)))
            }
            Import::Cmd(i, publ) => {
                let m: CommandMsg = match decode(bytes, &service, |m: &CommandMsg| m.layout) {
                    Ok(m) => m,
                    Err(e) => return Ok(Err(e)),
                };
                if let Err(e) = sender_is(&service, *i as u32, m.sender) {
                    return Ok(Err(e));
                }
                send(publ, &m, "bridge publishing a command")?;
                ring(n + 1, m.tick, m.flags);
                Ok(Ok(Some(m.tick)))
            }
            Import::Out(j, children, publ) => {
                let m: NeighbourMsg = match decode(bytes, &service, |m: &NeighbourMsg| m.layout) {
                    Ok(m) => m,
                    Err(e) => return Ok(Err(e)),
                };
                if let Err(e) = sender_is(&service, *j as u32, m.sender) {
                    return Ok(Err(e));
                }
                publ.write(&m);
                for &c in children {
                    ring(c, m.tick, m.flags);
                }
                Ok(Ok(Some(m.tick)))
            }
            Import::Epoch(publ) => {
                if wire::msg::LeaderEpoch::from_bytes(bytes).is_none() {
                    return Ok(Err(Refused::Epoch));
                }
                let sample = publ
                    .loan_slice_uninit(bytes.len())
                    .map_err(tx("bridge loaning a leader-epoch sample"))?;
                sample
                    .write_from_slice(bytes)
                    .send()
                    .map_err(tx("bridge publishing a leader epoch"))?;
                latch.ring(0);
                Ok(Ok(None))
            }
        }
    }

    /// Which of this host's processes run (its node list).
    pub fn local_view(&self) -> Result<LocalView, IoxError> {
        let nodes = alive_nodes(&self.config)?;
        let mut v = LocalView::default();
        for (name, _) in nodes {
            if name == PLANT_NODE {
                v.plant = true;
            } else if let Some(id) = (0..=self.n).find(|&i| member_name(i) == name) {
                v.members.push(id);
            }
        }
        v.members.sort_unstable();
        v.members.dedup();
        Ok(v)
    }

    /// Says what is known of a remote peer's process (member `0..=n`, the plant `n + 1`)
    /// to this host's processes.
    pub fn set_peer_view(&self, r: usize, view: u32) {
        self.latch.set_view(r, view);
    }

    /// Says whether host `h` is reachable, for the plant's record.
    pub fn set_host_view(&self, h: usize, view: u32) {
        self.latch.set_view(latch::host_slot(self.n, h), view);
    }

    /// Says how old host `h`'s data is on arrival here (p50, p99, max, µs).
    pub fn set_host_age(&self, h: usize, age: [u32; 3]) {
        self.latch.set_age(latch::host_slot(self.n, h), age);
    }
}
