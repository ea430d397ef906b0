//! Every agent's MAVLink vehicle as the plant's [`Remote`]: the fleet computes the
//! setpoints as for its own quadrotors, and this flies them on the vehicles.
//!
//! Each vehicle has its [`VehicleLink`] (its connection and its [`Sequence`]); every call
//! steps every sequence once on the wall clock (seconds since the fleet was opened), sends
//! what the sequences ask, hands the newest telemetry back to the plant (world frame) and
//! prints each event as it happens, one line on stderr:
//! `mavlink-plant: agent 2 (px4, udpin:0.0.0.0:14542): armed (COMMAND_ACK accepted)`.
//!
//! Whatever ends the fleet, no vehicle is left in the air: [`MavFleet::finish`] (and the
//! drop of a fleet not finished) flies every sequence until each vehicle is down, has
//! failed its landing, or is the pilot's: after Ctrl-C by [`Demand::Stop`] (hold, land
//! after `command_timeout`), else by [`Demand::Abort`] (land now).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use plant_sim::fleet::{Remote, RemoteError};
use plant_sim::summary::VehicleEvent;
use topology::Swarm;
use vehicle::{Setpoint, State};

use crate::link::{Ground, LinkError, VehicleLink};
use crate::sequence::{Demand, Sequence, SequenceError, VehicleConfig};

