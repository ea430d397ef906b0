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
            ])
            .arg("--out")
            .arg(&out)
            .arg("--markdown")
            .arg(&md)
            .stdout(Stdio::null()),
    );
    assert!(procs.wait("bench", Duration::from_secs(240)).success());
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
    ] {
        assert!(text.contains(section), "BENCHMARKS.md lacks {section}");
    }
}
