//! Live topology changes: the graph file of a running swarm is edited three times, a valid
//! change of edges, an invalid edit (a follower made unreachable) and a new formation
//! shape. The swarm re-forms after each valid change, and the invalid edit changes nothing
//! but the `rejected_edits` list. In lockstep, where the new shape blends in over `[live]
//! transition`, and in real time, where it jumps.

use std::path::Path;
use std::time::Duration;

use swarm_tests::*;

const EDGES: &str = r#"edges = ["0 -> 1", "1 -> 2", "2 -> 3", "1 -> 4", "2 -> 4"]"#;
const EDGES_CUT: &str = r#"edges = ["0 -> 1", "1 -> 2", "0 -> 3", "1 -> 4", "2 -> 4"]"#;
const EDGES_BROKEN: &str = r#"edges = ["0 -> 1", "1 -> 2", "0 -> 3"]"#;

/// Saves `text` the way many editors do: write a temporary file, rename it over the old.
fn save_by_rename(path: &Path, text: &str) {
    let tmp = path.with_extension("toml.swp");
    std::fs::write(&tmp, text).unwrap();
    std::fs::rename(&tmp, path).unwrap();
}

fn rows(dir: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(dir.join("trajectory.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

/// `max_i |e_i|` per recorded time, with the offsets of the epoch of each row.
fn max_errors(dir: &Path, offsets: &[[[f64; 2]; 5]; 3]) -> Vec<(f64, u32, f64)> {
    let mut out: Vec<(f64, u32, f64)> = Vec::new();
    let mut leader = [0.0; 4];
    for r in rows(dir) {
        let t: f64 = r[0].parse().unwrap();
        let agent: usize = r[1].parse().unwrap();
        let x: Vec<f64> = r[2..6].iter().map(|c| c.parse().unwrap()).collect();
        let epoch: u32 = r[10].parse().unwrap();
        if agent == 0 {
            leader.copy_from_slice(&x);
            out.push((t, epoch, 0.0));
            continue;
        }
        let off = offsets[epoch as usize][agent];
        let e = ((x[0] - off[0] - leader[0]).powi(2)
            + (x[1] - off[1] - leader[1]).powi(2)
            + (x[2] - leader[2]).powi(2)
            + (x[3] - leader[3]).powi(2))
        .sqrt();
        let last = out.last_mut().unwrap();
        last.2 = last.2.max(e);
    }
    out
}

fn edit_three_times(
    tag: &str,
    realtime: bool,
    duration: f64,
    at: [u32; 3],
    transition: Option<f64>,
) {
    let name = unique_name(tag);
    let dir = TempDir::new(&name);
    let mut original = shipped("paper-adaptive.toml");
    if let Some(s) = transition {
        original.push_str(&format!("\n[live]\ntransition = {s}\n"));
    }
    assert!(original.contains(EDGES));
    let graph = write_graph(&dir, &original, &name, Some(duration));
    let text = std::fs::read_to_string(&graph).unwrap();
    let out = dir.join("run");
    let log = out.join("plant-sim.log");
    let mut procs = Procs::new(&graph);
    // lockstep paced at 5x real time: unpaced, 100 simulated seconds fly in 3 s, faster
    // than a file watcher can take three edits in turn
    let extra: &[&str] = if realtime {
        &["--realtime"]
    } else {
        &["--pace", "5"]
    };
    spawn_swarm_with(&mut procs, &graph, &out, extra);
    let wait = Duration::from_secs(60);

    // 1. a valid change of edges: 3 hears the leader instead of 2
    await_log(&log, &format!("sim time {} s", at[0]), wait);
    save_by_rename(&graph, &text.replace(EDGES, EDGES_CUT));
    await_log(&log, "graph epoch 1 in force", wait);

    // 2. an invalid edit: nothing reaches follower 4 any more
    await_log(&log, &format!("sim time {} s", at[1]), wait);
    let broken = text.replace(EDGES, EDGES_BROKEN);
    save_by_rename(&graph, &broken);
    await_log(&log, "rejected graph edit", wait);

    // 3. a new formation shape: followers 1 and 4 move out to the sides
    await_log(&log, &format!("sim time {} s", at[2]), wait);
    let shape = text
        .replace(EDGES, EDGES_CUT)
        .replace(
            "p = [-1.8, 3.5]\nv = [0.0, -0.3]\n",
            "p = [-1.8, 3.5]\nv = [0.0, -0.3]\noffset = [-1.0, -1.0]\n",
        )
        .replace(
            "p = [0.2, 3.5]\nv = [0.0, -1.2]\n",
            "p = [0.2, 3.5]\nv = [0.0, -1.2]\noffset = [1.0, -1.0]\n",
        );
    save_by_rename(&graph, &shape);
    await_log(&log, "graph epoch 2 in force", wait);

    for (label, s) in procs.wait_all(Duration::from_secs(duration as u64 + 120)) {
        assert!(s.success(), "{label} failed: {s}");
    }
    let s = summary(&out);
    let epochs = s["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 2, "{epochs:?}");
    assert_eq!(epochs[0]["edges_added"], serde_json::json!([[0, 3]]));
    assert_eq!(epochs[0]["edges_removed"], serde_json::json!([[2, 3]]));
    assert_eq!(epochs[0]["offsets_changed"], serde_json::json!([]));
    assert_eq!(epochs[1]["offsets_changed"], serde_json::json!([1, 4]));
    assert_eq!(epochs[1]["edges_added"], serde_json::json!([]));
    let rejected = s["rejected_edits"].as_array().unwrap();
    assert_eq!(rejected.len(), 1, "{rejected:?}");
    let err = rejected[0]["error"].as_str().unwrap();
    assert!(
        err.contains(&format!("{}:", graph.display()))
            && err.contains("follower 4 is not reachable"),
        "{err}"
    );
    // the final graph is the one of epoch 2
    assert!(s["edges"]
        .as_array()
        .unwrap()
        .contains(&serde_json::json!([0, 3])));

    let t1 = epochs[0]["t"].as_f64().unwrap();
    let t2 = epochs[1]["t"].as_f64().unwrap();
    let no = [0.0, 0.0];
    let offsets = [[no; 5], [no; 5], [no, [-1.0, -1.0], no, no, [1.0, -1.0]]];
    let errs = max_errors(&out, &offsets);
    // epochs in order, switching exactly at the recorded times
    let mut last = 0;
    for &(t, e, _) in &errs {
        assert!(e >= last, "epoch went back at {t}");
        last = e;
        assert_eq!(
            e,
            if t < t1 {
                0
            } else if t < t2 {
                1
            } else {
                2
            },
            "epoch at t = {t}"
        );
    }
    let at_time = |t: f64| errs.iter().rev().find(|r| r.0 <= t).map(|r| r.2).unwrap();
    // formed before the first edit, re-formed before the shape change, then re-formed
    // in the new shape by the end, after leaving it (the shape moved by more than 0.1)
    assert!(
        at_time(t1 - 0.01) < 0.1,
        "not formed before the edge change: {}",
        at_time(t1 - 0.01)
    );
    assert!(
        at_time(t2 - 0.01) < 0.1,
        "not re-formed after the edge change: {}",
        at_time(t2 - 0.01)
    );
    assert!(
        at_time(t2 + 0.5) > 0.5,
        "the new shape did not register: {}",
        at_time(t2 + 0.5)
    );
    assert!(
        s["final_max_error"].as_f64().unwrap() < 0.1,
        "not re-formed in the new shape"
    );
    let settled = s["settled_0_1_at"].as_f64().unwrap();
    match transition {
        // the new offsets jump: the formation's error (against them) leaves 0.1 at t2
        None => assert!(settled > t2, "{settled}"),
        // they blend in: the followers fly the moving offsets, their error never again
        // 0.1 after the edge change
        Some(_) => assert!(settled < t2, "{settled} vs the shape change at {t2}"),
    }
    // the broken text is still in the file's history only: the run used epoch 2's
    procs.assert_swarm_released(&name);
}

#[test]
fn three_edits_of_a_running_lockstep_swarm() {
    // the shape change blends in over 4 s ([live] transition)
    edit_three_times("live-lockstep", false, 100.0, [20, 40, 45], Some(4.0));
}

#[test]
fn three_edits_of_a_running_realtime_swarm() {
    edit_three_times("live-realtime", true, 45.0, [15, 20, 25], None);
}

/// Broken edits of a running swarm's graph file, made by random mutation (characters
/// inserted, numbers replaced by NaN, -1 or 1e308, lines deleted), kept only when the
/// file no longer validates: the swarm refuses every one at its `file:line:col`, takes no
/// epoch, and flies on to the end.
#[test]
fn a_running_swarm_refuses_every_broken_edit_and_flies_on() {
    use rand::{Rng, SeedableRng};
    const EDITS: usize = 20;
    let name = unique_name("live-fuzz");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(40.0));
    let text = std::fs::read_to_string(&graph).unwrap();
    let out = dir.join("run");
    let log = out.join("plant-sim.log");
    let mut procs = Procs::new(&graph);
    spawn_swarm_with(&mut procs, &graph, &out, &["--realtime"]);
    let wait = Duration::from_secs(60);
    await_log(&log, "every agent joined", wait);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut broken = 0;
    let mut tried = 0;
    while broken < EDITS {
        tried += 1;
        assert!(tried < 10_000, "the mutator breaks nothing");
        let mut m = text.clone();
        for _ in 0..rng.gen_range(1..4) {
            let at = rng.gen_range(0..m.len());
            let at = (0..=at).rev().find(|&i| m.is_char_boundary(i)).unwrap_or(0);
            match rng.gen_range(0..3) {
                0 => {
                    let c = ["\"", "[", "=", "]", "x", "\n", "#", ","][rng.gen_range(0..8)];
                    m.insert_str(at, c);
                }
                1 => {
                    if let Some(d) = m[at..].find(|c: char| c.is_ascii_digit()) {
                        let start = at + d;
                        let end = m[start..]
                            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
                            .map_or(m.len(), |e| start + e);
                        let v = ["nan", "-1", "1e308", "0"][rng.gen_range(0..4)];
                        m.replace_range(start..end, v);
                    }
                }
                _ => {
                    let start = m[..at].rfind('\n').map_or(0, |i| i + 1);
                    let end = m[at..].find('\n').map_or(m.len(), |i| at + i + 1);
                    m.replace_range(start..end, "");
                }
            }
        }
        if topology::Swarm::parse(&m, &graph).is_ok() {
            continue;
        }
        save_by_rename(&graph, &m);
        broken += 1;
        await_log_count(&log, "rejected graph edit", broken, wait);
    }
    for (label, s) in procs.wait_all(Duration::from_secs(120)) {
        assert!(s.success(), "{label} failed: {s}");
    }
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    assert_eq!(s["ticks"], 40_000);
    assert_eq!(s["epochs"].as_array().unwrap().len(), 0);
    let rejected = s["rejected_edits"].as_array().unwrap();
    assert_eq!(rejected.len(), EDITS);
    let at = format!("{}:", graph.display());
    for r in rejected {
        let e = r["error"].as_str().unwrap();
        let place = e
            .strip_prefix(&at)
            .unwrap_or_else(|| panic!("no file in {e}"));
        let mut parts = place.splitn(3, ':');
        let (l, c) = (parts.next().unwrap(), parts.next().unwrap());
        assert!(
            l.parse::<usize>().is_ok() && c.parse::<usize>().is_ok(),
            "no line:col in {e}"
        );
    }
    procs.assert_swarm_released(&name);
}
