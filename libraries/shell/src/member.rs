//! The shell of a member process (the leader, an agent): claim the node name, open the
//! host's link, run the protocol in the file's mode, and its errors. The `agent` and
//! `leader` binaries are this plus the controller they fly.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use thiserror::Error;
use topology::{Mode, Swarm};
use wire::member::{Controller, Member, MemberOptions};
use wire::{member_name, ProtocolError};

use link_iceoryx2::{
    claim_member, config, node, release_swarm, restrict_to_owner, IoxError, IoxMember, WaitMode,
};

use crate::placement::{allowed_cpus, pin, place, CpuSpec};
use crate::{init_logging, startup_timeout};

/// The command line of a member process (the leader, an agent).
#[derive(clap::Args, Debug, Clone)]
pub struct MemberArgs {
    /// the swarm's graph file
    #[arg(long)]
    pub graph: PathBuf,
    /// busy-poll instead of blocking on events (latency runs only: burns a core)
    #[arg(long)]
    pub spin: bool,
    /// run against the wall clock (also `mode = "realtime"` in the graph file)
    #[arg(long)]
    pub realtime: bool,
    /// seconds to wait for the plant's first state (at least the plant's own start-up
    /// timeout, so that members may start before the plant)
    #[arg(long, default_value = "60", value_parser = startup_timeout)]
    pub startup_timeout: Duration,
    /// CPUs to run on: auto (one core for a small swarm, all for a large one), none, or a
    /// list such as 0 or 0,1 or 0-3; every process of a swarm must be given the same
    #[arg(long, default_value = "auto")]
    pub cpus: CpuSpec,
    /// write the log here instead of stderr
    #[arg(long)]
    pub log: Option<PathBuf>,
}

/// Why a member process stopped.
#[derive(Debug, Error)]
pub enum ShellError {
    /// Setting up iceoryx2 failed.
    #[error(transparent)]
    Iceoryx(#[from] IoxError),
    /// The protocol stopped.
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
}

impl From<wire::LinkError> for ShellError {
    fn from(e: wire::LinkError) -> Self {
        ShellError::Protocol(e.into())
    }
}

/// Runs member `id` of `swarm` over iceoryx2 with the controller `ctl` until the plant says
/// stop; returns the commands it sent.
pub fn run_member(
    args: &MemberArgs,
    swarm: &Swarm,
    id: usize,
    ctl: &mut dyn Controller,
) -> Result<u64, ShellError> {
    let result = fly_member(args, swarm, id, ctl);
    // this member's node is gone by now; the last process of the swarm to leave (after a
    // plant that died, say) frees what the swarm left in shared memory, dead nodes first
    if let Ok(config) = config(&swarm.name) {
        let _ = release_swarm(&config, &swarm.name);
    }
    result
}

/// [`run_member`] up to the member's end, its node dropped on return.
fn fly_member(
    args: &MemberArgs,
    swarm: &Swarm,
    id: usize,
    ctl: &mut dyn Controller,
) -> Result<u64, ShellError> {
    let name = member_name(id);
    let config = config(&swarm.name)?;
    let cleaned = claim_member(&config, &name)?;
    if cleaned > 0 {
        tracing::warn!(
            cleaned,
            "removed resources of dead processes of an earlier run"
        );
    }
    let node = node(&config, &name)?;
    restrict_to_owner(&swarm.name);
    let mode = if args.spin {
        WaitMode::Spin
    } else {
        WaitMode::Blocking
    };
    let link = IoxMember::open(node, config, swarm, id, mode)?;
    let opts = MemberOptions {
        startup_timeout: args.startup_timeout,
    };
    let mut member = Member::new(link, swarm, id, opts)?;
    tracing::info!(
        parents = ?swarm.graph.in_neighbours(id),
        children = ?swarm.graph.children(id),
        "{name} joined swarm {:?}",
        swarm.name
    );
    let commands = match swarm.run_mode(args.realtime) {
        Mode::Realtime => member.run_realtime(ctl)?,
        Mode::Lockstep | Mode::InProcess => member.run_lockstep(ctl)?,
    };
    // a run of T ticks has T + 1 commands: ticks 0 to T
    tracing::info!(commands, rejected = ?member.rejected, "run finished: {commands} commands sent");
    Ok(commands)
}

/// The whole `main` of a member process: logging, the graph file, the member's id
/// (`pick_id` checks it against the file), its controller (`make`), the run, and an exit
/// status with a message that says what went wrong.
pub fn member_main(
    program: &str,
    args: &MemberArgs,
    pick_id: impl FnOnce(&Swarm) -> Result<usize, String>,
    make: impl FnOnce(&Swarm, usize) -> Result<Box<dyn Controller>, String>,
) -> ExitCode {
    if let Err(e) = init_logging(args.log.as_deref()) {
        eprintln!("{program}: cannot open the log file: {e}");
        return ExitCode::from(1);
    }
    let swarm = match Swarm::load(&args.graph) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("{e}");
            return ExitCode::from(1);
        }
    };
    let result = pick_id(&swarm).and_then(|id| {
        let placement = place(&args.cpus, &swarm.name, swarm.n(), &allowed_cpus());
        pin(&placement.members[id])?;
        let mut ctl = make(&swarm, id)?;
        run_member(args, &swarm, id, ctl.as_mut())
            .map_err(|e| format!("{} of swarm {:?}: {e}", member_name(id), swarm.name))
    });
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("{program}: {e}");
            ExitCode::from(1)
        }
    }
}
