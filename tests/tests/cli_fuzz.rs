//! Random command lines for every binary of the workspace and for `scripts/swarm.sh`:
//! known flags with values drawn from what people mistype (`inf`, `nan`, `1e20`, `-1`, an
//! empty string, garbage), unknown flags, missing and broken files. Every line must end
//! within a few seconds with an error message on stderr and a usage status, never a panic
//! (the panic hook aborts: SIGABRT, status 134) nor any other signal.
//!
//! The statuses, as the binaries document them (`topology::process::main`):
//! - **2**: the command line itself is refused: an unknown flag or subcommand, a value
//!   the flag's parser refuses (every duration and number is range-checked where it is
//!   parsed), a missing required argument. `scripts/swarm.sh` refuses every bad flag with 2
//!   before it starts anything.
//! - **1**: the command line parses, but what it names cannot be used: a graph file or run
//!   directory that does not exist or is broken (`file:line:col`, as `topology check`
//!   documents).
//!
//! No line starts a swarm: every line has either a value refused at parse or a file that
//! does not exist or is broken. The lines are seeded (ChaCha8), so a failure repeats.

use std::fs::File;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_tests::{bin, root, Procs, TempDir};

/// Lines per command (binary and subcommand).
const LINES: usize = 24;

/// How long one line may run before it is killed and the test fails.
const LIMIT: Duration = Duration::from_secs(5);

/// What a flag takes, and so which values its parser must refuse.
#[derive(Clone, Copy)]
enum Kind {
    /// seconds of a wait: 0 to a week (`swarm.sh`: half a week)
    Seconds,
    /// `plant-sim run --pace`
    Pace,
    /// a positive count with an upper bound (zenoh-hop's)
    Count,
    /// an unsigned integer
    Uint,
    /// a port number
    Port,
    /// any text (clap refuses none)
    Text,
    /// a path (clap refuses none but the empty one)
    Path,
    /// `--cpus`
    Cpus,
    /// a list of agent ids
    Ids,
    /// a flag without a value
    Switch,
    /// a simulated Crazyflie's battery, V (3.0 to 4.2)
    Volts,
    /// a battery's capacity, mAh
    Mah,
}

impl Kind {
    /// Values the parser accepts.
    fn good(self) -> &'static [&'static str] {
        match self {
            Kind::Seconds => &["0", "1.5", "30"],
            Kind::Pace => &["1", "10", "0.5"],
            Kind::Count => &["1", "100"],
            Kind::Uint => &["0", "1", "3"],
            Kind::Port => &["14540", "20000"],
            Kind::Text => &["x", "h1", "static", "tcp/127.0.0.1:1"],
            Kind::Path => &["no/such/file", "missing.toml"],
            Kind::Cpus => &["auto", "none", "0"],
            Kind::Ids => &["0", "1,2"],
            Kind::Switch => &[],
            Kind::Volts => &["3.7", "4.2"],
            Kind::Mah => &["250", "0.5"],
        }
    }

    /// Values the parser refuses (a usage error, status 2).
    fn bad(self) -> &'static [&'static str] {
        match self {
            Kind::Seconds => &[
                "inf", "-inf", "nan", "NaN", "-1", "1e20", "1e7", "", "x", "1s", "1e309",
            ],
            Kind::Pace => &["0", "-1", "inf", "nan", "1e300", "1e-9", "x", ""],
            Kind::Count => &["0", "-1", "1e20", "18446744073709551616", "x", "", "inf"],
            Kind::Uint => &[
                "-1",
                "1e20",
                "inf",
                "nan",
                "x",
                "",
                "99999999999999999999999",
            ],
            Kind::Port => &["65536", "-1", "x", "", "1e20"],
            Kind::Text | Kind::Path | Kind::Switch => &[],
            Kind::Volts => &["inf", "nan", "-3.7", "2.9", "4.3", "1e300", "x", ""],
            Kind::Mah => &["0", "-1", "inf", "nan", "1e20", "x", ""],
            Kind::Cpus => &[
                "garbage",
                "0-99999999999",
                "0-18446744073709551615",
                "3-1",
                "",
            ],
            Kind::Ids => &["-1", "x", "1e20"],
        }
    }
}

