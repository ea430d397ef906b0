//! The telemetry_watch example watches a real swarm of processes (the plant, the leader
//! and four followers of the paper's adaptive case) and prints the formation error as it
//! falls, to the number the run's summary.json records at its end.

use std::process::Command;
use std::time::Duration;

use swarm_tests::{
    bin, shipped, spawn_swarm_with, summary, unique_name, write_graph, Procs, TempDir,
};

#[test]
fn the_watcher_prints_the_formation_error_falling_below_0_1() {
    let name = unique_name("watch");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(15.0));
    let run = dir.join("run");
    let printed = dir.join("watch.out");
    let mut procs = Procs::new(&graph);
    procs.spawn(
        "watch",
        Command::new(bin("examples/telemetry_watch"))
            .arg(&graph)
            .args(["--wait", "120"])
            .stdout(std::fs::File::create(&printed).unwrap())
            .stderr(std::fs::File::create(dir.join("watch.err")).unwrap()),
    );
    // the plant waits for one observer before its first tick: the watcher sees t = 0
    spawn_swarm_with(&mut procs, &graph, &run, &["--observers", "1"]);
    for (label, s) in procs.wait_all(Duration::from_secs(300)) {
        let err = std::fs::read_to_string(dir.join("watch.err")).unwrap_or_default();
        assert!(s.success(), "{label}: {s} (the watcher said: {err})");
    }

    let text = std::fs::read_to_string(&printed).unwrap();
    let rows: Vec<(f64, f64)> = text
        .lines()
        .filter(|l| l.starts_with("t="))
        .map(|l| {
            let field = |key: &str| -> f64 {
                l.split(' ')
                    .find_map(|w| w.strip_prefix(key))
                    .unwrap_or_else(|| panic!("{key} in {l:?}"))
                    .parse()
                    .unwrap_or_else(|e| panic!("{l:?}: {e}"))
            };
            (field("t="), field("max_error="))
        })
        .collect();
    let end = text.lines().last().unwrap_or("");
    assert!(
        end.starts_with("end: final frame at t=15.000"),
        "{end}\n{text}"
    );
    // a line per 0.1 s of swarm time from t = 0 (the reader may miss frames of a
    // lockstep run at full speed, never the first: the plant waited for it)
    assert_eq!(rows[0].0, 0.0, "{text}");
    assert!(rows.len() >= 20, "{} lines:\n{text}", rows.len());
    assert!(rows.windows(2).all(|w| w[1].0 > w[0].0), "{text}");
    assert!(rows.iter().all(|r| r.1.is_finite()), "{text}");
    // the error starts large and falls below 0.1 (from 11.7 s in this case) to stay there
    assert!(rows[0].1 > 0.5, "{text}");
    let late: Vec<&(f64, f64)> = rows.iter().filter(|r| r.0 >= 12.0).collect();
    assert!(!late.is_empty(), "{text}");
    assert!(late.iter().all(|r| r.1 < 0.1), "{text}");
    // its last line is the final tick's error, as the run recorded it
    let last = rows.last().unwrap();
    assert_eq!(last.0, 15.0);
    let recorded = summary(&run)["final_max_error"].as_f64().unwrap();
    assert!(
        (last.1 - recorded).abs() <= 1e-12 * recorded,
        "watched {} vs recorded {recorded}",
        last.1
    );
}
