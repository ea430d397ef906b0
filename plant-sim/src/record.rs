//! The run directory: `trajectory.csv` and `summary.json`, the output contract of every
//! mode. The plant is the one place that sees every state, so it keeps the record; the
//! agents report `gamma_hat_i` and `alpha_i` with their commands for it.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use topology::math::dynamics;

use std::collections::BTreeMap;

use nalgebra::SVector;
use serde::{Deserialize, Serialize};
use topology::{Mode, Model, Protocol, Swarm};
use wire::faults::FaultEvent;
use wire::reject::Rejected;
use wire::CommandMsg;

use link_iceoryx2::placement::Placement;

use crate::live::{EpochRecord, RejectedEdit};
use crate::plant::Plant;

/// The plant's name as a receiver in `summary.json`'s `rejected`.
pub const PLANT_RECEIVER: &str = "plant-sim";

/// The trajectory reaches the disk at least this often, and always in whole ticks, so
/// that a plant killed mid-run leaves a `trajectory.csv` that parses to its last write.
pub const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// Rows kept before a write regardless of the clock (a fast in-process run).
const FLUSH_BYTES: usize = 1 << 20;

/// The copy of the graph file a run starts with, in its run directory, which `plant-sim
/// summarize` reads back after a crash.
pub const GRAPH_COPY: &str = "graph.toml";

/// How the run was flown (`{"mode": ...}`), written at the start for the same reason.
pub const RUN_INFO: &str = "run.json";

/// Tolerance of "gamma converged" in `summary.json`.
pub const GAMMA_TOL: f64 = 1e-3;

/// One follower's line of the summary.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FollowerSummary {
    /// agent id
    pub id: usize,
    /// `|e_i|` at the last tick
    pub final_error: f64,
    /// largest `|u|` component commanded, before saturation
    pub max_abs_input: f64,
    /// true if any commanded component was clipped at Delta
    pub saturated: bool,
    /// sign changes per second of the components of `u_i`, summed over the axes, in
    /// the second half of the run: the chatter of the switching term `gamma_i f_i`
    /// (`g_i`) once the formation is near, which `[laws] boundary_layer` removes (0 for
    /// a run that stopped before its half-time)
    pub input_sign_changes_per_s: f64,
    /// `alpha_i` at the end (null for the static protocol)
    pub final_alpha: Option<f64>,
    /// `p_di`, the formation offset in force at the end
    pub offset: Vec<f64>,
}

/// Wall-clock time of one lockstep tick (publish states to collect every command and
/// step), in microseconds.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct TickWall {
    /// median
    pub p50: f64,
    /// 99th percentile
    pub p99: f64,
    /// longest
    pub max: f64,
}

impl TickWall {
    /// Quantiles of per-tick durations in nanoseconds (None for no ticks).
    pub fn from_nanos(ns: &hdrhistogram::Histogram<u64>) -> Option<Self> {
        if ns.is_empty() {
            return None;
        }
        let q = |f: f64| ns.value_at_quantile(f) as f64 / 1e3;
        Some(Self {
            p50: q(0.5),
            p99: q(0.99),
            max: ns.max() as f64 / 1e3,
        })
    }
}

/// One agent's real-time record.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AgentTiming {
    /// agent id (0 = leader)
    pub id: usize,
    /// ticks whose command was not there by the deadline (the previous one was held): the
    /// end of the tick, or under `[laws] control_period` the end of the control period
    pub missed_ticks: u64,
    /// commands that arrived after the end of their own tick (applied from a later one)
    pub late_commands: u64,
    /// age of the neighbour data behind the commands, ms (microsecond resolution): median
    pub age_ms_p50: f64,
    /// 99th percentile
    pub age_ms_p99: f64,
    /// largest
    pub age_ms_max: f64,
}

