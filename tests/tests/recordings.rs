//! The plant's telemetry and what observers make of it: `run.rrd` and `run.mcap` of a run
//! in which a follower is killed and rejoins, and of a quadrotor flight, checked with the
//! field's own readers (the Python rerun-sdk, rosbags, mcap; `tests/readers/check_run.py`),
//! a stalled observer that the plant flies past, and `scripts/view.sh` attached to a running
//! swarm; the separation of summary.json against SciPy's scan of the recorded states. Every swarm has its own name; every process is reaped.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use swarm_tests::*;

const LIMIT: Duration = Duration::from_secs(120);

fn check_run(out: &Path, expect: &[&str]) -> serde_json::Value {
    let mut cmd = Command::new(python());
    cmd.arg(root().join("tests/readers/check_run.py")).arg(out);
    for e in expect {
        cmd.args(["--expect-event", e]);
    }
    let run = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "the readers refused the recordings:\n{}\n{stdout}",
        String::from_utf8_lossy(&run.stderr)
    );
    serde_json::from_str(&stdout).expect("check_run prints JSON")
}

/// `tests/readers/separation_scan.py` on a run directory: SciPy's pdist over every
/// recorded tick against summary.json's `separation` (`exact`: the run recorded every
/// tick, so the two must be the same numbers).
fn separation_scan(out: &Path, exact: bool) -> serde_json::Value {
    let mut cmd = Command::new(python());
    cmd.arg(root().join("tests/readers/separation_scan.py"))
        .arg(out);
    if exact {
        cmd.arg("--exact");
    }
    let run = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "the scan disagrees with summary.json's separation:\n{}\n{stdout}",
        String::from_utf8_lossy(&run.stderr)
    );
    serde_json::from_str(&stdout).expect("separation_scan prints JSON")
}

/// The paper's adaptive flight (offsets 1 m and 0.6 m apart) with `[safety] radius =
/// 0.4`, every tick recorded, in process: as double integrators and as Crazyflies (whose
/// take-off and landing count too). The closest pair, its time and every conflict (closer
/// than 0.8 m) in summary.json are SciPy's scan of the recorded states, to 1e-12; the
/// formation's neighbours at 0.6 m are in conflict for good, so the scan has something
/// to find.
#[test]
fn the_separation_of_a_run_is_a_scan_of_its_states() {
    for (file, secs) in [
        ("paper-adaptive-flight.toml", 20.0),
        ("paper-adaptive-flight-cf.toml", 4.0),
    ] {
        let name = unique_name("separation");
        let dir = TempDir::new(&name);
        let text = shipped(file).replace("record_every = 10", "record_every = 1")
            + "\n[safety]\nradius = 0.4\n";
        let g = write_graph(&dir, &text, &name, Some(secs));
        let out = dir.join("run");
        let run = Command::new(bin("plant-sim"))
            .arg("in-process")
            .arg(&g)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let found = separation_scan(&out, true);
        let sep = &found["summary"];
        eprintln!("{file}: {sep}");
        assert_eq!(sep["conflict_m"], 0.8);
        let conflicts = sep["conflicts"].as_array().unwrap();
        assert!(!conflicts.is_empty(), "{file}: no conflict to check: {sep}");
        // still in conflict at the end: the formation's own spacing is 0.6 m
        assert!(conflicts.iter().any(|c| c["until"].is_null()), "{sep}");
        assert!(sep["min_m"].as_f64().unwrap() < 0.8, "{sep}");
        if file.contains("-cf") {
            assert_eq!(found["source"], "vehicles.csv");
        }
        // the console says it too
        let said = String::from_utf8_lossy(&run.stdout);
        assert!(said.contains("  separation: closest "), "{said}");
    }
}

