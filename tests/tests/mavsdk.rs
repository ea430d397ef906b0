//! MAVLink code nobody here wrote flies the simulated vehicles: MAVSDK-Python 4.1.0 (its
//! C++ core through ctypes; `tests/readers/mavsdk_flight.py`) connects to one vehicle of
//! `vehicle-sim`, sees it as a PX4 (or an ArduPilot) quadrotor, reads its position,
//! arms it, starts offboard with a position setpoint, flies it there and lands it, as it
//! would a real one. Every flight goes to 0.3 m, a take-off gentle enough that a ground
//! holding each vehicle within its contact height kept it down. Each test has its own
//! graph file, swarm name and UDP ports; every process is reaped.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

use swarm_tests::*;

/// The whole flight, from the start of the vehicles to the landing (it takes about 12 s).
const LIMIT: Duration = Duration::from_secs(45);

static NEXT_SLOT: AtomicU16 = AtomicU16::new(0);

/// A base port whose two agents' ports (`base`, `base + 1`, `base + 40`, `base + 41`) are
/// free now, distinct per test of this run and, by the pid, per run; below the kernel's
/// ephemeral ports and away from the other MAVLink tests' (20000 and up).
fn free_base() -> u16 {
    let first = (std::process::id() % 90) as u16;
    for _ in 0..90 {
        let slot = (first + NEXT_SLOT.fetch_add(1, Ordering::SeqCst)) % 90;
        let base = 11_000 + slot * 100;
        let free = [0, 1, 40, 41]
            .iter()
            .all(|o| UdpSocket::bind(("0.0.0.0", base + o)).is_ok());
        if free {
            return base;
        }
    }
    panic!("no free block of UDP ports between 11000 and 20000");
}

/// A two-agent swarm whose follower (agent 1, the vehicle flown) runs `autopilot`, with its
/// local NED origin at (0.5, -0.5, 0) in the world: standing at world (1.0, 0.5), it is at
/// N = 1.0, E = 0.5 of its own frame.
fn graph(dir: &Path, name: &str, base: u16, autopilot: &str) -> PathBuf {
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
altitude = 1.0
takeoff_speed = 0.5

[mavlink]
fence = {{ min = [-5.0, -5.0, 0.0], max = [5.0, 5.0, 2.5] }}

[leader]
input_bound = 1.0
p = [0.0, 0.0]
vehicle = {{ mavlink = "udpin:0.0.0.0:{base}", autopilot = "px4" }}

[followers]
input_bound = 3.0

[[follower]]
id = 1
p = [1.0, 0.5]
vehicle = {{ mavlink = "udpin:0.0.0.0:{}", autopilot = "{autopilot}", origin = [0.5, -0.5, 0.0] }}

[graph]
edges = ["0 -> 1"]
"#,
        base + 1
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The setpoint's height above the ground (m): the Crazyflies' take-off height.
const HEIGHT: &str = "0.3";

/// Serves agent 1 of a fresh graph as an `autopilot` vehicle and has MAVSDK fly it,
/// first taking off with `Action.takeoff` if `takeoff` (ArduPilot always does); returns
/// MAVSDK's report and the simulator's console.
fn fly_with_mavsdk(autopilot: &str, takeoff: bool) -> (serde_json::Value, String) {
    let name = unique_name(&format!("mavsdk-{autopilot}"));
    let dir = TempDir::new(&name);
    let base = free_base();
    let g = graph(&dir, &name, base, autopilot);
    let mut procs = Procs::new(&g);
    let (sitl_out, report, log) = (
        dir.join("sitl.out"),
        dir.join("flight.json"),
        dir.join("flight.err"),
    );
    procs.spawn(
        "sitl",
        Command::new(bin("vehicle-sim"))
            .arg(&g)
            .args(["--base-port", &base.to_string(), "--only", "1"])
            .stdout(std::fs::File::create(&sitl_out).unwrap())
            .stderr(Stdio::inherit()),
    );
    let started = Instant::now();
    procs.spawn(
        "mavsdk",
        Command::new(python())
            .arg(root().join("tests/readers/mavsdk_flight.py"))
            .args(["--port", &(base + 1).to_string(), "--autopilot", autopilot])
            .args(["--start-ned", "1.0", "0.5", "--timeout", "40"])
            .args(["--height", HEIGHT])
            .args(takeoff.then_some("--takeoff"))
            .stdout(std::fs::File::create(&report).unwrap())
            .stderr(std::fs::File::create(&log).unwrap()),
    );
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    let deadline = started + LIMIT;
    while procs.running("mavsdk") && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        !procs.running("mavsdk"),
        "MAVSDK's flight of the {autopilot} vehicle took more than {LIMIT:?}:\n{}\nvehicle-sim:\n{}",
        read(&log),
        read(&sitl_out)
    );
    let status = procs.wait("mavsdk", Duration::from_secs(1));
    let (console, said, printed) = (read(&sitl_out), read(&log), read(&report));
    assert!(
        status.success(),
        "MAVSDK did not fly the {autopilot} vehicle ({status}):\n{said}\n{printed}\nvehicle-sim:\n{console}"
    );
    assert!(
        procs.running("sitl"),
        "vehicle-sim exited during the flight:\n{console}"
    );
    eprintln!(
        "MAVSDK flew the {autopilot} vehicle in {:.1} s:\n{said}",
        started.elapsed().as_secs_f64()
    );
    let report: serde_json::Value = serde_json::from_str(printed.trim())
        .unwrap_or_else(|e| panic!("MAVSDK's report is no JSON ({e}): {printed}"));
    (report, console)
}

