//! The swarm across hosts: every host a network namespace with its own addresses, its own
//! `/dev/shm` and its own iceoryx2 records (scripts/netns-hosts.sh, as root), joined by
//! veth pairs and a Linux bridge, so that the Zenoh bridges are the only path between
//! hosts. The paper's adaptive case split over three hosts flies the single-host
//! trajectory byte for byte; a cut link is reported, survived and repaired; a host cut
//! off for 3 s has its followers flown on their own law by the plant and the formation
//! holds (scripts/bench-host-cut.sh, one run); a host with a
//! certificate of another authority is refused. The namespaces are removed even when a
//! test fails. The tests of this file run one at a time: a real-time swarm must not share
//! the two cores with another.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use swarm_tests::*;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The three-host variant of the paper's adaptive case, renamed.
fn three_hosts(dir: &Path, name: &str, duration: Option<f64>) -> PathBuf {
    write_graph(dir, &shipped("paper-adaptive-3hosts.toml"), name, duration)
}

/// [`three_hosts`] over TLS with mutual authentication, the certificates made by
/// scripts/certs.sh in `dir/certs`.
fn three_hosts_tls(dir: &Path, name: &str, duration: Option<f64>) -> PathBuf {
    let text_of = shipped("paper-adaptive-3hosts.toml")
        .replace("\"tcp/", "\"tls/")
        .replace("[plant]", "[tls]\ndir = \"certs\"\n\n[plant]");
    let graph = write_graph(dir, &text_of, name, duration);
    certs(&graph, &[]);
    graph
}

/// Runs scripts/certs.sh on `graph` with `args`.
fn certs(graph: &Path, args: &[&str]) {
    let out = Command::new(root().join("scripts/certs.sh"))
        .arg(graph)
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "certs.sh: {}", text(&out.stderr));
}

/// The trajectory.csv of the paper's adaptive case on one host (`duration` as given).
fn single_host_trajectory(dir: &Path, duration: Option<f64>) -> Vec<u8> {
    let name = unique_name("mh1");
    let single = write_graph(dir, &shipped("paper-adaptive.toml"), &name, duration);
    let single_out = dir.join("single");
    let mut procs = Procs::new(&single);
    spawn_swarm(&mut procs, &single, &single_out);
    for (label, s) in procs.wait_all(Duration::from_secs(300)) {
        assert!(s.success(), "{label} of the single-host run: {s}");
    }
    let a = std::fs::read(single_out.join("trajectory.csv")).unwrap();
    assert!(a.len() > 100_000, "a trajectory of {} bytes", a.len());
    a
}

/// Removes the namespaces of a netns-hosts.sh run (named `<tag>-<host>`, the tag `fs<pid>`
/// or the caller's `SWARM_NETNS_TAG`) if it could not: a SIGKILLed script runs no trap.
struct Namespaces(String);

impl Drop for Namespaces {
    fn drop(&mut self) {
        let prefix = format!("{}-", self.0);
        let list = Command::new("ip").args(["netns", "list"]).output();
        if let Ok(list) = list {
            for line in String::from_utf8_lossy(&list.stdout).lines() {
                let ns = line.split_whitespace().next().unwrap_or("");
                if ns.starts_with(&prefix) {
                    let _ = Command::new("ip").args(["netns", "del", ns]).status();
                }
            }
        }
    }
}

/// Runs `scripts/netns-hosts.sh graph --out out [args]` to its end (at most `limit`).
fn netns_hosts(graph: &Path, out: &Path, args: &[&str], limit: Duration) -> Output {
    netns_hosts_with(graph, out, args, limit, |_, _| {})
}

