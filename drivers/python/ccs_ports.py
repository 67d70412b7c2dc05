"""Opening a run's iceoryx2 services from Python, as the Rust side does (transport::ports):
the run's domain (its own prefix, the default root), every topic with the contract's QoS
so that either side may create it, and the clean-up of what a run leaves in /dev/shm.
Shared by the driver (sim_driver.py) and the obstacle publisher (publish_obstacles.py).
"""

import os

import iceoryx2 as iox2

import ccs_wire as w


def domain_config(run):
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(w.domain_prefix(run))
    return cfg


def node(run, name):
    """A node of run `run`, named `name` (its signals left to Python)."""
    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(domain_config(run))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def topic(node, run, name, payload):
    """The topic `name` of the run, with its QoS in ccs_wire.TOPICS, so either side may
    create it."""
    t = w.topic_qos(name)
    return (
        node.service_builder(iox2.ServiceName.new(w.service_name(run, name)))
        .publish_subscribe(payload)
        .history_size(t.history)
        .subscriber_max_buffer_size(t.buffer)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(True)
        .max_publishers(t.publishers)
        .max_subscribers(t.subscribers)
        .max_nodes(t.nodes)
        .open_or_create()
    )


def subscriber(service, name):
    """The cycle's reader of topic `name` on its `service`: it keeps the newest
    ccs_wire.TOPICS[name].depth samples."""
    return service.subscriber_builder().buffer_size(w.topic_qos(name).depth).create()


def event(node, run, name):
    e = w.EVENTS[name]
    return (
        node.service_builder(iox2.ServiceName.new(w.service_name(run, name)))
        .event()
        .max_notifiers(e.notifiers)
        .max_listeners(e.listeners)
        .max_nodes(e.nodes)
        .open_or_create()
    )


def remove_leftovers(run):
    """As the Rust processes do: the last process out of a run (a driver or a publisher may
    outlive its supervisor) removes what iceoryx2 leaves of the run's domain in shared
    memory (its management segment) once no node of the run is left, alive or dead."""
    if iox2.Node.list(iox2.ServiceType.Ipc, domain_config(run)):
        return
    prefix = w.domain_prefix(run)
    for name in os.listdir("/dev/shm"):
        if name.startswith(prefix):
            try:
                os.remove(os.path.join("/dev/shm", name))
            except OSError:
                pass
