//! `zenoh-hop`: the cross-host hop of scripts/bench-latency.sh (`one_hop.zenoh_veth`),
//! measured as the swarm's other hops are: half the round trip of a ping-pong of the
//! 72-byte neighbour message, here between two network namespaces over a veth pair, with
//! the bridge's Zenoh settings (peer to peer, TCP, express, blocking congestion control).
//! `--udp` measures a plain UDP ping-pong over the same veth as the baseline.
//!
//!   zenoh-hop pong --listen tcp/10.32.0.2:7447 [--udp 10.32.0.2:7448]
//!   zenoh-hop ping --connect tcp/10.32.0.2:7447 [--udp 10.32.0.2:7448] --count N
//!
//! `ping` prints one JSON object: `{"zenoh": {p50_ns, ...}, "udp": {...}}`.
//!
//! `iox-ping`/`iox-pong` are the same ping-pong over plain iceoryx2 services
//! (`bench/ping`, `bench/pong`, 72-byte payloads, the default iceoryx2 config), for a
//! tunnel between the two namespaces that nobody here wrote: iceoryx2's own
//! `iox2 link tunnel zenoh` (scripts/bench-iox2-tunnel.sh). Both ends busy-poll their
//! subscriber, and after every send they notify the event service `bench/wake`, which the
//! tunnel is told to wake on (`--listener bench/wake`): the tunnel's best case.
//!
//!   zenoh-hop iox-pong
//!   zenoh-hop iox-ping --count N

use std::net::UdpSocket;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
// the ping-pong's ends over iceoryx2 live in link-iceoryx2, the one crate that knows it
use link_iceoryx2::bench::PingEnd as IoxEnd;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

#[derive(Parser)]
#[command(about = "One hop between hosts: Zenoh (and UDP) ping-pong, half the round trip")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// The most round trips one run may ask for: more is a typo, and twice it must stay a
/// count the loops can make.
const MAX_COUNT: u64 = 100_000_000;

#[derive(Subcommand)]
enum Cmd {
    /// Echo every ping (run it on the other host first).
    Pong {
        /// the Zenoh endpoint to listen on
        #[arg(long)]
        listen: String,
        /// also echo UDP on this address
        #[arg(long)]
        udp: Option<String>,
    },
    /// Measure.
    Ping {
        /// the pong's Zenoh endpoint
        #[arg(long)]
        connect: String,
        /// also measure UDP against this address
        #[arg(long)]
        udp: Option<String>,
        /// round trips measured (after as many for warm-up), at most a hundred million
        #[arg(long, default_value_t = 20_000, value_parser = clap::value_parser!(u64).range(1..=MAX_COUNT))]
        count: u64,
    },
    /// Echo every iceoryx2 ping (bench/ping to bench/pong) until killed.
    IoxPong,
    /// Measure over iceoryx2 services that something else carries between hosts.
    IoxPing {
        /// round trips measured (after as many for warm-up), at most a hundred million
        #[arg(long, default_value_t = 20_000, value_parser = clap::value_parser!(u64).range(1..=MAX_COUNT))]
        count: u64,
        /// how long to wait for the first pong (the tunnel's discovery), s, at most a day
        #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u64).range(0..=86_400))]
        wait: u64,
    },
}

/// Bytes of a ping: a neighbour message's size, as the iceoryx2 ends take it.
const MSG: usize = link_iceoryx2::bench::PING_BYTES;

fn config(listen: Option<&str>, connect: Option<&str>) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: serde_json::Value| {
        c.insert_json5(k, &v.to_string())
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
    };
    set(&mut c, "mode", "peer".into())?;
    set(&mut c, "scouting/multicast/enabled", false.into())?;
    if let Some(l) = listen {
        set(&mut c, "listen/endpoints", serde_json::json!([l]))?;
    }
    if let Some(e) = connect {
        set(&mut c, "connect/endpoints", serde_json::json!([e]))?;
        set(&mut c, "connect/timeout_ms", serde_json::json!(-1))?;
    }
    Ok(c)
}

fn summary(h: &hdrhistogram::Histogram<u64>) -> serde_json::Value {
    serde_json::json!({
        "p50_ns": h.value_at_quantile(0.5),
        "p90_ns": h.value_at_quantile(0.9),
        "p99_ns": h.value_at_quantile(0.99),
        "p999_ns": h.value_at_quantile(0.999),
        "max_ns": h.max(),
        "samples": h.len(),
    })
}

fn main() -> std::process::ExitCode {
    // SIGPIPE stays ignored, as in the bridge: Zenoh must see EPIPE on a closed socket
    topology::process::main("zenoh-hop", topology::process::Sigpipe::Ignored, hop)
}

