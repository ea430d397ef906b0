//! Wake-ups: one per receiver per tick in lockstep, each as cheap as the kernel allows.
//!
//! **Counting.** Without it every message wakes its receiver, so a follower with eight
//! parents is woken nine times a tick and the plant once per agent, and a tick becomes a
//! long chain of context switches. With it, a sender counts its message into the
//! receiver's slot (tick in the high 32 bits, count in the low 32) and rings only when its
//! message is the one that completes the receiver's tick: the count equals the receiver's
//! target (its live parents; for the plant, its expected commands). A member's own state
//! rings it always, since it must publish before its children (in a cycle of the graph,
//! its own parents) can go on: a member wakes at most twice a tick, the plant once.
//!
//! **Ringing.** The bell is a futex word in the same slot: ringing is an increment and,
//! only when the receiver sleeps, one `FUTEX_WAKE`; sleeping is one `FUTEX_WAIT` on the
//! value seen at the last wake-up. iceoryx2's own event (a Unix datagram socket per
//! listener) costs about seven system calls per wait and a socket buffer per
//! notification; on a tick that is a chain of wake-ups that is most of the tick
//! (BENCHMARKS.md measures both). The payloads still travel over iceoryx2; the slot only
//! decides who wakes whom.
//!
//! Nothing is lost: a receiver sleeps on the bell's value from *before* it last looked at
//! its channels, so a ring that came while it looked makes it return at once. A miscount
//! (a target that is briefly wrong after a fault, a message from a parent that came back)
//! delays a receiver by its wait slice at worst, never hangs it.

use std::fs::OpenOptions;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::PathBuf;
use std::sync::atomic::{fence, AtomicU32, AtomicU64, Ordering};
use std::time::Duration;

use memmap2::MmapMut;

/// One receiver's slot, a cache line of its own so that senders of different receivers
/// never contend.
#[repr(C, align(64))]
struct Slot {
    /// tick (low 32 bits) << 32 | arrivals of that tick
    arrivals: AtomicU64,
    /// arrivals that complete a tick; 0: not set yet, every arrival rings
    target: AtomicU32,
    /// the bell: bumped by every ring; the futex word a sleeping receiver waits on
    bell: AtomicU32,
    /// 1 while the receiver sleeps (a ring without a sleeper needs no system call)
    sleeping: AtomicU32,
    /// what this host's bridge knows of the receiver's process when it runs on another
    /// host (members, the plant), or of a host (the host slots): [`VIEW_UNKNOWN`],
    /// [`VIEW_ALIVE`], [`VIEW_GONE`]
    view: AtomicU32,
    /// a host slot: the age of that host's data on arrival here, µs (p50, p99, max; 0:
    /// none yet), as this host's bridge measures it
    age: [AtomicU32; 3],
    /// a member slot: the id of the process that writes the member's neighbour channel on
    /// this host (the member, or the bridge in its place; 0: none yet), so that its
    /// children follow a restarted writer at their next read instead of at their next
    /// look at the node list
    writer: AtomicU32,
}

/// [`Latch::view`]: nothing known (a local peer, or no word from its host yet).
pub const VIEW_UNKNOWN: u32 = 0;
/// [`Latch::view`]: its process runs (its host's bridge says so).
pub const VIEW_ALIVE: u32 = 1;
/// [`Latch::view`]: its process is gone, or its host is lost.
pub const VIEW_GONE: u32 = 2;

/// Slots of a swarm of `n` followers: the members `0..=n`, the plant `n + 1`, the bridge
/// `n + 2` (rung by every local send to a peer on another host), then one per host.
fn slots(n: usize) -> usize {
    n + 3 + topology::MAX_HOSTS
}

/// The bridge's slot in a swarm of `n` followers.
pub fn bridge_slot(n: usize) -> usize {
    n + 2
}

/// Host `h`'s slot (its [`Latch::view`] is the host's status) in a swarm of `n` followers.
pub fn host_slot(n: usize, h: usize) -> usize {
    n + 3 + h
}

const SLOT: usize = std::mem::size_of::<Slot>();

/// The slots of a swarm: `0..=N` for the members, `N + 1` for the plant. Public for the
/// benchmark, which measures a hop that waits on it.
pub struct Latch {
    map: MmapMut,
    slots: usize,
    path: PathBuf,
}

/// The latch file of a swarm, under its iceoryx2 prefix so that it lives and is cleaned
/// with the swarm's other shared-memory files.
pub fn path(swarm_name: &str) -> PathBuf {
    PathBuf::from(format!("/dev/shm/iox2_{swarm_name}_latch"))
}

fn futex(word: &AtomicU32, op: libc::c_int, val: u32, timeout: Option<Duration>) -> libc::c_long {
    let ts = timeout.map(|t| libc::timespec {
        tv_sec: t.as_secs() as libc::time_t,
        tv_nsec: libc::c_long::from(t.subsec_nanos() as i32),
    });
    let tsp = ts
        .as_ref()
        .map_or(std::ptr::null(), |t| t as *const libc::timespec);
    // SAFETY: `word` is a live, aligned 32-bit atomic in a shared mapping (a process-shared
    // futex, so no FUTEX_PRIVATE_FLAG); the kernel only reads it and the timespec.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), op, val, tsp, 0usize, 0u32) }
}

