//! The heartbeat rule of the driver contract (docs/driver-guide.md,
//! "The cycle and the watchdog"), for the processes that listen: the supervisor
//! publishes a [`Heartbeat`] every [`contract::HEARTBEAT_PERIOD_NS`]; a listener that
//! hears none for the run's timeout ([`contract::heartbeat_timeout_ns`]: 100 ms in
//! realtime, 2 s in lockstep) treats the supervisor as gone or hung.

use ipc_types::{contract, Heartbeat};

/// When the supervisor was last heard. Plain data: fed heartbeats and clock readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeartbeatWatch {
    /// When the rule started to apply, or the last heartbeat came (monotonic ns).
    last_ns: Option<u64>,
    last_seq: Option<u64>,
    timeout_ns: u64,
}

impl HeartbeatWatch {
    /// The rule of a run in lockstep or in realtime.
    pub fn new(lockstep: bool) -> Self {
        HeartbeatWatch { last_ns: None, last_seq: None, timeout_ns: contract::heartbeat_timeout_ns(lockstep) }
    }

    /// The rule applies from `now_ns` on (the start of the run): silence is counted
    /// from here even if no heartbeat ever comes. Only the first call counts: the
    /// controller arms on every state it takes, and a state is no heartbeat.
    pub fn arm(&mut self, now_ns: u64) {
        self.last_ns.get_or_insert(now_ns);
    }

    /// A heartbeat read at `now_ns`. One that does not advance (a stale or repeated
    /// sample) is not a sign of life.
    pub fn heard(&mut self, hb: &Heartbeat, now_ns: u64) {
        if self.last_seq.is_none_or(|s| hb.seq > s) {
            self.last_seq = Some(hb.seq);
            self.last_ns = Some(now_ns);
        }
    }

    /// How long the supervisor has been silent at `now_ns`; `None` before [`Self::arm`].
    pub fn silent_ns(&self, now_ns: u64) -> Option<u64> {
        self.last_ns.map(|t| now_ns.saturating_sub(t))
    }

    /// Silent for longer than the contract allows in this run's mode.
    pub fn timed_out(&self, now_ns: u64) -> bool {
        self.silent_ns(now_ns).is_some_and(|s| s > self.timeout_ns)
    }
}

/// How often a spawned process asks whether its parent (the supervisor) still lives.
/// `getppid` is a syscall, and in lockstep a cycle is a few microseconds: asking every
/// cycle would cost more than the answer is worth; the heartbeat rule backs this up.
pub const PARENT_CHECK_NS: u64 = 10_000_000;

/// Whether the process that started this one has exited (this one was re-parented).
#[derive(Debug, Clone, Copy)]
pub struct ParentWatch {
    parent: u32,
    next_check_ns: u64,
    gone: bool,
}

impl ParentWatch {
    /// Watches the current parent.
    pub fn of_this_process() -> Self {
        ParentWatch { parent: std::os::unix::process::parent_id(), next_check_ns: 0, gone: false }
    }

    /// Whether the parent is gone, asked of the kernel at most every [`PARENT_CHECK_NS`].
    pub fn gone(&mut self, now_ns: u64) -> bool {
        if !self.gone && now_ns >= self.next_check_ns {
            self.next_check_ns = now_ns.saturating_add(PARENT_CHECK_NS);
            self.gone = std::os::unix::process::parent_id() != self.parent;
        }
        self.gone
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_living_parent_is_not_gone_and_is_asked_for_at_most_every_check_period() {
        let mut w = ParentWatch::of_this_process();
        assert!(!w.gone(0));
        assert_eq!(w.next_check_ns, PARENT_CHECK_NS);
        w.parent = u32::MAX; // as if re-parented: seen only at the next check
        assert!(!w.gone(PARENT_CHECK_NS - 1));
        assert!(w.gone(PARENT_CHECK_NS));
        assert!(w.gone(0), "once gone, always gone");
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn silence_counts_from_arming_and_from_each_new_heartbeat() {
        let mut w = HeartbeatWatch::new(false);
        assert!(!w.timed_out(u64::MAX), "not armed: no rule yet");
        w.arm(1000 * MS);
        assert!(!w.timed_out(1100 * MS));
        w.arm(1050 * MS);
        assert!(w.timed_out(1101 * MS), "arming again is no sign of life");
        w.heard(&Heartbeat { seq: 1, issued_ns: 0 }, 1090 * MS);
        assert!(!w.timed_out(1190 * MS));
        // A repeated heartbeat is no sign of life.
        w.heard(&Heartbeat { seq: 1, issued_ns: 0 }, 1180 * MS);
        assert!(w.timed_out(1191 * MS));
        assert_eq!(w.silent_ns(1191 * MS), Some(101 * MS));
    }

    #[test]
    fn lockstep_waits_for_the_supervisor_as_long_as_for_a_peer_without_progress() {
        let mut w = HeartbeatWatch::new(true);
        w.arm(0);
        assert!(!w.timed_out(contract::NO_PROGRESS_NS));
        assert!(w.timed_out(contract::NO_PROGRESS_NS + 1));
    }
}
