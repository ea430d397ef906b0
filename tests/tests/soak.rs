//! The soak of `scripts/soak.sh`, for two minutes: three cycles of a kill -9 or a live
//! edit and a quiet period, with its checks (flat RSS and descriptors, no /dev/shm growth,
//! every kill in the faults, the formation back under 0.1 after each quiet period).

use std::process::Command;

use swarm_tests::bin;

#[test]
fn a_two_minute_soak_runs_clean() {
    let out = std::env::temp_dir().join(format!("soak-test-{}", std::process::id()));
    let run = Command::new(bin("soak"))
        .args(["--minutes", "2", "--seed", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&run.stdout);
    let err = String::from_utf8_lossy(&run.stderr);
    eprintln!("{said}");
    assert!(run.status.success(), "{said}\n{err}");
    assert!(said.contains("soak clean"), "{said}");
    assert!(said.contains("kill -9") || said.contains("edit:"), "{said}");
    let _ = std::fs::remove_dir_all(&out);
}
