//! Graph-file fuzzing on the stable toolchain: proptest mutates the shipped graph files
//! (bytes, tokens, numbers, keys, whole tables, many followers) and every mutant must end
//! in a swarm or in errors that each point at `file:line:col`, within a second, never in a
//! panic; and every swarm must survive what a process makes of it at its start (each wait
//! a `Duration`, each count a size that fits). 10,000 cases in the test suite; `scripts/fuzz.sh` runs as many as asked
//! (`FUZZ_CASES`).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use topology::{ConfigError, Swarm};

/// The files mutated: every shipped graph.
const SEEDS: [&str; 7] = [
    "paper-static.toml",
    "paper-static-flight.toml",
    "paper-adaptive.toml",
    "paper-adaptive-flight.toml",
    "example-3d.toml",
    "paper-static-flight-cf.toml",
    "paper-adaptive-flight-cf.toml",
];

/// Values a number, string or array may become.
const VALUES: &[&str] = &[
    "0",
    "-1",
    "-0.0",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "4.9e-324",
    "99999999999999999999",
    "9223372036854775807",
    "-9223372036854775808",
    "0.5",
    "3",
    "255",
    "256",
    "1000000",
    "\"x\"",
    "\"\"",
    "\"5/7\"",
    "\"1/2\"",
    "\"auto\"",
    "true",
    "[]",
    "[1.0]",
    "[1.0, 2.0, 3.0, 4.0]",
    "[\"0 -> 1\"]",
    "{}",
    "{ kind = \"zero\" }",
    "{ kind = \"sine\", amplitude = [9.0, 9.0], omega = [0.0, 0.0] }",
    "{ kind = \"zigzag\", points = [], speed = 0.0 }",
    "{ kind = \"csv\", path = \"no-such.csv\" }",
    "1979-05-27",
];

/// Keys a key may become: real ones of other tables, typos, nonsense.
const KEYS: &[&str] = &[
    "name",
    "protocol",
    "model",
    "dim",
    "epsilon",
    "dt",
    "duration",
    "record_every",
    "mode",
    "id",
    "p",
    "v",
    "offset",
    "gamma0",
    "alpha0",
    "input_bound",
    "input",
    "edges",
    "mu1",
    "rho",
    "seed",
    "mu2",
    "control_period",
    "boundary_layer",
    "link_delay",
    "position_noise",
    "neighbour_timeout",
    "parent_wait",
    "params",
    "feedback",
    "altitude",
    "substeps",
    "takeoff_speed",
    "mass",
    "Ixx",
    "k_eta",
    "tau_m",
    "rotor_speed_max",
    "kp_pos",
    "arm_length",
    "nme",
    "edge",
    "offsets",
    "",
    "\"quoted key\"",
    "a.b",
];

/// Text that may be inserted anywhere.
const INSERTS: &[&str] = &[
    "\"",
    "[",
    "]",
    "[[",
    "=",
    "\n",
    "#",
    "\u{0}",
    "é",
    "\t",
    "\\",
    "'",
    "{",
    "}",
    ",",
    "\n[laws]\ncontrol_period = 0.0035\n",
    "\n[laws]\nboundary_layer = -1\n",
    "\n[disturbance]\nlink_delay = 99999\n",
    "\n[disturbance]\nposition_noise = nan\n",
    "\n[[follower]]\nid = 9\np = [0.0]\n",
    "\n[[follower]]\nid = 1\np = [0.0, 0.0]\n",
    "\n[graph]\nedges = [\"0 -> 1\"]\n",
    "\n[leader]\n",
    "\n[static]\nmu2 = 0.0\n",
    "\n[faults]\ncommand_timeout = 0.1\n",
    "\n[faults]\ncommand_timeout = 1e20\n",
    "\n[faults]\nneighbour_timeout = 1e300\ncommand_timeout = 1e301\n",
    "\ndt = 1e6\n",
    "\n[laws]\ncontrol_period = 1e15\n",
    "\n[realtime]\nparent_wait = 2.0\n",
    "\n[vehicle]\naltitude = 1.0\n",
    "\n[vehicle]\nmass = 1e9\n",
    "\nmodel = \"quadrotor\"\n",
    "\n[vehicle]\nrotor_speed_min = 3000\n",
    "\n[vehicle]\nIxy = 1.0\n",
    "\"1 -> 1\", ",
    "\"0 -- 0\", ",
    "\"4 -> 0\", ",
    "\"300 -> 1\", ",
    "\"1 - > 2\", ",
    "allow_violations = true\n",
];

