//! What crosses hosts, as a public contract: the Zenoh key expressions, which messages a
//! host's bridge relays (only those whose edge crosses hosts), and the bridges' hello.
//! The bridge process (`swarm-bridge`) only wires these to Zenoh and iceoryx2.
//!
//! Every payload is the very bytes the host's shared memory carries ([`crate::msg`],
//! little-endian `#[repr(C)]`, each with its `layout` field), so an outside Zenoh client
//! reads a running swarm from docs/multi-host.md "The wire contract" alone.

use topology::{Deployment, Swarm};

use crate::msg::LAYOUT;

/// Version of the bridges' own messages (hello, host status). Bump it on any change.
pub const BRIDGE_LAYOUT: u16 = 1;

/// First bytes of a hello.
pub const HELLO_MAGIC: [u8; 4] = *b"FBRG";

/// The key expression of a swarm's service `rest` (`state/3`, `out/0`, `cmd/2`,
/// `leader-epoch`): the iceoryx2 service name, as it is.
pub fn key(swarm: &str, rest: &str) -> String {
    format!("formation/{swarm}/{rest}")
}

/// Where host `host`'s bridge says hello (and again whenever a bridge appears).
pub fn hello_key(swarm: &str, host: &str) -> String {
    key(swarm, &format!("bridge/{host}/hello"))
}

/// Where host `host`'s bridge publishes its members' liveness, every [`STATUS_EVERY`].
pub fn status_key(swarm: &str, host: &str) -> String {
    key(swarm, &format!("bridge/{host}/status"))
}

/// The Zenoh liveliness token of host `host`'s bridge: it disappears when the bridge's
/// session to this host is lost (a cut link, a dead bridge), within Zenoh's lease.
pub fn liveliness_key(swarm: &str, host: &str) -> String {
    key(swarm, &format!("bridge/{host}"))
}

/// How often a bridge says which of its members run.
pub const STATUS_EVERY: std::time::Duration = std::time::Duration::from_millis(50);

/// A 64-bit FNV-1a hash of the graph file's text: every host must run the very same
/// file, and a bridge whose hash differs is refused. FNV because it is five lines, stable
/// across builds and platforms, and collisions do not matter against honest mistakes (the
/// certificates, not this, keep strangers out).
pub fn graph_hash(text: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// A bridge's hello: who it is and what it runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hello {
    /// [`crate::msg::LAYOUT`] of the build
    pub layout: u16,
    /// [`BRIDGE_LAYOUT`] of the build
    pub bridge_layout: u16,
    /// [`graph_hash`] of its graph file
    pub graph_hash: u64,
    /// its host's name
    pub host: String,
}

/// Why a hello is refused; the message names both hosts.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HelloError {
    /// not a hello at all
    #[error(
        "a hello on {key} is not one (bad magic or length): is something else publishing there?"
    )]
    Garbled {
        /// where it came
        key: String,
    },
    /// another build
    #[error("host {them:?} runs another build (payload layout {their_layout}, bridge layout {their_bridge}) than host {us:?} ({LAYOUT}, {BRIDGE_LAYOUT}): build both from the same commit")]
    Build {
        /// the other host
        them: String,
        /// this host
        us: String,
        /// its payload layout
        their_layout: u16,
        /// its bridge layout
        their_bridge: u16,
    },
    /// another graph file
    #[error("host {them:?} runs another graph file than host {us:?} (hash {their_hash:016x}, here {our_hash:016x}): copy the same file to every host")]
    Graph {
        /// the other host
        them: String,
        /// this host
        us: String,
        /// its hash
        their_hash: u64,
        /// ours
        our_hash: u64,
    },
    /// a host the file does not declare
    #[error("host {them:?} says hello but the graph file declares only {declared}: is another swarm of the same name running on this network?")]
    Stranger {
        /// the other host
        them: String,
        /// the hosts of the file
        declared: String,
    },
}

