//! The soak (`scripts/soak.sh [--minutes M]`): the paper's adaptive case in real time under
//! `swarm.sh --restart on-failure` for M minutes, with a kill -9 of a random member or a
//! random valid live edit at the start of every cycle and a quiet period after it. It
//! checks, and prints:
//!
//! - that the plant's and the supervisor's RSS and open file descriptors stay flat;
//! - that the swarm's files in /dev/shm do not grow;
//! - that every kill is in `summary.json`'s `faults`;
//! - that the formation is back under 0.1 at the end of each quiet period.
//!
//! A command, not a test; `tests/tests/soak.rs` runs a two-minute one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;
use rand::{Rng, SeedableRng};
use swarm_tests::{member_pid, pids_mentioning, root, shipped, shm_files, Procs};

#[derive(Parser)]
#[command(about = "Kill and edit a real-time swarm for minutes; check nothing leaks")]
struct Cli {
    /// how long, minutes (at most a day)
    #[arg(long, default_value_t = 30.0, value_parser = swarm_tests::seconds_flag(0.01..=1440.0))]
    minutes: f64,
    /// one cycle: an action, then quiet, seconds (2 to an hour)
    #[arg(long, default_value_t = 40.0, value_parser = swarm_tests::seconds_flag(2.0..=3600.0))]
    cycle: f64,
    /// the run directory (default: a new one under /tmp)
    #[arg(long)]
    out: Option<PathBuf>,
    /// seed of the random choices
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// print what each cycle will do for this seed and length, and exit
    #[arg(long)]
    plan: bool,
}

/// What one cycle does at its start.
#[derive(Debug, Clone, PartialEq)]
enum Action {
    /// kill -9 of this member (`leader` or `agent-I`)
    Kill(String),
    /// a live edit to the `k`-th of the two edge sets the graph is not flying now
    Edit(usize),
}

/// The actions of `cycles` cycles for `seed`: a pure function of both, so that a seed's
/// soak can be read before it is flown (`--plan`) and the suite's seed checked for what it
/// kills.
fn plan(seed: u64, cycles: usize) -> Vec<Action> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..cycles)
        .map(|_| {
            if rng.gen_bool(0.5) {
                Action::Kill(match rng.gen_range(0..5) {
                    0 => "leader".to_string(),
                    i => format!("agent-{i}"),
                })
            } else {
                Action::Edit(rng.gen_range(0..EDGE_SETS.len() - 1))
            }
        })
        .collect()
}

/// Valid live edits: the paper's edges and two other graphs that reach every follower.
const EDGE_SETS: [&str; 3] = [
    r#"edges = ["0 -> 1", "1 -> 2", "2 -> 3", "1 -> 4", "2 -> 4"]"#,
    r#"edges = ["0 -> 1", "1 -> 2", "0 -> 3", "1 -> 4", "2 -> 4"]"#,
    r#"edges = ["0 -> 1", "0 -> 2", "2 -> 3", "1 -> 4", "2 -> 4"]"#,
];

/// RSS (kB) and open file descriptors of a process.
fn usage(pid: u32) -> Option<(u64, usize)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())?;
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count();
    Some((rss, fds))
}

/// `max_i |e_i|` at the last whole recorded tick of the trajectory written so far (the
/// plant writes whole ticks at least once a second).
fn current_error(out: &Path) -> Option<(f64, f64)> {
    use std::io::{Read, Seek, SeekFrom};
    // the end of the file is enough: a few hundred recorded ticks
    let mut f = std::fs::File::open(out.join("trajectory.csv")).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(1 << 16))).ok()?;
    let mut tail = Vec::new();
    f.read_to_end(&mut tail).ok()?;
    let text = String::from_utf8_lossy(&tail);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<f64> = l
                .split(',')
                .take(6)
                .filter_map(|v| v.parse().ok())
                .collect();
            (c.len() == 6).then_some(c)
        })
        .collect();
    let last = rows.iter().rposition(|r| r[1] == 0.0)?;
    let tick = &rows[last..];
    if tick.len() < 5 {
        // the last tick is cut short: take the one before
        let before = rows[..last].iter().rposition(|r| r[1] == 0.0)?;
        return error_of(&rows[before..last]);
    }
    error_of(&tick[..5])
}

