//! Neighbour reads: what it costs a child to read the newest message of a parent's
//! channel `out/J`, one writer and [`READERS`] readers as at N = 128 (14 parents per
//! follower there), the same 72-byte message, over each channel that could carry it.
//!
//! The writer is a process of its own on CPU 1; the readers are [`READERS`] ports of one
//! process (this one) on CPU 0, reading in turn, the first of each round a different one.
//! Each round the readers ask for message k over a control line of raw shared memory
//! (untimed); the writer writes it (timed: the write cost) and says so; then every reader
//! reads it once (each read timed: the read cost; the round's first read takes the lines
//! from the writer's core, the others find them in their own core's cache when the
//! channel shares them between readers), and one reader polls once more and finds nothing
//! new (the empty poll). Every read checks it got message k.
//!
//! Every figure includes the clock's own cost, the [`Channel::Clock`] row (an empty timed
//! region).

use std::any::Any;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::sync::atomic::{fence, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use hdrhistogram::Histogram;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use link_iceoryx2 as iox;
use link_iceoryx2::bench::neighbour as link;
use serde_json::{json, Value};
use wire::NeighbourMsg;

use crate::harness::{hist, msg, spawn_self, summary_of, Guard, Msg, OrDebug as _};
use crate::shm::{map_zeroed, Line};

/// Readers of one channel: a follower's parents at N = 128 (1788 edges / 128 followers).
pub const READERS: usize = 14;
/// The swarm size whose `out/J` the `pubsub` and `blackboard` rows open (their services
/// are sized by it).
const SWARM_N: usize = 128;
/// The member whose channel is read.
const J: usize = 1;

/// A channel for `out/J`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// the former `out/J`: publish-subscribe with the settings the link gave it (one
    /// publisher, a subscriber for every follower and the bridge, 4-sample buffers), read
    /// by a subscriber's receive and a copy out of the sample: the baseline
    PubSub,
    /// publish-subscribe with iceoryx2's default config and a buffer of one sample (safe
    /// overflow: the newest replaces the unread one), the setting for "only the newest
    /// matters"
    PubSubNewest,
    /// today's `out/J`: the link's own channel, iceoryx2 0.10's blackboard of one entry
    /// (key 0u64, the message) that the one writer updates by copy and each reader copies
    /// out with `EntryHandle::get`; nothing-new is `is_up_to_date` (its write and read code)
    Blackboard,
    /// not iceoryx2: a seqlock in raw shared memory (a sequence number and the message,
    /// two cache lines), the floor of any "newest value" channel on this machine
    SeqLock,
    /// nothing: an empty timed region, the clock's own cost in every row
    Clock,
}

impl Channel {
    /// Every row, in the report's order.
    pub const ALL: [Channel; 5] = [
        Channel::PubSub,
        Channel::PubSubNewest,
        Channel::Blackboard,
        Channel::SeqLock,
        Channel::Clock,
    ];

    /// The row's name under `neighbour_read` (and the writer's `--channel`).
    pub fn name(self) -> &'static str {
        match self {
            Channel::PubSub => "pubsub",
            Channel::PubSubNewest => "pubsub_newest",
            Channel::Blackboard => "blackboard",
            Channel::SeqLock => "seqlock",
            Channel::Clock => "clock",
        }
    }

    /// The channel of a row name.
    pub fn of(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// What the row measures, for the report.
    pub fn what(self) -> &'static str {
        match self {
            Channel::PubSub => "the former `out/J`: publish-subscribe as the link opened it (one publisher, 129 subscribers allowed, 4-sample buffers, the swarm's config), loan-write-send; a read is `receive` and a copy out of the sample",
            Channel::PubSubNewest => "publish-subscribe, iceoryx2's default config, buffer 1, safe overflow (only the newest kept); the same send and receive",
            Channel::Blackboard => "today's `out/J`, the link's own: iceoryx2 0.10's blackboard, one `u64` key, the message its value; `update_with_copy` by the one writer, `get` (a copy out under the entry's generation counter) by each reader (`recv_parent`); the empty poll is `is_up_to_date`",
            Channel::SeqLock => "not iceoryx2: a seqlock in raw shared memory (sequence number and message, two cache lines), the floor",
            Channel::Clock => "nothing: an empty timed region, the clock's own cost, included in every figure above",
        }
    }
}