impl Hello {
    /// This build's hello for `host` running `swarm`'s file.
    pub fn ours(swarm: &Swarm, host: &str) -> Self {
        Self {
            layout: LAYOUT,
            bridge_layout: BRIDGE_LAYOUT,
            graph_hash: graph_hash(&swarm.source),
            host: host.to_string(),
        }
    }

    /// `FBRG`, layout u16, bridge layout u16, graph hash u64, host name (UTF-8, the rest),
    /// little-endian.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(16 + self.host.len());
        b.extend_from_slice(&HELLO_MAGIC);
        b.extend_from_slice(&self.layout.to_le_bytes());
        b.extend_from_slice(&self.bridge_layout.to_le_bytes());
        b.extend_from_slice(&self.graph_hash.to_le_bytes());
        b.extend_from_slice(self.host.as_bytes());
        b
    }

    /// Reads a hello received on `key`.
    pub fn parse(bytes: &[u8], key: &str) -> Result<Self, HelloError> {
        let garbled = || HelloError::Garbled {
            key: key.to_string(),
        };
        if bytes.len() < 16 || bytes[..4] != HELLO_MAGIC {
            return Err(garbled());
        }
        let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
        let mut hash = [0u8; 8];
        hash.copy_from_slice(&bytes[8..16]);
        Ok(Self {
            layout: u16_at(4),
            bridge_layout: u16_at(6),
            graph_hash: u64::from_le_bytes(hash),
            host: String::from_utf8(bytes[16..].to_vec()).map_err(|_| garbled())?,
        })
    }

    /// Whether `self` (ours) accepts `theirs`.
    pub fn accept(&self, theirs: &Hello, hosts: &Deployment) -> Result<(), HelloError> {
        if hosts.find(&theirs.host).is_none() {
            return Err(HelloError::Stranger {
                them: theirs.host.clone(),
                declared: hosts.names(),
            });
        }
        if theirs.layout != self.layout || theirs.bridge_layout != self.bridge_layout {
            return Err(HelloError::Build {
                them: theirs.host.clone(),
                us: self.host.clone(),
                their_layout: theirs.layout,
                their_bridge: theirs.bridge_layout,
            });
        }
        if theirs.graph_hash != self.graph_hash {
            return Err(HelloError::Graph {
                them: theirs.host.clone(),
                us: self.host.clone(),
                their_hash: theirs.graph_hash,
                our_hash: self.graph_hash,
            });
        }
        Ok(())
    }
}

/// A host's status, every [`STATUS_EVERY`]: `FBST`, bridge layout u16, flags u16 (bit 0:
/// the plant runs there), then a bitmap of the agent ids whose processes run on that host
/// (`ID_WORDS` u64 words, bit i of word i / 64), as its iceoryx2 node list sees them.
pub const STATUS_MAGIC: [u8; 4] = *b"FBST";

/// Encodes a host status: which of its members run, and whether the plant does.
pub fn status_to_bytes(alive: &[usize], plant: bool) -> Vec<u8> {
    let words = crate::msg::bits(alive);
    let mut b = Vec::with_capacity(8 + 8 * words.len());
    b.extend_from_slice(&STATUS_MAGIC);
    b.extend_from_slice(&BRIDGE_LAYOUT.to_le_bytes());
    b.extend_from_slice(&u16::from(plant).to_le_bytes());
    for w in words {
        b.extend_from_slice(&w.to_le_bytes());
    }
    b
}

/// Decodes a host status into the ids that run and whether the plant does, or None when
/// it is not one of this build.
pub fn status_from_bytes(b: &[u8]) -> Option<(Vec<usize>, bool)> {
    let words = crate::msg::ID_WORDS;
    if b.len() != 8 + 8 * words
        || b[..4] != STATUS_MAGIC
        || u16::from_le_bytes([b[4], b[5]]) != BRIDGE_LAYOUT
    {
        return None;
    }
    let mut bitmap = [0u64; crate::msg::ID_WORDS];
    for (w, x) in bitmap.iter_mut().enumerate() {
        let mut le = [0u8; 8];
        le.copy_from_slice(&b[8 + 8 * w..16 + 8 * w]);
        *x = u64::from_le_bytes(le);
    }
    Some((
        crate::msg::ids(&bitmap),
        u16::from_le_bytes([b[6], b[7]]) & 1 == 1,
    ))
}

