//! The control period: a large swarm in real time at 1 kHz, commanding every tick against
//! commanding every `[laws] control_period` (scripts/bench-control-period.sh).

use anyhow::Result;
use topology::generate::RandomSwarm;
use topology::Protocol;

use crate::harness::{f, machine};
use crate::swarm::{in_process, run_processes, summary};

/// CPU seconds (user + system) of every child process reaped so far.
fn children_cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    s(u.ru_utime) + s(u.ru_stime)
}

/// See [`crate::Role::ControlPeriod`]: the same random graph, commanding every tick and every
/// `period`, in real time and in process, measured in this one run.
pub fn control_period(n: usize, seconds: f64, period: f64) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("bench-cp-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    println!(
        "real time at dt = 1 ms, N = {n} followers (random graph, seed {}), {seconds} s per run; machine: {}",
        42 + n,
        machine()
    );
    println!("| commands every | missed (of due) | late | CPU s (all processes) | context switches / s | neighbour age p99 ms | final error | in-process final error |");
    println!("|---|---|---|---|---|---|---|---|");
    for cp in [0.001, period] {
        let name = format!("bench-cp-{}-{}", std::process::id(), (cp * 1e3).round());
        let mut g = RandomSwarm::new(&name, n, 42 + n as u64, Protocol::Adaptive);
        g.duration = seconds;
        let mut text = g.to_toml();
        if cp > 0.001 {
            text.push_str(&format!(
                "
[laws]
control_period = {cp}
"
            ));
        }
        let graph = dir.join(format!("{name}.toml"));
        std::fs::write(&graph, text)?;
        let ip = in_process(&graph, &dir.join(format!("ip-{name}")))?;
        let out = dir.join(format!("rt-{name}"));
        let cpu0 = children_cpu_seconds();
        let ctxt = run_processes(&graph, &out, true)?;
        let cpu = children_cpu_seconds() - cpu0;
        let s = summary(&out)?;
        let r = &s["realtime"];
        let (missed, due) = (f(&r["missed_ticks"]), f(&r["agent_ticks"]));
        println!(
            "| {} ms | {missed:.0} of {due:.0} ({:.2} %) | {} | {cpu:.1} | {:.0} | {:.3} | {:.4} | {:.4} |",
            cp * 1e3,
            100.0 * missed / due,
            r["late_commands"],
            ctxt as f64 / f(&s["wall_seconds"]),
            f(&r["age_ms_p99"]),
            f(&s["final_max_error"]),
            f(&ip["final_max_error"]),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
