//! One Crazyflie's CRTP link: the shell around its [`CfSequence`], and the fleet's
//! [`Driver`] of a Crazyflie.
//!
//! Two threads per vehicle. The receiver takes every packet in (one CRTP packet a
//! datagram on UDP) and keeps them, up to [`MAX_INBOX`], for the next step; the sender
//! streams the newest full-state setpoint the sequence allowed out at the setpoint rate,
//! checks once more that it lies in the fence with every number finite (and drops it if
//! not), and sends a link echo every [`KEEPALIVE`] (as cflib's latency pings do), so that
//! the vehicle's link stays active while nothing streams and a silent link is told from
//! a silent log.
//! Commands go from the caller's thread as the sequence asks.
//!
//! `udp://IP:PORT` is this side's own link (cflib's UDP driver and CrazySim speak it):
//! a socket connected to the vehicle's address. `radio://` and `usb://` go through a
//! Crazyradio or USB with Bitcraze's `crazyflie-link` ([`crate::crazyflie::radio`]).

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crtp::commander::{self, FullState};
use crtp::Packet;
use plant_sim::summary::VehicleEvent;
use topology::{CfLink as LinkKind, Fence};

use crate::crazyflie::radio::{self, RadioPort, RadioSender};
use crate::crazyflie::sequence::{Action, CfError, CfSequence};
use crate::fleet::{Driver, DriverError};
use crate::lock;
use crate::Demand;

/// How long the receiver blocks on the socket before it looks whether it is to stop.
const RECV_POLL: Duration = Duration::from_millis(100);
/// The sender runs this much above the setpoint rate, so that scheduling jitter never
/// takes a window of the stream below the rate.
const RATE_MARGIN: f64 = 1.02;
/// A link echo this often keeps the link active and shows it alive.
pub const KEEPALIVE: Duration = Duration::from_millis(100);
/// Packets kept between two steps at most (a flood is cut, not stored).
pub const MAX_INBOX: usize = 4096;

/// Why a Crazyflie's link could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum CfLinkError {
    /// a Crazyradio or USB link that `crazyflie-link` could not open
    #[error("{name}: cannot open {uri}: {reason}")]
    Radio {
        /// the vehicle
        name: String,
        /// its URI
        uri: String,
        /// `crazyflie-link`'s reason
        reason: String,
    },
    /// the socket could not be opened
    #[error("{name}: cannot open {uri}: {source}")]
    Open {
        /// the vehicle
        name: String,
        /// its URI
        uri: String,
        /// the socket's error
        source: std::io::Error,
    },
}

/// How the ground streams to every Crazyflie.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CfGround {
    /// `[crazyflie] setpoint_rate`, Hz
    pub setpoint_rate: f64,
    /// `[crazyflie] fence`
    pub fence: Fence,
}

/// What the two threads share with the caller.
struct Shared {
    inbox: Mutex<Vec<Packet>>,
    stream: Mutex<Option<FullState>>,
    sent: AtomicU64,
    refused: AtomicU64,
    stop: AtomicBool,
}

/// Where a link's packets go: a UDP socket, or a radio or USB link's port.
#[derive(Clone)]
enum Wire {
    Udp(Arc<UdpSocket>),
    Radio(RadioSender),
}

impl Wire {
    /// Sends `p`; a send that fails (no route, a full buffer, a closed radio link) is a
    /// lost packet: the sequence sends again what goes unanswered.
    fn send(&self, p: &Packet) {
        match self {
            Wire::Udp(s) => {
                let _ = s.send(&p.to_bytes());
            }
            Wire::Radio(r) => {
                let _ = r.send(p);
            }
        }
    }
}

/// Where the receiver reads.
enum Incoming {
    Udp(Arc<UdpSocket>),
    Radio(RadioPort),
}