/// One change to a file.
#[derive(Debug, Clone)]
enum Mutation {
    /// overwrite one byte (may leave invalid UTF-8)
    Byte(usize, u8),
    /// insert text
    Insert(usize, &'static str),
    /// delete up to this many bytes
    Delete(usize, usize),
    /// replace the value of the nth `key = value` line
    Value(usize, &'static str),
    /// rename the key of the nth `key = value` line
    Key(usize, &'static str),
    /// remove the nth table, header to the next header
    DropTable(usize),
    /// repeat the nth table
    RepeatTable(usize, usize),
    /// append this many followers with fresh ids (past the wire's limit when large)
    ManyFollowers(usize),
    /// append text at the end, where a new table is valid
    Append(&'static str),
    /// set the values of these keys (their first `key = value` lines), all at once
    Set(&'static [(&'static str, &'static str)]),
}

/// Values set together: what one mutation of one value cannot reach, since each alone
/// is refused for another reason (a `dt` longer than the run).
const SETS: &[&[(&str, &str)]] = &[
    &[("dt", "1e20"), ("duration", "1e21")],
    &[("dt", "2.0"), ("duration", "100.0")],
    &[("dt", "1e-9")],
    &[("duration", "1e300")],
];

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(a, b)| Mutation::Byte(a, b)),
        (any::<usize>(), prop::sample::select(INSERTS)).prop_map(|(a, t)| Mutation::Insert(a, t)),
        (any::<usize>(), 1..64usize).prop_map(|(a, n)| Mutation::Delete(a, n)),
        (any::<usize>(), prop::sample::select(VALUES)).prop_map(|(a, v)| Mutation::Value(a, v)),
        (any::<usize>(), prop::sample::select(KEYS)).prop_map(|(a, k)| Mutation::Key(a, k)),
        any::<usize>().prop_map(Mutation::DropTable),
        (any::<usize>(), 1..4usize).prop_map(|(a, n)| Mutation::RepeatTable(a, n)),
        prop_oneof![1..8usize, 250..300usize].prop_map(Mutation::ManyFollowers),
        prop::sample::select(INSERTS).prop_map(Mutation::Append),
        prop::sample::select(SETS).prop_map(Mutation::Set),
    ]
}

/// Byte offsets of the lines holding `key = value`.
fn assignments(text: &[u8]) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for line in text.split(|&b| b == b'\n') {
        if let Some(eq) = line.iter().position(|&b| b == b'=') {
            if !line.starts_with(b"#") && !line.starts_with(b"[") {
                out.push((start, start + eq, start + line.len()));
            }
        }
        start += line.len() + 1;
    }
    out
}

/// Byte ranges of the tables (from a `[` header to the next one).
fn tables(text: &[u8]) -> Vec<(usize, usize)> {
    let mut heads = Vec::new();
    let mut start = 0;
    for line in text.split(|&b| b == b'\n') {
        if line.starts_with(b"[") {
            heads.push(start);
        }
        start += line.len() + 1;
    }
    let end = text.len();
    heads
        .iter()
        .enumerate()
        .map(|(i, &h)| (h, heads.get(i + 1).copied().unwrap_or(end)))
        .collect()
}

fn apply(text: &mut Vec<u8>, m: &Mutation) {
    let at = |i: usize, len: usize| if len == 0 { 0 } else { i % (len + 1) };
    match m {
        Mutation::Byte(i, b) if !text.is_empty() => {
            let i = i % text.len();
            text[i] = *b;
        }
        Mutation::Byte(..) => {}
        Mutation::Insert(i, t) => {
            let i = at(*i, text.len());
            text.splice(i..i, t.bytes());
        }
        Mutation::Delete(i, n) => {
            let i = at(*i, text.len());
            let j = (i + n).min(text.len());
            text.drain(i..j);
        }
        Mutation::Value(i, v) => {
            let a = assignments(text);
            if let Some(&(_, eq, end)) = a.get(i % a.len().max(1)) {
                text.splice(eq + 1..end, format!(" {v}").into_bytes());
            }
        }
        Mutation::Key(i, k) => {
            let a = assignments(text);
            if let Some(&(start, eq, _)) = a.get(i % a.len().max(1)) {
                text.splice(start..eq, format!("{k} ").into_bytes());
            }
        }
        Mutation::DropTable(i) => {
            let t = tables(text);
            if let Some(&(a, b)) = t.get(i % t.len().max(1)) {
                text.drain(a..b);
            }
        }
        Mutation::RepeatTable(i, n) => {
            let t = tables(text);
            if let Some(&(a, b)) = t.get(i % t.len().max(1)) {
                let table = text[a..b].to_vec();
                for _ in 0..*n {
                    text.extend_from_slice(b"\n");
                    text.extend_from_slice(&table);
                }
            }
        }
        Mutation::Append(t) => text.extend_from_slice(t.as_bytes()),
        Mutation::Set(pairs) => {
            for (key, v) in pairs.iter() {
                let a = assignments(text);
                let line = a
                    .iter()
                    .find(|&&(start, eq, _)| text[start..eq].trim_ascii() == key.as_bytes());
                if let Some(&(_, eq, end)) = line {
                    text.splice(eq + 1..end, format!(" {v}").into_bytes());
                }
            }
        }
        Mutation::ManyFollowers(n) => {
            for id in 0..*n {
                text.extend_from_slice(
                    format!("\n[[follower]]\nid = {}\np = [0.0, 0.0]\n", 5 + id).as_bytes(),
                );
            }
        }
    }
}

/// Checks one mutant: a swarm, or errors that each name the file, a line and a column
/// inside it; and within a second.
fn check(path: &Path, bytes: &[u8]) -> Result<bool, String> {
    std::fs::write(path, bytes).map_err(|e| e.to_string())?;
    let started = Instant::now();
    let result = Swarm::load(path);
    let took = started.elapsed();
    if took > Duration::from_secs(1) {
        return Err(format!("took {took:?}"));
    }
    let lines = bytes.split(|&b| b == b'\n').count();
    match result {
        Ok(swarm) => start(&swarm).map(|()| true),
        Err(ConfigError::Io { source, .. }) => {
            Err(format!("an I/O error without a place: {source}"))
        }
        Err(ConfigError::Invalid(diags)) => {
            if diags.is_empty() {
                return Err("refused without a message".into());
            }
            for d in &diags {
                let shown = d.to_string();
                let prefix = format!("{}:{}:{}: ", path.display(), d.line, d.col);
                if !shown.starts_with(&prefix) || d.line == 0 || d.col == 0 || d.line > lines + 1 {
                    return Err(format!("no file:line:col inside the file: {shown:?}"));
                }
                if d.message.trim().is_empty() {
                    return Err(format!("an empty message at {prefix}"));
                }
            }
            Ok(false)
        }
    }
}

/// The slowest `plant-sim run --pace` the flag accepts: the latest a lockstep tick is due.
const SLOWEST_PACE: f64 = 1e-3;

/// What the processes compute from an accepted file as they start, each of which must
/// neither panic nor overflow: the plant's period and every tick's due time in real time
/// (`t0 + k period`, `k` as `u32`) and under the slowest `--pace`; the members' and the
/// plant's timeouts (`wire::member`, `wire::plant::PlantSide::new`), the parent wait
/// and the control period as `Duration`s from now; the time of the last tick.
fn start(swarm: &Swarm) -> Result<(), String> {
    let secs = |what: &str, x: f64| {
        Duration::try_from_secs_f64(x)
            .map_err(|e| format!("accepted {what} = {x} s is no Duration: {e}"))
    };
    let from_now = |what: &str, d: Duration| {
        Instant::now()
            .checked_add(d)
            .map(|_| ())
            .ok_or_else(|| format!("accepted {what} = {d:?} overflows an Instant"))
    };
    let period = secs("dt", swarm.dt)?;
    let ticks = swarm.ticks();
    let k = u32::try_from(ticks).map_err(|_| format!("{ticks} ticks do not fit a u32"))?;
    let last = period
        .checked_mul(k)
        .and_then(|d| d.checked_add(period))
        .ok_or_else(|| format!("tick {k} of {period:?} overflows a Duration"))?;
    from_now("the last tick's due time", last)?;
    let paced = secs(
        "the last tick at the slowest pace",
        ticks as f64 * swarm.dt / SLOWEST_PACE,
    )?;
    from_now("the last tick at the slowest pace", paced)?;
    from_now("faults.neighbour_timeout", swarm.faults.neighbour_wait())?;
    from_now("faults.command_timeout", swarm.faults.command_wait())?;
    for (what, x) in [
        ("faults.neighbour_timeout", swarm.faults.neighbour_timeout),
        ("faults.command_timeout", swarm.faults.command_timeout),
        ("laws.control_period", swarm.laws.control_period),
        (
            "realtime.parent_wait",
            swarm.realtime.parent_wait_seconds(swarm.dt),
        ),
    ] {
        from_now(what, secs(what, x)?)?;
    }
    let t = swarm.time_of(ticks);
    if !t.is_finite() {
        return Err(format!("the last tick's time {t} is not finite"));
    }
    Ok(())
}

fn graphs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs")
}

