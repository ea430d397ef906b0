//! The telemetry stream: what the plant records, as one frame of bytes every
//! `record_every` ticks, for observers (the live view, the recorders of `run.rrd` and
//! `run.mcap`, anyone's own tool). Agents never subscribe to it: it holds every true state,
//! which no agent may see.
//!
//! A frame is self-contained, so that an observer that attaches late or misses frames
//! draws the right picture from the next one: it carries the offsets and in-neighbours in
//! force (the edges of the graph epoch) and the newest [`RECENT_EVENTS`] events, which an
//! observer de-duplicates by their `seq`.
//!
//! The byte layout is a public contract (docs/recording.md "The telemetry stream"):
//! little-endian, a [`FrameHeader`], then `n + 1` [`AgentRecord`]s (index = agent id,
//! 0 = the leader), then `events` [`EventRecord`]s, oldest first, with no padding
//! anywhere. The header starts with [`MAGIC`] and [`TELEMETRY_LAYOUT`], so that a reader
//! of another build refuses a frame by name instead of misreading it.
//!
//! Every agent record ends with its vehicle ([`VehicleRecord`]: pose, velocity, body
//! rates, position reference) whatever the model, so that a frame's size depends on `n`
//! and its events alone ([`frame_len`]); under `model = "quadrotor"` the header says
//! [`FRAME_VEHICLES`] and the fields hold the vehicles, otherwise they are NaN.

use bytemuck::{Pod, Zeroable};
use thiserror::Error;

use crate::msg::{ID_WORDS, MAX_INPUT, MAX_STATE};

/// The first four bytes of every frame.
pub const MAGIC: [u8; 4] = *b"FTLM";
/// Version of the frame layout. Bump it on any change of a field, its order or meaning.
///
/// 1: the first layout. 2: every agent record ends with a [`VehicleRecord`] (flag
/// [`FRAME_VEHICLES`]).
pub const TELEMETRY_LAYOUT: u16 = 2;
/// Events every frame repeats (the newest ones), so that an observer that misses a few
/// frames still sees every fault.
pub const RECENT_EVENTS: usize = 8;
/// Bytes of an event's text (UTF-8, zero-padded).
pub const EVENT_TEXT: usize = 96;

/// [`FrameHeader::flags`]: the adaptive protocol flies (`alpha` is meaningful).
pub const FRAME_ADAPTIVE: u16 = 1;
/// [`FrameHeader::flags`]: the last frame of the run; observers finish their files.
pub const FRAME_FINAL: u16 = 2;
/// [`FrameHeader::flags`]: double integrators (the state holds velocity after position).
pub const FRAME_DOUBLE_INTEGRATOR: u16 = 4;
/// [`FrameHeader::flags`]: the follower graph is undirected (every edge both ways).
pub const FRAME_UNDIRECTED: u16 = 8;
/// [`FrameHeader::flags`]: quadrotors fly (`model = "quadrotor"`): each agent record's
/// [`VehicleRecord`] holds its vehicle. Without it every vehicle field is NaN.
pub const FRAME_VEHICLES: u16 = 16;

/// [`AgentRecord::health`]: commands arrive.
pub const HEALTH_ALIVE: u8 = 0;
/// [`AgentRecord::health`]: its process is gone.
pub const HEALTH_DEAD: u8 = 1;
/// [`AgentRecord::health`]: alive but not answering.
pub const HEALTH_SILENT: u8 = 2;

/// [`EventRecord::kind`]: a fault event (`summary.json` `faults`).
pub const EVENT_FAULT: u16 = 1;
/// [`EventRecord::kind`]: a graph epoch took effect (a live edit).
pub const EVENT_EPOCH: u16 = 2;
/// [`EventRecord::kind`]: a graph edit was refused.
pub const EVENT_EDIT_REFUSED: u16 = 3;
/// [`EventRecord::kind`]: two vehicles came closer than `2 * radius` (`[safety]`; the
/// conflict of `summary.json` `separation.conflicts`, told when it begins).
pub const EVENT_CONFLICT: u16 = 4;

/// [`EventRecord::level`], as ROS 2's `rcl_interfaces/msg/Log`: information.
pub const LEVEL_INFO: u8 = 20;
/// Warning.
pub const LEVEL_WARN: u8 = 30;
/// Error.
pub const LEVEL_ERROR: u8 = 40;

