//! The shell of `vehicle-sim` for Crazyflies: one UDP socket per vehicle, one CRTP packet
//! a datagram (header and data, no checksum: cflib 0.1.34's `udpdriver.py`, CrazySim),
//! every vehicle stepped in one thread in real time (absolute deadlines, [`PHYSICS_DT`]
//! apart, as `crate::mavlink::serve` does), the sockets read without blocking before each
//! step.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use crtp::Packet;
use topology::Swarm;

use super::firmware::{self, Options as FirmwareOptions};
use super::sim::{Physics, SimCrazyflie, PHYSICS_DT};
use super::{served, CfError, Served};

/// What the shell fails with.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// the graph file's Crazyflies cannot be served
    #[error(transparent)]
    Cf(#[from] CfError),
    /// a vehicle's address is taken or cannot be opened
    #[error("agent {agent}: cannot open UDP {addr}: {source} (is another vehicle-sim or CrazySim serving it? --base-port moves the default ports)")]
    Bind {
        /// the agent
        agent: usize,
        /// its address
        addr: SocketAddr,
        /// why
        source: std::io::Error,
    },
}

/// How `vehicle-sim` serves Crazyflies.
#[derive(Debug, Clone)]
pub struct Options {
    /// agent `i` without a `udp://` URI listens on `127.0.0.1:(base + i)`
    pub base: u16,
    /// serve only these agents (`None`: all)
    pub only: Option<Vec<usize>>,
    /// serve every agent of a file without vehicles as a Crazyflie (`--crazyflie`)
    pub all: bool,
    /// how each firmware is built (battery, arming)
    pub firmware: FirmwareOptions,
    /// stop after this long (`None`: until killed)
    pub run_for: Option<Duration>,
}

/// If the loop falls this far behind its deadlines, it gives up the lost time instead of
/// running the steps back to back.
const MAX_LAG: Duration = Duration::from_millis(100);

/// One vehicle's link: its socket and its client.
struct Link {
    socket: UdpSocket,
    client: Option<SocketAddr>,
}

impl Link {
    fn send(&self, p: &Packet) {
        if let Some(to) = self.client {
            // a client that went away refuses (ICMP): the vehicle flies on regardless
            let _ = self.socket.send_to(&p.to_bytes(), to);
        }
    }
}

/// The vehicles of `swarm` to serve, or why not (a file with no Crazyflie serves none).
pub fn list(swarm: &Swarm, opts: &Options) -> Result<Vec<Served>, CfError> {
    served(swarm, opts.base, opts.only.as_deref(), opts.all)
}

/// Serves the Crazyflies of `swarm` until killed (or `opts.run_for`), printing what each
/// firmware does.
pub fn serve(swarm: &Swarm, opts: &Options) -> Result<(), ServeError> {
    let spec = swarm
        .vehicle
        .as_ref()
        .ok_or_else(|| CfError::NotQuadrotors {
            path: swarm.path.display().to_string(),
            model: swarm.model.to_string(),
        })?;
    let physics = Physics::new(spec).map_err(CfError::from)?;
    let list = list(swarm, opts)?;
    let mut vehicles = Vec::with_capacity(list.len());
    let mut links = Vec::with_capacity(list.len());
    for s in &list {
        let bind = |e| ServeError::Bind {
            agent: s.agent,
            addr: s.addr,
            source: e,
        };
        let socket = UdpSocket::bind(s.addr).map_err(bind)?;
        socket.set_nonblocking(true).map_err(bind)?;
        links.push(Link {
            socket,
            client: None,
        });
        vehicles.push(SimCrazyflie::new(s.agent, s.xy, s.origin, opts.firmware));
        println!(
            "agent {} ({}): Crazyflie 2.1 (CRTP protocol {}), on the ground at ({:.2}, {:.2}), its estimate's origin at ({:.2}, {:.2}, {:.2}), battery {:.2} V; listens on udp://{}",
            s.agent,
            if s.agent == 0 { "the leader" } else { "a follower" },
            crtp::platform::PROTOCOL_VERSION,
            s.xy[0],
            s.xy[1],
            s.origin.x,
            s.origin.y,
            s.origin.z,
            vehicles.last().map_or(0.0, |v: &SimCrazyflie| v.firmware.vbat()),
            s.addr
        );
    }
    println!(
        "{} simulated Crazyflie(s) of {} flying in real time ({} Hz physics); Ctrl-C stops",
        vehicles.len(),
        swarm.name,
        (1.0 / PHYSICS_DT).round()
    );
    run(&mut vehicles, &mut links, &physics, opts.run_for);
    Ok(())
}