/// Runs the subcommand the command line names (the body of `main`).
fn hop() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Pong { listen, udp } => {
            if let Some(addr) = udp {
                let s = UdpSocket::bind(&addr).with_context(|| format!("binding {addr}"))?;
                std::thread::spawn(move || {
                    let mut b = [0u8; MSG];
                    while let Ok((n, from)) = s.recv_from(&mut b) {
                        let _ = s.send_to(&b[..n], from);
                    }
                });
            }
            let session = zenoh::open(config(Some(&listen), None)?)
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
            let publ = session
                .declare_publisher("bench/pong")
                .congestion_control(CongestionControl::Block)
                .express(true)
                .wait()
                .map_err(|e| anyhow::anyhow!("publisher: {e}"))?;
            let sub = session
                .declare_subscriber("bench/ping")
                .wait()
                .map_err(|e| anyhow::anyhow!("subscriber: {e}"))?;
            eprintln!("zenoh-hop: pong on {listen}");
            while let Ok(s) = sub.recv() {
                let _ = publ.put(s.payload().to_bytes().into_owned()).wait();
            }
            Ok(())
        }
        Cmd::Ping {
            connect,
            udp,
            count,
        } => {
            let mut out = serde_json::json!({});
            let session = zenoh::open(config(None, Some(&connect))?)
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
            let publ = session
                .declare_publisher("bench/ping")
                .congestion_control(CongestionControl::Block)
                .express(true)
                .wait()
                .map_err(|e| anyhow::anyhow!("publisher: {e}"))?;
            let (tx, rx) = mpsc::sync_channel::<()>(16);
            let _sub = session
                .declare_subscriber("bench/pong")
                .callback(move |_| {
                    let _ = tx.send(());
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("subscriber: {e}"))?;
            // until the pong answers: routes are declared asynchronously
            let up = Instant::now() + Duration::from_secs(30);
            loop {
                publ.put(vec![0u8; MSG])
                    .wait()
                    .map_err(|e| anyhow::anyhow!("put: {e}"))?;
                if rx.recv_timeout(Duration::from_millis(100)).is_ok() {
                    break;
                }
                anyhow::ensure!(Instant::now() < up, "no pong at {connect} within 30 s");
            }
            while rx.try_recv().is_ok() {}
            let mut h = hdrhistogram::Histogram::<u64>::new(3)?;
            for i in 0..2 * count {
                let msg = vec![(i % 251) as u8; MSG];
                let t0 = Instant::now();
                publ.put(msg)
                    .wait()
                    .map_err(|e| anyhow::anyhow!("put: {e}"))?;
                rx.recv_timeout(Duration::from_secs(5))
                    .context("a pong lost")?;
                if i >= count {
                    h.record((t0.elapsed().as_nanos() as u64 / 2).max(1))?;
                }
            }
            out["zenoh"] = summary(&h);
            if let Some(addr) = udp {
                let s = UdpSocket::bind("0.0.0.0:0")?;
                s.connect(&addr)?;
                s.set_read_timeout(Some(Duration::from_secs(5)))?;
                let mut b = [0u8; MSG];
                let mut h = hdrhistogram::Histogram::<u64>::new(3)?;
                for i in 0..2 * count {
                    let t0 = Instant::now();
                    s.send(&[0u8; MSG])?;
                    s.recv(&mut b).context("a UDP pong lost")?;
                    if i >= count {
                        h.record((t0.elapsed().as_nanos() as u64 / 2).max(1))?;
                    }
                }
                out["udp"] = summary(&h);
            }
            println!("{out}");
            Ok(())
        }
        Cmd::IoxPong => {
            let end = IoxEnd::open("bench/pong", "bench/ping")?;
            eprintln!("zenoh-hop: iceoryx2 pong on bench/ping");
            loop {
                let far = Instant::now() + Duration::from_secs(3600);
                if let Some(m) = end.receive(far)? {
                    end.send(m)?;
                }
            }
        }
        Cmd::IoxPing { count, wait } => {
            let end = IoxEnd::open("bench/ping", "bench/pong")?;
            // until the pong answers: the tunnel discovers services by itself
            let up = Instant::now() + Duration::from_secs(wait);
            loop {
                end.send([0u8; MSG])?;
                if end
                    .receive(Instant::now() + Duration::from_millis(100))?
                    .is_some()
                {
                    break;
                }
                anyhow::ensure!(Instant::now() < up, "no iceoryx2 pong within {wait} s");
            }
            // late answers to the warm-up pings
            while end
                .receive(Instant::now() + Duration::from_millis(200))?
                .is_some()
            {}
            let mut h = hdrhistogram::Histogram::<u64>::new(3)?;
            for i in 0..2 * count {
                let msg = [(i % 251) as u8; MSG];
                let t0 = Instant::now();
                end.send(msg)?;
                let back = end
                    .receive(t0 + Duration::from_secs(5))?
                    .context("a pong lost")?;
                anyhow::ensure!(back == msg, "a pong of another ping came back");
                if i >= count {
                    h.record((t0.elapsed().as_nanos() as u64 / 2).max(1))?;
                }
            }
            println!("{}", serde_json::json!({ "iceoryx2": summary(&h) }));
            Ok(())
        }
    }
}
