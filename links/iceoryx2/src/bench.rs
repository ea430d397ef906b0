//! What the benchmarks time of this crate; no swarm process uses it. It lives here so
//! that iceoryx2 stays inside this crate.
//!
//! - [`PingEnd`]: the ends of a plain iceoryx2 ping-pong, to measure a tunnel between
//!   hosts that this project did not write: iceoryx2's own `iox2 tunnel zenoh`, driven by
//!   `zenoh-hop iox-ping` / `iox-pong` (scripts/bench-iox2-tunnel.sh). Unlike a swarm's
//!   services these use iceoryx2's default configuration, no swarm prefix: the tunnel,
//!   started by hand, must find them as they are.
//! - [`neighbour`]: the neighbour channel `out/<j>` as the link opens it, and the
//!   publish-subscribe service it was before, for the `neighbour_read` rows of `bench`
//!   (scripts/bench-latency.sh).

use std::time::Instant;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::node::{ice, IoxError};

/// Bytes of a ping: the size of a neighbour message, so that the tunnel carries what the
/// swarm's bridge would.
pub const PING_BYTES: usize = 72;

/// The event service every send notifies, which the tunnel is told to wake on
/// (`--listener bench/wake`): without it the tunnel polls, and the figure measures its
/// poll period instead of its hop.
pub const WAKE_SERVICE: &str = "bench/wake";

/// One end of the ping-pong: a publisher on one service, a subscriber on the other, and
/// a notifier on [`WAKE_SERVICE`].
pub struct PingEnd {
    // the ports live as long as their node
    _node: Node<ipc::Service>,
    publ: Publisher<ipc::Service, [u8; PING_BYTES], ()>,
    sub: Subscriber<ipc::Service, [u8; PING_BYTES], ()>,
    wake: Notifier<ipc::Service>,
}

impl PingEnd {
    /// Opens (or creates) the services `send` and `receive` and the wake service, in
    /// whichever order the two ends start.
    pub fn open(send: &str, receive: &str) -> Result<Self, IoxError> {
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .map_err(ice("node"))?;
        let pubsub = |name: &str| {
            node.service_builder(&ServiceName::new(name).map_err(ice("service name"))?)
                .publish_subscribe::<[u8; PING_BYTES]>()
                .open_or_create()
                .map_err(ice(name))
        };
        let publ = pubsub(send)?
            .publisher_builder()
            .create()
            .map_err(ice("publisher"))?;
        let sub = pubsub(receive)?
            .subscriber_builder()
            .create()
            .map_err(ice("subscriber"))?;
        let wake = node
            .service_builder(&ServiceName::new(WAKE_SERVICE).map_err(ice("service name"))?)
            .event()
            .open_or_create()
            .map_err(ice(WAKE_SERVICE))?
            .notifier_builder()
            .create()
            .map_err(ice("notifier"))?;
        Ok(Self {
            _node: node,
            publ,
            sub,
            wake,
        })
    }

    /// Sends `msg` and rings the wake service, so that the tunnel forwards it at once.
    pub fn send(&self, msg: [u8; PING_BYTES]) -> Result<(), IoxError> {
        self.publ.send_copy(msg).map_err(ice("send"))?;
        self.wake.notify().map_err(ice("notify"))?;
        Ok(())
    }

    /// Busy-polls for the next message, at most until `deadline`: a sleep would add its
    /// wake-up to every hop measured.
    pub fn receive(&self, deadline: Instant) -> Result<Option<[u8; PING_BYTES]>, IoxError> {
        loop {
            if let Some(s) = self.sub.receive().map_err(ice("receive"))? {
                return Ok(Some(*s.payload()));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            std::hint::spin_loop();
        }
    }
}

/// The neighbour channel `out/<j>` of a swarm of `n` followers, opened as the swarm's link
/// opens it (the same service settings, the same write and read code), for the bench's
/// `neighbour_read` rows (scripts/bench-latency.sh): what a neighbour read costs, measured
/// on the production path rather than on a copy of its settings, next to the
/// publish-subscribe service the channel was before (the `pubsub` row's baseline). The
/// latch's rings, which the link adds after a publish, are no part of it.
pub mod neighbour {
    use wire::msg::NeighbourMsg;

    use crate::link::send;
    use crate::neighbour::{OutReader, OutWriter};
    use crate::node::{ice, IoxError, SwarmNode};
    use crate::service::{Keep, Pub, Services, Sub, BUFFER};

