//! The stack's services, each with its QoS, in one place: every process opens them
//! through these functions, so creator and openers always agree.

use crate::RunDomain;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use ipc_types::{Event, Topic};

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

/// A payload iceoryx2 can carry.
pub trait Payload: core::fmt::Debug + ZeroCopySend + 'static {}
impl<T: core::fmt::Debug + ZeroCopySend + 'static> Payload for T {}

/// The service of `topic`, with the QoS of its entry in [`ipc_types::service`].
/// Held by the process that starts a run, it makes the service exist before anyone
/// else looks for it: two processes creating one service at once cost the loser a
/// 25 ms retry in iceoryx2.
pub fn topic<T: Payload>(
    node: &Node<Ipc>,
    domain: &RunDomain,
    topic: Topic<T>,
) -> Result<PortFactory<Ipc, T, ()>, PortError> {
    let full = domain.service_name(topic.name);
    let service_name: ServiceName =
        full.as_str().try_into().map_err(|e| err("service name", &full)(format!("{e:?}")))?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .history_size(topic.history)
        .subscriber_max_buffer_size(topic.buffer)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(true)
        .max_publishers(topic.publishers)
        .max_subscribers(topic.subscribers)
        .max_nodes(topic.nodes)
        .open_or_create()
        .map_err(|e| err("opening topic", &full)(format!("{e:?}")))
}

pub fn publisher<T: Payload>(
    node: &Node<Ipc>,
    domain: &RunDomain,
    topic: Topic<T>,
) -> Result<Publisher<Ipc, T, ()>, PortError> {
    publisher_on(&self::topic(node, domain, topic)?, topic)
}

/// A publisher on a topic already opened with [`topic`].
pub fn publisher_on<T: Payload>(
    factory: &PortFactory<Ipc, T, ()>,
    topic: Topic<T>,
) -> Result<Publisher<Ipc, T, ()>, PortError> {
    factory
        .publisher_builder()
        .max_loaned_samples(2)
        .create()
        .map_err(|e| err("publisher", topic.name)(format!("{e:?}")))
}

/// The cycle's reader of `topic`: it keeps the newest [`Topic::depth`] samples.
pub fn subscriber<T: Payload>(
    node: &Node<Ipc>,
    domain: &RunDomain,
    topic: Topic<T>,
) -> Result<Subscriber<Ipc, T, ()>, PortError> {
    subscriber_keeping(node, domain, topic, topic.depth)
}

/// A reader that records every sample of `topic`: it keeps up to [`Topic::buffer`].
pub fn recorder<T: Payload>(
    node: &Node<Ipc>,
    domain: &RunDomain,
    topic: Topic<T>,
) -> Result<Subscriber<Ipc, T, ()>, PortError> {
    subscriber_keeping(node, domain, topic, topic.buffer)
}

fn subscriber_keeping<T: Payload>(
    node: &Node<Ipc>,
    domain: &RunDomain,
    topic: Topic<T>,
    depth: usize,
) -> Result<Subscriber<Ipc, T, ()>, PortError> {
    self::topic(node, domain, topic)?
        .subscriber_builder()
        .buffer_size(depth)
        .create()
        .map_err(|e| err("subscriber", topic.name)(format!("{e:?}")))
}

/// The service of `event`, with its QoS; see [`topic`] for why a run's starter holds it.
pub fn event(node: &Node<Ipc>, domain: &RunDomain, event: Event) -> Result<EventFactory<Ipc>, PortError> {
    let full = domain.service_name(event.name);
    let service_name: ServiceName =
        full.as_str().try_into().map_err(|e| err("service name", &full)(format!("{e:?}")))?;
    node.service_builder(&service_name)
        .event()
        .max_notifiers(event.notifiers)
        .max_listeners(event.listeners)
        .max_nodes(event.nodes)
        .open_or_create()
        .map_err(|e| err("opening event", &full)(format!("{e:?}")))
}

pub fn notifier(node: &Node<Ipc>, domain: &RunDomain, event: Event) -> Result<Notifier<Ipc>, PortError> {
    notifier_on(&self::event(node, domain, event)?, event)
}

/// A notifier on an event service already opened with [`event`].
pub fn notifier_on(factory: &EventFactory<Ipc>, event: Event) -> Result<Notifier<Ipc>, PortError> {
    factory.notifier_builder().create().map_err(|e| err("notifier", event.name)(format!("{e:?}")))
}

pub fn listener(node: &Node<Ipc>, domain: &RunDomain, event: Event) -> Result<Listener<Ipc>, PortError> {
    self::event(node, domain, event)?
        .listener_builder()
        .create()
        .map_err(|e| err("listener", event.name)(format!("{e:?}")))
}