/// [`netns_hosts`], calling `meanwhile(procs, pid)` once the script runs (its pid names
/// its namespaces, `fs<pid>-<host>`).
fn netns_hosts_with(
    graph: &Path,
    out: &Path,
    args: &[&str],
    limit: Duration,
    meanwhile: impl FnOnce(&mut Procs, u32),
) -> Output {
    assert!(
        unsafe { libc::geteuid() } == 0,
        "the multi-host tests build network namespaces and need root (CI runs as root)"
    );
    let mut procs = Procs::new(graph);
    let stdout = out.join("netns.out");
    let stderr = out.join("netns.err");
    std::fs::create_dir_all(out).unwrap();
    let pid = procs.spawn(
        "netns-hosts",
        Command::new(root().join("scripts/netns-hosts.sh"))
            .arg(graph)
            .arg("--out")
            .arg(out)
            .args(args)
            .env("SWARM_NO_BUILD", "1")
            .stdout(std::fs::File::create(&stdout).unwrap())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .stdin(Stdio::null()),
    );
    let _ns = Namespaces(format!("fs{pid}"));
    meanwhile(&mut procs, pid);
    let status = procs.wait("netns-hosts", limit);
    Output {
        status,
        stdout: std::fs::read(&stdout).unwrap_or_default(),
        stderr: std::fs::read(&stderr).unwrap_or_default(),
    }
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn report(out: &Path, host: &str) -> serde_json::Value {
    let p = out.join(host).join(format!("bridge-{host}.json"));
    serde_json::from_str(
        &std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .expect("bridge report is JSON")
}

fn count(v: &serde_json::Value, side: &str, service: &str) -> u64 {
    v[side][service].as_u64().unwrap_or(0)
}

#[test]
fn three_hosts_fly_the_single_host_trajectory_byte_for_byte() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique_name("mh3");
    let dir = TempDir::new(&name);
    let graph = three_hosts(&dir, &name, None);
    let out = dir.join("hosts");
    let client_out = dir.join("client.jsonl");
    let client_err = dir.join("client.err");
    let mut client_status = None;
    // its Rust twin, the example a user copies (examples/zenoh_neighbours.rs), built by
    // `cargo test --workspace` like every example
    let rust_client = bin("examples/zenoh_neighbours");
    let rust_out = dir.join("rust-client.jsonl");
    let rust_err = dir.join("rust-client.err");
    let mut rust_status = None;
    let run = netns_hosts_with(&graph, &out, &[], Duration::from_secs(600), |procs, pid| {
        // an outside client, Zenoh's own Python API, in the ground host's namespace
        let ns = format!("fs{pid}-ground");
        await_netns(&ns, Duration::from_secs(60));
        // the Rust one first: it starts in milliseconds, Python in a second, and it takes
        // ten times as many messages, so that the two overlap
        procs.spawn(
            "rust-client",
            Command::new("ip")
                .args(["netns", "exec", &ns])
                .arg(&rust_client)
                .args([
                    "--connect",
                    "tcp/10.31.0.1:7447",
                    "--swarm",
                    &name,
                    "--parent",
                    "1",
                ])
                .args(["--count", "3000", "--timeout", "120"])
                .stdout(std::fs::File::create(&rust_out).unwrap())
                .stderr(std::fs::File::create(&rust_err).unwrap()),
        );
        procs.spawn(
            "client",
            Command::new("ip")
                .args(["netns", "exec", &ns])
                .arg(root().join("target/venv/bin/python"))
                .arg(root().join("tests/readers/zenoh_neighbours.py"))
                .args([
                    "--connect",
                    "tcp/10.31.0.1:7447",
                    "--swarm",
                    &name,
                    "--parent",
                    "1",
                ])
                .args(["--count", "300", "--timeout", "120"])
                .stdout(std::fs::File::create(&client_out).unwrap())
                .stderr(std::fs::File::create(&client_err).unwrap()),
        );
        client_status = Some(procs.wait("client", Duration::from_secs(180)));
        rust_status = Some(procs.wait("rust-client", Duration::from_secs(180)));
    });
    assert!(
        run.status.success(),
        "the three-host run failed:\n{}\n{}",
        text(&run.stdout),
        text(&run.stderr)
    );
    let client_status = client_status.unwrap();
    assert!(
        client_status.success(),
        "the outside Zenoh client failed: {}",
        std::fs::read_to_string(&client_err).unwrap_or_default()
    );
    let rust_status = rust_status.unwrap();
    assert!(
        rust_status.success(),
        "the Rust Zenoh client (examples/zenoh_neighbours.rs) failed: {}",
        std::fs::read_to_string(&rust_err).unwrap_or_default()
    );

    // the same swarm on one host
    let a = single_host_trajectory(&dir, None);
    let b = std::fs::read(out.join("ground/trajectory.csv")).unwrap();
    assert!(
        a == b,
        "the three-host trajectory differs from the single-host one"
    );
    drop(b);

    let s = summary(&out.join("ground"));
    assert_eq!(s["complete"], true);
    assert_eq!(s["faults"].as_array().unwrap().len(), 0, "{}", s["faults"]);
    let hosts = s["hosts"].as_array().expect("summary.json has hosts");
    let names: Vec<&str> = hosts.iter().map(|h| h["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["ground", "air1", "air2"]);
    assert_eq!(hosts[2]["members"], serde_json::json!([3, 4]));
    assert!(hosts[0]["remote_age_ms"].is_null());
    for h in &hosts[1..] {
        let age = &h["remote_age_ms"];
        let (p50, max) = (age["p50"].as_f64().unwrap(), age["max"].as_f64().unwrap());
        assert!(p50 > 0.0 && p50 <= max, "{h}");
    }

    // every message between hosts went through the bridges, and every one arrived: what
    // one host's bridge sent is what the other's received
    let ticks = s["ticks"].as_u64().unwrap();
    let (g, a1, a2) = (
        report(&out, "ground"),
        report(&out, "air1"),
        report(&out, "air2"),
    );
    for (i, host) in [(2, &a1), (3, &a2), (4, &a2)] {
        let st = format!("state/{i}");
        let cmd = format!("cmd/{i}");
        assert!(count(&g, "sent", &st) > ticks, "{g}");
        assert_eq!(count(&g, "sent", &st), count(host, "received", &st), "{st}");
        // a member's hellos before the link is up, and its heartbeats after the plant's
        // host has gone, find nobody: every command of every tick did arrive
        let (sent, got) = (count(host, "sent", &cmd), count(&g, "received", &cmd));
        assert!(
            got > ticks && got <= sent,
            "{cmd}: {sent} sent, {got} received"
        );
    }
    // out/1 goes to air1 (child 2) and air2 (child 4); out/2 from air1 to air2
    assert_eq!(count(&g, "sent", "out/1"), count(&a1, "received", "out/1"));
    assert_eq!(count(&g, "sent", "out/1"), count(&a2, "received", "out/1"));
    assert_eq!(count(&a1, "sent", "out/2"), count(&a2, "received", "out/2"));
    // edges that stay on a host never cross: 0 -> 1 is ground's own
    assert_eq!(count(&g, "sent", "out/0"), 0);
    assert!(g["refused"].as_object().unwrap().is_empty(), "{g}");

    // what the outside client decoded from the layout of docs/multi-host.md "The wire
    // contract" is follower 1's state, as trajectory.csv has it (its offset is 0, so
    // xbar_1 = x_1)
    let csv = String::from_utf8(a).unwrap();
    let rows: std::collections::HashMap<String, Vec<f64>> = csv
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1) == Some("1"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].to_string(),
                f[2..6].iter().map(|x| x.parse().unwrap()).collect(),
            )
        })
        .collect();
    let msgs: Vec<serde_json::Value> = std::fs::read_to_string(&client_out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(msgs.len(), 300);
    let mut matched = 0;
    for (m, next) in msgs.iter().zip(msgs.iter().skip(1)) {
        assert_eq!(
            (m["sender"].as_u64(), m["layout"].as_u64()),
            (Some(1), Some(u64::from(wire::msg::LAYOUT))),
            "{m}"
        );
        assert_eq!(
            next["tick"].as_u64().unwrap(),
            m["tick"].as_u64().unwrap() + 1,
            "{m} {next}"
        );
    }
    for m in &msgs {
        let k = m["tick"].as_u64().unwrap();
        if let Some(x) = rows.get(&format!("{:.3}", k as f64 * 0.001)) {
            let xbar: Vec<f64> = m["xbar"].as_array().unwrap()[..4]
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(&xbar, x, "tick {k}");
            matched += 1;
        }
    }
    assert!(
        matched >= 25,
        "only {matched} of the client's messages fell on recorded ticks"
    );

    // the Rust client decoded the same: consecutive ticks of follower 1, its state as
    // trajectory.csv has it, and on the ticks both clients got, the Python client's JSON
    // to the last bit
    let rust: Vec<serde_json::Value> = std::fs::read_to_string(&rust_out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rust.len(), 3000);
    for (m, next) in rust.iter().zip(rust.iter().skip(1)) {
        assert_eq!(
            (m["sender"].as_u64(), m["layout"].as_u64()),
            (Some(1), Some(u64::from(wire::msg::LAYOUT))),
            "{m}"
        );
        assert_eq!(
            next["tick"].as_u64().unwrap(),
            m["tick"].as_u64().unwrap() + 1,
            "{m} {next}"
        );
    }
    let mut recorded = 0;
    for m in &rust {
        let k = m["tick"].as_u64().unwrap();
        if let Some(x) = rows.get(&format!("{:.3}", k as f64 * 0.001)) {
            let xbar: Vec<f64> = m["xbar"].as_array().unwrap()[..4]
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(&xbar, x, "Rust client, tick {k}");
            recorded += 1;
        }
    }
    assert!(
        recorded >= 250,
        "only {recorded} of the Rust client's messages fell on recorded ticks"
    );
    let by_tick: std::collections::HashMap<u64, &serde_json::Value> = rust
        .iter()
        .map(|m| (m["tick"].as_u64().unwrap(), m))
        .collect();
    let mut same = 0;
    for m in &msgs {
        if let Some(r) = by_tick.get(&m["tick"].as_u64().unwrap()) {
            assert_eq!(*r, m, "the Rust and the Python client differ");
            same += 1;
        }
    }
    assert!(
        same >= 100,
        "the two clients got only {same} ticks in common (Python from tick {}, Rust from {})",
        msgs[0]["tick"],
        rust[0]["tick"]
    );
}

