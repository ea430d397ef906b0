//! The graph file: the one TOML file a user edits to describe a swarm.
//!
//! Parsing is strict (`deny_unknown_fields`) and validation collects every problem it
//! finds, each as a [`Diagnostic`] that names the file, line and column and says what to
//! change. Nothing here panics on any input: a bad file is the most common thing a user
//! will hand this program.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::math::graph::Graph;

mod check;
mod raw;

/// The decimals of `dt` as written (its shortest round-trip form): as many as a time
/// `k dt` needs.
pub fn dt_decimals(dt: f64) -> usize {
    let s = format!("{dt}");
    match s.split_once('.') {
        Some((_, frac)) if !s.contains('e') => frac.len(),
        _ => {
            let e = dt.log10().floor();
            if e < 0.0 {
                (-e) as usize
            } else {
                0
            }
        }
    }
    .min(12)
}

/// The time of tick `k`, `k dt`, rounded to the decimals of `dt`: 30.06 rather than
/// 30.060000000000002, in every record a person reads.
pub fn tick_time(k: u64, dt: f64) -> f64 {
    let t = k as f64 * dt;
    let d = dt_decimals(dt);
    format!("{t:.d$}").parse().unwrap_or(t)
}

/// The shortest plant step `dt` a file may ask for, s: a microsecond. Shorter is no
/// step a clock can keep (a real-time period rounds to nothing), and a second of delay
/// or of recording would be more ticks than fit in memory.
pub const MIN_DT: f64 = 1e-6;

/// The longest plant step `dt`, s: a second. A control law sampled more slowly is no
/// longer the continuous law the paper analyses, and a tick is a `Duration` the
/// real-time loop sleeps.
pub const MAX_DT: f64 = 1.0;

/// The longest `[faults]` timeout, s: an hour. A process silent that long is gone, and
/// the timeouts become `Duration`s, which cannot hold every `f64`.
pub const MAX_TIMEOUT: f64 = 3_600.0;

/// Longest swarm name: it prefixes every shared-memory file and service name, whose
/// lengths are bounded.
pub const MAX_NAME: usize = 40;

/// Which of the paper's two protocols the followers run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// eq. 5: needs `lambda_min(L1)` (global), undirected follower graph (Theorem 1).
    Static,
    /// eq. 15, 16: fully distributed, directed graphs allowed (Theorem 2).
    Adaptive,
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Protocol::Static => "static",
            Protocol::Adaptive => "adaptive",
        })
    }
}

/// How a swarm is flown: the graph file picks lockstep or real time for the processes;
/// in-process is the single-process reference (`plant-sim in-process`), never a file's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Every agent and the plant in one process, no IPC: the reference run.
    InProcess,
    /// Separate processes, tick by tick, deterministic: equal to the reference.
    Lockstep,
    /// Separate processes against the wall clock.
    Realtime,
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Mode::InProcess => "in-process",
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        })
    }
}

/// A recording every run of the file keeps in its run directory (`record = [...]`, or
/// `scripts/swarm.sh --record` for both), made from the plant's telemetry by `swarm-view`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Recording {
    /// `run.rrd`, the Rerun recording (`rerun run.rrd`)
    Rrd,
    /// `run.mcap`, a ROS 2 bag (Foxglove, Lichtblick, `ros2 bag play`)
    Mcap,
}

impl fmt::Display for Recording {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Recording::Rrd => "rrd",
            Recording::Mcap => "mcap",
        })
    }
}

/// One machine of a swarm that spans hosts (`[[host]]`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Host {
    /// `[a-z0-9-]+`, unique: it names the host in key expressions, logs and summary.json
    pub name: String,
    /// the Zenoh endpoints (`tcp/<address>:<port>`, `tls/...`) its bridge listens on
    pub endpoints: Vec<String>,
}

/// Where every process of a swarm runs, when it spans hosts. Every host reads the same
/// file, so every bridge knows which edges cross hosts without asking anyone.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Deployment {
    /// the hosts in the file's order
    pub hosts: Vec<Host>,
    /// index into `hosts` of the plant's host
    pub plant: usize,
    /// index into `hosts` of each agent's host, by id (0 = the leader)
    pub agents: Vec<usize>,
    /// the certificates' directory (`[tls] dir`, relative to the graph file), when the
    /// bridges authenticate each other
    pub tls_dir: Option<PathBuf>,
}

impl Deployment {
    /// The agent ids on host `h`, increasing.
    pub fn members_of(&self, h: usize) -> Vec<usize> {
        (0..self.agents.len())
            .filter(|&i| self.agents[i] == h)
            .collect()
    }

    /// The index of the host called `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.hosts.iter().position(|h| h.name == name)
    }

    /// The names of the hosts, comma-separated, for messages.
    pub fn names(&self) -> String {
        let v: Vec<&str> = self.hosts.iter().map(|h| h.name.as_str()).collect();
        v.join(", ")
    }
}

