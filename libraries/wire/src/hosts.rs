//! What one host's bridge knows of the other hosts of a swarm, and what it does about
//! each thing it hears from them: the decisions of `swarm-bridge`, without Zenoh.
//!
//! A bridge hears four things from the other hosts, each handed to [`OtherHosts`] as a
//! plain value: a bridge's hello ([`OtherHosts::hello`]), its status
//! ([`OtherHosts::status`]), its liveliness token coming or going
//! ([`OtherHosts::liveliness`]), and a relayed message ([`OtherHosts::data`]). For each,
//! [`OtherHosts`] decides: a host accepted or refused (with the reason), a host lost or
//! back, what to write into this host's latch ([`LatchWrite`]), whether a message is
//! relayed or dropped as early. The bridge process only carries those decisions out on
//! Zenoh and iceoryx2. [`RunOver`] decides when the bridge's own run is over, and
//! [`dialled`] which hosts a bridge connects to.
//!
//! Why here and not in the bridge crate: these are the rules the repairs of a cut link
//! kept changing (a host back must say hello again, messages before a hello are early,
//! a plant that ended stays ended), so they are tested case by case, and `wire`'s unit
//! tests build without Zenoh, whereas a test target in the bridge crate would be one
//! more binary linked against Zenoh's tree (tokio, rustls). They also sit next to the
//! contract they implement, [`crate::remote`].

use std::collections::HashMap;
use std::time::{Duration, Instant};

use topology::{Deployment, Swarm};

use crate::link::PeerView;
use crate::remote::{self, Hello, HelloError, Route};

/// The endpoints host `h` connects to: those of the hosts declared before it in the graph
/// file (the others connect to it), so that each pair of hosts has one link. With both
/// sides dialling, a pair had two links in one Zenoh transport, which raced after a cut
/// link came back (see `docs/multi-host.md "A lost host"`).
pub fn dialled(hosts: &Deployment, h: usize) -> Vec<&String> {
    hosts.hosts[..h]
        .iter()
        .flat_map(|o| o.endpoints.iter())
        .collect()
}

/// The host name in a key expression `formation/<swarm>/bridge/<host>[/...]` (a hello,
/// a status, a liveliness token), or None for another key.
pub fn host_in(key: &str, swarm: &str) -> Option<String> {
    let rest = key.strip_prefix(&format!("formation/{swarm}/bridge/"))?;
    Some(rest.split('/').next()?.to_string())
}

/// One write into this host's latch, which its processes read to know what runs
/// elsewhere (`link_iceoryx2::latch`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatchWrite {
    /// What is known of a remote process: member `0..=n`, the plant `n + 1`.
    Peer(usize, PeerView),
    /// Whether host `x` is reachable, for the plant's record (`host_lost`, `host_back`).
    Host(usize, PeerView),
}

/// What to do about a hello.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HelloVerdict {
    /// The host is not one of the graph file's: nothing changes (worth a warning).
    Stranger,
    /// This host's own hello, echoed back: nothing to do.
    Own,
    /// Same build, same graph file: the host's messages are relayed from now on.
    Accepted {
        /// it was not accepted before (at start-up, or back after a loss): worth a line
        /// in the log, which the repeated hellos of an accepted host are not
        first: bool,
    },
    /// Another build or another graph file: nothing from or about the host is relayed.
    Refused {
        /// why, naming both hosts
        why: HelloError,
        /// the reason differs from the last one given for that host: worth reporting,
        /// which a hello repeated every status period is not
        new: bool,
    },
}

/// What to do about a host's liveliness token coming or going.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Liveliness {
    /// Nothing changes (this host, a stranger, or what was already known).
    Unchanged,
    /// The host's session is up: it still has to say hello before anything is relayed.
    Connected,
    /// The host's session is gone (a cut link, a dead bridge): these writes tell this
    /// host's processes, and the host must say hello again when it comes back.
    Lost(Vec<LatchWrite>),
}

/// What to do with a message relayed from another host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Data {
    /// Hand it to this host's shared memory.
    Import,
    /// Drop it, counted as early, not as refused: its host has not said hello yet (at
    /// start-up, or back after a loss), or not every host has.
    Early,
}

