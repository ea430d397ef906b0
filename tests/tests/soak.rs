//! The soak of `scripts/soak.sh`, for two minutes: six cycles of 20 s, each a kill -9 or a
//! live edit and a quiet period, with its checks (flat RSS and descriptors, no /dev/shm
//! file more after the kills but the expired connections iceoryx2 keeps, none left at the
//! end before any clean, every kill in the faults, the formation back under 0.1 after
//! each quiet period).

use std::process::Command;

use swarm_tests::bin;

/// The soak's seed: its six cycles kill the leader and followers at least twice each
/// (checked below from the soak's own plan, so a change of the plan cannot quietly turn
/// the soak into edits only).
const SEED: &str = "1";

#[test]
fn a_two_minute_soak_kills_the_leader_and_followers_and_runs_clean() {
    let args = ["--minutes", "2", "--cycle", "20", "--seed", SEED];
    let plan = Command::new(bin("soak"))
        .args(args)
        .arg("--plan")
        .output()
        .unwrap();
    assert!(plan.status.success(), "{plan:?}");
    let plan = String::from_utf8_lossy(&plan.stdout).into_owned();
    let leader = plan.matches("kill -9 leader").count();
    let followers = plan.matches("kill -9 agent-").count();
    assert!(leader >= 2 && followers >= 2, "seed {SEED}: {plan}");

    let out = std::env::temp_dir().join(format!("soak-test-{}", std::process::id()));
    let run = Command::new(bin("soak"))
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&run.stdout);
    let err = String::from_utf8_lossy(&run.stderr);
    eprintln!("{said}");
    assert!(run.status.success(), "{said}\n{err}");
    assert!(said.contains("soak clean"), "{said}");
    // the soak flew its plan: every planned kill happened
    for line in plan.lines().filter(|l| l.contains("kill -9")) {
        let (cycle, what) = line.split_once(": ").unwrap();
        assert!(
            said.lines()
                .any(|l| l.starts_with(&format!("{cycle}: {what} (pid "))),
            "{line} not flown:\n{said}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
