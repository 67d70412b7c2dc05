//! The driver's watchdog (docs/driver-guide.md, "The cycle and the watchdog"): a
//! missing or rejected torque is replaced by the last good one for up to the run's miss
//! tolerance, then the arm makes a safe stop (no drive torque, joints braked by damping)
//! that holds until the next start. In lockstep a torque that did not come at all is
//! not bridged: the arm stops at once (see [`Watchdog::in_lockstep`]).

use crate::guard::{check_torque, TorqueFault};
use arm_model::Joints;
use ipc_types::{contract, driver_fault, DriverStatus};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Watchdog<const N: usize> {
    /// Each joint's torque limit, N m.
    torque_limit: [f64; N],
    brake_damping: f64,
    last_good: Joints<N>,
    /// The run's miss tolerance: cycles a missing torque is bridged with the last good
    /// one. Each start command sets it.
    max_missed: u32,
    misses_in_row: u32,
    /// A missing torque stops the arm at once (lockstep).
    missing_stops: bool,
    safe_stop: bool,
    /// Sticky [`driver_fault`] bits.
    pub faults: u32,
    /// Cycles whose torque did not arrive in time.
    pub deadline_misses: u64,
}

/// What to apply this cycle, and the driver status that goes with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision<const N: usize> {
    pub tau: Joints<N>,
    pub status: DriverStatus,
}

/// This cycle's torque as it reached the driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Incoming<'a> {
    /// A torque for this cycle's state.
    Torque(&'a [f64]),
    /// A torque that failed validation (another arm's, a seq from the future, bad
    /// flags or stamps): it arrived, but nothing of it is applied.
    Malformed,
    /// None by the deadline.
    Missing,
}

impl<const N: usize> Watchdog<N> {
    /// One torque limit for every joint.
    pub fn new(torque_limit: f64, brake_damping: f64) -> Self {
        Watchdog::per_joint([torque_limit; N], brake_damping)
    }

    /// A torque limit per joint (a spatial arm's, from its URDF).
    pub fn per_joint(torque_limit: [f64; N], brake_damping: f64) -> Self {
        Watchdog {
            torque_limit,
            brake_damping,
            last_good: Joints::zeros(),
            max_missed: contract::DEFAULT_MAX_MISSED,
            misses_in_row: 0,
            missing_stops: false,
            safe_stop: false,
            faults: 0,
            deadline_misses: 0,
        }
    }

    /// The watchdog of a lockstep run. There the driver waits for each torque while the
    /// arm stands still (`contract::LOCKSTEP_TORQUE_TIMEOUT_NS`), so one that still has
    /// not come means a controller gone or stalled for seconds; bridging it with an old
    /// torque would make the run's rows depend on the host. A rejected torque is
    /// bridged as in every mode, so the torque guard stops a run at the same cycle in all.
    pub fn in_lockstep(self, lockstep: bool) -> Self {
        Watchdog { missing_stops: lockstep, ..self }
    }

    /// The status the driver reports before this cycle's torque is known.
    pub fn status(&self) -> DriverStatus {
        if self.safe_stop {
            DriverStatus::SafeStop
        } else if self.misses_in_row > 0 {
            DriverStatus::Holding
        } else {
            DriverStatus::Running
        }
    }

    /// The tolerance in force.
    pub fn max_missed(&self) -> u32 {
        self.max_missed
    }

    pub fn is_safe_stopped(&self) -> bool {
        self.safe_stop
    }

    /// A start command: begin, or leave a safe stop, with no torque to hold and the
    /// tolerance the command carries (capped at the contract's loosest).
    pub fn start(&mut self, max_missed: u32) {
        self.max_missed = max_missed.min(contract::MAX_MISSED_LIMIT);
        self.safe_stop = false;
        self.misses_in_row = 0;
        self.last_good = Joints::zeros();
    }

    /// A safe stop that no torque ends, only a restart: the supervisor is gone
    /// ([`driver_fault::SUPERVISOR_TIMEOUT`]) or the arm cannot be simulated
    /// ([`driver_fault::DYNAMICS`]).
    pub fn stop(&mut self, fault: u32) {
        self.safe_stop = true;
        self.faults |= fault;
    }

