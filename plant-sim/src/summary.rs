//! The schema of `summary.json`: [`Summary`] first, then the types of its fields in the
//! order they appear, with the constants that give some of them their meaning. The recorder
//! ([`crate::record`]) fills a [`Summary`] and the plant, `plant-sim summarize`, the
//! figures and the study read one back, so the file's bytes are decided here and only
//! here: a field's place in its struct is its place in the file.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};
use swarm_shell::placement::Placement;
use topology::Mode;
use wire::faults::FaultEvent;
use wire::reject::Rejected;

use crate::filter_book::FilterReport;
use crate::separation::SeparationReport;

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
    /// how close any two vehicles came, over every tick flown (take-off and landing
    /// included; only the recorded ticks in a summary `plant-sim summarize` rebuilt), and
    /// with `[safety]` each conflict
    #[serde(default)]
    pub separation: SeparationReport,
    /// what the followers' safety filters did (`[safety] filter = "cbf"`; absent
    /// without one)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety_filter: Option<FilterReport>,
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
    /// the followers whose law the plant flew in their place (`dead_follower = "law"`),
    /// absent when it flew none
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub taken_over: Vec<TakenOver>,
    /// missed ticks, late commands and data ages of a real-time run (null otherwise)
    pub realtime: Option<RealtimeReport>,
    /// where the processes ran (null in-process)
    pub placement: Option<Placement>,
    /// the telemetry stream: frames published, frames observers could not take (null
    /// in-process)
    #[serde(default)]
    pub telemetry: Option<TelemetryReport>,
    /// the hosts of a swarm that spans hosts, with the age of their data on arrival at
    /// the plant's host (absent on one host)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hosts: Option<Vec<HostReport>>,
    /// the quadrotors of `model = "quadrotor"`: how each tracked its reference and how
    /// far it flew from the ideal double-integrator run (absent for the other models)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicles: Option<VehiclesReport>,
}

/// The `vehicles` section: the `[vehicle]` table flown and, per vehicle, the protocol's
/// run (take-off and landing excluded) as the paper's Fig. 8 and 14 measure it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehiclesReport {
    /// the built-in parameter set
    pub params: String,
    /// the parameters the file overrides
    pub overridden: Vec<String>,
    /// `"reference"` or `"measured"`
    pub feedback: String,
    /// RK4 steps per tick
    pub substeps: u32,
    /// the held height of `dim = 2` (null for `dim = 3`)
    pub altitude: Option<f64>,
    /// the take-off and landing speed (null: the vehicles start and end hovering)
    pub takeoff_speed: Option<f64>,
    /// how long the take-off took until every vehicle was at its start, s
    pub takeoff_seconds: f64,
    /// how long the landing took until every vehicle was on the ground, rotors stopped, s
    pub landing_seconds: f64,
    /// index = agent id (0 = the leader)
    pub per_agent: Vec<VehicleSummary>,
}

/// One vehicle over the protocol's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleSummary {
    /// agent id
    pub agent: usize,
    /// the largest `|p - p_ref|` over the axes its setpoint has a position for, m
    pub tracking_error_max: f64,
    /// its root mean square over every tick, m
    pub tracking_error_rms: f64,
    /// the largest distance of the flown position from the ideal double-integrator run
    /// of the same file at the same tick, m
    pub deviation_from_ideal_max: f64,
    /// the largest angle between body z and world z, degrees
    pub max_tilt_deg: f64,
    /// ticks at which a rotor command lay outside the rotor range (clipped)
    pub rotor_saturated_ticks: u64,
    /// a real (or MAVLink-simulated) vehicle's flight sequence as it went: connect, arm,
    /// take-off, holds, landing, a pilot's takeover (none for the plant's own vehicles)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<VehicleEvent>,
}

/// One step of a vehicle's flight sequence, or a safety action, as it happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleEvent {
    /// protocol time, s (negative before `t = 0`: connect, arm, take-off)
    pub t: f64,
    /// what happened, one word of a fixed set (docs/real-vehicles.md): `connected`,
    /// `streaming`, `armed`, `offboard`, `guided`, `takeoff`, `at_start`, `hold`,
    /// `fence_hold`, `link_silent`, `pilot_took_over`, `land`, `landed`, `disarmed`, ...
    pub event: String,
    /// what the vehicle said or why, for the reader
    pub detail: String,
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

