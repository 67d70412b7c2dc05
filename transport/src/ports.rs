//! The stack's services, each with its QoS, in one place: every process opens them
//! through these functions, so creator and openers always agree.

use crate::RunDomain;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use ipc_types::qos;
pub use ipc_types::qos::{COMMAND_BUFFER, HEARTBEAT_BUFFER, OBSTACLE_BUFFER, RECORD_BUFFER};

#[derive(Debug, thiserror::Error)]
#[error("{what} `{service}`: {message}")]
pub struct PortError {
    what: &'static str,
    service: String,
    message: String,
}

fn err<'a>(what: &'static str, service: &'a str) -> impl Fn(String) -> PortError + 'a {
    move |message| PortError { what, service: service.to_string(), message }
}

type Ipc = ipc::Service;

/// A topic's service with the QoS of [`qos::topic`]: each subscriber picks its depth.
/// Held by the process that starts a run, it makes the service exist before anyone
/// else looks for it: two processes creating one service at once cost the loser a
/// 25 ms retry in iceoryx2.
pub fn topic<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    domain: &RunDomain,
    name: &str,
) -> Result<PortFactory<Ipc, T, ()>, PortError> {
    let full = domain.service_name(name);
    let q =
        qos::topic(name).ok_or_else(|| err("opening topic", &full)("not a topic of the contract".into()))?;
    let service_name: ServiceName =
        full.as_str().try_into().map_err(|e| err("service name", &full)(format!("{e:?}")))?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .history_size(0)
        .subscriber_max_buffer_size(q.max_buffer)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(true)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .open_or_create()
        .map_err(|e| err("opening topic", &full)(format!("{e:?}")))
}

pub fn publisher<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    domain: &RunDomain,
    name: &str,
) -> Result<Publisher<Ipc, T, ()>, PortError> {
    publisher_on(&topic::<T>(node, domain, name)?, name)
}

/// A publisher on a topic already opened with [`topic`].
pub fn publisher_on<T: core::fmt::Debug + ZeroCopySend + 'static>(
    factory: &PortFactory<Ipc, T, ()>,
    name: &str,
) -> Result<Publisher<Ipc, T, ()>, PortError> {
    factory
        .publisher_builder()
        .max_loaned_samples(2)
        .create()
        .map_err(|e| err("publisher", name)(format!("{e:?}")))
}

/// A subscriber that keeps the newest `depth` samples.
pub fn subscriber<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    domain: &RunDomain,
    name: &str,
    depth: usize,
) -> Result<Subscriber<Ipc, T, ()>, PortError> {
    let factory = topic::<T>(node, domain, name)?;
    factory
        .subscriber_builder()
        .buffer_size(depth)
        .create()
        .map_err(|e| err("subscriber", name)(format!("{e:?}")))
}

/// An event service with the stack's QoS; see [`topic`] for why a run's starter holds it.
pub fn event(
    node: &Node<Ipc>,
    domain: &RunDomain,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, PortError> {
    let full = domain.service_name(name);
    let service_name: ServiceName =
        full.as_str().try_into().map_err(|e| err("service name", &full)(format!("{e:?}")))?;
    node.service_builder(&service_name)
        .event()
        .max_notifiers(qos::EVENT_MAX_NOTIFIERS)
        .max_listeners(qos::EVENT_MAX_LISTENERS)
        .max_nodes(qos::EVENT_MAX_NODES)
        .open_or_create()
        .map_err(|e| err("opening event", &full)(format!("{e:?}")))
}

pub fn notifier(node: &Node<Ipc>, domain: &RunDomain, name: &str) -> Result<Notifier<Ipc>, PortError> {
    notifier_on(&event(node, domain, name)?, name)
}

/// A notifier on an event service already opened with [`event`].
pub fn notifier_on(
    factory: &iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    name: &str,
) -> Result<Notifier<Ipc>, PortError> {
    factory.notifier_builder().create().map_err(|e| err("notifier", name)(format!("{e:?}")))
}

pub fn listener(node: &Node<Ipc>, domain: &RunDomain, name: &str) -> Result<Listener<Ipc>, PortError> {
    event(node, domain, name)?
        .listener_builder()
        .create()
        .map_err(|e| err("listener", name)(format!("{e:?}")))
}