/// The agents' dynamics (eq. 1, 2, 24).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Model {
    /// `x = [p; v]`, `u = a`: the UAV model of the paper.
    DoubleIntegrator,
    /// `x = p`, `u = v`.
    SingleIntegrator,
    /// The paper's flight architecture: the agents run the double-integrator law, and each
    /// agent's vehicle is a rigid-body quadrotor under its onboard controller (`[vehicle]`).
    Quadrotor,
}

impl Model {
    /// State dimension `n` for spatial dimension `d`.
    pub fn state_dim(self, d: usize) -> usize {
        match self {
            Model::DoubleIntegrator | Model::Quadrotor => 2 * d,
            Model::SingleIntegrator => d,
        }
    }

    /// The model the agents' law is designed for: a quadrotor's agents run the double
    /// integrator's law (the vehicles are the plant's business, not the law's).
    pub fn law(self) -> Model {
        match self {
            Model::Quadrotor => Model::DoubleIntegrator,
            m => m,
        }
    }

    /// Whether an agent's state carries a velocity (`x = [p; v]`).
    pub fn has_velocity(self) -> bool {
        self.law() == Model::DoubleIntegrator
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Model::DoubleIntegrator => "double-integrator",
            Model::SingleIntegrator => "single-integrator",
            Model::Quadrotor => "quadrotor",
        })
    }
}

/// `rho = num / den`, a ratio of odd integers in (1/2, 1) (eq. 4), kept as integers so
/// that the odd root of a negative number stays real.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OddRatio {
    /// odd numerator
    pub num: u32,
    /// odd denominator
    pub den: u32,
}

impl OddRatio {
    /// The ratio as a float.
    pub fn value(self) -> f64 {
        f64::from(self.num) / f64::from(self.den)
    }
}

impl fmt::Display for OddRatio {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.num, self.den)
    }
}

/// `mu2` of the static protocol (eq. 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mu2 {
    /// `1 / (2 lambda_min(L1))`, recomputed whenever the graph changes.
    Auto,
    /// A fixed value, checked to be at least the bound of Theorem 1.
    Value(f64),
}

/// The leader's input profile, validated; evaluated by the `leader` crate. Serialisable
/// because a live edit hands the leader its new profile over the link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum LeaderInput {
    /// `u_0 = 0`: the leader coasts.
    Zero,
    /// Per axis `amplitude_k * sin(omega_k * t + phase_k)`.
    Sine {
        /// amplitude per axis
        amplitude: Vec<f64>,
        /// angular frequency per axis, rad/s
        omega: Vec<f64>,
        /// phase per axis, rad
        phase: Vec<f64>,
    },
    /// The paper's 'Z': from the leader's start, straight legs through `points`, each flown
    /// rest-to-rest with acceleration `accel` and top speed `speed`; stop at the end.
    Zigzag {
        /// corner points, each of length `dim`
        points: Vec<Vec<f64>>,
        /// top speed on a leg, m/s
        speed: f64,
        /// acceleration magnitude, m/s^2, at most gamma
        accel: f64,
    },
    /// Feedback tracking of `points` in turn (the leader knows its own state), velocity
    /// towards the current point limited to `speed`, acceleration limited to gamma.
    Waypoints {
        /// points, each of length `dim`
        points: Vec<Vec<f64>>,
        /// cruise speed, m/s
        speed: f64,
    },
    /// A table `t,u0,u1[,u2]` held between rows (zero before the first row).
    Csv {
        /// the file, resolved against the graph file's folder
        path: PathBuf,
        /// `(t, u)` rows in increasing `t`
        rows: Vec<(f64, Vec<f64>)>,
    },
}

/// The leader as the graph file describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderSpec {
    /// `gamma`, the bound of the leader's input.
    pub gamma: f64,
    /// initial position
    pub p: Vec<f64>,
    /// initial velocity (empty for a single integrator)
    pub v: Vec<f64>,
    /// the input profile
    pub input: LeaderInput,
}

/// One follower as the graph file describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerSpec {
    /// id, 1..=N
    pub id: usize,
    /// initial position
    pub p: Vec<f64>,
    /// initial velocity (empty for a single integrator)
    pub v: Vec<f64>,
    /// `p_di`, the desired offset from the leader (eq. 25), at the start
    pub offset: Vec<f64>,
    /// the changes of this follower's offset (`[[formation]]`), in time order
    pub changes: Vec<crate::math::formation::OffsetChange>,
    /// `gamma_i(0)`, given or drawn from the observer seed
    pub gamma0: f64,
    /// `alpha_i(0) > 0` (adaptive protocol)
    pub alpha0: f64,
}

