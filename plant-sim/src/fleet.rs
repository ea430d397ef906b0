//! The quadrotors of `model = "quadrotor"` (docs/spec.md "The quadrotor model"): one
//! rigid-body vehicle per agent under its onboard SE3 controller, tracking what the
//! consensus law generates. The agents do not change: they still receive their own state
//! and send `u_i`; what the vehicles make of it is the plant's.
//!
//! Per tick `k` the plant [`command`](Fleet::command)s every vehicle from its agent's
//! `x_i(k)` and `sat(u_i(k))` (the setpoint of the `feedback` mode), records, then
//! [`step`](Fleet::step)s every vehicle over `dt` with that rotor command held; under
//! `feedback = "measured"` the agents' next states are then their vehicles' (see
//! [`Fleet::measure`]). Take-off and landing ([`Fleet::take_off`], [`Fleet::land`]) are
//! flown by the plant alone, before the protocol's first tick and after its last.
//!
//! The vehicles may also be flown elsewhere, by a [`Remote`] (real vehicles over MAVLink:
//! the `vehicle-plant` crate): the fleet computes their setpoints exactly as for its own
//! and the remote side sends them and reports back what the vehicles do.
//!
//! Pure code: no process, no I/O (a [`Remote`] does its own).

use std::sync::{Arc, Mutex};

use nalgebra::{SVector, Vector3, Vector4};
use topology::{Feedback, Swarm, VehicleSpec};
use vehicle::{Quadrotor, Se3Control, Setpoint, State, VehicleError};

use crate::summary::VehicleEvent;

/// What a [`Remote`] fails with: its own error, whose message names the vehicle and the
/// step (the run stops with it).
pub type RemoteError = Box<dyn std::error::Error + Send + Sync>;

/// Vehicles flown outside this process in place of the simulated ones, index = agent id.
/// The fleet keeps their states (the newest telemetry, world frame) and setpoints as it
/// does its own, so that the record, the telemetry and the summary are the same for both.
/// A remote paces its take-off and landing on the wall clock (they are its flight
/// sequence); during the formation the plant keeps the clock.
pub trait Remote: Send {
    /// Take-off tick `k` (from 0; the call returns at most once per `dt` of the wall
    /// clock): drives each vehicle's flight sequence towards `start[i]`, writes the newest
    /// telemetry into `states` and what each vehicle is sent into `setpoints`. `Ok(true)`
    /// once every vehicle is at its start; an error stops the whole start.
    fn take_off(
        &mut self,
        k: u64,
        start: &[Vector3<f64>],
        states: &mut [State],
        setpoints: &mut [Setpoint],
    ) -> Result<bool, RemoteError>;
    /// A formation tick at protocol time `t`: each vehicle is to fly `setpoints[i]`, or,
    /// where `hold[i]`, to hold the position of its setpoint (its agent was given up);
    /// the newest telemetry goes into `states`. Must not wait: the plant keeps real time.
    fn fly(
        &mut self,
        t: f64,
        setpoints: &[Setpoint],
        hold: &[bool],
        states: &mut [State],
    ) -> Result<(), RemoteError>;
    /// Landing tick `k` (from 0, paced as in [`take_off`](Self::take_off)): every vehicle
    /// lands where it is and disarms; `Ok(true)` once all are down and disarmed.
    fn land(
        &mut self,
        k: u64,
        states: &mut [State],
        setpoints: &mut [Setpoint],
    ) -> Result<bool, RemoteError>;
    /// Each vehicle's flight events so far (index = agent id), for `summary.json`.
    fn events(&self) -> Vec<Vec<VehicleEvent>>;
}

/// A fleet's [`Remote`], shared by the clones of the fleet that the record keeps of the
/// take-off and landing ticks.
#[derive(Clone)]
pub struct RemoteHandle(pub Arc<Mutex<dyn Remote>>);

impl std::fmt::Debug for RemoteHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RemoteHandle")
    }
}

impl RemoteHandle {
    /// Shares `remote`.
    pub fn new(remote: impl Remote + 'static) -> Self {
        Self(Arc::new(Mutex::new(remote)))
    }

