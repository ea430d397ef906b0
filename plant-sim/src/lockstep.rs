//! The plant process in lockstep: publish tick k to every agent, wait for every command of
//! tick k, record, step. Deterministic, so its record equals the in-process reference's
//! byte for byte (only `wall_seconds` and `mode` differ in the summary), as long as no
//! process dies: a dead agent is given up at once, a silent one after `command_timeout`,
//! and the run goes on under the `[faults]` policies ([`crate::faults`]).

use std::path::Path;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::SVector;
use topology::wire::{self, CommandMsg, WaitMode, WireError, MAX_STATE};
use topology::Swarm;

use crate::faults::{Input, Liveness};
use crate::plant::Plant;
use crate::record::{Recorder, Summary, TickView, TickWall};

/// Options of a lockstep run.
#[derive(Debug, Clone)]
pub struct LockstepOptions {
    /// how the plant waits for commands
    pub mode: WaitMode,
    /// how long to wait for every process to join
    pub startup_timeout: Duration,
    /// show a progress bar on stderr (hidden anyway when stderr is not a terminal)
    pub progress: bool,
}

/// Runs the plant of `swarm` in lockstep and writes the run directory `out`.
pub fn run_plant(swarm: &Swarm, out: &Path, opts: &LockstepOptions) -> anyhow::Result<Summary> {
    topology::with_dims!(swarm.model, swarm.dim, |D, N| run::<D, N>(swarm, out, opts))
}

/// Claims the swarm's name, opens the plant's ports and waits for every agent to join.
pub(crate) fn connect(
    swarm: &Swarm,
    opts: &LockstepOptions,
) -> anyhow::Result<(wire::SwarmConfig, wire::SwarmNode, wire::PlantPorts)> {
    let config = wire::config(&swarm.name)?;
    let cleaned = wire::claim_swarm(&config, &swarm.name)?;
    if cleaned > 0 {
        tracing::warn!(
            cleaned,
            "removed resources of dead processes of an earlier run"
        );
    }
    let node = wire::node(&config, "plant-sim")?;
    let mut ports = wire::PlantPorts::open(&node, swarm)?;
    tracing::info!(
        n = swarm.n(),
        "plant up, waiting for the leader and {} followers",
        swarm.n()
    );
    ports.await_hellos(&node, opts.startup_timeout)?;
    tracing::info!("every agent joined; starting");
    Ok((config, node, ports))
}

/// What the plant shows while it runs: the progress bar it owns (hidden when asked, or
/// when stderr is no terminal) and a log line every 5 simulated seconds (for the log
/// reader, and for the live-edit tests, which act at simulated times).
pub(crate) struct Progress {
    bar: ProgressBar,
    ticks: u64,
    every_5s: u64,
    dt: f64,
    duration: f64,
}

