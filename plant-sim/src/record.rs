//! The run directory: `trajectory.csv` and `summary.json`, the output contract of every
//! mode. The plant is the one place that sees every state, so it keeps the record; the
//! agents report `gamma_hat_i` and `alpha_i` with their commands for it. What
//! `summary.json` holds is [`crate::summary`]; the [`Recorder`] fills it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::SVector;
use swarm_shell::placement::Placement;
use topology::math::dynamics;
use topology::{Mode, Protocol, Swarm};
use wire::faults::FaultEvent;
use wire::reject::Rejected;
use wire::CommandMsg;

use crate::filter_book::FilterBook;
use crate::fleet::Fleet;
use crate::plant::Plant;
use crate::separation::Separation;
use crate::summary::{
    EpochRecord, FollowerSummary, HostReport, RealtimeReport, RejectedEdit, Summary, TakenOver,
    TelemetryReport, TickWall, GAMMA_TOL, PLANT_RECEIVER,
};
use crate::vehicles::{positions, FlightError, VehicleRecord};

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
    /// the followers the plant flew (`dead_follower = "law"`)
    pub taken_over: Vec<TakenOver>,
    /// the real-time report
    pub realtime: Option<RealtimeReport>,
    /// where the processes ran
    pub placement: Option<Placement>,
    /// the telemetry counts
    pub telemetry: Option<TelemetryReport>,
    /// the hosts, when the swarm spans hosts
    pub hosts: Option<Vec<HostReport>>,
    /// the last tick flown when the run stopped early (None: it ran to the end)
    pub last_tick: Option<u64>,
}

impl RunFacts {
    /// A run that stopped before its first tick (the vehicles' start failed): what took
    /// `wall_seconds`, nothing flown.
    pub fn before_start(wall_seconds: f64) -> Self {
        Self {
            wall_seconds,
            rejected: BTreeMap::new(),
            tick_wall_us: None,
            epochs: Vec::new(),
            rejected_edits: Vec::new(),
            faults: Vec::new(),
            taken_over: Vec::new(),
            realtime: None,
            placement: None,
            telemetry: None,
            hosts: None,
            last_tick: Some(0),
        }
    }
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
    /// what each follower's safety filter did with `u_i(k)`
    /// ([`wire::msg::CommandMsg::safety`]; 0 without a filter)
    pub safety: Vec<u32>,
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
            safety: vec![0; n + 1],
        }
    }

    /// Takes agent `i`'s command message.
    pub fn take(&mut self, i: usize, c: &CommandMsg) {
        self.commanded[i] = SVector::from_fn(|r, _| c.u[r]);
        self.gamma_hat[i] = c.gamma_hat;
        self.alpha[i] = c.alpha();
        self.safety[i] = c.safety;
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
    /// per follower, the rate of its offset while a `[[formation]]` change moves it
    offset_rates: Vec<SVector<f64, D>>,
    /// per follower (index = id), the changes of its offset
    changes: Vec<Vec<topology::math::formation::OffsetChange>>,
    /// the offsets the changes put in force at the tick folded in last ([`Recorder::moving`])
    moving: Vec<Option<SVector<f64, D>>>,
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
    /// `vehicles.csv` and the vehicles' book, under `model = "quadrotor"`
    vehicles: Option<VehicleRecord<D, N>>,
    /// how close the vehicles came, every tick flown
    separation: Separation,
    /// the positions of the tick folded in, the separation's input
    positions: Vec<[f64; 3]>,
    /// what the safety filters did, with `[safety] filter = "cbf"`
    filter: Option<FilterBook>,
}

impl<const D: usize, const N: usize> Recorder<D, N> {
    /// The conflicts so far (`[safety]`), for the telemetry's events.
    pub fn conflicts(&self) -> &[crate::separation::Conflict] {
        self.separation.conflicts()
    }

