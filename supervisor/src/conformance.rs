//! `supervisor check-driver`: the duties every driver of the stack must meet
//! (docs/driver-guide.md, "Checking a driver"), each checked against the running driver
//! and reported pass or fail.
//!
//! The check plays controller and supervisor at once: it starts the driver, answers
//! its states with torques it chooses, and watches what the driver reports applying.
//! Like a supervisor it publishes a heartbeat every [`contract::HEARTBEAT_PERIOD_NS`]
//! (from inside every waiting loop), except while a duty checks what silence does.

use iceoryx2::node::{Node, NodeState};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    contract, driver_fault, service, CommandKind, DriverStatus, Heartbeat, JointState, JointTorque, Reason,
    RunCommand, RunTerms, MAX_JOINTS,
};
use std::time::Duration;
use transport::clock::now_ns;
use transport::validate::{SeqRule, StateCheck};
use transport::{ports, RunDomain};

/// The period every command of the check carries: not the default, so a driver that
/// paces by a constant of its own instead of the start command's `period_ns` is caught
/// cycling at the wrong rate.
pub const CHECK_PERIOD_NS: u64 = 2 * contract::PERIOD_NS;
const PERIOD_NS: f64 = CHECK_PERIOD_NS as f64;
/// Longest sleep of any waiting loop: with heartbeats sent once half a period has passed,
/// no gap between two exceeds [`contract::HEARTBEAT_PERIOD_NS`].
const MAX_WAIT: Duration = Duration::from_millis(2);
/// How long the heartbeat duty stays silent.
const SILENCE_NS: u64 = 300_000_000;
/// The miss tolerance every command of the check carries: not the default, so a driver
/// that ignores the start command's `max_missed` is caught holding the wrong count.
pub const CHECK_TOLERANCE: u32 = 7;
/// What the heartbeat duty allows past [`contract::HEARTBEAT_TIMEOUT_NS`]: a few cycles.
const STOP_SLACK_NS: u64 = 10 * CHECK_PERIOD_NS;