/// The real-time part of `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RealtimeReport {
    /// how long followers waited for their parents' messages of a tick, ms
    /// (`[realtime] parent_wait`)
    pub parent_wait_ms: f64,
    /// agent-ticks at which a command was due: every tick of the leader, the control
    /// ticks of the followers (`[laws] control_period`)
    pub agent_ticks: u64,
    /// false when the swarm missed more than [`KEPT_UP_PERCENT`] of its agent-ticks: the
    /// run was then no real-time flight
    pub kept_up: bool,
    /// ticks the plant itself started late (its own work overran the period)
    pub plant_overruns: u64,
    /// missed ticks summed over all agents
    pub missed_ticks: u64,
    /// late commands summed over all agents
    pub late_commands: u64,
    /// neighbour-data age over every follower command, ms: median
    pub age_ms_p50: f64,
    /// 99th percentile
    pub age_ms_p99: f64,
    /// largest
    pub age_ms_max: f64,
    /// per agent
    pub agents: Vec<AgentTiming>,
}

/// `summary.json`: everything a run's record says, written once, at the end, by the one
/// process that saw every state.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[allow(non_snake_case)]
pub struct Summary {
    /// swarm name
    pub name: String,
    /// how the run was flown
    pub mode: Mode,
    /// false when the run stopped before its last tick (interrupted, or summarised from
    /// what a crashed plant left): the figures below then describe what was flown
    pub complete: bool,
    /// "static" or "adaptive"
    pub protocol: String,
    /// number of followers
    pub n: usize,
    /// spatial dimension
    pub dim: usize,
    /// the leader's input bound gamma
    pub gamma: f64,
    /// the followers' input bound Delta
    pub delta: f64,
    /// the directed edges `[from, to]` in force at the end
    pub edges: Vec<[usize; 2]>,
    /// low-gain parameter
    pub epsilon: f64,
    /// control period, s
    pub dt: f64,
    /// simulated time, s
    pub duration: f64,
    /// plant steps
    pub ticks: u64,
    /// `P(epsilon)` as rows
    pub P: Vec<Vec<f64>>,
    /// `lambda_min(L1)`, null for a directed follower graph
    pub lambda_min_L1: Option<f64>,
    /// `mu2` in force, null for the adaptive protocol
    pub mu2: Option<f64>,
    /// first t after which `max_i |gamma_hat_i - gamma| < 1e-3` to the end
    pub gamma_converged_at: Option<f64>,
    /// first t after which `max_i |e_i| < 0.1` to the end
    pub settled_0_1_at: Option<f64>,
    /// first t after which `max_i |e_i| < 0.01` to the end
    pub settled_0_01_at: Option<f64>,
    /// `max_i |e_i|` at the last tick
    pub final_max_error: f64,
    /// per follower
    pub followers: Vec<FollowerSummary>,
    /// every follower's offset `p_di` at the start, index = id - 1 (those of later graph
    /// epochs are in `epochs`)
    pub initial_offsets: Vec<Vec<f64>>,
    /// wall-clock time of the run, s
    pub wall_seconds: f64,
    /// simulated ticks per wall-clock second
    pub ticks_per_second: f64,
    /// samples the plant refused (wrong sender, stale tick, non-finite, ...): 0 in-process
    pub rejected_samples: u64,
    /// the refusals per receiver and reason
    pub rejected: BTreeMap<String, Rejected>,
    /// wall time per tick, processes only (null in-process)
    pub tick_wall_us: Option<TickWall>,
    /// graph epochs that took effect during the run (live edits)
    pub epochs: Vec<EpochRecord>,
    /// graph edits refused during the run
    pub rejected_edits: Vec<RejectedEdit>,
    /// the `[faults]` policies the run flew with
    pub fault_policy: topology::FaultPolicy,
    /// the `[laws]` flown (boundary layer, control period)
    pub laws: topology::Laws,
    /// the `[disturbance]` flown (link delay, position noise and its seed)
    pub disturbance: topology::Disturbance,
    /// agents that died, went silent, came back, or were cut off from the leader
    pub faults: Vec<FaultEvent>,
    /// missed ticks, late commands and data ages of a real-time run (null otherwise)
    pub realtime: Option<RealtimeReport>,
    /// where the processes ran (null in-process)
    pub placement: Option<Placement>,
    /// the telemetry stream: frames published, frames observers could not take (null
    /// in-process)
    #[serde(default)]
    pub telemetry: Option<crate::telemetry::TelemetryReport>,
    /// the hosts of a swarm that spans hosts, with the age of their data on arrival at
    /// the plant's host (absent on one host)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hosts: Option<Vec<HostReport>>,
}

