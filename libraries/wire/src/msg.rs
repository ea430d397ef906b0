//! The messages of the swarm, as they travel on every link: fixed-size `#[repr(C)]`
//! payloads of plain numbers (no pointer, no padding), so that shared memory carries them
//! zero-copy and a bridge between hosts sends their bytes as they are. The byte layout is
//! a public contract (docs/multi-host.md "The wire contract"): little-endian, fields in the order
//! below, and every payload carries [`LAYOUT`] so that a receiver built from another
//! version of this file refuses it instead of misreading it.
//!
//! The one variable-size message, the leader's input of a graph epoch ([`LeaderEpoch`]),
//! is JSON: a profile can hold a whole CSV table.

use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};
use topology::{LeaderInput, Swarm, MAX_AGENTS};

#[cfg(not(target_endian = "little"))]
compile_error!("the wire contract is little-endian: payload bytes are sent as they are in memory");

/// Version of the byte layout of every payload here. Bump it on any change of a field,
/// its order or its meaning.
pub const LAYOUT: u16 = 2;

/// Largest state dimension carried (3-D double integrator).
pub const MAX_STATE: usize = 6;
/// Largest input dimension carried.
pub const MAX_INPUT: usize = 3;
/// Most vehicles one agent is told of by its proximity sensing ([`Sensed`]): the nearest
/// within `[safety] sensing_radius`. Eight covers a vehicle's neighbourhood in any
/// formation flown here (a square grid has eight nearest cells) and is the list the
/// benchmark's worst case measures; a larger swarm packed tighter sees its eight nearest.
pub const MAX_SENSED: usize = 8;
/// Words of an agent-id bitmap: one bit per agent id below [`MAX_AGENTS`].
pub const ID_WORDS: usize = MAX_AGENTS / 64;

/// [`StateMsg::flags`]: the run is over, exit.
pub const FLAG_STOP: u16 = 1;
/// [`CommandMsg::flags`]: `alpha` is meaningful (adaptive protocol).
pub const FLAG_HAS_ALPHA: u16 = 2;
/// [`CommandMsg::flags`]: not a command but "my channels are up" (the start-up barrier,
/// and a process that rejoins a running swarm).
pub const FLAG_HELLO: u16 = 4;
/// Any message: no payload, only "I am alive and waiting" (sent when nothing else has
/// gone to that peer for [`crate::HEARTBEAT`]), so that a link that cannot see processes
/// still tells a waiting peer from a gone one.
pub const FLAG_HEARTBEAT: u16 = 8;
/// Agent -> plant: no command but the member's refusal counts so far
/// ([`crate::reject::Rejected::report`]), at most once a second, so that the plant's
/// record has every receiver's refusals, not its own only.
pub const FLAG_REPORT: u16 = 16;

/// The id the plant sends with: one past the last follower.
pub fn plant_id(n: usize) -> u32 {
    n as u32 + 1
}

/// One agent's part of a graph epoch: what the plant tells agent i about a new graph, and
/// only about agent i (its parents, children, offset and mu2), so that a live edit hands
/// out no global information either. Takes effect at `tick` for everyone at once.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct EpochInfo {
    /// epoch number, 0 for the graph the swarm started with
    pub epoch: u32,
    /// reserved, zero
    pub reserved: u32,
    /// first tick of the epoch
    pub tick: u64,
    /// `mu2` in force (static protocol; 0 for adaptive)
    pub mu2: f64,
    /// `p_di` of the agent
    pub offset: [f64; MAX_INPUT],
    /// in-neighbours, bit j of word j / 64 for agent j
    pub parents: [u64; ID_WORDS],
    /// out-neighbours, likewise
    pub children: [u64; ID_WORDS],
}

/// A bitmap of agent ids.
pub(crate) fn bits(ids: &[usize]) -> [u64; ID_WORDS] {
    let mut b = [0u64; ID_WORDS];
    for &i in ids {
        b[i / 64] |= 1 << (i % 64);
    }
    b
}

