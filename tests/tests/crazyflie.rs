//! Crazyflies over CRTP, simulated by `vehicle-sim`:
//! - Bitcraze's own code flies them: cflib 0.1.34 (its UDP driver;
//!   `tests/readers/cflib_flight.py`) connects to one, sees it fully connected as a
//!   Crazyflie 2.1 of protocol 12, logs its estimate and battery, sets and reads back a
//!   parameter, takes it off with the high-level commander, streams full-state setpoints
//!   to a point 0.3 m on, hands back and lands it, as it would a real one; and
//!   `scripts/sitl.sh --crazyflie` serves a file without vehicles as Crazyflies on the
//!   default port layout;
//! - the swarm flies them: the paper's adaptive flight on five through `scripts/swarm.sh`
//!   within 2x of the direct quadrotor plant's tracking errors, with cflib's packet parser
//!   on one vehicle's wire (`tests/readers/crtp_tap.py`: the setpoint rate, the fence, the
//!   order of the sequence); a mixed swarm of two Crazyflies and three MAVLink vehicles;
//!   Ctrl-C (hold, land) and a second Ctrl-C (the emergency stop); a low battery that is
//!   never taken off.
//!
//! Each test has its own graph file, swarm name and UDP ports; every process is reaped.

use std::net::UdpSocket;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

use swarm_tests::*;

/// The whole cflib flight (it takes about 8 s).
const LIMIT: Duration = Duration::from_secs(30);

static NEXT_SLOT: AtomicU16 = AtomicU16::new(0);

/// A base port whose block of `PORTS` is free now, distinct per test of this run and, by
/// the pid, per run: below the MAVSDK test's blocks (11000 and up) and the kernel's
/// ephemeral ports.
fn free_base() -> u16 {
    const FIRST: u16 = 6_000;
    const BLOCKS: u16 = 50;
    const PORTS: u16 = 100;
    let first = (std::process::id() % u32::from(BLOCKS)) as u16;
    for _ in 0..BLOCKS {
        let slot = (first + NEXT_SLOT.fetch_add(1, Ordering::SeqCst)) % BLOCKS;
        let base = FIRST + slot * PORTS;
        if (0..60).all(|o| UdpSocket::bind(("127.0.0.1", base + o)).is_ok()) {
            return base;
        }
    }
    panic!("no free block of UDP ports between 6000 and 11000");
}