/// Polls `check` every 20 ms until it gives a value, at most `limit` (then fails, saying
/// what was awaited and, from `check`'s last look, what there was instead).
fn await_until<T>(what: &str, limit: Duration, mut check: impl FnMut() -> Result<T, String>) -> T {
    let deadline = std::time::Instant::now() + limit;
    loop {
        match check() {
            Ok(v) => return v,
            Err(seen) => assert!(
                std::time::Instant::now() < deadline,
                "no {what} within {limit:?}{seen}"
            ),
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until network namespace `ns` exists.
fn await_netns(ns: &str, limit: Duration) {
    await_until(&format!("namespace {ns}"), limit, || {
        let list = Command::new("ip").args(["netns", "list"]).output().unwrap();
        String::from_utf8_lossy(&list.stdout)
            .lines()
            .any(|l| l.split_whitespace().next() == Some(ns))
            .then_some(())
            .ok_or_else(String::new)
    })
}

/// The longest a cut host may take to be connected again once its cable is back, s. The
/// docs say "within milliseconds"; a run of the 3 s cut below (2026-12-24, its logs) had
/// ground's bridge see air2's token back 0.2 to 0.3 s after the cable. The code's worst
/// case is about a second: air2's bridge dials again at least every second (Zenoh's
/// `connect/retry`, `period_max_ms` 1000 in links/bridge/src/main.rs), and an attempt
/// under way when the cable returns waits at most for the kernel's next ARP solicitation
/// (1 s apart) before its SYN goes out; the TCP handshake, Zenoh's open and the token
/// across a veth pair then take milliseconds. Twice that, for a loaded machine.
const RECONNECT_S: f64 = 2.0;

/// `HH:MM:SS.ffffff` as seconds since midnight.
fn seconds_of_day(hms: &str) -> f64 {
    let mut parts = hms.split(':').map(|p| {
        p.parse::<f64>()
            .unwrap_or_else(|e| panic!("{hms:?} is no time of day: {e}"))
    });
    let (h, m, s) = (parts.next(), parts.next(), parts.next());
    match (h, m, s, parts.next()) {
        (Some(h), Some(m), Some(s), None) => h * 3600.0 + m * 60.0 + s,
        _ => panic!("{hms:?} is no time of day"),
    }
}

#[test]
fn a_cut_link_is_reported_survived_and_repaired() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique_name("mhcut");
    let dir = TempDir::new(&name);
    let graph = three_hosts(&dir, &name, Some(20.0));
    let out = dir.join("hosts");
    // air2's cable is pulled 6 s into the run, for 5 s (longer than the bridges' 2 s lease)
    let run = netns_hosts(
        &graph,
        &out,
        &["--cut", "air2:6:5", "--", "--realtime"],
        Duration::from_secs(300),
    );
    assert!(
        run.status.success(),
        "the run with a cut link failed:\n{}\n{}",
        text(&run.stdout),
        text(&run.stderr)
    );
    let s = summary(&out.join("ground"));
    assert_eq!(s["complete"], true);
    let faults = s["faults"].as_array().unwrap();
    let at = |event: &str, who: &dyn Fn(&serde_json::Value) -> bool| {
        faults
            .iter()
            .find(|f| f["event"] == event && who(f))
            .and_then(|f| f["t"].as_f64())
    };
    let air2 = |f: &serde_json::Value| f["host"] == "air2" && f["agent"].is_null();
    let lost = at("host_lost", &air2).unwrap_or_else(|| panic!("no host_lost of air2: {faults:?}"));
    let back = at("host_back", &air2).unwrap_or_else(|| panic!("no host_back of air2: {faults:?}"));
    assert!(lost < back, "{faults:?}");
    // air2 is back within a second or so of its cable (docs/multi-host.md "A lost host":
    // "within milliseconds"), from the script's wall clock at the cable's return to the
    // plant's bridge's log of air2's token back (both UTC)
    let said = text(&run.stderr);
    let cable = said
        .lines()
        .find(|l| l.contains("host air2's link is back at"))
        .and_then(|l| l.rsplit_once('(')?.1.strip_suffix(" UTC)"))
        .map(seconds_of_day)
        .unwrap_or_else(|| panic!("netns-hosts.sh did not say when the cable came back:\n{said}"));
    let log = std::fs::read_to_string(out.join("ground/bridge.log")).unwrap();
    let connected = log
        .lines()
        .skip_while(|l| !l.contains("host air2 is lost"))
        .find(|l| l.contains("host air2 is connected"))
        .and_then(|l| l.split_whitespace().next()?.split_once('T'))
        .and_then(|(_, time)| time.strip_suffix('Z'))
        .map(seconds_of_day)
        .unwrap_or_else(|| {
            panic!("ground's bridge never logged air2 lost, then connected:\n{log}")
        });
    let repair = (connected - cable).rem_euclid(86_400.0);
    assert!(
        repair < RECONNECT_S,
        "air2 connected again {repair:.3} s after its cable came back (at most {RECONNECT_S} s)"
    );
    for agent in [3, 4] {
        let me = |f: &serde_json::Value| f["agent"] == agent;
        let dead = at("dead", &me).unwrap_or_else(|| panic!("agent {agent} not dead: {faults:?}"));
        let rejoined = at("rejoined", &me)
            .unwrap_or_else(|| panic!("agent {agent} never rejoined: {faults:?}"));
        // the members' commands may come back a status period before the host's status
        assert!(lost <= dead && dead < rejoined, "{faults:?}");
    }
    // only air2 was cut: ground and air1 never lose each other, and their agents never
    // die (they did, one lease after air2, while both sides of a pair dialled and Zenoh's
    // TCP link lingered on close: docs/multi-host.md "A lost host")
    assert!(
        !faults
            .iter()
            .any(|f| f["event"] == "host_lost" && f["host"] != "air2"),
        "{faults:?}"
    );
    assert!(
        !faults
            .iter()
            .any(|f| f["event"] == "dead" && matches!(f["agent"].as_i64(), Some(1 | 2))),
        "{faults:?}"
    );
    let hosts = s["hosts"].as_array().unwrap();
    assert!(hosts[1]["remote_age_ms"]["p50"].as_f64().unwrap() > 0.0);
}

#[test]
fn a_host_with_a_certificate_of_another_authority_is_refused() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique_name("mhtls");
    let dir = TempDir::new(&name);
    let graph = three_hosts_tls(&dir, &name, Some(3.0));
    // air2 gets a pair of its own name from an authority of its own
    let rogue = dir.join("rogue");
    certs(&graph, &["--dir", rogue.to_str().unwrap()]);
    for f in ["air2.pem", "air2.key"] {
        std::fs::copy(rogue.join(f), dir.join("certs").join(f)).unwrap();
    }
    let out = dir.join("hosts");
    let run = netns_hosts(
        &graph,
        &out,
        &["--", "--startup-timeout", "6"],
        Duration::from_secs(300),
    );
    assert!(!run.status.success(), "a swarm with a rogue host flew");
    let plant = std::fs::read_to_string(out.join("ground/plant-sim.out")).unwrap_or_default()
        + &std::fs::read_to_string(out.join("ground/swarm.err")).unwrap_or_default();
    assert!(
        plant.contains("host air2 (agent-3, agent-4)")
            && plant.contains("not connected to the plant's host: air2 ("),
        "the plant should name the host that is missing:\n{plant}"
    );
    let ground = std::fs::read_to_string(out.join("ground/bridge.log")).unwrap();
    assert!(ground.contains("host air1 said hello"), "{ground}");
    assert!(!ground.contains("host air2 is connected"), "{ground}");
    // nothing of the swarm reached air2's agents: they never had a state
    let g = report(&out, "ground");
    let a2 = report(&out, "air2");
    assert_eq!(count(&a2, "received", "state/3"), 0, "{a2}");
    assert_eq!(count(&g, "received", "cmd/3"), 0, "{g}");
}

#[test]
fn a_host_with_another_graph_file_is_refused_by_name() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique_name("mhgraph");
    let dir = TempDir::new(&name);
    let graph = three_hosts(&dir, &name, Some(3.0));
    // air2's copy differs in one value, as a file edited on one machine only would
    let other = dir.join("air2-copy");
    std::fs::create_dir_all(&other).unwrap();
    let theirs = three_hosts(&other, &name, Some(4.0));
    let out = dir.join("hosts");
    let graph_of = format!("air2={}", theirs.display());
    let run = netns_hosts(
        &graph,
        &out,
        &["--graph-of", &graph_of, "--", "--startup-timeout", "6"],
        Duration::from_secs(300),
    );
    assert!(!run.status.success(), "a swarm with a differing file flew");
    // both sides refuse, each naming both hosts
    let ground = std::fs::read_to_string(out.join("ground/bridge.log")).unwrap();
    assert!(
        ground.contains(
            "refusing host air2: host \"air2\" runs another graph file than host \"ground\""
        ),
        "{ground}"
    );
    assert!(ground.contains("host air1 said hello"), "{ground}");
    let air2 = std::fs::read_to_string(out.join("air2/bridge.err")).unwrap();
    assert!(
        air2.contains(
            "refusing host ground: host \"ground\" runs another graph file than host \"air2\""
        ),
        "{air2}"
    );
    let plant = std::fs::read_to_string(out.join("ground/plant-sim.out")).unwrap_or_default()
        + &std::fs::read_to_string(out.join("ground/swarm.err")).unwrap_or_default();
    assert!(
        plant.contains("host air2 (agent-3, agent-4)"),
        "the plant should name the host that is missing:\n{plant}"
    );
    // nothing crossed between the refused host and the others
    let g = report(&out, "ground");
    let a2 = report(&out, "air2");
    assert_eq!(count(&a2, "received", "state/3"), 0, "{a2}");
    assert_eq!(count(&g, "received", "cmd/3"), 0, "{g}");
    let refused = g["from"]
        .as_array()
        .and_then(|f| f.iter().find(|h| h["name"] == "air2"))
        .map(|h| h["refused_hello"].clone());
    assert!(
        refused.is_some_and(|r| r.as_str().is_some_and(|r| r.contains("another graph file"))),
        "ground's report should keep why air2 was refused: {g}"
    );
}

