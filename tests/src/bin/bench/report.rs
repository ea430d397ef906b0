//! The report: BENCHMARKS.md's generated part from a run's JSON, with the targets each
//! figure is held to.

use std::path::Path;

use anyhow::Result;
use serde_json::Value;

use crate::harness::f;

/// ns as us with two decimals, `-` when absent.
fn us(v: &Value) -> String {
    v.as_f64()
        .map_or("-".into(), |x| format!("{:.2}", x / 1000.0))
}

/// The row of swarm size `n`, if it was run.
fn row(r: &Value, n: u64) -> Option<&Value> {
    r["swarm"]
        .as_array()
        .into_iter()
        .flatten()
        .find(|w| w["n"].as_u64() == Some(n))
}

/// The graphs of a swarm row: its `graphs`, or the row itself (a run from before there
/// were several graphs per size).
fn graphs(w: &Value) -> Vec<&Value> {
    match w["graphs"].as_array() {
        Some(g) if !g.is_empty() => g.iter().collect(),
        _ => vec![w],
    }
}

/// A graph's seed as the report names it.
fn seed(g: &Value) -> String {
    g["seed"].as_u64().map_or("-".into(), |s| s.to_string())
}

/// A graph's wake-up floor as "x real time" beside a figure, when its row has one.
fn floor_x(g: &Value) -> String {
    g["wake_floor_ticks_per_s"]
        .as_f64()
        .map_or(String::new(), |t| {
            format!(" (wake-up floor {:.2}x)", t * 0.001)
        })
}

/// The targets of issues "The tick at the limit" and "The neighbour channel at memory
/// speed", each met or missed as this run measured it.
fn targets(r: &Value) -> String {
    let p50 = |t: &str| f(&r["one_hop"][t]["p50_ns"]);
    let verdict = |ok: bool| if ok { "met" } else { "missed" };
    let mut s = String::from("\n## Targets\n\nA swarm target is met when every graph of its size meets it; the measured column gives each\ngraph's figure by its seed.\n\n| target | measured | |\n|---|---|---|\n");
    // a swarm target is met when every graph of the size meets it
    let mut line = |what: &str, n: u64, get: &dyn Fn(&Value) -> (String, bool)| match row(r, n) {
        Some(w) => {
            let gs = graphs(w);
            let each: Vec<(String, bool)> = gs.iter().map(|g| get(g)).collect();
            let missed = each.iter().filter(|(_, ok)| !ok).count();
            let m = if gs.len() == 1 {
                each[0].0.clone()
            } else {
                gs.iter()
                    .zip(&each)
                    .map(|(g, (m, _))| format!("seed {}: {m}", seed(g)))
                    .collect::<Vec<_>>()
                    .join("; ")
            };
            let v = match missed {
                0 => "met".to_string(),
                k if gs.len() > 1 => format!("missed ({k} of {} graphs)", gs.len()),
                _ => "missed".to_string(),
            };
            s.push_str(&format!("| {what} | {m} | {v} |\n"));
        }
        None => s.push_str(&format!("| {what} | not run | |\n")),
    };
    line(
        "lockstep, N = 4, at least 30x real time (dt = 1 ms)",
        4,
        &|w| {
            let x = f(&w["realtime_factor"]);
            (format!("{x:.1}x"), x >= 30.0)
        },
    );
    for (n, want) in [(64, 3.0), (128, 1.0)] {
        line(
            &format!("lockstep, N = {n}, at least {want}x real time"),
            n,
            &|w| {
                let x = f(&w["realtime_factor"]);
                (format!("{x:.2}x{}", floor_x(w)), x >= want)
            },
        );
    }
    line(
        "in-process / lockstep ticks per second, N = 128, at most 100",
        128,
        &|w| {
            let x = f(&w["in_process_ticks_per_s"]) / f(&w["lockstep_ticks_per_s"]);
            let fl = w["wake_floor_ticks_per_s"]
                .as_f64()
                .map_or(String::new(), |t| {
                    format!(
                        " (over the wake-up floor {:.0})",
                        f(&w["in_process_ticks_per_s"]) / t
                    )
                });
            (format!("{x:.0}{fl}"), x <= 100.0)
        },
    );
    line(
        "context switches per process per tick, N = 128, at most 2",
        128,
        &|w| {
            let x = f(&w["lockstep_context_switches_per_process_per_tick"]);
            (format!("{x:.2}"), x <= 2.0)
        },
    );
    line(
        "real time 200 Hz, N = 64: no missed agent-tick, converges as in lockstep",
        64,
        &|w| {
            let m = f(&w["realtime_200hz_missed_ticks"]);
            let t = f(&w["realtime_200hz_agent_ticks"]);
            let (e, e0) = (
                f(&w["realtime_200hz_final_max_error"]),
                f(&w["in_process_200hz_final_max_error"]),
            );
            (
                format!(
                    "{m:.0} missed ({:.2} %), final error {e:.3} against {e0:.3} in-process",
                    100.0 * m / t
                ),
                m == 0.0 && (e - e0).abs() <= 0.1 * e0.max(0.01),
            )
        },
    );
    for (n, cap) in [(64, 1.0), (128, 5.0)] {
        line(
            &format!("real time 1 kHz, N = {n}: at most {cap} % missed agent-ticks"),
            n,
            &|w| {
                let pct = 100.0 * f(&w["realtime_missed_ticks"]) / f(&w["realtime_agent_ticks"]);
                (format!("{pct:.2} %"), pct <= cap)
            },
        );
    }
    let ratio = p50("iceoryx2_spin") / p50("iceoryx2_floor");
    s.push_str(&format!(
        "| iceoryx2 spin hop / iceoryx2_floor, p50, at most 1.1x | {ratio:.2}x | {} |\n",
        verdict(ratio <= 1.1)
    ));
    s
}

