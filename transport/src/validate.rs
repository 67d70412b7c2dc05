//! Every sample from another process is untrusted input (docs/architecture.md,
//! "Faults and bad input"), whoever wrote that process: a hardware driver, a script, a
//! stale run. These checks turn a wire sample into a typed, trusted one, or into a
//! [`SampleFault`] that names the field, the value and what is wrong with it.
//!
//! The checks are plain functions of the sample and what was seen before it: no IPC,
//! no allocation, bounded work whatever the content, so they can be fuzzed and run on
//! the real-time path.

use ipc_types::{
    contract, controller_fault, driver_fault, rt_granted, CommandKind, ControllerStatus, DriverStatus,
    JointState, JointTorque, Reason, RunCommand, RunTerms, MAX_JOINTS,
};

/// What is wrong with a sample. Displayed after "<peer> published ", e.g. "driver
/// published seq 1000000002000 after 1999".
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SampleFault {
    #[error("seq {got} after {after}")]
    Seq { got: u64, after: u64 },
    #[error("{field}[{index}] = {value}, not finite")]
    NotFinite { field: &'static str, index: usize, value: f64 },
    #[error("{field}[{index}] = {value:e}, beyond any arm's (|value| <= {max:e})", max = contract::MAX_JOINT_ABS)]
    OutOfRange { field: &'static str, index: usize, value: f64 },
    #[error("{field} = {value}, not finite")]
    NotFiniteScalar { field: &'static str, value: f64 },
    #[error("links = {got} for an arm of {expected}")]
    Links { got: u32, expected: usize },
    #[error("{field} = {value}, which the contract does not define")]
    UnknownCode { field: &'static str, value: u32 },
    #[error("{field} = {got}, before the previous sample's {prev}")]
    StampBackwards { field: &'static str, got: u64, prev: u64 },
    #[error("{field} = {got}, later than now ({now})")]
    StampFromFuture { field: &'static str, got: u64, now: u64 },
    #[error("sim_time_s = {got} for seq {seq} (expected {expected})")]
    SimTime { got: f64, seq: u64, expected: f64 },
    #[error("{field} = {got} after {prev}: never back, never more than cycles")]
    Misses { field: &'static str, got: u64, prev: u64 },
    #[error("{field} = {value}, not 0 or 1")]
    Flag { field: &'static str, value: u32 },
    #[error("{field} = {value}, over the contract's {max}")]
    OverLimit { field: &'static str, value: u32, max: u32 },
    #[error("period_ns = {0}, outside the contract's [{min}, {max}]", min = contract::MIN_PERIOD_NS, max = contract::MAX_PERIOD_NS)]
    Period(u64),
}

/// A stamp may be this far ahead of the reader's clock (one clock, but the reader
/// took `now` a moment before it read the sample).
const FUTURE_SLACK_NS: u64 = 1_000_000;

fn finite(field: &'static str, v: &[f64]) -> Result<(), SampleFault> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(SampleFault::NotFinite { field, index, value: v[index] }),
        None => match v.iter().position(|x| x.abs() > contract::MAX_JOINT_ABS) {
            Some(index) => Err(SampleFault::OutOfRange { field, index, value: v[index] }),
            None => Ok(()),
        },
    }
}

fn bits(field: &'static str, value: u32, known: u32) -> Result<(), SampleFault> {
    if value & !known == 0 {
        Ok(())
    } else {
        Err(SampleFault::UnknownCode { field, value })
    }
}

fn flag(field: &'static str, value: u32) -> Result<bool, SampleFault> {
    match value {
        0 => Ok(false),
        1 => Ok(true),
        _ => Err(SampleFault::Flag { field, value }),
    }
}

fn not_from_future(field: &'static str, got: u64, now: u64) -> Result<(), SampleFault> {
    if got > now.saturating_add(FUTURE_SLACK_NS) {
        Err(SampleFault::StampFromFuture { field, got, now })
    } else {
        Ok(())
    }
}

/// How the seq of successive cycling states must advance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqRule {
    /// Exactly the next cycle: readers that see every state (the supervisor, the
    /// conformance check).
    Next,
    /// Increasing: readers that take only the newest state (the controller).
    Increasing,
}

/// The checks of a driver's `JointState` stream, for one reader.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateCheck {
    links: usize,
    period_s: f64,
    rule: SeqRule,
    /// The last valid cycling state: seq, published_ns, due_ns, deadline_misses, overruns.
    last: Option<(u64, u64, u64, u64, u64)>,
    last_published_ns: u64,
}

impl StateCheck {
    pub fn new(links: usize, period_s: f64, rule: SeqRule) -> Self {
        StateCheck { links, period_s, rule, last: None, last_published_ns: 0 }
    }

    /// The seq of the last valid cycling state.
    pub fn last_seq(&self) -> Option<u64> {
        self.last.map(|l| l.0)
    }

    /// Checks `s`, read at `now_ns`; on success remembers it and returns its status.
    /// A rejected sample changes nothing, so the next one is judged against the last
    /// good one.
    pub fn check(&mut self, s: &JointState, now_ns: u64) -> Result<DriverStatus, SampleFault> {
        let status = DriverStatus::from_wire(s.status)
            .ok_or(SampleFault::UnknownCode { field: "status", value: s.status })?;
        if s.links as usize != self.links {
            return Err(SampleFault::Links { got: s.links, expected: self.links });
        }
        bits("faults", s.faults, driver_fault::ALL)?;
        bits("rt_granted", s.rt_granted, rt_granted::ALL)?;
        let n = self.links.min(MAX_JOINTS);
        finite("q", &s.q[..n])?;
        finite("qd", &s.qd[..n])?;
        finite("tau_applied", &s.tau_applied[..n])?;
        if !s.sim_time_s.is_finite() {
            return Err(SampleFault::NotFiniteScalar { field: "sim_time_s", value: s.sim_time_s });
        }
        not_from_future("published_ns", s.published_ns, now_ns)?;
        if s.published_ns <= self.last_published_ns {
            return Err(SampleFault::StampBackwards {
                field: "published_ns",
                got: s.published_ns,
                prev: self.last_published_ns,
            });
        }
        if status.is_cycling() {
            if let Some((seq, ..)) = self.last {
                let ok = match self.rule {
                    SeqRule::Next => seq.checked_add(1) == Some(s.seq),
                    SeqRule::Increasing => s.seq > seq,
                };
                if !ok {
                    return Err(SampleFault::Seq { got: s.seq, after: seq });
                }
            }
            let expected = s.seq as f64 * self.period_s;
            // Drivers compute k * P in floating point: allow its rounding, not a skew.
            if (s.sim_time_s - expected).abs() > 1e-9 * expected.abs().max(1.0) {
                return Err(SampleFault::SimTime { got: s.sim_time_s, seq: s.seq, expected });
            }
            if let Some((seq, _, due, misses, overruns)) = self.last {
                if s.due_ns != 0 && s.due_ns < due {
                    return Err(SampleFault::StampBackwards { field: "due_ns", got: s.due_ns, prev: due });
                }
                for (field, got, prev) in
                    [("deadline_misses", s.deadline_misses, misses), ("overruns", s.overruns, overruns)]
                {
                    if got < prev || got - prev > s.seq - seq {
                        return Err(SampleFault::Misses { field, got, prev });
                    }
                }
            }
            self.last = Some((s.seq, s.published_ns, s.due_ns, s.deadline_misses, s.overruns));
        }
        self.last_published_ns = s.published_ns;
        Ok(status)
    }
}

/// A torque that passed [`check_torque`]: its joint values still go through the
/// driver's torque guard (finite, within the limit) before they are applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckedTorque {
    pub seq: u64,
    pub braking: bool,
}

/// Checks a controller's torque for an arm of `links` joints, read at `now_ns`. The
/// joint values are the torque guard's to judge (it reports NaN and over-limit torques
/// with their own fault bits); this checks the rest.
pub fn check_torque(t: &JointTorque, links: usize, now_ns: u64) -> Result<CheckedTorque, SampleFault> {
    if t.links as usize != links {
        return Err(SampleFault::Links { got: t.links, expected: links });
    }
    let braking = flag("braking", t.braking)?;
    not_from_future("published_ns", t.published_ns, now_ns)?;
    if t.received_ns > t.published_ns {
        return Err(SampleFault::StampBackwards {
            field: "published_ns",
            got: t.published_ns,
            prev: t.received_ns,
        });
    }
    Ok(CheckedTorque { seq: t.seq, braking })
}

/// A command that passed [`CommandCheck::check`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CheckedCommand {
    pub seq: u64,
    pub kind: CommandKind,
    pub reason: Reason,
    pub terms: RunTerms,
}

/// The checks of the supervisor's command stream: known codes, a tolerance and a period
/// the contract allows, seq increasing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CommandCheck {
    last_seq: u64,
}

impl CommandCheck {
    pub fn check(&mut self, c: &RunCommand) -> Result<CheckedCommand, SampleFault> {
        let kind = CommandKind::from_wire(c.command)
            .ok_or(SampleFault::UnknownCode { field: "command", value: c.command })?;
        let reason = Reason::from_wire(c.reason)
            .ok_or(SampleFault::UnknownCode { field: "reason", value: c.reason })?;
        if c.max_missed > contract::MAX_MISSED_LIMIT {
            let (value, max) = (c.max_missed, contract::MAX_MISSED_LIMIT);
            return Err(SampleFault::OverLimit { field: "max_missed", value, max });
        }
        if !(contract::MIN_PERIOD_NS..=contract::MAX_PERIOD_NS).contains(&c.period_ns) {
            return Err(SampleFault::Period(c.period_ns));
        }
        if c.seq <= self.last_seq {
            return Err(SampleFault::Seq { got: c.seq, after: self.last_seq });
        }
        self.last_seq = c.seq;
        let terms = RunTerms { max_missed: c.max_missed, period_ns: c.period_ns };
        Ok(CheckedCommand { seq: c.seq, kind, reason, terms })
    }
}

/// A controller status that passed [`StatusCheck::check`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CheckedStatus {
    pub seq: u64,
    pub active: usize,
    pub faults: u32,
    pub ready: bool,
    pub aborting: bool,
    pub rt_granted: u32,
    pub compute_ns: u64,
}

/// The checks of the controller's status stream: known bits and flags, a plausible
/// active count, seq never going back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusCheck {
    max_active: usize,
    last_seq: u64,
}

impl StatusCheck {
    /// `max_active`: the most constraints the scenario's arm and obstacles can make.
    pub fn new(max_active: usize) -> Self {
        StatusCheck { max_active, last_seq: 0 }
    }

    pub fn check(&mut self, s: &ControllerStatus) -> Result<CheckedStatus, SampleFault> {
        bits("faults", s.faults, controller_fault::ALL)?;
        bits("rt_granted", s.rt_granted, rt_granted::ALL)?;
        let ready = flag("ready", s.ready)?;
        let aborting = flag("aborting", s.aborting)?;
        if s.active as usize > self.max_active {
            return Err(SampleFault::UnknownCode { field: "active", value: s.active });
        }
        if s.seq < self.last_seq {
            return Err(SampleFault::Seq { got: s.seq, after: self.last_seq });
        }
        self.last_seq = s.seq;
        Ok(CheckedStatus {
            seq: s.seq,
            active: s.active as usize,
            faults: s.faults,
            ready,
            aborting,
            rt_granted: s.rt_granted,
            compute_ns: s.compute_ns,
        })
    }
}

/// Wire types made only of integers, floats and arrays of them: every bit pattern is a
/// valid value, so raw bytes (a fuzzer's, a foreign writer's) can be read as one.
pub trait Plain: Copy + Default + sealed::Sealed {}

mod sealed {
    pub trait Sealed {}
}

macro_rules! plain {
    ($($t:ty),*) => {$(
        impl sealed::Sealed for $t {}
        impl Plain for $t {}
    )*};
}
plain!(
    JointState,
    JointTorque,
    RunCommand,
    ControllerStatus,
    ipc_types::ObstacleSet,
    ipc_types::Heartbeat,
    ipc_types::ObstacleInput,
    ipc_types::RunSummary
);

/// `bytes` read as a `T`: as many bytes as `T` has, zeros after a short input.
pub fn from_bytes<T: Plain>(bytes: &[u8]) -> T {
    let mut value = T::default();
    let n = bytes.len().min(core::mem::size_of::<T>());
    // SAFETY: `T` is `Plain` (sealed to the repr(C) wire types, whose fields are all
    // integers and floats): any bit pattern is a valid `T`; `n` bytes fit in it.
    unsafe { core::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut value as *mut T).cast::<u8>(), n) };
    value
}