    fn with<T>(&self, f: impl FnOnce(&mut dyn Remote) -> T) -> T {
        // a remote that panicked mid-call poisons nothing a later call relies on: its
        // state is its own flight sequence, which its own code keeps consistent
        let mut g = self.0.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut *g)
    }
}

/// The flight's phase, as `vehicles.csv` writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// climbing from the ground to the start, before the protocol's `t = 0`
    Takeoff,
    /// the protocol's run, `0 <= t <= duration`
    Formation,
    /// descending to the ground after `duration`
    Land,
}

impl Phase {
    /// The name in `vehicles.csv`.
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Takeoff => "takeoff",
            Phase::Formation => "formation",
            Phase::Land => "land",
        }
    }
}

/// How close to its start a vehicle must be before the protocol starts (m, and m/s).
pub const TAKEOFF_TOLERANCE: f64 = 0.05;

/// How long a take-off or landing may take beyond its climb at `takeoff_speed` (s)
/// before the run gives up on it.
pub const PHASE_MARGIN: f64 = 30.0;

/// Below this height (m), with the descent's reference at the ground, a landing vehicle's
/// rotors are stopped.
const CUT_HEIGHT: f64 = 0.02;

/// A take-off or landing that does not end.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// the vehicle parameters cannot be flown (the graph file's checks make this rare)
    #[error("{0}")]
    Vehicle(#[from] VehicleError),
    /// a vehicle did not reach its start within the take-off's time
    #[error("take-off did not end: after {seconds:.1} s agent {agent} was still {distance:.3} m and {speed:.3} m/s from its start (more than {TAKEOFF_TOLERANCE} m / m/s); a slower takeoff_speed or different gains may fly it")]
    Takeoff {
        /// the slowest agent
        agent: usize,
        /// simulated seconds flown
        seconds: f64,
        /// its distance to its start
        distance: f64,
        /// its speed
        speed: f64,
    },
    /// the vehicles flown by a [`Remote`] failed (the message names the vehicle and step)
    #[error("{0}")]
    Remote(RemoteError),
    /// a vehicle's state stopped being finite
    #[error("vehicle {agent} diverged at t = {t:.3} s (a non-finite state): the parameters or the setpoint ask for more than the model can integrate at this dt; try [vehicle] substeps")]
    Diverged {
        /// the agent
        agent: usize,
        /// simulated time
        t: f64,
    },
}

/// Every agent's vehicle, index = agent id (0 = the leader).
#[derive(Debug, Clone)]
pub struct Fleet {
    /// the `[vehicle]` table
    pub spec: VehicleSpec,
    model: Quadrotor,
    control: Se3Control,
    /// the formation's dimension: 2 (x-y at `altitude`) or 3
    dim: usize,
    /// each vehicle's state at the current tick
    pub states: Vec<State>,
    /// the setpoint each vehicle's controller used at the current tick
    pub setpoints: Vec<Setpoint>,
    /// the rotor commands held over the current tick, as the controller gave them
    /// (before the motors' clip)
    pub eta_c: Vec<Vector4<f64>>,
    /// where each vehicle's protocol starts: `p_i(0)` (at `altitude` for `dim = 2`)
    start: Vec<Vector3<f64>>,
    /// the phase of the current tick
    pub phase: Phase,
    /// per vehicle, where its failsafe holds it (`[faults] dead_follower = "brake"` under
    /// `feedback = "measured"`: the point where its agent was given up)
    hold: Vec<Option<Vector3<f64>>>,
    /// the vehicles are flown elsewhere (see [`Remote`]); `None`: simulated here
    remote: Option<RemoteHandle>,
    /// ticks of the setpoint period under `[mavlink]` (1 without): a simulated fleet
    /// holds each setpoint that long, as the link would (the controller still runs every
    /// tick), and a setpoint carries the period's mean acceleration (`accel_window`)
    period: usize,
    /// formation ticks commanded so far
    commanded: u64,
    /// per vehicle, `sat(u_i)` of the last setpoint period (under `[mavlink]`): a setpoint
    /// sent at tens of hertz carries the period's mean acceleration, not one sample of a
    /// law that may switch sign every tick (a sample taken at a fixed phase of such
    /// chattering would feed the vehicle a steady bias)
    accel_window: Vec<std::collections::VecDeque<Vector3<f64>>>,
}