/// The range of each size's headline figures over its graphs.
fn spread(r: &Value) -> String {
    let mut s = String::from("\nThe spread over the graphs of each size (smallest, median, largest of the rows above; each\nfigure taken apart):\n\n| N | graphs (seeds) | x real time | tick p99 us | context switches per process per tick | 1 kHz missed % | 200 Hz missed % |\n|---|---|---|---|---|---|---|\n");
    for w in r["swarm"].as_array().into_iter().flatten() {
        let gs = graphs(w);
        let range = |get: &dyn Fn(&Value) -> f64, digits: usize| {
            let mut v: Vec<f64> = gs.iter().map(|g| get(g)).collect();
            v.sort_by(f64::total_cmp);
            let m = v[(v.len() - 1) / 2];
            format!(
                "{:.digits$} / {m:.digits$} / {:.digits$}",
                v[0],
                v[v.len() - 1]
            )
        };
        fn pct(m: &'static str, t: &'static str) -> impl Fn(&Value) -> f64 {
            move |g| 100.0 * f(&g[m]) / f(&g[t])
        }
        s.push_str(&format!(
            "| {} | {} ({}) | {} | {} | {} | {} | {} |\n",
            w["n"],
            gs.len(),
            gs.iter().map(|g| seed(g)).collect::<Vec<_>>().join(", "),
            range(&|g| f(&g["realtime_factor"]), 2),
            range(&|g| f(&g["tick_p99_us"]), 1),
            range(
                &|g| f(&g["lockstep_context_switches_per_process_per_tick"]),
                2
            ),
            range(&pct("realtime_missed_ticks", "realtime_agent_ticks"), 2),
            range(
                &pct("realtime_200hz_missed_ticks", "realtime_200hz_agent_ticks"),
                2
            ),
        ));
    }
    s
}

