//! One vehicle's flight sequence and its safety rules, as a state machine: [`Sequence::step`]
//! takes what came in from the vehicle since the last step ([`Inbox`]), what the swarm
//! wants of it ([`Demand`]) and the time, and returns what to do ([`Action`]: send a
//! command, stream a setpoint, record an event, report an error). No sockets, no clock:
//! the shell ([`crate::mavlink::link`], [`crate::mavlink::fleet`]) does the sending and keeps the time.
//!
//! The sequence, per autopilot (docs/real-vehicles.md):
//! 1. connect: the vehicle's first `HEARTBEAT` (within `connect_timeout`); its
//!    `autopilot` field must be the graph file's. Then `MAV_CMD_SET_MESSAGE_INTERVAL` for
//!    `LOCAL_POSITION_NED`, `ATTITUDE_QUATERNION` and `EXTENDED_SYS_STATE` at the setpoint
//!    rate, asked again each second until a position arrives (within
//!    [`POSITION_TIMEOUT`]);
//! 2. stream: a hold where it stands for [`STREAM_BEFORE_ARM`] (PX4 enters OFFBOARD only
//!    with setpoints already flowing). A vehicle standing outside the fence (below its
//!    floor by more than [`GROUND_TOLERANCE`]) or more than [`START_OFFSET`] from below its
//!    start is not armed: its origin is probably wrong, and the take-off would fly it
//!    along the ground to the fence or across to its start;
//! 3. arm: `MAV_CMD_COMPONENT_ARM_DISARM`, answered by `COMMAND_ACK` (resent, given up
//!    as [`crate::mavlink::command`] says);
//! 4. take off. PX4: `MAV_CMD_DO_SET_MODE` into OFFBOARD (custom main mode 6), then a
//!    position reference climbing at `takeoff_speed` straight up to the start's height and
//!    across to the start, position and velocity. ArduPilot: `MAV_CMD_DO_SET_MODE` into
//!    GUIDED (custom mode 4), `MAV_CMD_NAV_TAKEOFF` to the start's height above the
//!    vehicle's home (where it stood when it armed), no setpoints while ArduCopter
//!    climbs (a position target would cut its take-off short), then the same reference
//!    from where it is to the start. Either climb may take its length at
//!    `takeoff_speed` plus `PHASE_MARGIN`;
//! 5. at start: within `TAKEOFF_TOLERANCE` of the start in position and speed (the
//!    plant's own rule); the vehicle holds there until the formation starts;
//! 6. fly: the swarm's setpoints, through the fence ([`crate::mavlink::fence`]);
//! 7. land: `MAV_CMD_NAV_LAND`, holding until it is accepted (resent every `ACK_TIMEOUT`
//!    while unanswered or refused: a refusal such as `MAV_RESULT_TEMPORARILY_REJECTED` is
//!    no reason to leave a vehicle in the air), no setpoints once accepted (or once the
//!    heartbeat shows the landing mode); the landing may take its height at
//!    [`LAND_SPEED_FLOOR`] plus `PHASE_MARGIN`;
//! 8. landed: `EXTENDED_SYS_STATE` `MAV_LANDED_STATE_ON_GROUND` (or a disarmed heartbeat);
//! 9. disarmed: the heartbeat says so; an autopilot that has not disarmed itself
//!    [`DISARM_WAIT`] after landing is disarmed by command, resent every
//!    [`DISARM_RESEND`] until a heartbeat says disarmed (an answer alone is not enough:
//!    a late answer to the arm command looks the same).
//!
//! A landing or a disarm that runs out of its time ([`DISARM_TIMEOUT`]) is an error
//! reported once, and the sequence goes on trying: the vehicle holds and is sent the
//! landing, or the disarm, again ([`Sequence::stuck`]); only the vehicle coming down or a
//! pilot's takeover ends it.
//!
//! A refused command or a step past its time is a [`SequenceError`] naming the vehicle
//! and the step; from connect to the start, a link silent for [`LINK_SILENT`] is one too.
//! The mode switch must show in the heartbeat within [`MODE_CONFIRM_TIMEOUT`].
//!
//! Safety, once the vehicle is in the air:
//! - its agent given up by the plant (`Demand::Fly { hold: true }`), Ctrl-C
//!   ([`Demand::Stop`]), a link silent for [`LINK_SILENT`] (no message at all from the
//!   vehicle), or a setpoint outside the fence: the vehicle holds where it is (a
//!   position-only setpoint, brought into the fence), and after `command_timeout` of
//!   hold it lands. A hold for a lost agent or a silent link ends when the cause does
//!   (the swarm's setpoints go out again); Ctrl-C and the fence are for good;
//! - a setpoint with a number that is not finite is never sent: it is held as one outside
//!   the fence is (`fence_hold`), for good;
//! - a vehicle whose mode leaves OFFBOARD/GUIDED once the switch was confirmed, or,
//!   during the landing, leaves the landing mode (to anything but it, armed) or leaves
//!   OFFBOARD/GUIDED for anything but the landing mode, is the pilot's (a pilot took over,
//!   or its own failsafe): it is never sent another setpoint or command (no mode change,
//!   no landing, not after Ctrl-C either), and it counts as down for the swarm's landing;
//! - a vehicle that disarms in the air is down (nothing left to land).

use mavlink::dialects::common::{
    MavCmd, MavLandedState, MavResult, ATTITUDE_QUATERNION_DATA, COMMAND_ACK_DATA,
    EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
};
use mavlink::MessageData;
use nalgebra::{Vector3, Vector4};
use plant_sim::fleet::{PHASE_MARGIN, TAKEOFF_TOLERANCE};
use plant_sim::summary::VehicleEvent;
use topology::{Autopilot, Fence};
use vehicle::{Setpoint, State};

use crate::mavlink::command::{Command, Pending, Reply, ACK_TIMEOUT};
use crate::mavlink::fence;
use crate::mavlink::mode::{self, Decoded};
use crate::mavlink::setpoint::{Addressee, Target};
use vehicle::frame::{attitude_ned_to_world, ned_to_world, rates_frd_to_flu, vector_ned_to_world};

/// A vehicle from which nothing at all came for this long is silent, s.
pub const LINK_SILENT: f64 = 0.5;
/// How long after its heartbeat a vehicle may take to send its first
/// `LOCAL_POSITION_NED`, s (a vehicle without a position estimate sends none).
pub const POSITION_TIMEOUT: f64 = 10.0;
/// How often the telemetry is asked for again until it comes, s.
pub const INTERVAL_RESEND: f64 = 1.0;
/// How long setpoints stream before the vehicle is armed, s (more than PX4's 1 s).
pub const STREAM_BEFORE_ARM: f64 = 1.5;
/// How long after its `COMMAND_ACK` the mode switch may take to show in the heartbeat, s
/// (heartbeats come at 1 Hz).
pub const MODE_CONFIRM_TIMEOUT: f64 = 3.0;
/// ArduCopter's own climb ends, and the reference takes over, within this of the start's
/// height, m.
pub const AUTO_CLIMB_TOLERANCE: f64 = 0.1;
/// The slowest descent a landing's time allows for, m/s (PX4 lands at 0.7 m/s, ArduCopter
/// at 0.5 m/s by default).
pub const LAND_SPEED_FLOOR: f64 = 0.2;
/// How long a landed vehicle may stay armed before it is disarmed by command, s (PX4
/// disarms itself 2 s after landing, ArduCopter at once).
pub const DISARM_WAIT: f64 = 5.0;
/// How often the disarm is sent until a heartbeat says disarmed, s (heartbeats come at
/// 1 Hz: one shows an accepted disarm before the next send).
pub const DISARM_RESEND: f64 = 2.0;
/// How long the disarm may take to show in the heartbeat before it is an error, s (it is
/// still sent after).
pub const DISARM_TIMEOUT: f64 = 10.0;
/// How far below the fence's floor a vehicle may stand before the start and still be
/// taken as on the ground inside it, m (an estimate's height noise).
pub const GROUND_TOLERANCE: f64 = 0.1;
/// How far from below its start a vehicle may stand before the start, horizontally, m:
/// further, its origin is probably wrong (docs/real-vehicles.md "A shared origin").
pub const START_OFFSET: f64 = 0.5;

/// One vehicle's part of the graph file, and the times the sequence allows.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleConfig {
    /// its agent (0 = the leader)
    pub agent: usize,
    /// its MAVLink address, as written
    pub address: String,
    /// its autopilot
    pub autopilot: Autopilot,
    /// where its local NED origin sits in the world frame
    pub origin: Vector3<f64>,
    /// `[mavlink] fence`
    pub fence: Fence,
    /// `[vehicle] takeoff_speed`, m/s
    pub takeoff_speed: f64,
    /// `[faults] command_timeout`: how long a vehicle holds before it lands, s
    pub command_timeout: f64,
    /// how long to wait for the first heartbeat, s
    pub connect_timeout: f64,
    /// `[mavlink] setpoint_rate`: the telemetry is asked for at this rate, Hz
    pub setpoint_rate: f64,
}

impl VehicleConfig {
    /// How messages name the vehicle: `agent 2 (px4, udpin:0.0.0.0:14542)`.
    pub fn name(&self) -> String {
        format!(
            "agent {} ({}, {})",
            self.agent, self.autopilot, self.address
        )
    }
}

/// What came in from the vehicle since the last step (the newest of each kind, every
/// answer to a command). A message carrying a number that is not finite is dropped.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Inbox {
    /// when the newest message of any kind came (on the sequence's clock)
    pub last_heard: Option<f64>,
    /// the system and component the vehicle's heartbeat came from
    pub from: Option<Addressee>,
    /// its newest heartbeat
    pub heartbeat: Option<HEARTBEAT_DATA>,
    /// its newest local position and velocity
    pub position: Option<LOCAL_POSITION_NED_DATA>,
    /// its newest attitude and body rates
    pub attitude: Option<ATTITUDE_QUATERNION_DATA>,
    /// its newest landed state
    pub extended: Option<EXTENDED_SYS_STATE_DATA>,
    /// every command answer, in order
    pub acks: Vec<COMMAND_ACK_DATA>,
}

pub use crate::Demand;

/// What the shell is to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// send this command to the vehicle
    Send(Command),
    /// from now on stream this setpoint at the setpoint rate (`None`: stream nothing);
    /// every step ends with one
    Stream(Option<Target>),
    /// record (and print) this event; `t` is on the sequence's clock
    Record(VehicleEvent),
    /// the sequence failed
    Fail(SequenceError),
}

/// A step of the sequence that was refused or ran out of time.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("agent {agent} ({autopilot}, {address}): {step}: {reason}")]
pub struct SequenceError {
    /// the vehicle's agent
    pub agent: usize,
    /// its autopilot
    pub autopilot: Autopilot,
    /// its MAVLink address
    pub address: String,
    /// the step: `connect`, `telemetry`, `stream`, `arm`, `offboard`, `guided`, `takeoff`,
    /// `land`, `disarm`
    pub step: &'static str,
    /// what happened
    pub reason: String,
}

/// Why a vehicle in the air holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cause {
    Interrupted,
    LinkSilent,
    AgentLost,
    Fence,
}

/// What became of a command the sequence waits on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    Accepted,
    Refused,
    Unanswered,
    Waiting,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Hold {
    since: f64,
    at: Vector3<f64>,
    cause: Cause,
}

/// A straight take-off reference: up (or down) from `from` to `to`'s height, then
/// across to `to`, at `speed`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Path {
    from: Vector3<f64>,
    corner: Vector3<f64>,
    to: Vector3<f64>,
    speed: f64,
}

impl Path {
    fn new(from: Vector3<f64>, to: Vector3<f64>, speed: f64) -> Self {
        Self {
            from,
            corner: Vector3::new(from.x, from.y, to.z),
            to,
            speed,
        }
    }

    fn length(&self) -> f64 {
        (self.corner - self.from).norm() + (self.to - self.corner).norm()
    }

