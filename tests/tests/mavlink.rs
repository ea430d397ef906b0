//! The hardware path end to end: the swarm flies simulated MAVLink vehicles (`vehicle-sim`,
//! PX4 and ArduPilot) over UDP through `scripts/swarm.sh`, with `vehicle-plant` in
//! the plant's place, while ArduPilot's pymavlink sits on the wire of one vehicle and
//! checks what the swarm sends it (`tests/readers/mavlink_tap.py`). The paper's adaptive
//! flight must take off, converge and land with tracking errors within 2x of the same
//! case on the direct quadrotor plant; a second flight breaks every safety rule once.
//! Every swarm has its own name and its own ports; every process is reaped.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

use swarm_tests::*;

/// UDP ports per flight: vehicles send to `base + i` and listen on `base + 40 + i` (as
/// PX4 SITL instances do from 14540), the tapped vehicle's ground is at `base + 20 + i`.
const PORTS_PER_FLIGHT: u16 = 100;
static NEXT_SLOT: AtomicU16 = AtomicU16::new(0);

/// A base port whose whole block is free now, distinct per test of this run and, by the
/// pid, per run.
fn free_base() -> u16 {
    // below the kernel's ephemeral ports (32768 and up), above the MAVSDK test's blocks
    const FIRST: u16 = 20_000;
    const BLOCKS: u16 = 120;
    let first = (std::process::id() % u32::from(BLOCKS)) as u16;
    for _ in 0..BLOCKS {
        let slot = (first + NEXT_SLOT.fetch_add(1, Ordering::SeqCst)) % BLOCKS;
        let base = FIRST + slot * PORTS_PER_FLIGHT;
        let free = (0..60).all(|o| UdpSocket::bind(("0.0.0.0", base + o)).is_ok());
        if free {
            return base;
        }
    }
    panic!("no free block of UDP ports");
}

/// The shipped MAVLink flight with this test's name and ports; each vehicle `i` of
/// `tapped` is reached through its tap at `base + 20 + i`. `edit` changes the text before it is written.
fn flight_graph(
    dir: &Path,
    name: &str,
    base: u16,
    tapped: &[usize],
    edit: impl Fn(String) -> String,
) -> PathBuf {
    let mut text = shipped("paper-adaptive-flight-mavlink.toml");
    for i in 0..5u16 {
        let port = if tapped.contains(&usize::from(i)) {
            base + 20 + i
        } else {
            base + i
        };
        text = text.replace(
            &format!("\"udpin:0.0.0.0:{}\"", 14540 + i),
            &format!("\"udpin:127.0.0.1:{port}\""),
        );
    }
    write_graph(dir, &edit(text), name, None)
}

/// Starts the simulated vehicles of `graph` (those in `only`, or all).
/// Returns its pid.
fn spawn_sitl(
    procs: &mut Procs,
    label: &str,
    graph: &Path,
    base: u16,
    only: Option<&str>,
    log: &Path,
) -> u32 {
    let mut c = Command::new(bin("vehicle-sim"));
    c.arg(graph).args(["--base-port", &base.to_string()]);
    if let Some(o) = only {
        c.args(["--only", o]);
    }
    let log = std::fs::File::create(log).unwrap();
    procs.spawn(label, c.stdout(Stdio::null()).stderr(log))
}

