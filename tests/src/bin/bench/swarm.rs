//! The swarm's tick: random directed graphs of N followers flown as processes in
//! lockstep, against the in-process reference of the same graph (ticks per second,
//! the tick's wall time, context switches, byte-identical trajectories). The same graphs
//! in real time are [`crate::realtime`]; their figures join the same row. Each size is
//! flown on several graphs (seeds named in the row), so that the row is a range a user's
//! own graph can land in, not one graph's luck.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use serde_json::{json, Map, Value};
use swarm_tests::{spawn_swarm_with, Procs};
use topology::generate::RandomSwarm;
use topology::Protocol;

/// The seed of graph `g` (0, 1, ...) of size `n`: 42 + n is the graph of the runs before
/// there were several.
pub fn seed(n: usize, g: usize) -> u64 {
    42 + n as u64 + 100 * g as u64
}

/// The row of swarm size `n` in the JSON contract (`swarm[]`), over `graphs` random
/// graphs: each figure the median of the graphs' (taken figure by figure, so a median
/// count is one graph's count), `seeds`, and every graph's own row under `graphs`. From
/// `floor_from` followers on, each row also has the graph's wake-up floor.
pub fn run_swarm(
    n: usize,
    seconds: f64,
    graphs: usize,
    floor_from: usize,
    dir: &Path,
) -> Result<Value> {
    let mut rows = Vec::new();
    for g in 0..graphs {
        let seed = seed(n, g);
        eprint!("swarm N = {n}, seed {seed} ... ");
        let row = run_graph(n, seed, seconds, n >= floor_from, dir)?;
        eprintln!(
            "{:.0} ticks/s lockstep",
            row["lockstep_ticks_per_s"].as_f64().unwrap_or(0.0)
        );
        rows.push(row);
    }
    Ok(median_row(rows))
}

/// The figures of `rows` (one per graph) as one row: numbers their median (the lower of
/// the middle two for an even count, so that it is one graph's figure), booleans true
/// when every graph's is, text the common one or "mixed"; with `seeds` and `graphs`.
pub fn median_row(rows: Vec<Value>) -> Value {
    let mut out = Map::new();
    if let Some(Value::Object(first)) = rows.first() {
        for key in first.keys().filter(|k| *k != "seed") {
            let vals: Vec<&Value> = rows.iter().map(|r| &r[key]).collect();
            let v = if vals.iter().all(|v| v.is_number()) {
                let mut v = vals.clone();
                v.sort_by(|a, b| crate::harness::f(a).total_cmp(&crate::harness::f(b)));
                v[(v.len() - 1) / 2].clone()
            } else if vals.iter().all(|v| v.is_boolean()) {
                Value::Bool(vals.iter().all(|v| v.as_bool() == Some(true)))
            } else if vals.iter().all(|v| *v == vals[0]) {
                vals[0].clone()
            } else {
                Value::String("mixed".into())
            };
            out.insert(key.clone(), v);
        }
    }
    out.insert(
        "seeds".into(),
        rows.iter().map(|r| r["seed"].clone()).collect(),
    );
    out.insert("graphs".into(), Value::Array(rows));
    Value::Object(out)
}

/// One graph's row: `n` followers, `seed`, lockstep then real time, then the wake-up floor
/// when asked.
fn run_graph(n: usize, seed: u64, seconds: f64, floor: bool, dir: &Path) -> Result<Value> {
    let name = format!("bench-{}-n{n}-s{seed}", std::process::id());
    let mut g = RandomSwarm::new(&name, n, seed, Protocol::Adaptive);
    g.duration = seconds;
    let dir = dir.join(format!("n{n}-s{seed}"));
    std::fs::create_dir_all(&dir)?;
    let graph = dir.join(format!("{name}.toml"));
    std::fs::write(&graph, g.to_toml())?;
    let ip = dir.join(format!("ip-{n}"));
    let ip_s = in_process(&graph, &ip)?;
    let mut row = lockstep(n, &graph, &ip, &ip_s, &dir)?;
    let rt = crate::realtime::realtime(n, &g, &name, &graph, &ip_s, &dir)?;
    if let (Some(row), Value::Object(rt)) = (row.as_object_mut(), rt) {
        row.insert("seed".into(), json!(seed));
        row.extend(rt);
    }
    if floor {
        // the same graph's wake-ups alone, placed as the lockstep run (every core)
        let ticks = (seconds / G_DT).round() as u64;
        let floor = crate::wakes::wake_floor(n, seed, ticks)?;
        if let Some(row) = row.as_object_mut() {
            row.insert(
                "wake_floor_ticks_per_s".into(),
                floor["ticks_per_s"].clone(),
            );
            row.insert(
                "wake_floor_context_switches_per_process_per_tick".into(),
                floor["context_switches_per_process_per_tick"].clone(),
            );
        }
    }
    Ok(row)
}

