//! The tick protocol over the in-memory link: epochs, dead and silent parents, a dead
//! leader, rejoins, cut-offs and forged messages, with faults scripted by tick so that
//! every outcome is deterministic. No process and no shared memory: the plant and every
//! member are threads, and the controllers are toys that log what the protocol hands
//! them.

use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use topology::Swarm;
use wire::faults::FaultKind;
use wire::mem::Hub;
use wire::member::{Controller, Member, MemberOptions, Tick};
use wire::msg::{EpochInfo, LeaderEpoch, NeighbourMsg, MAX_STATE};
use wire::plant::PlantSide;
use wire::reject::Rejected;
use wire::{CommandMsg, ProtocolError};

/// What a toy member was handed at one tick: the tick, the parents whose messages it got
/// (increasing id) and which of them were held.
#[derive(Debug, Clone, PartialEq)]
struct Seen {
    k: u64,
    parents: Vec<usize>,
    held: Vec<usize>,
    gap: u64,
}

#[derive(Default)]
struct Log {
    ticks: Vec<Seen>,
    epochs: Vec<(u32, u64, bool)>,
}

impl Log {
    fn at(&self, k: u64) -> Option<&Seen> {
        self.ticks.iter().find(|s| s.k == k)
    }
}

/// Publishes its own state as xbar, commands the number of parents it heard.
struct Toy {
    id: usize,
    log: Arc<Mutex<Log>>,
}

impl Controller for Toy {
    fn publish(&mut self, k: u64, x: &[f64; MAX_STATE]) -> NeighbourMsg {
        NeighbourMsg::new(self.id, k, *x, 1.0)
    }

    fn command(&mut self, t: &Tick<'_>) -> CommandMsg {
        let parents: Vec<usize> = t.parents.iter().map(|m| m.sender as usize).collect();
        self.log.lock().unwrap().ticks.push(Seen {
            k: t.k,
            parents: parents.clone(),
            held: t.held.to_vec(),
            gap: t.gap,
        });
        CommandMsg::new(self.id, t.k, [parents.len() as f64, 0.0, 0.0], 1.0, None)
    }

    fn apply_epoch(&mut self, info: &EpochInfo, leader: Option<&LeaderEpoch>) {
        self.log
            .lock()
            .unwrap()
            .epochs
            .push((info.epoch, info.tick, leader.is_some()));
    }
}

type Outcome = (Result<u64, ProtocolError>, Rejected);

/// The paper's adaptive graph (0 -> 1, 1 -> 2, 2 -> 3, 1 -> 4, 2 -> 4) with short
/// timeouts, and `edges` instead when given.
fn swarm(edges: Option<&str>) -> Swarm {
    let mut text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../graphs/paper-adaptive.toml"
    ))
    .unwrap();
    if let Some(e) = edges {
        text = text.replace(
            r#"edges = ["0 -> 1", "1 -> 2", "2 -> 3", "1 -> 4", "2 -> 4"]"#,
            &format!("edges = [{e}]"),
        );
    }
    text.push_str("\n[faults]\nneighbour_timeout = 0.05\ncommand_timeout = 0.3\n");
    Swarm::parse(&text, std::path::Path::new("paper-adaptive.toml")).unwrap()
}

struct Swarmed {
    hub: Hub,
    swarm: Swarm,
    logs: Vec<Arc<Mutex<Log>>>,
    threads: Vec<Option<JoinHandle<Outcome>>>,
}

impl Swarmed {
    fn new(swarm: Swarm) -> Self {
        let n = swarm.n();
        Self {
            hub: Hub::new(n),
            swarm,
            logs: (0..=n).map(|_| Arc::default()).collect(),
            threads: (0..=n).map(|_| None).collect(),
        }
    }

    /// Starts a process of member `id` (again, for a rejoin; its log goes on).
    fn start(&mut self, id: usize) {
        let link = self.hub.member(id);
        let swarm = self.swarm.clone();
        let log = self.logs[id].clone();
        self.threads[id] = Some(std::thread::spawn(move || {
            let mut m = Member::new(link, &swarm, id, MemberOptions::default()).unwrap();
            let r = m.run_lockstep(&mut Toy { id, log });
            (r, m.rejected)
        }));
    }

    fn join(&mut self, id: usize) -> Outcome {
        self.threads[id].take().unwrap().join().unwrap()
    }

    fn log(&self, id: usize) -> std::sync::MutexGuard<'_, Log> {
        self.logs[id].lock().unwrap()
    }
}