/// A seqlock: the sequence number (odd while a write is under way) and the message as
/// words, so that a read torn by a write is seen, retried, and never undefined behaviour.
#[repr(C, align(64))]
struct SeqLock {
    seq: AtomicU64,
    words: [AtomicU64; 9],
}

impl SeqLock {
    /// Writes `m`: the one writer's side.
    fn write(&self, m: &NeighbourMsg) {
        let words: [u64; 9] = bytemuck::cast(*m);
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s + 1, Ordering::Relaxed);
        fence(Ordering::Release);
        for (w, v) in self.words.iter().zip(words) {
            w.store(v, Ordering::Relaxed);
        }
        self.seq.store(s + 2, Ordering::Release);
    }

    /// The newest message and its sequence number.
    fn read(&self) -> (u64, NeighbourMsg) {
        loop {
            let s1 = self.seq.load(Ordering::Acquire);
            if s1 & 1 == 0 {
                let words: [u64; 9] =
                    std::array::from_fn(|i| self.words[i].load(Ordering::Relaxed));
                fence(Ordering::Acquire);
                if self.seq.load(Ordering::Relaxed) == s1 {
                    return (s1, bytemuck::cast(words));
                }
            }
            std::hint::spin_loop();
        }
    }
}

/// The control lines of a measurement (raw shared memory, untimed), and the seqlock.
#[repr(C)]
struct Ctl {
    /// the message the readers ask for next (`u64::MAX`: stop)
    want: Line,
    /// the message the writer has written
    done: Line,
    /// the writer's channel is open
    ready: Line,
    seqlock: SeqLock,
}

/// The control file of the measurement named `name`.
fn ctl_path(name: &str) -> PathBuf {
    PathBuf::from(format!("/dev/shm/formation-bench-{name}-ctl"))
}

/// Maps the control file.
fn ctl(name: &str, create: bool) -> Result<&'static Ctl> {
    // SAFETY: Ctl is atomics only, valid as zeros, shared through them.
    unsafe { map_zeroed(&ctl_path(name), create) }
}

type Svc = ipc::Service;
type PsFactory = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, Msg, ()>;

/// The `pubsub_newest` service, the same on both sides.
fn newest_service(node: &Node<Svc>) -> Result<PsFactory> {
    node.service_builder(&ServiceName::new(&format!("bench/out-{J}"))?)
        .publish_subscribe::<Msg>()
        .max_publishers(1)
        .max_subscribers(SWARM_N + 1)
        .max_nodes(SWARM_N + 2)
        .history_size(0)
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(1)
        .open_or_create()
        .or_debug()
}

/// The iceoryx2 config of a measurement: the swarm's (`pubsub`, `blackboard`) or
/// iceoryx2's own defaults under the measurement's prefix (`pubsub_newest`).
fn config(name: &str, channel: Channel) -> Result<iceoryx2::config::Config> {
    let mut c = iox::config(name)?;
    if channel == Channel::PubSubNewest {
        c.defaults.publish_subscribe = iceoryx2::config::Config::default()
            .defaults
            .publish_subscribe;
    }
    Ok(c)
}

/// The readers' ends of a channel.
enum Ends {
    PubSub(Vec<link::PubSubReader>),
    Newest(Vec<Subscriber<Svc, Msg, ()>>),
    Blackboard(Vec<link::Reader>),
    SeqLock(&'static SeqLock),
}

/// The readers of a channel, and what each of them read last.
struct Readers {
    ends: Ends,
    /// the sequence number each reader read last (seqlock)
    last: [u64; READERS],
}

impl Readers {
    fn new(ends: Ends) -> Self {
        Self {
            ends,
            last: [0; READERS],
        }
    }

    /// Reader `r` reads the newest message and copies it out: its tick, or None when
    /// there was nothing new.
    fn read(&mut self, r: usize) -> Result<Option<u64>> {
        let last = &mut self.last[r];
        Ok(match &mut self.ends {
            Ends::PubSub(v) => v[r].receive().or_debug()?.map(|m| black_box(m).tick),
            Ends::Newest(v) => v[r]
                .receive()
                .or_debug()?
                .map(|s| black_box(s.payload().0).tick),
            Ends::Blackboard(v) => v[r].receive().map(|m| black_box(m).tick),
            Ends::SeqLock(l) => {
                let (s, m) = l.read();
                let tick = black_box(m).tick;
                (s != *last).then(|| {
                    *last = s;
                    tick
                })
            }
        })
    }