/// The start of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct FrameHeader {
    /// [`MAGIC`]
    pub magic: [u8; 4],
    /// [`TELEMETRY_LAYOUT`]
    pub layout: u16,
    /// spatial dimension, 1 to 3
    pub dim: u16,
    /// followers (the frame has `n + 1` agent records)
    pub n: u16,
    /// `FRAME_*` bits
    pub flags: u16,
    /// graph epoch in force (0: the graph the run started with)
    pub epoch: u32,
    /// frame number from 0: a gap is frames this reader missed
    pub seq: u64,
    /// plant tick
    pub tick: u64,
    /// simulated time `k dt`, s
    pub t: f64,
    /// the leader's input bound gamma
    pub gamma: f64,
    /// the followers' input bound Delta
    pub delta: f64,
    /// frames so far that the plant could not hand to some observer (its buffer was
    /// full): the plant never waits for an observer
    pub dropped: u64,
    /// events so far; the frame carries the newest `events` of them
    pub events_total: u32,
    /// event records in this frame
    pub events: u32,
}

/// One agent in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct AgentRecord {
    /// the true state `x_i(k)`: position, then velocity for double integrators; unused
    /// entries zero
    pub x: [f64; MAX_STATE],
    /// `sat(u_i(k))`, as applied
    pub u: [f64; MAX_INPUT],
    /// `u_i(k)` as commanded, before saturation
    pub u_cmd: [f64; MAX_INPUT],
    /// `gamma_hat_i(k)` (gamma for the leader)
    pub gamma_hat: f64,
    /// `alpha_i(k)`, NaN for the leader and the static protocol
    pub alpha: f64,
    /// the formation offset `p_di` in force (zero for the leader)
    pub offset: [f64; MAX_INPUT],
    /// `|e_i(k)| = |xbar_i - x_0|`, 0 for the leader
    pub error: f64,
    /// in-neighbours in force, bit j of word j / 64 for agent j
    pub parents: [u64; ID_WORDS],
    /// `HEALTH_*`
    pub health: u8,
    /// 1 when every path from the leader runs through a dead or silent agent
    pub cut_off: u8,
    /// zero
    pub reserved: [u8; 6],
    /// the agent's vehicle under [`FRAME_VEHICLES`], NaN otherwise
    pub vehicle: VehicleRecord,
}

/// An agent's quadrotor at the frame's tick (`model = "quadrotor"`, docs/spec.md "The
/// quadrotor model"): its true state and the position its onboard controller tracked.
/// World frame ENU, z up, in metres; a 2-D swarm's vehicles fly at the `[vehicle]`
/// altitude, so `p[2]` is their height while the agent's own state has no z.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct VehicleRecord {
    /// position `p`, world frame
    pub p: [f64; 3],
    /// velocity `v`, world frame
    pub v: [f64; 3],
    /// attitude `q`, a unit quaternion from body to world, scalar first: `(qw, qx, qy, qz)`
    pub q: [f64; 4],
    /// body rates `w`, rad/s, body frame
    pub w: [f64; 3],
    /// the controller's position reference per world axis, NaN where it has none (under
    /// `feedback = "measured"` the formation's axes track the acceleration alone)
    pub p_ref: [f64; 3],
}

impl VehicleRecord {
    /// Every field NaN: what a record of a model without vehicles carries.
    pub const ABSENT: Self = Self {
        p: [f64::NAN; 3],
        v: [f64::NAN; 3],
        q: [f64::NAN; 4],
        w: [f64::NAN; 3],
        p_ref: [f64::NAN; 3],
    };

    /// The rotation matrix body to world of `q`, normalised first, as the vehicle model
    /// takes it (`vehicle::quadrotor::rotation`), row-major.
    pub fn rotation(&self) -> [[f64; 3]; 3] {
        let r = vehicle::quadrotor::rotation(&self.q.into());
        std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)]))
    }

    /// The velocity in the body frame, `R^T v` (what ROS `nav_msgs/Odometry` puts in its
    /// twist, which is in the child frame).
    pub fn body_velocity(&self) -> [f64; 3] {
        let r = self.rotation();
        std::array::from_fn(|j| (0..3).map(|i| r[i][j] * self.v[i]).sum())
    }

    /// The position reference, when it has one on every axis.
    pub fn reference(&self) -> Option<[f64; 3]> {
        self.p_ref.iter().all(|c| !c.is_nan()).then_some(self.p_ref)
    }
}

