//! Live graph edits: the plant watches the graph file of a running swarm. A saved edit is
//! validated with the same checks as `topology check`; an invalid one is reported with its
//! `file:line:col` and changes nothing, a valid one becomes a new epoch that takes effect
//! at one announced tick for everyone, so no agent ever mixes two graphs in one tick.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use notify::{RecursiveMode, Watcher};
use topology::{Edge, Swarm};
use wire::{EpochInfo, LeaderEpoch};

use crate::summary::{EpochRecord, RejectedEdit};

/// Quiet time after the last file event before the file is read: editors write in
/// several steps (truncate, write, rename) and a half-written file is no edit.
const SETTLE: Duration = Duration::from_millis(150);

/// What a poll of the graph file changed.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    /// nothing
    None,
    /// a valid edit became an epoch, announced for a later tick; `leader` is the leader's
    /// new input when the edit changed it (to be handed to the leader now)
    Announced {
        /// the leader's part, if the edit changed its input
        leader: Option<LeaderEpoch>,
    },
    /// an announced epoch took effect at this tick: `current` is the new graph
    Switched,
}

/// The plant's view of the graph file while a swarm runs.
pub struct LiveGraph {
    path: PathBuf,
    /// the graph in force
    pub current: Swarm,
    announced: Option<(Swarm, u32, u64)>,
    epoch: u32,
    last_text: String,
    events: Option<Receiver<()>>,
    last_event: Option<Instant>,
    /// an invalid text seen once, judged when a second look finds it unchanged
    suspect: Option<String>,
    /// the file is gone (reported once)
    missing: bool,
    _watcher: Option<notify::RecommendedWatcher>,
    /// epochs that took effect
    pub epochs: Vec<EpochRecord>,
    /// edits refused
    pub rejected: Vec<RejectedEdit>,
    /// every agent's part of the newest epoch, computed once per epoch, not per tick
    infos: Vec<EpochInfo>,
}

fn infos_of(swarm: &Swarm, epoch: u32, tick: u64) -> Vec<EpochInfo> {
    (0..=swarm.n())
        .map(|i| EpochInfo::for_agent(swarm, i, epoch, tick))
        .collect()
}

impl LiveGraph {
    /// Starts watching `swarm`'s file (its folder, so that saving by rename is seen). When
    /// watching is impossible the swarm runs on, without live edits, and says so.
    pub fn watch(swarm: &Swarm) -> Self {
        let path = swarm.path.clone();
        let last_text = std::fs::read_to_string(&path).unwrap_or_default();
        let (tx, rx) = channel();
        let name = path.file_name().map(|n| n.to_os_string());
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let watcher = notify::recommended_watcher(move |res: notify::Result<notify::Event>| {
            if let Ok(ev) = res {
                if ev
                    .paths
                    .iter()
                    .any(|p| p.file_name().map(|n| n.to_os_string()) == name)
                {
                    let _ = tx.send(());
                }
            }
        })
        .and_then(|mut w| w.watch(&dir, RecursiveMode::NonRecursive).map(|()| w));
        let (events, watcher) = match watcher {
            Ok(w) => (Some(rx), Some(w)),
            Err(e) => {
                tracing::warn!("not watching {} for live edits: {e}", path.display());
                (None, None)
            }
        };
        Self {
            path,
            current: swarm.clone(),
            announced: None,
            epoch: 0,
            last_text,
            events,
            last_event: None,
            suspect: None,
            missing: false,
            _watcher: watcher,
            epochs: Vec::new(),
            rejected: Vec::new(),
            infos: infos_of(swarm, 0, 0),
        }
    }

    /// Every agent's part of the newest epoch (announced or in force), index = agent id.
    pub fn infos(&self) -> &[EpochInfo] {
        &self.infos
    }