/// The vehicles' lines of [`describe`]: the table flown, take-off and landing, and the
/// worst vehicle of each figure (the figures per vehicle are in `summary.json`).
fn describe_vehicles(out: &mut String, v: &VehiclesReport) {
    let phases = match v.takeoff_speed {
        Some(s) => format!(
            "; take-off {:.2} s, landing {:.2} s at {s} m/s",
            v.takeoff_seconds, v.landing_seconds
        ),
        None => String::new(),
    };
    writeln!(
        out,
        "  vehicles: {} quadrotors, feedback {}, {} RK4 substep(s){phases}",
        v.params, v.feedback, v.substeps
    )
    .ok();
    let worst = |f: fn(&VehicleSummary) -> f64| {
        v.per_agent
            .iter()
            .map(|a| (a.agent, f(a)))
            .fold((0, f64::NEG_INFINITY), |w, x| if x.1 > w.1 { x } else { w })
    };
    let (te, tei) = worst(|a| a.tracking_error_max);
    let (de, dei) = worst(|a| a.deviation_from_ideal_max);
    let (ti, tii) = worst(|a| a.max_tilt_deg);
    let clipped: u64 = v.per_agent.iter().map(|a| a.rotor_saturated_ticks).sum();
    writeln!(
        out,
        "  vehicles: tracking error max {tei:.4} m (agent {te}), deviation from the ideal run max {dei:.4} m (agent {de}), tilt max {tii:.1} deg (agent {ti}), {clipped} clipped rotor command(s)"
    )
    .ok();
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
    if let Some(line) = s.separation.line() {
        writeln!(out, "  {line}").ok();
    }
    if let Some(f) = &s.safety_filter {
        writeln!(out, "  {}", f.line()).ok();
    }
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
    if let Some(v) = &s.vehicles {
        describe_vehicles(&mut out, v);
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
    for o in &s.taken_over {
        writeln!(
            out,
            "  the plant flew agent-{}'s law for {:.3} s, from t = {:.3} s to {:.3} s",
            o.agent,
            o.ticks as f64 * s.dt,
            o.first_t,
            o.last_t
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

/// The plant's name as a receiver in `summary.json`'s `rejected`.
pub const PLANT_RECEIVER: &str = "plant-sim";

/// Tolerance of "gamma converged" in `summary.json`.
pub const GAMMA_TOL: f64 = 1e-3;

/// A real-time run that missed more than this share of its agent-ticks, %, was no
/// real-time flight: `summary.json` says so (`realtime.kept_up`) and the console warns.
pub const KEPT_UP_PERCENT: f64 = 5.0;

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

/// A follower whose law the plant flew in its place (`[faults] dead_follower = "law"`):
/// while it was given up, or in real time while its newest command was stale.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct TakenOver {
    /// agent id
    pub agent: usize,
    /// ticks the plant flew it
    pub ticks: u64,
    /// the first of them, s
    pub first_t: f64,
    /// the last of them, s
    pub last_t: f64,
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
    pub fn from_nanos(ns: &crate::samples::Samples) -> Option<Self> {
        if ns.is_empty() {
            return None;
        }
        let (p50, p99, max) = ns.quantiles(1e3);
        Some(Self { p50, p99, max })
    }
}

/// A graph epoch that took effect, as `summary.json` lists it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EpochRecord {
    /// epoch number (the initial graph is 0)
    pub epoch: u32,
    /// simulated time it took effect, s
    pub t: f64,
    /// the tick it took effect
    pub tick: u64,
    /// directed edges added, `[from, to]`
    pub edges_added: Vec<[usize; 2]>,
    /// directed edges removed
    pub edges_removed: Vec<[usize; 2]>,
    /// followers whose formation offset changed
    pub offsets_changed: Vec<usize>,
    /// true when the leader's input profile changed
    pub leader_input_changed: bool,
    /// mu2 in force from then on (static protocol)
    pub mu2: Option<f64>,
    /// every follower's offset `p_di` from then on, index = id - 1 (what the figures need
    /// to draw the errors of each epoch against its own formation)
    pub offsets: Vec<Vec<f64>>,
}

/// An edit that was refused, and why.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RejectedEdit {
    /// simulated time the edit was seen, s
    pub t: f64,
    /// the messages, `file:line:col: ...`
    pub error: String,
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

/// What the plant's telemetry counted, for `summary.json`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TelemetryReport {
    /// frames published (to at least one observer)
    pub frames: u64,
    /// frames an observer did not get because its buffer was full, summed over observers
    pub dropped: u64,
    /// most observers attached at once
    pub observers_max: usize,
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