/// What one host's bridge knows of one other host.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct HostState {
    /// its hello was accepted, and it was not lost since
    pub accepted: bool,
    /// its liveliness token is there (its Zenoh session to this host is up)
    pub connected: bool,
    /// why its last hello was refused, kept for the bridge's report; None once accepted
    pub refused_hello: Option<String>,
    /// how many times it was lost
    pub lost: u64,
}

/// What one host's bridge knows of the other hosts and of their processes, and the
/// decisions it takes on what it hears from them.
#[derive(Debug, Clone)]
pub struct OtherHosts {
    /// where each agent and the plant run
    deployment: Deployment,
    /// this host
    h: usize,
    /// the swarm's number of followers
    n: usize,
    /// the swarm's name, in key expressions
    swarm: String,
    /// this build's hello
    ours: Hello,
    /// by host, in the file's order (this host's own entry is accepted and connected)
    hosts: Vec<HostState>,
    /// per remote process (members `0..=n`, the plant `n + 1`): seen running in a status
    seen_alive: Vec<bool>,
    /// per remote process: its host's last status said it, once seen running, no longer
    /// runs
    said_gone: Vec<bool>,
    /// every host said hello once: from then on messages are relayed
    ready: bool,
    /// per import: the host that writes it
    sources: Vec<usize>,
    /// per import: its service name
    services: Vec<String>,
    /// by service: messages dropped as [`Data::Early`]
    early: HashMap<String, u64>,
}

impl OtherHosts {
    /// The state of host `h`'s bridge at start-up, when it relays `imports` into `swarm`
    /// (which spans `deployment`): no other host known yet.
    pub fn new(swarm: &Swarm, deployment: &Deployment, h: usize, imports: &[Route]) -> Self {
        let n = swarm.n();
        let mut hosts = vec![HostState::default(); deployment.hosts.len()];
        hosts[h].accepted = true;
        hosts[h].connected = true;
        Self {
            deployment: deployment.clone(),
            h,
            n,
            swarm: swarm.name.clone(),
            ours: Hello::ours(swarm, &deployment.hosts[h].name),
            hosts,
            seen_alive: vec![false; n + 2],
            said_gone: vec![false; n + 2],
            ready: false,
            sources: imports
                .iter()
                .map(|r| remote::source_host(deployment, r))
                .collect(),
            services: imports.iter().map(Route::service).collect(),
            early: HashMap::new(),
        }
    }

    /// This host's hello, which its bridge says every status period.
    pub fn ours(&self) -> &Hello {
        &self.ours
    }

    /// What is known of host `x`.
    pub fn host(&self, x: usize) -> &HostState {
        &self.hosts[x]
    }

    /// By service, the messages dropped as early so far.
    pub fn early(&self) -> &HashMap<String, u64> {
        &self.early
    }

    /// The host called `host`, unless it is this one or one the file does not declare.
    fn other(&self, host: &str) -> Option<usize> {
        self.deployment.find(host).filter(|&x| x != self.h)
    }

    /// Whether messages are relayed at all, for this pass of the bridge's loop: once every
    /// host has said hello, for good. Call it once at the start of each pass; [`Self::data`]
    /// goes by its last answer. A hello is sent after its bridge declared its
    /// subscribers, on the same link, so once every host has said hello every route
    /// between hosts is up. What members send before (their hellos, repeated until the
    /// plant answers) would be dropped by Zenoh on a route not yet there; here it is
    /// dropped knowingly, and the plant's start-up barrier, which counts only the hellos
    /// that got through, starts tick 0 with every route in place.
    pub fn relaying(&mut self) -> bool {
        self.ready = self.ready || self.hosts.iter().all(|s| s.accepted);
        self.ready
    }

