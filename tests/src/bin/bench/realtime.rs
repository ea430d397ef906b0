//! The swarm's graphs in real time: the graph of a [`crate::swarm`] row against the wall
//! clock at 1 kHz, and at 200 Hz (dt = 5 ms) next to its own in-process reference
//! (missed ticks, late commands, the age of the data behind each command, the error).

use std::path::Path;

use anyhow::Result;
use serde_json::{json, Value};
use topology::generate::RandomSwarm;

use crate::swarm::{in_process, run_processes, summary};

/// The real-time figures of `g` (`n` followers, named `name`, written at `graph`), next
/// to `ip_s`, the in-process run of the same graph at 1 kHz.
pub fn realtime(
    n: usize,
    g: &RandomSwarm,
    name: &str,
    graph: &Path,
    ip_s: &Value,
    dir: &Path,
) -> Result<Value> {
    let rt = dir.join(format!("rt-{n}"));
    run_processes(graph, &rt, true)?;
    let rt_s = summary(&rt)?;
    let r = &rt_s["realtime"];
    let graph200 = dir.join(format!("{name}-200.toml"));
    std::fs::write(&graph200, g.to_toml().replace("dt = 0.001", "dt = 0.005"))?;
    let ip200 = in_process(&graph200, &dir.join(format!("ip200-{n}")))?;
    let rt200 = dir.join(format!("rt200-{n}"));
    run_processes(&graph200, &rt200, true)?;
    let rt200_s = summary(&rt200)?;
    let r200 = &rt200_s["realtime"];
    // agent-ticks due: the leader and every follower, at each tick 0..=ticks
    let agent_ticks = |s: &Value| (n as u64 + 1) * (s["ticks"].as_u64().unwrap_or(0) + 1);
    Ok(json!({
        "realtime_missed_ticks": r["missed_ticks"],
        "realtime_agent_ticks": agent_ticks(&rt_s),
        "realtime_late_commands": r["late_commands"],
        "realtime_plant_overruns": r["plant_overruns"],
        "realtime_age_ms_p50": r["age_ms_p50"],
        "realtime_age_ms_p99": r["age_ms_p99"],
        "realtime_age_ms_max": r["age_ms_max"],
        "realtime_final_max_error": rt_s["final_max_error"],
        "in_process_final_max_error": ip_s["final_max_error"],
        "realtime_200hz_missed_ticks": r200["missed_ticks"],
        "realtime_200hz_agent_ticks": agent_ticks(&rt200_s),
        "realtime_200hz_age_ms_p50": r200["age_ms_p50"],
        "realtime_200hz_age_ms_p99": r200["age_ms_p99"],
        "realtime_200hz_final_max_error": rt200_s["final_max_error"],
        "in_process_200hz_final_max_error": ip200["final_max_error"],
    }))
}
