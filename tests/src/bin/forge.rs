//! A hostile process of the same user, for `tests/tests/hostile.rs`: it opens a running
//! swarm's own iceoryx2 services with the payload types of the wire contract (the type
//! names and byte layouts of `wire::msg`, as any outside program could) and
//!
//! - `try-all`: tries to publish on every service of the swarm whose publisher is alive
//!   (to write, on the neighbour channels, which are blackboards), and prints, per
//!   service, whether iceoryx2 let it (every service has one publisher or writer, the
//!   member it names, so it must not);
//! - `flood --as I`: takes the place of absent follower I (its node name, its command
//!   channel and a neighbour channel of its own, which I's children then read), says
//!   hello for it during its first second (the plant starts a swarm only when every
//!   member has joined) and publishes garbage at full rate for `--seconds`: NaN and
//!   infinite numbers, wrong and impossible senders, stale and far-future ticks, another
//!   layout.
//!
//! Not part of the swarm; never started by `swarm.sh`.

use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use clap::{Parser, Subcommand};
use iceoryx2::prelude::*;
use wire::msg::{CommandMsg, NeighbourMsg, StateMsg, MAX_INPUT, MAX_STATE};

#[derive(Parser)]
struct Cli {
    /// the swarm's name (`name` of its graph file)
    #[arg(long)]
    swarm: String,
    /// followers in the swarm
    #[arg(long)]
    n: usize,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Try to become a second publisher of every service.
    TryAll,
    /// Flood follower I's channels with garbage.
    Flood {
        #[arg(long = "as")]
        id: usize,
        #[arg(long, value_parser = swarm_tests::seconds_flag(0.0..=3600.0))]
        seconds: f64,
    },
}

/// The wire messages under the names the swarm's link gives them.
#[derive(Debug, Clone, Copy)]
#[repr(transparent)]
struct Command(CommandMsg);
#[derive(Debug, Clone, Copy)]
#[repr(transparent)]
struct Out(NeighbourMsg);
#[derive(Debug, Clone, Copy)]
#[repr(transparent)]
struct State(StateMsg);

// SAFETY: repr(transparent) over the wire's Pod messages; the names are the contract's.
unsafe impl ZeroCopySend for Command {
    unsafe fn type_name() -> &'static str {
        "formation::CommandMsg/v2"
    }
}
// SAFETY: as above.
unsafe impl ZeroCopySend for Out {
    unsafe fn type_name() -> &'static str {
        "formation::NeighbourMsg/v2"
    }
}
// SAFETY: as above.
unsafe impl ZeroCopySend for State {
    unsafe fn type_name() -> &'static str {
        "formation::StateMsg/v2"
    }
}

fn name(swarm: &str, rest: &str) -> Result<ServiceName> {
    ServiceName::new(&format!("formation/{swarm}/{rest}")).map_err(|e| anyhow::anyhow!("{e:?}"))
}

/// Whether a second publisher of `rest` could be created.
fn can_publish<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    swarm: &str,
    rest: &str,
) -> Result<String> {
    let svc = match node
        .service_builder(&name(swarm, rest)?)
        .publish_subscribe::<T>()
        .open()
    {
        Ok(s) => s,
        Err(e) => return Ok(format!("open refused: {e:?}")),
    };
    Ok(match svc.publisher_builder().create() {
        Ok(_) => "PUBLISHED".to_string(),
        Err(e) => format!("publisher refused: {e:?}"),
    })
}

/// Whether a second writer of the neighbour channel `rest` (a blackboard of one entry,
/// key 0) could be created.
fn can_write(node: &Node<ipc::Service>, swarm: &str, rest: &str) -> Result<String> {
    let svc = match node
        .service_builder(&name(swarm, rest)?)
        .blackboard_opener::<u64>()
        .open()
    {
        Ok(s) => s,
        Err(e) => return Ok(format!("open refused: {e:?}")),
    };
    Ok(match svc.writer_builder().create() {
        Ok(w) => match w.entry::<Out>(&0) {
            Ok(_) => "PUBLISHED".to_string(),
            Err(e) => format!("entry refused: {e:?}"),
        },
        Err(e) => format!("writer refused: {e:?}"),
    })
}

/// The garbage of round `r`: each a message no receiver may take.
fn garbage_command(id: usize, n: usize, r: u64) -> CommandMsg {
    let mut c = CommandMsg::new(id, 1, [3.0; MAX_INPUT], 1.0, None);
    match r % 6 {
        0 => c.u = [f64::NAN; MAX_INPUT],
        1 => c.u[0] = f64::INFINITY,
        // a command for follower 1 on follower I's channel: would move vehicle 1
        2 => c.sender = 1,
        3 => c.sender = (n + 7) as u32,
        4 => c.tick = u64::MAX / 2,
        _ => c.layout = 99,
    }
    c
}