impl Fleet {
    /// The vehicles of `swarm`, `None` unless its model is `"quadrotor"`. Without
    /// take-off they start hovering at their initial states (level, rotors at hover speed);
    /// with it, on the ground below them, rotors stopped.
    pub fn from_swarm(swarm: &Swarm) -> Result<Option<Self>, FleetError> {
        let Some(spec) = &swarm.vehicle else {
            return Ok(None);
        };
        let model = Quadrotor::new(spec.params.clone())?;
        let control = Se3Control::new(&spec.params)?;
        let dim = swarm.dim;
        let lift = |x: &[f64]| -> Vector3<f64> {
            match spec.altitude {
                Some(h) => Vector3::new(x[0], x[1], h),
                None => Vector3::new(x[0], x[1], x[2]),
            }
        };
        let n = swarm.n();
        let mut start = Vec::with_capacity(n + 1);
        let mut states = Vec::with_capacity(n + 1);
        for i in 0..=n {
            let x = swarm.initial_state(i);
            let p = lift(&x[..dim]);
            let v = Vector3::from_fn(|r, _| if r < dim { x[dim + r] } else { 0.0 });
            start.push(p);
            states.push(if spec.takeoff_speed.is_some() {
                State::level(Vector3::new(p.x, p.y, 0.0), 0.0)
            } else {
                let mut s = State::level(p, spec.params.hover_rotor_speed());
                s.v = v;
                s
            });
        }
        let hold = Setpoint::full(Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        // the fastest family's setpoint rate (each vehicle's link streams at its own)
        let rate = [
            swarm.mavlink.as_ref().map(|m| m.setpoint_rate),
            swarm.crazyflie.as_ref().map(|c| c.setpoint_rate),
        ]
        .into_iter()
        .flatten()
        .reduce(f64::max);
        let period = rate.map_or(1, |r| ((1.0 / (r * swarm.dt)).round() as usize).max(1));
        Ok(Some(Self {
            spec: spec.clone(),
            model,
            control,
            dim,
            setpoints: vec![hold; n + 1],
            eta_c: vec![Vector4::zeros(); n + 1],
            hold: vec![None; n + 1],
            remote: None,
            period,
            commanded: 0,
            accel_window: vec![std::collections::VecDeque::new(); n + 1],
            states,
            start,
            phase: if spec.takeoff_speed.is_some() {
                Phase::Takeoff
            } else {
                Phase::Formation
            },
        }))
    }

    /// Flies these vehicles by `remote` instead of simulating them (before the take-off).
    /// The remote sends at its own rate: every tick's setpoint goes to it.
    pub fn set_remote(&mut self, remote: RemoteHandle) {
        self.remote = Some(remote);
    }

    /// The remote flying the vehicles, if they are flown elsewhere.
    pub fn remote(&self) -> Option<&RemoteHandle> {
        self.remote.as_ref()
    }

    /// Each vehicle's flight events (index = agent id): a remote's sequence, none for
    /// simulated vehicles.
    pub fn events(&self) -> Vec<Vec<VehicleEvent>> {
        match &self.remote {
            Some(r) => r.with(|r| r.events()),
            None => vec![Vec::new(); self.states.len()],
        }
    }

    /// The vehicle model, for its parameters and its ground.
    pub fn model(&self) -> &Quadrotor {
        &self.model
    }

    /// The setpoint of agent `i`'s vehicle at a formation tick: its agent's reference
    /// `x_i(k)` and the applied input `sat(u_i(k))` under the `feedback` mode.
    pub fn setpoint<const D: usize, const N: usize>(
        &self,
        x: &SVector<f64, N>,
        applied: &SVector<f64, D>,
    ) -> Setpoint {
        let d = self.dim;
        let a = Vector3::from_fn(|r, _| if r < d { applied[r] } else { 0.0 });
        let mut sp = Setpoint::full(Vector3::zeros(), Vector3::zeros(), a);
        for r in 0..3 {
            let (p, v) = match (r < d, self.spec.feedback) {
                // the formation's axes: the agent's reference, or the acceleration alone
                (true, Feedback::Reference) => (Some(x[r]), Some(x[d + r])),
                (true, Feedback::Measured) => (None, None),
                // dim = 2: the held height, with full gains
                (false, _) => (self.spec.altitude, Some(0.0)),
            };
            sp.p[r] = p;
            sp.v[r] = v;
        }
        sp
    }

    /// Formation tick: every vehicle's setpoint from its agent's `x_i(k)` and
    /// `sat(u_i(k))` (or, between two setpoints of a MAVLink rate, the one it has), and
    /// the rotor command its controller gives for it.
    pub fn command<const D: usize, const N: usize>(
        &mut self,
        x: &[SVector<f64, N>],
        applied: &[SVector<f64, D>],
    ) {
        self.phase = Phase::Formation;
        // a remote fleet gets every tick's setpoint and sends at its own rate
        let fresh = self.remote.is_some() || self.commanded.is_multiple_of(self.period as u64);
        self.commanded += 1;
        let period = self.period;
        for i in 0..self.states.len() {
            let mut sp = self.setpoint(&x[i], &applied[i]);
            if period > 1 {
                let w = &mut self.accel_window[i];
                if w.len() == period {
                    w.pop_front();
                }
                w.push_back(sp.a);
                sp.a = w.iter().sum::<Vector3<f64>>() / w.len() as f64;
            }
            let sp = match self.hold[i] {
                Some(p) => Setpoint::full(p, Vector3::zeros(), Vector3::zeros()),
                None if fresh => sp,
                None => self.setpoints[i],
            };
            self.set(i, sp);
        }
    }

    /// Agent `i` is given up (`on`) or back. Under `feedback = "reference"` nothing
    /// changes here: the plant brakes the agent's reference, and the vehicle tracking it
    /// comes to hover where it stops. Under `"measured"` the setpoint has no position to
    /// hold, and a braking acceleration computed from the vehicle's own velocity would
    /// chatter through its lag; so the vehicle does what an autopilot's failsafe does: it
    /// holds the position where it was when its agent was given up, and hovers there.
    /// A remote vehicle holds in either mode: a real vehicle is not left tracking a
    /// reference it cannot see the end of.
    pub fn failsafe(&mut self, i: usize, on: bool) {
        if self.spec.feedback != Feedback::Measured && self.remote.is_none() {
            return;
        }
        match (on, self.hold[i]) {
            (true, None) => self.hold[i] = Some(self.states[i].p),
            (false, Some(_)) => self.hold[i] = None,
            _ => {}
        }
    }

    /// Agent `i`'s vehicle is to track `sp` this tick.
    fn set(&mut self, i: usize, sp: Setpoint) {
        self.setpoints[i] = sp;
        if self.remote.is_some() {
            return;
        }
        self.eta_c[i] = self.control.update(&self.states[i], &sp).eta_c;
    }

    /// Every vehicle over `dt`, its rotor command held; an error when one diverges (`t`
    /// names the tick for the message).
    /// A remote fleet hands the setpoints on instead and reads the newest telemetry.
    pub fn step(&mut self, dt: f64, t: f64) -> Result<(), FleetError> {
        if let Some(r) = &self.remote {
            let hold: Vec<bool> = self.hold.iter().map(Option::is_some).collect();
            let (sps, states) = (&self.setpoints, &mut self.states);
            return r
                .with(|r| r.fly(t, sps, &hold, states))
                .map_err(FleetError::Remote);
        }
        let substeps = self.spec.substeps;
        for (i, s) in self.states.iter_mut().enumerate() {
            *s = self.model.step(s, &self.eta_c[i], dt, substeps);
            if !s.is_finite() {
                return Err(FleetError::Diverged { agent: i, t });
            }
        }
        Ok(())
    }

    /// `feedback = "measured"`: the agents' states become their vehicles' true `p`, `v`
    /// on the formation's axes (as motion capture would report them).
    pub fn measure<const N: usize>(&self, x: &mut [SVector<f64, N>]) {
        if self.spec.feedback != Feedback::Measured {
            return;
        }
        let d = self.dim;
        for (xi, s) in x.iter_mut().zip(&self.states) {
            for r in 0..d {
                xi[r] = s.p[r];
                xi[d + r] = s.v[r];
            }
        }
    }

    /// Whether any rotor command of the current tick lies outside the rotor range (the
    /// motors clip it): agent `i`'s vehicle asks for more than it has.
    pub fn rotor_saturated(&self, i: usize) -> bool {
        if self.remote.is_some() {
            // a remote vehicle's rotors are its autopilot's: not seen here
            return false;
        }
        let p = self.model.params();
        self.eta_c[i]
            .iter()
            .any(|e| *e > p.rotor_speed_max || *e < p.rotor_speed_min)
    }

    /// Flies the take-off before the protocol's `t = 0`: each vehicle climbs from the
    /// ground along a straight position reference at `takeoff_speed` to its start, and the
    /// take-off ends at the first tick at which every vehicle is within
    /// [`TAKEOFF_TOLERANCE`] of its start, in position and in speed. `each` sees every
    /// take-off tick (its index from 0) before it is flown. Returns the ticks flown; 0
    /// without a take-off.
    pub fn take_off(&mut self, dt: f64, each: impl FnMut(u64, &Fleet)) -> Result<u64, FleetError> {
        let end = self.fly_leg(
            Phase::Takeoff,
            dt,
            each,
            |r, k, start, states, sps| r.take_off(k, start, states, sps),
            |f, speed| {
                let ground: Vec<Vector3<f64>> = f
                    .start
                    .iter()
                    .map(|p| Vector3::new(p.x, p.y, 0.0))
                    .collect();
                let climb = f.start.iter().map(|p| p.z).fold(0.0, f64::max) / speed;
                Leg {
                    seconds: climb,
                    // the vehicles' clock: the protocol's, whose t = 0 is the climb's end
                    clock_zero: climb,
                    ended: Fleet::at_start,
                    reference: move |f: &mut Fleet, t: f64| {
                        for (i, g) in ground.iter().enumerate() {
                            let h = f.start[i].z;
                            let z = (speed * t).min(h);
                            let vz = if speed * t < h { speed } else { 0.0 };
                            let sp = Setpoint::full(
                                g + Vector3::new(0.0, 0.0, z),
                                Vector3::new(0.0, 0.0, vz),
                                Vector3::zeros(),
                            );
                            f.set(i, sp);
                        }
                    },
                }
            },
        )?;
        match end {
            LegEnd::At(k) => Ok(k),
            LegEnd::Timeout { limit } => {
                let (agent, distance, speed) = self.furthest_from_start();
                Err(FleetError::Takeoff {
                    agent,
                    seconds: limit as f64 * dt,
                    distance,
                    speed,
                })
            }
        }
    }

    /// Whether every vehicle is within the take-off's tolerance of its start.
    fn at_start(&self) -> bool {
        let (_, d, v) = self.furthest_from_start();
        d <= TAKEOFF_TOLERANCE && v <= TAKEOFF_TOLERANCE
    }

    /// The vehicle furthest from its start (agent, distance, speed).
    fn furthest_from_start(&self) -> (usize, f64, f64) {
        let mut worst: (usize, f64, f64) = (0, 0.0, 0.0);
        for (i, (s, p)) in self.states.iter().zip(&self.start).enumerate() {
            let (d, v) = ((s.p - p).norm(), s.v.norm());
            if d.max(v) > worst.1.max(worst.2) {
                worst = (i, d, v);
            }
        }
        worst
    }

    /// Flies the landing after the protocol's last tick: each vehicle descends from where
    /// it is, straight down at `takeoff_speed`, and its rotors are stopped once the
    /// reference has reached the ground and the vehicle is within a few centimetres of
    /// it; the landing ends when every vehicle is on the ground with its rotors slower
    /// than a tenth of hover. `each` sees every landing tick (from 0) before it is
    /// flown. Returns the ticks flown; 0 without a take-off (the vehicles then hover on).
    pub fn land(&mut self, dt: f64, each: impl FnMut(u64, &Fleet)) -> Result<u64, FleetError> {
        let end = self.fly_leg(
            Phase::Land,
            dt,
            each,
            |r, k, _, states, sps| r.land(k, states, sps),
            |f, speed| {
                let top: Vec<Vector3<f64>> = f.states.iter().map(|s| s.p).collect();
                let descent = top.iter().map(|p| p.z).fold(0.0, f64::max) / speed;
                let idle = 0.1 * f.model.params().hover_rotor_speed();
                Leg {
                    seconds: descent,
                    clock_zero: 0.0,
                    ended: move |f: &Fleet| {
                        f.states
                            .iter()
                            .all(|s| f.model.on_ground(s) && s.eta.amax() < idle)
                    },
                    reference: move |f: &mut Fleet, t: f64| {
                        for (i, p) in top.iter().enumerate() {
                            let z = (p.z - speed * t).max(0.0);
                            let vz = if z > 0.0 { -speed } else { 0.0 };
                            let sp = Setpoint::full(
                                Vector3::new(p.x, p.y, z),
                                Vector3::new(0.0, 0.0, vz),
                                Vector3::zeros(),
                            );
                            f.set(i, sp);
                            if z == 0.0 && f.states[i].p.z <= CUT_HEIGHT {
                                f.eta_c[i] = Vector4::zeros();
                            }
                        }
                    },
                }
            },
        )?;
        match end {
            LegEnd::At(k) => Ok(k),
            // the run is over; a vehicle that did not settle is reported by its rows
            LegEnd::Timeout { limit } => Ok(limit + 1),
        }
    }

    /// The one loop of a take-off and a landing (`phase`). Remote vehicles fly their own
    /// sequence, one `remote` call a tick, until it reports them done. The plant's own fly
    /// the [`Leg`] that `plan` makes of the fleet as the leg begins and of `takeoff_speed`
    /// (none: no leg, 0 ticks): at each tick from 0 the leg ends if its end test holds;
    /// else every vehicle is given the reference of the tick's time, `each` sees the tick
    /// and the vehicles fly it. A leg still flying after its reference's time and
    /// [`PHASE_MARGIN`] is [`LegEnd::Timeout`]: what that means is the caller's.
    fn fly_leg<R, E>(
        &mut self,
        phase: Phase,
        dt: f64,
        mut each: impl FnMut(u64, &Fleet),
        mut remote: impl FnMut(
            &mut dyn Remote,
            u64,
            &[Vector3<f64>],
            &mut [State],
            &mut [Setpoint],
        ) -> Result<bool, RemoteError>,
        plan: impl FnOnce(&Fleet, f64) -> Leg<R, E>,
    ) -> Result<LegEnd, FleetError>
    where
        R: FnMut(&mut Fleet, f64),
        E: Fn(&Fleet) -> bool,
    {
        self.phase = phase;
        if let Some(r) = self.remote.clone() {
            for k in 0.. {
                let (start, states, sps) = (&self.start, &mut self.states, &mut self.setpoints);
                let done = r
                    .with(|r| remote(r, k, start, states, sps))
                    .map_err(FleetError::Remote)?;
                if done {
                    return Ok(LegEnd::At(k));
                }
                each(k, self);
            }
        }
        let Some(speed) = self.spec.takeoff_speed else {
            return Ok(LegEnd::At(0));
        };
        let mut leg = plan(self, speed);
        let limit = ((leg.seconds + PHASE_MARGIN) / dt).ceil() as u64;
        for k in 0..=limit {
            let t = k as f64 * dt;
            if (leg.ended)(self) {
                return Ok(LegEnd::At(k));
            }
            (leg.reference)(self, t);
            each(k, self);
            self.step(dt, t - leg.clock_zero)?;
        }
        Ok(LegEnd::Timeout { limit })
    }
}

/// What a take-off and a landing differ in, for [`Fleet::fly_leg`]: made as the leg
/// begins, from the fleet then and `takeoff_speed`.
struct Leg<R, E> {
    /// how long the reference takes to reach its end, s
    seconds: f64,
    /// the leg time (from its tick 0) at which the time [`Fleet::step`] is given (the one
    /// a diverging vehicle is reported at) is 0
    clock_zero: f64,
    /// the end test, before each tick is flown
    ended: E,
    /// every vehicle's setpoint at leg time `t`
    reference: R,
}

/// How [`Fleet::fly_leg`] ended.
enum LegEnd {
    /// at this tick (the ticks flown), the remote done or the end test holding
    At(u64),
    /// still flying after the leg's last tick
    Timeout {
        /// that last tick
        limit: u64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector4 as V4};

