//! A link in memory: the plant and every member as threads of one process, their
//! channels as queues behind one lock. It exists so that the protocol's logic (epochs,
//! dead and silent parents, rejoin, cut-off) is tested deterministically, without
//! processes or shared memory; faults are scripted by tick, not by the wall clock:
//!
//! - [`Hub::kill_at`]: a member's process dies when it is handed the state of a tick (its
//!   link reports [`LinkError::Closed`], its peers see it [`PeerView::Gone`]);
//! - [`Hub::stall`]: a member stops (as under SIGSTOP) from a tick until the plant has
//!   reached a later one, then continues with what queued up;
//! - [`Hub::member`] again for the same id: a new process of that member (a rejoin);
//! - [`Hub::replay_at`]: a member is handed again an old message of one of its parents,
//!   as a link that shows a newly opened channel's newest message, or a network that
//!   re-delivers a late copy, would.
//!
//! Queues keep at most [`QUEUE`] messages, dropping the oldest, like a subscriber buffer.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Instant;

use crate::link::{LinkError, MemberLink, Peer, PeerView, PlantLink};
use crate::msg::{CommandMsg, NeighbourMsg, StateMsg};

/// Messages a queue keeps.
pub const QUEUE: usize = 4;
/// Messages of each member's channel kept for [`Hub::replay_at`]: its newest ones.
pub const HISTORY: usize = 64;

/// A scripted re-delivery ([`Hub::replay_at`]).
#[derive(Clone, Copy)]
struct Replay {
    parent: usize,
    at: u64,
    old: u64,
}

#[derive(Default)]
struct MemberSlot {
    alive: bool,
    generation: u64,
    kill_at: Option<u64>,
    stall: Option<(u64, u64)>,
    stalled: bool,
    replay: Option<Replay>,
    states: VecDeque<StateMsg>,
    leader_epochs: VecDeque<Vec<u8>>,
    commands: VecDeque<CommandMsg>,
}

struct State {
    /// bumped on every delivery; a waiter returns when it changed
    version: u64,
    members: Vec<MemberSlot>,
    /// `subs[j]`: the members that receive j, with their queue of j's messages
    subs: Vec<Vec<(usize, VecDeque<NeighbourMsg>)>>,
    /// `sent[j]`: the newest [`HISTORY`] messages member j published, for a replay
    sent: Vec<VecDeque<NeighbourMsg>>,
    plant_alive: bool,
    /// the newest tick the plant sent a state of
    plant_tick: u64,
}

struct Shared {
    state: Mutex<State>,
    cv: Condvar,
}

/// The swarm's channels in memory. Cloning shares them.
#[derive(Clone)]
pub struct Hub {
    shared: Arc<Shared>,
}

fn push<T>(q: &mut VecDeque<T>, m: T, cap: usize) {
    // `while`: a replayed message may have put one more in front
    while q.len() >= cap {
        q.pop_front();
    }
    q.push_back(m);
}