/// The ids of a bitmap, increasing.
pub(crate) fn ids(b: &[u64; ID_WORDS]) -> Vec<usize> {
    (0..MAX_AGENTS)
        .filter(|&i| b[i / 64] >> (i % 64) & 1 == 1)
        .collect()
}

impl EpochInfo {
    /// Agent `i`'s part of `swarm` as epoch `epoch` from tick `tick`.
    pub fn for_agent(swarm: &Swarm, i: usize, epoch: u32, tick: u64) -> Self {
        let mut offset = [0.0; MAX_INPUT];
        if let Some(f) = swarm.follower(i) {
            offset[..f.offset.len()].copy_from_slice(&f.offset);
        }
        Self {
            epoch,
            reserved: 0,
            tick,
            mu2: swarm.mu2_value().unwrap_or(0.0),
            offset,
            parents: bits(&swarm.graph.in_neighbours(i)),
            children: bits(&swarm.graph.children(i)),
        }
    }

    /// The in-neighbours, in increasing id.
    pub fn parents(&self) -> Vec<usize> {
        ids(&self.parents)
    }

    /// The out-neighbours, in increasing id.
    pub fn children(&self) -> Vec<usize> {
        ids(&self.children)
    }
}

/// Plant -> agent i: the agent's own state at tick k, and the newest graph epoch
/// announced to it (an agent that starts into a running swarm learns it from its first
/// state).
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct StateMsg {
    /// tick k
    pub tick: u64,
    /// sender id: the plant, [`plant_id`]
    pub sender: u32,
    /// [`FLAG_STOP`], [`FLAG_HEARTBEAT`]
    pub flags: u16,
    /// [`LAYOUT`]
    pub layout: u16,
    /// `x_i(k)`, first `n` entries used
    pub x: [f64; MAX_STATE],
    /// the newest epoch announced to this agent
    pub epoch: EpochInfo,
    /// what the agent senses of nearby vehicles at tick k
    pub sensed: Sensed,
}

/// One vehicle an agent senses: what onboard sensing or motion capture gives of a nearby
/// vehicle, relative to the agent's own, in the world frame (not the formation frame).
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct SensedVehicle {
    /// the vehicle's agent id (0 = the leader, which never yields to anyone)
    pub id: u32,
    /// reserved, zero
    pub reserved: u32,
    /// `p_j - p_i`, m, first `d` entries used
    pub dp: [f64; MAX_INPUT],
    /// `v_j - v_i`, m/s, first `d` entries used (zero for single integrators)
    pub dv: [f64; MAX_INPUT],
}

/// Plant -> agent i, with its own state: the vehicles within its sensing radius, nearest
/// first (ties by id), at most [`MAX_SENSED`]. Empty without `[safety] sensing_radius`.
/// Nothing here travels between agents, and an agent learns nothing of a vehicle outside
/// its range, not even that it exists.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Sensed {
    /// entries of `near` in use
    pub count: u32,
    /// reserved, zero
    pub reserved: u32,
    /// the vehicles, `count` of them first
    pub near: [SensedVehicle; MAX_SENSED],
}

impl Sensed {
    /// The vehicles in use; an empty slice for a count a forger set past the array.
    pub fn vehicles(&self) -> &[SensedVehicle] {
        self.near.get(..self.count as usize).unwrap_or(&[])
    }
}

/// Agent j -> its children: what eq. 4 and eq. 25 need of a neighbour.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct NeighbourMsg {
    /// tick k
    pub tick: u64,
    /// sender agent id j
    pub sender: u32,
    /// [`FLAG_HEARTBEAT`] or 0
    pub flags: u16,
    /// [`LAYOUT`]
    pub layout: u16,
    /// `xbar_j(k)` (`x_0(k)` from the leader)
    pub xbar: [f64; MAX_STATE],
    /// `gamma_j(k)` (`gamma` from the leader)
    pub gamma: f64,
}

