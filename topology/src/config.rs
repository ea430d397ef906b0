//! The graph file: the one TOML file a user edits to describe a swarm.
//!
//! Parsing is strict (`deny_unknown_fields`) and validation collects every problem it
//! finds, each as a [`Diagnostic`] that names the file, line and column and says what to
//! change. Nothing here panics on any input: a bad file is the most common thing a user
//! will hand this program.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};
use thiserror::Error;
use toml::Spanned;

use crate::graph::{Edge, Graph};

/// Which of the paper's two protocols the followers run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// eq. 5: needs `lambda_min(L1)` (global), undirected follower graph (Theorem 1).
    Static,
    /// eq. 15, 16: fully distributed, directed graphs allowed (Theorem 2).
    Adaptive,
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Protocol::Static => "static",
            Protocol::Adaptive => "adaptive",
        })
    }
}

/// The agents' dynamics (eq. 1, 2, 24).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Model {
    /// `x = [p; v]`, `u = a`: the UAV model of the paper.
    DoubleIntegrator,
    /// `x = p`, `u = v`.
    SingleIntegrator,
}

impl Model {
    /// State dimension `n` for spatial dimension `d`.
    pub fn state_dim(self, d: usize) -> usize {
        match self {
            Model::DoubleIntegrator => 2 * d,
            Model::SingleIntegrator => d,
        }
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Model::DoubleIntegrator => "double-integrator",
            Model::SingleIntegrator => "single-integrator",
        })
    }
}

/// `rho = num / den`, a ratio of odd integers in (1/2, 1) (eq. 4), kept as integers so
/// that the odd root of a negative number stays real.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OddRatio {
    /// odd numerator
    pub num: u32,
    /// odd denominator
    pub den: u32,
}

impl OddRatio {
    /// The ratio as a float.
    pub fn value(self) -> f64 {
        f64::from(self.num) / f64::from(self.den)
    }
}

impl fmt::Display for OddRatio {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.num, self.den)
    }
}

/// `mu2` of the static protocol (eq. 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mu2 {
    /// `1 / (2 lambda_min(L1))`, recomputed whenever the graph changes.
    Auto,
    /// A fixed value, checked to be at least the bound of Theorem 1.
    Value(f64),
}

/// The leader's input profile, validated; evaluated by the `leader` crate.
#[derive(Debug, Clone, PartialEq)]
pub enum LeaderInput {
    /// `u_0 = 0`: the leader coasts.
    Zero,
    /// Per axis `amplitude_k * sin(omega_k * t + phase_k)`.
    Sine {
        /// amplitude per axis
        amplitude: Vec<f64>,
        /// angular frequency per axis, rad/s
        omega: Vec<f64>,
        /// phase per axis, rad
        phase: Vec<f64>,
    },
    /// The paper's 'Z': from the leader's start, straight legs through `points`, each flown
    /// rest-to-rest with acceleration `accel` and top speed `speed`; stop at the end.
    Zigzag {
        /// corner points, each of length `dim`
        points: Vec<Vec<f64>>,
        /// top speed on a leg, m/s
        speed: f64,
        /// acceleration magnitude, m/s^2, at most gamma
        accel: f64,
    },
    /// Feedback tracking of `points` in turn (the leader knows its own state), velocity
    /// towards the current point limited to `speed`, acceleration limited to gamma.
    Waypoints {
        /// points, each of length `dim`
        points: Vec<Vec<f64>>,
        /// cruise speed, m/s
        speed: f64,
    },
    /// A table `t,u0,u1[,u2]` held between rows (zero before the first row).
    Csv {
        /// the file, resolved against the graph file's folder
        path: PathBuf,
        /// `(t, u)` rows in increasing `t`
        rows: Vec<(f64, Vec<f64>)>,
    },
}

/// The leader as the graph file describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderSpec {
    /// `gamma`, the bound of the leader's input.
    pub gamma: f64,
    /// initial position
    pub p: Vec<f64>,
    /// initial velocity (empty for a single integrator)
    pub v: Vec<f64>,
    /// the input profile
    pub input: LeaderInput,
}

/// One follower as the graph file describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerSpec {
    /// id, 1..=N
    pub id: usize,
    /// initial position
    pub p: Vec<f64>,
    /// initial velocity (empty for a single integrator)
    pub v: Vec<f64>,
    /// `p_di`, the desired offset from the leader (eq. 25)
    pub offset: Vec<f64>,
    /// `gamma_i(0)`, given or drawn from the observer seed
    pub gamma0: f64,
    /// `alpha_i(0) > 0` (adaptive protocol)
    pub alpha0: f64,
}

