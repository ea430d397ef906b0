//! `bench`: communication latency and swarm scaling, every figure next to its baseline
//! measured in the same run on the same machine. Run it through
//! `scripts/bench-latency.sh`, which builds in release mode and regenerates BENCHMARKS.md.
//!
//! One hop is measured as half the round trip of a ping-pong between two processes with the
//! payload the swarm really sends ([`wire::NeighbourMsg`], 72 bytes), so every transport is timed
//! by one clock in one process. Fan-out is one-way: the publisher stamps CLOCK_MONOTONIC
//! (shared by all processes of the machine) into the payload's tick field.
//!
//! One module per measurement: [`shm`] (the floor), [`iox_hop`] (iceoryx2, the latch
//! among its flavors), [`socket`] (UDS and UDP), [`neighbour`] (the read of a neighbour
//! channel, one writer and 14 readers, over each channel that could carry it),
//! [`fanout`], [`swarm`] (lockstep against in-process, over several random graphs per
//! size), [`realtime`] (the same graphs against the wall clock), [`vehicle`] (what a
//! quadrotor costs the plant per tick, and the paper's flight on Crazyflies in lockstep,
//! next to double integrators), [`control_period`]; [`report`] writes BENCHMARKS.md from
//! their results, [`harness`] is what they share. `--only` runs a selection of them.

mod control_period;
mod fanout;
mod harness;
mod iox_hop;
mod neighbour;
mod realtime;
mod report;
mod safety;
mod shm;
mod socket;
mod swarm;
mod vehicle;
mod wakes;

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use serde_json::{json, Value};

use control_period::control_period;
use fanout::{fanout, fanout_sub};
use harness::{f, machine, pin_to, summary_of, unpin, Measure};
use iox_hop::{iox_echo, iox_pingpong, Flavor};
use neighbour::{neighbour_read, neighbour_writer, Channel};
use report::{markdown, vehicle_markdown, write_markdown, write_vehicle_markdown};
use shm::{shm_echo, shm_pingpong};
use socket::{socket_echo, socket_pingpong};
use swarm::run_swarm;

#[derive(Parser)]
#[command(about = "Latency and scaling benchmarks of the formation swarm")]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Role>,
    /// fewer samples and swarm sizes (under two minutes)
    #[arg(long)]
    quick: bool,
    /// one-hop samples per transport (after warm-up); overrides the default
    #[arg(long)]
    samples: Option<usize>,
    /// fan-out messages per K
    #[arg(long)]
    fanout_samples: Option<usize>,
    /// swarm sizes N to run, comma separated
    #[arg(long, value_delimiter = ',')]
    sizes: Option<Vec<usize>>,
    /// simulated seconds per swarm run
    #[arg(long, value_parser = swarm_tests::seconds_flag(0.001..=3600.0))]
    swarm_seconds: Option<f64>,
    /// random graphs per swarm size (seeds 42 + N, 142 + N, ...); the published run uses 3
    #[arg(long, default_value_t = 3)]
    graphs: usize,
    /// the smallest swarm size whose rows also measure the wake-up floor (`bench
    /// wake-member` processes); below 25 the swarm flies on one core and the floor on all
    #[arg(long, default_value_t = swarm::FLOOR_FROM)]
    floor_from: usize,
    /// write the results here (JSON)
    #[arg(long, default_value = "bench.json")]
    out: PathBuf,
    /// regenerate this markdown report
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// measure nothing: write the markdown report from the results of an earlier run
    #[arg(long)]
    from: Option<PathBuf>,
    /// run only these parts, comma separated: hop, neighbour, fanout, swarm, vehicle,
    /// flight (default all). BENCHMARKS.md's main block is regenerated only when hop,
    /// neighbour, fanout and swarm all ran; the vehicle block when vehicle or flight did
    #[arg(long, value_delimiter = ',', value_parser = clap::builder::PossibleValuesParser::new(PARTS))]
    only: Option<Vec<String>>,
    /// vehicle_step_us: timed steps of each model (after a tenth as warm-up)
    #[arg(long)]
    vehicle_steps: Option<usize>,
    /// fleet_step_us and in_process_128: simulated seconds of the 128-follower swarm
    #[arg(long, value_parser = swarm_tests::seconds_flag(0.001..=3600.0))]
    vehicle_seconds: Option<f64>,
    /// in_process_128: runs of each model, alternating
    #[arg(long)]
    vehicle_rounds: Option<usize>,
    /// flight_lockstep and vehicle_step_us: the quadrotor flight (default
    /// graphs/paper-adaptive-flight-cf.toml)
    #[arg(long)]
    flight_graph: Option<PathBuf>,
    /// flight_lockstep: simulated seconds of each run (default the file's duration)
    #[arg(long, value_parser = swarm_tests::seconds_flag(0.001..=3600.0))]
    flight_seconds: Option<f64>,
    /// flight_lockstep: runs of each model, alternating
    #[arg(long)]
    flight_rounds: Option<usize>,
}