    /// The epoch in force.
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// Called at the start of tick `k`. Reads a settled edit (announcing it for tick
    /// `k + lead`), and switches to an announced epoch whose tick has come.
    pub fn poll(&mut self, k: u64, lead: u64) -> Change {
        if let Some(rx) = &self.events {
            while rx.try_recv().is_ok() {
                self.last_event = Some(Instant::now());
            }
        }
        if self
            .last_event
            .is_some_and(|t| t.elapsed() >= SETTLE && self.announced.is_none())
        {
            self.last_event = None;
            if let Some(leader) = self.read_edit(k, lead) {
                return Change::Announced { leader };
            }
        }
        if self
            .announced
            .as_ref()
            .is_some_and(|(_, _, tick)| *tick <= k)
        {
            let (next, epoch, tick) = self.announced.take().expect("checked");
            self.epochs.push(diff(&self.current, &next, epoch, tick));
            tracing::info!(epoch, tick, "graph epoch {epoch} in force from tick {tick}");
            eprintln!(
                "plant-sim: graph epoch {epoch} in force from t = {:.3} s",
                tick as f64 * next.dt
            );
            self.current = next;
            self.epoch = epoch;
            return Change::Switched;
        }
        Change::None
    }

    fn reject(&mut self, t: f64, error: String) {
        tracing::error!("rejected graph edit: {error}");
        eprintln!("plant-sim: rejected graph edit, the swarm runs on unchanged:\n{error}");
        self.rejected.push(RejectedEdit { t, error });
    }

    /// Reads and checks an edit; `Some` when it became an epoch, with the leader's new
    /// input if it changed.
    fn read_edit(&mut self, k: u64, lead: u64) -> Option<Option<LeaderEpoch>> {
        let t = self.current.time_of(k);
        let text = match std::fs::read_to_string(&self.path) {
            Ok(text) => {
                if self.missing {
                    self.missing = false;
                    tracing::info!("{} is back", self.path.display());
                }
                text
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                // a save by rename in progress brings it back with its next event; still
                // gone after the file settled, it was deleted
                if !self.missing {
                    self.missing = true;
                    let msg = format!(
                        "{} was removed: the swarm flies on, on its last graph (epoch {}); save the file again to edit it",
                        self.path.display(),
                        self.epoch
                    );
                    tracing::warn!("{msg}");
                    eprintln!("plant-sim: {msg}");
                }
                return None;
            }
            Err(e) => {
                tracing::warn!("cannot read {}: {e}", self.path.display());
                return None;
            }
        };
        if text == self.last_text {
            return None;
        }
        let next = match Swarm::parse(&text, &self.path) {
            Ok(s) => s,
            Err(e) => {
                // an editor that truncates and then writes shows a half-written file for
                // a moment: judge it only when a second look, a settle later, finds the
                // same text
                if self.suspect.as_deref() != Some(text.as_str()) {
                    self.suspect = Some(text);
                    self.last_event = Some(Instant::now());
                    return None;
                }
                self.suspect = None;
                self.last_text = text;
                self.reject(t, e.to_string());
                return None;
            }
        };
        self.suspect = None;
        self.last_text = text.clone();
        let old = &self.current;
        let restart = restart_needed(old, &next, &text);
        if let Some((line, col, _)) = restart.first() {
            let all: Vec<&str> = restart.iter().map(|r| r.2.as_str()).collect();
            self.reject(
                t,
                format!(
                    "{}:{line}:{col}: {} cannot change while the swarm runs: restart the swarm for that (edges, offsets, the leader's input and mu2 can change live)",
                    self.path.display(),
                    all.join(", ")
                ),
            );
            return None;
        }
        let record = diff(old, &next, self.epoch + 1, k + lead);
        if record.edges_added.is_empty()
            && record.edges_removed.is_empty()
            && record.offsets_changed.is_empty()
            && !record.leader_input_changed
            && next.mu2_value() == old.mu2_value()
        {
            // saved without a change the swarm flies by (only whitespace, comments, or the
            // initial states, which matter at t = 0 alone): no epoch
            tracing::info!(
                "{} saved without a change to the graph, the offsets, the leader's input or mu2: nothing to do",
                self.path.display()
            );
            return None;
        }
        let tick = k + lead;
        let epoch = self.epoch + 1;
        tracing::info!(epoch, tick, "valid graph edit, announced for tick {tick}");
        eprintln!(
            "plant-sim: graph edit accepted as epoch {epoch}, in force from t = {:.3} s: {}",
            tick as f64 * next.dt,
            describe_epoch(&record)
        );
        let leader = (next.leader.input != old.leader.input).then(|| LeaderEpoch {
            epoch,
            tick,
            input: next.leader.input.clone(),
        });
        self.infos = infos_of(&next, epoch, tick);
        self.announced = Some((next, epoch, tick));
        Some(leader)
    }
}

