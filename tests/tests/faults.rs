//! Processes die mid-run (SIGKILL) or stop answering (SIGSTOP): the rest of the swarm flies
//! on, `summary.json` says what happened, and a restarted process rejoins and the formation
//! reconverges. Every swarm has its own name; every process is reaped by the guard.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use swarm_tests::*;

/// The runs are driven by log lines, and lockstep is fast: generous limits, never sleeps.
const LIMIT: Duration = Duration::from_secs(120);

/// `scripts/swarm.sh --restart on-failure` on `graph`, as a user starts a supervised swarm.
fn supervised(procs: &mut Procs, graph: &Path, out: &Path, extra: &[&str]) {
    std::fs::create_dir_all(out).unwrap();
    let err = std::fs::File::create(out.with_extension("err")).unwrap();
    procs.spawn(
        "swarm.sh",
        Command::new(root().join("scripts/swarm.sh"))
            .args(["--restart", "on-failure", "--no-plots"])
            .args(extra)
            .arg(graph)
            .arg("--out")
            .arg(out)
            .env("SWARM_NO_BUILD", "1")
            .stdout(Stdio::null())
            .stderr(err),
    );
}

/// `(t, agent, event)` of every entry of `faults` in a summary.
fn faults(s: &serde_json::Value) -> Vec<(f64, u64, String)> {
    s["faults"]
        .as_array()
        .expect("summary.json has faults")
        .iter()
        .map(|e| {
            (
                e["t"].as_f64().unwrap(),
                e["agent"].as_u64().unwrap(),
                e["event"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// The time of the first `event` of `agent`.
fn at(f: &[(f64, u64, String)], agent: u64, event: &str) -> f64 {
    f.iter()
        .find(|(_, a, e)| *a == agent && e == event)
        .unwrap_or_else(|| panic!("no {event} of agent {agent} in {f:?}"))
        .0
}

fn log(out: &Path, label: &str) -> String {
    std::fs::read_to_string(out.join(format!("{label}.log"))).unwrap_or_default()
}

/// The paper's adaptive case, renamed, with `extra` appended (a `[faults]` section).
fn graph(dir: &Path, name: &str, duration: f64, extra: &str) -> std::path::PathBuf {
    let text = shipped("paper-adaptive.toml") + extra;
    write_graph(dir, &text, name, Some(duration))
}

/// Kills follower 2 once the plant is past 5 s and waits until the plant has taken the
/// restarted one back; checks the other followers ran on, the same processes throughout.
/// Returns the killed pid.
fn kill_follower_2_and_await_rejoin(out: &Path) -> u32 {
    let plant = out.join("plant-sim.log");
    await_log(&plant, "sim time 5 s", LIMIT);
    let others: Vec<u32> = [1, 3, 4]
        .iter()
        .map(|i| member_pid(out, &format!("agent-{i}")))
        .collect();
    let first = member_pid(out, "agent-2");
    kill9(first);
    await_log(&plant, "fault: agent-2 rejoined", LIMIT);
    for pid in &others {
        assert!(alive(*pid), "the other followers run on, never restarted");
    }
    first
}

/// Follower 2's death and rejoin in `summary.json` (their times), after checking the
/// formation was back below 0.1 within `bound` simulated seconds of the rejoin.
fn rejoined_within(s: &serde_json::Value, bound: f64) -> (f64, f64) {
    let f = faults(s);
    let (dead, rejoined) = (at(&f, 2, "dead"), at(&f, 2, "rejoined"));
    assert!(5.0 <= dead && dead < rejoined, "{f:?}");
    let end = s["duration"].as_f64().unwrap();
    assert!(
        rejoined + bound < end,
        "the rejoin at {rejoined} s came too late to check the bound"
    );
    let settled = s["settled_0_1_at"].as_f64().expect("reconverged");
    eprintln!(
        "agent 2 dead at {dead} s, rejoined at {rejoined} s; max error < 0.1 from {settled} s"
    );
    assert!(
        settled <= rejoined + bound,
        "max error below 0.1 only from {settled} s, more than {bound} s after the rejoin at {rejoined} s"
    );
    (dead, rejoined)
}

/// Agent 2 (parents: 1; children: 3, 4, and the only parent of 3) is killed at 5 s; the
/// supervisor starts it again, it rejoins, and the formation reconverges within the bound.
/// Then the leader is killed after the formation settled: its followers keep the formation
/// about it (the error never again reaches 0.1), and it rejoins too. Policies: the plant
/// zeroes a dead follower's input, the neighbours hold its last message.
#[test]
fn lockstep_flies_on_past_a_killed_follower_and_leader_and_takes_them_back() {
    // reconvergence after a rejoin, simulated seconds: the rejoined follower restarts
    // gamma_hat and alpha from the file, and its adaptive gain must grow again
    const BOUND: f64 = 40.0;
    let name = unique_name("fault-lockstep");
    let dir = TempDir::new(&name);
    let g = graph(
        &dir,
        &name,
        160.0,
        "\n[faults]\ndead_follower = \"zero\"\nsilent_neighbour = \"hold\"\n",
    );
    let out = dir.join("run");
    let mut procs = Procs::new(&g);
    // paced, so that the supervisor's restart (a second or two of wall time on a loaded
    // machine) lands mid-run, not after a lockstep run that flies at 40x real time
    supervised(&mut procs, &g, &out, &["--pace", "5"]);
    let first = kill_follower_2_and_await_rejoin(&out);
    assert_ne!(member_pid(&out, "agent-2"), first, "a new process rejoined");
    let plant = out.join("plant-sim.log");
    await_log(&plant, "sim time 80 s", LIMIT);
    kill9(member_pid(&out, "leader"));
    await_log(&plant, "fault: leader rejoined", LIMIT);
    let status = procs.wait("swarm.sh", LIMIT * 3);
    assert!(status.success(), "swarm.sh: {status}");

    let s = summary(&out);
    assert_eq!(s["ticks"], 160_000, "the run went to the end");
    let (dead, rejoined) = rejoined_within(&s, BOUND);
    let f = faults(&s);
    // agent 3 hears only agent 2: cut off from the leader while 2 was dead
    assert!(at(&f, 3, "cut_off") == dead && at(&f, 3, "reconnected") == rejoined);
    let (ldead, lback) = (at(&f, 0, "dead"), at(&f, 0, "rejoined"));
    assert!(80.0 <= ldead && ldead < lback, "{f:?}");
    let settled = s["settled_0_1_at"].as_f64().unwrap();
    assert!(
        settled < ldead,
        "the formation held about the dead leader: below 0.1 from {settled} s, leader died at {ldead} s"
    );
    assert!(log(&out, "agent-2").contains("joining a running swarm at tick"));
    assert!(log(&out, "agent-3").contains("neighbour agent-2 is dead"));
    assert!(log(&out, "agent-3").contains("holding its last message"));
    assert!(log(&out, "agent-1").contains("neighbour leader is dead"));
    assert!(log(&out, "agent-1").contains("neighbour leader is back"));
    assert_eq!(s["fault_policy"]["dead_follower"], "zero");
    procs.assert_swarm_released(&name);
}

/// The same against the wall clock at 1 kHz, with the default policies: a killed follower
/// is braked to rest by the plant (`dead_follower = "brake"`) and dropped by its
/// neighbours, the supervisor restarts it, and the formation is back below 0.1 within the
/// bound.
#[test]
fn real_time_flies_on_past_a_killed_follower_and_takes_it_back() {
    const BOUND: f64 = 25.0;
    let name = unique_name("fault-realtime");
    let dir = TempDir::new(&name);
    let g = graph(&dir, &name, 36.0, "");
    let out = dir.join("run");
    let mut procs = Procs::new(&g);
    supervised(&mut procs, &g, &out, &["--realtime"]);
    kill_follower_2_and_await_rejoin(&out);
    let status = procs.wait("swarm.sh", LIMIT);
    assert!(status.success(), "swarm.sh: {status}");

    let s = summary(&out);
    assert_eq!(s["mode"], "realtime");
    rejoined_within(&s, BOUND);
    assert!(s["realtime"]["agents"][2]["missed_ticks"].as_u64().unwrap() > 0);
    assert!(log(&out, "agent-4").contains("dropping it from zeta"));
    assert_eq!(s["fault_policy"]["dead_follower"], "brake");
    procs.assert_swarm_released(&name);
}

/// A follower that stops answering (SIGSTOP) but whose process lives: its children give it
/// up after `neighbour_timeout`, the plant after `command_timeout`, the run goes on, the
/// plant flying the follower's own law meanwhile (`dead_follower = "law"`: in lockstep
/// from the tick it gives it up, never before); when it continues (SIGCONT) it catches up
/// with the plant's tick and is taken back, and the plant stops flying it.
#[test]
fn lockstep_never_hangs_on_a_silent_follower_and_takes_it_back() {
    let name = unique_name("fault-silent");
    let dir = TempDir::new(&name);
    let g = graph(
        &dir,
        &name,
        60.0,
        "\n[faults]\nneighbour_timeout = 0.3\ncommand_timeout = 1.0\ndead_follower = \"law\"\n",
    );
    let out = dir.join("run");
    let mut procs = Procs::new(&g);
    spawn_swarm(&mut procs, &g, &out);
    let plant = out.join("plant-sim.log");
    await_log(&plant, "sim time 5 s", LIMIT);
    let two = member_pid(&out, "agent-2");
    signal(two, libc::SIGSTOP);
    await_log(&plant, "fault: agent-2 silent", LIMIT);
    // agent 3 waits for 2 from the next tick the plant sends (if 2 stopped after its
    // message of this tick, 3 had that one): it must give 2 up while 2 is still stopped
    await_log(
        &out.join("agent-3.log"),
        "neighbour agent-2 silent for",
        LIMIT,
    );
    signal(two, libc::SIGCONT);
    await_log(&plant, "fault: agent-2 back", LIMIT);
    for (label, status) in procs.wait_all(LIMIT) {
        assert!(status.success(), "{label}: {status}");
    }
    let s = summary(&out);
    assert_eq!(s["ticks"], 60_000);
    let f = faults(&s);
    let (silent, back) = (at(&f, 2, "silent"), at(&f, 2, "back"));
    assert!(silent < back, "{f:?}");
    assert!(!f.iter().any(|(_, _, e)| e == "dead"), "{f:?}");
    // the plant flew agent 2 from the tick it gave it up to the tick before its return,
    // and no one else
    let taken = s["taken_over"].as_array().expect("taken_over");
    assert_eq!(taken.len(), 1, "{taken:?}");
    let t = &taken[0];
    assert_eq!(t["agent"], 2);
    assert_eq!(t["first_t"].as_f64(), Some(silent), "{t} {f:?}");
    assert!(
        (t["last_t"].as_f64().unwrap() - (back - 0.001)).abs() < 1e-9,
        "{t} {f:?}"
    );
    assert_eq!(
        t["ticks"].as_u64(),
        Some(((back - silent) / 0.001).round() as u64),
        "{t}"
    );
    assert!(log(&out, "agent-3").contains("neighbour agent-2 silent for"));
    assert!(log(&out, "agent-2").contains("the plant went on without this agent"));
    procs.assert_swarm_released(&name);
}

/// The plant itself dies (kill -9) mid-run: the other processes notice within seconds and
/// exit, the last of them freeing the swarm's shared memory; `trajectory.csv` holds whole
/// ticks up to its last write (at least once a second), and `plant-sim summarize` turns
/// it into a summary marked incomplete, with figures.
#[test]
fn a_killed_plant_leaves_a_readable_run_and_a_swarm_that_exits() {
    let name = unique_name("fault-plant");
    let dir = TempDir::new(&name);
    let g = graph(&dir, &name, 600.0, "");
    let out = dir.join("run");
    let mut procs = Procs::new(&g);
    spawn_swarm_with(&mut procs, &g, &out, &["--realtime"]);
    let plant = out.join("plant-sim.log");
    await_log(&plant, "sim time 5 s", LIMIT);
    kill9(member_pid(&out, "plant-sim"));
    let killed = std::time::Instant::now();
    for (label, status) in procs.wait_all(Duration::from_secs(30)) {
        if label != "plant-sim" {
            assert_eq!(
                status.code(),
                Some(1),
                "{label} ends with an error: {status}"
            );
        }
    }
    let took = killed.elapsed();
    assert!(
        took < Duration::from_secs(15),
        "the members took {took:?} to go"
    );
    assert!(
        log(&out, "agent-1").contains("the plant (plant-sim) is not running"),
        "{}",
        log(&out, "agent-1")
    );
    assert!(shm_files(&name).is_empty(), "left {:?}", shm_files(&name));
    assert!(!out.join("summary.json").exists());

    let run = Command::new(bin("plant-sim"))
        .arg("summarize")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{run:?}");
    assert!(stdout.contains("INCOMPLETE"), "{stdout}");
    let s = summary(&out);
    assert_eq!(s["complete"], false);
    assert_eq!(s["mode"], "realtime");
    // flushed at least once a second: of the 5 s flown, 4 or more are on disk
    let ticks = s["ticks"].as_u64().unwrap();
    assert!((4000..60_000).contains(&ticks), "ticks {ticks}");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert_eq!(rows % 5, 0, "whole ticks of 5 agents: {rows} rows");
    assert!(out.join("figures/errors.png").exists());
    drop(procs);
}
