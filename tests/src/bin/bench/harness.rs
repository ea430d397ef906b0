//! What every measurement uses: the clock, CPU pinning, the payload, child processes,
//! histograms.

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use link_iceoryx2 as iox;
use serde_json::{json, Value};
use wire::{NeighbourMsg, MAX_STATE};

/// CLOCK_MONOTONIC in ns: one clock for every process of the machine, so that a
/// publisher's stamp and a subscriber's reading compare.
pub fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the struct we pass.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Pins this process to one CPU, so that every transport is measured with the same
/// placement (ping on CPU 0, echo on CPU 1): a blocking wake-up costs very different
/// times on the same core and across cores, and the scheduler would otherwise pick at
/// random between runs.
pub fn pin_to(cpu: usize) {
    let cpus = online_cpus();
    // SAFETY: sched_setaffinity on this process with a zeroed, then filled cpu_set_t.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu % cpus, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// CPUs online (not the affinity mask, which a pinned parent hands down to its children).
fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).unwrap_or(1).max(1)
}

/// Lets this process run on every CPU again.
pub fn unpin() {
    let cpus = online_cpus();
    // SAFETY: as in pin_to.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for c in 0..cpus {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// The swarm's neighbour message as a bench payload. The swarm's own link wraps its
/// messages the same way (crate `link-iceoryx2`); the bench measures iceoryx2 itself, so
/// it opens its own services with its own type.
#[derive(Debug, Clone, Copy)]
#[repr(transparent)]
pub struct Msg(pub NeighbourMsg);

// SAFETY: NeighbourMsg is repr(C) plain old data (bytemuck::Pod): no pointers, no padding,
// the same layout in both processes of a ping-pong, which run the same binary.
unsafe impl ZeroCopySend for Msg {
    unsafe fn type_name() -> &'static str {
        "formation-bench::NeighbourMsg"
    }
}

/// The payload of every hop, its tick field carrying the sequence number or a stamp.
pub fn msg(tick: u64) -> Msg {
    Msg(NeighbourMsg::new(1, tick, [0.5; MAX_STATE], 1.0))
}

/// The payload's bytes, as a socket sends them.
pub fn as_bytes(m: &Msg) -> &[u8] {
    bytemuck::bytes_of(&m.0)
}

/// The tick field of a payload received as bytes (its first 8 bytes).
pub fn tick_of(bytes: &[u8]) -> u64 {
    u64::from_ne_bytes(bytes[..8].try_into().expect("8 bytes"))
}

/// Err when a termination request (SIGINT, SIGTERM) arrived for this node.
pub fn terminated(node: &iox::SwarmNode) -> Result<()> {
    match node.wait(Duration::ZERO) {
        Ok(()) => Ok(()),
        Err(_) => bail!("interrupted by a termination signal"),
    }
}

/// One transport's measurement, deferred so that the list reads as a table.
pub type Measure<'a> = Box<dyn Fn() -> Result<Histogram<u64>> + 'a>;

/// Child processes killed (if still running) and reaped when the measurement ends,
/// however it ends.
pub struct Guard(pub Vec<Child>);

impl Drop for Guard {
    fn drop(&mut self) {
        for c in &mut self.0 {
            if c.try_wait().ok().flatten().is_none() {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
    }
}

/// Starts this binary again in a role (the echo of a ping-pong, a fan-out subscriber).
pub fn spawn_self(args: &[String]) -> Result<Child> {
    Command::new(std::env::current_exe()?)
        .args(args)
        .stdin(Stdio::null())
        .spawn()
        .context("spawning the echo process")
}

/// A histogram's row of the JSON contract (`one_hop.<transport>`).
pub fn summary_of(h: &Histogram<u64>) -> Value {
    json!({
        "p50_ns": h.value_at_quantile(0.5),
        "p90_ns": h.value_at_quantile(0.9),
        "p99_ns": h.value_at_quantile(0.99),
        "p999_ns": h.value_at_quantile(0.999),
        "max_ns": h.max(),
        "samples": h.len(),
    })
}

/// A histogram of ns, 1 ns to a minute, 3 significant digits.
pub fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("histogram bounds")
}
/// What the report says of the machine: CPUs, model, kernel.
pub fn machine() -> Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into());
    let nproc = std::thread::available_parallelism().map_or(0, |n| n.get());
    json!({ "nproc": nproc, "cpu": cpu, "kernel": kernel })
}

/// A JSON figure as f64 (NaN when absent, so that a missing row shows and fails its target).
pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// iceoryx2's errors implement `Debug` but not all of them `std::error::Error`: into
/// anyhow with their debug text.
pub trait OrDebug<T> {
    /// The error as `anyhow::Error` with its `Debug` text.
    fn or_debug(self) -> Result<T>;
}

impl<T, E: std::fmt::Debug> OrDebug<T> for std::result::Result<T, E> {
    fn or_debug(self) -> Result<T> {
        self.map_err(|e| anyhow::anyhow!("{e:?}"))
    }
}