/// Why the fleet could not be opened, or stopped.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// the file has no MAVLink vehicles
    #[error("{0}: no MAVLink vehicles: give every agent a `vehicle = {{ mavlink = \"udpin:IP:PORT\", autopilot = \"px4\" }}` and a [mavlink] table (docs/real-vehicles.md), or fly the file with plant-sim")]
    NoVehicles(String),
    /// vehicles need a take-off
    #[error("{0}: MAVLink vehicles need model = \"quadrotor\" and [vehicle] takeoff_speed")]
    NoTakeoff(String),
    /// a vehicle's connection
    #[error(transparent)]
    Link(#[from] LinkError),
    /// a step of a vehicle's sequence
    #[error(transparent)]
    Sequence(#[from] SequenceError),
    /// Ctrl-C
    #[error("interrupted (SIGINT/SIGTERM): every vehicle in the air holds, and lands after [faults] command_timeout")]
    Interrupted,
}

/// How the fleet runs besides the graph file.
#[derive(Debug, Clone, Copy)]
pub struct FleetOptions {
    /// how long each vehicle's first heartbeat may take, s
    pub connect_timeout: f64,
    /// set by the process's SIGINT/SIGTERM handler: the vehicles hold, then land
    pub stop: Option<&'static AtomicBool>,
    /// print each event on stderr
    pub print: bool,
}

/// Every agent's vehicle, index = agent id.
pub struct MavFleet {
    links: Vec<VehicleLink>,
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
}

impl MavFleet {
    /// Opens every vehicle of `swarm` (the connections only: nothing is sent before a
    /// vehicle is heard or, for `udpout:`, but the ground's heartbeat).
    pub fn open(swarm: &Swarm, opts: FleetOptions) -> Result<Self, FleetError> {
        let name = swarm.path.display().to_string();
        let mav = swarm
            .mavlink
            .as_ref()
            .ok_or_else(|| FleetError::NoVehicles(name.clone()))?;
        let takeoff_speed = swarm
            .vehicle
            .as_ref()
            .and_then(|v| v.takeoff_speed)
            .ok_or_else(|| FleetError::NoTakeoff(name.clone()))?;
        let ground = Ground {
            system_id: mav.system_id,
            component_id: mav.component_id,
            setpoint_rate: mav.setpoint_rate,
            fence: mav.fence,
        };
        let epoch = Instant::now();
        let mut links = Vec::with_capacity(mav.vehicles.len());
        for (agent, v) in mav.vehicles.iter().enumerate() {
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
            links.push(VehicleLink::open(Sequence::new(cfg, 0.0), ground, epoch)?);
        }
        Ok(Self {
            events: vec![Vec::new(); links.len()],
            links,
            epoch,
            dt: swarm.dt,
            phase_start: epoch,
            t0: None,
            opts,
            finished: false,
        })
    }

    /// The vehicles' links, index = agent id.
    pub fn links(&self) -> &[VehicleLink] {
        &self.links
    }

    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn interrupted(&self) -> bool {
        self.opts.stop.is_some_and(|s| s.load(Ordering::Relaxed))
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

    /// Steps vehicle `i` under `demand`, records and prints its events; its error.
    fn step_one(&mut self, i: usize, now: f64, demand: Demand) -> Option<SequenceError> {
        let (events, error) = self.links[i].step(now, demand);
        let name = self.links[i].sequence.config().name();
        for e in events {
            if self.opts.print {
                if e.event == "error" {
                    // the message names the vehicle itself
                    eprintln!("mavlink-plant: {}", e.detail);
                } else {
                    eprintln!("mavlink-plant: {name}: {} ({})", e.event, e.detail);
                }
            }
            tracing::info!(agent = i, event = %e.event, "{}", e.detail);
            self.events[i].push(e);
        }
        error
    }

    /// Steps every vehicle, each under `demand(i)`; the first error.
    fn step_all(&mut self, demand: impl Fn(usize) -> Demand) -> Option<SequenceError> {
        let now = self.now();
        let mut first = None;
        for i in 0..self.links.len() {
            let e = self.step_one(i, now, demand(i));
            first = first.or(e);
        }
        first
    }

    /// The newest telemetry and what each vehicle is streamed, into the plant's arrays.
    fn report(&self, states: &mut [State], setpoints: Option<&mut [Setpoint]>) {
        for (s, l) in states.iter_mut().zip(&self.links) {
            if let Some(state) = l.sequence.state() {
                *s = state;
            }
        }
        if let Some(sps) = setpoints {
            for (sp, l) in sps.iter_mut().zip(&self.links) {
                if let Some(t) = l.sequence.streaming() {
                    *sp = t.setpoint();
                }
            }
        }
    }

    /// Brings every vehicle down: after Ctrl-C (`interrupted`) each in the air holds and
    /// lands after `command_timeout`, otherwise each lands now; a vehicle armed on the
    /// ground is disarmed. Returns once every vehicle is down, the pilot's, or has failed
    /// its landing (each sequence's own deadlines bound the wait), paced at the swarm's
    /// `dt` (at least 1 ms).
    pub fn finish(&mut self, interrupted: bool) {
        if self.finished {
            return;
        }
        self.finished = true;
        let demand = if interrupted {
            Demand::Stop
        } else {
            Demand::Abort
        };
        let period = Duration::from_secs_f64(self.dt.max(1e-3));
        loop {
            // an error here is the vehicle's `error` event, printed with the others
            let _ = self.step_all(|_| demand);
            if self
                .links
                .iter()
                .all(|l| l.sequence.is_down() || l.sequence.failed())
            {
                return;
            }
            std::thread::sleep(period);
        }
    }
}

impl Remote for MavFleet {
    fn take_off(
        &mut self,
        k: u64,
        start: &[Vector3<f64>],
        states: &mut [State],
        setpoints: &mut [Setpoint],
    ) -> Result<bool, RemoteError> {
        self.pace(k);
        if self.interrupted() {
            self.step_all(|_| Demand::Stop);
            return Err(Box::new(FleetError::Interrupted));
        }
        let error = self.step_all(|i| Demand::TakeOff(start[i]));
        self.report(states, Some(setpoints));
        if let Some(e) = error {
            return Err(Box::new(FleetError::Sequence(e)));
        }
        Ok(self.links.iter().all(|l| l.sequence.at_start()))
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
            self.step_all(|_| Demand::Stop);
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
        // Ctrl-C during the landing changes nothing: the vehicles are coming down
        if let Some(e) = self.step_all(|_| Demand::Land) {
            tracing::error!("{e}");
        }
        self.report(states, Some(setpoints));
        Ok(self
            .links
            .iter()
            .all(|l| l.sequence.is_down() || l.sequence.failed()))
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

impl Drop for MavFleet {
    fn drop(&mut self) {
        // an error anywhere must not leave a vehicle in the air
        let interrupted = self.interrupted();
        self.finish(interrupted);
    }
}