#[test]
fn lockstep_over_tls_flies_the_single_host_trajectory() {
    // Zenoh 1.10's TLS link raced its reader and writer on one rustls connection
    // (vendor/README.md): agents went silent every second and a bridge crashed within
    // 35 s; 20 s of the paper's case showed the stalls
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique_name("mhtlsrun");
    let dir = TempDir::new(&name);
    let graph = three_hosts_tls(&dir, &name, Some(20.0));
    let out = dir.join("hosts");
    let run = netns_hosts(&graph, &out, &[], Duration::from_secs(300));
    assert!(
        run.status.success(),
        "the three-host run over TLS failed:\n{}\n{}",
        text(&run.stdout),
        text(&run.stderr)
    );
    let s = summary(&out.join("ground"));
    assert_eq!(s["complete"], true);
    assert_eq!(s["faults"].as_array().unwrap().len(), 0, "{}", s["faults"]);
    let b = std::fs::read(out.join("ground/trajectory.csv")).unwrap();
    let a = single_host_trajectory(&dir, Some(20.0));
    assert!(
        a == b,
        "the trajectory over TLS differs from the single-host one"
    );
}

/// Waits until `path` contains `what`, at most `limit`; returns the file's text.
fn await_text(path: &Path, what: &str, limit: Duration) -> String {
    await_until(&format!("{what:?} in {}", path.display()), limit, || {
        let t = std::fs::read_to_string(path).unwrap_or_default();
        if t.contains(what) {
            Ok(t)
        } else {
            Err(format!(":\n{t}"))
        }
    })
}