    /// Takes the formation offsets of `swarm` for `e_i` (a new graph epoch, in force
    /// from tick `k`): at once, or with `[live] transition` blended in as the followers
    /// blend them ([`agent::Follower::offset_to`]).
    pub fn offsets_from(&mut self, swarm: &Swarm, k: u64) {
        for f in &swarm.followers {
            match swarm.live.transition {
                Some(s) => {
                    topology::math::formation::retarget(
                        &self.initial_offsets[f.id - 1],
                        &mut self.changes[f.id],
                        &f.offset,
                        topology::tick_time(k, self.dt),
                        s,
                    );
                }
                None => self.offsets[f.id] = SVector::from_fn(|r, _| f.offset[r]),
            }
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
        if swarm.model.has_velocity() {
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
        rec.vehicles = VehicleRecord::create(dir, swarm)?;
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
            offset_rates: vec![SVector::zeros(); n + 1],
            moving: vec![None; n + 1],
            changes: std::iter::once(Vec::new())
                .chain(swarm.followers.iter().map(|f| f.changes.clone()))
                .collect(),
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
            vehicles: None,
            separation: Separation::new(n + 1, swarm.safety.map(|s| 2.0 * s.radius)),
            positions: Vec::with_capacity(n + 1),
            filter: swarm
                .safety
                .is_some_and(|s| s.filter == topology::SafetyFilter::Cbf)
                .then(|| FilterBook::new(n)),
        }
    }

    /// Flies the vehicles' take-off before tick 0 and records it; under
    /// `feedback = "measured"` the agents then start from their vehicles' states.
    pub fn take_off(&mut self, plant: &mut Plant<D, N>) -> Result<(), FlightError> {
        if let (Some(v), Some(f)) = (&mut self.vehicles, &mut plant.fleet) {
            v.take_off(f, &mut self.separation)?;
            f.measure(&mut plant.x);
        }
        Ok(())
    }

    /// Folds formation tick `k` of the vehicles in, after [`tick`](Self::tick): `ideal`
    /// is the ideal run's states `x_i(k)` ([`crate::reference::Ideal`], owned by the loop
    /// that steps the plant), which the vehicles' deviation is measured from. Nothing
    /// without vehicles; a vehicle record handed no fleet or no ideal run is an error
    /// (the three come from one graph file), never a tick silently left out.
    pub fn vehicles(
        &mut self,
        k: u64,
        fleet: Option<&Fleet>,
        ideal: Option<&[SVector<f64, N>]>,
    ) -> io::Result<()> {
        match (&mut self.vehicles, fleet, ideal) {
            (None, _, _) => Ok(()),
            (Some(v), Some(f), Some(x)) => {
                // what collides is the vehicle, not its reference
                self.separation
                    .observe(topology::tick_time(k, self.dt), &positions(f));
                v.tick(k, f, x)
            }
            (Some(_), f, x) => Err(io::Error::other(format!(
                "tick {k}: the vehicle record has {} and {} (plant-sim opens all three from the graph file)",
                if f.is_some() { "a fleet" } else { "no fleet" },
                if x.is_some() { "the ideal run" } else { "no ideal run" },
            ))),
        }
    }

    /// Flies the vehicles' landing after the last tick and records it.
    pub fn land(&mut self, plant: &mut Plant<D, N>) -> Result<(), FlightError> {
        if let (Some(v), Some(f)) = (&mut self.vehicles, &mut plant.fleet) {
            v.land(f, &mut self.separation)?;
        }
        Ok(())
    }

    /// The offsets `p_di(k)` of the tick folded in last of the followers whose
    /// `[[formation]]` changes move them, None for the others, index = agent id.
    pub fn moving(&self) -> &[Option<SVector<f64, D>>] {
        &self.moving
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
            if !self.changes[i].is_empty() {
                let m = topology::math::formation::motion(
                    &self.initial_offsets[i - 1],
                    &self.changes[i],
                    topology::tick_time(k, self.dt),
                );
                self.offsets[i] = SVector::from_fn(|r, _| m.p[r]);
                self.offset_rates[i] = SVector::from_fn(|r, _| m.v[r]);
                self.moving[i] = Some(self.offsets[i]);
            }
            let mut xb = dynamics::xbar(xi, &self.offsets[i]);
            if N == 2 * D && !self.changes[i].is_empty() {
                // the moving frame's velocity (docs/spec.md "Formation changes")
                for r in 0..D {
                    xb[D + r] -= self.offset_rates[i][r];
                }
            }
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
        if self.vehicles.is_none() {
            // the double integrators' positions (z = 0 in the plane); the quadrotors'
            // own come with the fleet, in `vehicles`
            self.positions.clear();
            self.positions.extend(
                x.iter()
                    .map(|xi| std::array::from_fn(|r| if r < D { xi[r] } else { 0.0 })),
            );
            self.separation
                .observe(topology::tick_time(k, self.dt), &self.positions);
        }
        if let Some(f) = &mut self.filter {
            f.observe(topology::tick_time(k, self.dt), &ts.safety);
        }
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
    pub fn finish(
        mut self,
        swarm: &Swarm,
        mode: Mode,
        facts: RunFacts,
        fleet: Option<&Fleet>,
    ) -> io::Result<Summary> {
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
            separation: self.separation.report(),
            safety_filter: self.filter.as_ref().map(FilterBook::report),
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
            taken_over: facts.taken_over,
            realtime: facts.realtime,
            placement: facts.placement,
            telemetry: facts.telemetry,
            hosts: facts.hosts,
            vehicles: match (&mut self.vehicles, fleet) {
                (Some(v), Some(f)) => Some(v.report(f)?),
                _ => None,
            },
        };
        let json = serde_json::to_string_pretty(&summary).map_err(io::Error::other)?;
        std::fs::write(self.dir.join("summary.json"), json + "\n")?;
        Ok(summary)
    }
}
