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
use topology::Mode;

use crate::plant::Plant;
use crate::record::{Recorder, RunFacts, TickState};
use crate::summary::Summary;

/// Why a run could not be completed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The swarm's Riccati equation has no usable solution.
    #[error("{0}")]
    Riccati(#[from] topology::math::riccati::RiccatiError),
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

/// [`run_in_process`] at static sizes; also the core of the benchmark's reference figure.
pub fn run<const D: usize, const N: usize>(swarm: &Swarm, out: &Path) -> Result<Summary, RunError> {
    let io = |source| RunError::Io {
        path: out.display().to_string(),
        source,
    };
    let p = topology::analysis::riccati_p(swarm, swarm.epsilon)?;
    let n = swarm.n();
    let mut plant = Plant::<D, N>::from_swarm(swarm);
    let mut followers: Vec<Follower<D, N>> = (1..=n)
        .map(|i| Follower::from_swarm(swarm, i, &p))
        .collect();
    let mut profile = Profile::<D>::new(&swarm.leader.input, swarm.leader.gamma, &swarm.leader.p);
    let parents: Vec<Vec<usize>> = (0..=n).map(|i| swarm.graph.in_neighbours(i)).collect();
    let mut rec = Recorder::<D, N>::create(out, swarm, Mode::InProcess).map_err(io)?;

    let gamma = swarm.leader.gamma;
    let mut msgs = vec![
        Neighbour {
            id: 0,
            xbar: SVector::<f64, N>::zeros(),
            gamma
        };
        n + 1
    ];
    let mut ts = TickState::<D>::new(swarm);
    let mut inbox: Vec<Neighbour<N>> = Vec::with_capacity(n + 1);
    let mut delayed: Vec<Neighbour<N>> = Vec::with_capacity(n + 1);
    let dist = swarm.disturbance;
    let mut lines: Vec<DelayLine<N>> = (0..=n).map(|_| DelayLine::new(dist.link_delay)).collect();
    // what each agent measures of its own state this tick (docs/spec.md "Beyond the paper")
    let mut seen = plant.x.clone();
    let ticks = swarm.ticks();
    let start = Instant::now();
    for k in 0..=ticks {
        let t = k as f64 * swarm.dt;
        for (i, x) in seen.iter_mut().enumerate() {
            *x = measured::<D, N>(&plant.x[i], dist.position_noise, dist.seed, i, k);
        }
        // 1. everyone publishes xbar_i(k), gamma_i(k); the leader x_0(k) and gamma
        msgs[0].xbar = seen[0];
        for f in &followers {
            msgs[f.id] = Neighbour {
                id: f.id,
                xbar: f.xbar(&seen[f.id]),
                gamma: f.gamma_hat(),
            };
        }
        // 2. every agent computes its input from tick-k values (tick k - d of the
        // neighbours under a link delay; at compute ticks only, under a control period)
        let (p0, v0) = split_pv::<D, N>(&seen[0]);
        ts.commanded[0] = profile.input(t, &p0, &v0);
        for f in followers.iter_mut() {
            let i = f.id;
            inbox.clear();
            inbox.extend(parents[i].iter().map(|&j| msgs[j]));
            let used = if lines[i].is_active() {
                for m in &inbox {
                    lines[i].push(k, *m);
                }
                lines[i].at(k, &parents[i], &mut delayed);
                &delayed
            } else {
                &inbox
            };
            ts.gamma_hat[i] = f.gamma_hat();
            ts.alpha[i] = f.alpha();
            ts.commanded[i] = f.tick(k, &seen[i], used, swarm.dt);
        }
        ts.saturate(&plant);
        rec.tick(k, &plant.x, &ts, 0).map_err(io)?;
        if k == ticks {
            break;
        }
        // 3. the plant steps (4., the followers' internal states, advanced in `tick`)
        plant.step(&ts.applied, swarm.dt);
    }
    let wall = start.elapsed().as_secs_f64();
    let facts = RunFacts {
        wall_seconds: wall,
        ..RunFacts::default()
    };
    rec.finish(swarm, Mode::InProcess, facts).map_err(io)
}
