//! The `main` of every process binary of the workspace: the same prologue (a panic ends the whole
//! process, a closed pipe ends it quietly) and the same epilogue (the error chain on
//! stderr after the program's name, exit status 1) written once.
//!
//! It lives here, in the graph file's crate, because this is the one crate every binary
//! links: `topology` itself, whose command cannot depend on `link-iceoryx2` (that crate
//! depends on this one), as well as the swarm's processes. The logging set-up is not part
//! of it: it needs the parsed command line (`--log`) and the `tracing` subscriber, so the
//! process bodies call `swarm_shell::init_logging` themselves.

use std::fmt::Display;
use std::process::{ExitCode, Termination};

/// What a closed pipe or socket does to the process.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sigpipe {
    /// The default SIGPIPE that Rust ignores, restored: a closed pipe ends the process
    /// quietly, as Unix tools do (`plant-sim in-process g | head -3`), instead of a panic on
    /// the next print.
    Quiet,
    /// SIGPIPE stays ignored: a write to a closed socket returns EPIPE. For the processes
    /// that talk Zenoh (the bridge), whose peers may go at any time (a host that ended or
    /// was cut): the default SIGPIPE would kill them silently.
    Ignored,
}

/// Runs `body` as the whole of a process's `main`: first the panic hook and the SIGPIPE
/// disposition (before any thread or output exists), then the body; its error goes to
/// stderr as `program: error: cause: ...` (the alternate form, which for `anyhow` is the
/// whole chain) with exit status 1. A body that sets its own exit status returns it as its
/// `Ok` value (any [`Termination`]: `()` is status 0).
pub fn main<T: Termination, E: Display>(
    program: &str,
    sigpipe: Sigpipe,
    body: impl FnOnce() -> Result<T, E>,
) -> ExitCode {
    abort_on_panic();
    if sigpipe == Sigpipe::Quiet {
        quiet_sigpipe();
    }
    match body() {
        Ok(t) => t.report(),
        Err(e) => {
            eprintln!("{program}: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Lets a closed pipe end the process quietly, as Unix tools do, instead of a panic on
/// the next print: restores the default SIGPIPE that Rust ignores. [`main`] calls it
/// first thing (with [`Sigpipe::Quiet`]), before any thread or output exists.
pub fn quiet_sigpipe() {
    // SAFETY: called before any other thread exists; signal(2) only changes a disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Ends the whole process on a panic in any thread, after the usual message: a swarm
/// process that lost a thread must die at once, so that its peers see its node gone
/// (dead-node detection) instead of talking to a process half-way through a tick. This is
/// `panic = "abort"` for the process binaries, set here rather than in the release
/// profile so that the test harness, which needs unwinding, shares the release build of
/// every dependency instead of building them all a second time. [`main`] calls it first.
pub fn abort_on_panic() {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        report(info);
        std::process::abort();
    }));
}