/// One relayed channel: a service of the swarm and the way it goes through this host's
/// bridge.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Route {
    /// `state/<i>`: the plant's host exports, agent i's host imports
    State(usize),
    /// `leader-epoch`: likewise, to the leader's host
    LeaderEpoch,
    /// `cmd/<i>`: agent i's host exports, the plant's host imports
    Cmd(usize),
    /// `out/<j>`: j's host exports; a host with a child of j imports, and rings
    /// `children` (the child ids on the importing host)
    Out {
        /// the parent
        j: usize,
        /// its children on the importing host (empty on the exporting side)
        children: Vec<usize>,
    },
}

impl Route {
    /// The service name, also the key expression after `formation/<swarm>/`.
    pub fn service(&self) -> String {
        match self {
            Route::State(i) => format!("state/{i}"),
            Route::LeaderEpoch => "leader-epoch".into(),
            Route::Cmd(i) => format!("cmd/{i}"),
            Route::Out { j, .. } => format!("out/{j}"),
        }
    }
}

/// What host `h`'s bridge relays: `exports` leave this host's shared memory for Zenoh,
/// `imports` come from Zenoh into it. Exactly the channels whose two ends are on
/// different hosts, in the graph the swarm started with (a live edit that would add a
/// crossing edge asks for a restart).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Routes {
    /// from here to other hosts
    pub exports: Vec<Route>,
    /// from other hosts to here
    pub imports: Vec<Route>,
}

/// The routes of host `h` in `swarm` (which spans `hosts`).
pub fn routes(swarm: &Swarm, hosts: &Deployment, h: usize) -> Routes {
    let at = |i: usize| hosts.agents[i];
    let plant_here = hosts.plant == h;
    let mut r = Routes::default();
    for i in 0..=swarm.n() {
        let agent_here = at(i) == h;
        if plant_here && !agent_here {
            r.exports.push(Route::State(i));
            r.imports.push(Route::Cmd(i));
        } else if agent_here && !plant_here {
            r.imports.push(Route::State(i));
            r.exports.push(Route::Cmd(i));
        }
    }
    if plant_here && at(0) != h {
        r.exports.push(Route::LeaderEpoch);
    } else if at(0) == h && !plant_here {
        r.imports.push(Route::LeaderEpoch);
    }
    for j in 0..=swarm.n() {
        let children = swarm.graph.children(j);
        if at(j) == h {
            if children.iter().any(|&c| at(c) != h) {
                r.exports.push(Route::Out {
                    j,
                    children: Vec::new(),
                });
            }
        } else {
            let here: Vec<usize> = children.into_iter().filter(|&c| at(c) == h).collect();
            if !here.is_empty() {
                r.imports.push(Route::Out { j, children: here });
            }
        }
    }
    r
}

/// The host whose bridge writes `route` (the other end reads it).
pub fn source_host(hosts: &Deployment, route: &Route) -> usize {
    match route {
        Route::State(_) | Route::LeaderEpoch => hosts.plant,
        Route::Cmd(i) => hosts.agents[*i],
        Route::Out { j, .. } => hosts.agents[*j],
    }
}

