//! `bench`: communication latency and swarm scaling, every figure next to its baseline
//! measured in the same run on the same machine. Run it through
//! `scripts/bench-latency.sh`, which builds in release mode and regenerates BENCHMARKS.md.
//!
//! One hop is measured as half the round trip of a ping-pong between two processes with the
//! payload the swarm really sends ([`NeighbourMsg`], 72 bytes), so every transport is timed
//! by one clock in one process. Fan-out is one-way: the publisher stamps CLOCK_MONOTONIC
//! (shared by all processes of the machine) into the payload's tick field.

use std::io::Write as _;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use link_iceoryx2 as iox;
use serde_json::{json, Value};
use swarm_tests::{spawn_swarm_with, Procs};
use topology::generate::RandomSwarm;
use topology::Protocol;
use wire::{NeighbourMsg, MAX_STATE};

#[derive(Parser)]
#[command(about = "Latency and scaling benchmarks of the formation swarm")]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Role>,
    /// fewer samples and swarm sizes (under two minutes)
    #[arg(long)]
    quick: bool,
    /// one-hop samples per transport (after warm-up); overrides the default
    #[arg(long)]
    samples: Option<usize>,
    /// fan-out messages per K
    #[arg(long)]
    fanout_samples: Option<usize>,
    /// swarm sizes N to run, comma separated
    #[arg(long, value_delimiter = ',')]
    sizes: Option<Vec<usize>>,
    /// simulated seconds per swarm run
    #[arg(long)]
    swarm_seconds: Option<f64>,
    /// write the results here (JSON)
    #[arg(long, default_value = "bench.json")]
    out: PathBuf,
    /// regenerate this markdown report
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// measure nothing: write the markdown report from the results of an earlier run
    #[arg(long)]
    from: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Role {
    /// A large swarm in real time at 1 kHz, commanding every tick against `[laws]
    /// control_period` (scripts/bench-control-period.sh): missed commands, CPU, context
    /// switches, and each run's error next to its own in-process reference
    ControlPeriod {
        /// followers
        #[arg(long, default_value_t = 64)]
        n: usize,
        /// simulated (= wall) seconds per run
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
        /// the control period to compare with commanding every tick, s
        #[arg(long, default_value_t = 0.01)]
        period: f64,
    },
    /// (internal) the echo side of a one-hop ping-pong
    Echo {
        #[arg(long)]
        transport: String,
        #[arg(long)]
        name: String,
        #[arg(long)]
        peer: Option<String>,
    },
    /// (internal) one subscriber of the fan-out benchmark
    FanoutSub {
        #[arg(long)]
        name: String,
        #[arg(long)]
        k: usize,
        #[arg(long)]
        out: PathBuf,
    },
}

fn mono_ns() -> u64 {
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
fn pin_to(cpu: usize) {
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
fn unpin() {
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
struct Msg(NeighbourMsg);

// SAFETY: NeighbourMsg is repr(C) plain old data (bytemuck::Pod): no pointers, no padding,
// the same layout in both processes of a ping-pong, which run the same binary.
unsafe impl ZeroCopySend for Msg {
    unsafe fn type_name() -> &'static str {
        "formation-bench::NeighbourMsg"
    }
}

fn msg(tick: u64) -> Msg {
    Msg(NeighbourMsg::new(1, tick, [0.5; MAX_STATE], 1.0))
}

fn as_bytes(m: &Msg) -> &[u8] {
    bytemuck::bytes_of(&m.0)
}

fn tick_of(bytes: &[u8]) -> u64 {
    u64::from_ne_bytes(bytes[..8].try_into().expect("8 bytes"))
}

/// Err when a termination request (SIGINT, SIGTERM) arrived for this node.
fn terminated(node: &iox::SwarmNode) -> Result<()> {
    match node.wait(Duration::ZERO) {
        Ok(()) => Ok(()),
        Err(_) => bail!("interrupted by a termination signal"),
    }
}

/// One transport's measurement, deferred so that the list reads as a table.
type Measure<'a> = Box<dyn Fn() -> Result<Histogram<u64>> + 'a>;

struct Guard(Vec<Child>);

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

fn spawn_self(args: &[String]) -> Result<Child> {
    Command::new(std::env::current_exe()?)
        .args(args)
        .stdin(Stdio::null())
        .spawn()
        .context("spawning the echo process")
}

fn summary_of(h: &Histogram<u64>) -> Value {
    json!({
        "p50_ns": h.value_at_quantile(0.5),
        "p90_ns": h.value_at_quantile(0.9),
        "p99_ns": h.value_at_quantile(0.99),
        "p999_ns": h.value_at_quantile(0.999),
        "max_ns": h.max(),
        "samples": h.len(),
    })
}

fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("histogram bounds")
}

// ---------------------------------------------------------------------------------------
// iceoryx2 ping-pong

/// How an iceoryx2 hop is sent and waited for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Flavor {
    /// the swarm's settings (its config, 4-sample buffers, loan and send), busy-polling
    Spin,
    /// the same, then an iceoryx2 event notification the receiver blocks on
    Blocking,
    /// the same, then a ring of the receiver's bell in a latch (crate link-iceoryx2), on
    /// which the receiver sleeps: how the swarm's processes wait
    Latch,
    /// iceoryx2's own publish-subscribe benchmark: its default config, one publisher,
    /// history 0, buffer 1, safe overflow, loan and send, busy-polling
    Floor,
}

impl Flavor {
    fn name(self) -> &'static str {
        match self {
            Flavor::Spin => "iceoryx2_spin",
            Flavor::Blocking => "iceoryx2_blocking",
            Flavor::Latch => "iceoryx2_latch",
            Flavor::Floor => "iceoryx2_floor",
        }
    }

    fn of(name: &str) -> Option<Self> {
        [Flavor::Spin, Flavor::Blocking, Flavor::Latch, Flavor::Floor]
            .into_iter()
            .find(|f| f.name() == name)
    }
}

