//! `mavlink-plant`: the plant's stand-in toward the agents for a swarm of MAVLink
//! vehicles. It speaks the plant's wire protocol on the swarm's iceoryx2 services, as
//! `plant-sim run` does, and flies each agent's setpoints on its vehicle
//! (`link_mavlink::MavFleet` as the plant's `Remote`), always in real time. The run
//! directory is plant-sim's own.
//!
//! SIGINT/SIGTERM: every vehicle in the air holds and lands after `[faults]
//! command_timeout`, before the process exits. A vehicle whose landing or disarm ran out
//! of time is reported and still held and sent it; the process ends without it only on a
//! SIGINT/SIGTERM after that report (then the autopilot's own failsafe acts, as after a
//! crash of this process: a panic aborts it, and nothing is sent any more).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};

use anyhow::Context;
use clap::Parser;
use link_iceoryx2::shell::init_logging;
use link_iceoryx2::{IoxPlant, Pause, WaitMode};
use link_mavlink::{FleetError, FleetOptions, MavFleet};
use plant_sim::fleet::{Remote, RemoteHandle};
use plant_sim::Summary;
use topology::process::{self, Sigpipe};
use topology::{Mode, Swarm};

#[derive(Parser)]
#[command(
    version,
    about = "The plant's stand-in for a swarm of PX4 and ArduPilot vehicles over MAVLink 2"
)]
struct Cli {
    /// the graph file (every agent with a `vehicle`, and a [mavlink] table)
    graph: PathBuf,
    /// the run directory to write
    #[arg(long, default_value = "runs/latest")]
    out: PathBuf,
    /// write the log here instead of stderr
    #[arg(long)]
    log: Option<PathBuf>,
    /// seconds to wait for every process to join, and for each vehicle's first heartbeat
    #[arg(long, default_value_t = 30.0)]
    startup_timeout: f64,
    /// no progress bar
    #[arg(long)]
    no_progress: bool,
    /// telemetry observers (recorders) to wait for before the first tick
    #[arg(long, default_value_t = 0)]
    observers: usize,
}

fn main() -> ExitCode {
    process::main("mavlink-plant", Sigpipe::Quiet, || run(&Cli::parse()))
}

/// How many SIGINT/SIGTERM came: the first makes the vehicles hold, then land; one after
/// a vehicle's landing or disarm ran out of time gives it up.
static STOP: AtomicUsize = AtomicUsize::new(0);
/// The handlers that were in place before ours (iceoryx2's), called after ours.
static PREVIOUS: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];

extern "C" fn on_stop(sig: libc::c_int) {
    STOP.fetch_add(1, Ordering::SeqCst);
    let prev = PREVIOUS[usize::from(sig != libc::SIGINT)].load(Ordering::SeqCst);
    if prev != 0 && prev != libc::SIG_DFL && prev != libc::SIG_IGN {
        // SAFETY: `prev` is the one-argument handler sigaction reported in place (those
        // with SA_SIGINFO are not kept), and calling it is what the signal would have done
        let f: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(prev) };
        f(sig);
    }
}

/// Puts [`on_stop`] in front of the SIGINT and SIGTERM handlers in place (iceoryx2's,
/// which the plant's link reads): both see the signal.
fn install_stop_handler() -> anyhow::Result<()> {
    for (k, sig) in [libc::SIGINT, libc::SIGTERM].into_iter().enumerate() {
        // SAFETY: a zeroed sigaction is a valid empty one; sigaction only reads `act` and
        // writes `old`, and `on_stop` only touches atomics and calls the old handler.
        unsafe {
            let mut act: libc::sigaction = std::mem::zeroed();
            act.sa_sigaction = on_stop as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut act.sa_mask);
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(sig, &act, &mut old) != 0 {
                anyhow::bail!("cannot install the SIGINT/SIGTERM handler");
            }
            if old.sa_flags & libc::SA_SIGINFO == 0 {
                PREVIOUS[k].store(old.sa_sigaction, Ordering::SeqCst);
            }
        }
    }
    Ok(())
}