/// What the plant applies to a follower whose process died or went silent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DeadFollower {
    /// Decelerate at the follower's own input bound along its velocity until it is at
    /// rest, then hold it there (`math::dynamics::brake`): what an autopilot's failsafe
    /// does, hover where it was last told. A single integrator stops at once.
    Brake,
    /// Keep applying its last command: the zero-order hold the real-time plant applies
    /// to any late command anyway, so one rule covers a slow agent and a dead one.
    HoldLast,
    /// Apply zero input: the vehicle coasts at its last velocity.
    Zero,
    /// The plant flies the follower's own law in its place (eq. 5 or 15) from the states
    /// of the follower and its in-neighbours, with the `gamma_hat_i` and `alpha_i` the
    /// agent last reported, until its commands come back: a ground station's fallback,
    /// which has every vehicle's state anyway. Also taken in real time when a live
    /// agent's newest command is older than two control periods plus the link delay or
    /// 50 ms, whichever is longer, so that a cut host's vehicles never fly one stale
    /// sample of a switching input for seconds.
    Law,
}

/// What a follower does with a neighbour that is dead or silent past `neighbour_timeout`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SilentNeighbour {
    /// Leave it out of `zeta_i` and of the observer (the graph without that node).
    Drop,
    /// Keep using its last message.
    Hold,
}

impl fmt::Display for DeadFollower {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DeadFollower::Brake => "brake",
            DeadFollower::HoldLast => "hold_last",
            DeadFollower::Zero => "zero",
            DeadFollower::Law => "law",
        })
    }
}

impl fmt::Display for SilentNeighbour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SilentNeighbour::Drop => "drop",
            SilentNeighbour::Hold => "hold",
        })
    }
}

/// The `[faults]` section: how the swarm flies on when processes die. The leader is
/// never dropped: a follower that loses it keeps the formation relative to the leader's
/// last state, propagated with zero input (what the plant does to a dead leader).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultPolicy {
    /// the plant's rule for a dead follower's input
    pub dead_follower: DeadFollower,
    /// wall-clock seconds a neighbour may stay silent before `silent_neighbour` applies
    pub neighbour_timeout: f64,
    /// a follower's rule for a dead or silent neighbour
    pub silent_neighbour: SilentNeighbour,
    /// wall-clock seconds the plant waits for a live but silent agent before it applies
    /// `dead_follower` and goes on (lockstep); more than `neighbour_timeout`, so that an
    /// agent waiting out a dead neighbour is not taken for a silent one itself
    pub command_timeout: f64,
}

impl Default for FaultPolicy {
    fn default() -> Self {
        Self {
            dead_follower: DeadFollower::Brake,
            neighbour_timeout: 0.5,
            silent_neighbour: SilentNeighbour::Drop,
            command_timeout: 2.0,
        }
    }
}

impl FollowerSpec {
    /// `p_di(t)` and its first two derivatives: the offset of the file, moved by its
    /// `[[formation]]` changes.
    pub fn offset_motion(&self, t: f64) -> crate::math::formation::OffsetMotion {
        crate::math::formation::motion(&self.offset, &self.changes, t)
    }
}

impl FaultPolicy {
    /// `neighbour_timeout` as the `Duration` a member waits with.
    pub fn neighbour_wait(&self) -> Duration {
        seconds_or_never(self.neighbour_timeout)
    }

    /// `command_timeout` as the `Duration` the plant waits with.
    pub fn command_wait(&self) -> Duration {
        seconds_or_never(self.command_timeout)
    }
}

/// Seconds as a `Duration` that cannot panic: what [`Swarm::load`] accepts (at most
/// [`MAX_TIMEOUT`]) converts exactly; a policy built in code with a timeout too long for
/// a `Duration` waits for ever ([`Duration::MAX`]), and one that is not a positive number
/// does not wait at all.
fn seconds_or_never(x: f64) -> Duration {
    match Duration::try_from_secs_f64(x) {
        Ok(d) => d,
        Err(_) if x > 0.0 => Duration::MAX,
        Err(_) => Duration::ZERO,
    }
}

/// `[realtime] parent_wait`: how long a real-time follower waits for its parents'
/// messages of a tick before it commands with the freshest it has, as a fraction of the
/// period. Waiting gives the lockstep tick (every follower computes from its parents' data
/// of the same tick); not waiting saves a wake-up per follower per tick, which fast
/// periods need on small machines.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParentWait {
    /// half the period when the period is 2 ms or longer, else none
    Auto,
    /// this fraction of the period, in [0, 0.9]
    Fraction(f64),
}

/// The `[realtime]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RealtimePolicy {
    /// see [`ParentWait`]
    pub parent_wait: ParentWait,
}

impl Default for RealtimePolicy {
    fn default() -> Self {
        Self {
            parent_wait: ParentWait::Auto,
        }
    }
}

