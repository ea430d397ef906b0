//! The neighbour channel `out/<j>`: member j's newest message to its children, on an
//! iceoryx2 blackboard. Only the newest message of a parent matters to a child (lockstep
//! reads tick k's before j can write tick k + 1; real time wants the freshest), so the
//! channel is one entry that its one writer overwrites and each reader copies out in
//! place: no queue per reader to deliver into and reclaim from, which made a
//! publish-subscribe send cost as much as all its reads (BENCHMARKS.md, `neighbour_read`).
//!
//! What publish-subscribe gave and the swarm relies on, kept:
//! - one writer: iceoryx2 allows a blackboard one writer port (a second is refused,
//!   `ExceedsMaxSupportedWriters`), so the channel names its sender as before;
//! - typed: the entry's value type is checked by name (`formation::NeighbourMsg/v<layout>`),
//!   so a process of another wire layout gets no entry handle;
//! - a read is a consistent copy (iceoryx2's `UnrestrictedAtomic`), never a torn message;
//! - each message is read once: a reader keeps the value it read last and reports a new
//!   one only when the entry's generation moved and the bytes differ (a `get` racing a
//!   write may return a value the generation does not yet name; iceoryx2 then says "not
//!   up to date" once more for the same bytes).
//!
//! **One service per writer process**, `out/<j>/<pid>`: a blackboard entry whose writer
//! was killed stays taken for as long as the service lives (iceoryx2 0.10 does not give
//! it back when it cleans the dead node: `HandleAlreadyExists`, iceoryx2 issue 2008), and
//! the children keep the service alive. So the writer creates a service named by its own
//! process id, and a reader follows the process that writes j's channel on this host: the
//! node `agent-<j>` (`leader`), or this host's bridge when j runs on another. When that
//! process changes (a restart after a kill), the reader opens the new service and lets
//! the old one go.

use std::time::{Duration, Instant};

use iceoryx2::port::reader::{BlackboardValue, EntryHandle, Reader};
use iceoryx2::port::writer::{EntryHandleMut, Writer};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::blackboard::{BlackboardCreateError, BlackboardOpenError};
use iceoryx2::service::port_factory::blackboard::PortFactory;
use wire::msg::NeighbourMsg;

use crate::node::{ice, retrying, IoxError};
use crate::payload::Shm;
use crate::service::{Services, Svc};

/// The one key of a channel's blackboard.
const KEY: u64 = 0;
/// How long creating a channel may keep failing (a service of a dead process of the
/// same id being removed).
const CREATE_LIMIT: Duration = Duration::from_secs(10);
/// A reader of an open channel looks whether the writer's process changed once in this
/// many reads that found nothing new: a look is a `/proc` read, a new writer a restart.
const LOOK_EVERY: u32 = 128;
/// A writer process whose channel could not be opened (not created yet, or refused) is
/// tried again after this long, not on every read: an attempt touches the file system.
const RETRY_AFTER: Duration = Duration::from_millis(20);

type Board = PortFactory<Svc, u64>;
type Msg = Shm<NeighbourMsg>;

/// What a channel holds before its writer's first message: no check accepts it (layout
/// and sender impossible), and a reader skips it without counting it as refused.
fn empty() -> NeighbourMsg {
    NeighbourMsg {
        sender: u32::MAX,
        layout: u16::MAX,
        ..bytemuck::Zeroable::zeroed()
    }
}

/// Why one attempt to create a channel failed (retried until [`CREATE_LIMIT`]).
#[derive(Debug)]
#[allow(dead_code)] // read through Debug in the error
enum CreateFailure {
    Open(BlackboardOpenError),
    Create(BlackboardCreateError),
}

