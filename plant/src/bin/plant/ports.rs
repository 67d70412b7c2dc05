//! The plant process's ports on the run's services, the supervisor's commands as it
//! takes them, and the pacing of its cycles on the monotonic clock.

use anyhow::{bail, Context, Result};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{service, CommandKind, Heartbeat, JointState, JointTorque, RunCommand, RunTerms};
use plant::cycle::Pacing;
use std::time::Duration;
use transport::clock::{now_ns, sleep_until_ns};
use transport::heartbeat::{HeartbeatWatch, ParentWatch};
use transport::validate::{CheckedCommand, CommandCheck};
use transport::wait::{self, EventWait, Plan, Policy};
use transport::{ports, RunDomain};

type Ipc = ipc::Service;

/// How often the plant, idle, looks for commands and for its parent.
const IDLE_POLL: Duration = Duration::from_millis(20);

/// The plant's ports on the run's services.
pub struct Ports {
    state_out: iceoryx2::port::publisher::Publisher<Ipc, JointState, ()>,
    wake_controller: iceoryx2::port::notifier::Notifier<Ipc>,
    torque_in: Subscriber<Ipc, JointTorque, ()>,
    commands: Subscriber<Ipc, RunCommand, ()>,
    heartbeat: Subscriber<Ipc, Heartbeat, ()>,
    pub wake: Listener<Ipc>,
}

impl Ports {
    pub fn open(domain: &RunDomain, run: &str) -> Result<Ports> {
        let node = domain.node("plant")?;
        let one_driver =
            || format!("another driver may already drive run {run} (one joint-state publisher per run)");
        Ok(Ports {
            state_out: ports::publisher(&node, domain, service::JOINT_STATE).with_context(one_driver)?,
            wake_controller: ports::notifier(&node, domain, service::CONTROLLER_WAKE)?,
            torque_in: ports::subscriber(&node, domain, service::JOINT_TORQUE)?,
            commands: ports::subscriber(&node, domain, service::COMMAND)?,
            heartbeat: ports::subscriber(&node, domain, service::HEARTBEAT)?,
            wake: ports::listener(&node, domain, service::DRIVER_WAKE)?,
        })
    }

    /// Publishes `ready` (the initial state) until the start command comes, and returns
    /// its terms; `None` if a stop command came first.
    pub fn await_start(
        &self,
        commands: &mut Commands,
        parent: &mut ParentWatch,
        ready: &mut JointState,
    ) -> Result<Option<RunTerms>> {
        loop {
            self.publish(ready)?;
            self.wake.timed_wait(|_| {}, IDLE_POLL).context("waiting for the start command")?;
            match commands.next(self)?.map(|c| (c.kind, c.terms)) {
                Some((CommandKind::Start, terms)) => return Ok(Some(terms)),
                Some((CommandKind::Stop, _)) => return Ok(None),
                _ => {}
            }
            if parent.gone(now_ns()) {
                bail!("the supervisor is gone before the start");
            }
        }
    }

    /// Stamps and publishes `state`, and wakes the controller.
    pub fn publish(&self, state: &mut JointState) -> Result<()> {
        state.published_ns = now_ns();
        self.state_out.send_copy(*state).context("publishing the joint state")?;
        self.wake_controller.notify().context("waking the controller")?;
        Ok(())
    }

    pub fn hear(&self, watch: &mut HeartbeatWatch) -> Result<()> {
        while let Some(hb) = self.heartbeat.receive().context("reading heartbeats")? {
            watch.heard(&hb, now_ns());
        }
        Ok(())
    }

    /// Waits until `until_ns` for the torque computed from state `seq`, polling as
    /// `plan` says (the wait strategy's window); older torques are dropped, a newer one
    /// (a controller ahead of the driver) is returned for the watchdog to reject. A stop
    /// command ends the wait too: `stopped` reads the commands that came and says
    /// whether one was a stop.
    pub fn wait_for_torque(
        &self,
        wake: &EventWait,
        seq: u64,
        plan: Plan,
        until_ns: u64,
        mut stopped: impl FnMut() -> Result<bool>,
    ) -> Result<Option<JointTorque>> {
        let mut found = None;
        wake.wait_for(plan, until_ns, || {
            while let Some(t) = self.torque_in.receive().context("reading torques")? {
                if t.seq >= seq {
                    found = Some(*t);
                }
            }
            Ok::<_, anyhow::Error>(stopped()? || found.is_some())
        })?;
        Ok(found)
    }
}

/// The supervisor's commands as the plant takes them: checked, the newest valid one
/// kept, the first invalid one reported.
#[derive(Default)]
pub struct Commands {
    check: CommandCheck,
    reported: bool,
}

impl Commands {
    pub fn next(&mut self, ports: &Ports) -> Result<Option<CheckedCommand>> {
        let mut last = None;
        while let Some(c) = ports.commands.receive().context("reading commands")? {
            match self.check.check(&c) {
                Ok(c) => last = Some(c),
                Err(e) if !self.reported => {
                    self.reported = true;
                    eprintln!("plant: ignoring a command: the supervisor published {e}");
                }
                Err(_) => {}
            }
        }
        Ok(last)
    }
}

/// When each cycle starts: on the schedule t_k = start + k P (realtime), one period
/// after the last start (an idle, safe-stopped lockstep plant) or at once.
pub struct Pacer {
    start_ns: u64,
    period_ns: u64,
    prev_start_ns: u64,
    policy: Policy,
}

impl Pacer {
    pub fn start(period_ns: u64, policy: Policy) -> Pacer {
        let start_ns = now_ns();
        Pacer { start_ns, period_ns, prev_start_ns: start_ns, policy }
    }

    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Waits for cycle `k` to be due as `pacing` says; returns when it was due (0: at
    /// once).
    pub fn wait(&self, k: u64, pacing: Pacing) -> u64 {
        match pacing {
            Pacing::Schedule => {
                let due_ns = self.start_ns + k * self.period_ns;
                wait::wake_at(self.policy.plant_sleep_until(due_ns), due_ns);
                due_ns
            }
            Pacing::Idle => {
                sleep_until_ns(self.prev_start_ns + self.period_ns);
                self.prev_start_ns + self.period_ns
            }
            Pacing::AtOnce => 0,
        }
    }

    /// Cycle `k` started at `woke_ns`.
    pub fn woke(&mut self, woke_ns: u64) {
        self.prev_start_ns = woke_ns;
    }
}
