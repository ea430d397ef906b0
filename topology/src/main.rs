//! `topology`: check a graph file and print what the swarm is, or draw its graph.
//!
//! Exit status: 0 when the file is valid, 1 when it is not (every problem is listed as
//! `file:line:col: message`), 2 on a usage error.

use std::convert::Infallible;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use topology::process::{self, Sigpipe};
use topology::{analysis, Protocol, Swarm};

#[derive(Parser)]
#[command(version, about = "Check a swarm's graph file, or draw its graph")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Validate FILE and print the swarm, L1 and its eigenvalues, mu2 and P(epsilon).
    Check {
        /// the graph file (TOML)
        file: PathBuf,
    },
    /// Print the swarm's name (for scripts).
    Name {
        /// the graph file (TOML)
        file: PathBuf,
    },
    /// Print the follower ids, one per line (for scripts).
    Followers {
        /// the graph file (TOML)
        file: PathBuf,
    },
    /// Print the file's hosts, one per line: the name, then its endpoints, separated by
    /// spaces (nothing: everything runs on one machine).
    Hosts {
        /// the graph file (TOML)
        file: PathBuf,
    },
    /// Print the certificates' directory of `[tls]` (nothing without it): for
    /// scripts/certs.sh.
    TlsDir {
        /// the graph file (TOML)
        file: PathBuf,
    },
    /// Print the ids of the members on host NAME (0 = the leader), one per line, and
    /// with `--plant` whether the plant runs there (`plant` or nothing): for
    /// scripts/swarm.sh --host.
    Members {
        /// the graph file (TOML)
        file: PathBuf,
        /// a host of the file's [[host]] tables
        #[arg(long)]
        host: String,
    },
    /// Print the recordings the file asks for (`record = [...]`), one per line (for
    /// scripts).
    Record {
        /// the graph file (TOML)
        file: PathBuf,
    },
    /// Print each agent's MAVLink vehicle, `ID AUTOPILOT ADDRESS` one per line, nothing for a
    /// simulated swarm (for scripts: swarm.sh starts the vehicle link in the plant's place).
    Vehicles {
        /// the graph file (TOML)
        file: PathBuf,
    },
    /// Write a random graph file that satisfies the assumptions to standard output.
    Random {
        /// number of followers
        #[arg(long)]
        n: usize,
        /// RNG seed
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// static or adaptive
        #[arg(long, default_value = "adaptive")]
        protocol: String,
        /// swarm name
        #[arg(long, default_value = "random")]
        name: String,
        /// simulated seconds (the file's dt is 1 ms)
        #[arg(long, default_value_t = 30.0, value_parser = run_seconds)]
        duration: f64,
    },
    /// Write the graph of FILE as Graphviz DOT to standard output.
    Dot {
        /// the graph file (TOML)
        file: PathBuf,
    },
}

fn main() -> ExitCode {
    // every failure is reported where it is found, in the form scripts and tests read
    // (`file:line:col: message` for a broken file), so the body itself never fails
    process::main("topology", Sigpipe::Quiet, || {
        Ok::<_, Infallible>(match Cli::parse().cmd {
            Cmd::Check { file } => with_swarm(&file, Warnings::Print, check),
            Cmd::Name { file } => with_swarm(&file, Warnings::Skip, name),
            Cmd::Followers { file } => with_swarm(&file, Warnings::Skip, followers),
            Cmd::Hosts { file } => with_swarm(&file, Warnings::Skip, hosts),
            Cmd::TlsDir { file } => with_swarm(&file, Warnings::Skip, tls_dir),
            Cmd::Members { file, host } => {
                with_swarm(&file, Warnings::Skip, |swarm| members(swarm, &host))
            }
            Cmd::Record { file } => with_swarm(&file, Warnings::Skip, record),
            Cmd::Vehicles { file } => with_swarm(&file, Warnings::Skip, vehicles),
            Cmd::Random {
                n,
                seed,
                protocol,
                name,
                duration,
            } => random(n, seed, &protocol, &name, duration),
            Cmd::Dot { file } => with_swarm(&file, Warnings::Print, dot),
        })
    })
}

