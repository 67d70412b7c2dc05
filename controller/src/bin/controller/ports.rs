//! The controller process's ports on the run's services, and its intake: what it reads
//! each time it wakes (heartbeats, commands, obstacle sets, states), every sample
//! validated before the cycle step sees it.

use anyhow::{bail, Context, Result};
use arm_model::links::Kinematics;
use controller::cycle::Controlling;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    service, ControllerStatus, DriverStatus, Heartbeat, JointState, JointTorque, ObstacleSet, RunCommand,
};
use transport::clock::now_ns;
use transport::heartbeat::{HeartbeatWatch, ParentWatch};
use transport::validate::{CommandCheck, SampleFault, SeqRule, StateCheck};
use transport::wait::{EventWait, Policy};
use transport::{ports, RunDomain};

type Ipc = ipc::Service;

/// The longest the controller sleeps before it looks at its heartbeat and parent again.
const IDLE_POLL_NS: u64 = 20_000_000;

/// The controller's ports on the run's services.
pub struct Ports {
    state_in: Subscriber<Ipc, JointState, ()>,
    obstacles_in: Subscriber<Ipc, ObstacleSet, ()>,
    commands: Subscriber<Ipc, RunCommand, ()>,
    heartbeat_in: Subscriber<Ipc, Heartbeat, ()>,
    torque_out: Publisher<Ipc, JointTorque, ()>,
    status_out: Publisher<Ipc, ControllerStatus, ()>,
    wake_driver: Notifier<Ipc>,
    wake: Listener<Ipc>,
}

impl Ports {
    pub fn open(domain: &RunDomain) -> Result<Ports> {
        let node = domain.node("controller")?;
        Ok(Ports {
            state_in: ports::subscriber(&node, domain, service::JOINT_STATE)?,
            obstacles_in: ports::subscriber(&node, domain, service::OBSTACLES)?,
            commands: ports::subscriber(&node, domain, service::COMMAND)?,
            heartbeat_in: ports::subscriber(&node, domain, service::HEARTBEAT)?,
            torque_out: ports::publisher(&node, domain, service::JOINT_TORQUE)?,
            status_out: ports::publisher(&node, domain, service::CONTROLLER_STATUS)?,
            wake_driver: ports::notifier(&node, domain, service::DRIVER_WAKE)?,
            wake: ports::listener(&node, domain, service::CONTROLLER_WAKE)?,
        })
    }

    pub fn wake(&self) -> &Listener<Ipc> {
        &self.wake
    }

    pub fn status(&self, status: ControllerStatus) -> Result<()> {
        self.status_out.send_copy(status).context("publishing status")?;
        Ok(())
    }

    /// Stamps and publishes `torque`, and wakes the driver.
    pub fn torque(&self, torque: &mut JointTorque) -> Result<()> {
        torque.published_ns = now_ns();
        self.torque_out.send_copy(*torque).context("publishing the torque")?;
        self.wake_driver.notify().context("waking the driver")?;
        Ok(())
    }
}

/// What woke the controller asks of it.
// Returned by value each wake-up: boxing the state would allocate on the real-time path.
#[allow(clippy::large_enum_variant)]
pub enum Taken {
    /// A state to answer, and why it failed validation if it did.
    State(JointState, Option<SampleFault>),
    /// Nothing to answer yet.
    Nothing,
    /// A stop command: leave.
    Stop,
}

/// The reading side of the controller's loop: the state checks and the watches on the
/// supervisor, kept across wake-ups.
pub struct Intake {
    states: StateCheck,
    commands: CommandCheck,
    heartbeat: HeartbeatWatch,
    parent: ParentWatch,
    policy: Policy,
    /// A state read but not answered yet (it waits for its obstacle set).
    pending: Option<(JointState, Option<SampleFault>)>,
    /// When the next state is due (realtime, from the last valid state's `due_ns`).
    next_due_ns: Option<u64>,
}

impl Intake {
    pub fn new(links: usize, period_s: f64, policy: Policy) -> Intake {
        Intake {
            states: StateCheck::new(links, period_s, SeqRule::Increasing),
            commands: CommandCheck::default(),
            heartbeat: HeartbeatWatch::new(policy.lockstep),
            parent: ParentWatch::of_this_process(),
            policy,
            pending: None,
            next_due_ns: None,
        }
    }

    /// Waits as the run's wait strategy says (hybrid sleeps to shortly before the state
    /// is due and polls for it). A command (stop, abort) and, while a state waits for
    /// its set, an obstacle set end the wait too.
    pub fn wait(&self, p: &Ports, wake: &EventWait, period_ns: u64) -> Result<()> {
        let now = now_ns();
        let pending = self.pending.is_some();
        wake.wait_for(self.policy.state(now, self.next_due_ns, period_ns), now + IDLE_POLL_NS, || {
            Ok::<_, anyhow::Error>(
                p.state_in.has_samples()?
                    || p.commands.has_samples()?
                    || (pending && p.obstacles_in.has_samples()?),
            )
        })?;
        Ok(())
    }

    /// Reads everything that came, in order: heartbeats (a silent supervisor, or a gone
    /// parent, ends the process), commands and obstacle sets into `c`, then the newest
    /// state, validated.
    pub fn take<const N: usize, const D: usize, K: Kinematics<D, N>>(
        &mut self,
        p: &Ports,
        c: &mut Controlling<N, D, K>,
    ) -> Result<Taken> {
        let now = now_ns();
        if self.parent.gone(now) {
            bail!("the supervisor is gone; stopping");
        }
        while let Some(hb) = p.heartbeat_in.receive().context("reading heartbeats")? {
            self.heartbeat.heard(&hb, now);
        }
        if self.heartbeat.timed_out(now) {
            // Stop commanding: the driver brakes on its own heartbeat rule.
            let _ = p.status_out.send_copy(c.orphaned());
            let silent_ms = self.heartbeat.silent_ns(now).unwrap_or(0) / 1_000_000;
            bail!("no heartbeat from the supervisor for {silent_ms} ms; stopping");
        }
        while let Some(command) = p.commands.receive().context("reading commands")? {
            // A command that fails validation is not acted on.
            if self.commands.check(&command).is_ok_and(|command| c.command(command.kind)) {
                return Ok(Taken::Stop);
            }
        }
        while let Some(set) = p.obstacles_in.receive().context("reading obstacles")? {
            c.obstacle_set(&set);
        }
        while let Some(s) = p.state_in.receive().context("reading the joint state")? {
            match self.states.check(&s, now_ns()) {
                Ok(DriverStatus::Running | DriverStatus::Holding) => {
                    // The rule applies from the first cycle on.
                    self.heartbeat.arm(now);
                    self.pending = Some((*s, None));
                }
                Ok(_) => {}
                Err(fault) => self.pending = Some((*s, Some(fault))),
            }
        }
        Ok(self.pending.map_or(Taken::Nothing, |(s, invalid)| Taken::State(s, invalid)))
    }

    /// The pending state was answered; the next is due at `due_ns` (realtime).
    pub fn answered(&mut self, due_ns: Option<u64>) {
        self.pending = None;
        self.next_due_ns = due_ns;
    }
}
