//! The simulated driver's cycle as a state machine with no port and no clock
//! (docs/architecture.md, "One cycle"; docs/driver-guide.md): the binary reads the
//! clock and the ports, hands each cycle's facts to [`Driver::begin`], publishes the
//! state it built, waits for a torque until [`Driver::torque_deadline`] and hands what
//! came to [`Driver::end`]. So every decision of the cycle (the watchdog, the safe stop,
//! the orphan rules, the state's thirteen fields) is testable without a process.

use crate::cycle::{self, Orphaned, Pacing};
use crate::watchdog::Watchdog;
use crate::{ArmDynamics, Dynamics, Simulator, SpatialDynamics};
use arm_model::scenario::Scenario;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::Joints;
use ipc_types::{contract, driver_fault, CommandKind, DriverStatus, JointState, JointTorque, RunTerms};
use transport::convert::to_wire;
use transport::validate::CheckedCommand;

/// The simulated arm of a run: its dynamics at the initial state, the watchdog's
/// limits, and whether the driver compensates gravity itself (docs/architecture.md,
/// "Spatial arms", item 5).
pub struct Arm<const N: usize, A> {
    pub sim: Simulator<N, A>,
    pub watchdog: Watchdog<N>,
    pub compensate_gravity: bool,
}

impl<const N: usize> Arm<N, ArmDynamics<N>> {
    pub fn planar(s: &Scenario) -> Self {
        Arm {
            sim: Simulator::at_rest(
                ArmDynamics::<N>::from_scenario(s),
                Joints::<N>::from_column_slice(&s.arm.theta0),
            ),
            watchdog: Watchdog::new(s.arm.torque_limit_nm, s.arm.brake_damping_nms),
            compensate_gravity: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArmError {
    #[error("arm.friction_nms has {got} values for {joints} joints")]
    Friction { got: usize, joints: usize },
    #[error("the URDF's chain does not match its joint count")]
    Chain,
}

impl<const N: usize> Arm<N, SpatialDynamics<N>> {
    pub fn spatial(s: &SpatialScenario) -> Result<Self, ArmError> {
        let got = s.arm.friction_nms.len();
        let friction: [f64; N] =
            s.arm.friction_nms.clone().try_into().map_err(|_| ArmError::Friction { got, joints: N })?;
        let dynamics =
            SpatialDynamics::<N>::from_urdf(&s.model, friction, s.gravity()).ok_or(ArmError::Chain)?;
        Ok(Arm {
            sim: Simulator::at_rest(dynamics, s.theta0::<N>()),
            watchdog: Watchdog::per_joint(s.torque_limits::<N>(), s.arm.brake_damping_nms),
            compensate_gravity: s.arm.gravity_compensation,
        })
    }
}

/// What the binary learnt at the start of cycle `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Woke {
    pub k: u64,
    pub woke_ns: u64,
    /// t_k on the monotonic clock (realtime), else 0.
    pub due_ns: u64,
    /// The newest valid command since the last cycle.
    pub command: Option<CheckedCommand>,
    /// The supervisor's process has exited.
    pub parent_gone: bool,
    /// How long the supervisor's heartbeat has been silent, if past its timeout.
    pub silent_ns: Option<u64>,
}

/// What the cycle does after [`Driver::begin`].
#[derive(Debug, Clone, PartialEq)]
pub enum Begin {
    /// Publish [`Driver::state`] and wait for its torque.
    Publish,
    /// A stop command: publish [`Driver::stopped`] and leave.
    Stop,
    /// Orphaned and at rest (or braked long enough): leave, saying why.
    Leave(String),
}

/// The simulated driver, cycle by cycle.
pub struct Driver<const N: usize, A> {
    sim: Simulator<N, A>,
    watchdog: Watchdog<N>,
    period_s: f64,
    period_ns: u64,
    compensate_gravity: bool,
    realtime: bool,
    /// The torque applied in the last cycle (the state reports it).
    applied: Joints<N>,
    overruns: u64,
    prev_rtt_ns: u64,
    prev_compute_ns: u64,
    /// Why and since which cycle nobody supervises the arm.
    orphaned: Option<(Orphaned, u64)>,
    /// The state of this cycle, as published (the binary stamps `published_ns`).
    state: JointState,
}

impl<const N: usize, A: Dynamics<N>> Driver<N, A> {
    /// A driver of `arm` that announces itself ready, with the real-time settings it
    /// was `granted` (`ipc_types::rt_granted` bits).
    pub fn new(arm: Arm<N, A>, realtime: bool, granted: u32) -> Self {
        let Arm { sim, watchdog, compensate_gravity } = arm;
        // Nothing is paced before the start command, which names the run's period.
        let terms = RunTerms { max_missed: contract::DEFAULT_MAX_MISSED, period_ns: contract::PERIOD_NS };
        let state = JointState {
            links: N as u32,
            rt_granted: granted,
            q: to_wire(&sim.q),
            status: DriverStatus::Ready.wire(),
            ..Default::default()
        };
        Driver {
            sim,
            watchdog: watchdog.in_lockstep(!realtime),
            period_s: terms.period_s(),
            period_ns: terms.period_ns,
            compensate_gravity,
            realtime,
            applied: Joints::zeros(),
            overruns: 0,
            prev_rtt_ns: 0,
            prev_compute_ns: 0,
            orphaned: None,
            state,
        }
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The arm as simulated: its state before the cycle's step.
    pub fn sim(&self) -> &Simulator<N, A> {
        &self.sim
    }

    /// The torque the watchdog let through in the last cycle (the driver's gravity
    /// compensation excluded).
    pub fn applied(&self) -> &Joints<N> {
        &self.applied
    }

    /// The watchdog: its safe stop and the faults it has seen.
    pub fn watchdog(&self) -> &Watchdog<N> {
        &self.watchdog
    }

    /// The state to publish: the ready announcement before the start, then this
    /// cycle's; mutable so the binary can stamp it (and a fault test spoil it).
    pub fn state(&mut self) -> &mut JointState {
        &mut self.state
    }

    /// The start command: the run's tolerance in force, the cycles may begin.
    /// The first start: the run's terms are the command's (docs/driver-guide.md). A
    /// restart keeps the period the run began with: one run, one period.
    pub fn start(&mut self, terms: RunTerms) {
        self.period_s = terms.period_s();
        self.period_ns = terms.period_ns;
        self.watchdog.start(terms.max_missed);
    }

    /// How the next cycle starts.
    pub fn pacing(&self) -> Pacing {
        cycle::pacing(self.realtime, self.watchdog.is_safe_stopped(), cycle::at_rest(&self.sim.qd))
    }

    /// Cycle `w.k` begins: the command taken, the supervisor's absence judged, the
    /// state at t_k built.
    pub fn begin(&mut self, w: &Woke) -> Begin {
        self.overruns += u64::from(cycle::is_overrun(self.realtime, w.woke_ns, w.due_ns, self.period_ns));
        match w.command {
            Some(c) if c.kind == CommandKind::Stop => return Begin::Stop,
            Some(c)
                if c.kind == CommandKind::Start
                    && self.watchdog.is_safe_stopped()
                    && self.orphaned.is_none() =>
            {
                self.watchdog.start(c.terms.max_missed)
            }
            _ => {}
        }
        if self.orphaned.is_none() {
            let why = if w.parent_gone {
                Some(Orphaned::ParentGone)
            } else {
                w.silent_ns.map(|ns| Orphaned::Silent { silent_ms: ns / 1_000_000 })
            };
            if let Some(why) = why {
                // Nobody will stop us, nor record what follows: brake, then leave.
                self.watchdog.stop(driver_fault::SUPERVISOR_TIMEOUT);
                self.orphaned = Some((why, w.k));
            }
        }
        if let Some((why, since)) = &self.orphaned {
            let braked_s = (w.k - since) as f64 * self.period_s;
            if cycle::orphan_may_leave(cycle::at_rest(&self.sim.qd), braked_s) {
                return Begin::Leave(format!("{why}: braked the arm to rest in {braked_s:.3} s; stopping"));
            }
        }
        let s = &mut self.state;
        s.seq = w.k;
        s.sim_time_s = w.k as f64 * self.period_s;
        s.due_ns = if self.realtime { w.due_ns } else { 0 };
        s.q = to_wire(&self.sim.q);
        s.qd = to_wire(&self.sim.qd);
        s.tau_applied = to_wire(&self.applied);
        s.prev_rtt_ns = self.prev_rtt_ns;
        s.prev_compute_ns = self.prev_compute_ns;
        s.wake_lateness_ns = if self.realtime { w.woke_ns.saturating_sub(w.due_ns) } else { 0 };
        s.deadline_misses = self.watchdog.deadline_misses;
        s.overruns = self.overruns;
        s.status = self.watchdog.status().wire();
        s.faults = self.watchdog.faults;
        Begin::Publish
    }

    /// Until when to wait for the torque of the state published this cycle.
    pub fn torque_deadline(&self, due_ns: u64) -> u64 {
        let safe_stopped = self.watchdog.is_safe_stopped();
        cycle::torque_deadline(self.realtime, safe_stopped, due_ns, self.state.published_ns, self.period_ns)
    }

    /// Cycle `k` ends with the torque that came (if any), read at `held_ns`: the
    /// watchdog decides what to apply, and the arm is stepped one period. If the arm
    /// cannot be simulated on, [`Driver::state`] is the safe stop to publish and the
    /// error says why.
    pub fn end(&mut self, k: u64, torque: Option<&JointTorque>, held_ns: u64) -> Result<(), String> {
        let decision = self.watchdog.decide(cycle::incoming::<N>(torque, k, held_ns), &self.sim.qd);
        self.prev_rtt_ns = torque.map_or(0, |_| held_ns - self.state.published_ns);
        self.prev_compute_ns = torque.map_or(0, |t| t.published_ns.saturating_sub(t.received_ns));
        self.applied = decision.tau;
        let driven = self.sim.driven(&self.applied, self.compensate_gravity);
        if let Err(fault) = self.sim.try_step(&driven, self.period_s) {
            // Say so in one more state, then leave.
            self.watchdog.stop(driver_fault::DYNAMICS);
            let s = &mut self.state;
            s.seq = k + 1;
            s.sim_time_s = (k + 1) as f64 * self.period_s;
            s.status = self.watchdog.status().wire();
            s.faults = self.watchdog.faults;
            return Err(format!("cycle {k}: the dynamics failed: {fault}"));
        }
        Ok(())
    }

    /// The last state, saying the driver has stopped.
    pub fn stopped(&mut self) -> &mut JointState {
        self.state.status = DriverStatus::Stopped.wire();
        &mut self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Reason;

    const MS: u64 = 1_000_000;
    const TERMS: RunTerms = RunTerms { max_missed: 3, period_ns: contract::PERIOD_NS };

    fn wrap(realtime: bool) -> Driver<4, ArmDynamics<4>> {
        let s = Scenario::resolve("wrap").unwrap();
        let mut d = Driver::new(Arm::<4, _>::planar(&s), realtime, 0);
        d.start(TERMS);
        d
    }

    fn woke(k: u64) -> Woke {
        Woke {
            k,
            woke_ns: 1_000 * MS + k * MS,
            due_ns: 0,
            command: None,
            parent_gone: false,
            silent_ns: None,
        }
    }

    /// A torque for cycle `k`'s state, published at `published_ns`.
    fn torque(k: u64, tau: f64, published_ns: u64) -> JointTorque {
        let mut t =
            JointTorque { seq: k, links: 4, received_ns: published_ns, published_ns, ..Default::default() };
        t.tau[..4].fill(tau);
        t
    }

    /// Publishes cycle k as the binary does, and ends it with `tau` (or none).
    fn cycle(d: &mut Driver<4, ArmDynamics<4>>, k: u64, tau: Option<f64>) -> JointState {
        assert_eq!(d.begin(&woke(k)), Begin::Publish);
        let now = 1_000 * MS + k * MS + 10_000;
        d.state().published_ns = now;
        let state = *d.state();
        let t = tau.map(|tau| torque(k, tau, now + 1_000));
        d.end(k, t.as_ref(), now + 2_000).unwrap();
        state
    }

    #[test]
    fn each_cycle_publishes_the_state_at_t_k_and_the_torque_applied_after_k_minus_1() {
        let mut d = wrap(false);
        let s0 = cycle(&mut d, 0, Some(1.0));
        assert_eq!((s0.seq, s0.sim_time_s, s0.status), (0, 0.0, DriverStatus::Running.wire()));
        assert_eq!(s0.tau_applied[..4], [0.0; 4]);
        let s1 = cycle(&mut d, 1, Some(2.0));
        assert_eq!((s1.seq, s1.sim_time_s), (1, 0.001));
        assert_eq!(s1.tau_applied[..4], [1.0; 4], "the torque applied after cycle 0");
        assert!(s1.qd[..4].iter().all(|w| *w != 0.0), "the arm moved");
        assert_eq!((s1.prev_rtt_ns, s1.due_ns, s1.wake_lateness_ns), (2_000, 0, 0), "lockstep: no due time");
    }

    #[test]
    fn the_run_s_period_is_the_start_command_s_and_a_restart_keeps_it() {
        let s = Scenario::resolve("wrap").unwrap();
        let mut d = Driver::new(Arm::<4, _>::planar(&s), true, 0);
        d.start(RunTerms { max_missed: 3, period_ns: 2 * MS });
        assert_eq!(d.period_ns(), 2 * MS);
        cycle(&mut d, 0, Some(1.0));
        assert_eq!(cycle(&mut d, 3, Some(1.0)).sim_time_s, 0.006, "k periods of the command's");
        let restart = CheckedCommand {
            seq: 2,
            kind: CommandKind::Start,
            reason: Reason::None,
            terms: RunTerms { max_missed: 3, period_ns: 5 * MS },
        };
        d.begin(&Woke { command: Some(restart), ..woke(4) });
        assert_eq!((d.period_ns(), d.state().sim_time_s), (2 * MS, 0.008), "one run, one period");
    }

    #[test]
    fn a_torque_still_missing_after_the_lockstep_wait_is_a_safe_stop_at_once() {
        let mut d = wrap(false);
        cycle(&mut d, 0, Some(1.0));
        cycle(&mut d, 1, None);
        let s = cycle(&mut d, 2, None);
        assert_eq!(s.status, DriverStatus::SafeStop.wire());
        assert_ne!(s.faults & driver_fault::CONTROLLER_TIMEOUT, 0);
        assert_eq!(s.deadline_misses, 1);
    }

    #[test]
    fn realtime_holds_a_missing_torque_up_to_the_tolerance() {
        let mut d = wrap(true);
        cycle(&mut d, 0, Some(1.0));
        let held = cycle(&mut d, 1, None);
        let s = cycle(&mut d, 2, None);
        assert_eq!((held.status, s.status), (DriverStatus::Running.wire(), DriverStatus::Holding.wire()));
        assert_eq!(s.tau_applied[..4], [1.0; 4], "the last good torque held");
        for k in 3..5 {
            cycle(&mut d, k, None);
        }
        assert_eq!(cycle(&mut d, 5, None).status, DriverStatus::SafeStop.wire(), "past 3 misses in a row");
    }

    #[test]
    fn the_guard_rejects_a_torque_over_the_limit_and_applies_none_of_it() {
        let mut d = wrap(false);
        cycle(&mut d, 0, Some(1e6));
        let s = cycle(&mut d, 1, Some(1.0));
        assert_ne!(s.faults & driver_fault::TORQUE_OVER_LIMIT, 0);
        assert_eq!(s.tau_applied[..4], [0.0; 4]);
    }

    #[test]
    fn orphaned_it_brakes_then_leaves_once_at_rest_and_a_stop_is_obeyed_at_once() {
        let mut d = wrap(false);
        for k in 0..200 {
            cycle(&mut d, k, Some(50.0));
        }
        let gone = Woke { parent_gone: true, ..woke(200) };
        assert_eq!(d.begin(&gone), Begin::Publish, "the arm still moves: brake first");
        assert_eq!(d.state().status, DriverStatus::SafeStop.wire());
        assert_ne!(d.state().faults & driver_fault::SUPERVISOR_TIMEOUT, 0);
        let left = (201..20_000).find_map(|k| {
            d.end(k - 1, None, 0).unwrap();
            match d.begin(&woke(k)) {
                Begin::Leave(why) => Some((k, why)),
                _ => None,
            }
        });
        let (k, why) = left.expect("it leaves");
        assert!(why.contains("the supervisor is gone") && why.contains("braked the arm to rest"), "{why}");
        assert!(k < 10_000, "at rest long before the longest braking time: {k}");

        let mut d = wrap(false);
        cycle(&mut d, 0, Some(1.0));
        let stop =
            CheckedCommand { seq: 1, kind: CommandKind::Stop, reason: Reason::Completed, terms: TERMS };
        assert_eq!(d.begin(&Woke { command: Some(stop), ..woke(1) }), Begin::Stop);
        assert_eq!(d.stopped().status, DriverStatus::Stopped.wire());
    }
}