    /// Decides the torque for this cycle from what arrived and the joint rates.
    pub fn decide(&mut self, incoming: Incoming<'_>, qd: &Joints<N>) -> Decision<N> {
        let good = match incoming {
            Incoming::Torque(tau) if tau.len() != N => {
                self.faults |= driver_fault::TORQUE_MALFORMED;
                None
            }
            Incoming::Malformed => {
                self.faults |= driver_fault::TORQUE_MALFORMED;
                None
            }
            Incoming::Torque(tau) => match check_torque(tau, &self.torque_limit) {
                Ok(()) => Some(Joints::<N>::from_column_slice(tau)),
                Err(TorqueFault::NotFinite { .. }) => {
                    self.faults |= driver_fault::TORQUE_NOT_FINITE;
                    None
                }
                Err(TorqueFault::OverLimit { .. }) => {
                    self.faults |= driver_fault::TORQUE_OVER_LIMIT;
                    None
                }
            },
            // A safe-stopped driver expects no torque: nothing is late.
            Incoming::Missing if self.safe_stop => None,
            Incoming::Missing => {
                self.deadline_misses += 1;
                self.faults |= driver_fault::DEADLINE_MISS;
                if self.missing_stops {
                    self.stop(driver_fault::CONTROLLER_TIMEOUT);
                }
                None
            }
        };
        if self.safe_stop {
            return self.brake(qd);
        }
        match good {
            Some(tau) => {
                self.last_good = tau;
                self.misses_in_row = 0;
                Decision { tau, status: DriverStatus::Running }
            }
            None => {
                self.misses_in_row += 1;
                if self.misses_in_row <= self.max_missed {
                    Decision { tau: self.last_good, status: DriverStatus::Holding }
                } else {
                    self.safe_stop = true;
                    self.faults |= driver_fault::CONTROLLER_TIMEOUT;
                    self.brake(qd)
                }
            }
        }
    }

