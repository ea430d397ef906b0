//! One Crazyflie's flight sequence and its safety rules, as a state machine:
//! [`CfSequence::step`] takes the packets that came from the vehicle since the last step,
//! what the swarm wants of it ([`Demand`]) and the time, and returns what to do
//! ([`Action`]: send a packet, stream a full-state setpoint, record an event, report an
//! error). No sockets, no clock: the shell ([`crate::crazyflie::link`]) sends and keeps
//! the time. Positions here are in the swarm's world frame; a packet carries the
//! vehicle's own frame (its estimate's origin at `origin` in the world).
//!
//! The sequence (docs/crazyflie.md):
//! 1. connect ([`crate::crazyflie::connect`]): the protocol version, the TOCs,
//!    `commander.enHighLevel = 1`, the estimate's and the battery's log blocks, within
//!    `connect_timeout` for the first answer and [`CONNECT_TIMEOUT`] for all of it;
//! 2. check: the battery at or above `[crazyflie] low_battery`, the estimate still
//!    (below [`STILL_SPEED`] for [`STILL_TIME`]: a Kalman filter that has not converged,
//!    or a vehicle in someone's hand, drifts), standing in the fence and below its start
//!    (within [`START_OFFSET`]: further, its origin is probably wrong);
//! 3. arm: the supervisor's arming request, answered armed (a Crazyflie 2.x arms itself
//!    and answers so; a Brushless waits for it), resent every [`RESEND`] for
//!    [`ARM_TIMEOUT`];
//! 4. take off: the high-level commander's `takeoff` to the start's height at
//!    `takeoff_speed`, then `go_to` the start; the vehicle plans both on board;
//! 5. at start: within `TAKEOFF_TOLERANCE` of the start in position and speed (the
//!    plant's own rule); it hovers there, on its high-level commander, until the
//!    formation starts;
//! 6. fly: the swarm's p, v, sat(u) as one full-state setpoint at the setpoint rate,
//!    through the fence (the streamed setpoint takes over from the high-level commander:
//!    it has the higher priority in the firmware's commander);
//! 7. land: `notify_setpoint_stop` (the high-level commander takes over again) and at
//!    once the high-level `land` to the height it stood at before take-off (the idle
//!    planner would cut the motors), answered, within its time at `takeoff_speed` plus
//!    `PHASE_MARGIN`;
//! 8. landed: within [`LANDED_HEIGHT`] of its ground and still for [`LANDED_TIME`];
//!    then the high-level `stop` (motors off): down.
//!
//! Safety, once the vehicle is in the air: its agent given up by the plant, Ctrl-C, a
//! link silent for [`LINK_SILENT`], a setpoint outside the fence or with a number that is
//! not finite, a battery below `low_battery` for [`BATTERY_TIME`]: the vehicle holds
//! where it is (a full-state setpoint there with zero velocity while it streams, the
//! high-level `go_to` there before), and after `command_timeout` of hold it lands. A hold
//! for a lost agent or a silent link ends when the cause does; the others are for good.
//! [`Demand::Kill`] (a second Ctrl-C) sends the supervisor's emergency stop: the motors
//! stop at once and the vehicle stays locked until it is restarted.
//!
//! What the vehicle does on its own when this side goes silent (docs/crazyflie.md "What a
//! Crazyflie does on its own"): while it streams, its commander's watchdog levels it after
//! 500 ms and stops its motors after 2 s; on its high-level commander it hovers where
//! its plan ends.

use crtp::commander::{self, FullState};
use crtp::{high_level, log as clog, supervisor, Packet};
use nalgebra::{Vector3, Vector4};
use plant_sim::fleet::{PHASE_MARGIN, TAKEOFF_TOLERANCE};
use plant_sim::summary::VehicleEvent;
use topology::Fence;
use vehicle::{Setpoint, State};

use crate::crazyflie::connect::{self, Connect, BATTERY_BLOCK, STATE_BLOCK};
pub use crate::Demand;

/// A vehicle from which nothing at all came for this long is silent, s.
pub const LINK_SILENT: f64 = 0.5;
/// How much longer than `connect_timeout` the whole connection may take, s (a real
/// Crazyflie lists about 700 TOC entries, one packet each over the radio).
pub const CONNECT_TIMEOUT: f64 = 60.0;
/// A command unanswered this long is sent again, s.
pub const RESEND: f64 = connect::RESEND;
/// How long the arming request may take to be answered armed, s.
pub const ARM_TIMEOUT: f64 = 3.0;
/// Below this speed the estimate is still, m/s.
pub const STILL_SPEED: f64 = 0.05;
/// For this long, s.
pub const STILL_TIME: f64 = 1.0;
/// How long the check may wait for a still estimate and a battery value, s.
pub const CHECK_TIMEOUT: f64 = 10.0;
/// How far below the fence's floor a vehicle may stand and still be on the ground inside
/// it, m.
pub const GROUND_TOLERANCE: f64 = 0.1;
/// How far from below its start a vehicle may stand before the start, horizontally, m.
pub const START_OFFSET: f64 = 0.5;
/// A landed vehicle is within this of the height it took off from, m.
pub const LANDED_HEIGHT: f64 = 0.05;
/// And still for this long, s.
pub const LANDED_TIME: f64 = 0.5;
/// A battery below `low_battery` for this long is low (a climb sags it for moments), s.
pub const BATTERY_TIME: f64 = 1.0;
/// An estimate missing this long means the firmware may have deleted the log blocks (it
/// does after a radio gap of a second): they are made again, s.
pub const LOG_RESTART: f64 = 1.0;
/// How far above the fence's floor a vehicle may stand before the take-off, m: higher,
/// it is probably in the air already (a swarm started again over hovering vehicles).
pub const MAX_GROUND_HEIGHT: f64 = 0.3;
/// How often a landing past its time is sent again, s.
pub const LATE_RESEND: f64 = 2.0;
/// The shortest high-level manoeuvre, s (the planner's polynomial over a shorter one
/// asks more than the vehicle can give).
pub const MIN_DURATION: f64 = 1.0;

/// One Crazyflie's part of the graph file, and the times the sequence allows.
#[derive(Debug, Clone, PartialEq)]
pub struct CfConfig {
    /// its agent (0 = the leader)
    pub agent: usize,
    /// its URI, as written
    pub uri: String,
    /// where its estimate's origin sits in the world frame
    pub origin: Vector3<f64>,
    /// `[crazyflie] fence`
    pub fence: Fence,
    /// `[vehicle] takeoff_speed`, m/s
    pub takeoff_speed: f64,
    /// `[faults] command_timeout`: how long a vehicle holds before it lands, s
    pub command_timeout: f64,
    /// how long to wait for the first answer, s
    pub connect_timeout: f64,
    /// `[crazyflie] setpoint_rate`, Hz: the estimate is logged at this rate too
    pub setpoint_rate: f64,
    /// `[crazyflie] low_battery`, V
    pub low_battery: f64,
}

impl CfConfig {
    /// How messages name the vehicle: `agent 2 (crazyflie, udp://127.0.0.1:19852)`.
    pub fn name(&self) -> String {
        format!("agent {} (crazyflie, {})", self.agent, self.uri)
    }
}

/// A step of the sequence that failed, naming the vehicle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("agent {agent} (crazyflie, {uri}): {step}: {reason}")]
pub struct CfError {
    /// the vehicle's agent
    pub agent: usize,
    /// its URI
    pub uri: String,
    /// `connect`, `check`, `arm`, `takeoff`, `land`, `fence`
    pub step: &'static str,
    /// what happened
    pub reason: String,
}