/// Whether the edge `j -> c` crosses hosts (a live edit adding one needs a restart: the
/// bridges route the graph they started with).
pub fn crosses(hosts: &Deployment, j: usize, c: usize) -> bool {
    hosts.agents[j] != hosts.agents[c]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split() -> Swarm {
        let text = "name = \"r\"\nprotocol = \"adaptive\"\ndim = 2\nepsilon = 0.1\ndt = 0.1\nduration = 1.0\n\
            [[host]]\nname = \"g\"\nendpoints = [\"tcp/10.0.0.1:7447\"]\n[[host]]\nname = \"a\"\nendpoints = [\"tcp/10.0.0.2:7447\"]\n\
            [plant]\nhost = \"g\"\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nhost = \"g\"\n[followers]\ninput_bound = 3.0\n\
            [[follower]]\nid = 1\np = [1.0, 0.0]\nhost = \"g\"\n[[follower]]\nid = 2\np = [2.0, 0.0]\nhost = \"a\"\n[[follower]]\nid = 3\np = [3.0, 0.0]\nhost = \"a\"\n\
            [graph]\nedges = [\"0 -> 1\", \"1 -> 2\", \"2 -> 3\", \"0 -> 3\", \"3 -> 1\"]\n";
        Swarm::parse(text, std::path::Path::new("r.toml")).expect("valid")
    }

    #[test]
    fn only_crossing_channels_are_relayed_both_ways() {
        let s = split();
        let d = s.hosts.clone().unwrap();
        let g = routes(&s, &d, 0);
        let a = routes(&s, &d, 1);
        let names = |v: &[Route]| v.iter().map(Route::service).collect::<Vec<_>>();
        assert_eq!(names(&g.exports), ["state/2", "state/3", "out/0", "out/1"]);
        assert_eq!(names(&g.imports), ["cmd/2", "cmd/3", "out/3"]);
        assert_eq!(names(&a.exports), ["cmd/2", "cmd/3", "out/3"]);
        assert_eq!(names(&a.imports), ["state/2", "state/3", "out/0", "out/1"]);
        // what one host exports the other imports, and the importer rings its children
        assert!(a.imports.contains(&Route::Out {
            j: 0,
            children: vec![3]
        }));
        assert!(g.imports.contains(&Route::Out {
            j: 3,
            children: vec![1]
        }));
        assert!(crosses(&d, 1, 2) && !crosses(&d, 2, 3));
    }

    #[test]
    fn a_hello_refuses_another_file_build_or_stranger_by_name() {
        let s = split();
        let d = s.hosts.clone().unwrap();
        let ours = Hello::ours(&s, "g");
        let theirs = Hello::parse(&Hello::ours(&s, "a").to_bytes(), "k").unwrap();
        assert_eq!(theirs.host, "a");
        assert!(ours.accept(&theirs, &d).is_ok());
        let edited = Hello {
            graph_hash: graph_hash(&format!("{}# edited\n", s.source)),
            ..theirs.clone()
        };
        let e = ours.accept(&edited, &d).unwrap_err().to_string();
        assert!(
            e.starts_with("host \"a\" runs another graph file than host \"g\""),
            "{e}"
        );
        let old = Hello {
            layout: LAYOUT + 1,
            ..theirs.clone()
        };
        assert!(ours
            .accept(&old, &d)
            .unwrap_err()
            .to_string()
            .contains("runs another build"));
        let stranger = Hello {
            host: "z".into(),
            ..theirs
        };
        assert!(ours
            .accept(&stranger, &d)
            .unwrap_err()
            .to_string()
            .contains("declares only g, a"));
        assert!(Hello::parse(b"FBRGxx", "k").is_err());
    }

    #[test]
    fn a_status_round_trips_and_refuses_other_bytes() {
        let b = status_to_bytes(&[0, 2, 200], true);
        assert_eq!(status_from_bytes(&b), Some((vec![0, 2, 200], true)));
        let b = status_to_bytes(&[1], false);
        assert_eq!(status_from_bytes(&b), Some((vec![1], false)));
        assert_eq!(status_from_bytes(&b[1..]), None);
        assert_eq!(graph_hash(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(graph_hash("a"), 0xaf63_dc4c_8601_ec8c);
    }
}