/// Agent i -> plant: the unsaturated command of tick k, and the internal states the
/// record needs (the plant never feeds them back to anyone).
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct CommandMsg {
    /// tick k
    pub tick: u64,
    /// sender agent id i
    pub sender: u32,
    /// [`FLAG_HAS_ALPHA`], [`FLAG_HELLO`], [`FLAG_HEARTBEAT`]
    pub flags: u16,
    /// [`LAYOUT`]
    pub layout: u16,
    /// `u_i(k)` before saturation, first `d` entries used
    pub u: [f64; MAX_INPUT],
    /// `gamma_hat_i(k)`
    pub gamma_hat: f64,
    /// `alpha_i(k)` when [`FLAG_HAS_ALPHA`]
    pub alpha: f64,
    /// age of the oldest neighbour message behind this command when it was sent, in
    /// microseconds from the start of the tick that message belongs to (real time)
    pub age_us: u32,
    /// [`SAFETY_FILTERED`], [`SAFETY_FALLBACK`] and the count of barrier constraints
    /// binding at the input sent ([`SAFETY_ACTIVE`]), for the record; in a
    /// [`FLAG_REPORT`] signal, the count of malformed messages
    pub safety: u32,
}

/// [`CommandMsg::safety`]: the safety filter changed the law's input.
pub const SAFETY_FILTERED: u32 = 1 << 8;
/// [`CommandMsg::safety`]: the filter's program had no solution; the input is the
/// fallback (the strongest braking within the box).
pub const SAFETY_FALLBACK: u32 = 1 << 9;
/// [`CommandMsg::safety`]: the low byte, barrier constraints binding at the input sent.
pub const SAFETY_ACTIVE: u32 = 0xff;

impl StateMsg {
    /// A state of tick `k` from the plant of a swarm of `n` followers.
    pub fn new(n: usize, k: u64, x: [f64; MAX_STATE], flags: u16, epoch: EpochInfo) -> Self {
        Self {
            tick: k,
            sender: plant_id(n),
            flags,
            layout: LAYOUT,
            x,
            epoch,
            sensed: Sensed::zeroed(),
        }
    }
}

impl NeighbourMsg {
    /// Agent `sender`'s message of tick `k`.
    pub fn new(sender: usize, k: u64, xbar: [f64; MAX_STATE], gamma: f64) -> Self {
        Self {
            tick: k,
            sender: sender as u32,
            flags: 0,
            layout: LAYOUT,
            xbar,
            gamma,
        }
    }
}

impl CommandMsg {
    /// Agent `sender`'s command of tick `k`; `alpha` only for the adaptive protocol.
    pub fn new(
        sender: usize,
        k: u64,
        u: [f64; MAX_INPUT],
        gamma_hat: f64,
        alpha: Option<f64>,
    ) -> Self {
        Self {
            tick: k,
            sender: sender as u32,
            flags: if alpha.is_some() { FLAG_HAS_ALPHA } else { 0 },
            layout: LAYOUT,
            u,
            gamma_hat,
            alpha: alpha.unwrap_or(0.0),
            age_us: 0,
            safety: 0,
        }
    }

    /// "My channels are up": the hello of agent `sender`, or a heartbeat with `flag`.
    pub fn signal(sender: usize, tick: u64, flag: u16) -> Self {
        Self {
            flags: flag,
            ..Self::new(sender, tick, [0.0; MAX_INPUT], 0.0, None)
        }
    }

    /// `alpha_i` when the command carries one.
    pub fn alpha(&self) -> Option<f64> {
        (self.flags & FLAG_HAS_ALPHA != 0).then_some(self.alpha)
    }
}