impl Services<'_> {
    fn out_name(&self, j: usize, pid: u32) -> Result<ServiceName, IoxError> {
        self.name(&format!("out/{j}/{pid}"))
    }

    /// Readers a channel admits: every follower (any may become a child of j after a live
    /// graph edit) and the bridge, when children are on other hosts.
    fn out_readers(&self) -> usize {
        self.n + 1
    }

    /// Creates `out/<j>/<pid>` for the writer process `pid` (this one), or opens it when a
    /// dead process of the same id left it behind.
    fn create_out(&self, j: usize, pid: u32) -> Result<Board, IoxError> {
        let name = self.out_name(j, pid)?;
        let readers = self.out_readers();
        retrying(&format!("service out/{j}/{pid}"), CREATE_LIMIT, || {
            let created = self
                .node
                .service_builder(&name)
                .blackboard_creator::<u64>()
                .max_readers(readers)
                .max_nodes(readers + 1)
                .add::<Msg>(KEY, Shm(empty()))
                .create();
            match created {
                Ok(b) => Ok(b),
                Err(BlackboardCreateError::AlreadyExists) => self
                    .node
                    .service_builder(&name)
                    .blackboard_opener::<u64>()
                    .open()
                    .map_err(CreateFailure::Open),
                Err(e) => Err(CreateFailure::Create(e)),
            }
        })
    }

    /// Opens `out/<j>/<pid>` once, without waiting: None while the writer has not
    /// created it yet.
    fn open_out(&self, j: usize, pid: u32) -> Result<Option<Board>, IoxError> {
        let name = self.out_name(j, pid)?;
        match self
            .node
            .service_builder(&name)
            .blackboard_opener::<u64>()
            .max_readers(self.out_readers())
            .open()
        {
            Ok(b) => Ok(Some(b)),
            Err(
                BlackboardOpenError::DoesNotExist
                | BlackboardOpenError::IsMarkedForDestruction
                | BlackboardOpenError::HangsInCreation
                | BlackboardOpenError::ServiceInCorruptedState,
            ) => Ok(None),
            Err(e) => Err(ice(format!("service out/{j}/{pid}"))(e)),
        }
    }
}

/// The writer's end of `out/<j>`: member j, or on another host the bridge in its place.
pub(crate) struct OutWriter {
    // declared first: dropped before the port it belongs to
    entry: EntryHandleMut<Svc, u64, Msg>,
    _writer: Writer<Svc, u64>,
    _board: Board,
}

impl OutWriter {
    /// This process as the writer of `out/<j>`.
    pub(crate) fn open(s: &Services<'_>, j: usize) -> Result<Self, IoxError> {
        Self::open_as(s, j, std::process::id())
    }

    /// The writer of `out/<j>` as process `pid` would be (tests stand in for others).
    fn open_as(s: &Services<'_>, j: usize, pid: u32) -> Result<Self, IoxError> {
        let board = s.create_out(j, pid)?;
        let writer = board
            .writer_builder()
            .create()
            .map_err(ice(format!("writer of out/{j}/{pid}")))?;
        let entry = writer.entry::<Msg>(&KEY).map_err(ice(format!(
            "entry of out/{j}/{pid} (held by a killed process of the same id: stop the swarm and run `plant-sim clean`)"
        )))?;
        Ok(Self {
            entry,
            _writer: writer,
            _board: board,
        })
    }

    /// Replaces the channel's message with `msg`.
    pub(crate) fn write(&self, msg: &NeighbourMsg) {
        self.entry.update_with_copy(Shm(*msg));
    }
}

/// An open channel of one writer process.
struct Open {
    // declared first: dropped before the port it belongs to
    entry: EntryHandle<Svc, u64, Msg>,
    /// the value read last, with the generation it was read at
    last: Option<BlackboardValue<Msg>>,
    _reader: Reader<Svc, u64>,
    _board: Board,
}

impl Open {
    fn read(&mut self) -> Option<NeighbourMsg> {
        if let Some(last) = &self.last {
            if self.entry.is_up_to_date(last) {
                return None;
            }
        }
        let value = self.entry.get();
        let new = self
            .last
            .as_ref()
            .is_none_or(|l| bytemuck::bytes_of(&l.0) != bytemuck::bytes_of(&value.0));
        let msg = value.0;
        self.last = Some(value);
        (new && bytemuck::bytes_of(&msg) != bytemuck::bytes_of(&empty())).then_some(msg)
    }
}

