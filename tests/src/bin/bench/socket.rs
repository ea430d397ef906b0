//! One hop over a Unix domain datagram socket and over UDP on loopback, blocking in
//! `recv`: what a transport through the kernel costs next to shared memory.

use std::io;
use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use hdrhistogram::Histogram;

use crate::harness::{as_bytes, hist, msg, spawn_self, tick_of, Guard};

/// One hop over UDP (`udp`) or a Unix datagram socket: half the round trip to an echo
/// process, `samples` of them after `warmup`.
pub fn socket_pingpong(udp: bool, warmup: usize, samples: usize) -> Result<Histogram<u64>> {
    let mut buf = [0u8; 256];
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
        let h = pingpong(
            "udp",
            warmup,
            total,
            |b| sock.send_to(b, peer),
            |b| sock.recv(b),
        )?;
        sock.send_to(b"stop", peer)?;
        Ok(h)
    } else {
        let dir = std::env::temp_dir().join(format!("formation-bench-uds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let me = dir.join("ping.sock");
        let sock = UnixDatagram::bind(&me)?;
        let child = Guard(vec![spawn_self(&[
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
        let h = pingpong(
            "uds",
            warmup,
            total,
            |b| sock.send_to(b, &peer),
            |b| sock.recv(b),
        )?;
        sock.send_to(b"stop", &peer)?;
        drop(child);
        let _ = std::fs::remove_dir_all(&dir);
        Ok(h)
    }
}

/// The ping side's loop over a connected pair of datagram sockets: `total` round trips,
/// the first `warmup` not recorded, each answer checked to be the message sent.
fn pingpong(
    what: &str,
    warmup: usize,
    total: usize,
    send: impl Fn(&[u8]) -> io::Result<usize>,
    recv: impl Fn(&mut [u8]) -> io::Result<usize>,
) -> Result<Histogram<u64>> {
    let m = msg(0);
    let size = as_bytes(&m).len();
    let mut buf = [0u8; 256];
    let mut h = hist();
    for i in 0..total as u64 {
        let mut mm = m;
        mm.0.tick = i;
        let t0 = Instant::now();
        send(as_bytes(&mm))?;
        let n = recv(&mut buf)?;
        if n != size || tick_of(&buf) != i {
            bail!("{what}: wrong answer");
        }
        if i as usize >= warmup {
            h.record((t0.elapsed().as_nanos() as u64 / 2).max(1))?;
        }
    }
    Ok(h)
}

/// The echo side: sends every datagram back to `peer` (UDP: to its sender) until "stop".
pub fn socket_echo(udp: bool, name: &str, peer: &str) -> Result<()> {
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
