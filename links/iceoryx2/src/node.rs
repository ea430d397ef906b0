//! A swarm's iceoryx2 domain: its configuration, its nodes, and what dead ones left.

use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use thiserror::Error;

/// A node of a swarm process.
pub type SwarmNode = Node<ipc::Service>;
/// iceoryx2's configuration, as [`config`] makes it for a swarm.
pub type SwarmConfig = Config;

/// Room for connections of departed publishers that a subscriber keeps (see [`config`]):
/// at least the samples a subscriber may borrow (iceoryx2's default, 2).
const EXPIRED_CONNECTIONS: usize = 4;

/// The plant's node name.
pub const PLANT_NODE: &str = "plant-sim";

/// The node name of a host's bridge (swarm-bridge): the members and the plant of a swarm
/// that spans hosts watch it, since what it says of remote processes holds only while it
/// runs.
pub const BRIDGE_NODE: &str = "bridge";

/// Why a process could not join or talk to its swarm over iceoryx2.
#[derive(Debug, Error)]
pub enum IoxError {
    /// An iceoryx2 call failed; `what` says which port or service.
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx {
        /// what was being set up or used
        what: String,
        /// iceoryx2's own error
        detail: String,
    },
    /// A swarm of this name is already running.
    #[error("a swarm named {name:?} is already running ({who}); stop it first, or change `name` in the graph file")]
    AlreadyRunning {
        /// the swarm name
        name: String,
        /// the live processes found, "plant-sim (pid 123)"
        who: String,
    },
    /// This member of the swarm is already running.
    #[error("{name} of this swarm is already running (pid {pid}); stop it first")]
    MemberRunning {
        /// its node name
        name: String,
        /// its process id
        pid: i32,
    },
}

/// Wraps an iceoryx2 error with what was being done.
pub(crate) fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IoxError {
    let what = what.into();
    move |e| IoxError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 config of a swarm: iceoryx2's built-in defaults with a prefix of the
/// swarm's own, so that its shared-memory files, nodes and services are invisible to other
/// swarms. Never the user's or the system's iceoryx2.toml: a stray file written by
/// `iox2 config generate` must not change how the swarm behaves (`plant-sim iox2-config`
/// writes the file that lets the iceoryx2 tools see a swarm).
pub fn config(swarm_name: &str) -> Result<Config, IoxError> {
    // iceoryx2 warns on stdout when no config file was loaded: the defaults are intended
    set_log_level(LogLevel::Error);
    let mut c = Config::default();
    let prefix = format!("iox2_{swarm_name}_");
    c.global.prefix = FileName::new(prefix.as_bytes()).map_err(ice("swarm prefix"))?;
    // A subscriber keeps room for the connections of publishers that left with samples
    // still unread, 128 by default, and scans all of them on every receive: measured at
    // a fifth of a follower's time in a tick. A swarm's services have one publisher each
    // and their receivers copy a sample out at once, so a few suffice.
    c.defaults
        .publish_subscribe
        .subscriber_expired_connection_buffer = EXPIRED_CONNECTIONS;
    Ok(c)
}

/// The swarm's config as an iceoryx2.toml, for the iceoryx2 command-line tools (`iox2
/// service list`, `iox2 node list`) run from a folder with `config/iceoryx2.toml`.
pub fn config_toml(swarm_name: &str) -> Result<String, IoxError> {
    let c = config(swarm_name)?;
    toml::to_string(&c).map_err(ice("writing the iceoryx2 config"))
}

/// Narrows the swarm's files in /dev/shm to their owner. iceoryx2 0.10 makes its service
/// and node files owner-only but creates the management segment of a prefix readable and
/// writable by every user (0666); a swarm is one user's, so each process of it narrows
/// what it finds on start. Returns how many files it changed.
pub fn restrict_to_owner(swarm_name: &str) -> usize {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let prefix = format!("iox2_{swarm_name}_");
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    let mut changed = 0;
    for e in dir.flatten() {
        if !e.file_name().to_string_lossy().starts_with(&prefix) {
            continue;
        }
        let Ok(meta) = e.metadata() else { continue };
        let mode = meta.permissions().mode();
        if meta.uid() == me && mode & 0o077 != 0 {
            let narrowed = std::fs::Permissions::from_mode(mode & 0o700);
            if std::fs::set_permissions(e.path(), narrowed).is_ok() {
                changed += 1;
            }
        }
    }
    changed
}

/// Creates this process's node, named e.g. `plant-sim`, `leader`, `agent-3`.
pub fn node(config: &Config, name: &str) -> Result<SwarmNode, IoxError> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ice("node name"))?)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(ice(format!("node {name}")))
}

/// How a process's pause between polls ended ([`pause`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pause {
    /// The time passed, or a signal that is no reason to stop cut it short (a SIGCONT
    /// after a SIGSTOP): poll again.
    Elapsed,
    /// SIGINT or SIGTERM arrived since the last look: finish and leave.
    Stop,
}

/// Sleeps `cycle` on the node's cycle wait and says whether the process was asked to
/// stop. iceoryx2's wait fails on a termination request and on any other signal that cuts
/// its sleep short alike; only the first is a reason to stop, and a process that polls
/// (the observer) should not need iceoryx2's error type to tell them apart. A request is
/// reported once: the next pause sleeps again.
pub fn pause(node: &SwarmNode, cycle: Duration) -> Pause {
    match node.wait(cycle) {
        Err(iceoryx2::node::NodeWaitFailure::TerminationRequest) => Pause::Stop,
        Err(iceoryx2::node::NodeWaitFailure::Interrupt) | Ok(()) => Pause::Elapsed,
    }
}