struct IoxPort {
    node: Node<ipc::Service>,
    flavor: Flavor,
    tx: iceoryx2::port::publisher::Publisher<ipc::Service, Msg, ()>,
    rx: iceoryx2::port::subscriber::Subscriber<ipc::Service, Msg, ()>,
    notify: iceoryx2::port::notifier::Notifier<ipc::Service>,
    listen: iceoryx2::port::listener::Listener<ipc::Service>,
    /// the latch of the pair (slot 0: ping, 1: pong) and this side's slot
    latch: Option<(iox::latch::Latch, usize)>,
    seen: std::cell::Cell<u32>,
    _keep: Vec<Box<dyn std::any::Any>>,
}

fn iox_port(name: &str, me: &str, other: &str, flavor: Flavor) -> Result<IoxPort> {
    let mut config = iox::config(name)?;
    let buffer = if flavor == Flavor::Floor {
        // iceoryx2's own defaults, the swarm's prefix aside
        config.defaults.publish_subscribe = iceoryx2::config::Config::default()
            .defaults
            .publish_subscribe;
        1
    } else {
        4
    };
    let node = iox::node(&config, me)?;
    let pubsub = |dir: &str| -> Result<_> {
        node.service_builder(&ServiceName::new(&format!("bench/{dir}"))?)
            .publish_subscribe::<Msg>()
            .max_publishers(1)
            .max_subscribers(1)
            .history_size(0)
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(buffer)
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))
    };
    let event = |dir: &str| -> Result<_> {
        node.service_builder(&ServiceName::new(&format!("bench/{dir}-ev"))?)
            .event()
            .max_notifiers(1)
            .max_listeners(1)
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))
    };
    let (out_s, in_s) = (
        pubsub(&format!("{me}-to-{other}"))?,
        pubsub(&format!("{other}-to-{me}"))?,
    );
    let (out_e, in_e) = (
        event(&format!("{me}-to-{other}"))?,
        event(&format!("{other}-to-{me}"))?,
    );
    let tx = out_s
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let rx = in_s
        .subscriber_builder()
        .buffer_size(buffer)
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let notify = out_e
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let listen = in_e
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let latch = if flavor == Flavor::Latch {
        let slot = usize::from(me == "pong");
        let l = if slot == 0 {
            iox::latch::Latch::create(name, 0)?
        } else {
            let start = Instant::now();
            loop {
                if let Some(l) = iox::latch::Latch::open(name, 0) {
                    break l;
                }
                if start.elapsed() > Duration::from_secs(10) {
                    bail!("no latch from the ping side");
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        };
        Some((l, slot))
    } else {
        None
    };
    let seen = std::cell::Cell::new(latch.as_ref().map_or(0, |(l, s)| l.bell(*s)));
    Ok(IoxPort {
        node,
        flavor,
        tx,
        rx,
        notify,
        listen,
        latch,
        seen,
        _keep: vec![
            Box::new(out_s),
            Box::new(in_s),
            Box::new(out_e),
            Box::new(in_e),
        ],
    })
}

impl IoxPort {
    fn send(&self, m: Msg) -> Result<()> {
        // loan, write in place, send: what the swarm's link does too (a copy through the
        // stack, `send_copy`, measured 10 % slower on this hop)
        {
            let sample = self
                .tx
                .loan_uninit()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            sample
                .write_payload(m)
                .send()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        }
        match (self.flavor, &self.latch) {
            (Flavor::Blocking, _) => {
                self.notify.notify().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            }
            (Flavor::Latch, Some((l, slot))) => l.ring(1 - slot),
            _ => {}
        }
        Ok(())
    }

    /// The next message, waiting up to `timeout`. The clock is read only every 1024
    /// polls: a busy-poll that reads it every time measures the clock, not the hop.
    fn recv(&self, timeout: Duration) -> Result<Option<Msg>> {
        let deadline = Instant::now() + timeout;
        let mut polls = 0u32;
        loop {
            if let Some(s) = self.rx.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
                return Ok(Some(*s.payload()));
            }
            polls = polls.wrapping_add(1);
            match (self.flavor, &self.latch) {
                (Flavor::Blocking, _) => {
                    if Instant::now() > deadline {
                        return Ok(None);
                    }
                    self.listen
                        .timed_wait(|_| {}, Duration::from_millis(10))
                        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
                }
                (Flavor::Latch, Some((l, slot))) => {
                    if Instant::now() > deadline {
                        return Ok(None);
                    }
                    self.seen
                        .set(l.sleep(*slot, self.seen.get(), Duration::from_millis(10)));
                }
                _ => {
                    if polls.is_multiple_of(1024) && Instant::now() > deadline {
                        return Ok(None);
                    }
                    std::hint::spin_loop();
                }
            }
        }
    }
}

