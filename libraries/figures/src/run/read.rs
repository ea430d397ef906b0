//! Reading what the run figures draw: `trajectory.csv` and `vehicles.csv` of a run
//! directory, with the facts of its summary. A file a plant killed mid-write left is read
//! to its last whole tick.

use std::path::Path;

use super::{Flight, Ideal, Phase, Recorded, Run, RunFacts, Track};
use crate::PlotError;

/// Reads `dir/vehicles.csv`, `None` when the run has none (not a quadrotor run). The
/// ideal run is asked for only when the formation rows have no horizontal position
/// reference to compare with. `n` is the number of followers, `dt` the control period
/// (to find a row's tick in the ideal run). Public beside [`plot_run`](super::plot_run)
/// so that the plant's tests can read a flight as the figures read it.
pub fn load_flight(
    dir: &Path,
    n: usize,
    dt: f64,
    ideal: impl FnOnce() -> Option<Ideal>,
) -> Result<Option<Flight>, PlotError> {
    let path = dir.join("vehicles.csv");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(PlotError::input(&path, e)),
    };
    let text = text.rfind('\n').map_or("", |end| &text[..end]);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| PlotError::input(&path, format!("header lacks {name}")))
    };
    let (tc, ac, phc) = (col("t")?, col("agent")?, col("phase")?);
    let pc = [col("px")?, col("py")?, col("pz")?];
    let rc = [col("ref_px")?, col("ref_py")?, col("ref_pz")?];
    let mut tracks = vec![Track::default(); n + 1];
    for (k, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let bad = || PlotError::input(&path, format!("line {}: not a vehicles row", k + 2));
        let f = |i: usize| cells.get(i).and_then(|c| c.parse::<f64>().ok());
        let agent = cells
            .get(ac)
            .and_then(|c| c.parse::<usize>().ok())
            .ok_or_else(bad)?;
        let tr = tracks.get_mut(agent).ok_or_else(bad)?;
        tr.t.push(f(tc).ok_or_else(bad)?);
        tr.phase.push(match cells.get(phc).copied() {
            Some("takeoff") => Phase::Takeoff,
            Some("formation") => Phase::Formation,
            Some("land") => Phase::Land,
            _ => return Err(bad()),
        });
        let mut p = [0.0; 3];
        for (a, &c) in pc.iter().enumerate() {
            p[a] = f(c).ok_or_else(bad)?;
        }
        tr.p.push(p);
        // an empty field is an absent setpoint term
        tr.r.push(rc.map(f));
    }
    let whole = tracks.iter().map(|tr| tr.t.len()).min().unwrap_or(0);
    for tr in &mut tracks {
        tr.t.truncate(whole);
        tr.phase.truncate(whole);
        tr.p.truncate(whole);
        tr.r.truncate(whole);
    }
    let mut flight = Flight {
        tracks,
        ideal: None,
        dt,
    };
    if !flight.has_xy_reference() {
        flight.ideal = ideal();
    }
    Ok(Some(flight))
}

/// Reads `dir/trajectory.csv` (and `vehicles.csv`) into what the figures draw.
pub(super) fn load(
    dir: &Path,
    facts: RunFacts,
    ideal: impl FnOnce() -> Option<Ideal>,
) -> Result<Run, PlotError> {
    let (n, dim) = (facts.n, facts.dim);
    let per_agent = |offsets: &[Vec<f64>]| -> Vec<Vec<f64>> {
        std::iter::once(Vec::new())
            .chain((0..n).map(|i| offsets.get(i).cloned().unwrap_or_else(|| vec![0.0; dim])))
            .collect()
    };
    let mut epoch_offsets = vec![per_agent(&facts.initial_offsets)];
    let mut events = Vec::new();
    for e in &facts.epochs {
        while epoch_offsets.len() < e.epoch as usize {
            let last = epoch_offsets.last().cloned().unwrap_or_default();
            epoch_offsets.push(last);
        }
        epoch_offsets.push(per_agent(&e.offsets));
        events.push((e.t, format!("epoch {}", e.epoch), false));
    }
    for (t, what) in &facts.faults {
        events.push((*t, what.clone(), true));
    }
    let tp = dir.join("trajectory.csv");
    let text = std::fs::read_to_string(&tp).map_err(|e| PlotError::input(&tp, e))?;
    // a plant killed mid-write leaves half a line: draw the complete ones
    let text = text.rfind('\n').map_or("", |end| &text[..end]);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let pcols: Vec<usize> = ["px", "py", "pz"].iter().filter_map(|c| col(c)).collect();
    let vcols: Vec<usize> = ["vx", "vy", "vz"].iter().filter_map(|c| col(c)).collect();
    let ucols: Vec<usize> = ["ux", "uy", "uz"].iter().filter_map(|c| col(c)).collect();
    let (Some(gcol), Some(acol)) = (col("gamma_hat"), col("alpha")) else {
        return Err(PlotError::input(&tp, "header lacks gamma_hat or alpha"));
    };
    let ecol = col("epoch");
    let mut agents = vec![Recorded::default(); n + 1];
    for (k, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let bad = || PlotError::input(&tp, format!("line {}: not a trajectory row", k + 2));
        let f = |i: usize| cells.get(i).and_then(|c| c.parse::<f64>().ok());
        let agent = cells
            .get(1)
            .and_then(|c| c.parse::<usize>().ok())
            .ok_or_else(bad)?;
        let a = agents.get_mut(agent).ok_or_else(bad)?;
        a.t.push(f(0).ok_or_else(bad)?);
        let p: Vec<f64> = pcols.iter().filter_map(|&c| f(c)).collect();
        let mut x = p.clone();
        x.extend(vcols.iter().filter_map(|&c| f(c)));
        a.p.push(p);
        a.x.push(x);
        a.u.push(ucols.iter().filter_map(|&c| f(c)).collect());
        a.gamma_hat.push(f(gcol).unwrap_or(f64::NAN));
        a.alpha.push(f(acol).unwrap_or(f64::NAN));
        a.epoch.push(
            ecol.and_then(|c| cells.get(c))
                .and_then(|c| c.parse().ok())
                .unwrap_or(0),
        );
    }
    // and whole ticks only: every agent up to the last tick all of them have
    let whole = agents.iter().map(|a| a.t.len()).min().unwrap_or(0);
    for a in &mut agents {
        a.t.truncate(whole);
        a.p.truncate(whole);
        a.x.truncate(whole);
        a.u.truncate(whole);
        a.gamma_hat.truncate(whole);
        a.alpha.truncate(whole);
        a.epoch.truncate(whole);
    }
    let flight = load_flight(dir, n, facts.dt, ideal)?;
    Ok(Run {
        name: facts.name,
        protocol: facts.protocol,
        dim,
        gamma: facts.gamma,
        delta: facts.delta,
        edges: facts.edges,
        epoch_offsets,
        events,
        agents,
        flight,
    })
}
