//! Live graph edits: the plant watches the graph file of a running swarm. A saved edit is
//! validated with the same checks as `topology check`; an invalid one is reported with its
//! `file:line:col` and changes nothing, a valid one becomes a new epoch that takes effect
//! at one announced tick for everyone, so no agent ever mixes two graphs in one tick.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use notify::{RecursiveMode, Watcher};
use serde::{Deserialize, Serialize};
use topology::{Edge, Swarm};
use wire::{EpochInfo, LeaderEpoch};

/// A graph epoch that took effect, as `summary.json` lists it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EpochRecord {
    /// epoch number (the initial graph is 0)
    pub epoch: u32,
    /// simulated time it took effect, s
    pub t: f64,
    /// the tick it took effect
    pub tick: u64,
    /// directed edges added, `[from, to]`
    pub edges_added: Vec<[usize; 2]>,
    /// directed edges removed
    pub edges_removed: Vec<[usize; 2]>,
    /// followers whose formation offset changed
    pub offsets_changed: Vec<usize>,
    /// true when the leader's input profile changed
    pub leader_input_changed: bool,
    /// mu2 in force from then on (static protocol)
    pub mu2: Option<f64>,
    /// every follower's offset `p_di` from then on, index = id - 1 (what the figures need
    /// to draw the errors of each epoch against its own formation)
    pub offsets: Vec<Vec<f64>>,
}

/// An edit that was refused, and why.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RejectedEdit {
    /// simulated time the edit was seen, s
    pub t: f64,
    /// the messages, `file:line:col: ...`
    pub error: String,
}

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

/// What an edit changes that only a restart can: each with where the new file says it.
fn restart_needed(old: &Swarm, next: &Swarm, text: &str) -> Vec<(usize, usize, String)> {
    let mut out = Vec::new();
    let mut push = |table: Option<&str>, key: &str, what: String| {
        let (l, c) = locate(text, table, key);
        out.push((l, c, what));
    };
    if next.n() != old.n() {
        push(
            Some("follower"),
            "id",
            format!("the number of followers ({} -> {})", old.n(), next.n()),
        );
    }
    if next.protocol != old.protocol {
        push(
            None,
            "protocol",
            format!("protocol ({} -> {})", old.protocol, next.protocol),
        );
    }
    if next.epsilon != old.epsilon {
        push(
            None,
            "epsilon",
            format!("epsilon ({} -> {})", old.epsilon, next.epsilon),
        );
    }
    if next.dim != old.dim {
        push(None, "dim", format!("dim ({} -> {})", old.dim, next.dim));
    }
    if next.model != old.model {
        push(
            None,
            "model",
            format!("model ({} -> {})", old.model, next.model),
        );
    }
    if next.name != old.name {
        push(
            None,
            "name",
            format!("name ({:?} -> {:?})", old.name, next.name),
        );
    }
    if next.dt != old.dt {
        push(None, "dt", format!("dt ({} -> {})", old.dt, next.dt));
    }
    if next.duration != old.duration {
        push(
            None,
            "duration",
            format!("duration ({} -> {})", old.duration, next.duration),
        );
    }
    if next.mode != old.mode {
        push(
            None,
            "mode",
            format!("mode ({} -> {})", old.mode, next.mode),
        );
    }
    if next.record_every != old.record_every {
        push(
            None,
            "record_every",
            format!(
                "record_every ({} -> {})",
                old.record_every, next.record_every
            ),
        );
    }
    if next.record != old.record {
        let names = |r: &[topology::Recording]| {
            let v: Vec<String> = r.iter().map(|x| x.to_string()).collect();
            format!("[{}]", v.join(", "))
        };
        push(
            None,
            "record",
            format!("record ({} -> {})", names(&old.record), names(&next.record)),
        );
    }
    if next.leader.gamma != old.leader.gamma {
        push(
            Some("leader"),
            "input_bound",
            format!(
                "leader.input_bound ({} -> {})",
                old.leader.gamma, next.leader.gamma
            ),
        );
    }
    if next.delta != old.delta {
        push(
            Some("followers"),
            "input_bound",
            format!("followers.input_bound ({} -> {})", old.delta, next.delta),
        );
    }
    if next.mu1 != old.mu1 || next.rho != old.rho {
        push(Some("observer"), "mu1", "[observer] mu1 or rho".into());
    }
    if next.faults != old.faults {
        push(Some("faults"), "", "[faults]".into());
    }
    if next.realtime != old.realtime {
        push(Some("realtime"), "parent_wait", "[realtime]".into());
    }
    // every agent would have to switch at one tick, and a study compares whole runs
    let (ol, nl) = (&old.laws, &next.laws);
    if nl.boundary_layer != ol.boundary_layer {
        push(
            Some("laws"),
            "boundary_layer",
            "[laws] boundary_layer".into(),
        );
    }
    if nl.control_ticks != ol.control_ticks {
        push(
            Some("laws"),
            "control_period",
            "[laws] control_period".into(),
        );
    }
    let (od, nd) = (&old.disturbance, &next.disturbance);
    if nd.link_delay != od.link_delay {
        push(
            Some("disturbance"),
            "link_delay",
            "[disturbance] link_delay".into(),
        );
    }
    if nd.position_noise != od.position_noise || nd.seed != od.seed {
        push(
            Some("disturbance"),
            "position_noise",
            "[disturbance] position_noise or seed".into(),
        );
    }
    if next.hosts != old.hosts {
        push(
            Some("host"),
            "name",
            "where the processes run ([[host]], [plant] host, the members' host)".into(),
        );
    } else if let Some(d) = &next.hosts {
        // the bridges relay the edges the swarm started with
        for j in 0..=next.n().min(old.n()) {
            let before = old.graph.children(j);
            for c in next.graph.children(j) {
                if !before.contains(&c) && wire::remote::crosses(d, j, c) {
                    push(
                        Some("graph"),
                        "edges",
                        format!(
                            "a new edge {j} -> {c} between hosts {} and {} (the bridges relay the edges between hosts the swarm started with)",
                            d.hosts[d.agents[j]].name,
                            d.hosts[d.agents[c]].name
                        ),
                    );
                }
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
