//! How the plant and the controller wait for what a cycle needs (docs/architecture.md,
//! "One cycle"): the wait strategy's timing as plain functions ([`Policy`]), and the
//! two primitives every wait is made of: polling a predicate, and sleeping on an
//! iceoryx2 event with a nanosecond deadline ([`EventWait`]).
//!
//! Why `hybrid` looks the way it does (measured on this project's 2-core VM; see the
//! README's latency section): waking an idle core from an event or a timer costs tens of
//! microseconds here, so a process that only sleeps answers slowly, and one that only
//! polls burns a core and, at SCHED_FIFO, is throttled by the kernel. Each side knows
//! when its sample is due, so it sleeps on an absolute deadline until shortly before
//! then and polls a bounded window around it; after the window it falls back to the event.

use crate::args::WaitMode;
use crate::clock::{now_ns, sleep_until_ns};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{ipc, FileDescriptorBased};

/// Hybrid: the plant sleeps to this long before t_k and polls the clock for the rest,
/// so that it starts cycle k on time although its timer wakes it tens of microseconds
/// late (the empty 1 ms loop's wake lateness: p50 40-55 us, p99 about 200 us here).
pub const PLANT_EARLY_WAKE_NS: u64 = 100_000;
/// Hybrid: how long the plant polls for its torque after publishing its state before it
/// sleeps on the event. The controller is polling by then, so the answer is a compute
/// time (a few microseconds) away; the window covers a controller that was preempted.
pub const TORQUE_POLL_NS: u64 = 150_000;
/// Hybrid: the controller sleeps to this long before the next state is due (the state's
/// `due_ns` + P: one monotonic clock, no skew) and then polls for it.
pub const CONTROLLER_EARLY_WAKE_NS: u64 = 150_000;
/// Hybrid: how long after the state was due the controller goes on polling before it
/// sleeps on the event (a plant that woke late still publishes within this, mostly).
pub const STATE_POLL_AFTER_DUE_NS: u64 = 100_000;
/// Spin, realtime: the controller rests this long on the event after each answer, and
/// polls for the rest of the period. A SCHED_FIFO process that runs more than 95% of a
/// second is throttled by the kernel for the rest of it: a controller that never slept
/// was, at 0.94 s and 1.76 s into two runs, and missed 4 cycles in a row each time. A
/// tenth of the period asleep keeps it under the limit; the state is due 90% later.
pub const SPIN_REST_NS: u64 = 100_000;
/// Lockstep, hybrid: both sides poll this long for the other's sample before they sleep.
/// A lockstep cycle is a few microseconds of work; a wake-up across cores costs more.
///
/// In lockstep a poller yields its core between looks. Plant, controller and supervisor
/// share the cores (three processes on CI's two), and a poller that keeps its core while
/// the peer it waits for sits in the run queue behind it stalls both: measured with the
/// machine loaded by two compilers, `wrap` took 3.8 s polling and 0.16 s yielding. In
/// realtime each side has a core of its own at SCHED_FIFO, and a yield would only add a
/// syscall to noticing the sample.
pub const LOCKSTEP_POLL_NS: u64 = 100_000;

/// The timing of one process's waits: its strategy and whether the run is lockstep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Policy {
    pub mode: WaitMode,
    pub lockstep: bool,
}

/// How to wait for the next state (controller), or for the torque (plant).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Plan {
    /// First sleep to this time, on the event and the clock (hybrid, realtime,
    /// controller): woken early by a notification, it looks and sleeps on.
    pub sleep_until_ns: Option<u64>,
    /// Then poll until this time; after it, sleep on the event between looks.
    pub poll_until_ns: u64,
    /// Give the core away between looks while polling (lockstep).
    pub yield_cpu: bool,
}

impl Plan {
    /// Poll until `poll_until_ns`, keeping the core, then sleep on the event.
    pub fn polling(poll_until_ns: u64) -> Plan {
        Plan { sleep_until_ns: None, poll_until_ns, yield_cpu: false }
    }
}

impl Policy {
    /// When the plant starts cycle k, due at `due_ns`: sleep on the clock to the first
    /// time, then poll the clock to `due_ns`. `spin` sleeps like `hybrid` here: it polls
    /// its subscriber without sleeping, but a whole period of polling the clock would
    /// take the one core that the supervisor has on a two-core machine (both others at
    /// SCHED_FIFO), and its heartbeats would stop.
    pub fn plant_sleep_until(&self, due_ns: u64) -> u64 {
        match self.mode {
            WaitMode::Sleep => due_ns,
            WaitMode::Hybrid | WaitMode::Spin => due_ns.saturating_sub(PLANT_EARLY_WAKE_NS),
        }
    }

    /// The plant waits for its torque, having published its state at `published_ns`.
    pub fn torque(&self, published_ns: u64) -> Plan {
        let window = match (self.mode, self.lockstep) {
            (WaitMode::Sleep, _) => 0,
            (WaitMode::Hybrid, false) => TORQUE_POLL_NS,
            (WaitMode::Hybrid, true) => LOCKSTEP_POLL_NS,
            (WaitMode::Spin, _) => u64::MAX,
        };
        Plan {
            sleep_until_ns: None,
            poll_until_ns: published_ns.saturating_add(window),
            yield_cpu: self.lockstep,
        }
    }