fn run(args: &Cli) -> anyhow::Result<()> {
    init_logging(args.log.as_deref()).context("opening the log file")?;
    let started = SystemTime::now();
    let swarm = Swarm::load(&args.graph)?;
    if swarm.mavlink.is_none() {
        return Err(FleetError::NoVehicles(args.graph.display().to_string()).into());
    }
    for w in &swarm.warnings {
        tracing::warn!("{w}");
    }
    let link = connect(&swarm)?;
    let fleet = Arc::new(Mutex::new(MavFleet::open(
        &swarm,
        FleetOptions {
            connect_timeout: args.startup_timeout,
            stop: Some(&STOP),
            print: true,
        },
    )?));
    let opts = plant_sim::run::RunOptions {
        placement: None,
        mode: Mode::Realtime,
        startup_timeout: Duration::from_secs_f64(args.startup_timeout),
        progress: !args.no_progress,
        pace: None,
        observers: args.observers,
        remote: Some(RemoteHandle(fleet.clone())),
    };
    let summary = link
        .telemetry(&swarm)
        .map_err(anyhow::Error::from)
        .and_then(|mut tele| {
            plant_sim::run::run_plant_observed(&swarm, link, &mut tele, &args.out, &opts)
        });
    if let Ok(config) = link_iceoryx2::config(&swarm.name) {
        let _ = link_iceoryx2::release_swarm(&config, &swarm.name);
    }
    // whatever ended the run, every vehicle comes down before the process ends
    let interrupted = STOP.load(Ordering::SeqCst) > 0;
    let events = {
        let mut f = fleet.lock().unwrap_or_else(|p| p.into_inner());
        f.finish(interrupted);
        f.events()
    };
    if summary.is_err() {
        record_events(&args.out, started, events);
    }
    let summary = summary
        .inspect_err(|e| tracing::error!("{e:#}"))
        .with_context(|| format!("real-time run of {}", args.graph.display()))?;
    tracing::info!("run finished");
    print!("{}", plant_sim::describe(&summary));
    println!("  run directory: {}", args.out.display());
    Ok(())
}

/// Claims the swarm's name and opens the plant's link, as `plant-sim run` does; our
/// SIGINT/SIGTERM handler goes in front of iceoryx2's once that is in place.
fn connect(swarm: &Swarm) -> anyhow::Result<IoxPlant> {
    let (config, node) = plant_sim::run::claim_plant_node(swarm)?;
    // the node's first wait installs iceoryx2's handler, which ours then calls
    if link_iceoryx2::pause(&node, Duration::from_millis(1)) == Pause::Stop {
        return Err(FleetError::Interrupted.into());
    }
    install_stop_handler()?;
    link_iceoryx2::restrict_to_owner(&swarm.name);
    Ok(IoxPlant::open(node, config, swarm, WaitMode::Blocking)?)
}

/// A run that stopped wrote its summary before the vehicles came down: the holds and
/// landings since go into its `vehicles.per_agent[].events` (a summary older than this
/// process is left alone).
fn record_events(
    out: &Path,
    started: SystemTime,
    events: Vec<Vec<plant_sim::summary::VehicleEvent>>,
) {
    let path = out.join("summary.json");
    let fresh = std::fs::metadata(&path)
        .and_then(|m| m.modified())
        .is_ok_and(|t| t >= started);
    if !fresh {
        return;
    }
    let Ok(mut s) = Summary::load(out) else {
        return;
    };
    let Some(v) = &mut s.vehicles else {
        return;
    };
    for (a, e) in v.per_agent.iter_mut().zip(events) {
        a.events = e;
    }
    match serde_json::to_string_pretty(&s) {
        Ok(json) => {
            if let Err(e) = std::fs::write(&path, json + "\n") {
                tracing::warn!("{}: {e}", path.display());
            }
        }
        Err(e) => tracing::warn!("{}: {e}", path.display()),
    }
}
