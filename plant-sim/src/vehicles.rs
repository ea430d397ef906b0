//! The vehicles' part of the run directory: `vehicles.csv` (each vehicle's state and the
//! setpoint its controller used, per recorded tick, through take-off, formation and
//! landing) and the `vehicles` section of `summary.json` (how well each vehicle tracked
//! its reference, and how far it flew from the ideal double-integrator run of the same
//! file). The loop that steps the plant runs that ideal beside the flight
//! ([`crate::reference::Ideal`]) and hands its states in tick by tick: this module only
//! writes.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, Write as _};
use std::path::Path;

use nalgebra::{SVector, Vector3};
use topology::Swarm;

use crate::fleet::{Fleet, FleetError};
use crate::separation::Separation;
use crate::summary::{VehicleSummary, VehiclesReport};

/// `vehicles.csv`'s header: the contract scripts and readers rely on.
pub const HEADER: &str = "t,agent,phase,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,eta1,eta2,eta3,eta4,ref_px,ref_py,ref_pz,ref_vx,ref_vy,ref_vz,ref_ax,ref_ay,ref_az";

/// A take-off, a landing or their rows that could not be done.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    /// the vehicles could not fly it
    #[error(transparent)]
    Fleet(#[from] FleetError),
    /// `vehicles.csv` could not be written
    #[error("cannot write vehicles.csv: {0}")]
    Io(#[from] io::Error),
}

/// Per vehicle, what the summary reports of the protocol's run.
#[derive(Debug, Clone, Copy, Default)]
struct Book {
    tracking_max: f64,
    tracking_sq: f64,
    deviation_max: f64,
    max_tilt: f64,
    rotor_saturated: u64,
}

/// Writes `vehicles.csv` and keeps the vehicles' book. `D` and `N` are the formation's
/// (of the ideal states [`tick`](Self::tick) is given).
pub struct VehicleRecord<const D: usize, const N: usize> {
    csv: File,
    line: String,
    /// decimals of the times written
    dec: usize,
    dt: f64,
    record_every: u64,
    last_tick: u64,
    altitude: Option<f64>,
    books: Vec<Book>,
    /// formation ticks folded in
    ticks: u64,
    takeoff_ticks: u64,
    landing_ticks: u64,
}

impl<const D: usize, const N: usize> VehicleRecord<D, N> {
    /// `dir/vehicles.csv` with its header, when `swarm` flies quadrotors.
    pub fn create(dir: &Path, swarm: &Swarm) -> io::Result<Option<Self>> {
        let Some(spec) = &swarm.vehicle else {
            return Ok(None);
        };
        let mut csv = File::create(dir.join("vehicles.csv"))?;
        csv.write_all(HEADER.as_bytes())?;
        csv.write_all(b"\n")?;
        Ok(Some(Self {
            csv,
            line: String::with_capacity(512),
            dec: topology::dt_decimals(swarm.dt),
            dt: swarm.dt,
            record_every: swarm.record_every,
            last_tick: swarm.ticks(),
            altitude: spec.altitude,
            books: vec![Book::default(); swarm.n() + 1],
            ticks: 0,
            takeoff_ticks: 0,
            landing_ticks: 0,
        }))
    }

    /// Appends every vehicle's row at time `t`.
    fn rows(&mut self, t: f64, fleet: &Fleet) -> io::Result<()> {
        self.line.clear();
        let dec = self.dec;
        let phase = fleet.phase.as_str();
        for (i, (s, sp)) in fleet.states.iter().zip(&fleet.setpoints).enumerate() {
            // t to dt's decimals; every number in its shortest form that reads back exactly
            write!(self.line, "{t:.dec$},{i},{phase}").ok();
            let numbers =
                s.p.iter()
                    .chain(s.v.iter())
                    .chain(s.q.iter())
                    .chain(s.w.iter())
                    .chain(s.eta.iter());
            for x in numbers {
                write!(self.line, ",{x}").ok();
            }
            for x in sp.p.iter().chain(sp.v.iter()) {
                match x {
                    Some(x) => write!(self.line, ",{x}").ok(),
                    None => write!(self.line, ",").ok(),
                };
            }
            for x in sp.a.iter() {
                write!(self.line, ",{x}").ok();
            }
            self.line.push('\n');
        }
        self.csv.write_all(self.line.as_bytes())
    }

    /// Flies the take-off (before tick 0) and writes its rows, at negative times: the
    /// protocol's `t = 0` is when it ends.
    ///
    /// Every tick of it goes into `sep`, at the same times.
    pub fn take_off(&mut self, fleet: &mut Fleet, sep: &mut Separation) -> Result<(), FlightError> {
        let mut kept: Vec<(u64, Fleet)> = Vec::new();
        let mut seen: Vec<(u64, Vec<[f64; 3]>)> = Vec::new();
        let every = self.record_every;
        let ticks = fleet.take_off(self.dt, |j, f| {
            seen.push((j, positions(f)));
            if j.is_multiple_of(every) {
                kept.push((j, f.clone()));
            }
        })?;
        // the climb's length is known only at its end: its times count back from there
        for (j, p) in &seen {
            sep.observe(-((ticks - j) as f64) * self.dt, p);
        }
        for (j, f) in &kept {
            let t = -((ticks - j) as f64) * self.dt;
            self.rows(t, f)?;
        }
        self.takeoff_ticks = ticks;
        Ok(())
    }

    /// Folds formation tick `k` in (tracking error, deviation from `ideal`, the ideal
    /// run's states `x_i(k)` at the same tick, tilt, rotor saturation) and writes its rows
    /// when it is a recorded tick.
    pub fn tick(&mut self, k: u64, fleet: &Fleet, ideal: &[SVector<f64, N>]) -> io::Result<()> {
        for (i, (s, sp)) in fleet.states.iter().zip(&fleet.setpoints).enumerate() {
            let b = &mut self.books[i];
            let mut e2: f64 = 0.0;
            for r in 0..3 {
                if let Some(p) = sp.p[r] {
                    e2 += (s.p[r] - p).powi(2);
                }
            }
            b.tracking_max = b.tracking_max.max(e2.sqrt());
            b.tracking_sq += e2;
            let x = &ideal[i];
            let ideal_p = Vector3::from_fn(|r, _| {
                if r < D {
                    x[r]
                } else {
                    self.altitude.unwrap_or(0.0)
                }
            });
            b.deviation_max = b.deviation_max.max((s.p - ideal_p).norm());
            b.max_tilt = b.max_tilt.max(s.tilt_deg());
            if fleet.rotor_saturated(i) {
                b.rotor_saturated += 1;
            }
        }
        self.ticks += 1;
        if k.is_multiple_of(self.record_every) || k == self.last_tick {
            self.rows(k as f64 * self.dt, fleet)?;
        }
        Ok(())
    }

    /// Flies the landing (after the last tick) and writes its rows, from `t = duration` on.
    ///
    /// Every tick of it goes into `sep`.
    pub fn land(&mut self, fleet: &mut Fleet, sep: &mut Separation) -> Result<(), FlightError> {
        let mut kept: Vec<(u64, Fleet)> = Vec::new();
        let every = self.record_every;
        let (end, dt) = (self.last_tick, self.dt);
        let ticks = fleet.land(self.dt, |j, f| {
            sep.observe((end + j) as f64 * dt, &positions(f));
            if j.is_multiple_of(every) {
                kept.push((j, f.clone()));
            }
        })?;
        for (j, f) in &kept {
            self.rows((end + j) as f64 * self.dt, f)?;
        }
        self.landing_ticks = ticks;
        Ok(())
    }

    /// The `vehicles` section of the summary.
    pub fn report(&mut self, fleet: &Fleet) -> io::Result<VehiclesReport> {
        self.csv.flush()?;
        let spec = &fleet.spec;
        let n = self.ticks.max(1) as f64;
        let mut events = fleet.events();
        Ok(VehiclesReport {
            params: spec.params_name.clone(),
            overridden: spec.overridden.clone(),
            feedback: spec.feedback.to_string(),
            substeps: spec.substeps,
            altitude: spec.altitude,
            takeoff_speed: spec.takeoff_speed,
            takeoff_seconds: self.takeoff_ticks as f64 * self.dt,
            landing_seconds: self.landing_ticks as f64 * self.dt,
            per_agent: self
                .books
                .iter()
                .enumerate()
                .map(|(agent, b)| VehicleSummary {
                    agent,
                    tracking_error_max: b.tracking_max,
                    tracking_error_rms: (b.tracking_sq / n).sqrt(),
                    deviation_from_ideal_max: b.deviation_max,
                    max_tilt_deg: b.max_tilt,
                    rotor_saturated_ticks: b.rotor_saturated,
                    events: events
                        .get_mut(agent)
                        .map(std::mem::take)
                        .unwrap_or_default(),
                })
                .collect(),
        })
    }
}

/// Every vehicle's position, index = agent id, for the separation book.
pub fn positions(fleet: &Fleet) -> Vec<[f64; 3]> {
    fleet.states.iter().map(|s| [s.p.x, s.p.y, s.p.z]).collect()
}