/// What the shell is to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// send this packet to the vehicle
    Send(Packet),
    /// from now on stream this full-state setpoint (vehicle frame) at the setpoint rate
    /// (`None`: stream nothing, keep the link alive); every step ends with one
    Stream(Option<FullState>),
    /// record (and print) this event; `t` on the sequence's clock
    Record(VehicleEvent),
    /// the sequence failed
    Fail(CfError),
}

/// Why a vehicle in the air holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cause {
    Interrupted,
    LinkSilent,
    AgentLost,
    Fence,
    Battery,
    Failed,
}

impl Cause {
    fn says(self) -> &'static str {
        match self {
            Cause::Interrupted => "interrupted (SIGINT/SIGTERM)",
            Cause::LinkSilent => "its link or its estimate is silent",
            Cause::AgentLost => "its agent was given up",
            Cause::Fence => "a setpoint outside the fence",
            Cause::Battery => "its battery is low",
            Cause::Failed => "a step of its take-off failed",
        }
    }

    /// A hold for this cause ends when the cause does.
    fn passes(self) -> bool {
        matches!(self, Cause::LinkSilent | Cause::AgentLost)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Hold {
    at: Vector3<f64>,
    since: f64,
    cause: Cause,
}

/// A high-level command in flight: sent when, answered.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    cmd: u8,
    packet_at: f64,
    answered: Option<u8>,
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Connecting {
        since: f64,
        heard: bool,
    },
    Checking {
        since: f64,
        still_since: Option<f64>,
    },
    Arming {
        since: f64,
        sent: f64,
    },
    Climb {
        target: Vector3<f64>,
        until: f64,
    },
    Transit {
        target: Vector3<f64>,
        until: f64,
    },
    AtStart,
    Flying,
    Landing {
        until: f64,
        late: bool,
    },
    Down,
    Failed {
        airborne: bool,
    },
}

/// One Crazyflie's flight sequence.
#[derive(Debug, Clone)]
pub struct CfSequence {
    cfg: CfConfig,
    phase: Phase,
    connect: Connect,
    /// newest estimate, world frame
    p: Option<Vector3<f64>>,
    v: Vector3<f64>,
    vbat: Option<f64>,
    /// the supervisor's state bits (`supervisor.info`), where the firmware logs them
    sup_info: Option<u16>,
    low_since: Option<f64>,
    /// said once: the battery ran low in flight
    battery_low: bool,
    last_heard: Option<f64>,
    /// when the newest estimate came
    last_state: Option<f64>,
    /// the log blocks are being made again (the firmware deleted them)
    relogging: bool,
    /// where it stood before take-off (world)
    ground: Option<Vector3<f64>>,
    start: Option<Vector3<f64>>,
    hold: Option<Hold>,
    pending: Option<Pending>,
    /// the last high-level command, sent again while unanswered
    last_command: Option<high_level::Command>,
    landed_since: Option<f64>,
    stream: Option<FullState>,
    reached_start: bool,
    killed: bool,
    out: Vec<Action>,
}

impl CfSequence {
    /// A vehicle not yet heard of, at `now`.
    pub fn new(cfg: CfConfig, now: f64) -> Self {
        let period = (100.0 / cfg.setpoint_rate).round().clamp(1.0, 255.0) as u8;
        Self {
            cfg,
            phase: Phase::Connecting {
                since: now,
                heard: false,
            },
            connect: Connect::new(period),
            p: None,
            v: Vector3::zeros(),
            vbat: None,
            sup_info: None,
            low_since: None,
            battery_low: false,
            last_heard: None,
            last_state: None,
            relogging: false,
            ground: None,
            start: None,
            hold: None,
            pending: None,
            last_command: None,
            landed_since: None,
            stream: None,
            reached_start: false,
            killed: false,
            out: Vec::new(),
        }
    }

    /// The vehicle's configuration.
    pub fn config(&self) -> &CfConfig {
        &self.cfg
    }

    /// Its newest state in the world frame (level: the attitude is not logged), once an
    /// estimate came.
    pub fn state(&self) -> Option<State> {
        self.p.map(|p| State {
            p,
            v: self.v,
            q: Vector4::new(1.0, 0.0, 0.0, 0.0),
            w: Vector3::zeros(),
            eta: Vector4::zeros(),
        })
    }

    /// Its newest battery voltage, V.
    pub fn vbat(&self) -> Option<f64> {
        self.vbat
    }

    /// What it is streamed now, in the world frame.
    pub fn streaming(&self) -> Option<Setpoint> {
        self.stream.map(|s| {
            let p = Vector3::from(s.p) + self.cfg.origin;
            Setpoint::full(p, Vector3::from(s.v), Vector3::from(s.a))
        })
    }

    /// It reached its start.
    pub fn at_start(&self) -> bool {
        self.reached_start
    }

    /// Nothing is left to land: landed with its motors off, never in the air, or stopped.
    pub fn is_down(&self) -> bool {
        matches!(self.phase, Phase::Down | Phase::Failed { airborne: false })
    }

    /// Its landing ran out of time and the sequence still sends it.
    pub fn stuck(&self) -> bool {
        matches!(self.phase, Phase::Landing { late: true, .. })
    }

    /// It is in the air, or may be (from the take-off command to the end of the landing).
    pub fn airborne(&self) -> bool {
        match self.phase {
            Phase::Climb { .. }
            | Phase::Transit { .. }
            | Phase::AtStart
            | Phase::Flying
            | Phase::Landing { .. } => true,
            Phase::Failed { airborne } => airborne,
            _ => false,
        }
    }

    /// One step at `now`: takes `inbox` in, moves on as `demand` asks, and returns what
    /// to do (always ending with the [`Action::Stream`] in force).
    pub fn step(&mut self, now: f64, inbox: &[Packet], demand: Demand) -> Vec<Action> {
        self.absorb(now, inbox);
        match demand {
            Demand::Kill => self.kill(now),
            Demand::Land => self.begin_land(now, "the formation's run is over"),
            Demand::Abort => self.begin_land(now, "the swarm stopped"),
            Demand::Stop => self.begin_hold(now, Cause::Interrupted),
            Demand::TakeOff(start) => self.check_start(now, start),
            Demand::Fly { .. } => {}
        }
        self.watch(now, &demand);
        self.advance(now, inbox, &demand);
        let mut out = std::mem::take(&mut self.out);
        out.push(Action::Stream(self.stream));
        out
    }

    fn record(&mut self, now: f64, event: &str, detail: String) {
        self.out.push(Action::Record(VehicleEvent {
            t: now,
            event: event.to_string(),
            detail,
        }));
    }

    fn send(&mut self, p: Packet) {
        self.out.push(Action::Send(p));
    }

    /// Reports an error (the `error` event and [`Action::Fail`]).
    fn error(&mut self, now: f64, step: &'static str, reason: String) {
        let e = CfError {
            agent: self.cfg.agent,
            uri: self.cfg.uri.clone(),
            step,
            reason,
        };
        self.record(now, "error", e.to_string());
        self.out.push(Action::Fail(e));
    }

    /// Reports an error and stops the sequence where it is; in the air it holds.
    fn fail(&mut self, now: f64, step: &'static str, reason: String) {
        self.error(now, step, reason);
        let airborne = self.airborne();
        if airborne {
            self.begin_hold(now, Cause::Failed);
        } else {
            self.stream = None;
        }
        self.phase = Phase::Failed { airborne };
    }