/// Whether a subcommand repeats the file's warnings on stderr: the ones that describe the
/// swarm to a person do; the ones whose output a script reads do not (it ran `check`).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Warnings {
    Print,
    Skip,
}

/// Loads `file` and runs the subcommand `cmd` on its swarm; a file that does not load is
/// listed problem by problem (`file:line:col: message`) with exit status 1.
fn with_swarm(file: &Path, warnings: Warnings, cmd: impl FnOnce(&Swarm) -> ExitCode) -> ExitCode {
    let swarm = match Swarm::load(file) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(1);
        }
    };
    if warnings == Warnings::Print {
        for w in &swarm.warnings {
            eprintln!("warning: {w}");
        }
    }
    cmd(&swarm)
}

/// `random`: a random swarm that satisfies the assumptions, as a graph file; a bad
/// `--protocol` or `--n` is a usage error (status 2).
fn random(n: usize, seed: u64, protocol: &str, name: &str, duration: f64) -> ExitCode {
    let protocol = match protocol {
        "static" => Protocol::Static,
        "adaptive" => Protocol::Adaptive,
        other => {
            eprintln!("topology random: --protocol {other:?}: use static or adaptive");
            return ExitCode::from(2);
        }
    };
    if n == 0 || n >= topology::MAX_AGENTS {
        eprintln!(
            "topology random: --n {n}: give 1 to {} followers (the wire format addresses {} agents, the leader included)",
            topology::MAX_AGENTS - 1,
            topology::MAX_AGENTS
        );
        return ExitCode::from(2);
    }
    let mut g = topology::generate::RandomSwarm::new(name, n, seed, protocol);
    g.duration = duration;
    print!("{}", g.to_toml());
    ExitCode::SUCCESS
}

/// The longest `random --duration`, s: the graph file's 1e9 ticks at the generated
/// `dt = 0.001`.
const MAX_RANDOM_DURATION: f64 = 1e6;

/// `random --duration S`: simulated seconds the generated file can fly, so that what it
/// prints passes `topology check`; a clap value parser, so a bad value is a usage error.
fn run_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && (0.001..=MAX_RANDOM_DURATION).contains(&x) => Ok(x),
        _ => Err(format!(
            "{s:?} is no run length: give simulated seconds from 0.001 to {MAX_RANDOM_DURATION}, such as 30"
        )),
    }
}

/// `name`: the swarm's name (scripts name its processes and files after it).
fn name(swarm: &Swarm) -> ExitCode {
    println!("{}", swarm.name);
    ExitCode::SUCCESS
}

/// `followers`: the follower ids, one per line (scripts start one agent each).
fn followers(swarm: &Swarm) -> ExitCode {
    for f in &swarm.followers {
        println!("{}", f.id);
    }
    ExitCode::SUCCESS
}

/// `hosts`: each host's name and endpoints on a line; nothing for a swarm on one machine.
fn hosts(swarm: &Swarm) -> ExitCode {
    for h in swarm.hosts.iter().flat_map(|d| &d.hosts) {
        println!("{} {}", h.name, h.endpoints.join(" "));
    }
    ExitCode::SUCCESS
}

/// `tls-dir`: the certificates' directory of `[tls]`, if any.
fn tls_dir(swarm: &Swarm) -> ExitCode {
    if let Some(dir) = swarm.hosts.as_ref().and_then(|d| d.tls_dir.as_ref()) {
        println!("{}", dir.display());
    }
    ExitCode::SUCCESS
}

/// `members --host H`: `plant` if the plant runs on H, then the ids of H's members; a file
/// without hosts or an unknown host is a usage error (status 2).
fn members(swarm: &Swarm, host: &str) -> ExitCode {
    let Some(d) = &swarm.hosts else {
        eprintln!(
            "{}: the file declares no [[host]]: run it without --host (everything on this machine)",
            swarm.path.display()
        );
        return ExitCode::from(2);
    };
    let Some(h) = d.find(host) else {
        eprintln!(
            "{}: no host {host:?}: use one of {}",
            swarm.path.display(),
            d.names()
        );
        return ExitCode::from(2);
    };
    if d.plant == h {
        println!("plant");
    }
    for i in d.members_of(h) {
        println!("{i}");
    }
    ExitCode::SUCCESS
}

