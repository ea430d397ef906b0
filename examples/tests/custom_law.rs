//! The custom_law example runs as a user would run it, and says what it claims: the
//! custom law flies the whole swarm over the in-memory link and holds the formation in a
//! band about the leader (a law that does nothing does not), and the paper's law of the
//! same file (the in-process reference) converges.

use std::process::Command;

use swarm_tests::{bin, root, summary, TempDir};

/// The number after `label` in `text`'s line that starts with `line_start`.
fn number_after(text: &str, line_start: &str, label: &str) -> f64 {
    let line = text
        .lines()
        .find(|l| l.starts_with(line_start))
        .unwrap_or_else(|| panic!("no line starting {line_start:?} in:\n{text}"));
    let rest = &line[line
        .find(label)
        .unwrap_or_else(|| panic!("{label:?} in {line:?}"))
        + label.len()..];
    let word = rest.split([',', ' ']).find(|w| !w.is_empty()).unwrap();
    word.parse()
        .unwrap_or_else(|e| panic!("{word:?} in {line:?}: {e}"))
}

/// Runs the example on the paper's adaptive case for 15 s with `gains` into `dir`; returns
/// what it printed.
fn custom_law(dir: &std::path::Path, gains: &[&str]) -> String {
    let out = Command::new(bin("examples/custom_law"))
        .arg(root().join("graphs/paper-adaptive.toml"))
        .args(["--duration", "15"])
        .args(gains)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "custom_law failed: {}\n{text}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The band the linear law holds the formation in, m. Without an observer of the leader's
/// input it cannot follow the leader's sine exactly: its final max error is 0.348 at
/// 15 s (lockstep: the same every run), and between 0.35 and 0.5 at the end of runs of
/// 5 to 60 s. The same swarm under a law that does nothing ends 26.6 off.
const LINEAR_BAND: f64 = 0.6;

#[test]
fn a_linear_consensus_law_flies_the_paper_adaptive_case_beside_the_paper_law() {
    let dir = TempDir::new(&format!("custom-law-{}", std::process::id()));
    let text = custom_law(&dir, &[]);
    let custom = number_after(&text, "custom law", "final max error ");
    let paper = number_after(&text, "paper's law", "final max error ");
    // the user's law holds the formation about the leader
    assert!(
        custom < LINEAR_BAND,
        "the custom law's formation ended {custom} off (at most {LINEAR_BAND})"
    );
    // the paper's adaptive case is below 0.1 from 11.7 s (docs/paper-reproduction.md "The four cases in numbers")
    assert!(paper.is_finite() && paper < 0.1, "paper's law: {paper}");

    // what it printed is what the runs recorded, and the custom run is a run of its own
    let (c, p) = (
        summary(&dir.join("custom")),
        summary(&dir.join("reference")),
    );
    assert_eq!(c["final_max_error"].as_f64(), Some(custom));
    assert_eq!(p["final_max_error"].as_f64(), Some(paper));
    assert_eq!(c["mode"], "lockstep");
    assert_eq!(p["mode"], "in-process");
    assert_eq!(c["complete"], true);
    assert_eq!(c["ticks"], 15_000);
    assert_ne!(custom, paper, "the custom law flew the paper's law");
    // no observer: the linear law reports gamma_i(0) unchanged, so gamma_hat never converges
    assert!(
        c["gamma_converged_at"].is_null(),
        "{}",
        c["gamma_converged_at"]
    );
    assert!(p["gamma_converged_at"].is_number());
}

/// The band is the law's doing: with both gains zero the followers are not steered and
/// the formation ends far outside it.
#[test]
fn a_law_that_does_nothing_leaves_the_formation_outside_the_band() {
    let dir = TempDir::new(&format!("custom-law-zero-{}", std::process::id()));
    let text = custom_law(&dir, &["--kp", "0", "--kv", "0"]);
    let custom = number_after(&text, "custom law", "final max error ");
    assert!(
        custom > 10.0 * LINEAR_BAND,
        "unsteered followers ended only {custom} off"
    );
}