    /// The estimate, the battery and the answers of the packets that came.
    fn absorb(&mut self, now: f64, inbox: &[Packet]) {
        if !inbox.is_empty() {
            self.last_heard = Some(now);
        }
        for p in inbox {
            if let Ok((block, _, values)) = clog::decode_data(p) {
                if block == STATE_BLOCK {
                    if let Some((pos, vel)) = connect::state_values(values) {
                        self.p = Some(Vector3::from(pos) + self.cfg.origin);
                        self.v = Vector3::from(vel);
                        self.last_state = Some(now);
                    }
                } else if block == BATTERY_BLOCK {
                    self.sup_info = values
                        .get(4..6)
                        .map(|b| u16::from_le_bytes([b[0], b[1]]))
                        .filter(|_| self.connect.ids().is_some_and(|i| i.info.is_some()));
                    if let Some(v) = crtp::toc::VarType::F32.decode(values) {
                        if v.is_finite() {
                            self.vbat = Some(v);
                            self.low_since = if v < self.cfg.low_battery {
                                self.low_since.or(Some(now))
                            } else {
                                None
                            };
                        }
                    }
                }
            } else if let Some(pending) = &mut self.pending {
                if let Some(r) = high_level::result_of(p, pending.cmd) {
                    pending.answered = Some(r);
                }
            }
        }
    }

    /// Its world position brought into the fence (or where it stood, before an estimate).
    fn hold_point(&self) -> Vector3<f64> {
        let p = self.p.or(self.ground).unwrap_or(self.cfg.origin);
        Vector3::from_fn(|r, _| p[r].clamp(self.cfg.fence.min[r], self.cfg.fence.max[r]))
    }

    /// `p` in the vehicle's frame, as f32 for the high-level commander.
    fn local(&self, p: &Vector3<f64>) -> [f32; 3] {
        let l = p - self.cfg.origin;
        [l.x as f32, l.y as f32, l.z as f32]
    }

    /// A high-level command, sent now and awaited.
    fn command(&mut self, now: f64, c: high_level::Command) {
        let p = high_level::encode(&c);
        self.pending = Some(Pending {
            cmd: p.data[0],
            packet_at: now,
            answered: None,
        });
        self.send(p);
        self.last_command = Some(c);
    }

    /// The go-to of a hold or of the transit, over at least [`MIN_DURATION`].
    fn go_to(&mut self, now: f64, target: &Vector3<f64>) {
        let from = self.p.unwrap_or(*target);
        let duration = ((target - from).norm() / self.cfg.takeoff_speed).max(MIN_DURATION);
        let c = high_level::Command::GoTo {
            group: high_level::ALL_GROUPS,
            relative: false,
            linear: false,
            p: self.local(target),
            yaw: 0.0,
            duration: duration as f32,
        };
        self.command(now, c);
    }

    /// Holds where it is for `cause` (the first cause stays, a lasting one replaces a
    /// passing one).
    /// Holds where it is for `cause`. A hold already in force keeps its place and its
    /// time (its landing is not put off by a second cause); a lasting cause replaces a
    /// passing one, so that the hold no longer ends when the passing one does.
    fn begin_hold(&mut self, now: f64, cause: Cause) {
        if !self.airborne() || matches!(self.phase, Phase::Landing { .. }) {
            if cause == Cause::Interrupted && !self.airborne() && !self.is_down() {
                // on the ground: nothing to hold, nothing to take off any more
                self.phase = Phase::Failed { airborne: false };
                self.stream = None;
            }
            return;
        }
        if let Some(h) = &mut self.hold {
            if h.cause.passes() && !cause.passes() {
                h.cause = cause;
                let (at, c) = (h.at, cause);
                self.record(
                    now,
                    "hold",
                    format!(
                        "{}: holding on at ({:.3}, {:.3}, {:.3})",
                        c.says(),
                        at.x,
                        at.y,
                        at.z
                    ),
                );
            }
            return;
        }
        self.hold_here(now, cause);
    }

    fn hold_here(&mut self, now: f64, cause: Cause) {
        let at = self.hold_point();
        let since = now;
        self.hold = Some(Hold { at, since, cause });
        let p = self.p.map_or(at, |p| p);
        self.record(
            now,
            "hold",
            format!(
                "{}: holding at ({:.3}, {:.3}, {:.3}), landing after {} s",
                cause.says(),
                p.x,
                p.y,
                p.z,
                self.cfg.command_timeout
            ),
        );
        if self.stream.is_some() {
            self.stream = Some(self.full_state(&at, &Vector3::zeros(), &Vector3::zeros()));
        } else {
            self.go_to(now, &at);
        }
    }

    fn full_state(&self, p: &Vector3<f64>, v: &Vector3<f64>, a: &Vector3<f64>) -> FullState {
        let l = p - self.cfg.origin;
        FullState {
            p: [l.x, l.y, l.z],
            v: [v.x, v.y, v.z],
            a: [a.x, a.y, a.z],
            q: [0.0, 0.0, 0.0, 1.0],
            rates: [0.0; 3],
        }
    }

    /// The second Ctrl-C: the emergency stop, for good.
    fn kill(&mut self, now: f64) {
        if self.killed {
            return;
        }
        self.killed = true;
        self.stream = None;
        if matches!(self.phase, Phase::Connecting { .. } | Phase::Down) {
            self.phase = Phase::Down;
            return;
        }
        self.send(supervisor::encode(supervisor::Command::EmergencyStop));
        self.record(
            now,
            "emergency stop",
            "a second SIGINT/SIGTERM: the supervisor's emergency stop (motors off, locked until the vehicle restarts)".into(),
        );
        self.phase = Phase::Down;
    }

    /// The start must lie in the fence, before anything takes off.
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

    /// Begins the landing (from wherever it is; on the ground, it is down).
    fn begin_land(&mut self, now: f64, why: &str) {
        match self.phase {
            Phase::Landing { .. } | Phase::Down => return,
            _ if !self.airborne() => {
                self.phase = if matches!(self.phase, Phase::Failed { .. }) {
                    Phase::Failed { airborne: false }
                } else {
                    Phase::Down
                };
                self.stream = None;
                return;
            }
            _ => {}
        }
        if self.stream.take().is_some() {
            // the high-level commander takes over again, and its idle planner would stop
            // the motors: the landing goes out at once
            self.send(commander::notify_setpoint_stop(0));
        }
        let ground = self.ground.map_or(self.cfg.origin.z, |g| g.z);
        let z = self.p.map_or(ground, |p| p.z);
        let duration = ((z - ground).max(0.0) / self.cfg.takeoff_speed).max(MIN_DURATION);
        self.command(
            now,
            high_level::Command::Land {
                group: high_level::ALL_GROUPS,
                height: (ground - self.cfg.origin.z) as f32,
                yaw: 0.0,
                use_current_yaw: true,
                duration: duration as f32,
            },
        );
        self.record(
            now,
            "land",
            format!("{why}: landing from {z:.3} m over {duration:.1} s"),
        );
        self.hold = None;
        self.landed_since = None;
        self.reached_start = false;
        self.phase = Phase::Landing {
            until: now + duration + PHASE_MARGIN,
            late: false,
        };
    }

