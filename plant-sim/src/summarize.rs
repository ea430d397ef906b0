//! `plant-sim summarize RUN_DIR`: the summary of a run whose plant died before writing
//! one (kill -9, power cut). The plant writes `trajectory.csv` in whole ticks at least
//! once a second and keeps a copy of the graph file and the mode in the run directory, so
//! what was flown up to the last write can be read back, folded into the same typed
//! summary (marked `"complete": false`) and drawn.

use std::path::{Path, PathBuf};

use nalgebra::SVector;
use topology::{Mode, Swarm};

use crate::record::{Recorder, RunFacts, TickState, GRAPH_COPY, RUN_INFO};
use crate::summary::Summary;

/// Why a run directory could not be summarised.
#[derive(Debug, thiserror::Error)]
pub enum SummarizeError {
    /// A file of the run directory is missing or unreadable.
    #[error("{}: {msg}", path.display())]
    Input {
        /// the file
        path: PathBuf,
        /// what is wrong and what to do
        msg: String,
    },
    /// The copy of the graph file does not validate.
    #[error("{0}")]
    Graph(#[from] topology::ConfigError),
    /// The summary could not be written.
    #[error("writing the summary: {0}")]
    Io(#[from] std::io::Error),
}

/// How many whole ticks of `trajectory.csv` were read, and where it stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadBack {
    /// whole ticks folded into the summary
    pub ticks_read: u64,
    /// the last of them
    pub last_tick: Option<u64>,
    /// rows past it that were dropped (a tick cut short by the crash)
    pub rows_dropped: usize,
}

/// Writes `dir/summary.json` from `dir/trajectory.csv`, `dir/graph.toml` and
/// `dir/run.json`; returns the summary and what was read.
pub fn summarize(dir: &Path) -> Result<(Summary, ReadBack), SummarizeError> {
    let graph = dir.join(GRAPH_COPY);
    if !graph.exists() {
        return Err(SummarizeError::Input {
            path: graph,
            msg: "missing: this is no run directory of a plant-sim run (or one from before the plant kept the graph file)".into(),
        });
    }
    let swarm = Swarm::load(&graph)?;
    let mode = std::fs::read_to_string(dir.join(RUN_INFO))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| serde_json::from_value::<Mode>(v["mode"].clone()).ok())
        .unwrap_or(swarm.mode);
    topology::with_dims!(swarm.model, swarm.dim, |D, N| fold::<D, N>(
        dir, &swarm, mode
    ))
}

fn fold<const D: usize, const N: usize>(
    dir: &Path,
    swarm: &Swarm,
    mode: Mode,
) -> Result<(Summary, ReadBack), SummarizeError> {
    let path = dir.join("trajectory.csv");
    let bytes = std::fs::read(&path).map_err(|e| SummarizeError::Input {
        path: path.clone(),
        msg: e.to_string(),
    })?;
    // a write cut short ends in half a line: only complete lines count
    let text = String::from_utf8_lossy(&bytes);
    let complete = text.rfind('\n').map_or("", |end| &text[..end]);
    let mut lines = complete.lines();
    let header = lines.next().ok_or_else(|| SummarizeError::Input {
        path: path.clone(),
        msg: "empty: the plant died before the first tick was written".into(),
    })?;
    let cols = header.split(',').count();
    let n = swarm.n();
    let mut rec = Recorder::<D, N>::summarising(dir, swarm);
    let mut ts = TickState::<D>::new(swarm);
    let mut x = vec![SVector::<f64, N>::zeros(); n + 1];
    let mut read = ReadBack {
        ticks_read: 0,
        last_tick: None,
        rows_dropped: 0,
    };
    let mut group: Vec<Vec<f64>> = Vec::with_capacity(n + 1);
    let mut group_t = f64::NAN;
    let mut epoch = 0u32;
    let rows: Vec<&str> = lines.collect();
    let total = rows.len();
    let mut used = 0;
    for (r, row) in rows.iter().enumerate() {
        // t, agent, state (N), u (D), gamma_hat, alpha (may be empty), epoch
        let f: Vec<&str> = row.split(',').collect();
        let parsed: Option<Vec<f64>> = (f.len() == cols)
            .then(|| {
                f[..cols - 2]
                    .iter()
                    .map(|c| c.parse::<f64>().ok())
                    .collect::<Option<Vec<f64>>>()
            })
            .flatten();
        let Some(v) = parsed else { break };
        let alpha = f[cols - 2].parse::<f64>().ok();
        let agent = v[1] as usize;
        if agent != group.len() || (agent > 0 && v[0] != group_t) {
            break;
        }
        group_t = v[0];
        epoch = f[cols - 1].parse().unwrap_or(epoch);
        let mut row = v;
        row.push(alpha.unwrap_or(f64::NAN));
        group.push(row);
        if group.len() == n + 1 {
            let k = (group_t / swarm.dt).round() as u64;
            for (i, g) in group.iter().enumerate() {
                x[i] = SVector::from_fn(|c, _| g[2 + c]);
                // the record has the applied input only: the commanded one is unknown
                ts.applied[i] = SVector::from_fn(|c, _| g[2 + N + c]);
                ts.commanded[i] = ts.applied[i];
                ts.gamma_hat[i] = g[2 + N + D];
                let a = g[3 + N + D];
                ts.alpha[i] = (!a.is_nan()).then_some(a);
            }
            rec.tick(k, &x, &ts, epoch)?;
            read.ticks_read += 1;
            read.last_tick = Some(k);
            used = r + 1;
            group.clear();
        }
    }
    read.rows_dropped = total - used;
    let last = read.last_tick.ok_or_else(|| SummarizeError::Input {
        path: path.clone(),
        msg: "holds no whole tick: nothing to summarise".into(),
    })?;
    let facts = RunFacts {
        last_tick: Some(last),
        ..RunFacts::default()
    };
    let summary = rec.finish(swarm, mode, facts, None)?;
    Ok((summary, read))
}
