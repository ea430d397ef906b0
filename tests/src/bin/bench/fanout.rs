//! Fan-out: the leader's message to K subscribers, blocking on one event that wakes all.

use std::io::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use link_iceoryx2 as iox;

use crate::harness::{hist, mono_ns, msg, spawn_self, terminated, Guard, Msg, OrDebug as _};

/// The fan-out's publish-subscribe and event services.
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
        .or_debug()?;
    let ev = node
        .service_builder(&ServiceName::new("bench/fan-ev")?)
        .event()
        .max_notifiers(1)
        .max_listeners(k)
        .max_nodes(k + 1)
        .open_or_create()
        .or_debug()?;
    Ok((svc, ev))
}

/// The leader's message to `k` subscriber processes, `samples` of them paced at 1 kHz:
/// the one-way latencies of every subscriber, stamped by the publisher.
pub fn fanout(k: usize, samples: usize) -> Result<Histogram<u64>> {
    let name = format!("bench-{}-fan{k}", std::process::id());
    let config = iox::config(&name)?;
    let node = iox::node(&config, "leader")?;
    let (svc, ev) = fan_services(&node, k)?;
    let tx = svc.publisher_builder().create().or_debug()?;
    let notify = ev.notifier_builder().create().or_debug()?;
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
        tx.send_copy(m).or_debug()?;
        notify.notify().or_debug()?;
        let next = start + Duration::from_micros(1000 * (i as u64 + 1));
        let now = Instant::now();
        if next > Instant::now() {
            std::thread::sleep(next - now);
        }
    }
    let mut stop = msg(0);
    stop.0.flags = 1;
    tx.send_copy(stop).or_debug()?;
    notify.notify().or_debug()?;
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

/// One subscriber: records each message's one-way latency, writes them to `out` at the stop message.
pub fn fanout_sub(name: &str, k: usize, out: &Path) -> Result<()> {
    let config = iox::config(name)?;
    let node = iox::node(&config, &format!("sub-{}", std::process::id()))?;
    let (svc, ev) = fan_services(&node, k)?;
    let rx = svc.subscriber_builder().create().or_debug()?;
    let listen = ev.listener_builder().create().or_debug()?;
    let mut lat: Vec<u8> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        terminated(&node)?;
        listen
            .timed_wait(|_| {}, Duration::from_millis(100))
            .or_debug()?;
        while let Some(s) = rx.receive().or_debug()? {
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