/// A reader's end of `out/<j>`: a child of j, or the bridge that relays j's messages to
/// children on other hosts. It follows the process that writes the channel
/// ([`OutReader::follow`]); what that process wrote last is the first message read.
pub(crate) struct OutReader {
    j: usize,
    /// the writer process followed, and its channel once open
    writer: Option<(i32, Option<Open>)>,
    /// reads since the last look at the writer's process
    polls: u32,
    /// the last writer process whose channel could not be opened, and when
    tried: Option<(i32, Instant)>,
    /// how long that process is left alone: [`RETRY_AFTER`]; a test sets its own, so that
    /// what it asserts of the window does not depend on how fast the machine is
    retry_after: Duration,
    /// the last refusal reported ([`OutReader::refusal_is_new`])
    refused: Option<String>,
    /// the last writer process announced in the latch ([`OutReader::is_announcement_new`])
    announced: Option<i32>,
}

impl OutReader {
    /// A reader of `out/<j>` that has no writer yet.
    pub(crate) fn new(j: usize) -> Self {
        Self {
            j,
            writer: None,
            polls: 0,
            tried: None,
            retry_after: RETRY_AFTER,
            refused: None,
            announced: None,
        }
    }

    /// This reader, leaving a writer process whose channel could not be opened alone for
    /// `window` instead of [`RETRY_AFTER`]: a test cannot rely on a 20 ms window being
    /// open or closed at its next step.
    #[cfg(test)]
    fn retrying_after(mut self, window: Duration) -> Self {
        self.retry_after = window;
        self
    }

    /// Whether writer process `pid`, as the latch announces it, is one this reader has
    /// not followed nor been told of before: each announcement is checked once.
    pub(crate) fn is_announcement_new(&mut self, pid: i32) -> bool {
        let followed = matches!(self.writer, Some((p, Some(_))) if p == pid);
        if followed || self.announced == Some(pid) {
            return false;
        }
        self.announced = Some(pid);
        true
    }

    /// Whether `why`, a reason [`OutReader::follow`] failed, differs from the last one
    /// reported: a channel refused (a process of another wire layout, a forger) is
    /// reported once, not on every try.
    fn refusal_is_new(&mut self, why: &str) -> bool {
        if self.refused.as_deref() == Some(why) {
            return false;
        }
        self.refused = Some(why.to_string());
        true
    }

    /// Whether a writer's channel is open.
    pub(crate) fn is_open(&self) -> bool {
        matches!(self.writer, Some((_, Some(_))))
    }

    /// Whether the caller should look up the writer's process and [`OutReader::follow`]
    /// it: on every read while no channel is open, and now and then while reads of an
    /// open one find nothing new.
    pub(crate) fn should_look(&mut self) -> bool {
        self.polls += 1;
        if !self.is_open() || self.polls >= LOOK_EVERY {
            self.polls = 0;
            true
        } else {
            false
        }
    }

    /// Follows writer process `pid` (None: nobody writes j's channel on this host now):
    /// opens its channel, when it has one, and lets go of a former writer's. An error
    /// leaves the reader without a channel, to try again later; the caller reports it.
    pub(crate) fn follow(&mut self, s: &Services<'_>, pid: Option<i32>) -> Result<(), IoxError> {
        let Some(pid) = pid else {
            // keep the last writer's channel: a stopped (SIGSTOP) process is still there,
            // and a gone one's is let go when another takes its place
            return Ok(());
        };
        if matches!(self.writer, Some((p, Some(_))) if p == pid) {
            return Ok(());
        }
        if matches!(self.tried, Some((p, at)) if p == pid && at.elapsed() < self.retry_after) {
            return Ok(());
        }
        self.tried = Some((pid, Instant::now()));
        self.writer = Some((pid, None));
        let open = match s.open_out(self.j, pid as u32)? {
            Some(board) => {
                let reader = board
                    .reader_builder()
                    .create()
                    .map_err(ice(format!("reader of out/{}/{pid}", self.j)))?;
                let entry = reader.entry::<Msg>(&KEY).map_err(ice(format!(
                    "entry of out/{}/{pid} (built from another wire layout?)",
                    self.j
                )))?;
                Some(Open {
                    entry,
                    last: None,
                    _reader: reader,
                    _board: board,
                })
            }
            None => None,
        };
        self.polls = 0;
        if open.is_some() {
            self.tried = None;
            self.refused = None;
        }
        self.writer = Some((pid, open));
        Ok(())
    }