    /// The rules that watch the vehicle whatever the phase: the link, the battery, the
    /// hold's time.
    fn watch(&mut self, now: f64, demand: &Demand) {
        let in_air = matches!(
            self.phase,
            Phase::Climb { .. }
                | Phase::Transit { .. }
                | Phase::AtStart
                | Phase::Flying
                | Phase::Failed { airborne: true }
        );
        // nothing came at all, or no estimate came (its log blocks gone: the firmware
        // deletes them after a radio gap of a second)
        let silent = self.last_heard.is_some_and(|t| now - t > LINK_SILENT)
            || self.last_state.is_some_and(|t| now - t > LINK_SILENT);
        let before_start = matches!(self.phase, Phase::Checking { .. } | Phase::Arming { .. });
        if silent && before_start {
            self.fail(now, "link", format!("nothing came for {LINK_SILENT} s"));
            return;
        }
        if !in_air {
            return;
        }
        if silent {
            self.begin_hold(now, Cause::LinkSilent);
        }
        if self.low_since.is_some_and(|t| now - t >= BATTERY_TIME) {
            let v = self.vbat.unwrap_or(0.0);
            if !self.battery_low {
                self.battery_low = true;
                self.record(
                    now,
                    "low battery",
                    format!(
                        "{v:.2} V, below [crazyflie] low_battery {} V",
                        self.cfg.low_battery
                    ),
                );
                self.begin_hold(now, Cause::Battery);
            }
        }
        let agent_lost = matches!(demand, Demand::Fly { hold: true, .. });
        if agent_lost {
            self.begin_hold(now, Cause::AgentLost);
        }
        // a passing hold whose causes have all passed: the swarm's setpoints go out again
        if let Some(h) = self.hold {
            let over = h.cause.passes()
                && !silent
                && !agent_lost
                && matches!(demand, Demand::Fly { .. } | Demand::TakeOff(_));
            if over {
                self.record(now, "resume", format!("{} no more", h.cause.says()));
                self.hold = None;
                self.resumed(now);
            } else if now - h.since >= self.cfg.command_timeout {
                self.begin_land(
                    now,
                    &format!("held {} s ({})", self.cfg.command_timeout, h.cause.says()),
                );
            }
        }
    }

    /// The log blocks again where the estimate stopped for [`LOG_RESTART`] (the firmware
    /// deletes them after a radio gap of a second; on a link that is gone the requests are
    /// lost and sent again until it is back), and the relog's steps.
    fn relog(&mut self, now: f64, inbox: &[Packet]) {
        let connected = !matches!(
            self.phase,
            Phase::Connecting { .. } | Phase::Down | Phase::Failed { airborne: false }
        );
        let stale = self.last_state.is_some_and(|t| now - t > LOG_RESTART);
        if connected && stale && !self.relogging {
            self.relogging = true;
            self.connect.relog();
            self.record(
                now,
                "relog",
                format!("no estimate for {LOG_RESTART} s: making its log blocks again"),
            );
        }
        if !self.relogging {
            return;
        }
        match self.connect.step(now, inbox) {
            Ok(out) => {
                for p in out {
                    self.send(p);
                }
            }
            Err(e) => self.error(now, "connect", e.to_string()),
        }
        if self.connect.done() {
            self.relogging = false;
            self.record(
                now,
                "relogged",
                "its estimate and battery stream again".into(),
            );
        }
    }

    /// A passing hold ended during the take-off: on to the start from where it is.
    fn resumed(&mut self, now: f64) {
        if let (Phase::Climb { .. } | Phase::Transit { .. }, Some(start)) =
            (&self.phase, self.start)
        {
            let p = self.p.unwrap_or(start);
            let d = (start - p).norm();
            self.go_to(now, &start);
            self.phase = Phase::Transit {
                target: start,
                until: now + d / self.cfg.takeoff_speed + MIN_DURATION + PHASE_MARGIN,
            };
        }
    }

    fn advance(&mut self, now: f64, inbox: &[Packet], demand: &Demand) {
        self.relog(now, inbox);
        // a hold during the take-off parks the vehicle: nothing moves it on
        let parked = self.hold.is_some()
            && matches!(self.phase, Phase::Climb { .. } | Phase::Transit { .. });
        match self.phase.clone() {
            Phase::Climb { .. } | Phase::Transit { .. } if parked => self.resend(now),
            Phase::Connecting { since, heard } => self.connecting(now, since, heard, inbox),
            Phase::Checking { since, still_since } => {
                if matches!(demand, Demand::TakeOff(_)) {
                    self.checking(now, since, still_since);
                }
            }
            Phase::Arming { since, sent } => self.arming(now, since, sent, inbox),
            Phase::Climb { target, until } => {
                self.resend(now);
                let p = self.p.unwrap_or(target);
                if (p.z - target.z).abs() < TAKEOFF_TOLERANCE * 2.0 && self.v.z.abs() < 0.1 {
                    let start = self.start.unwrap_or(target);
                    self.record(
                        now,
                        "climbed",
                        format!("at {:.3} m: going to the start", p.z),
                    );
                    let d = (start - p).norm();
                    self.go_to(now, &start);
                    self.phase = Phase::Transit {
                        target: start,
                        until: now + d / self.cfg.takeoff_speed + MIN_DURATION + PHASE_MARGIN,
                    };
                } else if now > until {
                    self.fail(
                        now,
                        "takeoff",
                        format!(
                            "still at {:.3} m of {:.3} m after its climb's time",
                            p.z, target.z
                        ),
                    );
                }
            }
            Phase::Transit { target, until } => {
                self.resend(now);
                let p = self.p.unwrap_or(Vector3::zeros());
                let (d, s) = ((p - target).norm(), self.v.norm());
                if d <= TAKEOFF_TOLERANCE && s <= TAKEOFF_TOLERANCE {
                    self.reached_start = true;
                    self.record(
                        now,
                        "at start",
                        format!("{d:.3} m and {s:.3} m/s from its start"),
                    );
                    self.phase = Phase::AtStart;
                } else if now > until {
                    self.fail(now, "takeoff", format!("still {d:.3} m and {s:.3} m/s from its start after its time (more than {TAKEOFF_TOLERANCE} m / m/s)"));
                }
            }
            Phase::AtStart | Phase::Flying => {
                if let Demand::Fly { setpoint, .. } = demand {
                    self.fly(now, setpoint);
                }
            }
            Phase::Landing { until, late } => self.landing(now, until, late),
            Phase::Down | Phase::Failed { .. } => {}
        }
    }

    fn connecting(&mut self, now: f64, since: f64, heard: bool, inbox: &[Packet]) {
        let heard = heard || !inbox.is_empty();
        match self.connect.step(now, inbox) {
            Err(e) => {
                self.fail(now, "connect", e.to_string());
                return;
            }
            Ok(out) => {
                for p in out {
                    self.send(p);
                }
            }
        }
        if self.connect.done() {
            let (logs, params) = self.connect.toc_sizes();
            self.record(
                now,
                "connected",
                format!(
                    "CRTP protocol {}, {logs} log variables and {params} parameters, the estimate at {} Hz",
                    self.connect.protocol().unwrap_or(0),
                    self.cfg.setpoint_rate
                ),
            );
            self.phase = Phase::Checking {
                since: now,
                still_since: None,
            };
            return;
        }
        let waited = now - since;
        if !heard && waited > self.cfg.connect_timeout {
            self.fail(
                now,
                "connect",
                format!(
                    "no answer in {:.1} s: is it on, and is the URI its own?",
                    self.cfg.connect_timeout
                ),
            );
        } else if heard && waited > self.cfg.connect_timeout + CONNECT_TIMEOUT {
            self.fail(
                now,
                "connect",
                format!("still {} after {waited:.1} s", self.connect.stage()),
            );
        } else {
            self.phase = Phase::Connecting { since, heard };
        }
    }

