//! The controller's cycle with no port and no clock: [`decide`] (given what it knows of
//! the state it took: control, brake, or wait) and [`Controlling`], the state machine
//! around it (the commands, the obstacle sets and the states it takes, the torque it
//! answers with, its status). The binary (`src/bin/controller/`) is a thin loop over this and
//! its iceoryx2 ports.

use crate::configuration::{braking_torque, ConfigurationController};
use crate::obstacle_feed::{ObstacleFeed, ObstacleList};
use arm_model::links::Kinematics;
use arm_model::Joints;
use ipc_types::{controller_fault, CommandKind, ControllerStatus, JointState, JointTorque, ObstacleSet};
use transport::convert::{joints, set_from_wire, to_wire};
use transport::inject::Fault;
use transport::validate::SampleFault;

/// In realtime, a state older than this many periods when taken is stale.
pub const STALE_PERIODS: u64 = 2;

/// What the controller does with the state it took.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Run the control law and publish its torque.
    Control,
    /// Publish a braking torque, and report these [`controller_fault`] bits.
    Brake { faults: u32 },
    /// Lockstep only: the obstacle set for this cycle has not come yet (controlling or
    /// braking: the sets pace the run).
    Wait,
}

/// What the controller knows when it decides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Situation {
    /// The state's validation failure, if it failed.
    pub invalid: Option<SampleFault>,
    /// An abort command was taken.
    pub aborting: bool,
    /// Realtime: the state was older than [`STALE_PERIODS`] when taken.
    pub stale: bool,
    /// The obstacle set this cycle needs is here.
    pub obstacles_ready: bool,
    pub lockstep: bool,
}

pub fn decide(s: &Situation) -> Action {
    if let Some(fault) = s.invalid {
        // Nothing of an invalid state is trusted; a brake from it is harmless (its
        // rates are sanitised) and the driver may take it.
        let faults = match fault {
            SampleFault::NotFinite { .. } | SampleFault::NotFiniteScalar { .. } => {
                controller_fault::STATE_NOT_FINITE
            }
            _ => controller_fault::STATE_INVALID,
        };
        return Action::Brake { faults };
    }
    if s.aborting {
        // Lockstep keeps its pace while the arm brakes: the supervisor's obstacle sets,
        // published a window ahead of the states it has read, bound how far the arm
        // runs ahead of it in every phase, so it reads every state however slowly it
        // is scheduled. (A supervisor gone for good is the plant's to catch: its
        // torque wait ends in a safe stop.)
        if s.lockstep && !s.obstacles_ready {
            return Action::Wait;
        }
        return Action::Brake { faults: 0 };
    }
    if s.stale {
        return Action::Brake { faults: controller_fault::STATE_STALE };
    }
    match (s.obstacles_ready, s.lockstep) {
        (true, _) => Action::Control,
        (false, true) => Action::Wait,
        (false, false) => Action::Brake { faults: controller_fault::NO_OBSTACLES },
    }
}

/// The controller of one run, cycle by cycle.
pub struct Controlling<const N: usize, const D: usize, K> {
    ctl: ConfigurationController<N, D, K>,
    feed: ObstacleFeed<D>,
    /// The set of the state being answered (and scratch for the sets coming in).
    obstacles: ObstacleList<D>,
    brake_damping_nms: f64,
    torque_limit_nm: f64,
    lockstep: bool,
    period_ns: u64,
    /// What the supervisor is told: readiness, the last state answered, faults.
    status: ControllerStatus,
}