/// What every flight must show, whichever the autopilot.
fn check_flight(r: &serde_json::Value, console: &str, seen: &str) {
    assert_eq!(r["autopilot_seen"], seen, "{r}");
    assert_eq!(r["vehicle_seen"], "MULTICOPTER", "{r}");
    assert_eq!(r["system_id"], 2, "agent 1 is system 2: {r}");
    // standing at its agent's start, in its own frame
    let start = r["start_ned"].as_array().unwrap();
    assert!((start[0].as_f64().unwrap() - 1.0).abs() < 1e-3, "{r}");
    assert!((start[1].as_f64().unwrap() - 0.5).abs() < 1e-3, "{r}");
    assert_eq!(r["offboard_mode"], "OFFBOARD", "{r}");
    let target = r["target_ned"].as_array().unwrap()[2].as_f64().unwrap();
    assert!((target + 0.3).abs() < 1e-3, "the setpoint is 0.3 m up: {r}");
    let err = r["error_m"].as_f64().unwrap();
    assert!(err < 0.05, "held the setpoint {err} m off: {r}");
    assert_eq!(r["landed"], true);
    assert_eq!(r["disarmed"], true);
    assert!(
        console.contains("agent 1 (") && console.contains("disarmed"),
        "{console}"
    );
}

#[test]
fn mavsdk_flies_a_simulated_px4_vehicle_offboard_to_a_setpoint_and_lands_it() {
    let (r, console) = fly_with_mavsdk("px4", false);
    check_flight(&r, &console, "PX4");
    // PX4: offboard took it off; Land, then COM_DISARM_LAND disarmed it
    assert!(console.contains("-> OFFBOARD"), "{console}");
    assert!(console.contains("-> Land (AUTO.LAND)"), "{console}");
    assert!(console.contains("COM_DISARM_LAND"), "{console}");
}

#[test]
fn mavsdk_takes_off_a_simulated_px4_vehicle_to_0_3_m_flies_it_and_lands_it() {
    let (r, console) = fly_with_mavsdk("px4", true);
    check_flight(&r, &console, "PX4");
    // PX4: Action.takeoff is AUTO.TAKEOFF, which climbs to MIS_TAKEOFF_ALT
    assert!(console.contains("-> Takeoff (AUTO.TAKEOFF)"), "{console}");
    assert!(!console.contains("no takeoff"), "{console}");
    assert!(console.contains("-> OFFBOARD"), "{console}");
}

#[test]
fn mavsdk_flies_a_simulated_ardupilot_vehicle_guided_to_a_setpoint_and_lands_it() {
    let (r, console) = fly_with_mavsdk("ardupilot", true);
    check_flight(&r, &console, "ARDUPILOT");
    // ArduCopter: GUIDED and MAV_CMD_NAV_TAKEOFF took it off; LAND disarmed it on landing
    assert!(console.contains("-> GUIDED"), "{console}");
    assert!(console.contains("taking off to 0.30 m"), "{console}");
    assert!(console.contains("disarmed: landed (LAND)"), "{console}");
}