    fn swarm(extra: &str) -> Swarm {
        swarm_at(0.002, 1.0, extra)
    }

    /// A one-follower quadrotor swarm at tick `dt`, flying at `altitude`.
    fn swarm_at(dt: f64, altitude: f64, extra: &str) -> Swarm {
        let text = format!(
            "name = \"q\"\nprotocol = \"adaptive\"\nmodel = \"quadrotor\"\ndim = 2\nepsilon = 0.01\ndt = {dt}\nduration = 1.0\n[vehicle]\naltitude = {altitude}\n{extra}\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n[followers]\ninput_bound = 3.0\n[[follower]]\nid = 1\np = [1.0, 0.5]\n[graph]\nedges = [\"0 -> 1\"]\n"
        );
        Swarm::parse(&text, std::path::Path::new("q.toml")).unwrap()
    }

    #[test]
    fn vehicles_start_hovering_at_their_agents_states_at_the_held_altitude() {
        let f = Fleet::from_swarm(&swarm("")).unwrap().unwrap();
        assert_eq!(f.states[1].p, Vector3::new(1.0, 0.5, 1.0));
        let hover = f.spec.params.hover_rotor_speed();
        assert_eq!(f.states[1].eta, V4::repeat(hover));
        assert_eq!(f.phase, Phase::Formation);
    }

