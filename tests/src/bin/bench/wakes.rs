//! The wake-up floor of a lockstep tick: the swarm's own pattern of sleeps and rings, on
//! the same graph and with the same latch (`link_iceoryx2::latch`), but nothing else: no
//! iceoryx2 message, no law, no record. One process per member and a plant, as in the
//! swarm; each tick the plant rings every member (its "state"), each member counts its
//! "message" into each child's slot (ringing the child whose tick it completes), waits
//! until its own parents are all in, and counts its "command" into the plant's slot; the
//! plant waits for the last. What the swarm's lockstep tick costs beyond this is the
//! channels, the laws and the record; this much is the scheduling of N + 2 processes on
//! this machine's cores, which no channel can take away.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use link_iceoryx2::latch::Latch;
use serde_json::{json, Value};
use topology::generate::RandomSwarm;
use topology::Protocol;

use crate::harness::{spawn_self, Guard};
use crate::shm::map_zeroed;

/// How long a sleeper sleeps at most before it looks again (as the swarm's wait slice).
const SLICE: Duration = Duration::from_millis(10);

/// The tick the plant has "sent" (raw shared memory beside the latch): what a member's
/// state message would carry.
#[repr(C, align(64))]
struct Ctl {
    /// the tick every member may start (0: not started; tick k is stored as k + 1)
    tick: AtomicU64,
    /// members that have opened the latch
    joined: AtomicU64,
}

fn ctl_path(name: &str) -> PathBuf {
    PathBuf::from(format!("/dev/shm/formation-bench-{name}-wake"))
}

fn ctl(name: &str, create: bool) -> Result<&'static Ctl> {
    // SAFETY: Ctl is atomics only, valid as zeros, shared through them.
    unsafe { map_zeroed(&ctl_path(name), create) }
}

/// Sleeps on `r`'s bell until `done` holds (looking again after every ring or slice).
fn wait_until(latch: &Latch, r: usize, seen: &mut u32, done: impl Fn() -> bool) {
    while !done() {
        let now = latch.bell(r);
        *seen = if now != *seen {
            now
        } else {
            latch.sleep(r, now, SLICE)
        };
    }
}

/// Member ids, one list per member `0..=n`.
type PerMember = Vec<Vec<usize>>;

/// The graph's parents and children of every member `0..=n`.
fn edges(g: &RandomSwarm) -> Result<(PerMember, PerMember)> {
    let swarm = topology::Swarm::parse(&g.to_toml(), std::path::Path::new("random.toml"))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let n = swarm.n();
    let parents = (0..=n).map(|i| swarm.graph.in_neighbours(i)).collect();
    let children = (0..=n).map(|j| swarm.graph.children(j)).collect();
    Ok((parents, children))
}

/// One member of the floor (`bench wake-member`): `ticks` ticks of the swarm's wake-ups.
pub fn wake_member(name: &str, n: usize, seed: u64, id: usize, ticks: u64) -> Result<()> {
    let g = RandomSwarm::new(name, n, seed, Protocol::Adaptive);
    let (parents, children) = edges(&g)?;
    let ctl = ctl(name, false)?;
    let latch = Latch::open(name, n).context("the floor's latch")?;
    latch.expect(id, parents[id].len());
    let mut seen = latch.bell(id);
    ctl.joined.fetch_add(1, Ordering::AcqRel);
    for k in 0..ticks {
        // the own state
        wait_until(&latch, id, &mut seen, || {
            ctl.tick.load(Ordering::Acquire) > k
        });
        // the message to the children
        for &c in &children[id] {
            if latch.arrive(c, k) {
                latch.ring(c);
            }
        }
        // every parent's message
        if !parents[id].is_empty() {
            wait_until(&latch, id, &mut seen, || latch.complete(id, k));
        }
        // the command
        if latch.arrive(n + 1, k) {
            latch.ring(n + 1);
        }
    }
    Ok(())
}

/// The floor of random graph `seed` with `n` followers over `ticks` ticks: ticks per
/// second and the machine's context switches per process per tick.
pub fn wake_floor(n: usize, seed: u64, ticks: u64) -> Result<Value> {
    let name = format!("bench-{}-wake-n{n}-s{seed}", std::process::id());
    let ctl = ctl(&name, true)?;
    let latch = Latch::create(&name, n)?;
    latch.expect(n + 1, n + 1);
    let mut members = Guard(Vec::new());
    for id in 0..=n {
        members.0.push(spawn_self(&[
            "wake-member".into(),
            "--name".into(),
            name.clone(),
            "--n".into(),
            n.to_string(),
            "--seed".into(),
            seed.to_string(),
            "--id".into(),
            id.to_string(),
            "--ticks".into(),
            ticks.to_string(),
        ])?);
    }
    let start = Instant::now();
    while ctl.joined.load(Ordering::Acquire) < (n + 1) as u64 {
        if start.elapsed() > Duration::from_secs(60) {
            bail!("the floor's members did not all start");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let plant = n + 1;
    let mut seen = latch.bell(plant);
    let ctxt0 = crate::swarm::context_switches();
    let t0 = Instant::now();
    for k in 0..ticks {
        ctl.tick.store(k + 1, Ordering::Release);
        for i in 0..=n {
            latch.ring(i);
        }
        wait_until(&latch, plant, &mut seen, || latch.complete(plant, k));
    }
    let wall = t0.elapsed().as_secs_f64();
    let ctxt = crate::swarm::context_switches().saturating_sub(ctxt0);
    for c in &mut members.0 {
        let st = c.wait()?;
        if !st.success() {
            bail!("a member of the floor failed: {st}");
        }
    }
    latch.remove();
    let _ = std::fs::remove_file(ctl_path(&name));
    Ok(json!({
        "ticks": ticks,
        "ticks_per_s": ticks as f64 / wall,
        "context_switches_per_process_per_tick": ctxt as f64 / ticks as f64 / (n as f64 + 2.0),
    }))
}
