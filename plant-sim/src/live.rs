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
        let t = k as f64 * self.current.dt;
        let Ok(text) = std::fs::read_to_string(&self.path) else {
            // a rename in progress; the next event brings the file back
            return None;
        };
        if text == self.last_text {
            return None;
        }
        self.last_text = text.clone();
        let next = match Swarm::parse(&text, &self.path) {
            Ok(s) => s,
            Err(e) => {
                self.reject(t, e.to_string());
                return None;
            }
        };
        let old = &self.current;
        let mut restart = Vec::new();
        if next.n() != old.n() {
            restart.push(format!(
                "the number of followers ({} -> {})",
                old.n(),
                next.n()
            ));
        }
        if next.protocol != old.protocol {
            restart.push(format!("protocol ({} -> {})", old.protocol, next.protocol));
        }
        if next.epsilon != old.epsilon {
            restart.push(format!("epsilon ({} -> {})", old.epsilon, next.epsilon));
        }
        if next.dim != old.dim {
            restart.push(format!("dim ({} -> {})", old.dim, next.dim));
        }
        if next.model != old.model {
            restart.push(format!("model ({} -> {})", old.model, next.model));
        }
        if next.name != old.name {
            restart.push(format!("name ({:?} -> {:?})", old.name, next.name));
        }
        if next.dt != old.dt || next.duration != old.duration || next.mode != old.mode {
            restart.push("dt, duration or mode".to_string());
        }
        if next.delta != old.delta || next.leader.gamma != old.leader.gamma {
            restart.push("the input bounds".to_string());
        }
        if next.faults != old.faults {
            restart.push("[faults]".to_string());
        }
        if next.realtime != old.realtime {
            restart.push("[realtime]".to_string());
        }
        if !restart.is_empty() {
            self.reject(
                t,
                format!(
                    "{}: {} cannot change while the swarm runs: restart the swarm for that (edges, offsets, the leader's input and mu2 can change live)",
                    self.path.display(),
                    restart.join(", ")
                ),
            );
            return None;
        }
        let tick = k + lead;
        let epoch = self.epoch + 1;
        tracing::info!(epoch, tick, "valid graph edit, announced for tick {tick}");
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

fn diff(old: &Swarm, new: &Swarm, epoch: u32, tick: u64) -> EpochRecord {
    let pairs = |g: &[Edge]| g.iter().map(|e| [e.from, e.to]).collect::<Vec<_>>();
    let (o, n) = (pairs(old.graph.edges()), pairs(new.graph.edges()));
    EpochRecord {
        epoch,
        t: tick as f64 * new.dt,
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
    }
}