/// `record`: the recordings the file asks for, one per line.
fn record(swarm: &Swarm) -> ExitCode {
    for r in &swarm.record {
        println!("{r}");
    }
    ExitCode::SUCCESS
}

/// `vehicles`: each agent's vehicle, one per line: `ID px4 ADDRESS`, `ID ardupilot
/// ADDRESS` or `ID crazyflie URI`.
fn vehicles(swarm: &Swarm) -> ExitCode {
    for i in 0..=swarm.n() {
        let mav = swarm.mavlink.as_ref().and_then(|m| m.vehicles[i].as_ref());
        let cf = swarm
            .crazyflie
            .as_ref()
            .and_then(|c| c.vehicles[i].as_ref());
        if let Some(v) = mav {
            println!("{i} {} {}", v.autopilot, v.address);
        } else if let Some(v) = cf {
            println!("{i} crazyflie {}", v.uri);
        }
    }
    ExitCode::SUCCESS
}

fn fmt_matrix(m: &nalgebra::DMatrix<f64>, digits: usize) -> String {
    let mut s = String::new();
    for r in 0..m.nrows() {
        s.push_str("    [");
        for c in 0..m.ncols() {
            if c > 0 {
                s.push_str(", ");
            }
            let x = m[(r, c)];
            // print rounding noise of an exact zero as 0, not -0.0000
            let x = if x.abs() < 0.5 * 10f64.powi(-(digits as i32)) {
                0.0
            } else {
                x
            };
            s.push_str(&format!("{:>w$.digits$}", x, w = digits + 4));
        }
        s.push_str("]\n");
    }
    s
}

/// The vehicles of `model = "quadrotor"`: the parameter set, how they are fed, and what
/// they can deliver (the bounds the file's checks compare with).
fn print_vehicle(v: &topology::VehicleSpec) {
    let p = &v.params;
    let overrides = if v.overridden.is_empty() {
        String::new()
    } else {
        format!(" with {} overridden", v.overridden.join(", "))
    };
    println!(
        "  vehicle: {}{overrides}, feedback {}, {} RK4 substep(s) per tick, {}, {}",
        v.params_name,
        v.feedback,
        v.substeps,
        match v.altitude {
            Some(h) => format!("held at {h} m"),
            None => "all three axes free".to_string(),
        },
        match v.takeoff_speed {
            Some(s) => format!("takes off and lands at {s} m/s"),
            None => "starts and ends hovering".to_string(),
        }
    );
    println!(
        "    mass {} kg, hover rotor speed {:.1} rad/s of at most {}, thrust-to-weight {:.2}, largest level acceleration {:.2} m/s^2",
        p.mass,
        p.hover_rotor_speed(),
        p.rotor_speed_max,
        p.thrust_to_weight(),
        p.max_level_acceleration()
    );
}

/// The MAVLink vehicles: who flies which agent, how fast the setpoints go, and the fence.
fn print_mavlink(m: &topology::MavlinkSpec) {
    println!(
        "  MAVLink vehicles: {}, setpoints at {} Hz from system id {}, fence {:?} to {:?} m",
        m.vehicles.iter().flatten().count(),
        m.setpoint_rate,
        m.system_id,
        m.fence.min,
        m.fence.max
    );
    for (i, v) in m.vehicles.iter().enumerate() {
        if let Some(v) = v {
            println!(
                "    agent {i}: {} at {}, local NED origin at {:?}",
                v.autopilot, v.address, v.origin
            );
        }
    }
}

/// The Crazyflies: who flies which agent, the setpoint rate, the battery floor, the fence.
fn print_crazyflie(c: &topology::CrazyflieSpec) {
    println!(
        "  Crazyflies: {}, full-state setpoints at {} Hz, no take-off below {} V, fence {:?} to {:?} m",
        c.vehicles.iter().flatten().count(),
        c.setpoint_rate,
        c.low_battery,
        c.fence.min,
        c.fence.max
    );
    for (i, v) in c.vehicles.iter().enumerate() {
        if let Some(v) = v {
            println!(
                "    agent {i}: {}, estimate's origin at {:?}",
                v.uri, v.origin
            );
        }
    }
}