/// Percentiles of an age, ms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AgeMs {
    /// median
    pub p50: f64,
    /// 99th percentile
    pub p99: f64,
    /// largest
    pub max: f64,
}

/// One host of `summary.json`'s `hosts`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostReport {
    /// its name in the graph file
    pub name: String,
    /// the agent ids that run there (0 = the leader)
    pub members: Vec<usize>,
    /// the age its data had on arrival at the plant's host, from its bridge's Zenoh
    /// timestamp to the plant's host's bridge (null for the plant's own host, and when
    /// nothing came): what crossing hosts adds to a neighbour's age
    pub remote_age_ms: Option<AgeMs>,
}

impl HostReport {
    /// The hosts of `d`, with the ages per host (µs, as [`wire::plant::PlantSide::host_ages`]
    /// gives them).
    pub fn of(d: &topology::Deployment, ages_us: &[Option<[u32; 3]>]) -> Vec<Self> {
        d.hosts
            .iter()
            .enumerate()
            .map(|(h, host)| HostReport {
                name: host.name.clone(),
                members: d.members_of(h),
                remote_age_ms: ages_us.get(h).copied().flatten().map(|a| AgeMs {
                    p50: f64::from(a[0]) / 1000.0,
                    p99: f64::from(a[1]) / 1000.0,
                    max: f64::from(a[2]) / 1000.0,
                }),
            })
            .collect()
    }
}

impl Summary {
    /// Reads a run directory's `summary.json`.
    pub fn load(dir: &Path) -> Result<Self, String> {
        let path = dir.join("summary.json");
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| {
            format!(
                "{}: {e}: not a summary of this version; run the swarm again to get one",
                path.display()
            )
        })
    }
}

/// How a run went, beyond what the recorder saw tick by tick: what [`Recorder::finish`]
/// adds to the summary.
#[derive(Debug, Clone, Default)]
pub struct RunFacts {
    /// wall-clock time of the run, s
    pub wall_seconds: f64,
    /// refusals per receiver
    pub rejected: BTreeMap<String, Rejected>,
    /// wall time per tick (processes only)
    pub tick_wall_us: Option<TickWall>,
    /// epochs that took effect
    pub epochs: Vec<EpochRecord>,
    /// edits refused
    pub rejected_edits: Vec<RejectedEdit>,
    /// fault events
    pub faults: Vec<FaultEvent>,
    /// the real-time report
    pub realtime: Option<RealtimeReport>,
    /// where the processes ran
    pub placement: Option<Placement>,
    /// the telemetry counts
    pub telemetry: Option<crate::telemetry::TelemetryReport>,
    /// the hosts, when the swarm spans hosts
    pub hosts: Option<Vec<HostReport>>,
    /// the last tick flown when the run stopped early (None: it ran to the end)
    pub last_tick: Option<u64>,
}

/// The values of one tick that every mode computes and the record keeps, index = agent
/// id (0 = leader): the commands as the agents sent them, the inputs as the plant applies
/// them, and the internal states the agents reported.
#[derive(Debug, Clone)]
pub struct TickState<const D: usize> {
    /// `u_i(k)` as commanded
    pub commanded: Vec<SVector<f64, D>>,
    /// `sat(u_i(k))` as applied
    pub applied: Vec<SVector<f64, D>>,
    /// `gamma_hat_i(k)` (gamma for the leader)
    pub gamma_hat: Vec<f64>,
    /// `alpha_i(k)`, None for the leader and the static protocol
    pub alpha: Vec<Option<f64>>,
}