impl Latch {
    /// The plant creates (or resets) the latch of a swarm of `n` followers. Resetting keeps
    /// the file, so a member that mapped a latch left by a crashed run shares this one.
    pub fn create(swarm_name: &str, n: usize) -> std::io::Result<Self> {
        let path = path(swarm_name);
        let slots = slots(n);
        // owner only, as iceoryx2 makes its own files: another user must not ring or
        // count for the swarm
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(&path)?;
        file.set_permissions(std::fs::Permissions::from_mode(0o600))?;
        file.set_len((slots * SLOT) as u64)?;
        Ok(Self {
            map: Self::map(&file)?,
            slots,
            path,
        })
    }

    /// A member opens the latch the plant created; None while there is none (the plant
    /// has not started) or it is of another swarm size.
    pub fn open(swarm_name: &str, n: usize) -> Option<Self> {
        let path = path(swarm_name);
        let slots = slots(n);
        let file = OpenOptions::new().read(true).write(true).open(&path).ok()?;
        if file.metadata().ok()?.len() != (slots * SLOT) as u64 {
            return None;
        }
        Some(Self {
            map: Self::map(&file).ok()?,
            slots,
            path,
        })
    }

    fn map(file: &std::fs::File) -> std::io::Result<MmapMut> {
        // SAFETY: a shared mapping of a file only the swarm's processes open; every access
        // goes through the atomics of `Slot` (no torn value, every bit pattern valid), and
        // the mapping lives as long as `Latch`, which owns it.
        unsafe { MmapMut::map_mut(file) }
    }

    /// Removes the latch file (the plant, at the end of a run; mappings stay valid).
    pub fn remove(&self) {
        let _ = std::fs::remove_file(&self.path);
    }

    fn slot(&self, r: usize) -> &Slot {
        assert!(r < self.slots, "latch slot {r} of {}", self.slots);
        // SAFETY: the mapping holds `slots` slots and is page-aligned, so each slot is
        // 64-byte aligned; every bit pattern of the atomics is valid.
        unsafe { &*(self.map.as_ptr() as *const Slot).add(r) }
    }

    /// Sets receiver `r`'s target: this many arrivals complete its tick.
    pub fn expect(&self, r: usize, n: usize) {
        self.slot(r).target.store(n as u32, Ordering::Release);
    }

    /// Counts an arrival of tick `k` at receiver `r`; true when it completes r's tick (the
    /// sender should then ring), or when r has set no target yet. An arrival of an older
    /// tick than the slot's counts for nothing; one of a newer tick starts its count.
    pub fn arrive(&self, r: usize, k: u64) -> bool {
        let s = self.slot(r);
        let k32 = k as u32;
        let mut cur = s.arrivals.load(Ordering::Acquire);
        loop {
            let ahead = k32.wrapping_sub((cur >> 32) as u32) as i32;
            let next = match ahead {
                0 => cur + 1,
                a if a > 0 => (u64::from(k32) << 32) | 1,
                _ => return false,
            };
            match s
                .arrivals
                .compare_exchange_weak(cur, next, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => {
                    let target = s.target.load(Ordering::Acquire);
                    return target == 0 || (next as u32) == target;
                }
                Err(v) => cur = v,
            }
        }
    }

    /// Whether receiver `r` has its target of arrivals of tick `k`.
    pub fn complete(&self, r: usize, k: u64) -> bool {
        let s = self.slot(r);
        let cur = s.arrivals.load(Ordering::Acquire);
        let target = s.target.load(Ordering::Acquire);
        (cur >> 32) as u32 == k as u32 && cur as u32 >= target
    }

    /// Rings receiver `r`'s bell: it wakes if it sleeps, and returns at once from its
    /// next sleep if it does not.
    pub fn ring(&self, r: usize) {
        let s = self.slot(r);
        s.bell.fetch_add(1, Ordering::SeqCst);
        // pairs with the fence in `sleep`: either the sleeper sees the new bell value, or
        // this sees it sleeping and wakes it
        fence(Ordering::SeqCst);
        if s.sleeping.load(Ordering::SeqCst) != 0 {
            futex(&s.bell, libc::FUTEX_WAKE, u32::MAX, None);
        }
    }

    /// Sets what is known of receiver `r`'s process (or of a host): the bridge's part.
    pub fn set_view(&self, r: usize, view: u32) {
        self.slot(r).view.store(view, Ordering::Release);
    }

    /// Says that process `pid` writes member `r`'s neighbour channel on this host.
    pub fn set_writer(&self, r: usize, pid: u32) {
        self.slot(r).writer.store(pid, Ordering::Release);
    }

    /// The process that last said it writes member `r`'s neighbour channel (0: none).
    pub fn writer(&self, r: usize) -> u32 {
        self.slot(r).writer.load(Ordering::Acquire)
    }

