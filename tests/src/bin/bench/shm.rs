//! Raw shared-memory ping-pong: the physical limit of a cross-core cache-line exchange.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use hdrhistogram::Histogram;

use crate::harness::{as_bytes, hist, msg, spawn_self, tick_of, Guard};

#[repr(C, align(64))]
/// A sequence number alone on its cache line, so that the two sides never share one.
pub struct Line {
    /// the number
    pub seq: AtomicU64,
    _pad: [u8; 56],
}

/// A message buffer in the shared mapping. One process writes it and the other reads it,
/// in turns that the `seq` atomics order (a release store after the write, an acquire load
/// before the read); the `UnsafeCell` is what makes writing through the shared reference
/// to the mapping sound.
#[repr(transparent)]
struct Bytes(std::cell::UnsafeCell<[u8; 128]>);

impl Bytes {
    fn write(&self, src: &[u8]) {
        let n = src.len().min(128);
        // SAFETY: the buffer is 128 bytes of our live mapping; the peer does not touch it
        // until the release store that follows this write.
        unsafe { std::ptr::copy_nonoverlapping(src.as_ptr(), self.0.get().cast::<u8>(), n) };
    }

    fn read(&self) -> [u8; 128] {
        // SAFETY: as in `write`: read only after the acquire load of the peer's store.
        unsafe { self.0.get().read() }
    }
}

#[repr(C)]
/// The shared mapping: each side's sequence number and payload, and the echo's ready flag.
struct Shared {
    ping: Line,
    pong: Line,
    ready: Line,
    payload_ping: Bytes,
    payload_pong: Bytes,
}

/// Maps the 4096-byte file at `path` shared (created by the ping side).
fn map_shared(path: &Path, create: bool) -> Result<&'static Shared> {
    // SAFETY: Shared is atomics and byte buffers, valid as zeros, and only accessed
    // through atomics and byte copies ordered by them.
    unsafe { map_zeroed(path, create) }
}

/// Maps the file at `path` (created when `create`) shared, sized to hold a `T` in whole
/// pages, for the life of the process.
///
/// # Safety
/// A `T` must be valid as all zero bytes (a fresh file) and safe to share between
/// processes: only atomics and interior mutability ordered by them.
pub unsafe fn map_zeroed<T>(path: &Path, create: bool) -> Result<&'static T> {
    use std::os::fd::AsRawFd;
    let len = std::mem::size_of::<T>().next_multiple_of(4096);
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(create)
        .truncate(false)
        .open(path)?;
    f.set_len(len as u64)?;
    // SAFETY: a fresh shared mapping of the whole file, page-aligned (so aligned for any
    // T up to a page); a T fits; the mapping lives until the process exits.
    unsafe {
        let p = libc::mmap(
            std::ptr::null_mut(),
            len,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_SHARED,
            f.as_raw_fd(),
            0,
        );
        if p == libc::MAP_FAILED {
            bail!("mmap failed");
        }
        Ok(&*(p as *const T))
    }
}

/// One hop over two cache lines of raw shared memory, busy-polled both ways: the
/// physical floor of any shared-memory transport on this machine.
pub fn shm_pingpong(warmup: usize, samples: usize) -> Result<Histogram<u64>> {
    let path = PathBuf::from(format!("/dev/shm/formation-bench-{}", std::process::id()));
    let sh = map_shared(&path, true)?;
    let _child = Guard(vec![spawn_self(&[
        "echo".into(),
        "--transport".into(),
        "shm_pingpong".into(),
        "--name".into(),
        path.display().to_string(),
    ])?]);
    let start = Instant::now();
    while sh.ready.seq.load(Ordering::Acquire) == 0 {
        if start.elapsed() > Duration::from_secs(10) {
            bail!("the echo process never mapped the segment");
        }
        std::hint::spin_loop();
    }
    let mut h = hist();
    let mut m = msg(0);
    for i in 1..=(warmup + samples) as u64 {
        let t0 = Instant::now();
        m.0.tick = i;
        sh.payload_ping.write(as_bytes(&m));
        sh.ping.seq.store(i, Ordering::Release);
        while sh.pong.seq.load(Ordering::Acquire) != i {
            std::hint::spin_loop();
        }
        if tick_of(&sh.payload_pong.read()) != i {
            bail!("shm payload mismatch");
        }
        if i as usize > warmup {
            h.record((t0.elapsed().as_nanos() as u64 / 2).max(1))?;
        }
    }
    sh.ping.seq.store(u64::MAX, Ordering::Release);
    let _ = std::fs::remove_file(&path);
    Ok(h)
}

/// The echo side: copies each payload back until the stop sequence number.
pub fn shm_echo(path: &str) -> Result<()> {
    let sh = map_shared(Path::new(path), false)?;
    sh.ready.seq.store(1, Ordering::Release);
    let mut last = 0;
    loop {
        let s = sh.ping.seq.load(Ordering::Acquire);
        if s == u64::MAX {
            return Ok(());
        }
        if s != last {
            // copy the payload back, as a subscriber that reads the message would
            let buf = sh.payload_ping.read();
            sh.payload_pong.write(&buf[..72]);
            sh.pong.seq.store(s, Ordering::Release);
            last = s;
        }
        std::hint::spin_loop();
    }
}
