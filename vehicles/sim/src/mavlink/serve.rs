//! The shell of `vehicle-sim` for MAVLink vehicles: one UDP socket per vehicle, every vehicle stepped in one
//! thread in real time (absolute deadlines, [`PHYSICS_DT`] apart, the thread sleeping to
//! the next one), the sockets read without blocking before each step.

use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader};
use topology::Swarm;

use super::sim::{Physics, SimVehicle, PHYSICS_DT};
use super::{served, Served, SitlError};
use vehicle::frame::Geodetic;

/// What the shell fails with.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// the graph file's vehicles cannot be served
    #[error(transparent)]
    Sitl(#[from] SitlError),
    /// a vehicle's port is taken or cannot be opened
    #[error("agent {agent}: cannot open UDP port {port}: {source} (is another vehicle-sim or PX4 SITL serving it? --base-port moves every port)")]
    Bind {
        /// the agent
        agent: usize,
        /// its own port
        port: u16,
        /// why
        source: std::io::Error,
    },
}

/// How `vehicle-sim` serves MAVLink vehicles.
#[derive(Debug, Clone)]
pub struct Options {
    /// the ground's first port (agent `i` sends to `base + i`)
    pub base: u16,
    /// serve only these agents (`None`: all)
    pub only: Option<Vec<usize>>,
    /// where the ground is (PX4 SITL: 127.0.0.1)
    pub gcs: IpAddr,
    /// the world origin's place on the Earth
    pub geo: Geodetic,
    /// stop after this long (`None`: until killed)
    pub run_for: Option<Duration>,
}

/// If the loop falls this far behind its deadlines (the machine stalled it), it gives up
/// the lost time instead of running the steps back to back.
const MAX_LAG: Duration = Duration::from_millis(100);

/// One vehicle's link: its socket and where its messages go.
struct Link {
    socket: UdpSocket,
    dest: SocketAddr,
    sequence: u8,
    bytes: Vec<u8>,
}

impl Link {
    fn send(&mut self, sysid: u8, msg: &MavMessage) {
        let header = MavHeader {
            system_id: u32::from(sysid),
            component_id: 1,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.bytes.clear();
        if mavlink::write_v2_msg(&mut self.bytes, header, msg).is_ok() {
            // a ground that is not there yet refuses (ICMP): the vehicle talks on regardless
            let _ = self.socket.send_to(&self.bytes, self.dest);
        }
    }
}

/// Serves the vehicles of `swarm` until killed (or `opts.run_for`), printing what each
/// autopilot does.
pub fn serve(swarm: &Swarm, opts: &Options) -> Result<(), ServeError> {
    let spec = swarm
        .vehicle
        .as_ref()
        .ok_or_else(|| SitlError::NotQuadrotors {
            path: swarm.path.display().to_string(),
            model: swarm.model.to_string(),
        })?;
    let physics = Physics::new(spec).map_err(SitlError::from)?;
    let list = served(swarm, opts.base, opts.only.as_deref())?;
    let mut vehicles = Vec::with_capacity(list.len());
    let mut links = Vec::with_capacity(list.len());
    for s in &list {
        links.push(open(s, opts.gcs)?);
        vehicles.push(SimVehicle::new(
            s.agent, s.xy, s.firmware, s.origin, opts.geo, &physics,
        ));
        println!(
            "agent {} ({}): MAVLink system {}, {} (custom modes as {}), on the ground at ({:.2}, {:.2}); sends to {}, listens on 0.0.0.0:{}",
            s.agent,
            if s.agent == 0 { "the leader" } else { "a follower" },
            s.agent + 1,
            s.firmware.as_str(),
            match s.firmware {
                super::Firmware::Px4 => "PX4",
                super::Firmware::ArduCopter => "ArduCopter",
            },
            s.xy[0],
            s.xy[1],
            SocketAddr::new(opts.gcs, s.ground_port),
            s.own_port
        );
    }
    println!(
        "{} simulated vehicle(s) of {} flying in real time ({} Hz physics); Ctrl-C stops",
        vehicles.len(),
        swarm.name,
        (1.0 / PHYSICS_DT).round()
    );
    run(&mut vehicles, &mut links, &physics, opts.run_for);
    Ok(())
}

fn open(s: &Served, gcs: IpAddr) -> Result<Link, ServeError> {
    let bind = |e| ServeError::Bind {
        agent: s.agent,
        port: s.own_port,
        source: e,
    };
    let socket = UdpSocket::bind(("0.0.0.0", s.own_port)).map_err(bind)?;
    socket.set_nonblocking(true).map_err(bind)?;
    Ok(Link {
        socket,
        dest: SocketAddr::new(gcs, s.ground_port),
        sequence: 0,
        bytes: Vec::with_capacity(300),
    })
}

/// The real-time loop.
fn run(
    vehicles: &mut [SimVehicle],
    links: &mut [Link],
    physics: &Physics,
    run_for: Option<Duration>,
) {
    let mut start = Instant::now();
    let mut buf = vec![0u8; 65536];
    let mut out: Vec<MavMessage> = Vec::new();
    let mut slips = 0u64;
    let mut diverged = vec![false; vehicles.len()];
    for k in 0u64.. {
        let t = k as f64 * PHYSICS_DT;
        if run_for.is_some_and(|d| t >= d.as_secs_f64()) {
            return;
        }
        for (i, (v, l)) in vehicles.iter_mut().zip(links.iter_mut()).enumerate() {
            out.clear();
            receive(v, l, t, &mut buf, &mut out);
            if !v.step(t, physics, &mut out) && !diverged[i] {
                diverged[i] = true;
                println!(
                    "{t:9.3} s  agent {}: the model diverged (a setpoint it cannot fly); put back on the ground",
                    v.agent
                );
            }
            let sysid = v.autopilot.sysid();
            for m in &out {
                l.send(sysid, m);
            }
            for line in v.autopilot.take_log() {
                println!(
                    "{t:9.3} s  agent {} ({}, {}): {line}",
                    v.agent,
                    v.autopilot.firmware().as_str(),
                    v.autopilot.mode().name()
                );
            }
        }
        let deadline = start + Duration::from_secs_f64((k + 1) as f64 * PHYSICS_DT);
        let now = Instant::now();
        if let Some(wait) = deadline.checked_duration_since(now) {
            std::thread::sleep(wait);
        } else if now - deadline > MAX_LAG {
            // stalled: the simulation goes on from now, behind the wall clock by the stall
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

/// Everything that arrived for vehicle `v` since the last step, in order; the vehicle
/// answers whoever last sent to it (as PX4's MAVLink UDP instance does).
fn receive(v: &mut SimVehicle, l: &mut Link, t: f64, buf: &mut [u8], out: &mut Vec<MavMessage>) {
    let mut errors = 0;
    while errors < 16 {
        match l.socket.recv_from(buf) {
            Ok((n, from)) => {
                l.dest = from;
                let mut reader = MavlinkReader::new(&buf[..n]);
                // a datagram holds whole frames; a bad or unknown one is skipped
                for _ in 0..n {
                    match reader.read_any_message::<MavMessage>() {
                        Ok((_, msg)) => v.receive(t, &msg, out),
                        Err(mavlink::error::MessageReadError::Io(_)) => break,
                        Err(_) => continue,
                    }
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return,
            // an ICMP refusal of an earlier send, or an interrupted call: read on (a
            // socket that keeps failing is read again at the next step)
            Err(_) => errors += 1,
        }
    }
}