fn infos(swarm: &Swarm, epoch: u32, tick: u64) -> Vec<EpochInfo> {
    (0..=swarm.n())
        .map(|i| EpochInfo::for_agent(swarm, i, epoch, tick))
        .collect()
}

/// Runs the plant for ticks `0..=last`; `each(k, plant)` runs at the start of every tick.
fn fly(
    s: &mut Swarmed,
    last: u64,
    mut each: impl FnMut(u64, &mut Swarmed, &mut PlantSide<wire::mem::MemPlant>, &mut Vec<EpochInfo>),
) -> PlantSide<wire::mem::MemPlant> {
    let mut plant = PlantSide::new(s.hub.plant(), &s.swarm);
    plant
        .await_members(Duration::from_secs(10), |_, _| {})
        .unwrap();
    let mut info = infos(&s.swarm, 0, 0);
    let mut cmds = vec![None; s.swarm.n() + 1];
    for k in 0..=last {
        each(k, s, &mut plant, &mut info);
        plant
            .send_states(
                k,
                |i| [i as f64, k as f64, 0.0, 0.0, 0.0, 0.0],
                &[],
                &info,
                true,
            )
            .unwrap();
        plant.collect_lockstep(k, &mut cmds, |_, _| {}).unwrap();
    }
    plant.stop(last + 1, &info).unwrap();
    plant
}

fn events(p: &PlantSide<wire::mem::MemPlant>) -> Vec<(u64, usize, FaultKind)> {
    p.health
        .events
        .iter()
        .map(|e| {
            (
                (e.t / 0.001).round() as u64,
                e.agent.unwrap_or(usize::MAX),
                e.event,
            )
        })
        .collect()
}

/// Waits until the member of `log` has commanded tick `k`.
fn await_tick(log: &Mutex<Log>, k: u64) {
    let start = std::time::Instant::now();
    while log.lock().unwrap().at(k).is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no command of tick {k}"
        );
        std::thread::sleep(Duration::from_micros(100));
    }
}

fn start_all(s: &mut Swarmed) {
    for i in 0..=s.swarm.n() {
        s.start(i);
    }
}

#[test]
fn every_member_gets_every_parent_of_every_tick_and_stops_when_told() {
    let mut s = Swarmed::new(swarm(None));
    start_all(&mut s);
    let plant = fly(&mut s, 20, |_, _, _, _| {});
    for i in 0..=4 {
        let (r, rejected) = s.join(i);
        assert_eq!(r.unwrap(), 21, "member {i} commanded every tick");
        assert_eq!(rejected.total(), 0);
    }
    assert!(plant.health.events.is_empty());
    assert_eq!(plant.rejected.total(), 0);
    let log = s.log(4);
    assert_eq!(log.ticks.len(), 21);
    assert!(log.ticks.iter().all(|t| t.parents == [1, 2] && t.gap == 1));
    assert_eq!(s.log(3).at(7).unwrap().parents, vec![2]);
    assert_eq!(s.log(0).at(7).unwrap().parents, Vec::<usize>::new());
}

