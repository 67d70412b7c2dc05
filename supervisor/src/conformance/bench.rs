//! The check's bench: its ports on the run (it plays controller and supervisor at
//! once), its heartbeat, and how it answers the driver's states.

use super::{CheckError, Duty, CHECK_PERIOD_NS, CHECK_TOLERANCE, MAX_WAIT, PERIOD_NS};
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    contract, service, CommandKind, DriverStatus, Heartbeat, JointState, JointTorque, Reason, RunCommand,
    RunTerms, MAX_JOINTS,
};
use std::time::Duration;
use transport::clock::now_ns;
use transport::validate::{SeqRule, StateCheck};
use transport::{ports, RunDomain};

type Ipc = ipc::Service;

/// The check's ports on the run, and what it has seen of the driver.
pub(super) struct Bench {
    states: Subscriber<Ipc, JointState, ()>,
    pub(super) torque: Publisher<Ipc, JointTorque, ()>,
    commands: Publisher<Ipc, RunCommand, ()>,
    wake_driver: iceoryx2::port::notifier::Notifier<Ipc>,
    woken: Listener<Ipc>,
    heartbeat: Publisher<Ipc, Heartbeat, ()>,
    /// Heartbeats go out while this is set.
    pub(super) beating: bool,
    beat_seq: u64,
    pub(super) last_beat_ns: u64,
    pub(super) links: usize,
    command_seq: u64,
    /// Every state is validated as the supervisor would; the first failure is kept.
    check: StateCheck,
    first_invalid: Option<String>,
    /// The duty (0-based) during which the first invalid state came.
    invalid_in: Option<usize>,
    /// The node the ports are on, held as long as they are; and the second
    /// controller's, once the restart duty made it.
    _node: Node<Ipc>,
    pub(super) second_node: Option<Node<Ipc>>,
}

/// What the driver reported while the check answered it.
pub(super) type Seen = Vec<JointState>;

impl Bench {
    /// The check's ports on `domain`'s run, before any driver is known.
    pub(super) fn open(domain: &RunDomain) -> Result<Bench, CheckError> {
        let node = domain.node("check-driver")?;
        Ok(Bench {
            states: ports::recorder(&node, domain, service::JOINT_STATE)?,
            torque: ports::publisher(&node, domain, service::JOINT_TORQUE)?,
            commands: ports::publisher(&node, domain, service::COMMAND)?,
            wake_driver: ports::notifier(&node, domain, service::DRIVER_WAKE)?,
            woken: ports::listener(&node, domain, service::CONTROLLER_WAKE)?,
            // One publisher per run: a second supervisor (or checker) on this run is refused here.
            heartbeat: ports::publisher(&node, domain, service::HEARTBEAT)?,
            beating: true,
            beat_seq: 0,
            last_beat_ns: 0,
            links: 0,
            command_seq: 0,
            check: StateCheck::new(0, PERIOD_NS / 1e9, SeqRule::Next),
            first_invalid: None,
            invalid_in: None,
            _node: node,
            second_node: None,
        })
    }

    /// Waits up to `timeout` for the driver's ready state, and takes its arm's joints.
    pub(super) fn await_ready(&mut self, domain: &RunDomain, timeout: Duration) -> Result<(), CheckError> {
        let until = now_ns() + timeout.as_nanos() as u64;
        let ready = loop {
            if let Some(s) = self.states.receive().map_err(|e| CheckError::Ipc(format!("{e:?}")))? {
                if s.driver_status() == Some(DriverStatus::Ready) {
                    break *s;
                }
            }
            if now_ns() > until {
                return Err(CheckError::NoDriver { run: domain.run_id().to_string(), timeout });
            }
            self.pause(Duration::from_millis(1))?;
        };
        self.links = ready.links as usize;
        if !(arm_model::MIN_LINKS..=MAX_JOINTS).contains(&self.links) {
            return Err(CheckError::Links(ready.links));
        }
        self.check = StateCheck::new(self.links, PERIOD_NS / 1e9, SeqRule::Next);
        Ok(())
    }

    /// The invalid state the stack would have ended the run at, if one came, and the
    /// duty (0-based) it came in.
    pub(super) fn first_invalid(&self) -> Option<(&str, Option<usize>)> {
        self.first_invalid.as_deref().map(|why| (why, self.invalid_in))
    }

