//! `plant-sim`: the plant process of a swarm, or the whole swarm in one process.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use topology::Swarm;

#[derive(Parser)]
#[command(version, about = "The plant simulator of a formation swarm")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Draw the figures of a run directory into RUN_DIR/figures (SVG and PNG).
    Plot {
        /// a run directory (trajectory.csv, summary.json)
        run_dir: PathBuf,
    },
    /// Remove the shared memory that dead processes of this swarm left behind (and all of
    /// it, when none of the swarm's processes is alive).
    Clean {
        /// the graph file
        graph: PathBuf,
    },
    /// Run the plant of a swarm whose leader and agents run as their own processes.
    Run {
        /// the graph file
        graph: PathBuf,
        /// the run directory to write
        #[arg(long, default_value = "runs/latest")]
        out: PathBuf,
        /// busy-poll instead of blocking on events (latency runs only)
        #[arg(long)]
        spin: bool,
        /// step against the wall clock (also `mode = "realtime"` in the graph file)
        #[arg(long)]
        realtime: bool,
        /// seconds to wait for every process to join
        #[arg(long, default_value_t = 30.0)]
        startup_timeout: f64,
        /// no progress bar
        #[arg(long)]
        no_progress: bool,
        /// write the log here instead of stderr
        #[arg(long)]
        log: Option<PathBuf>,
    },
    /// Run the whole swarm in this process (the reference every mode is checked against).
    InProcess {
        /// the graph file
        graph: PathBuf,
        /// the run directory to write
        #[arg(long, default_value = "runs/latest")]
        out: PathBuf,
    },
}

fn main() -> std::process::ExitCode {
    match real_main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant-sim: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

fn real_main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Plot { run_dir } => {
            let files = plant_sim::plot::plot_run(&run_dir)?;
            println!(
                "  figures: {} files in {}",
                files.len(),
                run_dir.join("figures").display()
            );
        }
        Cmd::Clean { graph } => {
            let swarm = Swarm::load(&graph)?;
            let config = topology::wire::config(&swarm.name)?;
            let cleaned = topology::wire::cleanup_dead_nodes(&config)?;
            if cleaned > 0 {
                println!(
                    "removed the resources of {cleaned} dead process(es) of swarm {:?}",
                    swarm.name
                );
            }
            if !topology::wire::release_swarm(&config)? {
                let alive = topology::wire::alive_nodes(&config)?;
                let who: Vec<String> = alive
                    .iter()
                    .map(|(n, p)| format!("{n} (pid {p})"))
                    .collect();
                println!("swarm {:?} is running: {}", swarm.name, who.join(", "));
            }
        }
        Cmd::Run {
            graph,
            out,
            spin,
            realtime,
            startup_timeout,
            no_progress,
            log,
        } => {
            topology::wire::init_logging(log.as_deref()).context("opening the log file")?;
            let swarm = Swarm::load(&graph)?;
            for w in &swarm.warnings {
                tracing::warn!("{w}");
                eprintln!("warning: {w}");
            }
            raise_fd_limit();
            let opts = plant_sim::lockstep::LockstepOptions {
                mode: if spin {
                    topology::wire::WaitMode::Spin
                } else {
                    topology::wire::WaitMode::Blocking
                },
                startup_timeout: std::time::Duration::from_secs_f64(startup_timeout),
                progress: !no_progress,
            };
            let run = if realtime || swarm.realtime {
                plant_sim::realtime::run_plant
            } else {
                plant_sim::lockstep::run_plant
            };
            let summary = run(&swarm, &out, &opts)
                .inspect_err(|e| tracing::error!("{e:#}"))
                .with_context(|| format!("lockstep run of {}", graph.display()))?;
            tracing::info!("run finished");
            print!("{}", plant_sim::describe(&summary));
            println!("  run directory: {}", out.display());
        }
        Cmd::InProcess { graph, out } => {
            let swarm = Swarm::load(&graph)?;
            for w in &swarm.warnings {
                eprintln!("warning: {w}");
            }
            let summary = plant_sim::run_in_process(&swarm, &out)
                .with_context(|| format!("in-process run of {}", graph.display()))?;
            print!("{}", plant_sim::describe(&summary));
            println!("  run directory: {}", out.display());
        }
    }
    Ok(())
}

/// Each port costs a few file descriptors and the plant has two per agent: lift the soft
/// limit to the hard one so that 128 agents fit.
fn raise_fd_limit() {
    // SAFETY: getrlimit/setrlimit only read and write the struct we pass.
    unsafe {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) == 0 && lim.rlim_cur < lim.rlim_max {
            lim.rlim_cur = lim.rlim_max;
            libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
        }
    }
}