    /// A hello from the bridge of `host`, as received (`bytes`).
    pub fn hello(&mut self, host: &str, bytes: &[u8]) -> HelloVerdict {
        let Some(x) = self.deployment.find(host) else {
            return HelloVerdict::Stranger;
        };
        if x == self.h {
            return HelloVerdict::Own;
        }
        let verdict = Hello::parse(bytes, &remote::hello_key(&self.swarm, host))
            .and_then(|theirs| self.ours.accept(&theirs, &self.deployment));
        let s = &mut self.hosts[x];
        match verdict {
            Ok(()) => {
                let first = !s.accepted;
                s.accepted = true;
                s.refused_hello = None;
                HelloVerdict::Accepted { first }
            }
            Err(why) => {
                let text = why.to_string();
                let new = s.refused_hello.as_deref() != Some(text.as_str());
                s.refused_hello = Some(text);
                s.accepted = false;
                HelloVerdict::Refused { why, new }
            }
        }
    }

    /// A status from the bridge of `host` (which of its processes run), as received: the
    /// writes that tell this host's processes, none when it is ignored (this host, a
    /// stranger, a host not accepted or not connected: a status that was on its way
    /// when its host was lost is stale, or garbled bytes).
    ///
    /// The host is reachable again (its `host_back`) only from the first status after its
    /// hello, while its messages are relayed from the hello on: a member's rejoin may
    /// reach the plant a status period before its host's `host_back`.
    pub fn status(&mut self, host: &str, bytes: &[u8]) -> Vec<LatchWrite> {
        let Some(x) = self.other(host) else {
            return Vec::new();
        };
        if !self.hosts[x].accepted || !self.hosts[x].connected {
            return Vec::new();
        }
        let Some((alive, plant)) = remote::status_from_bytes(bytes) else {
            return Vec::new();
        };
        let mut writes = Vec::new();
        // a process not seen yet is not known to be gone: a status sent before it started
        // must not make its neighbours drop it at the first tick
        let mut say = |r: usize, runs: bool| {
            if runs {
                self.seen_alive[r] = true;
                writes.push(LatchWrite::Peer(r, PeerView::Alive));
            } else if self.seen_alive[r] {
                writes.push(LatchWrite::Peer(r, PeerView::Gone));
            }
            self.said_gone[r] = self.seen_alive[r] && !runs;
        };
        for r in 0..=self.n {
            if self.deployment.agents[r] == x {
                say(r, alive.contains(&r));
            }
        }
        if self.deployment.plant == x {
            say(self.n + 1, plant);
        }
        writes.push(LatchWrite::Host(x, PeerView::Alive));
        writes
    }

    /// The liveliness token of `host`'s bridge came (`up`) or went.
    pub fn liveliness(&mut self, host: &str, up: bool) -> Liveliness {
        let Some(x) = self.other(host) else {
            return Liveliness::Unchanged;
        };
        let was = self.hosts[x].connected;
        self.hosts[x].connected = up;
        if up {
            return if was {
                Liveliness::Unchanged
            } else {
                Liveliness::Connected
            };
        }
        if !was {
            return Liveliness::Unchanged;
        }
        let mut writes: Vec<LatchWrite> = (0..=self.n)
            .filter(|&r| self.deployment.agents[r] == x)
            .map(|r| LatchWrite::Peer(r, PeerView::Gone))
            .collect();
        // the plant's host lost is not the plant dead: members wait for the link (and give
        // up only past their plant timeout). But a plant that its host said had ended
        // stays gone: at the end of a run the plant's bridge leaves half a second after
        // the plant, and a member whose stop was lost must not wait for a plant that is
        // over.
        if self.deployment.plant == x && !self.said_gone[self.n + 1] {
            writes.push(LatchWrite::Peer(self.n + 1, PeerView::Unknown));
        }
        writes.push(LatchWrite::Host(x, PeerView::Gone));
        let s = &mut self.hosts[x];
        s.lost += 1;
        // it must say hello again when it comes back
        s.accepted = false;
        Liveliness::Lost(writes)
    }

    /// A message on import `idx` (an index into the `imports` given to [`Self::new`]).
    pub fn data(&mut self, idx: usize) -> Data {
        if self.hosts[self.sources[idx]].accepted && self.ready {
            Data::Import
        } else {
            *self.early.entry(self.services[idx].clone()).or_default() += 1;
            Data::Early
        }
    }

    /// The host that writes import `idx`.
    pub fn source(&self, idx: usize) -> usize {
        self.sources[idx]
    }
}

