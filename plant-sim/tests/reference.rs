//! The in-process reference on the paper's cases and on random swarms: convergence, the
//! observer's finite-time convergence, alpha never decreasing, the output contract.

use std::path::{Path, PathBuf};

use plant_sim::run_in_process;
use proptest::prelude::*;
use topology::generate::RandomSwarm;
use topology::{Protocol, Swarm};

fn graph(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../graphs")
        .join(name)
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("plant-sim-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// rows of trajectory.csv as (header, rows of cells)
fn read_csv(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

#[test]
fn paper_cases_converge_in_process_with_the_output_contract() {
    for (g, protocol) in [
        ("paper-static.toml", "static"),
        ("paper-adaptive.toml", "adaptive"),
    ] {
        let swarm = Swarm::load(graph(g)).unwrap();
        let out = tmp(protocol);
        let s = run_in_process(&swarm, &out).unwrap();
        assert_eq!(s.protocol, protocol);
        assert_eq!(s.ticks, 60_000);
        let settled = s
            .settled_0_1_at
            .expect("max error below 0.1 and staying there");
        assert!(settled < 50.0, "{g}: settled at {settled}");
        assert!(s.final_max_error < 0.1);
        // after saturation every input is within its agent's bound on every recorded row
        let (header, rows) = read_csv(&out);
        assert_eq!(
            header.join(","),
            "t,agent,px,py,vx,vy,ux,uy,gamma_hat,alpha,epoch"
        );
        assert_eq!(rows.len(), 5 * (60_000 / 10 + 1));
        for r in &rows {
            let agent: usize = r[1].parse().unwrap();
            let bound = if agent == 0 { 1.0 } else { 3.0 };
            for c in &r[6..8] {
                assert!(c.parse::<f64>().unwrap().abs() <= bound);
            }
            if agent == 0 {
                assert_eq!(r[8], "1");
                assert_eq!(r[9], "");
            }
        }
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        for key in [
            "name",
            "mode",
            "protocol",
            "epsilon",
            "dt",
            "duration",
            "ticks",
            "P",
            "lambda_min_L1",
            "mu2",
            "gamma_converged_at",
            "settled_0_1_at",
            "settled_0_01_at",
            "final_max_error",
            "followers",
            "wall_seconds",
        ] {
            assert!(json.get(key).is_some(), "summary.json lacks {key}");
        }
        assert_eq!(json["followers"].as_array().unwrap().len(), 4);
        if protocol == "static" {
            assert!(json["lambda_min_L1"].is_number() && json["mu2"].is_number());
        } else {
            assert!(json["lambda_min_L1"].is_null() && json["mu2"].is_null());
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn observer_reaches_gamma_in_finite_time_and_alpha_never_decreases() {
    for g in ["paper-static.toml", "paper-adaptive.toml"] {
        let swarm = Swarm::load(graph(g)).unwrap();
        let out = tmp(&format!("obs-{g}"));
        let s = run_in_process(&swarm, &out).unwrap();
        let t = s.gamma_converged_at.expect("gamma_hat converges");
        assert!(t > 0.0 && t < 15.0, "{g}: {t}");
        let (_, rows) = read_csv(&out);
        let mut last_alpha = [f64::NEG_INFINITY; 5];
        let mut reached: [Option<f64>; 5] = [None; 5];
        for r in &rows {
            let agent: usize = r[1].parse().unwrap();
            if agent == 0 {
                continue;
            }
            let time: f64 = r[0].parse().unwrap();
            let gh: f64 = r[8].parse().unwrap();
            // finite time: the error drops to rounding level (not just asymptotically
            // small) and stays there
            if (gh - 1.0).abs() < 1e-6 {
                reached[agent].get_or_insert(time);
            } else {
                assert!(
                    reached[agent].is_none(),
                    "{g}: follower {agent} left gamma at {time}"
                );
            }
            if swarm.protocol == Protocol::Adaptive {
                let a: f64 = r[9].parse().unwrap();
                assert!(
                    a >= last_alpha[agent],
                    "{g}: alpha_{agent} decreased at {time}"
                );
                last_alpha[agent] = a;
            } else {
                assert_eq!(r[9], "");
            }
        }
        for (i, r) in reached.iter().enumerate().skip(1) {
            assert!(
                r.is_some_and(|t| t < 20.0),
                "{g}: follower {i} reached gamma at {r:?}"
            );
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn three_d_and_single_integrator_runs_converge() {
    let swarm = Swarm::load(graph("example-3d.toml")).unwrap();
    let out = tmp("3d");
    let s = run_in_process(&swarm, &out).unwrap();
    assert!(s.final_max_error < 0.1, "{}", s.final_max_error);
    let (header, _) = read_csv(&out);
    assert_eq!(
        header.join(","),
        "t,agent,px,py,pz,vx,vy,vz,ux,uy,uz,gamma_hat,alpha,epoch"
    );
    let text = std::fs::read_to_string(graph("paper-adaptive.toml"))
        .unwrap()
        .replace(
            "model = \"double-integrator\"",
            "model = \"single-integrator\"",
        )
        .lines()
        .filter(|l| !l.starts_with("v = "))
        .collect::<Vec<_>>()
        .join("\n");
    let swarm = Swarm::parse(&text, Path::new("single.toml")).unwrap();
    let s = run_in_process(&swarm, &out).unwrap();
    assert!(
        s.final_max_error < 0.1,
        "single integrator: {}",
        s.final_max_error
    );
    let (header, _) = read_csv(&out);
    assert_eq!(
        header.join(","),
        "t,agent,px,py,ux,uy,gamma_hat,alpha,epoch"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// graphs/formation-swap.toml: followers 1 and 2 swap places from 30 s over 6 s. The law
/// follows the moving frame with its acceleration fed forward, so the formation error
/// (against the moving offsets) never again reaches 0.01 once it did, before the swap; at
/// the end every follower is at its new offset; the two met in the middle, which the
/// separation tells (nothing keeps them apart). The same as single integrators, whose
/// feedforward is the offset's rate.
#[test]
fn a_formation_change_is_followed_through_its_swap() {
    let swarm = Swarm::load(graph("formation-swap.toml")).unwrap();
    let out = tmp("swap");
    let s = run_in_process(&swarm, &out).unwrap();
    let settled = s.settled_0_01_at.expect("settles below 0.01");
    assert!(
        settled < 30.0,
        "the swap took the formation above 0.01: below from {settled} s"
    );
    let offsets: Vec<Vec<f64>> = s.followers.iter().map(|f| f.offset.clone()).collect();
    assert_eq!(offsets[0], [0.5, 0.6]);
    assert_eq!(offsets[1], [-0.5, 0.6]);
    let (_, rows) = read_csv(&out);
    let at_end: Vec<&Vec<String>> = rows.iter().filter(|r| r[0] == "60.000").collect();
    let p = |r: &Vec<String>| [r[2].parse::<f64>().unwrap(), r[3].parse::<f64>().unwrap()];
    let leader = p(at_end[0]);
    for (i, r) in at_end.iter().enumerate().skip(1) {
        let want = &offsets[i - 1];
        let got = p(r);
        assert!(
            (got[0] - leader[0] - want[0]).abs() < 0.01
                && (got[1] - leader[1] - want[1]).abs() < 0.01,
            "follower {i} at {got:?}, leader {leader:?}, offset {want:?}"
        );
    }
    let sep = &s.separation;
    assert_eq!(sep.pair, Some([1, 2]));
    let t = sep.t.unwrap();
    assert!(
        (30.0..36.0).contains(&t) && sep.min_m.unwrap() < 0.01,
        "{sep:?}"
    );
    assert!(
        sep.conflicts
            .iter()
            .any(|c| c.pair == [1, 2] && c.t > 30.0 && c.until.is_some_and(|u| u < 36.0)),
        "{sep:?}"
    );

    let single = std::fs::read_to_string(graph("formation-swap.toml"))
        .unwrap()
        .replace(
            "model = \"double-integrator\"",
            "model = \"single-integrator\"",
        )
        .lines()
        .filter(|l| !l.starts_with("v = "))
        .collect::<Vec<_>>()
        .join("\n");
    let swarm = Swarm::parse(&single, Path::new("single-swap.toml")).unwrap();
    let s = run_in_process(&swarm, &out).unwrap();
    let settled = s.settled_0_01_at.expect("settles below 0.01");
    assert!(
        settled < 30.0,
        "single integrators: below 0.01 from {settled} s"
    );
    assert_eq!(s.separation.pair, Some([1, 2]));
    let _ = std::fs::remove_dir_all(&out);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// Random graphs that satisfy the assumptions, random initial states in a bounded box,
    /// both protocols: the swarm converges in-process.
    #[test]
    fn random_swarms_converge(
        n in 1usize..8,
        seed in any::<u64>(),
        adaptive in any::<bool>(),
        box_half in 0.2f64..2.0,
    ) {
        let protocol = if adaptive { Protocol::Adaptive } else { Protocol::Static };
        let mut g = RandomSwarm::new("prop", n, seed, protocol);
        g.duration = 60.0;
        g.box_half = box_half;
        let text = g.to_toml();
        let swarm = Swarm::parse(&text, Path::new("prop.toml")).unwrap();
        let out = tmp(&format!("prop-{seed}"));
        let s = run_in_process(&swarm, &out).unwrap();
        let _ = std::fs::remove_dir_all(&out);
        prop_assert!(s.settled_0_1_at.is_some(), "did not settle: {}\n{text}", s.final_max_error);
        prop_assert!(s.final_max_error < 0.1);
    }
}

/// What a person reads is clean: times to dt's decimals (30.06, never
/// 30.060000000000002), P symmetric with no rounding noise, and the console's words for
/// an input clipped at Delta.
#[test]
fn the_record_has_clean_times_a_clean_p_and_plain_words() {
    let swarm = Swarm::load(graph("paper-adaptive.toml")).unwrap();
    let out = tmp("clean");
    let s = plant_sim::run_in_process(&swarm, &out).unwrap();
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    for line in csv.lines().skip(1) {
        let t = line.split(',').next().unwrap();
        let decimals = t.split_once('.').map_or(0, |(_, f)| f.len());
        assert!(decimals <= 3, "t = {t} has more decimals than dt = 0.001");
    }
    assert!(csv.contains("\n30.060,0,"), "t written from k and dt");
    for r in 0..4 {
        for c in 0..4 {
            assert_eq!(s.P[r][c], s.P[c][r], "P is symmetric");
        }
    }
    assert_eq!(s.P[0][1], 0.0, "no 1e-33 noise between the axes");
    assert!(s.P[0][0] > 0.0);
    assert!(s.complete);
    let text = plant_sim::describe(&s);
    assert!(text.contains("largest commanded |u| 3.3"), "{text}");
    assert!(text.contains("(above Delta = 3: clipped)"), "{text}");
    assert!(!text.contains("(saturated)"));
    let _ = std::fs::remove_dir_all(&out);
}

/// The safety filter (`[safety] filter = "cbf"`, docs/spec.md "The safety filter") on the
/// shipped scenarios, in process:
/// - graphs/swap-cbf.toml: the swap that meets in the middle without it
///   (formation-swap.toml) passes with no conflict, and the formation is reached again;
/// - graphs/shrink-cbf.toml: a formation closer than the keep-out distance is infeasible;
///   with the filter no pair ever comes closer than 2 r and the summary says the
///   formation was never reached; without it the vehicles fly into each other's keep-out;
/// - graphs/paper-static-flight-safety.toml: the paper's flight, whose vehicles stay
///   apart, is the flight without the filter to the byte.
#[test]
fn the_safety_filter_keeps_the_vehicles_apart_and_leaves_a_flight_apart_alone() {
    let conflict = |s: &plant_sim::Summary| s.separation.conflicts.len();
    let swap = run_in_process(
        &Swarm::load(graph("swap-cbf.toml")).unwrap(),
        &tmp("cbf-swap"),
    )
    .unwrap();
    assert_eq!(conflict(&swap), 0, "{:?}", swap.separation);
    assert!(
        swap.separation.min_m.unwrap() >= 0.3,
        "{:?}",
        swap.separation
    );
    let f = swap.safety_filter.clone().expect("the filter's report");
    assert!(f.filtered_ticks.iter().all(|&t| t > 0), "{f:?}");
    assert!(swap.settled_0_1_at.is_some() && swap.final_max_error < 0.1);

    let text = std::fs::read_to_string(graph("shrink-cbf.toml")).unwrap();
    let shrink = run_in_process(
        &Swarm::parse(&text, Path::new("shrink-cbf.toml")).unwrap(),
        &tmp("cbf-shrink"),
    )
    .unwrap();
    assert_eq!(conflict(&shrink), 0, "{:?}", shrink.separation);
    assert!(
        shrink.settled_0_1_at.is_none(),
        "{:?}",
        shrink.settled_0_1_at
    );
    assert!(shrink.final_max_error > 0.1);
    let off = text.replace("filter = \"cbf\"", "filter = \"none\"");
    let unfiltered = run_in_process(
        &Swarm::parse(&off, Path::new("shrink-none.toml")).unwrap(),
        &tmp("cbf-shrink-none"),
    )
    .unwrap();
    assert!(conflict(&unfiltered) > 0, "{:?}", unfiltered.separation);
    assert!(unfiltered.safety_filter.is_none());

    let (a, b) = (tmp("cbf-static"), tmp("static"));
    let s = run_in_process(
        &Swarm::load(graph("paper-static-flight-safety.toml")).unwrap(),
        &a,
    )
    .unwrap();
    run_in_process(&Swarm::load(graph("paper-static-flight.toml")).unwrap(), &b).unwrap();
    assert_eq!(
        s.safety_filter
            .map(|f| f.filtered_ticks.iter().sum::<u64>()),
        Some(0)
    );
    assert!(
        std::fs::read(a.join("trajectory.csv")).unwrap()
            == std::fs::read(b.join("trajectory.csv")).unwrap()
    );
    for d in [
        "cbf-swap",
        "cbf-shrink",
        "cbf-shrink-none",
        "cbf-static",
        "static",
    ] {
        let _ = std::fs::remove_dir_all(tmp(d));
    }
}