impl AgentRecord {
    /// The in-neighbours of the agent, ascending.
    pub fn parents(&self) -> Vec<usize> {
        (0..ID_WORDS * 64)
            .filter(|j| self.parents[j / 64] & (1 << (j % 64)) != 0)
            .collect()
    }

    /// `alpha_i`, when the protocol has one.
    pub fn alpha(&self) -> Option<f64> {
        (!self.alpha.is_nan()).then_some(self.alpha)
    }
}

/// One event (a fault, an epoch, a refused edit, a conflict).
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct EventRecord {
    /// event number from 0
    pub seq: u32,
    /// `EVENT_*`
    pub kind: u16,
    /// `LEVEL_*`
    pub level: u8,
    /// zero
    pub reserved: u8,
    /// the agent it is about, -1 for none
    pub agent: i32,
    /// zero
    pub reserved2: u32,
    /// tick it happened at
    pub tick: u64,
    /// simulated time, s
    pub t: f64,
    /// what happened, UTF-8, zero-padded ("agent-3 dead", "epoch 1: edges +[2, 4]")
    pub text: [u8; EVENT_TEXT],
}

impl EventRecord {
    /// An event; `text` is cut at a character boundary to fit [`EVENT_TEXT`].
    pub fn new(
        seq: u32,
        kind: u16,
        level: u8,
        agent: Option<usize>,
        tick: u64,
        t: f64,
        text: &str,
    ) -> Self {
        let mut end = text.len().min(EVENT_TEXT);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0u8; EVENT_TEXT];
        bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        Self {
            seq,
            kind,
            level,
            reserved: 0,
            agent: agent.map_or(-1, |a| a as i32),
            reserved2: 0,
            tick,
            t,
            text: bytes,
        }
    }

    /// The text, without its padding.
    pub fn text(&self) -> String {
        let end = self.text.iter().position(|&b| b == 0).unwrap_or(EVENT_TEXT);
        String::from_utf8_lossy(&self.text[..end]).into_owned()
    }

    /// The agent it is about.
    pub fn agent(&self) -> Option<usize> {
        usize::try_from(self.agent).ok()
    }
}

/// Why bytes are no frame of this build.
#[derive(Debug, Error, PartialEq)]
pub enum FrameError {
    /// Shorter than a header, or than its header says.
    #[error("telemetry frame of {got} bytes, expected {want}: a cut or foreign message")]
    Size {
        /// bytes received
        got: usize,
        /// bytes the header calls for
        want: usize,
    },
    /// Does not start with [`MAGIC`].
    #[error("not a telemetry frame (no FTLM magic)")]
    Magic,
    /// Another layout version.
    #[error(
        "telemetry layout {got} from another build of the swarm; this reader understands layout {TELEMETRY_LAYOUT}: run the same build on both sides"
    )]
    Layout {
        /// the frame's version
        got: u16,
    },
}

/// A frame, decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// the header
    pub header: FrameHeader,
    /// index = agent id
    pub agents: Vec<AgentRecord>,
    /// oldest first
    pub events: Vec<EventRecord>,
}

const HEADER: usize = std::mem::size_of::<FrameHeader>();
const AGENT: usize = std::mem::size_of::<AgentRecord>();
const EVENT: usize = std::mem::size_of::<EventRecord>();

/// Bytes of a frame of `n` followers and `events` events.
pub fn frame_len(n: usize, events: usize) -> usize {
    HEADER + (n + 1) * AGENT + events * EVENT
}

impl Frame {
    /// Appends the frame's bytes to `out` (cleared first).
    pub fn write(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(bytemuck::bytes_of(&self.header));
        out.extend_from_slice(bytemuck::cast_slice(&self.agents));
        out.extend_from_slice(bytemuck::cast_slice(&self.events));
    }