impl Progress {
    pub(crate) fn new(swarm: &Swarm, show: bool) -> Self {
        let ticks = swarm.ticks();
        let bar = if show {
            ProgressBar::new(ticks + 1)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} t = {msg} ({per_sec}, eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Self {
            bar,
            ticks,
            every_5s: ((5.0 / swarm.dt).round() as u64).max(1),
            dt: swarm.dt,
            duration: swarm.duration,
        }
    }

    pub(crate) fn tick(&self, k: u64) {
        if k.is_multiple_of(self.every_5s) {
            tracing::info!("sim time {} s", (k / self.every_5s) * 5);
        }
        if k.is_multiple_of(256) || k == self.ticks {
            self.bar.set_position(k + 1);
            self.bar
                .set_message(format!("{:.2} s / {} s", k as f64 * self.dt, self.duration));
        }
    }

    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// The end of a run: tells every agent to stop, removes the epoch snapshots and hands
/// the record of live edits to the summary.
pub(crate) fn stop_all<const D: usize, const N: usize>(
    ports: &wire::PlantPorts,
    ticks: u64,
    live: &mut crate::live::LiveGraph,
    rec: &mut Recorder<D, N>,
) -> Result<(), WireError> {
    for i in 0..ports.agents() {
        ports.send_state(
            i,
            ticks + 1,
            &[0.0; MAX_STATE],
            wire::FLAG_STOP,
            live.info_for(i),
        )?;
    }
    crate::live::remove_snapshots(&live.current.name);
    rec.set_live_record(
        std::mem::take(&mut live.epochs),
        std::mem::take(&mut live.rejected),
    );
    Ok(())
}

/// A state padded to the wire's fixed size.
pub(crate) fn pad<const N: usize>(x: &SVector<f64, N>) -> [f64; MAX_STATE] {
    let mut a = [0.0; MAX_STATE];
    a[..N].copy_from_slice(x.as_slice());
    a
}

fn run<const D: usize, const N: usize>(
    swarm: &Swarm,
    out: &Path,
    opts: &LockstepOptions,
) -> anyhow::Result<Summary> {
    let (config, node, mut ports) = connect(swarm, opts)?;

    let n = swarm.n();
    let mut plant = Plant::<D, N>::from_swarm(swarm);
    let mut rec = Recorder::<D, N>::create(out, swarm)?;
    let mut cmds: Vec<Option<CommandMsg>> = vec![None; n + 1];
    let mut commanded = vec![SVector::<f64, D>::zeros(); n + 1];
    let mut applied = commanded.clone();
    let mut gamma_hat = vec![0.0; n + 1];
    let mut alpha = vec![None; n + 1];
    let ticks = swarm.ticks();
    let mut live = crate::live::LiveGraph::watch(swarm);
    let bar = Progress::new(swarm, opts.progress);
    let mut tick_ns: Vec<u64> = Vec::with_capacity(ticks as usize + 1);
    let start = Instant::now();
    let mut health = Liveness::new(swarm);
    let mut expect = vec![true; n + 1];
    let mut heard: Vec<usize> = Vec::with_capacity(2 * (n + 1));
    let command_timeout = Duration::from_secs_f64(swarm.faults.command_timeout);
    for k in 0..=ticks {
        let tick_start = Instant::now();
        if live.poll(k, 2) {
            rec.offsets_from(&live.current);
            health.set_graph(&live.current.graph, k);
        }
        for i in 0..=n {
            ports.send_state(i, k, &pad(&plant.x[i]), 0, live.info_for(i))?;
        }
        for (i, e) in expect.iter_mut().enumerate() {
            *e = health.expected(i);
        }
        heard.clear();
        let mut warned = Duration::ZERO;
        ports.collect_commands(
            &node,
            k,
            opts.mode,
            &mut cmds,
            &mut expect,
            &mut heard,
            Duration::from_millis(50),
            |waited, missing| {
                // the deadline: a dead agent is given up at once, a silent one after
                // command_timeout; then the dead_follower policy flies it
                let alive = wire::alive_nodes(&config)?;
                let mut give_up = Vec::new();
                for &i in missing {
                    if !wire::running(&alive, &wire::member_name(i)) {
                        health.lose(i, k, true);
                        give_up.push(i);
                    } else if waited > command_timeout {
                        health.lose(i, k, false);
                        give_up.push(i);
                    }
                }
                if waited > warned + Duration::from_secs(1) {
                    warned = waited;
                    tracing::info!(tick = k, ?missing, "waiting for commands");
                }
                Ok(give_up)
            },
        )?;
        for &i in &heard {
            health.heard(i, k);
        }
        for i in 0..=n {
            match (cmds[i], health.input(i)) {
                (Some(c), _) => {
                    commanded[i] = SVector::from_fn(|r, _| c.u[r]);
                    gamma_hat[i] = c.gamma_hat;
                    alpha[i] = (c.flags & wire::FLAG_HAS_ALPHA != 0).then_some(c.alpha);
                }
                (None, Input::Zero) => commanded[i] = SVector::zeros(),
                // held: the last command (and the last gamma_hat, alpha it reported)
                (None, _) => {}
            }
            applied[i] = plant.saturate(i, &commanded[i]);
        }
        rec.tick(&TickView {
            k,
            x: &plant.x,
            commanded: &commanded,
            applied: &applied,
            gamma_hat: &gamma_hat,
            alpha: &alpha,
            epoch: live.epoch(),
        })?;
        bar.tick(k);
        if k == ticks {
            break;
        }
        plant.step(&applied, swarm.dt);
        tick_ns.push(tick_start.elapsed().as_nanos() as u64);
    }
    let wall = start.elapsed().as_secs_f64();
    bar.finish();
    stop_all(&ports, ticks, &mut live, &mut rec)?;
    rec.set_faults(health.events);
    let summary = rec.finish(
        &live.current,
        "lockstep",
        wall,
        ports.rejected,
        TickWall::from_nanos(tick_ns),
    )?;
    Ok(summary)
}