    /// Sets the age figures of host slot `r` (p50, p99, max, µs).
    pub fn set_age(&self, r: usize, age: [u32; 3]) {
        for (a, v) in self.slot(r).age.iter().zip(age) {
            a.store(v, Ordering::Release);
        }
    }

    /// The age figures of host slot `r`; None before any data came.
    pub fn age(&self, r: usize) -> Option<[u32; 3]> {
        let a = &self.slot(r).age;
        let v = [0, 1, 2].map(|i| a[i].load(Ordering::Acquire));
        (v[2] > 0).then_some(v)
    }

    /// What this host's bridge last said of receiver `r` (or of a host).
    pub fn view(&self, r: usize) -> u32 {
        self.slot(r).view.load(Ordering::Acquire)
    }

    /// The bell's value now: what a receiver remembers when it wakes, and sleeps on next.
    pub fn bell(&self, r: usize) -> u32 {
        self.slot(r).bell.load(Ordering::SeqCst)
    }

    /// Sleeps on receiver `r`'s bell until it rings (it rang since it read `seen`: at
    /// once), a signal arrives, or `timeout` passes. Returns the bell's value on waking.
    pub fn sleep(&self, r: usize, seen: u32, timeout: Duration) -> u32 {
        let s = self.slot(r);
        s.sleeping.store(1, Ordering::SeqCst);
        fence(Ordering::SeqCst);
        if s.bell.load(Ordering::SeqCst) == seen {
            // returns at once if the bell moved in between (EAGAIN), else on a wake, a
            // signal (EINTR) or the timeout: all of them mean "look again"
            futex(&s.bell, libc::FUTEX_WAIT, seen, Some(timeout));
        }
        s.sleeping.store(0, Ordering::SeqCst);
        s.bell.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn the_arrival_that_completes_a_tick_rings_once() {
        let name = format!("latch-test-{}", std::process::id());
        let plant = Latch::create(&name, 3).unwrap();
        let member = Latch::open(&name, 3).expect("opened");
        assert!(
            Latch::open(&name, 4).is_none(),
            "another size is not this swarm's"
        );
        member.expect(2, 3);
        // tick 7: state and two parents; only the third rings
        assert!(!plant.arrive(2, 7));
        assert!(!member.arrive(2, 7));
        assert!(member.arrive(2, 7));
        // a fourth (a parent that came back) does not ring again
        assert!(!member.arrive(2, 7));
        // an old tick counts for nothing; a new tick starts over
        assert!(!member.arrive(2, 6));
        assert!(!plant.arrive(2, 8));
        member.expect(2, 2);
        assert!(!member.complete(2, 8));
        assert!(member.arrive(2, 8));
        assert!(member.complete(2, 8) && !member.complete(2, 9));
        // no target yet: every arrival rings; slots are independent
        assert!(plant.arrive(4, 8));
        assert!(plant.arrive(4, 8));
        plant.remove();
        assert!(!path(&name).exists());
    }

    #[test]
    fn ticks_wrap_around_32_bits() {
        let name = format!("latch-wrap-{}", std::process::id());
        let l = Latch::create(&name, 1).unwrap();
        l.expect(0, 1);
        // a long run walks the slot's tick up in steps far below 2^31
        for k in [1u64 << 30, 1 << 31, 3 << 30, (1 << 32) - 5, (1 << 32) + 5] {
            assert!(l.arrive(0, k), "tick {k} is newer than the one before");
            assert!(!l.arrive(0, k - 1), "tick {} is older", k - 1);
        }
        l.remove();
    }

    #[test]
    fn a_ring_before_the_sleep_is_not_lost_and_one_during_it_wakes() {
        let name = format!("latch-bell-{}", std::process::id());
        let l = Latch::create(&name, 1).unwrap();
        // a sleep the ring did not end lasts `LONG` at least (a futex timeout never ends
        // early), so "woken" is "back before `LONG`": no guess at how fast a busy machine is
        const LONG: Duration = Duration::from_secs(30);
        let seen = l.bell(1);
        l.ring(1);
        let t = Instant::now();
        let now = l.sleep(1, seen, LONG);
        assert!(t.elapsed() < LONG, "rang before the sleep");
        assert_eq!(now, seen.wrapping_add(1));
        // nothing rings: the timeout ends the sleep
        let t = Instant::now();
        assert_eq!(l.sleep(1, now, Duration::from_millis(30)), now);
        assert!(t.elapsed() >= Duration::from_millis(25));
        // a ring from another thread while asleep: it rings once the receiver says it
        // sleeps (not after a pause that is meant to be long enough), so the ring takes
        // the path that wakes a sleeper
        let other = Latch::open(&name, 1).unwrap();
        let ringer = std::thread::spawn(move || {
            let until = Instant::now() + LONG;
            while other.slot(1).sleeping.load(Ordering::SeqCst) == 0 {
                assert!(Instant::now() < until, "the receiver never went to sleep");
                std::thread::yield_now();
            }
            other.ring(1);
        });
        let t = Instant::now();
        assert_eq!(l.sleep(1, now, LONG), now.wrapping_add(1));
        assert!(t.elapsed() < LONG, "the ring woke it");
        ringer.join().unwrap();
        l.remove();
    }
}