/// A two-agent swarm: the leader a MAVLink PX4 vehicle (MAVLink base `base`), the
/// follower a Crazyflie on `udp://127.0.0.1:(base + 50)` whose estimate's origin sits at
/// (0.5, -0.5, 0) in the world: standing at world (1.0, 0.5), it is at (0.5, 1.0) of its
/// own frame. With `vehicles = false`, the same swarm without vehicles.
fn graph(dir: &Path, name: &str, base: u16, vehicles: bool) -> PathBuf {
    let (fences, leader, follower) = if vehicles {
        (
            "[mavlink]\nfence = { min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 2.5] }\n\n[crazyflie]\nfence = { min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 2.0] }\n".to_string(),
            format!("vehicle = {{ mavlink = \"udpin:0.0.0.0:{base}\", autopilot = \"px4\" }}\n"),
            format!(
                "vehicle = {{ crazyflie = \"udp://127.0.0.1:{}\", origin = [0.5, -0.5, 0.0] }}\n",
                base + 50
            ),
        )
    } else {
        (String::new(), String::new(), String::new())
    };
    let text = format!(
        r#"name = "{name}"
protocol = "adaptive"
model = "quadrotor"
mode = "realtime"
dim = 2
epsilon = 0.01
dt = 0.002
duration = 5.0

[vehicle]
params = "crazyflie"
feedback = "reference"
altitude = 0.5
takeoff_speed = 0.5

{fences}
[leader]
input_bound = 1.0
p = [0.0, 0.0]
{leader}
[followers]
input_bound = 3.0

[[follower]]
id = 1
p = [1.0, 0.5]
{follower}
[graph]
edges = ["0 -> 1"]
"#
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn cflib_connects_to_a_simulated_crazyflie_takes_it_off_streams_it_to_a_point_and_lands_it() {
    let name = unique_name("cflib");
    let dir = TempDir::new(&name);
    let base = free_base();
    let g = graph(&dir, &name, base, true);
    let mut procs = Procs::new(&g);
    let (sitl_out, report, log) = (
        dir.join("sitl.out"),
        dir.join("flight.json"),
        dir.join("flight.err"),
    );
    // the whole mixed file: agent 0 as PX4 over MAVLink, agent 1 as a Crazyflie
    procs.spawn(
        "sitl",
        Command::new(bin("vehicle-sim"))
            .arg(&g)
            .args(["--base-port", &base.to_string()])
            .stdout(std::fs::File::create(&sitl_out).unwrap())
            .stderr(Stdio::inherit()),
    );
    let cf = format!("udp://127.0.0.1:{}", base + 50);
    await_log(
        &sitl_out,
        &format!("listens on {cf}"),
        Duration::from_secs(10),
    );
    await_log(&sitl_out, "MAVLink system 1", Duration::from_secs(10));
    let started = Instant::now();
    procs.spawn(
        "cflib",
        Command::new(python())
            .arg(root().join("tests/readers/cflib_flight.py"))
            .args(["--uri", &cf, "--start", "0.5", "1.0", "--height", "0.5"])
            .args(["--dx", "0.3", "--timeout", "25"])
            .stdout(std::fs::File::create(&report).unwrap())
            .stderr(std::fs::File::create(&log).unwrap()),
    );
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    let deadline = started + LIMIT;
    while procs.running("cflib") && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        !procs.running("cflib"),
        "cflib's flight took more than {LIMIT:?}:\n{}\nvehicle-sim:\n{}",
        read(&log),
        read(&sitl_out)
    );
    let status = procs.wait("cflib", Duration::from_secs(1));
    let (console, said, printed) = (read(&sitl_out), read(&log), read(&report));
    assert!(
        status.success(),
        "cflib did not fly the Crazyflie ({status}):\n{said}\n{printed}\nvehicle-sim:\n{console}"
    );
    assert!(
        procs.running("sitl"),
        "vehicle-sim exited during the flight:\n{console}"
    );
    eprintln!(
        "cflib flew the Crazyflie in {:.1} s:\n{said}",
        started.elapsed().as_secs_f64()
    );
    let r: serde_json::Value = serde_json::from_str(printed.trim())
        .unwrap_or_else(|e| panic!("cflib's report is no JSON ({e}): {printed}"));
    let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k}: {r}"));
    let v = |k: &str, i: usize| r[k][i].as_f64().unwrap_or_else(|| panic!("{k}[{i}]: {r}"));
    assert_eq!(r["protocol_version"], 12, "{r}");
    // standing at its agent's start in its own frame (the world less its origin)
    assert!(
        (v("start", 0) - 0.5).abs() < 1e-3 && (v("start", 1) - 1.0).abs() < 1e-3,
        "{r}"
    );
    assert!((f("param_readback") - 0.3).abs() < 1e-6, "{r}");
    assert!((v("hover", 2) - 0.5).abs() < 0.03, "at height: {r}");
    assert!(f("error_m") < 0.04, "reached the streamed point: {r}");
    assert!((v("target", 0) - v("hover", 0) - 0.3).abs() < 1e-6, "{r}");
    assert!(v("landed", 2) < 0.02, "back on the ground: {r}");
    assert!(
        f("landed_xy_from_target") < 0.05,
        "landed below the point: {r}"
    );
    // the battery sagged under the rotors and came back at rest
    assert!(f("vbat_min") < f("vbat_start") - 0.1, "{r}");
    assert!(f("vbat_end") > f("vbat_min"), "{r}");
    assert_eq!(r["log_errors"].as_array().map(Vec::len), Some(0), "{r}");
    // the console said what the firmware did, and the MAVLink agent was served beside it
    for line in [
        "agent 1: a client at 127.0.0.1:",
        "take-off to 0.50 m",
        "a streamed setpoint took over",
        "landing to 0.00 m",
        "landed: the high-level commander stops the motors",
        "agent 0 (the leader): MAVLink system 1",
    ] {
        assert!(console.contains(line), "{line:?} missing:\n{console}");
    }
}