/// The number of cases: `FUZZ_CASES` from `scripts/fuzz.sh`, else the suite's 10,000.
fn cases() -> u32 {
    std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000)
}

#[test]
fn every_mutated_graph_file_is_a_swarm_or_an_error_at_its_place() {
    let dir = std::env::temp_dir().join(format!("fuzz-graph-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let seeds: Vec<Vec<u8>> = SEEDS
        .iter()
        .map(|s| std::fs::read(graphs().join(s)).unwrap())
        .collect();
    // the mutants live next to the shipped files' names so that relative paths resolve
    // the same way (a csv input, say)
    let path = dir.join("mutant.toml");
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    let strategy = (0..SEEDS.len(), prop::collection::vec(mutation(), 1..5));
    let (accepted, refused) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    let result = runner.run(&strategy, |(seed, muts)| {
        let mut text = seeds[seed].clone();
        for m in &muts {
            apply(&mut text, m);
        }
        match check(&path, &text) {
            Ok(true) => accepted.set(accepted.get() + 1),
            Ok(false) => refused.set(refused.get() + 1),
            Err(e) => return Err(TestCaseError::fail(format!("{}: {e}", SEEDS[seed]))),
        }
        Ok(())
    });
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = result {
        panic!("{e}");
    }
    let (a, r) = (accepted.get(), refused.get());
    eprintln!("{a} mutants were valid swarms, {r} were refused at their place");
    // a mutator that never breaks a file, or always does, tests nothing
    assert!(r > a / 4 && a > 0, "{a} valid, {r} refused");
}

#[test]
fn a_file_that_is_not_utf8_is_refused_at_its_first_bad_byte() {
    let dir = std::env::temp_dir().join(format!("fuzz-utf8-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("latin1.toml");
    let mut text = std::fs::read(graphs().join("paper-static.toml")).unwrap();
    let at = text.windows(9).position(|w| w == b"duration ").unwrap();
    text[at + 2] = 0xe9; // "du\xe9ation": an é saved as Latin-1
    std::fs::write(&path, &text).unwrap();
    let err = Swarm::load(&path).unwrap_err().to_string();
    let _ = std::fs::remove_dir_all(&dir);
    let line = 1 + text[..at].iter().filter(|&&b| b == b'\n').count();
    assert!(
        err.starts_with(&format!(
            "{}:{line}:3: byte 0xe9 is not UTF-8",
            path.display()
        )),
        "{err}"
    );
}