    /// The controller waits for the next state at `now_ns`; `next_due_ns` is when it is
    /// due (the last state's `due_ns` + P; `None` before the first, in lockstep, or from
    /// a driver that does not stamp `due_ns`). A due time further away than a period is
    /// not believed: a state is untrusted input and must not put the controller to sleep.
    pub fn state(&self, now_ns: u64, next_due_ns: Option<u64>, period_ns: u64) -> Plan {
        let polling =
            |until: u64| Plan { sleep_until_ns: None, poll_until_ns: until, yield_cpu: self.lockstep };
        match (self.mode, self.lockstep, next_due_ns) {
            (WaitMode::Sleep, _, _) => polling(0),
            (WaitMode::Spin, false, Some(due)) => {
                let due = due.min(now_ns + period_ns);
                Plan {
                    sleep_until_ns: Some(
                        (now_ns + SPIN_REST_NS).min(due.saturating_sub(CONTROLLER_EARLY_WAKE_NS)),
                    ),
                    poll_until_ns: u64::MAX,
                    yield_cpu: false,
                }
            }
            (WaitMode::Spin, _, _) => polling(u64::MAX),
            (WaitMode::Hybrid, true, _) => polling(now_ns + LOCKSTEP_POLL_NS),
            (WaitMode::Hybrid, false, None) => polling(0),
            (WaitMode::Hybrid, false, Some(due)) => {
                let due = due.min(now_ns + period_ns);
                Plan {
                    sleep_until_ns: Some(due.saturating_sub(CONTROLLER_EARLY_WAKE_NS)),
                    poll_until_ns: due + STATE_POLL_AFTER_DUE_NS,
                    yield_cpu: false,
                }
            }
        }
    }
}

/// Sleeps to `sleep_to_ns` on the clock, then polls the clock to `due_ns`.
pub fn wake_at(sleep_to_ns: u64, due_ns: u64) {
    sleep_until_ns(sleep_to_ns.min(due_ns));
    while now_ns() < due_ns {
        core::hint::spin_loop();
    }
}

#[derive(Debug, thiserror::Error)]
pub enum WaitError {
    #[error("draining the wake-up listener: {0}")]
    Drain(String),
    #[error("waiting on the wake-up listener: {0}")]
    Poll(std::io::Error),
}

/// A listener's wake-ups, slept on with a nanosecond deadline.
///
/// `Listener::timed_wait` rests on a socket receive timeout, which the kernel rounds up
/// to its tick (asked for 100 us, it slept 7-8 ms here), so this sleeps in `ppoll` on the
/// listener's file descriptor. And it drains only right before it sleeps: iceoryx2's
/// `notify` sends its datagram only to a listener that has drained since the last one,
/// so while this side polls, the peer's notify is a store in shared memory, no syscall.
pub struct EventWait<'a> {
    listener: &'a Listener<ipc::Service>,
    fd: i32,
}

impl<'a> EventWait<'a> {
    pub fn new(listener: &'a Listener<ipc::Service>) -> Self {
        // Taken once: `file_descriptor()` locks the listener, and the descriptor never
        // changes while the listener lives (iceoryx2's own comment on it).
        // SAFETY: the descriptor stays owned by `listener`, which outlives `self`; it is
        // only polled, never closed or read here.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        EventWait { listener, fd }
    }

    /// Drops the notifications already queued.
    pub fn drain(&self) -> Result<(), WaitError> {
        self.listener.try_wait(|_| {}).map(|_| ()).map_err(|e| WaitError::Drain(format!("{e:?}")))
    }

