//! The figures of a run directory: the `figures` crate draws them; this module hands it
//! what only the plant knows, the facts of `summary.json` (its schema is [`Summary`]) and
//! the ideal double-integrator run of a quadrotor run, flown again from the run's
//! `graph.toml` as the plant flew it beside the vehicles.

use std::path::{Path, PathBuf};

pub use figures::PlotError;

use crate::summary::Summary;

/// Draws every figure of `run_dir` into `run_dir/figures/` and returns the files written.
pub fn plot_run(run_dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let s =
        Summary::load(run_dir).map_err(|e| PlotError::input(&run_dir.join("summary.json"), e))?;
    figures::plot_run(run_dir, facts(s), || ideal_run(run_dir))
}

/// What the figures need of a summary.
fn facts(s: Summary) -> figures::RunFacts {
    figures::RunFacts {
        faults: s
            .faults
            .iter()
            .map(|f| (f.t, format!("{} {}", f.who(), f.event.as_str())))
            .collect(),
        epochs: s
            .epochs
            .into_iter()
            .map(|e| figures::Epoch {
                epoch: e.epoch,
                t: e.t,
                offsets: e.offsets,
            })
            .collect(),
        edges: s.edges.iter().map(|e| (e[0], e[1])).collect(),
        name: s.name,
        protocol: s.protocol,
        n: s.n,
        dim: s.dim,
        gamma: s.gamma,
        delta: s.delta,
        dt: s.dt,
        initial_offsets: s.initial_offsets,
    }
}

/// The ideal run the plant compares the vehicles with (`crate::reference::Ideal`): the
/// run's `graph.toml` flown again as the double integrator, every agent's position at every
/// tick, at the held height for `dim = 2`. `None` when the file cannot be read or flown.
pub fn ideal_run(dir: &Path) -> Option<figures::run::Ideal> {
    let swarm = topology::Swarm::load(dir.join(crate::record::GRAPH_COPY)).ok()?;
    let altitude = swarm.vehicle.as_ref()?.altitude;
    topology::with_dims!(swarm.model, swarm.dim, |D, N| ideal_positions::<D, N>(
        &swarm, altitude
    ))
}

fn ideal_positions<const D: usize, const N: usize>(
    swarm: &topology::Swarm,
    altitude: Option<f64>,
) -> Option<figures::run::Ideal> {
    let mut ideal = crate::reference::Ideal::<D, N>::of(swarm).ok()??;
    let ticks = swarm.ticks();
    let mut out = vec![Vec::with_capacity(ticks as usize + 1); swarm.n() + 1];
    for k in 0..=ticks {
        for (o, x) in out.iter_mut().zip(ideal.at(k)) {
            let z = if D > 2 { x[2] } else { altitude.unwrap_or(0.0) };
            o.push([x[0], x[1], z]);
        }
        ideal.advance(k).ok()?;
    }
    Some(out)
}