/// What a command needs positionally (or as `--graph`) to do anything at all.
#[derive(Clone, Copy, PartialEq)]
enum Needs {
    /// a graph file, as the first positional argument
    Graph,
    /// a graph file, as `--graph`
    GraphFlag,
    /// a run directory, as the first positional argument
    RunDir,
    /// nothing: a line must have a bad flag
    Nothing,
}

/// One command of one binary.
struct Cmd {
    bin: &'static str,
    sub: &'static [&'static str],
    needs: Needs,
    /// flags that must be given (leaving one out is a usage error)
    required: &'static [(&'static str, Kind)],
    flags: &'static [(&'static str, Kind)],
}

const MEMBER: &[(&str, Kind)] = &[
    ("--spin", Kind::Switch),
    ("--realtime", Kind::Switch),
    ("--startup-timeout", Kind::Seconds),
    ("--cpus", Kind::Cpus),
    ("--log", Kind::Path),
];

const PLANT: &[(&str, Kind)] = &[
    ("--out", Kind::Path),
    ("--log", Kind::Path),
    ("--startup-timeout", Kind::Seconds),
    ("--no-progress", Kind::Switch),
    ("--observers", Kind::Uint),
    ("--cpus", Kind::Cpus),
];

const PLANT_RUN: &[(&str, Kind)] = &[
    ("--out", Kind::Path),
    ("--log", Kind::Path),
    ("--startup-timeout", Kind::Seconds),
    ("--no-progress", Kind::Switch),
    ("--observers", Kind::Uint),
    ("--cpus", Kind::Cpus),
    ("--spin", Kind::Switch),
    ("--realtime", Kind::Switch),
    ("--pace", Kind::Pace),
];