fn error_of(tick: &[Vec<f64>]) -> Option<(f64, f64)> {
    let x0 = tick.first()?;
    let worst = tick[1..]
        .iter()
        .map(|r| (2..6).map(|c| (r[c] - x0[c]).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    Some((x0[0], worst))
}

fn save_by_rename(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("toml.swp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)?;
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let name = format!("soak-{}", std::process::id());
    let out = cli
        .out
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(&name));
    std::fs::create_dir_all(&out)?;
    let seconds = cli.minutes * 60.0;
    let cycles = (seconds / cli.cycle).floor().max(1.0) as usize;
    let duration = cycles as f64 * cli.cycle + 15.0;
    let actions = plan(cli.seed, cycles);
    if cli.plan {
        for (c, a) in actions.iter().enumerate() {
            match a {
                Action::Kill(who) => println!("cycle {c}: kill -9 {who}"),
                Action::Edit(k) => println!("cycle {c}: edit to the other edge set {k}"),
            }
        }
        return Ok(());
    }
    let text = shipped("paper-adaptive.toml")
        .lines()
        .map(|l| {
            if l.starts_with("name = ") {
                format!("name = \"{name}\"\n")
            } else if l.starts_with("duration = ") {
                format!("duration = {duration}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect::<String>();
    let graph = out.join(format!("{name}.toml"));
    std::fs::write(&graph, &text)?;
    let run = out.join("run");
    let mut procs = Procs::new(&graph);
    let script = procs.spawn(
        "swarm.sh",
        Command::new(root().join("scripts/swarm.sh"))
            .args(["--restart", "on-failure", "--realtime", "--no-plots"])
            .arg(&graph)
            .arg("--out")
            .arg(&run)
            .env("SWARM_NO_BUILD", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    let log = run.join("plant-sim.log");
    let started = Instant::now();
    while !std::fs::read_to_string(&log).is_ok_and(|t| t.contains("every agent joined")) {
        if started.elapsed() > Duration::from_secs(60) {
            bail!("the swarm did not start within 60 s: {}", log.display());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let t0 = Instant::now();
    let plant = member_pid(&run, "plant-sim");
    // let the formation settle and the processes reach their working size first
    std::thread::sleep(Duration::from_secs(10));
    let first = (usage(plant), usage(script), shm_files(&name));
    let mut kills: Vec<(String, f64)> = Vec::new();
    let mut checks: Vec<(String, bool)> = Vec::new();
    let mut graph_text = text.clone();
    for (c, action) in actions.iter().enumerate() {
        let cycle_start = t0 + Duration::from_secs_f64(10.0 + c as f64 * cli.cycle);
        while Instant::now() < cycle_start {
            std::thread::sleep(Duration::from_millis(50));
        }
        let what = if let Action::Kill(who) = action {
            let pid = member_pid(&run, who);
            // SAFETY: kill(2) on a member of the swarm this command started.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            kills.push((who.clone(), t0.elapsed().as_secs_f64()));
            format!("kill -9 {who} (pid {pid})")
        } else {
            let current = graph_text
                .lines()
                .find(|l| l.starts_with("edges = "))
                .context("the graph has its edges on one line")?
                .to_string();
            let others: Vec<&str> = EDGE_SETS
                .iter()
                .copied()
                .filter(|e| *e != current)
                .collect();
            let Action::Edit(k) = action else {
                unreachable!("a kill is handled above")
            };
            let to = others[*k];
            graph_text = graph_text.replace(&current, to);
            save_by_rename(&graph, &graph_text)?;
            format!("edit: {to}")
        };
        // the quiet period: the formation must be back under 0.1 at its end
        let quiet_end = cycle_start + Duration::from_secs_f64(cli.cycle - 1.0);
        while Instant::now() < quiet_end {
            std::thread::sleep(Duration::from_millis(100));
        }
        let (t, e) = current_error(&run).context("reading the trajectory")?;
        let ok = e < 0.1;
        println!(
            "cycle {c}: {what}; at t = {t:.1} s max error {e:.4} {}",
            if ok { "ok" } else { "NOT BACK UNDER 0.1" }
        );
        checks.push((format!("cycle {c}: back under 0.1 after {what}"), ok));
    }
    let last = (usage(plant), usage(script), shm_files(&name));
    let status = procs.wait("swarm.sh", Duration::from_secs_f64(duration + 120.0));
    let flat = |a: Option<(u64, usize)>, b: Option<(u64, usize)>, who: &str| -> (String, bool) {
        match (a, b) {
            (Some((r0, f0)), Some((r1, f1))) => (
                format!("{who}: RSS {r0} -> {r1} kB, fds {f0} -> {f1}"),
                r1 <= r0 + r0 / 5 + 2048 && f1 <= f0 + 2,
            ),
            _ => (format!("{who}: not measured ({a:?} -> {b:?})"), false),
        }
    };
    checks.push(flat(first.0, last.0, "plant-sim"));
    checks.push(flat(first.1, last.1, "swarm.sh"));
    // every restarted writer's old channel (out/J/<pid>) must be gone by the end of its
    // cycle: not one file more than before the first kill
    // by kind (the file's extension: connection, data, dynamic, ...), since a restarted
    // process's files have new names
    let kinds = |files: &[String]| -> BTreeMap<String, usize> {
        let mut m = BTreeMap::new();
        for f in files {
            let kind = f.rsplit_once('.').map_or("-", |(_, k)| k).to_string();
            *m.entry(kind).or_insert(0) += 1;
        }
        m
    };
    // A subscriber keeps the connection of a publisher that died, up to iceoryx2's room
    // for expired connections (4, links/iceoryx2/src/node.rs), so that it can still read
    // what it was sent: after a kill the plant's cmd/J subscriber may hold one connection
    // file more, at most 4 for each member however often it is killed. Every other kind
    // of file must not grow at all.
    let mut kills_of: BTreeMap<&str, usize> = BTreeMap::new();
    for (who, _) in &kills {
        *kills_of.entry(who).or_insert(0) += 1;
    }
    let kept_room: usize = kills_of.values().map(|k| (*k).min(4)).sum();
    let (a, b) = (kinds(&first.2), kinds(&last.2));
    let grew: Vec<String> = b
        .iter()
        .filter(|(k, n)| a.get(*k).copied().unwrap_or(0) < **n)
        .map(|(k, n)| format!("{k} {} -> {n}", a.get(k).copied().unwrap_or(0)))
        .collect();
    let within = b.iter().all(|(k, n)| {
        let was = a.get(k).copied().unwrap_or(0);
        *n <= was + if k == "connection" { kept_room } else { 0 }
    });
    checks.push((
        format!(
            "/dev/shm files of the swarm: {} -> {}{} (expired connections allowed: {kept_room})",
            first.2.len(),
            last.2.len(),
            if grew.is_empty() {
                String::new()
            } else {
                format!(", more of: {}", grew.join(", "))
            }
        ),
        within,
    ));
    checks.push((format!("swarm.sh exit: {status}"), status.success()));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json"))?)?;
    let faults = summary["faults"].as_array().cloned().unwrap_or_default();
    let mut killed_members: Vec<&String> = kills.iter().map(|(w, _)| w).collect();
    killed_members.sort();
    killed_members.dedup();
    for who in killed_members {
        let agent: u64 = if who == "leader" {
            0
        } else {
            who[6..].parse()?
        };
        let dead = faults
            .iter()
            .filter(|f| f["agent"] == agent && f["event"] == "dead")
            .count();
        let killed = kills.iter().filter(|(w, _)| w == who).count();
        checks.push((
            format!("{who}: killed {killed} time(s), {dead} dead event(s) in faults"),
            dead >= killed,
        ));
    }
    // before the guard's drop, which would clean what the swarm left: the swarm itself
    // must have released everything, the dead members' leftovers included
    let running = pids_mentioning(&graph.to_string_lossy());
    checks.push((
        format!("processes of the swarm left running: {running:?}"),
        running.is_empty(),
    ));
    let left = shm_files(&name);
    checks.push((
        format!(
            "/dev/shm after the end, before any clean: {} files",
            left.len()
        ),
        left.is_empty(),
    ));
    drop(procs);
    let failed = checks.iter().filter(|c| !c.1).count();
    println!(
        "\nsoak of {:.1} min, {cycles} cycles of {} s, {} kills; run directory {}",
        cli.minutes,
        cli.cycle,
        kills.len(),
        run.display()
    );
    for (what, ok) in &checks {
        println!("  [{}] {what}", if *ok { "ok" } else { "FAIL" });
    }
    if failed > 0 {
        bail!("{failed} check(s) failed");
    }
    println!("soak clean");
    Ok(())
}