/// The real-time loop.
fn run(
    vehicles: &mut [SimCrazyflie],
    links: &mut [Link],
    physics: &Physics,
    run_for: Option<Duration>,
) {
    let mut start = Instant::now();
    let mut buf = vec![0u8; 2048];
    let mut out: Vec<Packet> = Vec::new();
    let mut slips = 0u64;
    let mut diverged = vec![false; vehicles.len()];
    for k in 0u64.. {
        let t = k as f64 * PHYSICS_DT;
        if run_for.is_some_and(|d| t >= d.as_secs_f64()) {
            return;
        }
        for (i, (v, l)) in vehicles.iter_mut().zip(links.iter_mut()).enumerate() {
            out.clear();
            receive(v, l, t, &mut buf);
            if !v.step(t, physics, &mut out) && !diverged[i] {
                diverged[i] = true;
                println!(
                    "{t:9.3} s  agent {}: the model diverged (a setpoint it cannot fly); put back on the ground",
                    v.agent
                );
            }
            for p in &out {
                l.send(p);
            }
            for line in v.firmware.take_log() {
                println!(
                    "{t:9.3} s  agent {} ({:?}): {line}",
                    v.agent,
                    v.firmware.supervisor()
                );
            }
        }
        let deadline = start + Duration::from_secs_f64((k + 1) as f64 * PHYSICS_DT);
        let now = Instant::now();
        if let Some(wait) = deadline.checked_duration_since(now) {
            std::thread::sleep(wait);
        } else if now - deadline > MAX_LAG {
            start += now - deadline;
            slips += 1;
            if slips.is_power_of_two() {
                println!(
                    "{t:9.3} s  the loop fell more than {} ms behind real time ({slips} time(s) so far): too much work for this machine",
                    MAX_LAG.as_millis()
                );
            }
        }
    }
}

/// Everything that arrived for vehicle `v` since the last step, in order, answered as it
/// comes. The client is whoever sent the last CRTP packet (cflib's socket is connected to
/// the vehicle's address, so it hears only the vehicle). A lone null packet (`0xFF`) is
/// cflib's UDP scan probe (`udpdriver.py: scan_interface`, any answer lists the vehicle):
/// answered with a null packet, which every CRTP stack drops, to its sender alone.
fn receive(v: &mut SimCrazyflie, l: &mut Link, t: f64, buf: &mut [u8]) {
    let mut errors = 0;
    while errors < 16 {
        match l.socket.recv_from(buf) {
            Ok((n, from)) => {
                let b = &buf[..n];
                if n == 1 && Packet::is_null(b) {
                    let _ = l.socket.send_to(&[0xFF], from);
                    continue;
                }
                if Packet::is_null(b) {
                    continue;
                }
                let Ok(p) = Packet::from_bytes(b) else {
                    continue;
                };
                if l.client != Some(from) {
                    println!("{t:9.3} s  agent {}: a client at {from}", v.agent);
                    l.client = Some(from);
                }
                let mut answers = Vec::new();
                v.receive(t, &p, &mut answers);
                for a in &answers {
                    l.send(a);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return,
            // an ICMP refusal of an earlier send, or an interrupted call: read on
            Err(_) => errors += 1,
        }
    }
}

/// The battery's and the build's options a test or the command line may set.
pub fn firmware_options(start_volts: Option<f64>, capacity_mah: Option<f64>) -> FirmwareOptions {
    let d = firmware::BatteryOptions::default();
    FirmwareOptions {
        battery: firmware::BatteryOptions {
            start_volts: start_volts.unwrap_or(d.start_volts),
            capacity_mah: capacity_mah.unwrap_or(d.capacity_mah),
        },
        require_arming: false,
    }
}
