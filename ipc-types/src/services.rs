//! The stack's services, each with its payload type and its quality of service, in one
//! table ([`service`]). Every process opens its ports from these constants, in any
//! language (the Python mirror is generated from them: `crate::mirror`), so creator and
//! openers always agree: iceoryx2 refuses an opener that asks for more than the
//! creator granted.

use crate::{
    ControllerStatus, Heartbeat, JointState, JointTorque, ObstacleInput, ObstacleSet, RunCommand, RunSummary,
};
use core::marker::PhantomData;

/// A publish-subscribe service of a run, typed by its payload.
#[derive(Debug)]
pub struct Topic<T> {
    /// Relative to the run's prefix ([`service_name`]).
    pub name: &'static str,
    /// Most samples a subscriber may keep; a recording subscriber (the supervisor, the
    /// bridge) keeps this many, and drains them a few times per millisecond.
    pub buffer: usize,
    /// Samples the cycle's own reader keeps (the controller of a state, the driver of a
    /// torque): the newest ones, since it acts on the newest.
    pub depth: usize,
    /// Samples a late subscriber is handed on connecting: none on every topic, so a
    /// restarted peer never acts on a sample of before its time.
    pub history: usize,
    /// Most publishers at once. One for what a single owner writes: a second driver, or
    /// a second supervisor, on a run is refused by iceoryx2 itself.
    pub publishers: usize,
    pub subscribers: usize,
    pub nodes: usize,
    payload: PhantomData<fn() -> T>,
}

// By hand: a derive would ask `T: Clone`, and a topic is a few numbers whatever its payload.
impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

impl<T> Topic<T> {
    /// A topic of one publisher whose subscribers keep up to `buffer` samples.
    const fn new(name: &'static str, buffer: usize) -> Topic<T> {
        Topic {
            name,
            buffer,
            depth: buffer,
            history: 0,
            publishers: 1,
            subscribers: 8,
            nodes: 16,
            payload: PhantomData,
        }
    }

    const fn depth(self, depth: usize) -> Topic<T> {
        Topic { depth, ..self }
    }

    const fn publishers(self, publishers: usize) -> Topic<T> {
        Topic { publishers, ..self }
    }

    /// The payload's Rust name, as the Python mirror names its class.
    pub fn payload(&self) -> &'static str {
        let path = core::any::type_name::<T>();
        path.rsplit("::").next().unwrap_or(path)
    }

    /// The topic's numbers without its type, for a table of every topic.
    pub fn row(&self) -> TopicRow {
        TopicRow {
            name: self.name,
            payload: self.payload(),
            buffer: self.buffer,
            depth: self.depth,
            history: self.history,
            publishers: self.publishers,
            subscribers: self.subscribers,
            nodes: self.nodes,
        }
    }
}

/// A [`Topic`] with its payload named instead of typed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicRow {
    pub name: &'static str,
    pub payload: &'static str,
    pub buffer: usize,
    pub depth: usize,
    pub history: usize,
    pub publishers: usize,
    pub subscribers: usize,
    pub nodes: usize,
}

/// An event service of a run: a process sleeps on it until a peer notifies it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Event {
    pub name: &'static str,
    pub notifiers: usize,
    pub listeners: usize,
    pub nodes: usize,
}

impl Event {
    const fn new(name: &'static str) -> Event {
        Event { name, notifiers: 8, listeners: 4, nodes: 16 }
    }
}

/// Every service of a run.
pub mod service {
    use super::*;

    /// Deepest subscriber buffer of the recorded topics: the supervisor records every
    /// state, even in lockstep, where it may fall behind for a moment.
    const RECORD_BUFFER: usize = 4096;