#[test]
fn a_dead_bridge_loses_its_host_and_its_members_give_up() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique_name("mhbridge");
    let dir = TempDir::new(&name);
    let graph = three_hosts(&dir, &name, Some(30.0));
    let out = dir.join("hosts");
    let run = netns_hosts_with(&graph, &out, &[], Duration::from_secs(300), |_, _| {
        // 5 s into the flight, air2's bridge is killed (the script started it: its pid
        // is in air2's swarm.err)
        await_text(
            &out.join("ground/plant-sim.log"),
            "sim time 5 s",
            Duration::from_secs(120),
        );
        let err = await_text(
            &out.join("air2/swarm.err"),
            "swarm-bridge (pid ",
            Duration::from_secs(10),
        );
        let pid: i32 = err
            .split("swarm-bridge (pid ")
            .nth(1)
            .and_then(|r| r.split(')').next())
            .and_then(|p| p.parse().ok())
            .expect("the bridge's pid in air2's swarm.err");
        // SAFETY: kill has no memory preconditions; the pid is a child of our script
        assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    });
    // air2's part fails (its bridge was killed, its agents gave up): the others fly on
    assert!(
        !run.status.success(),
        "air2's host should report its bridge"
    );
    let s = summary(&out.join("ground"));
    assert_eq!(s["complete"], true, "{s}");
    let faults = s["faults"].as_array().unwrap();
    let lost = faults
        .iter()
        .find(|f| f["event"] == "host_lost")
        .unwrap_or_else(|| panic!("no host_lost in {faults:?}"));
    assert_eq!(lost["host"], "air2", "{lost}");
    for a in [3, 4] {
        assert!(
            faults
                .iter()
                .any(|f| f["event"] == "dead" && f["agent"] == a),
            "agent {a} not dead: {faults:?}"
        );
    }
    assert!(
        !faults
            .iter()
            .any(|f| f["event"] == "dead" && [1, 2].contains(&f["agent"].as_u64().unwrap_or(0))),
        "only air2's agents die: {faults:?}"
    );
    // air2's agents knew their bridge's word on the plant was stale and stopped waiting
    for a in [3, 4] {
        let e = std::fs::read_to_string(out.join(format!("air2/agent-{a}.err"))).unwrap();
        assert!(e.contains("nothing from the plant"), "agent {a}: {e}");
    }
}