fn commands() -> Vec<Cmd> {
    let topology = |sub: &'static [&'static str]| Cmd {
        bin: "topology",
        sub,
        needs: Needs::Graph,
        required: &[],
        flags: &[],
    };
    vec![
        Cmd {
            bin: "agent",
            sub: &[],
            needs: Needs::GraphFlag,
            required: &[("--id", Kind::Uint)],
            flags: MEMBER,
        },
        Cmd {
            bin: "leader",
            sub: &[],
            needs: Needs::GraphFlag,
            required: &[],
            flags: MEMBER,
        },
        Cmd {
            bin: "plant-sim",
            sub: &["run"],
            needs: Needs::Graph,
            required: &[],
            flags: PLANT_RUN,
        },
        Cmd {
            bin: "plant-sim",
            sub: &["in-process"],
            needs: Needs::Graph,
            required: &[],
            flags: &[("--out", Kind::Path)],
        },
        Cmd {
            bin: "plant-sim",
            sub: &["clean"],
            needs: Needs::Graph,
            required: &[],
            flags: &[],
        },
        Cmd {
            bin: "plant-sim",
            sub: &["iox2-config"],
            needs: Needs::Graph,
            required: &[],
            flags: &[("--dir", Kind::Path)],
        },
        Cmd {
            bin: "plant-sim",
            sub: &["plot"],
            needs: Needs::RunDir,
            required: &[],
            flags: &[],
        },
        Cmd {
            bin: "plant-sim",
            sub: &["summarize"],
            needs: Needs::RunDir,
            required: &[],
            flags: &[("--no-plots", Kind::Switch)],
        },
        Cmd {
            bin: "plant-sim",
            sub: &["study"],
            needs: Needs::Nothing,
            required: &[],
            flags: &[("--graphs", Kind::Path), ("--doc", Kind::Path)],
        },
        topology(&["check"]),
        topology(&["name"]),
        topology(&["followers"]),
        topology(&["hosts"]),
        topology(&["tls-dir"]),
        topology(&["record"]),
        topology(&["vehicles"]),
        topology(&["dot"]),
        Cmd {
            bin: "topology",
            sub: &["members"],
            needs: Needs::Graph,
            required: &[("--host", Kind::Text)],
            flags: &[],
        },
        Cmd {
            bin: "topology",
            sub: &["random"],
            needs: Needs::Nothing,
            required: &[("--n", Kind::Uint)],
            flags: &[
                ("--seed", Kind::Uint),
                ("--protocol", Kind::Text),
                ("--name", Kind::Text),
                ("--duration", Kind::Seconds),
            ],
        },
        Cmd {
            bin: "vehicle-sim",
            sub: &[],
            needs: Needs::Graph,
            required: &[],
            flags: &[
                ("--base-port", Kind::Port),
                ("--cf-base-port", Kind::Port),
                ("--crazyflie", Kind::Switch),
                ("--only", Kind::Ids),
                ("--gcs", Kind::Text),
                ("--battery", Kind::Volts),
                ("--battery-mah", Kind::Mah),
            ],
        },
        Cmd {
            bin: "vehicle-plant",
            sub: &[],
            needs: Needs::Graph,
            required: &[],
            flags: PLANT,
        },
        Cmd {
            bin: "swarm-bridge",
            sub: &[],
            needs: Needs::Graph,
            required: &[("--host", Kind::Text)],
            flags: &[
                ("--log", Kind::Path),
                ("--report", Kind::Path),
                ("--realtime", Kind::Switch),
                ("--plant-wait", Kind::Seconds),
            ],
        },
        Cmd {
            bin: "swarm-view",
            sub: &[],
            needs: Needs::Graph,
            required: &[],
            flags: &[
                ("--live", Kind::Switch),
                ("--rrd", Kind::Path),
                ("--mcap", Kind::Path),
                ("--viewer", Kind::Path),
                ("--port", Kind::Port),
                ("--wait", Kind::Seconds),
                ("--log", Kind::Path),
                ("--cpus", Kind::Cpus),
            ],
        },
        Cmd {
            bin: "zenoh-hop",
            sub: &["pong"],
            needs: Needs::Nothing,
            required: &[("--listen", Kind::Text)],
            flags: &[("--udp", Kind::Text)],
        },
        Cmd {
            bin: "zenoh-hop",
            sub: &["ping"],
            needs: Needs::Nothing,
            required: &[("--connect", Kind::Text)],
            flags: &[("--udp", Kind::Text), ("--count", Kind::Count)],
        },
        Cmd {
            bin: "zenoh-hop",
            sub: &["iox-pong"],
            needs: Needs::Nothing,
            required: &[],
            flags: &[],
        },
        Cmd {
            bin: "zenoh-hop",
            sub: &["iox-ping"],
            needs: Needs::Nothing,
            required: &[],
            flags: &[("--count", Kind::Count), ("--wait", Kind::Uint)],
        },
        Cmd {
            bin: "swarm.sh",
            sub: &[],
            needs: Needs::Graph,
            required: &[],
            flags: &[
                ("--in-process", Kind::Switch),
                ("--realtime", Kind::Switch),
                ("--pace", Kind::Pace),
                ("--restart", Kind::Text),
                ("--cpus", Kind::Text),
                ("--startup-timeout", Kind::Seconds),
                ("--out", Kind::Path),
                ("--no-plots", Kind::Switch),
                ("--host", Kind::Text),
            ],
        },
    ]
}

/// One random command line and the status it must end with.
struct Line {
    args: Vec<String>,
    status: i32,
}

/// A value for a flag of `kind`: a third of them refused by its parser (then `usage`
/// is set); none for a switch.
fn value(kind: Kind, rng: &mut ChaCha8Rng, usage: &mut bool) -> Option<String> {
    if matches!(kind, Kind::Switch) {
        return None;
    }
    let bad = kind.bad();
    if !bad.is_empty() && rng.gen_bool(0.3) {
        *usage = true;
        Some(bad.choose(rng).unwrap().to_string())
    } else {
        Some(kind.good().choose(rng).unwrap().to_string())
    }
}

