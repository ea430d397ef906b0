//! One vehicle's MAVLink 2 connection: the shell around its [`Sequence`].
//!
//! Two threads per vehicle. The receiver takes every message in, locks onto the first
//! autopilot that sends a heartbeat (its system and component: the addressee of
//! everything sent after; [`crate::fleet`] stops a start in which two links locked onto
//! one system id), keeps the newest of each kind the sequence reads, every
//! `COMMAND_ACK`, and the time anything at all was last heard from that system; any other
//! message, a bad packet or another system's traffic is dropped. The sender sends the
//! ground's `HEARTBEAT` at 1 Hz (`MAV_TYPE_GCS`, `MAV_AUTOPILOT_INVALID`, from the
//! `[mavlink]` system and component ids) and streams the newest setpoint the sequence
//! allowed out, from the first to the last, at the setpoint rate; it checks once more that
//! each lies in the fence with every number finite, and drops it if not. A sender that
//! stalled sends one heartbeat on waking, not one for each second it missed. Commands are sent from the caller's thread
//! as the sequence asks.
//!
//! `udpin:` addresses answer to where the newest datagram on the port came from (the
//! mavlink crate's rule, which follows a vehicle or router whose source port changes), so
//! nothing reaches the vehicle before it was heard, and a port is for its vehicle alone:
//! anything else sending to it diverts the answers until the vehicle's next packet.
//! `udpout:` addresses send the heartbeat from the start.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::{Connectable, ConnectionAddress, MavConnection, MavHeader, MavlinkVersion};
use topology::Fence;

use crate::lock;
use crate::mavlink::command::Command;
use plant_sim::summary::VehicleEvent;

use crate::mavlink::sequence::{Action, Demand, Inbox, Sequence, SequenceError};
use crate::mavlink::setpoint::{Addressee, Target};

/// How long the receiver blocks on the socket before it looks whether it is to stop.
const RECV_POLL: Duration = Duration::from_millis(100);
/// The ground's heartbeat period.
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);
/// The sender runs this much above the setpoint rate, so that scheduling jitter never
/// takes a window of the stream below the rate the vehicle was promised.
const RATE_MARGIN: f64 = 1.02;
/// Command answers kept between two steps at most (a flood is cut, not stored).
const MAX_ACKS: usize = 64;

/// Why a vehicle's connection could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// the address is not one this link opens
    #[error("{name}: {address:?} is no UDP MAVLink address (udpin:IP:PORT or udpout:IP:PORT)")]
    Address {
        /// the vehicle
        name: String,
        /// as written
        address: String,
    },
    /// the socket could not be opened
    #[error("{name}: cannot open {address}: {source}")]
    Open {
        /// the vehicle
        name: String,
        /// as written
        address: String,
        /// the socket's error
        source: std::io::Error,
    },
}

type Conn = mavlink::Connection<MavMessage>;

/// What the ground calls itself and how it streams.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    /// `[mavlink] system_id`
    pub system_id: u8,
    /// `[mavlink]`'s component id
    pub component_id: u8,
    /// `[mavlink] setpoint_rate`, Hz
    pub setpoint_rate: f64,
    /// `[mavlink] fence`
    pub fence: Fence,
}

/// What the two threads share with the caller.
struct Shared {
    /// since the caller last took it
    inbox: Mutex<Inbox>,
    /// the vehicle's autopilot, once heard
    vehicle: Mutex<Option<Addressee>>,
    /// what to stream
    stream: Mutex<Option<Target>>,
    /// setpoints sent
    sent: AtomicU64,
    /// setpoints the sender refused as outside the fence (never expected)
    refused: AtomicU64,
    stop: AtomicBool,
}

/// One vehicle's connection and its flight sequence.
pub struct VehicleLink {
    /// the vehicle's flight sequence
    pub sequence: Sequence,
    conn: Arc<Conn>,
    shared: Arc<Shared>,
    ground: Ground,
    threads: Vec<JoinHandle<()>>,
}

