//! Every check of the graph file, one broken file each: `topology check` must exit 1 with
//! a `file:line:col: message` that says what to change, and never panic.

use std::path::Path;
use std::process::Command;

/// (file, where the message must point, a fragment that says what to change)
const CASES: &[(&str, &str, &str)] = &[
    (
        "alpha0-not-positive",
        "45:10",
        "alpha0 = 0 must be a finite number greater than 0",
    ),
    ("bad-name", "3:8", "[a-z0-9-]"),
    ("mavlink-address", "57:23", "use \"udpin:IP:PORT\""),
    (
        "crazyflie-measured",
        "25:12",
        "a Crazyflie's commander takes none",
    ),
    ("crazyflie-uri", "65:25", "write all four"),
    (
        "mavlink-fence",
        "49:5",
        "outside mavlink.fence: widen the fence",
    ),
    ("mavlink-lockstep", "10:8", "set mode = \"realtime\""),
    (
        "mavlink-partial",
        "65:6",
        "a file gives every agent a vehicle",
    ),
    ("dim-mismatch", "51:5", "give exactly 2 numbers"),
    ("dim-unsupported", "6:7", "use 2 (planar) or 3"),
    ("duplicate-edge", "57:50", "remove one of them"),
    ("duplicate-id", "44:6", "appears twice"),
    ("edge-into-leader", "57:50", "write \"0 -> 3\""),
    ("edge-syntax", "57:40", "write \"j -> i\""),
    ("edge-unknown-agent", "57:50", "agents are 0 (leader) to 4"),
    ("epsilon-out-of-range", "7:11", "must be in (0, 1]"),
    (
        "faults-timeouts",
        "14:19",
        "must be longer than faults.neighbour_timeout",
    ),
    (
        "faults-policy",
        "13:17",
        "unknown variant `freeze`, expected one of `brake`, `hold_last`, `zero`",
    ),
    (
        "followers-typo",
        "31:3",
        "duplicate key [[followers]]: write [[follower]] (one table per follower)",
    ),
    ("gamma-not-below-delta", "29:15", "Assumption 2"),
    (
        "laws-control-period",
        "14:18",
        "is not a whole number of plant steps dt = 0.001 s: use 0.002 or 0.003",
    ),
    ("laws-negative-delta", "13:18", "or a positive width delta"),
    (
        "safety-radius",
        "13:10",
        "safety.radius = 150 m is larger than 50 m",
    ),
    (
        "formation-overlap",
        "68:6",
        "formation change 2 starts at 22 s, before change 1 (at 20 s for 4 s) ends at 24 s",
    ),
    (
        "disturbance-negative-delay",
        "13:14",
        "must be 0 or more ticks",
    ),
    ("id-out-of-range", "50:6", "must be exactly 1 to 4"),
    ("missing-field", "1:1", "missing field `epsilon`; add it"),
    ("mu2-too-small", "18:7", "use a number >= 2.891693"),
    ("negative-dt", "8:6", "greater than 0"),
    ("dt-too-long", "8:6", "must be from 0.000001 s to 1 s"),
    (
        "faults-timeout-too-long",
        "14:19",
        "faults.command_timeout = 100000000000000000000 s is longer than 3600 s",
    ),
    ("no-followers", "28:1", "add at least one [[follower]]"),
    ("non-finite", "40:5", "every number must be finite"),
    ("rho-not-odd", "14:7", "ratio of odd integers"),
    ("self-loop", "57:50", "self-loop"),
    (
        "static-one-way",
        "57:40",
        "write \"2 -- 4\", or use protocol = \"adaptive\"",
    ),
    (
        "static-section-in-adaptive",
        "17:1",
        "remove it for the adaptive protocol",
    ),
    ("toml-syntax", "3:21", "expected `\"`"),
    ("unknown-field", "7:1", "unknown field `colour`"),
    (
        "unreachable",
        "50:6",
        "add an edge into 4, such as \"1 -- 4\"",
    ),
    ("wrong-input-kind", "26:18", "unknown variant `square`"),
    ("vehicle-altitude-dim3", "18:12", "is for dim = 2 only"),
    (
        "vehicle-altitude-missing",
        "21:1",
        "add altitude = 1.0 (m) to [vehicle]",
    ),
    (
        "vehicle-cannot-hover",
        "26:8",
        "the rotors cannot carry the vehicle's weight",
    ),
    (
        "vehicle-mass-negative",
        "26:8",
        "vehicle.mass = -0.03 must be a finite number greater than 0",
    ),
    (
        "vehicle-takeoff-moving",
        "64:5",
        "set v to zeros or remove it",
    ),
    ("vehicle-unknown-param", "26:1", "unknown field `mas`"),
    (
        "vehicle-wrong-model",
        "21:1",
        "remove the table or set model = \"quadrotor\"",
    ),
];

