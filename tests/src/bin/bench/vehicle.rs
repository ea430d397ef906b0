//! The plant's cost of `model = "quadrotor"` (issue 26, item 6): what one Crazyflie costs
//! the plant per tick, next to the double integrator it replaces, measured in one run.
//!
//! - `vehicle_step_us`: the SE3 controller's `update` and `Quadrotor::step` (one RK4
//!   substep, dt = 1 ms) on the states and setpoints of a real flight: the paper's
//!   adaptive flight on Crazyflies (`graphs/paper-adaptive-flight-cf.toml`) flown in
//!   process, its take-off flown first, every vehicle's state and setpoint taken at evenly
//!   spaced ticks of the formation phase, so that the branches taken (rotor clipping,
//!   saturated inputs at the start) are the flight's. `zoh_step_us` is the double
//!   integrator's step (`topology::math::dynamics::zoh_step`) on the same ticks' agent
//!   states and applied inputs: the baseline. Each step is timed alone (p50, p99, with the
//!   clock's own cost, `clock_ns`), and the mean comes from an untimed pass over the same
//!   steps (no clock inside; see [`Means`]), block by block with the timed steps.
//! - `fleet_step_us`: `Fleet::command` and `Fleet::step` of the whole fleet of a random
//!   128-follower quadrotor swarm (`topology::generate`, `[vehicle] altitude = 1.0`), per
//!   vehicle (the tick's time over the 129 vehicles, the leader's included), each tick
//!   commanded from the states and inputs of the same swarm flown in process beside it.
//! - `in_process_128`: that swarm flown in process as a user flies it
//!   (`plant_sim::run_in_process`: the run directory, `vehicles.csv` and the ideal
//!   double-integrator run beside the flight included) and as the bare stepper
//!   (`plant_sim::reference::InProcess`, no record), against the same swarm as double
//!   integrators, alternating, in ticks/s and times real time at its dt.
//! - `flight_lockstep`: the paper's adaptive flight on Crazyflies as a swarm of processes
//!   in lockstep, next to the same file as double integrators (`model =
//!   "double-integrator"`, no `[vehicle]` table), alternating, ticks/s as the run's summary
//!   gives them (the formation's ticks over their wall time: the take-off, flown while the
//!   members join, and the landing are outside it).

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use hdrhistogram::Histogram;
use nalgebra::{SVector, Vector2};
use plant_sim::fleet::Fleet;
use plant_sim::reference::InProcess;
use serde_json::{json, Value};
use topology::generate::RandomSwarm;
use topology::math::dynamics::zoh_step;
use topology::{Model, Protocol, Swarm};
use vehicle::{Quadrotor, Se3Control, Setpoint, State};

use crate::harness::hist;
use crate::swarm::{run_processes, summary};

/// The paper's adaptive flight on Crazyflies, the flight the vehicle rows are taken from.
pub fn default_flight() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/paper-adaptive-flight-cf.toml")
}

/// Followers of the swarm of `fleet_step_us` and `in_process_128`.
pub const FLEET_N: usize = 128;

/// The seed of its random graph (the swarm rows' first graph of N = 128).
const FLEET_SEED: u64 = 42 + FLEET_N as u64;

/// Nanoseconds since `t0`, at least 1 (the histograms start at 1).
fn ns(t0: Instant) -> u64 {
    (t0.elapsed().as_nanos() as u64).max(1)
}

/// Steps per block of the vehicle rows' untimed passes.
const BLOCK: usize = 1000;

/// The untimed passes of one model, block by block.
#[derive(Default)]
struct Means {
    /// each block's time over its steps, ns
    blocks: Vec<f64>,
    /// all blocks' time, ns, and their steps
    total: f64,
    steps: usize,
}

