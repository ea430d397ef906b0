//! The shell of every plant process: `plant-sim run`, and the stand-ins toward real
//! vehicles (`vehicle-plant`), which are the same plant with their vehicles as its
//! [`Remote`](crate::fleet::Remote). One function takes a plant process from its command
//! line to its summary, so that each asks the kernel for the same things (the file
//! descriptors, in real time the timer slack and the priority, the CPU it is placed on:
//! docs/architecture.md "Real time", "Placement") and claims, opens and releases the
//! swarm's shared memory the same way. A stand-in adds only what its vehicles need
//! ([`StandIn`]).

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context as _;
use link_iceoryx2::{IoxPlant, SwarmNode, WaitMode};
use swarm_shell::placement::{allowed_cpus, pin, place, CpuSpec, Placement};
use swarm_shell::realtime::{clock_first, raise_fd_limit};
use swarm_shell::{init_logging, startup_timeout};
use topology::{Mode, Swarm};

use crate::fleet::RemoteHandle;
use crate::run::{claim_plant_node, run_plant_observed, RunOptions};
use crate::summary::Summary;

/// The flags every plant process takes.
#[derive(clap::Args, Debug, Clone)]
pub struct PlantArgs {
    /// the graph file
    pub graph: PathBuf,
    /// the run directory to write
    #[arg(long, default_value = "runs/latest")]
    pub out: PathBuf,
    /// write the log here instead of stderr
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// seconds to wait for every process to join (and for a vehicle's first answer)
    #[arg(long, default_value = "30", value_parser = startup_timeout)]
    pub startup_timeout: Duration,
    /// no progress bar
    #[arg(long)]
    pub no_progress: bool,
    /// telemetry observers (recorders) to wait for before the first tick, so that
    /// their recordings start at t = 0
    #[arg(long, default_value_t = 0)]
    pub observers: usize,
    /// CPUs to run on: auto (one core for a small swarm, all for a large one), none,
    /// or a list such as 0 or 0,1 or 0-3; give every process of a swarm the same
    #[arg(long, default_value = "auto")]
    pub cpus: CpuSpec,
}

/// One plant process to run: its flags and how it waits and paces.
#[derive(Debug, Clone)]
pub struct PlantRun<'a> {
    /// the flags every plant takes
    pub args: &'a PlantArgs,
    /// `--realtime`: real time whatever the file's mode says ([`Swarm::run_mode`])
    pub realtime: bool,
    /// busy-poll instead of blocking on events (latency runs only)
    pub wait: WaitMode,
    /// lockstep at most this many times real time
    pub pace: Option<f64>,
}

/// What a stand-in toward real vehicles adds to the plant's shell. Its vehicles fly as
/// the plant's [`Remote`](crate::fleet::Remote); the rest of the process is the plant's.
pub trait StandIn {
    /// Whether this stand-in flies the vehicles of `swarm` (before anything is claimed).
    fn accepts(&mut self, swarm: &Swarm) -> anyhow::Result<()>;
    /// The plant's node is claimed and its services are not open yet: the place for a
    /// signal handler in front of iceoryx2's (which the node's first wait installs).
    fn claimed(&mut self, node: &SwarmNode) -> anyhow::Result<()>;
    /// Connects to every vehicle: the plant's remote for the run.
    fn connect(&mut self, swarm: &Swarm, args: &PlantArgs) -> anyhow::Result<RemoteHandle>;
    /// After the run, whatever ended it: every vehicle comes down before the process ends.
    /// `run_ok` says whether the run ended well; a run that did not may still have written
    /// its summary (an interrupted run writes it, then returns its error).
    fn finish(&mut self, out: &Path, run_ok: bool);
}

/// Runs one plant process from its command line to its printed summary: logging, the
/// graph file and its warnings, the file descriptors, in real time the clock's asks, the
/// CPU, the swarm's claim, the services and telemetry, the stand-in's vehicles (if any),
/// the run, and the swarm's shared memory released by whoever leaves last.
pub fn plant_main<'o>(
    run: &PlantRun<'_>,
    mut stand_in: Option<&mut (dyn StandIn + 'o)>,
) -> anyhow::Result<()> {
    let args = run.args;
    init_logging(args.log.as_deref()).context("opening the log file")?;
    let swarm = Swarm::load(&args.graph)?;
    if let Some(s) = stand_in.as_deref_mut() {
        s.accepts(&swarm)?;
    }
    // the log keeps them; the console has them from `topology check` (swarm.sh)
    for w in &swarm.warnings {
        tracing::warn!("{w}");
    }
    raise_fd_limit();
    let placement = place(&args.cpus, &swarm.name, swarm.n(), &allowed_cpus());
    pin(&placement.plant).map_err(anyhow::Error::msg)?;
    let mode = swarm.run_mode(run.realtime);
    if mode == Mode::Realtime {
        // the last of the asks (its timer slack last of all): a process that shows the slack
        // has the others too, which is what the tests read in /proc
        clock_first();
    }
    let summary = fly(&swarm, run, mode, placement, stand_in.as_deref_mut());
    // the link (and the plant's node) is gone: the last of the swarm to leave frees
    // its shared memory, whoever that is (the agents do the same)
    if let Ok(config) = link_iceoryx2::config(&swarm.name) {
        let _ = link_iceoryx2::release_swarm(&config, &swarm.name);
    }
    if let Some(s) = stand_in {
        s.finish(&args.out, summary.is_ok());
    }
    let summary: Summary = summary
        .inspect_err(|e| tracing::error!("{e:#}"))
        .with_context(|| format!("{mode} run of {}", args.graph.display()))?;
    tracing::info!("run finished");
    print!("{}", crate::describe(&summary));
    println!("  run directory: {}", args.out.display());
    Ok(())
}

/// Claims the swarm's name (refusing a second live plant of it, cleaning what dead
/// processes of an earlier run left), opens the plant's link and telemetry and the
/// stand-in's vehicles, and flies the run.
fn fly<'o>(
    swarm: &Swarm,
    run: &PlantRun<'_>,
    mode: Mode,
    placement: Placement,
    mut stand_in: Option<&mut (dyn StandIn + 'o)>,
) -> anyhow::Result<Summary> {
    let args = run.args;
    let (config, node) = claim_plant_node(swarm)?;
    if let Some(s) = stand_in.as_deref_mut() {
        s.claimed(&node)?;
    }
    link_iceoryx2::restrict_to_owner(&swarm.name);
    let link = IoxPlant::open(node, config, swarm, run.wait)?;
    let remote = match stand_in {
        Some(s) => Some(s.connect(swarm, args)?),
        None => None,
    };
    let opts = RunOptions {
        placement: Some(placement),
        mode,
        startup_timeout: args.startup_timeout,
        progress: !args.no_progress,
        pace: run.pace,
        observers: args.observers,
        remote,
    };
    let mut telemetry = link.telemetry(swarm)?;
    run_plant_observed(swarm, link, &mut telemetry, &args.out, &opts)
}
