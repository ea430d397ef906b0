//! Smoke test of the benchmark with tiny counts: it runs end to end and reports every key
//! of its JSON contract with a positive value. It asserts no figure (a benchmark's
//! figures are not a test); `scripts/bench-latency.sh` is the benchmark.

use std::process::{Command, Stdio};
use std::time::Duration;

use swarm_tests::{bin, Procs, TempDir};

#[test]
fn bench_reports_every_key_positive() {
    let dir = TempDir::new(&format!("bench-{}", std::process::id()));
    let out = dir.join("bench.json");
    let md = dir.join("BENCHMARKS.md");
    let mut procs = Procs::bare();
    procs.spawn(
        "bench",
        Command::new(bin("bench"))
            .args([
                "--samples",
                "300",
                "--fanout-samples",
                "20",
                "--sizes",
                "1,4",
                "--swarm-seconds",
                "0.05",
                "--vehicle-steps",
                "2000",
                "--vehicle-seconds",
                "0.05",
                "--vehicle-rounds",
                "1",
                "--flight-seconds",
                "0.05",
                "--flight-rounds",
                "1",
                // the wake-up floor (`bench wake-member` processes), which the published
                // run measures from N = 25 on, for the N = 4 row too
                "--floor-from",
                "4",
            ])
            .arg("--out")
            .arg(&out)
            .arg("--markdown")
            .arg(&md)
            .stdout(Stdio::null()),
    );
    assert!(procs.wait("bench", Duration::from_secs(300)).success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let positive = |x: &serde_json::Value, what: &str| {
        assert!(x.as_f64().is_some_and(|f| f > 0.0), "{what} = {x}");
    };
    for t in [
        "iceoryx2_floor",
        "iceoryx2_spin",
        "iceoryx2_blocking",
        "iceoryx2_latch",
        "shm_pingpong",
        "uds",
        "udp",
    ] {
        for k in ["p50_ns", "p90_ns", "p99_ns", "p999_ns", "max_ns", "samples"] {
            positive(&v["one_hop"][t][k], &format!("one_hop.{t}.{k}"));
        }
    }
    for c in ["pubsub", "pubsub_newest", "blackboard", "seqlock", "clock"] {
        let row = &v["neighbour_read"][c];
        positive(&row["readers"], &format!("neighbour_read.{c}.readers"));
        assert!(
            row["what"].is_string(),
            "neighbour_read.{c}.what = {}",
            row["what"]
        );
        for part in ["read", "first_read", "empty_poll", "write"] {
            for k in ["p50_ns", "p90_ns", "p99_ns", "p999_ns", "max_ns", "samples"] {
                positive(&row[part][k], &format!("neighbour_read.{c}.{part}.{k}"));
            }
        }
    }
    for row in ["vehicle_step_us", "zoh_step_us"] {
        for k in ["p50", "p99", "mean", "mean_all", "steps"] {
            positive(&v[row][k], &format!("{row}.{k}"));
        }
    }
    positive(
        &v["vehicle_step_us"]["trace_pairs"],
        "vehicle_step_us.trace_pairs",
    );
    positive(&v["clock_ns"]["p50"], "clock_ns.p50");
    for k in ["n", "vehicles", "ticks", "p50", "p99", "mean", "mean_all"] {
        positive(&v["fleet_step_us"][k], &format!("fleet_step_us.{k}"));
    }
    assert_eq!(v["fleet_step_us"]["n"], 128);
    for (row, keys) in [
        (
            "in_process_128",
            &[
                "quadrotor_ticks_per_s",
                "double_integrator_ticks_per_s",
                "quadrotor_x_real_time",
                "double_integrator_x_real_time",
                "quadrotor_stepper_ticks_per_s",
                "double_integrator_stepper_ticks_per_s",
                "ticks",
                "dt",
            ][..],
        ),
        (
            "flight_lockstep",
            &[
                "quadrotor_ticks_per_s",
                "double_integrator_ticks_per_s",
                "quadrotor_x_real_time",
                "double_integrator_x_real_time",
                "ticks",
                "rounds",
                "dt",
            ][..],
        ),
    ] {
        for k in keys {
            positive(&v[row][k], &format!("{row}.{k}"));
        }
    }
    // under feedback = "reference" the agents fly the double integrator's law exactly
    assert_eq!(v["flight_lockstep"]["trajectory_identical"], true);
    let fan = v["fanout"].as_array().unwrap();
    assert_eq!(
        fan.iter()
            .map(|f| f["k"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [1, 4, 16, 64]
    );
    for f in fan {
        for k in ["p50_ns", "p99_ns"] {
            positive(&f[k], &format!("fanout.{k}"));
        }
    }
    let swarm = v["swarm"].as_array().unwrap();
    assert_eq!(swarm.len(), 2);
    for w in swarm {
        for k in [
            "n",
            "lockstep_ticks_per_s",
            "in_process_ticks_per_s",
            "tick_p50_us",
            "tick_p99_us",
        ] {
            positive(&w[k], &format!("swarm.{k}"));
        }
        for k in [
            "realtime_missed_ticks",
            "realtime_late_commands",
            "realtime_plant_overruns",
            "realtime_200hz_missed_ticks",
        ] {
            assert!(w[k].is_u64(), "swarm.{k} = {}", w[k]);
        }
        positive(&w["realtime_agent_ticks"], "swarm.realtime_agent_ticks");
        positive(
            &w["lockstep_context_switches_per_process_per_tick"],
            "swarm.lockstep_context_switches_per_process_per_tick",
        );
        assert_eq!(w["placement"], "one core", "small swarms fly on one core");
        assert_eq!(w["trajectory_identical"], true);
        let floor = [
            "wake_floor_ticks_per_s",
            "wake_floor_context_switches_per_process_per_tick",
        ];
        if w["n"] == 4 {
            for k in floor {
                positive(&w[k], &format!("swarm.{k}"));
            }
        } else {
            for k in floor {
                assert!(w.get(k).is_none(), "N = {}: {k} below --floor-from", w["n"]);
            }
        }
    }
    let text = std::fs::read_to_string(&md).unwrap();
    for section in [
        "## One hop",
        "## Fan-out",
        "## The swarm's tick",
        "shm_pingpong",
        "iceoryx2_spin",
        "iceoryx2_floor",
        "## Targets",
        "## Neighbour read",
        "neighbour_read.blackboard",
        "## The plant's cost of a quadrotor",
        "vehicle_step_us",
        "fleet_step_us",
        "128 Crazyflies in process",
        "Crazyflies / double integrators",
    ] {
        assert!(text.contains(section), "BENCHMARKS.md lacks {section}");
    }
}
