//! `swarm-bridge GRAPH --host NAME`: one per host of a swarm that spans hosts. It relays
//! over Zenoh exactly the channels whose edges cross hosts (`wire::remote::routes`), says
//! hello with its build and graph file's hash, and tells this host's processes which
//! remote processes run (Zenoh liveliness for the host, a status every 50 ms for its
//! members). The shared-memory side is `link_iceoryx2::relay`, and what to do about what
//! the other hosts say (accept or refuse a host, a host lost or back, what to tell this
//! host's processes, whether to relay) is decided by `wire::hosts::OtherHosts`, where it
//! is unit-tested; this crate only wires both to a Zenoh session and carries the
//! decisions out: this file the command line and the Zenoh configuration, `bridge.rs` the
//! event loop (`Bridge`: open, a step per pass, finish).

mod ages;
mod bridge;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use bridge::Bridge;
use clap::Parser;
use swarm_shell::{init_logging, startup_timeout};
use topology::{Deployment, Swarm};
use wire::hosts::dialled;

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
    #[arg(long, default_value = "60", value_parser = startup_timeout)]
    plant_wait: Duration,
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

/// One host's bridge, from its endpoints to its report ([`Bridge`] has the steps).
fn run(cli: &Cli, swarm: &Swarm, hosts: &Deployment, h: usize) -> Result<()> {
    let mut bridge = Bridge::open(cli, swarm, hosts, h)?;
    while bridge.step()?.is_continue() {}
    bridge.finish()
}
