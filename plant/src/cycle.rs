//! The plant's per-cycle decisions as plain functions: when a cycle starts, how long
//! it waits for its torque, what of an arrived torque may be applied, and when an
//! orphaned plant may leave. The binary (`src/bin/plant/`) is a thin loop over these and
//! its iceoryx2 ports.

use crate::watchdog::Incoming;
use arm_model::Joints;
use ipc_types::{contract, JointTorque};
use transport::validate::check_torque;

/// Time the plant keeps for itself at the end of a realtime cycle: integrating and
/// publishing must fit before t_(k+1).
pub const STEP_BUDGET_NS: u64 = 100_000;

/// How cycle k starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// At t_k = start + k P on the monotonic clock (realtime; no drift).
    Schedule,
    /// One period after the previous cycle started: a lockstep plant that is
    /// safe-stopped with the arm at rest idles instead of spinning.
    Idle,
    /// At once: lockstep, or braking an arm that still moves (the brake phase runs at
    /// full speed and is recorded like any other).
    AtOnce,
}

pub fn pacing(realtime: bool, safe_stopped: bool, at_rest: bool) -> Pacing {
    match (realtime, safe_stopped && at_rest) {
        (true, _) => Pacing::Schedule,
        (false, true) => Pacing::Idle,
        (false, false) => Pacing::AtOnce,
    }
}

/// A realtime cycle the plant itself started more than a period late (woke after
/// t_k + P): counted beside deadline misses, so a stalled plant never reads as none.
pub fn is_overrun(realtime: bool, woke_ns: u64, due_ns: u64, period_ns: u64) -> bool {
    realtime && woke_ns.saturating_sub(due_ns) > period_ns
}

/// Until when the plant waits for the torque of the state it published at
/// `published_ns` (cycle due at `due_ns`, realtime).
pub fn torque_deadline(
    realtime: bool,
    safe_stopped: bool,
    due_ns: u64,
    published_ns: u64,
    period_ns: u64,
) -> u64 {
    if safe_stopped {
        // Braking needs no controller: take a torque only if one is already there.
        published_ns
    } else if realtime {
        // The controller's budget runs from when it got the state: after a stall of
        // the driver itself, catching up must not turn into instant misses.
        due_ns.max(published_ns) + period_ns.saturating_sub(STEP_BUDGET_NS)
    } else {
        published_ns + contract::LOCKSTEP_TORQUE_TIMEOUT_NS
    }
}

/// What the watchdog gets of the torque that arrived for cycle `seq`, read at `now_ns`.
pub fn incoming<const N: usize>(torque: Option<&JointTorque>, seq: u64, now_ns: u64) -> Incoming<'_> {
    match torque {
        None => Incoming::Missing,
        Some(t) if t.seq != seq => Incoming::Malformed,
        Some(t) => match check_torque(t, N, now_ns) {
            Ok(_) => Incoming::Torque(&t.tau[..N]),
            Err(_) => Incoming::Malformed,
        },
    }
}

/// Every joint slower than the contract's rest threshold.
pub fn at_rest<const N: usize>(qd: &Joints<N>) -> bool {
    qd.iter().all(|w| w.abs() < contract::AT_REST_RAD_S)
}

/// Why a plant is braking with nobody supervising it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Orphaned {
    #[error("the supervisor is gone (its process exited)")]
    ParentGone,
    #[error("no heartbeat from the supervisor for {silent_ms} ms")]
    Silent { silent_ms: u64 },
}

/// An orphaned plant leaves once the arm is at rest, or once it has braked for the
/// contract's longest braking time.
pub fn orphan_may_leave(at_rest: bool, braked_s: f64) -> bool {
    at_rest || braked_s > contract::MAX_BRAKING_S
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::watchdog::Incoming;

    #[test]
    fn lockstep_brakes_at_full_speed_and_idles_at_rest() {
        assert_eq!(pacing(true, false, false), Pacing::Schedule);
        assert_eq!(pacing(true, true, true), Pacing::Schedule);
        assert_eq!(pacing(false, false, true), Pacing::AtOnce);
        assert_eq!(pacing(false, true, false), Pacing::AtOnce, "the brake phase is not slowed down");
        assert_eq!(pacing(false, true, true), Pacing::Idle);
    }

    #[test]
    fn only_a_cycle_started_more_than_a_period_late_is_an_overrun() {
        let p = 1_000_000;
        assert!(!is_overrun(true, 10 * p + p, 10 * p, p));
        assert!(is_overrun(true, 10 * p + p + 1, 10 * p, p));
        assert!(!is_overrun(false, 99 * p, 0, p), "lockstep has no schedule to be late for");
    }

    #[test]
    fn deadlines() {
        let p = 1_000_000;
        assert_eq!(torque_deadline(true, false, 10 * p, 10 * p + 5, p), 11 * p - STEP_BUDGET_NS + 5);
        assert_eq!(torque_deadline(true, true, 10 * p, 10 * p + 5, p), 10 * p + 5);
        assert_eq!(torque_deadline(false, false, 0, 7, p), 7 + contract::LOCKSTEP_TORQUE_TIMEOUT_NS);
    }

    #[test]
    fn only_a_valid_torque_for_this_cycle_reaches_the_watchdog() {
        let t = JointTorque { seq: 4, received_ns: 1, published_ns: 2, links: 3, tau: [1.0; 8], braking: 0 };
        assert_eq!(incoming::<3>(Some(&t), 4, 10), Incoming::Torque(&[1.0; 3]));
        assert_eq!(incoming::<3>(Some(&t), 3, 10), Incoming::Malformed, "a torque from the future");
        assert_eq!(incoming::<3>(Some(&JointTorque { links: 4, ..t }), 4, 10), Incoming::Malformed);
        assert_eq!(incoming::<3>(Some(&JointTorque { braking: 9, ..t }), 4, 10), Incoming::Malformed);
        assert_eq!(incoming::<3>(None, 4, 10), Incoming::Missing);
    }

    #[test]
    fn an_orphan_leaves_at_rest_or_after_the_longest_braking() {
        assert!(at_rest(&Joints::<2>::new(5e-4, -5e-4)));
        assert!(!at_rest(&Joints::<2>::new(5e-4, -2e-3)));
        assert!(!orphan_may_leave(false, 1.0));
        assert!(orphan_may_leave(true, 0.0));
        assert!(orphan_may_leave(false, contract::MAX_BRAKING_S + 0.001));
        assert_eq!(
            Orphaned::Silent { silent_ms: 101 }.to_string(),
            "no heartbeat from the supervisor for 101 ms"
        );
    }
}