    /// The reference `elapsed` s after its start: position and velocity.
    fn at(&self, elapsed: f64) -> (Vector3<f64>, Vector3<f64>) {
        let mut s = (self.speed * elapsed).max(0.0);
        for (a, b) in [(self.from, self.corner), (self.corner, self.to)] {
            let leg = (b - a).norm();
            if s < leg {
                let dir = (b - a) / leg;
                return (a + dir * s, dir * self.speed);
            }
            s -= leg;
        }
        (self.to, Vector3::zeros())
    }
}

/// [`Phase::Landing`]'s state: its own type, as the phase's step takes it whole.
#[derive(Debug, Clone, PartialEq)]
struct Landing {
    pending: Pending,
    at: Vector3<f64>,
    deadline: f64,
    /// the last refusal recorded
    refused: Option<MavResult>,
    /// the deadline passed (reported)
    late: bool,
}

/// [`Phase::Disarming`]'s state: its own type, as the phase's step takes it whole.
#[derive(Debug, Clone, PartialEq)]
struct Disarming {
    command: Command,
    since: f64,
    sent: f64,
    /// the last answer to an arm or disarm command
    answer: Option<MavResult>,
    /// [`DISARM_TIMEOUT`] passed (reported)
    late: bool,
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// waiting for the first heartbeat
    Connecting {
        since: f64,
    },
    /// connected, waiting for the first position
    Telemetry {
        since: f64,
        asked: f64,
    },
    /// holding where it stands before arming
    Streaming {
        since: f64,
    },
    Arming(Pending),
    SettingMode(Pending),
    /// ArduPilot: `MAV_CMD_NAV_TAKEOFF` sent
    TakeoffCommand(Pending),
    /// ArduPilot climbing by itself
    AutoClimb {
        since: f64,
        deadline: f64,
    },
    /// flying the take-off reference
    Climb {
        path: Path,
        since: f64,
    },
    AtStart,
    Flying,
    /// `MAV_CMD_NAV_LAND` sent, holding until it is accepted (sent again while it is not)
    Landing(Landing),
    Descending {
        deadline: f64,
        late: bool,
    },
    OnGround {
        since: f64,
    },
    /// `MAV_CMD_COMPONENT_ARM_DISARM` disarm sent, until a heartbeat says disarmed
    Disarming(Disarming),
    /// disarmed, or never armed
    Down,
    /// the pilot (or the vehicle's own failsafe) has it
    PilotHas,
    /// an error; waits for the swarm to land or abort
    Failed {
        airborne: bool,
        armed: bool,
    },
}

/// One vehicle's flight sequence (see the module's doc).
#[derive(Debug, Clone)]
pub struct Sequence {
    cfg: VehicleConfig,
    phase: Phase,
    p: Option<Vector3<f64>>,
    v: Vector3<f64>,
    q: Vector4<f64>,
    w: Vector3<f64>,
    last_heard: Option<f64>,
    mode: Option<Decoded>,
    /// a heartbeat showed the vehicle armed since our arm was accepted
    armed_seen: bool,
    /// a heartbeat showed OFFBOARD/GUIDED since our switch was accepted
    mode_confirmed: bool,
    mode_deadline: Option<f64>,
    /// the switch was not confirmed in time (reported once)
    mode_late: bool,
    /// a heartbeat showed the landing mode during this landing
    land_seen: bool,
    /// the landed state reported since the landing began
    landed: Option<MavLandedState>,
    start: Option<Vector3<f64>>,
    /// where it stood before take-off, as it reported it (not brought into the fence: its
    /// home's height)
    ground: Option<Vector3<f64>>,
    hold: Option<Hold>,
    stopping: bool,
    fenced: bool,
    reached_start: bool,
    stream: Option<Target>,
    out: Vec<Action>,
}

impl Sequence {
    /// A vehicle not yet heard of, at `now`.
    pub fn new(cfg: VehicleConfig, now: f64) -> Self {
        Self {
            cfg,
            phase: Phase::Connecting { since: now },
            p: None,
            v: Vector3::zeros(),
            q: Vector4::new(1.0, 0.0, 0.0, 0.0),
            w: Vector3::zeros(),
            last_heard: None,
            mode: None,
            armed_seen: false,
            mode_confirmed: false,
            mode_deadline: None,
            mode_late: false,
            land_seen: false,
            landed: None,
            start: None,
            ground: None,
            hold: None,
            stopping: false,
            fenced: false,
            reached_start: false,
            stream: None,
            out: Vec::new(),
        }
    }

    /// The vehicle's configuration.
    pub fn config(&self) -> &VehicleConfig {
        &self.cfg
    }

    /// Its newest state in the world frame (rotor speeds 0: not seen here), once a
    /// position came.
    pub fn state(&self) -> Option<State> {
        self.p.map(|p| State {
            p,
            v: self.v,
            q: self.q,
            w: self.w,
            eta: Vector4::zeros(),
        })
    }

    /// What it is streamed now.
    pub fn streaming(&self) -> Option<Target> {
        self.stream
    }

    /// It reached its start (and the take-off is over for it).
    pub fn at_start(&self) -> bool {
        self.reached_start
    }

    /// Nothing is left to land: disarmed, never armed, or the pilot's.
    pub fn is_down(&self) -> bool {
        matches!(
            self.phase,
            Phase::Down | Phase::PilotHas | Phase::Failed { armed: false, .. }
        )
    }

    /// A step of the start failed and the sequence waits for the swarm to land or abort
    /// it (not down unless nothing is armed: see [`Sequence::is_down`]).
    pub fn failed(&self) -> bool {
        matches!(self.phase, Phase::Failed { .. })
    }

    /// Its landing or its disarm ran out of time (an error, reported once) and the
    /// sequence still tries: a vehicle that may be in the air holds and is sent the
    /// landing again, one armed on the ground the disarm. The vehicle coming down or a
    /// pilot's takeover ends it; the fleet gives up on such a vehicle only when the
    /// process is told to stop after the report.
    pub fn stuck(&self) -> bool {
        matches!(
            self.phase,
            Phase::Landing(Landing { late: true, .. })
                | Phase::Descending { late: true, .. }
                | Phase::Disarming(Disarming { late: true, .. })
        )
    }

    /// It is in the air, or may be (from the take-off command to the landing).
    pub fn airborne(&self) -> bool {
        match self.phase {
            Phase::TakeoffCommand(_)
            | Phase::AutoClimb { .. }
            | Phase::Climb { .. }
            | Phase::AtStart
            | Phase::Flying
            | Phase::Landing(_)
            | Phase::Descending { .. } => true,
            Phase::Failed { airborne, .. } => airborne,
            _ => false,
        }
    }

    /// Armed on the ground, or may be: from the arm command to the take-off, and from the
    /// landing to a heartbeat that says disarmed.
    fn armed_on_ground(&self) -> bool {
        matches!(
            self.phase,
            Phase::Arming(_) | Phase::SettingMode(_) | Phase::OnGround { .. } | Phase::Disarming(_)
        )
    }

    /// One step at `now`: takes `inbox` in, moves on as `demand` asks, and returns what
    /// to do (always ending with the [`Action::Stream`] in force).
    pub fn step(&mut self, now: f64, inbox: &Inbox, demand: Demand) -> Vec<Action> {
        self.absorb(inbox);
        match demand {
            Demand::Land => self.begin_land(now, "the formation's run is over"),
            Demand::Abort => self.begin_land(now, "the swarm stopped"),
            Demand::Stop | Demand::Kill => self.begin_stop(now),
            Demand::TakeOff(start) => self.check_start(now, start),
            Demand::Fly { .. } => {}
        }
        self.watch(now, inbox, &demand);
        self.advance(now, inbox, &demand);
        let mut out = std::mem::take(&mut self.out);
        out.push(Action::Stream(self.stream));
        out
    }

    /// The newest telemetry into the state; a message with a number that is not finite
    /// is dropped.
    fn absorb(&mut self, inbox: &Inbox) {
        if let Some(t) = inbox.last_heard {
            self.last_heard = Some(self.last_heard.map_or(t, |l: f64| l.max(t)));
        }
        if let Some(m) = &inbox.position {
            let ned = Vector3::new(m.x, m.y, m.z).cast::<f64>();
            let vel = Vector3::new(m.vx, m.vy, m.vz).cast::<f64>();
            if ned.iter().chain(vel.iter()).all(|x| x.is_finite()) {
                self.p = Some(ned_to_world(&ned, &self.cfg.origin));
                self.v = vector_ned_to_world(&vel);
            }
        }
        if let Some(m) = &inbox.attitude {
            let q = Vector4::new(m.q1, m.q2, m.q3, m.q4).cast::<f64>();
            let w = Vector3::new(m.rollspeed, m.pitchspeed, m.yawspeed).cast::<f64>();
            if q.iter().chain(w.iter()).all(|x| x.is_finite()) {
                self.q = attitude_ned_to_world(&q);
                self.w = rates_frd_to_flu(&w);
            }
        }
        if let Some(e) = &inbox.extended {
            self.landed = Some(e.landed_state);
        }
        if let Some(hb) = &inbox.heartbeat {
            self.mode = Some(mode::decode(hb, self.cfg.autopilot));
        }
    }

    fn silent(&self, now: f64) -> bool {
        self.last_heard.is_none_or(|t| now - t > LINK_SILENT)
    }

    /// The world height of the vehicle's home: ArduPilot sets it where the vehicle armed,
    /// the ground it stood on before take-off as it reported it, not brought into the
    /// fence (its local origin's height until then).
    fn home_height(&self) -> f64 {
        self.ground.map_or(self.cfg.origin.z, |g| g.z)
    }

    fn record(&mut self, now: f64, event: &str, detail: String) {
        self.out.push(Action::Record(VehicleEvent {
            t: now,
            event: event.to_string(),
            detail,
        }));
    }

    fn send(&mut self, c: Command) {
        self.out.push(Action::Send(c));
    }

    /// Reports an error (the `error` event and [`Action::Fail`]) and goes on as it was.
    fn error(&mut self, now: f64, step: &'static str, reason: String) {
        let err = SequenceError {
            agent: self.cfg.agent,
            autopilot: self.cfg.autopilot,
            address: self.cfg.address.clone(),
            step,
            reason,
        };
        self.record(now, "error", err.to_string());
        self.out.push(Action::Fail(err));
    }

    /// Reports an error and stops the sequence where it is (`Failed`).
    fn fail(&mut self, now: f64, step: &'static str, reason: String) {
        self.error(now, step, reason);
        let airborne = self.airborne();
        let armed = airborne || self.armed_on_ground();
        // in the air it holds where it is (PX4 stays in OFFBOARD on the stream)
        self.stream = match (airborne, self.p) {
            (true, Some(p)) => Some(Target::Hold(fence::clamp(&self.cfg.fence, &p))),
            _ => None,
        };
        self.phase = Phase::Failed { airborne, armed };
    }

    /// Where the vehicle holds now: where it is, brought into the fence.
    fn hold_point(&self) -> Vector3<f64> {
        let p = self.p.or(self.ground).unwrap_or(self.cfg.origin);
        fence::clamp(&self.cfg.fence, &p)
    }

    /// The take-off's start must lie in the fence, before anything is armed.
    fn check_start(&mut self, now: f64, start: Vector3<f64>) {
        if self.start.is_some() {
            return;
        }
        self.start = Some(start);
        if !self.cfg.fence.contains(&[start.x, start.y, start.z]) {
            self.fail(
                now,
                "takeoff",
                format!(
                    "its start ({:.3}, {:.3}, {:.3}) lies outside the fence {:?}..{:?}",
                    start.x, start.y, start.z, self.cfg.fence.min, self.cfg.fence.max
                ),
            );
        }
    }