/// A line for `cmd`: each flag with even odds, a third of their values refused by the
/// parser, sometimes an unknown flag or a required one left out, and the file it needs
/// missing or broken.
fn line(cmd: &Cmd, rng: &mut ChaCha8Rng, dir: &Path, broken: &[PathBuf]) -> Line {
    let mut args: Vec<String> = cmd.sub.iter().map(|s| s.to_string()).collect();
    let mut usage = false;
    // swarm.sh fails at its first bad flag, before it looks at the graph file
    let file = match cmd.needs {
        Needs::Graph | Needs::GraphFlag if cmd.bin != "swarm.sh" && rng.gen_bool(0.5) => {
            broken.choose(rng).unwrap().display().to_string()
        }
        Needs::RunDir if rng.gen_bool(0.5) => dir.display().to_string(), // no trajectory.csv
        _ => dir.join("no-such-file.toml").display().to_string(),
    };
    match cmd.needs {
        Needs::Graph | Needs::RunDir => args.push(file),
        Needs::GraphFlag => {
            args.push("--graph".into());
            args.push(file);
        }
        Needs::Nothing => {}
    }
    for &(flag, kind) in cmd.required {
        if rng.gen_bool(0.1) {
            usage = true;
            continue;
        }
        args.push(flag.into());
        args.extend(value(kind, rng, &mut usage));
    }
    for &(flag, kind) in cmd.flags {
        if rng.gen_bool(0.5) {
            args.push(flag.into());
            args.extend(value(kind, rng, &mut usage));
        }
    }
    // a command that needs no file does something with good flags: make it refuse one
    if rng.gen_bool(0.15) || (cmd.needs == Needs::Nothing && !usage) {
        args.push(
            ["--colour", "--startup-timeout-s", "-z", "--no-such-flag=1"]
                .choose(rng)
                .unwrap()
                .to_string(),
        );
        usage = true;
    }
    // swarm.sh refuses everything it refuses with 2, a missing graph file included
    let status = if usage || cmd.bin == "swarm.sh" { 2 } else { 1 };
    Line { args, status }
}

#[test]
fn every_binary_refuses_bad_command_lines_with_a_message_and_no_panic() {
    let tmp = TempDir::new("cli-fuzz");
    let work = tmp.join("cwd");
    std::fs::create_dir_all(&work).unwrap();
    let mut broken: Vec<PathBuf> = std::fs::read_dir(root().join("topology/tests/broken"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    broken.sort();
    let mut rng = ChaCha8Rng::seed_from_u64(36);
    let mut procs = Procs::bare();
    let mut failures = Vec::new();
    let started = Instant::now();
    let mut runs = 0;
    for cmd in commands() {
        let program = if cmd.bin == "swarm.sh" {
            root().join("scripts/swarm.sh")
        } else {
            bin(cmd.bin)
        };
        for _ in 0..LINES {
            let l = line(&cmd, &mut rng, &work, &broken);
            // the guard finds a process by its label: a line drawn twice needs its own
            let label = format!("#{runs} {} {}", cmd.bin, l.args.join(" "));
            let err_path = tmp.join(format!("stderr-{runs}"));
            runs += 1;
            procs.spawn(
                &label,
                Command::new(&program)
                    .args(&l.args)
                    .current_dir(&work)
                    .env("SWARM_NO_BUILD", "1")
                    .env_remove("RUST_BACKTRACE")
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(File::create(&err_path).unwrap()),
            );
            let status = procs.wait(&label, LIMIT);
            let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
            let problem = if let Some(sig) = status.signal() {
                Some(format!("died of signal {sig}"))
            } else if stderr.contains("panicked") {
                Some("panicked".to_string())
            } else if status.code() != Some(l.status) {
                Some(format!("exit {:?}, expected {}", status.code(), l.status))
            } else if stderr.trim().is_empty() {
                Some("no message on stderr".to_string())
            } else {
                None
            };
            if let Some(p) = problem {
                failures.push(format!("{label:?}: {p}; stderr:\n{stderr}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {runs} lines failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    eprintln!("{runs} command lines in {:.1?}", started.elapsed());
}