    fn brake(&self, qd: &Joints<N>) -> Decision<N> {
        // Damping opposes the motion; clamped so a fast arm is never pushed harder than
        // the limit allows.
        let limit = &self.torque_limit;
        Decision {
            tau: Joints::<N>::from_fn(|i, _| (-qd[i] * self.brake_damping).clamp(-limit[i], limit[i])),
            status: DriverStatus::SafeStop,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const QD: [f64; 2] = [0.5, -1.0];

    fn qd() -> Joints<2> {
        Joints::<2>::from_column_slice(&QD)
    }

    #[test]
    fn in_lockstep_a_missing_torque_stops_at_once_and_a_rejected_one_is_bridged() {
        let mut w = Watchdog::<2>::new(100.0, 10.0).in_lockstep(true);
        w.start(5);
        w.decide(Incoming::Torque(&[1.0, 2.0]), &qd());
        let d = w.decide(Incoming::Torque(&[1000.0, 2.0]), &qd());
        assert_eq!((d.tau.as_slice(), d.status), (&[1.0, 2.0][..], DriverStatus::Holding));
        let d = w.decide(Incoming::Missing, &qd());
        assert_eq!(d.status, DriverStatus::SafeStop);
        assert_eq!(w.deadline_misses, 1);
        assert_ne!(w.faults & driver_fault::CONTROLLER_TIMEOUT, 0);
    }

    #[test]
    fn holds_the_last_good_torque_then_brakes() {
        const HOLD: u32 = 5;
        let mut w = Watchdog::<2>::new(100.0, 10.0);
        w.start(HOLD);
        let d = w.decide(Incoming::Torque(&[1.0, 2.0]), &qd());
        assert_eq!((d.tau.as_slice(), d.status), (&[1.0, 2.0][..], DriverStatus::Running));
        for _ in 0..HOLD {
            let d = w.decide(Incoming::Missing, &qd());
            assert_eq!((d.tau.as_slice(), d.status), (&[1.0, 2.0][..], DriverStatus::Holding));
        }
        let d = w.decide(Incoming::Missing, &qd());
        assert_eq!(d.status, DriverStatus::SafeStop);
        assert_eq!(d.tau.as_slice(), &[-5.0, 10.0]);
        assert_eq!(w.deadline_misses, u64::from(HOLD) + 1);
        assert_ne!(w.faults & driver_fault::CONTROLLER_TIMEOUT, 0);
        // No more deadline misses while stopped: no torque is expected.
        w.decide(Incoming::Missing, &qd());
        assert_eq!(w.deadline_misses, u64::from(HOLD) + 1);
        // Latched: a good torque does not end the safe stop...
        assert_eq!(w.decide(Incoming::Torque(&[1.0, 2.0]), &qd()).status, DriverStatus::SafeStop);
        // ...a restart does.
        w.start(HOLD);
        assert_eq!(w.decide(Incoming::Torque(&[3.0, 4.0]), &qd()).tau.as_slice(), &[3.0, 4.0]);
    }

    #[test]
    fn the_tolerance_is_the_start_commands_and_never_looser_than_the_contract() {
        let mut w = Watchdog::<2>::new(100.0, 10.0);
        assert_eq!(w.max_missed(), contract::DEFAULT_MAX_MISSED);
        w.start(0);
        w.decide(Incoming::Torque(&[1.0, 2.0]), &qd());
        assert_eq!(w.decide(Incoming::Missing, &qd()).status, DriverStatus::SafeStop, "none tolerated");
        w.start(u32::MAX);
        assert_eq!(w.max_missed(), contract::MAX_MISSED_LIMIT);
    }

    #[test]
    fn nan_infinite_and_over_limit_torques_are_never_applied() {
        let mut w = Watchdog::<2>::new(100.0, 10.0);
        w.decide(Incoming::Torque(&[1.0, 2.0]), &qd());
        for bad in [[f64::NAN, 0.0], [0.0, f64::INFINITY], [100.5, 0.0]] {
            let d = w.decide(Incoming::Torque(&bad), &qd());
            assert!(d.tau.iter().all(|t| t.is_finite() && t.abs() <= 100.0));
            assert_ne!(d.tau.as_slice(), &bad[..]);
        }
        let f = w.faults;
        assert_ne!(f & driver_fault::TORQUE_NOT_FINITE, 0);
        assert_ne!(f & driver_fault::TORQUE_OVER_LIMIT, 0);
        assert_eq!(w.deadline_misses, 0, "a rejected torque arrived: it is not a deadline miss");
    }

    #[test]
    fn a_forced_stop_brakes_whatever_comes_and_names_its_cause() {
        let mut w = Watchdog::<2>::new(100.0, 10.0);
        w.decide(Incoming::Torque(&[1.0, 2.0]), &qd());
        w.stop(driver_fault::SUPERVISOR_TIMEOUT);
        let d = w.decide(Incoming::Torque(&[1.0, 2.0]), &qd());
        assert_eq!((d.status, d.tau.as_slice()), (DriverStatus::SafeStop, &[-5.0, 10.0][..]));
        assert_ne!(w.faults & driver_fault::SUPERVISOR_TIMEOUT, 0);
        // A fast arm: the brake never exceeds the torque limit.
        let fast = Joints::<2>::new(1e6, -1e6);
        assert_eq!(w.decide(Incoming::Missing, &fast).tau.as_slice(), &[-100.0, 100.0]);
    }

    #[test]
    fn a_torque_for_another_arm_is_rejected() {
        let mut w = Watchdog::<2>::new(100.0, 10.0);
        let d = w.decide(Incoming::Torque(&[1.0, 2.0, 3.0]), &qd());
        assert_eq!(d.status, DriverStatus::Holding);
        assert_ne!(w.faults & driver_fault::TORQUE_MALFORMED, 0);
        assert_eq!(w.decide(Incoming::Malformed, &qd()).status, DriverStatus::Holding);
        assert_eq!(w.deadline_misses, 0, "a malformed torque arrived: not a miss");
    }
}