/// The lockstep figures of `graph` (`n` followers), next to its in-process run `ip_s`
/// written into `ip`.
fn lockstep(n: usize, graph: &Path, ip: &Path, ip_s: &Value, dir: &Path) -> Result<Value> {
    let ls = dir.join(format!("ls-{n}"));
    let ctxt = run_processes(graph, &ls, false)?;
    let ls_s = summary(&ls)?;
    let same =
        std::fs::read(ip.join("trajectory.csv"))? == std::fs::read(ls.join("trajectory.csv"))?;
    let ticks = ls_s["ticks"].as_f64().unwrap_or(1.0);
    let one_core = ls_s["placement"]["plant"]
        .as_array()
        .is_some_and(|c| c.len() == 1);
    Ok(json!({
        "n": n,
        "ticks": ls_s["ticks"],
        "lockstep_ticks_per_s": ls_s["ticks_per_second"],
        "in_process_ticks_per_s": ip_s["ticks_per_second"],
        "tick_p50_us": ls_s["tick_wall_us"]["p50"],
        "tick_p99_us": ls_s["tick_wall_us"]["p99"],
        "realtime_factor": ls_s["ticks_per_second"].as_f64().unwrap_or(0.0) * G_DT,
        "trajectory_identical": same,
        "placement": if one_core { "one core" } else { "all cores" },
        // machine-wide context switches from "every agent joined" to the plant's exit
        "lockstep_context_switches_per_tick": ctxt as f64 / ticks,
        "lockstep_context_switches_per_process_per_tick": ctxt as f64 / ticks / (n as f64 + 2.0),
    }))
}

/// The smallest swarm whose row has the wake-up floor ([`crate::wakes`]) unless
/// `--floor-from` says otherwise: from here on `swarm.sh` places a swarm on every core, as
/// the floor's processes are.
pub const FLOOR_FROM: usize = 25;

/// The period of the random graphs (`RandomSwarm`'s dt), s.
const G_DT: f64 = 0.001;

/// The summary.json of the run written into `out`.
pub fn summary(out: &Path) -> Result<Value> {
    Ok(serde_json::from_str(&std::fs::read_to_string(
        out.join("summary.json"),
    )?)?)
}

/// Runs `graph` in process into `out` and returns its summary.
pub fn in_process(graph: &Path, out: &Path) -> Result<Value> {
    let st = Command::new(swarm_tests::bin("plant-sim"))
        .arg("in-process")
        .arg(graph)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .status()?;
    if !st.success() {
        bail!("in-process run of {} failed", graph.display());
    }
    summary(out)
}

/// Runs plant-sim, the leader and every agent of `graph` into `out` and waits for all;
/// the guard stops and reaps them and frees the swarm's shared memory whatever happens.
/// Returns the machine's context switches from the moment every agent had joined (the
/// plant's log says so; start-up is no part of a tick) to the plant's exit.
pub fn run_processes(graph: &Path, out: &Path, realtime: bool) -> Result<u64> {
    let extra: &[&str] = if realtime { &["--realtime"] } else { &[] };
    let mut procs = Procs::new(graph);
    spawn_swarm_with(&mut procs, graph, out, extra);
    let log = out.join("plant-sim.log");
    let started = Instant::now();
    let mut before = None;
    while before.is_none() && procs.running("plant-sim") {
        if std::fs::read_to_string(&log).is_ok_and(|t| t.contains("every agent joined")) {
            before = Some(context_switches());
        } else if started.elapsed() > Duration::from_secs(600) {
            bail!("{} never started", graph.display());
        } else {
            // polling a log file: a benchmark's bookkeeping, no part of what it measures
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let status = procs.wait("plant-sim", Duration::from_secs(3600));
    let after = context_switches();
    if !status.success() {
        bail!(
            "plant-sim of {} failed ({status}); logs in {}",
            graph.display(),
            out.display()
        );
    }
    for (label, s) in procs.wait_all(Duration::from_secs(60)) {
        if !s.success() {
            bail!(
                "{label} of {} failed ({s}); logs in {}",
                graph.display(),
                out.display()
            );
        }
    }
    Ok(after.saturating_sub(before.unwrap_or(after)))
}

/// Context switches of the whole machine so far (`ctxt` of /proc/stat).
pub fn context_switches() -> u64 {
    std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("ctxt ").and_then(|v| v.trim().parse().ok()))
        })
        .unwrap_or(0)
}