impl Means {
    /// Times `pass`, `steps` steps with no clock inside.
    fn block(&mut self, steps: usize, pass: impl FnOnce()) {
        let t0 = Instant::now();
        pass();
        let el = t0.elapsed().as_nanos() as f64;
        self.blocks.push(el / steps.max(1) as f64);
        self.total += el;
        self.steps += steps;
    }

    /// The mean step, ns, two ways: the median of the blocks' means (what the step costs:
    /// a block in which another process took the core, which on a shared 2-core machine
    /// happens every few milliseconds, weighs as one block), and all blocks' time over
    /// their steps (with whatever preempted them).
    fn means(&self) -> (f64, f64) {
        (median(&self.blocks), self.total / self.steps.max(1) as f64)
    }
}

/// A histogram of ns as a row in us: p50, p99 (each step timed alone), the means of the
/// untimed passes ([`Means::means`]), the steps.
fn row_us(h: &Histogram<u64>, m: &Means) -> Value {
    let (mean, mean_all) = m.means();
    json!({
        "p50": h.value_at_quantile(0.5) as f64 / 1e3,
        "p99": h.value_at_quantile(0.99) as f64 / 1e3,
        "mean": mean / 1e3,
        "mean_all": mean_all / 1e3,
        "steps": h.len(),
    })
}

/// The states and inputs of a flight, at evenly spaced ticks of its formation phase.
struct Trace {
    /// each vehicle's state at a tick, before its controller's update
    states: Vec<State>,
    /// the setpoint its controller got at that tick
    setpoints: Vec<Setpoint>,
    /// its agent's double-integrator state `x_i(k)`
    x: Vec<SVector<f64, 4>>,
    /// its agent's applied input `sat(u_i(k))`
    u: Vec<Vector2<f64>>,
}

/// Flies `swarm` (2-D quadrotors) in process, take-off first, and keeps about `max`
/// (vehicle, tick) pairs of its formation phase, spread evenly over it.
fn trace(swarm: &Swarm, max: usize) -> Result<Trace> {
    if swarm.model != Model::Quadrotor || swarm.dim != 2 {
        bail!("the vehicle rows fly a 2-D quadrotor swarm");
    }
    let mut run = InProcess::<2, 4>::new(swarm)?;
    let dt = swarm.dt;
    {
        let fleet = run
            .plant
            .fleet
            .as_mut()
            .context("a quadrotor swarm has a fleet")?;
        fleet.take_off(dt, |_, _| {})?;
        fleet.measure(&mut run.plant.x);
    }
    let vehicles = swarm.n() + 1;
    let ticks = swarm.ticks();
    let stride = ((ticks as usize * vehicles) / max.max(1)).max(1) as u64;
    let mut t = Trace {
        states: Vec::new(),
        setpoints: Vec::new(),
        x: Vec::new(),
        u: Vec::new(),
    };
    for k in 0..ticks {
        run.compute(k);
        if k % stride == 0 {
            let fleet = run.plant.fleet.as_ref().expect("checked above");
            t.states.extend_from_slice(&fleet.states);
            t.setpoints.extend_from_slice(&fleet.setpoints);
            t.x.extend_from_slice(&run.plant.x);
            t.u.extend_from_slice(&run.ts.applied);
        }
        run.advance(k)?;
    }
    if t.states.is_empty() {
        bail!("the flight has no formation tick");
    }
    Ok(t)
}

/// The clock's own cost: an empty timed region, `count` times.
fn clock(count: usize) -> Histogram<u64> {
    let mut h = hist();
    for _ in 0..count {
        let t0 = Instant::now();
        let _ = h.record(ns(t0));
    }
    h
}