    /// Sleeps until a notification is queued or until `until_ns` (monotonic), whichever
    /// is first. A signal ends the sleep early; the caller looks again either way.
    pub fn sleep_until(&self, until_ns: u64) -> Result<(), WaitError> {
        let left = until_ns.saturating_sub(now_ns());
        if left == 0 {
            return Ok(());
        }
        let timeout = libc::timespec {
            tv_sec: (left / 1_000_000_000) as libc::time_t,
            tv_nsec: (left % 1_000_000_000) as libc::c_long,
        };
        let mut pfd = libc::pollfd { fd: self.fd, events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &timeout, core::ptr::null()) };
        if rc < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() != std::io::ErrorKind::Interrupted {
                return Err(WaitError::Poll(e));
            }
        }
        Ok(())
    }

    /// Waits until `ready()` says yes or until `until_ns`; whether it did. As `plan`
    /// says: sleeps on the event to `plan.sleep_until_ns`, polls `ready` without
    /// sleeping until `plan.poll_until_ns` (yielding the core between looks if
    /// `plan.yield_cpu`), then sleeps on the event between looks.
    ///
    /// The first sleep is on the event too, not on the clock alone: on this VM a timer
    /// that wakes an idle core is now and then milliseconds late (traced: a controller's
    /// 840 us sleep ended 4.3 ms after its deadline, while the plant's state had been
    /// waiting for 4 ms), and then the peer's notification must wake it.
    pub fn wait_for<E: From<WaitError>>(
        &self,
        plan: Plan,
        until_ns: u64,
        mut ready: impl FnMut() -> Result<bool, E>,
    ) -> Result<bool, E> {
        loop {
            if ready()? {
                return Ok(true);
            }
            let now = now_ns();
            if now >= until_ns {
                return Ok(false);
            }
            let sleep_to = match plan.sleep_until_ns {
                Some(t) if now < t => t.min(until_ns),
                _ if now < plan.poll_until_ns => {
                    if plan.yield_cpu {
                        // SAFETY: plain syscall, no arguments.
                        unsafe { libc::sched_yield() };
                    } else {
                        core::hint::spin_loop();
                    }
                    continue;
                }
                _ => until_ns,
            };
            self.drain()?;
            // A sample that came between the last look and the drain lost its wake-up.
            if ready()? {
                return Ok(true);
            }
            self.sleep_until(sleep_to)?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    fn policy(mode: WaitMode, lockstep: bool) -> Policy {
        Policy { mode, lockstep }
    }

    #[test]
    fn the_plant_sleeps_to_its_deadline_early_or_not_at_all() {
        assert_eq!(policy(WaitMode::Sleep, false).plant_sleep_until(10 * P), 10 * P);
        assert_eq!(policy(WaitMode::Hybrid, false).plant_sleep_until(10 * P), 10 * P - PLANT_EARLY_WAKE_NS);
        assert_eq!(policy(WaitMode::Spin, false).plant_sleep_until(10 * P), 10 * P - PLANT_EARLY_WAKE_NS);
        assert_eq!(policy(WaitMode::Hybrid, false).plant_sleep_until(5), 0, "no underflow");
    }

    #[test]
    fn torque_windows() {
        assert_eq!(policy(WaitMode::Sleep, false).torque(7).poll_until_ns, 7, "sleep never polls");
        assert_eq!(policy(WaitMode::Sleep, true).torque(7).poll_until_ns, 7, "not even in lockstep");
        assert_eq!(policy(WaitMode::Hybrid, false).torque(7).poll_until_ns, 7 + TORQUE_POLL_NS);
        assert_eq!(policy(WaitMode::Hybrid, true).torque(7).poll_until_ns, 7 + LOCKSTEP_POLL_NS);
        assert_eq!(policy(WaitMode::Spin, false).torque(7).poll_until_ns, u64::MAX);
        assert!(policy(WaitMode::Spin, true).torque(7).yield_cpu, "lockstep pollers give way");
        assert!(!policy(WaitMode::Hybrid, false).torque(7).yield_cpu, "realtime pollers own their core");
    }

    #[test]
    fn the_hybrid_controller_sleeps_to_shortly_before_the_state_is_due() {
        let hybrid = policy(WaitMode::Hybrid, false);
        let now = 10 * P + 20_000; // just after handling state 10
        let plan = hybrid.state(now, Some(11 * P), P);
        assert_eq!(plan.sleep_until_ns, Some(11 * P - CONTROLLER_EARLY_WAKE_NS));
        assert_eq!(plan.poll_until_ns, 11 * P + STATE_POLL_AFTER_DUE_NS);
        // A state late already: no sleep worth the name, poll a little, then the event.
        let late = hybrid.state(12 * P, Some(11 * P), P);
        assert!(late.sleep_until_ns.unwrap() < 12 * P);
        assert_eq!(late.poll_until_ns, 11 * P + STATE_POLL_AFTER_DUE_NS);
        // A due time from a bad driver far in the future is capped at a period.
        let absurd = hybrid.state(now, Some(u64::MAX / 2), P);
        assert_eq!(absurd.sleep_until_ns, Some(now + P - CONTROLLER_EARLY_WAKE_NS));
        // Nothing known: the event only.
        assert_eq!(
            hybrid.state(now, None, P),
            Plan { sleep_until_ns: None, poll_until_ns: 0, yield_cpu: false }
        );
        // Lockstep: a bounded window from now.
        assert_eq!(
            policy(WaitMode::Hybrid, true).state(now, None, P),
            Plan { sleep_until_ns: None, poll_until_ns: now + LOCKSTEP_POLL_NS, yield_cpu: true }
        );
        assert_eq!(policy(WaitMode::Sleep, false).state(now, Some(11 * P), P).poll_until_ns, 0);
        let spin = policy(WaitMode::Spin, false).state(now, Some(11 * P), P);
        assert_eq!(spin.poll_until_ns, u64::MAX);
        assert_eq!(spin.sleep_until_ns, Some(now + SPIN_REST_NS), "spin rests after its answer");
        let late = policy(WaitMode::Spin, false).state(11 * P - 100_000, Some(11 * P), P);
        assert_eq!(late.sleep_until_ns, Some(11 * P - CONTROLLER_EARLY_WAKE_NS), "never into the window");
        assert_eq!(policy(WaitMode::Spin, true).state(now, None, P).sleep_until_ns, None);
    }

    #[test]
    fn wake_at_returns_at_the_due_time_not_before() {
        let due = now_ns() + 300_000;
        wake_at(due - 200_000, due);
        assert!(now_ns() >= due);
    }
}
