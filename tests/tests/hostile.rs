//! A hostile process of the same user against a running swarm (`tests/src/bin/forge.rs`):
//! it cannot become a second publisher of any of the swarm's channels, and what it floods
//! into the channels of an absent follower (NaN, infinities, wrong and impossible senders,
//! far-future ticks, another layout) is refused and counted, and moves no vehicle.

use std::process::{Command, Stdio};
use std::time::Duration;

use swarm_tests::*;

/// The count of `reason` in the last `rejected` report of a member's log.
fn refused(log: &str, reason: &str) -> u64 {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("run finished"))
        .unwrap_or_else(|| panic!("no end of run in {log}"));
    let at = line.find(&format!("{reason}: ")).expect("reason listed") + reason.len() + 2;
    line[at..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn a_forger_cannot_publish_and_its_garbage_moves_no_vehicle() {
    let name = unique_name("hostile");
    let dir = TempDir::new(&name);
    // follower 2 is never started: the plant gives it up, and under `"zero"` it applies
    // no input of its own to it (the default `"brake"` would), so that any input on
    // follower 2 could only be a forged one
    let text = shipped("paper-adaptive.toml") + "\n[faults]\ndead_follower = \"zero\"\n";
    let graph = write_graph(&dir, &text, &name, Some(8.0));
    let out = dir.join("run");
    std::fs::create_dir_all(&out).unwrap();
    let log = |n: &str| out.join(format!("{n}.log"));
    let mut procs = Procs::new(&graph);
    procs.spawn(
        "plant-sim",
        Command::new(bin("plant-sim"))
            .args([
                "run".as_ref(),
                graph.as_os_str(),
                "--out".as_ref(),
                out.as_os_str(),
            ])
            .args(["--realtime", "--no-progress", "--log"])
            .arg(log("plant-sim"))
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    let member = |label: &str, id: Option<usize>| {
        let mut c = Command::new(bin(if id.is_some() { "agent" } else { "leader" }));
        c.arg("--graph").arg(&graph);
        if let Some(i) = id {
            c.arg("--id").arg(i.to_string());
        }
        c.args(["--realtime", "--log"])
            .arg(log(label))
            .stderr(Stdio::null());
        c
    };
    procs.spawn("leader", &mut member("leader", None));
    for i in [1, 3, 4] {
        procs.spawn(
            &format!("agent-{i}"),
            &mut member(&format!("agent-{i}"), Some(i)),
        );
    }
    // follower 2 is absent: the forger takes its channels and floods them
    procs.spawn(
        "flood",
        Command::new(bin("forge"))
            .args([
                "--swarm",
                &name,
                "--n",
                "4",
                "flood",
                "--as",
                "2",
                "--seconds",
                "12",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    await_log(
        &log("plant-sim"),
        "every agent joined",
        Duration::from_secs(60),
    );
    // another user can open none of the swarm's shared memory: owner only, ours included
    for f in shm_files(&name) {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(format!("/dev/shm/{f}")).map_or(0, |m| m.permissions().mode());
        assert_eq!(mode & 0o077, 0, "/dev/shm/{f} is open to others: {mode:o}");
    }
    // while the swarm flies and the flood goes on, no channel takes a second publisher
    let tried = Command::new(bin("forge"))
        .args(["--swarm", &name, "--n", "4", "try-all"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&tried.stdout);
    assert!(tried.status.success(), "{tried:?}");
    assert_eq!(said.lines().count(), 15, "{said}");
    assert!(!said.contains("PUBLISHED"), "a forger published:\n{said}");
    assert!(procs.wait("plant-sim", Duration::from_secs(60)).success());
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    assert_eq!(s["ticks"], 8000);
    let plant = &s["rejected"]["plant-sim"];
    eprintln!("the plant refused {plant}; faults {}", s["faults"]);
    for reason in ["non_finite", "wrong_sender", "future_tick", "wrong_layout"] {
        assert!(
            plant[reason].as_u64().unwrap() > 0,
            "plant refused no {reason}: {plant}"
        );
    }
    // the children of 2 refused what came on its channel, by reason, and told the plant
    // (the record), as their own logs say at the end
    for i in [3, 4] {
        let l = std::fs::read_to_string(log(&format!("agent-{i}"))).unwrap();
        let told = &s["rejected"][format!("agent-{i}")];
        for reason in ["non_finite", "wrong_sender", "future_tick"] {
            assert!(refused(&l, reason) > 0, "agent {i} refused no {reason}");
            let n = told[reason].as_u64().unwrap_or(0);
            assert!(n > 0 && n <= refused(&l, reason), "agent {i} told {told}");
        }
    }
    // no forged command moved a vehicle: follower 2 never had an input, and every
    // applied input is finite and inside its bound
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    for row in csv.lines().skip(1) {
        let c: Vec<&str> = row.split(',').collect();
        let (ux, uy): (f64, f64) = (c[6].parse().unwrap(), c[7].parse().unwrap());
        assert!(ux.is_finite() && uy.is_finite() && ux.abs() <= 3.0 && uy.abs() <= 3.0);
        if c[1] == "2" {
            assert_eq!((ux, uy), (0.0, 0.0), "follower 2 was moved: {row}");
        }
    }
    for (label, st) in procs.wait_all(Duration::from_secs(60)) {
        if label != "flood" {
            assert!(st.success(), "{label}: {st}");
        }
    }
    procs.assert_swarm_released(&name);
}
