//! The custom_law example runs as a user would run it, and says what it claims: the
//! custom law flies the whole swarm over the in-memory link, and the paper's law of the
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

#[test]
fn a_linear_consensus_law_flies_the_paper_adaptive_case_beside_the_paper_law() {
    let dir = TempDir::new(&format!("custom-law-{}", std::process::id()));
    let out = Command::new(bin("examples/custom_law"))
        .arg(root().join("graphs/paper-adaptive.toml"))
        .args(["--duration", "15", "--out"])
        .arg(&*dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "custom_law failed: {}\n{text}",
        String::from_utf8_lossy(&out.stderr)
    );
    let custom = number_after(&text, "custom law", "final max error ");
    let paper = number_after(&text, "paper's law", "final max error ");
    assert!(custom.is_finite(), "custom law: {custom}");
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