/// Live nodes of a swarm as `(name, pid)`.
pub fn alive_nodes(config: &Config) -> Result<Vec<(String, i32)>, IoxError> {
    let mut out = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Alive(view) = &state {
            if let Some(d) = view.details() {
                out.push((d.name().as_str().to_string(), d.process_id().value()));
            }
        }
        CallbackProgression::Continue
    })
    .map_err(ice("listing nodes"))?;
    Ok(out)
}

/// Removes what dead nodes of this swarm left behind (a crashed or SIGKILLed run), and
/// returns how many dead nodes were cleaned.
pub fn cleanup_dead_nodes(config: &Config) -> Result<usize, IoxError> {
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(ice("listing nodes"))?;
    let n = dead.len();
    for view in dead {
        // Another process may be cleaning the same node; that is fine.
        let _ = view.try_remove_stale_resources();
    }
    Ok(n)
}

/// Refuses to start when a live plant of the swarm exists (two swarms with one name would
/// cross their channels), after removing what dead nodes left behind; returns how many
/// dead nodes it cleaned.
pub fn claim_swarm(config: &Config, swarm_name: &str) -> Result<usize, IoxError> {
    let cleaned = cleanup_dead_nodes(config)?;
    let plants: Vec<String> = alive_nodes(config)?
        .iter()
        .filter(|(n, _)| n == PLANT_NODE)
        .map(|(n, pid)| format!("{n} (pid {pid})"))
        .collect();
    if !plants.is_empty() {
        return Err(IoxError::AlreadyRunning {
            name: swarm_name.to_string(),
            who: plants.join(", "),
        });
    }
    Ok(cleaned)
}

/// Refuses to start a second process under this node name in this swarm (e.g. two
/// `agent --id 3`), which would cross channels with the first; returns how many dead
/// nodes' resources it removed on the way.
pub fn claim_member(config: &Config, node_name: &str) -> Result<usize, IoxError> {
    let cleaned = cleanup_dead_nodes(config)?;
    if let Some((name, pid)) = alive_nodes(config)?
        .into_iter()
        .find(|(n, _)| n == node_name)
    {
        return Err(IoxError::MemberRunning { name, pid });
    }
    Ok(cleaned)
}

/// Releases a finished swarm's shared memory: removes what dead nodes left and, when no
/// node of the swarm is alive any more, the per-prefix management segment that iceoryx2
/// keeps across runs, and the tick latch a killed plant could not remove. Returns true when
/// nothing of the swarm is left.
pub fn release_swarm(config: &Config, swarm_name: &str) -> Result<bool, IoxError> {
    cleanup_dead_nodes(config)?;
    if !alive_nodes(config)?.is_empty() {
        return Ok(false);
    }
    // SAFETY: no node of this swarm's prefix is alive (checked just above), and the prefix
    // is the swarm's own, so no other process uses this iceoryx2 domain.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(config) }
        .map_err(ice("removing the management segment"))?;
    // The latch is a plain file beside iceoryx2's: the plant removes it on a clean stop,
    // and a SIGKILLed plant leaves it for this call.
    match std::fs::remove_file(crate::latch::path(swarm_name)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(IoxError::Iceoryx {
                what: format!(
                    "removing the tick latch {}",
                    crate::latch::path(swarm_name).display()
                ),
                detail: e.to_string(),
            })
        }
        _ => {}
    }
    Ok(true)
}

/// Retries `f` until it succeeds or `limit` has passed: opening a service that another
/// process is creating at the same moment fails for a short while (iceoryx2 reports it
/// as missing, or as being created), and a swarm of processes starting in any order must
/// ride that out, not die of it.
pub(crate) fn retrying<T, E: std::fmt::Debug>(
    what: &str,
    limit: Duration,
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<T, IoxError> {
    let start = std::time::Instant::now();
    let mut pause = Duration::from_millis(1);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if start.elapsed() >= limit => return Err(ice(what)(e)),
            Err(_) => {
                std::thread::sleep(pause);
                pause = (pause * 2).min(Duration::from_millis(100));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The observer stops on SIGTERM and only then: a pause that nothing cut short goes
    /// on, a termination request stops it once, and the pause after sleeps again.
    #[test]
    fn a_pause_stops_on_a_termination_request_only() {
        let swarm = format!("pause-test-{}", std::process::id());
        let config = config(&swarm).unwrap();
        let node = node(&config, "pauser").unwrap();
        // the first pause also installs iceoryx2's signal handler
        assert_eq!(pause(&node, Duration::from_millis(1)), Pause::Elapsed);
        // SAFETY: raise has no preconditions; iceoryx2's handler records SIGTERM instead
        // of ending the process.
        assert_eq!(unsafe { libc::raise(libc::SIGTERM) }, 0);
        assert_eq!(pause(&node, Duration::from_millis(1)), Pause::Stop);
        assert_eq!(pause(&node, Duration::from_millis(1)), Pause::Elapsed);
        drop(node);
        assert!(release_swarm(&config, &swarm).unwrap());
    }
}