/// The neighbour-read section: the channel `out/J` read by 14 readers, each channel's
/// row, next to the one-hop floor.
fn neighbour_section(r: &Value, command: &str) -> String {
    let nb = &r["neighbour_read"];
    if !nb.is_object() {
        return String::new();
    }
    let mut s = String::from(
        "## Neighbour read: the channel `out/J`, one writer and 14 readers (72-byte message)\n\n",
    );
    s.push_str(&format!(
        "`{}`, {}: what it costs a child to read the newest message of a parent, one writer and 14\nreaders as at N = 128. The writer is a process on CPU 1; the 14 readers are ports of one\nprocess on CPU 0, reading in turn. Each round the writer writes message k (the write cost),\nthen every reader reads it once (the read cost: every read; the first: the round's first\nread, which takes the lines from the writer's core), and one reader polls once more and finds\nnothing new (the empty poll). In ns, each figure with the clock's own cost (row `clock`);\n`shm_pingpong` is the one-hop row above (one-way, half a round trip), for scale.\n\n",
        command,
        r["date"].as_str().unwrap_or("?"),
    ));
    s.push_str("| row | what it measures | read p50 | read p99 | first read p50 | first read p99 | empty poll p50 | write p50 | write p99 | reads |\n|---|---|---|---|---|---|---|---|---|---|\n");
    let ns = |v: &Value| v.as_u64().map_or("-".into(), |x| x.to_string());
    let hop = &r["one_hop"]["shm_pingpong"];
    s.push_str(&format!(
        "| `shm_pingpong` | one hop over raw shared memory (above), one-way | {} | {} | | | | | | {} |\n",
        ns(&hop["p50_ns"]),
        ns(&hop["p99_ns"]),
        hop["samples"]
    ));
    let rows = ["pubsub", "pubsub_newest", "blackboard", "seqlock", "clock"];
    for (name, w) in rows
        .iter()
        .map(|k| (*k, &nb[*k]))
        .filter(|(_, w)| w.is_object())
    {
        if name == "clock" {
            s.push_str(&format!(
                "| `neighbour_read.clock` | {} | {} | {} | | | | | | {} |\n",
                w["what"].as_str().unwrap_or("?"),
                ns(&w["read"]["p50_ns"]),
                ns(&w["read"]["p99_ns"]),
                w["read"]["samples"]
            ));
            continue;
        }
        s.push_str(&format!(
            "| `neighbour_read.{name}` | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            w["what"].as_str().unwrap_or("?"),
            ns(&w["read"]["p50_ns"]),
            ns(&w["read"]["p99_ns"]),
            ns(&w["first_read"]["p50_ns"]),
            ns(&w["first_read"]["p99_ns"]),
            ns(&w["empty_poll"]["p50_ns"]),
            ns(&w["write"]["p50_ns"]),
            ns(&w["write"]["p99_ns"]),
            w["read"]["samples"]
        ));
    }
    let p50 = |k: &str| f(&nb[k]["read"]["p50_ns"]);
    s.push_str(&format!(
        "\nRatios of the read p50: pubsub / blackboard = {:.2}, pubsub / seqlock = {:.2}, blackboard / seqlock = {:.2}.\n\n",
        p50("pubsub") / p50("blackboard"),
        p50("pubsub") / p50("seqlock"),
        p50("blackboard") / p50("seqlock"),
    ));
    s
}

