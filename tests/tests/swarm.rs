//! The swarm as separate processes over iceoryx2, driven through the real binaries and
//! scripts. Every test swarm has a name of its own and every process is reaped.

use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::Duration;

use swarm_tests::*;
use topology::generate::RandomSwarm;
use topology::Protocol;

fn script(args: &[&std::ffi::OsStr]) -> Command {
    let mut c = Command::new(root().join("scripts/swarm.sh"));
    c.args(args).env("SWARM_NO_BUILD", "1");
    c
}

#[test]
fn lockstep_matches_in_process_byte_for_byte_for_the_paper_cases() {
    // the last case with every setting beyond the paper on (docs/spec.md "Beyond the paper")
    let beyond = "\n[laws]\nboundary_layer = 0.001\ncontrol_period = 0.005\n[disturbance]\nlink_delay = 7\nposition_noise = 0.002\nseed = 11\n";
    // every shipped file that flies without vehicles on one host (the three-host one is
    // tests/tests/multihost.rs's), and the Crazyflie flight
    for (g, extra) in [
        ("paper-static.toml", ""),
        ("paper-adaptive.toml", ""),
        ("paper-adaptive.toml", beyond),
        ("paper-static-flight.toml", ""),
        ("paper-adaptive-flight.toml", ""),
        ("example-3d.toml", ""),
        // a formation change while it flies, the offsets moving, through the safety
        // filter (its lists of sensed vehicles in every state message)
        ("swap-cbf.toml", ""),
        // the paper's flight architecture: Crazyflies tracking the law's references
        ("paper-adaptive-flight-cf.toml", ""),
    ] {
        let name = unique_name(&g[..g.len() - 5]);
        let dir = TempDir::new(&name);
        let graph = write_graph(&dir, &(shipped(g) + extra), &name, None);
        let (ip, ls) = (dir.join("in-process"), dir.join("lockstep"));
        let mut procs = Procs::new(&graph);
        procs.spawn(
            "in-process",
            script(&[
                "--in-process".as_ref(),
                graph.as_os_str(),
                "--out".as_ref(),
                ip.as_os_str(),
            ])
            .stdout(Stdio::null()),
        );
        assert!(procs.wait("in-process", Duration::from_secs(60)).success());
        procs.spawn(
            "lockstep",
            script(&[
                graph.as_os_str(),
                "--out".as_ref(),
                ls.as_os_str(),
                "--no-plots".as_ref(),
            ])
            .stdout(Stdio::piped()),
        );
        let status = procs.wait("lockstep", Duration::from_secs(300));
        assert!(status.success(), "{g}: swarm.sh failed");
        let a = std::fs::read(ip.join("trajectory.csv")).unwrap();
        let b = std::fs::read(ls.join("trajectory.csv")).unwrap();
        assert!(a.len() > 100_000);
        assert!(
            a == b,
            "{g}: lockstep trajectory differs from the in-process reference"
        );
        if g.contains("-cf") {
            let a = std::fs::read(ip.join("vehicles.csv")).unwrap();
            let b = std::fs::read(ls.join("vehicles.csv")).unwrap();
            assert!(a.len() > 100_000 && a == b, "{g}: vehicles.csv differs");
        }
        let (sa, sb) = (summary(&ip), summary(&ls));
        assert_eq!(sa["mode"], "in-process");
        assert_eq!(sb["mode"], "lockstep");
        for key in [
            "final_max_error",
            "settled_0_1_at",
            "gamma_converged_at",
            "followers",
            "P",
            "vehicles",
        ] {
            assert_eq!(sa[key], sb[key], "{g}: {key}");
        }
        if extra.is_empty() {
            assert!(sb["settled_0_1_at"].is_number(), "{g} converges");
        }
        assert_eq!(sb["rejected_samples"], 0);
        if !extra.is_empty() {
            assert_eq!(sb["laws"]["control_period"], 0.005);
            assert_eq!(sb["laws"]["control_ticks"], 5);
            assert_eq!(sb["disturbance"]["link_delay"], 7);
        }
        // one log per process
        let ids: Vec<u64> = sb["followers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["id"].as_u64().unwrap())
            .collect();
        assert!(ids.len() >= 2, "{g}: followers {ids:?}");
        let agents = ids.iter().map(|i| format!("agent-{i}"));
        for p in ["plant-sim".to_string(), "leader".to_string()]
            .into_iter()
            .chain(agents)
        {
            assert!(ls.join(format!("{p}.log")).exists(), "{g}: no {p}.log");
        }
        procs.assert_swarm_released(&name);
    }
}

#[test]
fn a_random_directed_graph_of_20_followers_converges_in_lockstep() {
    let name = unique_name("random20");
    let dir = TempDir::new(&name);
    let mut gen = RandomSwarm::new(&name, 20, 11, Protocol::Adaptive);
    gen.duration = 40.0;
    let graph = dir.join("g.toml");
    std::fs::write(&graph, gen.to_toml()).unwrap();
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    spawn_swarm(&mut procs, &graph, &out);
    for (label, s) in procs.wait_all(Duration::from_secs(600)) {
        assert!(s.success(), "{label} failed: {s}");
    }
    let s = summary(&out);
    assert_eq!(s["n"], 20);
    assert!(
        s["settled_0_1_at"].is_number(),
        "not settled: {}",
        s["final_max_error"]
    );
    assert!(s["final_max_error"].as_f64().unwrap() < 0.1);
}

#[test]
fn sixty_four_followers_complete_in_lockstep() {
    let name = unique_name("n64");
    let dir = TempDir::new(&name);
    let mut gen = RandomSwarm::new(&name, 64, 3, Protocol::Adaptive);
    gen.duration = 1.0;
    let graph = dir.join("g.toml");
    std::fs::write(&graph, gen.to_toml()).unwrap();
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    spawn_swarm(&mut procs, &graph, &out);
    for (label, s) in procs.wait_all(Duration::from_secs(300)) {
        assert!(s.success(), "{label} failed: {s}");
    }
    let s = summary(&out);
    assert_eq!(s["ticks"], 1000);
    assert_eq!(s["followers"].as_array().unwrap().len(), 64);
}

#[test]
fn a_second_swarm_with_the_same_name_is_refused_clearly() {
    let name = unique_name("twice");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-static.toml"), &name, Some(600.0));
    let out = dir.join("first");
    let mut procs = Procs::new(&graph);
    spawn_swarm(&mut procs, &graph, &out);
    await_log(
        &out.join("plant-sim.log"),
        "every agent joined",
        Duration::from_secs(30),
    );
    let second = Command::new(bin("plant-sim"))
        .arg("run")
        .arg(&graph)
        .arg("--out")
        .arg(dir.join("second"))
        .arg("--no-progress")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("a swarm named {name:?} is already running")),
        "{stderr}"
    );
    assert!(stderr.contains("plant-sim (pid "), "{stderr}");
    // the same for a second agent 2
    let agent = Command::new(bin("agent"))
        .arg("--graph")
        .arg(&graph)
        .args(["--id", "2"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&agent.stderr);
    assert_eq!(agent.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("agent-2 of this swarm is already running"),
        "{stderr}"
    );
    // the first swarm is unharmed: every one of its processes still runs
    for label in [
        "plant-sim",
        "leader",
        "agent-1",
        "agent-2",
        "agent-3",
        "agent-4",
    ] {
        assert!(procs.running(label), "{label} of the first swarm stopped");
    }
}