/// Periods from this long on get the parent wait by default (`parent_wait = "auto"`): a
/// chain of wake-ups through the graph fits in half of them with room to spare.
pub const AUTO_PARENT_WAIT_FROM: f64 = 0.002;

impl RealtimePolicy {
    /// The wait in seconds for a control period of `period` seconds.
    pub fn parent_wait_seconds(&self, period: f64) -> f64 {
        match self.parent_wait {
            ParentWait::Auto if period >= AUTO_PARENT_WAIT_FROM => 0.5 * period,
            ParentWait::Auto => 0.0,
            ParentWait::Fraction(f) => f * period,
        }
    }
}

/// The `[live]` section: how a live edit of the graph file takes effect.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Live {
    /// s: a live edit's new offsets blend from the old ones over this long, as a
    /// `[[formation]]` change does (None: they jump at the epoch's tick)
    pub transition: Option<f64>,
}

/// The longest `[live] transition`, s: longer is no transition but a second formation.
pub const MAX_TRANSITION: f64 = 600.0;

/// The `[laws]` section: where the flown law departs from the paper's ideal one (docs/spec.md
/// "Beyond the paper"). The defaults are the paper's law at the plant's period.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Laws {
    /// `delta >= 0`: `f_i`, `g_i` become `w / max(|w|, delta)`, continuous and linear
    /// inside the layer; 0 is the paper's `w / |w|`
    pub boundary_layer: f64,
    /// how often a follower commands, s: `control_ticks * dt`
    pub control_period: f64,
    /// `M = control_period / dt`: a follower computes at ticks `k mod M = 0` and the plant
    /// holds its command in between
    pub control_ticks: u64,
}

impl Laws {
    /// The paper's law, commanding every tick of period `dt`.
    pub fn paper(dt: f64) -> Self {
        Self {
            boundary_layer: 0.0,
            control_period: dt,
            control_ticks: 1,
        }
    }

    /// Whether a follower computes at tick `k` (docs/spec.md "Beyond the paper": `k mod M = 0`).
    pub fn computes_at(&self, k: u64) -> bool {
        k.is_multiple_of(self.control_ticks)
    }
}

/// The `[disturbance]` section: what the link and the sensors do to the data. The
/// defaults are none.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Disturbance {
    /// ticks: a follower uses its parents' messages of tick `max(k - link_delay, 0)`
    pub link_delay: u64,
    /// m, standard deviation of the Gaussian noise on each agent's measured own position
    pub position_noise: f64,
    /// seed of that noise
    pub seed: u64,
}

impl Disturbance {
    /// The tick whose parents' messages a follower uses at tick `k`.
    pub fn source_tick(&self, k: u64) -> u64 {
        k.saturating_sub(self.link_delay)
    }
}

/// The `[safety]` section: how far apart the vehicles must stay. Without it the run still
/// records how close they came (`summary.json` `separation`); with it, every time two
/// came closer than `2 * radius` is a conflict, and with `sensing_radius` each agent is
/// told of the vehicles near it, which `filter = "cbf"` keeps its input away from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Safety {
    /// m, each vehicle's keep-out radius: two vehicles closer than `2 * radius` are in
    /// conflict
    pub radius: f64,
    /// m, how far an agent senses other vehicles (None: it senses nothing)
    pub sensing_radius: Option<f64>,
    /// what each follower does with what it senses
    pub filter: SafetyFilter,
    /// the barrier's class-K gain, `gamma` of Wang, Ames and Egerstedt's `h' >= -gamma
    /// h^3` (renamed here: `gamma` is the paper's leader input bound), 1/(m^2 s)
    pub barrier_gain: f64,
}

/// `[safety] filter`: what stands between a follower's law and its vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SafetyFilter {
    /// The paper's law, byte for byte.
    #[default]
    None,
    /// The closest input to the law's, within the saturation box, that keeps every
    /// sensed pair's safety barrier certificate (docs/spec.md "The safety filter").
    Cbf,
}

/// The barrier gain when the file gives none: the class-K function `h^3` of Wang, Ames
/// and Egerstedt with gain 1, which leaves a pair alone until it closes at a speed it
/// could no longer brake from.
pub const DEFAULT_BARRIER_GAIN: f64 = 1.0;

/// The largest sensing radius the file may give, m: beyond this no onboard sensor or
/// motion-capture volume reaches, and a typo in the unit must not pass.
pub const MAX_SENSING_RADIUS: f64 = 100.0;

/// The largest keep-out `radius` the file may give, m: a vehicle is not a city block, and
/// a typo in the unit (centimetres) must not pass as a real radius.
pub const MAX_SAFETY_RADIUS: f64 = 50.0;