/// What the plant applies to a follower whose process died or went silent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DeadFollower {
    /// Keep applying its last command: the zero-order hold the real-time plant applies
    /// to any late command anyway, so one rule covers a slow agent and a dead one.
    HoldLast,
    /// Apply zero input: the vehicle coasts at its last velocity.
    Zero,
}

/// What a follower does with a neighbour that is dead or silent past `neighbour_timeout`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SilentNeighbour {
    /// Leave it out of `zeta_i` and of the observer (the graph without that node).
    Drop,
    /// Keep using its last message.
    Hold,
}

impl fmt::Display for DeadFollower {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DeadFollower::HoldLast => "hold_last",
            DeadFollower::Zero => "zero",
        })
    }
}

impl fmt::Display for SilentNeighbour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SilentNeighbour::Drop => "drop",
            SilentNeighbour::Hold => "hold",
        })
    }
}

/// The `[faults]` section: how the swarm flies on when processes die. The leader is
/// never dropped: a follower that loses it keeps the formation relative to the leader's
/// last state, propagated with zero input (what the plant does to a dead leader).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FaultPolicy {
    /// the plant's rule for a dead follower's input
    pub dead_follower: DeadFollower,
    /// wall-clock seconds a neighbour may stay silent before `silent_neighbour` applies
    pub neighbour_timeout: f64,
    /// a follower's rule for a dead or silent neighbour
    pub silent_neighbour: SilentNeighbour,
    /// wall-clock seconds the plant waits for a live but silent agent before it applies
    /// `dead_follower` and goes on (lockstep); more than `neighbour_timeout`, so that an
    /// agent waiting out a dead neighbour is not taken for a silent one itself
    pub command_timeout: f64,
}

impl Default for FaultPolicy {
    fn default() -> Self {
        Self {
            dead_follower: DeadFollower::HoldLast,
            neighbour_timeout: 0.5,
            silent_neighbour: SilentNeighbour::Drop,
            command_timeout: 2.0,
        }
    }
}

/// A validated swarm description.
#[derive(Debug, Clone, PartialEq)]
pub struct Swarm {
    /// the file it came from
    pub path: PathBuf,
    /// names the swarm's shared-memory services
    pub name: String,
    /// which protocol the followers run
    pub protocol: Protocol,
    /// the agents' dynamics
    pub model: Model,
    /// spatial dimension, 2 or 3
    pub dim: usize,
    /// low-gain parameter of eq. 3
    pub epsilon: f64,
    /// control period and plant step, s
    pub dt: f64,
    /// simulated time, s
    pub duration: f64,
    /// ticks between recorded samples
    pub record_every: u64,
    /// turn assumption violations into warnings (for experiments outside the theorems)
    pub allow_violations: bool,
    /// run against the wall clock (`mode = "realtime"`) instead of in lockstep
    pub realtime: bool,
    /// what happens when processes die (`[faults]`)
    pub faults: FaultPolicy,
    /// `mu1` of eq. 4
    pub mu1: f64,
    /// `rho` of eq. 4
    pub rho: OddRatio,
    /// seed of the `gamma_i(0)` draw
    pub seed: u64,
    /// `mu2` of eq. 5 (static protocol only)
    pub mu2: Mu2,
    /// `Delta`, every follower's input bound
    pub delta: f64,
    /// the leader
    pub leader: LeaderSpec,
    /// followers in id order, `followers[i - 1].id == i`
    pub followers: Vec<FollowerSpec>,
    /// the communication graph
    pub graph: Graph,
    /// problems that were allowed (`allow_violations`) or are advice, not errors
    pub warnings: Vec<Diagnostic>,
}

impl Swarm {
    /// Number of followers `N`.
    pub fn n(&self) -> usize {
        self.followers.len()
    }

    /// State dimension `n` of one agent.
    pub fn state_dim(&self) -> usize {
        self.model.state_dim(self.dim)
    }

    /// Number of ticks of the whole run, `round(duration / dt)`.
    pub fn ticks(&self) -> u64 {
        (self.duration / self.dt).round() as u64
    }

    /// The follower with this id.
    pub fn follower(&self, id: usize) -> Option<&FollowerSpec> {
        self.followers.get(id.checked_sub(1)?)
    }

    /// `mu2` in force for the current graph (None for the adaptive protocol).
    pub fn mu2_value(&self) -> Option<f64> {
        match (self.protocol, self.mu2) {
            (Protocol::Adaptive, _) => None,
            (Protocol::Static, Mu2::Value(v)) => Some(v),
            (Protocol::Static, Mu2::Auto) => self.graph.mu2_auto(),
        }
    }