#[test]
fn sitl_sh_serves_a_file_without_vehicles_as_crazyflies_on_consecutive_ports() {
    let name = unique_name("cf-sitl");
    let dir = TempDir::new(&name);
    let base = free_base();
    let g = graph(&dir, &name, base, false);
    let mut procs = Procs::new(&g);
    let out = dir.join("sitl.out");
    procs.spawn(
        "sitl",
        Command::new("bash")
            .arg(root().join("scripts/sitl.sh"))
            .args(["--crazyflie"])
            .arg(&g)
            .args(["--base-port", &base.to_string()])
            .env("SWARM_NO_BUILD", "1")
            .stdout(std::fs::File::create(&out).unwrap())
            .stderr(Stdio::inherit()),
    );
    for i in 0..2 {
        await_log(
            &out,
            &format!("listens on udp://127.0.0.1:{}", base + i),
            Duration::from_secs(10),
        );
    }
    let ground = UdpSocket::bind("127.0.0.1:0").unwrap();
    ground
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let mut buf = [0u8; 64];
    let mut ask = |port: u16, req: &[u8]| -> Vec<u8> {
        ground.send_to(req, ("127.0.0.1", port)).unwrap();
        let (n, from) = ground
            .recv_from(&mut buf)
            .unwrap_or_else(|e| panic!("no answer from port {port} to {req:02x?}: {e}"));
        assert_eq!(from.port(), port);
        buf[..n].to_vec()
    };
    // cflib's UDP scan probe is answered; then the first two steps of its connection
    assert_eq!(ask(base + 1, &[0xFF]), vec![0xFF]);
    let source = ask(base + 1, &[0xFD, 0x00]);
    assert_eq!(source[0] & 0xF3, 0xF1);
    assert_eq!(&source[1..19], b"Bitcraze Crazyflie");
    let version = ask(base, &[0xDD, 0x00]);
    assert_eq!((version[0] & 0xF3, version[1], version[2]), (0xD1, 0, 12));
    assert!(
        procs.running("sitl"),
        "{}",
        std::fs::read_to_string(&out).unwrap_or_default()
    );
}

/// A free block of 100 UDP ports for a flight of the swarm (`free_base` checks 60).
fn free_block() -> u16 {
    loop {
        let base = free_base();
        if (60..100).all(|o| UdpSocket::bind(("127.0.0.1", base + o)).is_ok()) {
            return base;
        }
    }
}

/// The shipped Crazyflie flight with this test's name and ports: vehicle `i` at
/// `base + 50 + i`, or for the vehicles of `tapped`, the tap's `base + 70 + i`; and the
/// same file as `vehicle-sim` serves it (every vehicle at `base + 50 + i`). `edit`
/// changes both texts before they are written.
fn cf_flight(
    dir: &Path,
    name: &str,
    base: u16,
    tapped: &[usize],
    edit: impl Fn(String) -> String,
) -> (PathBuf, PathBuf) {
    let text = edit(shipped("paper-adaptive-flight-crazyflie.toml"));
    let (mut swarm, mut sim) = (text.clone(), text);
    for i in 0..5u16 {
        let old = format!("\"udp://127.0.0.1:{}\"", 19850 + i);
        let port = base + 50 + i;
        let ground = if tapped.contains(&usize::from(i)) {
            base + 70 + i
        } else {
            port
        };
        swarm = swarm.replace(&old, &format!("\"udp://127.0.0.1:{ground}\""));
        sim = sim.replace(&old, &format!("\"udp://127.0.0.1:{port}\""));
    }
    let sim_dir = dir.join("sim");
    std::fs::create_dir_all(&sim_dir).unwrap();
    (
        write_graph(dir, &swarm, name, None),
        write_graph(&sim_dir, &sim, name, None),
    )
}

