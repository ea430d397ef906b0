//! `agent --graph FILE --id I`: one follower as its own process. It takes from the graph
//! file only what follower I may know (its own spec, its in-neighbours, epsilon, mu2) and
//! hears every other agent only through its iceoryx2 channels.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use agent::{Follower, Neighbour};
use anyhow::Context;
use clap::Parser;
use nalgebra::SVector;
use topology::wire::{
    self, CommandMsg, EpochInfo, LockstepAgent, NeighbourMsg, Tick, WaitMode, MAX_INPUT, MAX_STATE,
};
use topology::Swarm;

#[derive(Parser)]
#[command(version, about = "A follower of a formation swarm, as its own process")]
struct Cli {
    /// the swarm's graph file
    #[arg(long)]
    graph: PathBuf,
    /// this follower's id (1..=N)
    #[arg(long)]
    id: usize,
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
    follower: Follower<D, N>,
    dt: f64,
    inbox: Vec<Neighbour<N>>,
}

fn state<const N: usize>(x: &[f64; MAX_STATE]) -> SVector<f64, N> {
    SVector::from_fn(|k, _| x[k])
}

impl<const D: usize, const N: usize> LockstepAgent for Wired<D, N> {
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg {
        let xb = self.follower.xbar(&state::<N>(x));
        let mut out = [0.0; MAX_STATE];
        out[..N].copy_from_slice(xb.as_slice());
        NeighbourMsg {
            tick: k,
            sender: self.follower.id as u32,
            flags: 0,
            xbar: out,
            gamma: self.follower.gamma_hat(),
        }
    }

    fn command(&mut self, t: &Tick<'_>) -> CommandMsg {
        self.inbox.clear();
        let (k, dt) = (t.k, self.dt);
        self.inbox.extend(t.parents.iter().map(|m| {
            let id = m.sender as usize;
            let mut xbar = state::<N>(&m.xbar);
            if id == 0 && t.held.contains(&0) {
                // the leader is lost: fly about its last state, predicted with zero input
                xbar = agent::laws::coast::<D, N>(&xbar, (k - m.tick.min(k)) as f64 * dt);
            }
            Neighbour {
                id,
                xbar,
                gamma: m.gamma,
            }
        }));
        let gamma_hat = self.follower.gamma_hat();
        let alpha = self.follower.alpha();
        let u = self.follower.command(&state::<N>(t.x), &self.inbox);
        // in real time a missed state leaves a gap: integrate over all of it
        self.follower.advance(self.dt * t.gap as f64);
        let mut uu = [0.0; MAX_INPUT];
        uu[..D].copy_from_slice(u.as_slice());
        CommandMsg {
            tick: t.k,
            sender: self.follower.id as u32,
            flags: if alpha.is_some() {
                wire::FLAG_HAS_ALPHA
            } else {
                0
            },
            u: uu,
            gamma_hat,
            alpha: alpha.unwrap_or(0.0),
            age: 0,
            reserved: 0,
        }
    }

    fn apply_epoch(&mut self, info: &EpochInfo) {
        // the new offset p_di and, for the static protocol, the new graph's mu2
        self.follower
            .set_offset(SVector::from_fn(|k, _| info.offset[k]));
        self.follower.set_mu2(info.mu2);
        tracing::info!(
            epoch = info.epoch,
            tick = info.tick,
            parents = ?info.parents(),
            children = ?info.children(),
            "graph epoch {} in force",
            info.epoch
        );
    }
}

fn run<const D: usize, const N: usize>(swarm: &Swarm, cli: &Cli) -> anyhow::Result<()> {
    let p = topology::analysis::riccati_p(swarm, swarm.epsilon)?;
    let name = wire::member_name(cli.id);
    let config = wire::config(&swarm.name)?;
    let cleaned = wire::claim_member(&config, &name)?;
    if cleaned > 0 {
        tracing::warn!(
            cleaned,
            "removed resources of dead processes of an earlier run"
        );
    }
    let node = wire::node(&config, &name)?;
    let mut ports = wire::MemberPorts::open(&node, swarm, cli.id)?;
    let mut me = Wired::<D, N> {
        follower: Follower::from_swarm(swarm, cli.id, &p),
        dt: swarm.dt,
        inbox: Vec::new(),
    };
    tracing::info!(
        id = cli.id,
        parents = ?swarm.graph.in_neighbours(cli.id),
        children = ?swarm.graph.children(cli.id),
        "follower joined swarm {:?}",
        swarm.name
    );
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
    tracing::info!(
        ticks,
        rejected = ports.rejected,
        gamma_hat = me.follower.gamma_hat(),
        alpha = ?me.follower.alpha(),
        "run finished"
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = wire::init_logging(cli.log.as_deref()) {
        eprintln!("agent: cannot open the log file: {e}");
        return ExitCode::from(1);
    }
    let result = Swarm::load(&cli.graph)
        .map_err(anyhow::Error::from)
        .and_then(|swarm| {
            if swarm.follower(cli.id).is_none() {
                anyhow::bail!(
                    "{} has no follower {}: its followers are 1..={}; start the agent with one of those ids",
                    cli.graph.display(),
                    cli.id,
                    swarm.n()
                );
            }
            topology::with_dims!(swarm.model, swarm.dim, |D, N| run::<D, N>(&swarm, &cli))
                .with_context(|| format!("agent {} of swarm {:?}", cli.id, swarm.name))
        });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            eprintln!("agent --id {}: {e:#}", cli.id);
            ExitCode::from(1)
        }
    }
}
