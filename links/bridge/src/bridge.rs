//! The bridge's event loop as a value, one method per step, the shape of `PlantLoop` in
//! plant-sim: [`Bridge::open`] (the iceoryx2 relay, the Zenoh session and every
//! declaration on it), then per pass [`Bridge::step`] (wait; [`export`](Bridge::export)
//! what this host's processes wrote for other hosts; [`import`](Bridge::import) what
//! Zenoh's callbacks handed over: data, hellos, statuses, liveliness; and every
//! `STATUS_EVERY` the [`heartbeat`](Bridge::heartbeat) and the end-of-run check), and at
//! the end [`Bridge::finish`] (the report, the session closed). A field lives here when
//! more than one step reads it.

use std::collections::HashMap;
use std::ops::ControlFlow;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result};
use link_iceoryx2::latch::{VIEW_ALIVE, VIEW_GONE, VIEW_UNKNOWN};
use link_iceoryx2::relay::{IoxRelay, LocalView, Waker};
use topology::{Deployment, Swarm};
use wire::hosts::{host_in, Data, HelloVerdict, LatchWrite, Liveliness, OtherHosts, RunOver};
use wire::link::{LinkError, PeerView};
use wire::remote::{self, Route, STATUS_EVERY};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use crate::ages::Ages;
use crate::{zenoh_config, Cli};

/// A pass of the bridge's loop that takes longer is logged: it holds up the swarm.
const SLOW: Duration = Duration::from_millis(100);

/// What Zenoh's callbacks hand the bridge's one thread.
enum Event {
    /// a message on import `idx`, with the age its sender's timestamp gives, µs
    Data(usize, Vec<u8>, Option<u64>),
    /// a bridge's hello
    Hello(String, Vec<u8>),
    /// a bridge's status
    Status(String, Vec<u8>),
    /// a bridge's liveliness token came (true) or went (false)
    Liveliness(String, bool),
}

/// Age of a sample from its Zenoh timestamp (the sender's clock), µs.
fn age_us(sample: &zenoh::sample::Sample) -> Option<u64> {
    let ts = sample.timestamp()?;
    let sent = ts.get_time().to_system_time();
    SystemTime::now()
        .duration_since(sent)
        .ok()
        .map(|d| d.as_micros() as u64)
}

/// What the bridge counts.
struct Figures {
    sent: HashMap<String, u64>,
    received: HashMap<String, u64>,
    refused: HashMap<String, u64>,
    /// by source host: age of its data on arrival here, µs
    age: Vec<Ages>,
}

/// The latch's value for a view (`link_iceoryx2::latch`).
fn latch_view(v: PeerView) -> u32 {
    match v {
        PeerView::Alive => VIEW_ALIVE,
        PeerView::Gone => VIEW_GONE,
        PeerView::Unknown => VIEW_UNKNOWN,
    }
}

/// Carries out the writes [`OtherHosts`] decided on.
fn write_latch(relay: &IoxRelay, writes: &[LatchWrite]) {
    for w in writes {
        match *w {
            LatchWrite::Peer(r, v) => relay.set_peer_view(r, latch_view(v)),
            LatchWrite::Host(x, v) => relay.set_host_view(x, latch_view(v)),
        }
    }
}