/// Ends the simulated vehicles (the swarm has released its memory only once every
/// process of the test is gone).
fn stop_sim(procs: &mut Procs, pid: u32) {
    signal(pid, libc::SIGTERM);
    let _ = procs.wait("sitl", Duration::from_secs(10));
}

/// Starts `vehicle-sim` on `graph` (its `extra` arguments), the log in `log`; returns its
/// pid once every Crazyflie of `ports` listens.
fn spawn_sim(
    procs: &mut Procs,
    graph: &Path,
    base: u16,
    ports: &[u16],
    extra: &[&str],
    log: &Path,
) -> u32 {
    let pid = procs.spawn(
        "sitl",
        Command::new(bin("vehicle-sim"))
            .arg(graph)
            .args(["--base-port", &base.to_string()])
            .args(extra)
            .stdout(std::fs::File::create(log).unwrap())
            .stderr(Stdio::null()),
    );
    for p in ports {
        await_log(
            log,
            &format!("listens on udp://127.0.0.1:{p}"),
            Duration::from_secs(10),
        );
    }
    pid
}

#[test]
fn the_paper_adaptive_flight_flies_on_five_simulated_crazyflies_within_2x_of_the_direct_plant() {
    let name = unique_name("cf-paper");
    let dir = TempDir::new(&name);
    let base = free_block();
    let tapped = 2u16;
    let (graph, sim) = cf_flight(&dir, &name, base, &[usize::from(tapped)], |t| t);
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    let ports: Vec<u16> = (0..5).map(|i| base + 50 + i).collect();
    let sim_pid = spawn_sim(&mut procs, &sim, base, &ports, &[], &dir.join("sitl.log"));
    // cflib's packet parser between the swarm and vehicle 2
    let ready = dir.join("tap.ready");
    procs.spawn(
        "tap",
        Command::new(python())
            .arg(root().join("tests/readers/crtp_tap.py"))
            .args(["--listen", &format!("127.0.0.1:{}", base + 70 + tapped)])
            .args(["--vehicle", &format!("127.0.0.1:{}", base + 50 + tapped)])
            .args(["--rate", "100", "--origin", "0,0,0"])
            .args(["--fence-min=-3,-1,0", "--fence-max=3,5,2"])
            .arg("--ready")
            .arg(&ready)
            .stdout(std::fs::File::create(dir.join("tap.json")).unwrap())
            .stderr(std::fs::File::create(dir.join("tap.err")).unwrap()),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    while !ready.exists() {
        assert!(
            procs.running("tap"),
            "the tap exited: {}",
            std::fs::read_to_string(dir.join("tap.err")).unwrap_or_default()
        );
        assert!(Instant::now() < deadline, "the tap did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    procs.spawn(
        "swarm.sh",
        swarm_sh(&graph, &out)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("swarm.err")).unwrap()),
    );
    let asks = realtime_plant_asks(&out, "vehicle-plant", Duration::from_secs(120));
    let status = procs.wait("swarm.sh", Duration::from_secs(240));
    let err = std::fs::read_to_string(dir.join("swarm.err")).unwrap_or_default();
    assert!(status.success(), "swarm.sh failed: {err}");
    let tap_status = procs.wait("tap", Duration::from_secs(30));
    let tap_text = std::fs::read_to_string(dir.join("tap.json")).unwrap_or_default();
    let tap: serde_json::Value = serde_json::from_str(tap_text.trim()).unwrap_or_else(|e| {
        panic!(
            "the tap printed no report ({e}): {tap_text}\n{}",
            std::fs::read_to_string(dir.join("tap.err")).unwrap_or_default()
        )
    });
    eprintln!("cflib's parser on vehicle {tapped}'s wire: {tap}");
    assert!(
        tap_status.success(),
        "the tap found problems: {}",
        tap["problems"]
    );
    assert!(tap["setpoint_rate_hz"].as_f64().unwrap() >= 98.0, "{tap}");
    assert!(tap["setpoints"].as_u64().unwrap() > 4000, "{tap}");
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
        assert_eq!(
            e,
            [
                "connected",
                "checked",
                "armed",
                "takeoff",
                "climbed",
                "at start",
                "streaming",
                "land",
                "landed",
                "stopped"
            ],
            "agent {i}"
        );
    }
    within_2x_of_the_direct_plant(&graph, &s, &dir, "over CRTP");
    stop_sim(&mut procs, sim_pid);
    procs.assert_swarm_released(&name);
}

