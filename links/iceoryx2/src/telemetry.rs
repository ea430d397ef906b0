//! The telemetry service `formation/<swarm>/telemetry` ([`wire::telemetry`]): the plant
//! publishes, observers subscribe; no agent opens it.
//!
//! The plant never waits for an observer: a full subscriber buffer drops the frame for that
//! subscriber only (iceoryx2's `DiscardData` without safe overflow), and the plant counts
//! what was not delivered. With no subscriber attached the plant does not even build a
//! frame ([`wire::telemetry::TelemetrySink::observers`]).

use std::time::Duration;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;
use wire::link::LinkError;
use wire::telemetry::{frame_len, TelemetrySink, RECENT_EVENTS};

use crate::node::{ice, retrying, IoxError, SwarmNode};

type Svc = ipc::Service;

/// Observers that can attach at once (a live view, a recorder, and room for two tools).
pub const MAX_OBSERVERS: usize = 4;
/// Frames an observer's buffer holds: a quarter of a second of a lockstep run at full
/// speed with `record_every = 10`, several seconds in real time. A reader that drains it
/// into its own queue (the view does) loses nothing unless it is starved of CPU.
pub const OBSERVER_BUFFER: usize = 256;

/// The service's name.
pub fn service_name(swarm: &str) -> String {
    format!("formation/{swarm}/telemetry")
}

/// Opens (or creates) the service, with the same limits in every process: the plant and
/// an observer may come in either order.
fn open(
    node: &SwarmNode,
    swarm: &str,
) -> Result<publish_subscribe::PortFactory<Svc, [u8], ()>, IoxError> {
    let name = ServiceName::new(&service_name(swarm)).map_err(ice("service name"))?;
    retrying("service telemetry", Duration::from_secs(10), || {
        node.service_builder(&name)
            .publish_subscribe::<[u8]>()
            .max_publishers(1)
            .max_subscribers(MAX_OBSERVERS)
            .max_nodes(MAX_OBSERVERS + 1)
            .history_size(0)
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size(OBSERVER_BUFFER)
            .open_or_create()
    })
}

fn transport(what: &str, e: impl std::fmt::Debug) -> LinkError {
    LinkError::Transport {
        what: what.to_string(),
        detail: format!("{e:?}"),
    }
}

/// The plant's end of the telemetry service.
pub struct TelemetryPublisher {
    service: publish_subscribe::PortFactory<Svc, [u8], ()>,
    publisher: Publisher<Svc, [u8], ()>,
}

impl TelemetryPublisher {
    /// The publisher of a swarm of `n` followers, on the plant's node.
    pub fn open(node: &SwarmNode, swarm: &str, n: usize) -> Result<Self, IoxError> {
        let service = open(node, swarm)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(frame_len(n, RECENT_EVENTS))
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(ice("publisher telemetry"))?;
        Ok(Self { service, publisher })
    }
}

impl TelemetrySink for TelemetryPublisher {
    fn publish(&mut self, frame: &[u8]) -> Result<u64, LinkError> {
        let sample = self
            .publisher
            .loan_slice_uninit(frame.len())
            .map_err(|e| transport("loaning a telemetry frame", e))?;
        let delivered = sample
            .write_from_slice(frame)
            .send()
            .map_err(|e| transport("sending a telemetry frame", e))?;
        Ok(self.observers().saturating_sub(delivered) as u64)
    }

    fn observers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// An observer's end of the telemetry service.
pub struct TelemetrySubscriber {
    _service: publish_subscribe::PortFactory<Svc, [u8], ()>,
    subscriber: Subscriber<Svc, [u8], ()>,
}

impl TelemetrySubscriber {
    /// Attaches to the telemetry of `swarm` on `node` (the plant may not be up yet).
    pub fn open(node: &SwarmNode, swarm: &str) -> Result<Self, IoxError> {
        let service = open(node, swarm)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(OBSERVER_BUFFER)
            .create()
            .map_err(|e| match e {
                // every subscriber slot taken: say so instead of iceoryx2's enum name
                e if format!("{e:?}").contains("Exceeds") => IoxError::Iceoryx {
                    what: "subscriber telemetry".into(),
                    detail: format!(
                        "{MAX_OBSERVERS} observers are attached already (the most a swarm serves); close one"
                    ),
                },
                e => ice("subscriber telemetry")(e),
            })?;
        Ok(Self {
            _service: service,
            subscriber,
        })
    }

    /// The next frame's bytes, if one came.
    pub fn recv(&self) -> Result<Option<Vec<u8>>, IoxError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(ice("receiving telemetry"))?
            .map(|s| s.payload().to_vec()))
    }
}
