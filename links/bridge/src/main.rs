//! `swarm-bridge GRAPH --host NAME`: one per host of a swarm that spans hosts. It relays
//! over Zenoh exactly the channels whose edges cross hosts (`wire::remote::routes`), says
//! hello with its build and graph file's hash, and tells this host's processes which
//! remote processes run (Zenoh liveliness for the host, a status every 50 ms for its
//! members). The shared-memory side is `link_iceoryx2::relay`, and what to do about what
//! the other hosts say (accept or refuse a host, a host lost or back, what to tell this
//! host's processes, whether to relay) is decided by `wire::hosts::OtherHosts`, where it
//! is unit-tested; this file only wires both to a Zenoh session and carries the
//! decisions out.

mod ages;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use ages::Ages;
use anyhow::{bail, Context, Result};
use clap::Parser;
use link_iceoryx2::latch::{VIEW_ALIVE, VIEW_GONE, VIEW_UNKNOWN};
use link_iceoryx2::relay::{IoxRelay, Waker};
use swarm_shell::init_logging;
use topology::{Deployment, Swarm};
use wire::hosts::{
    dialled, host_in, Data, HelloVerdict, LatchWrite, Liveliness, OtherHosts, RunOver,
};
use wire::link::{LinkError, PeerView};
use wire::remote::{self, Route, STATUS_EVERY};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Wait;

#[derive(Parser)]
#[command(
    version,
    about = "Relays a swarm's cross-host channels over Zenoh (one per host)"
)]
struct Cli {
    /// the graph file: the same file on every host
    graph: PathBuf,
    /// this host's name, one of the file's [[host]] tables
    #[arg(long)]
    host: String,
    /// log to this file instead of stderr
    #[arg(long)]
    log: Option<PathBuf>,
    /// write the bridge's figures (messages relayed and refused, age of remote data) here
    /// at exit, as JSON
    #[arg(long)]
    report: Option<PathBuf>,
    /// the swarm flies in real time (as plant-sim --realtime): messages to a host whose
    /// link is congested are dropped rather than waited for (the protocol takes the
    /// newest), so a cut link never stalls the others; lockstep (the default) loses none
    #[arg(long)]
    realtime: bool,
    /// on the plant's host, how long to wait for the plant to start, s
    #[arg(long, default_value_t = 60.0)]
    plant_wait: f64,
}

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

