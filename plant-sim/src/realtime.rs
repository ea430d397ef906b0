//! The plant process against the wall clock: tick k starts at `t0 + k dt` whatever the
//! agents do. Each agent's newest command is held (zero-order hold) until a newer one
//! arrives; a command that is not there by its tick's deadline is a missed tick, and one
//! that arrives after it is late. The agents act on the freshest neighbour data they have,
//! and report its age, so the record says how far the run was from lockstep. An agent
//! whose process is gone, or that stays quiet past `command_timeout`, is flown by the
//! `[faults]` policy until it is heard again ([`crate::faults`]).

use std::path::Path;
use std::time::{Duration, Instant};

use nalgebra::SVector;
use serde::Serialize;
use topology::wire::{self, CommandMsg};
use topology::Swarm;

use crate::faults::{Health, Input, Liveness};
use crate::lockstep::{connect, pad, stop_all, LockstepOptions, Progress};
use crate::plant::Plant;
use crate::record::{Recorder, Summary, TickView, TickWall};

/// One agent's real-time record.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AgentTiming {
    /// agent id (0 = leader)
    pub id: usize,
    /// ticks whose command was not there by the deadline (the previous one was held)
    pub missed_ticks: u64,
    /// commands that arrived after their deadline
    pub late_commands: u64,
    /// age of the neighbour data behind the commands, ms: median
    pub age_ms_p50: f64,
    /// 99th percentile
    pub age_ms_p99: f64,
    /// largest
    pub age_ms_max: f64,
}

/// The real-time part of `summary.json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RealtimeReport {
    /// ticks the plant itself started late (its own work overran the period)
    pub plant_overruns: u64,
    /// missed ticks summed over all agents
    pub missed_ticks: u64,
    /// late commands summed over all agents
    pub late_commands: u64,
    /// neighbour-data age over every follower command, ms
    pub age_ms_p50: f64,
    /// 99th percentile
    pub age_ms_p99: f64,
    /// largest
    pub age_ms_max: f64,
    /// per agent
    pub agents: Vec<AgentTiming>,
}

/// How long an agent may be quiet before the plant reads the node list for it.
const QUIET: Duration = Duration::from_millis(20);
/// At most one read of the node list per this period.
const CHECK_EVERY: Duration = Duration::from_millis(50);

/// How far ahead a real-time epoch is announced: 50 ms, time for every agent to open its
/// ports to new neighbours before the switch.
fn realtime_lead(dt: f64) -> u64 {
    (0.05 / dt).ceil() as u64
}

fn quantiles(mut v: Vec<u32>, dt_ms: f64) -> (f64, f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    v.sort_unstable();
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize] as f64 * dt_ms;
    (q(0.5), q(0.99), q(1.0))
}