/// One Crazyflie's link and its flight sequence.
pub struct CfLink {
    /// the vehicle's flight sequence
    pub sequence: CfSequence,
    wire: Wire,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl CfLink {
    /// Opens `sequence`'s vehicle on `link` and starts the receiver and the sender;
    /// `epoch` is the sequence's clock.
    pub fn open(
        sequence: CfSequence,
        link: &LinkKind,
        ground: CfGround,
        epoch: Instant,
    ) -> Result<Self, CfLinkError> {
        let cfg = sequence.config().clone();
        let open = |source| CfLinkError::Open {
            name: cfg.name(),
            uri: cfg.uri.clone(),
            source,
        };
        let (wire, incoming) = match link {
            LinkKind::Udp(addr) => {
                let any: SocketAddr = if addr.is_ipv4() {
                    "0.0.0.0:0".parse().expect("an address")
                } else {
                    "[::]:0".parse().expect("an address")
                };
                let socket = UdpSocket::bind(any).map_err(open)?;
                socket.connect(addr).map_err(open)?;
                socket.set_read_timeout(Some(RECV_POLL)).map_err(open)?;
                let socket = Arc::new(socket);
                (Wire::Udp(socket.clone()), Incoming::Udp(socket))
            }
            LinkKind::Radio | LinkKind::Usb => {
                let timeout = Duration::from_secs_f64(cfg.connect_timeout.max(1.0));
                let port = radio::open(&cfg.uri, timeout).map_err(|reason| CfLinkError::Radio {
                    name: cfg.name(),
                    uri: cfg.uri.clone(),
                    reason,
                })?;
                (Wire::Radio(port.sender()), Incoming::Radio(port))
            }
        };
        let shared = Arc::new(Shared {
            inbox: Mutex::new(Vec::new()),
            stream: Mutex::new(None),
            sent: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let mut l = Self {
            sequence,
            wire,
            shared,
            threads: Vec::new(),
        };
        let sh = l.shared.clone();
        let rx = std::thread::Builder::new()
            .name(format!("cf-rx-{}", cfg.agent))
            .spawn(move || receive(incoming, &sh))
            .map_err(open)?;
        l.threads.push(rx);
        let (sock, sh) = (l.wire.clone(), l.shared.clone());
        let origin = cfg.origin;
        let tx = std::thread::Builder::new()
            .name(format!("cf-tx-{}", cfg.agent))
            .spawn(move || transmit(&sock, &sh, ground, origin, epoch))
            .map_err(open)?;
        l.threads.push(tx);
        Ok(l)
    }

    /// Steps the sequence at `now` on what came in, sends what it asks and streams what
    /// it says; its events and its error, if any.
    pub fn step_sequence(
        &mut self,
        now: f64,
        demand: Demand,
    ) -> (Vec<VehicleEvent>, Option<CfError>) {
        let inbox = std::mem::take(&mut *lock(&self.shared.inbox));
        let mut events = Vec::new();
        let mut error = None;
        let actions = self.sequence.step(now, &inbox, demand);
        // The stream in force is set before the step's packets go, under the lock the
        // sender streams under: no setpoint can follow a `notify_setpoint_stop` (it would
        // take the vehicle back from its high-level commander, which then ignores the
        // landing until the commander's watchdog).
        let mut stream = lock(&self.shared.stream);
        if let Some(Action::Stream(s)) = actions
            .iter()
            .rev()
            .find(|a| matches!(a, Action::Stream(_)))
        {
            *stream = *s;
        }
        for action in actions {
            match action {
                Action::Send(p) => self.wire.send(&p),
                Action::Stream(_) => {}
                Action::Record(e) => events.push(e),
                Action::Fail(e) => error = error.or(Some(e)),
            }
        }
        drop(stream);
        (events, error)
    }
}

/// Takes every packet in (a datagram each on UDP), until told to stop.
fn receive(incoming: Incoming, shared: &Shared) {
    let mut buf = [0u8; 64];
    while !shared.stop.load(Ordering::Relaxed) {
        // an error is a timeout, or the vehicle's port not open yet (ICMP refused): go on
        let p = match &incoming {
            Incoming::Udp(socket) => socket
                .recv(&mut buf)
                .ok()
                .and_then(|n| Packet::from_bytes(&buf[..n]).ok()),
            Incoming::Radio(port) => port.recv(RECV_POLL),
        };
        if let Some(p) = p {
            let mut inbox = lock(&shared.inbox);
            if inbox.len() < MAX_INBOX {
                inbox.push(p);
            }
        }
    }
}

/// Streams the newest setpoint at the rate, or keeps the link alive, until told to stop.
fn transmit(
    socket: &Wire,
    shared: &Shared,
    ground: CfGround,
    origin: nalgebra::Vector3<f64>,
    epoch: Instant,
) {
    let period = Duration::from_secs_f64(1.0 / (ground.setpoint_rate * RATE_MARGIN));
    let mut next = Instant::now();
    let mut last_echo = Instant::now() - KEEPALIVE;
    while !shared.stop.load(Ordering::Relaxed) {
        // sent under the lock: the caller's packets of a step and a setpoint never cross
        let guard = lock(&shared.stream);
        if let Some(s) = *guard {
            let world = [s.p[0] + origin.x, s.p[1] + origin.y, s.p[2] + origin.z];
            let finite = s.p.iter().chain(&s.v).chain(&s.a).all(|c| c.is_finite());
            match commander::full_state(&s) {
                Ok(p) if finite && ground.fence.contains(&world) => {
                    socket.send(&p);
                    shared.sent.fetch_add(1, Ordering::Relaxed);
                }
                _ => {
                    shared.refused.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        if last_echo.elapsed() >= KEEPALIVE {
            // cflib's latency ping: a 0 and the time, echoed by the vehicle, streaming or
            // not, so that a silent link and a silent log are told apart
            socket.send(&crtp::packet::echo_ping(epoch.elapsed().as_secs_f64()));
            last_echo = Instant::now();
        }
        drop(guard);
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            // fell behind (the machine stalled it): one send now, not a burst
            next = now;
        }
    }
}

impl Driver for CfLink {
    fn name(&self) -> String {
        self.sequence.config().name()
    }

    fn step(&mut self, now: f64, demand: Demand) -> (Vec<VehicleEvent>, Option<DriverError>) {
        let (events, error) = self.step_sequence(now, demand);
        (events, error.map(|e| Box::new(e) as DriverError))
    }

    fn state(&self) -> Option<vehicle::State> {
        self.sequence.state()
    }

    fn streaming(&self) -> Option<vehicle::Setpoint> {
        self.sequence.streaming()
    }

    fn at_start(&self) -> bool {
        self.sequence.at_start()
    }

    fn is_down(&self) -> bool {
        self.sequence.is_down()
    }

    fn stuck(&self) -> bool {
        self.sequence.stuck()
    }

    fn system_id(&self) -> Option<u8> {
        None
    }

    fn setpoints_sent(&self) -> u64 {
        self.shared.sent.load(Ordering::Relaxed)
    }

    fn setpoints_refused(&self) -> u64 {
        self.shared.refused.load(Ordering::Relaxed)
    }
}

impl Drop for CfLink {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