#[test]
fn every_broken_file_is_rejected_with_its_location_and_a_fix() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/broken");
    let mut seen = 0;
    for (name, at, fragment) in CASES {
        let file = dir.join(format!("{name}.toml"));
        let out = Command::new(env!("CARGO_BIN_EXE_topology"))
            .arg("check")
            .arg(&file)
            .output()
            .expect("run topology");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{name}: exit status, stderr:\n{stderr}"
        );
        let located = format!("{}:{at}: ", file.display());
        let line = stderr
            .lines()
            .find(|l| l.starts_with(&located))
            .unwrap_or_else(|| panic!("{name}: no message at {located}, got:\n{stderr}"));
        assert!(
            line.contains(fragment),
            "{name}: {line:?} lacks {fragment:?}"
        );
        assert!(!stderr.contains("panicked"), "{name}: panicked:\n{stderr}");
        seen += 1;
    }
    // every file in the folder has a case, so a new file cannot go unchecked
    let files = std::fs::read_dir(&dir).unwrap().count();
    assert_eq!(files, seen, "a file in tests/broken has no case here");
}

#[test]
fn the_shipped_graphs_are_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs");
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let out = Command::new(env!("CARGO_BIN_EXE_topology"))
                .arg("check")
                .arg(&path)
                .output()
                .unwrap();
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success(),
                "{}: {}",
                path.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(stdout.contains("valid"), "{stdout}");
        }
    }
}

#[test]
fn paper_p_matrices_and_spectra_are_printed() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let check = |g: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_topology"))
            .arg("check")
            .arg(root.join("graphs").join(g))
            .output()
            .unwrap();
        assert!(out.status.success());
        String::from_utf8(out.stdout).unwrap()
    };
    for g in ["paper-static.toml", "paper-static-flight.toml"] {
        let s = check(g);
        // eps = 0.001: p11 = 0.0080, p12 = 0.0316, p22 = 0.2535 (the paper's printed P)
        assert!(
            s.contains("[  0.0080,   0.0000,   0.0316,   0.0000]"),
            "{s}"
        );
        assert!(
            s.contains("[  0.0316,   0.0000,   0.2535,   0.0000]"),
            "{s}"
        );
        assert!(s.contains("mu2 = "), "{s}");
        assert!(s.contains("lambda_min(L1) = "), "{s}");
    }
    assert!(check("paper-static.toml").contains("lambda_min(L1) = 0.172909"));
    for g in ["paper-adaptive.toml", "paper-adaptive-flight.toml"] {
        let s = check(g);
        // eps = 0.01: p11 = 0.0458, p12 = 0.1, p22 = 0.4583
        assert!(
            s.contains("[  0.0458,   0.0000,   0.1000,   0.0000]"),
            "{s}"
        );
        assert!(
            s.contains("[  0.1000,   0.0000,   0.4583,   0.0000]"),
            "{s}"
        );
        assert!(s.contains("not defined (directed follower graph)"), "{s}");
        assert!(
            s.contains("eigenvalues of L1: 1.000000, 1.000000, 1.000000, 2.000000"),
            "{s}"
        );
    }
}

#[test]
fn a_missing_file_is_a_clear_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_topology"))
        .args(["check", "no/such/file.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr)
        .contains("no/such/file.toml: cannot read the graph file"));
}

#[test]
fn a_quadrotor_file_prints_what_its_vehicles_can_deliver() {
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/paper-adaptive-flight-cf.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_topology"))
        .arg("check")
        .arg(&file)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    // rotorpy's Crazyflie: sqrt(m g / (4 k_eta)), 4 k_eta eta_max^2 / (m g), g sqrt(TW^2 - 1)
    for fragment in [
        "hover rotor speed 1788.6 rad/s of at most 2500",
        "thrust-to-weight 1.95",
        "largest level acceleration 16.47 m/s^2",
        "feedback reference",
        "held at 1 m",
    ] {
        assert!(stdout.contains(fragment), "{fragment:?} not in:\n{stdout}");
    }
}

#[test]
fn a_bound_the_vehicle_cannot_fly_is_a_warning_that_names_what_it_can() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/paper-adaptive-flight-cf.toml"),
    )
    .unwrap()
    .replace(
        "[followers]\ninput_bound = 3.0",
        "[followers]\ninput_bound = 20.0",
    );
    let swarm = topology::Swarm::parse(&text, Path::new("heavy.toml")).unwrap();
    let w: Vec<&str> = swarm.warnings.iter().map(|d| d.message.as_str()).collect();
    assert!(
        w.iter()
            .any(|m| m.contains("followers.input_bound (Delta) = 20") && m.contains("16.47 m/s^2")),
        "{w:?}"
    );
}