/// Runs the plant of `swarm` against the wall clock and writes the run directory `out`.
pub fn run_plant(swarm: &Swarm, out: &Path, opts: &LockstepOptions) -> anyhow::Result<Summary> {
    topology::with_dims!(swarm.model, swarm.dim, |D, N| run::<D, N>(swarm, out, opts))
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
    let mut latest: Vec<Option<CommandMsg>> = vec![None; n + 1];
    let mut late = vec![0u64; n + 1];
    let mut missed = vec![0u64; n + 1];
    let mut ages: Vec<Vec<u32>> = vec![Vec::new(); n + 1];
    let mut seen_tick: Vec<Option<u64>> = vec![None; n + 1];
    let mut commanded = vec![SVector::<f64, D>::zeros(); n + 1];
    let mut applied = commanded.clone();
    let mut gamma_hat: Vec<f64> = (0..=n)
        .map(|i| {
            if i == 0 {
                swarm.leader.gamma
            } else {
                swarm.followers[i - 1].gamma0
            }
        })
        .collect();
    let mut alpha: Vec<Option<f64>> = vec![None; n + 1];
    let ticks = swarm.ticks();
    let mut live = crate::live::LiveGraph::watch(swarm);
    let bar = Progress::new(swarm, opts.progress);
    let period = Duration::from_secs_f64(swarm.dt);
    let mut overruns = 0u64;
    let mut tick_ns: Vec<u64> = Vec::with_capacity(ticks as usize + 1);
    let mut health = Liveness::new(swarm);
    let mut heard: Vec<usize> = Vec::with_capacity(2 * (n + 1));
    let command_timeout = Duration::from_secs_f64(swarm.faults.command_timeout);
    let t0 = Instant::now();
    let mut last_heard = vec![t0; n + 1];
    let mut last_check = t0;
    for k in 0..=ticks {
        let due = t0 + period * k as u32;
        let now = Instant::now();
        if now > due + period {
            overruns += 1;
        }
        if live.poll(k, realtime_lead(swarm.dt)) {
            rec.offsets_from(&live.current);
            health.set_graph(&live.current.graph, k);
        }
        for i in 0..=n {
            ports.send_state(i, k, &pad(&plant.x[i]), 0, live.info_for(i))?;
        }
        let deadline = (t0 + period * (k as u32 + 1)).max(now);
        heard.clear();
        ports.collect_until(&node, k, deadline, &mut latest, &mut late, &mut heard)?;
        let after = Instant::now();
        for &i in &heard {
            last_heard[i] = after;
            health.heard(i, k);
        }
        // Liveness: an agent quiet for a few periods is looked up in the node list (at
        // most every 50 ms): gone means dead; alive but quiet past command_timeout, silent.
        let quiet: Vec<usize> = (0..=n)
            .filter(|&i| health.health(i) != Health::Dead)
            .filter(|&i| after - last_heard[i] > QUIET)
            .collect();
        if !quiet.is_empty() && after - last_check > CHECK_EVERY {
            last_check = after;
            let alive = wire::alive_nodes(&config)?;
            for i in quiet {
                if !wire::running(&alive, &wire::member_name(i)) {
                    health.lose(i, k, true);
                } else if after - last_heard[i] > command_timeout {
                    health.lose(i, k, false);
                }
            }
        }
        for i in 0..=n {
            match latest[i] {
                Some(c) if c.tick == k => {}
                _ => missed[i] += 1,
            }
            if let Some(c) = latest[i] {
                if seen_tick[i] != Some(c.tick) {
                    seen_tick[i] = Some(c.tick);
                    if i > 0 {
                        ages[i].push(c.age);
                    }
                }
                commanded[i] = SVector::from_fn(|r, _| c.u[r]);
                gamma_hat[i] = c.gamma_hat;
                alpha[i] = (c.flags & wire::FLAG_HAS_ALPHA != 0).then_some(c.alpha);
            }
            if health.input(i) == Input::Zero {
                commanded[i] = SVector::zeros();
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
        tick_ns.push(now.elapsed().as_nanos() as u64);
        if k == ticks {
            break;
        }
        plant.step(&applied, swarm.dt);
    }
    let wall = t0.elapsed().as_secs_f64();
    bar.finish();
    stop_all(&ports, ticks, &mut live, &mut rec)?;
    rec.set_faults(health.events);
    let dt_ms = swarm.dt * 1e3;
    let agents: Vec<AgentTiming> = (0..=n)
        .map(|i| {
            let (p50, p99, max) = quantiles(ages[i].clone(), dt_ms);
            AgentTiming {
                id: i,
                missed_ticks: missed[i],
                late_commands: late[i],
                age_ms_p50: p50,
                age_ms_p99: p99,
                age_ms_max: max,
            }
        })
        .collect();
    let (p50, p99, max) = quantiles(ages.concat(), dt_ms);
    let report = RealtimeReport {
        plant_overruns: overruns,
        missed_ticks: missed.iter().sum(),
        late_commands: late.iter().sum(),
        age_ms_p50: p50,
        age_ms_p99: p99,
        age_ms_max: max,
        agents,
    };
    tracing::info!(
        missed = report.missed_ticks,
        late = report.late_commands,
        overruns,
        "real-time run finished"
    );
    let summary = rec.finish(
        &live.current,
        "realtime",
        wall,
        ports.rejected,
        TickWall::from_nanos(tick_ns),
    )?;
    // add the real-time report to summary.json
    let path = out.join("summary.json");
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    json["realtime"] = serde_json::to_value(&report)?;
    std::fs::write(&path, serde_json::to_string_pretty(&json)? + "\n")?;
    Ok(summary)
}