impl<const D: usize> TickState<D> {
    /// Zero commands, the initial internal states of the file.
    pub fn new(swarm: &Swarm) -> Self {
        let n = swarm.n();
        let mut gamma_hat = vec![swarm.leader.gamma; n + 1];
        for f in &swarm.followers {
            gamma_hat[f.id] = f.gamma0;
        }
        Self {
            commanded: vec![SVector::zeros(); n + 1],
            applied: vec![SVector::zeros(); n + 1],
            gamma_hat,
            alpha: vec![None; n + 1],
        }
    }

    /// Takes agent `i`'s command message.
    pub fn take(&mut self, i: usize, c: &CommandMsg) {
        self.commanded[i] = SVector::from_fn(|r, _| c.u[r]);
        self.gamma_hat[i] = c.gamma_hat;
        self.alpha[i] = c.alpha();
    }

    /// Step 3's input: every command saturated with its agent's own bound.
    pub fn saturate<const N: usize>(&mut self, plant: &Plant<D, N>) {
        for i in 0..self.commanded.len() {
            self.applied[i] = plant.saturate(i, &self.commanded[i]);
        }
    }
}

/// `P` for the record: symmetrised (the solver's rounding leaves a difference of 1e-33
/// between `p_ij` and `p_ji`) and with entries below rounding, relative to the largest,
/// written as 0.
fn clean_symmetric(p: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    let scale = p.amax();
    (0..p.nrows())
        .map(|r| {
            (0..p.ncols())
                .map(|c| {
                    let v = 0.5 * (p[(r, c)] + p[(c, r)]);
                    if v.abs() <= 1e-14 * scale {
                        0.0
                    } else {
                        v
                    }
                })
                .collect()
        })
        .collect()
}

/// "Stays below `tol` from some tick to the end": remembers the last tick at or above it.
#[derive(Debug, Clone, Copy, Default)]
struct Settle {
    last_bad: Option<u64>,
}

impl Settle {
    fn observe(&mut self, k: u64, value: f64, tol: f64) {
        if value.is_nan() || value >= tol {
            self.last_bad = Some(k);
        }
    }

    fn at(&self, last_tick: u64, dt: f64) -> Option<f64> {
        match self.last_bad {
            None => Some(0.0),
            Some(k) if k >= last_tick => None,
            Some(k) => Some(topology::tick_time(k + 1, dt)),
        }
    }
}

/// Writes `trajectory.csv` as the run goes and folds every tick into the summary.
pub struct Recorder<const D: usize, const N: usize> {
    dir: PathBuf,
    /// the trajectory file (None: summarising a record that exists already)
    csv: Option<File>,
    /// whole ticks of rows not yet written
    pending: Vec<u8>,
    flushed: Instant,
    line: String,
    dt: f64,
    last_tick: u64,
    record_every: u64,
    gamma: f64,
    delta: f64,
    offsets: Vec<SVector<f64, D>>,
    initial_offsets: Vec<Vec<f64>>,
    /// decimals of dt, those of every time written
    time_decimals: usize,
    settle_01: Settle,
    settle_001: Settle,
    settle_gamma: Settle,
    final_errors: Vec<f64>,
    max_abs_input: Vec<f64>,
    saturated: Vec<bool>,
    final_alpha: Vec<Option<f64>>,
    /// the previous tick's applied input, and the sign changes since half-time
    last_u: Vec<SVector<f64, D>>,
    sign_changes: Vec<u64>,
    /// the ticks the sign changes were counted between (from the tick before the first
    /// counted one to the last)
    counted: Option<(u64, u64)>,
    /// the previous tick folded in
    prev_k: u64,
}

impl<const D: usize, const N: usize> Recorder<D, N> {
    /// Takes the formation offsets of `swarm` for `e_i` (a new graph epoch).
    pub fn offsets_from(&mut self, swarm: &Swarm) {
        for f in &swarm.followers {
            self.offsets[f.id] = SVector::from_fn(|k, _| f.offset[k]);
        }
    }

