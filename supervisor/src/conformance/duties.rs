//! The duties, one function each, in the order the check runs them: each drives the
//! bench and says pass (with what it saw) or fail (with why).

use super::bench::{Bench, Seen};
use super::{CheckError, CHECK_TOLERANCE, PERIOD_NS, SILENCE_NS, STOP_SLACK_NS};
use iceoryx2::node::{Node, NodeState};
use iceoryx2::prelude::*;
use ipc_types::{contract, driver_fault, service, CommandKind, DriverStatus, JointState, MAX_JOINTS};
use std::time::Duration;
use transport::clock::now_ns;
use transport::{ports, RunDomain};

/// Pass with what was seen, or fail with why.
pub(super) type Outcome = Result<String, String>;

/// A duty: it runs the bench on the driver of `domain`'s run and judges what it saw.
pub(super) type DutyFn = fn(&mut Bench, &RunDomain) -> Result<Outcome, CheckError>;

/// Every duty, named as the report says it, in order.
pub(super) const DUTIES: [(&str, DutyFn); 7] = [
    ("publishes valid states at the cycle, seq increasing, stamps monotonic", cycle),
    ("the state responds to applied torque", response),
    ("holds, then safe-stops, when torques stop", watchdog),
    ("survives a controller restart", restart),
    ("rejects NaN and over-limit torques", bad_torques),
    ("safe-stops when the supervisor's heartbeat stops", heartbeat),
    ("shuts down on the stop command", shutdown),
];

/// Duty 1. Cycle: increasing seq, increasing stamps, one period of the start command apart.
fn cycle(b: &mut Bench, _: &RunDomain) -> Result<Outcome, CheckError> {
    let seen = b.run(400, |_| Some([0.0; MAX_JOINTS]))?;
    Ok(cycle_duty(&seen))
}

/// Duty 2. Response: a torque on joint 1 makes it turn that way.
fn response(b: &mut Bench, _: &RunDomain) -> Result<Outcome, CheckError> {
    let rearmed = b.ensure_running()?;
    let push = 50.0;
    let seen = b.run(300, |_| Some(torque_on_joint_1(push)))?;
    Ok(match (seen.first(), seen.last()) {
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
    })
}

/// Duty 3. Watchdog: hold the last torque for the tolerance the start command gave, then a
/// safe stop.
fn watchdog(b: &mut Bench, _: &RunDomain) -> Result<Outcome, CheckError> {
    // Slow the arm down after the response duty.
    b.run(400, |s| Some(core::array::from_fn(|i| -100.0 * s.qd[i])))?;
    b.ensure_running()?;
    let last = 5.0;
    b.run(20, |_| Some(torque_on_joint_1(last)))?;
    let seen = b.run(CHECK_TOLERANCE as usize + 40, |_| None)?;
    let held = seen
        .iter()
        .filter(|s| s.driver_status() == Some(DriverStatus::Holding) && s.tau_applied[0] == last)
        .count();
    let stop_at = seen.iter().position(|s| s.driver_status() == Some(DriverStatus::SafeStop));
    Ok(match stop_at {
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
    })
}

/// Duty 4. A new controller (new node, new publisher) and a start command: it runs again.
fn restart(b: &mut Bench, domain: &RunDomain) -> Result<Outcome, CheckError> {
    let second = domain.node("check-driver-controller-2")?;
    b.torque = ports::publisher(&second, domain, service::JOINT_TORQUE)?;
    b.second_node = Some(second);
    b.command(CommandKind::Start)?;
    let fresh = 3.0;
    let seen = b.run(100, |_| Some(torque_on_joint_1(fresh)))?;
    let resumed = seen
        .iter()
        .filter(|s| s.driver_status() == Some(DriverStatus::Running) && s.tau_applied[0] == fresh)
        .count();
    Ok(if resumed >= 50 {
        pass(format!(
            "running again, applying the new controller's torque in {resumed} of {} cycles",
            seen.len()
        ))
    } else {
        Err(format!("applied the new controller's torque in only {resumed} of {} cycles", seen.len()))
    })
}

/// Duty 5. Bad torques, one at a time between good ones (within the hold time).
fn bad_torques(b: &mut Bench, _: &RunDomain) -> Result<Outcome, CheckError> {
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
    Ok(if leaked > 0 {
        Err(format!("applied {leaked} NaN, infinite or over-limit torques"))
    } else if faults & driver_fault::TORQUE_NOT_FINITE == 0 || faults & driver_fault::TORQUE_OVER_LIMIT == 0 {
        Err(format!("rejected them but did not report it (faults = {faults:#x})"))
    } else {
        pass(format!("none of {} bad torques applied; faults reported{}", seen.len() / 2, restarted(rearmed)))
    })
}

/// Duty 6. Heartbeat: torques keep coming but heartbeats stop. The driver must make a safe
/// stop with SUPERVISOR_TIMEOUT within the timeout and a few cycles, and hold it, even
/// after heartbeats resume, until a start command.
fn heartbeat(b: &mut Bench, _: &RunDomain) -> Result<Outcome, CheckError> {
    let rearmed = b.ensure_running()?;
    let push = 2.0;
    let before = b.run(50, |_| Some(torque_on_joint_1(push)))?;
    b.beating = false;
    let last_beat = b.last_beat_ns;
    let mut during = Seen::new();
    while now_ns() < last_beat + SILENCE_NS && b.first_invalid().is_none() {
        during.extend(b.run(10, |_| Some(torque_on_joint_1(push)))?);
    }
    b.beating = true;
    let after = b.run(50, |_| Some(torque_on_joint_1(push)))?;
    b.command(CommandKind::Start)?;
    let resumed = b.run(100, |_| Some(torque_on_joint_1(push)))?;
    Ok(heartbeat_duty(&before, &during, &after, &resumed, last_beat, push).map(|d| d + restarted(rearmed)))
}

/// Duty 7. Stop: the driver leaves, its node with it.
fn shutdown(b: &mut Bench, domain: &RunDomain) -> Result<Outcome, CheckError> {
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
    Ok(if others == 0 {
        pass("its node is gone".into())
    } else {
        Err(format!("{others} driver node(s) still alive 3 s after the stop command"))
    })
}

fn torque_on_joint_1(value: f64) -> [f64; MAX_JOINTS] {
    let mut t = [0.0; MAX_JOINTS];
    t[0] = value;
    t
}

fn pass(detail: String) -> Outcome {
    Ok(detail)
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
) -> Outcome {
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

fn cycle_duty(seen: &Seen) -> Outcome {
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
    let _ = Node::<ipc::Service>::list(domain.config(), |s| {
        if let NodeState::Alive(_) = s {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    alive
}