    /// The same two agents flown by MAVLink vehicles at 50 Hz (a period of 10 ticks).
    fn mavlink_swarm() -> Swarm {
        let text = "name = \"q\"\nprotocol = \"adaptive\"\nmodel = \"quadrotor\"\nmode = \"realtime\"\ndim = 2\nepsilon = 0.01\ndt = 0.002\nduration = 1.0\n[vehicle]\naltitude = 1.0\ntakeoff_speed = 0.3\n[mavlink]\nsetpoint_rate = 50\nfence = { min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 3.0] }\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nvehicle = { mavlink = \"udpin:0.0.0.0:14540\", autopilot = \"px4\" }\n[followers]\ninput_bound = 3.0\n[[follower]]\nid = 1\np = [1.0, 0.5]\nvehicle = { mavlink = \"udpin:0.0.0.0:14541\", autopilot = \"px4\" }\n[graph]\nedges = [\"0 -> 1\"]\n";
        Swarm::parse(text, std::path::Path::new("q.toml")).unwrap()
    }

    #[test]
    fn a_mavlink_rate_holds_each_setpoint_a_period_with_the_periods_mean_acceleration() {
        let mut f = Fleet::from_swarm(&mavlink_swarm()).unwrap().unwrap();
        let x: Vec<nalgebra::Vector4<f64>> = (0..2)
            .map(|_| nalgebra::Vector4::new(0.3, -0.2, 0.1, 0.4))
            .collect();
        // a law that switches sign every tick: +1, -1, +1, ...
        let mut firsts = Vec::new();
        for k in 0..30 {
            let u = if k % 2 == 0 { 1.0 } else { -1.0 };
            f.command(&x, &[Vector2::new(u, 0.0), Vector2::new(u, 0.0)]);
            firsts.push(f.setpoints[1].a.x);
        }
        // tick 0: the mean of one sample; held for ticks 1-9; tick 10: the mean of ten
        // samples, five of each sign (a sample at the period's fixed phase would be +1)
        assert_eq!(firsts[0], 1.0);
        assert!(firsts[1..10].iter().all(|a| *a == 1.0), "{firsts:?}");
        assert!(
            firsts[10].abs() < 1e-12 && firsts[20].abs() < 1e-12,
            "{firsts:?}"
        );
        assert!(
            firsts[11..20].iter().all(|a| *a == firsts[10]),
            "{firsts:?}"
        );
    }