    /// The services of swarm `swarm` (`n` followers) on `node`, as the link opens them.
    fn services<'a>(node: &'a SwarmNode, swarm: &str, n: usize) -> Services<'a> {
        Services {
            node,
            swarm: swarm.to_string(),
            n,
        }
    }

    /// Member `j`'s end of `out/<j>`: its one writer.
    pub struct Writer(OutWriter);

    impl Writer {
        /// Opens (or creates) `out/<j>` of swarm `swarm` with `n` followers and its
        /// writer, as a member does when it starts.
        pub fn open(node: &SwarmNode, swarm: &str, n: usize, j: usize) -> Result<Self, IoxError> {
            Ok(Self(OutWriter::open(&services(node, swarm, n), j)?))
        }

        /// Writes `msg` for every child, as the link's `publish` does before it rings
        /// the latch.
        pub fn publish(&self, msg: &NeighbourMsg) {
            self.0.write(msg)
        }
    }

    /// A child's end of `out/<j>`: one reader.
    pub struct Reader(OutReader);

    impl Reader {
        /// Opens `out/<j>` of swarm `swarm` with `n` followers, written by process
        /// `writer`, to read, as a member does when it gains parent `j`.
        pub fn open(
            node: &SwarmNode,
            swarm: &str,
            n: usize,
            j: usize,
            writer: u32,
        ) -> Result<Self, IoxError> {
            let mut r = OutReader::new(j);
            r.follow(&services(node, swarm, n), Some(writer as i32))?;
            if !r.is_open() {
                return Err(IoxError::Iceoryx {
                    what: format!("out/{j}/{writer}"),
                    detail: format!("process {writer} has not created its channel"),
                });
            }
            Ok(Self(r))
        }

        /// The newest message when it is new, copied out: what the link's `recv_parent`
        /// does per parent and tick. None is the empty poll.
        pub fn receive(&mut self) -> Option<NeighbourMsg> {
            self.0.read()
        }
    }

    /// The former `out/<j>`, publish-subscribe with the swarm's settings (one publisher,
    /// room for every follower and the bridge as subscribers, [`BUFFER`] samples each, no
    /// history): the baseline of the `pubsub` row.
    fn former(
        s: &Services<'_>,
        j: usize,
    ) -> Result<crate::service::PubSub<crate::payload::Shm<NeighbourMsg>>, IoxError> {
        s.pubsub(&format!("out/{j}"), s.n + 1, BUFFER)
    }

    /// The former channel's publisher.
    pub struct PubSubWriter {
        publ: Pub<NeighbourMsg>,
        _svc: Keep,
    }

    impl PubSubWriter {
        /// Opens (or creates) the former `out/<j>` and its publisher.
        pub fn open(node: &SwarmNode, swarm: &str, n: usize, j: usize) -> Result<Self, IoxError> {
            let svc = former(&services(node, swarm, n), j)?;
            let publ = svc
                .publisher_builder()
                .create()
                .map_err(ice(format!("publisher out/{j}")))?;
            Ok(Self {
                publ,
                _svc: Box::new(svc),
            })
        }

        /// Publishes `msg`: loan, write in place, send.
        pub fn publish(&self, msg: &NeighbourMsg) -> Result<(), wire::link::LinkError> {
            send(&self.publ, msg, "publishing to children")
        }
    }

    /// A subscriber of the former channel.
    pub struct PubSubReader {
        sub: Sub<NeighbourMsg>,
        _svc: Keep,
    }

    impl PubSubReader {
        /// Subscribes to the former `out/<j>`.
        pub fn open(node: &SwarmNode, swarm: &str, n: usize, j: usize) -> Result<Self, IoxError> {
            let svc = former(&services(node, swarm, n), j)?;
            let sub = svc
                .subscriber_builder()
                .buffer_size(BUFFER)
                .create()
                .map_err(ice(format!("subscriber out/{j}")))?;
            Ok(Self {
                sub,
                _svc: Box::new(svc),
            })
        }

        /// The next message, copied out of its sample, which goes back to the publisher
        /// at once.
        pub fn receive(&self) -> Result<Option<NeighbourMsg>, wire::link::LinkError> {
            Ok(self
                .sub
                .receive()
                .map_err(crate::link::tx("receiving a neighbour"))?
                .map(|s| s.payload().0))
        }
    }
}