    /// [`OutReader::follow`], reporting a failure once per reason instead of returning it:
    /// a channel this reader cannot open is not its process's fault and no reason to
    /// stop (the parent is not heard, and the fault policy decides, until a channel it
    /// can read comes).
    pub(crate) fn follow_or_report(&mut self, s: &Services<'_>, pid: Option<i32>) {
        if let Err(e) = self.follow(s, pid) {
            let why = e.to_string();
            if self.refusal_is_new(&why) {
                tracing::warn!(
                    neighbour = self.j,
                    "cannot read {}'s channel (process {pid:?}): {why}",
                    wire::member_name(self.j)
                );
            }
        }
    }

    /// Forgets the last failed attempt, as if the retry window had passed.
    #[cfg(test)]
    fn expire_retry(&mut self) {
        self.tried = None;
    }

    /// The channel's message when it is one this reader has not read yet.
    pub(crate) fn read(&mut self) -> Option<NeighbourMsg> {
        match &mut self.writer {
            Some((_, Some(open))) => {
                let m = open.read();
                if m.is_some() {
                    self.polls = 0;
                }
                m
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::{config, node};

    fn services<'a>(node: &'a crate::SwarmNode, swarm: &str) -> Services<'a> {
        Services {
            node,
            swarm: swarm.to_string(),
            n: 3,
        }
    }

    fn msg(k: u64) -> NeighbourMsg {
        NeighbourMsg::new(2, k, [k as f64; wire::msg::MAX_STATE], 1.0)
    }

    #[test]
    fn each_message_is_read_once_and_only_the_newest() {
        let swarm = format!("nb-once-{}", std::process::id());
        let c = config(&swarm).unwrap();
        let nd = node(&c, "t").unwrap();
        let s = services(&nd, &swarm);
        let me = Some(std::process::id() as i32);
        // a child may look before its parent has created its channel; the windows are
        // the test's own: opening the writer below may take longer than RETRY_AFTER on a
        // busy machine, so the real one would be open or closed by chance
        let mut early = OutReader::new(2).retrying_after(Duration::from_secs(3600));
        let mut eager = OutReader::new(2).retrying_after(Duration::ZERO);
        for r in [&mut early, &mut eager] {
            r.follow(&s, me).unwrap();
            assert!(!r.is_open());
            assert_eq!(r.read(), None);
        }
        let w = OutWriter::open(&s, 2).unwrap();
        assert!(
            early.should_look(),
            "a reader with nothing open looks every time"
        );
        early.follow(&s, me).unwrap();
        assert!(
            !early.is_open(),
            "the same process is not tried again within the window"
        );
        eager.follow(&s, me).unwrap();
        assert!(eager.is_open(), "and is once the window has passed");
        early.expire_retry();
        early.follow(&s, me).unwrap();
        assert!(early.is_open());
        assert_eq!(early.read(), None, "the empty message is no message");
        w.write(&msg(1));
        assert_eq!(early.read(), Some(msg(1)));
        assert_eq!(early.read(), None);
        assert_eq!(eager.read(), Some(msg(1)));
        assert_eq!(eager.read(), None);
        // a reader that comes later reads the newest message first
        let mut late = OutReader::new(2);
        late.follow(&s, me).unwrap();
        assert_eq!(late.read(), Some(msg(1)));
        assert_eq!(late.read(), None);
        w.write(&msg(2));
        w.write(&msg(3));
        assert_eq!(early.read(), Some(msg(3)), "only the newest is kept");
        assert_eq!(late.read(), Some(msg(3)));
        assert_eq!(early.read(), None);
        // the same bytes again are no new message
        w.write(&msg(3));
        assert_eq!(early.read(), None);
        // an open reader looks at its writer only now and then
        let looks = (0..10 * LOOK_EVERY).filter(|_| early.should_look()).count();
        assert_eq!(looks, 10);
        drop((late, w, early, eager));
        drop(s);
        drop(nd);
        assert!(crate::release_swarm(&c, &swarm).unwrap());
    }

    #[test]
    fn a_second_writer_is_refused_and_readers_follow_a_restarted_one() {
        let swarm = format!("nb-writer-{}", std::process::id());
        let c = config(&swarm).unwrap();
        let nd = node(&c, "t").unwrap();
        let s = services(&nd, &swarm);
        let (old, new) = (1_000_001u32, 1_000_002u32);
        let first = OutWriter::open_as(&s, 1, old).unwrap();
        let err = OutWriter::open_as(&s, 1, old)
            .err()
            .expect("a second writer");
        assert!(
            err.to_string().contains("ExceedsMaxSupportedWriters"),
            "{err}"
        );
        let mut child = OutReader::new(1);
        assert!(child.is_announcement_new(old as i32));
        assert!(
            !child.is_announcement_new(old as i32),
            "each announcement checked once"
        );
        child.follow(&s, Some(old as i32)).unwrap();
        first.write(&msg(7));
        assert_eq!(child.read(), Some(msg(7)));
        // the writer is killed and restarted: another process, with a channel of its own
        // (a killed writer's entry would stay taken in the old one, iceoryx2 issue 2008)
        drop(first);
        let second = OutWriter::open_as(&s, 1, new).unwrap();
        second.write(&msg(9));
        child.follow(&s, None).unwrap();
        assert_eq!(
            child.read(),
            None,
            "no writer known: the old channel is kept"
        );
        assert!(child.is_announcement_new(new as i32), "a restart is news");
        child.follow(&s, Some(new as i32)).unwrap();
        assert!(
            !child.is_announcement_new(new as i32),
            "the writer followed is not"
        );
        assert_eq!(child.read(), Some(msg(9)));
        assert_eq!(child.read(), None);
        drop((second, child));
        drop(s);
        drop(nd);
        assert!(crate::release_swarm(&c, &swarm).unwrap());
    }

    #[test]
    fn a_channel_of_another_type_is_refused_once_and_not_fatal() {
        let swarm = format!("nb-forged-{}", std::process::id());
        let c = config(&swarm).unwrap();
        let nd = node(&c, "t").unwrap();
        let s = services(&nd, &swarm);
        let pid = 1_000_003u32;
        // what another wire layout (or a forger) would create under the channel's name
        let forged = nd
            .service_builder(&s.out_name(5, pid).unwrap())
            .blackboard_creator::<u64>()
            .add::<u64>(KEY, 7)
            .create()
            .unwrap();
        let mut child = OutReader::new(5);
        let err = child.follow(&s, Some(pid as i32)).expect_err("refused");
        assert!(err.to_string().contains("another wire layout"), "{err}");
        assert!(!child.is_open());
        assert_eq!(child.read(), None);
        let why = err.to_string();
        assert!(child.refusal_is_new(&why), "reported once");
        assert!(!child.refusal_is_new(&why), "and not again");
        drop(forged);
        // the restarted writer's own channel is read as if nothing had happened
        let w = OutWriter::open_as(&s, 5, pid + 1).unwrap();
        w.write(&msg(4));
        child.follow(&s, Some(pid as i32 + 1)).unwrap();
        assert_eq!(child.read(), Some(msg(4)));
        drop((w, child));
        drop(s);
        drop(nd);
        assert!(crate::release_swarm(&c, &swarm).unwrap());
    }
}