#[test]
fn sigint_to_the_script_leaves_no_process_and_no_shared_memory() {
    let name = unique_name("sigint");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(600.0));
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    let mut cmd = script(&[
        graph.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--no-plots".as_ref(),
    ]);
    // SIGINT as a terminal delivers it: a suite started in the background of a
    // non-interactive shell inherits SIGINT ignored, and bash cannot trap a signal that
    // was ignored when it started
    // SAFETY: signal(2) between fork and exec only changes a disposition.
    unsafe {
        cmd.pre_exec(|| {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            Ok(())
        });
    }
    let script_pid = procs.spawn("swarm.sh", cmd.stdout(Stdio::null()).stderr(Stdio::null()));
    await_log(
        &out.join("plant-sim.log"),
        "every agent joined",
        Duration::from_secs(30),
    );
    let ours: Vec<u32> = pids_mentioning(&graph.to_string_lossy())
        .into_iter()
        .filter(|&p| p != script_pid)
        .collect();
    assert_eq!(
        ours.len(),
        6,
        "plant, leader and 4 agents run as processes: {ours:?}"
    );
    assert!(!shm_files(&name).is_empty(), "the swarm uses shared memory");
    // SAFETY: kill(2) on a pid this test started.
    assert_eq!(unsafe { libc::kill(script_pid as i32, libc::SIGINT) }, 0);
    let status = procs.wait("swarm.sh", Duration::from_secs(30));
    assert!(!status.success());
    for p in &ours {
        assert!(!alive(*p), "process {p} survived the script");
    }
    let left = shm_files(&name);
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}