/// What an epoch changed, in a line for the console.
pub fn describe_epoch(e: &EpochRecord) -> String {
    let edges = |v: &[[usize; 2]]| {
        v.iter()
            .map(|[a, b]| format!("{a} -> {b}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut parts = Vec::new();
    if !e.edges_added.is_empty() {
        parts.push(format!("edges added {}", edges(&e.edges_added)));
    }
    if !e.edges_removed.is_empty() {
        parts.push(format!("edges removed {}", edges(&e.edges_removed)));
    }
    if !e.offsets_changed.is_empty() {
        parts.push(format!("new offsets of followers {:?}", e.offsets_changed));
    }
    if e.leader_input_changed {
        parts.push("a new leader input".into());
    }
    if let Some(m) = e.mu2 {
        parts.push(format!("mu2 {m:.4}"));
    }
    parts.join("; ")
}

/// Where `key` of `table` (None: the top level) is written in `text`: 1-based line and
/// column, or the table's header when the key is not there, or 1:1.
fn locate(text: &str, table: Option<&str>, key: &str) -> (usize, usize) {
    let mut current: Option<String> = None;
    let mut header = None;
    for (n, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let col = line.len() - trimmed.len() + 1;
        if trimmed.starts_with('[') {
            current = Some(
                trimmed
                    .trim_matches(|c| c == '[' || c == ']' || c == ' ')
                    .to_string(),
            );
            if current.as_deref() == table && header.is_none() {
                header = Some((n + 1, col));
            }
            continue;
        }
        let here = current.as_deref() == table;
        let is_key = trimmed
            .strip_prefix(key)
            .is_some_and(|rest| rest.trim_start().starts_with('='));
        if here && is_key {
            return (n + 1, col);
        }
    }
    header.unwrap_or((1, 1))
}

/// One setting that only a restart can change: where the file writes it, and what an
/// edit changed of it, in the words of the refusal.
struct Fixed {
    /// its table, None for the top level
    table: Option<&'static str>,
    /// its key (the refusal points at the table's header when the key is not written)
    key: &'static str,
    /// what changed from the old swarm to the new, as the refusal names it; None when
    /// nothing did
    changed: fn(&Swarm, &Swarm) -> Option<String>,
}

/// `what (old -> new)` when the two differ.
fn from_to<T: PartialEq + std::fmt::Display>(what: &str, old: T, new: T) -> Option<String> {
    (old != new).then(|| format!("{what} ({old} -> {new})"))
}

/// `what` when `differ`.
fn named(differ: bool, what: &str) -> Option<String> {
    differ.then(|| what.to_string())
}

/// `[a, b]` of a `record = [...]` list.
fn recordings(r: &[topology::Recording]) -> String {
    let v: Vec<String> = r.iter().map(|x| x.to_string()).collect();
    format!("[{}]", v.join(", "))
}

/// Every setting an edit may not change while the swarm runs, one row each, in the order
/// a refusal lists them (it points at the first one's line). The edges, the offsets, the
/// leader's input and mu2 are not here: they change live, as a new epoch. The laws and
/// the disturbance are here because every agent would have to switch at one tick, and a
/// study compares whole runs.
const FIXED: &[Fixed] = &[
    Fixed {
        table: Some("follower"),
        key: "id",
        changed: |o, n| from_to("the number of followers", o.n(), n.n()),
    },
    Fixed {
        table: None,
        key: "protocol",
        changed: |o, n| from_to("protocol", &o.protocol, &n.protocol),
    },
    Fixed {
        table: None,
        key: "epsilon",
        changed: |o, n| from_to("epsilon", o.epsilon, n.epsilon),
    },
    Fixed {
        table: None,
        key: "dim",
        changed: |o, n| from_to("dim", o.dim, n.dim),
    },
    Fixed {
        table: None,
        key: "model",
        changed: |o, n| from_to("model", &o.model, &n.model),
    },
    Fixed {
        table: None,
        key: "name",
        changed: |o, n| (o.name != n.name).then(|| format!("name ({:?} -> {:?})", o.name, n.name)),
    },
    Fixed {
        table: None,
        key: "dt",
        changed: |o, n| from_to("dt", o.dt, n.dt),
    },
    Fixed {
        table: None,
        key: "duration",
        changed: |o, n| from_to("duration", o.duration, n.duration),
    },
    Fixed {
        table: None,
        key: "mode",
        changed: |o, n| from_to("mode", &o.mode, &n.mode),
    },
    Fixed {
        table: None,
        key: "record_every",
        changed: |o, n| from_to("record_every", o.record_every, n.record_every),
    },
    Fixed {
        table: None,
        key: "record",
        changed: |o, n| {
            (o.record != n.record).then(|| {
                format!(
                    "record ({} -> {})",
                    recordings(&o.record),
                    recordings(&n.record)
                )
            })
        },
    },
    Fixed {
        table: Some("leader"),
        key: "input_bound",
        changed: |o, n| from_to("leader.input_bound", o.leader.gamma, n.leader.gamma),
    },
    Fixed {
        table: Some("followers"),
        key: "input_bound",
        changed: |o, n| from_to("followers.input_bound", o.delta, n.delta),
    },
    Fixed {
        table: Some("observer"),
        key: "mu1",
        changed: |o, n| named(o.mu1 != n.mu1 || o.rho != n.rho, "[observer] mu1 or rho"),
    },
    Fixed {
        table: Some("vehicle"),
        key: "",
        changed: |o, n| named(o.vehicle != n.vehicle, "[vehicle]"),
    },
    // which vehicle flies which agent, and the fence, are fixed while they fly: a vehicle
    // is never handed to another agent or given a new box mid-flight
    Fixed {
        table: Some("mavlink"),
        key: "",
        changed: |o, n| named(o.mavlink != n.mavlink, "[mavlink] or an agent's vehicle"),
    },
    Fixed {
        table: Some("crazyflie"),
        key: "",
        changed: |o, n| {
            named(
                o.crazyflie != n.crazyflie,
                "[crazyflie] or an agent's vehicle",
            )
        },
    },
    Fixed {
        table: Some("faults"),
        key: "",
        changed: |o, n| named(o.faults != n.faults, "[faults]"),
    },
    // a formation on a schedule moves by it: a live edit of its changes, or of an
    // offset the schedule starts from, would leave the agents' frames and the record's
    // apart
    Fixed {
        table: Some("formation"),
        key: "",
        changed: |o, n| {
            let changes = |s: &Swarm| {
                s.followers
                    .iter()
                    .map(|f| f.changes.clone())
                    .collect::<Vec<_>>()
            };
            let moving = o.followers.iter().any(|f| !f.changes.is_empty());
            let offsets = |s: &Swarm| {
                s.followers
                    .iter()
                    .map(|f| f.offset.clone())
                    .collect::<Vec<_>>()
            };
            named(
                changes(o) != changes(n) || (moving && offsets(o) != offsets(n)),
                "[[formation]], or an offset of a file with [[formation]] changes",
            )
        },
    },
    // every member blends a live edit's offsets over the one transition it started with
    Fixed {
        table: Some("live"),
        key: "",
        changed: |o, n| named(o.live != n.live, "[live]"),
    },
    // the conflicts of a run are counted against one radius
    Fixed {
        table: Some("safety"),
        key: "",
        changed: |o, n| named(o.safety != n.safety, "[safety]"),
    },
    Fixed {
        table: Some("realtime"),
        key: "parent_wait",
        changed: |o, n| named(o.realtime != n.realtime, "[realtime]"),
    },
    Fixed {
        table: Some("laws"),
        key: "boundary_layer",
        changed: |o, n| {
            named(
                o.laws.boundary_layer != n.laws.boundary_layer,
                "[laws] boundary_layer",
            )
        },
    },
    Fixed {
        table: Some("laws"),
        key: "control_period",
        changed: |o, n| {
            named(
                o.laws.control_ticks != n.laws.control_ticks,
                "[laws] control_period",
            )
        },
    },
    Fixed {
        table: Some("disturbance"),
        key: "link_delay",
        changed: |o, n| {
            named(
                o.disturbance.link_delay != n.disturbance.link_delay,
                "[disturbance] link_delay",
            )
        },
    },
    Fixed {
        table: Some("disturbance"),
        key: "position_noise",
        changed: |o, n| {
            let (od, nd) = (&o.disturbance, &n.disturbance);
            named(
                od.position_noise != nd.position_noise || od.seed != nd.seed,
                "[disturbance] position_noise or seed",
            )
        },
    },
    Fixed {
        table: Some("host"),
        key: "name",
        changed: |o, n| {
            named(
                o.hosts != n.hosts,
                "where the processes run ([[host]], [plant] host, the members' host)",
            )
        },
    },
];

/// What an edit changes that only a restart can: each with where the new file says it.
/// The rows of [`FIXED`], then, on unchanged hosts, each new edge between two of them.
fn restart_needed(old: &Swarm, next: &Swarm, text: &str) -> Vec<(usize, usize, String)> {
    let at = |table: Option<&str>, key: &str, what: String| {
        let (l, c) = locate(text, table, key);
        (l, c, what)
    };
    let mut out: Vec<_> = FIXED
        .iter()
        .filter_map(|f| (f.changed)(old, next).map(|what| at(f.table, f.key, what)))
        .collect();
    if next.hosts == old.hosts {
        if let Some(d) = &next.hosts {
            out.extend(
                edges_across_hosts_added(old, next, d)
                    .into_iter()
                    .map(|what| at(Some("graph"), "edges", what)),
            );
        }
    }
    out
}

/// The edges between two hosts that `next` has and `old` had not, as a refusal names
/// them: the bridges relay the edges between hosts the swarm started with.
fn edges_across_hosts_added(old: &Swarm, next: &Swarm, d: &topology::Deployment) -> Vec<String> {
    let mut out = Vec::new();
    for j in 0..=next.n().min(old.n()) {
        let before = old.graph.children(j);
        for c in next.graph.children(j) {
            if !before.contains(&c) && wire::remote::crosses(d, j, c) {
                out.push(format!(
                    "a new edge {j} -> {c} between hosts {} and {} (the bridges relay the edges between hosts the swarm started with)",
                    d.hosts[d.agents[j]].name,
                    d.hosts[d.agents[c]].name
                ));
            }
        }
    }
    out
}

fn diff(old: &Swarm, new: &Swarm, epoch: u32, tick: u64) -> EpochRecord {
    let pairs = |g: &[Edge]| g.iter().map(|e| [e.from, e.to]).collect::<Vec<_>>();
    let (o, n) = (pairs(old.graph.edges()), pairs(new.graph.edges()));
    EpochRecord {
        epoch,
        t: new.time_of(tick),
        tick,
        edges_added: n.iter().filter(|e| !o.contains(e)).copied().collect(),
        edges_removed: o.iter().filter(|e| !n.contains(e)).copied().collect(),
        offsets_changed: old
            .followers
            .iter()
            .zip(&new.followers)
            .filter(|(a, b)| a.offset != b.offset)
            .map(|(a, _)| a.id)
            .collect(),
        leader_input_changed: old.leader.input != new.leader.input,
        mu2: new.mu2_value(),
        offsets: new.followers.iter().map(|f| f.offset.clone()).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A watched copy of the paper's adaptive case in a folder of its own.
    fn watched(tag: &str) -> (PathBuf, String, LiveGraph) {
        let dir = std::env::temp_dir().join(format!("live-test-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../graphs/paper-adaptive.toml"
        ))
        .unwrap();
        let path = dir.join("g.toml");
        std::fs::write(&path, &text).unwrap();
        let swarm = Swarm::load(&path).unwrap();
        (path, text, LiveGraph::watch(&swarm))
    }

    #[test]
    fn a_save_without_a_change_to_what_flies_is_no_epoch() {
        let (path, text, mut live) = watched("same");
        std::fs::write(&path, &text).unwrap();
        assert_eq!(live.read_edit(10, 2), None, "the same text");
        std::fs::write(&path, format!("# a comment\n{text}\n\n")).unwrap();
        assert_eq!(
            live.read_edit(11, 2),
            None,
            "only a comment and blank lines"
        );
        let moved = text.replace("p = [-1.8, 3.5]", "p = [-1.7, 3.5]");
        std::fs::write(&path, moved).unwrap();
        assert_eq!(
            live.read_edit(12, 2),
            None,
            "an initial state matters at t = 0 only"
        );
        assert!(live.rejected.is_empty() && live.announced.is_none());
        // a real change is an epoch
        let cut = text.replace(r#""2 -> 3""#, r#""0 -> 3""#);
        std::fs::write(&path, cut).unwrap();
        assert_eq!(live.read_edit(13, 2), Some(None));
        assert_eq!(live.announced.as_ref().map(|a| (a.1, a.2)), Some((1, 15)));
    }

    #[test]
    fn a_half_written_file_is_judged_only_when_it_stays_so() {
        let (path, text, mut live) = watched("half");
        std::fs::write(&path, "").unwrap();
        assert_eq!(live.read_edit(10, 2), None);
        assert!(
            live.rejected.is_empty(),
            "a truncated file is given a second look"
        );
        std::fs::write(&path, text.replace(r#""2 -> 3""#, r#""0 -> 3""#)).unwrap();
        assert_eq!(
            live.read_edit(11, 2),
            Some(None),
            "the written file is the edit"
        );
        // an invalid file that stays so is refused, with its line
        let broken = text.replace("dim = 2", "dim = 7");
        std::fs::write(&path, &broken).unwrap();
        live.announced = None;
        assert_eq!(live.read_edit(20, 2), None);
        assert!(live.rejected.is_empty());
        assert_eq!(live.read_edit(21, 2), None);
        assert_eq!(live.rejected.len(), 1);
        assert!(live.rejected[0]
            .error
            .contains(":6:7: dim = 7 is not supported"));
    }

    #[test]
    fn a_change_that_needs_a_restart_is_refused_at_its_line() {
        let (path, text, mut live) = watched("restart");
        let e = text.replace("epsilon = 0.01", "epsilon = 0.02");
        std::fs::write(&path, e).unwrap();
        assert_eq!(live.read_edit(10, 2), None);
        let err = &live.rejected[0].error;
        assert!(
            err.starts_with(&format!(
                "{}:7:1: epsilon (0.01 -> 0.02) cannot change",
                path.display()
            )),
            "{err}"
        );
        let d = text.replace("input_bound = 3.0", "input_bound = 4.0");
        std::fs::write(&path, d).unwrap();
        assert_eq!(live.read_edit(11, 2), None);
        assert!(
            live.rejected[1]
                .error
                .contains(":24:1: followers.input_bound (3 -> 4)"),
            "{}",
            live.rejected[1].error
        );
    }

    #[test]
    fn each_setting_fixed_for_the_run_is_refused_at_its_own_line() {
        let (path, text, mut live) = watched("fixed");
        assert!(
            FIXED
                .iter()
                .all(|f| (f.changed)(&live.current, &live.current).is_none()),
            "no row sees a change in the same swarm"
        );
        let edits = [
            (
                "dt = 0.001",
                "dt = 0.002",
                ":8:1: dt (0.001 -> 0.002) cannot change",
            ),
            (
                "duration = 60.0",
                "duration = 30.0",
                ":9:1: duration (60 -> 30) ",
            ),
            (
                r#"name = "paper-adaptive""#,
                r#"name = "renamed""#,
                r#":3:1: name ("paper-adaptive" -> "renamed") "#,
            ),
            (
                "mu1 = 1.0",
                "mu1 = 2.0",
                ":13:1: [observer] mu1 or rho cannot",
            ),
        ];
        for (i, (from, to, expect)) in edits.iter().enumerate() {
            assert!(text.contains(from), "{from}");
            std::fs::write(&path, text.replace(from, to)).unwrap();
            assert_eq!(live.read_edit(10 + i as u64, 2), None);
            let err = &live.rejected[i].error;
            assert!(err.contains(expect), "{err}");
        }
        // two at once: both named, in the table's order, at the first one's line
        let both = text
            .replace("dt = 0.001", "dt = 0.002")
            .replace("epsilon = 0.01", "epsilon = 0.02");
        std::fs::write(&path, both).unwrap();
        assert_eq!(live.read_edit(20, 2), None);
        let err = &live.rejected[edits.len()].error;
        assert!(
            err.contains(":7:1: epsilon (0.01 -> 0.02), dt (0.001 -> 0.002) cannot change"),
            "{err}"
        );
        assert!(live.announced.is_none());
    }

    /// A file with `[[formation]]` moves by its schedule: an edit of a change, or of an
    /// offset the schedule starts from, is refused at the change's header; the same
    /// offset edit in a file without changes is an epoch.
    #[test]
    fn a_scheduled_formation_refuses_edits_of_its_changes_and_offsets() {
        let change = "\n[[formation]]\nat = 20.0\nduration = 4.0\noffsets = { 1 = [1.0, 0.0] }\n";
        let (path, text, _) = watched("formation");
        let with = format!("{text}{change}");
        std::fs::write(&path, &with).unwrap();
        let mut live = LiveGraph::watch(&Swarm::load(&path).unwrap());
        for (i, edited) in [
            with.replace("at = 20.0", "at = 25.0"),
            with.replace(
                "id = 1\np = [-1.8, 3.5]",
                "id = 1\np = [-1.8, 3.5]\noffset = [0.2, 0.0]",
            ),
        ]
        .iter()
        .enumerate()
        {
            assert_ne!(edited, &with);
            std::fs::write(&path, edited).unwrap();
            assert_eq!(live.read_edit(10 + i as u64, 2), None);
            let err = &live.rejected[i].error;
            assert!(
                err.contains(
                    "[[formation]], or an offset of a file with [[formation]] changes cannot"
                ),
                "{err}"
            );
        }
        // without [[formation]], an offset edit flies
        let (path, text, mut live) = watched("formation-none");
        let edited = text.replace(
            "id = 1\np = [-1.8, 3.5]",
            "id = 1\np = [-1.8, 3.5]\noffset = [0.2, 0.0]",
        );
        assert_ne!(edited, text);
        std::fs::write(&path, edited).unwrap();
        assert!(live.read_edit(10, 2).is_some(), "{:?}", live.rejected);
    }

    #[test]
    fn a_removed_file_leaves_the_swarm_on_its_graph() {
        let (path, text, mut live) = watched("gone");
        std::fs::remove_file(&path).unwrap();
        assert_eq!(live.read_edit(10, 2), None);
        assert!(live.missing && live.rejected.is_empty());
        std::fs::write(&path, text).unwrap();
        assert_eq!(live.read_edit(11, 2), None);
        assert!(!live.missing);
    }
}