    /// Reads a frame, refusing what another build or a stranger wrote.
    pub fn parse(bytes: &[u8]) -> Result<Self, FrameError> {
        if bytes.len() < HEADER {
            return Err(FrameError::Size {
                got: bytes.len(),
                want: HEADER,
            });
        }
        if bytes[..4] != MAGIC {
            return Err(FrameError::Magic);
        }
        // the layout before anything else: another build may have another header
        let layout = u16::from_le_bytes([bytes[4], bytes[5]]);
        if layout != TELEMETRY_LAYOUT {
            return Err(FrameError::Layout { got: layout });
        }
        let header: FrameHeader = bytemuck::pod_read_unaligned(&bytes[..HEADER]);
        let want = frame_len(usize::from(header.n), header.events as usize);
        if bytes.len() != want {
            return Err(FrameError::Size {
                got: bytes.len(),
                want,
            });
        }
        let agents_end = HEADER + (usize::from(header.n) + 1) * AGENT;
        let agents = bytes[HEADER..agents_end]
            .chunks_exact(AGENT)
            .map(bytemuck::pod_read_unaligned)
            .collect();
        let events = bytes[agents_end..]
            .chunks_exact(EVENT)
            .map(bytemuck::pod_read_unaligned)
            .collect();
        Ok(Self {
            header,
            agents,
            events,
        })
    }

    /// Position of agent `i` (its first `dim` state entries).
    pub fn position(&self, i: usize) -> &[f64] {
        &self.agents[i].x[..usize::from(self.header.dim)]
    }

    /// Agent `i`'s vehicle, when quadrotors fly ([`FRAME_VEHICLES`]).
    pub fn vehicle(&self, i: usize) -> Option<&VehicleRecord> {
        (self.header.flags & FRAME_VEHICLES != 0).then(|| &self.agents[i].vehicle)
    }

    /// Where follower `i` should be: the leader's position plus its offset.
    pub fn desired(&self, i: usize) -> Vec<f64> {
        let d = usize::from(self.header.dim);
        (0..d)
            .map(|r| self.agents[0].x[r] + self.agents[i].offset[r])
            .collect()
    }

    /// The directed edges `[from, to]` in force.
    pub fn edges(&self) -> Vec<[usize; 2]> {
        let mut e = Vec::new();
        for (i, a) in self.agents.iter().enumerate().skip(1) {
            for j in a.parents() {
                e.push([j, i]);
            }
        }
        e
    }
}

/// What an observer transport needs to offer the plant: hand over a frame without ever
/// waiting for a reader.
pub trait TelemetrySink {
    /// Publishes `frame`; returns how many connected observers did *not* get it (their
    /// buffers were full).
    fn publish(&mut self, frame: &[u8]) -> Result<u64, crate::LinkError>;

    /// Observers attached now: with none, the plant builds no frame at all.
    fn observers(&self) -> usize;
}

/// Keeps every frame in memory (tests, and an in-process observer).
#[derive(Debug, Default)]
pub struct VecSink {
    /// the frames, as published
    pub frames: Vec<Vec<u8>>,
}

impl TelemetrySink for VecSink {
    fn publish(&mut self, frame: &[u8]) -> Result<u64, crate::LinkError> {
        self.frames.push(frame.to_vec());
        Ok(0)
    }

    fn observers(&self) -> usize {
        1
    }
}

/// A reader's view of the stream: frames missed (by `seq` gaps) and events already seen,
/// so that each event is handled once however many frames repeat it.
#[derive(Debug, Default, Clone)]
pub struct Reader {
    next_seq: Option<u64>,
    next_event: u32,
    /// frames this reader missed
    pub missed_frames: u64,
    /// events that fell out of every frame this reader got before it saw them
    pub missed_events: u64,
}