/// `vehicle_step_us`, `zoh_step_us` and `clock_ns` over `steps` steps of the flight in
/// `graph`, cycling over its trace.
pub fn vehicle_step(graph: &Path, steps: usize) -> Result<Value> {
    let swarm = Swarm::load(graph).with_context(|| format!("loading {}", graph.display()))?;
    let spec = swarm
        .vehicle
        .as_ref()
        .context("the flight has a [vehicle] table")?;
    let trace = trace(&swarm, steps.min(50_000))?;
    let model = Quadrotor::new(spec.params.clone())?;
    let control = Se3Control::new(&spec.params)?;
    let dt = swarm.dt;
    let len = trace.states.len();
    let steps = steps.max(1);
    // the quadrotor: update and step, one RK4 substep, as the plant does it with substeps = 1
    let quad = |i: usize| -> State {
        let s = black_box(&trace.states[i]);
        let cmd = control.update(s, black_box(&trace.setpoints[i]));
        model.step(s, &cmd.eta_c, dt, black_box(1))
    };
    let di = |i: usize| -> SVector<f64, 4> {
        zoh_step::<2, 4>(
            black_box(&trace.x[i]),
            black_box(&trace.u[i]),
            black_box(dt),
        )
    };
    let (mut hq, mut hd) = (hist(), hist());
    let (mut mq, mut md) = (Means::default(), Means::default());
    // warm-up: a tenth of the steps of each
    for j in 0..steps / 10 {
        black_box(quad(j % len));
        black_box(di(j % len));
    }
    // block by block, each step timed alone, then the same steps untimed, for each model:
    // every figure of a model measured under the same load of the machine's other core
    let mut j = 0;
    while j < steps {
        let end = (j + BLOCK).min(steps);
        for i in j..end {
            let t0 = Instant::now();
            black_box(quad(i % len));
            hq.record(ns(t0))?;
        }
        mq.block(end - j, || {
            (j..end).for_each(|i| {
                black_box(quad(i % len));
            })
        });
        for i in j..end {
            let t0 = Instant::now();
            black_box(di(i % len));
            hd.record(ns(t0))?;
        }
        md.block(end - j, || {
            (j..end).for_each(|i| {
                black_box(di(i % len));
            })
        });
        j = end;
    }
    let c = clock(steps);
    let mut q = row_us(&hq, &mq);
    q["what"] = json!("SE3 update + Quadrotor::step (1 RK4 substep), Crazyflie, dt = 1 ms");
    q["flight"] = json!(swarm.name);
    q["trace_pairs"] = json!(len);
    let mut d = row_us(&hd, &md);
    d["what"] = json!("topology::math::dynamics::zoh_step, the double integrator (baseline)");
    Ok(json!({
        "vehicle_step_us": q,
        "zoh_step_us": d,
        "clock_ns": { "p50": c.value_at_quantile(0.5), "p99": c.value_at_quantile(0.99) },
    }))
}

/// The random `n`-follower swarm of the fleet rows, as graph-file text: as double
/// integrators, or as quadrotors (`model = "quadrotor"`, `[vehicle] altitude = 1.0`).
pub fn fleet_swarm_text(n: usize, seconds: f64, quadrotor: bool) -> String {
    let name = format!(
        "bench-{}-fleet-{}",
        std::process::id(),
        if quadrotor { "cf" } else { "di" }
    );
    let mut g = RandomSwarm::new(&name, n, FLEET_SEED, Protocol::Adaptive);
    g.duration = seconds;
    let text = g.to_toml();
    if !quadrotor {
        return text;
    }
    text.replace("model = \"double-integrator\"", "model = \"quadrotor\"")
        .replacen("[leader]", "[vehicle]\naltitude = 1.0\n\n[leader]", 1)
}

/// Parses graph-file text written by the bench.
fn parse(text: &str, what: &str) -> Result<Swarm> {
    Swarm::parse(text, Path::new(what)).with_context(|| format!("the bench's {what}"))
}