/// The longest `link_delay` the file may ask for, s: longer is no longer a delay but a
/// broken link (and every follower would keep a second of messages per parent).
pub const MAX_LINK_DELAY: f64 = 1.0;

/// What the swarm feeds the vehicles (`[vehicle] feedback`, docs/spec.md "The quadrotor model").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Feedback {
    /// The paper's Fig. 1: the plant integrates every agent's double integrator as for
    /// `model = "double-integrator"`, the agents see that reference, and each vehicle
    /// tracks its agent's `p`, `v` and `sat(u)`.
    Reference,
    /// The agents see their vehicles' true `p`, `v` (motion capture closing the law's loop
    /// through the vehicle); the setpoint is the acceleration `sat(u)` alone on the
    /// formation's axes.
    Measured,
}

impl fmt::Display for Feedback {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Feedback::Reference => "reference",
            Feedback::Measured => "measured",
        })
    }
}

/// The `[vehicle]` table of `model = "quadrotor"`: which quadrotor, how the swarm feeds
/// it, and how it is integrated.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleSpec {
    /// the built-in set the parameters start from (`"crazyflie"`)
    pub params_name: String,
    /// the parameters in force: the built-in set with the file's overrides
    pub params: vehicle::Params,
    /// the names of the parameters the file overrides, in the file's order
    pub overridden: Vec<String>,
    /// what the agents see and what the vehicles track
    pub feedback: Feedback,
    /// `dim = 2`: the height every vehicle holds (m); `None` for `dim = 3`
    pub altitude: Option<f64>,
    /// classical RK4 steps per tick
    pub substeps: u32,
    /// take off from the ground at this speed (m/s) before `t = 0`, land after `duration`
    pub takeoff_speed: Option<f64>,
}

/// The autopilot a MAVLink vehicle runs: its modes, its take-off and what it accepts
/// differ (docs/real-vehicles.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Autopilot {
    /// PX4: take-off by setpoints in OFFBOARD
    Px4,
    /// ArduPilot Copter: take-off by `MAV_CMD_NAV_TAKEOFF` in GUIDED
    Ardupilot,
}

impl Autopilot {
    /// The name in the graph file.
    pub fn as_str(self) -> &'static str {
        match self {
            Autopilot::Px4 => "px4",
            Autopilot::Ardupilot => "ardupilot",
        }
    }
}

impl fmt::Display for Autopilot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An agent's MAVLink vehicle: how to reach it and where its local frame sits.
#[derive(Debug, Clone, PartialEq)]
pub struct MavVehicle {
    /// the connection, as written: `udpin:IP:PORT` (listen; the vehicle sends here) or
    /// `udpout:IP:PORT` (send to the vehicle there)
    pub address: String,
    /// its autopilot
    pub autopilot: Autopilot,
    /// where the vehicle's local NED origin sits in the swarm's world frame (ENU, m), so
    /// that vehicles with different home points share one frame
    pub origin: [f64; 3],
}

/// The box (world frame, ENU, m) that no setpoint sent to a vehicle leaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fence {
    /// the lower corner
    pub min: [f64; 3],
    /// the upper corner
    pub max: [f64; 3],
}

impl Fence {
    /// Whether `p` lies in the box, its faces included.
    pub fn contains(&self, p: &[f64; 3]) -> bool {
        (0..3).all(|r| self.min[r] <= p[r] && p[r] <= self.max[r])
    }
}

/// `[mavlink]` with every agent's `vehicle`: the swarm flies real (or MAVLink-simulated)
/// vehicles through a stand-in of the plant (`vehicle-plant`).
#[derive(Debug, Clone, PartialEq)]
pub struct MavlinkSpec {
    /// the ground side's MAVLink system id
    pub system_id: u8,
    /// the ground side's component id: `MAV_COMP_ID_MISSIONPLANNER`
    pub component_id: u8,
    /// setpoints per second to every vehicle (PX4 leaves OFFBOARD below 2 Hz)
    pub setpoint_rate: f64,
    /// no setpoint outside this box is ever sent (the vehicle holds instead)
    pub fence: Fence,
    /// index = agent id (0 = the leader); `None` where the agent flies another family's
    /// vehicle (a Crazyflie)
    pub vehicles: Vec<Option<MavVehicle>>,
}

/// How the ground side reaches a Crazyflie: the CRTP link of its `crazyflie = "URI"`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CfLink {
    /// `udp://IP:PORT`: one CRTP packet a datagram (a simulated Crazyflie: CrazySim,
    /// `scripts/sitl.sh --crazyflie`)
    Udp(std::net::SocketAddr),
    /// `radio://N/CHANNEL/RATE/ADDRESS`: Crazyradio `N` (Bitcraze's `crazyflie-link`)
    Radio,
    /// `usb://N`: the N-th Crazyflie on USB (Bitcraze's `crazyflie-link`)
    Usb,
}