/// A user's story: `scripts/swarm.sh --record` of the paper's adaptive case, a follower
/// killed with SIGKILL mid-run and restarted by the supervisor. Both recordings open in
/// the readers, hold every recorded tick at the trajectory's positions, and tell of the
/// death and the rejoin, and (with a keep-out radius the formation's 0.6 m neighbours
/// break) of the conflicts.
#[test]
fn a_recorded_run_with_a_killed_follower_opens_in_the_fields_readers() {
    let name = unique_name("rec-kill");
    let dir = TempDir::new(&name);
    let text = shipped("paper-adaptive.toml") + "\n[safety]\nradius = 0.4\n";
    let g = write_graph(&dir, &text, &name, Some(30.0));
    let out = dir.join("run");
    std::fs::create_dir_all(&out).unwrap();
    let mut procs = Procs::new(&g);
    let err = std::fs::File::create(dir.join("swarm.err")).unwrap();
    procs.spawn(
        "swarm.sh",
        Command::new(root().join("scripts/swarm.sh"))
            // paced, so that the supervisor's restart lands mid-run
            .args([
                "--record",
                "--restart",
                "on-failure",
                "--pace",
                "5",
                "--no-plots",
            ])
            .arg(&g)
            .arg("--out")
            .arg(&out)
            .env("SWARM_NO_BUILD", "1")
            .stdout(Stdio::piped())
            .stderr(err),
    );
    let plant = out.join("plant-sim.log");
    await_log(&plant, "telemetry observers attached", LIMIT);
    await_log(&plant, "sim time 5 s", LIMIT);
    kill9(member_pid(&out, "agent-2"));
    await_log(&plant, "fault: agent-2 rejoined", LIMIT);
    let status = procs.wait("swarm.sh", LIMIT);
    assert!(
        status.success(),
        "swarm.sh: {status}: {}",
        std::fs::read_to_string(dir.join("swarm.err")).unwrap_or_default()
    );

    let s = summary(&out);
    assert_eq!(s["complete"], true);
    let frames = s["telemetry"]["frames"].as_u64().unwrap();
    assert_eq!(frames, 3001, "every 10th tick of 30 s and the last");
    assert_eq!(s["telemetry"]["dropped"], 0);
    assert!(!s["separation"]["conflicts"].as_array().unwrap().is_empty());
    let found = check_run(
        &out,
        &[
            "agent-2 dead",
            "agent-2 rejoined",
            "conflict: agent 1 and agent 3",
        ],
    );
    assert_eq!(found["rrd_frames"], 3001);
    assert_eq!(found["mcap_frames_compared"], 3001);
    // point agents: their poses are trajectory.csv's with the identity orientation (the
    // readers refuse anything else), and no vehicle is drawn
    assert_eq!(found["mcap_poses_of"], "trajectory.csv");
    assert_eq!(found["mcap_largest_rotation"], 0.0);
    assert!(found.get("rrd_vehicle_poses").is_none(), "{found}");
    // the closest pair over every tick is never farther than the recorded ticks' closest
    separation_scan(&out, false);
    let view = std::fs::read_to_string(out.join("swarm-view.out")).unwrap();
    assert!(view.contains("missed 0 frames and 0 events"), "{view}");
    procs.assert_swarm_released(&name);
}

/// A user's story: `scripts/swarm.sh --record` of the paper's adaptive flight flown by
/// Crazyflies (`model = "quadrotor"`). The recordings carry each vehicle's pose: in
/// run.rrd as a Transform3D per vehicle per recorded tick, its position and attitude those
/// of vehicles.csv to float32; in run.mcap the PoseArray and each Odometry its position
/// and attitude, the Odometry's twist its body-frame velocity and body rates, to 1e-12,
/// at the same ticks.
#[test]
fn a_recorded_quadrotor_flight_carries_each_vehicles_pose() {
    let name = unique_name("rec-quad");
    let dir = TempDir::new(&name);
    let g = write_graph(
        &dir,
        &shipped("paper-adaptive-flight-cf.toml"),
        &name,
        Some(6.0),
    );
    let out = dir.join("run");
    std::fs::create_dir_all(&out).unwrap();
    let mut procs = Procs::new(&g);
    let err = std::fs::File::create(dir.join("swarm.err")).unwrap();
    procs.spawn(
        "swarm.sh",
        Command::new(root().join("scripts/swarm.sh"))
            .args(["--record", "--no-plots"])
            .arg(&g)
            .arg("--out")
            .arg(&out)
            .env("SWARM_NO_BUILD", "1")
            .stdout(Stdio::piped())
            .stderr(err),
    );
    let status = procs.wait("swarm.sh", LIMIT);
    assert!(
        status.success(),
        "swarm.sh: {status}: {}",
        std::fs::read_to_string(dir.join("swarm.err")).unwrap_or_default()
    );
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    assert_eq!(s["telemetry"]["dropped"], 0);
    let frames = s["telemetry"]["frames"].as_u64().unwrap();
    assert_eq!(frames, 601, "every 10th tick of 6 s and the last");
    let found = check_run(&out, &[]);
    assert_eq!(found["rrd_frames"], frames);
    assert_eq!(
        found["rrd_vehicle_poses"],
        serde_json::Value::from(vec![frames; 5])
    );
    assert_eq!(found["mcap_poses_of"], "vehicles.csv");
    assert_eq!(found["mcap_frames_compared"], frames);
    assert_eq!(found["mcap_odometry_compared"], 5 * frames);
    // the vehicles tilt to accelerate: the attitudes compared are not the identity
    let turned = found["mcap_largest_rotation"].as_f64().unwrap();
    assert!(turned > 0.01, "largest |(qx, qy, qz)| {turned}");
    let scan = separation_scan(&out, false);
    assert_eq!(scan["source"], "vehicles.csv");
    procs.assert_swarm_released(&name);
}

