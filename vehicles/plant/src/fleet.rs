//! Every agent's vehicle as the plant's [`Remote`]: the fleet computes the setpoints as
//! for its own quadrotors, and this flies them on the vehicles, each through its own
//! protocol (MAVLink, CRTP), in one swarm.
//!
//! Each vehicle has its [`Driver`] (its connection and its flight sequence: a MAVLink
//! [`VehicleLink`], a Crazyflie [`CfLink`]); every call steps every sequence once on the
//! wall clock (seconds since the fleet was opened), sends what the sequences ask, hands the
//! newest telemetry back to the plant (world frame) and prints each event as it happens,
//! one line on stderr:
//! `vehicle-plant: agent 2 (px4, udpin:0.0.0.0:14542): armed (COMMAND_ACK accepted)`.
//!
//! Whatever ends the fleet, no vehicle is left in the air: [`MavFleet::finish`] (and the
//! drop of a fleet not finished) flies every sequence until each vehicle is down
//! (landed and disarmed, never armed) or the pilot's: after Ctrl-C by [`Demand::Stop`]
//! (hold, land after `command_timeout`), else by [`Demand::Abort`] (land now). A vehicle
//! whose landing or disarm runs out of time ([`Driver::stuck`]) is reported and still
//! held and sent the landing (or the disarm); the fleet gives up on it only on a
//! SIGINT/SIGTERM that comes after that report.
//!
//! Each MAVLink link locks onto the first autopilot it hears on its port. Two links that
//! lock onto the same system id (a router that sends every vehicle's traffic to every
//! port) would fly one vehicle for two agents: the start fails naming both. (Two
//! Crazyflies on one URI are refused in the graph file already.)

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use plant_sim::fleet::{Remote, RemoteError};
use plant_sim::summary::VehicleEvent;
use topology::Swarm;
use vehicle::{Setpoint, State};

use crate::crazyflie::link::{CfGround, CfLink};
use crate::crazyflie::sequence::{CfConfig, CfSequence};
use crate::mavlink::link::{Ground, LinkError, VehicleLink};
use crate::mavlink::sequence::{Sequence, VehicleConfig};
use crate::Demand;

/// Why a vehicle's step failed: its family's error (a refused command, a step past its
/// time), naming the vehicle and the step.
pub type DriverError = Box<dyn std::error::Error + Send + Sync>;

/// One agent's vehicle as the fleet flies it, whatever its protocol: its connection and
/// its flight sequence. The fleet asks every driver the same things, so that a swarm of
/// MAVLink vehicles, Crazyflies or both is one loop.
pub trait Driver: Send {
    /// How messages name the vehicle: `agent 2 (px4, udpin:0.0.0.0:14542)`.
    fn name(&self) -> String;
    /// Steps its sequence at `now` under `demand` on what came in, sends what it asks;
    /// its events and its error, if any.
    fn step(&mut self, now: f64, demand: Demand) -> (Vec<VehicleEvent>, Option<DriverError>);
    /// Its newest state in the world frame, once a position came.
    fn state(&self) -> Option<State>;
    /// What it is streamed now, as the plant records it.
    fn streaming(&self) -> Option<Setpoint>;
    /// It reached its start (the take-off is over for it).
    fn at_start(&self) -> bool;
    /// Nothing is left to land: down, never in the air, or the pilot's.
    fn is_down(&self) -> bool;
    /// Its landing or disarm ran out of time, and the sequence still tries.
    fn stuck(&self) -> bool;
    /// The id the vehicle says it has (a MAVLink system id), once heard; `None` where a
    /// family has none.
    fn system_id(&self) -> Option<u8>;
    /// Setpoints sent so far.
    fn setpoints_sent(&self) -> u64;
    /// Setpoints the sender refused as outside the fence (the sequence never gives one).
    fn setpoints_refused(&self) -> u64;
}