/// An agent's Crazyflie: its link and where its position estimate's origin sits.
#[derive(Debug, Clone, PartialEq)]
pub struct CfVehicle {
    /// the URI as written (`udp://`, `radio://` or `usb://`), as Bitcraze's tools take it
    pub uri: String,
    /// the link the URI names
    pub link: CfLink,
    /// where the vehicle's estimate's origin (its positioning system's frame, ENU) sits
    /// in the swarm's world frame, m
    pub origin: [f64; 3],
}

/// `[crazyflie]` with the agents' `vehicle = { crazyflie = ... }`: the swarm flies
/// Crazyflies (real, or simulated over UDP) through the plant's stand-in.
#[derive(Debug, Clone, PartialEq)]
pub struct CrazyflieSpec {
    /// full-state setpoints per second to every Crazyflie
    pub setpoint_rate: f64,
    /// no setpoint outside this box is ever sent (the vehicle holds instead)
    pub fence: Fence,
    /// V: no take-off below it, and a vehicle below it in flight lands
    pub low_battery: f64,
    /// index = agent id (0 = the leader); `None` where the agent flies a MAVLink vehicle
    pub vehicles: Vec<Option<CfVehicle>>,
}

/// `[crazyflie] setpoint_rate` unless given, Hz: what Bitcraze's swarm examples stream.
pub const DEFAULT_CF_SETPOINT_RATE: f64 = 100.0;
/// `[crazyflie] low_battery` unless given, V: a 1S LiPo under a hovering Crazyflie 2.1's
/// load is near empty there (the firmware's own low-battery warning is 3.2 V).
pub const DEFAULT_LOW_BATTERY: f64 = 3.3;

/// `[mavlink] system_id` unless given: the usual ground control station's.
pub const DEFAULT_SYSTEM_ID: u8 = 255;
/// `[mavlink] setpoint_rate` unless given, Hz.
pub const DEFAULT_SETPOINT_RATE: f64 = 50.0;
/// The slowest `setpoint_rate` accepted, Hz: well above PX4's 2 Hz OFFBOARD floor, fast
/// enough for a reference that moves at formation speeds.
pub const MIN_SETPOINT_RATE: f64 = 20.0;

/// A validated swarm description.
#[derive(Debug, Clone, PartialEq)]
pub struct Swarm {
    /// the file it came from
    pub path: PathBuf,
    /// the text it was read from: a run keeps it (`graph.toml` of the run directory),
    /// since the file itself may be edited while the swarm flies
    pub source: String,
    /// names the swarm's shared-memory services
    pub name: String,
    /// which protocol the followers run
    pub protocol: Protocol,
    /// the agents' dynamics
    pub model: Model,
    /// spatial dimension, 2 or 3
    pub dim: usize,
    /// low-gain parameter of eq. 3
    pub epsilon: f64,
    /// control period and plant step, s
    pub dt: f64,
    /// simulated time, s
    pub duration: f64,
    /// ticks between recorded samples
    pub record_every: u64,
    /// turn assumption violations into warnings (for experiments outside the theorems)
    pub allow_violations: bool,
    /// lockstep (the default) or real time (`mode = "realtime"`)
    pub mode: Mode,
    /// recordings every run keeps (`record = ["rrd", "mcap"]`), none by default
    pub record: Vec<Recording>,
    /// what happens when processes die (`[faults]`)
    pub faults: FaultPolicy,
    /// how real time is flown (`[realtime]`)
    pub realtime: RealtimePolicy,
    /// boundary layer and control period (`[laws]`)
    pub laws: Laws,
    /// how live edits take effect (`[live]`)
    pub live: Live,
    /// link delay and measurement noise (`[disturbance]`)
    pub disturbance: Disturbance,
    /// the vehicles' keep-out radius (`[safety]`), if the file gives one
    pub safety: Option<Safety>,
    /// `mu1` of eq. 4
    pub mu1: f64,
    /// `rho` of eq. 4
    pub rho: OddRatio,
    /// seed of the `gamma_i(0)` draw
    pub seed: u64,
    /// `mu2` of eq. 5 (static protocol only)
    pub mu2: Mu2,
    /// `Delta`, every follower's input bound
    pub delta: f64,
    /// the leader
    pub leader: LeaderSpec,
    /// followers in id order, `followers[i - 1].id == i`
    pub followers: Vec<FollowerSpec>,
    /// the communication graph
    pub graph: Graph,
    /// problems that were allowed (`allow_violations`) or are advice, not errors
    pub warnings: Vec<Diagnostic>,
    /// where each process runs when the swarm spans hosts (`[[host]]`); `None`: one host
    pub hosts: Option<Deployment>,
    /// the quadrotors, when `model = "quadrotor"` (and only then)
    pub vehicle: Option<VehicleSpec>,
    /// the MAVLink vehicles that fly the agents, when agents have a `vehicle = { mavlink }`
    pub mavlink: Option<MavlinkSpec>,
    /// the Crazyflies that fly the agents, when agents have a `vehicle = { crazyflie }`
    pub crazyflie: Option<CrazyflieSpec>,
}