    fn checking(&mut self, now: f64, since: f64, still_since: Option<f64>) {
        let (Some(p), Some(vbat)) = (self.p, self.vbat) else {
            if now - since > CHECK_TIMEOUT {
                self.fail(now, "check", "no estimate or battery value came".into());
            }
            return;
        };
        if vbat < self.cfg.low_battery {
            self.fail(now, "check", format!("its battery is at {vbat:.2} V, below [crazyflie] low_battery {} V: charge or change it", self.cfg.low_battery));
            return;
        }
        // the supervisor's word, where the firmware logs it: a vehicle flying already (a
        // swarm started again over hovering vehicles), locked or tumbled is not taken off
        use crtp::supervisor::bits;
        let refused = [
            (bits::IS_FLYING, "flying already: land it first"),
            (
                bits::IS_LOCKED,
                "locked (an emergency stop or its watchdog): restart it",
            ),
            (bits::IS_TUMBLED, "tumbled: set it upright"),
            (bits::IS_CRASHED, "crashed: restart it"),
        ];
        if let Some((_, why)) = self
            .sup_info
            .and_then(|info| refused.iter().find(|(b, _)| info & b != 0))
        {
            self.fail(now, "check", format!("its supervisor says it is {why}"));
            return;
        }
        let f = &self.cfg.fence;
        if p.z > f.min[2] + MAX_GROUND_HEIGHT {
            self.fail(now, "check", format!("its estimate is {:.2} m above the fence's floor (more than {MAX_GROUND_HEIGHT} m): is it in the air already? The fence's min z is the floor it takes off from", p.z - f.min[2]));
            return;
        }
        let inside = (0..2).all(|r| f.min[r] <= p[r] && p[r] <= f.max[r])
            && p.z >= f.min[2] - GROUND_TOLERANCE
            && p.z <= f.max[2];
        if !inside {
            self.fail(
                now,
                "check",
                format!(
                    "its estimate ({:.3}, {:.3}, {:.3}) is outside the fence: is its origin right?",
                    p.x, p.y, p.z
                ),
            );
            return;
        }
        if let Some(start) = self.start {
            let off = ((p.x - start.x).powi(2) + (p.y - start.y).powi(2)).sqrt();
            if off > START_OFFSET {
                self.fail(now, "check", format!("it stands {off:.2} m from below its start (more than {START_OFFSET} m): is its origin right?"));
                return;
            }
        }
        let still = self.v.norm() < STILL_SPEED;
        let still_since = match (still, still_since) {
            (false, _) => None,
            (true, s) => Some(s.unwrap_or(now)),
        };
        if still_since.is_some_and(|t| now - t >= STILL_TIME) {
            self.ground = Some(p);
            self.record(
                now,
                "checked",
                format!(
                    "battery {vbat:.2} V, estimate still at ({:.3}, {:.3}, {:.3})",
                    p.x, p.y, p.z
                ),
            );
            self.send(supervisor::encode(supervisor::Command::Arm(true)));
            self.phase = Phase::Arming {
                since: now,
                sent: now,
            };
        } else if now - since > CHECK_TIMEOUT {
            self.fail(now, "check", format!("its estimate is not still ({:.3} m/s after {CHECK_TIMEOUT} s): let its estimator converge, keep it on the ground", self.v.norm()));
        } else {
            self.phase = Phase::Checking { since, still_since };
        }
    }

    fn arming(&mut self, now: f64, since: f64, sent: f64, inbox: &[Packet]) {
        let answer = inbox.iter().find_map(supervisor::decode_arm_answer);
        match answer {
            Some((_, true)) => {
                self.record(now, "armed", "the supervisor answered armed".into());
                let start = self.start.unwrap_or(self.hold_point());
                let ground = self.ground.unwrap_or(start);
                let target = Vector3::new(ground.x, ground.y, start.z);
                let duration = ((start.z - ground.z).max(0.0) / self.cfg.takeoff_speed).max(MIN_DURATION);
                self.command(
                    now,
                    high_level::Command::Takeoff {
                        group: high_level::ALL_GROUPS,
                        height: (start.z - self.cfg.origin.z) as f32,
                        yaw: 0.0,
                        use_current_yaw: false,
                        duration: duration as f32,
                    },
                );
                self.record(now, "takeoff", format!("to {:.3} m over {duration:.1} s", start.z));
                self.phase = Phase::Climb { target, until: now + duration + PHASE_MARGIN };
            }
            Some((false, false)) => self.fail(now, "arm", "the supervisor refused to arm it: look at supervisor.info (is it tumbled, locked after an emergency stop, or its battery low?)".into()),
            _ if now - since > ARM_TIMEOUT => self.fail(now, "arm", format!("no armed answer in {ARM_TIMEOUT} s")),
            _ if now - sent >= RESEND => {
                self.send(supervisor::encode(supervisor::Command::Arm(true)));
                self.phase = Phase::Arming { since, sent: now };
            }
            _ => {}
        }
    }

    /// A high-level command unanswered for [`RESEND`] goes again; a refusal is an error.
    fn resend(&mut self, now: f64) {
        let Some(p) = self.pending else { return };
        match p.answered {
            Some(0) => self.pending = None,
            Some(errno) => {
                self.pending = None;
                let step = if p.cmd == high_level::LAND_2 {
                    "land"
                } else {
                    "takeoff"
                };
                self.fail(now, step, format!("the high-level commander refused command {} (errno {errno}): is it armed and allowed to fly (supervisor.info)?", p.cmd));
            }
            None if now - p.packet_at >= RESEND => {
                if let Some(c) = self.last_command {
                    self.command(now, c);
                }
            }
            None => {}
        }
    }

    fn fly(&mut self, now: f64, sp: &Setpoint) {
        self.phase = Phase::Flying;
        if self.hold.is_some() {
            if self.stream.is_none() {
                let at = self.hold_point();
                self.stream = Some(self.full_state(&at, &Vector3::zeros(), &Vector3::zeros()));
            }
            return;
        }
        let p = Vector3::from_fn(|r, _| sp.p[r].unwrap_or(f64::NAN));
        let v = Vector3::from_fn(|r, _| sp.v[r].unwrap_or(0.0));
        let finite = p
            .iter()
            .chain(v.iter())
            .chain(sp.a.iter())
            .all(|c| c.is_finite());
        if !finite || !self.cfg.fence.contains(&[p.x, p.y, p.z]) {
            self.error(
                now,
                "fence",
                if finite {
                    format!("its setpoint ({:.3}, {:.3}, {:.3}) lies outside the fence: held where it is, for good", p.x, p.y, p.z)
                } else {
                    "its setpoint has a number that is not finite: held where it is, for good".into()
                },
            );
            if self.stream.is_none() {
                self.stream =
                    Some(self.full_state(&self.hold_point(), &Vector3::zeros(), &Vector3::zeros()));
            }
            self.begin_hold(now, Cause::Fence);
            return;
        }
        let fs = self.full_state(&p, &v, &sp.a);
        // what the packet cannot carry (beyond 32.767 m or m/s) is held as outside the box
        if commander::full_state(&fs).is_err() {
            self.begin_hold(now, Cause::Fence);
            return;
        }
        if self.stream.is_none() {
            self.record(
                now,
                "streaming",
                format!("full-state setpoints at {} Hz", self.cfg.setpoint_rate),
            );
        }
        self.stream = Some(fs);
    }