    /// Initial full state `x = [p; v]` (or `p`) of agent `id` (0 = leader).
    pub fn initial_state(&self, id: usize) -> Vec<f64> {
        let (p, v) = if id == 0 {
            (&self.leader.p, &self.leader.v)
        } else {
            let f = &self.followers[id - 1];
            (&f.p, &f.v)
        };
        p.iter().chain(v.iter()).copied().collect()
    }

    /// Loads and validates a graph file.
    pub fn load(path: impl AsRef<Path>) -> Result<Swarm, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Swarm::parse(&text, path)
    }

    /// Validates graph-file text; `path` names the file in messages and anchors relative
    /// paths (the CSV leader input).
    pub fn parse(text: &str, path: &Path) -> Result<Swarm, ConfigError> {
        let src = Source { text, path };
        let raw: RawFile = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            ConfigError::Invalid(vec![src.diag(span, toml_hint(e.message()))])
        })?;
        let mut v = Validator {
            src,
            errors: Vec::new(),
            warnings: Vec::new(),
            allow: raw.allow_violations.unwrap_or(false),
        };
        let swarm = v.validate(raw);
        if v.errors.is_empty() {
            if let Some(mut s) = swarm {
                s.warnings = v.warnings;
                return Ok(s);
            }
        }
        Err(ConfigError::Invalid(v.errors))
    }
}

/// One problem in a graph file, located.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    /// the file
    pub file: PathBuf,
    /// 1-based line
    pub line: usize,
    /// 1-based column (characters)
    pub col: usize,
    /// what is wrong and what to change
    pub message: String,
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: {}",
            self.file.display(),
            self.line,
            self.col,
            self.message
        )
    }
}

/// Why a graph file could not be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read the graph file: {source}", path.display())]
    Io {
        /// the file
        path: PathBuf,
        /// the OS error
        source: std::io::Error,
    },
    /// The file was read but is not a valid swarm; every problem found is listed.
    #[error("{}", join_diags(.0))]
    Invalid(Vec<Diagnostic>),
}

