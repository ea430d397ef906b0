//! `vehicle-sim`: every agent's simulated vehicle of a graph file, served over its own
//! protocol in real time until Ctrl-C (`scripts/sitl.sh`): MAVLink vehicles as PX4 SITL
//! instances, Crazyflies over CRTP on UDP.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use topology::process::{self, Sigpipe};
use topology::Swarm;
use vehicle_sim::crazyflie;
use vehicle_sim::mavlink::{self, serve};

/// Serve every agent's simulated quadrotor of GRAPH as its vehicle says: a MAVLink vehicle
/// (PX4 or ArduPilot) on the UDP ports of PX4 SITL instance i, or a Crazyflie over CRTP on
/// UDP (its `crazyflie = "udp://IP:PORT"`, else 127.0.0.1:19850 + i); a file without
/// vehicles as PX4 vehicles, or with --crazyflie as Crazyflies. In real time, until
/// Ctrl-C.
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// the graph file (model = "quadrotor")
    graph: PathBuf,
    /// MAVLink: agent i sends to port BASE + i and listens on BASE + 40 + i (PX4 SITL:
    /// 14540); with --crazyflie: Crazyflie i listens on 127.0.0.1:(BASE + i) (19850)
    #[arg(long)]
    base_port: Option<u16>,
    /// a Crazyflie without a udp:// URI listens on 127.0.0.1:(CF_BASE_PORT + i)
    #[arg(long, default_value_t = crazyflie::DEFAULT_BASE_PORT)]
    cf_base_port: u16,
    /// serve every agent of a graph file without vehicles as a Crazyflie
    #[arg(long)]
    crazyflie: bool,
    /// serve only these agents (0 = the leader), e.g. 2,3
    #[arg(long, value_delimiter = ',')]
    only: Option<Vec<usize>>,
    /// the MAVLink ground's host (an address or a name) instead of 127.0.0.1
    #[arg(long, default_value = "127.0.0.1")]
    gcs: String,
    /// the Crazyflies' battery at start, open-circuit volts (4.2 full, 3.0 empty)
    #[arg(long, default_value_t = 4.1, value_parser = volts)]
    battery: f64,
    /// the Crazyflies' battery capacity, mAh (250; smaller drains faster)
    #[arg(long, default_value_t = 250.0, value_parser = capacity)]
    battery_mah: f64,
}

fn volts(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if (3.0..=4.2).contains(&x) => Ok(x),
        _ => Err(format!("{s:?} is no 1S LiPo voltage from 3.0 to 4.2")),
    }
}

fn capacity(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && (0.01..=10_000.0).contains(&x) => Ok(x),
        _ => Err(format!("{s:?} is no capacity from 0.01 to 10000 mAh")),
    }
}

fn main() -> ExitCode {
    process::main("vehicle-sim", Sigpipe::Quiet, || run(&Cli::parse()))
}

/// The simulated vehicles of a graph file, until killed: each family in its own thread,
/// the first to fail ends the process.
fn run(args: &Cli) -> anyhow::Result<()> {
    let swarm = Swarm::load(&args.graph)?;
    let cf_opts = crazyflie::serve::Options {
        base: if args.crazyflie {
            args.base_port.unwrap_or(args.cf_base_port)
        } else {
            args.cf_base_port
        },
        only: args.only.clone(),
        all: args.crazyflie,
        firmware: crazyflie::serve::firmware_options(Some(args.battery), Some(args.battery_mah)),
        run_for: None,
    };
    let cfs = crazyflie::serve::list(&swarm, &cf_opts)?;
    let mav = if args.crazyflie {
        Vec::new()
    } else {
        mavlink::served(
            &swarm,
            args.base_port.unwrap_or(mavlink::DEFAULT_BASE_PORT),
            args.only.as_deref(),
        )?
    };
    anyhow::ensure!(
        !cfs.is_empty() || !mav.is_empty(),
        "{}: no agent to serve{}",
        args.graph.display(),
        if args.only.is_some() {
            " among --only's"
        } else {
            ""
        }
    );
    let (tx, rx) = std::sync::mpsc::channel::<anyhow::Result<()>>();
    if !mav.is_empty() {
        let gcs = std::net::ToSocketAddrs::to_socket_addrs(&(args.gcs.as_str(), 0))
            .with_context(|| format!("--gcs {}: not an address or a known host", args.gcs))?
            .map(|a| a.ip())
            .find(|ip| ip.is_ipv4())
            .with_context(|| format!("--gcs {}: no IPv4 address", args.gcs))?;
        let opts = serve::Options {
            base: args.base_port.unwrap_or(mavlink::DEFAULT_BASE_PORT),
            only: args.only.clone(),
            gcs,
            geo: vehicle::frame::Geodetic::default(),
            run_for: None,
        };
        let (swarm, tx) = (swarm.clone(), tx.clone());
        // the errors name the file or the agent and port themselves
        std::thread::spawn(move || {
            let _ = tx.send(serve::serve(&swarm, &opts).map_err(anyhow::Error::from));
        });
    }
    if !cfs.is_empty() {
        std::thread::spawn(move || {
            let _ = tx.send(crazyflie::serve::serve(&swarm, &cf_opts).map_err(anyhow::Error::from));
        });
    } else {
        drop(tx);
    }
    rx.recv().context("the vehicles' threads ended")?
}