    fn landing(&mut self, now: f64, until: f64, late: bool) {
        // a refused or unanswered landing is sent again (no reason to leave it in the
        // air), and one past its time every LATE_RESEND even when it was accepted
        match self.pending {
            Some(p) if p.answered == Some(0) && !late => self.pending = None,
            Some(p) if now - p.packet_at >= if late { LATE_RESEND } else { RESEND } => {
                if let Some(c) = self.last_command {
                    self.command(now, c);
                }
            }
            None if late => {
                if let Some(c) = self.last_command {
                    self.command(now, c);
                }
            }
            _ => {}
        }
        let ground = self.ground.map_or(self.cfg.origin.z, |g| g.z);
        let p = self.p.unwrap_or(Vector3::new(0.0, 0.0, ground));
        let low = p.z - ground < LANDED_HEIGHT && self.v.norm() < 0.1;
        self.landed_since = if low {
            self.landed_since.or(Some(now))
        } else {
            None
        };
        if self.landed_since.is_some_and(|t| now - t >= LANDED_TIME) {
            self.record(now, "landed", format!("at {:.3} m", p.z));
            self.send(high_level::encode(&high_level::Command::Stop {
                group: high_level::ALL_GROUPS,
            }));
            self.record(now, "stopped", "the high-level stop: motors off".into());
            // a build that arms on request only (a Brushless) is disarmed again
            use crtp::supervisor::bits;
            if self
                .sup_info
                .is_some_and(|i| i & bits::AUTO_ARM == 0 && i & bits::IS_ARMED != 0)
            {
                self.send(supervisor::encode(supervisor::Command::Arm(false)));
                self.record(now, "disarmed", "the supervisor's disarm request".into());
            }
            self.pending = None;
            self.phase = Phase::Down;
        } else if !late && now > until {
            self.error(
                now,
                "land",
                format!(
                    "still at {:.3} m after the landing's time: sending it again",
                    p.z
                ),
            );
            self.phase = Phase::Landing { until, late: true };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crtp::toc::{self, Item, Subsystem, VarType};
    use crtp::{param, platform};

    const LOG: &[&str] = &[
        "stateEstimate.x",
        "stateEstimate.y",
        "stateEstimate.z",
        "stateEstimate.vx",
        "stateEstimate.vy",
        "stateEstimate.vz",
        "pm.vbat",
    ];

    /// A scripted Crazyflie: answers as the firmware does, and moves kinematically to
    /// what it is told (the high-level commander's target at its plan's mean speed, a
    /// streamed setpoint at once).
    struct Vehicle {
        p: Vector3<f64>,
        target: Option<(Vector3<f64>, f64)>,
        vbat: f64,
        silent: bool,
        motors: bool,
        estopped: bool,
        blocks: Vec<u8>,
        sent: Vec<Packet>,
        /// answers a go-to with this errno
        refuse_goto: Option<u8>,
        /// takes a landing and does not fly it
        ignore_land: bool,
    }

    impl Vehicle {
        fn new(p: Vector3<f64>) -> Self {
            Self {
                p,
                target: None,
                vbat: 4.0,
                silent: false,
                motors: false,
                estopped: false,
                blocks: Vec::new(),
                sent: Vec::new(),
                refuse_goto: None,
                ignore_land: false,
            }
        }

        /// Its answers to `ps`, and one step of `dt` of its motion with its log data.
        fn answer(&mut self, ps: &[Packet], dt: f64) -> Vec<Packet> {
            let mut out = Vec::new();
            for p in ps {
                self.sent.push(p.clone());
                if p.is(crtp::Port::Platform, platform::VERSION) {
                    out.push(platform::protocol_answer(12));
                } else if let Ok(r) = toc::decode_request(Subsystem::Log, p) {
                    out.push(match r {
                        toc::Request::Info => toc::info_answer(
                            Subsystem::Log,
                            &toc::Info {
                                count: LOG.len() as u16,
                                crc: 1,
                                limits: Some((16, 128)),
                            },
                        ),
                        toc::Request::Item(id) => {
                            let (g, n) = LOG[id as usize].split_once('.').unwrap();
                            toc::item_answer(
                                Subsystem::Log,
                                &Item {
                                    id,
                                    type_byte: 7,
                                    group: g.into(),
                                    name: n.into(),
                                },
                            )
                        }
                    });
                } else if let Ok(r) = toc::decode_request(Subsystem::Param, p) {
                    out.push(match r {
                        toc::Request::Info => toc::info_answer(
                            Subsystem::Param,
                            &toc::Info {
                                count: 1,
                                crc: 1,
                                limits: None,
                            },
                        ),
                        toc::Request::Item(id) => toc::item_answer(
                            Subsystem::Param,
                            &Item {
                                id,
                                type_byte: 0x28,
                                group: "commander".into(),
                                name: "enHighLevel".into(),
                            },
                        ),
                    });
                } else if let Ok(param::Request::Write(id, v)) = param::decode_request(p) {
                    out.push(param::write_answer(id, &v));
                } else if let Ok(c) = clog::decode(p) {
                    match c {
                        clog::Control::Start { block, .. } => self.blocks.push(block),
                        clog::Control::Reset => self.blocks.clear(),
                        _ => {}
                    }
                    out.push(clog::answer(&c, 0));
                } else if let Ok(supervisor::Command::Arm(a)) = supervisor::decode(p) {
                    out.push(supervisor::arm_answer(true, a));
                } else if let Ok(supervisor::Command::EmergencyStop) = supervisor::decode(p) {
                    self.estopped = true;
                    self.motors = false;
                    self.target = None;
                } else if let Ok(c) = high_level::decode(p) {
                    match c {
                        high_level::Command::Takeoff {
                            height, duration, ..
                        } => {
                            self.motors = true;
                            let t = Vector3::new(self.p.x, self.p.y, f64::from(height));
                            self.target = Some((t, (t - self.p).norm() / f64::from(duration)));
                        }
                        high_level::Command::GoTo { .. } if self.refuse_goto.is_some() => {}
                        high_level::Command::Land { .. } if self.ignore_land => {}
                        high_level::Command::GoTo { p: q, duration, .. } => {
                            let t = Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]));
                            self.target =
                                Some((t, (t - self.p).norm().max(1e-3) / f64::from(duration)));
                        }
                        high_level::Command::Land {
                            height, duration, ..
                        } => {
                            let t = Vector3::new(self.p.x, self.p.y, f64::from(height));
                            self.target =
                                Some((t, (t - self.p).norm().max(1e-3) / f64::from(duration)));
                        }
                        high_level::Command::Stop { .. } => {
                            self.motors = false;
                            self.target = None;
                        }
                        _ => {}
                    }
                    let refused = matches!(c, high_level::Command::GoTo { .. });
                    out.push(high_level::answer(
                        p,
                        if refused {
                            self.refuse_goto.unwrap_or(0)
                        } else {
                            0
                        },
                    ));
                } else if let Ok(commander::Setpoint::FullState(s)) = commander::decode(p) {
                    self.p = Vector3::from(s.p);
                    self.target = None;
                }
            }
            let mut v = Vector3::zeros();
            if let Some((t, speed)) = self.target {
                let d = t - self.p;
                let step = (speed * dt).min(d.norm());
                if d.norm() > 0.0 {
                    v = d / d.norm() * speed;
                    self.p += d / d.norm() * step;
                }
                if step >= d.norm() {
                    v = Vector3::zeros();
                }
            }
            if self.silent {
                return Vec::new();
            }
            for b in &self.blocks {
                let values: Vec<u8> = if *b == STATE_BLOCK {
                    [self.p.x, self.p.y, self.p.z, v.x, v.y, v.z]
                        .iter()
                        .flat_map(|c| VarType::F32.encode(*c))
                        .collect()
                } else {
                    VarType::F32.encode(self.vbat)
                };
                out.push(clog::data(*b, 0, &values));
            }
            out
        }
    }

    fn config() -> CfConfig {
        CfConfig {
            agent: 1,
            uri: "udp://127.0.0.1:19851".into(),
            origin: Vector3::new(1.0, 0.0, 0.0),
            fence: Fence {
                min: [-3.0, -3.0, 0.0],
                max: [3.0, 3.0, 2.0],
            },
            takeoff_speed: 0.5,
            command_timeout: 2.0,
            connect_timeout: 2.0,
            setpoint_rate: 100.0,
            low_battery: 3.3,
        }
    }

    struct Run {
        seq: CfSequence,
        cf: Vehicle,
        t: f64,
        inbox: Vec<Packet>,
        events: Vec<VehicleEvent>,
        errors: Vec<CfError>,
    }

    const DT: f64 = 0.01;

    impl Run {
        /// The vehicle standing at world (1.5, 0.5), its origin at (1, 0, 0).
        fn new(cfg: CfConfig) -> Self {
            Self {
                seq: CfSequence::new(cfg, 0.0),
                cf: Vehicle::new(Vector3::new(0.5, 0.5, 0.0)),
                t: 0.0,
                inbox: Vec::new(),
                events: Vec::new(),
                errors: Vec::new(),
            }
        }

        fn step(&mut self, demand: Demand) {
            let actions = self.seq.step(self.t, &self.inbox, demand);
            let mut sends = Vec::new();
            for a in actions {
                match a {
                    Action::Send(p) => sends.push(p),
                    Action::Stream(Some(s)) => sends.push(commander::full_state(&s).unwrap()),
                    Action::Stream(None) => {}
                    Action::Record(e) => self.events.push(e),
                    Action::Fail(e) => self.errors.push(e),
                }
            }
            self.inbox = self.cf.answer(&sends, DT);
            self.t += DT;
        }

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

        fn names(&self) -> Vec<&str> {
            self.events.iter().map(|e| e.event.as_str()).collect()
        }

        fn fly_to_start(&mut self) -> Vector3<f64> {
            let start = Vector3::new(1.5, 1.0, 1.0);
            assert!(
                self.until(30.0, Demand::TakeOff(start), |r| r.seq.at_start()),
                "{:?} {:?}",
                self.events,
                self.errors
            );
            start
        }
    }

    fn fly(p: Vector3<f64>) -> Demand {
        Demand::Fly {
            setpoint: Setpoint::full(p, Vector3::zeros(), Vector3::zeros()),
            hold: false,
        }
    }

    #[test]
    fn a_vehicle_is_connected_checked_armed_flown_to_its_start_streamed_and_landed() {
        let mut r = Run::new(config());
        let start = r.fly_to_start();
        assert_eq!(
            r.names(),
            [
                "connected",
                "checked",
                "armed",
                "takeoff",
                "climbed",
                "at start"
            ],
            "{:?}",
            r.events
        );
        let p = r.seq.state().unwrap().p;
        assert!((p - start).norm() <= TAKEOFF_TOLERANCE, "{p}");
        // the swarm's setpoints go out as full-state packets, in the vehicle's frame
        let sp = Vector3::new(1.7, 1.2, 1.0);
        r.until(0.5, fly(sp), |_| false);
        assert!((r.seq.state().unwrap().p - sp).norm() < 1e-3);
        assert!(r.cf.p.x - 0.7 < 1e-3, "vehicle frame: {}", r.cf.p);
        assert!(
            r.until(20.0, Demand::Land, |r| r.seq.is_down()),
            "{:?}",
            r.events
        );
        let n = r.names();
        assert_eq!(
            n[n.len() - 4..],
            ["streaming", "land", "landed", "stopped"],
            "{n:?}"
        );
        // the stream ended with the setpoint-stop notice before the landing
        let notice =
            r.cf.sent
                .iter()
                .position(|p| *p == commander::notify_setpoint_stop(0))
                .unwrap();
        let land = r
            .cf
            .sent
            .iter()
            .position(|p| {
                high_level::decode(p).is_ok_and(|c| matches!(c, high_level::Command::Land { .. }))
            })
            .unwrap();
        assert!(notice < land);
        assert!(!r.cf.motors && r.errors.is_empty(), "{:?}", r.errors);
    }

    #[test]
    fn a_low_battery_is_never_taken_off_and_one_that_sags_in_flight_lands() {
        let mut r = Run::new(config());
        r.cf.vbat = 3.2;
        r.until(10.0, Demand::TakeOff(Vector3::new(1.5, 1.0, 1.0)), |r| {
            !r.errors.is_empty()
        });
        assert_eq!(r.errors[0].step, "check");
        assert!(
            r.errors[0]
                .to_string()
                .contains("3.20 V, below [crazyflie] low_battery 3.3 V"),
            "{}",
            r.errors[0]
        );
        assert!(!r.cf.motors && r.seq.is_down());

        let mut r = Run::new(config());
        r.fly_to_start();
        r.until(1.0, fly(Vector3::new(1.5, 1.0, 1.0)), |_| false);
        r.cf.vbat = 3.1;
        let t0 = r.t;
        assert!(r.until(5.0, fly(Vector3::new(2.0, 1.0, 1.0)), |r| r
            .names()
            .contains(&"low battery")));
        assert!(r.t - t0 >= BATTERY_TIME - 2.0 * DT, "{}", r.t - t0);
        let held = r.cf.p;
        // held where it was for command_timeout, whatever the swarm asks, then landed
        let t1 = r.t;
        assert!(r.until(5.0, fly(Vector3::new(2.5, 1.0, 1.0)), |r| r
            .names()
            .contains(&"land")));
        assert!(r.t - t1 >= 2.0 - 2.0 * DT, "{}", r.t - t1);
        assert!(r.until(20.0, fly(Vector3::new(2.5, 1.0, 1.0)), |r| r.seq.is_down()));
        assert!(
            (r.cf.p.xy() - held.xy()).norm() < 1e-3,
            "{} against {held}",
            r.cf.p
        );
        assert!(r.cf.p.z < LANDED_HEIGHT);
    }

    #[test]
    fn a_silent_link_holds_and_resumes_and_a_setpoint_outside_the_fence_holds_for_good() {
        let mut r = Run::new(config());
        r.fly_to_start();
        r.until(0.5, fly(Vector3::new(1.5, 1.0, 1.0)), |_| false);
        r.cf.silent = true;
        r.until(0.7, fly(Vector3::new(1.6, 1.0, 1.0)), |_| false);
        assert_eq!(r.names().last(), Some(&"hold"));
        r.cf.silent = false;
        r.until(0.5, fly(Vector3::new(1.6, 1.0, 1.0)), |_| false);
        assert!(r.names().contains(&"resume"), "{:?}", r.names());
        assert!((r.seq.state().unwrap().p.x - 1.6).abs() < 1e-3);
        // outside: held where it is, then landed after command_timeout
        r.until(1.0, fly(Vector3::new(9.0, 1.0, 1.0)), |_| false);
        assert_eq!(r.errors.last().map(|e| e.step), Some("fence"));
        assert!((r.seq.state().unwrap().p.x - 1.6).abs() < 1e-3);
        assert!(r.until(20.0, fly(Vector3::new(1.0, 1.0, 1.0)), |r| r.seq.is_down()));
        assert!(r.names().contains(&"land"));
        assert!(r.cf.sent.iter().all(|p| match commander::decode(p) {
            Ok(commander::Setpoint::FullState(s)) => s.p[0] + 1.0 <= 3.0,
            _ => true,
        }));
    }

    #[test]
    fn ctrl_c_holds_then_lands_and_a_second_one_stops_the_motors() {
        let mut r = Run::new(config());
        r.fly_to_start();
        r.until(0.5, Demand::Stop, |_| false);
        assert_eq!(r.names().last(), Some(&"hold"));
        assert!(r.until(5.0, Demand::Stop, |r| r.names().contains(&"land")));
        r.step(Demand::Kill);
        assert!(r.cf.estopped && !r.cf.motors && r.seq.is_down());
        assert_eq!(r.names().last(), Some(&"emergency stop"));
        // nothing to take off after a Ctrl-C on the ground
        let mut g = Run::new(config());
        g.until(1.0, Demand::TakeOff(Vector3::new(1.5, 1.0, 1.0)), |_| false);
        g.step(Demand::Stop);
        assert!(g.seq.is_down() && !g.cf.motors);
    }

    #[test]
    fn a_vehicle_that_never_answers_fails_the_connection_in_its_time() {
        let mut r = Run::new(config());
        r.cf.silent = true;
        // a silent vehicle answers nothing at all
        r.until(3.0, Demand::TakeOff(Vector3::new(1.5, 1.0, 1.0)), |r| {
            !r.errors.is_empty()
        });
        assert_eq!(r.errors.len(), 1, "{:?}", r.errors);
        assert!(
            r.errors[0]
                .to_string()
                .contains("connect: no answer in 2.0 s"),
            "{}",
            r.errors[0]
        );
    }

    #[test]
    fn a_take_off_that_fails_in_the_air_holds_and_lands_under_ctrl_c() {
        let mut r = Run::new(config());
        r.cf.refuse_goto = Some(8);
        let start = Vector3::new(1.5, 1.0, 1.0);
        assert!(r.until(30.0, Demand::TakeOff(start), |r| !r.errors.is_empty()));
        assert_eq!(r.errors[0].step, "takeoff");
        assert!(r.seq.airborne() && !r.seq.is_down());
        // the fleet stops the start and asks every vehicle to stop: this one lands
        assert!(
            r.until(10.0, Demand::Stop, |r| r.seq.is_down()),
            "{:?}",
            r.names()
        );
        assert!(r.names().contains(&"land") && !r.cf.motors && r.cf.p.z < LANDED_HEIGHT);
    }

    #[test]
    fn a_vehicle_hovering_already_is_never_taken_off() {
        let mut r = Run::new(config());
        r.cf.p = Vector3::new(0.5, 0.5, 1.0);
        r.until(10.0, Demand::TakeOff(Vector3::new(1.5, 1.0, 1.0)), |r| {
            !r.errors.is_empty()
        });
        assert_eq!(r.errors[0].step, "check");
        assert!(
            r.errors[0].reason.contains("above the fence's floor"),
            "{}",
            r.errors[0]
        );
        assert!(!r.cf.sent.iter().any(|p| high_level::decode(p).is_ok()));
    }

    #[test]
    fn a_hold_during_the_climb_parks_the_vehicle_and_lands_it_where_it_is() {
        let mut r = Run::new(config());
        let start = Vector3::new(1.5, 1.0, 1.0);
        assert!(r.until(30.0, Demand::TakeOff(start), |r| r
            .names()
            .contains(&"takeoff")));
        r.until(0.5, Demand::TakeOff(start), |_| false);
        let xy = r.cf.p.xy();
        assert!(
            r.until(10.0, Demand::Stop, |r| r.seq.is_down()),
            "{:?}",
            r.names()
        );
        // never sent toward its start (0.5 m away): landed below where it held
        assert!((r.cf.p.xy() - xy).norm() < 1e-3, "{} from {xy}", r.cf.p);
        assert!(!r.names().contains(&"climbed"), "{:?}", r.names());
    }

    #[test]
    fn log_blocks_the_firmware_deleted_are_made_again_and_the_hold_ends() {
        let mut r = Run::new(config());
        r.fly_to_start();
        let sp = Vector3::new(1.5, 1.0, 1.0);
        r.until(0.5, fly(sp), |_| false);
        // the firmware deleted its blocks after a radio gap: the link answers, no estimate
        r.cf.blocks.clear();
        assert!(
            r.until(3.0, fly(sp), |r| r.names().contains(&"relogged")),
            "{:?}",
            r.names()
        );
        r.until(0.5, fly(Vector3::new(1.6, 1.0, 1.0)), |_| false);
        let n = r.names();
        let at = |e: &str| n.iter().position(|x| *x == e);
        // the estimate is back (its block first) before the battery's: the hold ends then
        assert!(
            at("hold") < at("relog") && at("relog") < at("resume") && at("relogged").is_some(),
            "{n:?}"
        );
        assert!(
            (r.seq.state().unwrap().p.x - 1.6).abs() < 1e-3,
            "flies the swarm's setpoints again"
        );
        assert!(!n.contains(&"land"), "{n:?}");
    }

    #[test]
    fn a_landing_past_its_time_is_sent_again_and_a_second_ctrl_c_stops_the_motors() {
        let mut r = Run::new(config());
        r.fly_to_start();
        r.cf.ignore_land = true;
        r.until(40.0, Demand::Land, |r| r.seq.stuck());
        assert!(r.seq.stuck(), "{:?}", r.names());
        let lands = |r: &Run| {
            r.cf.sent
                .iter()
                .filter(|p| matches!(high_level::decode(p), Ok(high_level::Command::Land { .. })))
                .count()
        };
        let before = lands(&r);
        r.until(5.0, Demand::Land, |_| false);
        assert!(lands(&r) >= before + 2, "{} then {}", before, lands(&r));
        r.step(Demand::Kill);
        assert!(r.cf.estopped && r.seq.is_down());
    }

    #[test]
    fn a_given_up_agent_holds_its_vehicle_which_flies_on_when_it_is_back_or_lands() {
        let lost = |p: Vector3<f64>| Demand::Fly {
            setpoint: Setpoint::full(p, Vector3::zeros(), Vector3::zeros()),
            hold: true,
        };
        let mut r = Run::new(config());
        r.fly_to_start();
        r.until(0.5, fly(Vector3::new(1.5, 1.0, 1.0)), |_| false);
        // given up for 1 s (less than command_timeout): held where it was, then on again
        r.until(1.0, lost(Vector3::new(2.0, 1.0, 1.0)), |_| false);
        assert!((r.seq.state().unwrap().p.x - 1.5).abs() < 1e-3, "held");
        r.until(0.2, fly(Vector3::new(1.7, 1.0, 1.0)), |_| false);
        assert!((r.seq.state().unwrap().p.x - 1.7).abs() < 1e-3, "flies on");
        let n = r.names();
        assert_eq!(n[n.len() - 2..], ["hold", "resume"], "{n:?}");
        // given up for good: landed after command_timeout, where it held
        let t0 = r.t;
        assert!(r.until(5.0, lost(Vector3::new(2.0, 1.0, 1.0)), |r| r
            .names()
            .contains(&"land")));
        assert!(r.t - t0 >= 2.0 - 2.0 * DT, "{}", r.t - t0);
        assert!(r.until(20.0, lost(Vector3::new(2.0, 1.0, 1.0)), |r| r.seq.is_down()));
        assert!(
            // the full-state packet's millimetre: 0.7 went out as 699 mm
            (r.cf.p.x - 0.7).abs() < 2e-3 && r.cf.p.z < LANDED_HEIGHT,
            "{}",
            r.cf.p
        );
    }
}