/// A subscriber to the other bridges' `bridge/*/{what}` (hello or status), whose samples
/// reach the loop as `event(host, bytes)`: the two differ only in the key and the event.
fn bridge_subscriber(
    session: &Session,
    name: &str,
    what: &str,
    event: fn(String, Vec<u8>) -> Event,
    tx: &mpsc::Sender<Event>,
    waker: &Waker,
) -> Result<Subscriber<()>> {
    let sw = name.to_owned();
    let (t, w) = (tx.clone(), waker.clone());
    session
        .declare_subscriber(remote::key(name, &format!("bridge/*/{what}")))
        .callback(move |s| {
            if let Some(host) = host_in(s.key_expr().as_str(), &sw) {
                let _ = t.send(event(host, s.payload().to_bytes().into_owned()));
                w.wake();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{what} subscriber: {e}"))
}

/// One host's bridge while it runs.
///
/// The fields are dropped in the order they are declared, which is the reverse of the
/// order they were made in (as a function's locals were before this was a type): the
/// Zenoh declarations, then the session, then the relay.
pub(crate) struct Bridge<'a> {
    cli: &'a Cli,
    hosts: &'a Deployment,
    /// this host's index in `hosts`
    h: usize,
    /// the swarm's name, the first part of every key
    name: &'a str,
    /// the swarm flies in real time: exports drop to a congested link, signals excepted
    realtime: bool,
    /// when the next hello and status are due
    next_status: Instant,
    /// whether this host's processes are gone, so that the run is over here
    over: RunOver,
    /// `relay.exports()`'s services, by export index
    export_names: Vec<String>,
    figures: Figures,
    /// our hello, the same every time
    hello_bytes: Vec<u8>,
    /// what this bridge knows of the other hosts, and its decisions on what it hears
    others: OtherHosts,
    status_pub: Publisher<'static>,
    hello_pub: Publisher<'static>,
    _token: LivelinessToken,
    _liveliness: Subscriber<()>,
    _statuses: Subscriber<()>,
    _hellos: Subscriber<()>,
    /// `relay.imports()`, by import index (as `Event::Data` names them)
    imports: Vec<Route>,
    /// by import index
    subscribers: Vec<Subscriber<()>>,
    /// by export index
    publishers: Vec<Publisher<'static>>,
    rx: mpsc::Receiver<Event>,
    session: Session,
    relay: IoxRelay,
}

impl<'a> Bridge<'a> {
    /// Opens the relay of host `h`'s cross-host channels (on the plant's host, waiting for
    /// the plant up to `--plant-wait`), then the Zenoh session, a publisher per export, a
    /// subscriber per import, the other bridges' hellos, statuses and liveliness, and this
    /// bridge's own token, hello and status.
    pub(crate) fn open(
        cli: &'a Cli,
        swarm: &'a Swarm,
        hosts: &'a Deployment,
        h: usize,
    ) -> Result<Self> {
        let name = &swarm.name;
        let routes = remote::routes(swarm, hosts, h);
        let plant_here = hosts.plant == h;
        let config = link_iceoryx2::config(name)?;
        let node = link_iceoryx2::node(&config, link_iceoryx2::BRIDGE_NODE)?;
        let relay = IoxRelay::open(
            node,
            config.clone(),
            swarm,
            &routes,
            plant_here,
            cli.plant_wait,
        )?;
        let waker: Waker = relay.waker();
        let session = zenoh::open(zenoh_config(hosts, h)?)
            .wait()
            .map_err(|e| anyhow::anyhow!("opening the Zenoh session of host {}: {e}", cli.host))?;
        let (tx, rx) = mpsc::channel::<Event>();
        let key = |rest: &str| remote::key(name, rest);

        let realtime = swarm.run_mode(cli.realtime) == topology::Mode::Realtime;
        let congestion = if realtime {
            CongestionControl::Drop
        } else {
            CongestionControl::Block
        };
        let mut publishers = Vec::new();
        for r in relay.exports() {
            let p = session
                .declare_publisher(key(&r.service()))
                .congestion_control(congestion)
                .express(true)
                .wait()
                .map_err(|e| anyhow::anyhow!("publisher {}: {e}", r.service()))?;
            publishers.push(p);
        }
        let mut subscribers = Vec::new();
        let imports: Vec<Route> = relay.imports().cloned().collect();
        for (idx, r) in imports.iter().enumerate() {
            let (tx, w) = (tx.clone(), waker.clone());
            let s = session
                .declare_subscriber(key(&r.service()))
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes().into_owned();
                    let _ = tx.send(Event::Data(idx, bytes, age_us(&sample)));
                    w.wake();
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("subscriber {}: {e}", r.service()))?;
            subscribers.push(s);
        }
        let hellos = bridge_subscriber(&session, name, "hello", Event::Hello, &tx, &waker)?;
        let statuses = bridge_subscriber(&session, name, "status", Event::Status, &tx, &waker)?;
        let sw = name.clone();
        let (t, w) = (tx.clone(), waker.clone());
        let liveliness = session
            .liveliness()
            .declare_subscriber(key("bridge/*"))
            .history(true)
            .callback(move |s| {
                if let Some(host) = host_in(s.key_expr().as_str(), &sw) {
                    let _ = t.send(Event::Liveliness(host, s.kind() == SampleKind::Put));
                    w.wake();
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("liveliness subscriber: {e}"))?;
        let token = session
            .liveliness()
            .declare_token(remote::liveliness_key(name, &cli.host))
            .wait()
            .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
        let hello_pub = session
            .declare_publisher(remote::hello_key(name, &cli.host))
            .wait()
            .map_err(|e| anyhow::anyhow!("hello publisher: {e}"))?;
        let status_pub = session
            .declare_publisher(remote::status_key(name, &cli.host))
            .wait()
            .map_err(|e| anyhow::anyhow!("status publisher: {e}"))?;
        drop(tx);

        let others = OtherHosts::new(swarm, hosts, h, &imports);
        let hello_bytes = others.ours().to_bytes();
        let figures = Figures {
            sent: HashMap::new(),
            received: HashMap::new(),
            refused: HashMap::new(),
            age: (0..hosts.hosts.len()).map(|_| Ages::new()).collect(),
        };
        let export_names: Vec<String> = relay.exports().map(Route::service).collect();
        let over = RunOver::new(plant_here);
        tracing::info!(
            "bridge of host {} (swarm {name}): exports {:?}, imports {:?}",
            cli.host,
            export_names,
            imports.iter().map(Route::service).collect::<Vec<_>>()
        );
        Ok(Self {
            cli,
            hosts,
            h,
            name,
            realtime,
            next_status: Instant::now(),
            over,
            export_names,
            figures,
            hello_bytes,
            others,
            status_pub,
            hello_pub,
            _token: token,
            _liveliness: liveliness,
            _statuses: statuses,
            _hellos: hellos,
            imports,
            subscribers,
            publishers,
            rx,
            session,
            relay,
        })
    }

    /// One pass of the loop: sleeps until a local process or a Zenoh callback rings, or
    /// the next status is due; relays both ways; says hello and status when due. Breaks
    /// on a termination request or when the run is over here.
    pub(crate) fn step(&mut self) -> Result<ControlFlow<()>> {
        match self.relay.wait(self.next_status) {
            Ok(()) => {}
            Err(LinkError::Interrupted) => {
                tracing::info!("termination requested");
                return Ok(ControlFlow::Break(()));
            }
            Err(e) => return Err(e.into()),
        }
        let woke = Instant::now();
        self.export()?;
        self.import()?;
        let now = Instant::now();
        if now - woke > SLOW {
            tracing::warn!(
                "relaying took {:.1} ms (drain and imports)",
                (now - woke).as_secs_f64() * 1e3
            );
        }
        if now >= self.next_status {
            let local = self.heartbeat(now)?;
            // this host's processes' last messages were drained above
            if self.over.local(!local.members.is_empty(), local.plant, now) {
                tracing::info!("the run is over: this host's processes are gone");
                return Ok(ControlFlow::Break(()));
            }
        }
        Ok(ControlFlow::Continue(()))
    }

    /// Publishes every message waiting to leave the host (drained and dropped while some
    /// host has not said hello); the first failed put ends the run, after the rest were
    /// tried.
    fn export(&mut self) -> Result<()> {
        let mut failed: Option<anyhow::Error> = None;
        // nothing is relayed until every host has said hello (OtherHosts::relaying says why)
        let ready = self.others.relaying();
        let (realtime, name) = (self.realtime, self.name);
        let Self {
            relay,
            figures,
            export_names,
            session,
            publishers,
            ..
        } = self;
        relay.drain(|idx, bytes, signal| {
            if !ready {
                return;
            }
            *figures.sent.entry(export_names[idx].clone()).or_default() += 1;
            let put = if signal && realtime {
                // a real-time publisher drops to a congested link, but a stop (or another
                // signal) is sent once: dropped, a remote member would wait for it until
                // its plant timeout. It waits, as in lockstep (at most a lease).
                session
                    .put(remote::key(name, &export_names[idx]), bytes.to_vec())
                    .congestion_control(CongestionControl::Block)
                    .express(true)
                    .wait()
            } else {
                publishers[idx].put(bytes.to_vec()).wait()
            };
            if let Err(e) = put {
                failed.get_or_insert(anyhow::anyhow!("publishing {}: {e}", export_names[idx]));
            }
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        Ok(())
    }

    /// Carries out everything Zenoh's callbacks handed over since the last pass, in the
    /// order it came.
    fn import(&mut self) -> Result<()> {
        while let Ok(ev) = self.rx.try_recv() {
            match ev {
                Event::Data(idx, bytes, age) => self.data(idx, &bytes, age)?,
                Event::Hello(host, bytes) => self.hello(&host, &bytes),
                Event::Status(host, bytes) => {
                    write_latch(&self.relay, &self.others.status(&host, &bytes))
                }
                Event::Liveliness(host, up) => self.liveliness(&host, up),
            }
        }
        Ok(())
    }

    /// A message from another host on import `idx`: published here unless it came before
    /// its host's hello, counted as received (with its age) or refused.
    fn data(&mut self, idx: usize, bytes: &[u8], age: Option<u64>) -> Result<()> {
        let service = self.imports[idx].service();
        if self.others.data(idx) == Data::Early {
            return Ok(());
        }
        let from = self.others.source(idx);
        match self.relay.import(idx, bytes)? {
            Ok(_) => {
                *self.figures.received.entry(service).or_default() += 1;
                if let Some(a) = age {
                    self.figures.age[from].record(a);
                }
            }
            Err(why) => {
                tracing::warn!("refused from host {}: {why}", self.hosts.hosts[from].name);
                *self.figures.refused.entry(service).or_default() += 1;
            }
        }
        Ok(())
    }

    /// Another bridge's hello: logged when it is a stranger's, the first accepted from its
    /// host, or a new refusal (also on stderr).
    fn hello(&mut self, host: &str, bytes: &[u8]) {
        match self.others.hello(host, bytes) {
            HelloVerdict::Stranger => tracing::warn!(
                "hello from host {host:?}, which {} does not declare",
                self.cli.graph.display()
            ),
            HelloVerdict::Own | HelloVerdict::Accepted { first: false } => {}
            HelloVerdict::Accepted { first: true } => {
                tracing::info!("host {host} said hello: same build, same graph file");
            }
            HelloVerdict::Refused { why, new } => {
                if new {
                    tracing::error!("refusing host {host}: {why}");
                    eprintln!("swarm-bridge: refusing host {host}: {why}");
                }
            }
        }
    }

    /// Another bridge's liveliness token came or went: logged, and a lost host's members
    /// marked in the latch.
    fn liveliness(&mut self, host: &str, up: bool) {
        match self.others.liveliness(host, up) {
            Liveliness::Unchanged => {}
            Liveliness::Connected => tracing::info!("host {host} is connected"),
            Liveliness::Lost(writes) => {
                tracing::warn!("host {host} is lost (its Zenoh session is gone)");
                write_latch(&self.relay, &writes);
            }
        }
    }

    /// Every `STATUS_EVERY` (`now`: the pass's clock after relaying, at or past the time
    /// due): reads which of this host's
    /// processes run, says hello and status to the other hosts, schedules the next, and
    /// gives the latch the age of each other host's data. Returns what it read.
    fn heartbeat(&mut self, now: Instant) -> Result<LocalView> {
        let local = self.relay.local_view()?;
        if now.elapsed() > SLOW {
            tracing::warn!(
                "reading the node list took {:.1} ms",
                now.elapsed().as_secs_f64() * 1e3
            );
        }
        let _ = self.hello_pub.put(self.hello_bytes.clone()).wait();
        let _ = self
            .status_pub
            .put(remote::status_to_bytes(&local.members, local.plant))
            .wait();
        self.next_status = now + STATUS_EVERY;
        for (x, ages) in self.figures.age.iter().enumerate() {
            if x != self.h && !ages.is_empty() {
                self.relay.set_host_age(x, ages.latch());
            }
        }
        Ok(local)
    }

    /// The bridge's figures as JSON: what it sent, received, refused and dropped as early,
    /// and per other host its members, the age of its data, whether it was lost and
    /// whether its hello was refused.
    fn report(&self) -> serde_json::Value {
        let (hosts, h) = (self.hosts, self.h);
        let hosts_json: Vec<serde_json::Value> = hosts
            .hosts
            .iter()
            .enumerate()
            .filter(|(x, _)| *x != h)
            .map(|(x, o)| {
                serde_json::json!({
                    "name": o.name,
                    "members": hosts.members_of(x),
                    "remote_age_ms": self.figures.age[x].percentiles_ms(),
                    "lost": self.others.host(x).lost,
                    "refused_hello": self.others.host(x).refused_hello,
                })
            })
            .collect();
        serde_json::json!({
            "host": self.cli.host,
            "sent": self.figures.sent,
            "received": self.figures.received,
            "refused": self.figures.refused,
            "early": self.others.early(),
            "from": hosts_json,
        })
    }

    /// The end of a run that ended well: logs the figures (and writes them to
    /// `--report`), then closes the session.
    pub(crate) fn finish(self) -> Result<()> {
        let report = self.report();
        for (x, ages) in self.figures.age.iter().enumerate() {
            if ages.clamped() > 0 {
                tracing::warn!(
                    "{} age(s) of host {}'s data were past the histogram's range and count as its largest value",
                    ages.clamped(),
                    self.hosts.hosts[x].name
                );
            }
        }
        tracing::info!("bridge figures: {report}");
        if let Some(path) = &self.cli.report {
            std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
                .with_context(|| format!("writing {}", path.display()))?;
        }
        drop(self.subscribers);
        let _ = self.session.close().wait();
        Ok(())
    }
}