    #[test]
    fn the_reference_setpoint_is_the_agents_state_and_input_and_the_held_height() {
        let f = Fleet::from_swarm(&swarm("")).unwrap().unwrap();
        let x = nalgebra::Vector4::new(0.3, -0.2, 0.1, 0.4);
        let sp = f.setpoint(&x, &Vector2::new(0.5, -1.0));
        assert_eq!(sp.p, [Some(0.3), Some(-0.2), Some(1.0)]);
        assert_eq!(sp.v, [Some(0.1), Some(0.4), Some(0.0)]);
        assert_eq!(sp.a, Vector3::new(0.5, -1.0, 0.0));
    }

    #[test]
    fn the_measured_setpoint_is_the_acceleration_alone_on_the_formations_axes() {
        let f = Fleet::from_swarm(&swarm("feedback = \"measured\""))
            .unwrap()
            .unwrap();
        let x = nalgebra::Vector4::new(0.3, -0.2, 0.1, 0.4);
        let sp = f.setpoint(&x, &Vector2::new(0.5, -1.0));
        assert_eq!(sp.p, [None, None, Some(1.0)]);
        assert_eq!(sp.v, [None, None, Some(0.0)]);
        let mut xs = vec![nalgebra::Vector4::zeros(); 2];
        f.measure(&mut xs);
        assert_eq!(xs[1], nalgebra::Vector4::new(1.0, 0.5, 0.0, 0.0));
    }