/// Starts the pymavlink tap `label` on vehicle `i`'s wire (its files `label.*` in `dir`),
/// with `extra` arguments; returns once it listens.
fn spawn_tap(
    procs: &mut Procs,
    dir: &Path,
    label: &str,
    base: u16,
    i: u16,
    fence: ([f64; 3], [f64; 3]),
    extra: &[&str],
) {
    let ready = dir.join(format!("{label}.ready"));
    let err = dir.join(format!("{label}.err"));
    let triple = |p: [f64; 3]| format!("{},{},{}", p[0], p[1], p[2]);
    procs.spawn(
        label,
        Command::new(python())
            .arg(root().join("tests/readers/mavlink_tap.py"))
            .args(["--listen", &format!("127.0.0.1:{}", base + i)])
            .args(["--ground", &format!("127.0.0.1:{}", base + 20 + i)])
            .args(["--target", &(i + 1).to_string()])
            .args(["--rate", "50", "--feedback", "reference", "--dim", "2"])
            .arg(format!("--fence-min={}", triple(fence.0)))
            .arg(format!("--fence-max={}", triple(fence.1)))
            .args(extra)
            .arg("--ready")
            .arg(&ready)
            .stdout(std::fs::File::create(dir.join(format!("{label}.json"))).unwrap())
            .stderr(std::fs::File::create(&err).unwrap()),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    while !ready.exists() {
        assert!(
            procs.running(label),
            "the tap exited: {}",
            std::fs::read_to_string(&err).unwrap_or_default()
        );
        assert!(Instant::now() < deadline, "the tap did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Tap `label`'s JSON report, once it has exited by itself after the landing.
fn tap_report(procs: &mut Procs, label: &str, dir: &Path) -> serde_json::Value {
    let status = procs.wait(label, Duration::from_secs(60));
    let text = std::fs::read_to_string(dir.join(format!("{label}.json"))).unwrap_or_default();
    let r: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| {
        panic!(
            "the tap printed no report ({e}): {text}\n{}",
            std::fs::read_to_string(dir.join(format!("{label}.err"))).unwrap_or_default()
        )
    });
    eprintln!("pymavlink on a vehicle's wire ({label}): {r}");
    assert!(
        status.success(),
        "pymavlink refused what the swarm sent ({label}): {}",
        r["problems"]
    );
    r
}

/// CLOCK_MONOTONIC now, s: the clock of the tap's report (Python's time.monotonic()).
fn monotonic() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given and nothing else
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

const FENCE: ([f64; 3], [f64; 3]) = ([-3.0, -1.0, 0.0], [3.0, 5.0, 2.0]);

#[test]
fn the_paper_adaptive_flight_flies_over_mavlink_within_2x_of_the_direct_plant() {
    let name = unique_name("mav-paper");
    let dir = TempDir::new(&name);
    let base = free_base();
    let tapped = 2;
    let graph = flight_graph(&dir, &name, base, &[tapped], |t| t);
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    let _ = spawn_sitl(
        &mut procs,
        "sitl",
        &graph,
        base,
        None,
        &dir.join("sitl.log"),
    );
    spawn_tap(&mut procs, &dir, "tap", base, tapped as u16, FENCE, &[]);
    procs.spawn(
        "swarm.sh",
        swarm_sh(&graph, &out)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("swarm.err")).unwrap()),
    );
    // the stand-in is a real-time plant, and asks the kernel for what one asks
    let asks = realtime_plant_asks(&out, "vehicle-plant", Duration::from_secs(120));
    let status = procs.wait("swarm.sh", Duration::from_secs(240));
    assert!(
        status.success(),
        "swarm.sh failed: {}",
        std::fs::read_to_string(dir.join("swarm.err")).unwrap_or_default()
    );
    let tap = tap_report(&mut procs, "tap", &dir);
    assert!(tap["setpoint_rate_hz"].as_f64().unwrap() >= 50.0, "{tap}");
    assert_eq!(tap["outside_fence"], 0);

    let s = summary(&out);
    assert_eq!(s["complete"], true);
    assert_realtime_plant(&asks, &s, false);
    assert!(
        s["final_max_error"].as_f64().unwrap() < 0.1,
        "not converged: {}",
        s["final_max_error"]
    );
    for i in 0..5 {
        let e = vehicle_events(&s, i);
        for step in ["connected", "armed", "at_start", "land", "disarmed"] {
            assert!(e.iter().any(|x| x == step), "agent {i}: no {step} in {e:?}");
        }
        for bad in ["hold", "fence_hold", "link_silent", "pilot_took_over"] {
            assert!(!e.iter().any(|x| x == bad), "agent {i}: {bad} in {e:?}");
        }
    }

    // the same file on the plant's own quadrotors, which holds each setpoint for the
    // period of the same setpoint_rate
    within_2x_of_the_direct_plant(&graph, &s, &dir, "over MAVLink");
}

/// Agent `i`'s event names after the first `after` (all of them when `after` is absent).
fn events_after(e: &[String], after: &str) -> Vec<String> {
    match e.iter().position(|x| x == after) {
        Some(k) => e[k + 1..].to_vec(),
        None => Vec::new(),
    }
}

#[test]
fn every_safety_rule_holds_in_one_flight() {
    // The shipped flight for 30 s, in a fence that the leader's zigzag leaves at y = 1
    // (about t = 15 s; the followers fly 0.6 m and more north of it); at t = 5 s follower
    // 3's agent is killed, follower 1's vehicle falls silent (its simulator stopped) and a
    // pilot takes follower 2's vehicle over; at t = 20 s Ctrl-C.
    let name = unique_name("mav-safety");
    let dir = TempDir::new(&name);
    let base = free_base();
    let fence = ([-3.0, 1.0, 0.0], [3.0, 5.0, 2.0]);
    let graph = flight_graph(&dir, &name, base, &[0, 2], |t| {
        t.replace("min = [-3.0, -1.0, 0.0]", "min = [-3.0, 1.0, 0.0]")
            .replace("duration = 60.0", "duration = 30.0")
    });
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    let _ = spawn_sitl(
        &mut procs,
        "sitl",
        &graph,
        base,
        Some("0,2,3,4"),
        &dir.join("sitl.log"),
    );
    let sitl1 = spawn_sitl(
        &mut procs,
        "sitl-1",
        &graph,
        base,
        Some("1"),
        &dir.join("sitl-1.log"),
    );
    spawn_tap(&mut procs, &dir, "tap", base, 0, fence, &[]);
    // and on the wire of the vehicle the pilot takes: nothing after the takeover
    spawn_tap(&mut procs, &dir, "tap-2", base, 2, fence, &["--no-landing"]);
    procs.spawn(
        "swarm.sh",
        swarm_sh(&graph, &out)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("swarm.err")).unwrap()),
    );
    let log = out.join("vehicle-plant.log");
    await_log(&log, "sim time 5 s", Duration::from_secs(90));
    kill9(member_pid(&out, "agent-3"));
    signal(sitl1, libc::SIGSTOP);
    let took_over = monotonic();
    let pilot = Command::new(python())
        .arg(root().join("tests/readers/mavlink_pilot.py"))
        .args(["--to", &format!("127.0.0.1:{}", base + 42)])
        .args(["--target", "3", "--autopilot", "px4"])
        .output()
        .unwrap();
    assert!(
        pilot.status.success(),
        "{}",
        String::from_utf8_lossy(&pilot.stderr)
    );
    await_log(&log, "sim time 20 s", Duration::from_secs(40));
    signal(sitl1, libc::SIGCONT);
    signal(member_pid(&out, "vehicle-plant"), libc::SIGINT);
    let status = procs.wait("swarm.sh", Duration::from_secs(90));
    assert!(!status.success(), "an interrupted flight is no success");
    let tap = tap_report(&mut procs, "tap", &dir);
    assert_eq!(tap["outside_fence"], 0, "{tap}");
    let tap2 = tap_report(&mut procs, "tap-2", &dir);
    for c in tap2["commands_at"].as_array().unwrap() {
        assert!(
            c[0].as_f64().unwrap() < took_over,
            "a command to the pilot's vehicle after the takeover: {tap2}"
        );
    }
    // the takeover is seen in the vehicle's heartbeat (1 Hz): setpoints stop soon after
    let last = tap2["last_setpoint_at"].as_f64().unwrap();
    assert!(
        last < took_over + 2.5,
        "setpoints {:.2} s after the takeover",
        last - took_over
    );

    let s = summary(&out);
    assert_eq!(s["complete"], false);
    let e: Vec<Vec<String>> = (0..5).map(|i| vehicle_events(&s, i)).collect();
    eprintln!("events: {e:?}");
    // the fence: the leader held instead of leaving it
    assert!(e[0].contains(&"fence_hold".to_string()), "{:?}", e[0]);
    // a dead agent: its vehicle holds, then lands after command_timeout
    let dead = events_after(&e[3], "hold");
    assert!(dead.contains(&"land".to_string()), "agent 3: {:?}", e[3]);
    // a silent link: hold, then land
    let silent = events_after(&e[1], "link_silent");
    assert!(silent.contains(&"land".to_string()), "agent 1: {:?}", e[1]);
    // the pilot's vehicle is never switched back, nor landed by the swarm
    let taken = events_after(&e[2], "pilot_took_over");
    assert!(
        e[2].contains(&"pilot_took_over".to_string()),
        "agent 2: {:?}",
        e[2]
    );
    for never in ["offboard", "guided", "land"] {
        assert!(
            !taken.contains(&never.to_string()),
            "agent 2 after the takeover: {taken:?}"
        );
    }
    // Ctrl-C: the one still in formation holds, then lands and disarms
    let interrupted = events_after(&e[4], "hold");
    assert!(
        interrupted.contains(&"land".to_string()) && interrupted.contains(&"disarmed".to_string()),
        "agent 4: {:?}",
        e[4]
    );
    // and every vehicle the swarm still flew is on the ground, disarmed
    for i in [0usize, 1, 3, 4] {
        assert!(
            e[i].contains(&"disarmed".to_string()),
            "agent {i}: {:?}",
            e[i]
        );
    }
}