    /// Creates `dir` (if needed) and `dir/trajectory.csv` with its header, and keeps a
    /// copy of the graph file and the mode for `plant-sim summarize`. Fails here, before
    /// anything flies, when the directory cannot be written.
    pub fn create(dir: &Path, swarm: &Swarm, mode: Mode) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join(GRAPH_COPY), &swarm.source)?;
        std::fs::write(
            dir.join(RUN_INFO),
            serde_json::json!({ "mode": mode }).to_string(),
        )?;
        let mut rec = Self::summarising(dir, swarm);
        let mut csv = File::create(dir.join("trajectory.csv"))?;
        let axes = ["x", "y", "z"];
        let mut header = String::from("t,agent");
        for a in &axes[..D] {
            write!(header, ",p{a}").ok();
        }
        if swarm.model == Model::DoubleIntegrator {
            for a in &axes[..D] {
                write!(header, ",v{a}").ok();
            }
        }
        for a in &axes[..D] {
            write!(header, ",u{a}").ok();
        }
        header.push_str(",gamma_hat,alpha,epoch\n");
        csv.write_all(header.as_bytes())?;
        rec.csv = Some(csv);
        Ok(rec)
    }

    /// A recorder that writes no trajectory: it folds ticks read back from one into the
    /// summary (`plant-sim summarize`).
    pub fn summarising(dir: &Path, swarm: &Swarm) -> Self {
        let n = swarm.n();
        let mut offsets = vec![SVector::zeros(); n + 1];
        for f in &swarm.followers {
            offsets[f.id] = SVector::from_fn(|k, _| f.offset[k]);
        }
        Self {
            dir: dir.to_path_buf(),
            csv: None,
            pending: Vec::with_capacity(FLUSH_BYTES + 4096),
            flushed: Instant::now(),
            line: String::with_capacity(256),
            dt: swarm.dt,
            last_tick: swarm.ticks(),
            record_every: swarm.record_every,
            gamma: swarm.leader.gamma,
            delta: swarm.delta,
            offsets,
            initial_offsets: swarm.followers.iter().map(|f| f.offset.clone()).collect(),
            time_decimals: topology::dt_decimals(swarm.dt),
            settle_01: Settle::default(),
            settle_001: Settle::default(),
            settle_gamma: Settle::default(),
            final_errors: vec![0.0; n + 1],
            max_abs_input: vec![0.0; n + 1],
            saturated: vec![false; n + 1],
            final_alpha: vec![None; n + 1],
            last_u: vec![SVector::zeros(); n + 1],
            sign_changes: vec![0; n + 1],
            counted: None,
            prev_k: 0,
        }
    }

    /// `|e_i|` of the tick folded in last, index = agent id (0 for the leader).
    pub fn errors(&self) -> &[f64] {
        &self.final_errors
    }

    /// Writes the rows kept so far (whole ticks) to the trajectory file.
    fn write_pending(&mut self) -> io::Result<()> {
        if let Some(f) = &mut self.csv {
            if !self.pending.is_empty() {
                f.write_all(&self.pending)?;
            }
        }
        self.pending.clear();
        self.flushed = Instant::now();
        Ok(())
    }

    /// Folds tick `k` into the summary and writes its rows when it is a recorded tick.
    /// `x` are the states `x_i(k)` and `ts` the tick's commands and internal states;
    /// `epoch` is the graph epoch in force.
    pub fn tick(
        &mut self,
        k: u64,
        x: &[SVector<f64, N>],
        ts: &TickState<D>,
        epoch: u32,
    ) -> io::Result<()> {
        let x0 = x[0];
        let mut max_e: f64 = 0.0;
        let mut max_g: f64 = 0.0;
        for (i, xi) in x.iter().enumerate().skip(1) {
            let xb = dynamics::xbar(xi, &self.offsets[i]);
            let e = (xb - x0).norm();
            self.final_errors[i] = e;
            max_e = max_e.max(e);
            max_g = max_g.max((ts.gamma_hat[i] - self.gamma).abs());
            let amax = ts.commanded[i].amax();
            if amax > self.max_abs_input[i] || amax.is_nan() {
                self.max_abs_input[i] = amax;
            }
            if amax > self.delta {
                self.saturated[i] = true;
            }
            self.final_alpha[i] = ts.alpha[i];
            if 2 * k > self.last_tick {
                let u = &ts.applied[i];
                let flips = u.iter().zip(self.last_u[i].iter());
                self.sign_changes[i] += flips.filter(|(a, b)| *a * *b < 0.0).count() as u64;
            }
            self.last_u[i] = ts.applied[i];
        }
        if 2 * k > self.last_tick {
            let from = self.counted.map_or(self.prev_k, |c| c.0);
            self.counted = Some((from, k));
        }
        self.prev_k = k;
        self.settle_01.observe(k, max_e, 0.1);
        self.settle_001.observe(k, max_e, 0.01);
        self.settle_gamma.observe(k, max_g, GAMMA_TOL);
        if k.is_multiple_of(self.record_every) || k == self.last_tick {
            let t = k as f64 * self.dt;
            let dec = self.time_decimals;
            for (i, xi) in x.iter().enumerate() {
                self.line.clear();
                // t from k and dt, to dt's decimals: 30.06, not 30.060000000000002
                write!(self.line, "{t:.dec$},{i}").ok();
                for c in xi.iter() {
                    write!(self.line, ",{c}").ok();
                }
                for c in ts.applied[i].iter() {
                    write!(self.line, ",{c}").ok();
                }
                write!(self.line, ",{}", ts.gamma_hat[i]).ok();
                match ts.alpha[i] {
                    Some(a) => write!(self.line, ",{a}").ok(),
                    None => write!(self.line, ",").ok(),
                };
                writeln!(self.line, ",{epoch}").ok();
                if self.csv.is_some() {
                    self.pending.extend_from_slice(self.line.as_bytes());
                }
            }
        }
        // at a tick's end: the file never holds half a tick
        if self.pending.len() >= FLUSH_BYTES
            || (k.is_multiple_of(64) && self.flushed.elapsed() >= FLUSH_EVERY)
        {
            self.write_pending()?;
        }
        Ok(())
    }

    /// Flushes the trajectory and writes `summary.json`, once, with every section:
    /// `swarm` is the graph in force at the end, `facts` what the run adds.
    pub fn finish(mut self, swarm: &Swarm, mode: Mode, facts: RunFacts) -> io::Result<Summary> {
        if let Some(k) = facts.last_tick {
            // an early stop: the settle times run to the last tick flown
            self.last_tick = k;
        }
        self.write_pending()?;
        let p = topology::analysis::riccati_p(swarm, swarm.epsilon)
            .map_err(|e| io::Error::other(e.to_string()))?;
        let followers: Vec<FollowerSummary> = (1..=swarm.n())
            .map(|i| FollowerSummary {
                id: i,
                final_error: self.final_errors[i],
                max_abs_input: self.max_abs_input[i],
                saturated: self.saturated[i],
                input_sign_changes_per_s: match self.counted {
                    // from the tick before half-time to the last one folded in
                    Some((from, to)) if to > from => {
                        self.sign_changes[i] as f64 / ((to - from) as f64 * self.dt)
                    }
                    _ => 0.0,
                },
                final_alpha: self.final_alpha[i],
                offset: self.offsets[i].iter().copied().collect(),
            })
            .collect();
        let ticks = facts.last_tick.unwrap_or(swarm.ticks());
        let wall_seconds = facts.wall_seconds;
        let summary = Summary {
            name: swarm.name.clone(),
            mode,
            complete: facts.last_tick.is_none(),
            protocol: swarm.protocol.to_string(),
            n: swarm.n(),
            dim: swarm.dim,
            gamma: swarm.leader.gamma,
            delta: swarm.delta,
            edges: swarm.graph.edges().iter().map(|e| [e.from, e.to]).collect(),
            epsilon: swarm.epsilon,
            dt: swarm.dt,
            duration: swarm.duration,
            ticks,
            P: clean_symmetric(&p),
            lambda_min_L1: swarm.graph.lambda_min_l1(),
            mu2: match swarm.protocol {
                Protocol::Static => swarm.mu2_value(),
                Protocol::Adaptive => None,
            },
            gamma_converged_at: self.settle_gamma.at(self.last_tick, self.dt),
            settled_0_1_at: self.settle_01.at(self.last_tick, self.dt),
            settled_0_01_at: self.settle_001.at(self.last_tick, self.dt),
            final_max_error: followers.iter().map(|f| f.final_error).fold(0.0, f64::max),
            followers,
            initial_offsets: std::mem::take(&mut self.initial_offsets),
            wall_seconds,
            ticks_per_second: if wall_seconds > 0.0 {
                ticks as f64 / wall_seconds
            } else {
                0.0
            },
            rejected_samples: facts.rejected.get(PLANT_RECEIVER).map_or(0, |r| r.total()),
            rejected: facts.rejected,
            tick_wall_us: facts.tick_wall_us,
            epochs: facts.epochs,
            rejected_edits: facts.rejected_edits,
            fault_policy: swarm.faults,
            laws: swarm.laws,
            disturbance: swarm.disturbance,
            faults: facts.faults,
            realtime: facts.realtime,
            placement: facts.placement,
            telemetry: facts.telemetry,
            hosts: facts.hosts,
        };
        let json = serde_json::to_string_pretty(&summary).map_err(io::Error::other)?;
        std::fs::write(self.dir.join("summary.json"), json + "\n")?;
        Ok(summary)
    }
}