impl Swarm {
    /// Whether real (or protocol-simulated) vehicles fly the agents: every agent has a
    /// `vehicle`, MAVLink or Crazyflie, and `vehicle-plant` stands in for the plant.
    pub fn flies_vehicles(&self) -> bool {
        self.mavlink.is_some() || self.crazyflie.is_some()
    }

    /// The mode a process of this swarm runs in: real time when its command line says
    /// `--realtime` or the file says `mode = "realtime"`, lockstep otherwise. Decided here
    /// once for every process (the plant, the members, the bridge), so that no two of a
    /// swarm can disagree about it.
    pub fn run_mode(&self, realtime_flag: bool) -> Mode {
        if realtime_flag || self.mode == Mode::Realtime {
            Mode::Realtime
        } else {
            Mode::Lockstep
        }
    }

    /// Number of followers `N`.
    pub fn n(&self) -> usize {
        self.followers.len()
    }

    /// State dimension `n` of one agent.
    pub fn state_dim(&self) -> usize {
        self.model.state_dim(self.dim)
    }

    /// Whether the followers take part in tick `k` of a real-time run: at their compute
    /// ticks (`k mod M = 0`) and, under a link delay `d`, at the ticks whose messages a
    /// compute tick uses (`(k + d) mod M = 0`). At the others the plant holds their
    /// commands and wakes nobody but the leader, which is what makes a long control
    /// period cheap. Lockstep runs every tick, the same numbers either way.
    pub fn followers_active_at(&self, k: u64) -> bool {
        let m = self.laws.control_ticks;
        k.is_multiple_of(m) || (k + self.disturbance.link_delay).is_multiple_of(m)
    }

    /// Simulated time of tick `k`, to the decimals of `dt` (see [`tick_time`]).
    pub fn time_of(&self, k: u64) -> f64 {
        tick_time(k, self.dt)
    }

    /// Number of ticks of the whole run, `round(duration / dt)`.
    pub fn ticks(&self) -> u64 {
        (self.duration / self.dt).round() as u64
    }

    /// The follower with this id.
    pub fn follower(&self, id: usize) -> Option<&FollowerSpec> {
        self.followers.get(id.checked_sub(1)?)
    }

    /// `mu2` in force for the current graph (None for the adaptive protocol).
    pub fn mu2_value(&self) -> Option<f64> {
        match (self.protocol, self.mu2) {
            (Protocol::Adaptive, _) => None,
            (Protocol::Static, Mu2::Value(v)) => Some(v),
            (Protocol::Static, Mu2::Auto) => self.graph.mu2_auto(),
        }
    }

    /// Initial full state `x = [p; v]` (or `p`) of agent `id` (0 = leader).
    pub fn initial_state(&self, id: usize) -> Vec<f64> {
        let (p, v) = if id == 0 {
            (&self.leader.p, &self.leader.v)
        } else {
            let f = &self.followers[id - 1];
            (&f.p, &f.v)
        };
        p.iter().chain(v.iter()).copied().collect()
    }