/// `check`: the swarm, its assumptions, L1, mu2, P(epsilon) and the semi-global and
/// real-time checks; status 1 when the Riccati equation has no solution.
fn check(swarm: &Swarm) -> ExitCode {
    let g = &swarm.graph;
    println!("swarm {:?} ({})", swarm.name, swarm.path.display());
    println!(
        "  protocol {}, model {}, dim {}, epsilon {}, dt {} s, duration {} s ({} ticks)",
        swarm.protocol,
        swarm.model,
        swarm.dim,
        swarm.epsilon,
        swarm.dt,
        swarm.duration,
        swarm.ticks()
    );
    println!(
        "  agents: leader 0 (gamma = {}), followers 1 to {} (Delta = {})",
        swarm.leader.gamma,
        swarm.n(),
        swarm.delta
    );
    let edges: Vec<String> = g
        .edges()
        .iter()
        .map(|e| format!("{}->{}", e.from, e.to))
        .collect();
    println!("  edges ({} directed): {}", edges.len(), edges.join(", "));
    if let Some(v) = &swarm.vehicle {
        print_vehicle(v);
    }
    if let Some(m) = &swarm.mavlink {
        print_mavlink(m);
    }
    if let Some(c) = &swarm.crazyflie {
        print_crazyflie(c);
    }
    let f = &swarm.faults;
    println!(
        "  faults: dead_follower {}, neighbour_timeout {} s, silent_neighbour {}, command_timeout {} s",
        f.dead_follower, f.neighbour_timeout, f.silent_neighbour, f.command_timeout
    );
    let r = &swarm.realtime;
    println!(
        "  realtime: parent_wait {} ({} ms at dt = {} s)",
        match r.parent_wait {
            topology::ParentWait::Auto => "auto".to_string(),
            topology::ParentWait::Fraction(x) => format!("{x}"),
        },
        r.parent_wait_seconds(swarm.dt) * 1e3,
        swarm.dt
    );
    let l = &swarm.laws;
    println!(
        "  laws: boundary_layer {}{}, control_period {} s ({} tick(s) of dt)",
        l.boundary_layer,
        if l.boundary_layer == 0.0 {
            " (the paper's switching term)"
        } else {
            ""
        },
        l.control_period,
        l.control_ticks
    );
    let d = &swarm.disturbance;
    println!(
        "  disturbance: link_delay {} tick(s) ({} s), position_noise {} m, seed {}",
        d.link_delay,
        topology::tick_time(d.link_delay, swarm.dt),
        d.position_noise,
        d.seed
    );
    println!("assumptions");
    println!(
        "  2 (gamma < Delta): {}",
        yes(swarm.leader.gamma < swarm.delta)
    );
    let reach = g.unreachable_followers().is_empty();
    // only the assumption of the file's own protocol: the other one's is beside the point
    match swarm.protocol {
        Protocol::Static => println!(
            "  3 (every follower reachable, undirected follower edges; static protocol): {}",
            yes(reach && g.followers_undirected())
        ),
        Protocol::Adaptive => println!(
            "  4 (every follower reachable, directed edges allowed; adaptive protocol): {}",
            yes(reach)
        ),
    }
    println!("L1 =\n{}", fmt_matrix(&g.l1(), 0));
    let ev: Vec<String> = g
        .l1_eigenvalues()
        .iter()
        .map(|l| {
            // a defective eigenvalue (paper-adaptive has 1 three times) comes out of the
            // QR iteration with an imaginary part of order eps^(1/3): print it as real
            if l.im.abs() < 1e-5 * (1.0 + l.re.abs()) {
                format!("{:.6}", l.re)
            } else {
                format!("{:.6}{:+.6}i", l.re, l.im)
            }
        })
        .collect();
    println!("eigenvalues of L1: {}", ev.join(", "));
    match g.lambda_min_l1() {
        Some(l) => println!("lambda_min(L1) = {l:.6}"),
        None => println!("lambda_min(L1): not defined (directed follower graph)"),
    }
    if let Some((d, min)) = g.lemma2_d() {
        let d: Vec<String> = d.iter().map(|x| format!("{x:.4}")).collect();
        println!(
            "Lemma 2: D = diag({}), lambda_min(D L1 + L1' D) = {min:.6}",
            d.join(", ")
        );
    }
    match swarm.mu2_value() {
        Some(m) => println!(
            "mu2 = {m:.6}{}",
            if swarm.mu2 == topology::Mu2::Auto {
                " (auto: 1 / (2 lambda_min(L1)))"
            } else {
                ""
            }
        ),
        None if swarm.protocol == Protocol::Static => println!("mu2: undefined"),
        None => println!("mu2: not used (adaptive protocol)"),
    }
    let p = match analysis::riccati_p(swarm, swarm.epsilon) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{}: {e}", swarm.path.display());
            return ExitCode::from(1);
        }
    };
    println!("P(epsilon = {}) =\n{}", swarm.epsilon, fmt_matrix(&p, 4));
    let room = swarm.delta - swarm.leader.gamma;
    match analysis::initial_feedback(swarm, swarm.epsilon) {
        Ok(fb) if fb <= room => println!(
            "semi-global check: feedback at t = 0 is {fb:.4} <= Delta - gamma = {room}: epsilon is small enough for these initial states"
        ),
        Ok(fb) => {
            let hint = match analysis::largest_admissible_epsilon(swarm) {
                Ok(Some(e)) => format!("epsilon <= {e:.3e} would fit"),
                _ => "no epsilon >= 1e-12 fits: bring the initial states closer".into(),
            };
            let msg = format!(
                "semi-global check: feedback at t = 0 is {fb:.4} > Delta - gamma = {room}: the followers will saturate at first; {hint}"
            );
            println!("{msg}");
            // a warning the user must see: scripts keep stdout for the report and show stderr
            eprintln!("warning: {}: {msg}", swarm.path.display());
        }
        Err(e) => println!("semi-global check: {e}"),
    }
    let load = analysis::realtime_load(swarm, analysis::online_cpus());
    println!(
        "real time at dt = {} s: about {:.0} % of {} core(s) for {} processes",
        swarm.dt,
        100.0 * load,
        analysis::online_cpus(),
        swarm.n() + 2
    );
    if load > analysis::REALTIME_LOAD_WARN {
        eprintln!(
            "warning: {}: in real time at dt = {} s the {} processes need about {:.0} % of this machine's {} core(s): expect missed ticks; run in lockstep, lengthen dt, or run on more cores",
            swarm.path.display(),
            swarm.dt,
            swarm.n() + 2,
            100.0 * load,
            analysis::online_cpus()
        );
    }
    println!("valid");
    ExitCode::SUCCESS
}

fn yes(b: bool) -> &'static str {
    if b {
        "holds"
    } else {
        "does not hold"
    }
}

/// `dot`: the graph as Graphviz DOT, undirected follower pairs as one edge without arrows.
fn dot(swarm: &Swarm) -> ExitCode {
    let g = &swarm.graph;
    let mut s = format!("digraph \"{}\" {{\n  rankdir=LR;\n", swarm.name);
    s.push_str("  0 [label=\"0 (leader)\", shape=doublecircle];\n");
    for f in &swarm.followers {
        s.push_str(&format!("  {} [shape=circle];\n", f.id));
    }
    for e in g.edges() {
        let reverse = topology::Edge {
            from: e.to,
            to: e.from,
        };
        if g.edges().contains(&reverse) {
            if e.from < e.to {
                s.push_str(&format!("  {} -> {} [dir=none];\n", e.from, e.to));
            }
        } else {
            s.push_str(&format!("  {} -> {};\n", e.from, e.to));
        }
    }
    s.push_str("}\n");
    print!("{s}");
    ExitCode::SUCCESS
}
