//! `vehicle-sim`: every agent's simulated vehicle of a graph file, served over its own
//! protocol in real time until Ctrl-C (`scripts/sitl.sh`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use topology::process::{self, Sigpipe};
use topology::Swarm;
use vehicle_sim::mavlink::{self, serve};

/// Serve every agent's simulated quadrotor of GRAPH as a MAVLink vehicle (PX4 or
/// ArduPilot, as its `vehicle` says), on the UDP ports of PX4 SITL instance i, in real
/// time, until Ctrl-C.
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// the graph file (model = "quadrotor")
    graph: PathBuf,
    /// agent i sends to port BASE + i and listens on BASE + 40 + i (PX4 SITL: 14540)
    #[arg(long, default_value_t = mavlink::DEFAULT_BASE_PORT)]
    base_port: u16,
    /// serve only these agents (0 = the leader), e.g. 2,3
    #[arg(long, value_delimiter = ',')]
    only: Option<Vec<usize>>,
    /// the ground's host (an address or a name) instead of 127.0.0.1
    #[arg(long, default_value = "127.0.0.1")]
    gcs: String,
}

fn main() -> ExitCode {
    process::main("vehicle-sim", Sigpipe::Quiet, || run(&Cli::parse()))
}

/// The simulated vehicles of a graph file, until killed.
fn run(args: &Cli) -> anyhow::Result<()> {
    let swarm = Swarm::load(&args.graph)?;
    let gcs = std::net::ToSocketAddrs::to_socket_addrs(&(args.gcs.as_str(), 0))
        .with_context(|| format!("--gcs {}: not an address or a known host", args.gcs))?
        .map(|a| a.ip())
        .find(|ip| ip.is_ipv4())
        .with_context(|| format!("--gcs {}: no IPv4 address", args.gcs))?;
    let opts = serve::Options {
        base: args.base_port,
        only: args.only.clone(),
        gcs,
        geo: vehicle::frame::Geodetic::default(),
        run_for: None,
    };
    // the errors name the file or the agent and port themselves
    Ok(serve::serve(&swarm, &opts)?)
}