    /// Sends a heartbeat if half a period passed since the last one (and beats are on).
    fn beat(&mut self) -> Result<(), CheckError> {
        let now = now_ns();
        if self.beating && now.saturating_sub(self.last_beat_ns) >= contract::HEARTBEAT_PERIOD_NS / 2 {
            self.beat_seq += 1;
            let hb = Heartbeat { seq: self.beat_seq, issued_ns: now };
            self.heartbeat.send_copy(hb).map_err(|e| CheckError::Ipc(format!("{e:?}")))?;
            self.last_beat_ns = now;
        }
        Ok(())
    }

    /// Sleeps `d`, heartbeats going on.
    pub(super) fn pause(&mut self, d: Duration) -> Result<(), CheckError> {
        let until = now_ns() + d.as_nanos() as u64;
        loop {
            self.beat()?;
            let left = until.saturating_sub(now_ns());
            if left == 0 {
                return Ok(());
            }
            std::thread::sleep(MAX_WAIT.min(Duration::from_nanos(left)));
        }
    }

    pub(super) fn command(&mut self, c: CommandKind) -> Result<(), CheckError> {
        self.command_seq += 1;
        let terms = RunTerms { max_missed: CHECK_TOLERANCE, period_ns: CHECK_PERIOD_NS };
        let cmd = RunCommand::new(self.command_seq, now_ns(), c, Reason::None, terms);
        self.commands.send_copy(cmd).map_err(|e| CheckError::Ipc(format!("{e:?}")))?;
        let _ = self.wake_driver.notify();
        Ok(())
    }

    /// Makes sure the driver is running, not safe-stopped from an earlier duty: a start
    /// command re-arms it. Returns whether that was needed.
    pub(super) fn ensure_running(&mut self) -> Result<bool, CheckError> {
        let seen = self.run(5, |_| Some([0.0; MAX_JOINTS]))?;
        if seen.last().is_some_and(|s| s.driver_status() == Some(DriverStatus::SafeStop)) {
            self.command(CommandKind::Start)?;
            self.run(20, |_| Some([0.0; MAX_JOINTS]))?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Adds a duty's outcome, noting whether an invalid state came during it.
    pub(super) fn record(&mut self, duties: &mut Vec<Duty>, duty: Duty) {
        if self.first_invalid.is_some() && self.invalid_in.is_none() {
            self.invalid_in = Some(duties.len());
        }
        duties.push(duty);
    }

    /// For `cycles` states, answers each with `torque(state)` (none: stay silent).
    pub(super) fn run(
        &mut self,
        cycles: usize,
        mut torque: impl FnMut(&JointState) -> Option<[f64; MAX_JOINTS]>,
    ) -> Result<Seen, CheckError> {
        let mut seen = Vec::with_capacity(cycles);
        let until = now_ns() + (cycles as u64 + 500) * 2 * CHECK_PERIOD_NS;
        // After an invalid state the stack would have ended the run: nothing after it
        // is judged, and waiting for valid states would only stretch the verdict.
        while seen.len() < cycles && now_ns() < until && self.first_invalid.is_none() {
            self.beat()?;
            let _ = self.woken.timed_wait(|_| {}, MAX_WAIT);
            while let Some(s) = self.states.receive().map_err(|e| CheckError::Ipc(format!("{e:?}")))? {
                let s = *s;
                if let Err(fault) = self.check.check(&s, now_ns()) {
                    // Not answered, not counted: the supervisor would end the run here.
                    let after = self.check.last_seq().map_or("the start".to_string(), |k| format!("seq {k}"));
                    self.first_invalid.get_or_insert(format!("published {fault}, after {after}"));
                    continue;
                }
                if s.driver_status() == Some(DriverStatus::Ready)
                    || s.driver_status() == Some(DriverStatus::Stopped)
                {
                    continue;
                }
                if let Some(tau) = torque(&s) {
                    let t = JointTorque {
                        seq: s.seq,
                        received_ns: now_ns(),
                        published_ns: now_ns(),
                        tau,
                        links: self.links as u32,
                        braking: 0,
                    };
                    self.torque.send_copy(t).map_err(|e| CheckError::Ipc(format!("{e:?}")))?;
                    let _ = self.wake_driver.notify();
                }
                seen.push(s);
            }
        }
        Ok(seen)
    }
}