/// The largest formation error `|xbar_i - x_0|` of `graph`'s followers in `dir`'s
/// trajectory.csv between simulated times `from` and `to`, and when (as `summary.json`
/// measures it: position off its offset and velocity, every follower).
fn peak_error(dir: &Path, graph: &Path, from: f64, to: f64) -> (f64, f64) {
    let swarm = topology::Swarm::load(graph).expect("valid graph");
    let d = swarm.dim;
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let rows = csv.lines().skip(1).map(|l| {
        let f: Vec<&str> = l.split(',').collect();
        let agent: usize = f[1].parse().unwrap();
        let x: Vec<f64> = f[2..2 + 2 * d].iter().map(|v| v.parse().unwrap()).collect();
        (f[0].parse::<f64>().unwrap(), agent, x)
    });
    let (mut peak, mut when) = (0.0f64, f64::NAN);
    let mut leader = vec![0.0; 2 * d];
    for (t, agent, x) in rows {
        if t < from || t > to {
            continue;
        }
        if agent == 0 {
            leader = x;
            continue;
        }
        let off = &swarm.followers[agent - 1].offset;
        let e = (0..2 * d)
            .map(|k| x[k] - off.get(k).copied().unwrap_or(0.0) - leader[k])
            .map(|c| c * c)
            .sum::<f64>()
            .sqrt();
        if e > peak {
            (peak, when) = (e, t);
        }
    }
    (peak, when)
}

