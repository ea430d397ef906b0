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
