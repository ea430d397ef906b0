//! The swarm's services and their names: what every process opens with identical settings
//! (iceoryx2 refuses to open a service with other limits than it was created with). Its
//! own module so that the link ([`crate::link`]), the neighbour channel
//! ([`crate::neighbour`]) and the bridge ([`crate::relay`]) all build on it without
//! importing one another back.

use std::any::Any;
use std::time::Duration;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;
use wire::msg::{CommandMsg, StateMsg};

use crate::node::{ice, retrying, IoxError, SwarmNode};
use crate::payload::Shm;

pub(crate) type Svc = ipc::Service;
pub(crate) type Pub<T> = Publisher<Svc, Shm<T>, ()>;
pub(crate) type Sub<T> = Subscriber<Svc, Shm<T>, ()>;
pub(crate) type Keep = Box<dyn Any>;
pub(crate) type PubSub<T> = publish_subscribe::PortFactory<Svc, T, ()>;

/// How long opening a service may keep failing while another process creates it.
const OPEN_LIMIT: Duration = Duration::from_secs(10);
/// Messages a subscriber keeps: a tick's message and a few more for a slow reader.
pub(crate) const BUFFER: usize = 4;
/// Largest leader-epoch message before the first resize (a CSV profile can be larger;
/// the publisher then allocates more).
pub(crate) const EPOCH_BYTES: usize = 4096;

/// Opens the swarm's services, with identical settings in every process (iceoryx2 refuses
/// to open a service with other limits than it was created with).
pub(crate) struct Services<'a> {
    pub(crate) node: &'a SwarmNode,
    pub(crate) swarm: String,
    /// followers
    pub(crate) n: usize,
}

impl Services<'_> {
    /// The service `formation/<swarm name>/<rest>`.
    pub(crate) fn name(&self, rest: &str) -> Result<ServiceName, IoxError> {
        ServiceName::new(&format!("formation/{}/{rest}", self.swarm)).map_err(ice("service name"))
    }

    /// A publish-subscribe service of one publisher, `subscribers` subscribers that keep
    /// `buffer` samples each, and no history (a late joiner starts from the next tick).
    pub(crate) fn pubsub<T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        rest: &str,
        subscribers: usize,
        buffer: usize,
    ) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, IoxError> {
        let name = self.name(rest)?;
        retrying(&format!("service {rest}"), OPEN_LIMIT, || {
            self.node
                .service_builder(&name)
                .publish_subscribe::<T>()
                .max_publishers(1)
                .max_subscribers(subscribers)
                .max_nodes(subscribers + 1)
                .history_size(0)
                .subscriber_max_buffer_size(buffer)
                .open_or_create()
        })
    }

    pub(crate) fn state(&self, i: usize) -> Result<PubSub<Shm<StateMsg>>, IoxError> {
        self.pubsub(&format!("state/{i}"), 1, BUFFER)
    }

    /// The one service of a variable-size payload (iceoryx2 builds slices apart).
    pub(crate) fn leader_epoch(&self) -> Result<PubSub<[u8]>, IoxError> {
        let name = self.name("leader-epoch")?;
        retrying("service leader-epoch", OPEN_LIMIT, || {
            self.node
                .service_builder(&name)
                .publish_subscribe::<[u8]>()
                .max_publishers(1)
                .max_subscribers(1)
                .max_nodes(2)
                .history_size(0)
                .subscriber_max_buffer_size(BUFFER)
                .open_or_create()
        })
    }

    pub(crate) fn cmd(&self, i: usize) -> Result<PubSub<Shm<CommandMsg>>, IoxError> {
        // a command, a hello and a heartbeat may be in flight
        self.pubsub(&format!("cmd/{i}"), 1, 2 * BUFFER)
    }
}