#[test]
fn an_agent_with_an_id_the_file_lacks_exits_1_clearly() {
    let name = unique_name("badid");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-static.toml"), &name, None);
    let out = Command::new(bin("agent"))
        .arg("--graph")
        .arg(&graph)
        .args(["--id", "9"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("has no follower 9: its followers are 1 to 4"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"));
    // and a broken graph file is reported by file:line:col, not a panic
    let broken = dir.join("broken.toml");
    std::fs::write(
        &broken,
        shipped("paper-static.toml").replace("dim = 2", "dim = 5"),
    )
    .unwrap();
    let out = Command::new(bin("agent"))
        .arg("--graph")
        .arg(&broken)
        .args(["--id", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr.contains(&format!(
            "{}:6:7: dim = 5 is not supported",
            broken.display()
        )),
        "{stderr}"
    );
    assert!(shm_files(&name).is_empty());
}

#[test]
fn the_paper_adaptive_case_converges_in_real_time_at_1_khz() {
    let name = unique_name("realtime");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(15.0));
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    spawn_swarm_with(&mut procs, &graph, &out, &["--realtime"]);
    let asks = realtime_plant_asks(&out, "plant-sim", Duration::from_secs(60));
    for (label, s) in procs.wait_all(Duration::from_secs(120)) {
        assert!(s.success(), "{label} failed: {s}");
    }
    let s = summary(&out);
    assert_eq!(s["mode"], "realtime");
    assert_realtime_plant(&asks, &s, true);
    assert_eq!(s["ticks"], 15_000);
    // real time: 15 simulated seconds take (at least) 15 wall seconds
    assert!(s["wall_seconds"].as_f64().unwrap() >= 15.0);
    // the lockstep run settles below 0.1 at 11.7 s (11.678, docs/paper-reproduction.md); a
    // swarm that keeps up settles within 0.1 s of it (four runs here: 11.645 to 11.687; a
    // held command moves the trajectory a little)
    let settled = s["settled_0_1_at"].as_f64().expect("settles below 0.1");
    assert!((settled - 11.7).abs() < 0.1, "settled at {settled}");
    let rt = &s["realtime"];
    let agents = rt["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 5);
    for key in ["missed_ticks", "late_commands", "plant_overruns"] {
        assert!(rt[key].is_u64(), "{key}");
    }
    // This test runs with nothing beside it (.config/nextest.toml). Alone on the 2-core
    // machine, three runs missed 0, 87 and 354 of the 75,005 agent-ticks (at most 0.47 %;
    // BENCHMARKS.md's N = 4 rows: 0.10-0.69 %); 2 % is four times the worst of them.
    let ticks = rt["agent_ticks"].as_u64().unwrap();
    assert_eq!(ticks, 5 * 15_001);
    let missed = rt["missed_ticks"].as_u64().unwrap();
    assert!(
        missed * 50 < ticks,
        "missed {missed} of {ticks} agent-ticks (at most 2 %)"
    );
    // The age of a command's oldest neighbour message: at 1 kHz the followers act on the
    // freshest data, so it is under a period (a message of this tick) for most commands
    // and one period for a message of the tick before (measured: p50 0.000, p99 0.005-0.006,
    // max 1.007-3.009 ms). p99 under 2 periods; the max, one scheduling hiccup's worth,
    // under 50 ms, a tenth of the neighbour timeout (0.5 s) past which a parent is not used.
    let age = |k: &str| rt[k].as_f64().unwrap_or_else(|| panic!("{k}: {rt}"));
    let (p50, p99, max) = (age("age_ms_p50"), age("age_ms_p99"), age("age_ms_max"));
    assert!(0.0 <= p50 && p50 <= p99 && p99 <= max, "{rt}");
    assert!(p50 < 1.0 && p99 < 2.0, "ages p50 {p50} ms, p99 {p99} ms");
    assert!(max < 50.0, "age max {max} ms");
}

#[test]
fn after_kill_9_of_every_process_a_fresh_start_runs_to_the_end() {
    let name = unique_name("kill9");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-static.toml"), &name, Some(600.0));
    let mut procs = Procs::new(&graph);
    let first = dir.join("first");
    spawn_swarm(&mut procs, &graph, &first);
    await_log(
        &first.join("plant-sim.log"),
        "every agent joined",
        Duration::from_secs(30),
    );
    procs.kill9_all();
    assert!(
        !shm_files(&name).is_empty(),
        "a crash leaves shared memory behind"
    );
    // the same swarm again, shorter: it cleans what the dead left and runs to the end
    let text = std::fs::read_to_string(&graph)
        .unwrap()
        .replace("duration = 600", "duration = 5");
    std::fs::write(&graph, text).unwrap();
    let second = dir.join("second");
    spawn_swarm(&mut procs, &graph, &second);
    for (label, s) in procs.wait_all(Duration::from_secs(120)) {
        assert!(s.success(), "{label} failed after the crash: {s}");
    }
    assert_eq!(summary(&second)["ticks"], 5000);
    // whoever of the second swarm came first cleaned up after the dead
    let logs: String = std::fs::read_dir(&second)
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "log"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .collect();
    assert!(
        logs.contains("removed resources of dead processes"),
        "{logs}"
    );
    procs.assert_swarm_released(&name);
}

/// `plant-sim clean` is the documented way out after a crash: it must leave nothing of the
/// swarm in /dev/shm, the tick latch (a file of ours, not iceoryx2's) included.
#[test]
fn plant_sim_clean_removes_everything_a_kill_9_left() {
    let name = unique_name("clean9");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-static.toml"), &name, Some(600.0));
    let mut procs = Procs::new(&graph);
    let out = dir.join("run");
    spawn_swarm(&mut procs, &graph, &out);
    await_log(
        &out.join("plant-sim.log"),
        "every agent joined",
        Duration::from_secs(30),
    );
    procs.kill9_all();
    let left = shm_files(&name);
    assert!(
        left.iter().any(|f| f.ends_with("_latch")),
        "a killed plant leaves its latch: {left:?}"
    );
    let clean = Command::new(bin("plant-sim"))
        .arg("clean")
        .arg(&graph)
        .output()
        .unwrap();
    assert!(clean.status.success(), "{clean:?}");
    let stdout = String::from_utf8_lossy(&clean.stdout);
    assert!(stdout.contains("dead process(es)"), "{stdout}");
    assert!(shm_files(&name).is_empty(), "left: {:?}", shm_files(&name));
}

/// Members started in any order, some seconds apart, the plant among them: every process
/// waits for the others' services and nobody gives up (a start-up race once killed an agent
/// with "service out/99: DoesNotExist").
#[test]
fn members_started_in_any_order_and_late_all_join() {
    let name = unique_name("order");
    let dir = TempDir::new(&name);
    let mut gen = RandomSwarm::new(&name, 12, 5, Protocol::Adaptive);
    gen.duration = 2.0;
    let graph = dir.join("g.toml");
    std::fs::write(&graph, gen.to_toml()).unwrap();
    let out = dir.join("run");
    std::fs::create_dir_all(&out).unwrap();
    let log = |n: &str| out.join(format!("{n}.log"));
    let mut procs = Procs::new(&graph);
    // a fixed shuffle of the plant (-1), the leader (0) and the followers, with pauses
    let order: [i32; 14] = [7, 3, 12, -1, 1, 9, 0, 11, 2, 5, 10, 4, 8, 6];
    for (pos, &who) in order.iter().enumerate() {
        if pos % 4 == 3 {
            // a deliberate gap in the start-up, the scenario under test
            std::thread::sleep(Duration::from_millis(700));
        }
        let (label, mut cmd) = match who {
            -1 => {
                let mut c = Command::new(bin("plant-sim"));
                c.arg("run")
                    .arg(&graph)
                    .arg("--out")
                    .arg(&out)
                    .arg("--no-progress")
                    .arg("--log")
                    .arg(log("plant-sim"));
                ("plant-sim".to_string(), c)
            }
            0 => {
                let mut c = Command::new(bin("leader"));
                c.arg("--graph").arg(&graph).arg("--log").arg(log("leader"));
                ("leader".to_string(), c)
            }
            i => {
                let label = format!("agent-{i}");
                let mut c = Command::new(bin("agent"));
                c.arg("--graph")
                    .arg(&graph)
                    .args(["--id", &i.to_string()])
                    .arg("--log")
                    .arg(log(&label));
                (label, c)
            }
        };
        procs.spawn(&label, cmd.stdout(Stdio::null()).stderr(Stdio::null()));
    }
    for (label, s) in procs.wait_all(Duration::from_secs(120)) {
        assert!(s.success(), "{label} failed: {s}");
    }
    assert_eq!(summary(&out)["ticks"], 2000);
    procs.assert_swarm_released(&name);
}

/// Ctrl-C of a running swarm leaves a run directory that can be inspected: a summary of
/// what was flown, marked incomplete, and figures drawn from it.
#[test]
fn an_interrupted_run_leaves_a_summary_marked_incomplete() {
    let name = unique_name("interrupted");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(600.0));
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    spawn_swarm(&mut procs, &graph, &out);
    let plant_log = out.join("plant-sim.log");
    await_log(&plant_log, "sim time 5 s", Duration::from_secs(60));
    let plant = pids_mentioning(&plant_log.to_string_lossy());
    assert_eq!(plant.len(), 1);
    signal(plant[0], libc::SIGINT);
    let status = procs.wait("plant-sim", Duration::from_secs(30));
    assert!(!status.success(), "an interrupted run is no success");
    let s = summary(&out);
    assert_eq!(s["complete"], false);
    let ticks = s["ticks"].as_u64().unwrap();
    assert!((5000..600_000).contains(&ticks), "flown {ticks} ticks");
    let plot = Command::new(bin("plant-sim"))
        .arg("plot")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        plot.status.success(),
        "{}",
        String::from_utf8_lossy(&plot.stderr)
    );
    assert!(out.join("figures/errors.png").exists());
}

/// A user's own iceoryx2.toml (`iox2 config generate local` writes one in
/// ~/.config/iceoryx2/, and `plant-sim iox2-config` one in ./config/) must not change the
/// config a swarm process builds: every process gets the defaults plus the swarm's prefix.
#[test]
fn a_stray_iceoryx2_config_does_not_reach_the_swarm() {
    let name = unique_name("stray");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-static.toml"), &name, None);
    let write_config = |home: &std::path::Path, cwd: &std::path::Path, into: &std::path::Path| {
        let out = Command::new(bin("plant-sim"))
            .arg("iox2-config")
            .arg(&graph)
            .arg("--dir")
            .arg(into)
            .env("HOME", home)
            .current_dir(cwd)
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        std::fs::read_to_string(into.join("config/iceoryx2.toml")).unwrap()
    };
    let clean_home = dir.join("clean-home");
    std::fs::create_dir_all(&clean_home).unwrap();
    let reference = write_config(&clean_home, &clean_home, &dir.join("reference"));
    assert!(
        reference.contains(&format!("prefix = \"iox2_{name}_\"")),
        "{reference}"
    );
    // a stray file in both places iceoryx2 looks, with other timeouts, buffers and prefix
    let stray = reference
        .replace(&format!("iox2_{name}_"), "stray_")
        .replace("secs = 1\n", "secs = 7\n")
        .replace(
            "subscriber-max-buffer-size = 2",
            "subscriber-max-buffer-size = 9",
        );
    assert_ne!(stray, reference);
    let home = dir.join("home");
    let cwd = dir.join("cwd");
    for f in [
        home.join(".config/iceoryx2/iceoryx2.toml"),
        cwd.join("config/iceoryx2.toml"),
    ] {
        std::fs::create_dir_all(f.parent().unwrap()).unwrap();
        std::fs::write(&f, &stray).unwrap();
    }
    let seen = write_config(&home, &cwd, &dir.join("seen"));
    assert_eq!(
        seen, reference,
        "a stray iceoryx2.toml changed the swarm's config"
    );
}

/// An `--out` that cannot be written, or a disk that fills up, is a clear error that names
/// the run directory, before anything flies or when the disk is full, never a panic.
#[test]
fn an_unwritable_or_full_run_directory_is_a_clear_error() {
    let name = unique_name("noroom");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-static.toml"), &name, Some(5.0));
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let out = file.join("run");
    for args in [
        vec![
            "in-process".as_ref(),
            graph.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ],
        vec![
            "run".as_ref(),
            graph.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--no-progress".as_ref(),
        ],
    ] {
        let started = std::time::Instant::now();
        let r = Command::new(bin("plant-sim")).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{err}");
        assert!(
            err.contains(&format!("cannot write the run directory {}", out.display())),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        // the plant fails before it waits for anyone
        assert!(started.elapsed() < Duration::from_secs(10));
    }
    // a full disk: a 64 KiB tmpfs of a mount namespace of its own; root mounts it there
    // (as in CI), anyone else in a user namespace of their own as well, where they are
    // root (`unshare -r`): the half runs for every user, or fails saying why
    // SAFETY: geteuid only reads this process's effective user id.
    let is_root = unsafe { libc::geteuid() } == 0;
    let namespaces: &[&str] = if is_root { &["-m"] } else { &["-r", "-m"] };
    let small = dir.join("small");
    std::fs::create_dir_all(&small).unwrap();
    let script = format!(
        "mount -t tmpfs -o size=64k tmpfs '{0}' && exec '{1}' in-process '{2}' --out '{0}/run'",
        small.display(),
        bin("plant-sim").display(),
        graph.display()
    );
    let r = Command::new("unshare")
        .args(namespaces)
        .args(["--propagation", "private", "sh", "-c", &script])
        .output()
        .expect("unshare (util-linux) runs");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !err.contains("unshare failed") && !err.contains("mount: "),
        "the full-disk half could not mount its tmpfs (`unshare {}`: as a normal user it \
         needs unprivileged user namespaces, kernel.unprivileged_userns_clone = 1): {err}",
        namespaces.join(" ")
    );
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write the run directory"), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