/// air2 (followers 3 and 4) cut off for 3 s in a real-time run once the formation has
/// settled, as `scripts/bench-host-cut.sh --runs 1 --policy law` flies it (docs/faults.md
/// "A host cut off" has its 16 runs beside `"brake"`): the shipped graph's
/// `dead_follower = "law"` has the plant fly followers 3 and 4 on their own law from the
/// moment their commands are 50 ms old until they are back, so the formation is below 0.1
/// within 10 s of air2's return (under `"brake"` it took 13 to 20 s). What could make it
/// pass without the takeover is ruled out: the plant must have flown both followers for
/// the whole cut, and the cut must have been seen (host lost and back, both agents dead
/// and rejoined).
#[test]
fn a_host_cut_off_for_3_s_is_flown_on_by_the_plant_and_the_formation_holds() {
    const RECOVERY: f64 = 10.0;
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique_name("mhlaw");
    let dir = TempDir::new(&name);
    let out = dir.join("bench");
    let tag = format!("ft{:06}", std::process::id() % 1_000_000);
    let _ns = Namespaces(tag.clone());
    // the script names its graph out/<policy>-<run>/graph.toml: what it starts is ours
    let mut procs = Procs::new(&out.join("law-1/graph.toml"));
    let stderr = dir.join("bench.err");
    procs.spawn(
        "bench-host-cut",
        Command::new(root().join("scripts/bench-host-cut.sh"))
            // 30 s: the formation must hold for 10 s after air2's return at about 18 s
            .args([
                "--runs",
                "1",
                "--policy",
                "law",
                "--duration",
                "30",
                "--out",
            ])
            .arg(&out)
            .env("SWARM_NO_BUILD", "1")
            .env("SWARM_NETNS_TAG", &tag)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .stdin(Stdio::null()),
    );
    let status = procs.wait("bench-host-cut", Duration::from_secs(300));
    let said = std::fs::read_to_string(&stderr).unwrap_or_default();
    assert!(status.success(), "bench-host-cut.sh failed:\n{said}");
    let results = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    let r: serde_json::Value = serde_json::from_str(results.trim()).expect("one JSON line");
    let ground = out.join("law-1/hosts/ground");
    let s = summary(&ground);
    assert_eq!(s["complete"], true, "{s}");
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["fault_policy"]["dead_follower"], "law");
    let faults = s["faults"].as_array().unwrap();
    let at = |event: &str, who: &dyn Fn(&serde_json::Value) -> bool| {
        faults
            .iter()
            .find(|f| f["event"] == event && who(f))
            .and_then(|f| f["t"].as_f64())
    };
    let air2 = |f: &serde_json::Value| f["host"] == "air2" && f["agent"].is_null();
    let lost = at("host_lost", &air2).unwrap_or_else(|| panic!("no host_lost of air2: {faults:?}"));
    let back = at("host_back", &air2).unwrap_or_else(|| panic!("no host_back of air2: {faults:?}"));
    assert!(15.0 <= lost && lost < back, "{faults:?}");
    assert_eq!(
        (r["lost"].as_f64(), r["back"].as_f64()),
        (Some(lost), Some(back))
    );
    let taken = s["taken_over"]
        .as_array()
        .expect("taken_over in summary.json");
    for agent in [3, 4] {
        let me = |f: &serde_json::Value| f["agent"] == agent;
        let dead = at("dead", &me).unwrap_or_else(|| panic!("agent {agent} not dead: {faults:?}"));
        let rejoined = at("rejoined", &me)
            .unwrap_or_else(|| panic!("agent {agent} never rejoined: {faults:?}"));
        assert!(dead < rejoined, "{faults:?}");
        let t = taken
            .iter()
            .find(|t| t["agent"] == agent)
            .unwrap_or_else(|| panic!("the plant never flew agent {agent}: {taken:?}"));
        let (first, last) = (
            t["first_t"].as_f64().unwrap(),
            t["last_t"].as_f64().unwrap(),
        );
        // from 50 ms after its last command (2 s before it went silent) to its return
        let silent = at("silent", &me).unwrap_or(dead);
        let timeout = s["fault_policy"]["command_timeout"].as_f64().unwrap();
        assert!(
            first <= silent - timeout + 0.1 && last >= rejoined - 0.1,
            "agent {agent}: flown by the plant from {first} to {last} s, last heard at {} s, rejoined at {rejoined} s",
            silent - timeout
        );
        assert!(
            t["ticks"].as_f64().unwrap() * 0.001 >= last - first - 0.1,
            "{t}"
        );
    }
    // only air2's followers were flown by the plant (real time may hold one a moment more)
    assert!(
        taken
            .iter()
            .all(|t| [3, 4].contains(&t["agent"].as_u64().unwrap())
                || t["ticks"].as_u64().unwrap() < 200),
        "{taken:?}"
    );
    let end = s["duration"].as_f64().unwrap();
    let graph = out.join("law-1/graph.toml");
    let (peak, peak_at) = peak_error(&ground, &graph, lost, end);
    let settled = s["settled_0_1_at"].as_f64().unwrap_or_else(|| {
        panic!(
            "the formation never came back below 0.1 (final max error {}, peak {peak:.3} at {peak_at} s; air2 lost at {lost} s, back at {back} s)",
            s["final_max_error"]
        )
    });
    let recovery = (settled - back).max(0.0);
    assert_eq!(r["recovery_s"].as_f64(), Some(recovery), "{r}");
    eprintln!(
        "air2 cut: lost at {lost} s, back at {back} s; peak error {peak:.3} at {peak_at} s after the loss; max error < 0.1 from {settled} s: {recovery:.3} s after the return\n{said}"
    );
    assert!(
        recovery <= RECOVERY,
        "the formation took {recovery:.3} s after air2's return to be back below 0.1, more than {RECOVERY} s (peak {peak:.3} at {peak_at} s)"
    );
}