/// The generated part of BENCHMARKS.md from a run's results.
pub fn markdown(r: &Value, command: &str) -> String {
    let mut s = String::new();
    let m = &r["machine"];
    s.push_str("# Benchmarks\n\n");
    s.push_str("Generated by `scripts/bench-latency.sh`; every figure below comes from that one run, with its\n");
    s.push_str("baselines measured in the same run on the same machine. These machines are noisy: compare\n");
    s.push_str("the ratios, not the absolute times.\n\n");
    s.push_str(&format!(
        "- machine: {} cores, {}, kernel {}\n- command: `{command}`\n- date: {}\n\n",
        m["nproc"],
        m["cpu"].as_str().unwrap_or("?"),
        m["kernel"].as_str().unwrap_or("?"),
        r["date"].as_str().unwrap_or("?")
    ));
    s.push_str(
        "## One hop, one-way latency (half a ping-pong round trip, 72-byte neighbour message)\n\n",
    );
    s.push_str("Ping pinned to CPU 0, echo to CPU 1, for every transport alike.\n\n");
    s.push_str("- `shm_pingpong`: two cache lines of raw shared memory, busy-polled: the physical floor.\n");
    s.push_str("- `iceoryx2_floor`: iceoryx2's own publish-subscribe benchmark settings (its default config,\n  one publisher, history 0, buffer 1, safe overflow, loan and send), busy-polled.\n");
    s.push_str("- `iceoryx2_spin`: the swarm's services (its config, 4-sample buffers, loan and send), busy-polled.\n");
    s.push_str("- `iceoryx2_blocking`: the same, then an iceoryx2 event notification the receiver blocks on.\n");
    s.push_str("- `iceoryx2_latch`: the same, then a ring of the receiver's bell in the swarm's latch, on which\n  it sleeps: how the swarm's processes wait.\n");
    s.push_str(
        "- `uds`, `udp`: a Unix datagram socket and UDP on loopback, blocking in `recv`.\n\n",
    );
    s.push_str("| transport | p50 us | p90 us | p99 us | p99.9 us | max us | samples |\n|---|---|---|---|---|---|---|\n");
    for t in [
        "shm_pingpong",
        "iceoryx2_floor",
        "iceoryx2_spin",
        "iceoryx2_blocking",
        "iceoryx2_latch",
        "uds",
        "udp",
    ] {
        let v = &r["one_hop"][t];
        s.push_str(&format!(
            "| {t} | {} | {} | {} | {} | {} | {} |\n",
            us(&v["p50_ns"]),
            us(&v["p90_ns"]),
            us(&v["p99_ns"]),
            us(&v["p999_ns"]),
            us(&v["max_ns"]),
            v["samples"]
        ));
    }
    let ratio = |a: &str, b: &str| {
        let x = f(&r["one_hop"][a]["p50_ns"]);
        let y = f(&r["one_hop"][b]["p50_ns"]);
        format!("{:.2}", x / y)
    };
    s.push_str(&format!(
        "\nRatios of p50: iceoryx2_spin / iceoryx2_floor = {}, iceoryx2_floor / shm_pingpong = {}, iceoryx2_spin / shm_pingpong = {}, iceoryx2_latch / iceoryx2_blocking = {}, uds / iceoryx2_blocking = {}, udp / iceoryx2_blocking = {}.\n\n",
        ratio("iceoryx2_spin", "iceoryx2_floor"),
        ratio("iceoryx2_floor", "shm_pingpong"),
        ratio("iceoryx2_spin", "shm_pingpong"),
        ratio("iceoryx2_latch", "iceoryx2_blocking"),
        ratio("uds", "iceoryx2_blocking"),
        ratio("udp", "iceoryx2_blocking"),
    ));
    s.push_str(&neighbour_section(r, command));
    s.push_str("## Fan-out: the leader's message to K subscribers (one-way, blocking, paced at 1 kHz)\n\n| K | p50 us | p99 us | samples |\n|---|---|---|---|\n");
    for w in r["fanout"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            w["k"],
            us(&w["p50_ns"]),
            us(&w["p99_ns"]),
            w["samples"]
        ));
    }
    s.push_str("\nWith K subscriber processes on 2 cores the later subscribers wait for a core: the tail grows with K/cores.\n\n");
    s.push_str("## The swarm's tick: lockstep processes vs the in-process reference (random directed graphs, adaptive protocol, dt = 1 ms)\n\n");
    s.push_str("| N | seed | placement | ticks | lockstep ticks/s | x real time | tick p50 us | tick p99 us | context switches / tick | per process | in-process ticks/s | in-process / lockstep | wake-up floor ticks/s | lockstep / floor | trajectory identical |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for w in r["swarm"].as_array().into_iter().flatten() {
        for g in graphs(w) {
            let l = f(&g["lockstep_ticks_per_s"]);
            let i = f(&g["in_process_ticks_per_s"]);
            let (floor, of_floor) = match g["wake_floor_ticks_per_s"].as_f64() {
                Some(t) => (format!("{t:.0}"), format!("{:.2}", l / t)),
                None => (String::new(), String::new()),
            };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {:.0} | {:.2} | {:.1} | {:.1} | {:.0} | {:.2} | {:.0} | {:.0} | {floor} | {of_floor} | {} |\n",
                w["n"],
                seed(g),
                g["placement"].as_str().unwrap_or("?"),
                g["ticks"],
                l,
                f(&g["realtime_factor"]),
                f(&g["tick_p50_us"]),
                f(&g["tick_p99_us"]),
                f(&g["lockstep_context_switches_per_tick"]),
                f(&g["lockstep_context_switches_per_process_per_tick"]),
                i,
                i / l,
                g["trajectory_identical"]
            ));
        }
    }
    s.push_str(&spread(r));
    s.push_str("\nN = 4 is the size of the paper's cases (a leader and four followers, 5 processes and the plant).\nPlacement is `swarm.sh`'s default (`--cpus auto`): one core up to 24 followers, every core above.\nContext switches are the machine's, from the moment every agent joined to the plant's exit.\nThe wake-up floor (from N = 25, where the swarm takes every core) is the same graph's lockstep\npattern of sleeps and rings on the swarm's latch, one process per member and a plant, with no\nmessage, law or record (`bench wake-member`): no channel can make a lockstep tick cheaper than\nthat on this machine.\n");
    s.push_str(&targets(r));
    s.push_str("\n## The same graphs in real time\n\n");
    s.push_str("A missed tick is an agent-tick whose command was not at the plant by the tick's deadline (the\nprevious command was held); the age is that of the oldest neighbour message behind a command, in\nms with microsecond resolution. At 1 kHz followers act on the freshest data (`[realtime]\nparent_wait = \"auto\"` waits only at periods of 2 ms and longer); at 200 Hz they wait up to half a\nperiod for their parents' messages of the tick, as lockstep does, and the final error is next to\nthe in-process run of the same graph at that period.\n\n");
    s.push_str("| N | seed | 1 kHz agent-ticks | missed | missed % | late | plant overruns | age p50 ms | age p99 ms | age max ms | 200 Hz missed % | 200 Hz age p50 ms | 200 Hz final error | in-process final error |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for w in r["swarm"].as_array().into_iter().flatten() {
        for g in graphs(w) {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {:.2} | {} | {} | {:.3} | {:.3} | {:.3} | {:.2} | {:.3} | {:.4} | {:.4} |\n",
                w["n"],
                seed(g),
                g["realtime_agent_ticks"],
                g["realtime_missed_ticks"],
                100.0 * f(&g["realtime_missed_ticks"]) / f(&g["realtime_agent_ticks"]),
                g["realtime_late_commands"],
                g["realtime_plant_overruns"],
                f(&g["realtime_age_ms_p50"]),
                f(&g["realtime_age_ms_p99"]),
                f(&g["realtime_age_ms_max"]),
                100.0 * f(&g["realtime_200hz_missed_ticks"]) / f(&g["realtime_200hz_agent_ticks"]),
                f(&g["realtime_200hz_age_ms_p50"]),
                f(&g["realtime_200hz_final_max_error"]),
                f(&g["in_process_200hz_final_max_error"]),
            ));
        }
    }
    s
}