/// `fleet_step_us`: `Fleet::command` and `Fleet::step` of the 128-follower fleet per
/// vehicle, over the `seconds` of its flight.
pub fn fleet_step(seconds: f64) -> Result<Value> {
    let swarm = parse(&fleet_swarm_text(FLEET_N, seconds, true), "fleet.toml")?;
    let mut run = InProcess::<2, 4>::new(&swarm)?;
    let mut fleet = Fleet::from_swarm(&swarm)?.context("a quadrotor swarm has a fleet")?;
    let dt = swarm.dt;
    let vehicles = fleet.states.len();
    let mut h = hist();
    let mut ticks_ns = Vec::new();
    let ticks = swarm.ticks();
    for k in 0..ticks {
        run.compute(k);
        let t0 = Instant::now();
        fleet.command(&run.plant.x, &run.ts.applied);
        fleet.step(dt, k as f64 * dt)?;
        let el = ns(t0);
        black_box(&fleet.states);
        ticks_ns.push(el as f64);
        h.record(el)?;
        run.advance(k)?;
    }
    let per = |ns: f64| ns / vehicles as f64 / 1e3;
    // as Means': the median of the means of blocks of 10 ticks, and the whole
    let blocks: Vec<f64> = ticks_ns
        .chunks(10)
        .map(|c| c.iter().sum::<f64>() / c.len() as f64)
        .collect();
    let all = ticks_ns.iter().sum::<f64>() / ticks_ns.len().max(1) as f64;
    Ok(json!({
        "n": FLEET_N,
        "vehicles": vehicles,
        "seed": FLEET_SEED,
        "ticks": h.len(),
        "p50": per(h.value_at_quantile(0.5) as f64),
        "p99": per(h.value_at_quantile(0.99) as f64),
        "mean": per(median(&blocks)),
        "mean_all": per(all),
        "tick_p50_us": h.value_at_quantile(0.5) as f64 / 1e3,
    }))
}

/// Ticks/s of the bare stepper on `swarm` (compute and advance, no record).
fn stepper<const D: usize, const N: usize>(swarm: &Swarm) -> Result<f64> {
    let mut run = InProcess::<D, N>::new(swarm)?;
    if let Some(f) = run.plant.fleet.as_mut() {
        f.take_off(swarm.dt, |_, _| {})?;
    }
    let ticks = swarm.ticks();
    let t0 = Instant::now();
    for k in 0..ticks {
        run.compute(k);
        run.advance(k)?;
    }
    Ok(ticks as f64 / t0.elapsed().as_secs_f64())
}

/// The median of `v` (the lower of the middle two).
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s.get((s.len().max(1) - 1) / 2).copied().unwrap_or(f64::NAN)
}

/// `in_process_128`: the 128-follower swarm in process as quadrotors and as double
/// integrators, `rounds` times each, alternating; run directories under `dir`.
pub fn in_process_128(seconds: f64, rounds: usize, dir: &Path) -> Result<Value> {
    let q = parse(&fleet_swarm_text(FLEET_N, seconds, true), "fleet-cf.toml")?;
    let d = parse(&fleet_swarm_text(FLEET_N, seconds, false), "fleet-di.toml")?;
    let (mut rq, mut rd, mut sq, mut sd) = (vec![], vec![], vec![], vec![]);
    for r in 0..rounds.max(1) {
        for (swarm, runs, steps, tag) in
            [(&q, &mut rq, &mut sq, "cf"), (&d, &mut rd, &mut sd, "di")]
        {
            let out = dir.join(format!("in-process-{tag}-{r}"));
            let s = plant_sim::run_in_process(swarm, &out)?;
            runs.push(s.ticks_per_second);
            steps.push(stepper::<2, 4>(swarm)?);
            let _ = std::fs::remove_dir_all(&out);
        }
    }
    let dt = q.dt;
    Ok(json!({
        "n": FLEET_N,
        "seed": FLEET_SEED,
        "dt": dt,
        "ticks": q.ticks(),
        "quadrotor_ticks_per_s": median(&rq),
        "double_integrator_ticks_per_s": median(&rd),
        "quadrotor_x_real_time": median(&rq) * dt,
        "double_integrator_x_real_time": median(&rd) * dt,
        "quadrotor_stepper_ticks_per_s": median(&sq),
        "double_integrator_stepper_ticks_per_s": median(&sd),
        "quadrotor_runs": rq,
        "double_integrator_runs": rd,
        "quadrotor_stepper_runs": sq,
        "double_integrator_stepper_runs": sd,
    }))
}