/// A network namespace host joined to this one by a veth pair (`10.231.S.1` here,
/// `10.231.S.2` there), removed on drop, also when the test fails.
struct AirHost {
    ns: String,
    veth: String,
    subnet: u32,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .expect("ip (iproute2: scripts/setup.sh --netns)");
    assert!(
        out.status.success(),
        "ip {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

impl AirHost {
    fn new() -> Self {
        let pid = std::process::id();
        let subnet = pid % 250;
        let h = Self {
            ns: format!("mav-air-{pid}"),
            veth: format!("mva{}", pid % 100_000),
            subnet,
        };
        let peer = format!("{}p", h.veth);
        ip(&["netns", "add", &h.ns]);
        ip(&[
            "link", "add", &h.veth, "type", "veth", "peer", "name", &peer,
        ]);
        ip(&["link", "set", &peer, "netns", &h.ns]);
        ip(&["addr", "add", &format!("{}/24", h.here()), "dev", &h.veth]);
        ip(&["link", "set", &h.veth, "up"]);
        ip(&[
            "-n",
            &h.ns,
            "addr",
            "add",
            &format!("10.231.{subnet}.2/24"),
            "dev",
            &peer,
        ]);
        ip(&["-n", &h.ns, "link", "set", &peer, "up"]);
        ip(&["-n", &h.ns, "link", "set", "lo", "up"]);
        h
    }

    /// This side's address.
    fn here(&self) -> String {
        format!("10.231.{}.1", self.subnet)
    }

    /// `cmd` run in the namespace with a /dev/shm of its own.
    fn exec(&self, program: &Path, args: &[String]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.ns, "sh", "-c"])
            .arg("mount -t tmpfs tmpfs /dev/shm && exec \"$0\" \"$@\"")
            .arg(program)
            .args(args);
        c
    }
}