    fn mode_step(&self) -> &'static str {
        mode::ours_event(self.cfg.autopilot)
    }

    /// The heartbeat's word on arming and mode while the swarm may fly the vehicle, from
    /// the mode switch to the end of the landing: the mode switch confirmed (or not in
    /// time), a pilot who took over, a vehicle that disarmed.
    fn watch(&mut self, now: f64, inbox: &Inbox, demand: &Demand) {
        let flying = matches!(
            self.phase,
            Phase::SettingMode(_)
                | Phase::TakeoffCommand(_)
                | Phase::AutoClimb { .. }
                | Phase::Climb { .. }
                | Phase::AtStart
                | Phase::Flying
                | Phase::Failed { airborne: true, .. }
        );
        let landing = matches!(self.phase, Phase::Landing(_) | Phase::Descending { .. });
        if !flying && !landing {
            return;
        }
        let taking_off = matches!(demand, Demand::TakeOff(_)) && !self.failed();
        if let (Some(_), Some(d)) = (&inbox.heartbeat, self.mode.clone()) {
            if !d.armed {
                // a landing's disarm is its end, which advance takes
                if self.armed_seen && !matches!(self.phase, Phase::Descending { .. }) {
                    self.disarmed_unasked(now, &d, taking_off);
                }
                return;
            }
            self.armed_seen = true;
            if self.mode_deadline.is_some() && d.ours {
                self.mode_confirmed = true;
            }
            let left = if landing {
                if d.land {
                    self.land_seen = true;
                }
                // out of the landing mode, or out of ours for anything but it
                (self.land_seen && !d.land) || (self.mode_confirmed && !d.ours && !d.land)
            } else {
                self.mode_confirmed && !d.ours
            };
            if left {
                self.taken_over(now, &d, landing, taking_off);
                return;
            }
        }
        if let (Some(deadline), true) = (self.mode_deadline, flying && !self.failed()) {
            if !self.mode_confirmed && !self.mode_late && now > deadline {
                self.mode_late = true;
                let said = self
                    .mode
                    .as_ref()
                    .map_or("nothing".to_string(), |d| d.mode.clone());
                let step = self.mode_step();
                self.fail(
                    now,
                    step,
                    format!(
                        "the switch was accepted but the heartbeat still says {said} {MODE_CONFIRM_TIMEOUT} s later"
                    ),
                );
            }
        }
    }

    /// A heartbeat says disarmed although nothing asked for it: during the start an error,
    /// otherwise the vehicle is down (its own failsafe, a kill switch).
    fn disarmed_unasked(&mut self, now: f64, d: &Decoded, taking_off: bool) {
        self.stream = None;
        if taking_off {
            let step = self.step_name();
            self.fail(now, step, format!("the vehicle disarmed (mode {})", d.mode));
            self.phase = Phase::Failed {
                airborne: false,
                armed: false,
            };
            return;
        }
        let detail = if matches!(self.phase, Phase::Landing(_)) {
            format!(
                "the heartbeat says disarmed (mode {}) before MAV_CMD_NAV_LAND was accepted",
                d.mode
            )
        } else {
            format!("the vehicle disarmed itself in the air (mode {})", d.mode)
        };
        self.record(now, "disarmed", detail);
        self.phase = Phase::Down;
    }

    /// The pilot (or the vehicle's own failsafe) took the vehicle: never a setpoint or a
    /// command to it again.
    fn taken_over(&mut self, now: f64, d: &Decoded, landing: bool, taking_off: bool) {
        let detail = if landing {
            format!(
                "mode {} during the landing: no more setpoints or commands to this vehicle",
                d.mode
            )
        } else {
            format!(
                "mode {} instead of {}: no more setpoints or commands to this vehicle",
                d.mode,
                self.mode_step().to_uppercase()
            )
        };
        self.record(now, "pilot_took_over", detail);
        self.stream = None;
        self.phase = Phase::PilotHas;
        if taking_off {
            let err = SequenceError {
                agent: self.cfg.agent,
                autopilot: self.cfg.autopilot,
                address: self.cfg.address.clone(),
                step: "takeoff",
                reason: format!("the pilot took over (mode {})", d.mode),
            };
            self.out.push(Action::Fail(err));
        }
    }

    fn step_name(&self) -> &'static str {
        match self.phase {
            Phase::Connecting { .. } => "connect",
            Phase::Telemetry { .. } => "telemetry",
            Phase::Streaming { .. } => "stream",
            Phase::Arming(_) => "arm",
            Phase::SettingMode(_) => self.mode_step(),
            Phase::TakeoffCommand(_)
            | Phase::AutoClimb { .. }
            | Phase::Climb { .. }
            | Phase::AtStart => "takeoff",
            Phase::Landing(_) | Phase::Descending { .. } | Phase::OnGround { .. } => "land",
            Phase::Disarming(_) => "disarm",
            Phase::Flying => "fly",
            Phase::Down | Phase::PilotHas | Phase::Failed { .. } => "stopped",
        }
    }

    /// Ctrl-C: a vehicle not armed is left alone, one armed on the ground is disarmed
    /// (also after a failed start), one in the air holds (and lands after
    /// `command_timeout`). Asked at every step: a start that fails after the first
    /// Ctrl-C is taken the same way.
    fn begin_stop(&mut self, now: f64) {
        self.stopping = true;
        match self.phase {
            Phase::Connecting { .. } | Phase::Telemetry { .. } | Phase::Streaming { .. } => {
                self.phase = Phase::Down;
                self.stream = None;
            }
            Phase::Arming(_)
            | Phase::SettingMode(_)
            | Phase::Failed {
                airborne: false,
                armed: true,
            } => self.disarm_now(now),
            Phase::TakeoffCommand(_)
            | Phase::AutoClimb { .. }
            | Phase::Climb { .. }
            | Phase::AtStart
            | Phase::Failed { airborne: true, .. } => {
                self.phase = Phase::Flying;
            }
            _ => {}
        }
    }

    /// Lands a vehicle in the air now, disarms one armed on the ground, leaves the rest.
    fn begin_land(&mut self, now: f64, why: &str) {
        match self.phase {
            Phase::TakeoffCommand(_)
            | Phase::AutoClimb { .. }
            | Phase::Climb { .. }
            | Phase::AtStart
            | Phase::Flying
            | Phase::Failed { airborne: true, .. } => self.land_now(now, why.to_string()),
            Phase::Connecting { .. } | Phase::Telemetry { .. } | Phase::Streaming { .. } => {
                self.phase = Phase::Down;
                self.stream = None;
            }
            Phase::Failed { armed: false, .. } => self.stream = None,
            Phase::Arming(_)
            | Phase::SettingMode(_)
            | Phase::Failed {
                airborne: false,
                armed: true,
            } => self.disarm_now(now),
            _ => {}
        }
    }

    /// A vehicle armed on the ground is disarmed (and streamed nothing more).
    fn disarm_now(&mut self, now: f64) {
        let command = Command::disarm();
        self.send(command);
        self.stream = None;
        self.phase = Phase::Disarming(Disarming {
            command,
            since: now,
            sent: now,
            answer: None,
            late: false,
        });
    }

    fn land_now(&mut self, now: f64, why: String) {
        let at = self.hold_point();
        let height = (self.p.map_or(at.z, |p| p.z) - self.home_height()).max(0.0);
        let deadline = now + height / LAND_SPEED_FLOOR + PHASE_MARGIN;
        self.record(now, "land", format!("MAV_CMD_NAV_LAND: {why}"));
        self.send(Command::land());
        self.landed = None;
        self.land_seen = false;
        self.hold = None;
        self.stream = Some(Target::Hold(at));
        self.phase = Phase::Landing(Landing {
            pending: Pending::until_answered(Command::land(), now),
            at,
            deadline,
            refused: None,
            late: false,
        });
    }

    /// Moves the phase on: each phase's step is a method of its own, named for it.
    fn advance(&mut self, now: f64, inbox: &Inbox, demand: &Demand) {
        let acks = &inbox.acks;
        let taking_off = matches!(demand, Demand::TakeOff(_));
        match self.phase.clone() {
            Phase::Connecting { since } => self.advance_connecting(now, inbox, taking_off, since),
            Phase::Telemetry { since, asked } => {
                self.advance_telemetry(now, taking_off, since, asked)
            }
            Phase::Streaming { since } => self.advance_streaming(now, taking_off, since),
            Phase::Arming(p) => self.advance_arming(now, acks, taking_off, p),
            Phase::SettingMode(p) => self.advance_setting_mode(now, acks, taking_off, p),
            Phase::TakeoffCommand(p) => self.advance_takeoff_command(now, acks, taking_off, p),
            Phase::AutoClimb { since, deadline } => {
                self.advance_auto_climb(now, taking_off, since, deadline)
            }
            Phase::Climb { .. } => self.advance_climb(now, taking_off),
            Phase::AtStart => self.advance_at_start(now, demand),
            Phase::Flying => self.advance_flying(now, demand),
            Phase::Landing(landing) => self.advance_landing(now, acks, landing),
            Phase::Descending { deadline, late } => {
                self.advance_descending(now, inbox, deadline, late)
            }
            Phase::OnGround { since } => self.advance_on_ground(now, inbox, since),
            Phase::Disarming(disarming) => self.advance_disarming(now, inbox, disarming),
            // nothing ends these: they wait for the swarm (or the process) to end
            Phase::Down | Phase::PilotHas | Phase::Failed { .. } => {}
        }
    }

    /// Whether a step of the take-off goes on: the swarm asks for the take-off and the
    /// link is not silent (a silent one fails the step: [`Sequence::take_off_silent`]).
    fn take_off_goes_on(&mut self, now: f64, taking_off: bool) -> bool {
        taking_off && !self.take_off_silent(now)
    }

    /// Ended by the first heartbeat (its autopilot checked, the telemetry asked for), or
    /// by `connect_timeout` without one.
    fn advance_connecting(&mut self, now: f64, inbox: &Inbox, taking_off: bool, since: f64) {
        if !taking_off {
            return;
        }
        if let Some(hb) = &inbox.heartbeat {
            self.connected(now, hb, inbox.from);
        } else if now - since > self.cfg.connect_timeout {
            self.fail(
                now,
                "connect",
                format!(
                    "no HEARTBEAT from the vehicle in {:.0} s",
                    self.cfg.connect_timeout
                ),
            );
        }
    }

    /// Ended by the first position (the hold streamed, unless the vehicle stands where it
    /// should not), or by [`POSITION_TIMEOUT`] without one.
    fn advance_telemetry(&mut self, now: f64, taking_off: bool, since: f64, asked: f64) {
        if !taking_off {
            return;
        }
        if let Some(p) = self.p {
            if let Some(why) = self.misplaced(&p) {
                self.fail(now, "stream", why);
                return;
            }
            // the home's height is where it stands; only the hold is in the fence
            self.ground = Some(p);
            let at = fence::clamp(&self.cfg.fence, &p);
            self.stream = Some(Target::Hold(at));
            self.record(
                now,
                "streaming",
                format!(
                    "holding at ({:.3}, {:.3}, {:.3}) at {} Hz before arming",
                    at.x, at.y, at.z, self.cfg.setpoint_rate
                ),
            );
            self.phase = Phase::Streaming { since: now };
        } else if now - since > POSITION_TIMEOUT {
            self.fail(
                now,
                "telemetry",
                format!("no LOCAL_POSITION_NED in {POSITION_TIMEOUT} s after its heartbeat (no position estimate?)"),
            );
        } else if now - asked >= INTERVAL_RESEND {
            self.ask_telemetry();
            self.phase = Phase::Telemetry { since, asked: now };
        }
    }

    /// Ended [`STREAM_BEFORE_ARM`] after the hold began, by the arm command.
    fn advance_streaming(&mut self, now: f64, taking_off: bool, since: f64) {
        if !self.take_off_goes_on(now, taking_off) {
            return;
        }
        if now - since > STREAM_BEFORE_ARM {
            self.send(Command::arm());
            self.phase = Phase::Arming(Pending::new(Command::arm(), now));
        }
    }

    /// Ended by the arm's answer: accepted, the mode switch; refused or unanswered,
    /// `Failed`.
    fn advance_arming(
        &mut self,
        now: f64,
        acks: &[COMMAND_ACK_DATA],
        taking_off: bool,
        p: Pending,
    ) {
        if !self.take_off_goes_on(now, taking_off) {
            return;
        }
        match self.answer(now, p, acks, "arm", Phase::Arming) {
            Outcome::Accepted => {
                self.record(now, "armed", "COMMAND_ACK accepted".into());
                let c = Command::set_mode(self.cfg.autopilot);
                self.send(c);
                self.phase = Phase::SettingMode(Pending::new(c, now));
            }
            // refused, it is not armed; unanswered, it may be (disarmed on abort)
            Outcome::Refused => {
                self.phase = Phase::Failed {
                    airborne: false,
                    armed: false,
                }
            }
            Outcome::Unanswered | Outcome::Waiting => {}
        }
    }

    /// Ended by the mode switch's answer: accepted, the climb (PX4) or the take-off
    /// command (ArduPilot); refused or unanswered, `Failed`.
    fn advance_setting_mode(
        &mut self,
        now: f64,
        acks: &[COMMAND_ACK_DATA],
        taking_off: bool,
        p: Pending,
    ) {
        if !self.take_off_goes_on(now, taking_off) {
            return;
        }
        let step = self.mode_step();
        if self.answer(now, p, acks, step, Phase::SettingMode) == Outcome::Accepted {
            self.mode_accepted(now);
        }
    }

    /// Ended by `MAV_CMD_NAV_TAKEOFF`'s answer: accepted, ArduCopter's own climb; refused
    /// or unanswered, `Failed`.
    fn advance_takeoff_command(
        &mut self,
        now: f64,
        acks: &[COMMAND_ACK_DATA],
        taking_off: bool,
        p: Pending,
    ) {
        if !self.take_off_goes_on(now, taking_off) {
            return;
        }
        if self.answer(now, p, acks, "takeoff", Phase::TakeoffCommand) == Outcome::Accepted {
            let start = self.start.unwrap_or_default();
            let climb = (start.z - self.p.map_or(0.0, |p| p.z)).abs();
            self.record(
                now,
                "takeoff",
                format!(
                    "MAV_CMD_NAV_TAKEOFF to {:.2} m accepted; ArduCopter climbs",
                    start.z - self.home_height()
                ),
            );
            self.phase = Phase::AutoClimb {
                since: now,
                deadline: now + climb / self.cfg.takeoff_speed + PHASE_MARGIN,
            };
        }
    }

    /// Ended within [`AUTO_CLIMB_TOLERANCE`] of the start's height (the reference takes
    /// over), or by its `deadline` (`Failed`).
    fn advance_auto_climb(&mut self, now: f64, taking_off: bool, since: f64, deadline: f64) {
        if !self.take_off_goes_on(now, taking_off) {
            return;
        }
        let start = self.start.unwrap_or_default();
        let p = self.p.unwrap_or_default();
        if (p.z - start.z).abs() <= AUTO_CLIMB_TOLERANCE {
            let from = fence::clamp(&self.cfg.fence, &p);
            self.phase = Phase::Climb {
                path: Path::new(from, start, self.cfg.takeoff_speed),
                since: now,
            };
            self.climb(now);
        } else if now > deadline {
            self.fail(
                now,
                "takeoff",
                format!(
                    "at {:.3} m after {:.1} s of ArduCopter's climb to {:.3} m",
                    p.z,
                    now - since,
                    start.z
                ),
            );
        }
    }

    /// Ended at the start, or past the climb's time (`Failed`): [`Sequence::climb`].
    fn advance_climb(&mut self, now: f64, taking_off: bool) {
        if self.take_off_goes_on(now, taking_off) {
            self.climb(now);
        }
    }

    /// Ended by the swarm's first setpoint (`Flying`); holds at the start until then.
    fn advance_at_start(&mut self, now: f64, demand: &Demand) {
        match demand {
            Demand::TakeOff(_) if !self.take_off_silent(now) => self.stream_start(),
            Demand::Fly { setpoint, hold } => {
                self.phase = Phase::Flying;
                self.fly(now, Some(*setpoint), *hold);
            }
            _ => {}
        }
    }

    /// Ended by a landing: the swarm's ([`Sequence::begin_land`]), or one after
    /// `command_timeout` of hold ([`Sequence::fly`]).
    fn advance_flying(&mut self, now: f64, demand: &Demand) {
        match demand {
            Demand::Fly { setpoint, hold } => self.fly(now, Some(*setpoint), *hold),
            Demand::Stop | Demand::Kill | Demand::TakeOff(_) => self.fly(now, None, false),
            Demand::Land | Demand::Abort => {}
        }
    }

    /// Ended by `MAV_CMD_NAV_LAND` accepted, or by the landing mode in the heartbeat
    /// (`Descending`); a refusal only has it sent again.
    fn advance_landing(&mut self, now: f64, acks: &[COMMAND_ACK_DATA], landing: Landing) {
        let Landing {
            mut pending,
            at,
            deadline,
            mut refused,
            late,
        } = landing;
        // the landing mode in the heartbeat is the landing under way, answer or not
        let reply = pending.poll(now, acks);
        if self.land_seen || reply == Reply::Accepted {
            self.stream = None;
            self.phase = Phase::Descending { deadline, late };
            return;
        }
        match reply {
            Reply::Refused(r) => {
                if refused != Some(r) {
                    refused = Some(r);
                    self.record(
                        now,
                        "land",
                        format!("MAV_CMD_NAV_LAND refused: {r:?}: sent again every {ACK_TIMEOUT} s until it is accepted, holding meanwhile"),
                    );
                }
            }
            Reply::Resend(c) => self.send(c),
            Reply::Accepted | Reply::Waiting | Reply::NoAnswer(_) => {}
        }
        let late = late || self.land_late(now, deadline, refused);
        self.phase = Phase::Landing(Landing {
            pending,
            at,
            deadline,
            refused,
            late,
        });
    }

    /// Ended on the ground (`MAV_LANDED_STATE_ON_GROUND`, or a heartbeat that says
    /// disarmed): `Down` if disarmed, `OnGround` if not.
    fn advance_descending(&mut self, now: f64, inbox: &Inbox, deadline: f64, late: bool) {
        let on_ground = self.landed == Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND);
        let disarmed = self.armed_seen && self.fresh_disarmed(inbox);
        if on_ground || disarmed {
            let how = if disarmed && !on_ground {
                "the heartbeat says disarmed"
            } else {
                "EXTENDED_SYS_STATE MAV_LANDED_STATE_ON_GROUND"
            };
            self.record(now, "landed", how.into());
            if !self.disarmed_by_heartbeat(now, inbox) {
                self.phase = Phase::OnGround { since: now };
            }
        } else {
            let late = late || self.land_late(now, deadline, None);
            self.phase = Phase::Descending { deadline, late };
        }
    }

    /// Ended by a heartbeat that says disarmed (`Down`), or [`DISARM_WAIT`] after the
    /// landing by the disarm command.
    fn advance_on_ground(&mut self, now: f64, inbox: &Inbox, since: f64) {
        if !self.disarmed_by_heartbeat(now, inbox) && now - since > DISARM_WAIT {
            self.disarm_now(now);
        }
    }

    /// Ended by a heartbeat that says disarmed (`Down`) and nothing else: an answer may be
    /// the arm's, late.
    fn advance_disarming(&mut self, now: f64, inbox: &Inbox, disarming: Disarming) {
        if self.disarmed_by_heartbeat(now, inbox) {
            return;
        }
        let Disarming {
            mut command,
            since,
            mut sent,
            mut answer,
            mut late,
        } = disarming;
        for a in inbox
            .acks
            .iter()
            .filter(|a| a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
        {
            answer = Some(a.result);
        }
        if now - sent >= DISARM_RESEND {
            command.confirmation = command.confirmation.saturating_add(1);
            self.send(command);
            sent = now;
        }
        if !late && now - since > DISARM_TIMEOUT {
            late = true;
            let said = answer.map_or("no COMMAND_ACK".to_string(), |r| {
                format!("the last COMMAND_ACK said {r:?}")
            });
            self.error(
                now,
                "disarm",
                format!(
                    "no heartbeat says disarmed {DISARM_TIMEOUT} s after MAV_CMD_COMPONENT_ARM_DISARM ({said}): sending it again every {DISARM_RESEND} s; disarm the vehicle by hand, or SIGINT/SIGTERM ends vehicle-plant"
                ),
            );
        }
        self.phase = Phase::Disarming(Disarming {
            command,
            since,
            sent,
            answer,
            late,
        });
    }

    /// A heartbeat of this step that says disarmed ends the sequence (`Down`, recorded);
    /// whether one did.
    fn disarmed_by_heartbeat(&mut self, now: f64, inbox: &Inbox) -> bool {
        if !self.fresh_disarmed(inbox) {
            return false;
        }
        self.record(now, "disarmed", "heartbeat".into());
        self.phase = Phase::Down;
        true
    }

    /// A heartbeat of this step that says disarmed.
    fn fresh_disarmed(&self, inbox: &Inbox) -> bool {
        inbox.heartbeat.is_some() && self.mode.as_ref().is_some_and(|d| !d.armed)
    }

    /// Past the landing's `deadline`: the error, once (the caller keeps it); the vehicle
    /// goes on holding (or landing) and being sent the landing. Whether it is late.
    fn land_late(&mut self, now: f64, deadline: f64, refused: Option<MavResult>) -> bool {
        if now <= deadline {
            return false;
        }
        let z = self.p.map_or(f64::NAN, |p| p.z);
        let reason = if matches!(self.phase, Phase::Landing(_)) {
            let said = refused.map_or("no answer".to_string(), |r| format!("refused: {r:?}"));
            let at = self.hold_point();
            format!(
                "MAV_CMD_NAV_LAND still not accepted ({said}) at {z:.3} m when the landing's time ran out: holding at ({:.3}, {:.3}, {:.3}) and sending it again; land the vehicle by hand, or SIGINT/SIGTERM ends vehicle-plant and leaves it to its autopilot's failsafe",
                at.x, at.y, at.z
            )
        } else {
            format!("still not on the ground (at {z:.3} m) when the landing's time ran out: waiting for it; land the vehicle by hand, or SIGINT/SIGTERM ends vehicle-plant and leaves it to its autopilot")
        };
        self.error(now, "land", reason);
        true
    }

    /// Whether the vehicle, at `p` before the start, is taken for on the ground below its
    /// start: inside the fence (its floor less [`GROUND_TOLERANCE`]) and within
    /// [`START_OFFSET`] of below its start; otherwise why not.
    fn misplaced(&self, p: &Vector3<f64>) -> Option<String> {
        let f = &self.cfg.fence;
        let floor = [f.min[0], f.min[1], f.min[2] - GROUND_TOLERANCE];
        let here = format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z);
        if !(0..3).all(|r| floor[r] <= p[r] && p[r] <= f.max[r]) {
            return Some(format!(
                "the vehicle stands at {here}, outside the fence {:?}..{:?}: is its origin {:?} right?",
                f.min, f.max, self.cfg.origin.as_slice()
            ));
        }
        let start = self.start?;
        let off = (p.xy() - start.xy()).norm();
        (off > START_OFFSET).then(|| {
            format!(
                "the vehicle stands at {here}, {off:.3} m from below its start ({:.3}, {:.3}, {:.3}), more than {START_OFFSET} m: is its origin {:?} right?",
                start.x, start.y, start.z, self.cfg.origin.as_slice()
            )
        })
    }

    /// A pending command's answer; refused or unanswered, the error is out. Resent when
    /// due; while it is awaited, the phase goes on waiting on it (`phase` makes it again
    /// with the command's new state).
    fn answer(
        &mut self,
        now: f64,
        mut p: Pending,
        acks: &[COMMAND_ACK_DATA],
        step: &'static str,
        phase: fn(Pending) -> Phase,
    ) -> Outcome {
        let outcome = match p.poll(now, acks) {
            Reply::Accepted => Outcome::Accepted,
            Reply::Refused(r) => {
                self.fail(now, step, format!("{} refused: {r:?}", p.command.name()));
                Outcome::Refused
            }
            Reply::NoAnswer(why) => {
                self.fail(now, step, format!("{}: {why}", p.command.name()));
                Outcome::Unanswered
            }
            Reply::Resend(c) => {
                self.send(c);
                Outcome::Waiting
            }
            Reply::Waiting => Outcome::Waiting,
        };
        if outcome == Outcome::Waiting {
            self.phase = phase(p);
        }
        outcome
    }

    /// From connect to the start a silent link stops the sequence.
    fn take_off_silent(&mut self, now: f64) -> bool {
        if !self.silent(now) {
            return false;
        }
        let step = self.step_name();
        self.fail(
            now,
            step,
            format!("link silent: no message from the vehicle for more than {LINK_SILENT} s"),
        );
        true
    }

    fn connected(&mut self, now: f64, hb: &HEARTBEAT_DATA, from: Option<Addressee>) {
        let want = mode::mav_autopilot(self.cfg.autopilot);
        if hb.autopilot != want {
            self.fail(
                now,
                "connect",
                format!(
                    "its heartbeat says {:?}, the graph file says {} ({want:?})",
                    hb.autopilot, self.cfg.autopilot
                ),
            );
            return;
        }
        let d = mode::decode(hb, self.cfg.autopilot);
        let who = from.map_or(String::new(), |a| {
            format!("system {} component {}, ", a.system, a.component)
        });
        self.record(
            now,
            "connected",
            format!(
                "HEARTBEAT from {who}{:?}, mode {}, {}",
                hb.autopilot,
                d.mode,
                if d.armed { "armed" } else { "disarmed" }
            ),
        );
        self.ask_telemetry();
        self.phase = Phase::Telemetry {
            since: now,
            asked: now,
        };
    }

    fn ask_telemetry(&mut self) {
        let rate = self.cfg.setpoint_rate;
        for id in [
            LOCAL_POSITION_NED_DATA::ID,
            ATTITUDE_QUATERNION_DATA::ID,
            EXTENDED_SYS_STATE_DATA::ID,
        ] {
            self.send(Command::message_interval(id, rate));
        }
    }

    fn mode_accepted(&mut self, now: f64) {
        let step = self.mode_step();
        self.record(now, step, "MAV_CMD_DO_SET_MODE accepted".into());
        self.mode_deadline = Some(now + MODE_CONFIRM_TIMEOUT);
        let start = self.start.unwrap_or_default();
        match self.cfg.autopilot {
            Autopilot::Px4 => {
                let from = self.hold_point();
                let path = Path::new(from, start, self.cfg.takeoff_speed);
                self.record(
                    now,
                    "takeoff",
                    format!(
                        "climbing by setpoints at {} m/s to ({:.3}, {:.3}, {:.3})",
                        self.cfg.takeoff_speed, start.x, start.y, start.z
                    ),
                );
                self.phase = Phase::Climb { path, since: now };
                self.climb(now);
            }
            Autopilot::Ardupilot => {
                // no setpoints while ArduCopter climbs: a position target ends its take-off
                self.stream = None;
                // ArduPilot's param7 is metres above home, which it sets where it armed
                let c = Command::takeoff(start.z - self.home_height());
                self.send(c);
                self.phase = Phase::TakeoffCommand(Pending::new(c, now));
            }
        }
    }

    /// The take-off reference of this instant, and the start reached or the time out.
    fn climb(&mut self, now: f64) {
        let Phase::Climb { path, since } = self.phase.clone() else {
            return;
        };
        let (p, v) = path.at(now - since);
        self.stream = Some(Target::Track(Setpoint::full(p, v, Vector3::zeros())));
        let (Some(pos), Some(start)) = (self.p, self.start) else {
            return;
        };
        let (d, s) = ((pos - start).norm(), self.v.norm());
        if d <= TAKEOFF_TOLERANCE && s <= TAKEOFF_TOLERANCE {
            self.reached_start = true;
            self.record(
                now,
                "at_start",
                format!(
                    "within {d:.3} m and {s:.3} m/s of ({:.3}, {:.3}, {:.3})",
                    start.x, start.y, start.z
                ),
            );
            self.stream_start();
            self.phase = Phase::AtStart;
        } else if now - since > path.length() / path.speed + PHASE_MARGIN {
            self.fail(
                now,
                "takeoff",
                format!(
                    "still {d:.3} m and {s:.3} m/s from its start after {:.1} s (more than {TAKEOFF_TOLERANCE} m / m/s)",
                    now - since
                ),
            );
        }
    }

    /// At the start, and until the formation flies: its start, still.
    fn stream_start(&mut self) {
        let start = self.start.unwrap_or_default();
        self.stream = Some(Target::Track(Setpoint::full(
            start,
            Vector3::zeros(),
            Vector3::zeros(),
        )));
    }

    /// A formation step: the swarm's setpoint through the fence, or a hold, and after
    /// `command_timeout` of hold the landing.
    fn fly(&mut self, now: f64, setpoint: Option<Setpoint>, agent_hold: bool) {
        let pos = self.hold_point();
        let mut cause = if self.stopping {
            Some(Cause::Interrupted)
        } else if self.silent(now) {
            Some(Cause::LinkSilent)
        } else if agent_hold {
            Some(Cause::AgentLost)
        } else if self.fenced {
            Some(Cause::Fence)
        } else {
            None
        };
        let mut track = None;
        if let (None, Some(sp)) = (cause, setpoint) {
            let at = self.p.unwrap_or(pos);
            let finite =
                sp.p.iter()
                    .chain(&sp.v)
                    .all(|x| x.is_none_or(f64::is_finite))
                    && sp.a.iter().all(|x| x.is_finite());
            if !finite {
                // the fence reads positions alone: a velocity or an acceleration that is
                // not finite is stopped here, as a setpoint outside is
                self.fenced = true;
                cause = Some(Cause::Fence);
                self.record(
                    now,
                    "fence_hold",
                    format!(
                        "setpoint not finite (p {:?}, v {:?}, a [{}, {}, {}]): holding at ({:.3}, {:.3}, {:.3})",
                        sp.p, sp.v, sp.a.x, sp.a.y, sp.a.z, pos.x, pos.y, pos.z
                    ),
                );
            } else {
                match fence::guard(&self.cfg.fence, Target::Track(sp), &at) {
                    (t, None) => track = Some(t),
                    (_, Some(b)) => {
                        self.fenced = true;
                        cause = Some(Cause::Fence);
                        let detail = b.describe(&self.cfg.fence);
                        self.record(now, "fence_hold", detail);
                    }
                }
            }
        }
        let Some(cause) = cause else {
            if let Some(h) = self.hold.take() {
                let (event, detail) = if h.cause == Cause::LinkSilent {
                    (
                        "link_back",
                        "the vehicle is heard again: flying the swarm's setpoints",
                    )
                } else {
                    ("resumed", "its agent is back: flying the swarm's setpoints")
                };
                self.record(now, event, detail.into());
            }
            self.stream = track.or(self.stream);
            return;
        };
        let new = match self.hold {
            None => true,
            Some(h) => h.cause != cause,
        };
        if new {
            let at = self.hold.map_or(pos, |h| h.at);
            let since = self.hold.map_or(now, |h| h.since);
            let here = format!("holding at ({:.3}, {:.3}, {:.3})", at.x, at.y, at.z);
            match cause {
                Cause::Interrupted => {
                    self.record(now, "hold", format!("interrupted (SIGINT/SIGTERM): {here}"))
                }
                Cause::LinkSilent => self.record(
                    now,
                    "link_silent",
                    format!("no message from the vehicle for more than {LINK_SILENT} s: {here}"),
                ),
                Cause::AgentLost => self.record(
                    now,
                    "hold",
                    format!("its agent was given up by the plant: {here}"),
                ),
                // recorded with the breach above
                Cause::Fence => {}
            }
            self.hold = Some(Hold { since, at, cause });
        }
        let h = self.hold.expect("set above");
        self.stream = Some(Target::Hold(h.at));
        if now - h.since >= self.cfg.command_timeout {
            self.land_now(
                now,
                format!(
                    "held for {} s ([faults] command_timeout)",
                    self.cfg.command_timeout
                ),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mavlink::mode::px4_custom_mode;
    use mavlink::dialects::common::{
        MavAutopilot, MavCmd, MavModeFlag, MavResult, MavState, MavType, MavVtolState,
    };

    const DT: f64 = 0.02;
    const FENCE: Fence = Fence {
        min: [-5.0, -5.0, 0.0],
        max: [5.0, 5.0, 2.5],
    };

    fn config(autopilot: Autopilot) -> VehicleConfig {
        VehicleConfig {
            agent: 1,
            address: "udpin:127.0.0.1:14541".into(),
            autopilot,
            origin: Vector3::new(1.0, 2.0, 0.0),
            fence: FENCE,
            takeoff_speed: 0.5,
            command_timeout: 2.0,
            connect_timeout: 5.0,
            setpoint_rate: 50.0,
        }
    }

    /// How the scripted vehicle answers a command: `None`, not at all.
    type Answer = fn(&Command) -> Option<MavResult>;

    fn accept(_: &Command) -> Option<MavResult> {
        Some(MavResult::MAV_RESULT_ACCEPTED)
    }

    /// A scripted vehicle: answers commands by `answer`, flies whatever position it is
    /// streamed exactly (while armed in the swarm's mode), climbs by itself on
    /// NAV_TAKEOFF to its height above where it armed (ArduPilot), lands at `land_speed`
    /// and disarms on the ground.
    struct Sim {
        autopilot: Autopilot,
        origin: Vector3<f64>,
        p: Vector3<f64>,
        v: Vector3<f64>,
        /// the ground's height (world z)
        ground: f64,
        /// where it armed (ArduPilot's home), world z
        home: f64,
        land_speed: f64,
        /// NAV_LANDs still to answer MAV_RESULT_TEMPORARILY_REJECTED
        refuse_land: u32,
        armed: bool,
        custom_mode: u32,
        landing: bool,
        climb_to: Option<f64>,
        answer: Answer,
        acks: Vec<COMMAND_ACK_DATA>,
        silent: bool,
        no_position: bool,
        /// the heartbeat's autopilot field, if not the right one
        says: Option<MavAutopilot>,
        /// the mode switch is acknowledged but not made
        stubborn: bool,
        next_heartbeat: f64,
    }

    impl Sim {
        fn new(autopilot: Autopilot) -> Self {
            Self {
                autopilot,
                origin: config(autopilot).origin,
                p: Vector3::new(0.5, 1.0, 0.0),
                v: Vector3::zeros(),
                ground: 0.0,
                home: 0.0,
                land_speed: 1.0,
                refuse_land: 0,
                armed: false,
                custom_mode: match autopilot {
                    Autopilot::Px4 => px4_custom_mode(3, 0),
                    Autopilot::Ardupilot => 5,
                },
                landing: false,
                climb_to: None,
                answer: accept,
                acks: Vec::new(),
                silent: false,
                no_position: false,
                says: None,
                stubborn: false,
                next_heartbeat: 0.0,
            }
        }

        fn ours(&self) -> bool {
            match self.autopilot {
                Autopilot::Px4 => self.custom_mode == px4_custom_mode(6, 0),
                Autopilot::Ardupilot => self.custom_mode == 4,
            }
        }

        fn inbox(&mut self, now: f64) -> Inbox {
            if self.silent {
                return Inbox::default();
            }
            let mut inbox = Inbox {
                last_heard: Some(now),
                from: Some(Addressee {
                    system: 2,
                    component: 1,
                }),
                acks: std::mem::take(&mut self.acks),
                ..Inbox::default()
            };
            if now >= self.next_heartbeat {
                self.next_heartbeat = now + 1.0;
                let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
                if self.armed {
                    base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
                }
                inbox.heartbeat = Some(HEARTBEAT_DATA {
                    custom_mode: self.custom_mode,
                    mavtype: MavType::MAV_TYPE_QUADROTOR,
                    autopilot: self.says.unwrap_or(mode::mav_autopilot(self.autopilot)),
                    base_mode: base,
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                });
            }
            if !self.no_position {
                let ned = vehicle::frame::world_to_ned(&self.p, &self.origin);
                let vel = vehicle::frame::vector_world_to_ned(&self.v);
                inbox.position = Some(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: 0,
                    x: ned.x as f32,
                    y: ned.y as f32,
                    z: ned.z as f32,
                    vx: vel.x as f32,
                    vy: vel.y as f32,
                    vz: vel.z as f32,
                });
                inbox.extended = Some(EXTENDED_SYS_STATE_DATA {
                    vtol_state: MavVtolState::MAV_VTOL_STATE_MC,
                    landed_state: if self.p.z <= self.ground {
                        MavLandedState::MAV_LANDED_STATE_ON_GROUND
                    } else {
                        MavLandedState::MAV_LANDED_STATE_IN_AIR
                    },
                });
            }
            inbox
        }

        fn apply(&mut self, actions: &[Action]) {
            for a in actions {
                match a {
                    Action::Send(c) => self.command(c),
                    Action::Stream(Some(t)) if self.armed && self.ours() && !self.landing => {
                        if self.climb_to.is_some() {
                            // a position target ends ArduCopter's take-off
                            self.climb_to = None;
                        }
                        let sp = t.setpoint();
                        for r in 0..3 {
                            if let Some(p) = sp.p[r] {
                                self.p[r] = p;
                            }
                            self.v[r] = sp.v[r].unwrap_or(0.0);
                        }
                    }
                    _ => {}
                }
            }
            if let Some(z) = self.climb_to {
                self.p.z = (self.p.z + 1.0 * DT).min(z);
            }
            if self.landing {
                self.p.z = (self.p.z - self.land_speed * DT).max(self.ground);
                self.v = Vector3::zeros();
                if self.p.z == self.ground {
                    self.armed = false;
                }
            }
        }

        fn command(&mut self, c: &Command) {
            if self.silent {
                return;
            }
            if c.command == MavCmd::MAV_CMD_NAV_LAND && self.refuse_land > 0 {
                self.refuse_land -= 1;
                self.acks.push(COMMAND_ACK_DATA {
                    command: c.command,
                    result: MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                });
                return;
            }
            let Some(result) = (self.answer)(c) else {
                return;
            };
            self.acks.push(COMMAND_ACK_DATA {
                command: c.command,
                result,
            });
            if result != MavResult::MAV_RESULT_ACCEPTED {
                return;
            }
            match c.command {
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                    self.armed = c.params[0] == 1.0;
                    if self.armed {
                        self.home = self.p.z;
                    }
                }
                MavCmd::MAV_CMD_DO_SET_MODE if !self.stubborn => {
                    self.custom_mode = match self.autopilot {
                        Autopilot::Px4 => px4_custom_mode(c.params[1] as u8, c.params[2] as u8),
                        Autopilot::Ardupilot => c.params[1] as u32,
                    }
                }
                // param7 is metres above home
                MavCmd::MAV_CMD_NAV_TAKEOFF => self.climb_to = Some(self.home + c.params[6] as f64),
                MavCmd::MAV_CMD_NAV_LAND => {
                    self.landing = true;
                    self.climb_to = None;
                    self.custom_mode = match self.autopilot {
                        Autopilot::Px4 => px4_custom_mode(4, 6),
                        Autopilot::Ardupilot => 9,
                    };
                }
                _ => {}
            }
        }
    }

    /// What the sequence did, step by step.
    #[derive(Default)]
    struct Log {
        events: Vec<VehicleEvent>,
        sent: Vec<(f64, Command)>,
        fails: Vec<SequenceError>,
        stream: Option<Target>,
        /// anything was ever streamed
        streamed: bool,
    }

    impl Log {
        fn names(&self) -> Vec<&str> {
            self.events.iter().map(|e| e.event.as_str()).collect()
        }

        fn sent(&self, cmd: MavCmd) -> Vec<(f64, Command)> {
            self.sent
                .iter()
                .copied()
                .filter(|(_, c)| c.command == cmd)
                .collect()
        }

        fn event(&self, name: &str) -> Option<&VehicleEvent> {
            self.events.iter().find(|e| e.event == name)
        }
    }

    struct Run {
        seq: Sequence,
        sim: Sim,
        t: f64,
        log: Log,
    }

    impl Run {
        fn new(autopilot: Autopilot) -> Self {
            Self::with(config(autopilot), Sim::new(autopilot))
        }

        fn with(cfg: VehicleConfig, sim: Sim) -> Self {
            Self {
                seq: Sequence::new(cfg, 0.0),
                sim,
                t: 0.0,
                log: Log::default(),
            }
        }

        fn step(&mut self, demand: Demand) {
            self.t += DT;
            let inbox = self.sim.inbox(self.t);
            let actions = self.seq.step(self.t, &inbox, demand);
            assert!(matches!(actions.last(), Some(Action::Stream(_))));
            for a in &actions {
                match a {
                    Action::Send(c) => self.log.sent.push((self.t, *c)),
                    Action::Record(e) => self.log.events.push(e.clone()),
                    Action::Fail(e) => self.log.fails.push(e.clone()),
                    Action::Stream(s) => {
                        self.log.stream = *s;
                        self.log.streamed |= s.is_some();
                    }
                }
            }
            self.sim.apply(&actions);
        }

        /// Steps under `demand` until `done` or `seconds` pass; whether `done` came.
        fn until(&mut self, seconds: f64, demand: Demand, done: impl Fn(&Run) -> bool) -> bool {
            let end = self.t + seconds;
            while self.t < end {
                if done(self) {
                    return true;
                }
                self.step(demand);
            }
            done(self)
        }

        fn take_off(&mut self) {
            let start = START;
            assert!(
                self.until(30.0, Demand::TakeOff(start), |r| r.seq.at_start()),
                "not at its start: {:?} {:?}",
                self.log.names(),
                self.log.fails
            );
        }

        fn fly(&mut self, seconds: f64, sp: Setpoint, hold: bool) {
            self.until(seconds, Demand::Fly { setpoint: sp, hold }, |_| false);
        }
    }

    const START: Vector3<f64> = Vector3::new(0.5, 1.0, 1.0);

    fn at(x: f64, y: f64, z: f64) -> Setpoint {
        Setpoint::full(Vector3::new(x, y, z), Vector3::zeros(), Vector3::zeros())
    }

    #[test]
    fn px4_goes_through_the_whole_sequence_in_order() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        assert_eq!(
            r.log.names(),
            [
                "connected",
                "streaming",
                "armed",
                "offboard",
                "takeoff",
                "at_start"
            ]
        );
        // the telemetry asked for at the setpoint rate
        let asked: Vec<f32> = r
            .log
            .sent(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL)
            .iter()
            .map(|(_, c)| c.params[0])
            .collect();
        assert_eq!(asked, [32.0, 31.0, 245.0]);
        // armed after more than a second of setpoints, then OFFBOARD
        let streaming = r.log.event("streaming").unwrap().t;
        let (armed_at, arm) = r.log.sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)[0];
        assert!(armed_at - streaming > 1.0);
        assert_eq!(arm.params[0], 1.0);
        let modes = r.log.sent(MavCmd::MAV_CMD_DO_SET_MODE);
        assert_eq!(modes.len(), 1);
        assert_eq!(modes[0].1.params, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        // the climb took its length at takeoff_speed (1 m up at 0.5 m/s)
        let climb = r.log.event("at_start").unwrap().t - r.log.event("takeoff").unwrap().t;
        assert!((2.0..2.2).contains(&climb), "{climb}");
        // the swarm's setpoints go out as they are
        let sp = at(1.0, 1.5, 1.0);
        r.fly(1.0, sp, false);
        assert_eq!(r.log.stream, Some(Target::Track(sp)));
        let state = r.seq.state().unwrap();
        assert!((state.p - Vector3::new(1.0, 1.5, 1.0)).norm() < 1e-6);
        assert!(r.until(10.0, Demand::Land, |r| r.seq.is_down()));
        assert_eq!(&r.log.names()[6..], ["land", "landed", "disarmed"]);
        assert_eq!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).len(), 1);
        assert_eq!(r.log.stream, None);
        assert!(r.log.fails.is_empty());
    }

    #[test]
    fn ardupilot_takes_off_by_command_in_guided_without_setpoints_meanwhile() {
        let mut r = Run::new(Autopilot::Ardupilot);
        r.take_off();
        assert_eq!(
            r.log.names(),
            [
                "connected",
                "streaming",
                "armed",
                "guided",
                "takeoff",
                "at_start"
            ]
        );
        let modes = r.log.sent(MavCmd::MAV_CMD_DO_SET_MODE);
        assert_eq!(modes[0].1.params[..2], [1.0, 4.0]);
        let takeoff = r.log.sent(MavCmd::MAV_CMD_NAV_TAKEOFF);
        // the start's height above the vehicle's home, where it armed: the ground at z = 0
        // (here also its local origin's height: see the test with both apart)
        assert_eq!(takeoff[0].1.params[6], 1.0);
        assert!(r.log.fails.is_empty());
    }

    #[test]
    fn ardupilot_streams_nothing_while_it_climbs_by_itself() {
        let mut r = Run::new(Autopilot::Ardupilot);
        let start = START;
        r.until(30.0, Demand::TakeOff(start), |r| {
            r.log.event("takeoff").is_some()
        });
        // from the take-off command on, up to the start's height, nothing streams
        r.until(0.5, Demand::TakeOff(start), |_| false);
        assert_eq!(r.log.stream, None);
        assert!(r.sim.climb_to.is_some());
        r.take_off();
    }

    #[test]
    fn a_refused_arm_is_an_error_naming_the_vehicle_and_the_step() {
        let mut sim = Sim::new(Autopilot::Px4);
        sim.answer = |c| {
            Some(
                if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.params[0] == 1.0 {
                    MavResult::MAV_RESULT_DENIED
                } else {
                    MavResult::MAV_RESULT_ACCEPTED
                },
            )
        };
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(10.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        let e = &r.log.fails[0];
        assert_eq!((e.agent, e.step), (1, "arm"));
        let msg = e.to_string();
        assert!(
            msg.starts_with("agent 1 (px4, udpin:127.0.0.1:14541): arm: "),
            "{msg}"
        );
        assert!(msg.contains("MAV_RESULT_DENIED"), "{msg}");
        assert_eq!(r.log.event("error").unwrap().detail, msg);
        // nothing flew, nothing is armed: no mode switch, no landing, no disarm
        assert!(r.log.sent(MavCmd::MAV_CMD_DO_SET_MODE).is_empty());
        assert!(r.seq.is_down());
        r.until(2.0, Demand::Abort, |_| false);
        assert!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).is_empty());
        assert_eq!(r.log.sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).len(), 1);
    }

    #[test]
    fn an_unanswered_arm_is_sent_three_times_then_an_error() {
        let mut sim = Sim::new(Autopilot::Px4);
        sim.answer = |c| {
            (c.command != MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
                .then_some(MavResult::MAV_RESULT_ACCEPTED)
        };
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(20.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        let arms = r.log.sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        assert_eq!(arms.len(), 3);
        assert_eq!(
            arms.iter().map(|(_, c)| c.confirmation).collect::<Vec<_>>(),
            [0, 1, 2]
        );
        let e = &r.log.fails[0];
        assert_eq!(e.step, "arm");
        assert!(e.reason.contains("no COMMAND_ACK"), "{e}");
        // given up one ACK_TIMEOUT after the third send
        let gave_up = r.log.event("error").unwrap().t;
        assert!((gave_up - arms[2].0 - 1.0).abs() < 2.0 * DT);
        // it may have armed without a word: the abort disarms it
        assert!(!r.seq.is_down());
        r.until(0.1, Demand::Abort, |_| false);
        let last = r.log.sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        assert_eq!(last.len(), 4);
        assert_eq!(last[3].1.params[0], 0.0);
    }

    #[test]
    fn no_heartbeat_is_a_connect_error_after_the_connect_timeout() {
        let mut sim = Sim::new(Autopilot::Px4);
        sim.silent = true;
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(10.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        assert_eq!(r.log.fails[0].step, "connect");
        assert!((r.t - 5.0).abs() < 2.0 * DT);
        assert!(r.log.sent.is_empty());
    }

    #[test]
    fn a_vehicle_of_another_autopilot_is_refused_at_connect() {
        let mut sim = Sim::new(Autopilot::Px4);
        sim.says = Some(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(2.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        assert_eq!(r.log.fails[0].step, "connect");
        assert!(r.log.fails[0].reason.contains("ARDUPILOTMEGA"));
    }

    #[test]
    fn no_position_is_a_telemetry_error_asked_for_every_second() {
        let mut sim = Sim::new(Autopilot::Px4);
        sim.no_position = true;
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(20.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        assert_eq!(r.log.fails[0].step, "telemetry");
        let asks = r.log.sent(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL).len();
        // 3 messages, asked at connect and about once a second for 10 s
        assert!((30..=36).contains(&asks), "{asks}");
    }

    #[test]
    fn a_mode_switch_the_heartbeat_never_shows_is_an_error() {
        let mut sim = Sim::new(Autopilot::Px4);
        sim.stubborn = true;
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(20.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        let e = &r.log.fails[0];
        assert_eq!(e.step, "offboard");
        assert!(e.reason.contains("POSCTL"), "{e}");
    }

    #[test]
    fn a_start_outside_the_fence_stops_the_take_off_before_arming() {
        let mut r = Run::new(Autopilot::Px4);
        let start = Vector3::new(0.5, 1.0, 3.0);
        assert!(r.until(5.0, Demand::TakeOff(start), |r| !r.log.fails.is_empty()));
        assert_eq!(r.log.fails[0].step, "takeoff");
        assert!(r.log.sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).is_empty());
        assert!(r.until(1.0, Demand::Abort, |r| r.seq.is_down()));
    }

    #[test]
    fn a_link_silent_during_the_take_off_stops_it() {
        let mut r = Run::new(Autopilot::Px4);
        r.until(10.0, Demand::TakeOff(START), |r| {
            r.log.event("offboard").is_some()
        });
        r.sim.silent = true;
        assert!(r.until(2.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        let e = &r.log.fails[0];
        assert_eq!(e.step, "takeoff");
        assert!(e.reason.contains("link silent"));
        // it holds in the air meanwhile
        assert!(matches!(r.log.stream, Some(Target::Hold(_))));
    }

    #[test]
    fn a_pilot_who_takes_over_keeps_the_vehicle_and_gets_no_command_again() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        r.fly(1.0, at(1.0, 1.0, 1.0), false);
        r.sim.custom_mode = px4_custom_mode(3, 0);
        r.fly(1.5, at(1.2, 1.0, 1.0), false);
        let e = r.log.event("pilot_took_over").expect("no takeover seen");
        assert!(e.detail.contains("POSCTL"), "{}", e.detail);
        assert_eq!(r.log.stream, None);
        let sent = r.log.sent.len();
        // the swarm's landing leaves it alone: no land, no mode, nothing
        assert!(r.until(5.0, Demand::Land, |r| r.seq.is_down()));
        r.until(5.0, Demand::Abort, |_| false);
        r.until(5.0, Demand::Stop, |_| false);
        assert_eq!(r.log.sent.len(), sent);
        assert_eq!(r.log.stream, None);
        assert!(r.log.fails.is_empty());
    }

    #[test]
    fn a_silent_link_holds_and_lands_after_the_command_timeout() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        let sp = at(1.0, 1.0, 1.0);
        r.fly(1.0, sp, false);
        let quiet = r.t;
        r.sim.silent = true;
        r.fly(0.4, sp, false);
        assert_eq!(r.log.stream, Some(Target::Track(sp)), "held too early");
        r.fly(0.2, sp, false);
        let e = r.log.event("link_silent").expect("no link_silent").clone();
        assert!(e.t - quiet > LINK_SILENT && e.t - quiet < LINK_SILENT + 3.0 * DT);
        assert_eq!(
            r.log.stream,
            Some(Target::Hold(Vector3::new(1.0, 1.0, 1.0)))
        );
        assert!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).is_empty());
        r.fly(2.0, sp, false);
        let land = r.log.sent(MavCmd::MAV_CMD_NAV_LAND);
        assert!(!land.is_empty(), "no landing after command_timeout");
        assert!((land[0].0 - e.t - 2.0).abs() < 2.0 * DT);
        assert!(r.log.event("land").is_some());
    }

    #[test]
    fn a_link_back_before_the_timeout_flies_on() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        let sp = at(1.0, 1.0, 1.0);
        r.sim.silent = true;
        r.fly(1.0, sp, false);
        assert!(r.log.event("link_silent").is_some());
        r.sim.silent = false;
        r.fly(0.2, sp, false);
        assert!(r.log.event("link_back").is_some());
        assert_eq!(r.log.stream, Some(Target::Track(sp)));
        r.fly(3.0, sp, false);
        assert!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).is_empty());
    }

    #[test]
    fn a_setpoint_outside_the_fence_is_never_sent_and_the_vehicle_holds_then_lands() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        r.fly(0.5, at(4.0, 1.0, 1.0), false);
        let out = at(5.5, 1.0, 1.0);
        r.step(Demand::Fly {
            setpoint: out,
            hold: false,
        });
        let e = r.log.event("fence_hold").expect("no fence_hold");
        assert!(e.detail.contains("outside the fence"));
        assert_eq!(
            r.log.stream,
            Some(Target::Hold(Vector3::new(4.0, 1.0, 1.0)))
        );
        // the fence hold stays, whatever comes next
        r.fly(1.0, at(0.0, 0.0, 1.0), false);
        assert_eq!(
            r.log.stream,
            Some(Target::Hold(Vector3::new(4.0, 1.0, 1.0)))
        );
        r.fly(1.1, out, false);
        assert_eq!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).len(), 1);
        assert_eq!(
            r.log.names().iter().filter(|n| **n == "fence_hold").count(),
            1
        );
    }

    #[test]
    fn a_given_up_agent_holds_its_vehicle_until_it_is_back_or_lands_it() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        let sp = at(1.0, 1.0, 1.0);
        r.fly(0.5, sp, false);
        r.fly(1.0, at(2.0, 2.0, 1.0), true);
        assert!(r.log.event("hold").is_some());
        assert_eq!(
            r.log.stream,
            Some(Target::Hold(Vector3::new(1.0, 1.0, 1.0)))
        );
        r.fly(0.5, sp, false);
        assert!(r.log.event("resumed").is_some());
        r.fly(2.5, sp, true);
        assert_eq!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).len(), 1);
    }

    #[test]
    fn ctrl_c_in_the_air_holds_then_lands_and_disarms() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        r.fly(0.5, at(1.0, 1.0, 1.0), false);
        r.until(1.0, Demand::Stop, |_| false);
        let hold = r.log.event("hold").expect("no hold").clone();
        assert!(hold.detail.contains("interrupted"));
        assert!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).is_empty());
        assert!(r.until(10.0, Demand::Stop, |r| r.seq.is_down()));
        let land = r.log.event("land").unwrap();
        assert!((land.t - hold.t - 2.0).abs() < 2.0 * DT);
        assert!(r.log.event("disarmed").is_some());
    }

    #[test]
    fn ctrl_c_during_the_take_off_holds_too() {
        let mut r = Run::new(Autopilot::Px4);
        r.until(10.0, Demand::TakeOff(START), |r| {
            r.log.event("offboard").is_some()
        });
        r.until(0.5, Demand::TakeOff(START), |_| false);
        r.step(Demand::Stop);
        assert!(matches!(r.log.stream, Some(Target::Hold(_))));
        assert!(r.until(10.0, Demand::Stop, |r| r.seq.is_down()));
        assert_eq!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).len(), 1);
    }

    #[test]
    fn ctrl_c_before_arming_sends_nothing() {
        let mut r = Run::new(Autopilot::Px4);
        r.until(10.0, Demand::TakeOff(START), |r| {
            r.log.event("streaming").is_some()
        });
        let sent = r.log.sent.len();
        r.step(Demand::Stop);
        assert!(r.seq.is_down());
        assert_eq!(r.log.stream, None);
        r.until(1.0, Demand::Stop, |_| false);
        assert_eq!(r.log.sent.len(), sent);
    }

    #[test]
    fn a_vehicle_that_does_not_disarm_after_landing_is_disarmed_by_command() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        r.until(3.0, Demand::Land, |r| r.log.event("landed").is_some());
        // keep it armed on the ground
        r.sim.landing = false;
        r.sim.armed = true;
        assert!(r.until(10.0, Demand::Land, |r| r.seq.is_down()));
        let disarms: Vec<_> = r
            .log
            .sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
            .into_iter()
            .filter(|(_, c)| c.params[0] == 0.0)
            .collect();
        assert_eq!(disarms.len(), 1);
        assert!(disarms[0].0 - r.log.event("landed").unwrap().t > DISARM_WAIT);
    }

    #[test]
    fn the_state_is_the_vehicles_telemetry_in_the_world_frame() {
        let mut r = Run::new(Autopilot::Px4);
        r.until(5.0, Demand::TakeOff(START), |r| r.seq.state().is_some());
        let s = r.seq.state().unwrap();
        assert!((s.p - Vector3::new(0.5, 1.0, 0.0)).norm() < 1e-6);
        assert_eq!(s.eta, Vector4::zeros());
    }

    #[test]
    fn the_take_off_path_climbs_then_crosses_at_its_speed() {
        let p = Path::new(
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 1.0),
            0.5,
        );
        assert_eq!(p.length(), 2.0);
        let (a, va) = p.at(1.0);
        assert!((a - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-12);
        assert_eq!(va, Vector3::new(0.0, 0.0, 0.5));
        let (b, vb) = p.at(3.0);
        assert!((b - Vector3::new(0.5, 0.0, 1.0)).norm() < 1e-12);
        assert_eq!(vb, Vector3::new(0.5, 0.0, 0.0));
        assert_eq!(p.at(5.0), (Vector3::new(1.0, 0.0, 1.0), Vector3::zeros()));
    }

    fn disarms(r: &Run) -> Vec<(f64, Command)> {
        r.log
            .sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
            .into_iter()
            .filter(|(_, c)| c.params[0] == 0.0)
            .collect()
    }

    #[test]
    fn a_refused_landing_is_sent_again_holding_meanwhile_until_it_is_accepted() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        r.fly(0.5, at(1.0, 1.0, 1.0), false);
        r.sim.refuse_land = 3;
        r.until(0.5, Demand::Land, |_| false);
        // refused: it holds where it was, in the air
        assert_eq!(
            r.log.stream,
            Some(Target::Hold(Vector3::new(1.0, 1.0, 1.0)))
        );
        assert!(!r.seq.is_down() && !r.seq.failed());
        assert!(r.until(20.0, Demand::Land, |r| r.seq.is_down()));
        let lands = r.log.sent(MavCmd::MAV_CMD_NAV_LAND);
        assert_eq!(lands.len(), 4, "{lands:?}");
        for w in lands.windows(2) {
            let gap = w[1].0 - w[0].0;
            assert!((gap - ACK_TIMEOUT).abs() < 2.0 * DT, "{gap}");
        }
        // the refusal is told once, then the landing as usual
        assert_eq!(&r.log.names()[6..], ["land", "land", "landed", "disarmed"]);
        let refused = &r.log.events[7].detail;
        assert!(
            refused.contains("MAV_RESULT_TEMPORARILY_REJECTED"),
            "{refused}"
        );
        assert!(r.log.fails.is_empty(), "{:?}", r.log.fails);
        assert!(!r.sim.armed);
    }

    #[test]
    fn a_landing_refused_past_its_time_is_an_error_and_the_vehicle_still_holds_and_is_sent_it() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        r.fly(0.5, at(1.0, 1.0, 1.0), false);
        r.sim.refuse_land = u32::MAX;
        let begun = r.t;
        // 1 m at 0.2 m/s plus PHASE_MARGIN
        let deadline = begun + 1.0 / LAND_SPEED_FLOOR + PHASE_MARGIN;
        r.until(deadline - begun - 0.5, Demand::Land, |_| false);
        assert!(r.log.fails.is_empty());
        assert!(!r.seq.stuck());
        r.until(1.0, Demand::Land, |_| false);
        assert_eq!(r.log.fails.len(), 1);
        let e = &r.log.fails[0];
        assert_eq!(e.step, "land");
        assert!(e.reason.contains("MAV_RESULT_TEMPORARILY_REJECTED"), "{e}");
        assert!(e.reason.contains("SIGINT/SIGTERM"), "{e}");
        let said = r.log.event("error").unwrap().t;
        assert!((said - deadline).abs() < 2.0 * DT, "{said} {deadline}");
        // reported once; it still holds, is sent the landing, and is not down
        r.until(5.0, Demand::Land, |_| false);
        assert_eq!(r.log.fails.len(), 1);
        assert!(r.seq.stuck() && !r.seq.is_down());
        assert_eq!(
            r.log.stream,
            Some(Target::Hold(Vector3::new(1.0, 1.0, 1.0)))
        );
        let after = r
            .log
            .sent(MavCmd::MAV_CMD_NAV_LAND)
            .iter()
            .filter(|(t, _)| *t > said)
            .count();
        assert!((4..=6).contains(&after), "{after}");
        // Ctrl-C now changes nothing: it is landing
        r.until(1.0, Demand::Stop, |_| false);
        assert!(r.seq.stuck());
        // accepted at last: it lands and disarms
        r.sim.refuse_land = 0;
        assert!(r.until(10.0, Demand::Land, |r| r.seq.is_down()));
        assert!(!r.seq.stuck());
        assert_eq!(r.log.events.last().unwrap().event, "disarmed");
    }

    #[test]
    fn ctrl_c_after_a_failed_start_disarms_a_vehicle_armed_on_the_ground() {
        let mut sim = Sim::new(Autopilot::Px4);
        sim.answer = |c| {
            Some(if c.command == MavCmd::MAV_CMD_DO_SET_MODE {
                MavResult::MAV_RESULT_DENIED
            } else {
                MavResult::MAV_RESULT_ACCEPTED
            })
        };
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(10.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        assert_eq!(r.log.fails[0].step, "offboard");
        assert!(r.sim.armed && !r.seq.is_down());
        assert!(disarms(&r).is_empty());
        assert!(r.until(3.0, Demand::Stop, |r| r.seq.is_down()));
        assert_eq!(disarms(&r).len(), 1);
        assert!(!r.sim.armed);
        assert_eq!(r.log.events.last().unwrap().event, "disarmed");
        assert!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).is_empty());
    }

    #[test]
    fn only_a_heartbeat_that_says_disarmed_ends_a_disarm_not_a_late_answer_to_the_arm() {
        // the vehicle answers no arm or disarm; it armed without a word
        let mut sim = Sim::new(Autopilot::Px4);
        sim.answer = |c| {
            (c.command != MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
                .then_some(MavResult::MAV_RESULT_ACCEPTED)
        };
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(20.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        r.sim.armed = true;
        r.step(Demand::Abort);
        assert_eq!(disarms(&r).len(), 1);
        // the arm's answer, late
        r.sim.acks.push(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            result: MavResult::MAV_RESULT_ACCEPTED,
        });
        r.step(Demand::Abort);
        assert!(
            !r.seq.is_down(),
            "a late answer to the arm taken for the disarm"
        );
        // resent, and past DISARM_TIMEOUT an error; still armed, so not down
        let fails = r.log.fails.len();
        r.until(DISARM_TIMEOUT + 0.5, Demand::Abort, |_| false);
        assert!(!r.seq.is_down() && r.seq.stuck());
        let sent = disarms(&r);
        assert!((5..=7).contains(&sent.len()), "{}", sent.len());
        assert!((sent[1].0 - sent[0].0 - DISARM_RESEND).abs() < 2.0 * DT);
        assert_eq!(r.log.fails.len(), fails + 1);
        let e = r.log.fails.last().unwrap();
        assert_eq!(e.step, "disarm");
        assert!(
            e.reason.contains("no COMMAND_ACK") || e.reason.contains("MAV_RESULT_ACCEPTED"),
            "{e}"
        );
        // the vehicle takes the disarm at last: its heartbeat ends it
        r.sim.answer = accept;
        assert!(r.until(5.0, Demand::Abort, |r| r.seq.is_down()));
        assert!(!r.sim.armed);
        assert_eq!(r.log.events.last().unwrap().detail, "heartbeat");
    }

    #[test]
    fn a_vehicle_standing_outside_the_fence_is_not_streamed_to_nor_armed() {
        // x 5.3 in a fence to x = 5, 0.4 m from below its start
        let start = Vector3::new(4.9, 1.0, 1.0);
        let mut sim = Sim::new(Autopilot::Px4);
        sim.p = Vector3::new(5.3, 1.0, 0.0);
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(5.0, Demand::TakeOff(start), |r| !r.log.fails.is_empty()));
        let e = &r.log.fails[0];
        assert_eq!(e.step, "stream");
        let m = e.to_string();
        assert!(
            m.starts_with("agent 1 (px4, udpin:127.0.0.1:14541): stream: "),
            "{m}"
        );
        assert!(m.contains("(5.300, 1.000, 0.000)"), "{m}");
        assert!(m.contains("[-5.0, -5.0, 0.0]..[5.0, 5.0, 2.5]"), "{m}");
        assert!(!r.log.streamed);
        assert!(r.log.sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).is_empty());
        assert!(r.seq.is_down());
        // below the floor: within GROUND_TOLERANCE it stands on the ground, not beyond
        for (z, ok) in [(-0.05, true), (-0.15, false)] {
            let mut sim = Sim::new(Autopilot::Px4);
            sim.p.z = z;
            sim.ground = z;
            let mut r = Run::with(config(Autopilot::Px4), sim);
            r.until(3.0, Demand::TakeOff(START), |r| {
                !r.log.fails.is_empty() || r.log.event("armed").is_some()
            });
            assert_eq!(r.log.fails.is_empty(), ok, "z {z}: {:?}", r.log.fails);
        }
    }

    #[test]
    fn a_vehicle_standing_away_from_below_its_start_is_not_armed() {
        let mut sim = Sim::new(Autopilot::Px4);
        sim.p = Vector3::new(1.5, 1.0, 0.0);
        let mut r = Run::with(config(Autopilot::Px4), sim);
        assert!(r.until(5.0, Demand::TakeOff(START), |r| !r.log.fails.is_empty()));
        let e = &r.log.fails[0];
        assert_eq!(e.step, "stream");
        assert!(e.reason.contains("(1.500, 1.000, 0.000)"), "{e}");
        assert!(
            e.reason
                .contains("1.000 m from below its start (0.500, 1.000, 1.000)"),
            "{e}"
        );
        assert!(e.reason.contains("origin"), "{e}");
        assert!(!r.log.streamed);
        assert!(r.log.sent(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).is_empty());
    }

    #[test]
    fn ardupilot_takes_off_to_the_starts_height_above_the_ground_it_armed_on() {
        // its local origin 0.3 m up, the ground it stands on 0.08 m below the fence's
        // floor: above the origin would be 0.7 m, above the ground brought into the fence
        // 1.0 m; above its home, where it armed, 1.08 m
        let mut cfg = config(Autopilot::Ardupilot);
        cfg.origin.z = 0.3;
        let mut sim = Sim::new(Autopilot::Ardupilot);
        sim.origin = cfg.origin;
        sim.p.z = -0.08;
        sim.ground = -0.08;
        let mut r = Run::with(cfg, sim);
        r.take_off();
        let takeoff = r.log.sent(MavCmd::MAV_CMD_NAV_TAKEOFF);
        assert!(
            (takeoff[0].1.params[6] - 1.08).abs() < 1e-5,
            "{:?}",
            takeoff[0]
        );
        let e = r.log.event("takeoff").unwrap();
        assert!(e.detail.contains("1.08 m"), "{}", e.detail);
        // the hold before arming was brought into the fence all the same
        let s = r.log.event("streaming").unwrap();
        assert!(s.detail.contains("(0.500, 1.000, 0.000)"), "{}", s.detail);
        assert!((r.seq.state().unwrap().p - START).norm() < 0.05);
    }

    #[test]
    fn a_pilot_who_takes_over_during_the_descent_gets_nothing_more_not_after_ctrl_c_either() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        r.sim.land_speed = 0.2;
        r.until(1.5, Demand::Land, |_| false);
        // landing in AUTO_LAND, seen in a heartbeat
        assert_eq!(r.sim.custom_mode, px4_custom_mode(4, 6));
        assert!(r.sim.p.z > 0.5);
        r.sim.landing = false;
        r.sim.custom_mode = px4_custom_mode(3, 0);
        r.until(1.5, Demand::Land, |_| false);
        let e = r.log.event("pilot_took_over").expect("no takeover seen");
        assert!(e.detail.contains("POSCTL"), "{}", e.detail);
        assert!(r.seq.is_down());
        let sent = r.log.sent.len();
        // past the landing's time, and Ctrl-C: nothing to it
        r.until(40.0, Demand::Land, |_| false);
        r.until(5.0, Demand::Stop, |_| false);
        assert_eq!(r.log.sent.len(), sent);
        assert_eq!(r.log.stream, None);
        assert!(r.log.fails.is_empty());
    }

    #[test]
    fn a_pilot_who_takes_over_while_the_landing_is_refused_gets_nothing_more() {
        let mut r = Run::new(Autopilot::Ardupilot);
        r.take_off();
        r.sim.refuse_land = u32::MAX;
        r.until(2.0, Demand::Land, |_| false);
        assert!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).len() >= 2);
        // LOITER on the pilot's switch
        r.sim.custom_mode = 5;
        r.until(1.5, Demand::Land, |_| false);
        assert!(r.log.event("pilot_took_over").is_some());
        assert!(r.seq.is_down());
        let sent = r.log.sent.len();
        r.until(40.0, Demand::Abort, |_| false);
        r.until(5.0, Demand::Stop, |_| false);
        assert_eq!(r.log.sent.len(), sent);
        assert_eq!(r.log.stream, None);
    }

    #[test]
    fn leaving_the_land_mode_for_ours_is_a_takeover_too() {
        let mut r = Run::new(Autopilot::Px4);
        r.take_off();
        r.sim.land_speed = 0.2;
        r.until(1.5, Demand::Land, |_| false);
        r.sim.landing = false;
        r.sim.custom_mode = px4_custom_mode(6, 0);
        r.until(1.5, Demand::Land, |_| false);
        assert!(r.log.event("pilot_took_over").is_some());
        assert!(r.seq.is_down());
    }

    #[test]
    fn a_setpoint_that_is_not_finite_is_held_as_one_outside_the_fence() {
        for bad in ["velocity", "acceleration"] {
            let mut r = Run::new(Autopilot::Px4);
            r.take_off();
            r.fly(0.5, at(1.0, 1.0, 1.0), false);
            let mut sp = at(1.2, 1.0, 1.0);
            match bad {
                "velocity" => sp.v[0] = Some(f64::NAN),
                _ => sp.a.y = f64::INFINITY,
            }
            r.step(Demand::Fly {
                setpoint: sp,
                hold: false,
            });
            let e = r.log.event("fence_hold").expect("no fence_hold");
            assert!(e.detail.contains("not finite"), "{bad}: {}", e.detail);
            assert_eq!(
                r.log.stream,
                Some(Target::Hold(Vector3::new(1.0, 1.0, 1.0))),
                "{bad}"
            );
            // for good, as the fence's: it lands after command_timeout
            r.fly(2.1, at(1.0, 1.0, 1.0), false);
            assert_eq!(r.log.sent(MavCmd::MAV_CMD_NAV_LAND).len(), 1, "{bad}");
        }
    }
}