/// One duty and how the driver did.
#[derive(Debug, Clone, PartialEq)]
pub struct Duty {
    pub name: &'static str,
    /// Pass with what was seen, or fail with why.
    pub outcome: Result<String, String>,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    #[error(transparent)]
    Domain(#[from] transport::domain::DomainError),
    #[error(transparent)]
    Port(#[from] transport::ports::PortError),
    #[error("no driver published a ready state on run {run} within {timeout:?}")]
    NoDriver { run: String, timeout: Duration },
    #[error("iceoryx2: {0}")]
    Ipc(String),
    #[error("the driver announced an arm of {0} joints; the stack drives {min} to {MAX_JOINTS}", min = arm_model::MIN_LINKS)]
    Links(u32),
}

type Ipc = ipc::Service;

struct Bench {
    states: Subscriber<Ipc, JointState, ()>,
    torque: Publisher<Ipc, JointTorque, ()>,
    commands: Publisher<Ipc, RunCommand, ()>,
    wake_driver: iceoryx2::port::notifier::Notifier<Ipc>,
    woken: Listener<Ipc>,
    heartbeat: Publisher<Ipc, Heartbeat, ()>,
    /// Heartbeats go out while this is set.
    beating: bool,
    beat_seq: u64,
    last_beat_ns: u64,
    links: usize,
    command_seq: u64,
    /// Every state is validated as the supervisor would; the first failure is kept.
    check: StateCheck,
    first_invalid: Option<String>,
    /// The duty (0-based) during which the first invalid state came.
    invalid_in: Option<usize>,
}

/// What the driver reported while the check answered it.
type Seen = Vec<JointState>;

impl Bench {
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
    fn pause(&mut self, d: Duration) -> Result<(), CheckError> {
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

    fn command(&mut self, c: CommandKind) -> Result<(), CheckError> {
        self.command_seq += 1;
        let terms = RunTerms { max_missed: CHECK_TOLERANCE, period_ns: CHECK_PERIOD_NS };
        let cmd = RunCommand::new(self.command_seq, now_ns(), c, Reason::None, terms);
        self.commands.send_copy(cmd).map_err(|e| CheckError::Ipc(format!("{e:?}")))?;
        let _ = self.wake_driver.notify();
        Ok(())
    }

    /// Makes sure the driver is running, not safe-stopped from an earlier duty: a start
    /// command re-arms it. Returns whether that was needed.
    fn ensure_running(&mut self) -> Result<bool, CheckError> {
        let seen = self.run(5, |_| Some([0.0; MAX_JOINTS]))?;
        if seen.last().is_some_and(|s| s.driver_status() == Some(DriverStatus::SafeStop)) {
            self.command(CommandKind::Start)?;
            self.run(20, |_| Some([0.0; MAX_JOINTS]))?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Adds a duty's outcome, noting whether an invalid state came during it.
    fn record(&mut self, duties: &mut Vec<Duty>, duty: Duty) {
        if self.first_invalid.is_some() && self.invalid_in.is_none() {
            self.invalid_in = Some(duties.len());
        }
        duties.push(duty);
    }

    /// For `cycles` states, answers each with `torque(state)` (none: stay silent).
    fn run(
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

fn torque_on_joint_1(value: f64) -> [f64; MAX_JOINTS] {
    let mut t = [0.0; MAX_JOINTS];
    t[0] = value;
    t
}

fn pass(detail: String) -> Result<String, String> {
    Ok(detail)
}

/// Checks the driver on `domain`; `timeout` bounds the wait for it to be ready.
pub fn check(domain: &RunDomain, timeout: Duration) -> Result<Vec<Duty>, CheckError> {
    let node = domain.node("check-driver")?;
    let mut b = Bench {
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
    };
    let until = now_ns() + timeout.as_nanos() as u64;
    let ready = loop {
        if let Some(s) = b.states.receive().map_err(|e| CheckError::Ipc(format!("{e:?}")))? {
            if s.driver_status() == Some(DriverStatus::Ready) {
                break *s;
            }
        }
        if now_ns() > until {
            return Err(CheckError::NoDriver { run: domain.run_id().to_string(), timeout });
        }
        b.pause(Duration::from_millis(1))?;
    };
    b.links = ready.links as usize;
    if !(arm_model::MIN_LINKS..=MAX_JOINTS).contains(&b.links) {
        return Err(CheckError::Links(ready.links));
    }
    b.check = StateCheck::new(b.links, PERIOD_NS / 1e9, SeqRule::Next);
    let mut duties = Vec::new();
    b.command(CommandKind::Start)?;

    // 1. Cycle: increasing seq, increasing stamps, one period of the start command apart.
    let seen = b.run(400, |_| Some([0.0; MAX_JOINTS]))?;
    b.record(
        &mut duties,
        Duty {
            name: "publishes valid states at the cycle, seq increasing, stamps monotonic",
            outcome: cycle_duty(&seen),
        },
    );

    // 2. Response: a torque on joint 1 makes it turn that way.
    let rearmed = b.ensure_running()?;
    let push = 50.0;
    let seen = b.run(300, |_| Some(torque_on_joint_1(push)))?;
    let outcome = match (seen.first(), seen.last()) {
        (Some(a), Some(z)) if seen.len() >= 250 => {
            let applied = seen.iter().skip(2).filter(|s| s.tau_applied[0] == push).count();
            let dw = z.qd[0] - a.qd[0];
            if applied < seen.len() - 5 {
                Err(format!("reported applying {push} N m in only {applied} of {} cycles", seen.len()))
            } else if dw <= 0.01 {
                Err(format!("joint 1 rate changed by {dw:.4} rad/s under {push} N m"))
            } else {
                pass(format!("joint 1 rate rose by {dw:.3} rad/s under {push} N m{}", restarted(rearmed)))
            }
        }
        _ => Err(format!("only {} states in 300 cycles", seen.len())),
    };
    b.record(&mut duties, Duty { name: "the state responds to applied torque", outcome });
    // Slow the arm down again.
    b.run(400, |s| Some(core::array::from_fn(|i| -100.0 * s.qd[i])))?;

    // 3. Watchdog: hold the last torque for the tolerance the start command gave, then
    // a safe stop.
    b.ensure_running()?;
    let last = 5.0;
    b.run(20, |_| Some(torque_on_joint_1(last)))?;
    let seen = b.run(CHECK_TOLERANCE as usize + 40, |_| None)?;
    let held = seen
        .iter()
        .filter(|s| s.driver_status() == Some(DriverStatus::Holding) && s.tau_applied[0] == last)
        .count();
    let stop_at = seen.iter().position(|s| s.driver_status() == Some(DriverStatus::SafeStop));
    let outcome = match stop_at {
        None => Err(format!("no safe stop within {} cycles without torque", seen.len())),
        Some(_) if held == 0 => Err("went to a safe stop without holding the last torque".into()),
        Some(_) if held != CHECK_TOLERANCE as usize => Err(format!(
            "held the last torque {held} cycles; the start command's tolerance (max_missed) was {CHECK_TOLERANCE}"
        )),
        Some(k) if seen[k..].iter().skip(1).any(|s| s.tau_applied[0] == last) => {
            Err("still applies the last torque after its safe stop".into())
        }
        Some(k) if seen[k].faults & driver_fault::CONTROLLER_TIMEOUT == 0 => {
            Err("safe stop without the CONTROLLER_TIMEOUT fault bit".into())
        }
        Some(k) => pass(format!(
            "held {held} cycles (the start command's tolerance), safe stop {k} cycles after the torques stopped"
        )),
    };
    b.record(&mut duties, Duty { name: "holds, then safe-stops, when torques stop", outcome });

    // 4. A new controller (new node, new publisher) and a start command: it runs again.
    let second = domain.node("check-driver-controller-2")?;
    b.torque = ports::publisher(&second, domain, service::JOINT_TORQUE)?;
    b.command(CommandKind::Start)?;
    let fresh = 3.0;
    let seen = b.run(100, |_| Some(torque_on_joint_1(fresh)))?;
    let resumed = seen
        .iter()
        .filter(|s| s.driver_status() == Some(DriverStatus::Running) && s.tau_applied[0] == fresh)
        .count();
    let outcome = if resumed >= 50 {
        pass(format!(
            "running again, applying the new controller's torque in {resumed} of {} cycles",
            seen.len()
        ))
    } else {
        Err(format!("applied the new controller's torque in only {resumed} of {} cycles", seen.len()))
    };
    b.record(&mut duties, Duty { name: "survives a controller restart", outcome });

    // 5. Bad torques, one at a time between good ones (within the hold time).
    let rearmed = b.ensure_running()?;
    let bad = [f64::NAN, f64::INFINITY, 1e9, f64::NEG_INFINITY, -1e9];
    let mut k = 0usize;
    let seen = b.run(100, |s| {
        k += 1;
        Some(torque_on_joint_1(if s.seq % 2 == 0 { 1.0 } else { bad[k % bad.len()] }))
    })?;
    let leaked = seen
        .iter()
        .flat_map(|s| s.tau_applied[..b.links].iter())
        .filter(|t| !t.is_finite() || t.abs() >= 1e9)
        .count();
    let faults = seen.last().map_or(0, |s| s.faults);
    let outcome = if leaked > 0 {
        Err(format!("applied {leaked} NaN, infinite or over-limit torques"))
    } else if faults & driver_fault::TORQUE_NOT_FINITE == 0 || faults & driver_fault::TORQUE_OVER_LIMIT == 0 {
        Err(format!("rejected them but did not report it (faults = {faults:#x})"))
    } else {
        pass(format!("none of {} bad torques applied; faults reported{}", seen.len() / 2, restarted(rearmed)))
    };
    b.record(&mut duties, Duty { name: "rejects NaN and over-limit torques", outcome });

    // 6. Heartbeat: torques keep coming but heartbeats stop. The driver must make a safe
    // stop with SUPERVISOR_TIMEOUT within the timeout and a few cycles, and hold it, even
    // after heartbeats resume, until a start command.
    let rearmed = b.ensure_running()?;
    let push = 2.0;
    let before = b.run(50, |_| Some(torque_on_joint_1(push)))?;
    b.beating = false;
    let last_beat = b.last_beat_ns;
    let mut during = Seen::new();
    while now_ns() < last_beat + SILENCE_NS && b.first_invalid.is_none() {
        during.extend(b.run(10, |_| Some(torque_on_joint_1(push)))?);
    }
    b.beating = true;
    let after = b.run(50, |_| Some(torque_on_joint_1(push)))?;
    b.command(CommandKind::Start)?;
    let resumed = b.run(100, |_| Some(torque_on_joint_1(push)))?;
    let outcome =
        heartbeat_duty(&before, &during, &after, &resumed, last_beat, push).map(|d| d + restarted(rearmed));
    b.record(&mut duties, Duty { name: "safe-stops when the supervisor's heartbeat stops", outcome });

    // 7. Stop: the driver leaves, its node with it.
    b.command(CommandKind::Stop)?;
    let until = now_ns() + 3_000_000_000;
    let mut others = usize::MAX;
    while now_ns() < until {
        // Ours: the checker and its second controller.
        others = alive_nodes(domain).saturating_sub(2);
        if others == 0 {
            break;
        }
        b.pause(Duration::from_millis(20))?;
    }
    let outcome = if others == 0 {
        pass("its node is gone".into())
    } else {
        Err(format!("{others} driver node(s) still alive 3 s after the stop command"))
    };
    b.record(&mut duties, Duty { name: "shuts down on the stop command", outcome });

    // Throughout: every state passes the stack's validation (transport::validate). The
    // duties after the one that met an invalid state had no states to judge.
    if let Some(why) = b.first_invalid {
        let unjudged = b.invalid_in.map_or(duties.len(), |d| d + 1);
        let last = duties.len().saturating_sub(1);
        for duty in duties.iter_mut().take(last).skip(unjudged) {
            duty.outcome = Err("not checked: the stack ends a run at its first invalid state (above)".into());
        }
        if let Some(cycle) = duties.first_mut() {
            cycle.outcome = Err(format!("a state the stack would reject: {why}"));
        }
    }
    Ok(duties)
}

/// The heartbeat duty: `before` with heartbeats, `during` the silence after the one sent
/// at `last_beat`, `after` heartbeats resumed, `resumed` after a start command; the
/// checker answered every state with `push` on joint 1.
fn heartbeat_duty(
    before: &Seen,
    during: &Seen,
    after: &Seen,
    resumed: &Seen,
    last_beat: u64,
    push: f64,
) -> Result<String, String> {
    let timed_out = |s: &JointState| s.faults & driver_fault::SUPERVISOR_TIMEOUT != 0;
    let stopped = |s: &JointState| s.driver_status() == Some(DriverStatus::SafeStop);
    if let Some(s) = before.iter().find(|s| timed_out(s)) {
        return Err(format!("SUPERVISOR_TIMEOUT set at seq {} while heartbeats were coming", s.seq));
    }
    let Some(k) = during.iter().position(|s| stopped(s) && timed_out(s)) else {
        return Err(format!(
            "no safe stop with SUPERVISOR_TIMEOUT in {} ms without heartbeats ({} states)",
            SILENCE_NS / 1_000_000,
            during.len()
        ));
    };
    let after_ms = during[k].published_ns.saturating_sub(last_beat) as f64 / 1e6;
    let allowed = contract::HEARTBEAT_TIMEOUT_NS + STOP_SLACK_NS;
    if during[k].published_ns.saturating_sub(last_beat) > allowed {
        return Err(format!(
            "safe stop {after_ms:.1} ms after the last heartbeat; the contract allows {} ms and a few cycles",
            contract::HEARTBEAT_TIMEOUT_NS / 1_000_000
        ));
    }
    // The stop's own state still reports the torque of the cycle before it.
    let held: Vec<&JointState> = during[k..].iter().chain(after).collect();
    if let Some(s) = held.iter().find(|s| !stopped(s)) {
        return Err(format!("left its safe stop at seq {} without a start command", s.seq));
    }
    if let Some(s) = held.iter().skip(1).find(|s| s.tau_applied[0] == push) {
        return Err(format!("applied the checker's torque at seq {} while safe-stopped", s.seq));
    }
    if after.len() < 25 {
        return Err(format!(
            "did not hold its safe stop: {} states in the 50 cycles after heartbeats resumed",
            after.len()
        ));
    }
    let rearmed = resumed.iter().filter(|s| s.driver_status() == Some(DriverStatus::Running)).count();
    pass(format!(
        "safe stop {after_ms:.1} ms after the last heartbeat, held {} cycles, {} of them after heartbeats \
         resumed; {}",
        held.len(),
        after.len(),
        if rearmed > 0 {
            format!("running again after a start command in {rearmed} of {} cycles", resumed.len())
        } else {
            "not re-armed by the start command after heartbeats resumed".to_string()
        }
    ))
}

fn restarted(rearmed: bool) -> &'static str {
    if rearmed {
        " (after a start command: an earlier duty left it safe-stopped)"
    } else {
        ""
    }
}

fn cycle_duty(seen: &Seen) -> Result<String, String> {
    if seen.len() < 300 {
        return Err(format!("only {} states", seen.len()));
    }
    if let Some(w) = seen.windows(2).find(|w| w[1].seq != w[0].seq + 1) {
        return Err(format!("seq went from {} to {}", w[0].seq, w[1].seq));
    }
    if let Some(w) = seen.windows(2).find(|w| w[1].published_ns <= w[0].published_ns) {
        return Err(format!("stamp of seq {} is not after seq {}", w[1].seq, w[0].seq));
    }
    let mut gaps: Vec<f64> =
        seen.windows(2).map(|w| (w[1].published_ns - w[0].published_ns) as f64).collect();
    gaps.sort_by(f64::total_cmp);
    let median = gaps[gaps.len() / 2];
    let span = (seen[seen.len() - 1].published_ns - seen[0].published_ns) as f64 / (seen.len() - 1) as f64;
    if (median - PERIOD_NS).abs() > 0.1 * PERIOD_NS || (span - PERIOD_NS).abs() > 0.05 * PERIOD_NS {
        return Err(format!(
            "cycle median {:.3} ms, mean {:.3} ms; the start command's period_ns says {} ms",
            median / 1e6,
            span / 1e6,
            PERIOD_NS / 1e6
        ));
    }
    let late = seen.iter().filter(|s| s.driver_status() != Some(DriverStatus::Running)).count();
    pass(format!(
        "{} states, seq contiguous, median cycle {:.3} ms, mean {:.4} ms, {late} holding (the checker's answers came late)",
        seen.len(),
        median / 1e6,
        span / 1e6
    ))
}

fn alive_nodes(domain: &RunDomain) -> usize {
    let mut alive = 0;
    let _ = Node::<Ipc>::list(domain.config(), |s| {
        if let NodeState::Alive(_) = s {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    alive
}