/// Where the generated report starts and ends in BENCHMARKS.md: what lies outside (notes
/// on changes measured with other commands) survives a regeneration.
const BEGIN: &str = "<!-- generated by scripts/bench-latency.sh: begin -->";
const END: &str = "<!-- generated by scripts/bench-latency.sh: end -->";

/// Writes the generated report into `path`, between the markers when the file has them.
pub fn write_markdown(path: &Path, generated: &str) -> Result<()> {
    let old = std::fs::read_to_string(path).unwrap_or_default();
    let block = format!("{BEGIN}\n{generated}{END}\n\n");
    let text = match (old.find(BEGIN), old.find(END)) {
        (Some(b), Some(e)) if b < e => {
            format!(
                "{}{block}{}",
                &old[..b],
                old[e + END.len()..].trim_start_matches('\n')
            )
        }
        _ => block,
    };
    std::fs::write(path, text)?;
    Ok(())
}

/// Where the vehicles' block starts and ends in BENCHMARKS.md: a block of its own, so
/// that a run of only its rows (`--only vehicle,flight`) replaces it and nothing else.
const VEHICLE_BEGIN: &str = "<!-- generated by scripts/bench-latency.sh (vehicles): begin -->";
const VEHICLE_END: &str = "<!-- generated by scripts/bench-latency.sh (vehicles): end -->";