/// An observer that stops reading (SIGSTOP) costs the plant nothing: lockstep flies on (a
/// plant that waited for it would hang here for good), the frames it could not hand over
/// are counted in summary.json, and the observer, continued, counts the same frames
/// missed by the gaps in their numbers and finishes its bag.
#[test]
fn the_plant_flies_past_a_stalled_observer() {
    let name = unique_name("rec-stall");
    let dir = TempDir::new(&name);
    let g = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(60.0));
    let out = dir.join("run");
    std::fs::create_dir_all(&out).unwrap();
    let mut procs = Procs::new(&g);
    let view = procs.spawn(
        "swarm-view",
        Command::new(bin("swarm-view"))
            .arg(&g)
            .arg("--mcap")
            .arg(dir.join("run.mcap"))
            .arg("--log")
            .arg(dir.join("swarm-view.log"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    spawn_swarm_with(&mut procs, &g, &out, &["--observers", "1", "--pace", "10"]);
    let plant = out.join("plant-sim.log");
    await_log(&plant, "sim time 5 s", LIMIT);
    signal(view, libc::SIGSTOP);
    // nobody reads now: the observer's 256-frame buffer is full 2.6 s of simulated time
    // later, and the run goes on
    await_log(&plant, "sim time 20 s", LIMIT);
    signal(view, libc::SIGCONT);
    let status = procs.wait("plant-sim", LIMIT);
    assert!(status.success(), "plant-sim: {status}");
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    let dropped = s["telemetry"]["dropped"].as_u64().unwrap();
    assert!(
        dropped > 1000,
        "frames not handed to the stalled observer: {dropped}"
    );
    assert_eq!(s["telemetry"]["observers_max"], 1);
    let status = procs.wait("swarm-view", LIMIT);
    assert!(status.success(), "swarm-view: {status}");
    let log = std::fs::read_to_string(dir.join("swarm-view.log")).unwrap();
    let line = log
        .lines()
        .find(|l| l.contains("frames ("))
        .unwrap_or_else(|| panic!("no report in {log}"));
    let missed: u64 = line
        .split("missed ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    // the observer's count of gaps is the plant's count of frames it did not take
    assert_eq!(missed, dropped, "{line}");
    assert!(line.contains("the run ended"), "{line}");
    let info = Command::new(python())
        .args([
            "-c",
            "import sys; from mcap.reader import make_reader; s = make_reader(open(sys.argv[1], 'rb')).get_summary(); print(s.statistics.message_count)",
        ])
        .arg(dir.join("run.mcap"))
        .output()
        .unwrap();
    assert!(info.status.success(), "{info:?}");
    let messages: u64 = String::from_utf8_lossy(&info.stdout)
        .trim()
        .parse()
        .unwrap();
    assert!(messages > 0, "the bag was finished with its summary");
    procs.assert_swarm_released(&name);
}

/// `scripts/view.sh` as docs/recording.md has a user run it beside a running swarm: it
/// finds the swarm, streams it to the Rerun viewer listening on its port, keeps what it
/// saw with `--rrd`, and ends with the run. The viewer here is the readers' own Rerun
/// (rerun-sdk) serving gRPC without a window (`rerun --serve-grpc`), so no display is
/// needed; `rerun rrd verify` reads the file back.
#[test]
fn view_sh_streams_a_running_swarm_to_the_viewer_and_keeps_what_it_saw() {
    let name = unique_name("viewsh");
    let dir = TempDir::new(&name);
    let g = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(20.0));
    let rerun = root().join("target/venv/bin/rerun");
    assert!(
        rerun.exists(),
        "{} is missing: scripts/setup.sh --readers",
        rerun.display()
    );
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let mut procs = Procs::new(&g);
    procs.spawn(
        "rerun",
        Command::new(&rerun)
            .args(["--serve-grpc", "--port", &port.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    let deadline = std::time::Instant::now() + LIMIT;
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            std::time::Instant::now() < deadline && procs.running("rerun"),
            "the Rerun server never listened on {port}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // the viewer first: it waits up to 5 s for the swarm to appear
    let rrd = dir.join("seen.rrd");
    procs.spawn(
        "view.sh",
        Command::new(root().join("scripts/view.sh"))
            .arg(&g)
            .args(["--port", &port.to_string(), "--rrd"])
            .arg(&rrd)
            .env("SWARM_NO_BUILD", "1")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("view.err")).unwrap()),
    );
    let out = dir.join("run");
    procs.spawn(
        "swarm.sh",
        Command::new(root().join("scripts/swarm.sh"))
            .args(["--pace", "4", "--no-plots"])
            .arg(&g)
            .arg("--out")
            .arg(&out)
            .env("SWARM_NO_BUILD", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    assert!(procs.wait("swarm.sh", LIMIT).success(), "swarm.sh failed");
    let status = procs.wait("view.sh", LIMIT);
    let said = std::fs::read_to_string(dir.join("view.err")).unwrap();
    assert!(status.success(), "view.sh: {status}\n{said}");
    assert!(
        said.contains(&format!(
            "streaming swarm \"{name}\" to the Rerun viewer at rerun+http://127.0.0.1:{port}/proxy"
        )),
        "{said}"
    );
    let verify = Command::new(&rerun)
        .args(["rrd", "verify"])
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(verify.status.success(), "rerun rrd verify: {verify:?}");
    let stats = Command::new(&rerun)
        .args(["rrd", "stats"])
        .arg(&rrd)
        .output()
        .unwrap();
    let stats = String::from_utf8_lossy(&stats.stdout);
    assert!(
        stats.contains("world/agents"),
        "the recording has the swarm: {stats}"
    );
}

/// `scripts/screenshot-view.sh`, which makes the README's picture of the Rerun viewer,
/// into a test folder: it records a flight with a killed follower, opens it in the real
/// viewer under Xvfb with software rendering, and saves a 1600 x 1000 PNG. It installs
/// Xvfb and Mesa's Vulkan driver itself where they are missing (as root).
#[test]
fn screenshot_view_sh_saves_the_viewers_picture() {
    let dir = TempDir::new(&unique_name("shot"));
    let png = dir.join("view.png");
    let run = Command::new(root().join("scripts/screenshot-view.sh"))
        .arg(&png)
        .env("SWARM_NO_BUILD", "1")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "screenshot-view.sh: {}\n{}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    assert_eq!((be(&bytes[16..20]), be(&bytes[20..24])), (1600, 1000));
    // a drawn window, not a blank one: a blank 1600 x 1000 PNG compresses to a few kB
    assert!(bytes.len() > 50_000, "{} bytes", bytes.len());
}

/// The safety filter's program (agent::safety) against CVXPY's solution of the same
/// problem, rebuilt by tests/readers/cbf_qp.py from the physical inputs alone (the
/// barrier rows of Wang, Ames and Egerstedt, the box, the right-hand rule's target, the
/// fallback's braking): random scenes in two and three dimensions with 0 to 8 sensed
/// vehicles, every outcome among them, each filtered answer within 1e-6 of CVXPY's. The
/// same reader refuses an answer moved by 1e-5, so it can tell.
#[test]
fn the_safety_filters_program_is_cvxpys() {
    let cases = Command::new(bin("bench"))
        .args(["safety", "--cases", "1500", "--seed", "11"])
        .output()
        .unwrap();
    assert!(
        cases.status.success(),
        "{}",
        String::from_utf8_lossy(&cases.stderr)
    );
    let reader = |input: &[u8]| {
        let mut child = Command::new(python())
            .arg(root().join("tests/readers/cbf_qp.py"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        use std::io::Write as _;
        child.stdin.take().unwrap().write_all(input).unwrap();
        child.wait_with_output().unwrap()
    };
    let run = reader(&cases.stdout);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "CVXPY disagrees with the filter:\n{}\n{stdout}",
        String::from_utf8_lossy(&run.stderr)
    );
    let found: serde_json::Value = serde_json::from_str(&stdout).expect("cbf_qp prints JSON");
    assert_eq!(found["cases"], 1500);
    for (outcome, at_least) in [("law", 100), ("filtered", 100), ("fallback", 10)] {
        assert!(
            found[outcome].as_u64().unwrap() >= at_least,
            "{outcome}: {found}"
        );
    }
    assert!(found["max_diff"].as_f64().unwrap() <= 1e-6, "{found}");
    // one filtered answer moved by 1e-5 is refused
    let text = String::from_utf8(cases.stdout).unwrap();
    let line = text
        .lines()
        .find(|l| l.contains("\"outcome\":\"filtered\""))
        .unwrap();
    let mut case: serde_json::Value = serde_json::from_str(line).unwrap();
    let u0 = case["u"][0].as_f64().unwrap();
    case["u"][0] = serde_json::json!(u0 + 1e-5);
    let bad = reader(format!("{case}\n").as_bytes());
    assert!(
        !bad.status.success(),
        "a moved answer passed: {}",
        String::from_utf8_lossy(&bad.stdout)
    );
}
