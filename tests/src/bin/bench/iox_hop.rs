//! One hop over iceoryx2, in four flavors: the swarm's services busy-polled, with an
//! event notification, with the swarm's latch (how its processes wait), and iceoryx2's
//! own benchmark settings (the floor the swarm's services are held to).

use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use link_iceoryx2 as iox;

use crate::harness::{hist, msg, spawn_self, terminated, Guard, Msg, OrDebug as _};

/// How an iceoryx2 hop is sent and waited for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavor {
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
    /// The transport's name in the JSON contract and on the echo's command line.
    pub fn name(self) -> &'static str {
        match self {
            Flavor::Spin => "iceoryx2_spin",
            Flavor::Blocking => "iceoryx2_blocking",
            Flavor::Latch => "iceoryx2_latch",
            Flavor::Floor => "iceoryx2_floor",
        }
    }

    /// The flavor of a transport name.
    pub fn of(name: &str) -> Option<Self> {
        [Flavor::Spin, Flavor::Blocking, Flavor::Latch, Flavor::Floor]
            .into_iter()
            .find(|f| f.name() == name)
    }
}

/// One side of an iceoryx2 ping-pong: a publisher and a subscriber each way, an event
/// each way (`Blocking`) or the pair's latch (`Latch`).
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

/// Opens side `me` of the pair `name`, its services created by whichever side comes first.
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
            .or_debug()
    };
    let event = |dir: &str| -> Result<_> {
        node.service_builder(&ServiceName::new(&format!("bench/{dir}-ev"))?)
            .event()
            .max_notifiers(1)
            .max_listeners(1)
            .open_or_create()
            .or_debug()
    };
    let (out_s, in_s) = (
        pubsub(&format!("{me}-to-{other}"))?,
        pubsub(&format!("{other}-to-{me}"))?,
    );
    let (out_e, in_e) = (
        event(&format!("{me}-to-{other}"))?,
        event(&format!("{other}-to-{me}"))?,
    );
    let tx = out_s.publisher_builder().create().or_debug()?;
    let rx = in_s
        .subscriber_builder()
        .buffer_size(buffer)
        .create()
        .or_debug()?;
    let notify = out_e.notifier_builder().create().or_debug()?;
    let listen = in_e.listener_builder().create().or_debug()?;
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
            let sample = self.tx.loan_uninit().or_debug()?;
            sample.write_payload(m).send().or_debug()?;
        }
        match (self.flavor, &self.latch) {
            (Flavor::Blocking, _) => {
                self.notify.notify().or_debug()?;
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
            if let Some(s) = self.rx.receive().or_debug()? {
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
                        .or_debug()?;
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

/// One hop over iceoryx2 in `flavor`: half the round trip to an echo process, `samples`
/// of them after `warmup`.
pub fn iox_pingpong(flavor: Flavor, warmup: usize, samples: usize) -> Result<Histogram<u64>> {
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

/// The echo side: sends every message back until the stop message.
pub fn iox_echo(name: &str, flavor: Flavor) -> Result<()> {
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