#[test]
fn a_mixed_swarm_of_two_crazyflies_and_three_mavlink_vehicles_flies_the_paper_case() {
    let name = unique_name("cf-mixed");
    let dir = TempDir::new(&name);
    let base = free_block();
    // agents 1 and 3 stay Crazyflies; 0, 2 and 4 become PX4 and ArduPilot vehicles
    let mav = |i: u16, ap: &str| {
        format!(
            "vehicle = {{ mavlink = \"udpin:127.0.0.1:{}\", autopilot = \"{ap}\" }}",
            base + i
        )
    };
    let edit = |t: String| {
        let mut t = t.replace(
            "[crazyflie]",
            "[mavlink]\nsetpoint_rate = 100\nfence = { min = [-3.0, -1.0, 0.0], max = [3.0, 5.0, 2.0] }\n\n[crazyflie]",
        );
        for (i, ap) in [(0u16, "ardupilot"), (2, "px4"), (4, "px4")] {
            t = t.replace(
                &format!(
                    "vehicle = {{ crazyflie = \"udp://127.0.0.1:{}\" }}",
                    19850 + i
                ),
                &mav(i, ap),
            );
        }
        t.replace("duration = 60.0", "duration = 25.0")
    };
    let (graph, sim) = cf_flight(&dir, &name, base, &[], edit);
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    let sim_pid = spawn_sim(
        &mut procs,
        &sim,
        base,
        &[base + 51, base + 53],
        &[],
        &dir.join("sitl.log"),
    );
    procs.spawn(
        "swarm.sh",
        swarm_sh(&graph, &out)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("swarm.err")).unwrap()),
    );
    let status = procs.wait("swarm.sh", Duration::from_secs(240));
    let err = std::fs::read_to_string(dir.join("swarm.err")).unwrap_or_default();
    assert!(status.success(), "swarm.sh failed: {err}");
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    assert!(
        s["final_max_error"].as_f64().unwrap() < 0.1,
        "not converged: {}",
        s["final_max_error"]
    );
    for i in 0..5 {
        let e = vehicle_events(&s, i);
        let last = if i % 2 == 1 { "stopped" } else { "disarmed" };
        for step in ["connected", "armed", "land", last] {
            assert!(e.iter().any(|x| x == step), "agent {i}: no {step} in {e:?}");
        }
        assert!(
            !e.iter().any(|x| x.contains("hold") || x == "error"),
            "agent {i}: {e:?}"
        );
    }
    // each family flew through its own protocol, named so on the console
    assert!(
        err.contains("agent 1 (crazyflie, udp://") && err.contains("agent 2 (px4, udpin:"),
        "{err}"
    );
    within_2x_of_the_direct_plant(&graph, &s, &dir, "mixed");
    stop_sim(&mut procs, sim_pid);
    procs.assert_swarm_released(&name);
}