/// When a bridge's run is over: when this host's processes have left (their last
/// messages relayed), and a grace period for the other hosts' last messages has passed.
/// On the plant's host that is once the plant has run and is gone (it sent every stop,
/// or failed); elsewhere once every member has run and is gone, whether its stop came or
/// it gave up on a plant that never came.
#[derive(Debug, Clone)]
pub struct RunOver {
    /// the plant runs on this host
    plant_here: bool,
    /// a member of this host was seen running
    had_members: bool,
    /// the plant was seen running here
    had_plant: bool,
    /// since when this host's processes are gone
    since: Option<Instant>,
}

impl RunOver {
    /// How long a bridge goes on relaying once this host's processes are gone.
    pub const GRACE: Duration = Duration::from_millis(500);

    /// Nothing seen yet, on the plant's host or not.
    pub fn new(plant_here: bool) -> Self {
        Self {
            plant_here,
            had_members: false,
            had_plant: false,
            since: None,
        }
    }

    /// What this host's node list says at `now` (some member runs, the plant runs):
    /// whether the run is over.
    pub fn local(&mut self, members: bool, plant: bool, now: Instant) -> bool {
        self.had_members |= members;
        self.had_plant |= plant;
        let gone = if self.plant_here {
            self.had_plant && !plant
        } else {
            self.had_members && !members
        };
        if !gone {
            return false;
        }
        let since = *self.since.get_or_insert(now);
        now.duration_since(since) >= Self::GRACE
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::LAYOUT;
    use crate::remote::{graph_hash, routes, status_to_bytes};

    /// Three hosts: g has the plant, the leader and agent 1; a1 has agent 2; a2 has
    /// agents 3 and 4. Edges cross every pair of hosts.
    const FILE: &str = "name = \"h\"\nprotocol = \"adaptive\"\ndim = 2\nepsilon = 0.1\ndt = 0.1\nduration = 1.0\n\
        [[host]]\nname = \"g\"\nendpoints = [\"tcp/10.0.0.1:7447\"]\n\
        [[host]]\nname = \"a1\"\nendpoints = [\"tcp/10.0.0.2:7447\", \"tcp/10.0.1.2:7447\"]\n\
        [[host]]\nname = \"a2\"\nendpoints = [\"tcp/10.0.0.3:7447\"]\n\
        [plant]\nhost = \"g\"\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nhost = \"g\"\n[followers]\ninput_bound = 3.0\n\
        [[follower]]\nid = 1\np = [1.0, 0.0]\nhost = \"g\"\n[[follower]]\nid = 2\np = [2.0, 0.0]\nhost = \"a1\"\n\
        [[follower]]\nid = 3\np = [3.0, 0.0]\nhost = \"a2\"\n[[follower]]\nid = 4\np = [4.0, 0.0]\nhost = \"a2\"\n\
        [graph]\nedges = [\"0 -> 1\", \"1 -> 2\", \"2 -> 3\", \"3 -> 4\", \"0 -> 4\"]\n";

    const G: usize = 0;
    const A1: usize = 1;
    const A2: usize = 2;
    /// the plant's peer slot (n + 1, n = 4)
    const PLANT: usize = 5;

    fn swarm() -> Swarm {
        Swarm::parse(FILE, std::path::Path::new("h.toml")).expect("valid")
    }

    /// Host `h`'s bridge state and its imports' service names.
    fn bridge(h: usize) -> (OtherHosts, Vec<String>) {
        let s = swarm();
        let d = s.hosts.clone().unwrap();
        let imports = routes(&s, &d, h).imports;
        let names = imports.iter().map(Route::service).collect();
        (OtherHosts::new(&s, &d, h, &imports), names)
    }

    fn hello_of(host: &str) -> Vec<u8> {
        Hello::ours(&swarm(), host).to_bytes()
    }

    /// The import of `service` in `names`.
    fn import(names: &[String], service: &str) -> usize {
        names
            .iter()
            .position(|s| s == service)
            .unwrap_or_else(|| panic!("{service} is not an import of {names:?}"))
    }

    /// Brings host `name` up: its token, then its hello, accepted.
    fn connect(b: &mut OtherHosts, name: &str) {
        assert_eq!(b.liveliness(name, true), Liveliness::Connected);
        assert_eq!(
            b.hello(name, &hello_of(name)),
            HelloVerdict::Accepted { first: true }
        );
    }

    /// The latch as this host's processes would read it after `writes`.
    #[derive(Default)]
    struct Latch(HashMap<(bool, usize), PeerView>);

    impl Latch {
        fn apply(&mut self, writes: &[LatchWrite]) {
            for w in writes {
                match *w {
                    LatchWrite::Peer(r, v) => self.0.insert((false, r), v),
                    LatchWrite::Host(x, v) => self.0.insert((true, x), v),
                };
            }
        }
        fn peer(&self, r: usize) -> PeerView {
            *self.0.get(&(false, r)).unwrap_or(&PeerView::Unknown)
        }
        fn host(&self, x: usize) -> PeerView {
            *self.0.get(&(true, x)).unwrap_or(&PeerView::Unknown)
        }
    }

    #[test]
    fn a_host_dials_only_the_hosts_declared_before_it() {
        let d = swarm().hosts.unwrap();
        assert!(dialled(&d, G).is_empty());
        assert_eq!(dialled(&d, A1), ["tcp/10.0.0.1:7447"]);
        assert_eq!(
            dialled(&d, A2),
            [
                "tcp/10.0.0.1:7447",
                "tcp/10.0.0.2:7447",
                "tcp/10.0.1.2:7447"
            ]
        );
        // one link per pair: exactly one of the two dials the other
        for x in 0..3 {
            for y in 0..3 {
                if x != y {
                    let dials = |a: usize, b: usize| {
                        d.hosts[b]
                            .endpoints
                            .iter()
                            .all(|e| dialled(&d, a).contains(&e))
                    };
                    assert!(dials(x, y) != dials(y, x), "hosts {x} and {y}");
                }
            }
        }
    }

    #[test]
    fn keys_name_their_host() {
        assert_eq!(
            host_in("formation/h/bridge/a1/hello", "h").as_deref(),
            Some("a1")
        );
        assert_eq!(host_in("formation/h/bridge/a2", "h").as_deref(), Some("a2"));
        assert_eq!(host_in("formation/other/bridge/a2", "h"), None);
        assert_eq!(host_in("formation/h/state/3", "h"), None);
    }

    #[test]
    fn nothing_is_relayed_until_every_host_said_hello() {
        let (mut b, names) = bridge(G);
        let cmd2 = import(&names, "cmd/2");
        assert!(!b.relaying());
        connect(&mut b, "a1");
        // a1 said hello, but a2 has not: a1's messages are early yet
        assert!(!b.relaying());
        assert_eq!(b.data(cmd2), Data::Early);
        connect(&mut b, "a2");
        // the pass that saw the last hello still goes by the answer at its start
        assert_eq!(b.data(cmd2), Data::Early);
        assert!(b.relaying());
        assert_eq!(b.data(cmd2), Data::Import);
        assert_eq!(b.early().get("cmd/2"), Some(&2));
        assert_eq!(b.early().len(), 1);
        // this host's own hello and a stranger's change nothing
        assert_eq!(b.hello("g", &hello_of("g")), HelloVerdict::Own);
        assert_eq!(b.hello("z", &hello_of("z")), HelloVerdict::Stranger);
        // a repeated hello is not news
        assert_eq!(
            b.hello("a1", &hello_of("a1")),
            HelloVerdict::Accepted { first: false }
        );
    }

    #[test]
    fn a_hello_of_another_graph_file_or_build_is_refused_and_kept() {
        let (mut b, names) = bridge(G);
        connect(&mut b, "a1");
        assert_eq!(b.liveliness("a2", true), Liveliness::Connected);
        let mut theirs = Hello::ours(&swarm(), "a2");
        theirs.graph_hash = graph_hash(&format!("{FILE}# edited on a2\n"));
        let HelloVerdict::Refused { why, new } = b.hello("a2", &theirs.to_bytes()) else {
            panic!("another graph file accepted");
        };
        assert!(new);
        assert!(
            why.to_string()
                .starts_with("host \"a2\" runs another graph file than host \"g\""),
            "{why}"
        );
        // the same refusal every status period is not news; the reason is kept
        assert!(matches!(
            b.hello("a2", &theirs.to_bytes()),
            HelloVerdict::Refused { new: false, .. }
        ));
        let kept = b.host(A2).refused_hello.clone().unwrap();
        assert!(kept.contains("another graph file"), "{kept}");
        // another build is another reason
        let old = Hello {
            layout: LAYOUT + 1,
            ..Hello::ours(&swarm(), "a2")
        };
        let HelloVerdict::Refused { why, new } = b.hello("a2", &old.to_bytes()) else {
            panic!("another build accepted");
        };
        assert!(
            new && why.to_string().contains("runs another build"),
            "{why}"
        );
        assert!(b
            .host(A2)
            .refused_hello
            .as_ref()
            .unwrap()
            .contains("another build"));
        // garbled bytes are refused too
        assert!(matches!(
            b.hello("a2", b"FBRG"),
            HelloVerdict::Refused {
                why: HelloError::Garbled { .. },
                ..
            }
        ));
        // nothing crosses with the refused host, not even with the others: relaying waits
        // for every host
        assert!(!b.relaying());
        assert_eq!(b.data(import(&names, "cmd/3")), Data::Early);
        assert_eq!(b.data(import(&names, "cmd/2")), Data::Early);
        // a refused host's status says nothing about its members
        assert!(b.status("a2", &status_to_bytes(&[3, 4], false)).is_empty());
        // once it runs the same file it is accepted, and the refusal forgotten
        assert_eq!(
            b.hello("a2", &hello_of("a2")),
            HelloVerdict::Accepted { first: true }
        );
        assert_eq!(b.host(A2).refused_hello, None);
        assert!(b.relaying());
    }

    #[test]
    fn a_status_says_who_runs_once_seen_running() {
        let (mut b, _) = bridge(A1);
        let mut latch = Latch::default();
        // not connected yet: its status is ignored, even after its hello
        assert!(b.status("g", &status_to_bytes(&[0, 1], true)).is_empty());
        assert!(matches!(
            b.hello("g", &hello_of("g")),
            HelloVerdict::Accepted { .. }
        ));
        assert!(b.status("g", &status_to_bytes(&[0, 1], true)).is_empty());
        assert_eq!(b.liveliness("g", true), Liveliness::Connected);
        // a status sent before agent 1 started: it is not said gone, only not alive yet
        let w = b.status("g", &status_to_bytes(&[0], true));
        assert_eq!(
            w,
            [
                LatchWrite::Peer(0, PeerView::Alive),
                LatchWrite::Peer(PLANT, PeerView::Alive),
                LatchWrite::Host(G, PeerView::Alive),
            ]
        );
        latch.apply(&w);
        latch.apply(&b.status("g", &status_to_bytes(&[0, 1], true)));
        assert_eq!(latch.peer(1), PeerView::Alive);
        // once seen, a member that no longer runs is gone
        latch.apply(&b.status("g", &status_to_bytes(&[0], true)));
        assert_eq!(latch.peer(1), PeerView::Gone);
        assert_eq!(latch.peer(0), PeerView::Alive);
        // this host's and other hosts' processes are not g's to speak for
        assert!(!w.iter().any(|w| matches!(w, LatchWrite::Peer(2..=4, _))));
        assert!(b
            .status("a1", &status_to_bytes(&[0, 1, 2, 3, 4], true))
            .is_empty());
        assert!(b.status("g", b"FBST garbled").is_empty());
    }

    #[test]
    fn a_cut_link_is_a_host_lost_then_a_host_back_after_a_new_hello() {
        let (mut b, names) = bridge(G);
        let cmd3 = import(&names, "cmd/3");
        let mut latch = Latch::default();
        connect(&mut b, "a1");
        connect(&mut b, "a2");
        assert!(b.relaying());
        latch.apply(&b.status("a2", &status_to_bytes(&[3, 4], false)));
        assert_eq!(latch.host(A2), PeerView::Alive);
        // the cut: a2's token goes, within the lease
        let Liveliness::Lost(w) = b.liveliness("a2", false) else {
            panic!("a2 not lost");
        };
        assert_eq!(
            w,
            [
                LatchWrite::Peer(3, PeerView::Gone),
                LatchWrite::Peer(4, PeerView::Gone),
                LatchWrite::Host(A2, PeerView::Gone),
            ]
        );
        latch.apply(&w);
        assert_eq!(b.host(A2).lost, 1);
        assert_eq!(b.liveliness("a2", false), Liveliness::Unchanged);
        assert_eq!(b.host(A2).lost, 1);
        // a status that was on its way says nothing, a late message is early
        assert!(b.status("a2", &status_to_bytes(&[3, 4], false)).is_empty());
        assert_eq!(b.data(cmd3), Data::Early);
        // the link back: connected is not accepted, it must say hello again
        assert_eq!(b.liveliness("a2", true), Liveliness::Connected);
        assert_eq!(b.data(cmd3), Data::Early);
        assert!(b.status("a2", &status_to_bytes(&[3, 4], false)).is_empty());
        assert_eq!(
            b.hello("a2", &hello_of("a2")),
            HelloVerdict::Accepted { first: true }
        );
        // from its hello on its members' commands are relayed (their rejoin), while the
        // host is back only at its next status, a status period later
        assert!(b.relaying());
        assert_eq!(b.data(cmd3), Data::Import);
        assert_eq!(latch.host(A2), PeerView::Gone);
        latch.apply(&b.status("a2", &status_to_bytes(&[3, 4], false)));
        assert_eq!(latch.host(A2), PeerView::Alive);
        assert_eq!(latch.peer(3), PeerView::Alive);
        assert_eq!(b.early().get("cmd/3"), Some(&2));
        // the other host was never touched
        assert_eq!(b.host(A1).lost, 0);
        assert!(b.host(A1).accepted);
    }

    #[test]
    fn a_plant_said_ended_stays_ended_when_its_host_leaves() {
        let (mut b, _) = bridge(A2);
        let mut latch = Latch::default();
        connect(&mut b, "g");
        latch.apply(&b.status("g", &status_to_bytes(&[0, 1], true)));
        assert_eq!(latch.peer(PLANT), PeerView::Alive);
        // the plant's host lost while the plant ran: not known dead, members wait
        let Liveliness::Lost(w) = b.liveliness("g", false) else {
            panic!("g not lost");
        };
        assert!(
            w.contains(&LatchWrite::Peer(PLANT, PeerView::Unknown)),
            "{w:?}"
        );
        latch.apply(&w);
        assert_eq!(latch.peer(PLANT), PeerView::Unknown);
        assert_eq!(latch.peer(0), PeerView::Gone);
        // back, and then the plant ends, and then its bridge leaves half a second later
        connect(&mut b, "g");
        latch.apply(&b.status("g", &status_to_bytes(&[0, 1], true)));
        latch.apply(&b.status("g", &status_to_bytes(&[], false)));
        assert_eq!(latch.peer(PLANT), PeerView::Gone);
        let Liveliness::Lost(w) = b.liveliness("g", false) else {
            panic!("g not lost");
        };
        assert!(
            !w.iter().any(|w| matches!(w, LatchWrite::Peer(PLANT, _))),
            "{w:?}"
        );
        latch.apply(&w);
        assert_eq!(latch.peer(PLANT), PeerView::Gone);
        assert_eq!(b.host(G).lost, 2);
    }

    #[test]
    fn the_run_is_over_a_grace_period_after_this_hosts_processes_left() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        // elsewhere: members that never came do not end it, members that left do
        let mut air = RunOver::new(false);
        assert!(!air.local(false, false, at(0)));
        assert!(!air.local(true, false, at(50)));
        assert!(!air.local(false, false, at(100)));
        assert!(!air.local(false, false, at(599)));
        assert!(air.local(false, false, at(600)));
        // on the plant's host the plant counts, not the members
        let mut ground = RunOver::new(true);
        assert!(!ground.local(true, false, at(0)));
        assert!(!ground.local(false, false, at(1000)));
        assert!(!ground.local(true, true, at(1050)));
        assert!(!ground.local(true, false, at(1100)));
        assert!(ground.local(true, false, at(1600)));
    }
}