/// The bytes of a `T` as the wire carries it (the iceoryx2 payload; the Zenoh bridge's
/// messages): little-endian, in field order, no hidden padding.
pub fn as_bytes<T: Plain>(value: &T) -> &[u8] {
    // SAFETY: `T` is `Plain`: repr(C), made of integers, floats and arrays of them with
    // every gap an explicit `_pad` field (ipc-types' layout test), so each of its bytes
    // is initialised; the slice lives as long as the borrow of `value`.
    unsafe { core::slice::from_raw_parts((value as *const T).cast::<u8>(), core::mem::size_of::<T>()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: f64 = 1e-3;

    fn state(seq: u64) -> JointState {
        JointState {
            seq,
            sim_time_s: seq as f64 * P,
            published_ns: 1_000_000 + seq * 1_000_000,
            due_ns: 1_000_000 + seq * 1_000_000,
            links: 4,
            status: DriverStatus::Running.wire(),
            ..Default::default()
        }
    }

    const NOW: u64 = u64::MAX / 2;

    #[test]
    fn bytes_round_trip_exactly() {
        let s = state(7);
        let b = as_bytes(&s);
        assert_eq!(b.len(), core::mem::size_of::<JointState>());
        assert_eq!(from_bytes::<JointState>(b), s);
    }

    #[test]
    fn a_contiguous_stream_passes() {
        let mut c = StateCheck::new(4, P, SeqRule::Next);
        for k in 0..100 {
            assert_eq!(c.check(&state(k), NOW), Ok(DriverStatus::Running));
        }
        assert_eq!(c.last_seq(), Some(99));
    }

    #[test]
    fn a_jump_a_repeat_and_a_step_back_are_named() {
        let mut c = StateCheck::new(4, P, SeqRule::Next);
        for k in 0..2000 {
            c.check(&state(k), NOW).unwrap();
        }
        let mut jump = state(1_000_000_002_000);
        jump.sim_time_s = 1_000_000_002_000.0 * P;
        let e = c.check(&jump, NOW).unwrap_err();
        assert_eq!(e, SampleFault::Seq { got: 1_000_000_002_000, after: 1999 });
        assert_eq!(e.to_string(), "seq 1000000002000 after 1999");
        let mut repeat = state(1999);
        repeat.published_ns += 500_000;
        assert_eq!(c.check(&repeat, NOW), Err(SampleFault::Seq { got: 1999, after: 1999 }));
        // The rejected samples changed nothing: the next good one passes.
        assert!(c.check(&state(2000), NOW).is_ok());
    }

    #[test]
    fn the_controller_may_skip_but_never_go_back() {
        let mut c = StateCheck::new(4, P, SeqRule::Increasing);
        c.check(&state(5), NOW).unwrap();
        c.check(&state(9), NOW).unwrap();
        assert!(matches!(
            c.check(&state(7), NOW),
            Err(SampleFault::StampBackwards { .. } | SampleFault::Seq { .. })
        ));
    }

    #[test]
    fn non_finite_values_unknown_codes_and_wrong_arms_are_named() {
        let mut bad = state(0);
        bad.q[2] = f64::NAN;
        let e = StateCheck::new(4, P, SeqRule::Next).check(&bad, NOW).unwrap_err();
        assert_eq!(e.to_string(), "q[2] = NaN, not finite");
        // Beyond the arm's joints the wire holds nothing the stack reads.
        let mut huge = state(0);
        huge.qd[1] = 1e300;
        let e = StateCheck::new(4, P, SeqRule::Next).check(&huge, NOW).unwrap_err();
        assert!(matches!(e, SampleFault::OutOfRange { field: "qd", index: 1, .. }), "{e}");
        let mut spare = state(0);
        spare.qd[6] = f64::INFINITY;
        assert!(StateCheck::new(4, P, SeqRule::Next).check(&spare, NOW).is_ok());
        let mut code = state(0);
        code.status = 77;
        assert_eq!(
            StateCheck::new(4, P, SeqRule::Next).check(&code, NOW),
            Err(SampleFault::UnknownCode { field: "status", value: 77 })
        );
        let mut links = state(0);
        links.links = 3_000_000;
        assert_eq!(
            StateCheck::new(4, P, SeqRule::Next).check(&links, NOW),
            Err(SampleFault::Links { got: 3_000_000, expected: 4 })
        );
        let mut faults = state(0);
        faults.faults = 1 << 31;
        assert!(StateCheck::new(4, P, SeqRule::Next).check(&faults, NOW).is_err());
    }

    #[test]
    fn stamps_must_advance_and_not_come_from_the_future() {
        let mut c = StateCheck::new(4, P, SeqRule::Next);
        c.check(&state(0), NOW).unwrap();
        let mut back = state(1);
        back.published_ns = 10;
        assert!(matches!(
            c.check(&back, NOW),
            Err(SampleFault::StampBackwards { field: "published_ns", .. })
        ));
        let future = state(1);
        assert!(matches!(
            c.check(&future, 10),
            Err(SampleFault::StampFromFuture { field: "published_ns", .. })
        ));
        let mut skew = state(1);
        skew.sim_time_s = 5.0;
        assert!(matches!(c.check(&skew, NOW), Err(SampleFault::SimTime { .. })));
        let mut misses = state(1);
        misses.deadline_misses = 50;
        assert!(matches!(c.check(&misses, NOW), Err(SampleFault::Misses { .. })));
    }

    #[test]
    fn torques_commands_and_statuses_are_checked() {
        let t = JointTorque {
            seq: 3,
            received_ns: 5,
            published_ns: 6,
            links: 4,
            braking: 0,
            ..Default::default()
        };
        assert_eq!(check_torque(&t, 4, NOW), Ok(CheckedTorque { seq: 3, braking: false }));
        assert!(check_torque(&JointTorque { links: 9, ..t }, 4, NOW).is_err());
        assert!(check_torque(&JointTorque { braking: 2, ..t }, 4, NOW).is_err());
        assert!(check_torque(&JointTorque { received_ns: 7, ..t }, 4, NOW).is_err());

        let mut cc = CommandCheck::default();
        let terms = RunTerms { max_missed: 7, period_ns: 2_000_000 };
        let start = RunCommand::new(1, 0, CommandKind::Start, Reason::None, terms);
        assert_eq!(cc.check(&start).map(|c| (c.kind, c.terms)), Ok((CommandKind::Start, terms)));
        assert!(cc.check(&start).is_err(), "a repeated command seq");
        assert!(cc.check(&RunCommand { seq: 2, command: 42, ..start }).is_err());
        let loose = RunCommand { seq: 3, max_missed: contract::MAX_MISSED_LIMIT + 1, ..start };
        assert!(matches!(cc.check(&loose), Err(SampleFault::OverLimit { field: "max_missed", .. })));
        for period_ns in [0, contract::MIN_PERIOD_NS - 1, contract::MAX_PERIOD_NS + 1, u64::MAX] {
            let bad = RunCommand { seq: 4, period_ns, ..start };
            assert_eq!(cc.check(&bad), Err(SampleFault::Period(period_ns)), "a period of {period_ns} ns");
        }

        let mut sc = StatusCheck::new(32);
        let s = ControllerStatus { seq: 4, active: 2, ready: 1, ..Default::default() };
        assert!(sc.check(&s).is_ok());
        assert!(sc.check(&ControllerStatus { active: 1000, ..s }).is_err());
        assert!(sc.check(&ControllerStatus { aborting: 7, ..s }).is_err());
        assert!(sc.check(&ControllerStatus { seq: 3, ..s }).is_err());
    }
}