impl Reader {
    /// Takes a frame; returns its events this reader has not seen yet.
    pub fn take(&mut self, frame: &Frame) -> Vec<EventRecord> {
        let seq = frame.header.seq;
        if let Some(want) = self.next_seq {
            self.missed_frames += seq.saturating_sub(want);
        }
        self.next_seq = Some(seq + 1);
        let new: Vec<EventRecord> = frame
            .events
            .iter()
            .filter(|e| e.seq >= self.next_event)
            .copied()
            .collect();
        if let Some(first) = new.first() {
            self.missed_events += u64::from(first.seq - self.next_event);
        }
        if let Some(last) = new.last() {
            self.next_event = last.seq + 1;
        } else if frame.header.events_total > self.next_event && frame.events.is_empty() {
            self.missed_events += u64::from(frame.header.events_total - self.next_event);
            self.next_event = frame.header.events_total;
        }
        new
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: usize, events: usize) -> Frame {
        let mut agents = vec![AgentRecord::zeroed(); n + 1];
        for (i, a) in agents.iter_mut().enumerate() {
            a.x[0] = i as f64;
            a.alpha = f64::NAN;
            a.vehicle = VehicleRecord::ABSENT;
        }
        agents[n.min(2)].parents[0] = 0b11;
        Frame {
            header: FrameHeader {
                magic: MAGIC,
                layout: TELEMETRY_LAYOUT,
                dim: 2,
                n: n as u16,
                flags: 0,
                epoch: 0,
                seq: 0,
                tick: 10,
                t: 0.01,
                gamma: 1.0,
                delta: 3.0,
                dropped: 0,
                events_total: events as u32,
                events: events as u32,
            },
            agents,
            events: (0..events)
                .map(|s| {
                    EventRecord::new(
                        s as u32,
                        EVENT_FAULT,
                        LEVEL_WARN,
                        Some(1),
                        5,
                        0.005,
                        "agent-1 dead",
                    )
                })
                .collect(),
        }
    }

    #[test]
    fn sizes_are_the_documented_ones() {
        // docs/recording.md "The telemetry stream": 72 + 312 (n + 1) + 128 events bytes
        assert_eq!((HEADER, AGENT, EVENT), (72, 312, 128));
        assert_eq!(std::mem::size_of::<VehicleRecord>(), 128);
        assert_eq!(frame_len(4, 1), 72 + 5 * 312 + 128);
        // the vehicle fields, after the 184 bytes of layout 1's record
        use std::mem::offset_of;
        assert_eq!(offset_of!(AgentRecord, health), 176);
        assert_eq!(offset_of!(AgentRecord, vehicle), 184);
        let v = |o: usize| 184 + o;
        assert_eq!(
            [
                v(offset_of!(VehicleRecord, p)),
                v(offset_of!(VehicleRecord, v)),
                v(offset_of!(VehicleRecord, q)),
                v(offset_of!(VehicleRecord, w)),
                v(offset_of!(VehicleRecord, p_ref)),
            ],
            [184, 208, 232, 264, 288]
        );
    }

    #[test]
    fn the_largest_frame_is_bounded_by_the_largest_swarm() {
        // 255 followers and every recent event: what the plant's publisher allocates a
        // frame for (link_iceoryx2::telemetry, `frame_len(n, RECENT_EVENTS)`)
        let n = topology::MAX_AGENTS - 1;
        assert_eq!(frame_len(n, RECENT_EVENTS), 80_968);
        let mut b = Vec::new();
        frame(n, RECENT_EVENTS).write(&mut b);
        assert_eq!(b.len(), frame_len(n, RECENT_EVENTS));
        assert_eq!(Frame::parse(&b).unwrap().agents.len(), 256);
    }