/// Why the fleet could not be opened, or stopped.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// the file has no vehicles
    #[error("{0}: no vehicles: give every agent a `vehicle = {{ mavlink = \"udpin:IP:PORT\", autopilot = \"px4\" }}` with a [mavlink] table, or a `vehicle = {{ crazyflie = \"URI\" }}` with a [crazyflie] table (docs/real-vehicles.md, docs/crazyflie.md), or fly the file with plant-sim")]
    NoVehicles(String),
    /// vehicles need a take-off
    #[error("{0}: vehicles need model = \"quadrotor\" and [vehicle] takeoff_speed")]
    NoTakeoff(String),
    /// a MAVLink vehicle's connection
    #[error(transparent)]
    Link(#[from] LinkError),
    /// a Crazyflie's connection
    #[error(transparent)]
    CfLink(#[from] crate::crazyflie::link::CfLinkError),
    /// a step of a vehicle's sequence
    #[error(transparent)]
    Vehicle(DriverError),
    /// two agents' links hear one vehicle
    #[error("{first} and {second} hear the same vehicle, system {system}: one vehicle per port, each with a system id of its own (PX4 MAV_SYS_ID, ArduPilot SYSID_THISMAV), and a router that sends each vehicle's traffic to its own port only")]
    SameVehicle {
        /// the vehicle's system id
        system: u8,
        /// the agent whose link heard it, as [`VehicleConfig::name`] names it
        first: String,
        /// the other agent
        second: String,
    },
    /// Ctrl-C
    #[error("interrupted (SIGINT/SIGTERM): every vehicle in the air holds, and lands after [faults] command_timeout")]
    Interrupted,
    /// a landing or disarm that ran out of time, given up on by SIGINT/SIGTERM
    #[error("SIGINT/SIGTERM after the landing or disarm of {0} ran out of time: left as it is, to its autopilot's own failsafe")]
    Abandoned(String),
}

/// How the fleet runs besides the graph file.
#[derive(Debug, Clone, Copy)]
pub struct FleetOptions {
    /// how long each vehicle's first heartbeat may take, s
    pub connect_timeout: f64,
    /// how many SIGINT/SIGTERM the process got (its handler counts them): the first makes
    /// the vehicles hold, then land; one after a vehicle's landing or disarm ran out of
    /// time gives that vehicle up. Without it nothing can give a vehicle up, so a
    /// vehicle whose landing or disarm ran out of time is given up at once.
    pub stop: Option<&'static AtomicUsize>,
    /// how many of those were SIGINT (a Ctrl-C): a second Ctrl-C is the emergency stop
    /// where a family has one. A SIGTERM never is: it is how a script ends a run
    /// (`scripts/swarm.sh`'s cleanup after the terminal's Ctrl-C), not an operator's
    /// second word. Without it, every signal counts.
    pub interrupts: Option<&'static AtomicUsize>,
    /// print each event on stderr
    pub print: bool,
}

/// Every agent's vehicle, index = agent id.
pub struct Fleet {
    links: Vec<Box<dyn Driver>>,
    /// each vehicle's events, `t` on the fleet's clock
    events: Vec<Vec<VehicleEvent>>,
    epoch: Instant,
    dt: f64,
    /// when the current take-off or landing began (its tick k is due `k dt` later)
    phase_start: Instant,
    /// the protocol's `t = 0` on the fleet's clock, from the first formation tick
    t0: Option<f64>,
    opts: FleetOptions,
    finished: bool,
    /// per vehicle, the SIGINT/SIGTERM count when its landing or disarm ran out of time
    stuck_at: Vec<Option<usize>>,
    /// per vehicle, given up on (said once)
    abandoned: Vec<bool>,
    /// the signal count last looked at, the stop requests it made, and when the last
    /// signal came ([`Fleet::requests`])
    signals_seen: usize,
    requests: usize,
    last_request: Option<Instant>,
}

/// Signals this close to the one before are the same stop request.
pub const SAME_REQUEST: Duration = Duration::from_millis(500);

impl Fleet {
    /// Opens every vehicle of `swarm` (the connections only: nothing is sent to a
    /// MAVLink vehicle before it is heard or, for `udpout:`, but the ground's heartbeat;
    /// a Crazyflie is asked for its protocol version).
    pub fn open(swarm: &Swarm, opts: FleetOptions) -> Result<Self, FleetError> {
        let name = swarm.path.display().to_string();
        if !swarm.flies_vehicles() {
            return Err(FleetError::NoVehicles(name));
        }
        let takeoff_speed = swarm
            .vehicle
            .as_ref()
            .and_then(|v| v.takeoff_speed)
            .ok_or_else(|| FleetError::NoTakeoff(name.clone()))?;
        let epoch = Instant::now();
        let mut links: Vec<Box<dyn Driver>> = Vec::with_capacity(swarm.n() + 1);
        for agent in 0..=swarm.n() {
            let mav = swarm
                .mavlink
                .as_ref()
                .and_then(|m| m.vehicles[agent].as_ref().map(|v| (m, v)));
            let cf = swarm
                .crazyflie
                .as_ref()
                .and_then(|c| c.vehicles[agent].as_ref().map(|v| (c, v)));
            if let Some((mav, v)) = mav {
                let ground = Ground {
                    system_id: mav.system_id,
                    component_id: mav.component_id,
                    setpoint_rate: mav.setpoint_rate,
                    fence: mav.fence,
                };
                let cfg = VehicleConfig {
                    agent,
                    address: v.address.clone(),
                    autopilot: v.autopilot,
                    origin: Vector3::from(v.origin),
                    fence: mav.fence,
                    takeoff_speed,
                    command_timeout: swarm.faults.command_timeout,
                    connect_timeout: opts.connect_timeout,
                    setpoint_rate: mav.setpoint_rate,
                };
                links.push(Box::new(VehicleLink::open(
                    Sequence::new(cfg, 0.0),
                    ground,
                    epoch,
                )?));
            } else if let Some((c, v)) = cf {
                let cfg = CfConfig {
                    agent,
                    uri: v.uri.clone(),
                    origin: Vector3::from(v.origin),
                    fence: c.fence,
                    takeoff_speed,
                    command_timeout: swarm.faults.command_timeout,
                    connect_timeout: opts.connect_timeout,
                    setpoint_rate: c.setpoint_rate,
                    low_battery: c.low_battery,
                };
                let ground = CfGround {
                    setpoint_rate: c.setpoint_rate,
                    fence: c.fence,
                };
                links.push(Box::new(CfLink::open(
                    CfSequence::new(cfg, 0.0),
                    &v.link,
                    ground,
                    epoch,
                )?));
            } else {
                return Err(FleetError::NoVehicles(name));
            }
        }
        Ok(Self {
            events: vec![Vec::new(); links.len()],
            stuck_at: vec![None; links.len()],
            signals_seen: 0,
            requests: 0,
            last_request: None,
            abandoned: vec![false; links.len()],
            links,
            epoch,
            dt: swarm.dt,
            phase_start: epoch,
            t0: None,
            opts,
            finished: false,
        })
    }

    /// The vehicles' drivers, index = agent id.
    pub fn drivers(&self) -> &[Box<dyn Driver>] {
        &self.links
    }

    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn signals(&self) -> Option<usize> {
        self.opts.stop.map(|s| s.load(Ordering::Relaxed))
    }

    fn interrupted(&self) -> bool {
        self.signals().is_some_and(|n| n > 0)
    }

    /// How many stop requests came: the SIGINTs ([`FleetOptions::interrupts`]; every
    /// signal without it), those within [`SAME_REQUEST`] of the one before counted as one.
    /// A Ctrl-C at the terminal under `scripts/swarm.sh` is a SIGINT to the whole process
    /// group and, from the script's cleanup a moment later, a SIGTERM: one request, which
    /// a loaded machine must not make two by delaying the SIGTERM.
    fn requests(&mut self) -> usize {
        let n = self
            .opts
            .interrupts
            .or(self.opts.stop)
            .map_or(0, |s| s.load(Ordering::Relaxed));
        if n > self.signals_seen {
            let now = Instant::now();
            if self
                .last_request
                .is_none_or(|t| now.duration_since(t) > SAME_REQUEST)
            {
                self.requests += 1;
            }
            self.last_request = Some(now);
            self.signals_seen = n;
        }
        self.requests
    }

    /// What an interrupted fleet asks: hold and land ([`Demand::Stop`]), or after a
    /// second stop request the emergency stop where there is one ([`Demand::Kill`]).
    fn stop_demand(&mut self) -> Demand {
        if self.requests() > 1 {
            Demand::Kill
        } else {
            Demand::Stop
        }
    }

    /// Waits until tick `k` of a take-off or landing is due (`k dt` after its tick 0).
    fn pace(&mut self, k: u64) {
        if k == 0 {
            self.phase_start = Instant::now();
            return;
        }
        let due = self.phase_start + Duration::from_secs_f64(k as f64 * self.dt);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }

    /// Records and prints vehicle `i`'s event.
    fn event(&mut self, i: usize, e: VehicleEvent) {
        if self.opts.print {
            if e.event == "error" {
                // the message names the vehicle itself
                eprintln!("vehicle-plant: {}", e.detail);
            } else {
                let name = self.links[i].name();
                eprintln!("vehicle-plant: {name}: {} ({})", e.event, e.detail);
            }
        }
        tracing::info!(agent = i, event = %e.event, "{}", e.detail);
        self.events[i].push(e);
    }

    /// Steps vehicle `i` under `demand`, records and prints its events; its error.
    fn step_one(&mut self, i: usize, now: f64, demand: Demand) -> Option<DriverError> {
        let (events, error) = self.links[i].step(now, demand);
        for e in events {
            self.event(i, e);
        }
        error
    }

    /// Steps every vehicle, each under `demand(i)`, and notes the signal count at which
    /// each vehicle's landing or disarm ran out of time; the first error.
    fn step_all(&mut self, demand: impl Fn(usize) -> Demand) -> Option<DriverError> {
        let now = self.now();
        let mut first = None;
        for i in 0..self.links.len() {
            let e = self.step_one(i, now, demand(i));
            first = first.or(e);
        }
        let signals = self.signals().unwrap_or(0);
        for (mark, l) in self.stuck_at.iter_mut().zip(&self.links) {
            if l.stuck() {
                mark.get_or_insert(signals);
            } else {
                *mark = None;
            }
        }
        first
    }

    /// Whether the fleet is done with every vehicle (down, the pilot's, or given up
    /// after a signal); says so of each vehicle given up, once.
    fn settled(&mut self) -> bool {
        let signals = self.signals();
        let done = self
            .links
            .iter()
            .zip(&self.stuck_at)
            .all(|(l, mark)| given_up(l.is_down(), *mark, signals));
        if done {
            for i in 0..self.links.len() {
                if !self.links[i].is_down() && !self.abandoned[i] {
                    self.abandoned[i] = true;
                    let name = self.links[i].name();
                    let t = self.now();
                    self.event(
                        i,
                        VehicleEvent {
                            t,
                            event: "error".into(),
                            detail: format!("{name}: given up: its landing or disarm ran out of time and vehicle-plant was told to stop; left to its autopilot's own failsafe"),
                        },
                    );
                }
            }
        }
        done
    }

    /// The vehicles given up on, named, if any.
    fn abandoned(&self) -> Option<String> {
        let names: Vec<String> = self
            .links
            .iter()
            .zip(&self.abandoned)
            .filter(|(_, a)| **a)
            .map(|(l, _)| l.name())
            .collect();
        (!names.is_empty()).then(|| names.join(", "))
    }

    /// Two links locked onto one vehicle: the error, recorded for both agents.
    fn same_vehicle(&mut self) -> Option<FleetError> {
        let locked: Vec<Option<u8>> = self.links.iter().map(|l| l.system_id()).collect();
        let (a, b, system) = same_system(&locked)?;
        let name = |i: usize| self.links[i].name();
        let e = FleetError::SameVehicle {
            system,
            first: name(a),
            second: name(b),
        };
        let t = self.now();
        for i in [a, b] {
            self.events[i].push(VehicleEvent {
                t,
                event: "error".into(),
                detail: e.to_string(),
            });
        }
        tracing::error!("{e}");
        Some(e)
    }

    /// The newest telemetry and what each vehicle is streamed, into the plant's arrays.
    fn report(&self, states: &mut [State], setpoints: Option<&mut [Setpoint]>) {
        for (s, l) in states.iter_mut().zip(&self.links) {
            if let Some(state) = l.state() {
                *s = state;
            }
        }
        if let Some(sps) = setpoints {
            for (sp, l) in sps.iter_mut().zip(&self.links) {
                if let Some(t) = l.streaming() {
                    *sp = t;
                }
            }
        }
    }

    /// Brings every vehicle down: after Ctrl-C (`interrupted`) each in the air holds and
    /// lands after `command_timeout`, otherwise each lands now; a vehicle armed on the
    /// ground is disarmed. Returns once every vehicle is down or the pilot's, paced at
    /// the swarm's `dt` (at least 1 ms). A vehicle whose landing or disarm ran out of time
    /// is held and sent it again until it comes down, or until a SIGINT/SIGTERM that came
    /// after its error gives it up (at once without [`FleetOptions::stop`]).
    pub fn finish(&mut self, interrupted: bool) {
        if self.finished {
            return;
        }
        self.finished = true;
        let period = Duration::from_secs_f64(self.dt.max(1e-3));
        loop {
            let demand = match (interrupted, self.stop_demand()) {
                (_, Demand::Kill) => Demand::Kill,
                (true, _) => Demand::Stop,
                (false, _) => Demand::Abort,
            };
            // an error here is the vehicle's `error` event, printed with the others
            let _ = self.step_all(|_| demand);
            if self.settled() {
                return;
            }
            std::thread::sleep(period);
        }
    }
}

impl Remote for Fleet {
    fn take_off(
        &mut self,
        k: u64,
        start: &[Vector3<f64>],
        states: &mut [State],
        setpoints: &mut [Setpoint],
    ) -> Result<bool, RemoteError> {
        self.pace(k);
        if self.interrupted() {
            let d = self.stop_demand();
            self.step_all(|_| d);
            return Err(Box::new(FleetError::Interrupted));
        }
        let error = self.step_all(|i| Demand::TakeOff(start[i]));
        self.report(states, Some(setpoints));
        if let Some(e) = error {
            return Err(Box::new(FleetError::Vehicle(e)));
        }
        // long before either arms (after STREAM_BEFORE_ARM of streaming): a link hears
        // its vehicle before its sequence connects
        if let Some(e) = self.same_vehicle() {
            return Err(Box::new(e));
        }
        Ok(self.links.iter().all(|l| l.at_start()))
    }

    fn fly(
        &mut self,
        t: f64,
        setpoints: &[Setpoint],
        hold: &[bool],
        states: &mut [State],
    ) -> Result<(), RemoteError> {
        let now = self.now();
        self.t0.get_or_insert(now - t);
        if self.interrupted() {
            let d = self.stop_demand();
            self.step_all(|_| d);
            self.report(states, None);
            return Err(Box::new(FleetError::Interrupted));
        }
        // an error in the formation (a landing refused after a hold) concerns that
        // vehicle alone: told and recorded, the others fly on
        if let Some(e) = self.step_all(|i| Demand::Fly {
            setpoint: setpoints[i],
            hold: hold[i],
        }) {
            tracing::error!("{e}");
        }
        self.report(states, None);
        Ok(())
    }

    fn land(
        &mut self,
        k: u64,
        states: &mut [State],
        setpoints: &mut [Setpoint],
    ) -> Result<bool, RemoteError> {
        self.pace(k);
        // a Ctrl-C during the landing changes nothing (the vehicles are coming down); a
        // second stops the motors where a family can
        let demand = match self.stop_demand() {
            Demand::Kill => Demand::Kill,
            _ => Demand::Land,
        };
        if let Some(e) = self.step_all(|_| demand) {
            tracing::error!("{e}");
        }
        self.report(states, Some(setpoints));
        if !self.settled() {
            return Ok(false);
        }
        match self.abandoned() {
            Some(names) => Err(Box::new(FleetError::Abandoned(names))),
            None => Ok(true),
        }
    }

    fn events(&self) -> Vec<Vec<VehicleEvent>> {
        // the protocol's clock: t = 0 at the first formation tick (before it, now)
        let t0 = self.t0.unwrap_or_else(|| self.now());
        self.events
            .iter()
            .map(|es| {
                es.iter()
                    .map(|e| VehicleEvent {
                        t: e.t - t0,
                        ..e.clone()
                    })
                    .collect()
            })
            .collect()
    }
}

/// The first two vehicles (by agent) whose links locked onto one system id, and the id.
fn same_system(locked: &[Option<u8>]) -> Option<(usize, usize, u8)> {
    for (b, vb) in locked.iter().enumerate() {
        let Some(vb) = vb else { continue };
        if let Some(a) = locked[..b].iter().position(|va| *va == Some(*vb)) {
            return Some((a, b, *vb));
        }
    }
    None
}

/// Whether the fleet is done with a vehicle: `down`, or stuck since the signal count
/// `stuck` and told to stop after it (a count above it; without a count, at once).
fn given_up(down: bool, stuck: Option<usize>, signals: Option<usize>) -> bool {
    match (down, stuck, signals) {
        (true, _, _) => true,
        (false, None, _) => false,
        (false, Some(_), None) => true,
        (false, Some(mark), Some(n)) => n > mark,
    }
}

impl Drop for Fleet {
    fn drop(&mut self) {
        // an error anywhere must not leave a vehicle in the air
        let interrupted = self.interrupted();
        self.finish(interrupted);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(system: u8) -> Option<u8> {
        Some(system)
    }

    #[test]
    fn two_links_on_one_system_id_are_found() {
        assert_eq!(same_system(&[at(1), at(2), None, at(3)]), None);
        assert_eq!(same_system(&[at(1), None, at(2), at(1)]), Some((0, 3, 1)));
        // a Crazyflie (no system id) is never another's
        assert_eq!(same_system(&[None, at(2), None]), None);
        assert_eq!(same_system(&[None, None]), None);
    }

    #[test]
    fn the_same_vehicle_error_names_both_agents_and_addresses() {
        let e = FleetError::SameVehicle {
            system: 1,
            first: "agent 0 (px4, udpin:0.0.0.0:14540)".into(),
            second: "agent 2 (ardupilot, udpin:0.0.0.0:14542)".into(),
        };
        let m = e.to_string();
        assert!(
            m.starts_with("agent 0 (px4, udpin:0.0.0.0:14540) and agent 2 (ardupilot, udpin:0.0.0.0:14542) hear the same vehicle, system 1"),
            "{m}"
        );
    }

    #[test]
    fn a_stuck_vehicle_is_given_up_only_by_a_signal_after_its_report() {
        // down, or neither down nor stuck
        assert!(given_up(true, None, Some(0)));
        assert!(!given_up(false, None, Some(5)));
        // stuck with no signal since (the Ctrl-C that began the landing counts not)
        assert!(!given_up(false, Some(1), Some(1)));
        assert!(given_up(false, Some(1), Some(2)));
        // nothing could tell this fleet to stop
        assert!(given_up(false, Some(0), None));
    }
}
