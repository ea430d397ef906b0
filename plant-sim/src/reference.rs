//! The single-process reference run: the same laws, plant and order of evaluation as the
//! swarm of processes (docs/spec.md "Discrete time"), with no IPC. Every other mode is checked
//! and benchmarked against it.

use std::path::Path;
use std::time::Instant;

use agent::{DelayLine, Follower, Neighbour};
use leader::Profile;
use nalgebra::SVector;
use topology::Swarm;

use topology::math::dynamics::split_pv;
use topology::math::noise::measured;
use topology::{Mode, Model};

use crate::plant::{Plant, Sensors};
use crate::record::{Recorder, RunFacts, TickState};
use crate::summary::Summary;

/// Why a run could not be completed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The swarm's Riccati equation has no usable solution.
    #[error("{0}")]
    Riccati(#[from] topology::math::riccati::RiccatiError),
    /// A vehicle could not be flown (a take-off that does not end, a diverging state).
    #[error("{0}")]
    Fleet(#[from] crate::fleet::FleetError),
    /// The vehicles' take-off or landing could not be flown or written.
    #[error("{0}")]
    Flight(#[from] crate::vehicles::FlightError),
    /// The run directory could not be written.
    #[error("cannot write the run directory {path} (give --out a folder you can write, on a disk with room)")]
    Io {
        /// the directory
        path: String,
        /// the OS error
        source: std::io::Error,
    },
}

/// Runs the whole swarm in this process and writes the run directory `out`.
pub fn run_in_process(swarm: &Swarm, out: &Path) -> Result<Summary, RunError> {
    topology::with_dims!(swarm.model, swarm.dim, |D, N| run::<D, N>(swarm, out))
}

/// The whole swarm in one process, a tick at a time: [`compute`](Self::compute) does
/// steps 1 and 2 of tick `k` (every message out, every input computed and saturated,
/// the vehicles commanded), [`advance`](Self::advance) step 3 (the plant steps). The
/// in-process run is this and a recorder; the plant of a quadrotor swarm runs one beside
/// its flight as the ideal double integrator its vehicles are compared with ([`Ideal`]).
pub struct InProcess<const D: usize, const N: usize> {
    /// the agents' states and the vehicles
    pub plant: Plant<D, N>,
    /// tick `k`'s commands, inputs and internal states, after [`compute`](Self::compute)
    pub ts: TickState<D>,
    followers: Vec<Follower<D, N>>,
    profile: Profile<D>,
    parents: Vec<Vec<usize>>,
    msgs: Vec<Neighbour<N>>,
    inbox: Vec<Neighbour<N>>,
    delayed: Vec<Neighbour<N>>,
    lines: Vec<DelayLine<N>>,
    /// what each agent measures of its own state this tick (docs/spec.md "Beyond the paper")
    seen: Vec<SVector<f64, N>>,
    dist: topology::Disturbance,
    dt: f64,
    /// what the agents sense of each other, with `[safety] sensing_radius`
    sensors: Option<Sensors>,
}

impl<const D: usize, const N: usize> InProcess<D, N> {
    /// The swarm at its initial states (its vehicles too; they take off in
    /// [`run`]).
    pub fn new(swarm: &Swarm) -> Result<Self, RunError> {
        let p = topology::analysis::riccati_p(swarm, swarm.epsilon)?;
        let n = swarm.n();
        let plant = Plant::<D, N>::from_swarm(swarm)?;
        let gamma = swarm.leader.gamma;
        let dist = swarm.disturbance;
        Ok(Self {
            ts: TickState::<D>::new(swarm),
            followers: (1..=n)
                .map(|i| Follower::from_swarm(swarm, i, &p))
                .collect(),
            profile: Profile::<D>::new(&swarm.leader.input, gamma, &swarm.leader.p),
            parents: (0..=n).map(|i| swarm.graph.in_neighbours(i)).collect(),
            msgs: vec![
                Neighbour {
                    id: 0,
                    xbar: SVector::<f64, N>::zeros(),
                    gamma
                };
                n + 1
            ],
            inbox: Vec::with_capacity(n + 1),
            delayed: Vec::with_capacity(n + 1),
            lines: (0..=n).map(|_| DelayLine::new(dist.link_delay)).collect(),
            seen: plant.x.clone(),
            plant,
            dist,
            dt: swarm.dt,
            sensors: Sensors::of(swarm),
        })
    }

    /// Steps 1 and 2 of tick `k`: every agent publishes, every agent computes its input
    /// from tick-k values, the inputs are saturated and the vehicles commanded.
    pub fn compute(&mut self, k: u64) {
        let t = k as f64 * self.dt;
        let dist = self.dist;
        for (i, x) in self.seen.iter_mut().enumerate() {
            *x = measured::<D, N>(&self.plant.x[i], dist.position_noise, dist.seed, i, k);
        }
        // 1. everyone publishes xbar_i(k), gamma_i(k); the leader x_0(k) and gamma
        self.msgs[0].xbar = self.seen[0];
        for f in &mut self.followers {
            f.frame_at(k);
            self.msgs[f.id] = Neighbour {
                id: f.id,
                xbar: f.xbar(&self.seen[f.id]),
                gamma: f.gamma_hat(),
            };
        }
        // 2. every agent computes its input from tick-k values (tick k - d of the
        // neighbours under a link delay; at compute ticks only, under a control period)
        let (p0, v0) = split_pv::<D, N>(&self.seen[0]);
        self.ts.commanded[0] = self.profile.input(t, &p0, &v0);
        let sensed = match &mut self.sensors {
            Some(s) => s.sense::<D, N>(&self.plant.x),
            None => &[],
        };
        for f in self.followers.iter_mut() {
            let i = f.id;
            self.inbox.clear();
            self.inbox
                .extend(self.parents[i].iter().map(|&j| self.msgs[j]));
            let used = if self.lines[i].is_active() {
                for m in &self.inbox {
                    self.lines[i].push(k, *m);
                }
                self.lines[i].at(k, &self.parents[i], &mut self.delayed);
                &self.delayed
            } else {
                &self.inbox
            };
            self.ts.gamma_hat[i] = f.gamma_hat();
            self.ts.alpha[i] = f.alpha();
            let near = sensed.get(i).map_or(&[][..], |s| s.vehicles());
            self.ts.commanded[i] = f.tick(k, &self.seen[i], used, near, self.dt);
            self.ts.safety[i] = f.safety_bits();
        }
        self.ts.saturate(&self.plant);
        self.plant.command(&self.ts.applied);
    }

    /// Step 3 of tick `k` (4., the followers' internal states, advanced in
    /// [`compute`](Self::compute)): the plant steps to `k + 1`.
    pub fn advance(&mut self, k: u64) -> Result<(), RunError> {
        let t = k as f64 * self.dt;
        Ok(self.plant.step(&self.ts.applied, self.dt, t)?)
    }
}

/// The double-integrator run of the same file beside a quadrotor flight: the ideal that
/// `vehicles.csv`'s book measures each vehicle's deviation from. The loops that step the
/// plant own it beside their recorder and hand the recorder its states tick by tick, so
/// that the record only writes and never runs a simulation of its own.
pub struct Ideal<const D: usize, const N: usize> {
    run: InProcess<D, N>,
    /// the flight's last tick: the ideal steps no further
    last_tick: u64,
}

impl<const D: usize, const N: usize> Ideal<D, N> {
    /// The ideal run of `swarm` at its initial states, when `swarm` flies quadrotors
    /// (None otherwise: nothing to compare with): the same file as double integrators
    /// without vehicles.
    pub fn of(swarm: &Swarm) -> Result<Option<Self>, RunError> {
        if swarm.vehicle.is_none() {
            return Ok(None);
        }
        let mut ideal_swarm = swarm.clone();
        ideal_swarm.model = Model::DoubleIntegrator;
        ideal_swarm.vehicle = None;
        Ok(Some(Self {
            run: InProcess::new(&ideal_swarm)?,
            last_tick: swarm.ticks(),
        }))
    }

    /// The ideal states `x_i(k)` of tick `k`, index = agent id, after steps 1 and 2 of
    /// its tick (which [`advance`](Self::advance) needs).
    pub fn at(&mut self, k: u64) -> &[SVector<f64, N>] {
        self.run.compute(k);
        &self.run.plant.x
    }

    /// Step 3 of tick `k`, after [`at`](Self::at); nothing at the last tick.
    pub fn advance(&mut self, k: u64) -> Result<(), RunError> {
        if k < self.last_tick {
            self.run.advance(k)?;
        }
        Ok(())
    }
}

/// [`run_in_process`] at static sizes; also the core of the benchmark's reference figure.
pub fn run<const D: usize, const N: usize>(swarm: &Swarm, out: &Path) -> Result<Summary, RunError> {
    let io = |source| RunError::Io {
        path: out.display().to_string(),
        source,
    };
    let mut run = InProcess::<D, N>::new(swarm)?;
    let mut rec = Recorder::<D, N>::create(out, swarm, Mode::InProcess).map_err(io)?;
    let mut ideal = Ideal::<D, N>::of(swarm)?;
    let start = Instant::now();
    rec.take_off(&mut run.plant)?;
    let ticks = swarm.ticks();
    for k in 0..=ticks {
        run.compute(k);
        rec.tick(k, &run.plant.x, &run.ts, 0).map_err(io)?;
        let fleet = run.plant.fleet.as_ref();
        rec.vehicles(k, fleet, ideal.as_mut().map(|i| i.at(k)))
            .map_err(io)?;
        if let Some(i) = &mut ideal {
            i.advance(k)?;
        }
        if k == ticks {
            break;
        }
        run.advance(k)?;
    }
    rec.land(&mut run.plant)?;
    let wall = start.elapsed().as_secs_f64();
    let facts = RunFacts {
        wall_seconds: wall,
        ..RunFacts::default()
    };
    rec.finish(swarm, Mode::InProcess, facts, run.plant.fleet.as_ref())
        .map_err(io)
}