    #[test]
    fn vehicles_are_there_under_their_flag_only() {
        let mut f = frame(2, 0);
        assert_eq!(f.vehicle(1), None, "no vehicles without FRAME_VEHICLES");
        assert!(f.agents[1].vehicle.q.iter().all(|c| c.is_nan()));
        // a quarter turn about z, then a tilt: v = (1, 0, 0) in the world is (0, -1, 0)
        // in a body yawed by +90 degrees
        let h = std::f64::consts::FRAC_1_SQRT_2;
        f.header.flags |= FRAME_VEHICLES;
        f.agents[1].vehicle = VehicleRecord {
            p: [1.0, 2.0, 1.5],
            v: [1.0, 0.0, 0.0],
            q: [h, 0.0, 0.0, h],
            w: [0.1, -0.2, 0.3],
            p_ref: [f64::NAN, f64::NAN, 1.0],
        };
        let mut b = Vec::new();
        f.write(&mut b);
        let g = Frame::parse(&b).unwrap();
        let v = g.vehicle(1).unwrap();
        assert_eq!(
            (v.p, v.q, v.w),
            ([1.0, 2.0, 1.5], [h, 0.0, 0.0, h], [0.1, -0.2, 0.3])
        );
        assert_eq!(v.reference(), None, "absent on two axes");
        let bv = v.body_velocity();
        assert!(
            (bv[0]).abs() < 1e-15 && (bv[1] + 1.0).abs() < 1e-15 && bv[2].abs() < 1e-15,
            "{bv:?}"
        );
        let r = v.rotation();
        assert!(
            (r[1][0] - 1.0).abs() < 1e-15,
            "body x points along world y: {r:?}"
        );
        // a quaternion off unit length is normalised, as the vehicle model does
        let mut scaled = *v;
        scaled.q = [2.0 * h, 0.0, 0.0, 2.0 * h];
        assert_eq!(scaled.rotation(), r);
        let full = VehicleRecord {
            p_ref: [0.0, 1.0, 2.0],
            ..*v
        };
        assert_eq!(full.reference(), Some([0.0, 1.0, 2.0]));
    }

    #[test]
    fn a_frame_reads_back_as_written() {
        let f = frame(4, 2);
        let mut b = Vec::new();
        f.write(&mut b);
        assert_eq!(b.len(), frame_len(4, 2));
        let g = Frame::parse(&b).unwrap();
        assert_eq!(g.header, f.header);
        assert_eq!(g.agents.len(), 5);
        assert_eq!(g.agents[3].x, f.agents[3].x);
        assert_eq!(g.agents[2].parents(), vec![0, 1]);
        assert_eq!(g.edges(), vec![[0, 2], [1, 2]]);
        assert_eq!(g.events[1].text(), "agent-1 dead");
        assert_eq!(g.events[1].agent(), Some(1));
        assert_eq!(g.agents[1].alpha(), None);
        // unaligned bytes read as well (a network buffer owes no alignment)
        let mut shifted = vec![0u8];
        shifted.extend_from_slice(&b);
        assert_eq!(Frame::parse(&shifted[1..]).unwrap().header, f.header);
    }

    #[test]
    fn foreign_bytes_are_refused_by_name() {
        let mut b = Vec::new();
        frame(1, 0).write(&mut b);
        let mut other = b.clone();
        // a frame of layout 1, the build before the vehicles
        other[4] = 1;
        let e = Frame::parse(&other).unwrap_err();
        assert_eq!(e, FrameError::Layout { got: 1 });
        assert!(e.to_string().contains("another build"), "{e}");
        other = b.clone();
        other[0] = b'X';
        assert_eq!(Frame::parse(&other).unwrap_err(), FrameError::Magic);
        assert!(matches!(
            Frame::parse(&b[..b.len() - 1]),
            Err(FrameError::Size { .. })
        ));
        assert!(matches!(
            Frame::parse(&b[..10]),
            Err(FrameError::Size { .. })
        ));
    }

    #[test]
    fn long_text_is_cut_at_a_character_boundary() {
        let s = "é".repeat(60); // 120 bytes
        let e = EventRecord::new(0, EVENT_EPOCH, LEVEL_INFO, None, 0, 0.0, &s);
        assert_eq!(e.text(), "é".repeat(48));
        assert_eq!(e.agent(), None);
    }

    #[test]
    fn the_reader_counts_gaps_and_sees_each_event_once() {
        let mut r = Reader::default();
        let mut f = frame(2, 2);
        assert_eq!(r.take(&f).len(), 2);
        f.header.seq = 1;
        assert_eq!(r.take(&f).len(), 0, "repeated events are not new");
        // frames 2..4 lost; frame 5 repeats events 3..5 of 6 (events 2 fell out)
        f.header.seq = 5;
        f.header.events_total = 6;
        f.events = (3..6)
            .map(|s| EventRecord::new(s, EVENT_FAULT, LEVEL_WARN, None, 0, 0.0, "x"))
            .collect();
        f.header.events = 3;
        let new = r.take(&f);
        assert_eq!(new.iter().map(|e| e.seq).collect::<Vec<_>>(), vec![3, 4, 5]);
        assert_eq!((r.missed_frames, r.missed_events), (3, 1));
    }
}
