//! The run's services, made by the supervisor before a peer starts, and its ports on
//! them: what it reads (states, controller statuses, outside obstacle input) and what
//! it sends (commands, heartbeats, obstacle sets, the summary).

use super::{ipc, Plan, StackError, StackOptions};
use crate::supervision::Supervision;
use arm_model::links::Kinematics;
use arm_model::obstacle::ObstacleList;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event::PortFactory as EventFactory, publish_subscribe::PortFactory};
use ipc_types::{
    contract, service, CommandKind, ControllerStatus, Heartbeat, JointState, ObstacleInput, ObstacleSet,
    Reason, RunCommand, RunSummary, RunTerms,
};
use transport::clock::now_ns;
use transport::convert::set_to_wire;
use transport::{ports, RunDomain};

/// Every service of the run, made before a peer starts so that the peers only open
/// them: two processes creating one service at once cost one of them a 25 ms retry in
/// iceoryx2. The readiness the peers announce must find the two recorders; the
/// publishers are made on the other services while the peers start ([`Outputs::on`]).
pub(super) struct Services {
    pub(super) state_in: Subscriber<ipc::Service, JointState, ()>,
    pub(super) status_in: Subscriber<ipc::Service, ControllerStatus, ()>,
    pub(super) input_in: Subscriber<ipc::Service, ObstacleInput, ()>,
    pub(super) summary_out: Publisher<ipc::Service, RunSummary, ()>,
    obstacles: PortFactory<ipc::Service, ObstacleSet, ()>,
    command: PortFactory<ipc::Service, RunCommand, ()>,
    heartbeat: PortFactory<ipc::Service, Heartbeat, ()>,
    /// Held so that the torque service exists before the driver and the controller.
    _torque: PortFactory<ipc::Service, ipc_types::JointTorque, ()>,
    driver_wake: EventFactory<ipc::Service>,
    controller_wake: EventFactory<ipc::Service>,
}

impl Services {
    pub(super) fn open(
        node: &Node<ipc::Service>,
        domain: &RunDomain,
        plan: &Plan,
    ) -> Result<Services, StackError> {
        let services = Services {
            state_in: ports::recorder(node, domain, service::JOINT_STATE)?,
            status_in: ports::recorder(node, domain, service::CONTROLLER_STATUS)?,
            obstacles: ports::topic(node, domain, service::OBSTACLES)?,
            input_in: ports::subscriber(node, domain, service::OBSTACLE_INPUT)?,
            command: ports::topic(node, domain, service::COMMAND)?,
            heartbeat: ports::topic(node, domain, service::HEARTBEAT)?,
            summary_out: ports::publisher(node, domain, service::SUMMARY)?,
            _torque: ports::topic(node, domain, service::JOINT_TORQUE)?,
            driver_wake: ports::event(node, domain, service::DRIVER_WAKE)?,
            controller_wake: ports::event(node, domain, service::CONTROLLER_WAKE)?,
        };
        if let Some(ids) = &plan.input_ids {
            let ids: Vec<String> = ids.iter().map(u32::to_string).collect();
            note!(
                "supervisor: obstacle input on {} (ids {}); publish with: python3 drivers/python/publish_obstacles.py --run {}",
                domain.service_name(service::OBSTACLE_INPUT.name),
                ids.join(", "),
                domain.run_id()
            );
        }
        Ok(services)
    }
}

/// What the supervisor sends while the run goes.
pub(super) struct Outputs {
    pub(super) commands: Commands,
    pub(super) sets: ObstacleSets,
    pub(super) heartbeats: Heartbeats,
}

impl Outputs {
    pub(super) fn on(
        services: &Services,
        opts: &StackOptions,
        plan: &Plan,
        realtime: bool,
    ) -> Result<Outputs, StackError> {
        Ok(Outputs {
            commands: Commands {
                out: ports::publisher_on(&services.command, service::COMMAND)?,
                wake_driver: ports::notifier_on(&services.driver_wake, service::DRIVER_WAKE)?,
                wake_controller: ports::notifier_on(&services.controller_wake, service::CONTROLLER_WAKE)?,
                seq: 0,
                terms: RunTerms::new(opts.max_missed, plan.period_s),
            },
            sets: ObstacleSets {
                out: ports::publisher_on(&services.obstacles, service::OBSTACLES)?,
                wake_controller: !realtime,
            },
            heartbeats: Heartbeats {
                out: ports::publisher_on(&services.heartbeat, service::HEARTBEAT)?,
                seq: 0,
                next_ns: 0,
            },
        })
    }
}

pub(super) struct Commands {
    out: Publisher<ipc::Service, RunCommand, ()>,
    wake_driver: Notifier<ipc::Service>,
    pub(super) wake_controller: Notifier<ipc::Service>,
    seq: u64,
    pub(super) terms: RunTerms,
}

impl Commands {
    pub(super) fn send(&mut self, command: CommandKind, reason: Reason) -> Result<(), StackError> {
        self.seq += 1;
        let c = RunCommand::new(self.seq, now_ns(), command, reason, self.terms);
        self.out.send_copy(c).map_err(ipc("sending a command"))?;
        // A peer that is gone cannot be woken; that is not an error here.
        let _ = self.wake_driver.notify();
        let _ = self.wake_controller.notify();
        Ok(())
    }
}

/// The supervisor's keep-alive (the heartbeat rule of docs/driver-guide.md): one
/// heartbeat every [`contract::HEARTBEAT_PERIOD_NS`], sent from the supervision loop, so
/// a supervisor that dies or hangs falls silent and its driver brakes.
pub(super) struct Heartbeats {
    out: Publisher<ipc::Service, Heartbeat, ()>,
    seq: u64,
    next_ns: u64,
}

impl Heartbeats {
    pub(super) fn tick(&mut self, now_ns: u64) -> Result<(), StackError> {
        if now_ns >= self.next_ns {
            self.seq += 1;
            self.out
                .send_copy(Heartbeat { seq: self.seq, issued_ns: now_ns })
                .map_err(ipc("sending a heartbeat"))?;
            self.next_ns = now_ns + contract::HEARTBEAT_PERIOD_NS;
        }
        Ok(())
    }
}

/// Publishes the obstacle set of every cycle, in order, up to a cycle: the sets
/// [`Supervision`] builds, outside input merged in.
pub(super) struct ObstacleSets {
    out: Publisher<ipc::Service, ObstacleSet, ()>,
    /// Lockstep: the controller may be waiting for a cycle's exact set, so new sets
    /// wake it. In realtime it never waits for one (it brakes without), and a wake-up
    /// each millisecond at a random phase would only cut its sleeps short.
    wake_controller: bool,
}

impl ObstacleSets {
    /// Wakes the controller with `wake` when there are new sets it may wait for.
    /// Returns the abort an expired outside obstacle calls for.
    pub(super) fn publish_until<const N: usize, const D: usize, K: Kinematics<D, N>>(
        &mut self,
        upto: u64,
        sup: &mut Supervision<N, D, K>,
        wake: &Notifier<ipc::Service>,
    ) -> Result<Option<Reason>, StackError> {
        let mut sent = false;
        let abort = sup.publish_sets(upto, |k, t, set: &ObstacleList<D>| {
            sent = true;
            self.out.send_copy(set_to_wire(k, t, set)).map(|_| ()).map_err(ipc("publishing obstacles"))
        })?;
        if self.wake_controller && sent {
            let _ = wake.notify();
        }
        Ok(abort)
    }
}