    /// Loads and validates a graph file.
    pub fn load(path: impl AsRef<Path>) -> Result<Swarm, ConfigError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        match std::str::from_utf8(&bytes) {
            Ok(text) => Swarm::parse(text, path),
            Err(e) => {
                // TOML is UTF-8: point at the first byte that is not, as at any other error
                let good = &bytes[..e.valid_up_to()];
                let text = std::str::from_utf8(good).unwrap_or_default();
                let src = Source { text, path };
                Err(ConfigError::Invalid(vec![src.diag(
                    text.len()..text.len(),
                    format!(
                        "byte 0x{:02x} is not UTF-8 text: save the file as UTF-8 (TOML allows no other encoding)",
                        bytes[e.valid_up_to()]
                    ),
                )]))
            }
        }
    }

    /// Validates graph-file text; `path` names the file in messages and anchors relative
    /// paths (the CSV leader input).
    ///
    /// # Example
    ///
    /// A leader and two followers in a chain under the adaptive protocol, every key left
    /// out taking its default (docs/graph-file.md lists them all); then the same text with
    /// a misspelt key, refused at its line rather than read as a default:
    ///
    /// ```
    /// use std::path::Path;
    /// use topology::{ConfigError, Protocol, Swarm};
    ///
    /// let text = r#"
    /// name = "chain"
    /// protocol = "adaptive"
    /// dim = 2
    /// epsilon = 0.01
    /// dt = 0.001
    /// duration = 10.0
    ///
    /// [leader]
    /// input_bound = 1.0
    /// p = [0.0, 0.0]
    ///
    /// [followers]
    /// input_bound = 3.0
    ///
    /// [[follower]]
    /// id = 1
    /// p = [1.0, 0.0]
    ///
    /// [[follower]]
    /// id = 2
    /// p = [2.0, 0.5]
    ///
    /// [graph]
    /// edges = ["0 -> 1", "1 -> 2"]
    /// "#;
    /// let swarm = Swarm::parse(text, Path::new("chain.toml"))?;
    /// assert_eq!((swarm.n(), swarm.protocol), (2, Protocol::Adaptive));
    /// assert_eq!(swarm.graph.in_neighbours(2), vec![1]);
    /// assert_eq!(swarm.ticks(), 10_000);
    ///
    /// let typo = text.replace("input_bound = 3.0", "input_bund = 3.0");
    /// match Swarm::parse(&typo, Path::new("chain.toml")) {
    ///     Err(ConfigError::Invalid(problems)) => assert_eq!(problems[0].line, 14),
    ///     other => panic!("a misspelt key was taken: {other:?}"),
    /// }
    /// # Ok::<(), ConfigError>(())
    /// ```
    pub fn parse(text: &str, path: &Path) -> Result<Swarm, ConfigError> {
        let src = Source { text, path };
        let raw: raw::RawFile = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            let at = floor_char_boundary(text, span.start.min(text.len()));
            let line = text[..at].rsplit('\n').next().unwrap_or("").to_string()
                + text[at..].split('\n').next().unwrap_or("");
            ConfigError::Invalid(vec![src.diag(span, toml_hint(e.message(), &line))])
        })?;
        let mut v = check::Validator::new(src, raw.allow_violations.unwrap_or(false));
        let swarm = v.validate(raw);
        match swarm {
            Some(mut s) if v.errors.is_empty() => {
                s.warnings = v.warnings;
                Ok(s)
            }
            _ => Err(ConfigError::Invalid(v.errors)),
        }
    }
}

/// One problem in a graph file, located.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    /// the file
    pub file: PathBuf,
    /// 1-based line
    pub line: usize,
    /// 1-based column (characters)
    pub col: usize,
    /// what is wrong and what to change
    pub message: String,
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: {}",
            self.file.display(),
            self.line,
            self.col,
            self.message
        )
    }
}

/// Why a graph file could not be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read the graph file: {source}", path.display())]
    Io {
        /// the file
        path: PathBuf,
        /// the OS error
        source: std::io::Error,
    },
    /// The file was read but is not a valid swarm; every problem found is listed.
    #[error("{}", join_diags(.0))]
    Invalid(Vec<Diagnostic>),
}

fn join_diags(d: &[Diagnostic]) -> String {
    d.iter()
        .map(|d| d.to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

/// TOML's own message, with what to change where a common slip explains it; `line` is the
/// line of the file the message points at.
fn toml_hint(msg: &str, line: &str) -> String {
    let msg = msg.trim();
    let table = line.trim();
    if msg.starts_with("duplicate key") && table.starts_with('[') {
        // the tables of one name must all be [name] or all [[name]]: the usual slip is
        // [[followers]] for [[follower]] (or [follower] for [[follower]])
        let name = table.trim_matches(|c| c == '[' || c == ']');
        let fix = match name {
            "followers" => "write [[follower]] (one table per follower); [followers] with one pair of brackets holds what they share (input_bound)".to_string(),
            "follower" if table.starts_with("[[") => "an earlier [follower] (one pair of brackets) clashes with it: write [[follower]] for every follower".to_string(),
            "follower" => "write [[follower]], with two pairs of brackets: one table per follower".to_string(),
            _ => format!("{table} repeats a table of that name given above: merge them, or write [{name}] or [[{name}]] as the file reference docs/graph-file.md has it"),
        };
        format!("{msg} {table}: {fix}")
    } else if msg.starts_with("unknown field") {
        format!(
            "{msg}; remove it or correct its spelling (the graph file reference is docs/graph-file.md)"
        )
    } else if msg.starts_with("missing field") {
        format!("{msg}; add it (see graphs/paper-static.toml for a complete example)")
    } else {
        msg.to_string()
    }
}

/// The text of a graph file and its path, for messages.
#[derive(Clone, Copy)]
struct Source<'a> {
    text: &'a str,
    path: &'a Path,
}

impl Source<'_> {
    fn diag(&self, span: Range<usize>, message: impl Into<String>) -> Diagnostic {
        let at = span.start.min(self.text.len());
        let before = &self.text[..floor_char_boundary(self.text, at)];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        Diagnostic {
            file: self.path.to_path_buf(),
            line,
            col,
            message: message.into(),
        }
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}