/// The vehicles' block of BENCHMARKS.md: what a quadrotor costs the plant per tick, the
/// 128-follower swarm in process, the paper's flight in lockstep, each next to the double
/// integrator measured in the same run.
pub fn vehicle_markdown(r: &Value, command: &str) -> String {
    let m = &r["machine"];
    let mut s = String::from(
        "## The plant's cost of a quadrotor: Crazyflies against double integrators\n\n",
    );
    s.push_str(&format!(
        "`{command}`, {}, {} cores, {}; every figure next to its double-integrator baseline of\nthe same run.\n\n",
        r["date"].as_str().unwrap_or("?"),
        m["nproc"],
        m["cpu"].as_str().unwrap_or("?"),
    ));
    let v = &r["vehicle_step_us"];
    if v.is_object() {
        let z = &r["zoh_step_us"];
        let fl = &r["fleet_step_us"];
        s.push_str(&format!(
            "One vehicle's step on the states and setpoints of a real flight (`{}` flown in process,\ntake-off first; {} (vehicle, tick) pairs spread evenly over its formation phase, cycled\nthrough). p50 and p99 time each step alone and include the clock's own cost (p50 {} ns);\nthe means come from an untimed pass over the same steps: \"mean\" is the median of the means of\nblocks of 1000 steps (a block in which another process took the core weighs as one sample),\n\"mean, all\" the whole pass's time over its steps. `fleet_step_us` is `Fleet::command` +\n`Fleet::step` of a random {}-follower quadrotor swarm (seed {}, `[vehicle] altitude = 1.0`) per\nvehicle: each tick's time over its {} vehicles, the leader's included, commanded from the same\nswarm flown in process beside it (its mean over blocks of 10 ticks).\n\n",
            v["flight"].as_str().unwrap_or("?"),
            v["trace_pairs"],
            r["clock_ns"]["p50"],
            fl["n"],
            fl["seed"],
            fl["vehicles"],
        ));
        s.push_str("| row | what | p50 us | p99 us | mean us | mean, all us | steps |\n|---|---|---|---|---|---|---|\n");
        for (name, w, what) in [
            (
                "vehicle_step_us",
                v,
                v["what"].as_str().unwrap_or("?").to_string(),
            ),
            (
                "zoh_step_us",
                z,
                z["what"].as_str().unwrap_or("?").to_string(),
            ),
            (
                "fleet_step_us",
                fl,
                format!(
                    "`Fleet::command` + `Fleet::step`, N = {}, per vehicle ({} ticks)",
                    fl["n"], fl["ticks"]
                ),
            ),
        ] {
            s.push_str(&format!(
                "| `{name}` | {what} | {:.3} | {:.3} | {:.4} | {:.4} | {} |\n",
                f(&w["p50"]),
                f(&w["p99"]),
                f(&w["mean"]),
                f(&w["mean_all"]),
                if name == "fleet_step_us" {
                    format!("{}", f(&w["ticks"]) * f(&w["vehicles"]))
                } else {
                    w["steps"].to_string()
                },
            ));
        }
        s.push_str(&format!(
            "\nRatio of the means: vehicle_step_us / zoh_step_us = {:.0}.\n\n",
            f(&v["mean"]) / f(&z["mean"])
        ));
        let ip = &r["in_process_128"];
        s.push_str(&format!(
            "The same {}-follower swarm in process, {} ticks at dt = {} s, as quadrotors and as double\nintegrators (the same file with `model = \"double-integrator\"` and no `[vehicle]`), alternating,\nthe median of each: as a user runs it (`plant_sim::run_in_process`, what `scripts/swarm.sh\n--in-process` does: the run directory, `vehicles.csv` and the ideal double-integrator run beside\nthe flight included), and the bare stepper (`plant_sim::reference::InProcess`'s compute and\nadvance, no record).\n\n",
            ip["n"], ip["ticks"], ip["dt"]
        ));
        s.push_str("| model | in process ticks/s | x real time | runs | stepper ticks/s | stepper x real time |\n|---|---|---|---|---|---|\n");
        let dt = f(&ip["dt"]);
        let runs = |v: &Value| {
            v.as_array()
                .into_iter()
                .flatten()
                .map(|x| format!("{:.0}", f(x)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        for (name, k) in [
            ("quadrotor", "quadrotor"),
            ("double integrator", "double_integrator"),
        ] {
            let st = f(&ip[format!("{k}_stepper_ticks_per_s")]);
            s.push_str(&format!(
                "| {name} | {:.0} | {:.2} | {} | {st:.0} | {:.2} |\n",
                f(&ip[format!("{k}_ticks_per_s")]),
                f(&ip[format!("{k}_x_real_time")]),
                runs(&ip[format!("{k}_runs")]),
                st * dt,
            ));
        }
        let verdict = |ok: bool| if ok { "met" } else { "missed" };
        let (vm, fm, x) = (
            f(&v["mean"]),
            f(&fl["mean"]),
            f(&ip["quadrotor_x_real_time"]),
        );
        s.push_str(&format!(
            "\n| target | measured | |\n|---|---|---|\n| a vehicle's step under 2 us (`vehicle_step_us`, mean) | {vm:.3} us | {} |\n| the same in the fleet of 128 (`fleet_step_us`, mean per vehicle) | {fm:.3} us | {} |\n| 128 Crazyflies in process at 3x real time or more | {x:.2}x | {} |\n\n",
            verdict(vm < 2.0),
            verdict(fm < 2.0),
            verdict(x >= 3.0),
        ));
    }
    let fl = &r["flight_lockstep"];
    if fl.is_object() {
        s.push_str(&format!(
            "The paper's adaptive flight (`graphs/{}`, N = 4, {} ticks at dt = {} s) as a swarm of processes in\nlockstep, on Crazyflies and as double integrators (the same file with `model =\n\"double-integrator\"` and the `[vehicle]` table removed), alternating, {} runs each; ticks/s as\nthe run's summary gives them: the formation's ticks over their wall time (the Crazyflies' take-off,\nflown while the members join, and their landing are outside it; `vehicles.csv` and the ideal\ndouble-integrator run the plant computes beside the flight are in).\n\n",
            fl["graph"].as_str().unwrap_or("?"),
            fl["ticks"],
            fl["dt"],
            fl["rounds"],
        ));
        s.push_str("| model | ticks/s (median) | x real time | runs |\n|---|---|---|---|\n");
        let runs = |v: &Value| {
            v.as_array()
                .into_iter()
                .flatten()
                .map(|x| format!("{:.0}", f(x)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        for (name, k) in [
            ("Crazyflies", "quadrotor"),
            ("double integrators", "double_integrator"),
        ] {
            s.push_str(&format!(
                "| {name} | {:.0} | {:.2} | {} |\n",
                f(&fl[format!("{k}_ticks_per_s")]),
                f(&fl[format!("{k}_x_real_time")]),
                runs(&fl[format!("{k}_runs")]),
            ));
        }
        s.push_str(&format!(
            "\nRatio of the medians: Crazyflies / double integrators = {:.2}; the agents' trajectories of the two\nidentical byte for byte: {}.\n\n",
            f(&fl["quadrotor_ticks_per_s"]) / f(&fl["double_integrator_ticks_per_s"]),
            fl["trajectory_identical"],
        ));
    }
    s
}

/// Writes the vehicles' block into `path`: between its markers when the file has them,
/// else after the main block (or at the end).
pub fn write_vehicle_markdown(path: &Path, generated: &str) -> Result<()> {
    let old = std::fs::read_to_string(path).unwrap_or_default();
    let block = format!("{VEHICLE_BEGIN}\n{generated}{VEHICLE_END}\n\n");
    let text = match (old.find(VEHICLE_BEGIN), old.find(VEHICLE_END)) {
        (Some(b), Some(e)) if b < e => format!(
            "{}{block}{}",
            &old[..b],
            old[e + VEHICLE_END.len()..].trim_start_matches('\n')
        ),
        _ => match old.find(END) {
            Some(e) => {
                let at = e + END.len();
                format!(
                    "{}\n\n{block}{}",
                    &old[..at],
                    old[at..].trim_start_matches('\n')
                )
            }
            None if old.is_empty() => block,
            None => format!("{}\n\n{block}", old.trim_end_matches('\n')),
        },
    };
    std::fs::write(path, text)?;
    Ok(())
}