impl Drop for AirHost {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["link", "del", &self.veth])
            .status();
        let _ = Command::new("ip").args(["netns", "del", &self.ns]).status();
    }
}

#[test]
fn a_vehicle_behind_its_onboard_computers_router_flies_from_another_host() {
    // The follower's autopilot sits in a network namespace of its own (its "onboard
    // computer"), talking MAVLink to a router there (pymavlink on the wire, as
    // mavlink-routerd would relay it), which forwards to the ground's address across the
    // veth; the leader's vehicle is on the ground's host. Both fly at 0.3 m.
    let name = unique_name("mav-netns");
    let dir = TempDir::new(&name);
    let base = free_base();
    let air = AirHost::new();
    let text = format!(
        "name = \"{name}\"\nprotocol = \"adaptive\"\nmodel = \"quadrotor\"\nmode = \"realtime\"\ndim = 2\nepsilon = 0.01\ndt = 0.002\nduration = 6.0\n\n[vehicle]\nparams = \"crazyflie\"\nfeedback = \"reference\"\naltitude = 0.3\ntakeoff_speed = 0.2\n\n[mavlink]\nfence = {{ min = [-3.0, -3.0, 0.0], max = [3.0, 3.0, 2.0] }}\n\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nvehicle = {{ mavlink = \"udpin:127.0.0.1:{l}\", autopilot = \"px4\" }}\n\n[followers]\ninput_bound = 3.0\n\n[[follower]]\nid = 1\np = [-0.5, 0.5]\noffset = [-0.5, 0.5]\nvehicle = {{ mavlink = \"udpin:{here}:{f}\", autopilot = \"ardupilot\" }}\n\n[graph]\nedges = [\"0 -> 1\"]\n",
        l = base,
        f = base + 21,
        here = air.here(),
    );
    let graph = dir.join(format!("{name}.toml"));
    std::fs::write(&graph, text).unwrap();
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    let _ = spawn_sitl(
        &mut procs,
        "sitl",
        &graph,
        base,
        Some("0"),
        &dir.join("sitl.log"),
    );
    // the onboard computer: the autopilot and its router
    let ready = dir.join("router.ready");
    let report = dir.join("tap.json");
    let router = [
        root()
            .join("tests/readers/mavlink_tap.py")
            .display()
            .to_string(),
        format!("--listen=127.0.0.1:{}", base + 1),
        format!("--ground={}:{}", air.here(), base + 21),
        "--target=2".into(),
        "--rate=50".into(),
        "--feedback=reference".into(),
        "--dim=2".into(),
        "--fence-min=-3,-3,0".into(),
        "--fence-max=3,3,2".into(),
        format!("--ready={}", ready.display()),
    ];
    procs.spawn(
        "tap",
        air.exec(&python(), &router)
            .stdout(std::fs::File::create(&report).unwrap())
            .stderr(std::fs::File::create(dir.join("tap.err")).unwrap()),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    while !ready.exists() {
        assert!(
            procs.running("tap"),
            "the router exited: {}",
            std::fs::read_to_string(dir.join("tap.err")).unwrap_or_default()
        );
        assert!(Instant::now() < deadline, "the router did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let sitl_args: Vec<String> = vec![
        graph.display().to_string(),
        format!("--base-port={base}"),
        "--only=1".into(),
    ];
    procs.spawn(
        "sitl-air",
        air.exec(&bin("vehicle-sim"), &sitl_args)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("sitl-air.log")).unwrap()),
    );
    procs.spawn(
        "swarm.sh",
        swarm_sh(&graph, &out)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("swarm.err")).unwrap()),
    );
    let status = procs.wait("swarm.sh", Duration::from_secs(120));
    assert!(
        status.success(),
        "swarm.sh failed: {}",
        std::fs::read_to_string(dir.join("swarm.err")).unwrap_or_default()
    );
    let _ = tap_report(&mut procs, "tap", &dir);
    let s = summary(&out);
    // both take off gently to 0.3 m (0.2 mm a tick at first): the PX4 leader on the
    // plant's climb in offboard, the ArduPilot follower by MAV_CMD_NAV_TAKEOFF
    for (i, who) in [
        (0, "the leader's PX4 vehicle"),
        (1, "the vehicle across hosts"),
    ] {
        let e = vehicle_events(&s, i);
        for step in ["connected", "armed", "at_start", "land", "disarmed"] {
            assert!(e.iter().any(|x| x == step), "{who}: no {step} in {e:?}");
        }
    }
}