fn join_diags(d: &[Diagnostic]) -> String {
    d.iter()
        .map(|d| d.to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

fn toml_hint(msg: &str) -> String {
    let msg = msg.trim();
    if msg.starts_with("unknown field") {
        format!(
            "{msg}; remove it or correct its spelling (the graph file reference is in README.md)"
        )
    } else if msg.starts_with("missing field") {
        format!("{msg}; add it (see graphs/paper-static.toml for a complete example)")
    } else {
        msg.to_string()
    }
}

#[derive(Clone, Copy)]
struct Source<'a> {
    text: &'a str,
    path: &'a Path,
}

impl Source<'_> {
    fn diag(&self, span: Range<usize>, message: impl Into<String>) -> Diagnostic {
        let at = span.start.min(self.text.len());
        let before = &self.text[..floor_char_boundary(self.text, at)];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        Diagnostic {
            file: self.path.to_path_buf(),
            line,
            col,
            message: message.into(),
        }
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

// ---------------------------------------------------------------------------------------
// The raw file, as serde reads it. Spans are kept where a later check must point.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    name: Spanned<String>,
    protocol: Spanned<Protocol>,
    model: Option<Spanned<Model>>,
    dim: Spanned<i64>,
    epsilon: Spanned<f64>,
    dt: Spanned<f64>,
    duration: Spanned<f64>,
    record_every: Option<Spanned<i64>>,
    allow_violations: Option<bool>,
    mode: Option<Spanned<String>>,
    observer: Option<Spanned<RawObserver>>,
    faults: Option<RawFaults>,
    #[serde(rename = "static")]
    static_section: Option<Spanned<RawStatic>>,
    leader: Spanned<RawLeader>,
    followers: Spanned<RawFollowers>,
    #[serde(default)]
    follower: Vec<RawFollower>,
    graph: Spanned<RawGraph>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObserver {
    mu1: Option<Spanned<f64>>,
    rho: Option<Spanned<String>>,
    seed: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFaults {
    dead_follower: Option<DeadFollower>,
    neighbour_timeout: Option<Spanned<f64>>,
    silent_neighbour: Option<SilentNeighbour>,
    command_timeout: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStatic {
    mu2: Option<Spanned<RawMu2>>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawMu2 {
    Text(String),
    Number(f64),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLeader {
    input_bound: Spanned<f64>,
    p: Spanned<Vec<f64>>,
    v: Option<Spanned<Vec<f64>>>,
    input: Option<Spanned<RawInput>>,
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum RawInput {
    Zero {},
    Sine {
        amplitude: Vec<f64>,
        omega: Vec<f64>,
        phase: Option<Vec<f64>>,
    },
    Zigzag {
        points: Vec<Vec<f64>>,
        speed: f64,
        accel: Option<f64>,
    },
    Waypoints {
        points: Vec<Vec<f64>>,
        speed: f64,
    },
    Csv {
        path: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFollowers {
    input_bound: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFollower {
    id: Spanned<i64>,
    p: Spanned<Vec<f64>>,
    v: Option<Spanned<Vec<f64>>>,
    offset: Option<Spanned<Vec<f64>>>,
    gamma0: Option<Spanned<f64>>,
    alpha0: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGraph {
    edges: Vec<Spanned<String>>,
}

// ---------------------------------------------------------------------------------------

struct Validator<'a> {
    src: Source<'a>,
    errors: Vec<Diagnostic>,
    warnings: Vec<Diagnostic>,
    allow: bool,
}

/// A parsed edge line: "j -> i" or "i -- j".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EdgeLine {
    Directed(i64, i64),
    Undirected(i64, i64),
}

fn parse_edge(s: &str) -> Option<EdgeLine> {
    let (op, undirected) = if s.contains("->") {
        ("->", false)
    } else if s.contains("--") {
        ("--", true)
    } else {
        return None;
    };
    let (a, b) = s.split_once(op)?;
    let a: i64 = a.trim().parse().ok()?;
    let b: i64 = b.trim().parse().ok()?;
    Some(if undirected {
        EdgeLine::Undirected(a, b)
    } else {
        EdgeLine::Directed(a, b)
    })
}

fn parse_odd_ratio(s: &str) -> Option<OddRatio> {
    let (a, b) = s.split_once('/')?;
    Some(OddRatio {
        num: a.trim().parse().ok()?,
        den: b.trim().parse().ok()?,
    })
}

impl Validator<'_> {
    fn err(&mut self, span: Range<usize>, msg: impl Into<String>) {
        let d = self.src.diag(span, msg);
        self.errors.push(d);
    }

    fn warn(&mut self, span: Range<usize>, msg: impl Into<String>) {
        let d = self.src.diag(span, msg);
        self.warnings.push(d);
    }

    /// An assumption of the theorems: an error, or a loud warning with allow_violations.
    fn violation(&mut self, span: Range<usize>, msg: String) {
        if self.allow {
            self.warn(
                span,
                format!("{msg} [allowed by allow_violations = true: the paper's theorems do not cover this run]"),
            );
        } else {
            self.err(
                span,
                format!(
                    "{msg} (set allow_violations = true at the top of the file to run it anyway)"
                ),
            );
        }
    }

    fn positive(&mut self, v: &Spanned<f64>, what: &str) -> f64 {
        let x = *v.get_ref();
        if !(x.is_finite() && x > 0.0) {
            self.err(
                v.span(),
                format!("{what} = {x} must be a finite number greater than 0"),
            );
        }
        x
    }

    fn vector(&mut self, v: &Spanned<Vec<f64>>, dim: usize, what: &str) -> Vec<f64> {
        let x = v.get_ref().clone();
        if x.len() != dim {
            self.err(
                v.span(),
                format!(
                    "{what} has {} component(s) but dim = {dim}: give exactly {dim} numbers",
                    x.len()
                ),
            );
        } else if let Some(bad) = x.iter().find(|c| !c.is_finite()) {
            self.err(
                v.span(),
                format!("{what} contains {bad}: every number must be finite"),
            );
        }
        x
    }

    fn optional_vector(
        &mut self,
        v: &Option<Spanned<Vec<f64>>>,
        dim: usize,
        what: &str,
    ) -> Vec<f64> {
        match v {
            Some(v) => self.vector(v, dim, what),
            None => vec![0.0; dim],
        }
    }

    fn validate(&mut self, raw: RawFile) -> Option<Swarm> {
        // -- top level
        let name = raw.name.get_ref().clone();
        if name.is_empty()
            || name.len() > 40
            || !name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
        {
            self.err(
                raw.name.span(),
                format!("name = {name:?} must be 1 to 40 characters of [a-z0-9-] (it names the swarm's shared-memory services), e.g. \"my-swarm\""),
            );
        }
        let protocol = *raw.protocol.get_ref();
        let model = raw
            .model
            .as_ref()
            .map_or(Model::DoubleIntegrator, |m| *m.get_ref());
        let dim_raw = *raw.dim.get_ref();
        let dim = if dim_raw == 2 || dim_raw == 3 {
            dim_raw as usize
        } else {
            self.err(
                raw.dim.span(),
                format!("dim = {dim_raw} is not supported: use 2 (planar) or 3 (with height)"),
            );
            return None;
        };
        let epsilon = *raw.epsilon.get_ref();
        if !(epsilon.is_finite() && epsilon > 0.0 && epsilon <= 1.0) {
            self.err(
                raw.epsilon.span(),
                format!("epsilon = {epsilon} must be in (0, 1] (the low-gain parameter of eq. 3); the paper uses 0.001 and 0.01"),
            );
        }
        let dt = self.positive(&raw.dt, "dt");
        let duration = self.positive(&raw.duration, "duration");
        if dt.is_finite() && duration.is_finite() && dt > 0.0 && duration > 0.0 {
            if dt > duration {
                self.err(
                    raw.dt.span(),
                    format!("dt = {dt} is longer than duration = {duration}: make dt smaller"),
                );
            } else if duration / dt > 1e9 {
                self.err(raw.duration.span(), format!("duration / dt = {:.3e} ticks is more than 1e9: shorten duration or lengthen dt", duration / dt));
            }
        }
        let record_every = match &raw.record_every {
            Some(r) if *r.get_ref() >= 1 => *r.get_ref() as u64,
            Some(r) => {
                self.err(
                    r.span(),
                    format!(
                        "record_every = {} must be a whole number of ticks, at least 1",
                        r.get_ref()
                    ),
                );
                1
            }
            None => 10,
        };

        let realtime = match raw.mode.as_ref().map(|m| (m.get_ref().as_str(), m.span())) {
            None | Some(("lockstep", _)) => false,
            Some(("realtime", _)) => true,
            Some((other, span)) => {
                self.err(span, format!("mode = {other:?} is not a mode: use \"lockstep\" (deterministic simulation, the default) or \"realtime\" (against the wall clock)"));
                false
            }
        };

        // -- faults
        let mut faults = FaultPolicy::default();
        if let Some(f) = &raw.faults {
            if let Some(d) = f.dead_follower {
                faults.dead_follower = d;
            }
            if let Some(s) = f.silent_neighbour {
                faults.silent_neighbour = s;
            }
            if let Some(t) = &f.neighbour_timeout {
                faults.neighbour_timeout = self.positive(t, "faults.neighbour_timeout");
            }
            if let Some(t) = &f.command_timeout {
                faults.command_timeout = self.positive(t, "faults.command_timeout");
            }
            if faults.command_timeout <= faults.neighbour_timeout {
                let span = f
                    .command_timeout
                    .as_ref()
                    .or(f.neighbour_timeout.as_ref())
                    .map(|t| t.span())
                    .unwrap_or(0..0);
                self.err(
                    span,
                    format!(
                        "faults.command_timeout = {} s must be longer than faults.neighbour_timeout = {} s: the plant would take an agent that waits out a dead neighbour for a silent one; raise command_timeout (twice neighbour_timeout is a good choice)",
                        faults.command_timeout, faults.neighbour_timeout
                    ),
                );
            }
        }

        // -- observer (eq. 4)
        let (mut mu1, mut rho, mut seed) = (1.0, OddRatio { num: 5, den: 7 }, 0u64);
        if let Some(obs) = &raw.observer {
            let obs = obs.get_ref();
            if let Some(m) = &obs.mu1 {
                mu1 = self.positive(m, "observer.mu1");
            }
            if let Some(r) = &obs.rho {
                match parse_odd_ratio(r.get_ref()) {
                    Some(q)
                        if q.num % 2 == 1
                            && q.den % 2 == 1
                            && 2 * q.num > q.den
                            && q.num < q.den =>
                    {
                        rho = q
                    }
                    _ => self.err(
                        r.span(),
                        format!(
                            "observer.rho = {:?} must be a ratio of odd integers strictly between 1/2 and 1, written as a string such as \"5/7\" or \"3/5\"",
                            r.get_ref()
                        ),
                    ),
                }
            }
            if let Some(s) = &obs.seed {
                if *s.get_ref() < 0 {
                    self.err(s.span(), "observer.seed must be a non-negative integer");
                } else {
                    seed = *s.get_ref() as u64;
                }
            }
        }

        // -- bounds (Assumption 2)
        let leader = raw.leader.get_ref();
        let gamma = self.positive(&leader.input_bound, "leader.input_bound");
        let delta = self.positive(
            &raw.followers.get_ref().input_bound,
            "followers.input_bound",
        );
        if gamma.is_finite() && delta.is_finite() && gamma >= delta {
            self.violation(
                raw.followers.get_ref().input_bound.span(),
                format!("followers.input_bound (Delta = {delta}) must exceed leader.input_bound (gamma = {gamma}), or the followers cannot catch a leader at full input (Assumption 2): raise Delta or lower gamma"),
            );
        }

        // -- leader
        let vel_dim = match model {
            Model::DoubleIntegrator => dim,
            Model::SingleIntegrator => 0,
        };
        let lp = self.vector(&leader.p, dim, "leader.p");
        let lv = match (&leader.v, model) {
            (Some(v), Model::SingleIntegrator) => {
                self.err(
                    v.span(),
                    "leader.v is given but model = \"single-integrator\" has no velocity state: remove it",
                );
                vec![]
            }
            (v, _) => self.optional_vector(v, vel_dim, "leader.v"),
        };
        let input = match &leader.input {
            None => LeaderInput::Zero,
            Some(i) => self.leader_input(i, dim, gamma),
        };

        // -- followers
        let mut followers: Vec<Option<FollowerSpec>> = Vec::new();
        let n = raw.follower.len();
        if n == 0 {
            self.err(
                raw.followers.span(),
                "the swarm has no followers: add at least one [[follower]] table with id = 1",
            );
        }
        if n > 255 {
            self.err(
                raw.followers.span(),
                format!(
                    "{n} followers is more than the 255 the wire format addresses: split the swarm"
                ),
            );
            return None;
        }
        followers.resize(n, None);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut id_spans: Vec<Option<Range<usize>>> = vec![None; n + 1];
        // Draws happen in file order for every follower, so giving one follower a gamma0
        // does not change the draws of the others.
        for f in &raw.follower {
            let drawn: f64 = rng.gen_range(f64::EPSILON..1.0);
            let id_raw = *f.id.get_ref();
            if id_raw < 1 || id_raw as usize > n {
                self.err(
                    f.id.span(),
                    format!("follower id = {id_raw} is out of range: with {n} [[follower]] tables the ids must be exactly 1..={n}"),
                );
                continue;
            }
            let id = id_raw as usize;
            if followers[id - 1].is_some() {
                self.err(
                    f.id.span(),
                    format!("follower id = {id} appears twice: give each [[follower]] its own id in 1..={n}"),
                );
                continue;
            }
            id_spans[id] = Some(f.id.span());
            let p = self.vector(&f.p, dim, &format!("follower {id} p"));
            let v = match (&f.v, model) {
                (Some(v), Model::SingleIntegrator) => {
                    self.err(v.span(), format!("follower {id} v is given but model = \"single-integrator\" has no velocity state: remove it"));
                    vec![]
                }
                (v, _) => self.optional_vector(v, vel_dim, &format!("follower {id} v")),
            };
            let offset = self.optional_vector(&f.offset, dim, &format!("follower {id} offset"));
            let gamma0 = match &f.gamma0 {
                Some(g) if g.get_ref().is_finite() => *g.get_ref(),
                Some(g) => {
                    self.err(
                        g.span(),
                        format!("follower {id} gamma0 = {} must be finite", g.get_ref()),
                    );
                    0.0
                }
                None => drawn,
            };
            let alpha0 = match &f.alpha0 {
                Some(a) => self.positive(a, &format!("follower {id} alpha0")),
                None => 0.01,
            };
            followers[id - 1] = Some(FollowerSpec {
                id,
                p,
                v,
                offset,
                gamma0,
                alpha0,
            });
        }

        // -- edges
        let mut edges: Vec<Edge> = Vec::new();
        let mut edge_span: Vec<(Edge, Range<usize>)> = Vec::new();
        for line in &raw.graph.get_ref().edges {
            let Some(parsed) = parse_edge(line.get_ref()) else {
                self.err(
                    line.span(),
                    format!("edge {:?} is not understood: write \"j -> i\" (i receives j) or \"i -- j\" (both ways), with agent ids (0 = leader)", line.get_ref()),
                );
                continue;
            };
            let (a, b, both) = match parsed {
                EdgeLine::Directed(a, b) => (a, b, false),
                EdgeLine::Undirected(a, b) => (a, b, true),
            };
            let mut ok = true;
            for x in [a, b] {
                if x < 0 || x as usize > n {
                    self.err(
                        line.span(),
                        format!("edge {:?} names agent {x}, which does not exist: agents are 0 (leader) to {n}", line.get_ref()),
                    );
                    ok = false;
                }
            }
            if !ok {
                continue;
            }
            let (a, b) = (a as usize, b as usize);
            if a == b {
                self.err(
                    line.span(),
                    format!(
                        "edge {:?} is a self-loop: an agent does not receive itself; remove it",
                        line.get_ref()
                    ),
                );
                continue;
            }
            if b == 0 || (both && a == 0) {
                let other = if b == 0 { a } else { b };
                self.err(
                    line.span(),
                    format!("edge {:?} sends to the leader, which receives nothing (the leader is autonomous): write \"0 -> {other}\"", line.get_ref()),
                );
                continue;
            }
            let mut directed = vec![Edge { from: a, to: b }];
            if both {
                directed.push(Edge { from: b, to: a });
            }
            for e in directed {
                if let Some((_, first)) = edge_span.iter().find(|(x, _)| *x == e) {
                    let first = self.src.diag(first.clone(), "");
                    self.err(
                        line.span(),
                        format!("edge {:?} repeats {} -> {} already given on line {}: remove one of them", line.get_ref(), e.from, e.to, first.line),
                    );
                } else {
                    edges.push(e);
                    edge_span.push((e, line.span()));
                }
            }
        }
        let graph = Graph::new(n, edges);

        let followers: Vec<FollowerSpec> = followers.into_iter().flatten().collect();
        if followers.len() != n {
            return None;
        }

        // Assumptions 3 and 4: reachability.
        let unreachable = graph.unreachable_followers();
        let reachable: Vec<usize> = (1..=n).filter(|i| !unreachable.contains(i)).collect();
        for &i in &unreachable {
            let from = reachable.first().copied().unwrap_or(0);
            let op = if protocol == Protocol::Static && from != 0 {
                "--"
            } else {
                "->"
            };
            let span = id_spans[i].clone().unwrap_or(raw.graph.span());
            self.err(
                span,
                format!("follower {i} is not reachable from the leader (agent 0): add an edge into {i}, such as \"{from} {op} {i}\""),
            );
        }
        if protocol == Protocol::Static {
            for e in graph.one_way_follower_edges() {
                let span = edge_span
                    .iter()
                    .find(|(x, _)| *x == e)
                    .map_or(raw.graph.span(), |(_, s)| s.clone());
                self.violation(
                    span,
                    format!("edge \"{} -> {}\" is one-way between followers, but protocol = \"static\" needs undirected follower edges (Assumption 3): write \"{} -- {}\", or use protocol = \"adaptive\"", e.from, e.to, e.from, e.to),
                );
            }
        }

        // mu2 (Theorem 1)
        let mut mu2 = Mu2::Auto;
        match (&raw.static_section, protocol) {
            (Some(s), Protocol::Adaptive) => {
                self.err(
                    s.span(),
                    "section [static] applies to protocol = \"static\" only: remove it for the adaptive protocol, which needs no global mu2",
                );
            }
            (Some(s), Protocol::Static) => {
                if let Some(m) = &s.get_ref().mu2 {
                    match m.get_ref() {
                        RawMu2::Text(t) if t == "auto" => {}
                        RawMu2::Text(t) => self.err(
                            m.span(),
                            format!(
                                "static.mu2 = {t:?} is not understood: write \"auto\" or a number"
                            ),
                        ),
                        RawMu2::Number(x) => {
                            let x = *x;
                            if !(x.is_finite() && x > 0.0) {
                                self.err(m.span(), format!("static.mu2 = {x} must be a finite number greater than 0, or \"auto\""));
                            } else {
                                if let Some(min) = graph.mu2_auto() {
                                    if x < min {
                                        self.violation(
                                            m.span(),
                                            format!("static.mu2 = {x} is below 1 / (2 lambda_min(L1)) = {min:.6} (Theorem 1): use a number >= {min:.6}, or \"auto\""),
                                        );
                                    }
                                }
                                mu2 = Mu2::Value(x);
                            }
                        }
                    }
                }
            }
            _ => {}
        }

        if !self.errors.is_empty() {
            return None;
        }
        Some(Swarm {
            path: self.src.path.to_path_buf(),
            name,
            protocol,
            model,
            dim,
            epsilon,
            dt,
            duration,
            record_every,
            allow_violations: self.allow,
            realtime,
            faults,
            mu1,
            rho,
            seed,
            mu2,
            delta,
            leader: LeaderSpec {
                gamma,
                p: lp,
                v: lv,
                input,
            },
            followers,
            graph,
            warnings: Vec::new(),
        })
    }

    fn leader_input(&mut self, raw: &Spanned<RawInput>, dim: usize, gamma: f64) -> LeaderInput {
        let span = raw.span();
        let check_vec = |v: &mut Self, x: &[f64], what: &str| {
            if x.len() != dim {
                v.err(
                    span.clone(),
                    format!("leader.input.{what} has {} component(s) but dim = {dim}: give exactly {dim} numbers", x.len()),
                );
            } else if x.iter().any(|c| !c.is_finite()) {
                v.err(
                    span.clone(),
                    format!("leader.input.{what} must contain finite numbers only"),
                );
            }
        };
        let ball_warning = format!(
            "can leave the Euclidean ball of radius gamma = {gamma}; the proofs need |sat(u_0)|_2 <= gamma (SPEC.md, 'A gap in the paper's proofs') and the formation may lag"
        );
        match raw.get_ref() {
            RawInput::Zero {} => LeaderInput::Zero,
            RawInput::Sine {
                amplitude,
                omega,
                phase,
            } => {
                let phase = phase.clone().unwrap_or_else(|| vec![0.0; dim]);
                check_vec(self, amplitude, "amplitude");
                check_vec(self, omega, "omega");
                check_vec(self, &phase, "phase");
                let norm = amplitude.iter().map(|a| a * a).sum::<f64>().sqrt();
                if norm > gamma {
                    self.warn(
                        span.clone(),
                        format!("leader.input sine with |amplitude|_2 = {norm:.4} {ball_warning}: scale the amplitudes down"),
                    );
                }
                LeaderInput::Sine {
                    amplitude: amplitude.clone(),
                    omega: omega.clone(),
                    phase,
                }
            }
            RawInput::Zigzag {
                points,
                speed,
                accel,
            } => {
                if points.is_empty() {
                    self.err(
                        span.clone(),
                        "leader.input zigzag needs at least one point in points",
                    );
                }
                for p in points {
                    check_vec(self, p, "points[..]");
                }
                if !(speed.is_finite() && *speed > 0.0) {
                    self.err(
                        span.clone(),
                        format!(
                            "leader.input.speed = {speed} must be a finite number greater than 0"
                        ),
                    );
                }
                let accel = accel.unwrap_or(0.5 * gamma);
                if !(accel.is_finite() && accel > 0.0 && accel <= gamma) {
                    self.err(
                        span.clone(),
                        format!("leader.input.accel = {accel} must be in (0, gamma = {gamma}]: the leader's input is bounded by gamma"),
                    );
                }
                LeaderInput::Zigzag {
                    points: points.clone(),
                    speed: *speed,
                    accel,
                }
            }
            RawInput::Waypoints { points, speed } => {
                if points.is_empty() {
                    self.err(
                        span.clone(),
                        "leader.input waypoints needs at least one point in points",
                    );
                }
                for p in points {
                    check_vec(self, p, "points[..]");
                }
                if !(speed.is_finite() && *speed > 0.0) {
                    self.err(
                        span.clone(),
                        format!(
                            "leader.input.speed = {speed} must be a finite number greater than 0"
                        ),
                    );
                }
                LeaderInput::Waypoints {
                    points: points.clone(),
                    speed: *speed,
                }
            }
            RawInput::Csv { path } => {
                let base = self.src.path.parent().unwrap_or(Path::new("."));
                let full = base.join(path);
                match read_input_csv(&full, dim) {
                    Ok(rows) => {
                        if rows
                            .iter()
                            .any(|(_, u)| u.iter().map(|a| a * a).sum::<f64>().sqrt() > gamma)
                        {
                            self.warn(
                                span.clone(),
                                format!("leader.input csv {} {ball_warning}", full.display()),
                            );
                        }
                        LeaderInput::Csv { path: full, rows }
                    }
                    Err(msg) => {
                        self.err(span.clone(), format!("leader.input csv: {msg}"));
                        LeaderInput::Zero
                    }
                }
            }
        }
    }
}

/// Reads a leader-input table `t,u0,u1[,u2]` (a header line is allowed).
fn read_input_csv(path: &Path, dim: usize) -> Result<Vec<(f64, Vec<f64>)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        format!(
            "cannot read {}: {e}; give a path relative to the graph file",
            path.display()
        )
    })?;
    let mut rows: Vec<(f64, Vec<f64>)> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let nums: Result<Vec<f64>, _> = cells.iter().map(|c| c.parse::<f64>()).collect();
        let Ok(nums) = nums else {
            if rows.is_empty() && k == 0 {
                continue; // header
            }
            return Err(format!(
                "{}:{}: not a row of numbers: {line:?}",
                path.display(),
                k + 1
            ));
        };
        if nums.len() != dim + 1 || nums.iter().any(|x| !x.is_finite()) {
            return Err(format!(
                "{}:{}: expected {} finite numbers (t and {dim} input components), found {:?}",
                path.display(),
                k + 1,
                dim + 1,
                line
            ));
        }
        if let Some((t_last, _)) = rows.last() {
            if nums[0] <= *t_last {
                return Err(format!(
                    "{}:{}: t = {} does not increase: sort the rows by time",
                    path.display(),
                    k + 1,
                    nums[0]
                ));
            }
        }
        rows.push((nums[0], nums[1..].to_vec()));
    }
    if rows.is_empty() {
        return Err(format!("{}: no rows", path.display()));
    }
    Ok(rows)
}