/// The parts `--only` selects from, in the order they run.
const PARTS: [&str; 6] = ["hop", "neighbour", "fanout", "swarm", "vehicle", "flight"];

#[derive(Subcommand)]
enum Role {
    /// A large swarm in real time at 1 kHz, commanding every tick against `[laws]
    /// control_period` (scripts/bench-control-period.sh): missed commands, CPU, context
    /// switches, and each run's error next to its own in-process reference
    ControlPeriod {
        /// followers
        #[arg(long, default_value_t = 64)]
        n: usize,
        /// simulated (= wall) seconds per run
        #[arg(long, default_value_t = 20.0, value_parser = swarm_tests::seconds_flag(0.001..=3600.0))]
        seconds: f64,
        /// the control period to compare with commanding every tick, s
        #[arg(long, default_value_t = 0.01, value_parser = swarm_tests::seconds_flag(0.000001..=1.0))]
        period: f64,
    },
    /// The safety filter (scripts/bench-safety.sh): its cost per agent per tick with 0,
    /// 1 and 8 sensed vehicles, and lockstep ticks/s of 32 followers with and without it;
    /// with `--cases`, random cases and the filter's answers for tests/readers/cbf_qp.py
    Safety {
        /// print this many random cases (JSON lines) instead of measuring
        #[arg(long)]
        cases: Option<usize>,
        /// the cases' seed
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// timed filter calls per sensed count
        #[arg(long, default_value_t = 200_000)]
        calls: usize,
        /// lockstep runs of each variant, alternating
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// simulated seconds of each lockstep run
        #[arg(long, default_value_t = 10.0, value_parser = swarm_tests::seconds_flag(0.001..=3600.0))]
        seconds: f64,
        /// where the runs go
        #[arg(long, default_value = "target/bench-safety")]
        dir: PathBuf,
        /// the figures, JSON
        #[arg(long, default_value = "target/bench-safety/safety.json")]
        out: PathBuf,
    },
    /// (internal) the echo side of a one-hop ping-pong
    Echo {
        #[arg(long)]
        transport: String,
        #[arg(long)]
        name: String,
        #[arg(long)]
        peer: Option<String>,
    },
    /// (internal) the writer of a neighbour-read measurement
    NeighbourWriter {
        #[arg(long)]
        channel: String,
        #[arg(long)]
        name: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// (internal) one member of the wake-up floor
    WakeMember {
        #[arg(long)]
        name: String,
        #[arg(long)]
        n: usize,
        #[arg(long)]
        seed: u64,
        #[arg(long)]
        id: usize,
        #[arg(long)]
        ticks: u64,
    },
    /// (internal) one subscriber of the fan-out benchmark
    FanoutSub {
        #[arg(long)]
        name: String,
        #[arg(long)]
        k: usize,
        #[arg(long)]
        out: PathBuf,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match &cli.cmd {
        Some(Role::Echo {
            transport,
            name,
            peer,
        }) => {
            pin_to(1);
            return match transport.as_str() {
                t if Flavor::of(t).is_some() => iox_echo(name, Flavor::of(t).expect("matched")),
                "shm_pingpong" => shm_echo(name),
                "uds" => socket_echo(false, name, peer.as_deref().context("--peer")?),
                "udp" => socket_echo(true, name, peer.as_deref().context("--peer")?),
                other => bail!("unknown transport {other}"),
            };
        }
        Some(Role::NeighbourWriter { channel, name, out }) => {
            pin_to(1);
            let c = Channel::of(channel).with_context(|| format!("unknown channel {channel}"))?;
            return neighbour_writer(c, name, out);
        }
        Some(Role::FanoutSub { name, k, out }) => return fanout_sub(name, *k, out),
        Some(Role::WakeMember {
            name,
            n,
            seed,
            id,
            ticks,
        }) => return wakes::wake_member(name, *n, *seed, *id, *ticks),
        Some(Role::Safety {
            cases: Some(count),
            seed,
            ..
        }) => return safety::cases(*count, *seed),
        Some(Role::Safety {
            cases: None,
            calls,
            rounds,
            seconds,
            dir,
            out,
            ..
        }) => return safety::bench(*calls, *rounds, *seconds, dir, out),
        Some(Role::ControlPeriod { n, seconds, period }) => {
            return control_period(*n, *seconds, *period)
        }
        None => {}
    }
    if let (Some(from), Some(md)) = (&cli.from, &cli.markdown) {
        let results: Value = serde_json::from_str(&std::fs::read_to_string(from)?)?;
        let command =
            std::env::var("BENCH_COMMAND").unwrap_or_else(|_| "scripts/bench-latency.sh".into());
        write_report(md, &results, &command)?;
        return Ok(());
    }
    let runs = |part: &str| {
        cli.only
            .as_ref()
            .is_none_or(|o| o.iter().any(|p| p == part))
    };
    let samples = cli
        .samples
        .unwrap_or(if cli.quick { 20_000 } else { 100_000 });
    let warmup = (samples / 10).max(10);
    let fan_samples = cli
        .fanout_samples
        .unwrap_or(if cli.quick { 500 } else { 2_000 });
    let sizes = cli.sizes.clone().unwrap_or(if cli.quick {
        vec![1, 4, 16]
    } else {
        vec![1, 4, 16, 64, 128]
    });
    let seconds = cli
        .swarm_seconds
        .unwrap_or(if cli.quick { 2.0 } else { 5.0 });
    if cli.graphs == 0 {
        bail!("--graphs 0: every swarm size needs a graph");
    }
    let mut results = json!({ "machine": machine(), "date": std::env::var("BENCH_DATE").unwrap_or_else(|_| "unknown".into()) });
    for (part, key, empty) in [
        ("hop", "one_hop", json!({})),
        ("neighbour", "neighbour_read", json!({})),
        ("fanout", "fanout", json!([])),
        ("swarm", "swarm", json!([])),
    ] {
        if runs(part) {
            results[key] = empty;
        }
    }
    let hop = |f: Flavor| -> (&'static str, Measure) {
        (f.name(), Box::new(move || iox_pingpong(f, warmup, samples)))
    };
    let transports: [(&str, Measure); 7] = [
        ("shm_pingpong", Box::new(|| shm_pingpong(warmup, samples))),
        hop(Flavor::Floor),
        hop(Flavor::Spin),
        hop(Flavor::Blocking),
        hop(Flavor::Latch),
        ("uds", Box::new(|| socket_pingpong(false, warmup, samples))),
        ("udp", Box::new(|| socket_pingpong(true, warmup, samples))),
    ];
    pin_to(0);
    for (name, f) in transports.iter().filter(|_| runs("hop")) {
        eprint!("one hop {name} ... ");
        let h = f().with_context(|| format!("one hop over {name}"))?;
        eprintln!("p50 {} ns", h.value_at_quantile(0.5));
        results["one_hop"][*name] = summary_of(&h);
    }
    // readers on CPU 0 (this process), the writer on CPU 1, as the ping and the echo
    for c in Channel::ALL.into_iter().filter(|_| runs("neighbour")) {
        eprint!("neighbour_read.{} ... ", c.name());
        let fig = neighbour_read(c, warmup, samples)
            .with_context(|| format!("neighbour_read.{}", c.name()))?;
        let row = fig.to_json(c);
        eprintln!(
            "read p50 {} ns, write p50 {} ns",
            row["read"]["p50_ns"], row["write"]["p50_ns"]
        );
        results["neighbour_read"][c.name()] = row;
    }
    unpin();
    for k in [1, 4, 16, 64].into_iter().filter(|_| runs("fanout")) {
        eprint!("fan-out K = {k} ... ");
        let h = fanout(k, fan_samples).with_context(|| format!("fan-out to {k}"))?;
        eprintln!("p50 {} ns", h.value_at_quantile(0.5));
        results["fanout"].as_array_mut().expect("array").push(json!({
            "k": k, "p50_ns": h.value_at_quantile(0.5), "p99_ns": h.value_at_quantile(0.99), "samples": h.len()
        }));
    }
    let dir = std::env::temp_dir().join(format!("formation-bench-swarm-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    for &n in sizes.iter().filter(|_| runs("swarm")) {
        let row = run_swarm(n, seconds, cli.graphs, cli.floor_from, &dir)?;
        results["swarm"].as_array_mut().expect("array").push(row);
    }
    let flight = cli
        .flight_graph
        .clone()
        .unwrap_or_else(vehicle::default_flight);
    if runs("vehicle") {
        let steps = cli
            .vehicle_steps
            .unwrap_or(if cli.quick { 20_000 } else { 200_000 });
        let vs = cli
            .vehicle_seconds
            .unwrap_or(if cli.quick { 1.0 } else { 5.0 });
        let rounds = cli.vehicle_rounds.unwrap_or(if cli.quick { 1 } else { 3 });
        // one thread: on CPU 0, as the ping of the hops (the lockstep flights below run
        // unpinned, their processes placed by the plant)
        pin_to(0);
        eprint!("vehicle_step_us ... ");
        let v = vehicle::vehicle_step(&flight, steps).context("vehicle_step_us")?;
        eprintln!(
            "p50 {} us, mean {:.3} us; zoh_step mean {:.4} us",
            v["vehicle_step_us"]["p50"],
            f(&v["vehicle_step_us"]["mean"]),
            f(&v["zoh_step_us"]["mean"])
        );
        if let (Value::Object(r), Value::Object(v)) = (&mut results, v) {
            r.extend(v);
        }
        eprint!("fleet_step_us (N = {}) ... ", vehicle::FLEET_N);
        let fl = vehicle::fleet_step(vs).context("fleet_step_us")?;
        eprintln!("mean {:.3} us per vehicle", f(&fl["mean"]));
        results["fleet_step_us"] = fl;
        eprint!("in_process_128 ... ");
        let ip = vehicle::in_process_128(vs, rounds, &dir).context("in_process_128")?;
        eprintln!(
            "quadrotors {:.2}x real time, double integrators {:.2}x",
            f(&ip["quadrotor_x_real_time"]),
            f(&ip["double_integrator_x_real_time"])
        );
        results["in_process_128"] = ip;
        unpin();
    }
    if runs("flight") {
        let rounds = cli.flight_rounds.unwrap_or(if cli.quick { 2 } else { 3 });
        let secs = cli.flight_seconds.or(cli.quick.then_some(20.0));
        let fl =
            vehicle::flight_lockstep(&flight, secs, rounds, &dir).context("flight_lockstep")?;
        results["flight_lockstep"] = fl;
    }
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::write(&cli.out, serde_json::to_string_pretty(&results)? + "\n")?;
    eprintln!("wrote {}", cli.out.display());
    if let Some(md) = &cli.markdown {
        let command =
            std::env::var("BENCH_COMMAND").unwrap_or_else(|_| "scripts/bench-latency.sh".into());
        write_report(md, &results, &command)?;
        eprintln!("wrote {}", md.display());
    }
    Ok(())
}

/// Writes into `md` the blocks of BENCHMARKS.md that `results` has every figure of: the
/// main block when the hops, neighbour reads, fan-out and swarm rows are all there (a run
/// of a selection leaves the published one alone), the vehicles' block when its rows are.
fn write_report(md: &std::path::Path, results: &Value, command: &str) -> Result<()> {
    let has = |k: &str| !results[k].is_null();
    if ["one_hop", "neighbour_read", "fanout", "swarm"]
        .iter()
        .all(|k| has(k))
    {
        write_markdown(md, &markdown(results, command))?;
    }
    if has("vehicle_step_us") || has("flight_lockstep") {
        write_vehicle_markdown(md, &vehicle_markdown(results, command))?;
    }
    Ok(())
}