    /// `JointState`, driver -> controller and supervisor. The controller acts on the
    /// newest state only.
    pub const JOINT_STATE: Topic<JointState> = Topic::new("joint_state", RECORD_BUFFER).depth(1);
    /// `JointTorque`, controller -> driver (and the supervisor's conformance check). The
    /// driver looks for its cycle's torque among the newest few. A restarted controller
    /// may overlap its predecessor for a moment.
    pub const JOINT_TORQUE: Topic<JointTorque> =
        Topic::new("joint_torque", RECORD_BUFFER).depth(4).publishers(2);
    /// `ObstacleSet`, supervisor -> controller: the sets the controller may hold ahead of
    /// the state it works on.
    pub const OBSTACLES: Topic<ObstacleSet> = Topic::new("obstacles", 256);
    /// `RunCommand`, supervisor -> driver and controller.
    pub const COMMAND: Topic<RunCommand> = Topic::new("command", 8);
    /// `ControllerStatus`, controller -> supervisor, which records every one.
    pub const CONTROLLER_STATUS: Topic<ControllerStatus> =
        Topic::new("controller_status", RECORD_BUFFER).publishers(2);
    /// `Heartbeat`, supervisor -> driver and controller, every
    /// [`crate::contract::HEARTBEAT_PERIOD_NS`] for the whole run.
    pub const HEARTBEAT: Topic<Heartbeat> = Topic::new("heartbeat", 4);
    /// `ObstacleInput`, any process (perception, a script, the Zenoh bridge) ->
    /// supervisor: obstacles seen from outside, merged into the run's sets. The
    /// supervisor reads them every millisecond, a perception process publishes at tens
    /// of hertz, and up to four may feed one run at once.
    pub const OBSTACLE_INPUT: Topic<ObstacleInput> = Topic::new("obstacle_input", 64).publishers(4);
    /// `RunSummary`, supervisor -> anyone (the Zenoh bridge): `summary.json` once the
    /// run is over.
    pub const SUMMARY: Topic<RunSummary> = Topic::new("summary", 2);

    /// Event the controller sleeps on: the driver notifies it after a state, the
    /// supervisor after obstacles or a command.
    pub const CONTROLLER_WAKE: Event = Event::new("controller_wake");
    /// Event the driver sleeps on: the controller notifies it after a torque, the
    /// supervisor after a command.
    pub const DRIVER_WAKE: Event = Event::new("driver_wake");

    /// Every topic, in the order above.
    pub fn topics() -> [TopicRow; 8] {
        [
            JOINT_STATE.row(),
            JOINT_TORQUE.row(),
            OBSTACLES.row(),
            COMMAND.row(),
            CONTROLLER_STATUS.row(),
            HEARTBEAT.row(),
            OBSTACLE_INPUT.row(),
            SUMMARY.row(),
        ]
    }

    /// Every event.
    pub const EVENTS: [Event; 2] = [CONTROLLER_WAKE, DRIVER_WAKE];
}

/// `ccs/<run>/<service>`: every run's services live under its own prefix, so runs never
/// meet.
pub fn service_name(run: &str, service: &str) -> String {
    format!("ccs/{run}/{service}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_owner_topics_take_one_publisher_and_the_cycle_reads_the_newest() {
        assert_eq!(service::JOINT_STATE.publishers, 1);
        assert_eq!(service::HEARTBEAT.publishers, 1);
        assert_eq!(service::JOINT_TORQUE.publishers, 2);
        assert_eq!(service::JOINT_STATE.depth, 1);
        for t in service::topics() {
            assert!(t.depth >= 1 && t.depth <= t.buffer, "{}: a reader keeps at most the buffer", t.name);
            assert_eq!(t.history, 0, "{}", t.name);
        }
    }

    #[test]
    fn every_service_has_its_own_name_and_a_topic_names_its_payload() {
        let mut names: Vec<&str> = service::topics().iter().map(|t| t.name).collect();
        names.extend(service::EVENTS.iter().map(|e| e.name));
        let all = names.len();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), all);
        assert_eq!(service::JOINT_STATE.payload(), "JointState");
        assert_eq!(service::SUMMARY.row().payload, "RunSummary");
    }

    #[test]
    fn service_names_carry_the_run() {
        assert_eq!(service_name("r42", service::JOINT_STATE.name), "ccs/r42/joint_state");
    }
}