/// This host's Zenoh configuration: a peer that listens on its own endpoints and
/// connects to those of the hosts declared before it, with no scouting (the graph file
/// says who is where),
/// a short lease (a cut link is noticed within about 2 s; shorter, and a host starved of
/// CPU for a moment is taken for lost), and TLS with mutual authentication when the file
/// has `[tls]`.
fn zenoh_config(hosts: &Deployment, h: usize) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let json = |v: &serde_json::Value| v.to_string();
    let set = |c: &mut zenoh::Config, key: &str, v: serde_json::Value| {
        c.insert_json5(key, &json(&v))
            .map_err(|e| anyhow::anyhow!("zenoh config {key}: {e}"))
    };
    set(&mut c, "mode", "peer".into())?;
    set(
        &mut c,
        "listen/endpoints",
        serde_json::json!(hosts.hosts[h].endpoints),
    )?;
    // One side opens each pair's connection: the host declared later. When both dialled
    // each other, every pair had two TCP links in one Zenoh transport, and after a cut
    // link came back the old and the new links were torn down and opened in a race that
    // sometimes left a host receiving a peer's data but never its declarations (liveliness,
    // hello) again (seen in 2 of 3 cut-link runs on 2026-12-17).
    set(
        &mut c,
        "connect/endpoints",
        serde_json::json!(dialled(hosts, h)),
    )?;
    // keep trying: hosts start in any order, and a cut link must come back by itself
    set(&mut c, "connect/timeout_ms", serde_json::json!(-1))?;
    set(&mut c, "connect/exit_on_failure", false.into())?;
    set(&mut c, "listen/exit_on_failure", true.into())?;
    set(
        &mut c,
        "connect/retry",
        serde_json::json!({"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}),
    )?;
    set(&mut c, "scouting/multicast/enabled", false.into())?;
    set(&mut c, "scouting/gossip/enabled", false.into())?;
    set(
        &mut c,
        "timestamping/enabled",
        serde_json::json!({"peer": true, "router": true, "client": true}),
    )?;
    set(
        &mut c,
        "transport/link/tx/lease",
        serde_json::json!(LEASE_MS),
    )?;
    set(&mut c, "transport/link/tx/keep_alive", serde_json::json!(4))?;
    // a link whose queue stays full for a lease (a cut cable) is closed, so that a
    // lockstep put to it does not hold up the other hosts for Zenoh's default 5 s; a
    // real-time put waits at most 100 µs before it drops
    set(
        &mut c,
        "transport/link/tx/queue/congestion_control",
        serde_json::json!({"block": {"wait_before_close": LEASE_MS * 1000}, "drop": {"wait_before_drop": 100, "max_wait_before_drop_fragments": 50000}}),
    )?;
    if let Some(dir) = &hosts.tls_dir {
        let name = &hosts.hosts[h].name;
        let file = |f: String| -> Result<String> {
            let p = dir.join(&f);
            if !p.is_file() {
                bail!(
                    "{} is missing: make the certificates with scripts/certs.sh GRAPH (it writes {}/ca.pem, <host>.pem and <host>.key) and copy ca.pem, {name}.pem and {name}.key to this host",
                    p.display(),
                    dir.display()
                );
            }
            Ok(p.display().to_string())
        };
        let (ca, cert, key) = (
            file("ca.pem".into())?,
            file(format!("{name}.pem"))?,
            file(format!("{name}.key"))?,
        );
        set(
            &mut c,
            "transport/link/tls",
            serde_json::json!({
                "root_ca_certificate": ca,
                "listen_private_key": key,
                "listen_certificate": cert,
                "connect_private_key": key,
                "connect_certificate": cert,
                "enable_mtls": true,
                "verify_name_on_connect": true,
            }),
        )?;
        set(
            &mut c,
            "transport/link/protocols",
            serde_json::json!(["tls"]),
        )?;
    } else {
        set(
            &mut c,
            "transport/link/protocols",
            serde_json::json!(["tcp"]),
        )?;
    }
    Ok(c)
}

/// Zenoh's lease of a link, ms: a host whose bridge is silent this long is lost.
const LEASE_MS: u64 = 2000;

/// A pass of the bridge's loop that takes longer is logged: it holds up the swarm.
const SLOW: Duration = Duration::from_millis(100);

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

fn main() -> std::process::ExitCode {
    // SIGPIPE stays ignored, unlike the other binaries: Zenoh writes to sockets whose
    // peer may have gone (a host that ended or was cut), and the default SIGPIPE would
    // kill the bridge silently instead of letting Zenoh see EPIPE.
    topology::process::main("swarm-bridge", topology::process::Sigpipe::Ignored, || {
        let cli = Cli::parse();
        init_logging(cli.log.as_deref()).context("opening the log file")?;
        let swarm = Swarm::load(&cli.graph).map_err(|e| anyhow::anyhow!("{e}"))?;
        let Some(hosts) = swarm.hosts.clone() else {
            bail!(
                "{} declares no [[host]]: a swarm on one host needs no bridge",
                cli.graph.display()
            );
        };
        let Some(h) = hosts.find(&cli.host) else {
            bail!(
                "--host {:?} is not a host of {}: use one of {}",
                cli.host,
                cli.graph.display(),
                hosts.names()
            );
        };
        run(&cli, &swarm, &hosts, h)
    })
}

fn run(cli: &Cli, swarm: &Swarm, hosts: &Deployment, h: usize) -> Result<()> {
    let name = &swarm.name;
    let routes = remote::routes(swarm, hosts, h);
    let plant_here = hosts.plant == h;
    let config = link_iceoryx2::config(name)?;
    let node = link_iceoryx2::node(&config, link_iceoryx2::BRIDGE_NODE)?;
    let mut relay = IoxRelay::open(
        node,
        config.clone(),
        swarm,
        &routes,
        plant_here,
        Duration::from_secs_f64(cli.plant_wait),
    )?;
    let waker: Waker = relay.waker();
    let session = zenoh::open(zenoh_config(hosts, h)?)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the Zenoh session of host {}: {e}", cli.host))?;
    let (tx, rx) = mpsc::channel::<Event>();
    let key = |rest: &str| remote::key(name, rest);

    let realtime = cli.realtime || swarm.mode == topology::Mode::Realtime;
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
    let sw = name.clone();
    let (t, w) = (tx.clone(), waker.clone());
    let _hellos = session
        .declare_subscriber(key("bridge/*/hello"))
        .callback(move |s| {
            if let Some(host) = host_in(s.key_expr().as_str(), &sw) {
                let _ = t.send(Event::Hello(host, s.payload().to_bytes().into_owned()));
                w.wake();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("hello subscriber: {e}"))?;
    let sw = name.clone();
    let (t, w) = (tx.clone(), waker.clone());
    let _statuses = session
        .declare_subscriber(key("bridge/*/status"))
        .callback(move |s| {
            if let Some(host) = host_in(s.key_expr().as_str(), &sw) {
                let _ = t.send(Event::Status(host, s.payload().to_bytes().into_owned()));
                w.wake();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("status subscriber: {e}"))?;
    let sw = name.clone();
    let (t, w) = (tx.clone(), waker.clone());
    let _liveliness = session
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
    let _token = session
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

    // what this bridge knows of the other hosts, and its decisions on what it hears
    let mut others = OtherHosts::new(swarm, hosts, h, &imports);
    let hello_bytes = others.ours().to_bytes();
    let mut figures = Figures {
        sent: HashMap::new(),
        received: HashMap::new(),
        refused: HashMap::new(),
        age: (0..hosts.hosts.len()).map(|_| Ages::new()).collect(),
    };
    let export_names: Vec<String> = relay.exports().map(Route::service).collect();
    let mut over = RunOver::new(plant_here);
    tracing::info!(
        "bridge of host {} (swarm {name}): exports {:?}, imports {:?}",
        cli.host,
        export_names,
        imports.iter().map(Route::service).collect::<Vec<_>>()
    );
    let mut next_status = Instant::now();
    loop {
        match relay.wait(next_status) {
            Ok(()) => {}
            Err(LinkError::Interrupted) => {
                tracing::info!("termination requested");
                break;
            }
            Err(e) => return Err(e.into()),
        }
        let woke = Instant::now();
        let mut failed: Option<anyhow::Error> = None;
        // nothing is relayed until every host has said hello (OtherHosts::relaying says why)
        let ready = others.relaying();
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
                    .put(key(&export_names[idx]), bytes.to_vec())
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
        while let Ok(ev) = rx.try_recv() {
            match ev {
                Event::Data(idx, bytes, age) => {
                    let service = imports[idx].service();
                    if others.data(idx) == Data::Early {
                        continue;
                    }
                    let from = others.source(idx);
                    match relay.import(idx, &bytes)? {
                        Ok(_) => {
                            *figures.received.entry(service).or_default() += 1;
                            if let Some(a) = age {
                                figures.age[from].record(a);
                            }
                        }
                        Err(why) => {
                            tracing::warn!("refused from host {}: {why}", hosts.hosts[from].name);
                            *figures.refused.entry(service).or_default() += 1;
                        }
                    }
                }
                Event::Hello(host, bytes) => match others.hello(&host, &bytes) {
                    HelloVerdict::Stranger => tracing::warn!(
                        "hello from host {host:?}, which {} does not declare",
                        cli.graph.display()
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
                },
                Event::Status(host, bytes) => write_latch(&relay, &others.status(&host, &bytes)),
                Event::Liveliness(host, up) => match others.liveliness(&host, up) {
                    Liveliness::Unchanged => {}
                    Liveliness::Connected => tracing::info!("host {host} is connected"),
                    Liveliness::Lost(writes) => {
                        tracing::warn!("host {host} is lost (its Zenoh session is gone)");
                        write_latch(&relay, &writes);
                    }
                },
            }
        }
        let now = Instant::now();
        if now - woke > SLOW {
            tracing::warn!(
                "relaying took {:.1} ms (drain and imports)",
                (now - woke).as_secs_f64() * 1e3
            );
        }
        if now >= next_status {
            let local = relay.local_view()?;
            if now.elapsed() > SLOW {
                tracing::warn!(
                    "reading the node list took {:.1} ms",
                    now.elapsed().as_secs_f64() * 1e3
                );
            }
            let _ = hello_pub.put(hello_bytes.clone()).wait();
            let _ = status_pub
                .put(remote::status_to_bytes(&local.members, local.plant))
                .wait();
            next_status = now + STATUS_EVERY;
            for (x, ages) in figures.age.iter().enumerate() {
                if x != h && !ages.is_empty() {
                    relay.set_host_age(x, ages.latch());
                }
            }
            // this host's processes' last messages were drained above
            if over.local(!local.members.is_empty(), local.plant, now) {
                tracing::info!("the run is over: this host's processes are gone");
                break;
            }
        }
    }
    let hosts_json: Vec<serde_json::Value> = hosts
        .hosts
        .iter()
        .enumerate()
        .filter(|(x, _)| *x != h)
        .map(|(x, o)| {
            serde_json::json!({
                "name": o.name,
                "members": hosts.members_of(x),
                "remote_age_ms": figures.age[x].percentiles_ms(),
                "lost": others.host(x).lost,
                "refused_hello": others.host(x).refused_hello,
            })
        })
        .collect();
    let report = serde_json::json!({
        "host": cli.host,
        "sent": figures.sent,
        "received": figures.received,
        "refused": figures.refused,
        "early": others.early(),
        "from": hosts_json,
    });
    for (x, ages) in figures.age.iter().enumerate() {
        if ages.clamped() > 0 {
            tracing::warn!(
                "{} age(s) of host {}'s data were past the histogram's range and count as its largest value",
                ages.clamped(),
                hosts.hosts[x].name
            );
        }
    }
    tracing::info!("bridge figures: {report}");
    if let Some(path) = &cli.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    drop(subscribers);
    let _ = session.close().wait();
    Ok(())
}