impl Hub {
    /// Channels for a plant and members `0..=n`, none of them started.
    pub fn new(n: usize) -> Self {
        let members = (0..=n).map(|_| MemberSlot::default()).collect();
        Self {
            shared: Arc::new(Shared {
                state: Mutex::new(State {
                    version: 0,
                    members,
                    subs: vec![Vec::new(); n + 1],
                    sent: vec![VecDeque::new(); n + 1],
                    plant_alive: true,
                    plant_tick: 0,
                }),
                cv: Condvar::new(),
            }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // a panicking test thread poisons the lock; the others carry on to report it
        self.shared.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn bump(&self, s: &mut State) {
        s.version += 1;
        self.shared.cv.notify_all();
    }

    /// The plant's end.
    pub fn plant(&self) -> MemPlant {
        MemPlant {
            hub: self.clone(),
            seen: 0,
            next: 0,
        }
    }

    /// A new process of member `id` (the first one, or one that rejoins): fresh queues,
    /// alive, and the scripted faults of earlier processes of `id` forgotten.
    pub fn member(&self, id: usize) -> MemMember {
        let mut s = self.lock();
        let slot = &mut s.members[id];
        let generation = slot.generation + 1;
        *slot = MemberSlot {
            alive: true,
            generation,
            ..MemberSlot::default()
        };
        for subs in &mut s.subs {
            subs.retain(|(i, _)| *i != id);
        }
        self.bump(&mut s);
        MemMember {
            hub: self.clone(),
            id,
            generation,
            seen: 0,
        }
    }

    /// Member `id`'s current process dies when it is handed the state of tick `k`.
    pub fn kill_at(&self, id: usize, k: u64) {
        self.lock().members[id].kill_at = Some(k);
    }

    /// Member `id` stops at the state of tick `from` (it neither reads nor sends), and
    /// continues once the plant has sent the state of tick `until`.
    pub fn stall(&self, id: usize, from: u64, until: u64) {
        self.lock().members[id].stall = Some((from, until));
    }

    /// When member `id`'s current process is handed the state of tick `at` (or of the
    /// first tick past it that it gets), its queue of parent `parent`'s messages gets
    /// `parent`'s message of tick `old` again, in front of what is queued: an old tick
    /// the member must tell from the one it computes. The message must be among the last
    /// [`HISTORY`] that `parent` published by then, and the member must subscribe to
    /// `parent`: otherwise the member's process panics, so that a scripted replay is
    /// delivered or the test fails, never silently nothing. Once only; a later call
    /// replaces one not yet due.
    pub fn replay_at(&self, id: usize, parent: usize, at: u64, old: u64) {
        self.lock().members[id].replay = Some(Replay { parent, at, old });
    }

    /// Delivers `msg` on member `j`'s channel to its children, as if `j` had sent it: how
    /// a test forges a neighbour message.
    pub fn forge_neighbour(&self, j: usize, msg: NeighbourMsg) {
        let mut s = self.lock();
        for (_, q) in &mut s.subs[j] {
            push(q, msg, QUEUE);
        }
        self.bump(&mut s);
    }

    /// Delivers `msg` on member `i`'s channel to the plant: a forged command.
    pub fn forge_command(&self, i: usize, msg: CommandMsg) {
        let mut s = self.lock();
        push(&mut s.members[i].commands, msg, 2 * QUEUE);
        self.bump(&mut s);
    }

    /// Whether member `id`'s current process subscribes to member `parent`'s channel: a
    /// test that starts a process into a running swarm waits for it before the parent
    /// publishes what the process must get (a subscriber gets only what is published
    /// after it came).
    pub fn subscribes(&self, id: usize, parent: usize) -> bool {
        self.lock().subs[parent].iter().any(|(i, _)| *i == id)
    }

    /// True while member `id`'s current process lives.
    pub fn alive(&self, id: usize) -> bool {
        self.lock().members[id].alive
    }

    fn kill(&self, s: &mut State, id: usize) {
        let slot = &mut s.members[id];
        slot.alive = false;
        slot.states.clear();
        slot.commands.clear();
        slot.leader_epochs.clear();
        for subs in &mut s.subs {
            subs.retain(|(i, _)| *i != id);
        }
        self.bump(s);
    }
}

/// A member's end of the in-memory link.
pub struct MemMember {
    hub: Hub,
    id: usize,
    generation: u64,
    seen: u64,
}

impl MemMember {
    /// The state, if this process is still the live one of its member.
    fn live(&self) -> Result<MutexGuard<'_, State>, LinkError> {
        let s = self.hub.lock();
        let slot = &s.members[self.id];
        if slot.alive && slot.generation == self.generation {
            Ok(s)
        } else {
            Err(LinkError::Closed)
        }
    }
}

impl MemberLink for MemMember {
    fn recv_state(&mut self) -> Result<Option<StateMsg>, LinkError> {
        let mut s = self.live()?;
        let plant_tick = s.plant_tick;
        let slot = &mut s.members[self.id];
        let Some(front) = slot.states.front().copied() else {
            return Ok(None);
        };
        if slot.kill_at.is_some_and(|k| front.tick >= k) {
            self.hub.kill(&mut s, self.id);
            return Err(LinkError::Closed);
        }
        if let Some((from, until)) = slot.stall {
            if front.tick >= from && plant_tick < until {
                slot.stalled = true;
                return Ok(None);
            }
            if slot.stalled {
                slot.stall = None;
                slot.stalled = false;
            }
        }
        // handed now: a replay due at this tick goes in front of the parent's queue first
        if let Some(r) = slot.replay.filter(|r| front.tick >= r.at) {
            slot.replay = None;
            let msg = s.sent[r.parent]
                .iter()
                .find(|m| m.tick == r.old)
                .copied()
                .unwrap_or_else(|| {
                    panic!(
                        "replay: member {} published no message of tick {} among its last {HISTORY}",
                        r.parent, r.old
                    )
                });
            let id = self.id;
            let Some((_, q)) = s.subs[r.parent].iter_mut().find(|(i, _)| *i == id) else {
                panic!(
                    "replay: member {id} does not subscribe to member {}",
                    r.parent
                );
            };
            q.push_front(msg);
        }
        let slot = &mut s.members[self.id];
        Ok(slot.states.pop_front())
    }

    fn recv_leader_epoch(&mut self) -> Result<Option<Vec<u8>>, LinkError> {
        let mut s = self.live()?;
        let slot = &mut s.members[self.id];
        if slot.stalled {
            return Ok(None);
        }
        Ok(slot.leader_epochs.pop_front())
    }

    fn recv_parent(&mut self, j: usize) -> Result<Option<NeighbourMsg>, LinkError> {
        let mut s = self.live()?;
        if s.members[self.id].stalled {
            return Ok(None);
        }
        let id = self.id;
        Ok(s.subs[j]
            .iter_mut()
            .find(|(i, _)| *i == id)
            .and_then(|(_, q)| q.pop_front()))
    }

    fn publish(&mut self, msg: &NeighbourMsg) -> Result<(), LinkError> {
        let mut s = self.live()?;
        for (_, q) in &mut s.subs[self.id] {
            push(q, *msg, QUEUE);
        }
        push(&mut s.sent[self.id], *msg, HISTORY);
        self.hub.bump(&mut s);
        Ok(())
    }

    fn send_command(&mut self, msg: &CommandMsg) -> Result<(), LinkError> {
        let mut s = self.live()?;
        push(&mut s.members[self.id].commands, *msg, 2 * QUEUE);
        self.hub.bump(&mut s);
        Ok(())
    }

    fn open_parent(&mut self, j: usize) -> Result<(), LinkError> {
        let mut s = self.live()?;
        let id = self.id;
        if !s.subs[j].iter().any(|(i, _)| *i == id) {
            s.subs[j].push((id, VecDeque::new()));
        }
        Ok(())
    }

    fn close_parent(&mut self, j: usize) {
        if let Ok(mut s) = self.live() {
            let id = self.id;
            s.subs[j].retain(|(i, _)| *i != id);
        }
    }

    fn open_child(&mut self, _c: usize) -> Result<(), LinkError> {
        // every subscriber of this member's channel gets what it publishes
        self.live().map(|_| ())
    }

    fn close_child(&mut self, _c: usize) {}

    fn wait(&mut self, deadline: Instant) -> Result<(), LinkError> {
        let hub = self.hub.clone();
        let mut s = hub.lock();
        loop {
            let slot = &s.members[self.id];
            if !slot.alive || slot.generation != self.generation {
                return Err(LinkError::Closed);
            }
            // a stalled member sleeps through its stall, whatever the deadline
            let stalled = slot.stalled && slot.stall.is_some_and(|(_, until)| s.plant_tick < until);
            let now = Instant::now();
            if !stalled && (s.version != self.seen || now >= deadline) {
                self.seen = s.version;
                return Ok(());
            }
            let timeout = if stalled {
                std::time::Duration::from_millis(10)
            } else {
                deadline - now
            };
            s = hub
                .shared
                .cv
                .wait_timeout(s, timeout)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    fn peer(&mut self, peer: Peer) -> PeerView {
        let s = self.hub.lock();
        let alive = match peer {
            Peer::Plant => s.plant_alive,
            Peer::Member(j) => s.members.get(j).is_some_and(|m| m.alive),
        };
        if alive {
            PeerView::Alive
        } else {
            PeerView::Gone
        }
    }
}

/// The plant's end of the in-memory link. Dropping it is the plant's death.
pub struct MemPlant {
    hub: Hub,
    seen: u64,
    /// where the round-robin over the agents' channels goes on
    next: usize,
}

impl Drop for MemPlant {
    fn drop(&mut self) {
        let mut s = self.hub.lock();
        s.plant_alive = false;
        self.hub.bump(&mut s);
    }
}

impl PlantLink for MemPlant {
    fn send_state(&mut self, i: usize, msg: &StateMsg) -> Result<(), LinkError> {
        let mut s = self.hub.lock();
        s.plant_tick = s.plant_tick.max(msg.tick);
        let slot = &mut s.members[i];
        if slot.alive {
            push(&mut slot.states, *msg, QUEUE);
        }
        self.hub.bump(&mut s);
        Ok(())
    }

    fn send_leader_epoch(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        let mut s = self.hub.lock();
        if s.members[0].alive {
            push(&mut s.members[0].leader_epochs, bytes.to_vec(), QUEUE);
        }
        self.hub.bump(&mut s);
        Ok(())
    }

    fn recv_command(&mut self) -> Result<Option<(usize, CommandMsg)>, LinkError> {
        let mut s = self.hub.lock();
        let n = s.members.len();
        for step in 0..n {
            let i = (self.next + step) % n;
            if let Some(m) = s.members[i].commands.pop_front() {
                self.next = (i + 1) % n;
                return Ok(Some((i, m)));
            }
        }
        Ok(None)
    }

    fn wait(&mut self, deadline: Instant) -> Result<(), LinkError> {
        let mut s = self.hub.lock();
        loop {
            let now = Instant::now();
            if s.version != self.seen || now >= deadline {
                self.seen = s.version;
                return Ok(());
            }
            s = self
                .hub
                .shared
                .cv
                .wait_timeout(s, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    fn peer(&mut self, peer: Peer) -> PeerView {
        let s = self.hub.lock();
        match peer {
            Peer::Plant => PeerView::Alive,
            Peer::Member(j) if s.members.get(j).is_some_and(|m| m.alive) => PeerView::Alive,
            Peer::Member(_) => PeerView::Gone,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::MAX_STATE;

    fn state(k: u64) -> StateMsg {
        StateMsg::new(1, k, [0.0; MAX_STATE], 0, bytemuck::Zeroable::zeroed())
    }

    #[test]
    fn a_replay_puts_the_parents_old_message_in_front_when_its_tick_is_handed() {
        let hub = Hub::new(1);
        let mut plant = hub.plant();
        let mut leader = hub.member(0);
        let mut follower = hub.member(1);
        follower.open_parent(0).unwrap();
        for k in 0..3 {
            leader
                .publish(&NeighbourMsg::new(0, k, [k as f64; MAX_STATE], 1.0))
                .unwrap();
        }
        let heard: Vec<u64> = std::iter::from_fn(|| follower.recv_parent(0).unwrap())
            .map(|m| m.tick)
            .collect();
        assert_eq!(heard, [0, 1, 2]);
        hub.replay_at(1, 0, 5, 1);
        leader
            .publish(&NeighbourMsg::new(0, 3, [3.0; MAX_STATE], 1.0))
            .unwrap();
        // not due before its tick is handed
        plant.send_state(1, &state(4)).unwrap();
        assert_eq!(follower.recv_state().unwrap().map(|s| s.tick), Some(4));
        assert_eq!(follower.recv_parent(0).unwrap().map(|m| m.tick), Some(3));
        assert_eq!(follower.recv_parent(0).unwrap(), None);
        leader
            .publish(&NeighbourMsg::new(0, 4, [4.0; MAX_STATE], 1.0))
            .unwrap();
        plant.send_state(1, &state(5)).unwrap();
        assert_eq!(follower.recv_state().unwrap().map(|s| s.tick), Some(5));
        // the old message of tick 1, as it was sent, in front of the queued tick 4
        let old = follower.recv_parent(0).unwrap().unwrap();
        assert_eq!((old.tick, old.xbar[0]), (1, 1.0));
        assert_eq!(follower.recv_parent(0).unwrap().map(|m| m.tick), Some(4));
        assert_eq!(follower.recv_parent(0).unwrap(), None);
        // once only
        plant.send_state(1, &state(6)).unwrap();
        assert_eq!(follower.recv_state().unwrap().map(|s| s.tick), Some(6));
        assert_eq!(follower.recv_parent(0).unwrap(), None);
    }

    #[test]
    fn a_queue_a_replay_overfilled_is_back_to_its_cap_at_the_next_message() {
        let mut q: VecDeque<u64> = (1..=QUEUE as u64).collect();
        q.push_front(0);
        push(&mut q, 9, QUEUE);
        assert_eq!(
            q.len(),
            QUEUE,
            "back to the cap: the replayed and the oldest dropped"
        );
        assert_eq!(q.front(), Some(&2));
        assert_eq!(q.back(), Some(&9));
    }
}
