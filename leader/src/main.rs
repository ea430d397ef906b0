//! `leader --graph FILE`: the leader (agent 0) as its own process. It flies its input
//! profile from its own state and tells its children `x_0` and `gamma`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use leader::Profile;
use nalgebra::SVector;
use topology::wire::{
    self, CommandMsg, EpochInfo, LockstepAgent, NeighbourMsg, Tick, WaitMode, MAX_INPUT, MAX_STATE,
};
use topology::Swarm;

#[derive(Parser)]
#[command(version, about = "The leader of a formation swarm, as its own process")]
struct Cli {
    /// the swarm's graph file
    #[arg(long)]
    graph: PathBuf,
    /// busy-poll instead of blocking on events (latency runs only: burns a core)
    #[arg(long)]
    spin: bool,
    /// run against the wall clock (also `mode = "realtime"` in the graph file)
    #[arg(long)]
    realtime: bool,
    /// write the log here instead of stderr
    #[arg(long)]
    log: Option<PathBuf>,
}

struct Wired<const D: usize, const N: usize> {
    profile: Profile<D>,
    gamma: f64,
    dt: f64,
    graph: PathBuf,
    name: String,
    input: topology::LeaderInput,
    /// a new input profile, built at the next command from the leader's position then
    pending: Option<topology::LeaderInput>,
}

impl<const D: usize, const N: usize> LockstepAgent for Wired<D, N> {
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg {
        NeighbourMsg {
            tick: k,
            sender: 0,
            flags: 0,
            xbar: *x,
            gamma: self.gamma,
        }
    }

    fn command(&mut self, t: &Tick<'_>) -> CommandMsg {
        let p = SVector::<f64, D>::from_fn(|k, _| t.x[k]);
        let v = if N == 2 * D {
            SVector::<f64, D>::from_fn(|k, _| t.x[D + k])
        } else {
            SVector::zeros()
        };
        let now = t.k as f64 * self.dt;
        if let Some(input) = self.pending.take() {
            // a new profile starts where the leader is, at this tick
            self.profile = Profile::starting_at(&input, self.gamma, p.as_slice(), now);
            self.input = input;
        }
        let u = self.profile.input(now, &p, &v);
        let mut uu = [0.0; MAX_INPUT];
        uu[..D].copy_from_slice(u.as_slice());
        CommandMsg {
            tick: t.k,
            sender: 0,
            flags: 0,
            u: uu,
            gamma_hat: self.gamma,
            alpha: 0.0,
            age: 0,
            reserved: 0,
        }
    }

    fn apply_epoch(&mut self, info: &EpochInfo) {
        // The plant validated this exact text before announcing the epoch.
        let snapshot = wire::snapshot_path(&self.name, info.epoch);
        let parsed = std::fs::read_to_string(&snapshot)
            .map_err(|e| e.to_string())
            .and_then(|text| Swarm::parse(&text, &self.graph).map_err(|e| e.to_string()));
        match parsed {
            Ok(s) if s.leader.input != self.input => {
                tracing::info!(
                    epoch = info.epoch,
                    "new input profile from tick {}",
                    info.tick
                );
                self.pending = Some(s.leader.input);
            }
            Ok(_) => {}
            Err(e) => tracing::error!(
                "epoch {}: cannot read {}: {e}; keeping the input profile",
                info.epoch,
                snapshot.display()
            ),
        }
    }
}

fn run<const D: usize, const N: usize>(swarm: &Swarm, cli: &Cli) -> anyhow::Result<()> {
    let config = wire::config(&swarm.name)?;
    let name = wire::member_name(0);
    let cleaned = wire::claim_member(&config, &name)?;
    if cleaned > 0 {
        tracing::warn!(
            cleaned,
            "removed resources of dead processes of an earlier run"
        );
    }
    let node = wire::node(&config, &name)?;
    let mut ports = wire::MemberPorts::open(&node, swarm, 0)?;
    let mut me = Wired::<D, N> {
        profile: Profile::new(&swarm.leader.input, swarm.leader.gamma, &swarm.leader.p),
        gamma: swarm.leader.gamma,
        dt: swarm.dt,
        graph: swarm.path.clone(),
        name: swarm.name.clone(),
        input: swarm.leader.input.clone(),
        pending: None,
    };
    tracing::info!(children = ?swarm.graph.children(0), "leader joined swarm {:?}", swarm.name);
    let mode = if cli.spin {
        WaitMode::Spin
    } else {
        WaitMode::Blocking
    };
    let ticks = if cli.realtime || swarm.realtime {
        ports.run_realtime(&node, &config, mode, Duration::from_secs(2), &mut me)?
    } else {
        ports.run_lockstep(&node, &config, mode, Duration::from_secs(2), &mut me)?
    };
    tracing::info!(ticks, rejected = ports.rejected, "run finished");
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = wire::init_logging(cli.log.as_deref()) {
        eprintln!("leader: cannot open the log file: {e}");
        return ExitCode::from(1);
    }
    let result = Swarm::load(&cli.graph)
        .map_err(anyhow::Error::from)
        .and_then(|swarm| {
            topology::with_dims!(swarm.model, swarm.dim, |D, N| run::<D, N>(&swarm, &cli))
                .with_context(|| format!("leader of swarm {:?}", swarm.name))
        });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            eprintln!("leader: {e:#}");
            ExitCode::from(1)
        }
    }
}
