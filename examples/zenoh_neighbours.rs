//! Reads a running multi-host swarm's neighbour messages over Zenoh, from outside it.
//!
//! ```text
//! cargo run --release -p swarm-examples --example zenoh_neighbours -- --connect tcp/10.31.0.1:7447 --swarm NAME --parent 1 [--count 100] [--timeout 60]
//! ```
//!
//! What it shows: between hosts the swarm is plain Zenoh (docs/multi-host.md "The wire
//! contract"). Each host's bridge publishes the channels whose edges cross hosts under
//! the key expression `formation/<swarm>/<service>` (`wire::remote::key`), the payload being
//! the message's bytes as they are in shared memory: for agent j's channel to its
//! children, `out/<j>`, a 72-byte little-endian `wire::msg::NeighbourMsg` (tick u64,
//! sender u32, flags u16, layout u16, `xbar_j` as 6 f64, `gamma_j` f64). This program
//! joins the swarm's Zenoh network as one more peer (no multicast scouting: it dials the
//! endpoint given, a host's `endpoints` in the graph file), subscribes to `out/<parent>`
//! and prints the first `--count` messages as JSON lines:
//!
//! ```text
//! {"key":"formation/NAME/out/1","tick":1234,"sender":1,"flags":0,"layout":1,"xbar":[...6],"gamma":1.0}
//! ```
//!
//! It is the Rust twin of tests/readers/zenoh_neighbours.py, which decodes the same bytes
//! with Python's `struct` from the documented layout alone. A bridge only publishes what
//! another host subscribes to, so pick a parent with a child on another host. Exits
//! non-zero when fewer than `--count` messages came within `--timeout` seconds.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use wire::msg::{NeighbourMsg, LAYOUT};
use zenoh::Wait;

/// A flag's seconds: finite, 0 to a day (`inf` or `1e20` is an error, not a panic in
/// `Duration::from_secs_f64`).
fn seconds(flag: &str, s: &str) -> Result<f64> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && (0.0..=86_400.0).contains(&x) => Ok(x),
        _ => bail!("{flag} {s:?}: give seconds from 0 to 86400, such as 30"),
    }
}

fn main() -> Result<()> {
    let (mut connect, mut swarm, mut parent) = (None, None, None);
    let (mut count, mut timeout) = (100usize, 60.0);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().with_context(|| format!("{name} needs a value"));
        match a.as_str() {
            "--connect" => connect = Some(value("--connect")?),
            "--swarm" => swarm = Some(value("--swarm")?),
            "--parent" => parent = Some(value("--parent")?.parse::<usize>()?),
            "--count" => count = value("--count")?.parse()?,
            "--timeout" => timeout = seconds("--timeout", &value("--timeout")?)?,
            s => bail!("unknown argument {s}"),
        }
    }
    let usage = "usage: zenoh_neighbours --connect ENDPOINT --swarm NAME --parent J [--count N] [--timeout S]";
    let (connect, swarm, parent) = match (connect, swarm, parent) {
        (Some(c), Some(s), Some(p)) => (c, s, p),
        _ => bail!(usage),
    };

    // a peer that dials the host's endpoint, for as long as it takes, and scouts nobody
    let mut config = zenoh::Config::default();
    let endpoints = serde_json::json!([connect]).to_string();
    for (key, value) in [
        ("mode", r#""peer""#),
        ("connect/endpoints", endpoints.as_str()),
        ("connect/timeout_ms", "-1"),
        ("scouting/multicast/enabled", "false"),
    ] {
        config
            .insert_json5(key, value)
            .map_err(|e| anyhow!("zenoh config {key}: {e}"))?;
    }
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow!("opening a Zenoh session to {connect}: {e}"))?;
    let key = wire::remote::key(&swarm, &format!("out/{parent}"));
    let subscriber = session
        .declare_subscriber(key.as_str())
        .wait()
        .map_err(|e| anyhow!("subscribing to {key}: {e}"))?;
    eprintln!("subscribed to {key}");

    let deadline = Instant::now() + Duration::from_secs_f64(timeout);
    let (mut got, mut refused) = (0, Vec::new());
    while got < count {
        let Some(sample) = subscriber
            .recv_deadline(deadline)
            .map_err(|e| anyhow!("receiving on {key}: {e}"))?
        else {
            break;
        };
        let bytes = sample.payload().to_bytes();
        if bytes.len() != std::mem::size_of::<NeighbourMsg>() {
            refused.push(format!("{} bytes", bytes.len()));
            continue;
        }
        // the payload is the message's bytes: read them as the message, unaligned
        let m: NeighbourMsg = bytemuck::pod_read_unaligned(&bytes);
        if m.layout != LAYOUT {
            refused.push(format!("layout {}", m.layout));
            continue;
        }
        let line = serde_json::json!({
            "key": sample.key_expr().as_str(),
            "tick": m.tick,
            "sender": m.sender,
            "flags": m.flags,
            "layout": m.layout,
            "xbar": m.xbar,
            "gamma": m.gamma,
        });
        println!("{line}");
        got += 1;
    }
    drop(subscriber);
    let _ = session.close().wait();
    if !refused.is_empty() {
        eprintln!("refused: {:?}", &refused[..refused.len().min(5)]);
    }
    if got < count {
        bail!("only {got} of {count} messages in {timeout} s");
    }
    Ok(())
}