#[test]
fn an_epoch_switches_every_member_at_one_tick_and_hands_the_leader_its_input() {
    let base = swarm(None);
    let next = swarm(Some(r#""0 -> 1", "1 -> 2", "0 -> 3", "1 -> 4", "2 -> 4""#));
    let mut s = Swarmed::new(base);
    start_all(&mut s);
    fly(&mut s, 30, |k, _, plant, info| {
        if k == 10 {
            // announced at tick 10 for tick 12, as the plant does in lockstep
            *info = infos(&next, 1, 12);
            let e = LeaderEpoch {
                epoch: 1,
                tick: 12,
                input: topology::LeaderInput::Zero,
            };
            plant.send_leader_epoch(e.to_bytes()).unwrap();
        }
    });
    for i in 0..=4 {
        assert_eq!(s.join(i).0.unwrap(), 31);
    }
    let three = s.log(3);
    assert_eq!(
        three.at(11).unwrap().parents,
        vec![2],
        "the old graph up to tick 11"
    );
    assert_eq!(
        three.at(12).unwrap().parents,
        vec![0],
        "the new graph from tick 12"
    );
    assert_eq!(three.at(30).unwrap().parents, vec![0]);
    assert_eq!(three.epochs, vec![(1, 12, false)]);
    assert_eq!(
        s.log(0).epochs,
        vec![(1, 12, true)],
        "the leader got its input"
    );
    assert_eq!(s.log(4).epochs, vec![(1, 12, false)]);
}

#[test]
fn a_dead_parent_is_dropped_its_orphans_cut_off_and_a_rejoin_takes_it_back() {
    let mut s = Swarmed::new(swarm(None));
    start_all(&mut s);
    s.hub.kill_at(2, 5);
    let plant = fly(&mut s, 200, |k, s, _, _| {
        if k == 20 {
            assert!(s.join(2).0.is_err(), "the killed process ended");
            s.start(2);
        }
    });
    for i in 0..=4 {
        assert!(s.join(i).0.is_ok(), "member {i}");
    }
    let ev = events(&plant);
    assert_eq!(ev[0], (5, 2, FaultKind::Dead));
    assert_eq!(ev[1], (5, 3, FaultKind::CutOff), "3 hears only 2");
    let (rejoined, _, _) = *ev.iter().find(|e| e.2 == FaultKind::Rejoined).unwrap();
    assert!(rejoined >= 20, "{ev:?}");
    assert!(
        ev.contains(&(rejoined, 3, FaultKind::Reconnected)),
        "{ev:?}"
    );
    assert_eq!(ev.len(), 4, "{ev:?}");
    // the children dropped 2 at the tick it died (drop is the default policy) ...
    assert_eq!(s.log(3).at(5).unwrap().parents, Vec::<usize>::new());
    assert_eq!(s.log(4).at(5).unwrap().parents, vec![1]);
    assert_eq!(s.log(4).at(4).unwrap().parents, vec![1, 2]);
    // ... and use it again once it is back
    assert_eq!(s.log(4).at(200).unwrap().parents, vec![1, 2]);
    // the new process joined at the plant's tick, not at 0
    let two = s.log(2);
    let first_new = two.ticks.iter().map(|t| t.k).find(|&k| k >= 20).unwrap();
    assert!(two.ticks.iter().all(|t| t.k < 5 || t.k >= first_new));
}

#[test]
fn a_silent_parent_is_held_under_hold_and_taken_back_when_it_continues() {
    let mut sw = swarm(None);
    sw.faults.silent_neighbour = topology::SilentNeighbour::Hold;
    let mut s = Swarmed::new(sw);
    start_all(&mut s);
    s.hub.stall(2, 5, 40);
    let plant = fly(&mut s, 120, |_, _, _, _| {});
    for i in 0..=4 {
        assert!(s.join(i).0.is_ok(), "member {i}");
    }
    let ev = events(&plant);
    assert_eq!(ev[0], (5, 2, FaultKind::Silent), "{ev:?}");
    assert_eq!(ev[1], (5, 3, FaultKind::CutOff), "{ev:?}");
    let back = ev.iter().find(|e| e.2 == FaultKind::Back).expect("back").0;
    assert!(back >= 40, "{ev:?}");
    assert!(!ev.iter().any(|e| e.2 == FaultKind::Dead));
    // while 2 was silent its children held its last message
    let four = s.log(4);
    let t = four.at(10).unwrap();
    assert_eq!((t.parents.clone(), t.held.clone()), (vec![1, 2], vec![2]));
    assert!(four.at(120).unwrap().held.is_empty());
    // 2 itself skipped the ticks it slept through
    let two = s.log(2);
    assert!(two.ticks.iter().any(|t| t.gap > 1), "a gap after the stall");
}

#[test]
fn a_dead_leader_is_held_by_its_children_and_cuts_off_nobody() {
    let mut s = Swarmed::new(swarm(None));
    start_all(&mut s);
    s.hub.kill_at(0, 3);
    let plant = fly(&mut s, 30, |_, _, _, _| {});
    assert!(s.join(0).0.is_err());
    for i in 1..=4 {
        assert!(s.join(i).0.is_ok());
    }
    assert_eq!(events(&plant), vec![(3, 0, FaultKind::Dead)]);
    let one = s.log(1);
    let t = one.at(10).unwrap();
    assert_eq!((t.parents.clone(), t.held.clone()), (vec![0], vec![0]));
}

#[test]
fn forged_messages_are_refused_and_counted_by_reason() {
    let mut s = Swarmed::new(swarm(None));
    start_all(&mut s);
    let hub = s.hub.clone();
    let plant = fly(&mut s, 40, |k, _, _, _| {
        // one forgery a tick on 2's channel (a subscriber keeps only a few messages): a
        // wrong sender, a NaN, a far-future tick, another layout; then on 3's channel to
        // the plant, a command for agent 4
        let mut m = NeighbourMsg::new(2, k, [0.0; MAX_STATE], 1.0);
        match k {
            10 => m.sender = 7,
            11 => m.gamma = f64::NAN,
            12 => m.tick = u64::MAX / 2,
            13 => m.layout = 99,
            14 => {
                hub.forge_command(3, CommandMsg::new(4, 14, [1e9, 0.0, 0.0], 1.0, None));
                return;
            }
            _ => return,
        }
        hub.forge_neighbour(2, m);
    });
    let mut three = Rejected::default();
    for i in 0..=4 {
        let (r, rej) = s.join(i);
        assert_eq!(r.unwrap(), 41, "member {i} flew on");
        if i == 3 {
            three = rej;
        }
    }
    assert_eq!(three.wrong_sender, 1);
    assert_eq!(three.non_finite, 1);
    assert_eq!(three.future_tick, 1);
    assert_eq!(three.wrong_layout, 1);
    assert_eq!(
        plant.rejected.wrong_sender, 1,
        "a command for 4 on 3's channel"
    );
    assert!(plant.health.events.is_empty());
}

#[test]
fn a_heard_parents_old_tick_is_refused_and_counted_stale() {
    let mut s = Swarmed::new(swarm(None));
    start_all(&mut s);
    // 3 has heard 2 at every tick up to 9 when, handed tick 10, it gets 2's tick 7 again
    s.hub.replay_at(3, 2, 10, 7);
    let plant = fly(&mut s, 40, |_, _, _, _| {});
    for i in 0..=4 {
        let (r, rejected) = s.join(i);
        assert_eq!(r.unwrap(), 41, "member {i} flew on");
        let stale = u64::from(i == 3);
        assert_eq!(rejected.stale_tick, stale, "member {i}: {rejected:?}");
        assert_eq!(rejected.total(), stale, "member {i}: {rejected:?}");
    }
    assert!(plant.health.events.is_empty(), "refused, not a fault");
    // the old message was not used in place of tick 10's: 3 commanded from 2 every tick
    let three = s.log(3);
    assert_eq!(three.ticks.len(), 41);
    assert!(three
        .ticks
        .iter()
        .all(|t| t.parents == [2] && t.held.is_empty()));
}

#[test]
fn a_never_heard_parents_old_message_is_skipped_uncounted_and_a_heard_ones_counted() {
    let mut s = Swarmed::new(swarm(None));
    start_all(&mut s);
    s.hub.kill_at(3, 5);
    let plant = fly(&mut s, 60, |k, s, _, _| {
        if k == 20 {
            assert!(s.join(3).0.is_err(), "the killed process ended");
            s.start(3);
            let start = std::time::Instant::now();
            while !s.hub.subscribes(3, 2) {
                assert!(
                    start.elapsed() < Duration::from_secs(10),
                    "3 never subscribed"
                );
                std::thread::sleep(Duration::from_micros(100));
            }
            // 2's messages of ticks 18 and 19 again, on its channel to both children: 4
            // heard 2 at every tick and computes tick 20 now, so they are stale ticks;
            // the new process of 3 never heard 2 and will compute tick 20, so they are
            // what a link shows of a channel before the subscriber came. The pause
            // gives the new process time to look at its parents before its first state
            // (one that did took the first as heard, at no tick, and the second as stale)
            for old in [18, 19] {
                let x = [2.0, old as f64, 0.0, 0.0, 0.0, 0.0];
                s.hub.forge_neighbour(2, NeighbourMsg::new(2, old, x, 1.0));
            }
            std::thread::sleep(Duration::from_millis(20));
        } else if k > 20 {
            // the plant takes the new process back only once it heard its hello, and
            // until then does not wait for it: a process that falls behind that way
            // jumps ahead and rightly counts the parent's ticks it skipped as stale.
            // Here the plant waits for it from its first tick, so that it computes
            // every tick and only the forged messages are old
            await_tick(&s.logs[3], k - 1);
        }
    });
    for i in 0..=4 {
        let (r, rejected) = s.join(i);
        assert!(r.is_ok(), "member {i}: {r:?}");
        let stale = if i == 4 { 2 } else { 0 };
        assert_eq!(rejected.stale_tick, stale, "member {i}: {rejected:?}");
        assert_eq!(rejected.total(), stale, "member {i}: {rejected:?}");
    }
    assert!(
        events(&plant).iter().any(|e| e == &(5, 3, FaultKind::Dead)),
        "{:?}",
        events(&plant)
    );
    // the new process computed every tick from 20 on, from 2's message of that tick
    let three = s.log(3);
    let rejoined: Vec<u64> = three
        .ticks
        .iter()
        .map(|t| t.k)
        .filter(|&k| k >= 20)
        .collect();
    assert_eq!(rejoined, (20..=60).collect::<Vec<_>>());
    assert!(
        three.ticks.iter().all(|t| t.parents == [2]),
        "{:?}",
        three.ticks
    );
}