    #[test]
    fn a_given_up_vehicle_under_measured_feedback_holds_where_it_was() {
        let mut f = Fleet::from_swarm(&swarm("feedback = \"measured\""))
            .unwrap()
            .unwrap();
        let xs = vec![nalgebra::Vector4::zeros(); 2];
        let us = vec![Vector2::new(3.0, 3.0); 2];
        f.failsafe(1, true);
        for _ in 0..3000 {
            f.command(&xs, &us);
            f.step(0.002, 0.0).unwrap();
        }
        // agent 0 flew its acceleration away; agent 1 hovers where it was given up
        assert!((f.states[1].p - Vector3::new(1.0, 0.5, 1.0)).norm() < 1e-3);
        assert!(f.states[0].p.x > 10.0);
        f.failsafe(1, false);
        f.command(&xs, &us);
        assert_eq!(f.setpoints[1].p[0], None);
    }

    #[test]
    fn take_off_climbs_to_the_start_and_landing_stops_the_rotors_on_the_ground() {
        let mut f = Fleet::from_swarm(&swarm("takeoff_speed = 0.5"))
            .unwrap()
            .unwrap();
        assert_eq!(f.states[1].p.z, 0.0);
        let mut seen = 0;
        let ticks = f.take_off(0.002, |_, _| seen += 1).unwrap();
        assert_eq!(seen, ticks);
        // at least the climb, 1 m at 0.5 m/s
        assert!(ticks as f64 * 0.002 >= 2.0, "{ticks}");
        for s in &f.states {
            assert!((s.p - Vector3::new(s.p.x, s.p.y, 1.0)).norm() <= TAKEOFF_TOLERANCE);
        }
        assert!((f.states[1].p.xy() - nalgebra::Vector2::new(1.0, 0.5)).norm() < 0.05);
        let landed = f.land(0.002, |_, _| {}).unwrap();
        assert!(landed as f64 * 0.002 >= 2.0);
        for s in &f.states {
            assert_eq!(s.p.z, 0.0);
            assert!(s.eta.amax() < 0.1 * f.spec.params.hover_rotor_speed());
        }
    }

    #[test]
    fn a_gentle_take_off_to_0_3_m_follows_its_climb_from_the_ground() {
        // 0.1 m/s at 1 ms ticks: 0.1 mm a tick, well inside the ground's contact height
        let mut f = Fleet::from_swarm(&swarm_at(0.001, 0.3, "takeoff_speed = 0.1"))
            .unwrap()
            .unwrap();
        let mut worst = 0.0f64;
        let ticks = f
            .take_off(0.001, |k, f| {
                let reference = (0.1 * k as f64 * 0.001).min(0.3);
                for s in &f.states {
                    worst = worst.max((s.p.z - reference).abs());
                }
            })
            .unwrap();
        // the climb, 3 s, and not much more
        assert!((3000..4000).contains(&ticks), "{ticks} ticks");
        // behind by the rotors' spin-up from rest (72 ms lag) at most; the ground's old
        // hold kept the vehicles down, and the take-off did not end
        assert!(worst < 0.04, "a vehicle was {worst} m off its climb");
    }
}