fn iox_pingpong(flavor: Flavor, warmup: usize, samples: usize) -> Result<Histogram<u64>> {
    let name = format!("bench-{}-{}", std::process::id(), flavor.name());
    let name = name.replace('_', "-");
    let port = iox_port(&name, "ping", "pong", flavor)?;
    let mut child = Guard(vec![spawn_self(&[
        "echo".into(),
        "--transport".into(),
        flavor.name().into(),
        "--name".into(),
        name.clone(),
    ])?]);
    // handshake: ping until the echo answers (its subscriber may not exist yet)
    let start = Instant::now();
    loop {
        port.send(msg(u64::MAX))?;
        if port.recv(Duration::from_millis(20))?.is_some() {
            break;
        }
        if start.elapsed() > Duration::from_secs(10) {
            bail!("the echo process never answered");
        }
    }
    while port.recv(Duration::ZERO)?.is_some() {}
    let mut h = hist();
    for i in 0..warmup + samples {
        let t0 = Instant::now();
        port.send(msg(i as u64))?;
        loop {
            match port.recv(Duration::from_secs(5))? {
                Some(m) if m.0.tick == i as u64 => break,
                Some(_) => continue,
                None => bail!("lost message {i}"),
            }
        }
        if i >= warmup {
            h.record((t0.elapsed().as_nanos() as u64 / 2).max(1))?;
        }
    }
    port.send(msg(u64::MAX - 1))?;
    // the echo exits on the stop message; only then is nothing of this pair alive
    child.0[0].wait()?;
    if let Some((l, _)) = &port.latch {
        l.remove();
    }
    drop(port);
    let _ = iox::release_swarm(&iox::config(&name)?, &name);
    Ok(h)
}

fn iox_echo(name: &str, flavor: Flavor) -> Result<()> {
    let port = iox_port(name, "pong", "ping", flavor)?;
    loop {
        terminated(&port.node)?;
        if let Some(m) = port.recv(Duration::from_millis(100))? {
            if m.0.tick == u64::MAX - 1 {
                return Ok(());
            }
            port.send(m)?;
        }
    }
}

// ---------------------------------------------------------------------------------------
// raw shared-memory ping-pong: the physical limit of a cross-core cache-line exchange

#[repr(C, align(64))]
struct Line {
    seq: AtomicU64,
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
struct Shared {
    ping: Line,
    pong: Line,
    ready: Line,
    payload_ping: Bytes,
    payload_pong: Bytes,
}

fn map_shared(path: &Path, create: bool) -> Result<&'static Shared> {
    use std::os::fd::AsRawFd;
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(create)
        .truncate(false)
        .open(path)?;
    f.set_len(4096)?;
    // SAFETY: a fresh shared mapping of a 4096-byte file; Shared fits and is only accessed
    // through atomics and byte copies; the mapping lives until the process exits.
    unsafe {
        let p = libc::mmap(
            std::ptr::null_mut(),
            4096,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_SHARED,
            f.as_raw_fd(),
            0,
        );
        if p == libc::MAP_FAILED {
            bail!("mmap failed");
        }
        Ok(&*(p as *const Shared))
    }
}