impl<const N: usize, const D: usize, K: Kinematics<D, N>> Controlling<N, D, K> {
    /// A controller ready to run, with the real-time settings it was `granted`.
    pub fn new(
        ctl: ConfigurationController<N, D, K>,
        period_s: f64,
        brake_damping_nms: f64,
        torque_limit_nm: f64,
        lockstep: bool,
        granted: u32,
    ) -> Self {
        Controlling {
            ctl,
            feed: ObstacleFeed::default(),
            obstacles: ObstacleList::new(),
            brake_damping_nms,
            torque_limit_nm,
            lockstep,
            period_ns: (period_s * 1e9).round() as u64,
            status: ControllerStatus { ready: 1, rt_granted: granted, ..Default::default() },
        }
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    pub fn status(&self) -> ControllerStatus {
        self.status
    }

    /// The supervisor fell silent: say so, and stop commanding.
    pub fn orphaned(&mut self) -> ControllerStatus {
        self.status.faults |= controller_fault::SUPERVISOR_TIMEOUT;
        self.status
    }

    /// A valid command; returns whether it ends the run (stop).
    pub fn command(&mut self, kind: CommandKind) -> bool {
        match kind {
            CommandKind::Abort => self.status.aborting = 1,
            CommandKind::Stop => return true,
            CommandKind::Start => {}
        }
        false
    }

    /// An obstacle set off the wire: kept for its cycle, or a fault if it is malformed.
    pub fn obstacle_set(&mut self, set: &ObstacleSet) {
        match set_from_wire(set, &mut self.obstacles) {
            Ok(()) => self.feed.insert(set.seq, set.sim_time_s, &self.obstacles),
            Err(_) => self.status.faults |= controller_fault::NO_OBSTACLES,
        }
    }

    /// The answer to `state` (taken at `received_ns`; `invalid`: why it failed
    /// validation), or `None` to wait for its obstacle set (lockstep). `inject` spoils
    /// the torque for the fault tests.
    pub fn answer(
        &mut self,
        state: &JointState,
        invalid: Option<SampleFault>,
        received_ns: u64,
        inject: Option<Fault>,
    ) -> Option<JointTorque> {
        let obstacles_ready = invalid.is_none()
            && if self.lockstep {
                // The set for this very cycle, or wait for it.
                match self.feed.exact(state.seq) {
                    Some(set) => {
                        self.obstacles.clear();
                        self.obstacles.extend(set.iter().copied());
                        true
                    }
                    None => false,
                }
            } else {
                self.feed.newest_at(state.sim_time_s, &mut self.obstacles)
            };
        let stale_ns = STALE_PERIODS * self.period_ns;
        let action = decide(&Situation {
            invalid,
            aborting: self.status.aborting == 1,
            stale: !self.lockstep && received_ns.saturating_sub(state.published_ns) > stale_ns,
            obstacles_ready,
            lockstep: self.lockstep,
        });
        let qd = joints::<N>(&state.qd);
        let (tau, braking) = match action {
            Action::Wait => return None,
            Action::Control => {
                let out = self.ctl.step(state.sim_time_s, &joints::<N>(&state.q), &qd, &self.obstacles);
                self.status.active = out.active as u32;
                if out.over_redundancy() {
                    // Brake from this cycle on, as if the abort had come already.
                    self.status.aborting = 1;
                    (self.brake(&qd), true)
                } else {
                    (out.tau, false)
                }
            }
            Action::Brake { faults } => {
                self.status.faults |= faults;
                (self.brake(&qd), true)
            }
        };
        let mut tau = to_wire(&tau);
        match inject {
            Some(Fault::NanTorque) => tau[0] = f64::NAN,
            Some(Fault::OverLimitTorque) => tau[0] = 10.0 * self.torque_limit_nm,
            _ => {}
        }
        Some(JointTorque {
            seq: state.seq,
            received_ns,
            published_ns: 0,
            tau,
            links: N as u32,
            braking: u32::from(braking),
        })
    }

    /// The torque for `state` went out at `published_ns`: the status that says so, and
    /// when the next state is due (realtime, from this one's `due_ns`).
    pub fn answered(
        &mut self,
        state: &JointState,
        valid: bool,
        torque: &JointTorque,
    ) -> (ControllerStatus, Option<u64>) {
        let next_due_ns = if valid {
            // The seq of an invalid state may be the very thing that is wrong.
            self.status.seq = state.seq;
            (state.due_ns != 0).then(|| state.due_ns.saturating_add(self.period_ns))
        } else {
            None
        };
        self.status.compute_ns = torque.published_ns - torque.received_ns;
        (self.status, next_due_ns)
    }

    /// A brake on the state's rates: a rate that is not finite cannot be damped, so no
    /// torque on that joint.
    fn brake(&self, qd: &Joints<N>) -> Joints<N> {
        let qd_safe = Joints::<N>::from_fn(|i, _| if qd[i].is_finite() { qd[i] } else { 0.0 });
        braking_torque(&qd_safe, self.brake_damping_nms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: Situation =
        Situation { invalid: None, aborting: false, stale: false, obstacles_ready: true, lockstep: false };

    #[test]
    fn controls_only_a_valid_fresh_state_with_its_obstacles() {
        assert_eq!(decide(&OK), Action::Control);
        let nan = SampleFault::NotFinite { field: "q", index: 1, value: f64::NAN };
        assert_eq!(
            decide(&Situation { invalid: Some(nan), ..OK }),
            Action::Brake { faults: controller_fault::STATE_NOT_FINITE }
        );
        let jump = SampleFault::Seq { got: 10, after: 12 };
        assert_eq!(
            decide(&Situation { invalid: Some(jump), ..OK }),
            Action::Brake { faults: controller_fault::STATE_INVALID }
        );
        assert_eq!(decide(&Situation { aborting: true, ..OK }), Action::Brake { faults: 0 });
        // Braking in lockstep waits for the cycle's set as controlling does; in realtime
        // it brakes at once.
        let braking = Situation { aborting: true, obstacles_ready: false, ..OK };
        assert_eq!(decide(&Situation { lockstep: true, ..braking }), Action::Wait);
        assert_eq!(decide(&braking), Action::Brake { faults: 0 });
        assert_eq!(
            decide(&Situation { stale: true, ..OK }),
            Action::Brake { faults: controller_fault::STATE_STALE }
        );
        assert_eq!(decide(&Situation { obstacles_ready: false, lockstep: true, ..OK }), Action::Wait);
        assert_eq!(
            decide(&Situation { obstacles_ready: false, ..OK }),
            Action::Brake { faults: controller_fault::NO_OBSTACLES }
        );
    }

    mod controlling {
        use super::super::*;
        use arm_model::scenario::Scenario;
        use ipc_types::DriverStatus;
        use transport::convert::set_to_wire;

        fn wrap(lockstep: bool) -> (Controlling<4, 2, arm_model::kinematics::PlanarArm<4>>, Scenario) {
            let s = Scenario::resolve("wrap").unwrap();
            let ctl = ConfigurationController::<4>::from_scenario(&s);
            (
                Controlling::new(
                    ctl,
                    s.period_s,
                    s.arm.brake_damping_nms,
                    s.arm.torque_limit_nm,
                    lockstep,
                    0,
                ),
                s,
            )
        }

        fn state(s: &Scenario, k: u64, qd: f64) -> JointState {
            let mut st =
                JointState { seq: k, links: 4, sim_time_s: k as f64 * s.period_s, ..Default::default() };
            st.q[..4].copy_from_slice(&s.arm.theta0);
            st.qd[..4].fill(qd);
            st.status = DriverStatus::Running.wire();
            st
        }

        fn set_for(c: &mut Controlling<4, 2, arm_model::kinematics::PlanarArm<4>>, s: &Scenario, k: u64) {
            let mut list = ObstacleList::<2>::new();
            s.obstacles_at(k as f64 * s.period_s, &mut list);
            c.obstacle_set(&set_to_wire(k, k as f64 * s.period_s, &list));
        }

        #[test]
        fn lockstep_waits_for_each_cycles_set_controlling_and_braking_alike() {
            let (mut c, s) = wrap(true);
            assert_eq!(c.answer(&state(&s, 0, 0.0), None, 0, None), None, "no set for cycle 0 yet");
            set_for(&mut c, &s, 0);
            let t = c.answer(&state(&s, 0, 0.0), None, 0, None).expect("controls");
            assert_eq!((t.seq, t.braking, t.links), (0, 0, 4));
            assert!(!c.command(CommandKind::Abort), "an abort does not end the run");
            assert_eq!(c.answer(&state(&s, 1, 0.5), None, 0, None), None, "braking waits for its set too");
            set_for(&mut c, &s, 1);
            let t = c.answer(&state(&s, 1, 0.5), None, 0, None).expect("brakes");
            assert_eq!(t.braking, 1);
            assert_eq!(t.tau[..4], [-0.5 * s.arm.brake_damping_nms; 4]);
            assert!(c.command(CommandKind::Stop), "a stop ends it");
        }

        #[test]
        fn an_invalid_state_is_braked_from_and_not_counted_as_answered() {
            let (mut c, s) = wrap(false);
            let mut bad = state(&s, 7, f64::NAN);
            bad.qd[1] = 1.0;
            let fault = SampleFault::NotFinite { field: "qd", index: 0, value: f64::NAN };
            let t = c.answer(&bad, Some(fault), 0, None).expect("brakes at once");
            assert_eq!(t.braking, 1);
            assert_eq!(t.tau[0], 0.0, "a rate that is not finite gets no torque");
            assert_eq!(t.tau[1], -s.arm.brake_damping_nms);
            let (status, due) = c.answered(&bad, false, &t);
            assert_eq!((status.seq, due), (0, None), "its seq may be the very thing that is wrong");
            assert_ne!(status.faults & controller_fault::STATE_NOT_FINITE, 0);
        }

        #[test]
        fn an_injected_fault_spoils_the_torque_it_names() {
            let (mut c, s) = wrap(false);
            set_for(&mut c, &s, 0);
            let t = c.answer(&state(&s, 0, 0.0), None, 0, Some(Fault::OverLimitTorque)).unwrap();
            assert_eq!(t.tau[0], 10.0 * s.arm.torque_limit_nm);
            let t = c.answer(&state(&s, 1, 0.0), None, 0, Some(Fault::NanTorque)).unwrap();
            assert!(t.tau[0].is_nan());
        }
    }
}