/// The paper's adaptive case with its agents' vehicles Crazyflies at 1 m (`model =
/// "quadrotor"`, `[vehicle]` with the defaults), as text: `file` is the one-host or the
/// three-host graph.
fn as_quadrotors(file: &str) -> String {
    shipped(file)
        .replace("model = \"double-integrator\"", "model = \"quadrotor\"")
        .replace("[leader]", "[vehicle]\naltitude = 1.0\n\n[leader]")
}

#[test]
fn three_hosts_fly_quadrotors_as_one_host_does() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique_name("mhq3");
    let dir = TempDir::new(&name);
    let graph = write_graph(
        &dir,
        &as_quadrotors("paper-adaptive-3hosts.toml"),
        &name,
        Some(6.0),
    );
    let out = dir.join("hosts");
    let run = netns_hosts(&graph, &out, &[], Duration::from_secs(300));
    assert!(
        run.status.success(),
        "the three-host quadrotor run failed:\n{}\n{}",
        text(&run.stdout),
        text(&run.stderr)
    );
    let single_name = unique_name("mhq1");
    let single = write_graph(
        &dir,
        &as_quadrotors("paper-adaptive.toml"),
        &single_name,
        Some(6.0),
    );
    let single_out = dir.join("single");
    let mut procs = Procs::new(&single);
    spawn_swarm(&mut procs, &single, &single_out);
    for (label, s) in procs.wait_all(Duration::from_secs(300)) {
        assert!(s.success(), "{label} of the single-host run: {s}");
    }
    for file in ["trajectory.csv", "vehicles.csv"] {
        let a = std::fs::read(single_out.join(file)).unwrap();
        let b = std::fs::read(out.join("ground").join(file)).unwrap();
        assert!(a.len() > 10_000, "{file}: {} bytes", a.len());
        assert!(
            a == b,
            "the three-host {file} differs from the single-host one"
        );
    }
    let (s1, s3) = (summary(&single_out), summary(&out.join("ground")));
    assert_eq!(s1["vehicles"], s3["vehicles"]);
    assert!(s3["vehicles"]["per_agent"].as_array().unwrap().len() == 5);
}

/// `scripts/bench-multihost.sh` with short options: its one hop over a veth pair and the
/// paper's case on one, two and three namespace hosts run to the end and write every key
/// of its JSON and its block of BENCHMARKS.md. A smoke test of the benchmark, which
/// asserts no figure (the benchmark's own command prints them).
#[test]
fn bench_multihost_sh_runs_every_part_and_writes_its_figures() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    assert!(
        // SAFETY: geteuid(2) has no preconditions.
        unsafe { libc::geteuid() } == 0,
        "the multi-host benchmark needs root (network namespaces)"
    );
    let dir = TempDir::new(&unique_name("benchmh"));
    let (json, md) = (dir.join("bench.json"), dir.join("BENCH.md"));
    let run = Command::new(root().join("scripts/bench-multihost.sh"))
        .args(["--runs", "1", "--count", "200", "--out"])
        .arg(&json)
        .arg("--markdown")
        .arg(&md)
        .env("SWARM_NO_BUILD", "1")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "bench-multihost.sh: {}\n{}",
        run.status,
        text(&run.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for hop in ["zenoh_veth", "udp_veth"] {
        for k in ["p50_ns", "p99_ns", "max_ns"] {
            let x = &v["one_hop"][hop][k];
            assert!(
                x.as_f64().is_some_and(|x| x > 0.0),
                "one_hop.{hop}.{k} = {x}"
            );
        }
        assert_eq!(v["one_hop"][hop]["samples"], 200, "one_hop.{hop}.samples");
    }
    let rows = v["multihost"].as_array().unwrap();
    assert_eq!(
        rows.iter()
            .map(|r| r["hosts"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [1, 2, 3]
    );
    for r in rows {
        assert!(
            r["ticks_per_s_median"].as_f64().is_some_and(|x| x > 0.0),
            "{r}"
        );
        assert_eq!(r["faults"], 0, "a clean run has no faults: {r}");
    }
    let block = std::fs::read_to_string(&md).unwrap();
    assert!(block.contains("<!-- generated by scripts/bench-multihost.sh: begin -->"));
    assert!(block.contains("| 3 |"), "{block}");
}