/// The flight's text for a lockstep run: named `name`, its duration `seconds` if given,
/// and as double integrators (`model = "double-integrator"`, the `[vehicle]` table
/// removed) when `double_integrator`.
pub fn flight_text(
    text: &str,
    name: &str,
    seconds: Option<f64>,
    double_integrator: bool,
) -> String {
    let mut out = String::new();
    let mut top = true;
    let mut in_vehicle = false;
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            top = false;
            in_vehicle = t.starts_with("[vehicle]");
        }
        if in_vehicle && double_integrator {
            continue;
        }
        let key = t.split('=').next().unwrap_or("").trim();
        let line = match (top, key) {
            (true, "name") => format!("name = \"{name}\""),
            (true, "duration") if seconds.is_some() => {
                format!("duration = {:?}", seconds.expect("matched"))
            }
            (true, "model") if double_integrator => "model = \"double-integrator\"".to_string(),
            _ => line.to_string(),
        };
        out.push_str(&line);
        out.push('\n');
    }
    out
}

/// `flight_lockstep`: the flight in `graph` in lockstep as quadrotors and as double
/// integrators, `rounds` times each, alternating (quadrotors first), into `dir`.
pub fn flight_lockstep(
    graph: &Path,
    seconds: Option<f64>,
    rounds: usize,
    dir: &Path,
) -> Result<Value> {
    let text =
        std::fs::read_to_string(graph).with_context(|| format!("reading {}", graph.display()))?;
    let pid = std::process::id();
    let mut files = Vec::new();
    for (tag, di) in [("cf", false), ("di", true)] {
        let name = format!("bench-{pid}-flight-{tag}");
        let t = flight_text(&text, &name, seconds, di);
        let s = parse(&t, &format!("{name}.toml"))?;
        if (s.model == Model::Quadrotor) == di {
            bail!("{}: the flight must fly quadrotors", graph.display());
        }
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, t)?;
        files.push((path, s.dt, s.ticks()));
    }
    let (mut rq, mut rd) = (vec![], vec![]);
    let mut identical = true;
    for r in 0..rounds.max(1) {
        let mut traj = Vec::new();
        for ((path, _, _), (runs, tag)) in files.iter().zip([(&mut rq, "cf"), (&mut rd, "di")]) {
            eprint!("flight lockstep {tag}, round {} ... ", r + 1);
            let out = dir.join(format!("flight-{tag}-{r}"));
            run_processes(path, &out, false)?;
            let s = summary(&out)?;
            let tps = s["ticks_per_second"].as_f64().unwrap_or(f64::NAN);
            eprintln!("{tps:.0} ticks/s");
            runs.push(tps);
            traj.push(std::fs::read(out.join("trajectory.csv"))?);
            let _ = std::fs::remove_dir_all(&out);
        }
        // under feedback = "reference" the agents fly the double integrator's law exactly
        identical &= traj[0] == traj[1];
    }
    let dt = files[0].1;
    Ok(json!({
        "graph": graph.file_name().map(|f| f.to_string_lossy().into_owned()),
        "ticks": files[0].2,
        "dt": dt,
        "rounds": rq.len(),
        "quadrotor_ticks_per_s": median(&rq),
        "double_integrator_ticks_per_s": median(&rd),
        "quadrotor_x_real_time": median(&rq) * dt,
        "double_integrator_x_real_time": median(&rd) * dt,
        "quadrotor_runs": rq,
        "double_integrator_runs": rd,
        "trajectory_identical": identical,
    }))
}