#[test]
fn ctrl_c_holds_and_lands_the_crazyflies_and_a_second_one_stops_their_motors() {
    let name = unique_name("cf-ctrlc");
    let dir = TempDir::new(&name);
    let base = free_block();
    let (graph, sim) = cf_flight(&dir, &name, base, &[], |t| {
        t.replace(
            "[crazyflie]",
            "[faults]\ncommand_timeout = 1.0\n\n[crazyflie]",
        )
    });
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    let ports: Vec<u16> = (0..5).map(|i| base + 50 + i).collect();
    let log = dir.join("sitl.log");
    let sim_pid = spawn_sim(&mut procs, &sim, base, &ports, &[], &log);
    let err = dir.join("swarm.err");
    // in a process group of its own, as a terminal's job is: a Ctrl-C is a SIGINT to
    // the whole group (swarm.sh, vehicle-plant, the agents), and swarm.sh's cleanup then
    // sends vehicle-plant a SIGTERM, which is the same request
    let group = procs.spawn(
        "swarm.sh",
        swarm_sh(&graph, &out)
            .process_group(0)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&err).unwrap()),
    );
    let ctrl_c = || {
        // SAFETY: kill only sends a signal, to the group this test started
        let rc = unsafe { libc::kill(-(group as libc::pid_t), libc::SIGINT) };
        assert_eq!(rc, 0, "kill -INT -{group}");
    };
    // the first Ctrl-C in the formation: every vehicle holds, then lands
    await_log_count(&err, "): streaming (", 5, Duration::from_secs(120));
    let plant = member_pid(&out, "vehicle-plant");
    ctrl_c();
    await_log_count(
        &err,
        "): land (held 1 s (interrupted",
        5,
        Duration::from_secs(30),
    );
    let holds = std::fs::read_to_string(&err)
        .unwrap_or_default()
        .matches("): hold (interrupted")
        .count();
    assert_eq!(
        holds,
        5,
        "{}",
        std::fs::read_to_string(&err).unwrap_or_default()
    );
    // not one stopped its motors on the first Ctrl-C (and swarm.sh's SIGTERM after it)
    let said = std::fs::read_to_string(&err).unwrap_or_default();
    assert!(!said.contains("emergency stop"), "{said}");
    // the second, while they come down: the emergency stop, motors off at once
    ctrl_c();
    await_log_count(&err, "): emergency stop (", 5, Duration::from_secs(30));
    let _ = procs.wait("swarm.sh", Duration::from_secs(60));
    // vehicle-plant outlives a swarm.sh ended by the second Ctrl-C, for a moment
    let deadline = Instant::now() + Duration::from_secs(30);
    while alive(plant) {
        assert!(Instant::now() < deadline, "vehicle-plant did not end");
        std::thread::sleep(Duration::from_millis(20));
    }
    // the summary keeps each vehicle's hold, landing and emergency stop, in that order
    let s = summary(&out);
    for i in 0..5 {
        let e = vehicle_events(&s, i);
        let at = |name: &str| e.iter().position(|x| x == name);
        assert!(
            at("streaming") < at("hold")
                && at("hold") < at("land")
                && at("land") < at("emergency stop"),
            "agent {i}: {e:?}"
        );
        assert!(at("landed").is_none(), "agent {i}: {e:?}");
    }
    let console = std::fs::read_to_string(&log).unwrap_or_default();
    assert_eq!(
        console.matches("the emergency stop: motors off").count(),
        5,
        "{console}"
    );
    stop_sim(&mut procs, sim_pid);
    procs.assert_swarm_released(&name);
}

#[test]
fn a_crazyflie_with_a_low_battery_is_never_taken_off() {
    let name = unique_name("cf-battery");
    let dir = TempDir::new(&name);
    let base = free_block();
    let (graph, sim) = cf_flight(&dir, &name, base, &[], |t| t);
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    let ports: Vec<u16> = (0..5).map(|i| base + 50 + i).collect();
    let log = dir.join("sitl.log");
    let sim_pid = spawn_sim(&mut procs, &sim, base, &ports, &["--battery", "3.25"], &log);
    let err = dir.join("swarm.err");
    procs.spawn(
        "swarm.sh",
        swarm_sh(&graph, &out)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&err).unwrap()),
    );
    let status = procs.wait("swarm.sh", Duration::from_secs(120));
    let said = std::fs::read_to_string(&err).unwrap_or_default();
    assert!(!status.success(), "{said}");
    assert!(
        said.contains("check: its battery is at 3.2")
            && said.contains("below [crazyflie] low_battery 3.3 V"),
        "{said}"
    );
    // nothing took off: no take-off went out, no vehicle left the ground
    assert!(!said.contains("): takeoff ("), "{said}");
    let console = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(!console.contains("take-off to"), "{console}");
    stop_sim(&mut procs, sim_pid);
    procs.assert_swarm_released(&name);
}