fn shm_pingpong(warmup: usize, samples: usize) -> Result<Histogram<u64>> {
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

fn shm_echo(path: &str) -> Result<()> {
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

// ---------------------------------------------------------------------------------------
// Unix domain datagram socket and UDP on loopback, blocking receives

fn socket_pingpong(udp: bool, warmup: usize, samples: usize) -> Result<Histogram<u64>> {
    let m = msg(0);
    let size = as_bytes(&m).len();
    let mut buf = [0u8; 256];
    let mut h = hist();
    let total = warmup + samples;
    if udp {
        let sock = std::net::UdpSocket::bind("127.0.0.1:0")?;
        let me = sock.local_addr()?.to_string();
        let _child = Guard(vec![spawn_self(&[
            "echo".into(),
            "--transport".into(),
            "udp".into(),
            "--name".into(),
            "udp".into(),
            "--peer".into(),
            me,
        ])?]);
        sock.set_read_timeout(Some(Duration::from_secs(10)))?;
        let (_, peer) = sock.recv_from(&mut buf).context("udp echo hello")?;
        for i in 0..total as u64 {
            let mut mm = m;
            mm.0.tick = i;
            let t0 = Instant::now();
            sock.send_to(as_bytes(&mm), peer)?;
            let n = sock.recv(&mut buf)?;
            if n != size || tick_of(&buf) != i {
                bail!("udp: wrong answer");
            }
            if i as usize >= warmup {
                h.record((t0.elapsed().as_nanos() as u64 / 2).max(1))?;
            }
        }
        sock.send_to(b"stop", peer)?;
    } else {
        let dir = std::env::temp_dir().join(format!("formation-bench-uds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let me = dir.join("ping.sock");
        let sock = UnixDatagram::bind(&me)?;
        let _child = Guard(vec![spawn_self(&[
            "echo".into(),
            "--transport".into(),
            "uds".into(),
            "--name".into(),
            dir.join("pong.sock").display().to_string(),
            "--peer".into(),
            me.display().to_string(),
        ])?]);
        sock.set_read_timeout(Some(Duration::from_secs(10)))?;
        sock.recv(&mut buf).context("uds echo hello")?;
        let peer = dir.join("pong.sock");
        for i in 0..total as u64 {
            let mut mm = m;
            mm.0.tick = i;
            let t0 = Instant::now();
            sock.send_to(as_bytes(&mm), &peer)?;
            let n = sock.recv(&mut buf)?;
            if n != size || tick_of(&buf) != i {
                bail!("uds: wrong answer");
            }
            if i as usize >= warmup {
                h.record((t0.elapsed().as_nanos() as u64 / 2).max(1))?;
            }
        }
        sock.send_to(b"stop", &peer)?;
        drop(_child);
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(h)
}

fn socket_echo(udp: bool, name: &str, peer: &str) -> Result<()> {
    let mut buf = [0u8; 256];
    if udp {
        let sock = std::net::UdpSocket::bind("127.0.0.1:0")?;
        sock.send_to(b"hello", peer)?;
        loop {
            let (n, from) = sock.recv_from(&mut buf)?;
            if &buf[..n] == b"stop" {
                return Ok(());
            }
            sock.send_to(&buf[..n], from)?;
        }
    } else {
        let sock = UnixDatagram::bind(name)?;
        sock.send_to(b"hello", peer)?;
        loop {
            let n = sock.recv(&mut buf)?;
            if &buf[..n] == b"stop" {
                return Ok(());
            }
            sock.send_to(&buf[..n], peer)?;
        }
    }
}

// ---------------------------------------------------------------------------------------
// fan-out: the leader's message to K subscribers, blocking on one event that wakes all

type FanServices = (
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, Msg, ()>,
    iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
);

/// The fan-out's services, with the same settings on both sides (opening requires it).
fn fan_services(node: &Node<ipc::Service>, k: usize) -> Result<FanServices> {
    let svc = node
        .service_builder(&ServiceName::new("bench/fan")?)
        .publish_subscribe::<Msg>()
        .max_publishers(1)
        .max_subscribers(k)
        .max_nodes(k + 1)
        .subscriber_max_buffer_size(8)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let ev = node
        .service_builder(&ServiceName::new("bench/fan-ev")?)
        .event()
        .max_notifiers(1)
        .max_listeners(k)
        .max_nodes(k + 1)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    Ok((svc, ev))
}

fn fanout(k: usize, samples: usize) -> Result<Histogram<u64>> {
    let name = format!("bench-{}-fan{k}", std::process::id());
    let config = iox::config(&name)?;
    let node = iox::node(&config, "leader")?;
    let (svc, ev) = fan_services(&node, k)?;
    let tx = svc
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let notify = ev
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let dir = std::env::temp_dir().join(format!("formation-bench-fan-{}-{k}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let mut children = Guard(Vec::new());
    for i in 0..k {
        children.0.push(spawn_self(&[
            "fanout-sub".into(),
            "--name".into(),
            name.clone(),
            "--k".into(),
            k.to_string(),
            "--out".into(),
            dir.join(format!("{i}.bin")).display().to_string(),
        ])?);
    }
    let start = Instant::now();
    while svc.dynamic_config().number_of_subscribers() < k
        || ev.dynamic_config().number_of_listeners() < k
    {
        if start.elapsed() > Duration::from_secs(30) {
            bail!("fan-out: the subscribers did not all join");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // paced at the swarm's rate (1 kHz) so that the subscribers keep up, as in a swarm
    for i in 0..samples {
        let mut m = msg(mono_ns());
        m.0.flags = 0;
        tx.send_copy(m).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        notify.notify().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let next = start + Duration::from_micros(1000 * (i as u64 + 1));
        let now = Instant::now();
        if next > Instant::now() {
            std::thread::sleep(next - now);
        }
    }
    let mut stop = msg(0);
    stop.0.flags = 1;
    tx.send_copy(stop).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    notify.notify().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    for c in children.0.iter_mut() {
        let s = c.wait()?;
        if !s.success() {
            bail!("a fan-out subscriber failed: {s}");
        }
    }
    let mut h = hist();
    for i in 0..k {
        let bytes = std::fs::read(dir.join(format!("{i}.bin")))?;
        for c in bytes.chunks_exact(8) {
            h.record(u64::from_ne_bytes(c.try_into()?).max(1))?;
        }
    }
    drop((tx, notify, svc, ev, node));
    let _ = iox::release_swarm(&config, &name);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(h)
}

fn fanout_sub(name: &str, k: usize, out: &Path) -> Result<()> {
    let config = iox::config(name)?;
    let node = iox::node(&config, &format!("sub-{}", std::process::id()))?;
    let (svc, ev) = fan_services(&node, k)?;
    let rx = svc
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let listen = ev
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut lat: Vec<u8> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        terminated(&node)?;
        listen
            .timed_wait(|_| {}, Duration::from_millis(100))
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        while let Some(s) = rx.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            let now = mono_ns();
            let m = *s.payload();
            if m.0.flags == 1 {
                std::fs::File::create(out)?.write_all(&lat)?;
                return Ok(());
            }
            lat.extend_from_slice(&now.saturating_sub(m.0.tick).to_ne_bytes());
        }
        if Instant::now() > deadline {
            bail!("fan-out subscriber: no stop message");
        }
    }
}

// ---------------------------------------------------------------------------------------
// the swarm's tick: lockstep processes against the in-process reference

/// Runs `graph` in process into `out` and returns its summary.
fn in_process(graph: &Path, out: &Path) -> Result<Value> {
    let st = Command::new(swarm_tests::bin("plant-sim"))
        .arg("in-process")
        .arg(graph)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .status()?;
    if !st.success() {
        bail!("in-process run of {} failed", graph.display());
    }
    Ok(serde_json::from_str(&std::fs::read_to_string(
        out.join("summary.json"),
    )?)?)
}

fn run_swarm(n: usize, seconds: f64, dir: &Path) -> Result<Value> {
    let name = format!("bench-{}-n{n}", std::process::id());
    let mut g = RandomSwarm::new(&name, n, 42 + n as u64, Protocol::Adaptive);
    g.duration = seconds;
    let graph = dir.join(format!("{name}.toml"));
    std::fs::write(&graph, g.to_toml())?;
    let ip = dir.join(format!("ip-{n}"));
    let ip_s = in_process(&graph, &ip)?;
    let ls = dir.join(format!("ls-{n}"));
    let ctxt = run_processes(&graph, &ls, false)?;
    let ls_s: Value = serde_json::from_str(&std::fs::read_to_string(ls.join("summary.json"))?)?;
    let same =
        std::fs::read(ip.join("trajectory.csv"))? == std::fs::read(ls.join("trajectory.csv"))?;
    let ticks = ls_s["ticks"].as_f64().unwrap_or(1.0);
    // the same graph against the wall clock at 1 kHz, and at 200 Hz (dt = 5 ms) next to
    // its own in-process reference
    let rt = dir.join(format!("rt-{n}"));
    run_processes(&graph, &rt, true)?;
    let rt_s: Value = serde_json::from_str(&std::fs::read_to_string(rt.join("summary.json"))?)?;
    let r = &rt_s["realtime"];
    let graph200 = dir.join(format!("{name}-200.toml"));
    std::fs::write(&graph200, g.to_toml().replace("dt = 0.001", "dt = 0.005"))?;
    let ip200 = in_process(&graph200, &dir.join(format!("ip200-{n}")))?;
    let rt200 = dir.join(format!("rt200-{n}"));
    run_processes(&graph200, &rt200, true)?;
    let rt200_s: Value =
        serde_json::from_str(&std::fs::read_to_string(rt200.join("summary.json"))?)?;
    let r200 = &rt200_s["realtime"];
    let one_core = ls_s["placement"]["plant"]
        .as_array()
        .is_some_and(|c| c.len() == 1);
    Ok(json!({
        "n": n,
        "ticks": ls_s["ticks"],
        "lockstep_ticks_per_s": ls_s["ticks_per_second"],
        "in_process_ticks_per_s": ip_s["ticks_per_second"],
        "tick_p50_us": ls_s["tick_wall_us"]["p50"],
        "tick_p99_us": ls_s["tick_wall_us"]["p99"],
        "realtime_factor": ls_s["ticks_per_second"].as_f64().unwrap_or(0.0) * g_dt(),
        "trajectory_identical": same,
        "placement": if one_core { "one core" } else { "all cores" },
        // machine-wide context switches from "every agent joined" to the plant's exit
        "lockstep_context_switches_per_tick": ctxt as f64 / ticks,
        "lockstep_context_switches_per_process_per_tick": ctxt as f64 / ticks / (n as f64 + 2.0),
        "realtime_missed_ticks": r["missed_ticks"],
        "realtime_agent_ticks": (n as u64 + 1) * (rt_s["ticks"].as_u64().unwrap_or(0) + 1),
        "realtime_late_commands": r["late_commands"],
        "realtime_plant_overruns": r["plant_overruns"],
        "realtime_age_ms_p50": r["age_ms_p50"],
        "realtime_age_ms_p99": r["age_ms_p99"],
        "realtime_age_ms_max": r["age_ms_max"],
        "realtime_final_max_error": rt_s["final_max_error"],
        "in_process_final_max_error": ip_s["final_max_error"],
        "realtime_200hz_missed_ticks": r200["missed_ticks"],
        "realtime_200hz_agent_ticks": (n as u64 + 1) * (rt200_s["ticks"].as_u64().unwrap_or(0) + 1),
        "realtime_200hz_age_ms_p50": r200["age_ms_p50"],
        "realtime_200hz_age_ms_p99": r200["age_ms_p99"],
        "realtime_200hz_final_max_error": rt200_s["final_max_error"],
        "in_process_200hz_final_max_error": ip200["final_max_error"],
    }))
}

/// Runs plant-sim, the leader and every agent of `graph` into `out` and waits for all;
/// the guard stops and reaps them and frees the swarm's shared memory whatever happens.
/// Returns the machine's context switches from the moment every agent had joined (the
/// plant's log says so; start-up is no part of a tick) to the plant's exit.
fn run_processes(graph: &Path, out: &Path, realtime: bool) -> Result<u64> {
    let extra: &[&str] = if realtime { &["--realtime"] } else { &[] };
    let mut procs = Procs::new(graph);
    spawn_swarm_with(&mut procs, graph, out, extra);
    let log = out.join("plant-sim.log");
    let started = Instant::now();
    let mut before = None;
    while before.is_none() && procs.running("plant-sim") {
        if std::fs::read_to_string(&log).is_ok_and(|t| t.contains("every agent joined")) {
            before = Some(context_switches());
        } else if started.elapsed() > Duration::from_secs(600) {
            bail!("{} never started", graph.display());
        } else {
            // polling a log file: a benchmark's bookkeeping, no part of what it measures
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let status = procs.wait("plant-sim", Duration::from_secs(3600));
    let after = context_switches();
    if !status.success() {
        bail!(
            "plant-sim of {} failed ({status}); logs in {}",
            graph.display(),
            out.display()
        );
    }
    for (label, s) in procs.wait_all(Duration::from_secs(60)) {
        if !s.success() {
            bail!(
                "{label} of {} failed ({s}); logs in {}",
                graph.display(),
                out.display()
            );
        }
    }
    Ok(after.saturating_sub(before.unwrap_or(after)))
}

/// CPU seconds (user + system) of every child process reaped so far.
fn children_cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    s(u.ru_utime) + s(u.ru_stime)
}

/// See [`Role::ControlPeriod`]: the same random graph, commanding every tick and every
/// `period`, in real time and in process, measured in this one run.
fn control_period(n: usize, seconds: f64, period: f64) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("bench-cp-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    println!(
        "real time at dt = 1 ms, N = {n} followers (random graph, seed {}), {seconds} s per run; machine: {}",
        42 + n,
        machine()
    );
    println!("| commands every | missed (of due) | late | CPU s (all processes) | context switches / s | neighbour age p99 ms | final error | in-process final error |");
    println!("|---|---|---|---|---|---|---|---|");
    for cp in [0.001, period] {
        let name = format!("bench-cp-{}-{}", std::process::id(), (cp * 1e3).round());
        let mut g = RandomSwarm::new(&name, n, 42 + n as u64, Protocol::Adaptive);
        g.duration = seconds;
        let mut text = g.to_toml();
        if cp > 0.001 {
            text.push_str(&format!(
                "
[laws]
control_period = {cp}
"
            ));
        }
        let graph = dir.join(format!("{name}.toml"));
        std::fs::write(&graph, text)?;
        let ip = in_process(&graph, &dir.join(format!("ip-{name}")))?;
        let out = dir.join(format!("rt-{name}"));
        let cpu0 = children_cpu_seconds();
        let ctxt = run_processes(&graph, &out, true)?;
        let cpu = children_cpu_seconds() - cpu0;
        let s: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
        let r = &s["realtime"];
        let (missed, due) = (f(&r["missed_ticks"]), f(&r["agent_ticks"]));
        println!(
            "| {} ms | {missed:.0} of {due:.0} ({:.2} %) | {} | {cpu:.1} | {:.0} | {:.3} | {:.4} | {:.4} |",
            cp * 1e3,
            100.0 * missed / due,
            r["late_commands"],
            ctxt as f64 / f(&s["wall_seconds"]),
            f(&r["age_ms_p99"]),
            f(&s["final_max_error"]),
            f(&ip["final_max_error"]),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Context switches of the whole machine so far (`ctxt` of /proc/stat).
fn context_switches() -> u64 {
    std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("ctxt ").and_then(|v| v.trim().parse().ok()))
        })
        .unwrap_or(0)
}

fn g_dt() -> f64 {
    0.001
}

fn machine() -> Value {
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

fn us(v: &Value) -> String {
    v.as_f64()
        .map_or("-".into(), |x| format!("{:.2}", x / 1000.0))
}

/// The row of swarm size `n`, if it was run.
fn row(r: &Value, n: u64) -> Option<&Value> {
    r["swarm"]
        .as_array()
        .into_iter()
        .flatten()
        .find(|w| w["n"].as_u64() == Some(n))
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// The targets of issue "The tick at the limit", each met or missed as this run measured it.
fn targets(r: &Value) -> String {
    let p50 = |t: &str| f(&r["one_hop"][t]["p50_ns"]);
    let verdict = |ok: bool| if ok { "met" } else { "missed" };
    let mut s = String::from("\n## Targets\n\n| target | measured | |\n|---|---|---|\n");
    let mut line = |what: &str, n: u64, get: &dyn Fn(&Value) -> (String, bool)| match row(r, n) {
        Some(w) => {
            let (m, ok) = get(w);
            s.push_str(&format!("| {what} | {m} | {} |\n", verdict(ok)));
        }
        None => s.push_str(&format!("| {what} | not run | |\n")),
    };
    line(
        "lockstep, N = 4, at least 30x real time (dt = 1 ms)",
        4,
        &|w| {
            let x = f(&w["realtime_factor"]);
            (format!("{x:.1}x"), x >= 30.0)
        },
    );
    line("lockstep, N = 128, at least 1x real time", 128, &|w| {
        let x = f(&w["realtime_factor"]);
        (format!("{x:.2}x"), x >= 1.0)
    });
    line(
        "context switches per process per tick, N = 128, at most 2",
        128,
        &|w| {
            let x = f(&w["lockstep_context_switches_per_process_per_tick"]);
            (format!("{x:.2}"), x <= 2.0)
        },
    );
    line(
        "real time 200 Hz, N = 64: no missed agent-tick, converges as in lockstep",
        64,
        &|w| {
            let m = f(&w["realtime_200hz_missed_ticks"]);
            let t = f(&w["realtime_200hz_agent_ticks"]);
            let (e, e0) = (
                f(&w["realtime_200hz_final_max_error"]),
                f(&w["in_process_200hz_final_max_error"]),
            );
            (
                format!(
                    "{m:.0} missed ({:.2} %), final error {e:.3} against {e0:.3} in-process",
                    100.0 * m / t
                ),
                m == 0.0 && (e - e0).abs() <= 0.1 * e0.max(0.01),
            )
        },
    );
    for (n, cap) in [(64, 1.0), (128, 5.0)] {
        line(
            &format!("real time 1 kHz, N = {n}: at most {cap} % missed agent-ticks"),
            n,
            &|w| {
                let pct = 100.0 * f(&w["realtime_missed_ticks"]) / f(&w["realtime_agent_ticks"]);
                (format!("{pct:.2} %"), pct <= cap)
            },
        );
    }
    let ratio = p50("iceoryx2_spin") / p50("iceoryx2_floor");
    s.push_str(&format!(
        "| iceoryx2 spin hop / iceoryx2_floor, p50, at most 1.1x | {ratio:.2}x | {} |\n",
        verdict(ratio <= 1.1)
    ));
    s
}

fn markdown(r: &Value, command: &str) -> String {
    let mut s = String::new();
    let m = &r["machine"];
    s.push_str("# Benchmarks\n\n");
    s.push_str("Generated by `scripts/bench-latency.sh`; every figure below comes from that one run, with its\n");
    s.push_str("baselines measured in the same run on the same machine. These machines are noisy: compare\n");
    s.push_str("the ratios, not the absolute times.\n\n");
    s.push_str(&format!(
        "- machine: {} cores, {}, kernel {}\n- command: `{command}`\n- date: {}\n\n",
        m["nproc"],
        m["cpu"].as_str().unwrap_or("?"),
        m["kernel"].as_str().unwrap_or("?"),
        r["date"].as_str().unwrap_or("?")
    ));
    s.push_str(
        "## One hop, one-way latency (half a ping-pong round trip, 72-byte neighbour message)\n\n",
    );
    s.push_str("Ping pinned to CPU 0, echo to CPU 1, for every transport alike.\n\n");
    s.push_str("- `shm_pingpong`: two cache lines of raw shared memory, busy-polled: the physical floor.\n");
    s.push_str("- `iceoryx2_floor`: iceoryx2's own publish-subscribe benchmark settings (its default config,\n  one publisher, history 0, buffer 1, safe overflow, loan and send), busy-polled.\n");
    s.push_str("- `iceoryx2_spin`: the swarm's services (its config, 4-sample buffers, loan and send), busy-polled.\n");
    s.push_str("- `iceoryx2_blocking`: the same, then an iceoryx2 event notification the receiver blocks on.\n");
    s.push_str("- `iceoryx2_latch`: the same, then a ring of the receiver's bell in the swarm's latch, on which\n  it sleeps: how the swarm's processes wait.\n");
    s.push_str(
        "- `uds`, `udp`: a Unix datagram socket and UDP on loopback, blocking in `recv`.\n\n",
    );
    s.push_str("| transport | p50 us | p90 us | p99 us | p99.9 us | max us | samples |\n|---|---|---|---|---|---|---|\n");
    for t in [
        "shm_pingpong",
        "iceoryx2_floor",
        "iceoryx2_spin",
        "iceoryx2_blocking",
        "iceoryx2_latch",
        "uds",
        "udp",
    ] {
        let v = &r["one_hop"][t];
        s.push_str(&format!(
            "| {t} | {} | {} | {} | {} | {} | {} |\n",
            us(&v["p50_ns"]),
            us(&v["p90_ns"]),
            us(&v["p99_ns"]),
            us(&v["p999_ns"]),
            us(&v["max_ns"]),
            v["samples"]
        ));
    }
    let ratio = |a: &str, b: &str| {
        let x = f(&r["one_hop"][a]["p50_ns"]);
        let y = f(&r["one_hop"][b]["p50_ns"]);
        format!("{:.2}", x / y)
    };
    s.push_str(&format!(
        "\nRatios of p50: iceoryx2_spin / iceoryx2_floor = {}, iceoryx2_floor / shm_pingpong = {}, iceoryx2_spin / shm_pingpong = {}, iceoryx2_latch / iceoryx2_blocking = {}, uds / iceoryx2_blocking = {}, udp / iceoryx2_blocking = {}.\n\n",
        ratio("iceoryx2_spin", "iceoryx2_floor"),
        ratio("iceoryx2_floor", "shm_pingpong"),
        ratio("iceoryx2_spin", "shm_pingpong"),
        ratio("iceoryx2_latch", "iceoryx2_blocking"),
        ratio("uds", "iceoryx2_blocking"),
        ratio("udp", "iceoryx2_blocking"),
    ));
    s.push_str("## Fan-out: the leader's message to K subscribers (one-way, blocking, paced at 1 kHz)\n\n| K | p50 us | p99 us | samples |\n|---|---|---|---|\n");
    for w in r["fanout"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            w["k"],
            us(&w["p50_ns"]),
            us(&w["p99_ns"]),
            w["samples"]
        ));
    }
    s.push_str("\nWith K subscriber processes on 2 cores the later subscribers wait for a core: the tail grows with K/cores.\n\n");
    s.push_str("## The swarm's tick: lockstep processes vs the in-process reference (random directed graphs, adaptive protocol, dt = 1 ms)\n\n");
    s.push_str("| N | placement | ticks | lockstep ticks/s | x real time | tick p50 us | tick p99 us | context switches / tick | per process | in-process ticks/s | in-process / lockstep | trajectory identical |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for w in r["swarm"].as_array().into_iter().flatten() {
        let l = f(&w["lockstep_ticks_per_s"]);
        let i = f(&w["in_process_ticks_per_s"]);
        s.push_str(&format!(
            "| {} | {} | {} | {:.0} | {:.2} | {:.1} | {:.1} | {:.0} | {:.2} | {:.0} | {:.0} | {} |\n",
            w["n"],
            w["placement"].as_str().unwrap_or("?"),
            w["ticks"],
            l,
            f(&w["realtime_factor"]),
            f(&w["tick_p50_us"]),
            f(&w["tick_p99_us"]),
            f(&w["lockstep_context_switches_per_tick"]),
            f(&w["lockstep_context_switches_per_process_per_tick"]),
            i,
            i / l,
            w["trajectory_identical"]
        ));
    }
    s.push_str("\nN = 4 is the size of the paper's cases (a leader and four followers, 5 processes and the plant).\nPlacement is `swarm.sh`'s default (`--cpus auto`): one core up to 24 followers, every core above.\nContext switches are the machine's, from the moment every agent joined to the plant's exit.\n");
    s.push_str(&targets(r));
    s.push_str("\n## The same graphs in real time\n\n");
    s.push_str("A missed tick is an agent-tick whose command was not at the plant by the tick's deadline (the\nprevious command was held); the age is that of the oldest neighbour message behind a command, in\nms with microsecond resolution. At 1 kHz followers act on the freshest data (`[realtime]\nparent_wait = \"auto\"` waits only at periods of 2 ms and longer); at 200 Hz they wait up to half a\nperiod for their parents' messages of the tick, as lockstep does, and the final error is next to\nthe in-process run of the same graph at that period.\n\n");
    s.push_str("| N | 1 kHz agent-ticks | missed | missed % | late | plant overruns | age p50 ms | age p99 ms | age max ms | 200 Hz missed % | 200 Hz age p50 ms | 200 Hz final error | in-process final error |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for w in r["swarm"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} | {} | {} | {:.3} | {:.3} | {:.3} | {:.2} | {:.3} | {:.4} | {:.4} |\n",
            w["n"],
            w["realtime_agent_ticks"],
            w["realtime_missed_ticks"],
            100.0 * f(&w["realtime_missed_ticks"]) / f(&w["realtime_agent_ticks"]),
            w["realtime_late_commands"],
            w["realtime_plant_overruns"],
            f(&w["realtime_age_ms_p50"]),
            f(&w["realtime_age_ms_p99"]),
            f(&w["realtime_age_ms_max"]),
            100.0 * f(&w["realtime_200hz_missed_ticks"]) / f(&w["realtime_200hz_agent_ticks"]),
            f(&w["realtime_200hz_age_ms_p50"]),
            f(&w["realtime_200hz_final_max_error"]),
            f(&w["in_process_200hz_final_max_error"]),
        ));
    }
    s
}

/// Where the generated report starts and ends in BENCHMARKS.md: what lies outside (notes
/// on changes measured with other commands) survives a regeneration.
const BEGIN: &str = "<!-- generated by scripts/bench-latency.sh: begin -->";
const END: &str = "<!-- generated by scripts/bench-latency.sh: end -->";

/// Writes the generated report into `path`, between the markers when the file has them.
fn write_markdown(path: &Path, generated: &str) -> Result<()> {
    let old = std::fs::read_to_string(path).unwrap_or_default();
    let block = format!("{BEGIN}\n{generated}{END}\n\n");
    let text = match (old.find(BEGIN), old.find(END)) {
        (Some(b), Some(e)) if b < e => {
            format!(
                "{}{block}{}",
                &old[..b],
                old[e + END.len()..].trim_start_matches('\n')
            )
        }
        _ => block,
    };
    std::fs::write(path, text)?;
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match &cli.cmd {
        Some(Role::Echo {
            transport,
            name,
            peer,
        }) => {
            pin_to(1);
            return match transport.as_str() {
                t if Flavor::of(t).is_some() => iox_echo(name, Flavor::of(t).expect("matched")),
                "shm_pingpong" => shm_echo(name),
                "uds" => socket_echo(false, name, peer.as_deref().context("--peer")?),
                "udp" => socket_echo(true, name, peer.as_deref().context("--peer")?),
                other => bail!("unknown transport {other}"),
            };
        }
        Some(Role::FanoutSub { name, k, out }) => return fanout_sub(name, *k, out),
        Some(Role::ControlPeriod { n, seconds, period }) => {
            return control_period(*n, *seconds, *period)
        }
        None => {}
    }
    if let (Some(from), Some(md)) = (&cli.from, &cli.markdown) {
        let results: Value = serde_json::from_str(&std::fs::read_to_string(from)?)?;
        let command =
            std::env::var("BENCH_COMMAND").unwrap_or_else(|_| "scripts/bench-latency.sh".into());
        write_markdown(md, &markdown(&results, &command))?;
        return Ok(());
    }
    let samples = cli
        .samples
        .unwrap_or(if cli.quick { 20_000 } else { 100_000 });
    let warmup = (samples / 10).max(10);
    let fan_samples = cli
        .fanout_samples
        .unwrap_or(if cli.quick { 500 } else { 2_000 });
    let sizes = cli.sizes.clone().unwrap_or(if cli.quick {
        vec![1, 4, 16]
    } else {
        vec![1, 4, 16, 64, 128]
    });
    let seconds = cli
        .swarm_seconds
        .unwrap_or(if cli.quick { 2.0 } else { 5.0 });
    let mut results = json!({ "machine": machine(), "date": std::env::var("BENCH_DATE").unwrap_or_else(|_| "unknown".into()), "one_hop": {}, "fanout": [], "swarm": [] });
    let hop = |f: Flavor| -> (&'static str, Measure) {
        (f.name(), Box::new(move || iox_pingpong(f, warmup, samples)))
    };
    let transports: [(&str, Measure); 7] = [
        ("shm_pingpong", Box::new(|| shm_pingpong(warmup, samples))),
        hop(Flavor::Floor),
        hop(Flavor::Spin),
        hop(Flavor::Blocking),
        hop(Flavor::Latch),
        ("uds", Box::new(|| socket_pingpong(false, warmup, samples))),
        ("udp", Box::new(|| socket_pingpong(true, warmup, samples))),
    ];
    pin_to(0);
    for (name, f) in transports.iter() {
        eprint!("one hop {name} ... ");
        let h = f().with_context(|| format!("one hop over {name}"))?;
        eprintln!("p50 {} ns", h.value_at_quantile(0.5));
        results["one_hop"][*name] = summary_of(&h);
    }
    unpin();
    for k in [1, 4, 16, 64] {
        eprint!("fan-out K = {k} ... ");
        let h = fanout(k, fan_samples).with_context(|| format!("fan-out to {k}"))?;
        eprintln!("p50 {} ns", h.value_at_quantile(0.5));
        results["fanout"].as_array_mut().expect("array").push(json!({
            "k": k, "p50_ns": h.value_at_quantile(0.5), "p99_ns": h.value_at_quantile(0.99), "samples": h.len()
        }));
    }
    let dir = std::env::temp_dir().join(format!("formation-bench-swarm-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    for &n in &sizes {
        eprint!("swarm N = {n} ... ");
        let row = run_swarm(n, seconds, &dir)?;
        eprintln!(
            "{:.0} ticks/s lockstep",
            row["lockstep_ticks_per_s"].as_f64().unwrap_or(0.0)
        );
        results["swarm"].as_array_mut().expect("array").push(row);
    }
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::write(&cli.out, serde_json::to_string_pretty(&results)? + "\n")?;
    eprintln!("wrote {}", cli.out.display());
    if let Some(md) = &cli.markdown {
        let command =
            std::env::var("BENCH_COMMAND").unwrap_or_else(|_| "scripts/bench-latency.sh".into());
        write_markdown(md, &markdown(&results, &command))?;
        eprintln!("wrote {}", md.display());
    }
    Ok(())
}