    /// Whether reader `r`, polling for a message it has not read yet, finds one: the
    /// cheapest way each channel has to say "nothing new" (the blackboard's read begins
    /// with `is_up_to_date`).
    fn poll(&mut self, r: usize) -> Result<bool> {
        Ok(match &self.ends {
            Ends::SeqLock(l) => l.seq.load(Ordering::Acquire) != self.last[r],
            _ => self.read(r)?.is_some(),
        })
    }
}

/// The figures of one row: each read, the round's first read, the empty poll, each write.
pub struct Figures {
    read: Histogram<u64>,
    first: Histogram<u64>,
    empty: Histogram<u64>,
    write: Histogram<u64>,
}

impl Figures {
    /// The row of the JSON contract (`neighbour_read.<channel>`).
    pub fn to_json(&self, channel: Channel) -> Value {
        json!({
            "what": channel.what(),
            "readers": READERS,
            "read": summary_of(&self.read),
            "first_read": summary_of(&self.first),
            "empty_poll": summary_of(&self.empty),
            "write": summary_of(&self.write),
        })
    }
}

/// Nanoseconds since `t0`, at least 1 (the histograms start at 1).
fn ns(t0: Instant) -> u64 {
    (t0.elapsed().as_nanos() as u64).max(1)
}

/// One row: `samples` messages after `warmup`, each read by every reader.
pub fn neighbour_read(channel: Channel, warmup: usize, samples: usize) -> Result<Figures> {
    if channel == Channel::Clock {
        return clock(warmup + samples * READERS);
    }
    let name = format!("bench-{}-nb-{}", std::process::id(), channel.name()).replace('_', "-");
    let ctl = ctl(&name, true)?;
    let config = config(&name, channel)?;
    let node = iox::node(&config, "readers")?;
    let mut keep: Vec<Box<dyn Any>> = Vec::new();
    let ends = match channel {
        Channel::PubSub => Ends::PubSub(
            (0..READERS)
                .map(|_| link::PubSubReader::open(&node, &name, SWARM_N, J))
                .collect::<Result<_, _>>()?,
        ),
        Channel::PubSubNewest => {
            let svc = newest_service(&node)?;
            let subs = (0..READERS)
                .map(|_| svc.subscriber_builder().buffer_size(1).create().or_debug())
                .collect::<Result<_>>()?;
            keep.push(Box::new(svc));
            Ends::Newest(subs)
        }
        // a blackboard's readers open the channel of the writer's process, once it runs
        Channel::Blackboard => Ends::Blackboard(Vec::new()),
        Channel::SeqLock => Ends::SeqLock(&ctl.seqlock),
        Channel::Clock => unreachable!("handled above"),
    };
    let mut readers = Readers::new(ends);
    let dir = std::env::temp_dir().join(format!("formation-bench-{name}"));
    std::fs::create_dir_all(&dir)?;
    let out = dir.join("write.bin");
    let mut child = Guard(vec![spawn_self(&[
        "neighbour-writer".into(),
        "--channel".into(),
        channel.name().into(),
        "--name".into(),
        name.clone(),
        "--out".into(),
        out.display().to_string(),
    ])?]);
    let start = Instant::now();
    while ctl.ready.seq.load(Ordering::Acquire) == 0 {
        if start.elapsed() > Duration::from_secs(20) || child.0[0].try_wait()?.is_some() {
            bail!("the {} writer never opened its channel", channel.name());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    if let Ends::Blackboard(v) = &mut readers.ends {
        let writer = child.0[0].id();
        *v = (0..READERS)
            .map(|_| link::Reader::open(&node, &name, SWARM_N, J, writer))
            .collect::<Result<_, _>>()?;
    }
    let mut f = Figures {
        read: hist(),
        first: hist(),
        empty: hist(),
        write: hist(),
    };
    for k in 1..=(warmup + samples) as u64 {
        ctl.want.seq.store(k, Ordering::Release);
        let mut spins = 0u32;
        while ctl.done.seq.load(Ordering::Acquire) != k {
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1 << 20) && child.0[0].try_wait()?.is_some() {
                bail!("the {} writer died at message {k}", channel.name());
            }
            std::hint::spin_loop();
        }
        let record = k as usize > warmup;
        for i in 0..READERS {
            let r = (k as usize + i) % READERS;
            let t0 = Instant::now();
            let got = readers.read(r)?;
            let dt = ns(t0);
            if got != Some(k) {
                bail!(
                    "{}: reader {r} read {got:?} for message {k}",
                    channel.name()
                );
            }
            if record {
                f.read.record(dt)?;
                if i == 0 {
                    f.first.record(dt)?;
                }
            }
        }
        let r = k as usize % READERS;
        let t0 = Instant::now();
        let fresh = readers.poll(r)?;
        let dt = ns(t0);
        if fresh {
            bail!(
                "{}: reader {r} found a message after message {k}",
                channel.name()
            );
        }
        if record {
            f.empty.record(dt)?;
        }
    }
    ctl.want.seq.store(u64::MAX, Ordering::Release);
    let status = child.0[0].wait()?;
    if !status.success() {
        bail!("the {} writer failed: {status}", channel.name());
    }
    let bytes = std::fs::read(&out).context("the writer's timings")?;
    for c in bytes.chunks_exact(8).skip(warmup) {
        f.write.record(u64::from_ne_bytes(c.try_into()?).max(1))?;
    }
    drop(readers);
    drop(keep);
    drop(node);
    let _ = iox::release_swarm(&config, &name);
    let _ = std::fs::remove_file(ctl_path(&name));
    let _ = std::fs::remove_dir_all(&dir);
    Ok(f)
}

/// The clock's own cost: `count` empty timed regions.
fn clock(count: usize) -> Result<Figures> {
    let mut h = hist();
    for _ in 0..count {
        let t0 = Instant::now();
        h.record(ns(t0))?;
    }
    Ok(Figures {
        read: h.clone(),
        first: h.clone(),
        empty: h.clone(),
        write: h,
    })
}

/// The writer's end of a channel.
enum Writer {
    PubSub(link::PubSubWriter),
    Newest(iceoryx2::port::publisher::Publisher<Svc, Msg, ()>),
    Blackboard(Box<link::Writer>),
    SeqLock(&'static SeqLock),
}

impl Writer {
    fn write(&self, m: Msg) -> Result<()> {
        match self {
            Writer::PubSub(w) => w.publish(&m.0)?,
            Writer::Newest(p) => {
                p.loan_uninit()
                    .or_debug()?
                    .write_payload(m)
                    .send()
                    .or_debug()?;
            }
            Writer::Blackboard(w) => w.publish(&m.0),
            Writer::SeqLock(l) => l.write(&m.0),
        }
        Ok(())
    }
}

/// The writer process (`bench neighbour-writer`, on CPU 1): writes each message the
/// readers ask for, timing each write, and leaves the timings in `out` at the stop.
pub fn neighbour_writer(channel: Channel, name: &str, out: &Path) -> Result<()> {
    let ctl = ctl(name, false)?;
    let config = config(name, channel)?;
    let node = iox::node(&config, "writer")?;
    let mut keep: Vec<Box<dyn Any>> = Vec::new();
    let writer = match channel {
        Channel::PubSub => Writer::PubSub(link::PubSubWriter::open(&node, name, SWARM_N, J)?),
        Channel::PubSubNewest => {
            let svc = newest_service(&node)?;
            let p = svc.publisher_builder().create().or_debug()?;
            keep.push(Box::new(svc));
            Writer::Newest(p)
        }
        Channel::Blackboard => {
            Writer::Blackboard(Box::new(link::Writer::open(&node, name, SWARM_N, J)?))
        }
        Channel::SeqLock => Writer::SeqLock(&ctl.seqlock),
        Channel::Clock => bail!("the clock row has no writer"),
    };
    ctl.ready.seq.store(1, Ordering::Release);
    let mut times: Vec<u8> = Vec::new();
    let mut done = 0;
    let mut idle = Instant::now();
    let mut spins = 0u32;
    loop {
        let k = ctl.want.seq.load(Ordering::Acquire);
        if k == u64::MAX {
            break;
        }
        if k != done {
            let t0 = Instant::now();
            writer.write(msg(k))?;
            times.extend_from_slice(&ns(t0).to_ne_bytes());
            ctl.done.seq.store(k, Ordering::Release);
            done = k;
            idle = Instant::now();
        }
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(1 << 20) && idle.elapsed() > Duration::from_secs(30) {
            bail!("neighbour writer: no request for 30 s");
        }
        std::hint::spin_loop();
    }
    std::fs::write(out, &times)?;
    drop(writer);
    drop(keep);
    drop(node);
    Ok(())
}