fn garbage_neighbour(id: usize, n: usize, r: u64) -> NeighbourMsg {
    let mut m = NeighbourMsg::new(id, 1, [0.0; MAX_STATE], 1.0);
    match r % 5 {
        0 => m.xbar = [f64::NAN; MAX_STATE],
        1 => m.gamma = f64::NEG_INFINITY,
        2 => m.sender = 0, // the leader's id on a follower's channel
        3 => m.sender = (n + 3) as u32,
        _ => m.tick = u64::MAX / 2,
    }
    m
}

/// `f` until it succeeds, for up to 30 s.
fn retry<T>(mut f: impl FnMut() -> Result<T>) -> Result<T> {
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if Instant::now() > until => return Err(e),
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let config = link_iceoryx2::config(&cli.swarm)?;
    // flooding, it takes the absent follower's name too: a child reads the neighbour
    // channel of whichever process its parent's node names
    let me = match &cli.cmd {
        Cmd::Flood { id, .. } => wire::member_name(*id),
        Cmd::TryAll => "forger".to_string(),
    };
    let node = NodeBuilder::new()
        .name(&NodeName::new(&me).map_err(|e| anyhow::anyhow!("{e:?}"))?)
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("node: {e:?}"))?;
    match cli.cmd {
        Cmd::TryAll => {
            let nodes = link_iceoryx2::alive_nodes(&config)?;
            for i in 0..=cli.n {
                let writer = nodes.iter().find(|(n, _)| *n == wire::member_name(i));
                println!(
                    "cmd/{i}: {}",
                    can_publish::<Command>(&node, &cli.swarm, &format!("cmd/{i}"))?
                );
                // the neighbour channel of the process that writes it now
                let out = match writer {
                    Some((_, pid)) => can_write(&node, &cli.swarm, &format!("out/{i}/{pid}"))?,
                    None => "no writer running".to_string(),
                };
                println!("out/{i}: {out}");
                println!(
                    "state/{i}: {}",
                    can_publish::<State>(&node, &cli.swarm, &format!("state/{i}"))?
                );
            }
        }
        Cmd::Flood { id, seconds } => {
            if id == 0 || id > cli.n {
                bail!("--as {id}: give an absent follower, 1 to {}", cli.n);
            }
            // the swarm may be starting: its services appear as its processes come up
            let cmd_svc = retry(|| {
                node.service_builder(&name(&cli.swarm, &format!("cmd/{id}"))?)
                    .publish_subscribe::<Command>()
                    .open()
                    .map_err(|e| anyhow::anyhow!("cmd/{id}: {e:?}"))
            })?;
            let cmd = cmd_svc
                .publisher_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("publisher cmd/{id}: {e:?}"))?;
            // the neighbour channel, a blackboard of this process's own, as a member
            // creates it (one entry, key 0, room for every follower and the bridge)
            let out_name = format!("out/{id}/{}", std::process::id());
            let out_svc = node
                .service_builder(&name(&cli.swarm, &out_name)?)
                .blackboard_creator::<u64>()
                .max_readers(cli.n + 1)
                .max_nodes(cli.n + 2)
                .add::<Out>(0, Out(garbage_neighbour(id, cli.n, 0)))
                .create()
                .map_err(|e| anyhow::anyhow!("{out_name}: {e:?}"))?;
            let out_writer = out_svc
                .writer_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("writer out/{id}: {e:?}"))?;
            let out = out_writer
                .entry::<Out>(&0)
                .map_err(|e| anyhow::anyhow!("entry of out/{id}: {e:?}"))?;
            let start = Instant::now();
            let until = start + Duration::from_secs_f64(seconds);
            let mut sent = 0u64;
            while Instant::now() < until {
                if start.elapsed() < Duration::from_secs(1) && sent.is_multiple_of(64) {
                    // a hello first, as any member says it: the plant starts the swarm
                    // only when every member has joined
                    let hello = CommandMsg::signal(id, 0, wire::msg::FLAG_HELLO);
                    cmd.send_copy(Command(hello))
                        .map_err(|e| anyhow::anyhow!("send cmd/{id}: {e:?}"))?;
                }
                cmd.send_copy(Command(garbage_command(id, cli.n, sent)))
                    .map_err(|e| anyhow::anyhow!("send cmd/{id}: {e:?}"))?;
                out.update_with_copy(Out(garbage_neighbour(id, cli.n, sent)));
                sent += 1;
            }
            println!("flooded {sent} commands and {sent} neighbour messages as follower {id}");
        }
    }
    // out like any process of the swarm: the last one to leave releases its memory (the
    // flood outlives the swarm it floods)
    drop(node);
    let _ = link_iceoryx2::release_swarm(&config, &cli.swarm);
    Ok(())
}