/// Plant -> leader: the leader's input profile of a graph epoch, validated by the plant
/// with the same checks as `topology check`. Sent when the epoch is announced, and again
/// when a leader rejoins a swarm whose input changed live.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeaderEpoch {
    /// the epoch
    pub epoch: u32,
    /// its first tick
    pub tick: u64,
    /// the input profile from that tick on
    pub input: LeaderInput,
}

impl LeaderEpoch {
    /// The message's bytes (JSON).
    pub fn to_bytes(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("a LeaderEpoch always serialises")
    }

    /// Reads a message; None when the bytes are not one.
    pub fn from_bytes(bytes: &[u8]) -> Option<Self> {
        serde_json::from_slice(bytes).ok()
    }
}

/// True when every number is finite.
pub fn finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sizes_and_offsets_are_the_documented_contract() {
        assert_eq!(std::mem::size_of::<NeighbourMsg>(), 72);
        assert_eq!(std::mem::size_of::<CommandMsg>(), 64);
        assert_eq!(std::mem::size_of::<EpochInfo>(), 112);
        assert_eq!(std::mem::size_of::<SensedVehicle>(), 56);
        assert_eq!(std::mem::size_of::<Sensed>(), 456);
        assert_eq!(std::mem::size_of::<StateMsg>(), 632);
        let m = NeighbourMsg::new(3, 0x0102, [1.5; MAX_STATE], 0.25);
        let b = bytemuck::bytes_of(&m);
        assert_eq!(&b[0..8], &0x0102u64.to_le_bytes());
        assert_eq!(&b[8..12], &3u32.to_le_bytes());
        assert_eq!(&b[14..16], &LAYOUT.to_le_bytes());
        assert_eq!(&b[16..24], &1.5f64.to_le_bytes());
        assert_eq!(&b[64..72], &0.25f64.to_le_bytes());
        let back: NeighbourMsg = bytemuck::pod_read_unaligned(b);
        assert_eq!(back, m);
        // the sensed list of a state at 176, its entries from 184, 56 bytes each
        let mut st = StateMsg::new(4, 9, [0.0; MAX_STATE], 0, EpochInfo::zeroed());
        st.sensed.count = 2;
        st.sensed.near[1] = SensedVehicle {
            id: 3,
            reserved: 0,
            dp: [0.5, -0.25, 0.0],
            dv: [0.0, 0.0, 2.0],
        };
        let b = bytemuck::bytes_of(&st);
        assert_eq!(&b[176..180], &2u32.to_le_bytes());
        assert_eq!(&b[184 + 56..184 + 60], &3u32.to_le_bytes());
        assert_eq!(&b[184 + 56 + 8..184 + 56 + 16], &0.5f64.to_le_bytes());
        assert_eq!(&b[184 + 56 + 48..184 + 56 + 56], &2.0f64.to_le_bytes());
        let c = CommandMsg {
            safety: SAFETY_FILTERED | 2,
            ..CommandMsg::new(1, 0, [0.0; MAX_INPUT], 0.0, None)
        };
        assert_eq!(&bytemuck::bytes_of(&c)[60..64], &(256u32 + 2).to_le_bytes());
    }

    #[test]
    fn id_bitmaps_round_trip_every_id() {
        let all: Vec<usize> = (0..MAX_AGENTS).collect();
        assert_eq!(ids(&bits(&all)), all);
        assert_eq!(ids(&bits(&[0, 63, 64, 255])), vec![0, 63, 64, 255]);
    }

    #[test]
    fn a_leader_epoch_round_trips_and_garbage_is_refused() {
        let e = LeaderEpoch {
            epoch: 2,
            tick: 100,
            input: LeaderInput::Sine {
                amplitude: vec![0.5, 0.5],
                omega: vec![1.0, 0.3],
                phase: vec![0.0, 1.0],
            },
        };
        assert_eq!(LeaderEpoch::from_bytes(&e.to_bytes()), Some(e));
        assert_eq!(LeaderEpoch::from_bytes(b"{\"epoch\": 1}"), None);
    }
}