/// A short human summary of a run, as the scripts print it at the end.
pub fn describe(s: &Summary) -> String {
    let t = |x: Option<f64>| x.map_or("never".to_string(), |t| format!("{t:.3} s"));
    let mut out = format!(
        "{} ({}, {}, N = {}): {} ticks in {:.2} s wall ({:.0} ticks/s){}\n",
        s.name,
        s.mode,
        s.protocol,
        s.n,
        s.ticks,
        s.wall_seconds,
        s.ticks_per_second,
        if s.complete {
            ""
        } else {
            " - INCOMPLETE: the run stopped early; this is what was flown"
        }
    );
    writeln!(
        out,
        "  gamma_hat within 1e-3 of gamma from {}; max error < 0.1 from {}, < 0.01 from {}; final max error {:.3e}",
        t(s.gamma_converged_at),
        t(s.settled_0_1_at),
        t(s.settled_0_01_at),
        s.final_max_error
    )
    .ok();
    for f in &s.followers {
        writeln!(
            out,
            "  follower {}: final error {:.3e}, largest commanded |u| {:.3}{}{}",
            f.id,
            f.final_error,
            f.max_abs_input,
            if f.saturated {
                format!(" (above Delta = {}: clipped)", s.delta)
            } else {
                String::new()
            },
            f.final_alpha
                .map_or(String::new(), |a| format!(", alpha {a:.4}"))
        )
        .ok();
    }
    for e in &s.faults {
        writeln!(
            out,
            "  fault at t = {:.3} s: {} {}",
            e.t,
            e.who(),
            e.event.as_str()
        )
        .ok();
    }
    if let Some(r) = &s.realtime {
        let ticks = r.agent_ticks.max(1) as f64;
        let pct = 100.0 * r.missed_ticks as f64 / ticks;
        writeln!(
            out,
            "  real time: {} of {} agent-ticks missed ({pct:.2} %), {} late commands, {} plant overruns; neighbour data age p50 {:.3} ms, p99 {:.3} ms",
            r.missed_ticks, ticks as u64, r.late_commands, r.plant_overruns, r.age_ms_p50, r.age_ms_p99
        )
        .ok();
        if !r.kept_up {
            writeln!(
                out,
                "  WARNING: this was not a real-time flight: the swarm missed {pct:.1} % of its agent-ticks (more than {} %), so commands were held and the trajectory is not what the laws fly at dt; run in lockstep, lengthen dt, or use more cores",
                KEPT_UP_PERCENT
            )
            .ok();
        }
    }
    out
}

/// A real-time run that missed more than this share of its agent-ticks, %, was no
/// real-time flight: `summary.json` says so (`realtime.kept_up`) and the console warns.
pub const KEPT_UP_PERCENT: f64 = 5.0;