impl VehicleLink {
    /// Opens `sequence`'s vehicle at its address and starts the receiver and the
    /// sender; `epoch` is the clock of the sequence (its time 0).
    pub fn open(sequence: Sequence, ground: Ground, epoch: Instant) -> Result<Self, LinkError> {
        let cfg = sequence.config().clone();
        let address = cfg.address.clone();
        let bad = || LinkError::Address {
            name: cfg.name(),
            address: address.clone(),
        };
        if !(address.starts_with("udpin:") || address.starts_with("udpout:")) {
            return Err(bad());
        }
        let ConnectionAddress::Udp(udp) =
            ConnectionAddress::parse_address(&address).map_err(|_| bad())?
        else {
            return Err(bad());
        };
        let mut conn = udp
            .read_timeout(RECV_POLL)
            .connect::<MavMessage>()
            .map_err(|source| LinkError::Open {
                name: cfg.name(),
                address: address.clone(),
                source,
            })?;
        conn.set_protocol_version(MavlinkVersion::V2);
        conn.set_allow_recv_any_version(true);
        let conn = Arc::new(conn);
        let shared = Arc::new(Shared {
            inbox: Mutex::new(Inbox::default()),
            vehicle: Mutex::new(None),
            stream: Mutex::new(None),
            sent: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let mut link = Self {
            sequence,
            conn,
            shared,
            ground,
            threads: Vec::new(),
        };
        let spawn = |name: String, f: Box<dyn FnOnce() + Send>| {
            std::thread::Builder::new()
                .name(name)
                .spawn(f)
                .map_err(|source| LinkError::Open {
                    name: cfg.name(),
                    address: address.clone(),
                    source,
                })
        };
        let (conn, shared) = (link.conn.clone(), link.shared.clone());
        let rx = spawn(
            format!("mav-rx-{}", cfg.agent),
            Box::new(move || receive(&conn, &shared, epoch)),
        )?;
        link.threads.push(rx);
        let (conn, shared, origin) = (link.conn.clone(), link.shared.clone(), cfg.origin);
        // on an error here the link's drop stops and joins the receiver
        let tx = spawn(
            format!("mav-tx-{}", cfg.agent),
            Box::new(move || transmit(&conn, &shared, ground, origin, epoch)),
        )?;
        link.threads.push(tx);
        Ok(link)
    }

    /// Steps the sequence at `now` on what came in, sends the commands it asks for and
    /// streams what it says; returns its events and its error, if any.
    pub fn step(&mut self, now: f64, demand: Demand) -> (Vec<VehicleEvent>, Option<SequenceError>) {
        let inbox = self.take_inbox();
        let mut events = Vec::new();
        let mut error = None;
        for action in self.sequence.step(now, &inbox, demand) {
            match action {
                Action::Send(c) => self.send(&c),
                Action::Stream(t) => self.stream(t),
                Action::Record(e) => events.push(e),
                Action::Fail(e) => error = error.or(Some(e)),
            }
        }
        (events, error)
    }

    /// Everything that came in since the last call.
    pub fn take_inbox(&self) -> Inbox {
        std::mem::take(&mut *lock(&self.shared.inbox))
    }

    /// The vehicle's autopilot, once it was heard.
    pub fn vehicle(&self) -> Option<Addressee> {
        *lock(&self.shared.vehicle)
    }

    /// Sends `command` to the vehicle (dropped before the vehicle was heard: the
    /// sequence sends none before).
    pub fn send(&self, command: &Command) {
        let Some(to) = self.vehicle() else {
            return;
        };
        let msg = MavMessage::COMMAND_LONG(command.to_mavlink(to));
        // a send that fails (no route, a full buffer) is a lost packet: the command is
        // resent when its answer does not come
        let _ = self.conn.send(&header(&self.ground), &msg);
    }

    /// Streams `target` from now on (`None`: nothing).
    pub fn stream(&self, target: Option<Target>) {
        *lock(&self.shared.stream) = target;
    }

    /// Setpoints sent so far.
    pub fn setpoints_sent(&self) -> u64 {
        self.shared.sent.load(Ordering::Relaxed)
    }

    /// Setpoints the sender refused as outside the fence (the sequence never gives one).
    pub fn setpoints_refused(&self) -> u64 {
        self.shared.refused.load(Ordering::Relaxed)
    }
}

impl crate::fleet::Driver for VehicleLink {
    fn name(&self) -> String {
        self.sequence.config().name()
    }

    fn step(
        &mut self,
        now: f64,
        demand: Demand,
    ) -> (Vec<VehicleEvent>, Option<crate::fleet::DriverError>) {
        let (events, error) = VehicleLink::step(self, now, demand);
        (
            events,
            error.map(|e| Box::new(e) as crate::fleet::DriverError),
        )
    }

    fn state(&self) -> Option<vehicle::State> {
        self.sequence.state()
    }

    fn streaming(&self) -> Option<vehicle::Setpoint> {
        self.sequence.streaming().map(|t| t.setpoint())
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
        self.vehicle().map(|a| a.system)
    }

    fn setpoints_sent(&self) -> u64 {
        VehicleLink::setpoints_sent(self)
    }

    fn setpoints_refused(&self) -> u64 {
        VehicleLink::setpoints_refused(self)
    }
}

impl Drop for VehicleLink {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The header of everything the ground sends.
fn header(g: &Ground) -> MavHeader {
    MavHeader {
        system_id: g.system_id as u32,
        component_id: g.component_id,
        sequence: 0,
    }
}

/// The receiver thread.
fn receive(conn: &Conn, shared: &Shared, epoch: Instant) {
    while !shared.stop.load(Ordering::Relaxed) {
        // a timeout, a bad packet, a message of another dialect: nothing to keep
        let Ok((h, msg)) = conn.recv() else {
            continue;
        };
        take(shared, &h, msg, epoch.elapsed().as_secs_f64());
    }
}

/// One message in: locks onto the first autopilot heard, keeps what the sequence reads.
fn take(shared: &Shared, h: &MavHeader, msg: MavMessage, now: f64) {
    let me = {
        let mut v = lock(&shared.vehicle);
        match (*v, &msg) {
            (Some(a), _) => a,
            (None, MavMessage::HEARTBEAT(hb))
                if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                    && hb.mavtype != MavType::MAV_TYPE_GCS
                    && h.system_id <= u8::MAX as u32 =>
            {
                let a = Addressee {
                    system: h.system_id as u8,
                    component: h.component_id,
                };
                *v = Some(a);
                a
            }
            (None, _) => return,
        }
    };
    if h.system_id != me.system as u32 {
        return;
    }
    let mut inbox = lock(&shared.inbox);
    inbox.last_heard = Some(now);
    if h.component_id != me.component {
        return;
    }
    match msg {
        MavMessage::HEARTBEAT(hb) => {
            inbox.heartbeat = Some(hb);
            inbox.from = Some(me);
        }
        MavMessage::LOCAL_POSITION_NED(m) => inbox.position = Some(m),
        MavMessage::ATTITUDE_QUATERNION(m) => inbox.attitude = Some(m),
        MavMessage::EXTENDED_SYS_STATE(m) => inbox.extended = Some(m),
        MavMessage::COMMAND_ACK(m) if inbox.acks.len() < MAX_ACKS => inbox.acks.push(m),
        _ => {}
    }
}

/// The ground's heartbeat.
fn ground_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// The sender thread: the heartbeat at 1 Hz, the stream at the setpoint rate, on an
/// absolute schedule (a late wake-up does not shift the ones after it).
fn transmit(
    conn: &Conn,
    shared: &Shared,
    ground: Ground,
    origin: nalgebra::Vector3<f64>,
    epoch: Instant,
) {
    let period = Duration::from_secs_f64(1.0 / (ground.setpoint_rate * RATE_MARGIN));
    let head = header(&ground);
    let mut next = Instant::now();
    let mut beat = next;
    while !shared.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= beat {
            let _ = conn.send(&head, &ground_heartbeat());
            beat = next_beat(beat, now);
        }
        let target = *lock(&shared.stream);
        let to = *lock(&shared.vehicle);
        if let (Some(t), Some(to)) = (target, to) {
            if inside(&ground.fence, &t) {
                let ms = epoch.elapsed().as_millis() as u32;
                let msg = MavMessage::SET_POSITION_TARGET_LOCAL_NED(t.to_mavlink(&origin, to, ms));
                if conn.send(&head, &msg).is_ok() {
                    shared.sent.fetch_add(1, Ordering::Relaxed);
                }
            } else {
                shared.refused.fetch_add(1, Ordering::Relaxed);
            }
        }
        next += period;
        let now = Instant::now();
        if next + period < now {
            // more than a period behind (a stalled machine): start the schedule afresh
            next = now;
        }
        std::thread::sleep(next.saturating_duration_since(now));
    }
}

/// When the heartbeat after the one sent at `now` (due at `beat`) is due: a second
/// later on the schedule, but never before `now`, so that a sender that stalled for
/// seconds sends one heartbeat more at most, not one for each second it missed.
fn next_beat(beat: Instant, now: Instant) -> Instant {
    (beat + HEARTBEAT_PERIOD).max(now)
}

/// The last check before a setpoint leaves: every number it carries is finite and every
/// position lies in the fence (the sequence has checked the axes without one against the
/// vehicle's position, and made a hold of a setpoint that is not finite).
fn inside(fence: &Fence, t: &Target) -> bool {
    let sp = t.setpoint();
    let finite =
        sp.p.iter()
            .chain(&sp.v)
            .all(|x| x.is_none_or(f64::is_finite))
            && sp.a.iter().all(|x| x.is_finite());
    finite
        && t.position()
            .iter()
            .enumerate()
            .all(|(r, p)| p.is_none_or(|p| fence.min[r] <= p && p <= fence.max[r]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use vehicle::Setpoint;

    #[test]
    fn the_sender_refuses_a_position_outside_the_fence() {
        let fence = Fence {
            min: [-1.0, -1.0, 0.0],
            max: [1.0, 1.0, 2.0],
        };
        assert!(inside(&fence, &Target::Hold(Vector3::new(1.0, -1.0, 2.0))));
        assert!(!inside(&fence, &Target::Hold(Vector3::new(1.0, -1.0, 2.1))));
        let mut sp = Setpoint::full(
            Vector3::new(5.0, 0.0, 1.0),
            Vector3::zeros(),
            Vector3::zeros(),
        );
        assert!(!inside(&fence, &Target::Track(sp)));
        sp.p[0] = None;
        assert!(inside(&fence, &Target::Track(sp)));
        // a number that is not finite never leaves, wherever it is
        let mut v = sp;
        v.v[1] = Some(f64::NAN);
        assert!(!inside(&fence, &Target::Track(v)));
        let mut a = sp;
        a.a.x = f64::INFINITY;
        assert!(!inside(&fence, &Target::Track(a)));
    }

    #[test]
    fn a_sender_that_stalled_sends_one_heartbeat_more_not_a_burst() {
        // the sender's loop at 50 Hz, stalled for 5.5 s after its first heartbeat
        let t0 = Instant::now();
        let tick = Duration::from_millis(20);
        let mut beat = next_beat(t0, t0);
        let mut sent = Vec::new();
        let mut now = t0 + Duration::from_millis(5500);
        while now < t0 + Duration::from_millis(8000) {
            if now >= beat {
                sent.push(now - t0);
                beat = next_beat(beat, now);
            }
            now += tick;
        }
        // at the wake-up, one loop later, then once a second on the schedule
        assert_eq!(sent.len(), 4, "{sent:?}");
        assert_eq!(sent[1] - sent[0], tick);
        for w in sent[1..].windows(2) {
            let gap = w[1] - w[0];
            assert!(
                gap >= Duration::from_millis(980) && gap <= Duration::from_millis(1020),
                "{sent:?}"
            );
        }
    }
}
